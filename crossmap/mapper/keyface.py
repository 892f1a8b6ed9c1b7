"""The key-face route (the paper's cross-mapping): the actor's own key poses are the basis.

A :class:`crossmap.io.keys.KeyFaces` file names the capture frames where the actor holds the
neutral and each control's key face; column ``k`` of ``A`` is the actor's stabilized key-pose
displacement (the mean over its hold), and the solve happens in the actor's space. Controls
without a key face stay at their lower bound (a warning names them).
"""

from __future__ import annotations

import warnings

import numpy as np

from crossmap.errors import CaptureError, CorrespondenceWarning, CrossmapError
from crossmap.headframe.take import stabilize_take
from crossmap.mapper.basis import Basis, actor_space
from crossmap.validation import convert_units

__all__ = ["fit_key_faces"]


def fit_key_faces(capture, keys, rig, rigid) -> Basis:
    """The key-face basis from the key-face ``capture`` and where ``keys`` holds each pose.

    Parameters
    ----------
    capture : Capture
    keys : KeyFaces
    rig : Rig
        The character (its control names and units).
    rigid : (n_rigid,) int
        Columns of the capture's head-rigid markers.
    """
    keys.check(capture.n_frames, rig.controls)
    if keys.fps is not None and abs(keys.fps - capture.fps) > 1e-6 * capture.fps:
        raise CaptureError(f"the key faces were written for {keys.fps:g} fps but the capture is at {capture.fps:g}")
    if not keys.controls:
        raise CrossmapError("the key-face file names no control")
    labels = list(capture.labels)
    X = convert_units(capture.points, capture.units, rig.units)
    n0, n1 = keys.neutral
    stab = stabilize_take(X, rigid, frame=keys.frame("neutral"), smooth_head=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a marker unseen in a whole hold
        neutral = np.nanmean(stab.X[n0:n1 + 1], axis=0)
        solved = np.array([k for k, name in enumerate(rig.controls) if name in keys.controls], dtype=np.int64)
        poses = np.stack([np.nanmean(stab.X[a:b + 1], axis=0)
                          for a, b in (keys.controls[rig.controls[k]] for k in solved)], axis=2)
    D = poses - neutral[:, :, None]                              # (n, 3, n_solved)
    keep = np.flatnonzero(np.isfinite(D).all(axis=(1, 2)))
    if len(keep) < len(labels):
        warnings.warn("markers unseen in the neutral or a key-face hold are left out: "
                      + ", ".join(labels[i] for i in np.setdiff1d(np.arange(len(labels)), keep)),
                      CorrespondenceWarning, stacklevel=3)
    unkeyed = [name for name in rig.controls if name not in keys.controls]
    if unkeyed:
        warnings.warn(f"no key face for controls {', '.join(unkeyed)}: they stay at their lower bound",
                      stacklevel=3)
    return actor_space(labels, keep, rigid, stab.reference, neutral, D[keep].reshape(3 * len(keep), -1),
                       np.zeros((len(keep), 3)), solved, "keys")
