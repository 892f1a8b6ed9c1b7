"""The dominance's shape beyond DESIGN.md (dam.model.dominance): widths that differ before and
after a phone's centre (``sigma_after``) and a fall-off measured partly in seconds (``timebase``).
Bad input first, then the Jacobian against finite differences, the sparse and compiled
concatenations against the dense formula, recovery of known two-sided widths by training, model
files, and streaming synthesis equal to offline."""

import numpy as np
import pytest

from dam.model import dominance as dm
from dam.model.dense import concatenate_dense
from dam.model.design import sigma_jacobian

from fixtures import LIVE_LABELS, PHONES, lip_model, phone_sequence, random_alignment


def test_bad_settings_are_refused():
    from dam.errors import DamError
    from dam.model.dam import DAM

    from fixtures import known_dam

    curves, aligns, *_ = known_dam(np.random.default_rng(0), n_takes=2)
    with pytest.raises(DamError, match="timebase"):
        DAM(timebase=1.5).fit(aligns, curves)
    with pytest.raises(DamError, match="asymmetric"):
        DAM(asymmetric="yes").fit(aligns, curves)


def test_time_scale_measures_the_fall_off_in_seconds_at_timebase_1():
    d = np.array([0.05, 0.1, 0.4])
    np.testing.assert_array_equal(dm.time_scale(d, 0.0), 1.0)
    # timebase 1: the fall-off's distance |u − c| (d/d_0) is the distance from the centre in units of d_0,
    # whatever the duration (frames 30 ms after each phone's centre)
    u = (0.5 * d + 0.03) / d
    np.testing.assert_allclose(np.abs(u - 0.5) * dm.time_scale(d, 1.0), 0.03 / dm.TIME_UNIT)
    assert np.ptp(np.abs(u - 0.5) * dm.time_scale(d, 0.0)) > 0.1        # local time: it depends on d


def _setup(seed, n_phones=30, n_labels=5):
    rng = np.random.default_rng(seed)
    t, s, d = phone_sequence(rng, n_phones)
    labels = rng.integers(n_labels, size=n_phones)
    return t, s, d, labels, rng.uniform(0.2, 1.2, 2 * n_labels), rng.normal(size=(n_labels, 4))


def _fit(t, s, d, labels, a, log_sig, timebase, cutoff=dm.CUTOFF):
    n = len(a)
    sig = np.exp(log_sig)
    dd = dm.dominance(t, s, d, sig[:n][labels][:, None], sigma_after=sig[n:][labels][:, None], timebase=timebase,
                      cutoff=cutoff)
    return dd, dm.concatenate(dd, dm.animeme_values(dd, a[labels][:, None, :]))[:, 0]


@pytest.mark.parametrize("timebase", [0.0, 0.5, 1.0])
def test_two_sided_sigma_jacobian_matches_finite_differences(timebase):
    t, s, d, labels, sig, a = _setup(8)
    ls = np.log(sig)
    dom, C = _fit(t, s, d, labels, a, ls, timebase)
    A = dm.animeme_values(dom, a[labels][:, None, :])[0]
    J = sigma_jacobian(dom, A, C, sig[:5][labels], labels, 5, sigma_after=sig[5:][labels])
    h = 1e-6
    fd = np.column_stack([(_fit(t, s, d, labels, a, ls + h * e, timebase)[1]
                           - _fit(t, s, d, labels, a, ls - h * e, timebase)[1]) / (2 * h) for e in np.eye(10)])
    assert J.shape == (len(t), 10)
    assert np.abs(fd[:, :5]).max() > 1e-2 and np.abs(fd[:, 5:]).max() > 1e-2     # both sides matter
    np.testing.assert_allclose(J, fd, atol=1e-6 * np.abs(fd).max())


@pytest.mark.parametrize("timebase", [0.0, 0.5, 1.0])
def test_concatenations_with_both_shapes_equal_the_dense_formula(timebase):
    t, s, d, labels, _, _ = _setup(9, n_labels=6)
    rng = np.random.default_rng(1)
    K = 3
    # wide enough that every frame's largest dominance stays far above δ (where the dense formula's
    # 0/δ and the sparse one's "most dominant phone" differ on purpose, see the module)
    sigma, after = rng.uniform(0.6, 1.5, (6, K)), rng.uniform(0.6, 1.5, (6, K))
    log_alpha = rng.normal(0, 0.5, (6, K))
    coef = rng.normal(size=(6, K, 4))
    shape = dict(log_magnitude=log_alpha[labels], timebase=timebase)
    dense = concatenate_dense(t, s, d, sigma[labels], coef[labels], sigma_after=after[labels], **shape)
    fused = dm.concatenation(t, s, d, sigma, coef, labels=labels, units=labels, cutoff=1e-12, log_magnitude=log_alpha,
                             timebase=timebase, sigma_after=after)
    dom = dm.dominance(t, s, d, sigma[labels], cutoff=1e-12, sigma_after=after[labels], **shape)
    sparse = dm.concatenate(dom, dm.animeme_values(dom, coef[labels]))
    np.testing.assert_allclose(fused, dense, atol=1e-9)
    np.testing.assert_allclose(sparse, dense, atol=1e-9)
    # and the second width changes the curves (both paths see it)
    one = concatenate_dense(t, s, d, sigma[labels], coef[labels], **shape)
    assert np.abs(one - dense).max() > 1e-2


