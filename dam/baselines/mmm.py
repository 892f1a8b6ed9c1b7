"""The paper's second baseline, trained on the same data as the DAM and behind the same interface.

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

from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils._param_validation import Interval

from crossmap.core.curves import Curves
from crossmap.maths.smoothing import difference_gram
from crossmap.validation import check_params

from dam.baselines.common import check_array, learn_header, phone_stats, predict_request, training_phones
from dam.checks import check_pairs, frame_phones, one_blas_thread
from dam.errors import DamError
from dam.model.file import header, register_model

__all__ = ["MMM", "mmm_curves"]


def _mmm_bands(q, lam: float, order: int, fps: float) -> np.ndarray:
    """Upper banded form (for solveh_banded) of ``diag(q) + λ WᵀW``, ``W`` the order-th difference × fps^order."""
    n = len(q)
    G = lam * fps ** (2 * order) * difference_gram(n, order)
    bands = np.zeros((order + 1, n))
    for b in range(order + 1):
        bands[order - b, b:] = G[b, :n - b]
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
        Which takes form each fold.

    Attributes
    ----------
    controls_, phones_ : tuple of str
    mean_, var_ : (n_phones, n_controls)
    lambda_ : (n_controls,) chosen λ
    mean_duration_, fps_ : float
    counts_ : (n_phones,)
    validation_error_ : (n_lambdas, n_controls) cross-validated RMSE of each candidate λ
    """

    _parameter_constraints = {
        "order": [Interval(Integral, 1, None, closed="left")], "lambdas": ["array-like", None],
        "cv_folds": [Interval(Integral, 2, None, closed="left")], "refine": ["boolean"],
        "var_floor": [Interval(Real, 0, None, closed="left")], "random_state": [Interval(Integral, 0, None, closed="left")],
    }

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
        own = frame_phones(c.times, a.starts)
        return lab[own], a.durations[own]

    def _statistics(self, alignments, curves, index, mean0, var, lam, mean_dur, folds, n_folds: int):
        """The trajectory is ``y = Z μ`` (:func:`mmm_curves`' ``rhs_columns``): per fold of takes and
        control, ``ZᵀZ (L, L)``, ``Zᵀc (L,)`` and ``c·c`` over the observed frames, for λ (K,)."""
        L, K = mean0.shape
        G, b, cc = np.zeros((n_folds, K, L, L)), np.zeros((n_folds, K, L)), np.zeros((n_folds, K))
        for a, c, f in zip(alignments, curves, folds):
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
    def fit(self, X, y, *, progress: bool = False) -> "MMM":
        """Train on takes: ``X`` their phone alignments, ``y`` their control curves (crossmap.Curves)."""
        from crossmap.progress import track

        from dam.model.selection import take_folds

        check_params(self, DamError)
        alignments, curves = check_pairs(X, y)
        grid = self._grid()
        phones = training_phones(alignments)
        index = {p: i for i, p in enumerate(phones)}
        n, K = len(curves), curves[0].n_controls
        # grouped K-fold over all training takes (one take alone: its error is its training error)
        n_folds = min(int(self.cv_folds), n)
        folds = take_folds(n, n_folds, self.random_state) if n > 1 else np.zeros(1, dtype=np.int64)
        n_folds = max(n_folds, 1)

        def stats(idx):
            mean, var, counts, _, gvar = phone_stats([alignments[i] for i in idx], [curves[i] for i in idx], phones)
            return mean, np.maximum(var, self.var_floor * gvar + 1e-12), counts

        mean_dur = float(np.concatenate([a.durations for a in alignments]).mean())
        mean0, var, counts = stats(np.arange(n))
        fold_means = [stats(np.flatnonzero(folds != f))[0] if n_folds > 1 else mean0 for f in range(n_folds)]
        sse = np.zeros((len(grid), K))
        for g, lam in enumerate(track(grid, desc="MMM lambda", unit="lambda", enabled=progress)):
            G, b, cc = self._statistics(alignments, curves, index, mean0, var, np.full(K, lam), mean_dur, folds,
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
            G, b, _ = self._statistics(alignments, curves, index, mean0, var, lam, mean_dur, np.zeros(n, np.int64), 1)
            mean = np.column_stack([self._refined(G[0, k], b[0, k], mean0[:, k]) for k in range(K)])
        learn_header(self, curves, phones, counts)
        self.mean_, self.var_, self.lambda_, self.mean_duration_ = mean, var, lam, mean_dur
        self.validation_error_ = errors
        return self

    def predict(self, alignment, fps: float | None = None, *, rig=None, ranges=None) -> Curves:
        """Curves for ``alignment`` at ``fps`` (default: training fps), clipped to ``rig``/``ranges`` if given;
        a rig's lips brought together over every bilabial (:mod:`dam.synthesis.contact`)."""
        req = predict_request(self, alignment, fps, rig=rig, ranges=ranges)
        own = frame_phones(req.times, req.alignment.starts)
        values = self._synth(req.fps, req.phones[own], req.alignment.durations[own], self.mean_, self.var_,
                             self.lambda_, self.mean_duration_)
        return req.curves(values, self.controls_)


def _to_arrays(est: MMM):
    meta = {"controls": list(est.controls_), "phones": list(est.phones_), "fps": est.fps_,
            "mean_duration": est.mean_duration_}
    return meta, {"mean": est.mean_, "var": est.var_, "lambda": est.lambda_, "counts": est.counts_,
                  "validation_error": est.validation_error_}


def _from_arrays(est: MMM, meta, a) -> MMM:
    est.controls_, est.phones_ = tuple(header(meta, "controls")), tuple(header(meta, "phones"))
    est.fps_, est.mean_duration_ = float(header(meta, "fps")), float(header(meta, "mean_duration"))
    L, K = len(est.phones_), len(est.controls_)
    check_array(a["mean"], (L, K), "mean")
    check_array(a["var"], (L, K), "var")
    check_array(a["lambda"], (K,), "lambda")
    check_array(a["counts"], (L,), "counts")
    if (a["var"] <= 0).any() or (a["lambda"] <= 0).any():
        raise DamError("var and lambda must be positive")
    est.mean_, est.var_ = np.asarray(a["mean"], np.float64), np.asarray(a["var"], np.float64)
    est.lambda_, est.counts_ = np.asarray(a["lambda"], np.float64), np.asarray(a["counts"], np.int64)
    est.validation_error_ = np.asarray(a["validation_error"], np.float64)
    return est


register_model("mmm", MMM, _to_arrays, _from_arrays)
