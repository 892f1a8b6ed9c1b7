"""The format registry: what each format is called, its suffixes, and its reader and writers."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

__all__ = ["Format", "FORMATS", "register_format"]


@dataclass(frozen=True)
class Format:
    """One file format.

    Attributes
    ----------
    name : str
        What ``format=`` calls it (``"c3d"``, ``"livelink"``).
    suffixes : tuple of str
        Lower-case suffixes with the dot (``".c3d"``); ``""`` is a folder.
    load : callable, optional
        ``load(path, **options) -> obj``.
    save : mapping type -> callable
        ``save(obj, stream, **options)`` per type it can hold.
    binary : bool
        Whether the savers' stream takes bytes (else text: UTF-8, newlines as written).
    folder : bool
        Saved as a folder: the saver gets the temporary folder ``Path`` to fill.
    marker : str
        For folders: the file every such folder holds, so only those are ever replaced.
    sniff : callable, optional
        ``sniff(path) -> bool``: the file is in this format, judged by its content. Reading a
        suffix several formats share asks their sniffers first (a ``.npz`` holding
        ``landmarks`` is MediaPipe's, not crossmap's own); without a match the suffix's default
        (first registered) reader reads it.
    reads : tuple of type
        What the reader returns, where that is not what the format saves (``.glb`` saves
        animations but reads rigs); empty: the types of ``save``.
    """

    name: str
    suffixes: tuple[str, ...]
    load: Callable | None = None
    save: Mapping[type, Callable] = field(default_factory=dict)
    binary: bool = True
    folder: bool = False
    marker: str = ""
    sniff: Callable | None = None
    reads: tuple[type, ...] = ()

    def readable(self) -> tuple[type, ...]:
        """The types the reader may return (none without a reader)."""
        if self.load is None:
            return ()
        return self.reads or tuple(self.save)

    def saver(self, obj) -> Callable | None:
        """The saver for ``obj``'s type, or for ``obj`` itself when it is a type (or its nearest base
        class), or None."""
        for cls in (obj if isinstance(obj, type) else type(obj)).__mro__:
            if cls in self.save:
                return self.save[cls]
        return None


#: name -> Format, in registration order (the first format registered for a suffix is its default)
FORMATS: dict[str, Format] = {}


def register_format(name: str, suffixes, *, load: Callable | None = None, save: Mapping | None = None,
                    binary: bool = True, folder: bool = False, marker: str = "", reads=(),
                    sniff: Callable | None = None) -> Format:
    """Add a format to the registry (or replace the one with the same ``name``).

    Parameters
    ----------
    name : str
    suffixes : sequence of str
        E.g. ``[".textgrid"]``, or a compound one (``".livelink.csv"``, which wins over
        ``".csv"``); matched case-insensitively.
    load : callable ``load(path, **options) -> obj``, optional
    save : mapping ``{type: save(obj, stream, **options)}``, optional
    binary, folder, marker, reads, sniff : see :class:`Format`
    """
    fmt = Format(name, tuple(s.lower() for s in suffixes), load, dict(save or {}), binary, folder, marker,
                 sniff=sniff, reads=tuple(reads))
    FORMATS[name] = fmt
    return fmt
