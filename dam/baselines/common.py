"""The paper's baselines, trained on the same data as the DAM and behind the same interface.

**Cohen–Massaro 1993** (:class:`CohenMassaro`): per phone ``p`` and control, a constant target
``T``, a magnitude ``α`` and anticipatory / carry-over rates ``θ←, θ→``, with one exponent ``c``
per control; around each phone centre ``τ = centre_j − t`` (seconds),
``D_j(t) = α exp(−θ← |τ|^c)`` for ``τ >= 0`` and ``α exp(−θ→ |τ|^c)`` after the centre, and
``F(t) = Σ_j D_j T_j / Σ_j D_j``. All parameters are fitted jointly per control by nonlinear
least squares (scipy.optimize.least_squares, trust-region reflective, analytic sparse Jacobian),
the rates through their time scales ``τ₀ = θ^(−1/c)`` (bounded in seconds, which keeps the fit
well scaled and each phone's reach finite); the model stores ``θ``. A frame sees the phones whose
dominance, relative to their own α, is above the cut-off, as in :mod:`dam.model.dominance`.

**MMM trajectory synthesis, Ezzat, Geiger & Poggio 2002** (:class:`MMM`): per phone and control a
Gaussian (mean μ, variance s²); the trajectory of a sequence minimises
``(y − μ)ᵀ Q (y − μ) + λ ‖W y‖²`` with ``Q = DᵀΣ⁻¹D`` (``D`` the duration weighting
``d̄ / d_j`` of each frame's phone, Σ the variances) and ``W`` the ``order``-th difference
operator in absolute time: a banded solve per control. λ (per control) is chosen on a
validation split of the training takes. The means are then refined for resynthesis error: the
trajectory is linear in μ, so the minimiser that gradient descent on that error approaches is
computed exactly, by linear least squares.
"""

from __future__ import annotations

from math import comb, log

import numpy as np
from sklearn.base import BaseEstimator

from crossmap.core.curves import Curves

from dam.model import dominance as dm
from dam.checks import as_alignment, check_pairs, frame_times, one_blas_thread, target_ranges, warn_unseen
from dam.errors import DamError
from dam.synthesis.synth import phone_indices

__all__ = ["CohenMassaro", "MMM", "cohen_massaro_curves", "mmm_curves"]


def _frame_phones(times, starts) -> np.ndarray:
    """(n_frames,) index of the phone each frame lies in (the first / last phone beyond the ends)."""
    return np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(starts) - 1)


def _phone_stats(curves, alignments, phones):
    """Per trained phone: mean and variance of every control over its frames, occurrence count and mean duration."""
    index = {p: i for i, p in enumerate(phones)}
    K = curves[0].n_controls
    n = np.zeros(len(phones))
    s1 = np.zeros((len(phones), K))
    s2 = np.zeros((len(phones), K))
    counts = np.zeros(len(phones), dtype=np.int64)
    dur = np.zeros(len(phones))
    for c, a in zip(curves, alignments):
        lab = np.array([index[p] for p in a.labels])
        own = lab[_frame_phones(c.times, a.starts)]
        np.add.at(n, own, 1.0)
        np.add.at(s1, own, c.values)
        np.add.at(s2, own, c.values ** 2)
        np.add.at(counts, lab, 1)
        np.add.at(dur, lab, a.durations)
    # a phone too short to hold a frame takes the global statistics
    glob_mean = s1.sum(0) / n.sum()
    glob_var = s2.sum(0) / n.sum() - glob_mean ** 2
    safe = np.maximum(n, 1)[:, None]
    mean = np.where(n[:, None] > 0, s1 / safe, glob_mean)
    var = np.where(n[:, None] > 1, s2 / safe - (s1 / safe) ** 2, glob_var)
    return mean, np.maximum(var, 0.0), counts, dur / np.maximum(counts, 1), np.maximum(glob_var, 0.0)


def _training_phones(alignments) -> tuple[str, ...]:
    return tuple(sorted({p for a in alignments for p in a.labels}))


