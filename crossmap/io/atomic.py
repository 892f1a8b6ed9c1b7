"""Atomic writes: a reader never sees a half-written file, and a failed write leaves the old one.

This is the one place that writes files. Everything is written to a temporary sibling and moved
into place with ``os.replace``. New files get the permissions an ordinary ``open()`` would give
them (``0666`` / ``0777`` minus the umask), and a replaced file keeps its own, so a corpus or rig
written on shared studio storage is readable by the rest of the team. The parent folder must
exist: a mistyped output path is an error, not a new folder tree.
"""

from __future__ import annotations

import contextlib
import glob
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from crossmap.errors import CrossmapError, FileAccessError
from crossmap.validation import writing

__all__ = ["atomic_file", "atomic_dir", "scratch_file", "remove_leftovers"]


def _umask() -> int:
    """The process umask, read without changing it where the OS allows (Linux /proc)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _mode_for(path: Path, default: int) -> int:
    """Permissions for a new ``path``: those of the file it replaces, else ``default`` minus the umask."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        return default & ~_umask()


def _check_parent(path: Path) -> None:
    if not path.parent.is_dir():
        what = "is not a folder" if path.parent.exists() else "does not exist"
        raise FileAccessError(path, f"cannot write: the folder {path.parent} {what}")


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, mode: str = "wb") -> Iterator:
    """Open a temporary file next to ``path``; on success it replaces ``path`` in one step.

    ``mode`` is ``"wb"`` or ``"w"`` (UTF-8, newlines written as given).
    """
    path = Path(path)
    _check_parent(path)
    if path.is_dir():
        raise FileAccessError(path, "cannot write: it is a folder")
    with writing(path):
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, _mode_for(path, 0o666))
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8", "newline": ""})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        with writing(path):
            os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike, *, marker: str) -> Iterator[Path]:
    """Build a folder in a temporary sibling; on success it takes the place of ``path``.

    An existing ``path`` is only replaced when it is an empty folder or one holding ``marker``
    (a file every folder of this kind has, e.g. ``rig.json``), so a mistyped path can never
    wipe an unrelated folder or file.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise CrossmapError(f"{path}: exists and is not a folder; refusing to replace it")
    if path.is_dir() and any(path.iterdir()) and not (path / marker).exists():
        raise CrossmapError(f"{path}: folder is not empty and has no {marker}; refusing to replace it")
    _check_parent(path)
    with writing(path):
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        os.chmod(tmp, _mode_for(path, 0o777))
        yield tmp
        with writing(path):
            if path.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
                os.replace(path, old / "x")
                os.replace(tmp, path)
                shutil.rmtree(old)
            else:
                os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextlib.contextmanager
def scratch_file(suffix: str) -> Iterator[str]:
    """A private temporary file name, deleted afterwards, for libraries that write only to a name
    (ezc3d, praatio); the saver then copies its bytes into the output stream."""
    with tempfile.TemporaryDirectory(prefix="crossmap-") as folder:
        yield os.path.join(folder, "scratch" + suffix)


def remove_leftovers(path: str | os.PathLike) -> int:
    """Delete the temporaries a killed process left next to ``path`` (its ``.<name>.*.tmp``
    siblings, and a ``.old`` folder once ``path`` is back in place); returns how many.

    Only for a path no other process is writing: a batch calls it before it rewrites an output.
    """
    path = Path(path)
    pattern = os.path.join(glob.escape(str(path.parent)), f".{glob.escape(path.name)}.*")
    removed = 0
    for p in map(Path, glob.glob(pattern)):
        if p.suffix == ".tmp" or (p.suffix == ".old" and path.exists()):
            shutil.rmtree(p) if p.is_dir() else p.unlink(missing_ok=True)
            removed += 1
    return removed
