"""C3D, TRC, Live Link Face CSV, curves CSV and NPZ: bad input first, then round trips."""

import subprocess
import sys

import ezc3d
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import crossmap
from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.errors import CrossmapError, FormatError
from crossmap.io.arkit import ARKIT_NAMES
from crossmap.io.curves_csv import is_curves_csv, load_curves_csv_with_gaps
from crossmap.io.livelink import LIVELINK_COLUMNS


def make_capture(n=40, m=5, seed=0, units="mm") -> Capture:
    rng = np.random.default_rng(seed)
    X = (rng.normal(size=(n, m, 3)) * 100).astype(np.float32).astype(np.float64)
    X[5:12, 1] = np.nan
    X[-3:, m - 1] = np.nan
    return Capture(X, [f"M{i}" for i in range(m)], 120.0, units)


def assert_captures_equal(a, b):
    assert a.labels == b.labels and a.fps == b.fps and a.units == b.units
    np.testing.assert_array_equal(a.points, b.points)  # NaN gaps compare equal


# -- C3D ------------------------------------------------------------------------------------
def test_c3d_rejects_non_c3d_and_truncated(tmp_path):
    (tmp_path / "x.c3d").write_bytes(b"hello, not a c3d file" * 40)
    with pytest.raises(FormatError, match="x.c3d: not a C3D file"):
        crossmap.load(tmp_path / "x.c3d")
    crossmap.save(make_capture(), tmp_path / "ok.c3d")
    data = (tmp_path / "ok.c3d").read_bytes()
    for cut in (100, 600, 2000, len(data) - 600):  # header, parameters, data
        (tmp_path / "cut.c3d").write_bytes(data[:cut])
        with pytest.raises(FormatError, match="cut.c3d"):
            crossmap.load(tmp_path / "cut.c3d")
    (tmp_path / "empty.c3d").write_bytes(b"")
    with pytest.raises(FormatError, match=r"empty.c3d: the file is empty \(0 bytes\)"):  # not "no header key 0x50"
        crossmap.load(tmp_path / "empty.c3d")


def test_c3d_written_by_us_reads_in_ezc3d_with_gaps(tmp_path):
    cap = make_capture()
    crossmap.save(cap, tmp_path / "t.c3d")
    c = ezc3d.c3d(str(tmp_path / "t.c3d"))
    pts = c["data"]["points"][:3].transpose(2, 1, 0)
    np.testing.assert_array_equal(pts, cap.points)
    assert list(c["parameters"]["POINT"]["LABELS"]["value"]) == list(cap.labels)
    assert c["parameters"]["POINT"]["RATE"]["value"][0] == 120.0
    assert c["parameters"]["POINT"]["UNITS"]["value"][0] == "mm"
    res = c["data"]["meta_points"]["residuals"][0].T
    assert (res[np.isnan(cap.points[..., 0])] < 0).all() and (res[~np.isnan(cap.points[..., 0])] >= 0).all()
    assert_captures_equal(cap, crossmap.load(tmp_path / "t.c3d"))


def test_c3d_negative_residual_is_a_gap(tmp_path):
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [60.0]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("a", "b")
    pts = np.ones((4, 2, 3))
    c["data"]["points"] = pts
    res = np.zeros((1, 2, 3))
    res[0, 1, 2] = -1.0  # a tool that writes zeros with residual -1 for "not seen"
    c["data"]["meta_points"] = {"residuals": res, "camera_masks": np.zeros((7, 2, 3), dtype=bool)}
    c.write(str(tmp_path / "r.c3d"))
    cap = crossmap.load(tmp_path / "r.c3d")
    assert np.isnan(cap.points[2, 1]).all() and not np.isnan(cap.points[1, 1]).any()


