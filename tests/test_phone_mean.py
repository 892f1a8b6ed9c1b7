"""The phone-mean baseline: bad input, the means against direct computation, back-off, files, CLI."""

import json
import warnings

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError

import crossmap
from crossmap.core.curves import Curves
from dam.baselines.phone_mean import PhoneMean, occurrence_frames
from dam.checks import UnseenPhoneWarning
from dam.cli import main
from dam.errors import DamError
from dam.evaluate.compare import METHODS, compare
from dam.model.file import load_model
from dam.phones.alignment import Alignment

PHONES = ["SIL", "AA", "B", "IY", "M"]


def _takes(rng, n_takes=6, n_phones=20, fps=30.0, phones=PHONES):
    """Takes whose curves are each phone's constant plus noise: (alignments, curves, constants)."""
    level = {p: rng.uniform(0, 1, 2) for p in phones}
    curves, aligns = [], []
    for _ in range(n_takes):
        labs = ["SIL"] + list(rng.choice(phones[1:], n_phones - 2)) + ["SIL"]
        d = rng.uniform(0.02, 0.2, n_phones)
        s = np.r_[0.0, np.cumsum(d)[:-1]]
        a = Alignment([(s[j], s[j] + d[j], labs[j]) for j in range(n_phones)])
        t = np.arange(int(np.floor(a.end * fps)) + 1) / fps
        own = np.clip(np.searchsorted(s, t, side="right") - 1, 0, n_phones - 1)
        values = np.array([level[labs[j]] for j in own]) + 0.01 * rng.standard_normal((len(t), 2))
        curves.append(Curves(values, ("jawOpen", "mouthClose"), fps))
        aligns.append(a)
    return aligns, curves, level


def test_bad_parameters_and_input():
    aligns, curves, _ = _takes(np.random.default_rng(0), n_takes=2)
    with pytest.raises(DamError, match=r"'weighting' parameter of PhoneMean must be a str among \{'"):
        PhoneMean(weighting="take").fit(aligns, curves)
    for bad in (-1.0, float("nan"), "2"):
        with pytest.raises(DamError, match=r"'prior' parameter of PhoneMean must be a float in the range \[0.0, inf\)"):
            PhoneMean(prior=bad).fit(aligns, curves)
    with pytest.raises(DamError, match="alignments has 1 takes but curves_list has 2"):
        PhoneMean().fit(aligns[:1], curves)
    with pytest.raises(NotFittedError, match="not fitted yet"):
        PhoneMean().predict(aligns[0], 30.0)


def test_frame_and_occurrence_means_against_direct_computation():
    aligns, curves, level = _takes(np.random.default_rng(1))
    frame = PhoneMean().fit(aligns, curves)
    occ = PhoneMean(weighting="occurrence").fit(aligns, curves)
    for p in PHONES:
        rows, per_occurrence = [], []
        for c, a in zip(curves, aligns):
            for lab, f in zip(a.labels, occurrence_frames(c.times, a.starts, a.durations)):
                if lab == p:
                    rows.append(c.values[f])
                    per_occurrence.append(c.values[f].mean(axis=0))
        i = frame.phones_.index(p)
        np.testing.assert_allclose(frame.mean_[i], np.concatenate(rows).mean(axis=0), atol=1e-12)
        np.testing.assert_allclose(occ.mean_[i], np.mean(per_occurrence, axis=0), atol=1e-12)
        np.testing.assert_allclose(frame.mean_[i], level[p], atol=0.02)
        assert frame.counts_[i] == len(rows) and frame.frames_[i] == sum(len(r) for r in rows)


def test_nan_gaps_do_not_count_and_a_hidden_phone_takes_its_class_mean():
    """Frames a capture lost (NaN) are left out of the means; a phone whose every frame of a
    control lies in a gap takes its viseme class's mean there (B's class holds M)."""
    aligns, curves, _ = _takes(np.random.default_rng(4))
    gapped = [Curves(c.values, c.controls, c.fps) for c in curves]
    for c, a in zip(gapped, aligns):
        c.values[::3, 0] = np.nan
        for lab, f in zip(a.labels, occurrence_frames(c.times, a.starts, a.durations)):
            if lab == "B":
                c.values[f, 1] = np.nan
    for weighting in ("frame", "occurrence"):
        est = PhoneMean(weighting=weighting).fit(aligns, gapped)
        whole = PhoneMean(weighting=weighting).fit(aligns, curves)
        assert np.isfinite(est.mean_).all()
        aa, b, m = (est.phones_.index(p) for p in ("AA", "B", "M"))
        np.testing.assert_allclose(est.mean_[aa], whole.mean_[aa], atol=0.01)
        np.testing.assert_allclose(est.mean_[b, 0], whole.mean_[b, 0], atol=0.01)
        np.testing.assert_allclose(est.mean_[b, 1], est.mean_[m, 1], atol=1e-12)
    # frame-weighted, jawOpen: the mean of AA's finite frames
    est = PhoneMean().fit(aligns, gapped)
    rows = np.concatenate([c.values[f, 0] for c, a in zip(gapped, aligns)
                           for lab, f in zip(a.labels, occurrence_frames(c.times, a.starts, a.durations))
                           if lab == "AA"])
    np.testing.assert_allclose(est.mean_[est.phones_.index("AA"), 0], np.nanmean(rows), atol=1e-12)


