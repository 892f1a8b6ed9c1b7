"""Helpers the tests share (data paths, small rigs, tracker captures, readers that check exported
files by their grammar, the browser harness, known and random DAMs, the live tests' model),
imported by the test modules and by conftest's fixtures."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from PIL import Image

from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.core.rig import Rig, Sites
from crossmap.io.anim import TANGENTS, TIME_UNITS
from crossmap.io.mediapipe import FACE_WIDTH_CM, WIDTH_LANDMARKS
from crossmap.io.openface import N_OPENFACE
from dam.model import dominance as dm
from dam.phones.alignment import Alignment
from dam.show.page import MODEL_VIEWER_JS

ROOT = Path(__file__).resolve().parents[1]
MESHES = ROOT / "meshes"
# The shared data folder: $CROSSMAP_SHARED, else ../shared beside the repository, else /work/shared.
SHARED = Path(os.environ.get("CROSSMAP_SHARED") or next(
    (p for p in (ROOT.parent / "shared", Path("/work/shared")) if p.is_dir()), ROOT.parent / "shared"))
ICT = SHARED / "external" / "ict-facekit"
COMMITTED = sorted(p.name for p in MESHES.iterdir() if (p / "rig.json").is_file())
# the procedural characters; meshes/ict is ICT-FaceKit's face (tests/test_ictface.py)
CHARACTER_NAMES = [name for name in COMMITTED if name != "ict"]
TOOLS = ROOT / ".tools" / "node_modules"
VALIDATOR = TOOLS / "gltf-validator"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
VIEWER_JS = ROOT / MODEL_VIEWER_JS


# -- tracker captures ------------------------------------------------------------------------------
def face_capture(n_landmarks=478, n_frames=12, seed=0, lost=(3,)):
    """A MediaPipe landmark capture in cm: a rigid head turning and moving, a few landmarks moving
    on it, the face FACE_WIDTH_CM wide; ``lost`` frames NaN."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n_landmarks, 3)) * [5.0, 6.0, 3.0]
    a, b = WIDTH_LANDMARKS
    P[a], P[b] = [-6.0, 0.5, -1.0], [6.0, 0.5, -1.0]
    P *= FACE_WIDTH_CM / np.linalg.norm(P[a] - P[b])
    X = np.repeat(P[None], n_frames, axis=0)
    X[:, 13:20] += rng.normal(scale=0.3, size=(n_frames, 7, 3))      # lips, not among the rigid landmarks
    R = Rotation.from_euler("YX", rng.uniform(-10, 10, size=(n_frames, 2)), degrees=True).as_matrix()
    X = np.einsum("nij,nmj->nmi", R, X) + rng.uniform(-2, 2, size=(n_frames, 1, 3))
    X[list(lost)] = np.nan
    return Capture(X, [f"mp{i}" for i in range(n_landmarks)], 25.0, "cm")


