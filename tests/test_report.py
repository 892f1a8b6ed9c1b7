"""crossmap.retarget.report and viz.render_fit: bad input, the summary's numbers against the residuals, the
report folder's files, and the pictures (non-blank panels, colour bar)."""

from __future__ import annotations

import csv
import json
import warnings

import numpy as np
import pytest
from PIL import Image

from crossmap import Capture, CrossmapError
from crossmap.characters import load_character
from crossmap.examples import record
from crossmap.mapper.estimator import CrossMapper
from crossmap.retarget.report import SUMMARY_FORMAT, chosen_frames, summary, write_report
from crossmap.viz import render_fit

from fixtures import assert_picture, repeated_styles


@pytest.fixture(scope="module")
def tilly():
    return load_character("tilly")


@pytest.fixture(scope="module")
def result(tilly):
    from dam.actor.takes import generate_takes

    take, _ = next(generate_takes(1, 0, tilly, load_character("actor")))
    W = take.truth.values[:200]
    cap, _ = record(tilly.site_positions(W), tilly.sites.labels, 60.0, np.random.default_rng(4))
    X = cap.points.copy()
    X[50:53] = np.nan  # three frames with nothing seen
    cap = Capture(X, cap.labels, cap.fps, cap.units)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return CrossMapper(rig=tilly).fit(cap).retarget(cap)


def test_bad_input(tilly, result, tmp_path):
    with pytest.raises(CrossmapError, match="at least one frame"):
        render_fit(tilly, result, {}, tmp_path / "x.png")
    with pytest.raises(CrossmapError, match=r"frames must be in \[0, 200\): worst=500"):
        render_fit(tilly, result, {"worst": 500}, tmp_path / "x.png")
    assert not list(tmp_path.iterdir())
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(CrossmapError, match="not empty and has no index.html"):
        write_report(result, tilly, tmp_path / "busy", route="geometric")


def test_summary_numbers(result):
    info = summary(result, route="geometric", capture="take.c3d")
    assert info["format"] == SUMMARY_FORMAT and info["capture"] == "take.c3d" and info["space"] == "character"
    assert [c["name"] for c in info["controls"]] == list(result.curves.controls)
    w = result.curves.values
    assert info["controls"][0]["max"] == pytest.approx(w[:, 0].max(), abs=1e-4)
    r = result.residuals * 10  # cm -> mm
    assert info["residual_mm"]["rms"] == pytest.approx(np.sqrt(np.nanmean(r ** 2)), abs=1e-4)
    frame_rms = result.frame_rms * 10
    assert info["residual_mm"]["worst_frame"] == int(np.nanargmax(frame_rms))
    assert info["residual_mm"]["frame_rms_max"] == pytest.approx(np.nanmax(frame_rms), abs=1e-4)
    assert info["frames_without_markers"] == [50, 51, 52]
    assert {50, 51, 52} <= set(info["flagged_frames"])
    assert info["solve"]["mode"] == "whole take" and info["solve"]["kkt"] < 1e-8
    json.dumps(info)  # JSON-ready


def test_chosen_frames(tilly, result):
    frames = chosen_frames(result, tilly)
    rms = result.frame_rms
    assert frames["worst"] == int(np.nanargmax(rms))
    assert frames["most open"] == int(np.argmax(np.where(np.isfinite(rms), tilly.lip_aperture(result.curves.values), -1)))
    assert abs(rms[frames["median"]] - np.nanmedian(rms)) <= np.nanmax(np.abs(np.diff(np.sort(rms[np.isfinite(rms)]))))


