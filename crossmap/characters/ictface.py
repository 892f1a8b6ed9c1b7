"""The ICT-FaceKit face as a committed character (``meshes/ict``): a realistic head that can speak.

ICT-FaceKit (USC Institute for Creative Technologies, MIT licence) is a production face: 13,294
vertices (face, head and neck, mouth socket; no eyes or teeth) and 53 ARKit-named expressions.
:func:`build_ict` turns a copy of it into a character the lip-sync pipeline treats like the
procedural ones:

- **Controls**: its 29 speech expressions, those whose name starts with ``jaw``, ``mouth`` or
  ``cheekPuff`` (:data:`SPEECH_PREFIXES`); what speech never drives (brows, eyes, squints,
  sneers) is left out.
- **Marker sites**: the 40 labels every character carries (``crossmap.characters.MARKER_SET``
  and ``HEAD_RIGID_MARKERS``, :mod:`crossmap.characters.heads`), placed by the same definition on a chart of this face (below), so
  a corpus capture of the virtual actor corresponds on it label for label.
- **Regions**: ICT's own (``face``, ``head_and_neck``, ``mouth_socket``) and the standard ones of
  :mod:`crossmap.io.ict` (the inner lip contour as ``lips_upper``/``lips_lower``,
  ``mouth_corners``, ``jaw``), with ``head_rigid`` the vertices no speech control moves by more
  than :data:`RIGID_TOLERANCE_MM`: ICT's mouth shapes leave ripples of up to 0.06 mm on the
  forehead, below marker noise, while exact rigidity holds only at the back of the skull, where
  no capture has markers.

The chart: the procedural characters place a site at a longitude ``u`` in mouth half-widths and a
latitude ``dθ`` (radians) from the lip line, seen from the head's centre. On the ICT face the
centre is put where the virtual actor's is relative to its lips (the same distance and elevation
from the lips' centre), longitudes are measured in ICT's own mouth half-width (the inner corners,
landmarks 60 and 64), the lip line is ICT's inner lip contour at that longitude, and the site is
the outermost point of the skin (the mouth socket left out) on the ray from the centre in that
direction. The six head-rigid sites take their absolute direction the same way and then the
nearest ``head_rigid`` vertex, so they are rigid on this rig as on the others.

``crossmap characters --ict FOLDER`` writes ``meshes/ict`` (:func:`write_ict`): ``neutral.obj``,
the deltas in float16 (:mod:`crossmap.io.deltas`), ``rig.json``, a preview, the licence and an
attribution: 3.0 MB, where one OBJ per expression would take 22.3 MB, and it loads 13x faster
(``benchmarks/see_and_hear.py``).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from crossmap.characters.heads import CHARACTERS, HEAD_RIGID_MARKERS, MARKER_SET, _HeadSurface
from crossmap.core.rig import Rig, Sites, triangulate
from crossmap.errors import CrossmapError
from crossmap.validation import convert_units, reading

__all__ = ["ICT_NAME", "SPEECH_PREFIXES", "RIGID_TOLERANCE_MM", "speech_controls", "ict_sites", "ict_character",
           "build_ict", "write_ict"]

#: the committed character's folder name under ``meshes/``
ICT_NAME = "ict"
#: the expressions kept: those speech drives
SPEECH_PREFIXES = ("jaw", "mouth", "cheekPuff")
#: ``head_rigid``: vertices no kept control moves by more than this (mm)
RIGID_TOLERANCE_MM = 0.1
_UPPER, _LOWER, _CORNERS = (61, 62, 63), (65, 66, 67), (60, 64)   # iBUG-68 inner-lip landmarks


def speech_controls(controls) -> list[int]:
    """Indices of the control names ``controls`` that speech drives (:data:`SPEECH_PREFIXES`)."""
    return [k for k, n in enumerate(controls) if n.startswith(SPEECH_PREFIXES)]


def _actor_lip_frame() -> tuple[float, float]:
    """Distance and elevation (radians) of the virtual actor's lip centre from its head's centre."""
    spec = CHARACTERS["actor"]
    p = _HeadSurface(spec).position(np.array(0.0), np.array(spec.mouth_lat))
    return float(np.linalg.norm(p)), float(np.arctan2(p[1], np.hypot(p[0], p[2])))


class _Chart:
    """Longitude and latitude on a face seen from a centre placed like the virtual actor's."""

    def __init__(self, V: np.ndarray, landmarks: np.ndarray, upper: np.ndarray, lower: np.ndarray):
        rho, elevation = _actor_lip_frame()
        lips = V[landmarks[[62, 66]]].mean(axis=0)
        self.centre = lips - rho * np.array([0.0, np.sin(elevation), np.cos(elevation)])
        self.half = float(np.abs(self.angles(V[landmarks[list(_CORNERS)]])[:, 0]).mean())
        # the lip line: the inner contour, upper and lower rows averaged, corners included
        phi_u, th_u = self.angles(V[upper]).T
        phi_l, th_l = self.angles(V[lower]).T
        corners = self.angles(V[landmarks[list(_CORNERS)]])
        phi = np.concatenate([corners[:, 0], phi_u])
        order = np.argsort(phi)
        self._line_phi = phi[order]
        line_l = np.interp(phi_u, *self._sorted(phi_l, th_l))
        self._line_theta = np.concatenate([corners[:, 1], 0.5 * (th_u + line_l)])[order]

    @staticmethod
    def _sorted(x, y):
        order = np.argsort(x)
        return x[order], y[order]

    def angles(self, P: np.ndarray) -> np.ndarray:
        """(n, 2) longitude (+x positive) and latitude (up positive) of points ``P (n, 3)``."""
        d = np.atleast_2d(P) - self.centre
        return np.column_stack([np.arctan2(d[:, 0], d[:, 2]), np.arctan2(d[:, 1], np.hypot(d[:, 0], d[:, 2]))])

    def marker_direction(self, u: float, d_theta: float) -> np.ndarray:
        """The direction of a ``MARKER_SET`` entry: ``u`` mouth half-widths, ``d_theta`` from the lip line."""
        phi = u * self.half
        return _direction(phi, np.interp(phi, self._line_phi, self._line_theta) + d_theta)


