"""Batch speed: 20 virtual-actor takes with ``jobs=2`` (a local dask cluster) against ``jobs=1``.

The task is the real one, what ``crossmap retarget takes/ --rig meshes/tilly --keys keys.json
--out curves/ --jobs N`` runs per take (:func:`crossmap.retarget.job.batch_task`): read the take's
C3D, stabilize, solve the key-face route (the mapper is fitted once per process on the corpus'
``keys.c3d``), write the curves CSV. ``--task module:function`` runs another
``fn(item) -> output path`` (``item.input`` the capture).

Both runs include everything the user waits for (the dask run starts and stops its cluster);
the cluster's start-up alone is measured too. The two are run alternately ``--repeat`` times and
the fastest of each counts, because the machine is shared. BLAS is pinned to one thread in this process (the
dask workers are pinned by distributed), so jobs=1 is one core against two.

    .venv/bin/python benchmarks/bench_batch.py            # prints the ratio
    .venv/bin/python benchmarks/bench_batch.py --append   # and appends it to benchmarks/RESULTS.md
    .venv/bin/python benchmarks/bench_batch.py --join 8   # 20 items of ~55 s of capture each
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"

import argparse  # noqa: E402  (after the thread pinning, which must precede numpy)
import datetime  # noqa: E402
import functools  # noqa: E402
import importlib  # noqa: E402
import logging  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import crossmap  # noqa: E402
from crossmap.batch import Item, run_batch  # noqa: E402

N_TAKES = 20
RESULTS = Path(__file__).with_name("RESULTS.md")


def _load_task(spec: str):
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def _joined(takes, join: int, folder: Path) -> list[Path]:
    """Item ``i`` is takes ``i, i+1, ... i+join-1`` (cyclically) end to end, as one capture."""
    folder.mkdir()
    captures = [crossmap.load(p) for p in takes]
    out = []
    for i in range(len(takes)):
        parts = [captures[(i + j) % len(takes)] for j in range(join)]
        joined = crossmap.Capture(np.concatenate([c.points for c in parts]), parts[0].labels, parts[0].fps, "mm")
        crossmap.save(joined, folder / f"item{i:02d}.c3d")
        out.append(folder / f"item{i:02d}.c3d")
    return out


def _cluster_startup(jobs: int) -> float:
    from dask.distributed import Client, LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(n_workers=jobs, threads_per_worker=1, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster):
        pass
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", help="module:function to run per take instead of the retarget task")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3, help="runs of each; the fastest counts")
    parser.add_argument("--append", action="store_true", help="append the result to benchmarks/RESULTS.md")
    parser.add_argument("--join", type=int, default=1,
                        help="each of the 20 batch items joins this many corpus takes into one capture "
                             "(longer takes: the workers' fixed start-up weighs less)")
    args = parser.parse_args()
    # by module name, not from __main__: workers then import it (and keep its rig cache) instead
    # of receiving a pickled copy of the function, and with it an empty cache, with every task
    custom = _load_task(args.task) if args.task else None

    from dam.actor.takes import write_corpus
    from crossmap.characters import load_character

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        write_corpus(tmp / "corpus", n_takes=N_TAKES, seed=0, character=load_character("tilly"),
                     actor=load_character("actor"), character_name="tilly", actor_name="actor")
        t_corpus = time.perf_counter() - t0
        takes = sorted((tmp / "corpus" / "takes").glob("*.c3d"))
        if args.join > 1:
            takes = _joined(takes, args.join, tmp / "joined")
        from crossmap.retarget.job import RetargetJob, batch_task

        task = custom or functools.partial(batch_task, job=RetargetJob(
            rig=str(Path(__file__).resolve().parents[1] / "meshes" / "tilly"), keys=str(tmp / "corpus" / "keys.json")))
        seconds = sum(crossmap.load(p).duration for p in takes)
        times = {1: [], args.jobs: []}
        load = os.getloadavg()[0]
        for r in range(args.repeat):  # alternate, so a neighbour's burst of work hits both alike
            for jobs in times:
                out = tmp / f"out{jobs}-{r}"
                out.mkdir()
                items = [Item(p, out / (p.stem + ".csv")) for p in takes]
                report = run_batch(task, items, jobs=jobs)
                assert report.ok and len(report.done) == N_TAKES, report.summary()
                times[jobs].append(report.elapsed)
        startup = min(_cluster_startup(args.jobs) for _ in range(args.repeat))
        times = {jobs: min(t) for jobs, t in times.items()}
    ratio = times[1] / times[args.jobs]
    name = args.task or "crossmap.retarget.job.batch_task (C3D -> key-face route on tilly -> curves CSV)"
    print(f"corpus of {N_TAKES} takes written in {t_corpus:.1f} s; {N_TAKES} items of {args.join} take(s) each, "
          f"{seconds:.0f} s of capture")
    print(f"task: {name}; best of {args.repeat}; load average before: {load:.2f} on {os.cpu_count()} cores")
    print(f"jobs=1 (in-process): {times[1]:6.2f} s   ({times[1] / N_TAKES:.2f} s per take)")
    print(f"jobs={args.jobs} (LocalCluster): {times[args.jobs]:6.2f} s   of which cluster start/stop ~{startup:.2f} s")
    print(f"ratio jobs=1 time / jobs={args.jobs} time: {ratio:.2f}  "
          f"(without cluster start-up: {times[1] / max(times[args.jobs] - startup, 1e-9):.2f}x)")
    if args.append:
        with open(RESULTS, "a", encoding="utf-8") as f:
            f.write(f"\n## Batch runner, jobs={args.jobs} vs jobs=1 — `benchmarks/bench_batch.py` "
                    f"({datetime.date.today().isoformat()})\n\n"
                    f"{N_TAKES} items of {args.join} virtual-actor take(s) each ({seconds:.0f} s of capture, seed 0). "
                    f"Task: {name}. "
                    f"Best of {args.repeat} alternating runs; load average {load:.2f} on {os.cpu_count()} "
                    "cores before the runs (the machine is shared).\n\n"
                    "| run | wall time |\n|---|---|\n"
                    f"| jobs=1, in-process | {times[1]:.2f} s |\n"
                    f"| jobs={args.jobs}, LocalCluster ({args.jobs} processes x 1 thread) | {times[args.jobs]:.2f} s "
                    f"(cluster start/stop ~{startup:.2f} s) |\n\n"
                    f"Ratio (jobs=1 time / jobs={args.jobs} time, start-up included): **{ratio:.2f}**; "
                    f"without the cluster's start-up: {times[1] / max(times[args.jobs] - startup, 1e-9):.2f} "
                    f"(`.venv/bin/python benchmarks/bench_batch.py --join {args.join} --append`).\n")


if __name__ == "__main__":
    main()
