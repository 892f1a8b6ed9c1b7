"""Live Link Face CSV (Epic's iPhone app, ARKit mode): ``Timecode``, ``BlendShapeCount``, the 52
ARKit curves in PascalCase, then 9 head and eye rotations.

Files named ``*.livelink.csv`` are this format (``crossmap retarget ... --out t.livelink.csv``);
any other ``.csv`` with a ``Timecode`` header is read as one too, and written as one with
``format="livelink"`` (``--format livelink``).

The timecode is ``HH:MM:SS:FF.fff`` (frames plus a sub-frame fraction), so the frame rate comes
from the take, not the file: pass ``fps`` (default 60). Curves are read under their ARKit names
(``jawOpen``, ``mouthSmileLeft``), or under a rig's names when ``names=`` is given (so a round trip
through Live Link Face gives the rig back its ``mouthSmile_L``); head and eye rotations are not
control curves and are dropped. Column names are matched case-insensitively.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from crossmap.core.curves import Curves
from crossmap.errors import FormatError
from crossmap.validation import check_curves_not_empty, check_fps, reading
from crossmap.io.arkit import ARKIT_NAMES, arkit_columns, conform
from crossmap.io.registry import register_format

__all__ = ["load_livelink", "save_livelink", "LIVELINK_COLUMNS"]

ROTATIONS = ("HeadYaw", "HeadPitch", "HeadRoll", "LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll",
             "RightEyeYaw", "RightEyePitch", "RightEyeRoll")
LIVELINK_COLUMNS = ("Timecode", "BlendShapeCount") + tuple(n[0].upper() + n[1:] for n in ARKIT_NAMES) + ROTATIONS


def parse_timecode(tc: str, fps: float) -> float:
    """``HH:MM:SS:FF.fff`` -> seconds at frame rate ``fps``."""
    h, m, s, f = tc.strip().split(":")
    return int(h) * 3600 + int(m) * 60 + int(s) + float(f) / fps


def format_timecode(t: float, fps: float) -> str:
    """Seconds -> ``HH:MM:SS:FF.fff`` at frame rate ``fps`` (rounded to 1/1000 frame)."""
    whole = math.floor(t + 1e-9)
    milli = round((t - whole) * fps * 1000)
    frames, frac = divmod(milli, 1000)
    if frames >= fps:  # rounding reached the next second
        whole, frames, frac = whole + 1, 0, 0
    h, rem = divmod(whole, 3600)
    m, s = divmod(rem, 60)
    return f"{h:02d}:{m:02d}:{s:02d}:{frames:02d}.{frac:03d}"


def load_livelink(path: str | Path, fps: float = 60.0, names: Sequence[str] | None = None) -> Curves:
    """Read a Live Link Face CSV at frame rate ``fps``; ``names`` renames the curves to a rig's
    controls (see :func:`crossmap.io.arkit.conform`)."""
    path = Path(path)
    fps = check_fps(fps)
    try:
        with reading(path):
            rows = list(csv.reader(io.StringIO(path.read_text(encoding="utf-8"))))
    except (UnicodeDecodeError, csv.Error) as e:
        raise FormatError(path, f"not a Live Link Face CSV ({e})") from None
    if not rows:
        raise FormatError(path, "empty file")
    header = [h.strip() for h in rows[0]]
    known = {c.lower(): c for c in LIVELINK_COLUMNS}
    unknown = [h for h in header if h.lower() not in known]
    missing = [c for c in LIVELINK_COLUMNS[:2 + len(ARKIT_NAMES)] if c.lower() not in {h.lower() for h in header}]
    if unknown:
        raise FormatError(path, f"unknown Live Link Face columns: {', '.join(unknown)}")
    if missing:
        raise FormatError(path, f"missing Live Link Face columns: {', '.join(missing)}")
    col = {h.lower(): i for i, h in enumerate(header)}
    data = [r for r in rows[1:] if any(x.strip() for x in r)]
    if not data:
        raise FormatError(path, "no frames after the header")
    times, values = [], []
    for lineno, r in enumerate(data, start=2):
        if len(r) != len(header):
            raise FormatError(path, f"line {lineno} has {len(r)} fields, the header has {len(header)}")
        try:
            times.append(parse_timecode(r[col["timecode"]], fps))
            values.append([float(r[col[n.lower()]]) for n in ARKIT_NAMES])
        except ValueError:
            raise FormatError(path, f"line {lineno}: bad timecode or non-numeric value") from None
    times = np.asarray(times)
    steps = np.diff(times)
    if len(steps) and (np.abs(steps - 1 / fps) > 0.25 / fps).any():
        bad = int(np.argmax(np.abs(steps - 1 / fps) > 0.25 / fps)) + 3
        raise FormatError(path, f"line {bad}: timecode does not advance by one frame at {fps:g} fps "
                                f"(pass the take's fps)")
    with reading(path):
        curves = Curves(np.asarray(values), ARKIT_NAMES, fps, start=float(times[0]))
        return curves if names is None else conform(curves, names)


def save_livelink(curves: Curves, out) -> None:
    """Write ``curves`` (ARKit or rig-style names) as a Live Link Face CSV to a text stream."""
    check_curves_not_empty(curves, "livelink")
    values = arkit_columns(curves)
    w = csv.writer(out, lineterminator="\n")
    w.writerow(LIVELINK_COLUMNS)
    for t, row in zip(curves.times, values):
        w.writerow([format_timecode(t, curves.fps), len(ARKIT_NAMES) + len(ROTATIONS)]
                   + [repr(float(v)) for v in row] + ["0"] * len(ROTATIONS))


# A plain .csv is read by curves_csv.load_csv, which sniffs the header; a .livelink.csv is this
# format's own (read and written), and any .csv is written as Live Link Face by format="livelink".
register_format("livelink", [".livelink.csv"], load=load_livelink, save={Curves: save_livelink}, binary=False)
