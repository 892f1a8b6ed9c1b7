"""The batch runner: failures reported and the rest written, kills leave no half files, resume,
and the same on a local dask cluster."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import crossmap
from crossmap import Curves
from crossmap.batch import BatchReport, Item, plan, run_batch
from crossmap.errors import CrossmapError

from batch_tasks import convert, divide, forget

TESTS = Path(__file__).parent


def _inputs(folder: Path, n: int, corrupt: tuple[int, ...] = ()) -> Path:
    folder.mkdir()
    rng = np.random.default_rng(0)
    for i in range(n):
        path = folder / f"take{i:02d}.csv"
        if i in corrupt:
            path.write_text("this is not a curves file\n1,2,3\n")
        else:
            crossmap.save(Curves(rng.uniform(size=(20, 2)), ["jawOpen", "mouthSmile_L"], 60), path)
    return folder


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


# -- bad input ------------------------------------------------------------------------------
def test_bad_plans_and_options(tmp_path):
    src = _inputs(tmp_path / "in", 2)
    with pytest.raises(CrossmapError, match="in: no files matching '\\*.c3d'"):
        plan(src, tmp_path, suffix=".glb", pattern="*.c3d")
    with pytest.raises(CrossmapError, match="nope.c3d: no such file or folder"):
        plan([tmp_path / "nope.c3d"], tmp_path, suffix=".glb")
    with pytest.raises(CrossmapError, match="suffix must start with '.'"):
        plan(src, tmp_path, suffix="glb")
    (tmp_path / "other").mkdir()
    crossmap.save(Curves([[0.0]], ["a"], 60), tmp_path / "other" / "take00.csv")
    with pytest.raises(CrossmapError, match="take00.csv and .*take00.csv would both write .*take00.json"):
        plan([src, tmp_path / "other"], tmp_path, suffix=".json")
    items = plan(src, tmp_path / "missing", suffix=".json")
    with pytest.raises(CrossmapError, match="output folder.s. do not exist: .*missing"):
        run_batch(convert, items)
    for jobs in (0, 1.5, True):
        with pytest.raises(CrossmapError, match="jobs must be a whole number >= 1"):
            run_batch(convert, [], jobs=jobs)


def test_a_corrupt_input_is_reported_and_the_others_are_written(tmp_path):
    src = _inputs(tmp_path / "in", 5, corrupt=(2,))
    out = tmp_path / "out"
    out.mkdir()
    report = run_batch(convert, plan(src, out, suffix=".anim"))
    assert [i.output.name for i in report.done] == ["take00.anim", "take01.anim", "take03.anim", "take04.anim"]
    (failure,) = report.failed
    assert failure.item.input == src / "take02.csv"
    assert failure.message.startswith(f"{src / 'take02.csv'}: expected a header")
    assert not report.ok and report.skipped == []
    assert sorted(p.name for p in out.iterdir()) == ["runs.log"] + [i.output.name for i in report.done]
    lines = report.summary().splitlines()
    assert lines[0].startswith("4 done, 0 skipped, 1 failed in ")
    assert lines[1] == f"  failed: {failure.message}"
    assert report.to_dict()["failed"][0]["input"] == str(src / "take02.csv")


def test_other_errors_carry_their_type_and_a_task_must_write_its_output(tmp_path):
    items = [Item(tmp_path / "a", tmp_path / "a.out"), ((tmp_path / "b", tmp_path / "c"), tmp_path / "b.out")]
    report = run_batch(divide, items)
    assert [f.message for f in report.failed] == ["ZeroDivisionError: division by zero"] * 2
    assert report.failed[1].item.describe() == f"{tmp_path / 'b'} + {tmp_path / 'c'}"
    report = run_batch(forget, items)
    assert report.failed[0].message == f"the task finished without writing {tmp_path / 'a.out'}"


def test_resume_skips_finished_items(tmp_path):
    src = _inputs(tmp_path / "in", 4)
    out = tmp_path / "out"
    out.mkdir()
    items = plan(src, out, suffix=".json")
    run_batch(convert, items[:2])
    before = {p: p.stat().st_mtime_ns for p in out.glob("*.json")}
    report = run_batch(convert, items, resume=True)
    assert report.skipped == items[:2] and report.done == items[2:]
    assert {p: p.stat().st_mtime_ns for p in before} == before
    assert (out / "runs.log").read_text().split() == [i.output.name for i in items]  # each ran once
    assert isinstance(report, BatchReport) and report.elapsed >= 0


# -- killed midway --------------------------------------------------------------------------
_KILLABLE = """
import sys
sys.path.insert(0, {tests!r})
from batch_tasks import slow_convert
from crossmap.batch import plan, run_batch
if __name__ == "__main__":
    run_batch(slow_convert, plan({src!r}, {out!r}, suffix=".slowcsv"), jobs={jobs})