def of_capture(n_frames=4, seed=0, lost=(2,)):
    """An OpenFace capture of 68 landmarks in cm, in front of the camera; ``lost`` frames NaN."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n_frames, N_OPENFACE, 3)) * 3 + [0.0, 0.0, -50.0]
    X[list(lost)] = np.nan
    return Capture(X, [f"of{j}" for j in range(N_OPENFACE)], 30.0, "cm")


# -- rigs ------------------------------------------------------------------------------------------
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


def assert_rigs_equal(a: Rig, b: Rig, atol: float = 1e-9) -> None:
    assert a.controls == b.controls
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


# -- exported files, read by their grammar ---------------------------------------------------------
HEADER = ("animVersion", "mayaVersion", "timeUnit", "linearUnit", "angularUnit", "startTime", "endTime")


NUMBER = r"-?\d+(\.\d+)?"  # positional decimals only: no exponents, no nan/inf


def read_anim(text: str) -> dict:
    """Parse ``text`` by the v1.1 grammar, failing on anything the grammar does not allow.

    Returns ``{"header": {key: value}, "curves": {leaf: {"node", "attr", "keys": (n, 2),
    "tangents": [(in, out)], "data": {key: value}}}}``.
    """
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    for ln in lines:
        if "{" not in ln and "}" not in ln:
            assert ln.endswith(";"), f"line without a brace does not end with ';': {ln!r}"
    pos = 0
    header = {}
    for key in HEADER:  # the devkit writer's order
        m = re.fullmatch(rf"{key} (\S+);", lines[pos])
        assert m, f"header line {pos + 1}: expected {key}, got {lines[pos]!r}"
        header[key] = m.group(1)
        pos += 1
    assert header["animVersion"] == "1.1"
    assert header["timeUnit"] in TIME_UNITS and header["linearUnit"] == "cm" and header["angularUnit"] == "deg"
    curves = {}
    while pos < len(lines):
        m = re.fullmatch(r"anim (\S+)\.(\S+) (\S+) (\S+) (\d+) (\d+) (\d+);", lines[pos])
        assert m, f"expected an anim line, got {lines[pos]!r}"
        attr, leaf, leaf2, node, row, child, index = m.groups()
        assert attr == "weight" and leaf == leaf2 and leaf not in curves
        assert lines[pos + 1] == "animData {"
        pos += 2
        data = {}
        for key, allowed in (("input", {"time"}), ("output", {"unitless"}), ("weighted", {"0"}),
                             ("preInfinity", {"constant"}), ("postInfinity", {"constant"})):
            m = re.fullmatch(rf"{key} (\S+);", lines[pos])
            assert m and m.group(1) in allowed, f"expected {key} {allowed}, got {lines[pos]!r}"
            data[key] = m.group(1)
            pos += 1
        assert lines[pos] == "keys {"
        pos += 1
        keys, tangents = [], []
        while lines[pos] != "}":
            fields = lines[pos].rstrip(";").split()
            assert len(fields) == 7, f"a key is time value inTan outTan tanLock weightLock breakdown: {lines[pos]!r}"
            assert re.fullmatch(NUMBER, fields[0]) and re.fullmatch(NUMBER, fields[1]), lines[pos]
            assert fields[2] in TANGENTS and fields[3] in TANGENTS, lines[pos]
            assert fields[4] in "01" and fields[5] in "01" and fields[6] in "01", lines[pos]
            keys.append((float(fields[0]), float(fields[1])))
            tangents.append((fields[2], fields[3]))
            pos += 1
        assert lines[pos + 1] == "}", f"animData not closed after keys: {lines[pos + 1]!r}"
        pos += 2
        keys = np.array(keys)
        assert len(keys) and (np.diff(keys[:, 0]) > 0).all(), f"{leaf}: key times must increase"
        curves[leaf] = {"node": node, "attr": int(index), "keys": keys, "tangents": tangents, "data": data,
                        "row_child": (int(row), int(child))}
    return {"header": header, "curves": curves}


def read_animation(path):
    """(times (K,), weights (K, n_targets), document) of the file's one animation, checked on the way."""
    g = pygltflib.GLTF2().load(str(path))
    (anim,) = g.animations
    (channel,) = anim.channels
    sampler = anim.samplers[channel.sampler]
    assert channel.target.path == "weights" and g.nodes[channel.target.node].mesh == 0
    assert sampler.interpolation == "LINEAR"
    blob = g.binary_blob() if path.suffix == ".glb" else None
    if blob is None:
        import base64
        blob = base64.b64decode(g.buffers[0].uri.split(",", 1)[1])

    def scalars(i):
        acc = g.accessors[i]
        view = g.bufferViews[acc.bufferView]
        assert acc.type == "SCALAR" and acc.componentType == pygltflib.FLOAT and view.target is None
        return np.frombuffer(blob, np.float32, acc.count, view.byteOffset + (acc.byteOffset or 0)), acc

    times, t_acc = scalars(sampler.input)
    weights, w_acc = scalars(sampler.output)
    n_targets = len(g.meshes[0].primitives[0].targets)
    assert (np.diff(times) > 0).all() and times[0] >= 0
    assert t_acc.min == [float(times.min())] and t_acc.max == [float(times.max())]
    assert w_acc.count == len(times) * n_targets
    return times.astype(np.float64), weights.reshape(len(times), n_targets).astype(np.float64), g


# -- the page in a browser -------------------------------------------------------------------------
def open_in_chromium(page: Path, shots: Path) -> dict:
    """Load ``page`` in headless Chromium; returns the report of tests/js/page_check.js, with
    the screenshots written into ``shots``."""
    if CHROMIUM is None:
        pytest.skip("Debian's chromium package is not installed (apt-get install chromium); .ci/run installs it")
    if shutil.which("node") is None or not (TOOLS / "playwright-core").is_dir():
        pytest.skip("node or playwright-core (installed into .tools by make test) missing")
    script = ROOT / "tests" / "js" / "page_check.js"
    r = subprocess.run(["node", str(script), str(page.resolve()), str(shots / "page.png"), str(shots / "viewer.png"),
                        CHROMIUM], capture_output=True, text=True, timeout=400,
                       env={**os.environ, "NODE_PATH": str(TOOLS)})
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def assert_drawn(png: Path) -> None:
    """The viewer drew something: not one flat colour, and a real share of pixels off the background."""
    img = np.asarray(Image.open(png).convert("RGB")).astype(float)
    background = np.median(img.reshape(-1, 3), axis=0)
    off = np.abs(img - background).max(axis=2) > 12
    assert img.std() > 5 and off.mean() > 0.05, (img.std(), off.mean())


