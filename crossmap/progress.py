"""The one progress convention: long loops iterate through :func:`track`.

Library functions that may run long take ``progress: bool = False`` and wrap their main loop in
``track(items, enabled=progress, ...)``; the command lines pass ``progress=not args.quiet``. The bar
goes to stderr (tqdm), so stdout stays parseable (``--json``), and it hides itself when stderr is
not a terminal.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

__all__ = ["track"]

T = TypeVar("T")


def track(items: Iterable[T], *, total: int | None = None, desc: str | None = None, unit: str = "it",
          enabled: bool = True) -> Iterator[T]:
    """Iterate over ``items``, showing a progress bar on stderr when ``enabled``.

    Parameters
    ----------
    items : iterable
    total : int, optional
        Number of items, when ``items`` has no ``len``.
    desc : str, optional
        What is being counted (``"takes"``, ``"EM"``).
    unit : str
    enabled : bool
        False shows nothing (a library default, or ``--quiet``).
    """
    if not enabled:
        return iter(items)
    from tqdm import tqdm

    # disable=None: tqdm hides the bar when stderr is not a terminal (logs, CI, pipes).
    return iter(tqdm(items, total=total, desc=desc, unit=unit, file=sys.stderr, disable=None,
                     dynamic_ncols=True, leave=False))
