"""File formats: one module per format, merged here into one registry.

``load(path)`` and ``save(obj, path)`` dispatch on the suffix (a folder is an OBJ-folder rig);
``save(obj, path, format="livelink")`` picks a writer by name where one suffix has several.
Each format module ends with ``loaders = {suffix: load_fn}`` and ``savers = {(type, suffix): save_fn}``
(and optionally ``named_savers = {name: save_fn}``).
"""

from __future__ import annotations

import inspect
import os
from pathlib import Path

from ..errors import CrossmapError, FormatError
from ..rig import Rig
from . import c3d, curves_csv, gltf, livelink, npz, objdir, trc

__all__ = ["load", "load_as", "load_rig", "save", "available_formats"]

_MODULES = [objdir, gltf, npz, c3d, trc, curves_csv, livelink]
LOADERS = {suffix: fn for m in _MODULES for suffix, fn in getattr(m, "loaders", {}).items()}
SAVERS = {key: fn for m in _MODULES for key, fn in getattr(m, "savers", {}).items()}
NAMED_SAVERS = {name: fn for m in _MODULES for name, fn in getattr(m, "named_savers", {}).items()}


def _suffix(path: Path) -> str:
    return "" if path.is_dir() or not path.suffix else path.suffix.lower()


def available_formats() -> dict[str, list[str]]:
    """Suffixes that can be read, and per type those that can be written (``""`` = folder)."""
    written: dict[str, list[str]] = {}
    for cls, suffix in SAVERS:
        written.setdefault(cls.__name__, []).append(suffix)
    return {"load": sorted(LOADERS), **{f"save {k}": sorted(v) for k, v in written.items()}}


def load(path: str | os.PathLike, **options):
    """Read any supported file (or OBJ rig folder) into its crossmap object.

    ``options`` go to the format's reader (e.g. ``fps=`` for Live Link Face CSV).
    """
    path = Path(path)
    if not path.exists():
        raise FormatError(path, "no such file or folder")
    suffix = _suffix(path)
    if suffix not in LOADERS:
        known = ", ".join(s or "(folder)" for s in sorted(LOADERS))
        raise FormatError(path, f"unknown format {suffix!r}; readable: {known}")
    fn = LOADERS[suffix]
    accepted = set(inspect.signature(fn).parameters) - {"path"}
    if set(options) - accepted:
        raise CrossmapError(f"{suffix or 'folder'} reader takes no option(s) "
                            f"{', '.join(sorted(set(options) - accepted))}; it takes: {', '.join(accepted) or 'none'}")
    return fn(path, **options)


def load_as(path: str | os.PathLike, *types: type, **options):
    """Like :func:`load`, but the file must hold one of ``types``."""
    obj = load(path, **options)
    if not isinstance(obj, types):
        expected = " or ".join(t.__name__ for t in types)
        raise FormatError(path, f"holds a {type(obj).__name__}, expected a {expected}")
    return obj


def load_rig(path: str | os.PathLike) -> Rig:
    """Like :func:`load`, but the file must hold a rig."""
    return load_as(path, Rig)


def save(obj, path: str | os.PathLike, *, format: str | None = None) -> None:
    """Write ``obj`` in the format named by ``path``'s suffix (no suffix: an OBJ folder for rigs),
    or by ``format`` (one of :data:`NAMED_SAVERS`)."""
    path = Path(path)
    if format is not None:
        if format not in NAMED_SAVERS:
            raise CrossmapError(f"unknown format {format!r}; named formats: {', '.join(NAMED_SAVERS)}")
        NAMED_SAVERS[format](obj, path)
        return
    suffix = path.suffix.lower()
    fn = SAVERS.get((type(obj), suffix))
    if fn is None:
        ok = ", ".join(s or "(folder)" for c, s in SAVERS if c is type(obj))
        raise CrossmapError(f"cannot save a {type(obj).__name__} as {suffix or 'a folder'!r}; "
                            f"writable: {ok or 'none'}")
    fn(obj, path)
