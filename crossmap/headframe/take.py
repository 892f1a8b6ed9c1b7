"""A whole take in one fixed head frame: the stabilized positions every route starts from.

:func:`stabilize_take` runs :func:`crossmap.headframe.stabilize.stabilize` against a reference of
the head-rigid markers. Without a given reference it runs twice: the first pass against one
frame, whose rigid markers carry that frame's noise, gives every frame in one head frame; their
per-marker medians over the take are the reference of the second pass, so the head frame no
longer depends on one frame's noise. The head poses are then smoothed over time
(:func:`crossmap.maths.poses.smooth_poses`), because a pose fitted to a few noisy markers per
frame is much noisier than the head's motion.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from crossmap.headframe.stabilize import StabilizeDiagnostics, stabilize
from crossmap.maths.poses import HeadPoses, smooth_poses

__all__ = ["Stabilized", "stabilize_take"]


@dataclass(frozen=True, eq=False)
class Stabilized:
    """A take in a fixed head frame.

    Attributes
    ----------
    X : (n_frames, n_markers, 3) float64
        Stabilized positions, NaN where unseen.
    poses : HeadPoses
        The (smoothed) poses that were removed: ``X_raw[f] ≈ R[f] X[f] + t[f]``.
    diagnostics : StabilizeDiagnostics
        Of the robust per-frame fit (before smoothing).
    reference : (n_markers, 3) float64
        The head frame: the positions the rigid markers were fitted to (other rows as given,
        or those of the first pass's reference frame).
    """

    X: np.ndarray
    poses: HeadPoses
    diagnostics: StabilizeDiagnostics
    reference: np.ndarray


def stabilize_take(X, rigid, *, reference=None, frame: int | None = None, smooth_head: bool = True) -> Stabilized:
    """Stabilize ``X (n_frames, n_markers, 3)`` on its head-rigid markers ``rigid``.

    Parameters
    ----------
    X : (n_frames, n_markers, 3) float
    rigid : (n_rigid,) int
        Columns of the head-rigid markers (at least 3).
    reference : (n_markers, 3) float, optional
        Positions of the head frame (its rigid rows are fitted to). Default: two passes, the
        first against ``frame``, the second against the first pass's per-marker medians.
    frame : int, optional
        The first pass's reference frame (default :func:`crossmap.headframe.stabilize.choose_reference`).
    smooth_head : bool
        Smooth the head poses over time before removing them.

    Returns
    -------
    Stabilized
    """
    X = np.asarray(X, dtype=np.float64)
    rigid = np.asarray(rigid, dtype=np.int64)
    if reference is None:
        first, _, diag = stabilize(X, frame, rigid)
        reference = first[diag.reference_frame].copy()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a marker never seen stays NaN
            reference[rigid] = np.nanmedian(first[:, rigid], axis=0)
        # the second pass warns again about the same frames
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, poses, diag = stabilize(X, reference, rigid)
    else:
        reference = np.asarray(reference, dtype=np.float64)
        _, poses, diag = stabilize(X, reference, rigid)
    if smooth_head and len(X) >= 5:
        poses = smooth_poses(poses)
    return Stabilized(poses.remove(X), poses, diag, reference)
