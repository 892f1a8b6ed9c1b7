"""Curves JSON: the documented schema, an exact round trip, reduced keys, and .json sniffing."""

import io
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import crossmap
from crossmap import Curves
from crossmap.errors import CrossmapError, FormatError
from crossmap.io.curves_json import load_curves_json
from crossmap.io.keys import KeyFaces


def _curves(n=50, fps=60.0, start=0.25):
    t = np.arange(n) / fps
    return Curves(np.column_stack([np.sin(t) ** 2, np.interp(t, [0, 0.3, 1], [0, 1, 0.2])]),
                  ["jawOpen", "mouthSmile_L"], fps, start)


def _write(tmp_path, doc, name="c.json"):
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def _doc(**changes):
    doc = {"format": "crossmap-curves", "format_version": 1, "fps": 30, "start": 0, "n_frames": 3,
           "names": ["a", "b"], "curves": {"a": [0, 0.5, 1], "b": [1, 1, 1]}}
    doc.update(changes)
    return {k: v for k, v in doc.items() if v is not None}


# -- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize("changes,message", [
    ({"format_version": 2}, "format_version 2: this crossmap reads curves JSON version 1"),
    ({"fps": 0}, "fps must be a positive number, got 0"),
    ({"fps": "60"}, "fps must be a positive number"),
    ({"n_frames": 0}, "n_frames must be a whole number >= 1"),
    ({"names": "a,b"}, "names must be a list of control names"),
    ({"curves": {"a": [0, 1, 2]}}, "curves must have one entry per name"),
    ({"curves": {"a": [0, 1], "b": [1, 1, 1]}}, "curves.a must be a list of 3 numbers, got 2 entries"),
    ({"curves": {"a": [0, "x", 1], "b": [1, 1, 1]}}, "curves.a holds a value that is not a number"),
    ({"keys": {"a": {"frames": [0, 2], "values": [0, 1]}, "b": {"frames": [0, 2], "values": [1, 1]}}},
     "a curves JSON document holds either 'curves' .* or 'keys'"),
    ({"curves": None, "keys": {"a": {"frames": [0, 1], "values": [0, 1]}, "b": {"frames": [0, 2], "values": [1, 1]}}},
     "keys.a.frames must increase from frame 0 to frame 2"),
    ({"curves": None, "keys": {"a": {"frames": [0, 2], "values": [0]}, "b": {"frames": [0, 2], "values": [1, 1]}}},
     "keys.a.values must be a list of 2 numbers"),
    ({"names": ["a", "a"], "curves": {"a": [0, 1, 2]}}, "duplicate control names: a"),
])
def test_malformed_documents_name_the_file_and_field(tmp_path, changes, message):
    with pytest.raises(FormatError, match=f"c.json: {message}"):
        crossmap.load(_write(tmp_path, _doc(**changes)))


def test_unknown_documents_and_broken_json(tmp_path):
    with pytest.raises(FormatError, match="format is 'crossmap-corpus'; expected 'crossmap-curves' or 'crossmap-keys'"):
        crossmap.load(_write(tmp_path, {"format": "crossmap-corpus"}))
    with pytest.raises(FormatError, match="format is None"):
        crossmap.load(_write(tmp_path, {"fps": 60}))
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(FormatError, match="bad.json: invalid JSON"):
        crossmap.load(tmp_path / "bad.json")
    keys_file = tmp_path / "keys.json"
    keys_file.write_text(json.dumps({"format": "crossmap-keys", "neutral": 0, "controls": {}}))
    with pytest.raises(FormatError, match="format is 'crossmap-keys'; expected 'crossmap-curves'"):
        load_curves_json(keys_file)


def test_empty_curves_and_bad_options_write_nothing(tmp_path):
    with pytest.raises(CrossmapError, match="curves-json: the curves are empty .3 frames, 0 controls"):
        crossmap.save(Curves(np.zeros((3, 0)), [], 60), tmp_path / "c.json")
    with pytest.raises(CrossmapError, match="reduce must be a tolerance"):
        crossmap.save(_curves(), tmp_path / "c.json", reduce="tight")
    assert not any(tmp_path.iterdir())


