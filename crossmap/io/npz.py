"""NPZ files for crossmap objects: arrays plus one JSON metadata string, never pickle.

Each file holds ``meta`` (a JSON string with ``kind``, ``format_version`` and the object's scalar
fields) beside its arrays; loading uses ``allow_pickle=False``. Kinds are registered in
:data:`KINDS` (:func:`register_kind`) by the modules that own the object types.

A file may be read before the module that owns its kind was imported (``crossmap.load`` on a
fitted mapper, or on a model file of another package). Such modules are named, without this
layer knowing them, by entry points of the group :data:`KIND_MODULES` in their distribution's
metadata (``pyproject.toml``: ``[project.entry-points."crossmap.npz_kinds"] mapper =
"crossmap.mapper.file"``); reading an unknown kind imports the module its entry point names, which
registers the kind.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from collections.abc import Callable
from importlib.metadata import entry_points
from pathlib import Path

import numpy as np

from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.errors import CrossmapError, FormatError
from crossmap.core.rig import Rig, Sites
from crossmap.validation import reading
from crossmap.io.registry import FORMATS, register_format

__all__ = ["load_npz", "save_npz", "register_kind", "KIND_MODULES"]

FORMAT_VERSION = 1

#: kind -> (type, to_arrays(obj) -> (meta, arrays), from_arrays(meta, arrays) -> obj)
KINDS: dict[str, tuple[type, Callable, Callable]] = {}
#: kinds stored without compression: dense float time series, which zlib shrinks little at ~20x
#: the write time (synthesized, 68,190 frames x 16 controls: 9%, 0.27 against 0.012 s; a
#: retargeted take with many values on a bound: 23%)
_STORED = {"curves"}
#: entry-point group naming, per kind, the module that registers it on import
KIND_MODULES = "crossmap.npz_kinds"


def register_kind(kind: str, cls: type, to_arrays: Callable, from_arrays: Callable) -> None:
    """Let NPZ files hold ``cls``: ``to_arrays(obj) -> (meta, arrays)`` and
    ``from_arrays(meta, arrays) -> obj``, ``meta`` a JSON-ready dict of scalars."""
    KINDS[kind] = (cls, to_arrays, from_arrays)
    FORMATS["npz"].save[cls] = save_npz


def save_npz(obj, stream) -> None:
    """Write ``obj`` (a registered type) to a binary stream."""
    kind = next((k for k, (cls, _, _) in KINDS.items() if type(obj) is cls), None)
    if kind is None:
        raise CrossmapError(f"cannot save a {type(obj).__name__} as NPZ")
    meta, arrays = KINDS[kind][1](obj)
    meta = {"kind": kind, "format_version": FORMAT_VERSION, **meta}
    write = np.savez if kind in _STORED else np.savez_compressed
    write(stream, meta=np.array(json.dumps(meta)), **arrays)


def load_npz(path: str | Path):
    """Read a crossmap NPZ file into the object type recorded in its metadata."""
    path = Path(path)
    with reading(path):
        path.open("rb").close()  # an unreadable file is an access error, not a format error
    try:
        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z.files:
                raise FormatError(path, "not a crossmap NPZ file (no 'meta' entry)")
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in z.files if k != "meta"}
    except FormatError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, NotImplementedError) as e:
        raise FormatError(path, f"not a readable NPZ file ({e})") from None
    kind = meta.get("kind")
    if kind not in KINDS:  # registered by a module not imported yet
        for entry in entry_points(group=KIND_MODULES, name=str(kind)):
            entry.load()
    if kind not in KINDS:
        raise FormatError(path, f"unknown kind {kind!r}; expected one of {', '.join(KINDS)}")
    if int(meta.get("format_version", 0)) > FORMAT_VERSION:
        raise FormatError(path, f"format_version {meta['format_version']} is newer than supported")
    try:
        return KINDS[kind][2](meta, arrays)
    except KeyError as e:
        raise FormatError(path, f"{kind} file lacks the array {e}") from None
    except CrossmapError as e:
        raise FormatError(path, str(e)) from None
    except (ValueError, TypeError, IndexError) as e:  # arrays of the wrong shape or type
        raise FormatError(path, f"malformed {kind} arrays ({e})") from None


def _rig_to_arrays(rig: Rig):
    arrays = {"V": rig.V, "F": rig.F, "B": rig.B, "ranges": rig.ranges,
              "names": np.array(rig.controls, dtype=str), "site_labels": np.array(rig.sites.labels, dtype=str),
              "site_faces": rig.sites.faces, "site_bary": rig.sites.bary}
    arrays |= {f"region_{k}": v for k, v in rig.regions.items()}
    return {"units": rig.units, "regions": list(rig.regions)}, arrays


def _rig_from_arrays(meta, a) -> Rig:
    sites = Sites(tuple(a["site_labels"].tolist()), a["site_faces"], a["site_bary"].reshape(-1, a["F"].shape[1]))
    regions = {k: a[f"region_{k}"] for k in meta.get("regions", [])}
    return Rig(a["V"], a["F"], a["B"], a["names"].tolist(), ranges=a["ranges"], regions=regions,
               sites=sites, units=meta.get("units", "cm"))


register_format("npz", [".npz"], load=load_npz)
register_kind("rig", Rig, _rig_to_arrays, _rig_from_arrays)
register_kind(
    "capture", Capture,
    lambda c: ({"fps": c.fps, "units": c.units, "start": c.start},
               {"points": c.points, "labels": np.array(c.labels, dtype=str)}),
    lambda m, a: Capture(a["points"], a["labels"].tolist(), m["fps"], m["units"], m.get("start", 0.0)))
register_kind(
    "curves", Curves,
    lambda c: ({"fps": c.fps, "start": c.start}, {"values": c.values, "names": np.array(c.controls, dtype=str)}),
    lambda m, a: Curves(a["values"], a["names"].tolist(), m["fps"], m.get("start", 0.0)))
