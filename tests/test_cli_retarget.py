"""`crossmap retarget`, `crossmap train`, `crossmap keys` on a small virtual-actor corpus: bad input
first (exit 2, one line, nothing written), then every route and output format, the report and
--max-residual, batches with a corrupt take, and key-face proposals; then, on one short take of
tilly's own sites (conftest's short_take), what a first day with the tool found (issue 19): label
matching and label maps, outputs that are folders or inputs, the residual limit's frames, resume,
Ctrl-C, --up and units slips."""

from __future__ import annotations

import csv
import json
import re
import shutil

import numpy as np
import pytest

import crossmap
from crossmap import Capture, Curves
from crossmap.cli import main
from crossmap.io.keys import read_keys

from fixtures import MESHES


TILLY, ACTOR = str(MESHES / "tilly"), str(MESHES / "actor")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    from crossmap.characters import load_character
    from dam.actor.takes import write_corpus

    out = tmp_path_factory.mktemp("corpus") / "corpus"
    write_corpus(out, n_takes=4, seed=0, character=load_character("tilly"), actor=load_character("actor"),
                 character_name="tilly", actor_name="actor")
    return out


def cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str) -> str:
    lines = [line for line in err.splitlines() if not line.startswith("crossmap: warning:")]
    assert len(lines) == 1 and lines[0].startswith("crossmap: error: "), err
    return lines[0]


def take(corpus, i: int):
    return corpus / "takes" / f"take{i:03d}.c3d"


# -- bad input ------------------------------------------------------------------------------
def test_bad_input_exits_2_with_one_line_and_writes_nothing(corpus, tmp_path, capsys):
    out = tmp_path / "out.csv"
    keys = json.loads((corpus / "keys.json").read_text())
    unknown = tmp_path / "unknown.json"
    unknown.write_text(json.dumps({**keys, "controls": {**keys["controls"], "eyeBlink_L": [0, 3]},
                                   "capture": str(corpus / "keys.c3d")}))
    late = tmp_path / "late.json"
    late.write_text(json.dumps({**keys, "controls": {"jawOpen": [330, 400]}, "capture": str(corpus / "keys.c3d")}))
    cases = [
        ([tmp_path / "nope.c3d", "--rig", TILLY, "--out", out], "nope.c3d: no such file"),
        ([take(corpus, 0), "--rig", TILLY, "--out", tmp_path / "out.xyz"], "cannot write curves as '.xyz'"),
        ([take(corpus, 0), "--rig", TILLY, "--keys", unknown, "--out", out], "controls the rig lacks: eyeBlink_L"),
        ([take(corpus, 0), "--rig", TILLY, "--keys", late, "--out", out], "past the capture's end .*: jawOpen"),
        ([take(corpus, 0), "--rig", TILLY, "--neutral-frame", 99999, "--out", out], "neutral frame 99999 is past"),
        ([take(corpus, 0), "--rig", TILLY, "--units", "m", "--out", out], "1,0..x too large"),
        ([take(corpus, 0), "--rig", TILLY, "--l2", -1, "--out", out], "'l2' parameter of CrossMapper must be a float in the range"),
        ([take(corpus, 0), "--rig", TILLY, "--reduce", 0.01, "--out", out], "keyframe reduction applies to"),
        ([take(corpus, 0), "--rig", TILLY, "--max-residual", 0, "--out", out], "max_residual must be a positive number of mm"),
    ]
    for argv, message in cases:
        code, _, err = cli(capsys, "retarget", *argv)
        assert code == 2, (argv, err)
        assert re.search(message, one_line_error(err)), (message, err)
        assert not out.exists() and not (tmp_path / "out.xyz").exists()


def test_mapper_for_another_rig_is_refused(corpus, tmp_path, capsys):
    takes = [take(corpus, i) for i in range(3)]
    curves = [p.with_name(p.stem + ".truth.csv") for p in takes]
    mapper = tmp_path / "tilly.npz"
    code, _, err = cli(capsys, "train", *takes, "--curves", *curves, "--rig", TILLY, "--out", mapper)
    assert code == 0 and mapper.exists() and "cross-validated error" in err
    code, _, err = cli(capsys, "retarget", take(corpus, 3), "--rig", ACTOR, "--mapper", mapper,
                       "--out", tmp_path / "x.csv")
    assert code == 2 and "fitted for another rig" in one_line_error(err) and not (tmp_path / "x.csv").exists()
    code, _, err = cli(capsys, "train", *takes, "--curves", *curves[:2], "--rig", TILLY, "--out", tmp_path / "m.npz")
    assert code == 2 and "3 captures but 2 curve files" in one_line_error(err)
    # the trained mapper retargets the held-out take, and --l1 overrides what the file says
    code, _, _ = cli(capsys, "retarget", take(corpus, 3), "--rig", TILLY, "--mapper", mapper, "--l1", 0.01,
                     "--out", tmp_path / "t.csv")
    truth = crossmap.load(corpus / "takes" / "take003.truth.csv")
    got = crossmap.load(tmp_path / "t.csv")
    assert code == 0 and got.controls == truth.controls
    assert np.sqrt(np.mean((got.values - truth.values) ** 2)) < 0.1  # three training takes only


