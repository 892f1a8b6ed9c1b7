"""Another topology: capture points embedded at their closest point on the rig's neutral surface.

The capture's neutral points are aligned to the rig's neutral surface by a similarity transform
(Umeyama from anchor correspondences, or principal axes and size with a multi-start ICP when
there are none, then point-to-plane ICP with scale against the exact surface) and each point's
closest surface point (libigl) becomes its site.
"""

from __future__ import annotations

import warnings
from itertools import permutations, product

import igl
import numpy as np
from scipy.spatial import cKDTree

from crossmap.core.rig import triangulate
from crossmap.errors import CaptureError, CorrespondenceWarning, RigError
from crossmap.markers.embedding import Embedding
from crossmap.maths.rigid import Similarity, rigid_transform, similarity_transform

__all__ = ["closest_point"]


# -- closest point on another topology ----------------------------------------------------------
class _RigSurface:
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


def _initial_alignment(P: np.ndarray, surface: _RigSurface, *, trim: float, n_samples: int, seed: int) -> Similarity:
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


_LEVI_CIVITA = np.zeros((3, 3, 3))


def _icp(P, surface: _RigSurface, sim: Similarity, anchors, *, trim: float, max_iter: int, tol: float):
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
    surface = _RigSurface(rig, region)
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
