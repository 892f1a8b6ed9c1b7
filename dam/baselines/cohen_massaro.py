"""The paper's first baseline, trained on the same data as the DAM and behind the same interface.

**Cohen–Massaro 1993** (:class:`CohenMassaro`): per phone ``p`` and control, a constant target
``T``, a magnitude ``α`` and anticipatory / carry-over rates ``θ←, θ→``, with one exponent ``c``
per control; around each phone centre ``τ = centre_j − t`` (seconds),
``D_j(t) = α exp(−θ← |τ|^c)`` for ``τ >= 0`` and ``α exp(−θ→ |τ|^c)`` after the centre, and
``F(t) = Σ_j D_j T_j / Σ_j D_j``. All parameters are fitted jointly per control by nonlinear
least squares (scipy.optimize.least_squares, trust-region reflective, analytic sparse Jacobian),
the rates through their time scales ``τ₀ = θ^(−1/c)`` (bounded in seconds, which keeps the fit
well scaled and each phone's reach finite); the model stores ``θ``. A frame sees the phones whose
dominance, relative to their own α, is above the cut-off, as in :mod:`dam.model.dominance`.
"""

from __future__ import annotations

from math import log
from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils._param_validation import Interval

from crossmap.core.curves import Curves
from crossmap.validation import check_params

from dam.baselines.common import check_array, learn_header, phone_stats, predict_request
from dam.checks import check_pairs, one_blas_thread
from dam.errors import DamError
from dam.model import dominance as dm
from dam.model.file import header, register_model
from dam.model.stack import stack_takes

__all__ = ["CohenMassaro", "cohen_massaro_curves"]


def cohen_massaro_curves(times, starts, durations, target, log_alpha, log_scale_ant, log_scale_car, exponent, *,
                         cutoff: float = dm.CUTOFF, delta: float = dm.DELTA, first=None, lo_edge=None,
                         hi_edge=None, jacobian: bool = False):
    """Cohen–Massaro trajectory of one control, and optionally what its Jacobian needs.

    The rates are given by their time scales: ``θ = τ₀^(−c)``, so ``D = α exp(−(|τ|/τ₀)^c)``.

    Parameters
    ----------
    times : (n_frames,)
    starts, durations : (n_phones,)
    target, log_alpha, log_scale_ant, log_scale_car : (n_phones,) each occurrence's phone parameters
    exponent : float, c
    cutoff, delta : float
        As in :mod:`dam.model.dominance`; the cut-off is relative to each phone's α.
    first, lo_edge, hi_edge
        Stacked takes, as in :func:`dam.model.dominance.phone_extents`.
    jacobian : bool

    Returns
    -------
    F : (n_frames,)
    parts : when ``jacobian``: (pattern, weights, ∂l/∂log τ₀←, ∂l/∂log τ₀→, ∂l/∂log c) per entry,
        ``l = log D``
    """
    reach = (-log(cutoff)) ** (1.0 / exponent)                     # in time scales
    extents = dm.phone_extents(starts, durations, reach * np.exp(log_scale_ant) / durations,
                               radius_after=reach * np.exp(log_scale_car) / durations, first=first,
                               lo_edge=lo_edge, hi_edge=hi_edge)
    pattern = dm.frame_pattern(times, *extents)
    rows, cols = pattern.rows, pattern.cols
    tau = starts[cols] + 0.5 * durations[cols] - times[rows]
    before = tau >= 0                                             # t before the centre: anticipation
    log_ratio = np.log(np.maximum(np.abs(tau), 1e-300)) - np.where(before, log_scale_ant[cols], log_scale_car[cols])
    decay = np.exp(exponent * log_ratio)
    logD = log_alpha[cols] - decay
    logD[~dm.nearby(pattern, times, starts) & (decay > -log(cutoff))] = -np.inf
    w = dm.normalize(logD[None, :], pattern, delta)[0]
    F = np.add.reduceat(w * target[cols], pattern.indptr[:-1])
    if not jacobian:
        return F
    d_scale = exponent * decay
    return F, (pattern, w, np.where(before, d_scale, 0.0), np.where(before, 0.0, d_scale), -d_scale * log_ratio)


#: Iterations of each trust-region subproblem (lsmr). With 10 function evaluations, 5 fit the held-out
#: takes better than 30 did and 17x faster (default corpus, benchmarks/RESULTS.md): stopping early
#: regularizes the 4L + 1 parameters of each control.
_LSMR_ITER = 5


