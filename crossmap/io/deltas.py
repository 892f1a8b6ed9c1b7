"""Compact blend-shape deltas for OBJ-folder rigs: every control's ``B_k`` in one float16 ``.npz``.

A production face stores one full OBJ per expression (ICT-FaceKit: 53 of them, 37 MB of text for
13,294 vertices). An OBJ-folder rig may instead keep only ``neutral.obj`` as text and all deltas
in one file that ``rig.json`` names (``"deltas": "deltas.npz"``; its controls then list no
``file``). The file is a numpy ``.npz`` read with ``allow_pickle=False``:

``meta``
    a JSON string ``{"format": "crossmap-deltas", "version": 1, "dtype": "float16",
    "units": <the rig's>}``
``names``
    ``(n_controls,)`` str, the control names in ``rig.json``'s order
``B``
    ``(n_controls, n_verts, 3)`` float16, ``B_k = V_k - V`` in the rig's units, zlib-compressed
    (the exact zeros of a local expression compress to almost nothing)

float16 rounds to nearest with 11 significant bits, so each stored coordinate is within
:func:`float16_error` of the float64 delta: half a unit in the last place, at most
``2**-11 * |b|`` (``2**-25`` for the tiny ``|b| < 2**-14`` stored as subnormals); 4 cm of jaw
motion is kept to 0.01 mm. Zeros stay exactly zero, so the vertices no expression moves (the
head-rigid region) are the same after the round trip.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

from crossmap.errors import CrossmapError, FormatError
from crossmap.validation import reading

__all__ = ["DELTAS_FORMAT", "DELTAS_VERSION", "DELTAS_FILE", "write_deltas", "read_deltas", "float16_error"]

DELTAS_FORMAT = "crossmap-deltas"
DELTAS_VERSION = 1
#: the file name :func:`crossmap.io.objdir.save_obj_folder` writes (``deltas="float16"``)
DELTAS_FILE = "deltas.npz"
_FLOAT16_MAX = float(np.finfo(np.float16).max)


def float16_error(B: np.ndarray) -> np.ndarray:
    """The bound on ``|float16(b) - b|`` for every entry of ``B`` (round to nearest).

    Half the float16 spacing at ``b``: ``2**(e - 11)`` for ``2**e <= |b| < 2**(e + 1)`` when
    ``|b| >= 2**-14`` (normal numbers, 10 stored mantissa bits), ``2**-25`` below (subnormals).
    """
    a = np.abs(np.asarray(B, dtype=np.float64))
    exponent = np.floor(np.log2(np.where(a > 0, a, 1.0)))
    return np.where(a >= 2.0 ** -14, 2.0 ** (exponent - 11), 2.0 ** -25)


def write_deltas(stream, controls, B: np.ndarray, units: str) -> None:
    """Write the deltas ``B (n_controls, n_verts, 3)`` of ``controls`` (names) as float16 to a binary stream."""
    B = np.asarray(B, dtype=np.float64)
    peak = float(np.abs(B).max(initial=0.0))
    if peak > _FLOAT16_MAX:
        raise CrossmapError(f"deltas reach {peak:g} {units}, beyond float16's {_FLOAT16_MAX:g}: write them as OBJ "
                            "files (deltas='obj') or in larger units")
    meta = {"format": DELTAS_FORMAT, "version": DELTAS_VERSION, "dtype": "float16", "units": units}
    np.savez_compressed(stream, meta=np.array(json.dumps(meta)), names=np.array(list(controls), dtype=str),
                        B=B.astype(np.float16))


def read_deltas(path: str | Path, controls, n_verts: int, units: str) -> np.ndarray:
    """The deltas of ``controls`` (the control names ``rig.json`` lists, in its order) from ``path``.

    Returns
    -------
    B : (n_controls, n_verts, 3) float64

    Raises :class:`crossmap.errors.FormatError` naming ``path`` when the file is no deltas file,
    its controls differ from ``controls``, its shape from the neutral's ``n_verts`` or its units
    from the rig's.
    """
    path = Path(path)
    with reading(path):
        path.open("rb").close()  # a missing or unreadable file is an access error, not a format error
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            stored = [str(n) for n in z["names"]]
            B = z["B"]
    except (KeyError, zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as e:
        raise FormatError(path, f"not a {DELTAS_FORMAT} file with meta, names and B ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != DELTAS_FORMAT:
        raise FormatError(path, f"not a {DELTAS_FORMAT} file (format {meta.get('format') if isinstance(meta, dict) else meta!r})")
    if int(meta.get("version", 0)) > DELTAS_VERSION:
        raise FormatError(path, f"version {meta['version']} is newer than supported ({DELTAS_VERSION})")
    if meta.get("units") != units:
        raise FormatError(path, f"deltas in {meta.get('units')!r} but rig.json says {units!r}")
    if stored != list(controls):
        missing = [n for n in controls if n not in stored]
        extra = [n for n in stored if n not in controls]
        raise FormatError(path, "controls differ from rig.json's"
                          + (f"; missing {', '.join(missing)}" if missing else "")
                          + (f"; not in rig.json {', '.join(extra)}" if extra else "")
                          + ("" if missing or extra else "; same names in another order"))
    if B.dtype != np.float16 or B.shape != (len(stored), n_verts, 3):
        raise FormatError(path, f"B must be float16 ({len(stored)}, {n_verts}, 3) to match neutral.obj, "
                                f"got {B.dtype} {B.shape}")
    B = B.astype(np.float64)
    if not np.isfinite(B).all():
        raise FormatError(path, "B contains NaN or infinite values")
    return B
