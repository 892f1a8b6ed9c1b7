"""Cohen–Massaro and MMM: bad input, their formulas against direct evaluation, recovery, interface."""

import numpy as np
import pytest
from scipy.linalg import solve

from crossmap.core.curves import Curves
from dam.phones.alignment import Alignment
from dam.baselines.mmm import MMM, mmm_curves
from dam.baselines.cohen_massaro import CohenMassaro, cohen_massaro_curves
from dam.errors import DamError

PHONES = ["SIL", "AA", "B", "IY"]


def _takes(rng, render, n_takes=8, n_phones=24, fps=60.0, names=("x",)):
    curves, aligns = [], []
    for _ in range(n_takes):
        labs = ["SIL"] + list(rng.choice(PHONES[1:], n_phones - 2)) + ["SIL"]
        d = rng.uniform(0.06, 0.2, n_phones)
        s = np.r_[0.0, np.cumsum(d)[:-1]]
        a = Alignment([(s[j], s[j] + d[j], labs[j]) for j in range(n_phones)])
        t = np.arange(int(np.floor(a.end * fps)) + 1) / fps
        idx = np.array([PHONES.index(p) for p in labs])
        curves.append(Curves(render(t, s, d, idx), names, fps))
        aligns.append(a)
    return curves, aligns


def test_bad_parameters():
    rng = np.random.default_rng(0)
    curves, aligns = _takes(rng, lambda t, s, d, idx: np.sin(t)[:, None], n_takes=2)
    with pytest.raises(DamError, match="exponent must lie in exponent_bounds"):
        CohenMassaro(exponent=5.0).fit(aligns, curves)
    with pytest.raises(DamError, match="scale_bounds"):
        CohenMassaro(scale_bounds=(0.3, 0.1)).fit(aligns, curves)
    with pytest.raises(DamError, match=r"'order' parameter of MMM must be an int in the range \[1, inf\)"):
        MMM(order=0).fit(aligns, curves)
    with pytest.raises(DamError, match="lambdas must be positive"):
        MMM(lambdas=[-1.0]).fit(aligns, curves)
    with pytest.raises(DamError, match=r"'cv_folds' parameter of MMM must be an int in the range \[2, inf\)"):
        MMM(cv_folds=1).fit(aligns, curves)
    with pytest.raises(DamError, match="alignments has 1 takes but curves_list has 2"):
        MMM().fit(aligns[:1], curves)


def test_cohen_massaro_formula_against_direct_evaluation():
    rng = np.random.default_rng(1)
    n = 12
    d = rng.uniform(0.05, 0.2, n)
    s = np.r_[0.0, np.cumsum(d)[:-1]]
    t = np.arange(0, s[-1] + d[-1], 1 / 100)
    T, la = rng.normal(size=n), rng.normal(scale=0.5, size=n)
    lsa, lsc = np.log(rng.uniform(0.03, 0.2, n)), np.log(rng.uniform(0.03, 0.2, n))
    c = 1.3
    tau = (s + d / 2)[None, :] - t[:, None]
    scale = np.where(tau >= 0, np.exp(lsa), np.exp(lsc))
    D = np.exp(la) * np.exp(-(np.abs(tau) / scale) ** c)                # α exp(−θ|τ|^c), θ = τ₀^(−c)
    np.testing.assert_allclose(cohen_massaro_curves(t, s, d, T, la, lsa, lsc, c), (D * T).sum(1) / D.sum(1),
                               atol=1e-5)


def test_mmm_is_the_regularized_trajectory():
    rng = np.random.default_rng(2)
    n = 80
    phone = np.repeat(np.arange(8), 10)
    dur = rng.uniform(0.05, 0.2, 8)[phone]
    mean, var = rng.normal(size=8), rng.uniform(0.01, 0.1, 8)
    lam, fps = 1e-5, 60.0
    W = np.diff(np.eye(n), 2, axis=0) * fps ** 2
    Q = np.diag((dur.mean() / dur) / var[phone])
    y = solve(Q + lam * W.T @ W, Q @ mean[phone])
    got = mmm_curves(phone, dur, mean, var, lam, order=2, fps=fps, mean_duration=dur.mean())
    np.testing.assert_allclose(got, y, atol=1e-10)
    Z = mmm_curves(phone, dur, mean, var, lam, order=2, fps=fps, mean_duration=dur.mean(), rhs_columns=True)
    np.testing.assert_allclose(Z @ mean, y, atol=1e-10)


def test_cohen_massaro_recovers_its_own_curves():
    rng = np.random.default_rng(3)
    T = np.array([0.0, 0.8, -0.5, 0.4])
    la = np.array([0.0, 0.3, 1.0, -0.2])
    lsa, lsc = np.log([0.08, 0.06, 0.03, 0.05]), np.log([0.1, 0.04, 0.05, 0.07])

    def render(t, s, d, idx):
        return cohen_massaro_curves(t, s, d, T[idx], la[idx], lsa[idx], lsc[idx], 1.0)[:, None]

    curves, aligns = _takes(rng, render)
    est = CohenMassaro(max_nfev=200).fit(aligns, curves)
    assert est.training_error_[0] < 1e-3
    order = [PHONES.index(p) for p in est.phones_]
    np.testing.assert_allclose(est.target_[:, 0], T[order], atol=2e-2)
    np.testing.assert_allclose(est.exponent_, [1.0], atol=2e-2)
    pred = est.predict(aligns[0])
    np.testing.assert_allclose(pred.values, curves[0].values, atol=5e-3)


def test_mmm_refined_means_lower_the_training_error():
    rng = np.random.default_rng(4)
    level = np.array([0.0, 1.0, -1.0, 0.5])

    def render(t, s, d, idx):
        own = np.clip(np.searchsorted(s, t, side="right") - 1, 0, len(s) - 1)
        x = level[idx][own]
        return np.convolve(x, np.ones(9) / 9, mode="same")[:, None]    # a smoothed step sequence

    curves, aligns = _takes(rng, render)
    plain = MMM(refine=False).fit(aligns, curves)
    refined = MMM(refine=True).fit(aligns, curves)
    err = [np.mean([((m.predict(a).values - c.values) ** 2).mean() for c, a in zip(curves, aligns)])
           for m in (plain, refined)]
    assert err[1] < err[0]
    assert refined.validation_error_.shape == (25, 1) and refined.lambda_.shape == (1,)


def test_both_follow_the_estimator_interface():
    rng = np.random.default_rng(5)
    curves, aligns = _takes(rng, lambda t, s, d, idx: np.c_[np.sin(3 * t), np.cos(2 * t)], n_takes=4,
                            names=("x", "y"))
    for est in (CohenMassaro(max_nfev=5), MMM(lambdas=(1e-4,))):
        assert est.fit(aligns, curves) is est
        out = est.predict(aligns[1], 30.0)
        assert out.controls == ("x", "y") and out.fps == 30.0 and out.n_frames == int(np.floor(aligns[1].end * 30)) + 1
        assert est.predict(aligns[1]).fps == 60.0
        clipped = est.predict(aligns[1], ranges={"x": (-0.1, 0.1), "y": (0.0, 0.2)})
        assert clipped.values[:, 0].max() <= 0.1 and clipped.values[:, 1].min() >= 0.0
        with pytest.warns(UserWarning, match="S -> "):
            est.predict([(0.0, 0.2, "SIL"), (0.2, 0.4, "S"), (0.4, 0.6, "SIL")])
