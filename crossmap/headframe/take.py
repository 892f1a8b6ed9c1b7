"""From a capture to stabilized marker positions in a fixed head frame, the input of every route.

Three steps every route of :class:`crossmap.mapper.estimator.CrossMapper` shares:

1. :func:`gather`: the capture's columns in a given label order (a ``Subject:`` prefix is
   ignored, as in :func:`crossmap.markers.correspond.match_labels`), in the rig's units; labels the
   order lacks are ignored and labels the capture lacks become unseen columns, each with a
   warning.
2. :func:`stabilize_take`: rigid head stabilization (:func:`crossmap.headframe.stabilize.stabilize`)
   against a reference of the head-rigid markers. Without a given reference it runs twice: the
   first pass against one frame, whose rigid markers carry that frame's noise, gives every
   frame in one head frame; their per-marker medians over the take are the reference of the
   second pass, so the head frame no longer depends on one frame's noise. The head poses are
   then smoothed over time (:func:`crossmap.maths.smoothing.smooth_poses`), because a pose fitted
   to a few noisy markers per frame is much noisier than the head's motion.
3. The caller measures displacements from a neutral and maps them into its basis' space.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from crossmap.markers.correspond import CorrespondenceWarning, check_units, correspond
from crossmap.errors import CaptureError
from crossmap.maths.smoothing import smooth_poses
from crossmap.headframe.stabilize import HeadPoses, StabilizeDiagnostics, head_rigid_markers, stabilize
from crossmap.validation import convert_units

__all__ = ["Stabilized", "match_columns", "gather", "check_capture_units", "stabilize_take", "fullest_frame",
           "head_rigid_columns"]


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


def _shown(items, k: int = 5) -> str:
    items = list(items)
    return ", ".join(map(repr, items[:k])) + (f", ... ({len(items)} in all)" if len(items) > k else "")


def match_columns(capture_labels, labels, *, what: str = "the mapper") -> np.ndarray:
    """(n,) int64: the capture column of each of ``labels``, -1 where the capture lacks it.

    A capture label matches exactly or by its part after the last ``:``. Warns
    (:class:`CorrespondenceWarning`) about capture labels that match none of ``labels`` and
    about ``labels`` the capture lacks; raises :class:`CaptureError` when nothing matches.
    """
    labels = tuple(labels)
    where = {label: i for i, label in enumerate(labels)}
    cols = np.full(len(labels), -1, dtype=np.int64)
    unknown = []
    for c, label in enumerate(capture_labels):
        i = where.get(label, where.get(label.rsplit(":", 1)[-1]))
        if i is None:
            unknown.append(label)
        elif cols[i] >= 0:
            raise CaptureError(f"capture labels {capture_labels[cols[i]]!r} and {label!r} both name marker "
                               f"{labels[i]!r}")
        else:
            cols[i] = c
    if (cols < 0).all():
        raise CaptureError(f"no capture label matches a marker {what} knows: capture labels "
                           f"{_shown(capture_labels)}; expected {_shown(labels)}")
    if unknown:
        warnings.warn(f"capture markers {what} does not know are ignored: {_shown(unknown)}",
                      CorrespondenceWarning, stacklevel=3)
    missing = [labels[i] for i in np.flatnonzero(cols < 0)]
    if missing:
        warnings.warn(f"markers missing from the capture are treated as never seen: {_shown(missing)}",
                      CorrespondenceWarning, stacklevel=3)
    return cols


def gather(capture, labels, units: str, *, what: str = "the mapper") -> np.ndarray:
    """(n_frames, len(labels), 3) positions of ``labels`` in ``units``, NaN where unseen or missing."""
    cols = match_columns(capture.labels, labels, what=what)
    X = np.full((capture.n_frames, len(cols), 3), np.nan)
    X[:, cols >= 0] = capture.points[:, cols[cols >= 0]]
    return convert_units(X, capture.units, units)


def fullest_frame(X) -> int:
    """The first frame with the most visible markers of ``X (n_frames, n_markers, 3)``."""
    return int(np.argmax(np.isfinite(X[..., 0]).sum(axis=1)))


def check_capture_units(X, reference, units: str, rig_units: str) -> None:
    """Raise :class:`CaptureError` when a take's fullest frame (``X`` already converted to
    ``rig_units``) is 10x or 1000x off the size of the ``reference`` it will be compared with."""
    check_units(X[fullest_frame(X)], reference, units, rig_units, what="the capture")


def head_rigid_columns(capture, labels, *, rig=None, head_markers=None, method: str = "labels") -> np.ndarray:
    """Positions within ``labels`` (a subset of the capture's labels) of the head-rigid markers.

    From ``head_markers`` (labels) when given, else from ``rig``: the capture markers embedded
    (by ``method``, ``"labels"`` or ``"vertices"``) on its head-rigid region
    (:func:`crossmap.headframe.stabilize.head_rigid_markers`). Raises :class:`CaptureError` with fewer
    than three.
    """
    labels = list(labels)
    if head_markers is not None:
        names = [str(h) for h in head_markers]
        lost = [h for h in names if h not in labels]
        if lost:
            raise CaptureError(f"head markers not among the capture's markers: {', '.join(lost)}")
        rigid = np.array([labels.index(h) for h in names], dtype=np.int64)
    elif rig is None:
        raise CaptureError("stabilization needs the head-rigid markers: give a rig or their labels")
    else:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", CorrespondenceWarning)
                emb = correspond(capture, rig, method=method)
        except CaptureError as e:
            raise CaptureError(f"cannot tell the head-rigid markers from the rig ({e}); give their labels") \
                from None
        where = {label: i for i, label in enumerate(labels)}
        rigid = np.array([where[capture.labels[m]] for m in head_rigid_markers(emb, rig)
                          if capture.labels[m] in where], dtype=np.int64)
    if len(rigid) < 3:
        raise CaptureError(f"{len(rigid)} head-rigid markers found; stabilization needs 3 (give the labels "
                           "of markers that move with the skull)")
    return rigid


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
