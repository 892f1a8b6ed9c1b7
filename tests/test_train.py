"""DAM training: bad input, then recovery of a known DAM (single and multi-mode), modes and contexts."""

import numpy as np
import pytest

from crossmap.core.curves import Curves
from dam.model import dominance as dm
from dam.model.animeme import animeme
from dam.errors import DamError
from dam.model.modes import CLASSES, context_costs, initial_modes
from dam.model.dam import DAM

from fixtures import known_dam, PHONES

#: The unregularized model (no shrinkage, no prior on σ) with the dominance shape :func:`known_dam`
#: renders (dam.model.dominance's pinned defaults): what exact recovery of a known DAM needs.
#: DESIGN.md's DAM, which the known DAMs of the fixtures render
EXACT = dict(shrink_level=0.0, shrink_shape=0.0, sigma_prior=0.0, exponent=2.0, clamp=1.0, cutoff=1e-6,
             magnitude=False, timebase=0.0)


def _fit(aligns, curves, **params):
    """The trained arrays, through the estimator whose parameters are the training settings."""
    return DAM(**params).fit(aligns, curves).model_


# --- bad input -------------------------------------------------------------------------------

def test_empty_and_mismatched_inputs():
    rng = np.random.default_rng(0)
    curves, aligns, *_ = known_dam(rng, n_takes=2)
    with pytest.raises(DamError, match="empty"):
        _fit([], [])
    with pytest.raises(DamError, match="alignments has 1 takes but curves_list has 2"):
        _fit(aligns[:1], curves)
    with pytest.raises(DamError, match="expected crossmap.Curves"):
        _fit(aligns, [np.zeros((10, 2))] * 2)


def test_curves_and_alignment_of_different_lengths():
    rng = np.random.default_rng(1)
    curves, aligns, *_ = known_dam(rng, n_takes=2)
    short = Curves(curves[0].values[:-10], curves[0].controls, curves[0].fps)
    with pytest.raises(DamError, match=r"take 0: curves span .*\(more than 2 frames apart"):
        _fit(aligns, [short, curves[1]])
    # one frame off is within tolerance
    _fit(aligns, [Curves(curves[0].values[:-1], curves[0].controls, 60.0), curves[1]], max_modes=1, max_iter=2,
         **EXACT)


def test_nan_curves_and_bad_alignments():
    rng = np.random.default_rng(2)
    curves, aligns, *_ = known_dam(rng, n_takes=2)
    bad = Curves(curves[0].values.copy(), curves[0].controls, 60.0)
    bad.values[5, 1] = np.inf      # mutated after construction, which Curves itself checks
    with pytest.raises(DamError, match=r"take 0: infinite values in y"):
        _fit(aligns, [bad, curves[1]])
    with pytest.raises(DamError, match=r"take 1.s alignment.*overlap"):
        _fit([aligns[0], [(0.0, 0.5, "AA"), (0.4, 1.0, "B")]], curves)
    with pytest.raises(DamError, match=r"take 1.s alignment.*no duration"):
        _fit([aligns[0], [(0.0, 0.5, "AA"), (0.5, 0.5, "B")]], curves)
    with pytest.raises(DamError, match=r"take 1.s alignment.*contiguous"):
        _fit([aligns[0], [(0.0, 0.5, "AA"), (0.6, 1.0, "B")]], curves)
    with pytest.raises(DamError, match=r"take 1.s alignment.*at least one phone"):
        _fit([aligns[0], []], curves)


def test_different_controls_fps_and_settings():
    rng = np.random.default_rng(3)
    curves, aligns, *_ = known_dam(rng, n_takes=2)
    other = Curves(curves[1].values, ["x", "z"], 60.0)
    with pytest.raises(DamError, match="missing: y; extra: z"):
        _fit(aligns, [curves[0], other])
    with pytest.raises(TypeError, match="unexpected keyword argument 'degre'"):
        _fit(aligns, curves, degre=2)
    with pytest.raises(DamError, match=r"'degree' parameter of DAM must be an int in the range \[0, inf\)"):
        _fit(aligns, curves, degree=-1)
    with pytest.raises(DamError, match="sigma_init must lie in"):
        _fit(aligns, curves, sigma_init=10.0)


# --- recovery of a known DAM -----------------------------------------------------------------