def _direction(phi: float, theta: float) -> np.ndarray:
    return np.array([np.cos(theta) * np.sin(phi), np.sin(theta), np.cos(theta) * np.cos(phi)])


def _skin_hits(V: np.ndarray, F: np.ndarray, skin: np.ndarray, origin: np.ndarray, directions: np.ndarray):
    """(face, bary over the face's corners) of the outermost skin hit of each ray from ``origin``."""
    import igl

    corners = F.shape[1]
    T = triangulate(F)
    per_face = corners - 2
    tri_face = np.repeat(np.arange(len(F)), per_face)
    keep = np.flatnonzero(skin[tri_face])
    out = []
    for d in directions:
        hits = igl.ray_mesh_intersect(origin, d, V, np.ascontiguousarray(T[keep]))
        if not hits:
            raise CrossmapError(f"marker chart: the ray in direction {np.round(d, 3).tolist()} misses the skin")
        t, _, u, v = max(hits, key=lambda h: h[1])   # the outermost: skin, not the lips' inside
        t = int(keep[t])
        bary = np.zeros(corners)
        fan = t % per_face   # triangle m of a fan holds corners 0, m + 1, m + 2
        bary[[0, fan + 1, fan + 2]] = np.clip([1.0 - u - v, u, v], 0.0, None)
        out.append((int(tri_face[t]), bary / bary.sum()))
    return out


def ict_sites(V: np.ndarray, F: np.ndarray, landmarks: np.ndarray, regions: dict) -> Sites:
    """The 40 labelled marker sites on an ICT-FaceKit face (see the module docstring).

    Parameters
    ----------
    V : (n_verts, 3) float64
    F : (n_faces, 3 | 4) int64
    landmarks : (68,) int64
        The iBUG-68 landmark vertices (``manifest.json``'s ``landmarks_68``).
    regions : dict
        With ``lips_upper``, ``lips_lower``, ``head_rigid`` and ``mouth_socket``.

    Returns
    -------
    Sites labelled as ``MARKER_SET`` then ``HEAD_RIGID_MARKERS``.
    """
    chart = _Chart(V, landmarks, regions["lips_upper"], regions["lips_lower"])
    socket = np.zeros(len(V), dtype=bool)
    socket[regions["mouth_socket"]] = True
    skin = ~socket[F].any(axis=1)
    directions = [chart.marker_direction(u, dt) for u, dt in MARKER_SET.values()]
    directions += [_direction(phi, theta) for phi, theta in HEAD_RIGID_MARKERS.values()]
    hits = _skin_hits(V, F, skin, chart.centre, np.array(directions))
    faces = [f for f, _ in hits[:len(MARKER_SET)]]
    bary = [b for _, b in hits[:len(MARKER_SET)]]
    rigid = np.asarray(regions["head_rigid"], dtype=np.int64)
    if not len(rigid):
        raise CrossmapError("ict_sites: the head_rigid region is empty; the head-rigid sites need it")
    for f, b in hits[len(MARKER_SET):]:
        # the head-rigid sites sit on the rigid vertex nearest their direction's hit
        hit = b @ V[F[f]]
        v = int(rigid[np.argmin(np.linalg.norm(V[rigid] - hit, axis=1))])
        face, corner = np.argwhere(F == v)[0]
        faces.append(int(face))
        bary.append(np.eye(F.shape[1])[corner])
    return Sites(tuple(MARKER_SET) + tuple(HEAD_RIGID_MARKERS), np.asarray(faces), np.stack(bary))