def test_short_phones_get_the_frame_nearest_their_centre():
    times = np.arange(10) / 10.0
    frames = occurrence_frames(times, np.array([0.0, 0.31, 0.33, 0.6]), np.array([0.31, 0.02, 0.27, 0.3]))
    assert [f.tolist() for f in frames] == [[0, 1, 2, 3], [3], [4, 5], [6, 7, 8, 9]]


def test_prediction_is_the_phone_mean_and_unseen_phones_back_off():
    aligns, curves, _ = _takes(np.random.default_rng(2), phones=["SIL", "AA", "B"])
    est = PhoneMean().fit(aligns, curves)
    a = Alignment([(0.0, 0.2, "SIL"), (0.2, 0.5, "AA"), (0.5, 0.6, "P"), (0.6, 1.0, "SIL")])
    with pytest.warns(UnseenPhoneWarning, match="P -> B"):
        out = est.predict(a, 20.0)
    i = {p: est.phones_.index(p) for p in ("SIL", "AA", "B")}
    expect = [i["SIL"]] * 4 + [i["AA"]] * 6 + [i["B"]] * 2 + [i["SIL"]] * 9
    np.testing.assert_allclose(out.values, est.mean_[expect])
    clipped = est.predict(aligns[0], ranges={"jawOpen": (0, 0.1), "mouthClose": (0, 0.1)})
    assert clipped.values.max() <= 0.1 and clipped.fps == 30.0


def test_prior_pulls_rare_phones_to_their_viseme_class():
    rng = np.random.default_rng(3)
    aligns, curves, _ = _takes(rng)
    plain, shrunk = PhoneMean().fit(aligns, curves), PhoneMean(prior=1e9).fit(aligns, curves)
    b, m = plain.phones_.index("B"), plain.phones_.index("M")        # both bilabial
    np.testing.assert_allclose(shrunk.mean_[b], shrunk.mean_[m], atol=1e-6)
    pooled = (plain.mean_[b] * plain.frames_[b] + plain.mean_[m] * plain.frames_[m]) / (plain.frames_[[b, m]].sum())
    np.testing.assert_allclose(shrunk.mean_[b], pooled, atol=1e-6)
    aa = plain.phones_.index("AA")                                   # alone in its class: unchanged
    np.testing.assert_allclose(shrunk.mean_[aa], plain.mean_[aa], atol=1e-9)


def test_model_file_round_trip_and_comparison(tmp_path):
    aligns, curves, _ = _takes(np.random.default_rng(4))
    est = PhoneMean(weighting="occurrence", prior=2.0).fit(aligns, curves)
    crossmap.save(est, tmp_path / "pm.npz")
    back = load_model(tmp_path / "pm.npz")
    assert isinstance(back, PhoneMean) and back.get_params() == est.get_params()
    np.testing.assert_array_equal(back.predict(aligns[0]).values, est.predict(aligns[0]).values)
    with np.load(tmp_path / "pm.npz", allow_pickle=False) as z:
        assert "mean" in z.files
    assert "phone_mean" in METHODS
    c = compare(list(zip(aligns[:4], curves[:4])), list(zip(aligns[4:], curves[4:])), methods=["phone_mean"])
    assert c.scores["phone_mean"].mean()["nrmse"] < 0.2


def test_cli_train_eval_compare(tmp_path, capsys):
    corpus = tmp_path / "c"
    assert main(["corpus", "--out", str(corpus), "--takes", "5", "--fps", "25", "--seed", "1",
                 "--character", "moss", "--quiet"]) == 0
    model = tmp_path / "pm.npz"
    assert main(["train", str(corpus), "--method", "phone-mean", "--out", str(model), "--quiet"]) == 0
    assert "trained phone-mean on 4 takes" in capsys.readouterr().out
    assert main(["eval", str(model), str(corpus), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["method"] == "phone_mean" and 0 < result["mean"]["nrmse"] < 1.5
    assert main(["compare", str(corpus), "--methods", "phone-mean", "--json", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["methods"]["phone_mean"]["mean"]["nrmse"] == \
        pytest.approx(result["mean"]["nrmse"])
    assert main(["train", str(corpus), "--method", "phone-mean", "--degree", "2", "--out", str(model)]) == 2
    assert "apply to --method dam" in capsys.readouterr().err
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["synth", str(model), "--textgrid", str(corpus / "takes" / "take004.TextGrid"),
                     "--out", str(tmp_path / "s.csv")]) == 0
    assert crossmap.load(tmp_path / "s.csv").n_frames > 10
