"""Issue 19, a first day with the tool: marker matching that never guesses silently, exports Maya
and Unreal take as they are, nothing overwritten or out of range without a word. Bad input first
(exit 2, one line), then the round trips; one short take of the virtual actor on tilly."""

from __future__ import annotations

import csv
import json
import warnings

import numpy as np
import pytest

import crossmap
from crossmap import Capture, Curves
from crossmap.cli import main
from crossmap.errors import CorrespondenceWarning
from crossmap.markers.labels import LabelLookup, label_key

from fixtures import MESHES, read_anim

TILLY = str(MESHES / "tilly")


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    """A 60-frame take (1 s at 60 fps) of tilly's own marker sites moved by smooth random
    weights inside her ranges, with a little noise: labelled as the rig's sites."""
    rig = crossmap.load(TILLY)
    rng = np.random.default_rng(19)
    t = np.linspace(0, 1, 60)[:, None]
    lo, hi = rig.ranges[:, 0], rig.ranges[:, 1]
    w = lo + (hi - lo) * 0.5 * (1 + np.sin(2 * np.pi * (t * rng.uniform(0.5, 2, rig.n_controls)
                                                          + rng.uniform(0, 1, rig.n_controls))))
    w *= rng.uniform(0, 0.6, rig.n_controls)
    X = rig.site_positions(w) + rng.normal(0, 1e-3 * rig.diagonal, (60, len(rig.sites), 3))
    path = tmp_path_factory.mktemp("first") / "short.c3d"
    crossmap.save(Capture(X, rig.sites.labels, 60.0, rig.units), path)
    return path


@pytest.fixture(scope="module")
def solved(short):
    """The short take retargeted from its right labels (the geometric route)."""
    out = short.parent / "solved.npz"
    assert main(["retarget", str(short), "--rig", TILLY, "--out", str(out), "--quiet"]) == 0
    return crossmap.load(out)


def cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def error_line(err: str) -> str:
    lines = [line for line in err.splitlines() if not line.startswith("crossmap: warning:")]
    assert len(lines) == 1 and lines[0].startswith("crossmap: error: "), err
    return lines[0]


def renamed(path, tmp_path, rename, name="renamed.c3d"):
    cap = crossmap.load(path)
    out = tmp_path / name
    crossmap.save(Capture(cap.points, [rename(x) for x in cap.labels], cap.fps, cap.units), out)
    return out


# -- the label rule ----------------------------------------------------------------------------
def test_one_label_rule_without_case_or_separators():
    lookup = LabelLookup(["ULip_C", "LLip_C", "Corner_L"])
    assert [lookup(x) for x in ("ULip_C", "Actor1:ULip_C", "ULIPC", "ulip-c", "Sub:llip.c", "corner l")] == \
        [0, 0, 0, 0, 1, 2]
    assert lookup("Nose") is None and label_key("Actor1:U_Lip-C") == "ulipc"
    twins = LabelLookup(["a_b", "AB"])  # two names spelled alike: only exact labels reach them
    assert twins("a_b") == 0 and twins("AB") == 1 and twins("ab") is None


# -- bug 1: the mislabelled capture, and a label map ----------------------------------------------
def test_mislabelled_capture_exits_2_and_a_label_map_gives_the_same_curves(short, solved, tmp_path, capsys):
    studio = {label: f"M{i:02d}" for i, label in enumerate(crossmap.load(short).labels)}
    bad = renamed(short, tmp_path, studio.get)
    out = tmp_path / "bad.csv"
    code, _, err = cli(capsys, "retarget", bad, "--rig", TILLY, "--out", out, "--quiet")
    line = error_line(err)
    assert code == 2 and not out.exists()
    assert "renamed.c3d" in line and "capture labels 'M00', 'M01'" in line and "rig sites 'ULip_C'" in line
    assert "--labels MAP.json" in line and "--correspondence closest" in line
    label_map = tmp_path / "studio.json"
    label_map.write_text(json.dumps({v: k for k, v in studio.items()}))
    assert cli(capsys, "retarget", bad, "--rig", TILLY, "--labels", label_map, "--out", out, "--quiet")[0] == 0
    a, b = crossmap.load(out), solved
    assert a.controls == b.controls and np.abs(a.values - b.values).max() <= 1e-6


@pytest.mark.slow  # one more retarget of the short take; LabelLookup's test covers the rule itself
def test_spelling_is_matched_without_a_map(short, solved, tmp_path, capsys):
    loud = renamed(short, tmp_path, lambda x: x.upper().replace("_", ""), "loud.c3d")
    out = tmp_path / "loud.csv"
    assert cli(capsys, "retarget", loud, "--rig", TILLY, "--out", out, "--quiet")[0] == 0
    np.testing.assert_allclose(crossmap.load(out).values, solved.values, atol=1e-6)