# -- TRC ------------------------------------------------------------------------------------
def test_trc_rejects_inconsistent_files(tmp_path):
    crossmap.save(make_capture(n=6, m=3), tmp_path / "t.trc")
    lines = (tmp_path / "t.trc").read_text().splitlines()

    def variant(name, edit):
        ls = list(lines)
        edit(ls)
        (tmp_path / name).write_text("\n".join(ls) + "\n")
        return tmp_path / name

    def drop_column(ls):
        ls[7] = "\t".join(ls[7].split("\t")[:-1])
    with pytest.raises(FormatError, match=r"c.trc: line 8 has 10 columns, expected 11"):
        crossmap.load(variant("c.trc", drop_column))

    def extra_row(ls):
        ls.append(ls[-1])
    with pytest.raises(FormatError, match="NumFrames is 6 but the file has 7 data rows"):
        crossmap.load(variant("r.trc", extra_row))

    def wrong_markers(ls):
        ls[2] = ls[2].replace("\t3\tmm", "\t4\tmm")
    with pytest.raises(FormatError, match="NumMarkers is 4 but line 4 names 3 markers"):
        crossmap.load(variant("m.trc", wrong_markers))

    def bad_units(ls):
        ls[2] = ls[2].replace("mm", "in")
    with pytest.raises(FormatError, match="Units is 'in'"):
        crossmap.load(variant("u.trc", bad_units))
    (tmp_path / "x.trc").write_text("hello\n")
    with pytest.raises(FormatError, match="not a TRC file"):
        crossmap.load(tmp_path / "x.trc")


# -- Live Link Face and curves CSV ----------------------------------------------------------
def _llf_curves(n=10, seed=0):
    rng = np.random.default_rng(seed)
    return Curves(rng.uniform(size=(n, 52)), ARKIT_NAMES, 60.0)


def test_livelink_rejects_missing_unknown_and_ragged(tmp_path):
    crossmap.save(_llf_curves(n=130), tmp_path / "l.csv", format="livelink")
    text = (tmp_path / "l.csv").read_text()
    header, *rows = text.splitlines()
    (tmp_path / "miss.csv").write_text("\n".join([header.replace(",JawOpen", ""),
                                                  *[",".join(r.split(",")[:-1]) for r in rows]]))
    with pytest.raises(FormatError, match="missing Live Link Face columns: JawOpen"):
        crossmap.load(tmp_path / "miss.csv")
    (tmp_path / "unk.csv").write_text(text.replace("JawOpen", "JawWide", 1))
    with pytest.raises(FormatError, match="unknown Live Link Face columns: JawWide"):
        crossmap.load(tmp_path / "unk.csv")
    (tmp_path / "rag.csv").write_text("\n".join([header, rows[0], rows[1] + ",0.5"]))
    with pytest.raises(FormatError, match="line 3 has 64 fields, the header has 63"):
        crossmap.load(tmp_path / "rag.csv")
    with pytest.raises(FormatError, match="does not advance by one frame at 30 fps"):
        crossmap.load(tmp_path / "l.csv", fps=30)


def test_livelink_round_trip_and_rig_names(tmp_path):
    cv = _llf_curves()
    crossmap.save(cv, tmp_path / "l.csv", format="livelink")
    back = crossmap.load(tmp_path / "l.csv", fps=60)
    assert back.controls == ARKIT_NAMES
    np.testing.assert_array_equal(back.values, cv.values)
    np.testing.assert_allclose(back.times, cv.times, atol=1e-6)
    assert (tmp_path / "l.csv").read_text().split("\n", 1)[0] == ",".join(LIVELINK_COLUMNS)
    rig_style = Curves(np.full((3, 2), 0.25), ["mouthSmile_L", "mouthUpperUp"], 60)
    crossmap.save(rig_style, tmp_path / "r.csv", format="livelink")
    r = crossmap.load(tmp_path / "r.csv")
    assert r["mouthSmileLeft"][0] == 0.25 and r["mouthUpperUpRight"][0] == 0.25 and r["jawOpen"][0] == 0
    with pytest.raises(CrossmapError, match="no ARKit counterpart: wobble"):
        crossmap.save(Curves(np.zeros((2, 1)), ["wobble"], 60), tmp_path / "w.csv", format="livelink")
    assert not (tmp_path / "w.csv").exists()


