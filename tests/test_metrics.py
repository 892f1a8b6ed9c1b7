"""Metrics: bad input, then each metric on curves with known answers."""

import numpy as np
import pytest

from crossmap.core.curves import Curves
from dam.phones.alignment import Alignment
from dam.errors import DamError
from dam.evaluate.metrics import bootstrap_weights, closure_hits, resampled_nrmse, score, speech_frames

from fixtures import grid_rig


FPS = 100.0


def _take(n_frames=300, names=("a", "b")):
    t = np.arange(n_frames) / FPS
    values = np.column_stack([np.sin(2 * np.pi * 2 * t), 0.5 * np.cos(2 * np.pi * 3 * t)][:len(names)])
    end = t[-1]
    a = Alignment([(0.0, 0.5, "SIL"), (0.5, 1.0, "AA"), (1.0, 1.5, "B"), (1.5, 2.0, "IY"), (2.0, end, "SIL")])
    return Curves(values, names, FPS), a


def test_bad_input():
    truth, a = _take()
    with pytest.raises(DamError, match="as many truths, predictions and alignments"):
        score([truth], [], [a])
    other = Curves(truth.values, ["a", "c"], FPS)
    with pytest.raises(DamError, match="take 0: prediction controls"):
        score([truth], [other], [a])
    short = Curves(truth.values[:-5], truth.controls, FPS)
    with pytest.raises(DamError, match="take 0: prediction has 295 frames, the truth 300"):
        score([truth], [short], [a])


def test_resampled_nrmse_bad_input():
    truth, a = _take()
    pred = Curves(truth.values + 0.1, truth.controls, FPS)
    for w in ([[1]], [1, 1]):
        with pytest.raises(DamError, match=r"weights must have shape \(n_resamples, 2\), one column per take"):
            resampled_nrmse([truth, truth], {"m": [pred, pred]}, [a, a], w)
    for w in ([[1, -1]], [[0, 0]], [[1, np.nan]]):
        with pytest.raises(DamError, match="weights must be counts >= 0 .finite., each resample drawing at least"):
            resampled_nrmse([truth, truth], {"m": [pred, pred]}, [a, a], w)
    with pytest.raises(DamError, match="as many alignments as truths, at least one .got 1 and 2."):
        resampled_nrmse([truth, truth], {"m": [pred, pred]}, [a], [[1, 1]])
    with pytest.raises(DamError, match=r"predictions\['m'\]: 1 takes, the truths 2"):
        resampled_nrmse([truth, truth], {"m": [pred]}, [a, a], [[1, 1]])
    short = Curves(truth.values[:-5], truth.controls, FPS)
    with pytest.raises(DamError, match=r"predictions\['m'\], take 1: .* 295 frames, the truth's .* 300"):
        resampled_nrmse([truth, truth], {"m": [pred, short]}, [a, a], [[1, 1]])
    with pytest.raises(DamError, match="n_takes >= 1 and n_resamples >= 1"):
        bootstrap_weights(0, 10)


def _three_takes():
    rng = np.random.default_rng(3)
    takes = []
    for i in range(3):
        truth, a = _take()
        truth = Curves(truth.values * (1 + i) + 0.2 * i, truth.controls, FPS)
        pred = Curves(truth.values + rng.normal(0, 0.1 + 0.1 * i, truth.values.shape), truth.controls, FPS)
        takes.append((truth, pred, a))
    return takes


def test_resampled_nrmse_is_score_on_the_resampled_takes():
    takes = _three_takes()
    truths, preds, als = zip(*takes)
    # the prediction's controls in another order: matched by name, as score does
    swapped = [Curves(p.values[:, ::-1], p.controls[::-1], FPS) for p in preds]
    out = resampled_nrmse(truths, {"m": swapped}, als, [[1, 1, 1], [2, 0, 1], [0, 0, 3]])["m"]
    assert out[0] == pytest.approx(score(truths, preds, als).mean()["nrmse"], rel=1e-12)
    twice = [takes[0], takes[0], takes[2]]
    assert out[1] == pytest.approx(score(*(list(x) for x in zip(*twice))).mean()["nrmse"], rel=1e-12)
    assert out[2] == pytest.approx(score([truths[2]], [preds[2]], [als[2]]).mean()["nrmse"], rel=1e-12)


def test_a_resample_of_takes_where_a_control_rests_leaves_it_out_as_score_does():
    # control b rests at 0 in take 0 and moves in take 1: a resample of take 0 alone has no variance
    # in b, far from the pooled mean (shifting by that mean would leave rounding error there, not 0)
    rng = np.random.default_rng(0)
    takes = []
    for i in range(2):
        truth, a = _take()
        b = np.zeros(truth.n_frames) if i == 0 else np.abs(np.sin(np.arange(truth.n_frames) / 7.0))
        truth = Curves(np.column_stack([truth.values[:, 0], b]), truth.controls, FPS)
        takes.append((truth, Curves(truth.values + rng.normal(0, 0.2, truth.values.shape), truth.controls, FPS), a))
    truths, preds, als = zip(*takes)
    out = resampled_nrmse(truths, {"m": preds}, als, [[2, 0], [1, 1]])["m"]
    assert out[0] == pytest.approx(score([truths[0]] * 2, [preds[0]] * 2, [als[0]] * 2).mean()["nrmse"], rel=1e-12)
    assert out[1] == pytest.approx(score(truths, preds, als).mean()["nrmse"], rel=1e-12)


