"""Batch runs: one function over many inputs, in this process or on a dask.distributed cluster.

A batch is a list of :class:`Item` (an input path, or a tuple of paths, and the output path) and a
task ``fn(item) -> output path`` that reads the inputs and writes the output through
:func:`crossmap.io.save` (so every output appears in one step, or not at all). :func:`run_batch`
runs the task on every item and returns a :class:`BatchReport`: a failing item is reported with
its message and the others still finish. ``crossmap retarget DIR --out DIR2 --jobs N`` and
``dam align-batch`` are both this::

    items = plan(["captures/"], "out/", suffix=".glb", pattern="*.c3d")
    report = run_batch(functools.partial(retarget_one, mapping=path), items, jobs=4, resume=True,
                       progress=True)
    print(report.summary())

Where it runs: ``jobs=1`` without a scheduler runs in this process (no dask); ``jobs=N`` starts a
local cluster of N worker processes with one thread each (a task is numpy-bound and holds the
GIL between calls), no dashboard and quiet logs; ``scheduler="tcp://host:port"`` uses an existing
cluster, whose workers must import crossmap and see the same paths. For worker processes the task
must be picklable: a module-level function, or a :func:`functools.partial` of one. A script that
calls :func:`run_batch` with ``jobs > 1`` must do so under ``if __name__ == "__main__":`` (the
workers are spawned processes, as with :mod:`multiprocessing`).

Interruptions: Ctrl-C and SIGTERM stop the batch; finished outputs stay, the unfinished ones
leave nothing (an interrupted atomic write removes its temporary file; temporaries of a worker
or a process killed outright are removed before the item is run again). ``resume=True`` skips
the items whose output exists.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from crossmap.errors import CrossmapError
from crossmap.io.atomic import remove_leftovers
from crossmap.progress import track

__all__ = ["Item", "Failure", "BatchReport", "BatchInterrupted", "plan", "run_batch", "failure_message"]


@dataclass(frozen=True)
class Item:
    """One unit of a batch: what to read and what to write.

    Attributes
    ----------
    input : Path or tuple of Path
        A capture, or several files one task reads together (audio and transcript).
    output : Path
        The file the task writes; its existence marks the item as done for ``resume``.
    """

    input: Path | tuple[Path, ...]
    output: Path

    def __post_init__(self):
        inp = tuple(map(Path, self.input)) if isinstance(self.input, (tuple, list)) else Path(self.input)
        object.__setattr__(self, "input", inp)
        object.__setattr__(self, "output", Path(self.output))

    def describe(self) -> str:
        """The input as one string (paths joined by ``+``)."""
        return " + ".join(map(str, self.input)) if isinstance(self.input, tuple) else str(self.input)


@dataclass(frozen=True)
class Failure:
    """An item whose task raised: the item and the error's message."""

    item: Item
    message: str


