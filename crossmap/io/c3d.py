"""C3D marker files through ezc3d.

Reading takes ``POINT:LABELS``, ``POINT:RATE`` and ``POINT:UNITS``; a point whose residual is
negative (the C3D convention for "not seen") or that ezc3d reports as NaN is a gap. Writing stores
gaps as NaN with residual -1, so other readers that ignore NaN still see the gap.

ezc3d does not return on some truncated files (it waits for bytes that never come), so the
header's own promises (parameter blocks, data start, frames x points) are checked against the
file size before ezc3d sees the file.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from ..capture import UNIT_SCALE, Capture
from ..errors import CrossmapError, FormatError
from ._atomic import atomic_path

__all__ = ["load_c3d", "save_c3d"]

_PROCESSORS = {84: "<", 85: "<", 86: ">"}  # Intel, DEC, MIPS


def check_c3d_layout(path: Path) -> None:
    """Raise :class:`FormatError` unless ``path`` looks like a complete C3D file."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(512)
        if len(head) < 512 or head[1] != 0x50:
            raise FormatError(path, "not a C3D file (no C3D header key 0x50 in the first block)")
        param_block = head[0]
        f.seek((param_block - 1) * 512)
        phead = f.read(4)
    if param_block < 2 or len(phead) < 4:
        raise FormatError(path, "truncated C3D file: parameter section missing")
    endian = _PROCESSORS.get(phead[3])
    if endian is None:
        raise FormatError(path, f"not a C3D file (unknown processor type {phead[3]})")
    n_param_blocks = phead[2]
    if size < (param_block - 1 + n_param_blocks) * 512:
        raise FormatError(path, f"truncated C3D file: parameter section needs {n_param_blocks} blocks")
    n_points, n_analog, first, last = struct.unpack(endian + "4H", head[2:10])
    if phead[3] == 85:  # DEC floats keep the sign bit in the second byte
        float_storage = bool(head[13] & 0x80)
    else:
        float_storage = struct.unpack(endian + "f", head[12:16])[0] < 0
    (data_start,) = struct.unpack(endian + "H", head[16:18])
    n_frames = last - first + 1 if last >= first else 0
    width = 4 if float_storage else 2
    need = (data_start - 1) * 512 + n_frames * (4 * n_points + n_analog) * width
    if last < 65535 and size < need:
        raise FormatError(path, f"truncated C3D file: header promises {n_frames} frames of {n_points} "
                                f"points ({need} bytes), file has {size}")


def load_c3d(path: str | Path) -> Capture:
    """Read a C3D file into a :class:`Capture` (points in the file's units)."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise FormatError(path, "file not found")
    check_c3d_layout(path)
    try:
        c = ezc3d.c3d(str(path), extract_forceplat_data=False)
    except Exception as e:  # ezc3d raises RuntimeError/IOError with its own text
        raise FormatError(path, f"ezc3d could not read it ({e})") from None
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, n_points, n_frames)
    X = pts[:3].transpose(2, 1, 0).copy()
    meta = c["data"].get("meta_points", {})
    if "residuals" in meta and np.size(meta["residuals"]):
        X[np.asarray(meta["residuals"])[0].T < 0] = np.nan
    params = c["parameters"]["POINT"]
    labels = list(params["LABELS"]["value"])
    for extra in ("LABELS2", "LABELS3"):
        if extra in params:
            labels += list(params[extra]["value"])
    labels = [s.strip() for s in labels[: X.shape[1]]]
    if len(labels) != X.shape[1]:
        raise FormatError(path, f"POINT:LABELS has {len(labels)} labels for {X.shape[1]} points")
    rate = params["RATE"]["value"]
    fps = float(rate[0]) if len(rate) else float(c["header"]["points"]["frame_rate"])
    units = (list(params["UNITS"]["value"]) or ["mm"])[0].strip().lower() if "UNITS" in params else "mm"
    if units not in UNIT_SCALE:
        raise FormatError(path, f"POINT:UNITS is {units!r}; expected mm, cm or m")
    first = int(c["header"]["points"]["first_frame"])
    try:
        return Capture(X, labels, fps, units, start=first / fps if fps > 0 else 0.0)
    except CrossmapError as e:
        raise FormatError(path, str(e)) from None


def save_c3d(capture: Capture, path: str | Path) -> None:
    """Write ``capture`` as a float C3D file, atomically; gaps get residual -1."""
    import ezc3d

    c = ezc3d.c3d()
    point = c["parameters"]["POINT"]
    point["RATE"]["value"] = [capture.fps]
    point["LABELS"]["value"] = tuple(capture.labels)
    point["UNITS"]["value"] = [capture.units]
    X = capture.points
    pts = np.ones((4, capture.n_markers, capture.n_frames))
    pts[:3] = X.transpose(2, 1, 0)
    gap = np.isnan(X[..., 0]).T
    residuals = np.where(gap, -1.0, 0.0)[None]
    c["data"]["points"] = pts
    c["data"]["meta_points"] = {"residuals": residuals,
                                "camera_masks": np.zeros((7,) + gap.shape, dtype=bool)}
    with atomic_path(path) as tmp:
        c.write(tmp)


loaders = {".c3d": load_c3d}
savers = {(Capture, ".c3d"): save_c3d}