"""


def _kill_midway(tmp_path, signum, jobs=1):
    src = _inputs(tmp_path / "in", 12)
    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", _KILLABLE.format(tests=str(TESTS), src=str(src), out=str(out), jobs=jobs)],
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    # wait until a few outputs exist and the next one is half written
    while not (len(list(out.glob("*.slowcsv"))) >= 3 and _leftovers(out)):
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline, "the batch did not get going"
        time.sleep(0.01)
    proc.send_signal(signum)
    proc.wait(timeout=30)
    assert proc.returncode == -signum
    finished = sorted(out.glob("*.slowcsv"))
    assert 3 <= len(finished) < 12
    for path in finished:  # whole files only
        np.testing.assert_array_equal(crossmap.load(path, format="curves-csv").values,
                                      crossmap.load(src / (path.stem + ".csv")).values)
    return src, out, finished


def _resume(src, out, finished):
    from batch_tasks import slow_convert
    from crossmap.io.registry import FORMATS

    mtimes = {p: p.stat().st_mtime_ns for p in finished}
    try:
        report = run_batch(slow_convert, plan(src, out, suffix=".slowcsv"), resume=True)
    finally:
        FORMATS.pop("slow-csv", None)
    assert [i.output for i in report.skipped] == finished and len(report.done) == 12 - len(finished)
    assert {p: p.stat().st_mtime_ns for p in finished} == mtimes  # not redone
    assert len(list(out.glob("*.slowcsv"))) == 12 and _leftovers(out) == []
    ran = (out / "runs.log").read_text().split()
    assert len(ran) == len(set(ran)) == 12  # every item ran exactly once across both runs


def test_sigterm_leaves_no_temporary_files_and_resume_completes(tmp_path):
    src, out, finished = _kill_midway(tmp_path, signal.SIGTERM)
    assert _leftovers(out) == []  # the interrupted write removed its temporary file
    _resume(src, out, finished)


def test_sigkill_leftovers_are_removed_when_the_batch_resumes(tmp_path):
    src, out, finished = _kill_midway(tmp_path, signal.SIGKILL)
    assert len(_leftovers(out)) == 1  # nothing can clean up after SIGKILL: one .tmp, no half output
    _resume(src, out, finished)


@pytest.mark.slow
def test_sigterm_on_a_local_dask_cluster_leaves_no_temporary_files(tmp_path):
    src, out, finished = _kill_midway(tmp_path, signal.SIGTERM, jobs=2)
    assert _leftovers(out) == []  # the killed workers' temporaries were removed after the cluster closed
    _resume(src, out, finished)


# -- dask -----------------------------------------------------------------------------------
def test_two_workers_on_a_local_dask_cluster(tmp_path):
    src = _inputs(tmp_path / "in", 6, corrupt=(4,))
    out = tmp_path / "out"
    out.mkdir()
    report = run_batch(convert, plan(src, out, suffix=".json"), jobs=2)
    assert [i.output.name for i in report.done] == [f"take{i:02d}.json" for i in (0, 1, 2, 3, 5)]
    assert len(report.failed) == 1 and "take04.csv: expected a header" in report.failed[0].message
    for item in report.done:
        np.testing.assert_array_equal(crossmap.load(item.output).values, crossmap.load(item.input).values)
    assert len(set((out / "runs.log").read_text().split())) == 5