def test_geometric_route_warns_of_missing_sites_once_and_leaks_no_numpy_warning(short, tmp_path):
    from crossmap.mapper import CrossMapper

    cap = crossmap.load(short)
    keep = [m for m, label in enumerate(cap.labels) if label not in ("Corner_L", "Corner_R", "LLip_C", "ULip_C")]
    lacking = Capture(cap.points[:, keep], [cap.labels[m] for m in keep], cap.fps, cap.units)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mapper = CrossMapper(rig=crossmap.load(TILLY)).fit(lacking)
        mapper.retarget(lacking)
    messages = [str(w.message) for w in caught]
    missing = [m for m in messages if "missing from the capture" in m]
    assert len(missing) == 1 and missing[0].startswith("4 of the 40 marker sites the rig knows"), messages
    assert all(w.category is CorrespondenceWarning for w in caught), messages  # no "Mean of empty slice"
    assert not any("mapper does not know" in m for m in messages)


def test_closest_point_options_need_closest(short, tmp_path, capsys):
    anchors = tmp_path / "anchors.json"
    anchors.write_text(json.dumps({"ULip_C": 0}))
    code, _, err = cli(capsys, "retarget", short, "--rig", TILLY, "--anchors", anchors, "--out", tmp_path / "x.csv")
    assert code == 2 and "give --correspondence closest" in error_line(err)
    code, _, err = cli(capsys, "retarget", short, "--rig", TILLY, "--keys", anchors, "--correspondence", "closest",
                       "--out", tmp_path / "x.csv")
    assert code == 2 and "--correspondence applies to the geometric route" in error_line(err)


# -- bugs 4 and 10: outputs ---------------------------------------------------------------------
def test_batch_out_must_be_a_folder_and_no_input_is_overwritten(short, tmp_path, capsys):
    other = tmp_path / "other.c3d"
    other.write_bytes(short.read_bytes())
    code, _, err = cli(capsys, "retarget", short, other, "--rig", TILLY, "--out", tmp_path / "x.csv")
    assert code == 2 and "several captures are written into a folder" in error_line(err)
    assert not (tmp_path / "x.csv").exists()
    label_map = tmp_path / "map.json"
    label_map.write_text(json.dumps({"M00": "ULip_C"}))
    before = label_map.read_bytes()
    code, _, err = cli(capsys, "retarget", short, "--rig", TILLY, "--labels", label_map, "--out", label_map)
    assert code == 2 and "map.json: is --labels this command reads" in error_line(err)
    assert label_map.read_bytes() == before
    takes = tmp_path / "takes"
    takes.mkdir()
    for name in ("a.npz", "b.npz"):
        crossmap.save(crossmap.load(short), takes / name)
    before = (takes / "a.npz").read_bytes()
    code, _, err = cli(capsys, "retarget", takes, "--pattern", "*.npz", "--rig", TILLY, "--out", takes,
                       "--suffix", ".npz")
    assert code == 2 and "a.npz: is a capture this command reads" in error_line(err)
    assert (takes / "a.npz").read_bytes() == before


# -- bugs 7, 8, 9: the residual limit and the exports -----------------------------------------------
def test_max_residual_lists_every_frame_and_records_the_threshold(short, solved, tmp_path, capsys, monkeypatch):
    import crossmap.viz

    monkeypatch.setattr(crossmap.viz, "render_fit", lambda *a, **kw: None)  # the 3-D picture is not checked here
    out, report = tmp_path / "t.livelink.csv", tmp_path / "report"
    code, stdout, err = cli(capsys, "retarget", short, "--rig", TILLY, "--out", out, "--report", report,
                            "--json", "--quiet", "--max-residual", 1e-4)
    info = json.loads(stdout)
    assert code == 1 and info["max_residual_mm"] == 1e-4
    rms = {int(r["frame"]): float(r["rms_mm"]) for r in csv.DictReader((report / "frames.csv").open())}
    over = [f for f, v in rms.items() if v > 1e-4]
    assert len(over) > 1 and info["over_limit_frames"] == over
    marked = [int(r["frame"]) for r in csv.DictReader((report / "frames.csv").open()) if r["over_limit"] == "1"]
    assert marked == over and json.loads((report / "summary.json").read_text())["max_residual_mm"] == 1e-4
    assert f"{len(over)} frames over the limit" in err
    # the Live Link Face CSV: its header, ARKit names, read back equal
    header = out.read_text().splitlines()[0].split(",")
    assert header[:3] == ["Timecode", "BlendShapeCount", "EyeBlinkLeft"] and "JawOpen" in header
    back = crossmap.load(out, names=crossmap.load(TILLY).controls)
    want = solved
    np.testing.assert_allclose(back.values, want.values[:, [want.controls.index(c) for c in back.controls]],
                               atol=1e-12)


def test_format_time_unit_and_node_reach_every_writer(tmp_path, capsys):
    from crossmap.io import curves_options

    assert curves_options(tmp_path / "t.csv", format="livelink") == {"format": "livelink"}
    with pytest.raises(crossmap.CrossmapError, match="the node option applies to .anim, not .csv"):
        curves_options(tmp_path / "t.csv", node="face")
    c = Curves(np.linspace(0, 1, 60)[:, None], ["jawOpen"], 30.0)
    crossmap.save(c, tmp_path / "t.anim", **curves_options(tmp_path / "t.anim", time_unit="film", node="face_bs"))
    doc = read_anim((tmp_path / "t.anim").read_text())
    assert doc["header"]["timeUnit"] == "film" and "face_bs" in (tmp_path / "t.anim").read_text()


