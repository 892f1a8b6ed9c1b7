"""Choosing the DAM's shrinkage by grouped cross-validation over takes, in closed form.

With the dominance widths fixed, the E-step is a ridge regression, so every fold's held-out error
for every candidate penalty follows from per-fold sufficient statistics ``(Gᶠ, bᶠ, cᶠ·cᶠ)`` of its
frames: the coefficients trained without fold ``f`` solve ``(G − Gᶠ + P) a = b − bᶠ + q`` and
their error on it is ``aᵀGᶠa − 2 bᶠᵀa + cᶠ·cᶠ``. A grid of penalties costs one small Cholesky
per fold and candidate, and no refit: :func:`fold_statistics` and :func:`cross_validate_penalties`,
driven per control by :func:`choose_shrinkage`. The widths σ and the modes cannot be held fixed
so (they are what small corpora overfit): :func:`choose_by_refits` refits each fold for the few
candidates of the prior on σ and for modes (with the training function it is given: this module
sits below :mod:`dam.model.train`, whose :func:`~dam.model.train.fit_dam` calls it).
Folds group whole takes (a take's frames are strongly correlated, so frames of one take must not
be split between training and validation).
"""

from __future__ import annotations

import numpy as np

from dam.checks import one_blas_thread
from dam.model.design import design_matrix, normal_equations, solve_normal
from dam.model.shrinkage import control_weights, unit_penalty

__all__ = ["take_folds", "fold_statistics", "cross_validate_penalties", "choose_shrinkage", "refits_needed",
           "choose_by_refits", "SHRINK_GRID", "SHRINK_START", "SIGMA_PRIORS", "SIGMA_FOLDS", "SIGMA_ITER",
           "MAGNITUDE_PRIORS", "MAGNITUDE_START", "TIMEBASES", "BOUNDARY_ERRORS"]


#: Candidate shrinkage strengths λ_l, λ_s (seconds of data; :mod:`dam.model.shrinkage`) for the cross-validation.
SHRINK_GRID = (0.0, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0)
#: The strengths of the first EM when they are to be chosen (mid-grid: σ is fitted again after the choice).
SHRINK_START = 0.1
#: Candidate strengths of the prior on log σ (seconds of data; :func:`dam.model.train._mstep`); the
#: timebases are compared at the first. 1 s was one too until its refits, the slowest, made room for
#: the timebase's: it never won on the virtual actor (30 s to 9 min of speech, clean or through the
#: measurement channel; benchmarks/RESULTS.md).
SIGMA_PRIORS = (10.0, 100.0)
#: Folds and EM iterations of that cross-validation (each fold refits the widths), which also
#: decides whether modes pay for themselves.
SIGMA_FOLDS, SIGMA_ITER = 3, 9
#: Candidate strengths of the prior on the log-magnitudes (seconds of data), and the one the prior on
#: σ is chosen with.
MAGNITUDE_PRIORS, MAGNITUDE_START = (0.1, 1.0, 10.0), 1.0
#: Candidate timebases (:func:`dam.model.dominance.time_scale`), the first the one the prior on σ is
#: chosen with: the fall-off halfway between local time and seconds, or in seconds, which a forced
#: aligner's duration errors move less (benchmarks/RESULTS.md, "Where the channel's cost lies").
TIMEBASES = (0.5, 1.0)
#: Candidate boundary errors (s) of the phones synthesized from (:mod:`dam.phones.boundaries`): none
#: (the phones as given: true ones, or an aligner's taken as they are), or an aligner's 20 ms (the
#: measured pocketsphinx error on synthetic speech is 10.5 ms mean absolute, the channel assumes 25 ms:
#: ``benchmarks/aligner_error.py``). Compared on every refit, synthesis only.
BOUNDARY_ERRORS = (0.0, 0.02)


def take_folds(n_takes: int, n_folds: int, random_state: int = 0) -> np.ndarray:
    """(n_takes,) fold of each take: a fixed permutation dealt round-robin into ``n_folds`` folds."""
    order = np.random.default_rng(random_state).permutation(n_takes)
    folds = np.empty(n_takes, dtype=np.int64)
    folds[order] = np.arange(n_takes) % n_folds
    return folds