def ict_character(full: Rig, landmarks: np.ndarray) -> Rig:
    """The ICT character from the whole ICT-FaceKit rig (as :func:`crossmap.load` reads its folder)
    and its ``(68,)`` landmark vertices: the speech controls, the regions and the 40 sites."""
    keep = speech_controls(full.controls)
    if not keep:
        raise CrossmapError(f"no expression named {', '.join(p + '*' for p in SPEECH_PREFIXES)} in the rig")
    missing = [r for r in ("lips_upper", "lips_lower", "mouth_socket") if r not in full.regions]
    if missing:
        raise CrossmapError(f"the rig lacks the regions {', '.join(missing)} (read an ICT-FaceKit folder with its "
                            "manifest.json)")
    B = full.B[keep]
    moved_mm = convert_units(np.linalg.norm(B, axis=2).max(axis=0), full.units, "mm")
    regions = dict(full.regions)
    regions["head_rigid"] = np.flatnonzero(moved_mm <= RIGID_TOLERANCE_MM)
    sites = ict_sites(full.V, full.F, np.asarray(landmarks, dtype=np.int64), regions)
    return Rig(full.V, full.F, B, [full.controls[k] for k in keep], ranges=full.ranges[keep], regions=regions,
               sites=sites, units=full.units)


def build_ict(source: str | Path) -> Rig:
    """The ICT character from an ICT-FaceKit folder (``neutral.obj``, the expression OBJs and
    ``manifest.json``); deterministic."""
    from crossmap.io import load_rig

    source = Path(source)
    manifest = source / "manifest.json"
    if not manifest.is_file():
        raise CrossmapError(f"{source}: not an ICT-FaceKit folder (no manifest.json)")
    full = load_rig(source)
    with reading(manifest):
        landmarks = json.loads(manifest.read_text(encoding="utf-8"))["landmarks_68"]
    return ict_character(full, landmarks)


_README = """# ICT-FaceKit face (`{name}`)

The generic face of **ICT-FaceKit** by the USC Institute for Creative Technologies
(https://github.com/ICT-VGL/ICT-FaceKit), MIT licence (see `LICENSE`, which applies to the mesh
and its expressions in this folder).

What is here, made by `crossmap characters --ict <ICT-FaceKit folder>` (`crossmap.characters.ictface`):

- `neutral.obj`: the face, head and neck and mouth socket ({n_verts} vertices, {n_faces} quads),
  centimetres, y up, z forward, the character's left +x; no eyes or teeth.
- `deltas.npz`: the {n_controls} speech expressions of the 53 (jaw, mouth and cheekPuff shapes)
  as float16 deltas from the neutral (`crossmap.io.deltas`); every coordinate is within half a
  float16 unit in the last place of the original ({max_error_mm:.4f} mm at most here).
- `rig.json`: the controls, regions (ICT's own, the inner lip contour, mouth corners, jaw,
  head-rigid) and the 40 marker sites every crossmap character carries.
- `preview.png`: the neutral and each expression at weight 1.

Load it with `crossmap.load("meshes/{name}")` or by name (`load_character("{name}")`,
`dam corpus --character {name}`).
"""


def write_ict(source: str | Path, out: str | Path, *, preview: bool = True) -> Rig:
    """Build the ICT character from ``source`` into the folder ``out`` (replaced atomically), with
    its preview, ICT-FaceKit's ``LICENSE`` and a README giving the attribution."""
    from crossmap.io import save
    from crossmap.io.atomic import atomic_file
    from crossmap.io.deltas import float16_error
    from crossmap.viz import render_shape_grid

    source, out = Path(source), Path(out)
    licence = source / "LICENSE"
    if not licence.is_file():
        raise CrossmapError(f"{source}: no LICENSE file; ICT-FaceKit's MIT licence must travel with the face")
    rig = build_ict(source)
    save(rig, out, deltas="float16")
    with atomic_file(out / "LICENSE", "wb") as f, open(licence, "rb") as src:
        shutil.copyfileobj(src, f)
    error_mm = float(convert_units(float16_error(rig.B).max(), rig.units, "mm"))
    with atomic_file(out / "README.md", "w") as f:
        f.write(_README.format(name=out.name, n_verts=rig.n_verts, n_faces=len(rig.F), n_controls=rig.n_controls,
                               max_error_mm=error_mm))
    if preview:
        render_shape_grid(rig, out / "preview.png", title=out.name, cols=6, panel=(240, 240))
    return rig
