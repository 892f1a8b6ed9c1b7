"""Exceptions raised by crossmap.

Every error about user input derives from :class:`CrossmapError` (itself a ``ValueError``), so a
pipeline can catch one class and the CLI can turn it into one line and exit code 2.
"""

from __future__ import annotations

import os

__all__ = ["CrossmapError", "FormatError", "RigError", "CaptureError"]


class CrossmapError(ValueError):
    """Bad input to crossmap: the message names the argument or file and what was expected."""


class FormatError(CrossmapError):
    """A file could not be read or written in the format its suffix promises.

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


class RigError(CrossmapError):
    """A rig's arrays are inconsistent (shapes, NaN, names, ranges, sites)."""


class CaptureError(CrossmapError):
    """A capture's arrays are inconsistent (shapes, labels, fps, units)."""
