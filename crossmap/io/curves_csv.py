"""Curves CSV: ``time,<control>,...`` in seconds, one row per frame at a constant frame rate.

``.csv`` files are sniffed: a header starting with ``Timecode`` is a Live Link Face file
(:mod:`crossmap.io.livelink`), one starting with ``time`` is a curves CSV.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from ..curves import Curves
from ..errors import CrossmapError, FormatError
from .atomic import atomic_file
from .livelink import load_livelink

__all__ = ["load_csv", "load_curves_csv", "save_curves_csv"]


def load_curves_csv(path: str | Path) -> Curves:
    path = Path(path)
    try:
        rows = [r for r in csv.reader(io.StringIO(path.read_text(encoding="utf-8"))) if r]
    except (UnicodeDecodeError, csv.Error) as e:
        raise FormatError(path, f"not a CSV text file ({e})") from None
    if not rows or rows[0][0].strip().lower() != "time":
        raise FormatError(path, "expected a header 'time,<control>,...'")
    names = [h.strip() for h in rows[0][1:]]
    if len(rows) < 2:
        raise FormatError(path, "no frames after the header")
    for lineno, r in enumerate(rows[1:], start=2):
        if len(r) != len(rows[0]):
            raise FormatError(path, f"line {lineno} has {len(r)} fields, the header has {len(rows[0])}")
    try:
        table = np.asarray(rows[1:], dtype=np.float64)
    except ValueError:
        raise FormatError(path, "non-numeric value in the data rows") from None
    t = table[:, 0]
    if len(t) > 1:
        dt = np.diff(t)
        fps = 1.0 / np.median(dt)
        if (dt <= 0).any() or np.abs(dt * fps - 1).max() > 1e-3:
            raise FormatError(path, "time column is not at a constant frame rate")
    else:
        fps = 60.0
    try:
        return Curves(table[:, 1:], names, round(fps, 6), start=float(t[0]))
    except CrossmapError as e:
        raise FormatError(path, str(e)) from None


def load_csv(path: str | Path, fps: float | None = None) -> Curves:
    """Read a curves CSV or a Live Link Face CSV (``fps`` is needed for the latter only)."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            first = f.readline()
    except UnicodeDecodeError:
        raise FormatError(path, "not a CSV text file") from None
    if first.lower().startswith("timecode"):
        return load_livelink(path, fps or 60.0)
    return load_curves_csv(path)


def save_curves_csv(curves: Curves, path: str | Path) -> None:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(("time",) + curves.names)
    for t, row in zip(curves.times, curves.values):
        w.writerow([repr(float(t))] + [repr(float(v)) for v in row])
    with atomic_file(path, "w") as f:
        f.write(out.getvalue())


loaders = {".csv": load_csv}
savers = {(Curves, ".csv"): save_curves_csv}
named_savers = {"curves-csv": save_curves_csv}
