"""Blend-shape rig: neutral mesh, per-control deltas, ranges, named regions and marker sites.

A rig is linear: for control weights ``w (K,)`` the posed vertices are ``V + Σ_k w_k B_k``.
Marker sites are points embedded in the surface (a face index plus barycentric weights over that
face's corners), so a capture marker labelled ``"ULip_C"`` can be compared with the rig's site
``"ULip_C"`` at any pose without evaluating the whole mesh.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from crossmap.errors import RigError
from crossmap.validation import check_names, check_units

__all__ = ["Rig", "Sites", "triangulate", "mirror_vertices", "unmoved_vertices", "head_rigid_vertices",
           "on_head_rigid", "head_rigid_sites"]

#: Regions every authored character carries; ``lips_upper[i]`` faces ``lips_lower[i]`` and
#: ``mouth_corners`` is the (left, right) pair of corner vertices.
STANDARD_REGIONS = ("lips_upper", "lips_lower", "mouth_corners", "jaw", "head_rigid")


@dataclass(frozen=True)
class Sites:
    """Marker sites embedded in a mesh.

    Attributes
    ----------
    labels : tuple of str, length n_sites
    faces : (n_sites,) int64
        Index into the rig's ``F``.
    bary : (n_sites, F.shape[1]) float64
        Weights over the face's corners; each row sums to 1.
    """

    labels: tuple[str, ...]
    faces: np.ndarray
    bary: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "labels", tuple(str(s) for s in self.labels))
        object.__setattr__(self, "faces", np.asarray(self.faces, dtype=np.int64).reshape(-1))
        object.__setattr__(self, "bary", np.asarray(self.bary, dtype=np.float64))

    def __len__(self) -> int:
        return len(self.labels)

    @classmethod
    def empty(cls, corners: int = 3) -> "Sites":
        return cls((), np.zeros(0, np.int64), np.zeros((0, corners)))

    def to_dict(self) -> dict:
        """JSON-ready ``{label: {"face": int, "bary": [...]}}``."""
        return {
            label: {"face": int(f), "bary": [float(x) for x in b]}
            for label, f, b in zip(self.labels, self.faces, self.bary)
        }

    @classmethod
    def from_dict(cls, d: Mapping, corners: int) -> "Sites":
        if not d:
            return cls.empty(corners)
        labels = list(d)
        faces = [d[k]["face"] for k in labels]
        bary = [d[k]["bary"] for k in labels]
        return cls(tuple(labels), np.asarray(faces), np.asarray(bary, dtype=np.float64))


def triangulate(F: np.ndarray) -> np.ndarray:
    """Split polygons into triangles by a fan from each face's first corner.

    Parameters
    ----------
    F : (n_faces, c) int64, c >= 3

    Returns
    -------
    (n_faces * (c - 2), 3) int64; face ``i`` becomes rows ``i*(c-2) ... i*(c-2)+c-3``.
    """
    F = np.asarray(F, dtype=np.int64)
    c = F.shape[1]
    if c == 3:
        return F
    tris = [F[:, [0, m, m + 1]] for m in range(1, c - 1)]
    return np.stack(tris, axis=1).reshape(-1, 3)


def _regular(value, dtype, what: str) -> np.ndarray:
    """``value`` as an array of ``dtype``, or a RigError naming ``what`` (a rig file's lists may be
    ragged or hold text)."""
    try:
        return np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise RigError(f"{what} must be a regular array of numbers, got {str(value)[:60]}") from None


class Rig:
    """A linear blend-shape rig.

    Parameters
    ----------
    V : (n_verts, 3) float64
        Neutral vertex positions.
    F : (n_faces, 3 | 4) int64
        Triangles or quads.
    B : (n_shapes, n_verts, 3) float64
        Per-control deltas from the neutral.
    controls : sequence of str, length n_controls
        Control names (a rig's sliders: blend-shape target names), unique.
    ranges : (n_controls, 2) float64, optional
        ``[lo, hi]`` per control; default ``[0, 1]``.
    regions : mapping str -> (m,) int64, optional
        Named vertex subsets. ``lips_upper`` and ``lips_lower`` are paired index-for-index.
    sites : Sites, optional
        Marker sites embedded in the surface.
    units : str
        Length unit of ``V`` and ``B`` (``"mm"``, ``"cm"`` or ``"m"``).
    """

    def __init__(self, V, F, B, controls: Sequence[str], *, ranges=None, regions=None,
                 sites: Sites | None = None, units: str = "cm"):
        V = np.ascontiguousarray(V, dtype=np.float64)
        F = np.ascontiguousarray(F, dtype=np.int64)
        B = np.ascontiguousarray(B, dtype=np.float64)
        if V.ndim != 2 or V.shape[1] != 3 or len(V) == 0:
            raise RigError(f"V must be (n_verts, 3) with n_verts > 0, got {V.shape}")
        if F.ndim != 2 or F.shape[1] not in (3, 4):
            raise RigError(f"F must be (n_faces, 3) or (n_faces, 4), got {F.shape}")
        if F.size and (F.min() < 0 or F.max() >= len(V)):
            raise RigError(f"F indexes vertices outside [0, {len(V)}): range [{F.min()}, {F.max()}]")
        if B.ndim != 3 or B.shape[1:] != V.shape:
            raise RigError(f"B must be (n_shapes, {len(V)}, 3) to match V, got {B.shape}")
        controls = check_names(controls, "control names", len(B), RigError)
        for label, arr in (("V", V), ("B", B)):
            if not np.isfinite(arr).all():
                raise RigError(f"{label} contains NaN or infinite values")
        ranges = np.tile([0.0, 1.0], (len(B), 1)) if ranges is None else _regular(ranges, np.float64, "ranges")
        if ranges.shape != (len(B), 2) or not (ranges[:, 0] < ranges[:, 1]).all():
            raise RigError(f"ranges must be (n_controls, 2) with lo < hi, got shape {ranges.shape}")
        self.regions = {}
        for key, idx in (regions or {}).items():
            idx = _regular(idx, np.int64, f"region {key!r}").reshape(-1)
            if idx.size and (idx.min() < 0 or idx.max() >= len(V)):
                raise RigError(f"region {key!r} indexes vertices outside [0, {len(V)})")
            self.regions[str(key)] = idx
        if "lips_upper" in self.regions and "lips_lower" in self.regions:
            if len(self.regions["lips_upper"]) != len(self.regions["lips_lower"]):
                raise RigError("regions lips_upper and lips_lower must be paired (same length)")
        sites = Sites.empty(F.shape[1]) if sites is None else sites
        if len(sites):
            if sites.bary.shape != (len(sites), F.shape[1]):
                raise RigError(f"site bary must be (n_sites, {F.shape[1]}), got {sites.bary.shape}")
            if sites.faces.min() < 0 or sites.faces.max() >= len(F):
                raise RigError(f"site faces index outside [0, {len(F)})")
            if not np.allclose(sites.bary.sum(axis=1), 1.0, atol=1e-6):
                raise RigError("site barycentric weights must sum to 1")
            check_names(sites.labels, "marker-site labels", error=RigError)
        check_units(units, RigError)
        self.V, self.F, self.B, self.controls = V, F, B, controls
        self.ranges, self.sites, self.units = ranges, sites, units

    @property
    def names(self) -> tuple[str, ...]:
        """Alias of :attr:`controls` (the name of earlier versions)."""
        return self.controls

    # -- sizes ------------------------------------------------------------------------------
    @property
    def n_verts(self) -> int:
        return len(self.V)

    @property
    def n_controls(self) -> int:
        return len(self.B)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64: min and max corner of the neutral's bounding box."""
        return np.stack([self.V.min(axis=0), self.V.max(axis=0)])

    @property
    def diagonal(self) -> float:
        """Bounding-box diagonal of the neutral, in ``units``."""
        return float(np.linalg.norm(np.ptp(self.V, axis=0)))

    def index(self, name: str) -> int:
        """Position of control ``name`` in ``names``."""
        try:
            return self.controls.index(name)
        except ValueError:
            raise RigError(f"no control named {name!r}; controls are {', '.join(self.controls)}") from None

    def weights(self, **values: float) -> np.ndarray:
        """(n_controls,) weight vector with the named controls set, e.g. ``rig.weights(jawOpen=1)``."""
        w = np.zeros(self.n_controls)
        for name, value in values.items():
            w[self.index(name)] = value
        return w

    def weights_from(self, curves) -> np.ndarray:
        """Curves (:class:`crossmap.Curves`) as this rig's weights ``w (n_frames, n_controls)``; the
        rig's controls without a curve are 0 (rest).

        A curve whose name is not one of the rig's controls is an error naming them all: a
        mismatched rig and take is a mistake worth stopping for, not silently dropping.
        """
        unknown = [n for n in curves.controls if n not in self.controls]
        if unknown:
            raise RigError(f"curves name controls the rig lacks: {', '.join(unknown)}; "
                           f"the rig's controls: {', '.join(self.controls)}")
        w = np.zeros((curves.n_frames, self.n_controls))
        w[:, [self.index(n) for n in curves.controls]] = curves.values
        return w

    # -- evaluation -------------------------------------------------------------------------
    def _check_w(self, w) -> np.ndarray:
        w = np.asarray(w, dtype=np.float64)
        if w.shape[-1:] != (self.n_controls,) or w.ndim not in (1, 2):
            raise RigError(f"w must be ({self.n_controls},) or (n_frames, {self.n_controls}), got {w.shape}")
        return w

    def evaluate(self, w, out: np.ndarray | None = None) -> np.ndarray:
        """Posed vertices ``V + w·B``.

        Parameters
        ----------
        w : (n_controls,) or (n_frames, n_controls) float
        out : (n_verts, 3) or (n_frames, n_verts, 3) float64, optional
            Buffer to write into (may be a ``np.memmap`` for takes larger than memory).

        Returns
        -------
        (n_verts, 3) or (n_frames, n_verts, 3) float64
        """
        w = self._check_w(w)
        lead = w.shape[:-1]
        shape = lead + self.V.shape
        if out is None:
            out = np.empty(shape)
        elif out.shape != shape:
            raise RigError(f"out must have shape {shape}, got {out.shape}")
        flat = out.reshape(lead + (-1,))
        np.matmul(w, self.B.reshape(self.n_controls, -1), out=flat)
        flat += self.V.reshape(-1)
        return out

    def iter_evaluate(self, w, chunk: int = 256) -> Iterator[tuple[slice, np.ndarray]]:
        """Evaluate a long take in chunks of frames, in bounded memory.

        Yields ``(frames, verts)`` with ``verts (len(frames), n_verts, 3)``. ``verts`` is one
        buffer reused between chunks: copy it if it must outlive the iteration.
        """
        w = np.atleast_2d(self._check_w(w))
        if chunk < 1:
            raise RigError(f"chunk must be >= 1, got {chunk}")
        buf = np.empty((min(chunk, len(w)),) + self.V.shape)
        for start in range(0, len(w), chunk):
            frames = slice(start, min(start + chunk, len(w)))
            n = frames.stop - frames.start
            yield frames, self.evaluate(w[frames], out=buf[:n])

    # -- marker sites -----------------------------------------------------------------------
    def site_neutral(self) -> np.ndarray:
        """(n_sites, 3) float64: site positions on the neutral."""
        return np.einsum("sc,scd->sd", self.sites.bary, self.V[self.F[self.sites.faces]])

    def site_basis(self) -> np.ndarray:
        """(n_shapes, n_sites, 3) float64: each control's delta at the sites (weight 1)."""
        return np.einsum("sc,kscd->ksd", self.sites.bary, self.B[:, self.F[self.sites.faces]])

    def site_positions(self, w=None) -> np.ndarray:
        """Site positions at weights ``w`` without evaluating the mesh.

        Parameters
        ----------
        w : (n_controls,) or (n_frames, n_controls) float, optional (neutral if omitted)

        Returns
        -------
        (n_sites, 3) or (n_frames, n_sites, 3) float64
        """
        if w is None:
            return self.site_neutral()
        w = self._check_w(w)
        return self.site_neutral() + np.tensordot(w, self.site_basis(), axes=(-1, 0))

    # -- regions ----------------------------------------------------------------------------
    def region(self, name: str) -> np.ndarray:
        """(m,) int64 vertex indices of region ``name``."""
        try:
            return self.regions[name]
        except KeyError:
            have = ", ".join(sorted(self.regions)) or "none"
            raise RigError(f"rig has no region {name!r} (regions: {have})") from None

    def region_positions(self, name: str, w) -> np.ndarray:
        """(…, m, 3) positions of region ``name`` at weights ``w`` (only those vertices evaluated)."""
        idx = self.region(name)
        w = self._check_w(w)
        return self.V[idx] + np.tensordot(w, self.B[:, idx], axes=(-1, 0))

    def lip_aperture(self, w) -> np.ndarray:
        """Mean distance between paired ``lips_upper`` and ``lips_lower`` vertices.

        Parameters
        ----------
        w : (n_controls,) or (n_frames, n_controls)

        Returns
        -------
        float or (n_frames,) float64, in ``units``.
        """
        gap = self.region_positions("lips_upper", w) - self.region_positions("lips_lower", w)
        return np.linalg.norm(gap, axis=-1).mean(axis=-1)

    def mouth_width(self) -> float:
        """Distance between the two ``mouth_corners`` vertices on the neutral."""
        a, b = self.V[self.region("mouth_corners")[:2]]
        return float(np.linalg.norm(a - b))

    def __repr__(self) -> str:
        return (f"Rig(n_verts={self.n_verts}, n_faces={len(self.F)}, n_controls={self.n_controls}, "
                f"n_sites={len(self.sites)}, units={self.units!r})")


def mirror_vertices(V: np.ndarray, F: np.ndarray, *, tol: float | None = None) -> np.ndarray:
    """Index of each vertex's mirror image through the plane x = 0.

    Coincident vertices (the two lips along a mouth slit) are told apart by the centroid of their
    one-ring, which lies on their own side of the slit.

    Parameters
    ----------
    V : (n_verts, 3) float64
    F : (n_faces, 3 | 4) int64
    tol : float, optional
        Largest accepted mismatch; default 1e-6 of the bounding-box diagonal.

    Returns
    -------
    (n_verts,) int64, or raises :class:`RigError` when the mesh is not symmetric.
    """
    from scipy.sparse import coo_matrix
    from scipy.spatial import cKDTree

    V = np.asarray(V, np.float64)
    flip = np.array([-1.0, 1.0, 1.0])
    tol = 1e-6 * float(np.linalg.norm(np.ptp(V, axis=0))) if tol is None else tol
    dist, idx = cKDTree(V).query(V * flip, k=2)
    pick = idx[:, 0].copy()
    tied = np.flatnonzero(dist[:, 1] <= tol)
    if len(tied):
        T = triangulate(F)
        i = np.concatenate([T[:, 0], T[:, 1], T[:, 2]])
        j = np.concatenate([T[:, 1], T[:, 2], T[:, 0]])
        A = coo_matrix((np.ones(len(i)), (i, j)), shape=(len(V), len(V))).tocsr()
        A = ((A + A.T) > 0).astype(np.float64)
        ring = (A @ V) / np.asarray(A.sum(axis=1)).clip(1)
        cand = idx[tied]
        miss = np.linalg.norm(ring[cand] - (ring[tied] * flip)[:, None], axis=2)
        pick[tied] = cand[np.arange(len(tied)), miss.argmin(axis=1)]
    if dist[:, 0].max() > tol:
        worst = int(dist[:, 0].argmax())
        raise RigError(f"mesh is not mirror-symmetric in x: vertex {worst} misses its mirror "
                       f"by {dist[worst, 0]:.3g}")
    return pick.astype(np.int64)


# -- the head-rigid part of a rig: what stabilization fits the head to -------------------------
def unmoved_vertices(rig, rtol: float = 1e-6) -> np.ndarray:
    """(m,) int64 vertices that no control moves: ``max_k ‖B_k,v‖ <= rtol · rig.diagonal``."""
    moved = np.sqrt((rig.B ** 2).sum(axis=2)).max(axis=0, initial=0.0)
    return np.flatnonzero(moved <= rtol * rig.diagonal).astype(np.int64)



def head_rigid_vertices(rig, rtol: float = 1e-6) -> np.ndarray:
    """(m,) int64 head-rigid vertices: the rig's ``head_rigid`` region, else :func:`unmoved_vertices`."""
    region = rig.regions.get("head_rigid")
    if region is not None and len(region):
        return np.asarray(region, dtype=np.int64)
    return unmoved_vertices(rig, rtol)



def on_head_rigid(rig, faces, bary, rtol: float = 1e-6) -> np.ndarray:
    """(n,) bool: points embedded on ``rig`` (``faces (n,)``, ``bary (n, corners)``) whose every
    corner that carries weight is a head-rigid vertex (:func:`head_rigid_vertices`)."""
    rigid = np.zeros(rig.n_verts, dtype=bool)
    rigid[head_rigid_vertices(rig, rtol)] = True
    faces, bary = np.asarray(faces, dtype=np.int64), np.asarray(bary, dtype=np.float64)
    return (rigid[rig.F[faces]] | (np.abs(bary) <= 1e-12)).all(axis=1)



def head_rigid_sites(rig, rtol: float = 1e-6) -> np.ndarray:
    """(m,) int64 indices into ``rig.sites`` of the head-rigid marker sites.

    A site is head-rigid when all the corners of its face (those with non-zero barycentric
    weight) are head-rigid vertices (:func:`head_rigid_vertices`). On the authored characters
    these are the ``crossmap.characters.HEAD_RIGID_MARKERS`` sites.
    """
    if not len(rig.sites):
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(on_head_rigid(rig, rig.sites.faces, rig.sites.bary, rtol)).astype(np.int64)