def _cm_fit_control(stack, c, x0, cutoff, bounds, max_nfev):
    """least_squares over [T, log α, log τ₀←, log τ₀→] per phone and log c, for one control;
    frames where ``c`` is NaN (gaps) are left out of the residual."""
    from scipy import sparse
    from scipy.optimize import least_squares

    L = len(stack.phones)
    labels = stack.labels
    seen = np.isfinite(c).astype(np.float64)
    c = np.where(seen > 0, c, 0.0)

    def run(x, jac):
        return cohen_massaro_curves(stack.times, stack.starts, stack.durations, x[:L][labels], x[L:2 * L][labels],
                                    x[2 * L:3 * L][labels], x[3 * L:4 * L][labels], float(np.exp(x[-1])),
                                    cutoff=cutoff, first=stack.first, lo_edge=stack.lo_edge, hi_edge=stack.hi_edge,
                                    jacobian=jac)

    def jac(x):
        F, (pattern, w, dl_ant, dl_car, dl_c) = run(x, True)
        rows, lab = pattern.rows, labels[pattern.cols]
        spread = w * (x[:L][lab] - F[rows])                          # ∂F/∂l_j = w_j (T_j − F)
        # five entries per (frame, phone) pair, kept in the pattern's frame-major order: CSR as is
        data = (np.column_stack([w, spread, spread * dl_ant, spread * dl_car, spread * dl_c])
                * seen[rows][:, None]).ravel()
        colidx = (lab[:, None] + np.array([0, L, 2 * L, 3 * L, 0])).ravel()
        colidx[4::5] = 4 * L
        return sparse.csr_matrix((data, colidx, pattern.indptr * 5), shape=(len(stack.times), 4 * L + 1))

    res = least_squares(lambda x: (run(x, False) - c) * seen, x0, jac=jac, bounds=bounds, method="trf",
                        tr_solver="lsmr",
                        tr_options={"maxiter": _LSMR_ITER}, x_scale="jac", max_nfev=max_nfev)
    return res.x, float(2 * res.cost)