# -- pictures and plots ----------------------------------------------------------------------------
def assert_picture(path, *, min_share: float = 0.005) -> None:
    """``path`` is a PNG that shows something: not one flat colour, and at least ``min_share`` of its
    pixels away from the background (the most common colour)."""
    path = Path(path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    img = np.asarray(Image.open(path).convert("RGB")).astype(np.int64)
    flat = img.reshape(-1, 3)
    # the most common colour of every 7th pixel: the background's share is the same, at a 7th of the sort
    codes, counts = np.unique(flat[::7] @ [65536, 256, 1], return_counts=True)
    mode = codes[np.argmax(counts)]
    background = np.array([mode // 65536, mode // 256 % 256, mode % 256])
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


# -- a known DAM -----------------------------------------------------------------------------------
PHONES = ["SIL", "AA", "B", "IY", "S"]


def known_dam(rng, n_takes=12, n_phones=28, modes=None, fps=60.0, noise=0.0):
    """Curves rendered by a DAM with known coefficients (per phone and mode) and widths, plus noise."""
    L, K = len(PHONES), 2
    modes = modes or {}
    n_units = sum(modes.get(p, 1) for p in PHONES)
    offset = np.cumsum([0] + [modes.get(p, 1) for p in PHONES])[:-1]
    coef = rng.normal(scale=0.5, size=(n_units, K, 4))
    for p, g in modes.items():                       # modes far apart, so clustering can find them
        u = offset[PHONES.index(p)]
        for m in range(1, g):
            coef[u + m, :, 0] = coef[u, :, 0] + 1.5 * m
    sigma = rng.uniform(0.3, 0.8, (L, K))
    curves, aligns, truth_modes = [], [], []
    for _ in range(n_takes):
        labs = ["SIL"] + list(rng.choice(PHONES[1:], n_phones - 2)) + ["SIL"]
        d = rng.uniform(0.06, 0.2, n_phones)
        s = np.r_[0.0, np.cumsum(d)[:-1]]
        a = Alignment([(s[j], s[j] + d[j], labs[j]) for j in range(n_phones)])
        idx = np.array([PHONES.index(p) for p in labs])
        g = np.array([rng.integers(modes.get(p, 1)) for p in labs])
        t = np.arange(int(np.floor(a.end * fps)) + 1) / fps
        dom = dm.dominance(t, s, d, sigma[idx])
        C = dm.concatenate(dom, dm.animeme_values(dom, coef[offset[idx] + g]))
        curves.append(Curves(C + noise * rng.standard_normal(C.shape), ["x", "y"], fps))
        aligns.append(a)
        truth_modes.append(g)
    return curves, aligns, coef, sigma, offset, truth_modes


def phone_sequence(rng, n_phones=25, fps=60.0, lo=0.03, hi=0.3):
    """Random contiguous phones: frame times ``t (n_frames,)``, starts ``s_j`` and durations ``d_j``."""
    d = rng.uniform(lo, hi, n_phones)
    s = np.r_[0.0, np.cumsum(d)[:-1]]
    t = np.arange(int((s[-1] + d[-1]) * fps) + 1) / fps
    return t, s, d


def random_model(rng, phones=("SIL", "AA", "B", "IY", "S", "T"), n_modes=None, K=3, degree=3, controls=None,
                 arrays=None, **settings):
    """A DAM with random animemes, widths and context costs (``K`` controls, named ``c0..`` unless
    ``controls`` names them), DAM's default settings updated by ``settings``; ``arrays`` are further
    DamModel arrays (e.g. ``sigma_after``, ``magnitude``)."""
    from dam.model.dam import DAM
    from dam.model.fitted import DamModel
    from dam.model.modes import CLASSES
    from dam.model.selection import TIMEBASES      # a trained model's timebase and closure are chosen, never None

    n_modes = np.ones(len(phones), dtype=np.int64) if n_modes is None else np.asarray(n_modes)
    G = int(n_modes.max())
    cost = rng.exponential(1.0, (len(phones), len(CLASSES), len(CLASSES), G))
    cost = np.where((np.arange(G) >= n_modes[:, None])[:, None, None, :], np.inf, cost)
    controls = [f"c{k}" for k in range(K)] if controls is None else controls
    return DamModel(controls=controls, phones=phones, n_modes=n_modes,
                    coef=rng.normal(scale=0.4, size=(int(n_modes.sum()), K, degree + 1)),
                    sigma=rng.uniform(0.3, 0.9, (len(phones), K)), context_cost=cost,
                    counts=rng.integers(10, 100, len(phones)), fps=60.0,
                    settings={**DAM().get_params(), "timebase": TIMEBASES[0], "closure": True, **settings},
                    **(arrays or {}))


def random_alignment(labels, rng, start=0.0):
    """``labels`` as contiguous phones of random durations (50-200 ms) from ``start``."""
    d = rng.uniform(0.05, 0.2, len(labels))
    s = start + np.r_[0.0, np.cumsum(d)[:-1]]
    return Alignment([(a, a + b, p) for a, b, p in zip(s, d, labels)])


# -- live lip-sync ---------------------------------------------------------------------------------
#: ARKit-named lip controls (the live outputs map them to ARKit's curves) and a sentence's phones
LIPS = ("jawOpen", "mouthClose", "mouthPucker", "mouthSmile_L", "mouthPress")
LIVE_LABELS = ["SIL", "AA", "B", "IY", "S", "T", "AA", "SIL", "B", "IY", "S", "SIL"]


def lip_model(seed=0, controls=LIPS, **kw):
    """A random DAM over every phone with ARKit-named controls."""
    from dam.phones.arpabet import PHONES as ALL_PHONES

    return random_model(np.random.default_rng(seed), phones=ALL_PHONES, K=len(controls), controls=controls, **kw)
