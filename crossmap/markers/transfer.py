"""From the actor's face to the character's: displacements mapped through the similarity of the
two neutrals, optionally with a scale of their own per region (an actor's mouth wider than the
character's, relative to their heads)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from crossmap.errors import CaptureError
from crossmap.maths.rigid import Similarity

__all__ = ["region_scales", "transfer_displacements"]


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