def fold_statistics(X, c, frame_bounds, folds, group: int):
    """Per-fold ``XᵀX``, ``Xᵀc`` and ``c·c`` over the frames of the fold's takes.

    Parameters
    ----------
    X : (n_frames, n_coef) CSR design matrix, rows already weighted
    c : (n_frames,) weighted targets (0 where masked)
    frame_bounds : (n_takes + 1,) take b holds frames frame_bounds[b]:frame_bounds[b + 1]
    folds : (n_takes,) fold of each take
    group : the design matrix's run length (degree + 1)

    Returns
    -------
    G : (n_folds, n_coef, n_coef), b : (n_folds, n_coef), cc : (n_folds,)
    """
    n_folds = int(folds.max()) + 1
    n = X.shape[1]
    G, b, cc = np.zeros((n_folds, n, n)), np.zeros((n_folds, n)), np.zeros(n_folds)
    frame_fold = np.repeat(folds, np.diff(frame_bounds))
    for f in range(n_folds):
        rows = np.flatnonzero(frame_fold == f)
        G[f], b[f] = normal_equations(X[rows], c[rows], 0.0, group)
        cc[f] = float(c[rows] @ c[rows])
    return G, b, cc


def cross_validate_penalties(G, b, cc, penalties) -> np.ndarray:
    """Held-out squared error of each candidate penalty, summed over the folds.

    Parameters
    ----------
    G, b, cc : from :func:`fold_statistics`
    penalties : sequence of (P (n_coef, n_coef), q (n_coef,)): the E-step solves ``(XᵀX + P) a = Xᵀc + q``

    Returns
    -------
    (n_candidates,) float64
    """
    G_all, b_all = G.sum(axis=0), b.sum(axis=0)
    out = np.zeros(len(penalties))
    for i, (P, q) in enumerate(penalties):
        for f in range(len(G)):
            a = solve_normal(G_all - G[f] + P, b_all - b[f] + q)
            out[i] += a @ G[f] @ a - 2.0 * b[f] @ a + cc[f]
    return out


def choose_shrinkage(stack, targets, sw, log_sigmas, levels, strength, s: dict, fps: float, log_alphas=None) -> list:
    """Per control, the (λ_l, λ_s) on :data:`SHRINK_GRID` with the lowest grouped cross-validated
    error at the current widths (:mod:`dam.model.selection`), by coordinate search (λ_s, then λ_l, then
    λ_s again, from ``strength``); writes them into ``strength (K, 2)`` and returns each control's
    choice and cross-validated RMSE (also unshrunk, and of the flat phone means: both strengths at
    the grid's top). ``log_alphas (K, n_labels)``: the dominance magnitudes, None for α = 1."""
    n_takes = len(stack.frame_bounds) - 1
    n_folds = min(s["cv_folds"], n_takes)
    if n_folds < 2:
        return [{"shrink_level": float(a), "shrink_shape": float(b), "folds": 0} for a, b in strength]
    folds = take_folds(n_takes, n_folds, s["random_state"])
    deg = s["degree"]
    top = SHRINK_GRID[-1]
    out = []
    for k in range(len(strength)):
        dom = stack.dominance(log_sigmas[k], s, None if log_alphas is None else log_alphas[k])
        X = design_matrix(dom, stack.labels, len(stack.phones), deg, clamp=s["clamp"])
        X.data *= np.repeat(sw[:, k], np.diff(X.indptr))
        G, b, cc = fold_statistics(X, targets[:, k], stack.frame_bounds, folds, deg + 1)
        ridge = s["rho"] * max(float(np.mean(np.diagonal(G.sum(axis=0)))), 1e-300) * np.eye(G.shape[1])
        scores = {}

        def cv(pairs):
            todo = [p for p in pairs if p not in scores]
            penalties = []
            for level, shape in todo:
                P, q = unit_penalty(levels[:, k], deg, level * fps, shape * fps)
                penalties.append((P + ridge, q))
            scores.update(zip(todo, cross_validate_penalties(G, b, cc, penalties)))
            return min(pairs, key=lambda p: (scores[p], -p[0], -p[1]))   # ties: the stronger shrinkage

        level, shape = strength[k]
        for axis in (1, 0, 1):
            grid = [(level, v) if axis else (v, shape) for v in SHRINK_GRID]
            level, shape = cv(grid)
        strength[k] = level, shape
        n = max(float(sw[:, k] @ sw[:, k]), 1.0)
        cv([(0.0, 0.0), (top, top)])
        rmse = {p: float(np.sqrt(max(e, 0.0) / n)) for p, e in scores.items()}
        out.append({"shrink_level": level, "shrink_shape": shape, "folds": n_folds,
                    "cv_rmse": rmse[(level, shape)], "cv_rmse_unshrunk": rmse[(0.0, 0.0)],
                    "cv_rmse_flat_means": rmse[(top, top)]})
    return out


def refits_needed(s: dict) -> bool:
    """Whether the settings ``s`` leave anything to :func:`choose_by_refits`."""
    return s["sigma_prior"] is None or s["timebase"] is None or (s["magnitude"] and s["magnitude_prior"] is None)


