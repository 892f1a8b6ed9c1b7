"""Tasks for tests/test_batch.py, importable by dask workers and by the subprocess a test kills."""

import time
from pathlib import Path

import crossmap
from crossmap import Curves
from crossmap.io import register_format


def convert(item):
    """A real task: read the input curves, write them in the output's format."""
    crossmap.save(crossmap.load(item.input), item.output)
    with open(Path(item.output).parent / "runs.log", "a") as log:  # which items ran, in order
        log.write(Path(item.output).name + "\n")
    return item.output


def divide(item):
    return 1 / 0


def forget(item):
    return item.output


def _slow_save(curves: Curves, stream, pause: float = 0.15) -> None:
    """Curves CSV written in two halves with a pause between: a kill lands mid-write."""
    from crossmap.io.curves_csv import save_curves_csv
    import io

    text = io.StringIO()
    save_curves_csv(curves, text)
    half = len(text.getvalue()) // 2
    stream.write(text.getvalue()[:half])
    stream.flush()
    time.sleep(pause)
    stream.write(text.getvalue()[half:])


def register_slow_format() -> None:
    register_format("slow-csv", [".slowcsv"], save={Curves: _slow_save}, binary=False)


def slow_convert(item):
    """``convert`` to the slow format (registered here, so dask workers have it too)."""
    register_slow_format()
    return convert(item)