def test_bootstrap_weights_draw_every_resample_of_n_takes_reproducibly():
    w = bootstrap_weights(7, 500, seed=4)
    assert w.shape == (500, 7) and (w.sum(axis=1) == 7).all() and (w >= 0).all()
    assert np.array_equal(w, bootstrap_weights(7, 500, seed=4))
    assert not np.array_equal(w, bootstrap_weights(7, 500, seed=5))
    # each take drawn as a multinomial's count: once per resample on average, variance (n - 1) / n
    assert abs(w.mean() - 1.0) < 1e-12 and abs(w.var() - 6 / 7) < 0.1


def test_speech_frames_span_the_non_silent_phones_with_a_margin():
    truth, a = _take()
    m = speech_frames(truth.times, a)
    assert truth.times[m][0] == pytest.approx(0.4) and truth.times[m][-1] == pytest.approx(2.1)
    assert not speech_frames(truth.times, Alignment([(0.0, 3.0, "SIL")])).any()


def test_nrmse_and_correlation():
    truth, a = _take()
    s = score([truth], [truth], [a])
    np.testing.assert_allclose(s.nrmse, 0, atol=1e-12)
    np.testing.assert_allclose(s.correlation, 1)
    shifted = Curves(truth.values + 0.1, truth.controls, FPS)
    s = score([truth], [shifted], [a])
    m = speech_frames(truth.times, a)
    np.testing.assert_allclose(s.nrmse, 0.1 / truth.values[m].std(axis=0))
    np.testing.assert_allclose(s.correlation, 1)
    assert s.mean()["nrmse"] == pytest.approx(s.nrmse.mean())


def test_constant_controls_are_left_out_of_the_means():
    truth, a = _take()
    flat = Curves(np.c_[truth.values[:, 0], np.zeros(300)], truth.controls, FPS)
    s = score([flat], [Curves(flat.values + 0.01, flat.controls, FPS)], [a])
    assert np.isnan(s.nrmse[1]) and np.isnan(s.correlation[1]) and np.isnan(s.peak_error[1])
    assert s.mean()["nrmse"] == pytest.approx(s.nrmse[0])
    s = score([truth], [Curves(np.zeros((300, 2)), truth.controls, FPS)], [a])   # a flat guess: r = 0
    np.testing.assert_allclose(s.correlation, 0)


def test_peak_error_is_measured_at_the_truths_extrema():
    truth, a = _take()
    pred = Curves(truth.values * 0.8, truth.controls, FPS)
    s = score([truth], [pred], [a])
    # 2 Hz sine over 0.4-2.1 s: extrema at 0.375 + k*0.25 s inside -> 0.625 ... 2.125 -> 6 (0.625..1.875)
    assert s.n_peaks[0] == 6
    np.testing.assert_allclose(s.peak_error[0], 0.2, atol=2e-3)        # |0.8·(±1) − (±1)|
    assert s.n_peaks[1] > 0


def test_bilabial_closure_rate():
    rig = grid_rig(3, seed=3)
    rng = np.random.default_rng(0)
    w_shut = min((rng.uniform(0, 1, 3) for _ in range(200)), key=lambda w: rig.lip_aperture(w))
    assert rig.lip_aperture(w_shut) < rig.lip_aperture(np.zeros(3))
    t = np.arange(300) / FPS
    a = Alignment([(0.0, 0.5, "SIL"), (0.5, 1.0, "AA"), (1.0, 1.2, "B"), (1.2, 1.6, "IY"), (1.6, 1.8, "M"),
                   (1.8, 2.99, "SIL")])
    shut = ((t >= 1.05) & (t < 1.15)) | ((t >= 1.65) & (t < 1.75))
    truth = Curves(np.where(shut[:, None], w_shut, 0.0), rig.controls, FPS)
    assert closure_hits(rig, truth, a) == (2, 2)
    late = Curves(np.where(((t >= 1.05) & (t < 1.15))[:, None], w_shut, 0.0), rig.controls, FPS)   # misses M
    s = score([truth], [late], [a], rig=rig)
    assert s.closure_rate == 0.5 and s.n_bilabials == 2
    assert score([truth], [truth], [a]).closure_rate is None            # no rig, no closure rate


def test_phone_errors_counts_substitutions_insertions_and_deletions():
    from dam.evaluate.metrics import phone_errors

    assert phone_errors([], []) == 0
    assert phone_errors(["AA", "B"], ["AA", "B"]) == 0
    assert phone_errors(["AA", "P"], ["AA", "B"]) == 1            # substitution
    assert phone_errors(["AA", "B", "IY"], ["AA", "B"]) == 1      # insertion
    assert phone_errors(["B"], ["AA", "B"]) == 1                  # deletion
    assert phone_errors(["K", "AE", "T"], []) == 3
