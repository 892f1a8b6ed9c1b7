"""Maya .anim (animImportExport v1.1): a strict reader of the grammar checks what the writer emits."""

import io

import numpy as np
import pytest

import crossmap
from crossmap import Curves
from crossmap.errors import CrossmapError
from crossmap.io.anim import TIME_UNITS

from fixtures import read_anim


def _curves(fps=60.0, start=0.0, n=90):
    t = np.arange(n) / fps
    W = np.column_stack([np.clip(np.sin(3 * t), 0, None), 0.5 - 0.5 * np.cos(2 * t), np.full(n, 1e-7)])
    return Curves(W, ["jawOpen", "mouthSmile_L", "mouthPucker"], fps, start)


# -- bad input ------------------------------------------------------------------------------
def test_bad_options_and_names_write_nothing(tmp_path):
    c = _curves()
    out = tmp_path / "t.anim"
    with pytest.raises(CrossmapError, match="time_unit must be one of game, film"):
        crossmap.save(c, out, time_unit="24fps")
    with pytest.raises(CrossmapError, match="in_tangent must be one of"):
        crossmap.save(c, out, in_tangent="fixed")
    with pytest.raises(CrossmapError, match="node must be a Maya node name"):
        crossmap.save(c, out, node="blend shape")
    with pytest.raises(CrossmapError, match="not Maya attribute names .*'jaw open'"):
        crossmap.save(Curves(c.values, ["jaw open", "b", "c"], 60), out)
    with pytest.raises(CrossmapError, match="reduce= .* requires linear tangents"):
        crossmap.save(c, out, reduce=0.01, out_tangent="step")
    with pytest.raises(CrossmapError, match="reduce must be a tolerance >= 0"):
        crossmap.save(c, out, reduce=-1)
    with pytest.raises(CrossmapError, match="anim: the curves are empty .0 frames"):
        crossmap.save(Curves(np.zeros((0, 2)), ["a", "b"], 60), out)
    with pytest.raises(CrossmapError, match="the anim writer takes no option.s. fps"):
        crossmap.save(c, out, fps=24)
    assert not any(tmp_path.iterdir())


def test_the_anim_format_is_write_only(tmp_path):
    crossmap.save(_curves(), tmp_path / "t.anim")
    with pytest.raises(CrossmapError, match=r"a \.anim file is written, not read, by crossmap \(the anim format\)"):
        crossmap.load(tmp_path / "t.anim")


# -- grammar and values ---------------------------------------------------------------------
@pytest.mark.parametrize("fps,unit", [(60.0, "film"), (30.0, "ntsc"), (25.0, "film"), (59.94, "ntscf"),
                                      (24.0, "pal"), (60.0, "sec"), (60.0, "millisec")])
def test_keys_land_on_the_unit_frames_and_values_match(tmp_path, fps, unit):
    c = _curves(fps, start=0.5)
    crossmap.save(c, tmp_path / "t.anim", time_unit=unit)
    doc = read_anim((tmp_path / "t.anim").read_text())
    rate = TIME_UNITS[unit]
    assert doc["header"]["timeUnit"] == unit
    assert list(doc["curves"]) == list(c.controls)
    for k, name in enumerate(c.controls):
        curve = doc["curves"][name]
        assert curve["node"] == "blendShape1" and curve["attr"] == k
        assert curve["tangents"] == [("linear", "linear")] * c.n_frames
        np.testing.assert_allclose(curve["keys"][:, 0] / rate, c.times, rtol=0, atol=1e-9)
        np.testing.assert_allclose(curve["keys"][:, 1], c.values[:, k], rtol=0, atol=1e-12)
    assert float(doc["header"]["startTime"]) == pytest.approx(0.5 * rate)
    assert float(doc["header"]["endTime"]) == pytest.approx(c.times[-1] * rate)


@pytest.mark.parametrize("fps,unit,step", [(24, "film", 1), (25, "pal", 1), (30, "ntsc", 1), (48, "show", 1),
                                           (50, "palf", 1), (60, "ntscf", 1), (15, "game", 1), (12, "film", 2),
                                           (10, "ntsc", 3), (100, "millisec", 10), (120, "film", 0.2)])
def test_the_default_time_unit_puts_keys_on_whole_frames(tmp_path, fps, unit, step):
    c = _curves(float(fps), start=1.0, n=40)
    crossmap.save(c, tmp_path / "t.anim")
    doc = read_anim((tmp_path / "t.anim").read_text())
    assert doc["header"]["timeUnit"] == unit
    times = doc["curves"]["jawOpen"]["keys"][:, 0]
    np.testing.assert_allclose(times, TIME_UNITS[unit] * c.times, rtol=0, atol=1e-9)  # the take's own speed
    np.testing.assert_allclose(np.diff(times), step, rtol=0, atol=1e-9)
    if step >= 1:  # every key on a whole frame of the file's unit
        np.testing.assert_array_equal(times, np.round(times))


def test_film_keys_of_a_60fps_take_are_exact_decimals(tmp_path):
    crossmap.save(_curves(60.0), tmp_path / "t.anim", time_unit="film")
    lines = [ln.split()[0] for ln in (tmp_path / "t.anim").read_text().splitlines() if ln.endswith("1 1 0;")]
    assert lines[:6] == ["0", "0.4", "0.8", "1.2", "1.6", "2"]


def test_options_start_frame_node_and_tangents(tmp_path):
    c = _curves(30.0)
    stream = io.StringIO()
    crossmap.save(c, stream, format="anim", node="face:blendShape2", start_frame=1, time_unit="ntsc",
                  in_tangent="flat", out_tangent="step", maya_version="2025")
    doc = read_anim(stream.getvalue())
    assert doc["header"]["mayaVersion"] == "2025" and doc["header"]["startTime"] == "1"
    curve = doc["curves"]["jawOpen"]
    assert curve["node"] == "face:blendShape2"
    np.testing.assert_array_equal(curve["keys"][:, 0], 1 + np.arange(c.n_frames))
    assert set(curve["tangents"]) == {("flat", "step")}


def test_reduce_keeps_per_control_keys_within_tolerance(tmp_path):
    c = _curves(60.0, n=240)
    crossmap.save(c, tmp_path / "t.anim", reduce=1e-3)
    doc = read_anim((tmp_path / "t.anim").read_text())
    assert doc["header"]["timeUnit"] == "ntscf"
    frames = c.times * 60
    counts = []
    for k, name in enumerate(c.controls):
        keys = doc["curves"][name]["keys"]
        assert keys[0, 0] == frames[0] and keys[-1, 0] == frames[-1]
        assert np.abs(np.interp(frames, keys[:, 0], keys[:, 1]) - c.values[:, k]).max() <= 1e-3
        counts.append(len(keys))
    assert counts[2] == 2            # a constant control is its two end keys
    assert max(counts) < c.n_frames / 2


def test_single_frame_take_still_says_its_time_unit(tmp_path):
    crossmap.save(Curves([[0.25]], ["jawOpen"], 60), tmp_path / "t.anim", time_unit="pal")
    doc = read_anim((tmp_path / "t.anim").read_text())
    assert doc["header"]["timeUnit"] == "pal" and doc["header"]["startTime"] == doc["header"]["endTime"] == "0"
    np.testing.assert_array_equal(doc["curves"]["jawOpen"]["keys"], [[0, 0.25]])
