"""Curves CSV: ``time,<control>,...`` in seconds, one row per frame at a constant frame rate.

``.csv`` files are sniffed: a header starting with ``Timecode`` is a Live Link Face file
(:mod:`crossmap.io.livelink`), one starting with ``time`` is a curves CSV.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from crossmap.core.curves import Curves
from crossmap.errors import FormatError
from crossmap.validation import check_curves_not_empty, reading
from crossmap.io.livelink import load_livelink
from crossmap.io.registry import register_format

__all__ = ["load_csv", "load_curves_csv", "load_curves_csv_with_gaps", "is_curves_csv", "save_curves_csv",
           "read_csv_rows"]


def read_csv_rows(path: Path) -> list[list[str]]:
    """The non-empty rows of a CSV text file, every error naming the file."""
    try:
        with reading(path):
            return [r for r in csv.reader(io.StringIO(path.read_text(encoding="utf-8"))) if r]
    except (UnicodeDecodeError, csv.Error) as e:
        raise FormatError(path, f"not a CSV text file ({e})") from None


def _curves_table(path: Path) -> tuple[list[str], np.ndarray, np.ndarray, float]:
    """A curves CSV's control names, times ``(n_frames,)``, values ``(n_frames, n_controls)`` (NaN
    where a value is left empty or written ``nan``) and frame rate."""
    rows = read_csv_rows(path)
    if not rows or rows[0][0].strip().lower() != "time":
        raise FormatError(path, "expected a header 'time,<control>,...'")
    names = [h.strip() for h in rows[0][1:]]
    if len(rows) < 2:
        raise FormatError(path, "no frames after the header")
    for lineno, r in enumerate(rows[1:], start=2):
        if len(r) != len(rows[0]):
            raise FormatError(path, f"line {lineno} has {len(r)} fields, the header has {len(rows[0])}")
    try:
        table = np.asarray([[v if v.strip() else "nan" for v in r] for r in rows[1:]], dtype=np.float64)
    except ValueError:
        raise FormatError(path, "non-numeric value in the data rows") from None
    t = table[:, 0]
    if not np.isfinite(t).all():
        raise FormatError(path, "time column has missing or infinite values")
    if len(t) > 1:
        dt = np.diff(t)
        fps = 1.0 / np.median(dt)
        if (dt <= 0).any() or np.abs(dt * fps - 1).max() > 1e-3:
            raise FormatError(path, "time column is not at a constant frame rate")
    else:
        fps = 60.0
    return names, t, table[:, 1:], round(fps, 6)


def load_curves_csv(path: str | Path) -> Curves:
    """Read a curves CSV (``time,<control>,...``); a value left empty or written ``nan`` is refused
    (:func:`load_curves_csv_with_gaps` reads them as gaps)."""
    path = Path(path)
    names, t, W, fps = _curves_table(path)
    missing = [n for n, col in zip(names, np.isnan(W).T) if col.any()]
    if missing:
        raise FormatError(path, f"values missing (left empty or nan) in {', '.join(missing)}: these curves "
                                f"must have every value")
    with reading(path):
        return Curves(W, names, fps, start=float(t[0]))


def load_curves_csv_with_gaps(path: str | Path) -> tuple[Curves, np.ndarray]:
    """Read a curves CSV whose missing values (left empty or written ``nan``: where a tracker lost
    the face) are gaps. Curves hold none, so each control's are bridged linearly (held beyond its
    first and last value).

    Returns
    -------
    curves : Curves
    missing : (n_frames, n_controls) bool, where values were missing, for a trainer to leave out
    """
    path = Path(path)
    names, t, W, fps = _curves_table(path)
    missing = np.isnan(W)
    empty = [n for n, col in zip(names, missing.T) if col.all()]
    if empty:
        raise FormatError(path, f"controls {', '.join(empty)} have no value in any frame")
    W = W.copy()
    for k in np.flatnonzero(missing.any(axis=0)):
        seen = ~missing[:, k]
        W[~seen, k] = np.interp(t[~seen], t[seen], W[seen, k])
    with reading(path):
        return Curves(W, names, fps, start=float(t[0])), missing


def is_curves_csv(path: str | Path) -> bool:
    """Whether the file at ``path`` is a curves CSV: its header starts with ``time`` (a Live Link
    Face file's with ``Timecode``)."""
    return _first_field(Path(path)) == "time"


def _first_field(path: Path) -> str:
    try:
        with reading(path), open(path, encoding="utf-8") as f:
            return f.readline().split(",")[0].strip().lower()
    except UnicodeDecodeError:
        raise FormatError(path, "not a CSV text file") from None


def load_csv(path: str | Path, fps: float | None = None, names: Sequence[str] | None = None) -> Curves:
    """Read a curves CSV or a Live Link Face CSV (``fps`` is needed for the latter only).

    ``names`` gives the curves in that order under those names: a rig's control names (Live Link
    Face's ARKit names are mapped onto them, see :func:`crossmap.io.arkit.conform`).
    """
    path = Path(path)
    if _first_field(path) == "timecode":
        return load_livelink(path, fps or 60.0, names)
    curves = load_curves_csv(path)
    if names is None:
        return curves
    with reading(path):
        return curves.select(names)


def save_curves_csv(curves: Curves, out) -> None:
    """Write ``curves`` as ``time,<control>,...`` rows to a text stream."""
    check_curves_not_empty(curves, "curves-csv")
    csv.writer(out, lineterminator="\n").writerow(("time",) + curves.controls)
    # Shortest round-trip text of each value (repr), joined without the csv module's per-field
    # quoting checks, which numbers never need: 1.5x faster (68,190 frames x 16: 0.92 -> 0.60 s).
    table = np.column_stack([curves.times, curves.values]).tolist()
    out.write("".join(",".join(map(repr, row)) + "\n" for row in table))


register_format("curves-csv", [".csv"], load=load_csv, save={Curves: save_curves_csv}, binary=False)
