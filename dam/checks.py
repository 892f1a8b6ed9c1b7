"""Checks shared by every lip-sync estimator: training pairs, alignments, target controls (and the
frames every estimator lays out: :func:`frame_times`, :func:`frame_phones`).

Each check raises :class:`dam.errors.DamError` naming the argument (and take) at fault, what was
found and what was expected.
"""

from __future__ import annotations

import functools
import threading
import warnings
from collections.abc import Sequence

import numpy as np

from crossmap.core.curves import Curves

from dam.phones.alignment import Alignment
from dam.errors import DamError

__all__ = ["LENGTH_TOLERANCE_FRAMES", "training_range", "clip_bounds", "as_alignment", "check_pair", "check_pairs",
           "check_controls", "frame_times", "frame_phones", "one_blas_thread", "target_ranges", "UnseenPhoneWarning",
           "warn_unseen"]

#: Curves and alignment may end this many frames apart (rounding of the last frame, a trailing
#: frame); more means they belong to different takes or one is truncated.
LENGTH_TOLERANCE_FRAMES = 2.0


class UnseenPhoneWarning(UserWarning):
    """A phone to synthesize was never seen in training; a stand-in phone is used."""


def as_alignment(alignment, what: str = "alignment") -> Alignment:
    """An :class:`Alignment`, from one or from a sequence of ``(start, end, label)``; contiguous phones."""
    if not isinstance(alignment, Alignment):
        try:
            alignment = Alignment(list(alignment))
        except DamError as e:
            raise DamError(f"{what}: {e}") from None
        except (TypeError, ValueError) as e:
            raise DamError(f"{what}: expected an Alignment or (start, end, label) triples ({e})") from None
    s, d = alignment.starts, alignment.durations
    if not (np.isfinite(s).all() and np.isfinite(d).all()):
        raise DamError(f"{what}: phone times must be finite")
    gap = np.abs(s[1:] - (s[:-1] + d[:-1]))
    if len(gap) and gap.max() > 1e-6:
        j = int(np.argmax(gap))
        raise DamError(f"{what}: phones must be contiguous, but {alignment.phones[j].label} ends at "
                       f"{s[j] + d[j]:.4f}s and {alignment.phones[j + 1].label} starts at {s[j + 1]:.4f}s "
                       f"(read_textgrid fills gaps with SIL)")
    return alignment


def check_pairs(alignments, curves_list, names: Sequence[str] | None = None) -> tuple[list[Alignment], list[Curves]]:
    """Validate training takes: as many alignments as curves, and each take as :func:`check_pair` says.

    Parameters
    ----------
    alignments : sequence of Alignment (or (start, end, label) triples)
    curves_list : sequence of crossmap.Curves
    names : control names every take must have (default: those of the first take)

    Returns
    -------
    alignments, curves : lists, the curves reordered to ``names``
    """
    alignments, curves_list = list(alignments), list(curves_list)
    if not curves_list:
        raise DamError("curves_list is empty: training needs at least one take")
    if len(curves_list) != len(alignments):
        raise DamError(f"alignments has {len(alignments)} takes but curves_list has {len(curves_list)}")
    out_a, out_c = [], []
    for i, (a, c) in enumerate(zip(alignments, curves_list)):
        a, c = check_pair(a, c, names if names is not None or not out_c else out_c[0].controls, f"take {i}")
        out_a.append(a)
        out_c.append(c)
    return out_a, out_c


def check_pair(alignment, curves, names: Sequence[str] | None, what: str) -> tuple[Alignment, Curves]:
    """One take: Curves with the controls ``names`` (any order; default its own), no infinite values
    (NaN gaps are allowed: the estimators mask them), at least two frames, and phones spanning the
    same time. Errors start with ``what`` (``"take 3"``).

    Returns the alignment and the curves reordered to ``names``.
    """
    if not isinstance(curves, Curves):
        raise DamError(f"{what}: expected crossmap.Curves, got {type(curves).__name__}")
    names = curves.controls if names is None else names
    if set(curves.controls) != set(names):
        missing, extra = sorted(set(names) - set(curves.controls)), sorted(set(curves.controls) - set(names))
        raise DamError(f"{what}: controls differ from the first take's "
                       f"(missing: {', '.join(missing) or 'none'}; extra: {', '.join(extra) or 'none'})")
    c = curves if tuple(curves.controls) == tuple(names) else curves.select(names)
    # NaN is a gap in the capture, which the estimators mask; an infinite value is a fault
    if np.isinf(c.values).any():
        bad = sorted({c.controls[k] for k in np.flatnonzero(np.isinf(c.values).any(axis=0))})
        raise DamError(f"{what}: infinite values in {', '.join(bad)}")
    if c.n_frames < 2:
        raise DamError(f"{what}: {c.n_frames} frame(s); a take needs at least 2")
    a = as_alignment(alignment, f"{what}'s alignment")
    tol = LENGTH_TOLERANCE_FRAMES / c.fps + 1e-9
    last = c.start + (c.n_frames - 1) / c.fps
    if abs(last - a.end) > tol or abs(c.start - a.phones[0].start) > tol:
        raise DamError(f"{what}: curves span {c.start:.3f}-{last:.3f}s but the alignment spans "
                       f"{a.phones[0].start:.3f}-{a.end:.3f}s (more than {LENGTH_TOLERANCE_FRAMES:g} "
                       f"frames apart at {c.fps:g} fps); are they the same take?")
    return a, c