def _predict_setup(est, alignment, fps, rig, ranges):
    from dam.model.dam import check_fitted

    check_fitted(est, "controls_")
    alignment = as_alignment(alignment)
    fps = est.fps_ if fps is None else fps
    times = frame_times(alignment, fps)
    bounds = target_ranges(est.controls_, rig, ranges)
    idx, unseen = phone_indices(est.phones_, est.counts_, alignment.labels)
    warn_unseen(unseen)
    return alignment, times, bounds, idx, fps


def _finish(values, est, fps, bounds) -> Curves:
    if bounds is not None:
        np.clip(values, bounds[:, 0], bounds[:, 1], out=values)
    return Curves(values, est.controls_, fps)


# ---------------------------------------------------------------------------------------------
# Cohen–Massaro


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


def _cm_fit_control(stack, c, x0, cutoff, bounds, max_nfev):
    """least_squares over [T, log α, log τ₀←, log τ₀→] per phone and log c, for one control."""
    from scipy import sparse
    from scipy.optimize import least_squares

    L = len(stack.phones)
    labels = stack.labels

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
        data = np.column_stack([w, spread, spread * dl_ant, spread * dl_car, spread * dl_c]).ravel()
        colidx = (lab[:, None] + np.array([0, L, 2 * L, 3 * L, 0])).ravel()
        colidx[4::5] = 4 * L
        return sparse.csr_matrix((data, colidx, pattern.indptr * 5), shape=(len(stack.times), 4 * L + 1))

    res = least_squares(lambda x: run(x, False) - c, x0, jac=jac, bounds=bounds, method="trf", tr_solver="lsmr",
                        tr_options={"maxiter": 30}, x_scale="jac", max_nfev=max_nfev)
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
        Function evaluations per control for least_squares.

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

    def __init__(self, *, exponent=1.0, exponent_bounds=(0.8, 3.0), scale_bounds=(0.005, 0.3), cutoff=1e-6,
                 max_nfev=100):
        self.exponent, self.exponent_bounds, self.scale_bounds = exponent, exponent_bounds, scale_bounds
        self.cutoff, self.max_nfev = cutoff, max_nfev

    @one_blas_thread
    def fit(self, curves_list, alignments, *, progress: bool = False) -> "CohenMassaro":
        from crossmap.progress import track

        from dam.model.train import stack_takes

        curves, alignments = check_pairs(curves_list, alignments)
        (lo_c, hi_c), (lo_s, hi_s) = self.exponent_bounds, self.scale_bounds
        if not 0 < lo_c <= self.exponent <= hi_c:
            raise DamError(f"exponent must lie in exponent_bounds {self.exponent_bounds}, got {self.exponent}")
        if not 0 < lo_s < hi_s:
            raise DamError(f"scale_bounds must be 0 < lo < hi seconds, got {self.scale_bounds}")
        stack = stack_takes(curves, alignments)
        phones = stack.phones
        mean, _, counts, mean_dur, _ = _phone_stats(curves, alignments, phones)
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
        self.controls_, self.phones_, self.counts_, self.fps_ = tuple(curves[0].names), phones, counts, curves[0].fps
        self.exponent_ = np.exp(P[:, -1])
        self.target_, self.log_alpha_ = P[:, :L].T.copy(), P[:, L:2 * L].T.copy()
        self.log_theta_ant_ = -(P[:, 2 * L:3 * L] * self.exponent_[:, None]).T.copy()   # θ = τ₀^(−c)
        self.log_theta_car_ = -(P[:, 3 * L:4 * L] * self.exponent_[:, None]).T.copy()
        self.training_error_ = np.array(errors)
        return self

    def predict(self, alignment, fps: float | None = None, *, rig=None, ranges=None) -> Curves:
        """Curves for ``alignment`` at ``fps`` (default: training fps), clipped to ``rig``/``ranges`` if given."""
        alignment, times, bounds, idx, fps = _predict_setup(self, alignment, fps, rig, ranges)
        s, d = alignment.starts, alignment.durations
        values = np.column_stack([
            cohen_massaro_curves(times, s, d, self.target_[idx, k], self.log_alpha_[idx, k],
                                 -self.log_theta_ant_[idx, k] / c, -self.log_theta_car_[idx, k] / c, c,
                                 cutoff=self.cutoff)
            for k, c in enumerate(self.exponent_)])
        return _finish(values, self, fps, bounds)

    def _to_arrays(self):
        meta = {"controls": list(self.controls_), "phones": list(self.phones_), "fps": self.fps_}
        return meta, {"target": self.target_, "log_alpha": self.log_alpha_, "log_theta_ant": self.log_theta_ant_,
                      "log_theta_car": self.log_theta_car_, "exponent": self.exponent_, "counts": self.counts_,
                      "training_error": self.training_error_}

    @classmethod
    def _from_arrays(cls, params, meta, a) -> "CohenMassaro":
        from dam.model.dam import header

        est = cls(**params)
        est.controls_, est.phones_ = tuple(header(meta, "controls")), tuple(header(meta, "phones"))
        est.fps_ = float(header(meta, "fps"))
        L, K = len(est.phones_), len(est.controls_)
        for name in ("target", "log_alpha", "log_theta_ant", "log_theta_car"):
            _check_array(a[name], (L, K), name)
            setattr(est, name + "_", np.asarray(a[name], dtype=np.float64))
        _check_array(a["exponent"], (K,), "exponent")
        _check_array(a["counts"], (L,), "counts")
        if (a["exponent"] <= 0).any():
            raise DamError("exponent must be positive")
        est.exponent_, est.counts_ = np.asarray(a["exponent"], dtype=np.float64), np.asarray(a["counts"], np.int64)
        est.training_error_ = np.asarray(a["training_error"], dtype=np.float64)
        return est