# -- round trips ----------------------------------------------------------------------------
def test_dense_round_trip_is_exact_and_follows_the_schema(tmp_path):
    c = _curves()
    crossmap.save(c, tmp_path / "c.json")
    doc = json.loads((tmp_path / "c.json").read_text())
    assert doc["format"] == "crossmap-curves" and doc["format_version"] == 1
    assert doc["fps"] == 60.0 and doc["start"] == 0.25 and doc["n_frames"] == 50
    assert doc["names"] == ["jawOpen", "mouthSmile_L"] and list(doc["curves"]) == doc["names"]
    assert doc["curves"]["jawOpen"] == c["jawOpen"].tolist()
    back = crossmap.load(tmp_path / "c.json")
    assert back.controls == c.controls and back.fps == c.fps and back.start == c.start
    np.testing.assert_array_equal(back.values, c.values)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 40), k=st.integers(1, 4), fps=st.floats(1, 240), start=st.floats(-10, 10),
       seed=st.integers(0, 2**16))
def test_round_trip_property(n, k, fps, start, seed):
    c = Curves(np.random.default_rng(seed).normal(size=(n, k)) * 10 ** np.random.default_rng(seed).uniform(-8, 3),
               [f"c{i}" for i in range(k)], fps, start)
    stream = io.StringIO()
    crossmap.save(c, stream, format="curves-json")
    doc = json.loads(stream.getvalue())
    back = Curves(np.column_stack([doc["curves"][n_] for n_ in doc["names"]]), doc["names"], doc["fps"], doc["start"])
    np.testing.assert_array_equal(back.values, c.values)
    assert (back.fps, back.start) == (c.fps, c.start)


def test_reduced_keys_reproduce_every_frame(tmp_path):
    c = _curves(n=120)
    crossmap.save(c, tmp_path / "r.json", reduce=1e-3, indent=1)
    doc = json.loads((tmp_path / "r.json").read_text())
    assert "curves" not in doc
    smile = doc["keys"]["mouthSmile_L"]
    assert smile["frames"] == [0, 18, 60, 119]  # piecewise linear: its corners (0.3 s = frame 18 at 60 fps)
    back = crossmap.load(tmp_path / "r.json")
    assert np.abs(back.values - c.values).max() <= 1e-3
    assert len(doc["keys"]["jawOpen"]["frames"]) < 120 / 2


def test_json_sniffing_keeps_key_face_files_working(tmp_path):
    keys = KeyFaces((0, 9), {"jawOpen": (10, 19)}, "keys.c3d", 60.0)
    crossmap.save(keys, tmp_path / "keys.json")
    assert crossmap.load(tmp_path / "keys.json") == keys
    assert crossmap.load(tmp_path / "keys.json", format="keys") == keys
    legacy = {"neutral": [0, 9], "controls": {"jawOpen": 12}}  # written before the format was named
    assert crossmap.load(_write(tmp_path, legacy, "old.json")).controls == {"jawOpen": (12, 12)}
    stream = io.StringIO()
    crossmap.save(keys, stream, format="keys")  # by type, .json writes key faces or curves
    assert json.loads(stream.getvalue())["format"] == "crossmap-keys"
    crossmap.save(_curves(), tmp_path / "c.json")
    assert isinstance(crossmap.load(tmp_path / "c.json"), Curves)


@pytest.mark.parametrize("path,options", [("c.json", {}), ("c.csv", {}), ("c.csv", {"format": "livelink"}),
                                          ("c.anim", {}), ("c.glb", {"rig": "rig"}), ("c.gltf", {"rig": "rig"})])
def test_every_curves_writer_refuses_empty_curves(tmp_path, path, options):
    from conftest import grid_rig

    options = {k: grid_rig() if v == "rig" else v for k, v in options.items()}
    for empty in (Curves(np.zeros((0, 1)), ["shape0"], 60), Curves(np.zeros((5, 0)), [], 60)):
        with pytest.raises(CrossmapError, match="the curves are empty"):
            crossmap.save(empty, tmp_path / path, **options)
    assert not any(tmp_path.iterdir())
