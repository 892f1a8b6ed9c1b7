"""`dam train`, `dam synth`, `dam eval`, `dam compare`: bad input (exit 2, one line, nothing
written) first, then train -> synth round trips through every curves format, and the scores."""

import json
import shutil

import numpy as np
import pytest

import crossmap
from crossmap.core.curves import Curves
from dam.phones.alignment import read_textgrid
from dam.cli import main
from dam.model.file import load_model

from fixtures import ROOT, assert_picture


SPEECH = ROOT / "dam" / "data" / "speech"
#: DAM parameters that skip the refitted cross-validation of the prior on sigma and the timebase
#: (seconds of CPU each)
FAST = '{"sigma_prior": 10, "timebase": 0.5}'


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """Eight takes of the virtual actor at 30 fps: six train, two test."""
    folder = tmp_path_factory.mktemp("lipsync") / "corpus"
    assert main(["corpus", "--out", str(folder), "--takes", "8", "--fps", "30", "--seed", "4", "--quiet"]) == 0
    return folder


@pytest.fixture(scope="module")
def model(corpus):
    """A one-mode DAM trained by the command line (fast enough for the default suite: the prior on
    sigma and the timebase given, so no refitted cross-validation; test_model and test_shrinkage
    cover that)."""
    path = corpus.parent / "tilly.dam.npz"
    assert main(["train", str(corpus), "--out", str(path), "--max-modes", "1", "--params", FAST, "--quiet"]) == 0
    return path


def _one_error_line(code, err, *words):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dam: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])


# --- bad input ------------------------------------------------------------------------------------

def test_train_refuses_a_missing_corpus(capsys, tmp_path):
    code, _, err = _run(capsys, "train", tmp_path / "nothing", "--out", tmp_path / "m.npz")
    _one_error_line(code, err, "nothing")
    assert not (tmp_path / "m.npz").exists()


def test_train_refuses_a_model_path_that_is_not_npz(capsys, corpus, tmp_path):
    code, _, err = _run(capsys, "train", corpus, "--out", tmp_path / "m.csv")
    _one_error_line(code, err, "m.csv", ".npz")


def test_train_refuses_dam_options_for_a_baseline(capsys, corpus, tmp_path):
    code, _, err = _run(capsys, "train", corpus, "--out", tmp_path / "m.npz", "--method", "mmm", "--degree", "2")
    _one_error_line(code, err, "--degree")


@pytest.mark.parametrize("command", ["train", "compare"])
def test_train_and_compare_refuse_fewer_than_one_job(capsys, corpus, tmp_path, command):
    out = ["--out", tmp_path / "m.npz"] if command == "train" else []
    code, _, err = _run(capsys, command, corpus, *out, "--jobs", "0")
    _one_error_line(code, err, "--jobs must be >= 1, got 0")


def test_train_checks_the_output_folder_before_training(capsys, corpus, tmp_path):
    code, _, err = _run(capsys, "train", corpus, "--out", tmp_path / "missing" / "m.npz", "--quiet")
    _one_error_line(code, err, "missing")


