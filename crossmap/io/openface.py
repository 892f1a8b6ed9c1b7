"""OpenFace 2.x landmark CSV (``FeatureExtraction`` output) as captures in centimetres.

OpenFace writes one row per video frame, comma-separated with a space after each comma (so its
header names start with a space: ``frame, face_id, timestamp, confidence, success, ...``), and
among many other columns the 68 facial landmarks (iBUG order) in camera space, millimetres:
``X_0 .. X_67, Y_0 .. Y_67, Z_0 .. Z_67`` (x right, y down, z away from the camera; the
lower-case ``x_i, y_i`` are the 2-D image landmarks, which are not read). A row with
``success = 0`` is a frame where the face was lost: its landmarks become NaN. The frame rate
comes from the ``timestamp`` column (seconds) unless ``fps=`` is given.

The capture is in cm, y up and z toward the camera (a rotation by 180° about x, so nothing
mirrors), labelled ``of0`` ... ``of67``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from crossmap.core.capture import Capture
from crossmap.errors import CaptureError, FormatError
from crossmap.validation import check_fps, reading
from crossmap.io.curves_csv import read_csv_rows
from crossmap.io.registry import register_format

__all__ = ["load_openface", "save_openface", "N_OPENFACE"]

N_OPENFACE = 68
_COORDS = [f"{a}_{i}" for a in "XYZ" for i in range(N_OPENFACE)]
#: OpenFace's camera axes (x right, y down, z forward) -> crossmap's (y up, z toward the camera)
_FLIP = np.array([1.0, -1.0, -1.0])


def _header(path: Path) -> list[str]:
    with reading(path), open(path, encoding="utf-8", newline="") as f:
        return [h.strip() for h in f.readline().split(",")]


def load_openface(path: str | Path, fps: float | None = None) -> Capture:
    """Read an OpenFace 2.x CSV (see the module docstring) into a :class:`Capture` in cm."""
    path = Path(path)
    rows = read_csv_rows(path)
    if not rows:
        raise FormatError(path, "empty file; expected an OpenFace header 'frame, face_id, timestamp, ...'")
    col = {h.strip(): i for i, h in enumerate(rows[0])}
    missing = [c for c in ("frame", "success") if c not in col]
    if missing:
        raise FormatError(path, f"not an OpenFace CSV: the header lacks {', '.join(missing)}")
    coords = [c for c in _COORDS if c in col]
    if len(coords) != len(_COORDS):
        found = sum(1 for h in col if h[:2] == "X_")
        raise FormatError(path, f"expected the 68 3-D landmarks X_0..X_67, Y_0..Y_67, Z_0..Z_67; the header has "
                                f"{found} X_ columns and lacks {next(c for c in _COORDS if c not in col)}")
    body = rows[1:]
    if not body:
        raise FormatError(path, "no frames after the header")
    if "face_id" in col:
        faces = sorted({r[col["face_id"]].strip() for r in body if len(r) > col["face_id"]})
        if len(faces) > 1:
            raise FormatError(path, f"holds {len(faces)} faces (face_id {', '.join(faces)}); crossmap reads "
                                    "one face per file (FeatureExtraction, not the multi-face tracker)")
    wanted = [col["frame"], col["success"]] + [col[c] for c in _COORDS]
    stamp = col.get("timestamp")
    try:
        table = np.array([[float(r[i]) for i in wanted] for r in body])
        times = np.array([float(r[stamp]) for r in body]) if stamp is not None else None
    except IndexError:
        short = next(n for n, r in enumerate(body, start=2) if len(r) < len(rows[0]))
        raise FormatError(path, f"line {short} has fewer fields than the header's {len(rows[0])}") from None
    except ValueError:
        raise FormatError(path, "non-numeric value in the frame, success, timestamp or landmark columns") from None
    frame = table[:, 0].astype(np.int64)
    if (np.diff(frame) <= 0).any():
        raise FormatError(path, "the frame column is not increasing")
    success = table[:, 1] > 0.5
    if not success.any():
        raise FormatError(path, f"the tracker lost the face in all {len(body)} frames (success = 0 throughout)")
    if fps is None:
        if times is None or len(times) < 2:
            raise FormatError(path, "cannot tell the frame rate (no timestamp column or one frame); pass fps=")
        step = np.median(np.diff(times) / np.diff(frame))
        if not step > 0:
            raise FormatError(path, "the timestamp column does not increase; pass fps=")
        fps = round(1.0 / step, 3)
    fps = check_fps(fps, CaptureError)
    n = int(frame[-1] - frame[0] + 1)
    X = np.full((n, N_OPENFACE, 3), np.nan)
    pts = table[:, 2:].reshape(len(body), 3, N_OPENFACE).transpose(0, 2, 1)
    X[frame[success] - frame[0]] = pts[success] * _FLIP / 10.0
    with reading(path):
        return Capture(X, [f"of{i}" for i in range(N_OPENFACE)], fps, "cm", start=(frame[0] - 1) / fps)


def save_openface(capture: Capture, out) -> None:
    """Write a landmark capture (labels ``of0`` ... ``of67``) as an OpenFace CSV to a text stream;
    a frame with any landmark missing is written as lost (``success`` 0, zeros)."""
    expected = [f"of{i}" for i in range(N_OPENFACE)]
    if list(capture.labels) != expected:
        raise CaptureError(f"an OpenFace file holds landmarks of0 ... of67 in order; the capture has "
                           f"{capture.n_markers} markers ({', '.join(capture.labels[:3])}, ...)")
    X = capture.to_units("mm").points * _FLIP
    out.write(", ".join(["frame", "face_id", "timestamp", "confidence", "success"] + _COORDS) + "\n")
    first = int(round(capture.start * capture.fps)) + 1
    for f in range(capture.n_frames):
        ok = bool(np.isfinite(X[f]).all())
        values = X[f].T.reshape(-1).tolist() if ok else [0.0] * len(_COORDS)
        fields = [str(first + f), "0", repr(float(capture.times[f])), "0.98" if ok else "0", "1" if ok else "0"]
        out.write(", ".join(fields + [repr(v) for v in values]) + "\n")


def _sniff(path: Path) -> bool:
    header = set(_header(path))
    return {"frame", "success", "X_0"} <= header


register_format("openface", [".csv"], load=load_openface, save={Capture: save_openface}, binary=False, sniff=_sniff)
