"""File formats: one module per format, merged here into one registry.

``load(path)`` and ``save(obj, path, **options)`` dispatch on the suffix (a folder is an OBJ-folder
rig), or on ``format=`` where one suffix has several formats (``.csv``: curves or Live Link Face;
``.json``: curves or key faces, told apart by the document's ``format`` field when reading).
A format may also recognize its files by content (``sniff``): MediaPipe Face Mesh ``.npz`` and
``.json`` landmark tracks and OpenFace ``.csv`` files are read as captures that way.
Each format module ends by registering its formats with :func:`register_format`; other packages
add theirs the same way (``dam`` registers TextGrid).

A saver writes to a stream: ``save(obj, stream, **options)``. :func:`save` checks the options
against the saver's signature, opens the output once (an atomic file, or stdout for ``"-"``) and
hands the saver the stream, so no saver writes files itself. A folder format's saver gets the
temporary folder to fill instead of a stream.
"""

from __future__ import annotations

import contextlib
import inspect
import io
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path

from crossmap.errors import CrossmapError, FileAccessError, FormatError
from crossmap.core.curves import Curves
from crossmap.core.rig import Rig
from crossmap.validation import reading, writing
from crossmap.io.atomic import atomic_dir, atomic_file
from crossmap.io.registry import FORMATS, Format, register_format

__all__ = ["Format", "register_format", "formats", "available_formats", "load", "load_as", "load_rig",
           "save", "writer_options", "curves_options"]


def formats() -> list[Format]:
    """Every registered format."""
    return list(FORMATS.values())


def available_formats() -> dict[str, list[str]]:
    """Suffixes that can be read, and per type those that can be written (``""`` = folder)."""
    read = sorted({s for f in FORMATS.values() if f.load for s in f.suffixes})
    written: dict[str, set[str]] = {}
    for f in FORMATS.values():
        for cls in f.save:
            written.setdefault(cls.__name__, set()).update(f.suffixes)
    return {"load": read, **{f"save {k}": sorted(v) for k, v in written.items()}}


def _suffix(path: Path) -> str:
    return "" if path.is_dir() or not path.suffix else path.suffix.lower()


def _by_name(name: str) -> Format:
    if name not in FORMATS:
        raise CrossmapError(f"unknown format {name!r}; formats: {', '.join(FORMATS)}")
    return FORMATS[name]