# -- bug 2: resume resumes everything a take produces ------------------------------------------------
def test_a_take_writes_its_report_before_its_curves(short, tmp_path, monkeypatch):
    import crossmap.retarget.job as job_module
    from crossmap.retarget.job import RetargetJob, retarget_file

    def interrupted(*args, **kw):
        calls.append(args)
        raise KeyboardInterrupt

    calls = []
    monkeypatch.setattr(job_module, "write_report", interrupted)
    out = tmp_path / "t.csv"
    with pytest.raises(KeyboardInterrupt):
        retarget_file(RetargetJob(rig=TILLY), short, out, report=tmp_path / "report")
    assert len(calls) == 1 and not out.exists()  # so --resume does this take again, report and all


# -- bugs 11, 12: the user's words ------------------------------------------------------------------
def test_errors_in_the_users_words_and_capture_info(short, tmp_path, capsys):
    (tmp_path / "empty.c3d").write_bytes(b"")
    (tmp_path / "x.TRC").write_text("PathFileType\t4\n")
    cases = [(["capture", "info", tmp_path / "empty.c3d"], "empty.c3d: the file is empty"),
             (["capture", "info", MESHES / "tilly"], "a folder is not a capture or curves"),
             (["retarget", short, "--rig", TILLY, "--mapper", MESHES / "tilly", "--out", tmp_path / "o.csv"],
              "a folder is not a mapper")]
    for argv, message in cases:
        code, _, err = cli(capsys, *argv)
        assert code == 2 and message in error_line(err), (argv, err)
    code, out, _ = cli(capsys, "capture", "info", short)
    assert code == 0 and "duration_s          1.0\n" in out or "duration_s         1.0" in out
    assert "gaps" in out and "bounds" in out
    info = json.loads(cli(capsys, "capture", "info", short, "--json")[1])
    assert info["markers"][0].keys() >= {"label", "missing_frames", "gaps", "longest_gap"}
    assert len(info["bounds"]["min"]) == 3


def test_ctrl_c_in_a_batch_says_what_finished_and_how_to_continue(short, tmp_path, capsys, monkeypatch):
    import crossmap.retarget.job as job_module

    takes = tmp_path / "takes"
    takes.mkdir()
    for name in ("a.c3d", "b.c3d", "c.c3d"):
        (takes / name).write_bytes(short.read_bytes())
    done = []

    def task(item, job, report_root=None):
        if len(done) == 2:
            raise KeyboardInterrupt
        crossmap.save(Curves(np.zeros((2, 1)), ["jawOpen"], 60.0), item.output)
        done.append(item)

    monkeypatch.setattr(job_module, "batch_task", task)
    code, _, err = cli(capsys, "retarget", takes, "--rig", TILLY, "--out", tmp_path / "curves", "--quiet")
    assert code == 130
    assert "interrupted: 2 of 3 takes finished this run (0 skipped as done before); the same command with " \
           "--resume continues" in err


def test_up_z_changes_nothing_on_the_geometric_route_and_help_says_why(short, solved, tmp_path, capsys):
    """A z-up copy of the take gives the y-up take's curves with --up z and without it: the
    route's similarity fit absorbs the axis, which is what --help says."""
    cap = crossmap.load(short)
    z_up = tmp_path / "z_up.c3d"
    crossmap.save(Capture(cap.points[..., [0, 2, 1]] * np.array([1.0, -1.0, 1.0]), cap.labels, cap.fps, cap.units),
                  z_up)
    for flags in (["--up", "z"], []):
        out = tmp_path / f"z{len(flags)}.npz"
        assert main(["retarget", str(z_up), "--rig", TILLY, "--out", str(out), "--quiet", *flags]) == 0
        assert np.abs(crossmap.load(out).values - solved.values).max() < 1e-6
    with pytest.raises(SystemExit):
        main(["retarget", "--help"])
    assert "absorbs the axis" in " ".join(capsys.readouterr().out.split())


def test_a_units_slip_names_the_file_and_the_flag(short, tmp_path, capsys):
    cap = crossmap.load(short)
    metres = tmp_path / "metres.c3d"
    crossmap.save(Capture(cap.points / 1000.0 * {"mm": 1, "cm": 10, "m": 1000}[cap.units], cap.labels, cap.fps,
                          cap.units), metres)  # the numbers in metres, the header still saying mm/cm
    code, _, err = cli(capsys, "retarget", metres, "--rig", TILLY, "--out", tmp_path / "x.csv")
    line = error_line(err)
    assert code == 2 and "metres.c3d" in line and "too small" in line and "give --units m" in line


def test_an_empty_textgrid_says_so(tmp_path):
    from dam.errors import FormatError
    from dam.phones.alignment import read_textgrid

    (tmp_path / "s.TextGrid").write_text("")
    with pytest.raises(FormatError, match=r"s.TextGrid: the file is empty \(0 bytes\)"):
        read_textgrid(tmp_path / "s.TextGrid")