def test_report_folder(tilly, result, tmp_path, saved_figures):
    index = write_report(result, tilly, tmp_path / "report", route="geometric", capture="take.c3d")
    folder = index.parent
    names = {p.name for p in folder.iterdir()}
    assert {"index.html", "summary.json", "frames.csv", "markers.csv", "residuals.csv", "visibility.csv",
            "frame_rms.png", "marker_rms.png", "visibility.png", "curves.png", "fitted_vs_captured.png"} <= names
    for png in folder.glob("*.png"):
        assert_picture(png)
    # more than ten controls move: one panel each, and no figure repeats a colour-and-style pair
    moving = int((np.ptp(result.curves.values, axis=0) > 1e-6).sum())
    curves = next(f for f in saved_figures if f.get_suptitle().startswith("solved control curves"))
    assert moving > 10 and len([ax for ax in curves.axes if ax.get_visible()]) == moving
    assert len(saved_figures) == 4 and all(repeated_styles(f) == [] for f in saved_figures)
    page = index.read_text()
    for name in names - {"index.html"}:
        assert f'href="{name}"' in page
    rows = list(csv.DictReader(open(folder / "frames.csv")))
    assert len(rows) == 200 and rows[50]["rms_mm"] == "" and rows[50]["n_visible"] == "0"
    assert float(rows[0]["rms_mm"]) == pytest.approx(result.frame_rms[0] * 10, abs=1e-4)
    markers = list(csv.DictReader(open(folder / "markers.csv")))
    assert [m["marker"] for m in markers] == list(result.labels)
    vis = np.loadtxt(folder / "visibility.csv", delimiter=",", skiprows=1)[:, 1:]
    np.testing.assert_array_equal(vis.astype(bool), result.visible)
    res = list(csv.reader(open(folder / "residuals.csv")))
    assert res[0][1:] == list(result.labels) and len(res) == 201
    assert json.loads((folder / "summary.json").read_text()) == json.loads(json.dumps(summary(
        result, route="geometric", capture="take.c3d")))
    # the report is replaced whole on a second run
    write_report(result, tilly, folder, route="geometric", capture="again.c3d")
    assert "again.c3d" in (folder / "index.html").read_text()


def test_fitted_versus_captured_picture(tilly, result, tmp_path):
    frames = {"worst": 10, "median": 100}
    path = render_fit(tilly, result, frames, tmp_path / "fit.png", panel=(300, 240))
    img = np.asarray(Image.open(path).convert("RGB")).astype(float)
    assert img.shape == (2 * 240, 2 * 300, 3)
    for r in range(2):
        for c in range(2):
            tile = img[r * 240:(r + 1) * 240, c * 300:(c + 1) * 300]
            assert tile.std() > 10, f"panel {r},{c} is blank"
    # the colour bar (inferno_r: yellow to black) sits at the right of each captured panel
    bar = img[40:200, 2 * 300 - 36:2 * 300 - 24]
    assert bar.std() > 30


def test_the_fitted_points_show_as_blue_dots_on_the_captured_ones(tilly, result, tmp_path):
    from scipy import ndimage

    from crossmap.viz.scene import FIT_BLUE

    path = render_fit(tilly, result, {"median": 100}, tmp_path / "fit.png", panel=(300, 240))
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    blue = np.abs(img - FIT_BLUE).max(axis=2) <= 3
    dots, n_dots = ndimage.label(blue[:, 300:])
    seen = int(result.visible[100].sum())
    assert n_dots >= 0.8 * seen and blue[:, 300:].sum() >= 4 * seen, (n_dots, seen)
    assert not blue[:, :300].any()    # the fit is drawn beside the capture, not on the character


def test_captions_stay_inside_their_panels(tilly, result, tmp_path):
    path = render_fit(tilly, result, {"a long label for the worst frame": 10, "median": 100}, tmp_path / "fit.png",
                      panel=(240, 190), title="a take with a name far too long for a narrow panel")
    img = np.asarray(Image.open(path).convert("L")).astype(int)
    for row in range(2):
        top = img[row * 190:row * 190 + 45]
        # the character's caption would run over the panel's edge into the captured points' panel
        assert (top[:, 234:246] > 200).all(), f"row {row}: a caption crosses the panels' edge"
        assert (top[:, 240 + 8:240 + 200] < 128).any(), f"row {row}: no caption on the captured panel"
