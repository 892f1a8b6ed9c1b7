"""The demo page: written offline-ready, and opened in a real headless Chromium whose WebGL viewer
draws the character."""


import pytest
from PIL import Image

import crossmap
from dam.errors import DamError
from dam.show.page import Section, find_model_viewer, write_page

from fixtures import assert_drawn, MESHES, open_in_chromium, VIEWER_JS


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
def test_the_viewer_draws_the_character_offline_from_file_urls(tmp_path):
    rig = crossmap.load(MESHES / "moss")
    crossmap.save(rig, tmp_path / "moss.glb")
    Image.new("RGB", (64, 32), (200, 30, 30)).save(tmp_path / "pic.png")
    page = write_page(tmp_path, title="moss", intro="A rig in the page.", model=tmp_path / "moss.glb",
                      viewer_js=VIEWER_JS, sections=[Section("Character", "It turns.", model="viewer", images=["pic.png"])])
    report = open_in_chromium(page, tmp_path)
    assert report["loaded"] is True and report["errors"] == [], report
    assert_drawn(tmp_path / "viewer.png")