def test_train_names_the_take_whose_curves_and_phones_disagree(capsys, corpus, tmp_path):
    bad = tmp_path / "corpus"
    (bad / "takes").mkdir(parents=True)
    manifest = json.loads((corpus / "manifest.json").read_text())
    (bad / "manifest.json").write_text(json.dumps(manifest))
    for f in (corpus / "takes").iterdir():
        (bad / "takes" / f.name).write_bytes(f.read_bytes())
    first = manifest["train"][0]
    c = crossmap.load(bad / "takes" / f"{first}.truth.csv")
    crossmap.save(Curves(c.values[: c.n_frames // 2], c.controls, c.fps), bad / "takes" / f"{first}.truth.csv")
    code, _, err = _run(capsys, "train", bad, "--out", tmp_path / "m.npz", "--quiet")
    _one_error_line(code, err, f"{first}.truth.csv", "TextGrid")


def test_train_refuses_a_curve_suffix_the_takes_lack(capsys, corpus, tmp_path):
    code, _, err = _run(capsys, "train", corpus, "--curves", ".retarget.csv", "--out", tmp_path / "m.npz")
    _one_error_line(code, err, ".retarget.csv")


def test_synth_refuses_a_corrupt_model(capsys, corpus, tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    tg = next((corpus / "takes").glob("*.TextGrid"))
    code, _, err = _run(capsys, "synth", bad, "--textgrid", tg, "--out", tmp_path / "x.csv")
    _one_error_line(code, err, "bad.npz")
    assert not (tmp_path / "x.csv").exists()


def test_synth_refuses_a_file_that_is_no_model(capsys, corpus, tmp_path):
    other = tmp_path / "curves.npz"
    crossmap.save(Curves(np.zeros((3, 1)), ["a"], 30.0), other)
    tg = next((corpus / "takes").glob("*.TextGrid"))
    code, _, err = _run(capsys, "synth", other, "--textgrid", tg, "--out", tmp_path / "x.csv")
    _one_error_line(code, err, "curves.npz", "lip-sync model")


@pytest.mark.parametrize("argv, words", [
    (["--text", "hello"], ["--audio"]),
    (["--out-suffix", ".glb"], [".glb", "rig"]),
    (["--reduce", "0.01"], ["reduction", ".csv"]),
    (["--rig", "moss"], ["moss", "lacks"]),
    (["--out-suffix", ".obj"], ["cannot write curves"]),
])
def test_synth_refuses_options_that_do_not_fit(capsys, corpus, model, tmp_path, argv, words):
    suffix = ".csv"
    if argv[0] == "--out-suffix":
        suffix, argv = argv[1], []
    out = tmp_path / f"x{suffix}"
    tg = next((corpus / "takes").glob("*.TextGrid"))
    code, _, err = _run(capsys, "synth", model, "--textgrid", tg, "--out", out, *argv)
    _one_error_line(code, err, *words)
    assert not out.exists()


def test_eval_refuses_a_model_of_other_controls(capsys, corpus, tmp_path):
    from dam.model.dam import DAM
    from dam.model.file import save_model

    tg = read_textgrid(next((corpus / "takes").glob("*.TextGrid")))
    n = int(np.floor(tg.end * 30)) + 1
    est = DAM(max_modes=1).fit([tg], [Curves(np.random.default_rng(0).random((n, 1)), ["other"], 30.0)])
    save_model(est, tmp_path / "other.npz")
    code, _, err = _run(capsys, "eval", tmp_path / "other.npz", corpus)
    _one_error_line(code, err, "controls")


# --- train -> synth -------------------------------------------------------------------------------

def test_train_writes_a_model_of_the_corpus_controls(corpus, model):
    est = load_model(model)
    manifest = json.loads((corpus / "manifest.json").read_text())
    assert list(est.controls_) == manifest["controls"]
    assert est.model_.fps == 30.0 and est.model_.training["n_takes"] == len(manifest["train"])


def test_synth_writes_one_row_per_frame_from_zero_to_the_textgrid_end(capsys, corpus, model, tmp_path):
    test_id = json.loads((corpus / "manifest.json").read_text())["test"][0]
    tg = corpus / "takes" / f"{test_id}.TextGrid"
    out = tmp_path / "line.csv"
    code, stdout, err = _run(capsys, "synth", model, "--textgrid", tg, "--fps", "24", "--out", out, "--json")
    assert code == 0, err
    curves = crossmap.load(out)
    alignment = read_textgrid(tg)
    assert curves.fps == 24.0 and curves.start == 0.0
    assert curves.n_frames == int(np.floor(alignment.end * 24 + 1e-9)) + 1
    expected = load_model(model).predict(alignment, 24.0)
    np.testing.assert_allclose(curves.values, expected.values, atol=1e-6)
    summary = json.loads(stdout)
    assert summary["n_frames"] == curves.n_frames and summary["n_phones"] == len(alignment)


def test_synth_clips_to_the_rig_and_writes_every_format(capsys, corpus, model, tmp_path):
    tg = corpus / "takes" / (json.loads((corpus / "manifest.json").read_text())["test"][1] + ".TextGrid")
    rig = crossmap.load(ROOT / "meshes" / "tilly")
    reference = load_model(model).predict(read_textgrid(tg), rig=rig)
    lo, hi = rig.ranges[[rig.controls.index(n) for n in reference.controls]].T
    assert (reference.values >= lo - 1e-12).all() and (reference.values <= hi + 1e-12).all()
    for suffix, extra in ((".npz", []), (".anim", []), (".glb", ["--reduce", "0"]), (".json", [])):
        out = tmp_path / f"line{suffix}"
        code, _, err = _run(capsys, "synth", model, "--textgrid", tg, "--rig", "tilly", "--out", out, *extra)
        assert code == 0 and out.is_file(), (suffix, err)
    back = crossmap.load(tmp_path / "line.npz")
    np.testing.assert_allclose(back.values, reference.values, atol=1e-9)


def test_synth_writes_csv_to_stdout(capsys, corpus, model):
    tg = next((corpus / "takes").glob("*.TextGrid"))
    code, out, err = _run(capsys, "synth", model, "--textgrid", tg, "--out", "-")
    assert code == 0, err
    header, *rows = out.strip().splitlines()
    assert header.split(",")[0].lower().startswith(("time", "frame")) and len(rows) > 10


def test_synth_from_audio_aligns_first(capsys, model, tmp_path):
    out = tmp_path / "dashwood.csv"
    code, stdout, err = _run(capsys, "synth", model, "--audio", SPEECH / "dashwood.wav",
                             "--transcript", SPEECH / "dashwood.txt", "--out", out, "--json")
    assert code == 0, err
    import soundfile

    seconds = soundfile.info(str(SPEECH / "dashwood.wav")).duration
    curves = crossmap.load(out)
    assert abs(curves.n_frames / curves.fps - seconds) < 0.1
    assert json.loads(stdout)["n_phones"] > 20


@pytest.mark.parametrize("argv, words", [
    (["--textgrid", "TG", "--movie", "M.mp4"], ["--movie", "--rig"]),
    (["--textgrid", "TG", "--rig", "tilly", "--movie", "M.avi"], ["M.avi", ".mp4 or .gif"]),
    (["--audio", SPEECH / "dashwood.wav", "--rig", "tilly", "--movie", "M.gif"], ["M.gif", "no sound"]),
    (["--textgrid", "TG", "--rig", "tilly", "--movie", "nowhere/M.mp4"], ["nowhere", "folder does not exist"]),
])
def test_synth_refuses_a_movie_it_cannot_make_before_any_work(capsys, corpus, model, tmp_path, argv, words):
    tg = next((corpus / "takes").glob("*.TextGrid"))
    argv = [tg if a == "TG" else tmp_path / a if str(a).startswith(("M.", "nowhere")) else a for a in argv]
    code, _, err = _run(capsys, "synth", model, *argv, "--out", tmp_path / "x.csv")
    _one_error_line(code, err, *words)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_synth_movie_plays_the_recording_with_the_curves(capsys, model, tmp_path):
    """The first 1.1 s of the recording ("Mr. Dashwood"), aligned, synthesized and rendered on tilly."""
    import soundfile

    from crossmap.viz.soundtrack import decode_audio, movie_streams

    samples, rate = soundfile.read(SPEECH / "dashwood.wav", dtype="float32")
    wav = tmp_path / "mister.wav"
    soundfile.write(wav, samples[:int(1.1 * rate)], rate, subtype="PCM_16")
    code, stdout, err = _run(capsys, "synth", model, "--audio", wav, "--text", "Mr. Dashwood", "--rig", "tilly",
                             "--out", tmp_path / "m.csv", "--movie", tmp_path / "m.mp4", "--json")
    assert code == 0, err
    assert json.loads(stdout)["movie"] == str(tmp_path / "m.mp4")
    curves = crossmap.load(tmp_path / "m.csv")
    video, audio = movie_streams(tmp_path / "m.mp4")
    assert video.duration == pytest.approx(curves.n_frames / curves.fps)
    assert abs(audio.duration - video.duration) <= 1 / video.rate

    def envelope(x, n=160):
        return np.sqrt((x[:len(x) // n * n].reshape(-1, n) ** 2).mean(axis=1))

    heard = envelope(decode_audio(tmp_path / "m.mp4", rate))
    source = envelope(samples[:len(heard) * 160])
    assert np.corrcoef(heard, source)[0, 1] >= 0.9


# --- eval and compare -----------------------------------------------------------------------------

def test_eval_scores_the_test_takes(capsys, corpus, model):
    code, out, err = _run(capsys, "eval", model, corpus, "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["split"] == "test" and result["n_takes"] == 2 and result["method"] == "dam"
    mean = result["mean"]
    assert 0 < mean["nrmse"] < 1.5 and 0 < mean["correlation"] <= 1
    assert set(result["per_control"]) == set(load_model(model).controls_)


def test_eval_scores_takes_whose_curves_end_a_frame_before_their_phones(capsys, corpus, model, tmp_path):
    """A video's last frame and an aligner's end differ by a frame or so: training accepts it, and
    so does scoring (it refused: "prediction has N frames, the truth N - 1")."""
    short = tmp_path / "short"
    shutil.copytree(corpus, short)
    for take in json.loads((short / "manifest.json").read_text())["test"]:
        path = short / "takes" / f"{take}.truth.csv"
        path.write_text("\n".join(path.read_text().splitlines()[:-1]) + "\n")
    code, out, err = _run(capsys, "eval", model, short, "--json")
    assert code == 0, err
    code, whole, err = _run(capsys, "eval", model, corpus, "--json")
    assert json.loads(out)["mean"]["nrmse"] == pytest.approx(json.loads(whole)["mean"]["nrmse"], rel=0.05)


def test_eval_on_the_train_split_fits_better_than_on_test(capsys, corpus, model):
    scores = {}
    for split in ("train", "test"):
        code, out, err = _run(capsys, "eval", model, corpus, "--split", split, "--json")
        assert code == 0, err
        scores[split] = json.loads(out)["mean"]["nrmse"]
    assert scores["train"] < scores["test"]


def test_compare_prints_the_table_and_plots_figure_4(capsys, corpus, tmp_path):
    plot = tmp_path / "figure4.png"
    code, out, err = _run(capsys, "compare", corpus, "--methods", "dam", "mmm", "--params", FAST, "--plot", plot,
                          "--quiet")
    assert code == 0, err
    assert "DAM" in out and "MMM" in out and "Cohen" not in out
    assert "NRMSE against DAM's, no interval with 2 test takes:" in out   # 2 held-out takes: too few
    assert_picture(plot)
    code, out, err = _run(capsys, "compare", corpus, "--methods", "mmm", "--json", "--quiet")
    assert code == 0 and set(json.loads(out)["methods"]) == {"mmm"}
    assert json.loads(out)["against"] == {"reference": "mmm", "resamples": 2000, "methods": {}}


def test_train_refuses_a_folder_without_manifest(capsys, tmp_path):
    (tmp_path / "takes").mkdir()
    code, _, err = _run(capsys, "train", tmp_path, "--out", tmp_path / "m.npz")
    _one_error_line(code, err, "manifest.json")


def test_train_names_takes_listed_without_their_files(capsys, corpus, tmp_path):
    manifest = json.loads((corpus / "manifest.json").read_text())
    manifest["train"].append("ghost")
    bad = tmp_path / "corpus"
    bad.mkdir()
    (bad / "manifest.json").write_text(json.dumps(manifest))
    (bad / "takes").symlink_to(corpus / "takes")
    code, _, err = _run(capsys, "train", bad, "--out", tmp_path / "m.npz")
    _one_error_line(code, err, "ghost.truth.csv")


def test_synth_refuses_overlapping_phones(capsys, model, tmp_path):
    tg = tmp_path / "overlap.TextGrid"
    tg.write_text('File type = "ooTextFile"\nObject class = "TextGrid"\n\nxmin = 0\nxmax = 1\ntiers? <exists>\n'
                  'size = 1\nitem []:\n    item [1]:\n        class = "IntervalTier"\n        name = "phones"\n'
                  '        xmin = 0\n        xmax = 1\n        intervals: size = 2\n        intervals [1]:\n'
                  '            xmin = 0\n            xmax = 0.6\n            text = "AA"\n        intervals [2]:\n'
                  '            xmin = 0.4\n            xmax = 1\n            text = "B"\n')
    code, _, err = _run(capsys, "synth", model, "--textgrid", tg, "--out", tmp_path / "x.csv")
    _one_error_line(code, err, "overlap.TextGrid")
    assert not (tmp_path / "x.csv").exists()


def test_synth_warns_in_one_line_about_phones_never_seen_in_training(capsys, tmp_path):
    from dam.phones.alignment import Alignment, write_textgrid
    from dam.model.dam import DAM
    from dam.model.file import save_model

    rng = np.random.default_rng(0)
    labels = ["SIL"] + ["AA", "B", "M"] * 8 + ["SIL"]
    train = Alignment([(0.15 * j, 0.15 * (j + 1), p) for j, p in enumerate(labels)])
    curves = Curves(rng.random((int(train.end * 30) + 1, 2)), ["jawOpen", "mouthClose"], 30.0)
    save_model(DAM(max_modes=1).fit([train], [curves]), tmp_path / "m.npz")
    write_textgrid(Alignment([(0.0, 0.2, "SIL"), (0.2, 0.35, "P"), (0.35, 0.5, "IY"), (0.5, 0.7, "SIL")]),
                   tmp_path / "u.TextGrid")
    code, _, err = _run(capsys, "synth", tmp_path / "m.npz", "--textgrid", tmp_path / "u.TextGrid",
                        "--out", tmp_path / "u.csv")
    assert code == 0 and (tmp_path / "u.csv").is_file()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dam: warning:"), err
    assert "P -> " in lines[0] and "IY -> " in lines[0]


@pytest.mark.parametrize("params, words", [('{"bogus": 1}', ["bogus"]), ("[1]", ["JSON object"]),
                                           ("{nope", ["not JSON"])])
def test_train_refuses_bad_params(capsys, corpus, tmp_path, params, words):
    code, _, err = _run(capsys, "train", corpus, "--out", tmp_path / "m.npz", "--params", params)
    _one_error_line(code, err, "--params", *words)


def test_train_takes_any_dam_parameter(capsys, corpus, tmp_path):
    out = tmp_path / "m.npz"
    code, _, err = _run(capsys, "train", corpus, "--out", out, "--quiet",
                        "--params", '{"exponent": 0.6, "clamp": 0.0, "max_modes": 1, "max_iter": 2, "sigma_prior": 0, '
                                    '"timebase": 0.5}')
    assert code == 0, err
    settings = load_model(out).model_.settings
    assert (settings["exponent"], settings["clamp"], settings["max_modes"], settings["max_iter"]) == (0.6, 0.0, 1, 2)


@pytest.mark.parametrize("command", ["eval", "train"])
def test_an_empty_split_is_named(capsys, corpus, model, tmp_path, command):
    manifest = json.loads((corpus / "manifest.json").read_text())
    manifest["test" if command == "eval" else "train"] = []
    bad = tmp_path / "corpus"
    bad.mkdir()
    (bad / "manifest.json").write_text(json.dumps(manifest))
    (bad / "takes").symlink_to(corpus / "takes")
    argv = ["eval", model, bad] if command == "eval" else ["train", bad, "--out", tmp_path / "m.npz"]
    code, _, err = _run(capsys, *argv)
    _one_error_line(code, err, "manifest.json", "split is empty")
