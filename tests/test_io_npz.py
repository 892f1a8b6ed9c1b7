import json

import numpy as np
import pytest

import crossmap
from crossmap.errors import CrossmapError, FormatError

from fixtures import assert_rigs_equal


def test_round_trip_exact(tmp_path, rig):
    crossmap.save(rig, tmp_path / "r.npz")
    assert_rigs_equal(rig, crossmap.load(tmp_path / "r.npz"), atol=0)


def test_pickled_arrays_are_refused(tmp_path):
    np.savez(tmp_path / "p.npz", meta=np.array(json.dumps({"kind": "rig"})), V=np.array([{"a": 1}], dtype=object))
    with pytest.raises(FormatError, match="p.npz: not a readable NPZ"):
        crossmap.load(tmp_path / "p.npz")


def test_bad_npz_files(tmp_path, rig):
    (tmp_path / "t.npz").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(FormatError, match="t.npz: not a readable NPZ"):
        crossmap.load(tmp_path / "t.npz")
    np.savez(tmp_path / "nometa.npz", V=np.zeros(3))
    with pytest.raises(FormatError, match="no 'meta' entry"):
        crossmap.load(tmp_path / "nometa.npz")
    np.savez(tmp_path / "kind.npz", meta=np.array(json.dumps({"kind": "teapot"})))
    with pytest.raises(FormatError, match="unknown kind 'teapot'"):
        crossmap.load(tmp_path / "kind.npz")
    np.savez(tmp_path / "part.npz", meta=np.array(json.dumps({"kind": "rig"})), V=rig.V)
    with pytest.raises(FormatError, match="rig file lacks the array"):
        crossmap.load(tmp_path / "part.npz")


def test_cannot_save_unknown_types(tmp_path):
    with pytest.raises(CrossmapError, match="cannot save a dict"):
        crossmap.save({}, tmp_path / "x.npz")