@pytest.mark.parametrize("timebase, two_sided, exponent", [(0.0, False, 2.0), (0.5, True, 1.0), (1.0, False, 0.6)])
def test_the_compiled_concatenation_truncates_as_training_does(timebase, two_sided, exponent):
    """Synthesis's kernel finds each frame's phones itself; it must see and drop the phones training's
    pattern does (:func:`dm.dominance`, the cut-off, the frame's phone and its neighbours always
    seen), so it gives the values of the sparse route, which the cut-off changes; frames before the
    first phone and after the last included."""
    t, s, d, labels, _, _ = _setup(11, n_phones=200, n_labels=6)
    s = s + 0.2
    t = np.r_[t, t[-1] + np.arange(1, 30) / 60.0 + 0.2]
    rng = np.random.default_rng(2)
    K = 3
    # some narrow enough that frames far from their centres see no dominance above the cut-off
    sigma, after = rng.uniform(0.02, 1.5, (6, K)), rng.uniform(0.02, 1.5, (6, K))
    log_alpha = rng.normal(0, 0.5, (6, K))
    coef = rng.normal(size=(6, K, 4))
    sa = after if two_sided else None
    shape = dict(timebase=timebase, cutoff=1e-2, exponent=exponent)
    fused = dm.concatenation(t, s, d, sigma, coef, labels=labels, units=labels, log_magnitude=log_alpha,
                             sigma_after=sa, **shape)
    dom = dm.dominance(t, s, d, sigma[labels], log_magnitude=log_alpha[labels],
                       sigma_after=None if sa is None else sa[labels], **shape)
    np.testing.assert_allclose(fused, dm.concatenate(dom, dm.animeme_values(dom, coef[labels])), rtol=0, atol=1e-12)
    exact = dm.concatenation(t, s, d, sigma, coef, labels=labels, units=labels, log_magnitude=log_alpha,
                             sigma_after=sa, timebase=timebase, exponent=exponent, cutoff=1e-14)
    assert np.abs(exact - fused).max() > 1e-4
    # each frame on its own: in any order, the same values
    order = np.random.default_rng(3).permutation(len(t))
    np.testing.assert_array_equal(dm.concatenation(t[order], s, d, sigma, coef, labels=labels, units=labels,
                                                   log_magnitude=log_alpha, sigma_after=sa, **shape), fused[order])
    with pytest.raises(ValueError, match="starts must be increasing"):
        dm.concatenation(t, s[::-1], d, sigma, coef, labels=labels, units=labels)


def _known_two_sided(seed, fps=60.0):
    """Curves rendered by a DAM with known animemes and different widths before and after each centre."""
    from crossmap.core.curves import Curves

    from fixtures import known_dam

    rng = np.random.default_rng(seed)
    _, aligns, coef, sigma, _, _ = known_dam(rng, n_takes=10)
    after = sigma * np.exp(rng.normal(0.0, 0.4, sigma.shape))
    curves = []
    for a in aligns:
        idx = np.array([PHONES.index(p) for p in a.labels])
        t = np.arange(int(np.floor(a.end * fps)) + 1) / fps
        dom = dm.dominance(t, a.starts, a.durations, sigma[idx], sigma_after=after[idx], timebase=0.5)
        curves.append(Curves(dm.concatenate(dom, dm.animeme_values(dom, coef[idx])), ["x", "y"], fps))
    return aligns, curves, sigma, after


def test_training_recovers_known_two_sided_widths_and_files_keep_them(tmp_path):
    from dam.model.dam import DAM
    from dam.model.file import load_model, save_model

    aligns, curves, sigma, after = _known_two_sided(4)
    exact = dict(shrink_level=0.0, shrink_shape=0.0, sigma_prior=0.0, exponent=2.0, clamp=1.0, cutoff=1e-6,
                 timebase=0.5, tol=1e-12, max_iter=400)
    est = DAM(asymmetric=True, **exact).fit(aligns, curves)
    m = est.model_
    order = [PHONES.index(p) for p in m.phones]
    assert m.training["relative_residual"] < 1e-6
    np.testing.assert_allclose(m.sigma, sigma[order], rtol=2e-2)
    np.testing.assert_allclose(m.sigma_after, after[order], rtol=2e-2)
    # one width for both sides fits the same data worse
    one = DAM(asymmetric=False, **exact).fit(aligns, curves).model_
    assert one.widths_after is None
    assert one.training["relative_residual"] > 100 * m.training["relative_residual"]
    # the file keeps both widths and the time base; synthesis from it is the same
    save_model(est, tmp_path / "m.npz")
    back = load_model(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.model_.sigma_after, m.sigma_after)
    assert back.model_.settings["timebase"] == 0.5 and back.model_.settings["asymmetric"] is True
    np.testing.assert_array_equal(back.predict(aligns[0]).values, est.predict(aligns[0]).values)


