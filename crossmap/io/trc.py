"""TRC marker files (OpenSim / Motion Analysis): a five-line tab-separated header, then rows.

::

    PathFileType  4  (X/Y/Z)  <name>
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
    60  60  100  40  mm  60  1  100
    Frame#  Time  M1  <tab>  <tab>  M2 ...
    <tab>  <tab>  X1  Y1  Z1  X2 ...
    1  0.000  x  y  z ...

A missing coordinate is an empty field (or ``NaN``); a marker with any missing coordinate is a gap.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from crossmap.core.capture import Capture
from crossmap.errors import FormatError
from crossmap.validation import UNITS, check_units, reading
from crossmap.io.registry import register_format

__all__ = ["load_trc", "save_trc"]


def load_trc(path: str | Path, units: str | None = None) -> Capture:
    """Read a TRC file (points in its ``Units``, or in ``units`` when given, an override)."""
    path = Path(path)
    if units is not None:
        check_units(units, what="units option")
    try:
        with reading(path):
            lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise FormatError(path, "not a text TRC file") from None
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise FormatError(path, "not a TRC file (expected a 'PathFileType' header line)")
    keys = lines[1].split("\t")
    vals = lines[2].split("\t")
    if len(vals) < len(keys):
        raise FormatError(path, f"line 3 has {len(vals)} values for the {len(keys)} header keys on line 2")
    header = {k.strip(): v.strip() for k, v in zip(keys, vals)}
    try:
        fps = float(header["DataRate"])
        n_frames = int(header["NumFrames"])
        n_markers = int(header["NumMarkers"])
        file_units = header["Units"].lower()
    except (KeyError, ValueError) as e:
        raise FormatError(path, f"header line 2/3 lacks or garbles {e}") from None
    if units is None:
        units = file_units
        if units not in UNITS:
            raise FormatError(path, f"Units is {units!r}; expected mm, cm or m (or pass units=)")
    cells = lines[3].split("\t")
    labels = [c.strip() for c in cells[2::3] if c.strip()]
    if len(labels) != n_markers:
        raise FormatError(path, f"NumMarkers is {n_markers} but line 4 names {len(labels)} markers")
    width = 2 + 3 * n_markers
    rows = [(i + 1, line) for i, line in enumerate(lines[5:], start=5) if line.strip()]
    if len(rows) != n_frames:
        raise FormatError(path, f"NumFrames is {n_frames} but the file has {len(rows)} data rows")
    X = np.full((n_frames, n_markers * 3), np.nan)
    start = 0.0
    for r, (lineno, line) in enumerate(rows):
        fields = line.split("\t")
        if len(fields) < width or any(f.strip() for f in fields[width:]):
            raise FormatError(path, f"line {lineno} has {len(fields)} columns, expected {width} "
                                    f"(Frame#, Time and 3 per marker)")
        try:
            if r == 0:
                start = float(fields[1])
            X[r] = [float(f) if f.strip() else np.nan for f in fields[2:width]]
        except ValueError:
            raise FormatError(path, f"line {lineno} has a non-numeric value") from None
    with reading(path):
        return Capture(X.reshape(n_frames, n_markers, 3), labels, fps, units, start=start)


def save_trc(capture: Capture, out) -> None:
    """Write ``capture`` as TRC to a text stream."""
    n, m = capture.n_frames, capture.n_markers
    out.write("PathFileType\t4\t(X/Y/Z)\tcrossmap\n")
    out.write("DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
              "OrigDataStartFrame\tOrigNumFrames\n")
    out.write(f"{capture.fps:g}\t{capture.fps:g}\t{n}\t{m}\t{capture.units}\t{capture.fps:g}\t1\t{n}\n")
    out.write("Frame#\tTime\t" + "\t".join(f"{s}\t\t" for s in capture.labels).rstrip("\t") + "\n")
    out.write("\t\t" + "\t".join(f"X{k}\tY{k}\tZ{k}" for k in range(1, m + 1)) + "\n\n")
    flat = capture.points.reshape(n, 3 * m)
    for i in range(n):
        coords = "\t".join("" if np.isnan(v) else repr(float(v)) for v in flat[i])
        out.write(f"{i + 1}\t{float(capture.times[i])!r}\t{coords}\n")


register_format("trc", [".trc"], load=load_trc, save={Capture: save_trc}, binary=False)