def choose_by_refits(alignments, curves, s: dict, fit):
    """What is left to choose of the strength of the prior on log σ (among :data:`SIGMA_PRIORS`,
    when ``sigma_prior`` is None; then, when ``max_modes > 1``, whether modes lower the held-out
    error), of the timebase (among :data:`TIMEBASES`, when ``timebase`` is None: compared at the
    first prior, in the same round of refits as the priors, which are compared at the first
    timebase) and of the prior on the log-magnitudes (among :data:`MAGNITUDE_PRIORS`, when
    ``magnitude`` and ``magnitude_prior`` is None; given the σ prior and the timebase, themselves
    chosen with the magnitudes' at :data:`MAGNITUDE_START`) and the boundary error of the phones
    synthesized from (among :data:`BOUNDARY_ERRORS`, when ``boundary_error`` is None: the chosen
    candidate's held-out error with each, every refit's folds synthesized from their phones as given
    and re-estimated by :func:`dam.phones.boundaries.reestimated_times`; the candidates are compared as
    given; not a reason to refit on its own, :func:`refits_needed`) and whether the bilabials' closure
    pays on the curves themselves (when ``closure`` is None: every refit learns it, the chosen
    candidate's folds are synthesized with it and without it at the chosen boundary error; True if it
    lowers the held-out error, else ``"rig"``, the closure kept for a rig's lips; neither a reason to
    refit): grouped cross-validation over takes,
    each fold's model refitted (σ, α and the modes are what small corpora overfit, so they cannot be
    held fixed here as the shrinkage's cross-validation does). Short EM runs; the held-out error is
    summed over frames and controls, each control scaled by its variance, relative to the
    variance of the training curves. ``fit`` trains a model: ``fit(alignments, curves, **settings)``
    (:func:`dam.model.train.fit_dam`). The refits of one round of candidates run as ``s["n_jobs"]``
    processes (joblib), with the same result as one.

    Returns ({setting: chosen value}, {candidate: relative held-out error})."""
    todo_alpha = s["magnitude"] and s["magnitude_prior"] is None
    errors_b = BOUNDARY_ERRORS if s["boundary_error"] is None else (0.0,)
    todo_closure = s["closure"] is None
    # what each refit's folds are synthesized with, (boundary error, closure): the candidates
    # compared on the first, the phones as given and the dominances alone; the closure at each
    # boundary error the model may synthesize from (``synth_b``)
    synth_b = errors_b if s["boundary_error"] is None else (s["boundary_error"],)
    variants = list(dict.fromkeys([(b, False) for b in errors_b]
                                  + ([(b, c) for b in synth_b for c in (False, True)] if todo_closure else [])))
    n_folds = min(SIGMA_FOLDS, len(curves))
    if n_folds < 2:         # nothing to validate on: the strongest priors, one mode, the first timebase
        out = {"sigma_prior": SIGMA_PRIORS[-1], "max_modes": 1} if s["sigma_prior"] is None else {}
        out.update({"timebase": TIMEBASES[0]} if s["timebase"] is None else {})
        out.update({"boundary_error": 0.0} if s["boundary_error"] is None else {})
        out.update({"closure": True} if todo_closure else {})
        return {**out, **({"magnitude_prior": MAGNITUDE_PRIORS[-1]} if todo_alpha else {})}, {}
    folds = take_folds(len(curves), n_folds, s["random_state"])
    # the candidates differ in their dominances; the closure, a step after them, is learned only to
    # be chosen (it does not change the dominances)
    quick = {**s, "max_modes": 1, "max_iter": SIGMA_ITER, "shrink_level": SHRINK_START,
             "shrink_shape": SHRINK_START, "closure": todo_closure, "boundary_error": 0.0, "n_jobs": 1}
    if todo_alpha:
        quick["magnitude_prior"] = MAGNITUDE_START
    scores, by_error, out = {}, {}, {}

    def score(candidates: dict) -> list:
        """Relative held-out errors of ``{key: settings change}``, the new ones refitted in one round
        (and in ``by_error`` those of each of the ``variants`` synthesized with)."""
        todo = {key: {**quick, **change} for key, change in candidates.items() if key not in scores}
        by_error.update(refit_errors(alignments, curves, folds, todo, fit, s["n_jobs"], variants))
        scores.update({key: e[0] for key, e in by_error.items()})
        return [scores[key] for key in candidates]

    priors = SIGMA_PRIORS if s["sigma_prior"] is None else (s["sigma_prior"],)
    bases = TIMEBASES if s["timebase"] is None else (s["timebase"],)

    def config(prior, base) -> tuple:
        return (f"sigma_prior {prior:g}" + ("" if base == bases[0] else f", timebase {base:g}"),
                {"sigma_prior": prior, "timebase": base})

    prior, base = priors[0], bases[0]
    if len(priors) > 1 or len(bases) > 1:
        score(dict([config(p, bases[0]) for p in priors] + [config(priors[0], b) for b in bases[1:]]))
        prior = min(priors, key=lambda p: scores[config(p, bases[0])[0]])
        base = min(bases, key=lambda b: scores[config(priors[0], b)[0]])
        [best] = score(dict([config(prior, base)]))      # refitted only if that pair was not in the round
        out.update({"sigma_prior": prior} if len(priors) > 1 else {})
        out.update({"timebase": base} if len(bases) > 1 else {})
        if len(priors) > 1:
            out["max_modes"] = 1
            if s["max_modes"] > 1:
                key, change = config(prior, base)
                [with_modes] = score({f"{key}, max_modes {s['max_modes']}": {
                    **change, "max_modes": s["max_modes"], "max_rounds": 2}})
                out["max_modes"] = s["max_modes"] if with_modes < best else 1
    key, change = config(prior, base)
    if todo_alpha:
        candidates = {key + ("" if a == MAGNITUDE_START else f", magnitude_prior {a:g}"):
                      {**change, "magnitude_prior": a} for a in MAGNITUDE_PRIORS}
        errors = score(candidates)
        out["magnitude_prior"] = MAGNITUDE_PRIORS[int(np.argmin(errors))]
        key, change = list(candidates.items())[int(np.argmin(errors))]
    if len(variants) > 1:
        score({key: change})         # refitted only if not scored (fit_dam asks when other choices are left)
        e = dict(zip(variants, by_error[key]))
        b = min(synth_b, key=lambda b: e[b, False])
        out.update({"boundary_error": b} if len(errors_b) > 1 else {})
        named = {x: key + ("" if x == 0.0 else f", boundary_error {x:g}") for x, _ in variants}
        scores.update({named[x]: e[x, False] for x in named if x != 0.0})
        if todo_closure:
            out["closure"] = True if e[b, True] < e[b, False] else "rig"
            scores[named[b] + ", closure"] = e[b, True]
    return out, scores


