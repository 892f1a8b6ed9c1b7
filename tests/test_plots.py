"""The modes and dominance pictures, on a hand-built DAM whose every number is known."""

import numpy as np
import pytest
from PIL import Image

from dam import DAM
from dam.phones.alignment import Alignment
from dam.errors import DamError
from dam.model.fitted import DamModel
from dam.model.modes import CLASSES, context_costs
from dam.phones.arpabet import VISEME_CLASS
from dam.show.plots import mode_counts, plot_dominance, plot_modes, sentence_dominance

from fixtures import assert_picture, repeated_styles

PHONES = ("AA", "M", "SIL")
CONTROLS = ("jawOpen", "mouthClose", "mouthPucker")


#: DESIGN.md section 4's dominance shape (exponent 2, U = 1, cut-off 1e-6): the formula the tests pin.
DESIGN_SHAPE = {"exponent": 2.0, "clamp": 1.0, "cutoff": 1e-6, "timebase": 0.0}


def _model(seed=0) -> DamModel:
    """AA one mode, M two (3 and 5 occurrences, in varied contexts), SIL one."""
    rng = np.random.default_rng(seed)
    n_modes = np.array([1, 2, 1])
    labels = np.array([0] * 6 + [1] * 8 + [2] * 4)
    modes = np.array([0] * 6 + [0, 1, 1, 0, 1, 1, 0, 1] + [0] * 4)
    cls = {c: i for i, c in enumerate(CLASSES)}
    prev = np.array([cls[VISEME_CLASS[p]] for p in ("SIL", "M", "AA", "M", "SIL", "AA")] * 3)
    nxt = np.roll(prev, 5)
    cost = context_costs(labels, modes, prev, nxt, n_modes)
    return DamModel(controls=CONTROLS, phones=PHONES, n_modes=n_modes, coef=rng.normal(0.3, 0.2, (4, 3, 4)),
                    sigma=rng.uniform(0.2, 0.9, (3, 3)), context_cost=cost, counts=np.bincount(labels), fps=60.0,
                    settings={**DAM().get_params(), **DESIGN_SHAPE})


def _alignment():
    return Alignment([(0.0, 0.2, "SIL"), (0.2, 0.3, "M"), (0.3, 0.5, "AA"), (0.5, 0.6, "M"), (0.6, 0.9, "SIL")])


def _is_drawn_png(path):
    img = np.asarray(Image.open(path).convert("L"), dtype=float)
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and img.std() > 10 and (img < 128).mean() > 0.005


# -- bad input ------------------------------------------------------------------------------
def test_unknown_phone_control_and_span_are_named_and_nothing_is_written(tmp_path):
    model, out = _model(), tmp_path / "x.png"
    with pytest.raises(DamError, match="phone 'UW' was not trained; the model knows AA, M, SIL"):
        plot_modes(model, "UW", out)
    with pytest.raises(DamError, match="control 'browUp' is not one of the model's controls"):
        plot_modes(model, "M", out, controls=["jawOpen", "browUp"])
    with pytest.raises(DamError, match="controls is empty"):
        plot_modes(model, "M", out, controls=[])
    with pytest.raises(DamError, match="control 'smile' is not one of the model's controls"):
        plot_dominance(model, _alignment(), out, control="smile")
    with pytest.raises(DamError, match=r"span must be \(start, end\)"):
        plot_dominance(model, _alignment(), out, span=(0.5, 0.2))
    with pytest.raises(DamError, match="fps must be positive"):
        plot_dominance(model, _alignment(), out, fps=0)
    assert not list(tmp_path.iterdir())


def test_an_unfitted_estimator_or_another_object_is_refused(tmp_path):
    with pytest.raises(DamError, match="expected a fitted DAM or a DamModel, got DAM .not fitted yet"):
        plot_modes(DAM(), "M", tmp_path / "x.png")
    with pytest.raises(DamError, match="got dict"):
        plot_dominance({}, _alignment(), tmp_path / "x.png")


# -- what the pictures rest on --------------------------------------------------------------
def test_mode_counts_are_recovered_exactly_from_the_context_statistics():
    np.testing.assert_array_equal(mode_counts(_model()), [6, 3, 5, 4])


def test_mode_counts_refuse_when_no_context_keeps_the_prior():
    model = _model()
    model.context_cost[1] = np.random.default_rng(1).uniform(0.1, 2.0, model.context_cost[1].shape)
    model.context_cost[1, ..., 2:] = np.inf
    assert mode_counts(model) is None