def test_training_recovers_a_single_mode_dam():
    rng = np.random.default_rng(10)
    curves, aligns, coef, sigma, offset, _ = known_dam(rng)
    m = _fit(aligns, curves, max_modes=1, tol=1e-12, max_iter=400, sigma_init=0.5, **EXACT)
    order = [PHONES.index(p) for p in m.phones]
    assert m.training["relative_residual"] < 1e-8
    np.testing.assert_allclose(m.sigma, sigma[order], rtol=1e-3)
    np.testing.assert_allclose(m.coef, coef[order], atol=2e-2)
    # controls are ordered and named as given
    assert m.controls == ("x", "y") and list(m.n_modes) == [1] * len(PHONES)


def test_nan_gaps_are_masked_not_rejected():
    """A known DAM is recovered from curves with 15% of their frames missing (NaN gaps, as a tracker
    leaves them), and what the gaps hide does not matter."""
    rng = np.random.default_rng(10)
    curves, aligns, coef, sigma, offset, _ = known_dam(rng)
    for c in curves:
        start = rng.integers(0, c.n_frames - 20, 3)
        for a in start:
            c.values[a:a + 12, rng.integers(2)] = np.nan   # gaps in one control at a time
    m = _fit(aligns, curves, max_modes=1, tol=1e-12, max_iter=400, **EXACT)
    order = [PHONES.index(p) for p in m.phones]
    assert m.training["masked_frames"] > 0 and m.training["relative_residual"] < 1e-8
    np.testing.assert_allclose(m.sigma, sigma[order], rtol=1e-3)


def test_modes_allowed_but_none_found_still_train_to_convergence():
    """Single-mode data with max_modes=3: no phone keeps a second mode, and the EM still runs to
    convergence (it once stopped after the short first stage)."""
    rng = np.random.default_rng(10)
    curves, aligns, *_ = known_dam(rng)
    one = _fit(aligns, curves, max_modes=1, tol=1e-12, max_iter=400, **EXACT)
    many = _fit(aligns, curves, max_modes=3, tol=1e-12, max_iter=400, **EXACT)
    assert list(many.n_modes) == [1] * len(PHONES)
    assert many.training["relative_residual"] < 1e-8
    np.testing.assert_allclose(many.sigma, one.sigma, rtol=1e-6)


def test_every_mode_merged_in_the_first_round_still_trains(monkeypatch):
    """Round 1 merging every extra mode once left the coefficients of the old modes in the model
    (the round's `final` aliased the list of changes, which then grew): 'coef must have shape'."""
    import dam.model.train as train

    rng = np.random.default_rng(11)
    curves, aligns, *_ = known_dam(rng, n_takes=16, modes={"AA": 2, "IY": 2}, noise=0.01)

    def merge_all(stack, score, *args, **kwargs):
        score = score.copy()
        score[:, 1:] = np.inf
        return score

    monkeypatch.setattr(train, "merge_weak_modes", merge_all)
    m = _fit(aligns, curves, max_modes=3, min_occurrences=10, tol=1e-9, max_iter=300, **EXACT)
    assert list(m.n_modes) == [1] * len(PHONES) and m.training["rounds"] == 1
    one = _fit(aligns, curves, max_modes=1, tol=1e-9, max_iter=300, **EXACT)
    # the same local optimum, reached from another start (the multi-mode data is not convex)
    np.testing.assert_allclose(m.training["relative_residual"], one.training["relative_residual"], rtol=1e-2)
    np.testing.assert_allclose(m.coef, one.coef, atol=1e-2)


def test_training_recovers_a_multi_mode_dam():
    rng = np.random.default_rng(11)
    curves, aligns, coef, sigma, offset, truth_modes = known_dam(rng, n_takes=16, modes={"AA": 2, "IY": 2},
                                                                  noise=0.01)
    m = _fit(aligns, curves, max_modes=3, min_occurrences=10, tol=1e-9, max_iter=300, **EXACT)
    assert dict(zip(m.phones, m.n_modes.tolist())) == {"AA": 2, "B": 1, "IY": 2, "S": 1, "SIL": 1}
    for p in PHONES:
        u_true = offset[PHONES.index(p)]
        u_fit = m.unit_offset[m.phones.index(p)]
        G = m.n_modes[m.phones.index(p)]
        # modes are numbered by size: match them to the truth by their constant terms
        fitted = m.coef[u_fit:u_fit + G]
        true = coef[u_true:u_true + G]
        perm = [int(np.argmin(np.abs(true[:, 0, 0] - f[0, 0]))) for f in fitted]
        assert sorted(perm) == list(range(G))
        # with noise the high-order coefficients trade off; the animemes themselves must match
        u = np.linspace(0, 1, 21)
        np.testing.assert_allclose(animeme(u[None, None, :], fitted[..., None, :].repeat(21, -2)),
                                   animeme(u[None, None, :], true[perm][..., None, :].repeat(21, -2)), atol=0.02)
        np.testing.assert_allclose(fitted, true[perm], atol=0.1)
    order = [PHONES.index(p) for p in m.phones]
    np.testing.assert_allclose(m.sigma, sigma[order], rtol=0.02)


