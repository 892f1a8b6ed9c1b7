"""Training Dominated Animeme Models: EM over animeme coefficients and dominance widths, then modes.

Pinned by DESIGN.md section 4:

- **E-step**: with σ and the modes fixed, the normalized dominances are constants, so all
  animeme coefficients of one control enter linearly: one least-squares problem over every
  training frame, solved by the normal equations ``(XᵀX + ρI) a = Xᵀc``.
- **M-step**: with ``a`` fixed, a Gauss–Newton step on ``log σ`` (analytic Jacobian,
  :func:`dam.model.dominance.sigma_jacobian`), halved until the residual decreases (never increases).
- E and M alternate until the relative decrease of the residual is below ``tol`` (1e-4).
  Controls are independent given the modes, so each control is its own EM (``n_jobs`` of them at
  once, in processes: the model is the same as one process's).

:func:`fit_dam` (what :meth:`dam.DAM.fit` runs) first fits one DAM per phone; a control whose curve nearly copies an earlier one
(left/right pairs) starts from that one's widths. Where ``max_modes > 1`` it then finds modes
(:mod:`dam.model.modes`) and runs hard EM: short EM runs (``round_iter`` iterations) between
reassignments, and a full EM once fewer than ``reassign_tol`` of the occurrences change mode (or
after ``max_rounds``). The context statistics of the final assignment give the search its ``E_c``.

Beyond DESIGN.md: the E-step's least squares is weighted per frame (0 at NaN gaps, which are
masked, ``silence_weight`` in long silences: :func:`dam.model.shrinkage.frame_weights`) and
penalized toward each phone's shrunk mean (:mod:`dam.model.shrinkage`), with strengths chosen per
control by grouped cross-validation (:func:`dam.model.selection.choose_shrinkage`) when not given;
the M-step's objective adds a log-normal prior on σ toward the phone's viseme class (:func:`_mstep`;
with ``magnitude`` the M-step also learns each phone's log-magnitude ``log α``, with a prior alike),
whose strength (and whether modes pay for themselves) is chosen, when not given, by refitting folds
of takes (:func:`dam.model.selection.choose_by_refits`).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from joblib import Parallel, delayed

from crossmap.progress import track

from dam.checks import check_pairs, frame_phones, one_blas_thread
from dam.errors import DamError
from dam.model import dominance as dm
from dam.model.design import design_matrix, magnitude_jacobian, normal_equations, sigma_jacobian, solve_normal
from dam.model.closure import closure_keys, lip_seal
from dam.model.fitted import DamModel
from dam.model.modes import (context_costs, initial_modes, merge_weak_modes, mode_scores, occurrence_features,
                             renumber, units_of)
from dam.model.selection import SHRINK_START, choose_by_refits, choose_shrinkage, refits_needed
from dam.model.shrinkage import class_anchors, control_weights, frame_weights, prior_means, unit_penalty
from dam.model.stack import Stack, stack_takes
from dam.phones.alignment import without_short_pauses
from dam.phones.boundaries import duration_stats

__all__ = ["fit_dam", "estep"]

#: |log α| at most (α within [0.018, 55]): the prior keeps it far inside; without one it keeps a
#: phone whose frames all prefer one neighbour from running off
MAGNITUDE_BOUND = 4.0


def estep(dom: dm.Dominance, c, units, n_units: int, *, degree: int, clamp: float, rho: float = 0.0, sw=None,
          penalty=None):
    """The E-step of one control: with σ and the modes fixed, every animeme coefficient enters
    linearly, so they solve the normal equations ``(XᵀX + ρ'I + P) a = Xᵀc + q`` of the design
    matrix (:func:`dam.model.design.design_matrix`), its rows weighted by ``sw``.

    Parameters
    ----------
    dom : Dominance
        Of every training occurrence.
    c : (n_frames,) observed control values (times ``sw`` when given)
    units : (n_phones,) int, the unit (phone, mode) of each occurrence
    n_units, degree : int
    clamp, rho : float
    sw : (n_frames,), optional
        √ of the frame weights (:func:`dam.model.shrinkage.frame_weights`); default all 1.
    penalty : (P (n_coef, n_coef), q (n_coef,)), optional
        The shrinkage's penalty (:func:`dam.model.shrinkage.unit_penalty`); default none.

    Returns
    -------
    coef : (n_units, degree + 1)
    fit : (n_frames,) ``X a`` (unweighted)
    G : (n_coef, n_coef) the Gram matrix ``XᵀX + ρ'I + P`` (of the weighted rows)
    """
    X = design_matrix(dom, units, n_units, degree, clamp=clamp)
    fit_of = X
    if sw is not None:
        fit_of = X.copy()
        X.data *= np.repeat(sw, np.diff(X.indptr))
    G, b = normal_equations(X, c, rho, degree + 1)
    if penalty is not None:
        G += penalty[0]
        b += penalty[1]
    coef = solve_normal(G, b)
    return coef.reshape(n_units, degree + 1), fit_of @ coef, G


def _objective(coef, fit, c, sw, penalty) -> float:
    """The E-step's penalized objective: the weighted residual ``‖sw·fit − c‖²`` plus ``aᵀPa − 2qᵀa``."""
    a = coef.ravel()
    r = fit * sw - c
    return float(r @ r) + float(a @ penalty[0] @ a - 2 * penalty[1] @ a)


def _forward(stack: Stack, log_sigma, coef, units, s: dict, log_alpha=None):
    """Dominance and fit of one control. ``log_sigma`` as :meth:`Stack.dominance` takes it,
    ``coef (n_units, M+1)``, ``log_alpha (n_labels,)`` or None."""
    dom = stack.dominance(log_sigma, s, log_alpha)
    A = dm.animeme_values(dom, coef[units][:, None, :], clamp=s["clamp"])
    return dom, dm.concatenate(dom, A)[:, 0]


def _mstep(stack: Stack, c, sw, coef, units, log_sigma, log_alpha, dom, fit, s: dict, prior: dict):
    """One Gauss–Newton step on ``log σ (n_labels,)`` with the coefficients fixed, halved until the
    objective decreases (so it never increases): the weighted residual ``Σ w (C − c)²`` plus the
    log-normal prior's ``(s²/v) Σ_p (log σ_p − m_p)²``, ``m_p`` the mean log width of the phone's
    viseme class backed off to all phones' (:func:`dam.model.shrinkage.class_anchors`, each side's
    widths on their own; the anchors are taken at the step's start and held through its halvings,
    so the objective that never increases is the step's), ``s²`` the residual variance per frame
    and ``v = 1 / prior["tau"]`` the prior variance (none for ``tau`` 0), so widths that the data
    pins down follow it and the others back off to their class's. ``sw`` is √w, ``c`` the targets
    times √w.

    With ``log_alpha (n_labels,)`` (``magnitude``; None without) the step is joint in ``log σ`` and
    the log-magnitudes ``log α`` (:func:`dam.model.design.magnitude_jacobian`), whose prior is alike
    (toward the class's mean log α) with variance ``1 / prior["tau_alpha"]``. A common shift of
    every ``log α`` changes neither the fit (the concatenation is normalized) nor the prior with
    its anchors shifted alike, so the step is pinned in that direction and ``log α`` re-centred to
    mean 0 (against the step's held anchors the re-centring can cost the prior a little: their mean
    is off 0 by at most 0.033 in tests/test_magnitude.py's strong prior). Returns (log σ, log α,
    dom, fit, moved)."""
    from scipy import linalg

    n_labels, n_sig = len(stack.phones), len(log_sigma)     # n_sig: 2 n_labels with two sides
    r0 = fit * sw - c
    s2 = max(float(r0 @ r0) / max(float(sw @ sw), 1.0), 1e-300)
    tau = np.full(len(log_sigma), s2 * prior["tau"])

    magnitude = log_alpha is not None
    # each side's widths and the magnitudes toward their classes', where they stand at this step
    priored = [*log_sigma.reshape(-1, n_labels)] + ([log_alpha] if magnitude else [])
    anchor = np.concatenate([class_anchors(x, stack.classes, stack.counts) for x in priored])
    params = np.r_[log_sigma, log_alpha] if magnitude else log_sigma
    if magnitude:                   # the magnitudes' prior, with its own strength
        tau = np.r_[tau, np.full(n_labels, s2 * prior["tau_alpha"])]

    def objective(x, f):
        r = f * sw - c
        return float(r @ r) + float(tau @ (x - anchor) ** 2)

    R = objective(params, fit)
    A = dm.animeme_values(dom, coef[units][:, None, :], clamp=s["clamp"])[0]
    sigma = np.exp(log_sigma)
    J = sigma_jacobian(dom, A, fit, sigma[:n_labels][stack.labels], stack.labels, n_labels, eps=s["eps"],
                       sigma_after=sigma[n_labels:][stack.labels] if n_sig > n_labels else None)
    if magnitude:
        J = np.hstack([J, magnitude_jacobian(dom, A, fit, stack.labels, n_labels)])
    J *= sw[:, None]
    JtJ = J.T @ J
    scale = np.trace(JtJ) / len(params)
    if not scale > 0:               # σ does not matter (a constant control): nothing to do
        return log_sigma, log_alpha, dom, fit, False
    # A width that no frame's fit depends on (its phone fully dominated by its neighbours) has a
    # zero column: it stays put (or, with a prior, follows it), and the step is solved for the others.
    live = (np.diag(JtJ) > 1e-12 * scale) | (tau > 0)
    H = JtJ + np.diag(1e-9 * scale + tau)
    if magnitude:                   # the common shift of log α, which no fit sees
        H[n_sig:, n_sig:] += scale / n_labels
    H = H[np.ix_(live, live)]
    g = (J.T @ (fit * sw - c) + tau * (params - anchor))[live]
    step = np.zeros(len(params))
    with warnings.catch_warnings():
        warnings.simplefilter("error", linalg.LinAlgWarning)
        try:
            step[live] = -linalg.solve(H, g, assume_a="pos", check_finite=False)
        except (linalg.LinAlgError, linalg.LinAlgWarning, ValueError):
            step[live] = -linalg.lstsq(H, g, check_finite=False)[0]
    t = 1.0
    for _ in range(12):
        ls = np.clip(log_sigma + t * step[:n_sig], np.log(s["sigma_min"]), np.log(s["sigma_max"]))
        la = None
        if magnitude:
            la = log_alpha + t * step[n_sig:]
            la = np.clip(la - la.mean(), -MAGNITUDE_BOUND, MAGNITUDE_BOUND)
        dom_t, fit_t = _forward(stack, ls, coef, units, s, la)
        if objective(np.r_[ls, la] if magnitude else ls, fit_t) < R:
            return ls, la, dom_t, fit_t, True
        t *= 0.5
    return log_sigma, log_alpha, dom, fit, False


@one_blas_thread
def _em_control(stack: Stack, c, sw, units, n_units: int, log_sigma, log_alpha, s: dict, max_iter: int, penalty,
                prior):
    """EM of one control from widths ``log_sigma (n_labels,)`` and log-magnitudes ``log_alpha``
    (n_labels,) (None: α = 1, not learnt); ``sw`` √ of the frame weights,
    ``c`` the targets times ``sw``, ``penalty`` the E-step's ``(P, q)`` (:func:`unit_penalty`),
    ``prior`` the priors' strengths (:func:`_mstep`). Run with one BLAS thread, also in a worker
    process of :func:`fit_dam`'s ``n_jobs``, which does not inherit the training's limit.

    Returns coef (n_units, M+1), log σ (n_labels,), log α (n_labels,) or None, fit (n_frames,), the
    last E-step's Gram matrix and the objective after each E-step."""
    dom = stack.dominance(log_sigma, s, log_alpha)
    history = []
    stale = True  # no coefficients yet for the current σ
    for _ in range(max_iter):
        coef, fit, G = estep(dom, c, units, n_units, degree=s["degree"], clamp=s["clamp"], rho=s["rho"], sw=sw,
                             penalty=penalty)
        history.append(_objective(coef, fit, c, sw, penalty))
        stale = False
        if len(history) > 1 and history[-2] - history[-1] <= s["tol"] * history[-2]:
            break
        log_sigma, log_alpha, dom, fit, stale = _mstep(stack, c, sw, coef, units, log_sigma, log_alpha, dom, fit, s,
                                                       prior)
        if not stale:
            break  # σ cannot improve for these coefficients: converged
    if stale:  # the last M-step moved σ: coefficients for it
        coef, fit, G = estep(dom, c, units, n_units, degree=s["degree"], clamp=s["clamp"], rho=s["rho"], sw=sw,
                             penalty=penalty)
        history.append(_objective(coef, fit, c, sw, penalty))
    return coef, log_sigma, log_alpha, fit, G, history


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


def _twin_waves(twin) -> list:
    """The controls in waves whose EMs :func:`fit_dam` can run at once: a control whose curve copies
    an earlier one starts from that one's widths, so it comes in the wave after its twin's.

    Parameters
    ----------
    twin : (K,) int, each control's earlier twin or -1 (:func:`_twins`)

    Returns
    -------
    list of (n,) int arrays, the controls of each wave in order
    """
    depth = np.zeros(len(twin), dtype=np.int64)
    for k, j in enumerate(twin):           # a twin is an earlier control: its depth is known
        depth[k] = 0 if j < 0 else depth[j] + 1
    return [np.flatnonzero(depth == d) for d in range(int(depth.max()) + 1 if len(depth) else 0)]


def fit_dam(alignments, curves_list, *, progress: bool = False, **settings):
    """Train a DAM on phone alignments and their control curves (what :meth:`dam.DAM.fit` runs).

    Parameters
    ----------
    alignments : sequence of Alignment, one per take, contiguous phones spanning the curves
    curves_list : sequence of crossmap.Curves, one per take, all with the same controls and fps
    progress : bool
        A progress bar over the EM of each control and round (stderr).
    **settings
        Every parameter of :class:`dam.DAM` (``DAM(...).get_params()``), already checked.

    Returns
    -------
    DamModel
    """
    s = dict(settings)
    alignments, curves = check_pairs(alignments, curves_list)
    alignments = [without_short_pauses(a, s["short_pause"]) for a in alignments]
    fps = {c.fps for c in curves}
    if len(fps) > 1:
        raise DamError(f"curves_list: takes have different frame rates ({', '.join(f'{f:g}' for f in sorted(fps))}); "
                       f"resample them to one")
    t_start = time.perf_counter()
    sigma_scores = None
    if refits_needed(s):
        chosen, sigma_scores = choose_by_refits(alignments, curves, s, fit_dam)
        s.update(chosen)
    if s["boundary_error"] is None:     # left to choose, but no refits ran: the phones as given
        s["boundary_error"] = 0.0
    if s["closure"] is None:            # and the bilabials closed
        s["closure"] = True
    elif s["closure"] != "rig":
        s["closure"] = bool(s["closure"])        # a numpy bool too, for the file's header and synthesis
    stack = stack_takes(alignments, curves)
    n_labels, K = len(stack.phones), stack.values.shape[1]
    fps = float(curves[0].fps)
    frame_w = frame_weights(stack, s["silence_weight"])
    sw = np.sqrt(frame_w)
    targets = np.where(frame_w > 0, np.nan_to_num(stack.values), 0.0) * sw
    weights = control_weights(stack.values)
    n_live = int((weights > 0).sum())
    levels = prior_means(stack.values, frame_w, stack.labels[frame_phones(stack.times, stack.starts)], stack.phones,
                         s["kappa"], stack.counts)
    tau_alpha = None if s["magnitude_prior"] is None else s["magnitude_prior"] * fps
    priors = [{"tau": s["sigma_prior"] * fps, "tau_alpha": tau_alpha} for _ in range(K)]
    choose = s["shrink_level"] is None or s["shrink_shape"] is None
    strength = np.array([[SHRINK_START if s["shrink_level"] is None else s["shrink_level"],
                          SHRINK_START if s["shrink_shape"] is None else s["shrink_shape"]]] * K)

    # per control the log widths of every label, before the centres and, with two sides, after them
    log_sigmas = np.full((K, 2 * n_labels if s["asymmetric"] else n_labels), np.log(s["sigma_init"]))
    log_alphas = np.zeros((K, n_labels)) if s["magnitude"] else None
    twin = _twins(stack.values)
    coefs, grams = [None] * K, [None] * K
    histories = [[] for _ in range(K)]
    fits = np.empty_like(stack.values)

    def penalty(k, n_modes):
        return unit_penalty(np.repeat(levels[:, k], n_modes), s["degree"], *(strength[k] * fps))

    def em_all(modes, n_modes, max_iter, desc, from_twins=False):
        units, n_units = units_of(stack.labels, modes, n_modes)

        def results():
            """(control, its EM), wave by wave, each wave's controls in ``n_jobs`` processes."""
            for wave in _twin_waves(twin) if from_twins else [range(K)]:
                for k in wave:
                    if from_twins and twin[k] >= 0:
                        log_sigmas[k] = log_sigmas[twin[k]]
                        if log_alphas is not None:
                            log_alphas[k] = log_alphas[twin[k]]
                yield from zip(wave, Parallel(n_jobs=s["n_jobs"], return_as="generator")(
                    delayed(_em_control)(stack, targets[:, k], sw[:, k], units, n_units, log_sigmas[k],
                                         None if log_alphas is None else log_alphas[k], s, max_iter,
                                         penalty(k, n_modes), priors[k]) for k in wave))

        for k, out in track(results(), total=K, desc=desc, unit="control", enabled=progress):
            coefs[k], log_sigmas[k], la, fits[:, k], grams[k], h = out
            if log_alphas is not None:
                log_alphas[k] = la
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
        selection = choose_shrinkage(stack, targets, sw, log_sigmas, levels, strength, s, fps, log_alphas)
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
        score = mode_scores(stack, fits, masked, modes, n_modes, coefs, log_sigmas, weights, s, log_alphas)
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
        "rmse": {n: float(e) for n, e in zip(curves[0].controls, rmse)},
        "relative_residual": float((resid ** 2).sum() / total) if total > 0 else 0.0,
        "masked_frames": int((~np.isfinite(stack.values)).any(axis=1).sum()),
        "seconds": round(time.perf_counter() - t_start, 3),
    }
    if selection is not None:
        training["selection"] = {n: sel for n, sel in zip(curves[0].controls, selection)}
    if sigma_scores is not None:
        training["refit_cv"] = sigma_scores
    cost = context_costs(stack.labels, modes, stack.prev_cls, stack.next_cls, n_modes,
                         smoothing=s["smoothing"], backoff=s["backoff"])
    coef = np.stack(coefs, axis=1)                                         # (n_units, K, M+1)
    return DamModel(controls=tuple(curves[0].controls), phones=stack.phones, n_modes=n_modes, coef=coef,
                    sigma=np.exp(log_sigmas[:, :n_labels]).T,
                    sigma_after=np.exp(log_sigmas[:, n_labels:]).T if s["asymmetric"] else None,
                    magnitude=None if log_alphas is None else np.exp(log_alphas).T,
                    context_cost=cost, closure=closure_keys(stack, fits) if s["closure"] else None,
                    seal=lip_seal(stack) if s["closure"] else None,
                    durations=duration_stats(alignments, stack.phones),
                    counts=stack.counts, fps=fps, settings=s, training=training)
