"""crossmap.io.deltas: OBJ-folder rigs whose deltas are one float16 file (bad files first, then the
round trip within the stated float16 bound)."""

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import crossmap
from crossmap.errors import CrossmapError, FileAccessError, FormatError
from crossmap.io.deltas import DELTAS_FILE, float16_error

from fixtures import grid_rig


@pytest.fixture
def compact(tmp_path):
    rig = grid_rig(3, quads=True)
    crossmap.save(rig, tmp_path / "rig", deltas="float16")
    return rig, tmp_path / "rig"


def _rewrite(folder, **arrays):
    """Replace arrays of the folder's deltas.npz (meta given as a dict)."""
    with np.load(folder / DELTAS_FILE, allow_pickle=False) as z:
        current = {k: z[k] for k in z.files}
    current |= {k: (np.array(json.dumps(v)) if k == "meta" else v) for k, v in arrays.items()}
    np.savez(folder / DELTAS_FILE, **current)


# -- bad input ------------------------------------------------------------------------------
def test_bad_option_and_unstorable_deltas_write_nothing(tmp_path):
    rig = grid_rig(2)
    with pytest.raises(CrossmapError, match="deltas must be 'obj' or 'float16', got 'half'"):
        crossmap.save(rig, tmp_path / "a", deltas="half")
    huge = crossmap.Rig(rig.V, rig.F, rig.B * 1e6, rig.controls, units="mm")
    with pytest.raises(CrossmapError, match="beyond float16's 65504"):
        crossmap.save(huge, tmp_path / "b", deltas="float16")
    assert not list(tmp_path.iterdir())


def test_missing_or_foreign_deltas_file_is_named(compact):
    _, folder = compact
    (folder / DELTAS_FILE).write_bytes(b"not a zip")
    with pytest.raises(FormatError, match=f"{DELTAS_FILE}: not a crossmap-deltas file"):
        crossmap.load(folder)
    (folder / DELTAS_FILE).unlink()
    with pytest.raises(FileAccessError, match=DELTAS_FILE):
        crossmap.load(folder)


def test_pickled_arrays_are_refused(compact):
    _, folder = compact
    _rewrite(folder, names=np.array([object()], dtype=object))
    with pytest.raises(FormatError, match="not a crossmap-deltas file"):
        crossmap.load(folder)


@pytest.mark.parametrize("change, message", [
    (dict(meta={"format": "other"}), "not a crossmap-deltas file .format 'other'"),
    (dict(meta={"format": "crossmap-deltas", "version": 9, "units": "cm"}), "version 9 is newer"),
    (dict(meta={"format": "crossmap-deltas", "version": 1, "units": "mm"}), "deltas in 'mm' but rig.json says 'cm'"),
    (dict(names=np.array(["shape1", "shape0", "shape2"])), "same names in another order"),
    (dict(names=np.array(["shape0", "shape1", "jawOpen"])), "missing shape2; not in rig.json jawOpen"),
    (dict(B=np.zeros((3, 7, 3), np.float16)), r"B must be float16 \(3, 30, 3\) to match neutral.obj"),
    (dict(B=np.zeros((3, 30, 3), np.float32)), "B must be float16"),
    (dict(B=np.full((3, 30, 3), np.nan, np.float16)), "NaN or infinite"),
])
def test_inconsistent_deltas_are_format_errors(compact, change, message):
    _, folder = compact
    _rewrite(folder, **change)
    with pytest.raises(FormatError, match=message):
        crossmap.load(folder)


# -- round trip -----------------------------------------------------------------------------
def test_round_trip_keeps_everything_but_float16_rounding(compact):
    rig, folder = compact
    assert sorted(p.name for p in folder.iterdir()) == [DELTAS_FILE, "neutral.obj", "rig.json"]
    meta = json.loads((folder / "rig.json").read_text())
    assert meta["deltas"] == DELTAS_FILE and all("file" not in c for c in meta["controls"])
    back = crossmap.load(folder)
    assert back.controls == rig.controls and back.units == rig.units and back.sites.labels == rig.sites.labels
    np.testing.assert_allclose(back.V, rig.V, atol=1e-8)  # OBJ text keeps 9 significant digits
    np.testing.assert_array_equal(back.F, rig.F)
    assert (np.abs(back.B - rig.B) <= float16_error(rig.B)).all()
    assert back.B.dtype == np.float64
    for k in rig.regions:
        np.testing.assert_array_equal(back.regions[k], rig.regions[k])


def test_zeros_stay_exact_so_unmoved_vertices_stay_unmoved(tmp_path):
    rig = grid_rig(2)
    B = rig.B.copy()
    B[:, :5] = 0.0
    rig = crossmap.Rig(rig.V, rig.F, B, rig.controls)
    crossmap.save(rig, tmp_path / "r", deltas="float16")
    assert (crossmap.load(tmp_path / "r").B[:, :5] == 0).all()


@given(arrays(np.float64, (2, 6, 3), elements=st.floats(-2e3, 2e3, allow_subnormal=False)))
def test_float16_error_bounds_the_rounding(B):
    err = np.abs(B.astype(np.float16).astype(np.float64) - B)
    assert (err <= float16_error(B)).all()


def test_the_bound_is_half_a_unit_in_the_last_place():
    # exactly halfway between two float16 numbers (spacing 2**-10 above 1, 2**-9 above 2): the error is the bound
    b = np.array([1.0 + 2.0 ** -11, 3.0 + 2.0 ** -10, 1e-6])
    err = np.abs(b.astype(np.float16).astype(np.float64) - b)
    np.testing.assert_allclose(float16_error(b)[:2], [2.0 ** -11, 2.0 ** -10])
    np.testing.assert_allclose(err[:2], float16_error(b)[:2])
    assert float16_error(b)[2] == 2.0 ** -25 and err[2] <= 2.0 ** -25
