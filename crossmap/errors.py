"""Exceptions and warnings raised by crossmap.

Every error about user input derives from :class:`CrossmapError` (itself a ``ValueError``), so a
pipeline can catch one class and the CLI can turn it into one line and exit code 2.
"""

from __future__ import annotations

import os

__all__ = ["CrossmapError", "FormatError", "FileAccessError", "RigError", "CaptureError", "CurvesError",
           "CorrespondenceWarning", "StabilizeWarning"]


class CrossmapError(ValueError):
    """Bad input to crossmap: the message names the argument or file and what was expected."""


class FormatError(CrossmapError):
    """A file or folder could not be read or written as its format promises.

    Parameters
    ----------
    path : path-like
        The file (or folder) at fault; it leads the message.
    message : str
        What was wrong and what was expected.
    """

    def __init__(self, path: str | os.PathLike, message: str):
        self.path = os.fspath(path)
        super().__init__(f"{self.path}: {message}")


class FileAccessError(FormatError):
    """The operating system refused to read or write a path (missing, permissions, not a folder)."""

    @classmethod
    def from_os_error(cls, path: str | os.PathLike, error: OSError, doing: str) -> "FileAccessError":
        """``doing`` is ``"read"`` or ``"write"``; the message says why the OS refused."""
        reason = error.strerror or str(error) or type(error).__name__
        where = error.filename if error.filename not in (None, os.fspath(path)) else None
        return cls(path, f"cannot {doing}: {reason}" + (f" ({where})" if where else ""))


class RigError(CrossmapError):
    """A rig's arrays are inconsistent (shapes, NaN, names, ranges, sites)."""


class CaptureError(CrossmapError):
    """A capture's arrays are inconsistent (shapes, labels, fps, units)."""


class CurvesError(CrossmapError):
    """Control curves are inconsistent (shapes, NaN, names, fps)."""


class CorrespondenceWarning(UserWarning):
    """Capture markers that were left out of the correspondence, or a poor alignment."""


class StabilizeWarning(UserWarning):
    """Frames whose head pose could not be fitted and was interpolated from their neighbours."""