def test_livelink_reads_back_under_the_rigs_names(tmp_path):
    names = ("jawOpen", "mouthSmile_L", "mouthSmile_R", "mouthUpperUp")
    values = np.random.default_rng(0).uniform(size=(5, 4))
    crossmap.save(Curves(values, names, 60), tmp_path / "r.csv", format="livelink")
    back = crossmap.load(tmp_path / "r.csv", names=names)
    assert back.controls == names
    np.testing.assert_array_equal(back.values, values)
    with pytest.raises(CrossmapError, match="r.csv: no ARKit curve for control.s. wobble"):
        crossmap.load(tmp_path / "r.csv", names=["jawOpen", "wobble"])
    crossmap.save(Curves(values, names, 60), tmp_path / "c.csv")  # a curves CSV: names select
    assert crossmap.load(tmp_path / "c.csv", names=["mouthUpperUp", "jawOpen"]).controls == ("mouthUpperUp", "jawOpen")


def test_curves_csv_errors(tmp_path):
    (tmp_path / "a.csv").write_text("t,x\n0,1\n")
    with pytest.raises(FormatError, match="expected a header 'time,<control>"):
        crossmap.load(tmp_path / "a.csv")
    (tmp_path / "b.csv").write_text("time,x\n0,1\n0.1,2\n0.15,3\n")
    with pytest.raises(FormatError, match="not at a constant frame rate"):
        crossmap.load(tmp_path / "b.csv")
    (tmp_path / "c.csv").write_text("time,x\n0,1\n0.1\n")
    with pytest.raises(FormatError, match="line 3 has 1 fields"):
        crossmap.load(tmp_path / "c.csv")
    (tmp_path / "d.csv").write_text("time,x\n")
    with pytest.raises(FormatError, match="no frames"):
        crossmap.load(tmp_path / "d.csv")
    (tmp_path / "e.csv").write_text("time,x,y\n0,1,2\n0.1,,3\n0.2,nan,4\n")
    with pytest.raises(FormatError, match=r"e.csv: values missing \(left empty or nan\) in x: these curves must"):
        crossmap.load(tmp_path / "e.csv")
    (tmp_path / "f.csv").write_text("time,x,y\n0,,2\n0.1, ,3\n")
    with pytest.raises(FormatError, match="f.csv: controls x have no value in any frame"):
        load_curves_csv_with_gaps(tmp_path / "f.csv")
    for name, text in (("g.csv", "time,x\n0,1\n,2\n"), ("h.csv", "time,x\n0,1\ninf,2\n")):
        (tmp_path / name).write_text(text)
        with pytest.raises(FormatError, match="time column has missing or infinite values"):
            load_curves_csv_with_gaps(tmp_path / name)


def test_missing_values_of_a_curves_csv_are_gaps_when_asked_for(tmp_path):
    """A tracker's export leaves a value empty (or nan) where it lost the face: read as gaps, each is
    bridged linearly in its control (held beyond the ends) and reported, whole rows too."""
    (tmp_path / "t.csv").write_text("time,x,y\n0,,2\n0.1,1,\n0.2, nan ,4\n0.3,3,5\n0.4,,6\n0.5,,\n")
    curves, missing = load_curves_csv_with_gaps(tmp_path / "t.csv")
    np.testing.assert_array_equal(missing, [[1, 0], [0, 1], [1, 0], [0, 0], [1, 0], [1, 1]])
    np.testing.assert_allclose(curves.values, [[1, 2], [1, 3], [2, 4], [3, 5], [3, 6], [3, 6]])
    assert curves.fps == 10.0 and curves.controls == ("x", "y")
    (tmp_path / "w.csv").write_text("time,x\n0.5,1\n")
    whole, none = load_curves_csv_with_gaps(tmp_path / "w.csv")
    assert not none.any() and whole.values.tolist() == [[1]] and whole.start == 0.5
    assert is_curves_csv(tmp_path / "w.csv")
    (tmp_path / "ll.csv").write_text("Timecode,BlendShapeCount,JawOpen\n")
    assert not is_curves_csv(tmp_path / "ll.csv")


# -- round-trip properties ------------------------------------------------------------------
finite32 = st.floats(-5000, 5000, width=32, allow_nan=False)