# -- one take --------------------------------------------------------------------------------
def test_retarget_every_output_format(corpus, tmp_path, capsys):
    for suffix, extra in ((".npz", []), (".anim", []), (".glb", []), (".json", ["--reduce", "0.001"])):  # .csv: the others
        out = tmp_path / f"take{suffix}"
        code, _, err = cli(capsys, "retarget", take(corpus, 0), "--rig", TILLY, "--out", out, "--quiet", *extra)
        assert code == 0 and out.exists(), err
        assert f"wrote {out}" in err
        if suffix == ".npz":
            curves = crossmap.load(out)
            assert isinstance(curves, Curves) and curves.n_frames == crossmap.load(take(corpus, 0)).n_frames
    assert crossmap.load(tmp_path / "take.glb").n_controls == 16  # the rig, with its morph targets
    reduced = crossmap.load(tmp_path / "take.json")
    assert isinstance(reduced, Curves) and set(reduced.controls) == set(crossmap.load(tmp_path / "take.npz").controls)


def test_json_summary_report_and_max_residual(corpus, tmp_path, capsys):
    out, report = tmp_path / "k.csv", tmp_path / "report"
    code, stdout, err = cli(capsys, "retarget", take(corpus, 1), "--rig", TILLY, "--keys", corpus / "keys.json",
                            "--out", out, "--report", report, "--json", "--max-residual", 0.05)
    assert code == 1 and "over the limit of 0.05 mm" in err
    assert out.exists() and (report / "index.html").exists() and (report / "fitted_vs_captured.png").exists()
    info = json.loads(stdout)
    assert info["route"] == "key-face" and info["space"] == "actor" and info["capture"] == "take001.c3d"
    assert [c["name"] for c in info["controls"]] == list(crossmap.load(TILLY).controls)
    assert set(info["residual_mm"]) >= {"rms", "frame_rms_median", "frame_rms_p95", "frame_rms_max", "worst_frame"}
    assert isinstance(info["flagged_frames"], list)
    limit = info["residual_mm"]["frame_rms_max"] + 0.01
    code, _, _ = cli(capsys, "retarget", take(corpus, 1), "--rig", TILLY, "--keys", corpus / "keys.json",
                     "--out", out, "--max-residual", limit)
    assert code == 0


# -- batches ---------------------------------------------------------------------------------
@pytest.mark.slow  # five retargets and two reports (~5 s); tests/test_batch.py covers the runner itself
def test_batch_reports_a_corrupt_take_and_resumes(corpus, tmp_path, capsys):
    folder = tmp_path / "takes"
    folder.mkdir()
    for i in range(2):
        shutil.copy(take(corpus, i), folder)
    (folder / "broken.c3d").write_bytes(b"not a c3d file at all")
    out = tmp_path / "curves"
    code, _, err = cli(capsys, "retarget", folder, "--rig", TILLY, "--out", out, "--report", tmp_path / "reports",
                       "--quiet")
    assert code == 1 and "2 done, 0 skipped, 1 failed" in err and "broken.c3d" in err
    assert sorted(p.name for p in out.iterdir()) == ["take000.csv", "take001.csv"]
    assert (tmp_path / "reports" / "take001" / "index.html").exists()
    (folder / "broken.c3d").unlink()
    code, stdout, err = cli(capsys, "retarget", folder, "--rig", TILLY, "--out", out, "--resume", "--json",
                            "--quiet")
    assert code == 0 and "0 done, 2 skipped, 0 failed" in err
    assert len(json.loads(stdout)["skipped"]) == 2
    # several files name a batch too, with the outputs' format from --suffix
    code, _, err = cli(capsys, "retarget", take(corpus, 2), take(corpus, 3), "--rig", TILLY, "--out",
                       tmp_path / "anim", "--suffix", ".anim", "--quiet", "--max-residual", 0.01, "--smooth", 0)
    assert code == 1 and "2 failed" in err and "over the limit" in err
    assert sorted(p.name for p in (tmp_path / "anim").iterdir()) == ["take002.anim", "take003.anim"]


