"""Capture ↔ rig correspondence: where each captured point sits on the rig's surface.

An :class:`Embedding` gives, for every capture marker the solver uses, a face of the rig and
barycentric weights over that face's corners (the representation of :class:`crossmap.core.rig.Sites`),
so the rig's deltas at those points form the basis ``A (3·n_markers, n_controls)`` (marker-major
rows: x, y, z of marker 0, then marker 1, ...) and its neutral gives their rest positions.

Three ways to build one:

(a) **labels** (:func:`match_labels`): a capture label names one of the rig's marker sites
    (``rig.sites``), optionally behind a ``Subject:`` namespace as Vicon writes them;
(b) **dense tracks** (:func:`match_vertices`): label ``v<index>`` is rig vertex ``index``, for
    a registered mesh sequence on the rig's own topology. A vertex is embedded on the first
    face that uses it, with a one-hot barycentric weight, so every route yields the same
    face + barycentric form (and the solver samples vertices and sites alike);
(c) **another topology** (:func:`closest_point`): the capture's neutral points are aligned to
    the rig's neutral surface by a similarity transform (Umeyama from anchor correspondences,
    or principal axes and size with a multi-start ICP when there are none, then ICP with
    scale against the exact surface) and each point's closest surface point (libigl) becomes
    its site.

:func:`correspond` runs one of them on a :class:`crossmap.Capture` and adds what the geometric
route needs: the similarity that maps the capture (its own units) into the rig's space
(Umeyama with scale: for an actor ≠ character it maps actor displacements into character
space, see :func:`transfer_displacements`), each point's distance from its site after that
map, and the unit check: a capture whose neutral is far off the rig's size (10x, 1000x) is a
:class:`crossmap.errors.CaptureError` naming both sizes, whatever its header says.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from itertools import permutations, product

import igl
import numpy as np
from scipy.spatial import cKDTree

from crossmap.validation import UNITS as UNIT_SCALE, convert_units
from crossmap.errors import CaptureError, RigError
from crossmap.core.rig import Sites, triangulate
from crossmap.headframe.stabilize import rigid_transform

__all__ = ["Similarity", "Embedding", "CorrespondenceWarning", "UNIT_TOLERANCE", "similarity_transform",
           "embedding_basis", "embedding_neutral", "match_labels", "match_vertices", "closest_point",
           "check_units", "correspond", "region_scales", "transfer_displacements"]

#: Largest accepted ratio between the capture's and the rig's size (either way); a unit slip
#: is a factor of 10 or more, while faces differ by well under 2x.
UNIT_TOLERANCE = 10 ** 0.5

_VERTEX_LABEL = re.compile(r"v(\d+)")


class CorrespondenceWarning(UserWarning):
    """Capture markers that were left out of the correspondence, or a poor alignment."""


# -- transforms ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Similarity:
    """``x ↦ s R x + t``: uniform scale, rotation, translation.

    Attributes
    ----------
    s : float
    R : (3, 3) float64, det +1
    t : (3,) float64
    """

    s: float
    R: np.ndarray
    t: np.ndarray

    @classmethod
    def identity(cls) -> "Similarity":
        return cls(1.0, np.eye(3), np.zeros(3))

    def apply(self, X) -> np.ndarray:
        """(..., 3) points mapped."""
        return self.s * (np.asarray(X, dtype=np.float64) @ self.R.T) + self.t

    def apply_vectors(self, D) -> np.ndarray:
        """(..., 3) displacements mapped (rotated and scaled, not translated)."""
        return self.s * (np.asarray(D, dtype=np.float64) @ self.R.T)

    def inverse(self) -> "Similarity":
        return Similarity(1.0 / self.s, self.R.T, -(self.R.T @ self.t) / self.s)


def similarity_transform(P, Q, weights=None) -> Similarity:
    """The least-squares similarity mapping ``P`` onto ``Q`` (Umeyama 1991).

    Parameters
    ----------
    P, Q : (n, 3) float
        Corresponding points; rows NaN in either are ignored.
    weights : (n,) float >= 0, optional

    Returns
    -------
    Similarity

    Raises
    ------
    CaptureError
        Fewer than three non-collinear finite correspondences.
    """
    P, Q = np.asarray(P, dtype=np.float64), np.asarray(Q, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape != Q.shape:
        raise CaptureError(f"P and Q must both be (n, 3), got {P.shape} and {Q.shape}")
    R, t, s = rigid_transform(P, Q, weights, scale=True)
    if np.isnan(s):
        n = int((np.isfinite(P).all(axis=1) & np.isfinite(Q).all(axis=1)).sum())
        raise CaptureError(f"a similarity needs 3 non-collinear corresponding points with finite "
                           f"positions; got {n} finite, or all on a line")
    return Similarity(float(s), R, t)


# -- the embedding ------------------------------------------------------------------------------
def embedding_basis(rig, faces, bary) -> np.ndarray:
    """Rig deltas at embedded points: ``A (3·n, n_controls)``, marker-major rows.

    ``A[3i + d, k] = Σ_c bary[i, c] · B[k, F[faces[i], c], d]``.
    """
    faces, bary = _check_embedding(rig, faces, bary)
    A = np.einsum("nc,kncd->ndk", bary, rig.B[:, rig.F[faces]])
    return A.reshape(3 * len(faces), rig.n_controls)


def embedding_neutral(rig, faces, bary) -> np.ndarray:
    """(n, 3) embedded points on the rig's neutral."""
    faces, bary = _check_embedding(rig, faces, bary)
    return np.einsum("nc,ncd->nd", bary, rig.V[rig.F[faces]])


