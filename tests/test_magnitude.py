"""The dominance magnitudes ``log α_{p,k}`` (Cohen–Massaro's α in the DAM): the Jacobian against
finite differences, the sparse and compiled concatenations against the dense formula, training,
and model files with and without them."""

import numpy as np
import pytest

from dam.model import dominance as dm
from dam.model.dense import concatenate_dense
from dam.model.design import magnitude_jacobian, sigma_jacobian

from fixtures import phone_sequence


def _setup(seed, n_phones=30, n_labels=5):
    rng = np.random.default_rng(seed)
    t, s, d = phone_sequence(rng, n_phones)
    labels = rng.integers(n_labels, size=n_phones)
    sig = rng.uniform(0.2, 1.5, n_labels)
    la = rng.normal(0.0, 1.0, n_labels)
    a = rng.normal(size=(n_labels, 4))
    return t, s, d, labels, sig, la, a


def _fit(t, s, d, labels, a, log_sig, log_alpha, cutoff=dm.CUTOFF):
    dd = dm.dominance(t, s, d, np.exp(log_sig)[labels][:, None], log_magnitude=log_alpha[labels][:, None],
                      cutoff=cutoff)
    return dd, dm.concatenate(dd, dm.animeme_values(dd, a[labels][:, None, :]))[:, 0]


def test_magnitude_and_sigma_jacobians_match_finite_differences():
    t, s, d, labels, sig, la, a = _setup(8)
    ls = np.log(sig)
    dom, C = _fit(t, s, d, labels, a, ls, la)
    A = dm.animeme_values(dom, a[labels][:, None, :])[0]
    Ja = magnitude_jacobian(dom, A, C, labels, 5)
    Js = sigma_jacobian(dom, A, C, sig[labels], labels, 5)
    h = 1e-6
    fd_a = np.column_stack([(_fit(t, s, d, labels, a, ls, la + h * e)[1] - _fit(t, s, d, labels, a, ls, la - h * e)[1])
                            / (2 * h) for e in np.eye(5)])
    fd_s = np.column_stack([(_fit(t, s, d, labels, a, ls + h * e, la)[1] - _fit(t, s, d, labels, a, ls - h * e, la)[1])
                            / (2 * h) for e in np.eye(5)])
    assert np.abs(fd_a).max() > 1e-2          # the magnitudes matter here
    np.testing.assert_allclose(Ja, fd_a, atol=1e-6 * np.abs(fd_a).max())
    np.testing.assert_allclose(Js, fd_s, atol=1e-6 * np.abs(fd_s).max())
    # a common shift of every log α changes nothing (but where the cut-off truncates)
    np.testing.assert_allclose(Ja.sum(axis=1), 0.0, atol=1e-9)
    fine = _fit(t, s, d, labels, a, ls, la, cutoff=1e-14)[1]
    np.testing.assert_allclose(_fit(t, s, d, labels, a, ls, la + 0.7, cutoff=1e-14)[1], fine, atol=1e-9)


def test_concatenations_with_magnitudes_equal_the_dense_formula():
    t, s, d, labels, sig, la, a = _setup(9, n_labels=6)
    K = 3
    rng = np.random.default_rng(1)
    sigma = np.exp(np.log(sig)[:, None] + rng.normal(0, 0.2, (6, K)))
    log_alpha = la[:, None] + rng.normal(0, 0.5, (6, K))
    coef = rng.normal(size=(6, K, 4))
    dense = concatenate_dense(t, s, d, sigma[labels], coef[labels], log_magnitude=log_alpha[labels])
    fused = dm.concatenation(t, s, d, sigma, coef, labels=labels, units=labels, cutoff=1e-12,
                             log_magnitude=log_alpha)
    dom = dm.dominance(t, s, d, sigma[labels], cutoff=1e-12, log_magnitude=log_alpha[labels])
    sparse = dm.concatenate(dom, dm.animeme_values(dom, coef[labels]))
    np.testing.assert_allclose(fused, dense, atol=1e-9)
    np.testing.assert_allclose(sparse, dense, atol=1e-9)
    # and they differ from the concatenation without magnitudes
    plain = concatenate_dense(t, s, d, sigma[labels], coef[labels])
    assert np.abs(plain - dense).max() > 1e-2


# --- the estimator: bad input, recovery of a known DAM with magnitudes, model files ----------

def _known_magnitudes(seed):
    """Curves rendered by a DAM with known widths, animemes and log-magnitudes (centred per control)."""
    from crossmap.core.curves import Curves

    from fixtures import PHONES, known_dam

    rng = np.random.default_rng(seed)
    _, aligns, coef, sigma, _, _ = known_dam(rng, n_takes=10)
    log_alpha = rng.normal(0.0, 0.7, sigma.shape)
    log_alpha -= log_alpha.mean(axis=0)
    curves = []
    for a in aligns:
        idx = np.array([PHONES.index(p) for p in a.labels])
        t = np.arange(int(np.floor(a.end * 60.0)) + 1) / 60.0
        dom = dm.dominance(t, a.starts, a.durations, sigma[idx], log_magnitude=log_alpha[idx])
        curves.append(Curves(dm.concatenate(dom, dm.animeme_values(dom, coef[idx])), ["x", "y"], 60.0))
    return aligns, curves, coef, sigma, log_alpha, PHONES


def test_magnitude_must_be_a_bool():
    from dam.errors import DamError
    from dam.model.dam import DAM

    aligns, curves, *_ = _known_magnitudes(3)
    with pytest.raises(DamError, match="magnitude"):
        DAM(magnitude="yes").fit(aligns, curves)