def _check_array(a, shape, name) -> None:
    if a.shape != shape or not np.isfinite(a).all():
        raise DamError(f"{name} must be finite with shape {shape}, got {a.shape}")


# ---------------------------------------------------------------------------------------------
# MMM trajectory synthesis


def _mmm_bands(q, lam: float, order: int, fps: float) -> np.ndarray:
    """Upper banded form (for solveh_banded) of ``diag(q) + λ WᵀW``, ``W`` the order-th difference × fps^order."""
    from scipy import sparse

    n = len(q)
    w = np.array([(-1.0) ** (order - i) * comb(order, i) for i in range(order + 1)]) * fps ** order
    bands = np.zeros((order + 1, n))
    if n > order:
        W = sparse.diags(list(w), list(range(order + 1)), shape=(n - order, n))
        WtW = (W.T @ W).todia()
        for b in range(order + 1):
            bands[order - b, b:] = lam * WtW.diagonal(b)
    bands[order] += q
    return bands


def mmm_curves(phone_of_frame, durations_of_frame, mean, var, lam, *, order: int = 2, fps: float,
               mean_duration: float, rhs_columns: bool = False):
    """MMM trajectory of one control over one sequence.

    Parameters
    ----------
    phone_of_frame : (n_frames,) int, each frame's phone (row of ``mean``/``var``)
    durations_of_frame : (n_frames,) d_j of each frame's phone occurrence
    mean, var : (n_phones,) this control's Gaussians
    lam : float, λ
    order : int, order of the difference operator W
    fps : float
    mean_duration : float, d̄ in the duration weighting d̄ / d_j
    rhs_columns : bool
        Return instead ``(n_frames, n_phones)``: the trajectory's linear map from the means.

    Returns
    -------
    (n_frames,) trajectory, or the map described above
    """
    from scipy.linalg import solveh_banded

    q = (mean_duration / durations_of_frame) / var[phone_of_frame]
    bands = _mmm_bands(q, lam, order, fps)
    if rhs_columns:
        rhs = np.zeros((len(q), len(mean)))
        rhs[np.arange(len(q)), phone_of_frame] = q
        return solveh_banded(bands, rhs, check_finite=False)
    return solveh_banded(bands, q * mean[phone_of_frame], check_finite=False)