# --- modes and contexts ----------------------------------------------------------------------

def test_initial_modes_finds_separated_clusters_and_respects_the_minimum():
    rng = np.random.default_rng(4)
    X = np.vstack([rng.normal(0, 0.1, (40, 6)), rng.normal(3, 0.1, (25, 6))])
    lab = initial_modes(X, 3, 10)
    assert sorted(np.bincount(lab).tolist()) == [25, 40] and lab[0] == 0   # mode 0 is the biggest
    assert set(initial_modes(X, 3, 40).tolist()) == {0}                     # too few for two modes
    assert set(initial_modes(X, 1, 1).tolist()) == {0}


def test_context_costs_back_off_to_the_phone_prior():
    labels = np.array([0, 0, 0, 0, 1])
    modes = np.array([0, 0, 1, 0, 0])
    prev = np.array([2, 2, 2, 3, 0])
    nxt = np.array([1, 1, 1, 1, 1])
    cost = context_costs(labels, modes, prev, nxt, np.array([2, 1]), smoothing=1.0, backoff=2.0)
    assert cost.shape == (2, len(CLASSES), len(CLASSES), 2)
    prior = np.array([3 + 1, 1 + 1]) / 6.0
    # a context never seen: exactly the prior
    np.testing.assert_allclose(np.exp(-cost[0, 5, 5]), prior)
    # a seen one: counts pulled towards the prior
    np.testing.assert_allclose(np.exp(-cost[0, 2, 1]), (np.array([2, 1]) + 2 * prior) / (3 + 2))
    assert np.isinf(cost[1, :, :, 1]).all() and np.allclose(cost[1, :, :, 0], 0)


# --- the controls' EM in waves ---------------------------------------------------------------

def test_twin_waves_put_each_control_after_the_one_it_starts_from():
    from dam.model.train import _twin_waves

    # 1 starts from 0, 3 from 1 (a twin's twin), 4 from 2
    assert [w.tolist() for w in _twin_waves(np.array([-1, 0, -1, 1, 2]))] == [[0, 2], [1, 4], [3]]
    assert [w.tolist() for w in _twin_waves(np.array([-1, -1]))] == [[0, 1]]


def test_a_control_that_copies_another_starts_from_its_trained_widths(monkeypatch):
    """The first EM runs "x2", a near copy of "x", after "x" and from x's trained widths (the waves
    of n_jobs processes must keep that order); the others start from sigma_init."""
    import dam.model.train as train

    curves, aligns, *_ = known_dam(np.random.default_rng(8), n_takes=3, noise=0.01)
    rng = np.random.default_rng(9)
    curves = [Curves(np.column_stack([c.values, c.values[:, 0] + 0.01 * rng.standard_normal(c.n_frames)]),
                     ["x", "y", "x2"], c.fps) for c in curves]
    assert train._twins(np.vstack([c.values for c in curves])).tolist() == [-1, -1, 0]
    calls, em = [], train._em_control

    def recorded(stack, c, sw, units, n_units, log_sigma, *args):
        out = em(stack, c, sw, units, n_units, log_sigma, *args)
        calls.append((np.array(log_sigma), out[1]))
        return out

    monkeypatch.setattr(train, "_em_control", recorded)
    _fit(aligns, curves, max_iter=3, sigma_prior=10.0, timebase=0.5, shrink_level=0.1, shrink_shape=0.1)
    (x_in, x_out), (y_in, _), (x2_in, _) = calls[:3]
    np.testing.assert_array_equal(x2_in, x_out)
    assert np.all(x_in == np.log(0.5)) and np.all(y_in == np.log(0.5)) and not np.allclose(x_out, np.log(0.5))
