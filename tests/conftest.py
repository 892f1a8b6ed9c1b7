"""Shared fixtures: small synthetic rigs and paths to the bundled and shared data."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from crossmap.rig import Rig, Sites

# CI runs the same hypothesis examples every time (a red build is reproducible); local runs explore.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

ROOT = Path(__file__).resolve().parents[1]
MESHES = ROOT / "meshes"
# The shared data folder: $CROSSMAP_SHARED, else ../shared beside the repository, else /work/shared.
SHARED = Path(os.environ.get("CROSSMAP_SHARED") or next(
    (p for p in (ROOT.parent / "shared", Path("/work/shared")) if p.is_dir()), ROOT.parent / "shared"))
ICT = SHARED / "external" / "ict-facekit"
COMMITTED = sorted(p.name for p in MESHES.iterdir() if (p / "rig.json").is_file())
# the procedural characters; meshes/ict is ICT-FaceKit's face (tests/test_ictface.py)
CHARACTER_NAMES = [name for name in COMMITTED if name != "ict"]


def grid_rig(n_shapes: int = 3, *, nx: int = 6, ny: int = 5, quads: bool = False, seed: int = 0) -> Rig:
    """A wavy grid with random deltas, regions and two sites: small, but every feature present."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(-1, 1, nx), np.linspace(-1, 1, ny))
    V = np.column_stack([x.ravel(), y.ravel(), 0.1 * np.cos(3 * x.ravel())])
    idx = np.arange(nx * ny).reshape(ny, nx)
    q = np.column_stack([idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()])
    F = q if quads else np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    B = rng.normal(scale=0.05, size=(n_shapes, len(V), 3))
    corners = F.shape[1]
    bary = rng.dirichlet(np.ones(corners), size=2)
    sites = Sites(("a", "b"), np.array([0, len(F) - 1]), bary)
    regions = {"lips_upper": idx[2, 1:4], "lips_lower": idx[1, 1:4], "mouth_corners": idx[2, [0, 4]],
               "head_rigid": idx[-1]}
    names = [f"shape{k}" for k in range(n_shapes)]
    return Rig(V, F, B, names, regions=regions, sites=sites, units="cm")


@pytest.fixture
def rig():
    return grid_rig()


@pytest.fixture
def quad_rig():
    return grid_rig(quads=True)


def assert_rigs_equal(a: Rig, b: Rig, atol: float = 1e-9) -> None:
    assert a.names == b.names
    assert a.units == b.units
    np.testing.assert_array_equal(a.F, b.F)
    np.testing.assert_allclose(a.V, b.V, atol=atol, rtol=0)
    np.testing.assert_allclose(a.B, b.B, atol=atol, rtol=0)
    np.testing.assert_allclose(a.ranges, b.ranges)
    assert a.regions.keys() == b.regions.keys()
    for k in a.regions:
        np.testing.assert_array_equal(a.regions[k], b.regions[k])
    assert a.sites.labels == b.sites.labels
    np.testing.assert_array_equal(a.sites.faces, b.sites.faces)
    np.testing.assert_allclose(a.sites.bary, b.sites.bary, atol=1e-12)


@pytest.fixture(scope="session")
def ict():
    """The ICT-FaceKit rig, its lower-face vertices (chin, jaw, mouth, lower cheeks) and its 68
    landmark vertices; skips when ../shared is absent."""
    import json

    import crossmap

    if not (ICT / "manifest.json").is_file():
        pytest.skip(f"ICT-FaceKit rig not found at {ICT}")
    rig = crossmap.load(ICT)
    manifest = json.loads((ICT / "manifest.json").read_text())
    face = np.arange(manifest["regions"]["face"][0], manifest["regions"]["face"][1] + 1)
    lower = face[rig.V[face, 1] < np.percentile(rig.V[face, 1], 45)]
    return rig, lower, np.asarray(manifest["landmarks_68"])


def assert_picture(path, *, min_share: float = 0.005) -> None:
    """``path`` is a PNG that shows something: not one flat colour, and at least ``min_share`` of its
    pixels away from the background (the most common colour)."""
    from PIL import Image

    path = Path(path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    img = np.asarray(Image.open(path).convert("RGB")).astype(np.int64)
    flat = img.reshape(-1, 3)
    codes, counts = np.unique(flat @ [65536, 256, 1], return_counts=True)
    background = np.array([codes[np.argmax(counts)] // 65536, codes[np.argmax(counts)] // 256 % 256,
                           codes[np.argmax(counts)] % 256])
    off = (np.abs(flat - background).max(axis=1) > 24).mean()
    assert img.std() > 5 and off >= min_share, f"{path} looks blank: std {img.std():.1f}, {off:.2%} drawn"


def repeated_styles(fig) -> list:
    """The (axes title, colour, style) of curves that share their colour and line style (or fill colour
    and hatch) with another curve of the same panel; vertical or horizontal guide lines and empty
    legend proxies are not curves."""
    from matplotlib.colors import to_rgba

    repeats = []
    for ax in fig.axes:
        seen = set()
        for line in ax.lines:
            x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
            if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
                continue
            key = (to_rgba(line.get_color()), line.get_linestyle(), line.get_marker())
            repeats += [(ax.get_title(), *key)] if key in seen else []
            seen.add(key)
        for fill in ax.collections:
            if not len(fill.get_facecolor()) or not hasattr(fill, "get_hatch"):
                continue
            key = (tuple(np.round(fill.get_facecolor()[0], 4)), fill.get_hatch())
            repeats += [(ax.get_title(), *key)] if key in seen else []
            seen.add(key)
    return repeats


@pytest.fixture
def saved_figures(monkeypatch):
    """Every matplotlib Figure saved while the test runs (Figure.savefig still writes)."""
    from matplotlib.figure import Figure

    figures, save = [], Figure.savefig

    def recording(self, *args, **kwargs):
        figures.append(self)
        return save(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", recording)
    return figures