@dataclass
class BatchReport:
    """What a batch did.

    Attributes
    ----------
    done : list of Item
        Items whose task wrote their output, in the order given.
    skipped : list of Item
        Items skipped because their output existed (``resume=True``).
    failed : list of Failure
        Items whose task raised, with the message (a crossmap error's own message, else the
        exception's type and message).
    elapsed : float
        Wall-clock seconds, including starting and stopping a local cluster.
    """

    done: list[Item] = field(default_factory=list)
    skipped: list[Item] = field(default_factory=list)
    failed: list[Failure] = field(default_factory=list)
    elapsed: float = 0.0

    @property
    def ok(self) -> bool:
        """True when no item failed."""
        return not self.failed

    def summary(self) -> str:
        """One line of counts, then one line per failure naming its input and the error."""
        head = (f"{len(self.done)} done, {len(self.skipped)} skipped, {len(self.failed)} failed "
                f"in {self.elapsed:.1f} s")
        lines = [head]
        for f in self.failed:  # a crossmap error already starts with the file it is about
            what = f.item.describe()
            lines.append(f"  failed: {f.message}" if f.message.startswith(what) else f"  failed: {what}: {f.message}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """A JSON-ready summary (for ``--json``)."""
        return {"done": [str(i.output) for i in self.done], "skipped": [str(i.output) for i in self.skipped],
                "failed": [{"input": f.item.describe(), "output": str(f.item.output), "error": f.message}
                           for f in self.failed],
                "elapsed_s": round(self.elapsed, 3)}


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_batch`, carrying the :class:`BatchReport` of what finished."""

    def __init__(self, report: BatchReport, total: int):
        super().__init__(f"{len(report.done)} of {total} items finished ({len(report.skipped)} skipped, "
                         f"{len(report.failed)} failed); the unfinished ones left nothing behind")
        self.report, self.total = report, total


def plan(inputs: str | os.PathLike | Iterable[str | os.PathLike], out: str | os.PathLike, *, suffix: str,
         pattern: str = "*") -> list[Item]:
    """Items for the files ``inputs`` names (folders contribute their files matching ``pattern``),
    each written to ``out/<input stem><suffix>``.

    Parameters
    ----------
    inputs : path or paths
        Files, or folders searched (not recursively) for ``pattern``.
    out : path
        The output folder (it need not exist yet; :func:`run_batch` checks it does).
    suffix : str
        The outputs' suffix, which picks their format (``".glb"``, ``".anim"``, ``".csv"``).
    pattern : str
        Glob for the files of a folder (``"*.c3d"``).
    """
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    files: list[Path] = []
    for p in map(Path, inputs):
        if p.is_dir():
            found = sorted(f for f in p.glob(pattern) if f.is_file())
            if not found:
                raise CrossmapError(f"{p}: no files matching {pattern!r} in this folder")
            files += found
        elif p.is_file():
            files.append(p)
        else:
            raise CrossmapError(f"{p}: no such file or folder")
    if not suffix.startswith("."):
        raise CrossmapError(f"suffix must start with '.', got {suffix!r}")
    items = [Item(f, Path(out) / (f.stem + suffix)) for f in files]
    _check_outputs(items, folders=False)
    return items


def failure_message(error: BaseException) -> str:
    """A crossmap error's message as it is (it names the file); any other error with its type."""
    if isinstance(error, CrossmapError):
        return str(error)
    return f"{type(error).__name__}: {error}"


def _attempt(fn: Callable[[Item], object], item: Item) -> str | None:
    """Run one task; None on success, else the failure's message (never raises an ordinary error,
    so no exception object has to survive pickling back from a worker)."""
    try:
        fn(item)
    except Exception as e:  # noqa: BLE001  (a batch reports every kind of failure and goes on)
        return failure_message(e)
    if not item.output.exists():
        return f"the task finished without writing {item.output}"
    return None


def _check_outputs(items: Sequence[Item], folders: bool = True) -> None:
    seen: dict[Path, Item] = {}
    for it in items:
        if it.output in seen:
            raise CrossmapError(f"{seen[it.output].describe()} and {it.describe()} would both write {it.output}")
        seen[it.output] = it
    if not folders:
        return
    missing = sorted({str(it.output.parent) for it in items if not it.output.parent.is_dir()})
    if missing:
        raise CrossmapError(f"output folder(s) do not exist: {', '.join(missing)}")


class _Terminated(BaseException):
    """SIGTERM while a batch runs, raised like KeyboardInterrupt so that writes unwind."""


@contextlib.contextmanager
def _sigterm_unwinds():
    """Turn SIGTERM into an exception while the batch runs, unless someone else handles it
    (the command line does); afterwards the process still dies of SIGTERM, as it was told."""
    ours = threading.current_thread() is threading.main_thread() \
        and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL

    def raise_terminated(signum, frame):
        raise _Terminated()

    if ours:
        signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    except _Terminated:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTERM)
        raise
    finally:
        if ours:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _run_here(fn, todo, record, progress: bool, desc: str) -> None:
    for i in track(range(len(todo)), desc=desc, unit="item", enabled=progress):
        record(i, _attempt(fn, todo[i]))


