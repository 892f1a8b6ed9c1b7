"""Curves JSON (``.json``): control curves for web pages and DCC scripts.

One array per control, because that is how every consumer keys them: Maya and Blender key one
attribute (one blend-shape weight) at a time, and a three.js page looks a control up by name in
``morphTargetDictionary``. Times are frame numbers at ``fps`` from ``start`` seconds, so they are
exact integers instead of rounded seconds::

    {"format": "crossmap-curves", "format_version": 1,
     "fps": 60.0, "start": 0.0, "n_frames": 240,
     "names": ["jawOpen", "mouthSmile_L", ...],
     "curves": {"jawOpen": [0.0, 0.012, ...], "mouthSmile_L": [...], ...}}

``names`` gives the control order (JSON objects are unordered for some readers); ``curves``
holds ``n_frames`` values per control, frame ``f`` at ``start + f / fps`` seconds. Written with
``reduce=TOL``, a file holds ``keys`` instead of ``curves``: per control the frames kept
(increasing, always the first and last frame) and their values, linear in between::

     "keys": {"jawOpen": {"frames": [0, 14, 31, 239], "values": [0.0, 0.8, 0.1, 0.0]}, ...}

Numbers are written with Python's shortest round-trip repr, so a dense file reads back exactly.

``.json`` is also the key-face file's suffix (:mod:`crossmap.io.keys`): reading a ``.json``
file looks at its ``format`` field and hands key-face documents to that reader.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from crossmap.core.curves import Curves
from crossmap.errors import FormatError
from crossmap.io.keyframes import check_tolerance, reduce_keyframes
from crossmap.validation import check_curves_not_empty, read_json_object, reading
from crossmap.io.registry import register_format

__all__ = ["load_json", "load_curves_json", "save_curves_json", "CURVES_FORMAT", "CURVES_VERSION"]

CURVES_FORMAT = "crossmap-curves"
CURVES_VERSION = 1


def save_curves_json(curves: Curves, stream, *, reduce: float | None = None, indent: int | None = None) -> None:
    """Write ``curves`` as curves JSON to a text stream.

    Parameters
    ----------
    curves : Curves
    reduce : float, optional
        Write per-control ``keys``: only the frames a linear interpolation needs to stay within
        this tolerance of every frame (:func:`crossmap.io.keyframes.reduce_keyframes`).
    indent : int, optional
        Pretty-print with this indent (default: compact, one line).
    """
    check_curves_not_empty(curves, "curves-json")
    doc = {"format": CURVES_FORMAT, "format_version": CURVES_VERSION, "fps": curves.fps,
           "start": curves.start, "n_frames": curves.n_frames, "names": list(curves.controls)}
    columns = curves.values.T
    if reduce is None:
        doc["curves"] = {n: col.tolist() for n, col in zip(curves.controls, columns)}
    else:
        tol = check_tolerance(reduce)
        frames = np.arange(curves.n_frames, dtype=np.float64)
        doc["keys"] = {}
        for n, col in zip(curves.controls, columns):
            keep = reduce_keyframes(frames, col, tol)
            doc["keys"][n] = {"frames": keep.tolist(), "values": col[keep].tolist()}
    json.dump(doc, stream, indent=indent, allow_nan=False)


def _number(path: Path, what: str, value, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) \
            or (positive and value <= 0):
        raise FormatError(path, f"{what} must be a {'positive ' if positive else ''}number, got {value!r}")
    return float(value)


def _values(path: Path, what: str, value, count: int | None) -> np.ndarray:
    if not isinstance(value, list) or (count is not None and len(value) != count):
        expected = f"a list of {count} numbers" if count is not None else "a list of numbers"
        found = f"{len(value)} entries" if isinstance(value, list) else type(value).__name__
        raise FormatError(path, f"{what} must be {expected}, got {found}")
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise FormatError(path, f"{what} holds a value that is not a number")
    return np.asarray(value, dtype=np.float64)


def _frames(path: Path, what: str, value, n_frames: int) -> np.ndarray:
    if not (isinstance(value, list) and value
            and all(isinstance(f, int) and not isinstance(f, bool) for f in value)):
        raise FormatError(path, f"{what} must be a non-empty list of frame numbers")
    f = np.asarray(value, dtype=np.int64)
    if f[0] != 0 or f[-1] != n_frames - 1 or (np.diff(f) <= 0).any():
        raise FormatError(path, f"{what} must increase from frame 0 to frame {n_frames - 1} (n_frames - 1)")
    return f


def _curves_from_document(path: Path, doc: dict) -> Curves:
    version = doc.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or not 1 <= version <= CURVES_VERSION:
        raise FormatError(path, f"format_version {version!r}: this crossmap reads curves JSON version "
                                f"{CURVES_VERSION}")
    fps = _number(path, "fps", doc.get("fps"), positive=True)
    start = _number(path, "start", doc.get("start", 0.0))
    n_frames = doc.get("n_frames")
    if not isinstance(n_frames, int) or isinstance(n_frames, bool) or n_frames < 1:
        raise FormatError(path, f"n_frames must be a whole number >= 1, got {n_frames!r}")
    names = doc.get("names")
    if not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
        raise FormatError(path, "names must be a list of control names")
    if ("curves" in doc) == ("keys" in doc):
        raise FormatError(path, "a curves JSON document holds either 'curves' (every frame) or 'keys' "
                                "(reduced), exactly one of them")
    dense = "curves" in doc
    table = doc["curves" if dense else "keys"]
    if not isinstance(table, dict) or set(table) != set(names):
        found = sorted(table) if isinstance(table, dict) else type(table).__name__
        raise FormatError(path, f"{'curves' if dense else 'keys'} must have one entry per name; "
                                f"names {names}, entries {found}")
    columns = []
    every = np.arange(n_frames, dtype=np.float64)
    for n in names:
        what = f"{'curves' if dense else 'keys'}.{n}"
        if dense:
            columns.append(_values(path, what, table[n], n_frames))
            continue
        entry = table[n]
        if not (isinstance(entry, dict) and {"frames", "values"} <= set(entry)):
            raise FormatError(path, f"{what} must be an object with 'frames' and 'values'")
        frames = _frames(path, f"{what}.frames", entry["frames"], n_frames)
        values = _values(path, f"{what}.values", entry["values"], len(frames))
        columns.append(np.interp(every, frames, values))
    values = np.column_stack(columns) if columns else np.zeros((n_frames, 0))
    with reading(path):
        return Curves(values, names, fps, start=start)


def load_curves_json(path: str | Path) -> Curves:
    """Read a curves JSON file (dense ``curves`` or reduced ``keys``) into :class:`Curves`."""
    return _load_document(Path(path), {CURVES_FORMAT})


def load_json(path: str | Path):
    """Read a crossmap ``.json`` file by its ``format`` field: curves JSON -> :class:`Curves`,
    a key-face file (or an older one without ``format``) -> :class:`~crossmap.io.keys.KeyFaces`."""
    from crossmap.io.keys import KEYS_FORMAT

    return _load_document(Path(path), {CURVES_FORMAT, KEYS_FORMAT})


def _load_document(path: Path, accepted: set[str]):
    # imported here: keys.py registers its format on import, and curves JSON must come first
    from crossmap.io.keys import KEYS_FORMAT, read_keys

    doc = read_json_object(path)
    kind = doc.get("format", KEYS_FORMAT if "neutral" in doc else None)
    if kind not in accepted:
        raise FormatError(path, f"format is {kind!r}; expected {' or '.join(map(repr, sorted(accepted)))}")
    return _curves_from_document(path, doc) if kind == CURVES_FORMAT else read_keys(path)


# crossmap/io/__init__.py imports this module before keys.py, so this sniffing reader is the
# default for .json; the key-face format still writes KeyFaces and reads by format="keys".
register_format("curves-json", [".json"], load=load_json, save={Curves: save_curves_json}, binary=False)
