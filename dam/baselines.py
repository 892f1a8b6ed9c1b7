"""The paper's baselines, trained on the same data as the DAM and behind the same interface.

**Cohen–Massaro 1993** (:class:`CohenMassaro`): per phone ``p`` and control, a constant target
``T``, a magnitude ``α`` and anticipatory / carry-over rates ``θ←, θ→``, with one exponent ``c``
per control; around each phone centre ``τ = centre_j − t`` (seconds),
``D_j(t) = α exp(−θ← |τ|^c)`` for ``τ >= 0`` and ``α exp(−θ→ |τ|^c)`` after the centre, and
``F(t) = Σ_j D_j T_j / Σ_j D_j``. All parameters are fitted jointly per control by nonlinear
least squares (scipy.optimize.least_squares, trust-region reflective, analytic sparse Jacobian),
the rates through their time scales ``τ₀ = θ^(−1/c)`` (bounded in seconds, which keeps the fit
well scaled and each phone's reach finite); the model stores ``θ``. A frame sees the phones whose
dominance, relative to their own α, is above the cut-off, as in :mod:`dam.dominance`.

**MMM trajectory synthesis, Ezzat, Geiger & Poggio 2002** (:class:`MMM`): per phone and control a
Gaussian (mean μ, variance s²); the trajectory of a sequence minimises
``(y − μ)ᵀ Q (y − μ) + λ ‖W y‖²`` with ``Q = DᵀΣ⁻¹D`` (``D`` the duration weighting
``d̄ / d_j`` of each frame's phone, Σ the variances) and ``W`` the ``order``-th difference
operator in absolute time: a banded solve per control. The means are refined for resynthesis
error: the trajectory is linear in μ, so the minimiser that gradient descent on that error
approaches is computed exactly, by linear least squares. λ (per control) is chosen by grouped
K-fold cross-validation over all training takes: since ``y = Zμ``, each fold's error for each λ
follows from per-fold sums ``ZᵀZ``, ``Zᵀc`` (the variances, which shape ``Z``, from all takes).
"""

from __future__ import annotations

from math import comb, log

import numpy as np
from sklearn.base import BaseEstimator

from crossmap.curves import Curves

from . import dominance as dm
from .checks import as_alignment, check_pairs, frame_times, one_blas_thread, target_ranges, warn_unseen
from .errors import DamError
from .shrinkage import frame_phones as _frame_phones
from .synth import phone_indices

__all__ = ["CohenMassaro", "MMM", "cohen_massaro_curves", "mmm_curves"]


def _phone_stats(curves, alignments, phones):
    """Per trained phone: mean and variance of every control over its frames, occurrence count and mean duration."""
    index = {p: i for i, p in enumerate(phones)}
    K = curves[0].n_controls
    s1 = np.zeros((len(phones), K))
    s2 = np.zeros((len(phones), K))
    counts = np.zeros(len(phones), dtype=np.int64)
    dur = np.zeros(len(phones))
    n = np.zeros((len(phones), K))
    for c, a in zip(curves, alignments):
        lab = np.array([index[p] for p in a.labels])
        own = lab[_frame_phones(c.times, a.starts)]
        seen = np.isfinite(c.values)                   # NaN gaps do not count
        v = np.where(seen, c.values, 0.0)
        np.add.at(n, own, seen.astype(np.float64))
        np.add.at(s1, own, v)
        np.add.at(s2, own, v ** 2)
        np.add.at(counts, lab, 1)
        np.add.at(dur, lab, a.durations)
    # a phone too short to hold a frame takes the global statistics
    total = np.maximum(n.sum(0), 1.0)
    glob_mean = s1.sum(0) / total
    glob_var = s2.sum(0) / total - glob_mean ** 2
    safe = np.maximum(n, 1)
    mean = np.where(n > 0, s1 / safe, glob_mean)
    var = np.where(n > 1, s2 / safe - (s1 / safe) ** 2, glob_var)
    return mean, np.maximum(var, 0.0), counts, dur / np.maximum(counts, 1), np.maximum(glob_var, 0.0)


def _training_phones(alignments) -> tuple[str, ...]:
    return tuple(sorted({p for a in alignments for p in a.labels}))