def _check_options(fn: Callable, options: Mapping, skip: int, what: str) -> None:
    """``options`` must be keyword parameters of ``fn`` beyond its first ``skip`` parameters."""
    params = list(inspect.signature(fn).parameters.values())[skip:]
    accepted = [p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise CrossmapError(f"{what} takes no option(s) {', '.join(unknown)}; "
                            f"it takes: {', '.join(accepted) or 'none'}")
    missing = [p.name for p in params if p.default is p.empty and p.name not in options
               and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if missing:
        raise CrossmapError(f"{what} needs the option(s) {', '.join(missing)}")


def load(path: str | os.PathLike, *, format: str | None = None, **options):
    """Read any supported file (or OBJ rig folder) into its crossmap object.

    ``options`` go to the format's reader (e.g. ``fps=`` for Live Link Face CSV, ``units=`` to
    override the units a file says it is in). Every error names the path: a
    :class:`FileAccessError` when the operating system refuses, a :class:`FormatError` when the
    content is wrong.
    """
    path = Path(path)
    with reading(path):
        if not path.exists():
            raise FileAccessError(path, "no such file or folder")
        if format is not None:
            fmt = _by_name(format)
        else:
            suffix = _suffix(path)
            readers = [f for f in FORMATS.values() if f.load and suffix in f.suffixes]
            fmt = next((f for f in readers if f.sniff and _sniffed(f, path)), None) or \
                next((f for f in readers if not f.sniff), None)
            if fmt is None:
                known = ", ".join(s or "(folder)" for s in available_formats()["load"])
                raise FormatError(path, f"unknown format {suffix!r}; readable: {known}")
        if fmt.load is None:
            raise CrossmapError(f"the {fmt.name} format cannot be read")
        _check_options(fmt.load, options, 1, f"the {fmt.name} reader")
        return fmt.load(path, **options)


def load_as(path: str | os.PathLike, *types: type, **options):
    """Like :func:`load`, but the file must hold one of ``types``."""
    obj = load(path, **options)
    if not isinstance(obj, types):
        expected = " or ".join(t.__name__ for t in types)
        raise FormatError(path, f"holds a {type(obj).__name__}, expected a {expected}")
    return obj


def load_rig(path: str | os.PathLike, **options) -> Rig:
    """Like :func:`load`, but the file must hold a rig."""
    return load_as(path, Rig, **options)


def _sniffed(fmt: Format, path: Path) -> bool:
    """Whether ``fmt``'s sniffer recognizes ``path``; a file it cannot even open is left to the
    default reader, whose error names the file."""
    try:
        return bool(fmt.sniff(path))
    except (OSError, ValueError):
        return False


def _format_for_save(obj, path: Path | None, format: str | None) -> Format:
    kind = (obj if isinstance(obj, type) else type(obj)).__name__
    if format is not None:
        fmt = _by_name(format)
        if fmt.saver(obj) is None:
            holds = ", ".join(c.__name__ for c in fmt.save) or "nothing"
            raise CrossmapError(f"the {fmt.name} format cannot hold a {kind}; it writes {holds}")
        return fmt
    if path is None:
        raise CrossmapError("writing to a stream needs format=; formats: " + ", ".join(FORMATS))
    suffix = path.suffix.lower()
    for fmt in FORMATS.values():
        if suffix in fmt.suffixes and fmt.saver(obj) is not None:
            return fmt
    ok = sorted({s or "(folder)" for f in FORMATS.values() if f.saver(obj) for s in f.suffixes})
    raise CrossmapError(f"cannot save a {kind} as {suffix or 'a folder'!r}; writable: {', '.join(ok) or 'none'}")


def writer_options(obj, path, *, format: str | None = None) -> tuple[set[str], set[str]]:
    """The options the writer :func:`save` would pick for ``obj`` (an object or a type) at ``path``
    takes, and those it needs.

    For checking a command's flags before any work: ``.glb`` needs ``rig``, ``.anim`` takes
    ``reduce`` and ``.csv`` does not. Raises :class:`CrossmapError` when nothing writes ``obj`` there.

    Returns
    -------
    accepted, required : sets of option names
    """
    path = None if path is None or os.fspath(path) == "-" else Path(path)
    params = _saver_params(_format_for_save(obj, path, format), obj)
    return set(params), {name for name, p in params.items() if p.default is p.empty}


def _saver_params(fmt: Format, obj) -> dict:
    """The keyword options of ``fmt``'s writer for ``obj`` (none when it cannot write it)."""
    fn = fmt.saver(obj)
    if fn is None:
        return {}
    return {p.name: p for p in list(inspect.signature(fn).parameters.values())[2:]
            if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}


def curves_options(out, *, reduce: float | None = None, rig=None) -> dict:
    """Writer options for curves at ``out`` from a command's flags, checked before any work.

    ``reduce`` (key-reduction tolerance) is an error where the format keeps every frame (CSV);
    ``rig`` is passed where the format embeds the mesh (glTF) and is an error to lack there.
    """
    try:
        accepted, required = writer_options(Curves, out)
    except CrossmapError:
        writable = [s for s in available_formats().get("save Curves", []) if s]
        raise CrossmapError(f"{out}: cannot write curves as {Path(out).suffix or 'no suffix'!r}; "
                            f"writable: {', '.join(writable)}") from None
    options = {}
    if reduce is not None:
        if "reduce" not in accepted:
            reducing = [s for f in FORMATS.values() if "reduce" in _saver_params(f, Curves) for s in f.suffixes]
            raise CrossmapError(f"{out}: keyframe reduction applies to {', '.join(reducing)}, not {Path(out).suffix}")
        options["reduce"] = reduce
    if "rig" in accepted:
        if rig is None and "rig" in required:
            raise CrossmapError(f"{out}: writing {Path(out).suffix} needs the rig (its mesh and morph targets)")
        if rig is not None:
            options["rig"] = rig
    return options


def save(obj, path, *, format: str | None = None, **options) -> None:
    """Write ``obj`` to ``path`` in the format its suffix names, or the one named ``format``.

    Parameters
    ----------
    obj : Rig, Capture, Curves, or any type a registered format can hold
    path : path-like, ``"-"`` (stdout), or an open stream
        A path is written atomically; its folder must exist. No suffix means an OBJ folder for a
        rig. Streams and ``"-"`` need ``format``.
    format : str, optional
        A registered format name (``"livelink"``, ``"curves-csv"``, ``"glb"`` ...).
    **options
        Passed to the format's saver and checked against its signature
        (e.g. ``save(curves, "take.glb", rig=rig)``).
    """
    if isinstance(path, (str, os.PathLike)) and os.fspath(path) != "-":
        path = Path(path)
        fmt = _format_for_save(obj, path, format)
        fn = fmt.saver(obj)
        _check_options(fn, options, 2, f"the {fmt.name} writer")
        with writing(path):
            if fmt.folder:
                with atomic_dir(path, marker=fmt.marker) as tmp:
                    fn(obj, tmp, **options)
            else:
                with atomic_file(path, "wb" if fmt.binary else "w") as stream:
                    fn(obj, stream, **options)
        return
    fmt = _format_for_save(obj, None, format)
    if fmt.folder:
        raise CrossmapError(f"the {fmt.name} format is a folder and cannot be written to a stream")
    fn = fmt.saver(obj)
    _check_options(fn, options, 2, f"the {fmt.name} writer")
    with _stream_for(sys.stdout if isinstance(path, (str, os.PathLike)) else path, fmt.binary) as out:
        fn(obj, out, **options)


@contextlib.contextmanager
def _stream_for(stream, binary: bool):
    """``stream`` as the kind of stream a saver expects, flushed and left open afterwards."""
    is_text = isinstance(stream, io.TextIOBase)
    if binary and is_text:
        stream.flush()
        yield stream.buffer
        stream.buffer.flush()
    elif not binary and not is_text:
        wrapper = io.TextIOWrapper(stream, encoding="utf-8", newline="")
        yield wrapper
        wrapper.flush()
        wrapper.detach()
    else:
        yield stream
        stream.flush()


# The built-in formats register themselves on import; the order is each suffix's default.
from crossmap.io import objdir, gltf, npz, c3d, trc, curves_csv, livelink, curves_json, keys, anim  # noqa: E402,F401
from crossmap.io import mediapipe, openface  # noqa: E402,F401  (content-sniffed; after each suffix's default)