def _run_on_dask(fn, todo, record, jobs: int, scheduler: str | None, progress: bool, desc: str) -> None:
    import logging

    from dask.distributed import Client, LocalCluster, as_completed

    with contextlib.ExitStack() as stack:
        if scheduler is None:
            cluster = stack.enter_context(LocalCluster(
                n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None,
                silence_logs=logging.ERROR))
            client = stack.enter_context(Client(cluster))
        else:
            try:
                client = stack.enter_context(Client(scheduler, timeout="10s"))
            except (OSError, TimeoutError, ValueError) as e:
                raise CrossmapError(f"cannot reach the Dask scheduler at {scheduler!r} "
                                    f"({type(e).__name__}: {e})") from None
        futures = {client.submit(_attempt, fn, item, pure=False): i for i, item in enumerate(todo)}
        for future in track(as_completed(futures), total=len(futures), desc=desc, unit="item", enabled=progress):
            try:
                message = future.result()
            except Exception as e:  # noqa: BLE001  a worker that died (KilledWorker), or unpicklable task
                message = failure_message(e)
            record(futures[future], message)


def run_batch(fn: Callable[[Item], object], items: Iterable[Item], *, jobs: int = 1, scheduler: str | None = None,
              resume: bool = False, progress: bool = False, desc: str = "items") -> BatchReport:
    """Run ``fn`` on every item; failures are collected, not raised.

    Parameters
    ----------
    fn : callable ``fn(item) -> output path``
        Reads ``item.input`` and writes ``item.output`` through :func:`crossmap.io.save`.
        Picklable (module-level, or a ``functools.partial`` of one) when it runs on workers.
    items : iterable of Item (or ``(input, output)`` pairs)
    jobs : int >= 1
        Worker processes of the local cluster; 1 runs in this process without dask.
    scheduler : str, optional
        Address of a running Dask scheduler (``"tcp://host:6786"``) to run on instead.
    resume : bool
        Skip items whose output exists (finished by an earlier, interrupted run).
    progress : bool
        A progress bar over the items (:func:`crossmap.progress.track`).
    desc : str
        What the bar counts (``"takes"``).

    Returns
    -------
    BatchReport
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise CrossmapError(f"jobs must be a whole number >= 1, got {jobs!r}")
    items = [it if isinstance(it, Item) else Item(*it) for it in items]
    _check_outputs(items)
    start = time.perf_counter()
    report = BatchReport()
    todo = []
    for it in items:
        (report.skipped if resume and it.output.exists() else todo).append(it)
    for it in todo:
        remove_leftovers(it.output)
    results: dict[int, str | None] = {}

    def record(i: int, message: str | None) -> None:
        results[i] = message

    local = scheduler is None
    with _sigterm_unwinds():
        try:
            if local and jobs == 1:
                _run_here(fn, todo, record, progress, desc)
            else:
                _run_on_dask(fn, todo, record, jobs, scheduler, progress, desc)
        except KeyboardInterrupt as e:
            if isinstance(e, BatchInterrupted):
                raise
            raise BatchInterrupted(_collect(report, todo, results, start), len(items)) from None
        finally:
            if local:  # the local workers are gone by now: what they left unfinished goes too
                for i, it in enumerate(todo):
                    if i not in results:
                        remove_leftovers(it.output)
    return _collect(report, todo, results, start)


def _collect(report: BatchReport, todo, results: dict, start: float) -> BatchReport:
    """``report`` with the outcome of every item of ``todo`` that has one."""
    for i, it in enumerate(todo):
        if i not in results:
            continue
        if results[i] is None:
            report.done.append(it)
        else:
            report.failed.append(Failure(it, results[i]))
    report.elapsed = time.perf_counter() - start
    return report
