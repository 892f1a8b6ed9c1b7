"""Head poses over a take: the per-frame rigid transforms, filled where unfitted and smoothed over time.

Convention: a pose ``(R, t)`` maps reference (head-frame) positions to frame positions,
``X[f, i] ≈ R[f] @ ref[i] + t[f]``; removing it gives ``R[f]ᵀ (X[f] − t[f])``.

:func:`smooth_poses` smooths a take's poses with :func:`crossmap.maths.smoothing.whittaker_smooth`:
a pose fitted to a few head-rigid markers per frame carries their noise (0.2 mm on six markers
moves the lips' stabilized positions by about 0.1 mm, in the same rigid pattern for every marker
of a frame), while the head itself moves smoothly at 60 fps.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from crossmap.errors import CaptureError
from crossmap.maths.smoothing import whittaker_smooth

__all__ = ["HeadPoses", "interpolate_poses", "smooth_poses"]


class HeadPoses(NamedTuple):
    """Per-frame head pose: ``X[f] ≈ R[f] @ ref + t[f]`` for head-rigid points.

    Attributes
    ----------
    R : (n_frames, 3, 3) float64
    t : (n_frames, 3) float64
    """

    R: np.ndarray
    t: np.ndarray

    def apply(self, X) -> np.ndarray:
        """Reference-pose points ``X (n_frames, n, 3)`` (or ``(n, 3)``) placed in each frame's pose."""
        return np.einsum("fij,f...j->f...i", self.R, np.broadcast_to(X, (len(self.R),) + np.shape(X)[-2:])) \
            + self.t[:, None]

    def remove(self, X) -> np.ndarray:
        """Frame points ``X (n_frames, n, 3)`` brought back to the reference pose: ``Rᵀ(x − t)``."""
        return np.einsum("fji,fnj->fni", self.R, np.asarray(X, dtype=np.float64) - self.t[:, None])


def interpolate_poses(R, t, valid) -> HeadPoses:
    """Fill the frames where ``valid`` is False from their neighbours.

    Rotations are interpolated by SLERP between the nearest valid frames on each side,
    translations linearly; frames before the first (after the last) valid frame hold its pose.

    Parameters
    ----------
    R : (n_frames, 3, 3) float
    t : (n_frames, 3) float
    valid : (n_frames,) bool

    Returns
    -------
    HeadPoses
    """
    R, t = np.array(R, dtype=np.float64), np.array(t, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    keys = np.flatnonzero(valid)
    if len(keys) == 0:
        raise CaptureError("no frame has a head pose to interpolate from")
    fill = np.flatnonzero(~valid)
    if len(fill) == 0:
        return HeadPoses(R, t)
    if len(keys) == 1:
        R[fill], t[fill] = R[keys[0]], t[keys[0]]
        return HeadPoses(R, t)
    at = np.clip(fill, keys[0], keys[-1]).astype(np.float64)
    R[fill] = Slerp(keys.astype(np.float64), Rotation.from_matrix(R[keys]))(at).as_matrix()
    t[fill] = np.column_stack([np.interp(fill, keys, t[keys, d]) for d in range(3)])
    return HeadPoses(R, t)


def smooth_poses(poses: HeadPoses) -> HeadPoses:
    """A take's head poses smoothed over time, the amount chosen per pose parameter by GCV.

    Rotations are smoothed as rotation vectors about their mean rotation (a take's head
    rotations span a few degrees, far from the rotation vector's wrap-around), translations
    as they are.

    Parameters
    ----------
    poses : HeadPoses
        ``R (n_frames, 3, 3)``, ``t (n_frames, 3)``.

    Returns
    -------
    HeadPoses
    """
    R = Rotation.from_matrix(poses.R)
    mean = R.mean()
    params = np.column_stack([(mean.inv() * R).as_rotvec(), poses.t])
    smoothed, _ = whittaker_smooth(params)
    return HeadPoses((mean * Rotation.from_rotvec(smoothed[:, :3])).as_matrix(), smoothed[:, 3:])
