"""``dam demo``: the whole pipeline on a tiny corpus, its page opened in headless Chromium, and its
exports read back against what the saved model synthesizes."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import crossmap
from dam.phones.alignment import read_textgrid
from dam.show.demo import _corpus_matches, run_demo
from dam.errors import DamError
from dam.model.file import load_model

from fixtures import assert_drawn, assert_picture, open_in_chromium, read_anim, read_animation, VALIDATOR, VIEWER_JS

# the smallest run that still has every stage: 6 takes (5 train, 1 test), one mode per phone and
# few EM iterations, the prior on σ and the timebase given (their refitted folds, half of the run's
# time, are tested in test_shrinkage.py and test_dominance_shapes.py), Cohen-Massaro on 2 takes, a
# one-second movie
GIVEN = {"max_iter": 8, "sigma_prior": 10.0, "timebase": 0.5}
TINY = dict(takes=6, progress=False, cm_takes=2, cm_max_nfev=5, dam_params={"max_modes": 1, **GIVEN},
            modes_params={"max_modes": 2, "min_occurrences": 5, "max_rounds": 2, **GIVEN},
            movie_seconds=1.0, movie_size=(240, 180), panel=(240, 190))


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    if not VIEWER_JS.is_file():
        pytest.skip("model-viewer (installed into .tools by make test) missing")
    out = tmp_path_factory.mktemp("demo") / "out"
    return out, run_demo(out, viewer_js=VIEWER_JS, **TINY)


# -- bad input ------------------------------------------------------------------------------
def test_bad_options_fail_before_any_work(tmp_path, monkeypatch):
    with pytest.raises(DamError, match="takes must be an integer >= 5"):
        run_demo(tmp_path / "out", takes=3, progress=False)
    with pytest.raises(DamError, match="cm_takes must be a positive integer"):
        run_demo(tmp_path / "out", cm_takes=0, progress=False)
    monkeypatch.delenv("CROSSMAP_MODEL_VIEWER", raising=False)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(DamError, match="model-viewer not found"):
        run_demo(tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(not VIEWER_JS.is_file(), reason="model-viewer (installed into .tools by make test) missing")
def test_a_failure_midway_keeps_the_corpus_for_the_next_run(tmp_path, monkeypatch):
    from crossmap.mapper.estimator import CrossMapper

    def broken(self, X, y=None):
        raise RuntimeError("the mapper broke")

    monkeypatch.setattr(CrossMapper, "fit", broken)
    with pytest.raises(RuntimeError, match="the mapper broke"):
        run_demo(tmp_path / "out", viewer_js=VIEWER_JS, **TINY)
    assert _corpus_matches(tmp_path / "out" / "corpus", TINY["takes"])
    assert not list((tmp_path / "out").rglob("*.tmp")) and not (tmp_path / "out" / "index.html").exists()


# -- the run --------------------------------------------------------------------------------
def test_everything_the_page_links_to_is_there(demo):
    out, summary = demo
    page = Path(summary["page"])
    assert page == out / "index.html"
    html = page.read_text()
    for rel in ["pictures/figure4.png", "pictures/modes.png", "pictures/dominance.png", "pictures/retarget_fit.png",
                "movie.mp4", "movie_ict.mp4", "synth/heldout.anim", "synth/heldout.glb", "synth/heldout.csv",
                "synth/recorded.anim", "synth/recorded.glb", "synth/recorded.csv", "synth/recorded.wav",
                "synth/recorded_ict.anim", "synth/recorded_ict.glb", "synth/recorded_ict.csv", "models/dam.npz",
                "models/cohen_massaro.npz", "models/mmm.npz", "models/dam_modes.npz", "retarget/mapper.npz",
                "summary.json"]:
        assert (out / rel).is_file() and (out / rel).stat().st_size > 0, rel
        assert f'"{rel}"' in html, rel
    for png in (out / "pictures").glob("*.png"):
        assert_picture(png)
    assert json.loads((out / "summary.json").read_text())["page"] == summary["page"]
    assert set(summary["comparison"]["methods"]) == {"dam", "dam_modes", "cohen_massaro", "mmm"}


def test_the_table_says_how_every_row_was_trained(demo):
    """Like with like: each row names its training takes and settings, and where Cohen-Massaro
    learned from fewer takes than the others (TINY's cm_takes) the text says so."""
    out, summary = demo
    html = Path(summary["page"]).read_text()
    assert "<th>trained on</th>" in html
    assert "5 takes; max_modes=1, max_iter=8, sigma_prior=10.0, timebase=0.5" in html
    assert "5 takes; its default parameters" in html
    assert "2 takes; max_nfev=5" in html and "from the first 2 of the 5 training takes only" in html
    assert summary["cohen_massaro"] == {"train_takes": 2, "max_nfev": 5}


def test_the_page_says_how_many_modes_the_pictured_phone_kept(demo):
    from html import unescape

    from dam import load_model

    out, summary = demo
    html = " ".join(unescape(Path(summary["page"]).read_text()).split())
    m = load_model(out / "models" / "dam_modes.npz").model_
    phone = summary["modes_phone"]
    n = int(m.n_modes[m.phones.index(phone)])
    assert (f"the phone {phone} has the most modes in it ({n})" in html if n > 1 else
            f"found no second mode for any phone on this corpus" in html and f"shows {phone}'s one mode" in html)
    assert 0 < summary["retarget_rmse"]["test"] < 0.2
    assert not list(out.rglob("*.tmp"))


def test_only_a_corpus_made_with_the_same_settings_matches(demo):
    out, _ = demo
    assert _corpus_matches(out / "corpus", 6)
    assert not _corpus_matches(out / "corpus", 7)
    assert not _corpus_matches(out / "nowhere", 6)


def test_the_page_plays_both_faces_in_sync_with_the_recording(demo, tmp_path):
    """Headless Chromium: play, seek to the middle, pause; both animations are at the recording's time
    (within a frame at 30 fps), with no console error; both faces drew; the movies have sound and controls."""
    out, summary = demo
    report = open_in_chromium(Path(summary["page"]), tmp_path)
    assert report["loaded"] is True and report["errors"] == [], report
    sync = report["sync"]
    assert sync["played"] > 0.1 and sync["paused"] and sync["middle"] <= sync["audio"] < sync["duration"], sync
    assert sync["button"] == "play", sync                    # the page's button paused it and says so
    assert [v["id"] for v in sync["viewers"]] == ["viewer", "viewer_ict"]
    for viewer in sync["viewers"]:
        shown = min(sync["audio"], viewer["duration"])        # the last key's pose would hold past the end
        assert viewer["animation"] is not None and abs(viewer["time"] - shown) <= 1 / 30, sync
    assert [(v["src"], v["muted"], v["controls"]) for v in report["video"]] == [
        ("movie.mp4", False, True), ("movie_ict.mp4", False, True)]
    for face in ("viewer", "viewer_ict"):   # the stylized character and the realistic face
        assert_drawn(tmp_path / f"viewer-{face}.png")
    shutil.copy(tmp_path / "page.png", out / "page_screenshot.png")   # kept beside the page, to look at


@pytest.mark.parametrize("movie", ["movie.mp4", "movie_ict.mp4"])
def test_the_movies_carry_the_recording(demo, movie):
    """One video and one audio stream of the same length (within a frame), and the sound is the
    recording's from the movie's start: the envelopes correlate."""
    import soundfile

    from crossmap.viz.soundtrack import decode_audio, movie_streams

    out, _ = demo
    streams = movie_streams(out / movie)
    assert [(s.kind, s.codec) for s in streams] == [("video", "h264"), ("audio", "aac")]
    video, audio = streams
    assert video.duration == pytest.approx(TINY["movie_seconds"], abs=1 / video.rate)
    assert abs(audio.duration - video.duration) <= 1 / video.rate
    source, rate = soundfile.read(out / "synth" / "recorded.wav", dtype="float32")
    start = crossmap.load(out / "synth" / "recorded.csv").start

    def envelope(x, n=160):
        return np.sqrt((x[:len(x) // n * n].reshape(-1, n) ** 2).mean(axis=1))

    heard = envelope(decode_audio(out / movie, rate))
    played = envelope(source[int(round(start * rate)):][:len(heard) * 160])
    assert np.corrcoef(heard, played)[0, 1] >= 0.9


def test_the_realistic_face_speaks_the_same_curves(demo):
    from crossmap.io.arkit import transfer

    out, _ = demo
    face = crossmap.load(out / "synth" / "recorded_ict.glb")
    stylized = crossmap.load(out / "synth" / "recorded.csv")
    spoken = crossmap.load(out / "synth" / "recorded_ict.csv")
    expected = transfer(stylized, face.controls)
    assert spoken.controls == expected.controls == face.controls and len(face.controls) == 20
    np.testing.assert_allclose(spoken.values, expected.values, atol=1e-6)
    assert face.n_verts == 13294


@pytest.mark.parametrize("name", ["heldout", "recorded"])
def test_exports_play_the_curves_the_saved_model_synthesizes(demo, name):
    out, _ = demo
    rig = crossmap.load(Path(__file__).resolve().parents[1] / "meshes" / "tilly")
    dam = load_model(out / "models" / "dam.npz")
    curves = dam.predict(read_textgrid(out / "synth" / f"{name}.TextGrid"), 60.0, rig=rig)
    csv = crossmap.load(out / "synth" / f"{name}.csv")
    assert csv.controls == curves.controls and np.abs(csv.values - curves.values).max() <= 1e-6
    # .glb: keys strictly increasing (read_animation checks, and weights count = keys x targets)
    times, W, g = read_animation(out / "synth" / f"{name}.glb")
    targets = list(g.meshes[0].extras["targetNames"])
    np.testing.assert_allclose(times, curves.times, atol=1e-6)
    np.testing.assert_allclose(W[:, [targets.index(n) for n in curves.controls]], curves.values, atol=1e-6)
    # .anim: the v1.1 grammar, one curve per control, every key the curve's value
    anim = read_anim((out / "synth" / f"{name}.anim").read_text())
    assert set(anim["curves"]) == set(curves.controls)
    for n in curves.controls:
        keys = anim["curves"][n]["keys"]
        assert len(keys) == curves.n_frames and np.abs(keys[:, 1] - curves[n]).max() <= 1e-6, n


@pytest.mark.skipif(shutil.which("node") is None or not VALIDATOR.is_dir(),
                    reason="node or the Khronos gltf-validator (installed by make test) missing")
@pytest.mark.parametrize("name", ["recorded", "recorded_ict"])
def test_the_khronos_validator_accepts_the_demo_glb(demo, name):
    out, _ = demo
    script = Path(__file__).parent / "js" / "gltf_validate.js"
    r = subprocess.run(["node", str(script), str(out / "synth" / f"{name}.glb")], capture_output=True, text=True,
                       timeout=120, env={**os.environ, "NODE_PATH": str(VALIDATOR.parent)})
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["errors"] == 0, report["messages"]
