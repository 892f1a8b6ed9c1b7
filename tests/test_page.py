"""The demo page: written offline-ready, and opened in a real headless Chromium whose WebGL viewer
draws the character."""

import json

import numpy as np
import pytest
from PIL import Image

import crossmap
from dam.errors import DamError
from dam.show.page import Section, find_model_viewer, write_page

from fixtures import assert_drawn, grid_rig, MESHES, open_in_chromium, VIEWER_JS


def test_no_viewer_script_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.delenv("CROSSMAP_MODEL_VIEWER", raising=False)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(DamError, match="model-viewer not found .*npm install --prefix .tools @google/model-viewer"):
        find_model_viewer()
    with pytest.raises(DamError, match="no section places the viewer"):
        write_page(tmp_path, title="t", intro="", sections=[Section("s")], model=tmp_path / "x.glb")


def test_page_text_is_escaped_and_links_are_relative(tmp_path):
    page = write_page(tmp_path, title="A <b>demo</b>", intro="one\n\ntwo", sections=[
        Section("Numbers", "x < y", table=(["method", "NRMSE"], [["DAM", 0.123456]]), links=[("curves", "a.csv")])])
    text = page.read_text()
    assert "A &lt;b&gt;demo&lt;/b&gt;" in text and "<p>one</p>" in text and "x &lt; y" in text
    assert "<td>0.1235</td>" in text and 'href="a.csv"' in text and "model-viewer.min.js" not in text


@pytest.mark.skipif(not VIEWER_JS.is_file(), reason="model-viewer (installed into .tools by make test) missing")
def test_one_model_is_the_viewer_called_viewer(tmp_path):
    rig = crossmap.load(MESHES / "moss")
    crossmap.save(rig, tmp_path / "moss.glb")
    page = write_page(tmp_path, title="moss", intro="", model=tmp_path / "moss.glb", viewer_js=VIEWER_JS,
                      sections=[Section("Character", "It turns.", model="viewer")])
    models = json.loads((tmp_path / "model.js").read_text().split("=", 1)[1].strip().rstrip(";"))
    assert list(models) == ["viewer"] and models["viewer"].startswith("data:model/gltf-binary;base64,")
    html = page.read_text()
    assert 'id="viewer"' in html and " autoplay " in html and 'id="voice"' not in html   # no recording: it plays


# Slow (20-50 s of software WebGL on a shared core): tests/test_demo.py plays the demo's page, written
# by the same write_page with two viewers and a recording, in the default suite with the same checks.
@pytest.mark.slow
def test_two_viewers_play_pause_and_seek_with_the_recording(tmp_path):
    """Two characters offline from file URLs and one recording: both draw; play, seek to the middle,
    pause; each viewer's animation time is the recording's (within a frame at 30 fps), the movie
    keeps its sound and controls."""
    if not VIEWER_JS.is_file():
        pytest.skip("model-viewer (installed into .tools by make test) missing")
    import soundfile

    from crossmap import Curves
    from crossmap.viz import animate

    t = np.arange(0, 8.0, 1 / 30)
    for name in ("moss", "juniper"):
        rig = crossmap.load(MESHES / name)
        curves = Curves(np.column_stack([0.5 + 0.5 * np.sin(2 * np.pi * t), 0.3 * (1 + np.cos(3 * t))]),
                        ["jawOpen", "mouthPucker"], 30.0)
        crossmap.save(curves, tmp_path / f"{name}.glb", rig=rig)
    rate = 16000
    tone = np.sin(2 * np.pi * 220 * np.arange(int(8.0 * rate)) / rate).astype(np.float32)
    soundfile.write(tmp_path / "voice.wav", 0.3 * tone, rate, subtype="PCM_16")
    animate(grid_rig(2), Curves(np.zeros((6, 1)), ["shape0"], 30.0), tmp_path / "movie.mp4", size=(64, 48),
            audio=tmp_path / "voice.wav")
    Image.new("RGB", (64, 32), (200, 30, 30)).save(tmp_path / "pic.png")
    page = write_page(tmp_path, title="two", intro="", viewer_js=VIEWER_JS,
                      model={"stylized": tmp_path / "moss.glb", "other": tmp_path / "juniper.glb"},
                      sections=[Section("Speaking", model=["stylized", "other"], captions=["moss", "juniper"],
                                        audio="voice.wav", images=["pic.png"]), Section("Movie", video="movie.mp4")])
    html = page.read_text()
    assert "autoplay" not in html and 'id="voice"' in html and 'id="play"' in html
    report = open_in_chromium(page, tmp_path)
    assert report["loaded"] is True and report["errors"] == [], report
    sync = report["sync"]
    assert sync["played"] > 0.1, sync                      # the button started the recording
    assert sync["paused"] and sync["button"] == "play"      # and paused it
    assert sync["middle"] <= sync["audio"] < sync["duration"], sync   # sought to the middle, paused there
    assert [v["id"] for v in sync["viewers"]] == ["stylized", "other"]
    for viewer in sync["viewers"]:
        shown = min(sync["audio"], viewer["duration"])   # the last key's pose would hold past the end
        assert viewer["animation"] is not None and abs(viewer["time"] - shown) <= 1 / 30, sync
    assert report["video"] == [{"src": "movie.mp4", "muted": False, "controls": True, "autoplay": False}]
    for name in ("stylized", "other"):
        assert_drawn(tmp_path / f"viewer-{name}.png")


def test_viewers_and_models_must_match(tmp_path):
    with pytest.raises(DamError, match=r"the sections place the viewers \['a'\] but the models are for \['b'\]"):
        write_page(tmp_path, title="t", intro="", sections=[Section("s", model="a")], model={"b": tmp_path / "x.glb"})
    with pytest.raises(DamError, match="one recording drives the viewers, got 2"):
        write_page(tmp_path, title="t", intro="", sections=[Section("s", audio="a.wav"), Section("u", audio="b.wav")])
    assert not list(tmp_path.iterdir())
