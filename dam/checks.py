"""Checks shared by every lip-sync estimator: training pairs, alignments, target controls.

Each check raises :class:`dam.errors.DamError` naming the argument (and take) at fault, what was
found and what was expected.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Sequence

import numpy as np

from crossmap.curves import Curves

from .alignment import Alignment
from .errors import DamError

__all__ = ["LENGTH_TOLERANCE_FRAMES", "as_alignment", "check_pair", "check_pairs", "frame_times", "one_blas_thread", "target_ranges",
           "UnseenPhoneWarning", "warn_unseen"]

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


def check_pairs(curves_list, alignments, names: Sequence[str] | None = None) -> tuple[list[Curves], list[Alignment]]:
    """Validate training pairs: same count, and each pair as :func:`check_pair` says.

    Parameters
    ----------
    curves_list : sequence of crossmap.Curves
    alignments : sequence of Alignment (or (start, end, label) triples)
    names : control names every take must have (default: those of the first take)

    Returns
    -------
    curves, alignments : lists, the curves reordered to ``names``
    """
    curves_list, alignments = list(curves_list), list(alignments)
    if not curves_list:
        raise DamError("curves_list is empty: training needs at least one take")
    if len(curves_list) != len(alignments):
        raise DamError(f"curves_list has {len(curves_list)} takes but alignments has {len(alignments)}")
    out_c, out_a = [], []
    for i, (c, a) in enumerate(zip(curves_list, alignments)):
        c, a = check_pair(c, a, names if names is not None or not out_c else out_c[0].names, f"take {i}")
        out_c.append(c)
        out_a.append(a)
    return out_c, out_a


def check_pair(curves, alignment, names: Sequence[str] | None, what: str) -> tuple[Curves, Alignment]:
    """One take: Curves with the controls ``names`` (any order; default its own), no infinite values
    (NaN gaps are allowed: the estimators mask them), at least two frames, and phones spanning the same time. Errors start with ``what`` (``"take 3"``).

    Returns the curves reordered to ``names`` and the alignment.
    """
    if not isinstance(curves, Curves):
        raise DamError(f"{what}: expected crossmap.Curves, got {type(curves).__name__}")
    names = curves.names if names is None else names
    if set(curves.names) != set(names):
        missing, extra = sorted(set(names) - set(curves.names)), sorted(set(curves.names) - set(names))
        raise DamError(f"{what}: controls differ from the first take's "
                       f"(missing: {', '.join(missing) or 'none'}; extra: {', '.join(extra) or 'none'})")
    c = curves if tuple(curves.names) == tuple(names) else curves.select(names)
    # NaN is a gap in the capture, which the estimators mask; an infinite value is a fault
    if np.isinf(c.values).any():
        bad = sorted({c.names[k] for k in np.flatnonzero(np.isinf(c.values).any(axis=0))})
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
    return c, a


def frame_times(alignment: Alignment, fps: float) -> np.ndarray:
    """(n_frames,) seconds: frames ``i / fps`` from 0 to the alignment's end (as the corpus samples takes)."""
    if not (np.isfinite(fps) and fps > 0):
        raise DamError(f"fps must be a positive number, got {fps!r}")
    return np.arange(int(np.floor(alignment.end * fps + 1e-9)) + 1) / fps


def target_ranges(names: Sequence[str], rig=None, ranges=None) -> np.ndarray | None:
    """(n_controls, 2) ranges to clip synthesized curves to, from a rig or ``{name: (lo, hi)}``; None = no clipping.

    Every control of the model must exist in the rig (a rig with extra controls is fine).
    """
    if rig is not None and ranges is not None:
        raise DamError("give either rig or ranges, not both")
    if rig is not None:
        missing = [n for n in names if n not in rig.names]
        if missing:
            raise DamError(f"the model's controls are not in the rig: {', '.join(missing)} "
                           f"(rig controls: {', '.join(rig.names)})")
        return np.array([rig.ranges[rig.names.index(n)] for n in names], dtype=np.float64)
    if ranges is not None:
        missing = [n for n in names if n not in ranges]
        if missing:
            raise DamError(f"ranges lacks controls: {', '.join(missing)}")
        out = np.array([ranges[n] for n in names], dtype=np.float64).reshape(len(names), 2)
        if not (out[:, 0] <= out[:, 1]).all():
            raise DamError("ranges: every (lo, hi) needs lo <= hi")
        return out
    return None


def warn_unseen(unseen: dict[str, str]) -> None:
    """One warning naming every unseen phone and its stand-in."""
    if unseen:
        listing = ", ".join(f"{p} -> {q}" for p, q in sorted(unseen.items()))
        warnings.warn(f"phones never seen in training, synthesized as a stand-in of the same viseme "
                      f"class (else SIL): {listing}", UnseenPhoneWarning, stacklevel=3)


def one_blas_thread(fit):
    """Run ``fit`` on one BLAS thread: training's matrices are a few hundred wide, where threaded
    BLAS only adds contention (a DAM fit measured 30x slower with two threads on a busy 2-core
    machine: 102 s against 3.4 s)."""
    @functools.wraps(fit)
    def wrapper(*args, **kwargs):
        import scipy.linalg  # noqa: F401  (threadpoolctl limits only the BLAS copies already loaded,
        from threadpoolctl import threadpool_limits  # and scipy ships its own besides numpy's)

        with threadpool_limits(limits=1, user_api="blas"):
            return fit(*args, **kwargs)

    return wrapper