@st.composite
def captures(draw):
    n = draw(st.integers(1, 30))
    m = draw(st.integers(1, 6))
    X = draw(arrays(np.float64, (n, m, 3), elements=finite32))
    gaps = draw(arrays(np.bool_, (n, m)))
    X[gaps] = np.nan
    fps = draw(st.sampled_from([24.0, 30.0, 60.0, 120.0, 240.0]))
    units = draw(st.sampled_from(["mm", "cm", "m"]))
    return Capture(X, [f"m{i}" for i in range(m)], fps, units)


@settings(max_examples=30, deadline=None)
@given(cap=captures())
def test_capture_round_trips(tmp_path_factory, cap):
    d = tmp_path_factory.mktemp("cap")
    for suffix in (".c3d", ".trc", ".npz"):
        crossmap.save(cap, d / f"x{suffix}")
        assert_captures_equal(cap, crossmap.load(d / f"x{suffix}"))


@settings(max_examples=30, deadline=None)
@given(values=arrays(np.float64, st.tuples(st.integers(1, 40), st.just(52)), elements=st.floats(0, 1)),
       fps=st.sampled_from([24.0, 30.0, 60.0]))
def test_livelink_round_trip_property(tmp_path_factory, values, fps):
    d = tmp_path_factory.mktemp("llf")
    cv = Curves(values, ARKIT_NAMES, fps)
    crossmap.save(cv, d / "l.csv", format="livelink")
    back = crossmap.load(d / "l.csv", fps=fps)
    np.testing.assert_array_equal(back.values, cv.values)


@settings(max_examples=30, deadline=None)
@given(values=arrays(np.float64, st.tuples(st.integers(2, 40), st.integers(1, 5)),
                     elements=st.floats(-10, 10, allow_nan=False)),
       fps=st.sampled_from([24.0, 25.0, 30.0, 60.0, 120.0]))
def test_curves_csv_and_npz_round_trip(tmp_path_factory, values, fps):
    d = tmp_path_factory.mktemp("cv")
    cv = Curves(values, [f"c{i}" for i in range(values.shape[1])], fps)
    for name in ("x.csv", "x.npz"):
        crossmap.save(cv, d / name)
        back = crossmap.load(d / name)
        np.testing.assert_array_equal(back.values, cv.values)
        assert back.controls == cv.controls and back.fps == pytest.approx(fps)


def test_capture_info_cli(tmp_path):
    crossmap.save(make_capture(), tmp_path / "t.c3d")
    r = subprocess.run([sys.executable, "-m", "crossmap.cli", "capture", "info", str(tmp_path / "t.c3d"), "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert '"n_markers": 5' in r.stdout and '"fps": 120.0' in r.stdout
    (tmp_path / "bad.c3d").write_bytes(b"\0" * 10)
    r = subprocess.run([sys.executable, "-m", "crossmap.cli", "capture", "info", str(tmp_path / "bad.c3d")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "not a C3D file" in r.stderr


_MUTATE = r"""
import sys
import numpy as np
import crossmap
from crossmap.errors import FormatError

data = open(sys.argv[1], "rb").read()
rng = np.random.default_rng(0)
outcomes = {"ok": 0, "error": 0}
for case in range(120):
    d = bytearray(data)
    lo, hi = (512, 1536) if case % 2 else (0, len(d))  # parameter section, or anywhere
    for _ in range(rng.integers(1, 6)):
        d[rng.integers(lo, hi)] = rng.integers(0, 256)
    if case % 5 == 0:
        d = d[: rng.integers(1, len(d))]
    open(sys.argv[2], "wb").write(d)
    try:
        crossmap.load(sys.argv[2])
        outcomes["ok"] += 1
    except FormatError:
        outcomes["error"] += 1
print(outcomes["ok"], outcomes["error"])
"""


def test_corrupted_c3d_never_crashes_or_hangs(tmp_path):
    """ezc3d segfaults or waits forever on some corrupt files; the reader must stop them first."""
    crossmap.save(make_capture(n=30, m=4), tmp_path / "ok.c3d")
    r = subprocess.run([sys.executable, "-c", _MUTATE, str(tmp_path / "ok.c3d"), str(tmp_path / "case.c3d")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"reader crashed (exit {r.returncode}): {r.stderr[-500:]}"
    ok, rejected = map(int, r.stdout.split())
    assert ok + rejected == 120 and rejected >= 40  # most corruptions are caught, none escape
