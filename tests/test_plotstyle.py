"""crossmap.viz.plotstyle: distinct curve styles, small multiples past ten controls, and the checker the
report's and dam.show.plots' tests apply to every figure they save (no colour-and-style pair twice in a
panel)."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from crossmap.errors import CrossmapError
from crossmap.viz.plotstyle import LINESTYLES, MAX_PER_PANEL, TAB10, curve_styles, plot_curves

from fixtures import assert_picture, repeated_styles


def test_too_many_curves_for_one_panel_is_an_error():
    with pytest.raises(CrossmapError, match="41 curves in one panel cannot all look different .10 colours x 4"):
        curve_styles(41)
    with pytest.raises(CrossmapError, match="values has 2 columns but 3 controls"):
        plot_curves(Figure(), np.arange(4.0), np.zeros((4, 2)), ["a", "b", "c"])


def test_styles_never_repeat_and_neighbours_differ_in_colour():
    styles = curve_styles(len(TAB10) * len(LINESTYLES))
    pairs = [(s["color"], s["ls"]) for s in styles]
    assert len(set(pairs)) == len(pairs)
    assert all(a["color"] != b["color"] for a, b in zip(styles, styles[1:]))
    assert {s["ls"] for s in curve_styles(MAX_PER_PANEL)} == {"-"}


def _curves(n, frames=50):
    t = np.linspace(0, 1, frames)
    return t, np.sin(np.outer(t, np.arange(1, n + 1)) * 3.0) * 0.5 + 0.5, [f"c{k}" for k in range(n)]


def test_up_to_ten_controls_share_a_panel(tmp_path):
    fig = Figure(figsize=(8, 3))
    axes = plot_curves(fig, *_curves(MAX_PER_PANEL), title="ten")
    assert len(axes) == 1 and len(axes[0].lines) == MAX_PER_PANEL and repeated_styles(fig) == []
    fig.savefig(tmp_path / "ten.png")
    assert_picture(tmp_path / "ten.png")


def test_more_than_ten_controls_get_one_panel_each(tmp_path):
    fig = Figure(figsize=(10, 8))
    axes = plot_curves(fig, *_curves(16), title="sixteen")
    assert [ax.get_title() for ax in axes] == [f"c{k}" for k in range(16)]
    assert all(len(ax.lines) == 1 for ax in axes) and repeated_styles(fig) == []
    lowest = [ax for ax in axes if ax.get_xlabel() == "time (s)"]
    assert len(lowest) == 4
    fig.savefig(tmp_path / "sixteen.png")
    assert_picture(tmp_path / "sixteen.png")


def test_the_checker_finds_a_repeat():
    fig = Figure()
    ax = fig.add_subplot(1, 1, 1)
    for k in range(11):   # matplotlib's own cycle comes round again after ten
        ax.plot(np.arange(5.0), np.arange(5.0) * (k + 1))
    ax.axvline(1.0, color="0.8")
    ax.axvline(2.0, color="0.8")   # guides are not curves
    assert len(repeated_styles(fig)) == 1