def frame_times(alignment: Alignment, fps: float) -> np.ndarray:
    """(n_frames,) seconds: frames ``i / fps`` from 0 to the alignment's end (as the corpus samples takes)."""
    if not (np.isfinite(fps) and fps > 0):
        raise DamError(f"fps must be a positive number, got {fps!r}")
    return np.arange(int(np.floor(alignment.end * fps + 1e-9)) + 1) / fps


def frame_phones(times, starts) -> np.ndarray:
    """(n_frames,) index of the phone each frame lies in (the first / last phone beyond the ends)."""
    return np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(starts) - 1)


def target_ranges(names: Sequence[str], rig=None, ranges=None) -> np.ndarray | None:
    """(n_controls, 2) ranges to clip synthesized curves to, from a rig or ``{name: (lo, hi)}``; None = no clipping.

    Every control of the model must exist in the rig (a rig with extra controls is fine).
    """
    if rig is not None and ranges is not None:
        raise DamError("give either rig or ranges, not both")
    if rig is not None:
        missing = [n for n in names if n not in rig.controls]
        if missing:
            raise DamError(f"the model's controls are not in the rig: {', '.join(missing)} "
                           f"(rig controls: {', '.join(rig.controls)})")
        return np.array([rig.ranges[rig.controls.index(n)] for n in names], dtype=np.float64)
    if ranges is not None:
        missing = [n for n in names if n not in ranges]
        if missing:
            raise DamError(f"ranges lacks controls: {', '.join(missing)}")
        out = np.array([ranges[n] for n in names], dtype=np.float64).reshape(len(names), 2)
        if not (out[:, 0] <= out[:, 1]).all():
            raise DamError("ranges: every (lo, hi) needs lo <= hi")
        return out
    return None


def training_range(curves_list, controls: Sequence[str]) -> np.ndarray:
    """(n_controls, 2) the lowest and highest value each of ``controls`` takes in the training
    curves: what a model saw, so what its synthesis may produce (:func:`clip_bounds`)."""
    values = [np.asarray(c.values)[:, [list(c.controls).index(n) for n in controls]] for c in curves_list]
    stacked = np.vstack(values)
    return np.column_stack([np.nanmin(stacked, axis=0), np.nanmax(stacked, axis=0)])


def clip_bounds(trained: np.ndarray | None, target: np.ndarray | None) -> np.ndarray | None:
    """(n_controls, 2) the ranges synthesis clips to: inside the training range and inside the
    target's (a rig's, or given) where both are known; None when neither is (older model files
    carry no training range)."""
    if trained is None or target is None:
        return target if trained is None else np.asarray(trained, dtype=np.float64)
    lo, hi = np.maximum(trained[:, 0], target[:, 0]), np.minimum(trained[:, 1], target[:, 1])
    # disjoint ranges: the target's wins, the rig cannot show more
    disjoint = lo > hi
    return np.column_stack([np.where(disjoint, target[:, 0], lo), np.where(disjoint, target[:, 1], hi)])


def warn_unseen(unseen: dict[str, str]) -> None:
    """One warning naming every unseen phone and its stand-in."""
    if unseen:
        listing = ", ".join(f"{p} -> {q}" for p, q in sorted(unseen.items()))
        warnings.warn(f"phones never seen in training, synthesized as a stand-in of the same viseme "
                      f"class (else SIL): {listing}", UnseenPhoneWarning, stacklevel=3)


#: Whether this thread runs inside :func:`one_blas_thread` already.
_limited = threading.local()


def one_blas_thread(fit):
    """Run ``fit`` with BLAS and OpenMP on one thread: the lip-sync fits and the pipeline around
    them are many small products (matrices a few hundred wide), where threads only add contention
    on shared cores (a DAM fit measured 30x slower with two threads on a busy 2-core machine: 102 s
    against 3.4 s; the demo's training on 5 takes 53 s against 1.1 s)."""
    @functools.wraps(fit)
    def wrapper(*args, **kwargs):
        if getattr(_limited, "active", False):   # inside another: entering a limit costs milliseconds
            return fit(*args, **kwargs)
        # threadpoolctl limits only the libraries already loaded, and scipy and scikit-learn ship
        # their own besides numpy's: load them first
        import scipy.linalg  # noqa: F401
        import scipy.optimize  # noqa: F401
        import scipy.sparse.linalg  # noqa: F401
        import sklearn.linear_model  # noqa: F401
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1):
            _limited.active = True
            try:
                return fit(*args, **kwargs)
            finally:
                _limited.active = False

    return wrapper


def check_controls(estimator, names) -> None:
    """A clear error when a model's controls are not those of a target (curves or rig names)."""
    have, want = list(estimator.controls_), list(names)
    if set(have) != set(want):
        raise DamError(f"the model's controls do not match the target's: the model lacks "
                       f"{', '.join(sorted(set(want) - set(have))) or 'none'}, the target lacks "
                       f"{', '.join(sorted(set(have) - set(want))) or 'none'}")
