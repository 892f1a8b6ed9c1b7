"""The comparison of methods, cross-validation, and the Figure-4 plot, on a small synthetic corpus."""

import numpy as np
import pytest

from dam.baselines.mmm import MMM
from dam.baselines.cohen_massaro import CohenMassaro
from dam.errors import DamError
from dam.evaluate.compare import compare, cross_validate, predict_frames
from dam.model.dam import DAM

from fixtures import assert_picture, known_dam


@pytest.fixture(scope="module")
def corpus():
    curves, aligns, *_ = known_dam(np.random.default_rng(0), n_takes=8, noise=0.01)
    pairs = list(zip(aligns, curves))
    return pairs[:6], pairs[6:]


#: The DAM with the dominance shape the data was rendered with (DESIGN.md's exponent 2, U = 1), and
#: without the bilabial closure: the rendered curves are a DAM's, whose "bilabials" close nothing.
FAST = {"dam": DAM(max_modes=1, max_iter=10, exponent=2.0, clamp=1.0, cutoff=1e-6, magnitude=False, timebase=0.0,
                   closure=False),
        "cohen_massaro": CohenMassaro(max_nfev=5),
        "mmm": MMM(lambdas=(1e-5, 1e-3))}


def test_bad_input(corpus):
    train, test = corpus
    with pytest.raises(DamError, match="train is empty"):
        compare([], test)
    with pytest.raises(DamError, match="test must hold"):
        compare(train, [1, 2])
    with pytest.raises(DamError, match="unknown methods rhubarb"):
        compare(train, test, methods=["dam", "rhubarb"])
    with pytest.raises(DamError, match="n_splits must be between 2 and the number of takes"):
        cross_validate(FAST["dam"], train, n_splits=1)
    with pytest.raises(DamError, match="n_jobs must be a count of processes >= 1, got 0"):
        compare(train, test, methods=FAST, n_jobs=0)


def test_methods_fitted_side_by_side_are_the_same_models(corpus):
    train, test = corpus
    one, two = compare(train, test, methods=FAST), compare(train, test, methods=FAST, n_jobs=2)
    for m in FAST:
        for a, b in zip(one.predictions[m], two.predictions[m]):
            np.testing.assert_array_equal(a.values, b.values)


def test_compare_trains_every_method_on_the_same_takes(corpus, tmp_path):
    train, test = corpus
    c = compare(train, test, methods=FAST)
    assert list(c.scores) == ["dam", "cohen_massaro", "mmm"]
    # the data is a DAM: the DAM wins by far
    nrmse = {m: s.mean()["nrmse"] for m, s in c.scores.items()}
    assert nrmse["dam"] < 0.1 < min(nrmse["cohen_massaro"], nrmse["mmm"])
    for m, preds in c.predictions.items():
        assert [p.n_frames for p in preds] == [t.n_frames for _, t in test]
    table = c.table().splitlines()
    assert table[0].split() == ["method", "NRMSE", "corr", "peak", "err", "closure", "fit", "s"]
    # no rig, no closure rate: a dash in its column, the seconds still in theirs
    methods = table[:5]
    assert len({len(line) for line in methods}) == 1 and not any("%" in line for line in methods)
    assert [line.split()[0] for line in methods[2:]] == ["DAM", "Cohen-Massaro", "MMM"]
    # then the others against the DAM: two test takes are too few for an interval
    assert table[5] == "NRMSE against DAM's, no interval with 2 test takes:"
    against = c.against()
    assert list(against) == ["cohen_massaro", "mmm"]
    for m, (change, lo, hi) in against.items():
        assert change == pytest.approx(nrmse[m] / nrmse["dam"] - 1, rel=1e-12) and np.isnan(lo) and np.isnan(hi)
    assert table[6].split() == ["Cohen-Massaro", f"{against['cohen_massaro'][0]:+.1%}"]
    d = c.as_dict()
    assert set(d["methods"]) == {"dam", "cohen_massaro", "mmm"} and d["n_test_takes"] == 2
    assert d["against"]["reference"] == "dam"
    assert d["against"]["methods"]["mmm"] == {"change": against["mmm"][0], "interval": [None, None]}
    assert d["methods"]["dam"]["per_control"]["x"]["nrmse"] < 0.1
    out = tmp_path / "fig4.png"
    c.plot(out, take=1, control="x")
    assert_picture(out)
    with pytest.raises(DamError, match="control 'jawOpen' is not in the curves"):
        c.plot(tmp_path / "no.png")
    assert not (tmp_path / "no.png").exists()


