"""Proposing key faces: representative lip shapes of a capture, for an artist to sculpt.

The key-face route needs the actor to perform each of the character's key faces. When a
character is still being designed, the shapes worth sculpting are the ones the actor actually
makes: :func:`propose_keys` clusters the capture's stabilized frames (k-means, scikit-learn) and
proposes, per cluster, the frame nearest its centre. The result is a key-face file whose
"controls" are named ``key0``, ``key1``, ... in time order; the artist sculpts a shape for each,
renames the entries to the character's control names (and may widen each frame into a
``[first, last]`` hold), and the file then drives ``crossmap retarget --keys``.
"""

from __future__ import annotations

import warnings

import numpy as np
from sklearn.cluster import KMeans

from crossmap.core.capture import Capture, fullest_frame
from crossmap.headframe.take import stabilize_take
from crossmap.errors import CaptureError, CrossmapError
from crossmap.io.keys import KeyFaces

__all__ = ["propose_keys"]


def propose_keys(capture: Capture, rigid, count: int, *, neutral_frame: int | None = None, seed: int = 0,
                 capture_name: str | None = None) -> KeyFaces:
    """``count`` representative frames of ``capture`` as a key-face file (``key0`` ...).

    Parameters
    ----------
    capture : Capture
    rigid : (n_rigid,) int
        Capture columns of the head-rigid markers (:func:`crossmap.markers.correspond.head_rigid_labels`).
    count : int >= 1
        Key faces to propose.
    neutral_frame : int, optional
        The neutral face; default the first frame with the most visible markers.
    seed : int
        k-means initialization (the proposals are deterministic for a seed).
    capture_name : str, optional
        Recorded as the file's ``capture``.

    Returns
    -------
    KeyFaces
        ``neutral`` the neutral frame; ``controls`` ``key<i>`` -> the frame nearest the centre of
        the i-th cluster (clusters in the order of those frames). The cluster nearest the
        neutral face is left out: the neutral already shows it.

    Raises
    ------
    CrossmapError
        A bad ``count``, or fewer frames with every marker visible than clusters.
    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise CrossmapError(f"count must be a whole number >= 1, got {count!r}")
    X = capture.points
    if neutral_frame is None:
        neutral_frame = fullest_frame(X)
    elif not (isinstance(neutral_frame, (int, np.integer)) and 0 <= neutral_frame < capture.n_frames):
        raise CaptureError(f"neutral frame must be in [0, {capture.n_frames}), got {neutral_frame!r}")
    rigid = np.asarray(rigid, dtype=np.int64)
    stab = stabilize_take(X, rigid, frame=int(neutral_frame))
    moving = np.setdiff1d(np.arange(capture.n_markers), rigid)
    D = stab.X[:, moving] - stab.X[neutral_frame, moving]
    rows = np.flatnonzero(np.isfinite(D).all(axis=(1, 2)))
    if len(rows) < count + 1:
        raise CaptureError(f"{len(rows)} frames show every marker (and the neutral frame {neutral_frame} "
                           f"must too); {count} proposals need at least {count + 1}")
    features = D[rows].reshape(len(rows), -1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # sklearn: fewer distinct frames than clusters
        km = KMeans(n_clusters=count + 1, n_init=10, random_state=seed).fit(features)
    rest = int(np.argmin(np.linalg.norm(km.cluster_centers_, axis=1)))
    picks = []
    for c in range(count + 1):
        if c == rest:
            continue
        members = np.flatnonzero(km.labels_ == c)
        if not len(members):
            continue
        near = members[np.argmin(np.linalg.norm(features[members] - km.cluster_centers_[c], axis=1))]
        picks.append(int(rows[near]))
    picks.sort()
    return KeyFaces((int(neutral_frame), int(neutral_frame)), {f"key{i}": (f, f) for i, f in enumerate(picks)},
                    capture=capture_name, fps=capture.fps)
