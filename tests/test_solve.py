"""crossmap.solve: bad input, then agreement with scipy's lsq_linear and OSQP, KKT residuals, the
fallbacks, choosing the temporal weight, and the noise oracle on the actor rig."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import lsq_linear

from crossmap import CrossmapError
from crossmap import solve as S
from crossmap.solve._banded import TakeSystem, pdas_take, temporal_diagonals
from crossmap.solve._boxqp import solve_frames_kernel
from crossmap.solve.system import _frames


def _basis(rng, m, K, cond=10.0):
    """(3m, K) basis with singular values spread log-uniformly over ``cond``."""
    U, _ = np.linalg.qr(rng.standard_normal((3 * m, K)))
    V, _ = np.linalg.qr(rng.standard_normal((K, K)))
    return U @ np.diag(np.geomspace(1.0, 1.0 / cond, K)) @ V.T


def _targets(rng, A, T, *, missing=0.0, noise=0.05, spread=1.0):
    K = A.shape[1]
    W = rng.uniform(-0.3, 1.3, size=(T, K)) * spread
    Y = W @ A.T + noise * rng.standard_normal((T, A.shape[0]))
    hide = rng.uniform(size=(T, A.shape[0] // 3)) < missing
    Y[np.repeat(hide, 3, axis=1)] = np.nan
    return Y


def _lsq(A, y, lo, hi, l2=0.0, l1=0.0, weights=None):
    """The reference: the problem rewritten as a bounded least squares for lsq_linear."""
    seen = ~np.isnan(y)
    Ar, yr = A[seen], y[seen]
    if weights is not None:
        s = np.sqrt(np.repeat(weights, 3)[seen])
        Ar, yr = Ar * s[:, None], yr * s
    if l2 > 0:
        K = A.shape[1]
        Ar = np.vstack([Ar, np.sqrt(l2) * np.eye(K)])
        yr = np.concatenate([yr, np.full(K, -l1 / (2 * np.sqrt(l2)))])
    res = lsq_linear(Ar, yr, bounds=(lo, hi), method="bvls", tol=1e-15, max_iter=1000)
    assert res.status > 0, res.message          # BVLS stops early at its default max_iter
    return res.x


# -- bad input -----------------------------------------------------------------------------------
def test_bad_basis_and_bounds():
    A = np.ones((6, 2))
    assert issubclass(S.SolveError, CrossmapError)
    with pytest.raises(S.SolveError, match="A must be"):
        S.precompute(np.ones(6))
    with pytest.raises(S.SolveError, match="A must be"):
        S.precompute(np.ones((5, 2)))
    bad = A.copy()
    bad[0, 0] = np.nan
    with pytest.raises(S.SolveError, match="NaN or infinite"):
        S.precompute(bad)
    bad[0, 0] = np.inf
    with pytest.raises(S.SolveError, match="NaN or infinite"):
        S.precompute(bad)
    with pytest.raises(S.SolveError, match="lo must be < hi.*control 1"):
        S.precompute(A, [0, 1], [1, 1])
    with pytest.raises(S.SolveError, match=r"lo must be a scalar or \(2,\)"):
        S.precompute(A, [0, 0, 0])
    with pytest.raises(S.SolveError, match="hi contains NaN"):
        S.precompute(A, 0, [1, np.nan])
    with pytest.raises(S.SolveError, match="l2 must be finite and >= 0"):
        S.precompute(A, l2=-1)
    with pytest.raises(S.SolveError, match="l1 must be a number"):
        S.precompute(A, l1="x")
    with pytest.raises(S.SolveError, match=r"marker_confidence must be \(2,\)"):
        S.precompute(A, marker_confidence=[1.0])
    with pytest.raises(S.SolveError, match="marker_confidence must be finite and >= 0"):
        S.precompute(A, marker_confidence=[1.0, -1.0])


def test_bad_targets():
    data = S.precompute(np.eye(6)[:, :2])
    with pytest.raises(S.SolveError, match=r"Y must be \(n_frames, 6\)"):
        S.solve_frames(data, np.zeros((4, 5)))
    with pytest.raises(S.SolveError, match="n_frames > 0"):
        S.solve_frames(data, np.zeros((0, 6)))
    with pytest.raises(S.SolveError, match="infinite"):
        S.solve_frames(data, np.full((2, 6), np.inf))
    Y = np.zeros((3, 6))
    Y[2, 4] = np.nan
    with pytest.raises(S.SolveError, match="frame 2 marker 1 is partly NaN"):
        S.solve_frames(data, Y)
    with pytest.raises(S.SolveError, match=r"w0 must be finite with shape \(3, 2\)"):
        S.solve_frames(data, np.zeros((3, 6)), w0=np.zeros((3, 3)))
    with pytest.raises(S.SolveError, match="mu2 must be finite and >= 0"):
        S.solve_take(data, np.zeros((3, 6)), mu1=0, mu2=-1)
    with pytest.raises(S.SolveError, match="max_frames must be >= 3"):
        S.choose_smoothing(data, np.zeros((30, 6)), max_frames=2)


# -- per-frame mode against lsq_linear -----------------------------------------------------------
@pytest.mark.parametrize("cond, missing, l2, l1", [(10.0, 0.0, 0.0, 0.0), (1e6, 0.0, 0.0, 0.0),
                                                   (1e3, 0.3, 0.0, 0.0), (1e6, 0.2, 1e-3, 0.05),
                                                   (30.0, 0.2, 0.1, 0.5)])
def test_frames_equal_lsq_linear(cond, missing, l2, l1):
    rng = np.random.default_rng(int(cond) + int(100 * missing))
    m, K, T = 8, 6, 60
    A = _basis(rng, m, K, cond)
    lo = rng.uniform(-0.2, 0.2, K)
    hi = lo + rng.uniform(0.5, 1.0, K)
    Y = _targets(rng, A, T, missing=missing)
    data = S.precompute(A, lo, hi, l2=l2, l1=l1)
    with warnings.catch_warnings():
        warnings.simplefilter("error", S.UnderdeterminedWarning)
        sol = S.solve_frames(data, Y)
    ref = np.array([_lsq(A, y, lo, hi, l2, l1) for y in Y])
    assert np.abs(sol.w - ref).max() < 1e-6
    assert sol.kkt < 1e-8 and sol.kkt_frames.shape == (T,)
    assert (sol.w >= lo).all() and (sol.w <= hi).all()
    assert not sol.flagged.any() and sol.mu1 == sol.mu2 == 0.0
    assert np.array_equal(sol.n_visible, (~np.isnan(Y[:, ::3])).sum(axis=1))
    # Some bounds are active and some are not: the active-set logic was exercised.
    assert 0 < np.mean((sol.w == lo) | (sol.w == hi)) < 1


def test_all_bounds_active_and_unbounded():
    rng = np.random.default_rng(3)
    A = _basis(rng, 5, 4, 100.0)
    W = np.where(rng.uniform(size=(20, 4)) < 0.5, -5.0, 5.0)  # far outside [0, 1], either side
    Y = W @ A.T
    sol = S.solve(A, Y, 0, 1)
    ref = np.array([_lsq(A, y, np.zeros(4), np.ones(4)) for y in Y])
    assert np.abs(sol.w - ref).max() < 1e-6 and sol.kkt < 1e-8
    # With no bounds the solver is ridge regression in closed form.
    free = S.solve(A, Y, -np.inf, np.inf, l2=0.1)
    ridge = np.linalg.solve(A.T @ A + 0.1 * np.eye(4), A.T @ Y.T).T
    assert np.abs(free.w - ridge).max() < 1e-10 and free.iterations == 1


def test_marker_confidence_and_marker_layout():
    rng = np.random.default_rng(4)
    A = _basis(rng, 6, 3)
    Y = _targets(rng, A, 15, missing=0.1)
    omega = rng.uniform(0.2, 3.0, 6)
    sol = S.solve_frames(S.precompute(A, marker_confidence=omega), Y.reshape(15, 6, 3))
    ref = np.array([_lsq(A, y, np.zeros(3), np.ones(3), weights=omega) for y in Y])
    assert np.abs(sol.w - ref).max() < 1e-6


def test_objective_and_kkt_residual_detect_non_optimal():
    rng = np.random.default_rng(5)
    A = _basis(rng, 5, 4)
    Y = _targets(rng, A, 10, missing=0.2)
    data = S.precompute(A, l2=0.01, l1=0.1)
    sol = S.solve_frames(data, Y)
    y0 = np.nan_to_num(Y)
    vis = np.repeat(~np.isnan(Y[:, ::3]), 3, axis=1)
    obj = (((sol.w @ A.T - y0) * vis) ** 2).sum() + 0.01 * (sol.w ** 2).sum() + 0.1 * sol.w.sum()
    assert sol.objective == pytest.approx(obj, rel=1e-12)
    assert np.allclose(S.kkt_residual(data, Y, sol.w), sol.kkt_frames)
    worse = S.kkt_residual(data, Y, np.clip(sol.w + 0.01, 0, 1))
    assert worse.min() > 1e-4


def test_underdetermined_frames_are_flagged():
    rng = np.random.default_rng(6)
    A = _basis(rng, 6, 5)
    Y = _targets(rng, A, 6)
    Y[1] = np.nan                      # nothing seen
    Y[2, 3:] = np.nan                  # one marker: 3 rows for 5 controls
    Y[3, 3:] = np.nan                  # marker 0 alone
    Y[4, 9:] = np.nan                  # three markers: 9 rows, enough
    with pytest.warns(S.UnderdeterminedWarning, match="3 of 6 frames .first: frame 1"):
        sol = S.solve_frames(S.precompute(A), Y)
    assert sol.flagged.tolist() == [False, True, True, True, False, False]
    assert sol.n_visible.tolist() == [6, 0, 1, 1, 3, 6]
    assert np.array_equal(sol.w[1], np.zeros(5))          # the projection of 0
    assert np.isfinite(sol.w).all() and sol.kkt < 1e-8
    with pytest.warns(S.UnderdeterminedWarning):
        lin = S.solve_frames(S.precompute(A, 0.1, 1, l1=1.0), Y)
    assert np.array_equal(lin.w[1], np.full(5, 0.1))     # L1 pushes an unseen frame to lo
    with pytest.warns(S.UnderdeterminedWarning):
        reg = S.solve_frames(S.precompute(A, -1, 1, l2=2.0, l1=1.0), Y)
    assert np.allclose(reg.w[1], -0.25)                   # argmin of 2‖w‖² + 1ᵀw


def test_a_control_no_marker_sees_is_flagged():
    rng = np.random.default_rng(7)
    A = _basis(rng, 6, 3)
    A[:6, 2] = 1.0
    A[6:, 2] = 0.0                     # control 2 moves only markers 0 and 1
    Y = _targets(rng, A, 4)
    Y[0, :6] = np.nan
    with pytest.warns(S.UnderdeterminedWarning):
        sol = S.solve_frames(S.precompute(A), Y)
    assert sol.flagged.tolist() == [True, False, False, False]


def test_kernel_primal_fallback():
    """The primal-dual rule can cycle; the primal active set finishes those frames exactly."""
    rng = np.random.default_rng(8)
    n, K = 200, 7
    X = rng.standard_normal((n, K, K)) @ np.diag(np.geomspace(1, 1e-2, K))
    H = X @ X.transpose(0, 2, 1) + 1e-3 * np.eye(K)
    b = rng.standard_normal((n, K)) * 2
    lo, hi = np.zeros(K), np.ones(K)
    args = (H, np.zeros(n), np.arange(n), b, lo, hi, np.zeros((n, K), np.int8), True)
    w1, steps1, done1, *_ = solve_frames_kernel(*args, 1, 0)
    assert not done1.all()                       # one primal-dual step is not enough...
    w, steps, done, res, mag, quad = solve_frames_kernel(*args, 1, 100)
    assert done.all() and (steps > 1).any()      # ...the primal active set finishes
    L = np.linalg.cholesky(H)
    for i in range(0, n, 17):
        ref = lsq_linear(L[i].T, np.linalg.solve(L[i], b[i]), bounds=(lo, hi), method="bvls", tol=1e-15,
                         max_iter=1000).x
        assert np.abs(w[i] - ref).max() < 1e-7
    assert (res / mag).max() < 1e-10


# -- whole-take mode against OSQP ----------------------------------------------------------------
def _osqp(data, Y, mu1, mu2):
    osqp = pytest.importorskip("osqp")
    T, K = len(Y), data.n_controls
    vis = ~np.isnan(Y[:, ::3])
    y0 = np.nan_to_num(Y)
    blocks = [sum(data.gram[j] for j in np.flatnonzero(v)) + data.l2 * np.eye(K) if v.any()
              else data.l2 * np.eye(K) for v in vis]
    Ldiag = temporal_diagonals(T, mu1, mu2)
    L = sp.diags([Ldiag[2][:T - 2], Ldiag[1][:T - 1], Ldiag[0], Ldiag[1][:T - 1], Ldiag[2][:T - 2]], [-2, -1, 0, 1, 2])
    Q = sp.block_diag(blocks) + sp.kron(L, sp.eye(K))
    c = (y0 * np.repeat(vis, 3, axis=1)) @ data.A - data.l1 / 2
    solver = osqp.OSQP()
    solver.setup(P=sp.csc_matrix(2 * Q), q=-2 * c.ravel(), A=sp.eye(T * K, format="csc"),
                 l=np.tile(data.lo, T), u=np.tile(data.hi, T), eps_abs=1e-11, eps_rel=1e-11,
                 max_iter=200000, polishing=True, verbose=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        result = solver.solve()
    assert result.info.status == "solved", result.info.status
    return result.x.reshape(T, K)


@pytest.mark.parametrize("mu1, mu2, missing, l2, l1", [(0.0, 0.5, 0.2, 0.0, 0.0), (0.3, 0.0, 0.1, 0.01, 0.1),
                                                       (0.05, 2.0, 0.3, 0.0, 0.2)])
def test_take_equals_osqp(mu1, mu2, missing, l2, l1):
    rng = np.random.default_rng(10 + int(10 * mu2))
    m, K, T = 6, 5, 40
    A = _basis(rng, m, K, 30.0)
    Y = _targets(rng, A, T, missing=missing, noise=0.2)
    Y[7] = np.nan                                   # filled from the temporal terms
    data = S.precompute(A, -0.1, 1.0, l2=l2, l1=l1)
    with pytest.warns(S.UnderdeterminedWarning, match="filled from the temporal terms"):
        sol = S.solve_take(data, Y, mu1=mu1, mu2=mu2)
    ref = _osqp(data, Y, mu1, mu2)
    assert np.abs(sol.w - ref).max() < 1e-5
    assert sol.kkt < 1e-8 and sol.flagged[7] and sol.flagged.sum() == 1
    assert S.kkt_residual(data, Y, ref, mu1=mu1, mu2=mu2).max() < 1e-4
    assert (sol.mu1, sol.mu2) == (mu1, mu2)
    one = S.solve(A, Y, -0.1, 1.0, l2=l2, l1=l1, mu1=mu1, mu2=mu2)
    assert np.array_equal(one.w, sol.w)


def test_take_without_temporal_terms_is_per_frame():
    rng = np.random.default_rng(11)
    A = _basis(rng, 6, 4)
    Y = _targets(rng, A, 25, missing=0.1)
    data = S.precompute(A)
    assert np.abs(S.solve_take(data, Y, mu1=0, mu2=0).w - S.solve_frames(data, Y).w).max() < 1e-10


def test_projected_newton_safeguard():
    """Forcing the safeguard (one active-set step) still reaches the optimum OSQP finds."""
    rng = np.random.default_rng(12)
    A = _basis(rng, 6, 5, 30.0)
    Y = _targets(rng, A, 30, missing=0.2, noise=0.3)
    data = S.precompute(A, 0, 1)
    fr = _frames(data, Y)
    system = TakeSystem(fr.H, fr.inv, fr.c, temporal_diagonals(30, 0.1, 1.0))
    w, it, _ = pdas_take(system, data.lo, data.hi, np.zeros((30, 5), np.int8), pdas_iter=1, tol=1e-12)
    assert it > 1
    assert np.abs(w - _osqp(data, Y, 0.1, 1.0)).max() < 1e-5


def test_compressed_band_is_the_restriction(monkeypatch):
    rng = np.random.default_rng(14)
    A = _basis(rng, 6, 5, 30.0)
    Y = _targets(rng, A, 40, missing=0.2, noise=0.3)
    data = S.precompute(A, 0, 1, l1=0.5)
    fr = _frames(data, Y)
    system = TakeSystem(fr.H, fr.inv, fr.c, temporal_diagonals(40, 0.1, 1.0))
    free = rng.uniform(size=(40, 5)) < 0.6

    def dense(ab):
        n = ab.shape[1]
        M = np.zeros((n, n))
        for d in range(ab.shape[0]):
            i = np.arange(n - d)
            M[i + d, i] = M[i, i + d] = ab[d, :n - d]
        return M

    f = free.ravel()
    assert np.array_equal(dense(system.compressed_band(free)), dense(system.reduced_band(free))[np.ix_(f, f)])
    # Both factorization paths give the same whole-take solution.
    solutions = []
    for share in (0.0, 1e9):
        monkeypatch.setattr(TakeSystem, "COMPRESS", share)
        solutions.append(S.solve_take(data, Y, mu1=0.1, mu2=1.0).w)
    assert np.abs(solutions[0] - solutions[1]).max() < 1e-10


# -- choosing the temporal weight ----------------------------------------------------------------
def _smooth_take(rng, A, T, noise):
    t = np.arange(T)[:, None]
    K = A.shape[1]
    W = np.clip(0.5 + 0.6 * np.sin(2 * np.pi * t / rng.uniform(40, 90, K) + rng.uniform(0, 6, K)), 0, 1)
    Y = W @ A.T + noise * rng.standard_normal((T, A.shape[0]))
    Y[np.repeat(rng.uniform(size=(T, A.shape[0] // 3)) < 0.1, 3, axis=1)] = np.nan
    return W, Y


def test_choose_smoothing_beats_per_frame():
    rng = np.random.default_rng(13)
    A = _basis(rng, 8, 5, 50.0)
    W, Y = _smooth_take(rng, A, 600, 0.05)
    data = S.precompute(A)
    mu1, mu2 = S.choose_smoothing(data, Y, ratio=0.1)
    assert mu2 > 0 and mu1 == pytest.approx(0.1 * mu2)
    assert S.choose_smoothing(data, Y, ratio=0.1) == (mu1, mu2)        # deterministic
    per_frame = S.solve_frames(data, Y).w
    take = S.solve_take(data, Y, mu1=mu1, mu2=mu2).w
    assert np.sqrt(((take - W) ** 2).mean()) < 0.7 * np.sqrt(((per_frame - W) ** 2).mean())
    # More noise, more smoothing.
    assert S.choose_smoothing(data, _smooth_take(np.random.default_rng(13), A, 600, 0.2)[1])[1] > mu2


# -- the noise oracle on the actor rig -----------------------------------------------------------
@pytest.fixture(scope="module")
def actor_takes():
    from crossmap.characters import load_character
    from dam.actor.takes import generate_takes

    actor = load_character("actor")
    basis = actor.site_basis()
    A = basis.transpose(1, 2, 0).reshape(-1, actor.n_controls)
    W = np.concatenate([take.actor.values for take, _ in generate_takes(5, 0, load_character("tilly"), actor)])
    return A, actor.ranges, W


@pytest.mark.parametrize("noise", [0.01, 0.02])
def test_noise_oracle_actor(actor_takes, noise):
    A, ranges, W = actor_takes
    rng = np.random.default_rng(int(noise * 1000))
    Y = W @ A.T + noise * rng.standard_normal((len(W), A.shape[0]))
    Y[np.repeat(rng.uniform(size=(len(W), A.shape[0] // 3)) < 0.1, 3, axis=1)] = np.nan
    data = S.precompute(A, ranges[:, 0], ranges[:, 1])
    per_frame = S.solve_frames(data, Y)
    # The oracle: per-frame bounded least squares by lsq_linear on a subsample of frames.
    sub = np.arange(0, len(W), 7)
    oracle = np.array([_lsq(A, Y[i], ranges[:, 0], ranges[:, 1]) for i in sub])
    rmse = lambda w, ref: np.sqrt(((w - ref) ** 2).mean())
    assert rmse(per_frame.w[sub], W[sub]) <= 1.1 * rmse(oracle, W[sub])
    mu1, mu2 = S.choose_smoothing(data, Y)
    take = S.solve_take(data, Y, mu1=mu1, mu2=mu2, w0=per_frame.w)
    assert take.kkt < 1e-8
    oracle_rmse = rmse(per_frame.w, W)
    assert rmse(take.w, W) <= 0.7 * oracle_rmse
    jitter = lambda w: ((w[2:] - 2 * w[1:-1] + w[:-2]) ** 2).mean()
    assert jitter(take.w) <= 0.5 * jitter(per_frame.w)
