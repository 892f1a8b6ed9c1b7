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

__all__ = ["Format", "register_format", "formats", "available_formats", "readable_suffixes", "load", "load_as",
           "load_rig", "save", "writer_options", "output_format", "curves_options"]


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


def readable_suffixes(*types: type) -> list[str]:
    """Suffixes of the files that can be read as one of ``types`` (``""`` = a folder)."""
    return sorted({s for f in FORMATS.values() for s in f.suffixes
                   if any(issubclass(r, t) or issubclass(t, r) for r in f.readable() for t in types)})


def _name_suffixes(path: Path) -> list[str]:
    """The suffixes a format may claim the name ``path`` by, most specific first:
    ``"t.livelink.csv"`` -> ``[".livelink.csv", ".csv"]``; no suffix is ``[""]`` (a folder)."""
    if not path.suffix:
        return [""]
    last, both = path.suffix.lower(), "".join(path.suffixes[-2:]).lower()
    return [both, last] if both != last else [last]


def _reader_for(path: Path) -> Format | None:
    """The format that reads ``path``: of the readers of its suffix, the one whose sniffer
    recognizes the content, else the suffix's default reader (the first without a sniffer)."""
    for suffix in [""] if path.is_dir() else _name_suffixes(path):
        readers = [f for f in FORMATS.values() if f.load and suffix in f.suffixes]
        fmt = next((f for f in readers if f.sniff and _sniffed(f, path)), None) or \
            next((f for f in readers if not f.sniff), None)
        if fmt is not None:
            return fmt
    return None


def _spelled(path: Path) -> str:
    """``path``'s suffix as the user wrote it, for messages (``a folder`` for one)."""
    return "a folder" if path.is_dir() else f"a {path.suffix} file" if path.suffix else "a file without a suffix"


def _listed(suffixes) -> str:
    return ", ".join(s for s in suffixes if s) + (" or a rig folder" if "" in suffixes else "")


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
        if path.is_file() and path.stat().st_size == 0:
            raise FormatError(path, "the file is empty (0 bytes)")
        if format is not None:
            fmt = _by_name(format)
        else:
            fmt = _reader_for(path)
            if fmt is None:
                written = [f.name for f in FORMATS.values() if f.save and set(f.suffixes) & set(_name_suffixes(path))]
                how = f"is written, not read, by crossmap (the {written[0]} format)" if written else \
                    "is no format crossmap reads"
                raise FormatError(path, f"{_spelled(path)} {how}; readable: {_listed(available_formats()['load'])}")
        if fmt.load is None:
            raise CrossmapError(f"the {fmt.name} format cannot be read")
        _check_options(fmt.load, options, 1, f"the {fmt.name} reader")
        return fmt.load(path, **options)


def load_as(path: str | os.PathLike, *types: type, what: str | None = None, **options):
    """Like :func:`load`, but the file must hold one of ``types``.

    ``what`` names them in messages (default: the type names): a folder, or a suffix no format of
    ``types`` reads, is refused before reading, with the suffixes that would do.
    """
    what = what or " or ".join(t.__name__ for t in types)
    path = Path(path)
    if path.exists() and "format" not in options:
        fmt = _reader_for(path)
        if fmt is None or not any(issubclass(r, t) or issubclass(t, r) for r in fmt.readable() for t in types):
            expected = _listed(readable_suffixes(*types))
            raise FormatError(path, f"{_spelled(path)} is not a {what}; expected a {what} file ({expected})"
                              if not path.is_dir() or "" not in readable_suffixes(*types) else
                              f"{_spelled(path)} is not a {what}; expected {expected}")
    obj = load(path, **options)
    if not isinstance(obj, types):
        raise FormatError(path, f"holds a {type(obj).__name__}, expected a {what}")
    return obj


def load_rig(path: str | os.PathLike, **options) -> Rig:
    """Like :func:`load`, but the file must hold a rig."""
    return load_as(path, Rig, what="rig", **options)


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
    for suffix in _name_suffixes(path):
        for fmt in FORMATS.values():
            if suffix in fmt.suffixes and fmt.saver(obj) is not None:
                return fmt
    ok = sorted({s or "(folder)" for f in FORMATS.values() if f.saver(obj) for s in f.suffixes})
    raise CrossmapError(f"cannot save a {kind} as {path.suffix or 'a folder'!r}; writable: {', '.join(ok) or 'none'}")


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