# -- key-face proposals ----------------------------------------------------------------------
def test_keys_proposes_frames_to_sculpt(corpus, tmp_path, capsys):
    out = tmp_path / "proposed.json"
    code, _, err = cli(capsys, "keys", take(corpus, 0), "--rig", ACTOR, "--count", 6, "--out", out)
    assert code == 0 and "rename key0" in err
    keys = read_keys(out)
    assert list(keys.controls) == [f"key{i}" for i in range(6)]
    frames = [a for a, _ in keys.controls.values()]
    assert frames == sorted(frames) and len(set(frames)) == 6
    assert (out.parent / keys.capture).resolve() == take(corpus, 0).resolve()
    code, _, err = cli(capsys, "keys", take(corpus, 0), "--count", 6, "--out", tmp_path / "x.json")
    assert code == 2 and "give a rig or their labels" in one_line_error(err)
    code, _, err = cli(capsys, "keys", take(corpus, 0), "--head-markers", "Forehead_C,Temple_L,Temple_R,NoseBridge",
                       "--count", 100000, "--out", tmp_path / "x.json")
    assert code == 2 and "100000 proposals need at least 100001" in one_line_error(err)
    assert not (tmp_path / "x.json").exists()


# -- a first day with the tool (issue 19): one short take of tilly's own sites -------------------
@pytest.fixture(scope="module")
def solved(short_take, tmp_path_factory):
    """The short take retargeted from its right labels (the geometric route)."""
    out = tmp_path_factory.mktemp("solved") / "solved.npz"
    assert main(["retarget", str(short_take), "--rig", TILLY, "--out", str(out), "--quiet"]) == 0
    return crossmap.load(out)


def renamed(path, tmp_path, rename, name="renamed.c3d"):
    cap = crossmap.load(path)
    out = tmp_path / name
    crossmap.save(Capture(cap.points, [rename(x) for x in cap.labels], cap.fps, cap.units), out)
    return out


def test_mislabelled_capture_exits_2_and_a_label_map_gives_the_same_curves(short_take, solved, tmp_path, capsys):
    studio = {label: f"M{i:02d}" for i, label in enumerate(crossmap.load(short_take).labels)}
    bad = renamed(short_take, tmp_path, studio.get)
    out = tmp_path / "bad.csv"
    code, _, err = cli(capsys, "retarget", bad, "--rig", TILLY, "--out", out, "--quiet")
    line = one_line_error(err)
    assert code == 2 and not out.exists()
    assert "renamed.c3d" in line and "capture labels 'M00', 'M01'" in line and "rig sites 'ULip_C'" in line
    assert "--labels MAP.json" in line and "--correspondence closest" in line
    label_map = tmp_path / "studio.json"
    label_map.write_text(json.dumps({v: k for k, v in studio.items()}))
    assert cli(capsys, "retarget", bad, "--rig", TILLY, "--labels", label_map, "--out", out, "--quiet")[0] == 0
    a, b = crossmap.load(out), solved
    assert a.controls == b.controls and np.abs(a.values - b.values).max() <= 1e-6


@pytest.mark.slow  # one more retarget of the short take; LabelLookup's test covers the rule itself
def test_spelling_is_matched_without_a_map(short_take, solved, tmp_path, capsys):
    loud = renamed(short_take, tmp_path, lambda x: x.upper().replace("_", ""), "loud.c3d")
    out = tmp_path / "loud.csv"
    assert cli(capsys, "retarget", loud, "--rig", TILLY, "--out", out, "--quiet")[0] == 0
    np.testing.assert_allclose(crossmap.load(out).values, solved.values, atol=1e-6)


def test_closest_point_options_need_closest(short_take, tmp_path, capsys):
    anchors = tmp_path / "anchors.json"
    anchors.write_text(json.dumps({"ULip_C": 0}))
    code, _, err = cli(capsys, "retarget", short_take, "--rig", TILLY, "--anchors", anchors, "--out", tmp_path / "x.csv")
    assert code == 2 and "give --correspondence closest" in one_line_error(err)
    code, _, err = cli(capsys, "retarget", short_take, "--rig", TILLY, "--keys", anchors, "--correspondence", "closest",
                       "--out", tmp_path / "x.csv")
    assert code == 2 and "--correspondence applies to the geometric route" in one_line_error(err)