def _predict_setup(est, alignment, fps, rig, ranges):
    from .model import check_fitted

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
        As in :mod:`dam.dominance`; the cut-off is relative to each phone's α.
    first, lo_edge, hi_edge
        Stacked takes, as in :func:`dam.dominance.phone_extents`.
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

    def __init__(self, *, exponent=1.0, exponent_bounds=(0.8, 3.0), scale_bounds=(0.005, 0.3), cutoff=1e-6,
                 max_nfev=10):
        self.exponent, self.exponent_bounds, self.scale_bounds = exponent, exponent_bounds, scale_bounds
        self.cutoff, self.max_nfev = cutoff, max_nfev

    @one_blas_thread
    def fit(self, curves_list, alignments, *, progress: bool = False) -> "CohenMassaro":
        from crossmap.progress import track

        from .train import stack_takes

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
        from .model import header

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
    cv_folds : int
        λ is chosen by grouped K-fold cross-validation over all training takes, this many folds.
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
    validation_error_ : (n_lambdas, n_controls) cross-validated RMSE of each candidate λ
    """

    def __init__(self, *, order=2, lambdas=None, cv_folds=5, refine=True, var_floor=1e-3, random_state=0):
        self.order, self.lambdas, self.cv_folds, self.refine = order, lambdas, cv_folds, refine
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

    def _statistics(self, curves, alignments, index, mean0, var, lam, mean_dur, folds, n_folds: int):
        """The trajectory is ``y = Z μ`` (:func:`mmm_curves`' ``rhs_columns``): per fold of takes and
        control, ``ZᵀZ (L, L)``, ``Zᵀc (L,)`` and ``c·c`` over the observed frames, for λ (K,)."""
        L, K = mean0.shape
        G, b, cc = np.zeros((n_folds, K, L, L)), np.zeros((n_folds, K, L)), np.zeros((n_folds, K))
        for c, a, f in zip(curves, alignments, folds):
            ph, dur = self._frames(c, a, index)
            for k in range(K):
                Z = mmm_curves(ph, dur, mean0[:, k], var[:, k], lam[k], order=self.order, fps=c.fps,
                               mean_duration=mean_dur, rhs_columns=True)
                seen = np.isfinite(c.values[:, k])
                Z, y = Z[seen], c.values[seen, k]
                G[f, k] += Z.T @ Z
                b[f, k] += Z.T @ y
                cc[f, k] += y @ y
        return G, b, cc

    @staticmethod
    def _refined(G, b, mean0):
        """Means minimising the resynthesis error ``‖Zμ − c‖²`` of one control, from its ``ZᵀZ`` and
        ``Zᵀc``; a weak pull to the plain means ``mean0`` keeps phones that barely influence any frame determined."""
        L = len(mean0)
        ridge = 1e-6 * max(np.trace(G) / L, 1e-12)
        return np.linalg.solve(G + ridge * np.eye(L), b + ridge * mean0)

    def _synth(self, fps, ph, dur, mean, var, lam, mean_dur):
        return np.column_stack([mmm_curves(ph, dur, mean[:, k], var[:, k], lam[k], order=self.order, fps=fps,
                                           mean_duration=mean_dur) for k in range(mean.shape[1])])

    @one_blas_thread
    def fit(self, curves_list, alignments, *, progress: bool = False) -> "MMM":
        from crossmap.progress import track

        from .selection import take_folds

        curves, alignments = check_pairs(curves_list, alignments)
        if int(self.order) != self.order or self.order < 1:
            raise DamError(f"order must be a positive integer, got {self.order!r}")
        if int(self.cv_folds) != self.cv_folds or self.cv_folds < 2:
            raise DamError(f"cv_folds must be an integer >= 2, got {self.cv_folds!r}")
        grid = self._grid()
        phones = _training_phones(alignments)
        index = {p: i for i, p in enumerate(phones)}
        n, K = len(curves), curves[0].n_controls
        # grouped K-fold over all training takes (one take alone: its error is its training error)
        n_folds = min(int(self.cv_folds), n)
        folds = take_folds(n, n_folds, self.random_state) if n > 1 else np.zeros(1, dtype=np.int64)
        n_folds = max(n_folds, 1)

        def stats(idx):
            mean, var, counts, _, gvar = _phone_stats([curves[i] for i in idx], [alignments[i] for i in idx], phones)
            return mean, np.maximum(var, self.var_floor * gvar + 1e-12), counts

        mean_dur = float(np.concatenate([a.durations for a in alignments]).mean())
        mean0, var, counts = stats(np.arange(n))
        fold_means = [stats(np.flatnonzero(folds != f))[0] if n_folds > 1 else mean0 for f in range(n_folds)]
        sse = np.zeros((len(grid), K))
        for g, lam in enumerate(track(grid, desc="MMM lambda", unit="lambda", enabled=progress)):
            G, b, cc = self._statistics(curves, alignments, index, mean0, var, np.full(K, lam), mean_dur, folds,
                                        n_folds)
            for f in range(n_folds):
                rest = slice(None) if n_folds == 1 else np.arange(n_folds) != f
                for k in range(K):
                    m = (self._refined(G[rest, k].sum(0), b[rest, k].sum(0), fold_means[f][:, k]) if self.refine
                         else fold_means[f][:, k])
                    sse[g, k] += m @ G[f, k] @ m - 2 * b[f, k] @ m + cc[f, k]
        n_seen = np.maximum(sum(np.isfinite(c.values).sum(axis=0) for c in curves), 1)
        errors = np.sqrt(np.maximum(sse, 0.0) / n_seen)
        lam = grid[np.argmin(errors, axis=0)]
        mean = mean0.copy()
        if self.refine:
            G, b, _ = self._statistics(curves, alignments, index, mean0, var, lam, mean_dur, np.zeros(n, np.int64), 1)
            mean = np.column_stack([self._refined(G[0, k], b[0, k], mean0[:, k]) for k in range(K)])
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
        from .model import header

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


# dam.model registers every lip-sync estimator's model file; importing it here makes
# `from dam.baselines import MMM` enough to save one.
from . import model as _model  # noqa: E402,F401