def output_format(kind: type, out, *, format: str | None = None) -> Format:
    """The format :func:`save` would write a ``kind`` (``Curves``, ``Capture``, ``Rig``) in at
    ``out``, checked before any work.

    Parameters
    ----------
    kind : type
    out : path or ``"-"`` (a stream, which needs ``format``)
    format : str, optional
        A format name: the writer, whatever the suffix says, unless the suffix is another
        format's (``x.c3d`` with ``format="trc"`` is refused).

    Raises
    ------
    CrossmapError
        An unknown suffix or format name, or one that cannot hold a ``kind``: the message names
        ``out`` and what writes a ``kind`` (suffixes and format names).
    """
    path = None if os.fspath(out) == "-" else Path(out)
    noun = "curves" if kind is Curves else f"a {kind.__name__.lower()}"
    writers = [f for f in FORMATS.values() if f.saver(kind) is not None]
    names = {s: [f.name for f in writers if s in f.suffixes] for s in sorted({s for f in writers for s in f.suffixes})}
    writable = "writable: " + ", ".join(f"{s or 'a folder'} ({', '.join(n)})" for s, n in names.items())
    if format is not None and (format not in FORMATS or FORMATS[format].saver(kind) is None):
        raise CrossmapError(f"{out}: no format {format!r} writes {noun}; {writable}")
    if format is None and path is None:
        raise CrossmapError(f"{out}: writing {noun} to a stream needs a format name; {writable}")
    try:
        fmt = _format_for_save(kind, path, format)
    except CrossmapError:
        raise CrossmapError(f"{out}: cannot write {noun} as "
                            f"{repr(path.suffix) if path.suffix else 'a file without a suffix'}; {writable}") from None
    if format is not None and path is not None and path.suffix:
        theirs = {f.name for f in FORMATS.values() if path.suffix.lower() in f.suffixes}
        ours = {s.rsplit(".", 1)[-1] for s in fmt.suffixes if s}
        if theirs and path.suffix.lower().lstrip(".") not in ours:
            raise CrossmapError(f"{out}: a {path.suffix} file is {' or '.join(sorted(theirs))}, not the {fmt.name} "
                                f"format; name it {', '.join(s for s in fmt.suffixes if s) or 'without a suffix'}")
    return fmt


def curves_options(out, *, format: str | None = None, rig=None, **flags) -> dict:
    """Writer options for curves at ``out`` from a command's flags, checked before any work.

    Parameters
    ----------
    out : path or ``"-"``
    format : str, optional
        A format name (``"livelink"``, ``"anim"``): the writer, whatever the suffix says, unless
        the suffix is another format's (``x.anim`` with ``format="glb"`` is refused).
    rig : Rig, optional
        Passed where the format embeds the mesh (glTF), and an error to lack there.
    **flags
        Writer options a command was given (``reduce``, ``time_unit``, ``node``); None means not
        given. One the writer does not take is an error naming the formats that take it.

    Returns
    -------
    dict
        Keyword arguments for :func:`save` (``format`` included when given).
    """
    path = None if os.fspath(out) == "-" else Path(out)
    fmt = output_format(Curves, out, format=format)
    params = _saver_params(fmt, Curves)
    what = Path(out).suffix if path is not None and format is None else f"the {fmt.name} format"
    options = {} if format is None else {"format": format}
    for name, value in flags.items():
        if value is None:
            continue
        if name not in params:
            takers = sorted({s for f in FORMATS.values() if name in _saver_params(f, Curves) for s in f.suffixes})
            described = "keyframe reduction" if name == "reduce" else f"the {name} option"
            raise CrossmapError(f"{out}: {described} applies to {', '.join(takers)}, not {what}")
        options[name] = value
    if "rig" in params:
        if rig is None and params["rig"].default is params["rig"].empty:
            raise CrossmapError(f"{out}: writing {what} needs the rig (its mesh and morph targets)")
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