def _check_embedding(rig, faces, bary):
    faces, bary = np.asarray(faces, dtype=np.int64), np.asarray(bary, dtype=np.float64)
    if bary.shape != (len(faces), rig.F.shape[1]) or (len(faces) and (faces.min() < 0 or faces.max() >= len(rig.F))):
        raise RigError(f"the embedding does not fit this rig ({len(rig.F)} faces of {rig.F.shape[1]} "
                       f"corners): faces in [{faces.min(initial=0)}, {faces.max(initial=0)}], "
                       f"bary {bary.shape}; was it made for another rig?")
    return faces, bary


@dataclass(frozen=True)
class Embedding:
    """Capture markers embedded in a rig's surface.

    Attributes
    ----------
    markers : (n,) int64
        Capture marker (column) indices, in capture order.
    labels : tuple of str, length n
        Their capture labels.
    faces : (n,) int64
        Index into the rig's ``F``.
    bary : (n, F.shape[1]) float64
        Weights over the face's corners (non-negative, summing to 1).
    method : {"labels", "vertices", "closest"}
    similarity : Similarity or None
        Maps capture coordinates (in the capture's units) into the rig's space, fitted on the
        neutral (None from the bare matchers).
    residual : (n,) float64 or None
        Distance from each mapped neutral point to its site, rig units (NaN where the neutral
        lacks the marker). For ``"closest"`` it is the distance to the surface.
    unit_factor : float
        Capture units to rig units (``convert_units`` factor).
    """

    markers: np.ndarray
    labels: tuple
    faces: np.ndarray
    bary: np.ndarray
    method: str
    similarity: Similarity | None = None
    residual: np.ndarray | None = None
    unit_factor: float = 1.0

    def __len__(self) -> int:
        return len(self.markers)

    @property
    def sites(self) -> Sites:
        """The embedding as rig marker sites (labels = capture labels)."""
        return Sites(self.labels, self.faces, self.bary)

    def basis(self, rig) -> np.ndarray:
        """``A (3·n, n_controls)``: see :func:`embedding_basis`."""
        return embedding_basis(rig, self.faces, self.bary)

    def neutral(self, rig) -> np.ndarray:
        """(n, 3) rest positions on ``rig``: see :func:`embedding_neutral`."""
        return embedding_neutral(rig, self.faces, self.bary)


def _shown(items, k: int = 5) -> str:
    items = list(items)
    head = ", ".join(repr(x) for x in items[:k])
    return head + (f", ... ({len(items)} in all)" if len(items) > k else "")


def _unique_labels(labels) -> tuple[str, ...]:
    labels = tuple(str(x) for x in labels)
    dup = sorted({x for x in labels if labels.count(x) > 1})
    if dup:
        raise CaptureError(f"duplicate capture labels: {', '.join(dup)}")
    return labels


def _ignored(unknown, what: str, strict: bool) -> None:
    if not unknown:
        return
    message = f"capture markers {what} are ignored: {_shown(unknown)}"
    if strict:
        raise CaptureError(message.replace("are ignored", "(strict)"))
    warnings.warn(message, CorrespondenceWarning, stacklevel=3)


def match_labels(labels: Sequence[str], rig, *, strict: bool = False) -> Embedding:
    """Route (a): capture labels -> the rig's marker sites of the same name.

    A label matches a site exactly or, failing that, by its part after the last ``:``
    (``"Actor1:ULip_C"`` -> ``"ULip_C"``).

    Parameters
    ----------
    labels : sequence of str, length n_markers
    rig : Rig
    strict : bool
        Raise instead of warning when some labels name no site.

    Returns
    -------
    Embedding (``method="labels"``, no similarity)

    Raises
    ------
    CaptureError
        Duplicate labels, two labels naming one site, no label matching at all (the message
        shows a few labels of each side), or unknown labels when ``strict``.
    """
    labels = _unique_labels(labels)
    site_of = {name: i for i, name in enumerate(rig.sites.labels)}
    if not site_of:
        raise CaptureError("the rig has no marker sites to match labels to; use dense 'v<index>' labels "
                           "or the closest-point route (method='closest')")
    markers, sites, unknown = [], [], []
    for m, label in enumerate(labels):
        site = site_of.get(label, site_of.get(label.rsplit(":", 1)[-1]))
        if site is None:
            unknown.append(label)
        else:
            markers.append(m)
            sites.append(site)
    if not markers:
        raise CaptureError(f"no capture label matches a marker site of the rig: capture labels "
                           f"{_shown(labels)}; rig sites {_shown(rig.sites.labels)}")
    sites = np.asarray(sites)
    if len(np.unique(sites)) != len(sites):
        clash = [rig.sites.labels[s] for s in np.unique(sites) if (sites == s).sum() > 1][0]
        both = [labels[m] for m, s in zip(markers, sites) if rig.sites.labels[s] == clash]
        raise CaptureError(f"capture labels {' and '.join(map(repr, both))} both name rig site {clash!r}")
    _ignored(unknown, "without a rig site", strict)
    return Embedding(np.asarray(markers, dtype=np.int64), tuple(labels[m] for m in markers),
                     rig.sites.faces[sites], rig.sites.bary[sites], "labels")


