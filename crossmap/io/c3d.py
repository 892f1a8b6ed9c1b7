"""C3D marker files through ezc3d.

Reading takes ``POINT:LABELS``, ``POINT:RATE`` and ``POINT:UNITS``; a point whose residual is
negative (the C3D convention for "not seen") or that ezc3d reports as NaN is a gap. Writing stores
gaps as NaN with residual -1, so other readers that ignore NaN still see the gap.

ezc3d does not return on some truncated files and segfaults on some corrupt parameter sections,
so before it sees a file the header's promises (parameter blocks, data start, frames x points)
are checked against the file size and every parameter record is walked and bounds-checked.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from crossmap.core.capture import Capture
from crossmap.errors import FormatError
from crossmap.validation import UNITS, check_units, reading
from crossmap.io.atomic import scratch_file
from crossmap.io.registry import register_format

__all__ = ["load_c3d", "save_c3d"]

_PROCESSORS = {84: "<", 85: "<", 86: ">"}  # Intel, DEC, MIPS


def _check_parameters(path: Path, section: bytes, endian: str) -> dict:
    """Walk the parameter records (C3D spec) and bounds-check every field.

    Returns ``{"GROUP:PARAM": (type, dims, data bytes)}``. ezc3d crashes (segfault) on some
    corrupted parameter sections, so nothing it reads is left unchecked here.
    """
    def bad(what: str):
        return FormatError(path, f"corrupt C3D parameter section: {what}")

    groups, params, at = {}, {}, 4
    while at + 2 <= len(section):
        n_chars, ident = struct.unpack_from("bb", section, at)
        if n_chars == 0:
            break
        n = abs(n_chars)
        name_end = at + 2 + n
        if name_end + 2 > len(section):
            raise bad(f"record at byte {at} runs past the section")
        try:
            name = section[at + 2:name_end].decode("ascii").strip().upper()
        except UnicodeDecodeError:
            raise bad(f"non-ASCII name at byte {at}") from None
        (step,) = struct.unpack_from(endian + "h", section, name_end)
        body = name_end + 2
        if ident < 0:
            groups[-ident] = name
            end = body + 1 + (section[body] if body < len(section) else 0)
        else:
            if body + 2 > len(section):
                raise bad(f"parameter {name} runs past the section")
            dtype, n_dims = struct.unpack_from("bB", section, body)
            if dtype not in (-1, 1, 2, 4) or n_dims > 7:
                raise bad(f"parameter {name} has type {dtype} and {n_dims} dimensions")
            dims = tuple(section[body + 2:body + 2 + n_dims])
            size = abs(dtype) * int(np.prod(dims, dtype=np.int64))
            data = body + 2 + n_dims
            if len(dims) != n_dims or data + size + 1 > len(section):
                raise bad(f"parameter {name} data runs past the section")
            params[(ident, name)] = (dtype, dims, section[data:data + size])
            end = data + size + 1 + section[data + size]
        if end > len(section):
            raise bad(f"record {name} runs past the section")
        if step == 0:
            break
        if step < 0 or name_end + step < end:
            raise bad(f"record {name} points backwards or into itself")
        at = name_end + step
    unknown = sorted({g for g, _ in params} - set(groups))
    if unknown:
        raise bad(f"parameters in undeclared groups {unknown}")
    return {f"{groups[g]}:{name}": v for (g, name), v in params.items()}


def check_c3d_layout(path: Path) -> None:
    """Raise :class:`FormatError` unless ``path`` looks like a complete C3D file."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(512)
        if len(head) < 512 or head[1] != 0x50:
            raise FormatError(path, "not a C3D file (no C3D header key 0x50 in the first block)")
        param_block = head[0]
        f.seek((param_block - 1) * 512)
        section = f.read(255 * 512)  # the most a one-byte block count can promise
    if param_block < 2 or len(section) < 4:
        raise FormatError(path, "truncated C3D file: parameter section missing")
    endian = _PROCESSORS.get(section[3])
    if endian is None:
        raise FormatError(path, f"not a C3D file (unknown processor type {section[3]})")
    n_param_blocks = section[2]
    if len(section) < n_param_blocks * 512:
        raise FormatError(path, f"truncated C3D file: parameter section needs {n_param_blocks} blocks")
    params = _check_parameters(path, section[: n_param_blocks * 512], endian)
    n_points, n_analog, first, last = struct.unpack(endian + "4H", head[2:10])
    if section[3] == 85:  # DEC floats keep the sign bit in the second byte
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
    for key in ("POINT:USED", "POINT:LABELS", "POINT:RATE"):
        if key not in params:
            raise FormatError(path, f"C3D file lacks the parameter {key}")
    dtype, dims, raw = params["POINT:USED"]
    if dtype != 2 or len(raw) < 2 or struct.unpack(endian + "H", raw[:2])[0] != n_points:
        raise FormatError(path, f"POINT:USED disagrees with the header's {n_points} points")
    dtype, dims, _ = params["POINT:LABELS"]
    if dtype != -1 or len(dims) not in (1, 2):
        raise FormatError(path, "POINT:LABELS is not a character parameter")


def load_c3d(path: str | Path, units: str | None = None) -> Capture:
    """Read a C3D file into a :class:`Capture` (points in the file's units, or in ``units``
    when given: an override for files whose ``POINT:UNITS`` is wrong)."""
    import ezc3d

    path = Path(path)
    if units is not None:
        check_units(units, what="units option")
    with reading(path):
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
    if units is None:
        units = (list(params["UNITS"]["value"]) or ["mm"])[0].strip().lower() if "UNITS" in params else "mm"
        if units not in UNITS:
            raise FormatError(path, f"POINT:UNITS is {units!r}; expected mm, cm or m (or pass units=)")
    first = int(c["header"]["points"]["first_frame"])
    with reading(path):
        return Capture(X, labels, fps, units, start=first / fps if fps > 0 else 0.0)


def save_c3d(capture: Capture, stream) -> None:
    """Write ``capture`` as a float C3D file to a binary stream; gaps get residual -1."""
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
    with scratch_file(".c3d") as tmp:  # ezc3d writes only to a file name
        c.write(tmp)
        with open(tmp, "rb") as f:
            stream.write(f.read())


register_format("c3d", [".c3d"], load=load_c3d, save={Capture: save_c3d})
