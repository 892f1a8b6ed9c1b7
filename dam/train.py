"""Training Dominated Animeme Models: EM over animeme coefficients and dominance widths, then modes.

Pinned by DESIGN.md section 4:

- **E-step**: with σ and the modes fixed, the normalized dominances are constants, so all
  animeme coefficients of one control enter linearly: one least-squares problem over every
  training frame, solved by the normal equations ``(XᵀX + ρI) a = Xᵀc``.
- **M-step**: with ``a`` fixed, a Gauss–Newton step on ``log σ`` (analytic Jacobian,
  :func:`dam.dominance.sigma_jacobian`), halved until the residual decreases (never increases).
- E and M alternate until the relative decrease of the residual is below ``tol`` (1e-4).
  Controls are independent given the modes, so each control is its own EM.

:func:`fit_dam` first fits one DAM per phone; a control whose curve nearly copies an earlier one
(left/right pairs) starts from that one's widths. Where ``max_modes > 1`` it then finds modes
(:mod:`dam.modes`) and runs hard EM: short EM runs (``round_iter`` iterations) between
reassignments, and a full EM once fewer than ``reassign_tol`` of the occurrences change mode (or
after ``max_rounds``). The context statistics of the final assignment give the search its ``E_c``.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np

from crossmap.progress import track

from . import dominance as dm
from .checks import check_pairs
from .errors import DamError
from .modes import (CLASSES, context_costs, initial_modes, merge_weak_modes, mode_scores, occurrence_features,
                    renumber, units_of)
from .phones import SIL, VISEME_CLASS
from .selection import SHRINK_START, choose_by_refits, choose_shrinkage
from .shrinkage import frame_phones, frame_weights, prior_means, unit_penalty

__all__ = ["DEFAULTS", "fit_dam", "stack_takes", "normal_equations", "solve_normal", "estep"]

_CLASS_INDEX = {c: i for i, c in enumerate(CLASSES)}

#: Training settings and their defaults. DESIGN.md section 4's numbers are its starting points; four
#: differ, each measured on the virtual actor at 25 fps with 30 ms boundary error (benchmarks/RESULTS.md):
#: one mode (modes drawn independently of the context cannot be predicted; with max_modes > 1 the
#: refitted cross-validation keeps them only where they lower the held-out error), the animeme on its
#: own phone only (clamp 0), exponent 1 (heavier tails, like the ones Cohen-Massaro fits), and a cut-off
#: of 1e-3 that keeps those tails' reach, hence synthesis's cost, at exponent 2's. ``None`` for the
#: shrinkage strengths and the prior on σ means: chosen by cross-validation over the takes.
DEFAULTS = dict(degree=3, max_modes=1, min_occurrences=10, eps=dm.EPS, delta=dm.DELTA, centre=dm.CENTRE,
                exponent=1.0, clamp=0.0, cutoff=1e-3, w_c=1000.0, w_s=1.0, rho=1e-6,
                sigma_init=0.5, sigma_min=0.05, sigma_max=3.0, tol=1e-4, max_iter=30, max_rounds=8, round_iter=3,
                reassign_tol=0.025, smoothing=1.0, backoff=2.0, n_samples=5, random_state=0,
                shrink_level=None, shrink_shape=None, kappa=2.0, sigma_prior=None, silence_weight=1.0,
                cv_folds=5)



@dataclass
class _Stack:
    """All training takes on one time line (:func:`stack_takes`)."""

    times: np.ndarray       # (n_frames,)
    values: np.ndarray      # (n_frames, n_controls)
    starts: np.ndarray      # (n_phones,)
    durations: np.ndarray   # (n_phones,)
    labels: np.ndarray      # (n_phones,) index into phones
    first: np.ndarray       # (n_phones,) bool, first phone of its take
    lo_edge: np.ndarray     # (n_takes,)
    hi_edge: np.ndarray     # (n_takes,)
    prev_cls: np.ndarray    # (n_phones,) viseme class index of the previous phone (silence at take edges)
    next_cls: np.ndarray    # (n_phones,)
    phones: tuple           # trained phone labels
    frame_bounds: np.ndarray  # (n_takes + 1,) take b holds frames frame_bounds[b]:frame_bounds[b + 1]
    phone_bounds: np.ndarray  # (n_takes + 1,) and phones phone_bounds[b]:phone_bounds[b + 1]

    def dominance(self, sigma, s: dict) -> dm.Dominance:
        """Dominance of every occurrence with per-label widths ``sigma (n_labels, n)``."""
        return dm.dominance(self.times, self.starts, self.durations, sigma[self.labels], eps=s["eps"],
                            delta=s["delta"], centre=s["centre"], exponent=s["exponent"], cutoff=s["cutoff"],
                            first=self.first, lo_edge=self.lo_edge, hi_edge=self.hi_edge)


def stack_takes(curves, alignments, gap: float = 1.0) -> _Stack:
    """All takes on one time line, ``gap`` seconds apart; the sequence edges keep them from mixing."""
    labels_all = sorted({p for a in alignments for p in a.labels})
    index = {p: i for i, p in enumerate(labels_all)}
    sil = _CLASS_INDEX[VISEME_CLASS[SIL]]
    times, values, starts, durs, labels, first, lo_e, hi_e, prev, nxt = ([] for _ in range(10))
    offset = 0.0
    for c, a in zip(curves, alignments):
        shift = offset - min(c.start, a.phones[0].start)
        times.append(c.times + shift)
        values.append(c.values)
        starts.append(a.starts + shift)
        durs.append(a.durations)
        labels.append([index[p] for p in a.labels])
        first.append(np.arange(len(a)) == 0)
        cls = [_CLASS_INDEX[VISEME_CLASS[p]] for p in a.labels]
        prev.append([sil] + cls[:-1])
        nxt.append(cls[1:] + [sil])
        end = max(c.start + (c.n_frames - 1) / c.fps, a.end) + shift
        lo_e.append(offset)
        hi_e.append(end)
        offset = end + gap
    cat = np.concatenate
    return _Stack(cat(times), np.vstack(values), cat(starts), cat(durs), cat(labels).astype(np.int64),
                  cat(first), np.array(lo_e), np.array(hi_e), cat(prev).astype(np.int64),
                  cat(nxt).astype(np.int64), tuple(labels_all), np.r_[0, np.cumsum([len(t) for t in times])],
                  np.r_[0, np.cumsum([len(a) for a in alignments])])


def normal_equations(X, c, rho: float = 0.0, group: int = 1):
    """``(XᵀX + ρ'I, Xᵀc)`` with ``ρ' = rho · mean diag(XᵀX)``: the E-step's system.

    Parameters
    ----------
    X : (n_frames, n_coef) scipy.sparse CSR, from :func:`dam.dominance.design_matrix`
    c : (n_frames,) observed control values
    rho : float
        Relative ridge; it keeps rare modes and unseen coefficient directions determined.
    group : int
        Entries come in runs of ``group`` consecutive columns (``degree + 1`` for the design
        matrix: one phone's powers of ``u``), aligned to multiples of ``group``.

    Returns
    -------
    G : (n_coef, n_coef) dense, b : (n_coef,)
    """
    from ._kernels import gram_blocks

    # G is small and dense (a few hundred coefficients) while X has a few dozen non-zeros per
    # row: summing each row's products straight into G beats scipy's sparse product, which
    # builds a sparse result first (default corpus, narrow dominances: 5 ms against 27 ms;
    # blocked dense syrk products took 49 ms), runs of columns cut the branches, and Xᵀc comes
    # from the same pass.
    X = X.tocsr()
    G, b = gram_blocks(group)(X.indptr, X.indices, X.data, X.shape[1], np.asarray(c, dtype=np.float64))
    block = np.arange(X.shape[1]) // group
    upper = block[:, None] < block[None, :]
    G += np.where(upper, G, 0.0).T
    if rho > 0:
        G[np.diag_indices_from(G)] += rho * max(np.mean(np.diag(G)), 1e-300)
    return G, b


def solve_normal(G, b) -> np.ndarray:
    """Solution of ``G a = b`` for a Gram matrix ``G``: Cholesky after Jacobi scaling (the ``u^m``
    columns differ in size by up to ``2^M``), the minimum-norm least-squares solution if singular.

    ``b`` is (n,) or (n, n_rhs); the result has its shape.
    """
    from scipy import linalg

    scale = np.sqrt(np.clip(np.diag(G), 1e-300, None))
    Gs = G / scale[:, None] / scale[None, :]
    rhs = (b.T / scale).T
    try:
        sol = linalg.cho_solve(linalg.cho_factor(Gs, check_finite=False), rhs, check_finite=False)
    except linalg.LinAlgError:
        sol = linalg.lstsq(Gs, rhs, check_finite=False)[0]
    return (sol.T / scale).T


def estep(X, c, rho: float = 0.0) -> np.ndarray:
    """Animeme coefficients from the normal equations ``(XᵀX + ρ'I) a = Xᵀc`` (:func:`normal_equations`).

    Returns
    -------
    a : (n_coef,) float64
    """
    return solve_normal(*normal_equations(X, c, rho))


def _forward(stack: _Stack, log_sigma, coef, units, s: dict):
    """Dominance and fit of one control. ``coef (n_units, M+1)``."""
    dom = stack.dominance(np.exp(log_sigma)[:, None], s)
    A = dm.animeme_values(dom, coef[units][:, None, :], clamp=s["clamp"])
    return dom, dm.concatenate(dom, A)[:, 0]


def _mstep(stack: _Stack, c, sw, coef, units, log_sigma, dom, fit, s: dict, prior: dict):
    """One Gauss–Newton step on ``log σ (n_labels,)`` with the coefficients fixed, halved until the
    objective decreases (so it never increases): the weighted residual ``Σ w (C − c)²`` plus the
    log-normal prior's ``(s²/v) Σ_p (log σ_p − m)²``, ``m`` the mean log width, ``s²`` the residual
    variance per frame and ``v`` the prior variance: ``1 / prior["tau"]`` when given, else
    ``prior["v"]``, estimated from the data (empirical Bayes: the EM update
    ``v = mean_p((log σ_p − m)² + 1/h_p)``, ``h_p`` the posterior precision), so widths that the
    data pins down follow it and the others back off to the control's typical width.
    ``sw`` is √w, ``c`` the targets times √w. Returns (log σ, dom, fit, moved)."""
    from scipy import linalg

    n_labels = len(stack.phones)
    centre = float(np.mean(log_sigma))
    r0 = fit * sw - c
    s2 = max(float(r0 @ r0) / max(float(sw @ sw), 1.0), 1e-300)
    if prior["tau"] is None:
        v = prior["v"]
    else:
        v = 1.0 / prior["tau"] if prior["tau"] > 0 else np.inf
    tau = s2 / v

    def objective(ls, f):
        r = f * sw - c
        return float(r @ r) + tau * float(((ls - centre) ** 2).sum())

    R = objective(log_sigma, fit)
    A = dm.animeme_values(dom, coef[units][:, None, :], clamp=s["clamp"])[0]
    J = dm.sigma_jacobian(dom, A, fit, np.exp(log_sigma)[stack.labels], stack.labels, n_labels, eps=s["eps"])
    J *= sw[:, None]
    JtJ = J.T @ J
    scale = np.trace(JtJ) / n_labels
    if not scale > 0:               # σ does not matter (a constant control): nothing to do
        return log_sigma, dom, fit, False
    # A width that no frame's fit depends on (its phone fully dominated by its neighbours) has a
    # zero column: it stays put (or, with a prior, follows it), and the step is solved for the others.
    if prior["tau"] is None:       # the empirical-Bayes update of v, for the next step
        precision = np.diag(JtJ) / s2 + 1.0 / v
        prior["v"] = max(float(np.mean((log_sigma - centre) ** 2 + 1.0 / precision)), 1e-4)
    live = (np.diag(JtJ) > 1e-12 * scale) | (tau > 0)
    H = JtJ[np.ix_(live, live)]
    H[np.diag_indices_from(H)] += 1e-9 * scale + tau
    g = (J.T @ (fit * sw - c) + tau * (log_sigma - centre))[live]
    step = np.zeros(n_labels)
    with warnings.catch_warnings():
        warnings.simplefilter("error", linalg.LinAlgWarning)
        try:
            step[live] = -linalg.solve(H, g, assume_a="pos", check_finite=False)
        except (linalg.LinAlgError, linalg.LinAlgWarning, ValueError):
            step[live] = -linalg.lstsq(H, g, check_finite=False)[0]
    t = 1.0
    for _ in range(12):
        trial = np.clip(log_sigma + t * step, np.log(s["sigma_min"]), np.log(s["sigma_max"]))
        dom_t, fit_t = _forward(stack, trial, coef, units, s)
        if objective(trial, fit_t) < R:
            return trial, dom_t, fit_t, True
        t *= 0.5
    return log_sigma, dom, fit, False


def _estep(dom, c, sw, units, n_units: int, s: dict, penalty):
    """Coefficients (n_units, M+1) of one control for fixed dominances, the fit, the penalized
    objective's data and penalty parts, and the Gram matrix (with the penalty)."""
    deg = s["degree"]
    X = dm.design_matrix(dom, units, n_units, deg, clamp=s["clamp"])
    fit_of = X.copy()
    X.data *= np.repeat(sw, np.diff(X.indptr))
    G, b = normal_equations(X, c, s["rho"], deg + 1)
    P, q = penalty
    G += P
    b += q
    a = solve_normal(G, b)
    fit = fit_of @ a
    r = fit * sw - c
    return a.reshape(n_units, deg + 1), fit, float(r @ r) + float(a @ P @ a - 2 * q @ a), G


def _em_control(stack: _Stack, c, sw, units, n_units: int, log_sigma, s: dict, max_iter: int, penalty, prior):
    """EM of one control from widths ``log_sigma (n_labels,)``; ``sw`` √ of the frame weights,
    ``c`` the targets times ``sw``, ``penalty`` the E-step's ``(P, q)`` (:func:`unit_penalty`),
    ``prior`` the prior on log σ (:func:`_mstep`; updated in place).

    Returns coef (n_units, M+1), log σ (n_labels,), fit (n_frames,), the last E-step's Gram matrix
    and the objective after each E-step."""
    dom = stack.dominance(np.exp(log_sigma)[:, None], s)
    history = []
    stale = False  # coefficients fitted for an older σ
    for _ in range(max_iter):
        coef, fit, obj, G = _estep(dom, c, sw, units, n_units, s, penalty)
        history.append(obj)
        stale = False
        if len(history) > 1 and history[-2] - history[-1] <= s["tol"] * history[-2]:
            break
        log_sigma, dom, fit, stale = _mstep(stack, c, sw, coef, units, log_sigma, dom, fit, s, prior)
        if not stale:
            break  # σ cannot improve for these coefficients: converged
    if stale:
        coef, fit, obj, G = _estep(dom, c, sw, units, n_units, s, penalty)
        history.append(obj)
    return coef, log_sigma, fit, G, history


def _twins(values, threshold: float = 0.95) -> np.ndarray:
    """For each control, an earlier control whose curve it nearly copies (|correlation| >= threshold), or -1.

    Rigs pair controls (left/right, or several driven by one muscle); such controls share their
    dominance widths closely, so EM starts from the twin's and converges in a few iterations."""
    std = np.nanstd(values, axis=0)
    live = std > 1e-8
    z = np.nan_to_num(np.where(live, (values - np.nanmean(values, axis=0)) / np.where(live, std, 1.0), 0.0))
    corr = np.abs(z.T @ z) / len(values)
    out = np.full(values.shape[1], -1)
    for k in range(values.shape[1]):
        if live[k] and k > 0:
            j = int(np.argmax(corr[k, :k]))
            if corr[k, j] >= threshold:
                out[k] = j
    return out


def _control_weights(values) -> np.ndarray:
    """1/std² per control (0 for constant controls): every control counts alike in the joint mode terms."""
    std = np.nanstd(values, axis=0)
    return np.where(std > 1e-8, 1.0 / np.maximum(std, 1e-8) ** 2, 0.0)


def fit_dam(curves_list, alignments, *, progress: bool = False, **settings):
    """Train a DAM on control curves and their phone alignments.

    Parameters
    ----------
    curves_list : sequence of crossmap.Curves, one per take, all with the same controls and fps
    alignments : sequence of Alignment, one per take, contiguous phones spanning the curves
    progress : bool
        A progress bar over the EM of each control and round (stderr).
    **settings
        Any of :data:`DEFAULTS`.

    Returns
    -------
    DamModel
    """
    from .model import DamModel

    unknown = sorted(set(settings) - set(DEFAULTS))
    if unknown:
        raise DamError(f"unknown training settings: {', '.join(unknown)}; known: {', '.join(DEFAULTS)}")
    s = {**DEFAULTS, **settings}
    _check_settings(s)
    curves, alignments = check_pairs(curves_list, alignments)
    fps = {c.fps for c in curves}
    if len(fps) > 1:
        raise DamError(f"curves_list: takes have different frame rates ({', '.join(f'{f:g}' for f in sorted(fps))}); "
                       f"resample them to one")
    t_start = time.perf_counter()
    sigma_scores = None
    if s["sigma_prior"] is None:
        s["sigma_prior"], s["max_modes"], sigma_scores = choose_by_refits(curves, alignments, s)
    stack = stack_takes(curves, alignments)
    n_labels, K = len(stack.phones), stack.values.shape[1]
    fps = float(curves[0].fps)
    frame_w = frame_weights(stack, s["silence_weight"])
    sw = np.sqrt(frame_w)
    targets = np.where(frame_w > 0, np.nan_to_num(stack.values), 0.0) * sw
    weights = _control_weights(stack.values)
    n_live = int((weights > 0).sum())
    levels = prior_means(stack.values, frame_w, stack.labels[frame_phones(stack.times, stack.starts)], stack.phones,
                         s["kappa"], np.bincount(stack.labels, minlength=n_labels))
    priors = [{"tau": s["sigma_prior"] * fps, "v": 1.0} for _ in range(K)]
    choose = s["shrink_level"] is None or s["shrink_shape"] is None
    strength = np.array([[SHRINK_START if s["shrink_level"] is None else s["shrink_level"],
                          SHRINK_START if s["shrink_shape"] is None else s["shrink_shape"]]] * K)

    log_sigmas = np.full((K, n_labels), np.log(s["sigma_init"]))
    twin = _twins(stack.values)
    coefs, grams = [None] * K, [None] * K
    histories = [[] for _ in range(K)]
    fits = np.empty_like(stack.values)

    def penalty(k, n_modes):
        return unit_penalty(np.repeat(levels[:, k], n_modes), s["degree"], *(strength[k] * fps))

    def em_all(modes, n_modes, max_iter, desc, from_twins=False):
        units, n_units = units_of(stack.labels, modes, n_modes)
        for k in track(range(K), desc=desc, unit="control", enabled=progress):
            if from_twins and twin[k] >= 0:
                log_sigmas[k] = log_sigmas[twin[k]]
            coefs[k], log_sigmas[k], fits[:, k], grams[k], h = _em_control(
                stack, targets[:, k], sw[:, k], units, n_units, log_sigmas[k], s, max_iter, penalty(k, n_modes),
                priors[k])
            histories[k] += h

    # 1. One DAM per phone: to convergence, or, when modes or the choice of shrinkage follow (and a
    #    full EM ends the training), far enough to show where it fails. A control that nearly copies
    #    one trained before it starts from that one's widths.
    modes = np.zeros(len(stack.labels), dtype=np.int64)
    n_modes = np.ones(n_labels, dtype=np.int64)
    short = s["max_modes"] > 1 or choose
    em_all(modes, n_modes, 3 * s["round_iter"] if short else s["max_iter"], "EM", from_twins=True)
    selection = None
    if choose:
        selection = choose_shrinkage(stack, targets, sw, log_sigmas, levels, strength, s, fps)
        if s["max_modes"] == 1:
            em_all(modes, n_modes, s["max_iter"], "EM")
    # 2. Modes where that DAM fails alike on many occurrences: cluster what it leaves unexplained.
    rounds, changed = 0, []
    final = s["max_modes"] == 1        # whether the last EM ran to convergence
    if s["max_modes"] > 1:
        resid = np.where(frame_w > 0, fits - np.nan_to_num(stack.values), 0.0)
        features = occurrence_features(stack, resid, s["n_samples"], weights)
        for p in range(n_labels):
            idx = np.flatnonzero(stack.labels == p)
            modes[idx] = initial_modes(features[idx], s["max_modes"], s["min_occurrences"], s["random_state"])
        modes, n_modes = renumber(stack.labels, modes, n_labels, s["min_occurrences"])
    # 3. Hard EM: short EM runs between reassignments, a full one once fewer than reassign_tol of
    #    the occurrences change mode (or after max_rounds).
    while n_modes.max() > 1:
        rounds += 1
        # a bool, not `changed` itself: the list grows below, and an alias would turn true
        final = rounds == s["max_rounds"] or bool(changed and changed[-1] <= s["reassign_tol"])
        em_all(modes, n_modes, s["max_iter"] if final else s["round_iter"], f"hard EM round {rounds}")
        if final:
            break
        masked = np.where(frame_w > 0, stack.values, fits)        # gaps leave the scores alone
        score = mode_scores(stack, fits, masked, modes, n_modes, coefs, log_sigmas, weights, s)
        rss = float((((fits - masked) ** 2) * weights).sum())
        inverses = [solve_normal(G, np.eye(len(G))) for G in grams]
        score = merge_weak_modes(stack, score, modes, n_modes, coefs, inverses, weights, rss, s["degree"],
                                 n_live * len(fits))
        new, new_n = renumber(stack.labels, np.argmin(score, axis=1), n_labels, s["min_occurrences"], score)
        changed.append(float(np.mean(new != modes)) if np.array_equal(new_n, n_modes) else 1.0)
        modes, n_modes = new, new_n
    if not final:   # no phone kept a second mode (at once, or after a reassignment)
        em_all(modes, n_modes, s["max_iter"], "EM")

    observed = frame_w > 0
    resid = np.where(observed, fits - np.nan_to_num(stack.values), 0.0)
    n_obs = np.maximum(observed.sum(axis=0), 1)
    rmse = np.sqrt((resid ** 2).sum(axis=0) / n_obs)
    centred = np.where(observed, np.nan_to_num(stack.values) - np.nanmean(stack.values, axis=0), 0.0)
    total = float((centred ** 2).sum())
    training = {
        "n_takes": len(curves), "n_frames": int(len(stack.times)), "n_phones": int(len(stack.labels)),
        "rounds": rounds, "reassigned": changed, "em_iterations": [len(h) for h in histories],
        "rmse": {n: float(e) for n, e in zip(curves[0].names, rmse)},
        "relative_residual": float((resid ** 2).sum() / total) if total > 0 else 0.0,
        "masked_frames": int((~np.isfinite(stack.values)).any(axis=1).sum()),
        "seconds": round(time.perf_counter() - t_start, 3),
    }
    if selection is not None:
        training["selection"] = {n: sel for n, sel in zip(curves[0].names, selection)}
    if sigma_scores is not None:
        training["refit_cv"] = sigma_scores
    cost = context_costs(stack.labels, modes, stack.prev_cls, stack.next_cls, n_modes,
                         smoothing=s["smoothing"], backoff=s["backoff"])
    coef = np.stack(coefs, axis=1)                                         # (n_units, K, M+1)
    with np.errstate(invalid="ignore"):
        value_range = np.column_stack([np.nanmin(stack.values, axis=0), np.nanmax(stack.values, axis=0)])
    return DamModel(controls=tuple(curves[0].names), phones=stack.phones, n_modes=n_modes, coef=coef,
                    sigma=np.exp(log_sigmas).T, context_cost=cost,
                    counts=np.bincount(stack.labels, minlength=n_labels), fps=fps,
                    settings={k: s[k] for k in DEFAULTS}, training=training,
                    value_range=np.nan_to_num(value_range))


def _check_settings(s: dict) -> None:
    def positive(name, integer=False):
        v = s[name]
        if integer and (int(v) != v or v < 1):
            raise DamError(f"{name} must be a positive integer, got {v!r}")
        if not (np.isfinite(v) and v > 0):
            raise DamError(f"{name} must be positive, got {v!r}")

    for name in ("max_modes", "min_occurrences", "max_iter", "max_rounds", "round_iter", "n_samples"):
        positive(name, integer=True)
    if int(s["degree"]) != s["degree"] or s["degree"] < 0:
        raise DamError(f"degree must be an integer >= 0, got {s['degree']!r}")
    for name in ("eps", "delta", "exponent", "cutoff", "sigma_init", "sigma_min", "sigma_max", "tol",
                 "smoothing", "backoff"):
        positive(name)
    for name in ("shrink_level", "shrink_shape", "sigma_prior"):
        if s[name] is not None and not (np.isfinite(s[name]) and s[name] >= 0):
            raise DamError(f"{name} must be >= 0 seconds, or None to choose it from the data; got {s[name]!r}")
    positive("cv_folds", integer=True)
    positive("kappa")
    for name in ("w_c", "w_s", "rho", "clamp", "silence_weight"):
        if not (np.isfinite(s[name]) and s[name] >= 0):
            raise DamError(f"{name} must be >= 0, got {s[name]!r}")
    if not s["sigma_min"] <= s["sigma_init"] <= s["sigma_max"]:
        raise DamError(f"sigma_init must lie in [sigma_min, sigma_max] = [{s['sigma_min']}, {s['sigma_max']}], "
                       f"got {s['sigma_init']}")
    if not s["cutoff"] < 1:
        raise DamError(f"cutoff must be below 1, got {s['cutoff']}")
