"""Batch speed: 20 virtual-actor takes with ``jobs=2`` (a local dask cluster) against ``jobs=1``.

Until ``crossmap retarget`` exists the task is a stand-in built from real crossmap work on the
same files a retarget reads: load the take's capture (C3D) and its actor curves (CSV), pose the
``actor`` rig at every frame with ``Rig.iter_evaluate`` and measure how far the rig's marker sites
are from the captured markers (the quantity a retarget minimizes), then export the curves as an
animated ``.glb`` of the actor rig. Point ``--task module:function`` at the real retarget task
(``fn(item) -> output path``, ``item.input = (capture, actor curves)``) when it lands.

Both runs include everything the user waits for (the dask run starts and stops its cluster);
the cluster's start-up alone is measured too. The two are run alternately ``--repeat`` times and
the fastest of each counts, because the machine is shared. BLAS is pinned to one thread in this process (the
dask workers are pinned by distributed), so jobs=1 is one core against two.

    .venv/bin/python benchmarks/bench_batch.py            # prints the ratio
    .venv/bin/python benchmarks/bench_batch.py --append   # and appends it to benchmarks/RESULTS.md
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
from crossmap.validation import convert_units  # noqa: E402

N_TAKES = 20
RESULTS = Path(__file__).with_name("RESULTS.md")


@functools.lru_cache(maxsize=1)
def _actor():
    from crossmap.characters import load_character

    return load_character("actor")


def standin_task(item: Item) -> Path:
    """Capture + actor curves -> marker residual of the posed actor rig, and an animated .glb."""
    capture_path, curves_path = item.input
    rig = _actor()
    capture = crossmap.load(capture_path)
    curves = crossmap.load(curves_path)
    w = curves.select(rig.names).values
    X = convert_units(capture.points, capture.units, rig.units)
    sites = np.empty((len(w), len(rig.sites), 3))
    basis = rig.site_basis()
    for frames, V in rig.iter_evaluate(w, chunk=128):
        # sites from the posed vertices (barycentric), checked against the linear site basis
        sites[frames] = np.einsum("sc,fscd->fsd", rig.sites.bary, V[:, rig.F[rig.sites.faces]])
    assert np.allclose(sites, rig.site_neutral() + np.einsum("fk,ksd->fsd", w, basis), atol=1e-9)
    index = [capture.labels.index(label) for label in rig.sites.labels if label in capture.labels]
    residual = sites[:, [rig.sites.labels.index(capture.labels[i]) for i in index]] - X[:, index]
    residual -= np.nanmean(residual, axis=1, keepdims=True)  # head motion is rigid: compare shapes
    if not np.isfinite(np.nanmean(residual)):
        raise RuntimeError(f"{capture_path}: no marker matched the actor's sites")
    crossmap.save(curves, item.output, rig=rig)
    return item.output


def _load_task(spec: str):
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def _cluster_startup(jobs: int) -> float:
    from dask.distributed import Client, LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(n_workers=jobs, threads_per_worker=1, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster):
        pass
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", help="module:function to run per take instead of the stand-in")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3, help="runs of each; the fastest counts")
    parser.add_argument("--append", action="store_true", help="append the result to benchmarks/RESULTS.md")
    args = parser.parse_args()
    # by module name, not from __main__: workers then import it (and keep its rig cache) instead
    # of receiving a pickled copy of the function, and with it an empty cache, with every task
    task = _load_task(args.task or "bench_batch:standin_task")

    from dam.actor.corpus import write_corpus
    from crossmap.characters import load_character

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        write_corpus(tmp / "corpus", n_takes=N_TAKES, seed=0, character=load_character("tilly"),
                     actor=_actor(), character_name="tilly", actor_name="actor")
        t_corpus = time.perf_counter() - t0
        takes = sorted((tmp / "corpus" / "takes").glob("*.c3d"))
        seconds = sum(crossmap.load(p).duration for p in takes)
        times = {1: [], args.jobs: []}
        load = os.getloadavg()[0]
        for r in range(args.repeat):  # alternate, so a neighbour's burst of work hits both alike
            for jobs in times:
                out = tmp / f"out{jobs}-{r}"
                out.mkdir()
                items = [Item((p, p.with_name(p.stem + ".actor.csv")), out / (p.stem + ".glb")) for p in takes]
                report = run_batch(task, items, jobs=jobs)
                assert report.ok and len(report.done) == N_TAKES, report.summary()
                times[jobs].append(report.elapsed)
        startup = min(_cluster_startup(args.jobs) for _ in range(args.repeat))
        times = {jobs: min(t) for jobs, t in times.items()}
    ratio = times[1] / times[args.jobs]
    name = args.task or "stand-in (C3D + CSV -> iter_evaluate site residual -> animated .glb)"
    print(f"corpus of {N_TAKES} takes ({seconds:.0f} s of capture) written in {t_corpus:.1f} s")
    print(f"task: {name}; best of {args.repeat}; load average before: {load:.2f} on {os.cpu_count()} cores")
    print(f"jobs=1 (in-process): {times[1]:6.2f} s   ({times[1] / N_TAKES:.2f} s per take)")
    print(f"jobs={args.jobs} (LocalCluster): {times[args.jobs]:6.2f} s   of which cluster start/stop ~{startup:.2f} s")
    print(f"ratio jobs=1 time / jobs={args.jobs} time: {ratio:.2f}  "
          f"(without cluster start-up: {times[1] / max(times[args.jobs] - startup, 1e-9):.2f}x)")
    if args.append:
        with open(RESULTS, "a", encoding="utf-8") as f:
            f.write(f"\n## Batch runner, jobs={args.jobs} vs jobs=1 — `benchmarks/bench_batch.py` "
                    f"({datetime.date.today().isoformat()})\n\n"
                    f"{N_TAKES} virtual-actor takes ({seconds:.0f} s of capture, seed 0). Task: {name}; "
                    "the stand-in until `crossmap retarget` lands (rerun with `--task module:function`). "
                    f"Best of {args.repeat} alternating runs; load average {load:.2f} on {os.cpu_count()} "
                    "cores before the runs (the machine is shared).\n\n"
                    "| run | wall time |\n|---|---|\n"
                    f"| jobs=1, in-process | {times[1]:.2f} s |\n"
                    f"| jobs={args.jobs}, LocalCluster ({args.jobs} processes x 1 thread) | {times[args.jobs]:.2f} s "
                    f"(cluster start/stop ~{startup:.2f} s) |\n\n"
                    f"Ratio (jobs=1 time / jobs={args.jobs} time, start-up included): **{ratio:.2f}**; "
                    f"without the cluster's start-up: {times[1] / max(times[args.jobs] - startup, 1e-9):.2f} "
                    f"(`.venv/bin/python benchmarks/bench_batch.py --append`).\n")


if __name__ == "__main__":
    main()