class CohenMassaro(BaseEstimator):
    """Cohen & Massaro (1993) coarticulation: dominance-weighted constant targets per phone.

    Parameters
    ----------
    exponent : float
        Initial exponent ``c`` (fitted per control within ``exponent_bounds``).
    exponent_bounds : (float, float)
    scale_bounds : (float, float)
        Bounds of the rates' time scales ``τ₀ = θ^(−1/c)``, seconds.
    cutoff : float
        Dominance (relative to α) below which a phone is ignored at a frame.
    max_nfev : int
        Function evaluations per control for least_squares (early stopping: 10 fits held-out
        takes better than 100; benchmarks/RESULTS.md).

    Attributes
    ----------
    controls_, phones_ : tuple of str
    target_, log_alpha_ : (n_phones, n_controls) ``T`` and ``log α``
    log_theta_ant_, log_theta_car_ : (n_phones, n_controls) ``log θ←``, ``log θ→``
    exponent_ : (n_controls,) ``c``
    counts_ : (n_phones,) training occurrences
    fps_ : float
    training_error_ : (n_controls,) RMSE on the training frames
    """

    _parameter_constraints = {
        "exponent": [Interval(Real, 0, None, closed="neither")], "exponent_bounds": ["array-like"],
        "scale_bounds": ["array-like"], "cutoff": [Interval(Real, 0, 1, closed="neither")],
        "max_nfev": [Interval(Integral, 1, None, closed="left")],
    }

    def __init__(self, *, exponent=1.0, exponent_bounds=(0.8, 3.0), scale_bounds=(0.005, 0.3), cutoff=1e-6,
                 max_nfev=10):
        self.exponent, self.exponent_bounds, self.scale_bounds = exponent, exponent_bounds, scale_bounds
        self.cutoff, self.max_nfev = cutoff, max_nfev

    @one_blas_thread
    def fit(self, X, y, *, progress: bool = False) -> "CohenMassaro":
        """Train on takes: ``X`` their phone alignments, ``y`` their control curves (crossmap.Curves)."""
        from crossmap.progress import track

        check_params(self, DamError)
        alignments, curves = check_pairs(X, y)
        (lo_c, hi_c), (lo_s, hi_s) = self.exponent_bounds, self.scale_bounds
        if not 0 < lo_c <= self.exponent <= hi_c:
            raise DamError(f"exponent must lie in exponent_bounds {self.exponent_bounds}, got {self.exponent}")
        if not 0 < lo_s < hi_s:
            raise DamError(f"scale_bounds must be 0 < lo < hi seconds, got {self.scale_bounds}")
        stack = stack_takes(alignments, curves)
        phones = stack.phones
        mean, _, counts, mean_dur, _ = phone_stats(alignments, curves, phones)
        L, K = len(phones), stack.values.shape[1]
        # start: each phone's mean as its target, dominance falling to 1/e half a mean duration from the centre
        log_scale0 = np.log(np.clip(0.5 * mean_dur, lo_s, hi_s))
        lb = np.r_[np.full(L, -np.inf), np.full(L, -10.0), np.full(2 * L, np.log(lo_s)), np.log(lo_c)]
        ub = np.r_[np.full(L, np.inf), np.full(L, 10.0), np.full(2 * L, np.log(hi_s)), np.log(hi_c)]
        params, errors = [], []
        for k in track(range(K), desc="Cohen-Massaro", unit="control", enabled=progress):
            x0 = np.r_[mean[:, k], np.zeros(L), log_scale0, log_scale0, np.log(self.exponent)]
            x, sse = _cm_fit_control(stack, stack.values[:, k], np.clip(x0, lb, ub), self.cutoff, (lb, ub),
                                     self.max_nfev)
            params.append(x)
            errors.append(np.sqrt(sse / len(stack.times)))
        P = np.array(params)                                              # (K, 4L+1)
        learn_header(self, curves, phones, counts)
        self.exponent_ = np.exp(P[:, -1])
        self.target_, self.log_alpha_ = P[:, :L].T.copy(), P[:, L:2 * L].T.copy()
        self.log_theta_ant_ = -(P[:, 2 * L:3 * L] * self.exponent_[:, None]).T.copy()   # θ = τ₀^(−c)
        self.log_theta_car_ = -(P[:, 3 * L:4 * L] * self.exponent_[:, None]).T.copy()
        self.training_error_ = np.array(errors)
        return self

    def predict(self, alignment, fps: float | None = None, *, rig=None, ranges=None) -> Curves:
        """Curves for ``alignment`` at ``fps`` (default: training fps), clipped to ``rig``/``ranges`` if given;
        a rig's lips brought together over every bilabial (:mod:`dam.synthesis.contact`)."""
        req = predict_request(self, alignment, fps, rig=rig, ranges=ranges)
        idx, s, d = req.phones, req.alignment.starts, req.alignment.durations
        values = np.column_stack([
            cohen_massaro_curves(req.times, s, d, self.target_[idx, k], self.log_alpha_[idx, k],
                                 -self.log_theta_ant_[idx, k] / c, -self.log_theta_car_[idx, k] / c, c,
                                 cutoff=self.cutoff)
            for k, c in enumerate(self.exponent_)])
        return req.curves(values, self.controls_)


def _to_arrays(est: CohenMassaro):
    meta = {"controls": list(est.controls_), "phones": list(est.phones_), "fps": est.fps_}
    return meta, {"target": est.target_, "log_alpha": est.log_alpha_, "log_theta_ant": est.log_theta_ant_,
                  "log_theta_car": est.log_theta_car_, "exponent": est.exponent_, "counts": est.counts_,
                  "training_error": est.training_error_}


def _from_arrays(est: CohenMassaro, meta, a) -> CohenMassaro:
    est.controls_, est.phones_ = tuple(header(meta, "controls")), tuple(header(meta, "phones"))
    est.fps_ = float(header(meta, "fps"))
    L, K = len(est.phones_), len(est.controls_)
    for name in ("target", "log_alpha", "log_theta_ant", "log_theta_car"):
        check_array(a[name], (L, K), name)
        setattr(est, name + "_", np.asarray(a[name], dtype=np.float64))
    check_array(a["exponent"], (K,), "exponent")
    check_array(a["counts"], (L,), "counts")
    if (a["exponent"] <= 0).any():
        raise DamError("exponent must be positive")
    est.exponent_, est.counts_ = np.asarray(a["exponent"], dtype=np.float64), np.asarray(a["counts"], np.int64)
    est.training_error_ = np.asarray(a["training_error"], dtype=np.float64)
    return est


register_model("cohen_massaro", CohenMassaro, _to_arrays, _from_arrays)