def test_files_written_before_these_settings_read_as_one_width_in_local_time(tmp_path):
    import json

    from dam.model.dam import DAM
    from dam.model.file import load_model, save_model

    from fixtures import known_dam

    curves, aligns, *_ = known_dam(np.random.default_rng(5), n_takes=3)
    est = DAM(max_iter=3, shrink_level=0.0, shrink_shape=0.0, sigma_prior=0.0, timebase=0.5).fit(aligns, curves)
    save_model(est, tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    for key in ("timebase", "asymmetric", "short_pause"):
        meta["settings"].pop(key)
        meta["params"].pop(key)
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "old.npz", **arrays)
    old = load_model(tmp_path / "old.npz")
    assert old.model_.settings["timebase"] == 0.0 and old.model_.settings["asymmetric"] is False
    assert old.model_.settings["short_pause"] == 0.0                # its pauses were phones, however short
    assert old.timebase == 0.0 and old.asymmetric is False and old.short_pause == 0.0  # the estimator says so
    assert old.model_.widths_after is None


def test_streaming_with_both_shapes_is_offline_synthesis_at_unbounded_lookahead():
    from dam.synthesis.synth import synthesize

    from test_live_synth import play

    rng = np.random.default_rng(3)
    base = lip_model(2, timebase=0.5)
    m = lip_model(2, timebase=0.5, arrays={"sigma_after": base.sigma * np.exp(rng.normal(0, 0.4, base.sigma.shape)),
                                           "magnitude": np.exp(rng.normal(0, 0.5, base.sigma.shape))})
    a = random_alignment(LIVE_LABELS, np.random.default_rng(2))
    idx, values, _ = play(m, a, lookahead=1e9, step=0.013)
    offline = synthesize(m, a).values
    assert (idx == np.arange(len(offline))).all()
    np.testing.assert_allclose(values, offline, rtol=0, atol=1e-12)
    assert np.abs(offline - synthesize(base, a).values).max() > 1e-2


@pytest.mark.parametrize("timebase", [0.5, 1.0])
def test_the_timebase_is_chosen_by_refitted_folds_as_the_data_were_made(timebase, tmp_path):
    """Curves of a DAM whose fall-off is measured with one of the candidate timebases, over phones
    of 40-300 ms (the two differ most where durations do): the refitted cross-validation picks that one."""
    from crossmap.core.curves import Curves

    from dam.model.dam import DAM
    from dam.model.selection import TIMEBASES
    from dam.phones.alignment import Alignment

    from fixtures import known_dam

    rng = np.random.default_rng(11)
    _, _, coef, sigma, _, _ = known_dam(rng, n_takes=1)
    aligns, curves = [], []
    for _ in range(9):
        labels = ["SIL"] + list(rng.choice(PHONES[1:], 18)) + ["SIL"]
        edges = np.r_[0.0, np.cumsum(rng.uniform(0.04, 0.3, len(labels)))]
        a = Alignment(list(zip(edges[:-1], edges[1:], labels)))
        idx = np.array([PHONES.index(p) for p in a.labels])
        t = np.arange(int(np.floor(a.end * 60.0)) + 1) / 60.0
        dom = dm.dominance(t, a.starts, a.durations, sigma[idx], timebase=timebase)
        values = dm.concatenate(dom, dm.animeme_values(dom, coef[idx]))
        curves.append(Curves(values + 0.01 * rng.standard_normal(values.shape), ["x", "y"], 60.0))
        aligns.append(a)
    est = DAM(timebase=None, sigma_prior=0.0, magnitude=False, closure=False, exponent=2.0, clamp=1.0,
              cutoff=1e-6, max_iter=8, boundary_error=0.0).fit(aligns, curves)
    m = est.model_
    cv = m.training["refit_cv"]
    assert set(cv) == {"sigma_prior 0", "sigma_prior 0, timebase 1"}
    assert m.settings["timebase"] == timebase and timebase in TIMEBASES
    assert cv["sigma_prior 0"] != cv["sigma_prior 0, timebase 1"]
    # the file keeps the choice in the model and the request among the parameters
    from dam.model.file import load_model, save_model

    save_model(est, tmp_path / "m.npz")
    back = load_model(tmp_path / "m.npz")
    assert back.timebase is None and back.model_.settings["timebase"] == timebase
    np.testing.assert_array_equal(back.predict(aligns[0]).values, est.predict(aligns[0]).values)