def test_against_the_dam_pairs_every_method_on_the_same_resampled_takes(corpus):
    train, test = corpus
    c = compare(train[:4], train[4:] + test, methods={k: FAST[k] for k in ("dam", "mmm")})
    # a method that predicts what the DAM predicts: 0 on every resample, only if they are paired
    c.scores["copy"], c.predictions["copy"] = c.scores["dam"], c.predictions["dam"]
    against = c.against()
    assert against["copy"] == (0.0, 0.0, 0.0)
    change, lo, hi = against["mmm"]
    nrmse = {m: s.mean()["nrmse"] for m, s in c.scores.items()}
    assert change == pytest.approx(nrmse["mmm"] / nrmse["dam"] - 1, rel=1e-12) and lo < change < hi
    assert against == c.against()                               # the same resamples for the same seed
    table = c.table().splitlines()
    assert "NRMSE against DAM's, 95% interval over resamples of the 4 test takes:" in table
    [mmm] = [line.split() for line in table if line.startswith("  MMM")]
    assert mmm == ["MMM", f"{change:+.1%}", f"({lo:+.1%}", "..", f"{hi:+.1%})"]


def test_cross_validation_scores_every_fold(corpus):
    train, _ = corpus
    cv = cross_validate(FAST["dam"], train, n_splits=3)
    assert len(cv["folds"]) == 3 and cv["nrmse"] == pytest.approx(np.mean([f["nrmse"] for f in cv["folds"]]))
    assert cv["closure_rate"] is None


def test_takes_whose_curves_end_a_frame_off_their_phones_are_scored_on_the_curves_frames(corpus):
    """An aligner ends at the audio's end and a video at its last frame: training accepts a take
    whose phones and curves end up to two frames apart, and so must scoring (it raised before)."""
    from crossmap.core.curves import Curves

    train, test = corpus
    (a0, c0), (a1, c1) = test
    short = Curves(c0.values[:-1], c0.controls, c0.fps)
    long_ = Curves(np.vstack([c1.values, c1.values[-1:]]), c1.controls, c1.fps)
    c = compare(train, [(a0, short), (a1, long_)], methods={"dam": FAST["dam"]})
    full = [c.estimators["dam"].predict(a, t.fps).values for a, t in test]
    cut, held = c.predictions["dam"]
    np.testing.assert_array_equal(cut.values, full[0][:-1])
    np.testing.assert_array_equal(held.values, np.vstack([full[1], full[1][-1:]]))
    assert np.isfinite(cross_validate(FAST["dam"], train[:3] + [(a0, short)], n_splits=2)["nrmse"])
    # curves that start a frame after the phones: each frame scored against its own time's
    late = Curves(c0.values[1:], c0.controls, c0.fps, start=1 / c0.fps)
    np.testing.assert_array_equal(predict_frames(c.estimators["dam"], a0, late).values, full[0][1:])
    assert predict_frames(c.estimators["dam"], a0, late).start == late.start
    far = Curves(np.vstack([c0.values, c0.values[-3:]]), c0.controls, c0.fps)
    with pytest.raises(DamError, match="reach 3 frames beyond the phones' 0.000-.* more than 2; are they the same"):
        predict_frames(c.estimators["dam"], a0, far)
