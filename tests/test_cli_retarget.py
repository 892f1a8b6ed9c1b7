"""`crossmap retarget`, `crossmap train`, `crossmap keys` on a small virtual-actor corpus: bad input
first (exit 2, one line, nothing written), then every route and output format, the report and
--max-residual, batches with a corrupt take, and key-face proposals."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

import crossmap
from crossmap import Curves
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
