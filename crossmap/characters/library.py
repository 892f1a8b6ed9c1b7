"""The characters: built from their specs (:mod:`~crossmap.characters.heads`,
:mod:`~crossmap.characters.shapes`), or loaded as committed.

Run ``crossmap characters --out meshes`` to rebuild ``meshes/`` (installed with the package as
the data package ``crossmap.meshes``); the output is deterministic.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from crossmap.characters.heads import (BASE_SHAPES, CHARACTERS, HEAD_RIGID_MARKERS, MARKER_SET, CharacterSpec,
                                       _head_mesh, _HeadSurface, _site)
from crossmap.characters.shapes import _Sculptor
from crossmap.core.rig import Rig, Sites
from crossmap.errors import CrossmapError
from crossmap.progress import track

__all__ = ["build_character", "build_all", "committed_meshes", "load_character"]


def build_character(spec: CharacterSpec | str) -> Rig:
    """Build one character's rig (deterministic)."""
    spec = CHARACTERS[spec] if isinstance(spec, str) else spec
    surf = _HeadSurface(spec)
    V, F, mirror, sets = _head_mesh(surf)
    sculptor = _Sculptor(V, F, mirror, sets, spec)
    names = BASE_SHAPES + tuple(spec.extra_shapes)
    B = np.stack([sculptor.build(n) for n in names])
    # Symmetric shapes are symmetrized so that rounding in the solver leaves no asymmetry.
    for k, n in enumerate(names):
        if not n.endswith(("_L", "_R")):
            B[k] = 0.5 * (B[k] + sculptor.mirrored(B[k]))
    B[:, sculptor.rigid] = 0.0
    V = 0.5 * (V + V[mirror] * np.array([-1.0, 1.0, 1.0]))

    placements = [(label, u * spec.mouth_half, spec.mouth_lat + dth) for label, (u, dth) in MARKER_SET.items()]
    placements += [(label, phi, theta) for label, (phi, theta) in HEAD_RIGID_MARKERS.items()]
    embedded = [_site(surf, sets, phi, theta) for _, phi, theta in placements]
    sites = Sites(tuple(label for label, _, _ in placements), [f for f, _ in embedded],
                  np.stack([w for _, w in embedded]))
    regions = {
        "lips_upper": sets["upper"], "lips_lower": sets["lower"], "mouth_corners": sets["corners"],
        "jaw": sculptor.jaw, "head_rigid": sculptor.rigid, "mouth_socket": sets["socket"],
    }
    return Rig(V, F, B, names, regions=regions, sites=sites, units="cm")


def build_all(out: str | Path, names=None, preview: bool = True, progress: bool = False) -> dict[str, Rig]:
    """Build characters into ``out/<name>/`` (OBJ folder + rig.json + preview.png).

    Returns the rigs built, by name.
    """
    from crossmap.io import save
    from crossmap.viz import render_shape_grid

    out = Path(out)
    built = {}
    for name in track(names or list(CHARACTERS), desc="characters", enabled=progress):
        rig = build_character(name)
        save(rig, out / name)
        if preview:
            render_shape_grid(rig, out / name / "preview.png", title=name)
        built[name] = rig
    return built


def committed_meshes() -> Path:
    """The folder of the committed characters: installed with the package as ``crossmap.meshes``
    (the repository's ``meshes/``)."""
    return Path(str(resources.files("crossmap.meshes")))


def load_character(name_or_path: str | Path) -> Rig:
    """A rig path, or a committed character by name (built procedurally if its folder is absent)."""
    from crossmap.io import load_rig

    path = Path(name_or_path)
    if path.exists():
        return load_rig(path)
    committed = committed_meshes() / str(name_or_path)
    if (committed / "rig.json").is_file():
        return load_rig(committed)
    if str(name_or_path) in CHARACTERS:
        return build_character(str(name_or_path))
    raise CrossmapError(f"no character {str(name_or_path)!r}: not a rig path, and not one of "
                        f"{', '.join(CHARACTERS)}")