def refit_errors(alignments, curves, folds, candidates: dict, fit, n_jobs=None, variants=((0.0, False),)) -> dict:
    """``{key: held-out errors}`` of ``fit`` with each candidate's settings over the folds (see
    :func:`choose_by_refits`), a tuple of one per variant synthesized with (:func:`fold_error`):
    every (candidate, fold) refit is one task, run by ``n_jobs`` processes (None or 1: in this
    one), summed in fold order, so the result does not depend on them."""
    from joblib import Parallel, delayed

    values = np.vstack([c.values for c in curves])
    weights = control_weights(values)
    total = max(float(np.nansum((values - np.nanmean(values, axis=0)) ** 2 * weights)), 1e-300)
    tasks = [(key, f) for key in candidates for f in range(int(folds.max()) + 1)]
    errors = Parallel(n_jobs=n_jobs)(delayed(fold_error)(alignments, curves, folds, f, candidates[key], fit, weights,
                                                         variants) for key, f in tasks)
    out = {key: np.zeros(len(variants)) for key in candidates}
    for (key, _), e in zip(tasks, errors):
        out[key] += e
    return {key: tuple(float(v) for v in e / total) for key, e in out.items()}


@one_blas_thread
def fold_error(alignments, curves, folds, f: int, settings: dict, fit, weights, variants=((0.0, False),)) -> np.ndarray:
    """``(len(variants),)`` weighted squared errors on fold ``f``'s takes of ``fit`` trained with
    ``settings`` on the others, synthesized with each of ``variants``, ``(boundary error, closure)``:
    from their phones re-estimated with that boundary error, with the bilabials' closure the refit
    learned or without it (with one BLAS thread, also in a worker process, which does not inherit
    the training's limit)."""
    import copy
    import warnings

    from dam.checks import UnseenPhoneWarning
    from dam.synthesis.synth import synthesize

    rest = [i for i in range(len(curves)) if folds[i] != f]
    m = fit([alignments[j] for j in rest], [curves[j] for j in rest], **settings)
    error = np.zeros(len(variants))
    for i, (b, closure) in enumerate(variants):
        mb = copy.copy(m)
        mb.settings = {**m.settings, "boundary_error": b}
        if not closure:
            mb.closure = mb.seal = None
        for j in np.flatnonzero(folds == f):
            with warnings.catch_warnings():   # a fold's phones its training folds lack: the user's data is not at fault
                warnings.simplefilter("ignore", UnseenPhoneWarning)
                pred = synthesize(mb, alignments[j], curves[j].fps).values[:curves[j].n_frames]
            error[i] += float(np.nansum((pred - curves[j].values[:len(pred)]) ** 2 * weights))
    return error