class MMM(BaseEstimator):
    """Trajectory synthesis of Ezzat, Geiger & Poggio (2002): per-phone Gaussians, regularized.

    Parameters
    ----------
    order : int
        Order of the difference operator W (2: penalise acceleration).
    lambdas : sequence of float, optional
        Candidate λ (in s^(2·order)); default a log grid.
    validation : float
        Fraction of the training takes held out to choose λ.
    refine : bool
        Refine the means for resynthesis error (exactly; see the module docstring).
    var_floor : float
        Variance floor relative to each control's variance.
    random_state : int
        Which takes are held out.

    Attributes
    ----------
    controls_, phones_ : tuple of str
    mean_, var_ : (n_phones, n_controls)
    lambda_ : (n_controls,) chosen λ
    mean_duration_, fps_ : float
    counts_ : (n_phones,)
    validation_error_ : (n_lambdas, n_controls) RMSE on the held-out takes
    """

    def __init__(self, *, order=2, lambdas=None, validation=0.2, refine=True, var_floor=1e-3, random_state=0):
        self.order, self.lambdas, self.validation, self.refine = order, lambdas, validation, refine
        self.var_floor, self.random_state = var_floor, random_state

    def _grid(self):
        grid = np.logspace(-12, 0, 25) * (0.1 ** (2 * self.order - 4)) if self.lambdas is None else self.lambdas
        grid = np.asarray(grid, dtype=np.float64)
        if grid.ndim != 1 or not len(grid) or not (np.isfinite(grid).all() and (grid > 0).all()):
            raise DamError(f"lambdas must be positive numbers, got {self.lambdas!r}")
        return grid

    def _frames(self, c, a, index):
        lab = np.array([index[p] for p in a.labels])
        own = _frame_phones(c.times, a.starts)
        return lab[own], a.durations[own]

    def _fit_means(self, curves, alignments, index, mean0, var, lam, mean_dur):
        """Means minimising the resynthesis error over the takes, per control, for the given λ (K,)."""
        L, K = mean0.shape
        mean = mean0.copy()
        for k in range(K):
            G = np.zeros((L, L))
            b = np.zeros(L)
            for c, a in zip(curves, alignments):
                ph, dur = self._frames(c, a, index)
                Z = mmm_curves(ph, dur, mean0[:, k], var[:, k], lam[k], order=self.order, fps=c.fps,
                               mean_duration=mean_dur, rhs_columns=True)
                G += Z.T @ Z
                b += Z.T @ c.values[:, k]
            # a weak pull to the plain means keeps phones that barely influence any frame determined
            ridge = 1e-6 * max(np.trace(G) / L, 1e-12)
            mean[:, k] = np.linalg.solve(G + ridge * np.eye(L), b + ridge * mean0[:, k])
        return mean

    def _synth(self, fps, ph, dur, mean, var, lam, mean_dur):
        return np.column_stack([mmm_curves(ph, dur, mean[:, k], var[:, k], lam[k], order=self.order, fps=fps,
                                           mean_duration=mean_dur) for k in range(mean.shape[1])])

    @one_blas_thread
    def fit(self, curves_list, alignments, *, progress: bool = False) -> "MMM":
        from crossmap.progress import track

        curves, alignments = check_pairs(curves_list, alignments)
        if int(self.order) != self.order or self.order < 1:
            raise DamError(f"order must be a positive integer, got {self.order!r}")
        if not 0 < self.validation < 1:
            raise DamError(f"validation must be a fraction in (0, 1), got {self.validation!r}")
        grid = self._grid()
        phones = _training_phones(alignments)
        index = {p: i for i, p in enumerate(phones)}
        n = len(curves)
        held = np.zeros(n, bool)
        if n >= 2:
            order = np.random.default_rng(self.random_state).permutation(n)
            held[order[:max(1, int(round(self.validation * n)))]] = True
        fit_idx, val_idx = np.flatnonzero(~held), np.flatnonzero(held)
        if len(val_idx) == 0:
            val_idx = fit_idx
        K = curves[0].n_controls

        def stats(idx):
            mean, var, counts, _, gvar = _phone_stats([curves[i] for i in idx], [alignments[i] for i in idx], phones)
            var = np.maximum(var, self.var_floor * gvar + 1e-12)
            return mean, var, counts

        all_d = np.concatenate([a.durations for a in alignments])
        mean_dur = float(all_d.mean())
        mean_f, var_f, _ = stats(fit_idx)
        errors = np.zeros((len(grid), K))
        for g, lam in enumerate(track(grid, desc="MMM lambda", unit="lambda", enabled=progress)):
            lamk = np.full(K, lam)
            mean = (self._fit_means([curves[i] for i in fit_idx], [alignments[i] for i in fit_idx], index, mean_f,
                                    var_f, lamk, mean_dur) if self.refine else mean_f)
            sse, count = np.zeros(K), 0
            for i in val_idx:
                ph, dur = self._frames(curves[i], alignments[i], index)
                y = self._synth(curves[i].fps, ph, dur, mean, var_f, lamk, mean_dur)
                sse += ((y - curves[i].values) ** 2).sum(axis=0)
                count += len(y)
            errors[g] = np.sqrt(sse / count)
        lam = grid[np.argmin(errors, axis=0)]
        mean0, var, counts = stats(np.arange(n))
        mean = self._fit_means(curves, alignments, index, mean0, var, lam, mean_dur) if self.refine else mean0
        self.controls_, self.phones_, self.counts_, self.fps_ = tuple(curves[0].names), phones, counts, curves[0].fps
        self.mean_, self.var_, self.lambda_, self.mean_duration_ = mean, var, lam, mean_dur
        self.validation_error_ = errors
        return self

    def predict(self, alignment, fps: float | None = None, *, rig=None, ranges=None) -> Curves:
        """Curves for ``alignment`` at ``fps`` (default: training fps), clipped to ``rig``/``ranges`` if given."""
        alignment, times, bounds, idx, fps = _predict_setup(self, alignment, fps, rig, ranges)
        own = _frame_phones(times, alignment.starts)
        values = self._synth(fps, idx[own], alignment.durations[own], self.mean_, self.var_, self.lambda_,
                             self.mean_duration_)
        return _finish(values, self, fps, bounds)

    def _to_arrays(self):
        meta = {"controls": list(self.controls_), "phones": list(self.phones_), "fps": self.fps_,
                "mean_duration": self.mean_duration_}
        return meta, {"mean": self.mean_, "var": self.var_, "lambda": self.lambda_, "counts": self.counts_,
                      "validation_error": self.validation_error_}

    @classmethod
    def _from_arrays(cls, params, meta, a) -> "MMM":
        from dam.model.dam import header

        est = cls(**params)
        est.controls_, est.phones_ = tuple(header(meta, "controls")), tuple(header(meta, "phones"))
        est.fps_, est.mean_duration_ = float(header(meta, "fps")), float(header(meta, "mean_duration"))
        L, K = len(est.phones_), len(est.controls_)
        _check_array(a["mean"], (L, K), "mean")
        _check_array(a["var"], (L, K), "var")
        _check_array(a["lambda"], (K,), "lambda")
        _check_array(a["counts"], (L,), "counts")
        if (a["var"] <= 0).any() or (a["lambda"] <= 0).any():
            raise DamError("var and lambda must be positive")
        est.mean_, est.var_ = np.asarray(a["mean"], np.float64), np.asarray(a["var"], np.float64)
        est.lambda_, est.counts_ = np.asarray(a["lambda"], np.float64), np.asarray(a["counts"], np.int64)
        est.validation_error_ = np.asarray(a["validation_error"], np.float64)
        return est


# dam.model.dam registers every lip-sync estimator's model file; importing it here makes
# `from dam.baselines.common import MMM` enough to save one.
from dam.model import dam as _model  # noqa: E402,F401