def test_sentence_dominance_is_the_pinned_formula_and_its_weights_share_one():
    model, a = _model(), _alignment()
    t = np.linspace(0, 0.9, 181)
    D, W = sentence_dominance(model, a, t, "mouthClose")
    sigma = model.sigma[[2, 1, 0, 1, 2], 1]
    u = (t[:, None] - a.starts) / a.durations
    D_ref = np.exp(-(u - 0.5) ** 2 / (sigma ** 2 + 1e-4))
    np.testing.assert_allclose(D, D_ref, rtol=1e-12)
    # synthesis drops phones below the cut-off (relative to the strongest), so the weights are the
    # normalized dominances to within that cut-off
    np.testing.assert_allclose(W, D_ref / D_ref.sum(axis=1, keepdims=True), atol=1e-5)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-9)


# -- files ----------------------------------------------------------------------------------
def _long_alignment(n_words: int):
    """``n_words`` of "M AA" between silences: 2 * n_words + 2 phones."""
    phones, t = [(0.0, 0.2, "SIL")], 0.2
    for _ in range(n_words):
        phones += [(t, t + 0.08, "M"), (t + 0.08, t + 0.22, "AA")]
        t += 0.22
    return Alignment(phones + [(t, t + 0.2, "SIL")])


def test_a_span_with_more_phones_than_styles_is_refused(tmp_path):
    with pytest.raises(DamError, match="42 phones to draw, more than 36 can look different: draw a part"):
        plot_dominance(_model(), _long_alignment(20), tmp_path / "x.png")
    assert not list(tmp_path.iterdir())


def test_no_plot_repeats_a_colour_and_style_pair(tmp_path, saved_figures):
    model = _model()
    plot_dominance(model, _long_alignment(12), tmp_path / "many.png", span=None)   # 26 phones: three styles
    plot_modes(model, "M", tmp_path / "modes.png")
    assert len(saved_figures) == 2
    for fig in saved_figures:
        assert repeated_styles(fig) == [], repeated_styles(fig)
    styles = {line.get_linestyle() for line in saved_figures[0].axes[0].lines if len(line.get_xdata()) > 2}
    assert styles == {"-", "--", ":"}
    for png in ("many.png", "modes.png"):
        assert_picture(tmp_path / png)


def test_pictures_are_written_for_a_model_and_an_estimator(tmp_path):
    model = _model()
    est = DAM()
    est.model_, est.controls_ = model, model.controls
    plot_modes(model, "M", tmp_path / "modes.png")
    plot_modes(est, "AA", tmp_path / "modes_aa.png", controls=["mouthPucker"])
    plot_dominance(est, _alignment(), tmp_path / "dominance.png", control="mouthClose", title="M AA M")
    plot_dominance(model, _alignment(), tmp_path / "part.png", span=(0.1, 0.7))
    for name in ("modes.png", "modes_aa.png", "dominance.png", "part.png"):
        assert _is_drawn_png(tmp_path / name), name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dominance.png", "modes.png", "modes_aa.png", "part.png"]


def test_the_dominance_picture_draws_the_blend_synthesis_makes_of_an_aligners_phones(tmp_path, saved_figures):
    """A model that re-estimates an aligner's boundaries: the blend drawn is synthesis of the phones
    as given (re-estimated once, as the drawn phones are), not of the drawn phones re-estimated again."""
    from dam.synthesis.synth import synthesis_phones, synthesize

    from fixtures import known_dam

    curves, aligns, *_ = known_dam(np.random.default_rng(5), n_takes=4)
    est = DAM(boundary_error=0.03, max_iter=3, shrink_level=0.0, shrink_shape=0.0, sigma_prior=0.0,
              timebase=0.5).fit(aligns, curves)
    m, control = est.model_, est.model_.controls[0]
    plot_dominance(m, aligns[0], tmp_path / "d.png", control=control, fps=30.0)
    blend = saved_figures[-1].axes[2].lines[0].get_ydata()
    np.testing.assert_allclose(blend, synthesize(m, aligns[0], 30.0)[control], atol=1e-12)
    twice = synthesize(m, synthesis_phones(m, aligns[0]), 30.0)[control]
    assert np.abs(twice - blend).max() > 1e-3            # what the picture drew before