def match_vertices(labels: Sequence[str], rig, *, strict: bool = False) -> Embedding:
    """Route (b): dense tracks, label ``v<index>`` = rig vertex ``index``.

    Each vertex is embedded on the first face that uses it with a one-hot barycentric weight,
    so :func:`embedding_basis` samples exactly that vertex's deltas.

    Parameters
    ----------
    labels : sequence of str, length n_markers
    rig : Rig
    strict : bool
        Raise instead of warning when some labels are not ``v<index>``.

    Returns
    -------
    Embedding (``method="vertices"``, no similarity)

    Raises
    ------
    CaptureError
        Duplicate labels or vertices (``v7`` and ``v007``), an index outside the rig, a vertex
        no face uses, no ``v<index>`` label at all, or other labels when ``strict``.
    """
    labels = _unique_labels(labels)
    parsed = [(m, _VERTEX_LABEL.fullmatch(label)) for m, label in enumerate(labels)]
    markers = np.asarray([m for m, hit in parsed if hit], dtype=np.int64)
    if not len(markers):
        raise CaptureError(f"no capture label is a vertex label 'v<index>': capture labels {_shown(labels)}")
    verts = np.asarray([int(hit.group(1)) for _, hit in parsed if hit], dtype=np.int64)
    out = verts >= rig.n_verts
    if out.any():
        bad = labels[markers[np.argmax(out)]]
        raise CaptureError(f"label {bad!r} names vertex {verts[np.argmax(out)]} but the rig has "
                           f"{rig.n_verts} vertices (v0 .. v{rig.n_verts - 1})")
    if len(np.unique(verts)) != len(verts):
        v = next(v for v in verts if (verts == v).sum() > 1)
        raise CaptureError(f"capture labels {' and '.join(repr(labels[m]) for m in markers[verts == v])} "
                           f"both name vertex {v}")
    _ignored([label for label, (_, hit) in zip(labels, parsed) if not hit],
             "whose labels are not 'v<index>'", strict)
    corners = rig.F.shape[1]
    flat = rig.F.reshape(-1)
    order = np.argsort(flat, kind="stable")
    first = np.full(rig.n_verts, -1, dtype=np.int64)
    head = np.unique(flat[order], return_index=True)
    first[head[0]] = order[head[1]]
    pos = first[verts]
    if (pos < 0).any():
        k = int(np.argmax(pos < 0))
        raise CaptureError(f"label {labels[markers[k]]!r}: vertex {verts[k]} is on no face of the rig, so it "
                           f"cannot be embedded")
    bary = np.zeros((len(verts), corners))
    bary[np.arange(len(verts)), pos % corners] = 1.0
    return Embedding(markers, tuple(labels[m] for m in markers), pos // corners, bary, "vertices")


# -- closest point on another topology ----------------------------------------------------------
class _Surface:
    """The rig's neutral (or a region of it) as triangles, with a libigl AABB tree built once."""

    def __init__(self, rig, region=None):
        T = triangulate(rig.F)
        per = rig.F.shape[1] - 2
        face = np.arange(len(T)) // per
        fan = np.arange(len(T)) % per + 1  # triangle r of face f is corners [0, fan, fan + 1]
        if region is not None:
            idx = rig.region(region) if isinstance(region, str) else np.asarray(region, dtype=np.int64)
            if idx.ndim != 1 or (len(idx) and (idx.min() < 0 or idx.max() >= rig.n_verts)):
                raise RigError(f"region must be a region name or vertex indices in [0, {rig.n_verts})")
            inside = np.zeros(rig.n_verts, dtype=bool)
            inside[idx] = True
            keep = inside[T].all(axis=1)
            if not keep.any():
                raise RigError("the region contains no whole face of the rig")
            T, face, fan = T[keep], face[keep], fan[keep]
        self.V, self.T, self.face, self.fan = rig.V, np.ascontiguousarray(T), face, fan
        self.corners = rig.F.shape[1]
        N = np.cross(self.V[T[:, 1]] - self.V[T[:, 0]], self.V[T[:, 2]] - self.V[T[:, 0]])
        length = np.linalg.norm(N, axis=1, keepdims=True)
        self.normals = np.divide(N, length, out=np.zeros_like(N), where=length > 0)
        self.tree = igl.AABB()
        self.tree.init(self.V, self.T)

    def closest(self, X: np.ndarray):
        """Distances (n,), triangle indices (n,) and closest points (n, 3)."""
        sqd, tri, C = self.tree.squared_distance(self.V, self.T, np.ascontiguousarray(X, dtype=np.float64))
        return np.sqrt(np.maximum(sqd, 0.0)), tri, C

    def embed(self, X: np.ndarray):
        """Faces (n,), barycentric weights (n, corners) and distances (n,) of X's closest points."""
        d, tri, C = self.closest(X)
        a, b, c = (self.V[self.T[tri, k]] for k in range(3))
        L = igl.barycentric_coordinates(C, a, b, c)
        bad = ~np.isfinite(L).all(axis=1)  # a degenerate triangle: take its nearest corner
        if bad.any():
            near = np.argmin(np.stack([np.linalg.norm(C[bad] - q[bad], axis=1) for q in (a, b, c)]), axis=0)
            L[bad] = np.eye(3)[near]
        L = np.clip(L, 0.0, None)
        L /= L.sum(axis=1, keepdims=True)
        rows = np.arange(len(X))
        bary = np.zeros((len(X), self.corners))
        bary[rows, 0] = L[:, 0]
        bary[rows, self.fan[tri]] = L[:, 1]
        bary[rows, self.fan[tri] + 1] = L[:, 2]
        return self.face[tri], bary, d


def _candidate_rotations(Ep: np.ndarray, Es: np.ndarray) -> np.ndarray:
    """(168, 3, 3) proper rotations ``Es G T Epᵀ`` taking the points' principal axes to the rig's.

    Principal axes fix the orientation only up to the order and signs of the axes (``G``: the
    24 proper signed permutations), and not at all within a plane of near-equal variances (a
    head is nearly as wide as it is deep), so each choice is also twisted by 30° and 60°
    about each axis (``T``): every orientation lies within about 30° of a candidate.
    """
    want = np.sign(np.linalg.det(Es) * np.linalg.det(Ep))
    G = []
    for perm in permutations(range(3)):
        for signs in product((1.0, -1.0), repeat=3):
            g = np.zeros((3, 3))
            g[np.arange(3), perm] = signs
            if np.sign(np.linalg.det(g)) == want:
                G.append(g)
    twists = [np.eye(3)]
    for axis in range(3):
        for angle in np.radians([30.0, 60.0]):
            c, s = np.cos(angle), np.sin(angle)
            i, j = [k for k in range(3) if k != axis]
            T = np.eye(3)
            T[i, i], T[i, j], T[j, i], T[j, j] = c, -s, s, c
            twists.append(T)
    return np.einsum("ab,gbc,tcd,ed->gtae", Es, np.stack(G), np.stack(twists), Ep).reshape(-1, 3, 3)


def _pca(X: np.ndarray):
    centre = X.mean(axis=0)
    lam, E = np.linalg.eigh(np.cov((X - centre).T))
    return centre, E[:, ::-1], float(lam.sum())


def _trimmed(d: np.ndarray, trim: float) -> np.ndarray:
    """(..., n) bool: the distances within the ``1 - trim`` quantile of their row."""
    if trim <= 0:
        return np.ones(d.shape, dtype=bool)
    return d <= np.quantile(d, 1.0 - trim, axis=-1, keepdims=True)


def _rigid_icp_batch(sub, tree, S, R, t, trim, n_iter, reach):
    """Rigid ICP of ``sub (m, 3)`` against samples ``S`` from every start ``R, t`` at once.

    Points farther than ``reach`` from every sample are left unmatched (a k-d tree search far
    from its data is slow, and a pair that long only says the start is wrong); they count
    ``reach`` in the cost.
    """
    def match(R, t):
        X = sub @ R.transpose(0, 2, 1) + t[:, None]
        d, j = tree.query(X.reshape(-1, 3), distance_upper_bound=reach)
        d, j = d.reshape(len(R), -1), j.reshape(len(R), -1)
        hit = np.isfinite(d)
        return np.where(hit, d, reach), np.where(hit, j, 0), hit

    for _ in range(n_iter):
        d, j, hit = match(R, t)
        R, t = rigid_transform(sub, S[j], (_trimmed(d, trim) & hit) * 1.0)
        lost = np.isnan(R[:, 0, 0])
        R[lost], t[lost] = np.eye(3), 0.0
    d = match(R, t)[0]
    cost = np.where(_trimmed(d, trim), d ** 2, 0.0).sum(axis=1)
    return R, t, np.where(np.isnan(cost), np.inf, cost)


def _initial_alignment(P: np.ndarray, surface: _Surface, *, trim: float, n_samples: int, seed: int) -> Similarity:
    """Centroid + principal axes + RMS size, then rigid ICP against surface samples from 168
    orientations (4 iterations on 60 points), the best 8 refined (25 iterations, 400 points)."""
    S = igl.random_points_on_mesh(n_samples, surface.V, surface.T, seed)[2]
    tree = cKDTree(S)
    cp, Ep, vp = _pca(P)
    cs, Es, vs = _pca(S)
    s0 = np.sqrt(vs / vp)

    def subset(m):
        return s0 * P[np.unique(np.linspace(0, len(P) - 1, min(len(P), m)).round().astype(np.int64))]

    R = _candidate_rotations(Ep, Es)
    t = cs - (s0 * cp) @ R.transpose(0, 2, 1)
    reach = 0.15 * np.sqrt(vs)
    R, t, cost = _rigid_icp_batch(subset(60), tree, S, R, t, trim, 4, reach)
    best = np.argsort(cost)[:8]
    R, t, cost = _rigid_icp_batch(subset(400), tree, S, R[best], t[best], trim, 25, reach)
    k = int(np.argmin(cost))
    return Similarity(float(s0), R[k], t[k])


def _rotvec(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``w`` (Rodrigues)."""
    theta = np.linalg.norm(w)
    if theta < 1e-15:
        return np.eye(3)
    k = w / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * (K @ K)


def _icp(P, surface: _Surface, sim: Similarity, anchors, *, trim: float, max_iter: int, tol: float):
    """Point-to-plane similarity ICP against the exact surface (Gauss–Newton), trimmed.

    Point-to-point ICP crawls along a head's near-symmetries (hundreds of iterations for a
    few degrees); minimizing the distance to each closest point's tangent plane converges in
    a handful. Anchors enter as point-to-point terms weighing, together, as much as all the
    surface pairs, so a partial capture neither slides nor shrinks along the surface.
    """
    spread = np.sqrt(((P - P.mean(axis=0)) ** 2).sum(axis=1).mean())
    for _ in range(max_iter):
        X = sim.apply(P)
        d, tri, C = surface.closest(X)
        keep = _trimmed(d, trim)
        n = surface.normals[tri[keep]]
        centre = X[keep].mean(axis=0)
        xc = X[keep] - centre
        # x' = x + ω × (x − c) + δt + δs (x − c): rows (xc × n, n, xc · n) for (ω, δt, δs)
        J = np.column_stack([np.cross(xc, n), n, (xc * n).sum(axis=1)])
        r = ((X[keep] - C[keep]) * n).sum(axis=1)
        JtJ, Jtr = J.T @ J, J.T @ r
        if anchors is not None:
            a_idx, a_pts = anchors
            w = keep.sum() / len(a_idx)
            ac = X[a_idx] - centre
            Ja = np.zeros((len(a_idx), 3, 7))
            Ja[:, :, :3] = np.einsum("ijk,nk->nij", _LEVI_CIVITA, ac)  # (ε a) ω = ω × a
            Ja[:, :, 3:6] = np.eye(3)
            Ja[:, :, 6] = ac
            Ja = Ja.reshape(-1, 7)
            JtJ = JtJ + w * Ja.T @ Ja
            Jtr = Jtr + w * Ja.T @ (X[a_idx] - a_pts).reshape(-1)
        step = -np.linalg.lstsq(JtJ, Jtr, rcond=None)[0]
        dR = _rotvec(step[:3])
        k = 1.0 + step[6]
        sim = Similarity(sim.s * k, dR @ sim.R, k * (dR @ (sim.t - centre)) + centre + step[3:6])
        if np.abs(sim.apply(P) - X).max() <= tol * sim.s * spread:
            break
    return sim


_LEVI_CIVITA = np.zeros((3, 3, 3))
_LEVI_CIVITA[0, 1, 2] = _LEVI_CIVITA[1, 2, 0] = _LEVI_CIVITA[2, 0, 1] = 1.0
_LEVI_CIVITA[0, 2, 1] = _LEVI_CIVITA[2, 1, 0] = _LEVI_CIVITA[1, 0, 2] = -1.0


def closest_point(points, rig, *, anchors=None, region=None, trim: float = 0.1, max_iter: int = 50,
                  tol: float = 1e-7, n_samples: int = 20000, seed: int = 0) -> Embedding:
    """Route (c): embed points of another topology at their closest point on the rig's neutral.

    1. Initial similarity: Umeyama (with scale) from ``anchors`` when given; else centroid,
       principal axes and RMS size, refined by rigid ICP against ``n_samples`` random surface
       points (libigl) from 168 orientations (the axis choices, twisted in 30° steps),
       keeping the best.
    2. Point-to-plane similarity ICP (Gauss–Newton) against the exact surface (libigl AABB
       closest points, face normals), dropping the ``trim`` fraction of farthest pairs each
       iteration (partial overlap, outliers), plus the anchors, until no point moves by more
       than ``tol`` of the cloud's size.
    3. Each mapped point's closest surface point becomes a site: its face (of ``rig.F``; quads
       are split as :func:`crossmap.core.rig.triangulate` does) and barycentric weights
       (``igl.barycentric_coordinates``).

    Parameters
    ----------
    points : (n, 3) float
        The capture's neutral, finite, in the rig's units.
    rig : Rig
    anchors : tuple of ((m,) int, (m, 3) float), optional
        Indices into ``points`` and their known positions in the rig's space (landmarks).
        Needed when the points cover only part of the face and ``region`` cannot say which.
    region : str or (k,) int, optional
        Rig region (name or vertex indices) the points cover; only its whole faces are used.
    trim : float in [0, 0.5)
    max_iter : int
    tol : float
    n_samples : int
        Surface samples for the initial alignment.
    seed : int
        Seed of those samples.

    Returns
    -------
    Embedding
        ``method="closest"``, ``markers = arange(n)``, ``similarity`` mapping ``points`` into
        the rig's space, ``residual`` the distance of each mapped point to the surface.

    Warns
    -----
    CorrespondenceWarning
        When ICP changed the initial scale by more than 2x (points that match nothing shrink
        onto a spot), or the median distance to the surface exceeds 0.5% of the rig's
        diagonal: the alignment probably failed (pass ``anchors`` or ``region``).
    """
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 3:
        raise CaptureError(f"points must be (n, 3) with n >= 3, got {P.shape}")
    if not np.isfinite(P).all():
        raise CaptureError("points must be finite (drop the markers missing from the neutral)")
    if not 0 <= trim < 0.5:
        raise CaptureError(f"trim must be in [0, 0.5), got {trim}")
    surface = _Surface(rig, region)
    if anchors is not None:
        a_idx = np.asarray(anchors[0], dtype=np.int64).reshape(-1)
        a_pts = np.asarray(anchors[1], dtype=np.float64).reshape(-1, 3)
        if len(a_idx) != len(a_pts) or (len(a_idx) and (a_idx.min() < 0 or a_idx.max() >= len(P))):
            raise CaptureError(f"anchors must pair indices into the {len(P)} points with as many "
                               f"(m, 3) positions; got {len(a_idx)} indices, {len(a_pts)} positions")
        sim = similarity_transform(P[a_idx], a_pts)
        anchors = (a_idx, a_pts)
    else:
        sim = _initial_alignment(P, surface, trim=trim, n_samples=n_samples, seed=seed)
    s_initial = sim.s
    sim = _icp(P, surface, sim, anchors, trim=trim, max_iter=max_iter, tol=tol)
    faces, bary, dist = surface.embed(sim.apply(P))
    if not 0.5 <= sim.s / s_initial <= 2.0:
        # ICP with a free scale can shrink points that match nothing onto one spot of the surface
        warnings.warn(f"closest-point alignment changed the scale from {s_initial:.3g} to {sim.s:.3g}: the "
                      f"points probably do not match this rig's surface", CorrespondenceWarning, stacklevel=2)
    elif np.median(dist) > 0.005 * rig.diagonal:
        warnings.warn(f"closest-point alignment looks poor: median distance to the rig's surface is "
                      f"{np.median(dist):.3g} {rig.units} ({100 * np.median(dist) / rig.diagonal:.1f}% of "
                      f"its size); give anchors (landmarks) or the region the points cover",
                      CorrespondenceWarning, stacklevel=2)
    return Embedding(np.arange(len(P), dtype=np.int64), tuple(str(i) for i in range(len(P))), faces, bary,
                     "closest", sim, dist)


# -- units, the top-level entry and displacement transfer ----------------------------------------
def _spread(X: np.ndarray) -> float:
    return float(np.sqrt(((X - X.mean(axis=0)) ** 2).sum(axis=1).mean()))


def check_units(points, rig_points, units: str, rig_units: str, *, what: str = "the capture's neutral") -> float:
    """Check that corresponding point sets have about the same size; return the ratio.

    Parameters
    ----------
    points : (n, 3) float
        Capture points already converted to the rig's units (rows with NaN are ignored).
    rig_points : (n, 3) float
        Their corresponding rig points.
    units, rig_units : str
        The capture's (header) units and the rig's, for the message.

    Returns
    -------
    float : spread(points) / spread(rig_points), the RMS distances to the centroid.

    Raises
    ------
    CaptureError
        The ratio is beyond ``UNIT_TOLERANCE`` either way. The message gives both sizes in
        both units and the capture unit that would fit.
    """
    P, Q = np.asarray(points, dtype=np.float64), np.asarray(rig_points, dtype=np.float64)
    ok = np.isfinite(P).all(axis=1) & np.isfinite(Q).all(axis=1)
    if ok.sum() < 2:
        raise CaptureError(f"{what} has {int(ok.sum())} usable corresponding points; the size check needs 2")
    sp, sq = _spread(P[ok]), _spread(Q[ok])
    if sq <= 0:
        raise CaptureError(f"the {int(ok.sum())} corresponding rig points coincide; cannot compare sizes")
    ratio = sp / sq
    if 1 / UNIT_TOLERANCE <= ratio <= UNIT_TOLERANCE:
        return ratio
    fits = min(UNIT_SCALE, key=lambda u: abs(np.log(ratio * UNIT_SCALE[u] / UNIT_SCALE[units])))
    factor = ratio if ratio > 1 else 1 / ratio
    hint = (f"; its points look like {fits!r}" if fits != units and
            1 / UNIT_TOLERANCE <= ratio * UNIT_SCALE[fits] / UNIT_SCALE[units] <= UNIT_TOLERANCE else "")
    size = f"{float(convert_units(sp, rig_units, units)):.4g} {units}"
    if units != rig_units:
        size += f" = {sp:.4g} {rig_units}"
    times = f"{factor:,.0f}x" if factor >= 10 else f"{factor:.2g}x"
    raise CaptureError(f"{what} spreads {size}, but the rig points it corresponds to spread {sq:.4g} "
                       f"{rig_units}: {times} too {'large' if ratio > 1 else 'small'} for the header's "
                       f"units ({units!r}){hint}")


def _neutral_of(capture, neutral) -> np.ndarray:
    X = capture.points
    if neutral is None:
        return X[int(np.argmax(capture.visible.sum(axis=1)))]
    if np.ndim(neutral) == 0:
        if not isinstance(neutral, (int, np.integer)) or not 0 <= neutral < capture.n_frames:
            raise CaptureError(f"neutral frame must be an integer in [0, {capture.n_frames}), got {neutral!r}")
        return X[int(neutral)]
    N = np.asarray(neutral, dtype=np.float64)
    if N.shape != (capture.n_markers, 3):
        raise CaptureError(f"neutral positions must be ({capture.n_markers}, 3), got {N.shape}")
    return N


def _anchors_from(labels, seen, landmarks, rig):
    """Anchors for the closest-point route, as positions within ``seen`` and rig points.

    From ``landmarks`` (capture label or marker index -> rig vertex) and from labels that
    name rig sites.
    """
    where = {int(m): k for k, m in enumerate(seen)}
    site_of = {name: i for i, name in enumerate(rig.sites.labels)}
    idx, pts = [], []
    for m, k in where.items():
        if labels[m] in site_of:
            idx.append(k)
            pts.append(rig.site_neutral()[site_of[labels[m]]])
    for key, vertex in (landmarks or {}).items():
        m = labels.index(key) if isinstance(key, str) and key in labels else key
        if not isinstance(m, (int, np.integer)) or not 0 <= m < len(labels):
            raise CaptureError(f"landmark {key!r} is neither a capture label nor a marker index")
        if not isinstance(vertex, (int, np.integer)) or not 0 <= vertex < rig.n_verts:
            raise CaptureError(f"landmark {key!r} names vertex {vertex!r}; the rig has vertices 0 .. {rig.n_verts - 1}")
        if int(m) not in where:
            raise CaptureError(f"landmark {key!r} (marker {labels[m]!r}) is missing from the neutral")
        idx.append(where[int(m)])
        pts.append(rig.V[int(vertex)])
    return (np.asarray(idx, dtype=np.int64), np.asarray(pts).reshape(-1, 3)) if idx else None


def correspond(capture, rig, *, method: str = "auto", neutral=None, strict: bool = False,
               landmarks: Mapping | None = None, region=None) -> Embedding:
    """Put a capture's markers in correspondence with a rig, with similarity and unit check.

    Parameters
    ----------
    capture : Capture
    rig : Rig
    method : {"auto", "labels", "vertices", "closest"}
        ``auto``: ``vertices`` when every label is ``v<index>``, ``labels`` when some label
        names a rig site, else ``closest``.
    neutral : int, (n_markers, 3) float or None
        The neutral frame, or neutral positions (e.g. the stabilized neutral frame, so that
        the similarity relates stabilized capture space to rig space). Default: the first
        frame with the most visible markers.
    strict : bool
        Unknown labels raise instead of warning (``labels``, ``vertices``).
    landmarks : mapping, optional
        ``closest`` only: capture label (or marker index) -> rig vertex index, anchoring the
        alignment; labels that name rig sites anchor it too.
    region : str or (k,) int, optional
        ``closest`` only: the rig region the capture covers.

    Returns
    -------
    Embedding
        With ``similarity`` (capture coordinates in capture units -> rig space, Umeyama with
        scale on the neutral's visible matched markers), ``residual`` (rig units) and
        ``unit_factor``.

    Raises
    ------
    CaptureError
        Label problems (see the matchers), a bad neutral, too few visible markers in the
        neutral for a similarity, or a size mismatch beyond ``UNIT_TOLERANCE`` (unit check).

    Warns
    -----
    CorrespondenceWarning
        Ignored markers (unknown labels; ``closest``: markers missing from the neutral).
    """
    methods = ("auto", "labels", "vertices", "closest")
    if method not in methods:
        raise CaptureError(f"method must be one of {', '.join(methods)}, got {method!r}")
    labels = capture.labels
    if method == "auto":
        site_names = set(rig.sites.labels)
        if all(_VERTEX_LABEL.fullmatch(label) for label in labels):
            method = "vertices"
        elif any(label in site_names or label.rsplit(":", 1)[-1] in site_names for label in labels):
            method = "labels"
        else:
            method = "closest"
    u = convert_units(1.0, capture.units, rig.units)
    N = _neutral_of(capture, neutral) * u
    if method == "closest":
        seen = np.flatnonzero(np.isfinite(N).all(axis=1))
        _ignored([labels[m] for m in np.flatnonzero(~np.isfinite(N).all(axis=1))],
                 "missing from the neutral (closest-point route)", strict=False)
        if len(seen) < 3:
            raise CaptureError(f"the neutral shows {len(seen)} markers; the closest-point route needs 3")
        anchors = _anchors_from(labels, seen, landmarks, rig)
        emb = closest_point(N[seen], rig, anchors=anchors, region=region)
        emb = replace(emb, markers=seen, labels=tuple(labels[m] for m in seen))
        check_units(N[seen], emb.neutral(rig), capture.units, rig.units)
        sim = emb.similarity
        return replace(emb, similarity=Similarity(sim.s * u, sim.R, sim.t), unit_factor=u)
    emb = match_labels(labels, rig, strict=strict) if method == "labels" else match_vertices(labels, rig, strict=strict)
    P, Q = N[emb.markers], emb.neutral(rig)
    check_units(P, Q, capture.units, rig.units)
    visible = np.isfinite(P).all(axis=1)
    if visible.sum() < 3:
        raise CaptureError(f"the neutral shows {int(visible.sum())} of the {len(emb)} matched markers; "
                           f"a similarity to the rig needs 3")
    sim = similarity_transform(P, Q)
    residual = np.linalg.norm(sim.apply(P) - Q, axis=1)
    return replace(emb, similarity=Similarity(sim.s * u, sim.R, sim.t), residual=residual, unit_factor=u)


def region_scales(P, Q, similarity: Similarity, groups: Mapping[str, Sequence[int]]) -> np.ndarray:
    """Per-point scale: each group's own best scale under the similarity's rotation.

    For group ``g`` (centred on its centroids), ``s_g = Σ ⟨R p̃, q̃⟩ / Σ ‖p̃‖²``: an actor
    whose mouth is wider than the character's, relative to their heads, gets a mouth scale of
    its own. Points in no group keep ``similarity.s``.

    Parameters
    ----------
    P : (n, 3) float
        Capture neutral points, in the coordinates ``similarity`` maps from.
    Q : (n, 3) float
        Their corresponding rig points.
    similarity : Similarity
    groups : mapping name -> indices into the n points
        Each with at least 2 finite points.

    Returns
    -------
    (n,) float64
    """
    P, Q = np.asarray(P, dtype=np.float64), np.asarray(Q, dtype=np.float64)
    scales = np.full(len(P), similarity.s)
    for name, idx in groups.items():
        idx = np.asarray(idx, dtype=np.int64)
        ok = idx[np.isfinite(P[idx]).all(axis=1) & np.isfinite(Q[idx]).all(axis=1)]
        if len(ok) < 2:
            raise CaptureError(f"region {name!r} has {len(ok)} finite points; a scale needs 2")
        p = (P[ok] - P[ok].mean(axis=0)) @ similarity.R.T
        q = Q[ok] - Q[ok].mean(axis=0)
        scales[idx] = (p * q).sum() / (p * p).sum()
    return scales


def transfer_displacements(D, similarity: Similarity, scales=None) -> np.ndarray:
    """Map capture displacements into the rig's space: ``s_i R d_i``.

    Parameters
    ----------
    D : (..., n, 3) float
        Displacements from the neutral (stabilized), in the capture's coordinates and units.
    similarity : Similarity
        Capture -> rig (e.g. ``Embedding.similarity``).
    scales : (n,) float, optional
        Per-point scales (:func:`region_scales`); default ``similarity.s`` for all.

    Returns
    -------
    (..., n, 3) float64, in the rig's units and axes.
    """
    D = np.asarray(D, dtype=np.float64)
    rotated = D @ similarity.R.T
    if scales is None:
        return similarity.s * rotated
    scales = np.asarray(scales, dtype=np.float64)
    if scales.shape != D.shape[-2:-1]:
        raise CaptureError(f"scales must be ({D.shape[-2]},), got {scales.shape}")
    return scales[:, None] * rotated
