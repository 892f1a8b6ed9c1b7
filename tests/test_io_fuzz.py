"""Corrupted files of every format: the reader returns an object or raises a CrossmapError,
never another exception (C3D, whose reader wraps C++, is fuzzed in a subprocess in
test_io_capture_formats.py)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import crossmap
from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.errors import CrossmapError
from crossmap.io.arkit import ARKIT_NAMES
from dam.phones.alignment import Alignment, read_textgrid, write_textgrid

from fixtures import grid_rig


def _write_samples(d):
    rng = np.random.default_rng(0)
    X = (rng.normal(size=(12, 3, 3)) * 100).astype(np.float32).astype(float)
    X[2:4, 1] = np.nan
    cap = Capture(X, ["a", "b", "c"], 60, "mm")
    crossmap.save(cap, d / "c.trc")
    crossmap.save(cap, d / "c.npz")
    crossmap.save(Curves(rng.uniform(size=(8, 52)), ARKIT_NAMES, 60), d / "llf.csv", format="livelink")
    crossmap.save(Curves(rng.uniform(size=(8, 3)), ["x", "y", "z"], 60), d / "curves.csv")
    rig = grid_rig()
    crossmap.save(rig, d / "r.glb")
    crossmap.save(rig, d / "r.npz")
    crossmap.save(rig, d / "rig")
    write_textgrid(Alignment([(0, .2, "sil"), (.2, .4, "AA"), (.4, .6, "B"), (.6, 1, "sil")], [(.2, .6, "ab")]),
                   d / "a.TextGrid")


CASES = {  # file to corrupt -> how to read it
    "c.trc": lambda d: crossmap.load(d / "c.trc"),
    "c.npz": lambda d: crossmap.load(d / "c.npz"),
    "llf.csv": lambda d: crossmap.load(d / "llf.csv"),
    "curves.csv": lambda d: crossmap.load(d / "curves.csv"),
    "r.glb": lambda d: crossmap.load(d / "r.glb"),
    "r.npz": lambda d: crossmap.load(d / "r.npz"),
    "rig/neutral.obj": lambda d: crossmap.load(d / "rig"),
    "rig/rig.json": lambda d: crossmap.load(d / "rig"),
    "a.TextGrid": lambda d: read_textgrid(d / "a.TextGrid"),
}


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    d = tmp_path_factory.mktemp("samples")
    _write_samples(d)
    return d, {name: (d / name).read_bytes() for name in CASES}


@pytest.mark.parametrize("name", sorted(CASES))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_corrupted_files_raise_only_crossmap_errors(samples, name, data):
    d, originals = samples
    orig = originals[name]
    damaged = bytearray(orig)
    if data.draw(st.booleans(), label="truncate"):
        damaged = damaged[: data.draw(st.integers(0, len(orig) - 1), label="cut")]
    else:
        for _ in range(data.draw(st.integers(1, 4), label="n_bytes")):
            i = data.draw(st.integers(0, len(orig) - 1), label="at")
            damaged[i] = data.draw(st.sampled_from(list(b"0123456789.,-\t\n e/{}[]\":aN\x00\xff")), label="byte")
    (d / name).write_bytes(bytes(damaged))
    try:
        CASES[name](d)
    except CrossmapError:
        pass
    finally:
        (d / name).write_bytes(orig)