def test_batch_out_must_be_a_folder_and_no_input_is_overwritten(short_take, tmp_path, capsys):
    other = tmp_path / "other.c3d"
    other.write_bytes(short_take.read_bytes())
    code, _, err = cli(capsys, "retarget", short_take, other, "--rig", TILLY, "--out", tmp_path / "x.csv")
    assert code == 2 and "several captures are written into a folder" in one_line_error(err)
    assert not (tmp_path / "x.csv").exists()
    label_map = tmp_path / "map.json"
    label_map.write_text(json.dumps({"M00": "ULip_C"}))
    before = label_map.read_bytes()
    code, _, err = cli(capsys, "retarget", short_take, "--rig", TILLY, "--labels", label_map, "--out", label_map)
    assert code == 2 and "map.json: is --labels this command reads" in one_line_error(err)
    assert label_map.read_bytes() == before
    takes = tmp_path / "takes"
    takes.mkdir()
    for name in ("a.npz", "b.npz"):
        crossmap.save(crossmap.load(short_take), takes / name)
    before = (takes / "a.npz").read_bytes()
    code, _, err = cli(capsys, "retarget", takes, "--pattern", "*.npz", "--rig", TILLY, "--out", takes,
                       "--suffix", ".npz")
    assert code == 2 and "a.npz: is a capture this command reads" in one_line_error(err)
    assert (takes / "a.npz").read_bytes() == before


def test_a_folder_for_the_mapper_says_so(short_take, tmp_path, capsys):
    code, _, err = cli(capsys, "retarget", short_take, "--rig", TILLY, "--mapper", MESHES / "tilly", "--out", tmp_path / "o.csv")
    assert code == 2 and "a folder is not a mapper" in one_line_error(err), err


def test_a_units_slip_names_the_file_and_the_flag(short_take, tmp_path, capsys):
    cap = crossmap.load(short_take)
    metres = tmp_path / "metres.c3d"
    crossmap.save(Capture(cap.points / 1000.0 * {"mm": 1, "cm": 10, "m": 1000}[cap.units], cap.labels, cap.fps,
                          cap.units), metres)  # the numbers in metres, the header still saying mm/cm
    code, _, err = cli(capsys, "retarget", metres, "--rig", TILLY, "--out", tmp_path / "x.csv")
    line = one_line_error(err)
    assert code == 2 and "metres.c3d" in line and "too small" in line and "give --units m" in line


def test_max_residual_lists_every_frame_and_records_the_threshold(short_take, solved, tmp_path, capsys, monkeypatch):
    import crossmap.viz

    monkeypatch.setattr(crossmap.viz, "render_fit", lambda *a, **kw: None)  # the 3-D picture is not checked here
    out, report = tmp_path / "t.livelink.csv", tmp_path / "report"
    code, stdout, err = cli(capsys, "retarget", short_take, "--rig", TILLY, "--out", out, "--report", report,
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


def test_a_take_writes_its_report_before_its_curves(short_take, tmp_path, monkeypatch):
    import crossmap.retarget.job as job_module
    from crossmap.retarget.job import RetargetJob, retarget_file

    def interrupted(*args, **kw):
        calls.append(args)
        raise KeyboardInterrupt

    calls = []
    monkeypatch.setattr(job_module, "write_report", interrupted)
    out = tmp_path / "t.csv"
    with pytest.raises(KeyboardInterrupt):
        retarget_file(RetargetJob(rig=TILLY), short_take, out, report=tmp_path / "report")
    assert len(calls) == 1 and not out.exists()  # so --resume does this take again, report and all


def test_ctrl_c_in_a_batch_says_what_finished_and_how_to_continue(short_take, tmp_path, capsys, monkeypatch):
    import crossmap.retarget.job as job_module

    takes = tmp_path / "takes"
    takes.mkdir()
    for name in ("a.c3d", "b.c3d", "c.c3d"):
        (takes / name).write_bytes(short_take.read_bytes())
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


def test_up_z_changes_nothing_on_the_geometric_route_and_help_says_why(short_take, solved, tmp_path, capsys):
    """A z-up copy of the take gives the y-up take's curves with --up z and without it: the
    route's similarity fit absorbs the axis, which is what --help says."""
    cap = crossmap.load(short_take)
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
