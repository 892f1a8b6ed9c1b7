"""The checks every reader and constructor shares: units, names, frame rates, sizes, and the
rule that an error found while reading a file names that file.
"""

from __future__ import annotations

import contextlib
import json
import os
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from crossmap.errors import CrossmapError, FileAccessError, FormatError

__all__ = ["UNITS", "check_units", "convert_units", "check_names", "check_fps", "check_curves_not_empty",
           "reading", "writing", "read_json_object", "warn_implausible_size", "ImplausibleSizeWarning",
           "shown", "check_params"]

#: metres per unit of length
UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}

#: A face, head or head-and-shoulders rig spans this much (bounding-box diagonal, metres).
PLAUSIBLE_SIZE_M = (0.03, 3.0)


class ImplausibleSizeWarning(UserWarning):
    """A rig or capture is far too small or large for a face in the units it claims."""


def check_params(estimator, error=CrossmapError) -> None:
    """scikit-learn's checks of ``estimator``'s ``_parameter_constraints`` (the ones ``fit`` runs),
    raised as ``error``: bad input of this project is one exception family the CLI reports."""
    from sklearn.utils._param_validation import InvalidParameterError

    try:
        estimator._validate_params()
    except InvalidParameterError as e:
        raise error(str(e)) from None


def shown(items, k: int = 5) -> str:
    """The first ``k`` items for a message, quoted, and how many there are in all."""
    items = list(items)
    return ", ".join(map(repr, items[:k])) + (f", ... ({len(items)} in all)" if len(items) > k else "")


def check_units(units, error=CrossmapError, what: str = "units") -> str:
    """``units`` as one of ``mm``, ``cm``, ``m``; otherwise ``error`` naming ``what``."""
    if units not in UNITS:
        raise error(f"{what} must be one of {', '.join(UNITS)}; got {units!r}")
    return units


def convert_units(X, src: str, dst: str) -> np.ndarray:
    """Lengths ``X`` in unit ``src`` expressed in unit ``dst``."""
    return np.asarray(X, dtype=np.float64) * (UNITS[check_units(src)] / UNITS[check_units(dst)])


def check_names(names: Sequence[str], what: str, count: int | None = None, error=CrossmapError) -> tuple[str, ...]:
    """Names as a tuple of str, unique, and ``count`` of them when given."""
    names = tuple(str(n) for n in names)
    if count is not None and len(names) != count:
        raise error(f"{what} has {len(names)} entries but the data has {count}")
    seen: set[str] = set()
    dup = sorted({n for n in names if n in seen or seen.add(n)})
    if dup:
        raise error(f"duplicate {what}: {', '.join(dup)}")
    return names


def check_fps(fps, error=CrossmapError) -> float:
    """``fps`` as a positive finite float."""
    try:
        ok = bool(np.isfinite(fps) and fps > 0)
    except TypeError:
        ok = False
    if not ok:
        raise error(f"fps must be a positive number, got {fps!r}")
    return float(fps)


def check_curves_not_empty(curves, what: str) -> None:
    """Curves about to be written by ``what`` (a format's name) need a frame and a control."""
    if curves.n_frames == 0 or curves.n_controls == 0:
        raise CrossmapError(f"{what}: the curves are empty ({curves.n_frames} frames, "
                            f"{curves.n_controls} controls); nothing to write")


def warn_implausible_size(diagonal: float, units: str, what: str) -> None:
    """Warn when a bounding-box ``diagonal`` in ``units`` is no face-sized object.

    A rig exported from Blender in metres but read as centimetres is 100x too small: the size
    says so even when the file does not.
    """
    metres = diagonal * UNITS[units]
    lo, hi = PLAUSIBLE_SIZE_M
    if metres > 0 and not lo <= metres <= hi:
        guess = min(UNITS, key=lambda u: abs(np.log10(diagonal * UNITS[u] / 0.3)))
        warnings.warn(f"{what}: bounding-box diagonal {diagonal:.4g} {units} is {metres:.3g} m, "
                      f"implausible for a face; are the units {guess}? (pass --units / units=)",
                      ImplausibleSizeWarning, stacklevel=3)


@contextlib.contextmanager
def reading(path: str | os.PathLike) -> Iterator[None]:
    """Errors raised while reading ``path`` name it.

    A :class:`CrossmapError` that does not name a file (e.g. a constructor's check) becomes a
    :class:`FormatError` on ``path``; an operating-system error becomes a :class:`FileAccessError`.
    """
    try:
        yield
    except FormatError:
        raise
    except CrossmapError as e:
        raise FormatError(path, str(e)) from None
    except OSError as e:
        raise FileAccessError.from_os_error(path, e, "read") from None


@contextlib.contextmanager
def writing(path: str | os.PathLike) -> Iterator[None]:
    """Operating-system errors raised while writing ``path`` become :class:`FileAccessError`."""
    try:
        yield
    except OSError as e:
        raise FileAccessError.from_os_error(path, e, "write") from None


def read_json_object(path, *, format: str | None = None, version: int | None = None,
                     version_key: str = "format_version") -> dict:
    """The JSON object in ``path``, every error naming the file.

    With ``format``, a ``"format"`` field (when present) must name it; with ``version``, the
    ``version_key`` field (1 when absent) must not be newer.
    """
    try:
        with reading(path):
            data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise FormatError(path, f"invalid JSON: {e}") from None
    if not isinstance(data, dict):
        raise FormatError(path, "expected a JSON object")
    if format is not None and data.get("format", format) != format:
        raise FormatError(path, f"format is {data.get('format')!r}, expected {format!r}")
    found = data.get(version_key, 1)
    if version is not None and (not isinstance(found, int) or isinstance(found, bool) or found > version):
        raise FormatError(path, f"{version_key} {found!r} is newer than this reader knows ({version})")
    return data
