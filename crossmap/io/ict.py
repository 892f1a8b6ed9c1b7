"""The ICT-FaceKit layout: an OBJ folder whose ``manifest.json`` gives regions and 68 landmarks.

ICT-FaceKit ships as ``neutral.obj`` plus one OBJ per ARKit-named expression (what
:mod:`crossmap.io.objdir` reads) and a ``manifest.json`` with vertex-index ranges of its regions
(``face``, ``head_and_neck``, ``mouth_socket``) and the 68 facial landmarks (iBUG order). This
module turns that into what crossmap's own characters carry:

- marker sites ``lm00`` ... ``lm67`` on the landmark vertices, plus ``rigid0`` ... ``rigid5``
  spread over the vertices no expression moves above the nose bridge (the skull, not the neck),
  so a capture can be stabilized;
- the standard regions: ``lips_upper`` / ``lips_lower`` (the inner lip contour, found as the
  shortest edge paths through the inner-lip landmarks 60-67, upper and lower paired by their
  position along the mouth), ``mouth_corners`` (landmarks 64 and 60: the character's left, +x,
  first), ``jaw`` (what ``jawOpen`` moves), ``head_rigid`` (what nothing moves), and the
  manifest's own regions.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from crossmap.errors import FormatError
from crossmap.core.rig import Sites
from crossmap.validation import reading

__all__ = ["read_ict_manifest", "lip_contour"]

#: iBUG-68 inner-lip landmarks: corner (right, -x), upper 61-63, corner (left, +x), lower 65-67.
_INNER_UPPER = (60, 61, 62, 63, 64)
_INNER_LOWER = (64, 65, 66, 67, 60)
N_RIGID_SITES = 6


def _edge_graph(V: np.ndarray, F: np.ndarray):
    from scipy.sparse import coo_matrix

    E = np.concatenate([F[:, [c, (c + 1) % F.shape[1]]] for c in range(F.shape[1])])
    length = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    G = coo_matrix((length, (E[:, 0], E[:, 1])), shape=(len(V), len(V))).tocsr()
    return G.maximum(G.T)


def _path(G, waypoints) -> list[int]:
    """Vertices of the shortest edge path through ``waypoints`` in order."""
    from scipy.sparse.csgraph import dijkstra

    out = [int(waypoints[0])]
    for a, b in zip(waypoints, waypoints[1:]):
        _, pred = dijkstra(G, indices=int(a), return_predecessors=True)
        if pred[b] < 0:
            raise ValueError(f"landmark vertices {a} and {b} are not connected")
        leg, v = [], int(b)
        while v != a:
            leg.append(v)
            v = int(pred[v])
        out += leg[::-1]
    return out


def lip_contour(V: np.ndarray, F: np.ndarray, landmarks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Paired inner-lip rows from the 68 landmarks.

    Parameters
    ----------
    V : (n_verts, 3) float64
    F : (n_faces, 3 | 4) int64
    landmarks : (68,) int64 vertex indices (iBUG order)

    Returns
    -------
    upper, lower : (m,) int64
        ``upper`` is the inner upper-lip path between the corners (exclusive), left to right
        along the mouth; ``lower[i]`` is the inner lower-lip vertex nearest ``upper[i]`` along the
        mouth, so ``V[upper] - V[lower]`` measures the lip aperture.
    """
    G = _edge_graph(V, F)
    upper = np.asarray(_path(G, landmarks[list(_INNER_UPPER)])[1:-1], dtype=np.int64)
    lower = np.asarray(_path(G, landmarks[list(_INNER_LOWER)])[1:-1], dtype=np.int64)
    across = V[landmarks[64]] - V[landmarks[60]]  # along the mouth, right corner to left
    across /= np.linalg.norm(across)
    u_pos, l_pos = V[upper] @ across, V[lower] @ across
    pair = lower[np.abs(u_pos[:, None] - l_pos[None, :]).argmin(axis=1)]
    return upper, pair


def _vertex_sites(F: np.ndarray, labels, vertices) -> Sites:
    """Sites on vertices: the first face holding each vertex, with a one-hot barycentric weight."""
    faces, bary = [], np.zeros((len(vertices), F.shape[1]))
    for i, v in enumerate(vertices):
        f, c = np.argwhere(F == v)[0]
        faces.append(f)
        bary[i, c] = 1.0
    return Sites(tuple(labels), np.asarray(faces, np.int64), bary)


def _spread(V: np.ndarray, candidates: np.ndarray, k: int) -> np.ndarray:
    """``k`` of ``candidates`` far apart (farthest-point sampling from the topmost; deterministic)."""
    chosen = [int(candidates[np.argmax(V[candidates, 1])])]
    d = np.linalg.norm(V[candidates] - V[chosen[0]], axis=1)
    while len(chosen) < min(k, len(candidates)):
        nxt = int(candidates[np.argmax(d)])
        chosen.append(nxt)
        d = np.minimum(d, np.linalg.norm(V[candidates] - V[nxt], axis=1))
    return np.asarray(chosen, np.int64)


def read_ict_manifest(path: Path, V: np.ndarray, F: np.ndarray, B: np.ndarray, names) -> tuple[dict, Sites]:
    """Regions and marker sites of an ICT-FaceKit folder from its ``manifest.json``.

    Returns ``(regions, sites)`` for :class:`crossmap.Rig` (see the module docstring).
    """
    try:
        with reading(path):
            manifest = json.loads(path.read_text(encoding="utf-8"))
        landmarks = np.asarray(manifest["landmarks_68"], dtype=np.int64)
        ranges = {str(k): (int(a), int(b)) for k, (a, b) in manifest.get("regions", {}).items()}
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as e:
        raise FormatError(path, f"not an ICT-FaceKit manifest with landmarks_68 and regions ({e})") from None
    if landmarks.shape != (68,) or landmarks.min() < 0 or landmarks.max() >= len(V):
        raise FormatError(path, f"landmarks_68 must be 68 vertex indices in [0, {len(V)})")
    try:
        upper, lower = lip_contour(V, F, landmarks)
    except ValueError as e:
        raise FormatError(path, f"cannot trace the inner lip contour: {e}") from None
    moved = np.linalg.norm(B, axis=2).max(axis=0)
    rigid = np.flatnonzero(moved <= 1e-9 * np.linalg.norm(np.ptp(V, axis=0)))
    regions = {name: np.arange(a, b + 1) for name, (a, b) in ranges.items()}
    regions |= {"lips_upper": upper, "lips_lower": lower,
                "mouth_corners": landmarks[[64, 60]], "head_rigid": rigid}
    if "jawOpen" in names:
        jaw = np.linalg.norm(B[list(names).index("jawOpen")], axis=1)
        regions["jaw"] = np.flatnonzero(jaw > 0.3 * jaw.max())
    skull = rigid[V[rigid, 1] > V[landmarks[27], 1]]  # the neck moves apart from the head
    anchors = _spread(V, skull, N_RIGID_SITES) if len(skull) else np.zeros(0, np.int64)
    labels = [f"lm{i:02d}" for i in range(68)] + [f"rigid{i}" for i in range(len(anchors))]
    return regions, _vertex_sites(F, labels, np.concatenate([landmarks, anchors]))