def test_training_recovers_known_magnitudes_and_files_keep_them(tmp_path):
    from dam.model.dam import DAM
    from dam.model.file import load_model, save_model

    aligns, curves, coef, sigma, log_alpha, phones = _known_magnitudes(11)
    exact = dict(shrink_level=0.0, shrink_shape=0.0, sigma_prior=0.0, exponent=2.0, clamp=1.0, cutoff=1e-6,
                 timebase=0.0)
    est = DAM(magnitude=True, magnitude_prior=0.0, tol=1e-12, max_iter=400, **exact).fit(aligns, curves)
    m = est.model_
    order = [phones.index(p) for p in m.phones]
    truth = log_alpha[order] - log_alpha[order].mean(axis=0)
    assert m.training["relative_residual"] < 1e-6
    np.testing.assert_allclose(np.log(m.magnitude).mean(axis=0), 0.0, atol=1e-9)     # anchored
    np.testing.assert_allclose(np.log(m.magnitude), truth, atol=2e-2)
    np.testing.assert_allclose(m.sigma, sigma[order], rtol=2e-2)
    # without magnitudes the same data is fitted worse
    plain = DAM(magnitude=False, tol=1e-12, max_iter=400, **exact).fit(aligns, curves).model_
    assert plain.training["relative_residual"] > 100 * m.training["relative_residual"]
    # the file keeps them, and synthesis uses them
    save_model(est, tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as z:
        assert "magnitude" in z.files
    back = load_model(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.model_.magnitude, m.magnitude)
    np.testing.assert_array_equal(back.predict(aligns[0]).values, est.predict(aligns[0]).values)
    # a file without them (every model before magnitudes) reads as α = 1
    save_model(DAM(magnitude=False, **exact, max_iter=5).fit(aligns[:3], curves[:3]), tmp_path / "old.npz")
    with np.load(tmp_path / "old.npz") as z:
        assert "magnitude" not in z.files
    assert np.all(load_model(tmp_path / "old.npz").model_.magnitude == 1.0)


def test_a_strong_prior_keeps_the_magnitudes_each_viseme_class_shares():
    """Curves whose open vowel AA dominates and whose IY and S give way, and an AH seen three times
    that gives way like IY: under a strong prior the magnitudes are pulled toward their class's,
    not all toward one, so AA's lead over IY is learned (1.8 in log α) and the rare AH is pulled
    toward its class's AA (unpriored it learns IY's; a prior toward one value for all pulls every
    phone toward the same, AH at 0.28 of the way from IY to AA)."""
    from crossmap.core.curves import Curves

    from dam.model.dam import DAM
    from dam.phones.alignment import Alignment

    rng = np.random.default_rng(0)
    log_alpha = {"SIL": 0.0, "AA": 1.2, "AH": -0.6, "IY": -0.6, "B": 0.0, "S": -0.6}
    level = {"SIL": 0.0, "AA": 1.0, "AH": 0.7, "IY": 0.3, "B": -0.5, "S": 0.1}
    aligns, curves = [], []
    for take in range(12):
        seq = ["SIL", *rng.choice(["AA", "IY", "B", "S"], 24), "SIL"]
        if take < 3:
            seq[5] = "AH"
        d = rng.uniform(0.06, 0.16, len(seq))
        d[0] = d[-1] = 0.3
        e = np.r_[0.0, np.cumsum(d)]
        a = Alignment(list(zip(e[:-1], e[1:], seq)))
        t = np.arange(int(e[-1] * 60)) / 60
        dom = dm.dominance(t, a.starts, a.durations, np.full((len(seq), 1), 0.5),
                           log_magnitude=np.array([[log_alpha[p]] for p in seq]))
        coef = np.zeros((len(seq), 1, 4))
        coef[:, 0, 0] = [level[p] for p in seq]
        aligns.append(a)
        curves.append(Curves(dm.concatenate(dom, dm.animeme_values(dom, coef)), ["x"], 60.0))
    m = DAM(magnitude_prior=100.0, sigma_prior=10.0, timebase=0.0, exponent=2.0, closure=False, shrink_level=0.0,
            shrink_shape=0.0).fit(aligns, curves).model_
    learned = dict(zip(m.phones, np.log(m.magnitude[:, 0])))
    assert learned["AA"] - learned["IY"] == pytest.approx(1.8, abs=0.1)      # toward 0 all: 0.48
    assert (learned["AH"] - learned["IY"]) / (learned["AA"] - learned["IY"]) > 0.6     # measured 0.79


def test_the_prior_on_magnitudes_is_chosen_by_refitted_folds():
    from dam.model.dam import DAM
    from dam.model.selection import MAGNITUDE_PRIORS

    aligns, curves, *_ = _known_magnitudes(12)
    exact = dict(shrink_level=0.0, shrink_shape=0.0, sigma_prior=0.0, exponent=2.0, clamp=1.0, cutoff=1e-6,
                 timebase=0.0, boundary_error=0.0, closure=True)
    m = DAM(magnitude=True, magnitude_prior=None, **exact).fit(aligns, curves).model_
    cv = m.training["refit_cv"]
    assert set(cv) == {"sigma_prior 0", *(f"sigma_prior 0, magnitude_prior {a:g}" for a in MAGNITUDE_PRIORS[::2])}
    # noiseless curves of a DAM whose magnitudes spread by a factor e^0.7: the weakest prior predicts best
    assert m.settings["magnitude_prior"] == MAGNITUDE_PRIORS[0] and cv["sigma_prior 0"] > min(cv.values())
    assert m.settings["sigma_prior"] == 0.0                                  # given, not chosen
