"""The :class:`DAM` estimator (Chen et al.): per phone, modes of polynomial animemes weighted by
dominance functions, trained by EM (:mod:`dam.model.train`); synthesis picks modes by A* and
concatenates (:mod:`dam.synthesis`). Its model file is kind ``dam`` (:mod:`dam.model.file`):
the header holds the control names, the phone set, the training frame rate, the training
settings, the training error and the cross-validated choices, beside the arrays of
:class:`dam.model.fitted.DamModel`; ``dam info MODEL.npz`` prints them.
"""

from __future__ import annotations

from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import check_is_fitted

from crossmap.describe import describe
from crossmap.validation import check_params

from dam.checks import one_blas_thread, training_range
from dam.errors import DamError
from dam.model.closure import sealed_phones
from dam.model.file import header, register_model
from dam.model.fitted import CLOSURE_ARRAYS, DURATION_ARRAYS, SEAL_ARRAYS, DamModel
from dam.model.modes import CLASSES
from dam.model.train import fit_dam
from dam.phones.arpabet import BILABIALS

__all__ = ["DAM", "CV_SELECTED"]

#: The parameters ``benchmarks/dam_select.py`` chose by validation inside the default corpus's
#: training split (a heavier-tailed dominance and one mode per phone, benchmarks/RESULTS.md); the
#: demo and ``dam train --params`` examples use them.
CV_SELECTED = {"exponent": 0.6, "clamp": 0.0, "max_modes": 1}

_POSITIVE = Interval(Real, 0, None, closed="neither")
_NONNEGATIVE = Interval(Real, 0, None, closed="left")
_COUNT = Interval(Integral, 1, None, closed="left")


class DAM(BaseEstimator):
    """Dominated Animeme Models of every phone, for lip-sync.

    Parameters
    ----------
    degree : int >= 0
        Animeme polynomial degree ``M``.
    max_modes : int >= 1
        Most modes per phone; ``min_occurrences`` occurrences at least per mode.
    eps, delta, centre, exponent, clamp, cutoff : float
        The dominance and concatenation constants of DESIGN.md section 4 (ε, δ, centre, exponent,
        ``U`` of the animeme's clamped ``u``, the dominance below which a phone is ignored).
    w_c, w_s : float >= 0
        Weights of the context and smoothness costs of the animeme graph.
    rho : float >= 0
        Relative ridge of the E-step's normal equations.
    sigma_init, sigma_min, sigma_max : float > 0
        Dominance widths: the start and the bounds of Gauss–Newton.
    tol, max_iter : float, int
        EM stops when the residual's relative decrease is below ``tol``, or after ``max_iter``.
    max_rounds, round_iter, reassign_tol : int, int, float
        Hard EM over modes: rounds, EM iterations between reassignments, and the fraction of
        occurrences changing mode below which the assignment is stable.
    smoothing, backoff : float > 0
        Additive smoothing and back-off weight of the context statistics ``P(g | p, context)``.
    n_samples : int >= 1
        Samples per occurrence of the curves clustered into modes.
    random_state : int
        Seed of the mode clustering and of the cross-validation folds.
    shrink_level, shrink_shape : float >= 0 or None
        Strengths (seconds of data) of the animemes' shrinkage toward their phone's mean level and
        toward flat shapes (:mod:`dam.model.shrinkage`); None: chosen per control by grouped
        cross-validation over the takes (:func:`dam.model.selection.choose_shrinkage`).
    kappa : float > 0
        Prior weight, in occurrences, that pulls each phone's mean toward its viseme class's.
    sigma_prior : float >= 0 or None
        Strength (seconds of data) of the log-normal prior on the dominance widths, which pulls
        each phone's toward its viseme class's mean width, and that toward every phone's
        (:func:`dam.model.shrinkage.class_anchors`), 0 for none; None: chosen, with whether modes
        lower the held-out error, by refitting folds of takes
        (:func:`dam.model.selection.choose_by_refits`).
    silence_weight : float >= 0
        Weight of training frames in silence more than 0.1 s from speech.
    short_pause : float >= 0
        Seconds: a pause between two speech phones shorter than this is given to them, half each,
        in training and synthesis (:func:`dam.phones.alignment.without_short_pauses`): a forced
        aligner splits such pauses out between words where the mouth does not rest, and as
        silence they pull it toward rest (through the measurement channel NRMSE 0.4-1.4% lower at
        5-80 takes; no such pause in the clean corpora; benchmarks/RESULTS.md). 0: every pause kept.
    cv_folds : int >= 1
        Folds of the shrinkage's cross-validation.
    magnitude : bool
        Learn a dominance magnitude ``α_{p,k}`` per phone and control (Cohen–Massaro's; a phone can
        then dominate its neighbours more than they dominate it), jointly with σ in the M-step, with
        a log-normal prior toward its viseme class's (``magnitude_prior``; a class's phones
        coarticulate alike); False: DESIGN.md's dominance, every phone equally strong at its centre.
    magnitude_prior : float >= 0 or None
        Strength (seconds of data) of the prior on ``log α``; None: chosen by refitting folds
        of takes (:func:`dam.model.selection.choose_by_refits`; it chose the default, 1, at 40 and 80
        takes, and costs 2.5x the training time).
    timebase : float in [0, 1] or None
        Where the dominance's fall-off is measured: 0 in the phone's own duration (the paper's local
        time), 1 in seconds (as Cohen–Massaro's), between them ``|t_j − c| (d_j / 0.1 s)^timebase``
        (:func:`dam.model.dominance.time_scale`). In local time a short phone's reach shrinks with
        its duration, so an aligner's boundary error moves it most where it is shortest. None (the
        default): chosen among 0.5 and 1 by refitting folds of takes with the prior on σ
        (:func:`dam.model.selection.choose_by_refits`): on the virtual actor it keeps 0.5 with true
        phones and takes 1 from 20 takes of aligned ones, 0.6-0.9% lower NRMSE there (benchmarks/RESULTS.md).
    asymmetric : bool
        Different widths before and after each phone's centre (anticipation and carry-over, as
        Cohen–Massaro's ``θ←, θ→``), both under the prior on σ; off by default: on the virtual
        actor it did not lower the held-out error (benchmarks/RESULTS.md).
    closure : bool, "rig" or None
        True: every bilabial's synthesized curves close at least as far as the mean of its training
        occurrences' closures, the controls the closures pin (the lips, the jaw; not spreading
        and rounding, which follow the context) held at that key over a window where they do not
        (:mod:`dam.model.closure`), for the bilabials the trained model does not close by itself
        (least squares on an aligner's phones blurs the closures away); then every bilabial's
        frames (a keyed one's over its hold window) go onto the combinations of controls every
        training closure holds (the seal: the lips and the jaw brought together by the least
        change). Given a rig at synthesis, its lips are brought together instead, over the same
        windows (:mod:`dam.synthesis.contact`, :func:`dam.synthesis.synth.own_closure`).
        ``"rig"``: only that, bare curves left as the dominances give them. False: the paper's
        DAM, none of these. None (the default): True or ``"rig"``, chosen by the refitted folds
        (:func:`dam.model.selection.choose_by_refits`), True where the keys and seal lower the
        held-out error of the curves themselves (True, unvalidated, where no folds are refitted:
        the priors and the timebase given, or a single take). They seldom do when the phones come
        from an aligner: an aligner's late phone holds the key on frames already opening. On short
        clips of video-tracked lip opening and mouth width the folds chose ``"rig"``, and True
        would have cost 3.5-4.9% z-RMSE (``benchmarks/dam_video_clips.py``).
    boundary_error : float >= 0 or None
        Seconds: the error of the phone boundaries synthesized from. Above 0 they are re-estimated
        under each phone's duration prior from the training phones (:mod:`dam.phones.boundaries`),
        as an aligner's should be; 0: the phones as given (true ones). None (the default): chosen
        among :data:`dam.model.selection.BOUNDARY_ERRORS` by the refitted folds (the phones as given
        when they do not run): through the measurement channel at 40 and 80 takes they take 20 ms,
        0.2% / 0.4% lower NRMSE; with true phones none (benchmarks/RESULTS.md). Offline synthesis only:
        live synthesis has no later boundaries to weigh a phone's with.
    n_jobs : int >= 1 or None
        Processes for the refits of the selection (:func:`dam.model.selection.choose_by_refits`)
        and for the EM of the controls, which are independent (None: 1); the model is the same
        whatever their number.

    DESIGN.md section 4's numbers are the starting points; these defaults differ, each measured on
    the virtual actor (benchmarks/RESULTS.md, issue 15): one mode (modes drawn independently of the
    context cannot be predicted; with ``max_modes > 1`` the refitted cross-validation keeps them
    only where they lower the held-out error), the animeme on its own phone only (``clamp`` 0),
    ``exponent`` 1 (heavier tails, like the ones Cohen-Massaro fits), ``max_iter`` 30 (at 25 fps
    with 30 ms boundary error); and, through the measurement channel at 30 fps, a magnitude ``α``
    per phone and control, the fall-off measured halfway between local time and seconds or in
    seconds (``timebase`` chosen by the refitted cross-validation), and a ``cutoff`` of 1e-2,
    which bounds the reach that strong phones and heavy tails would otherwise have (at 40 takes it cost
    0.05% NRMSE against 1e-3 and saved a third of the training time); the bilabial ``closure``
    chosen by the refitted folds, a rig's lips brought together over the keys' hold windows (on
    eight corpora 94.4-100% of the bilabials closed at every size through the channel, 100% clean,
    NRMSE up to 8% lower than with the keys and seal before the contact); and ``short_pause``.

    Attributes
    ----------
    model_ : DamModel
    controls_ : tuple of str
    """

    _parameter_constraints = {
        "degree": [Interval(Integral, 0, None, closed="left")], "max_modes": [_COUNT], "min_occurrences": [_COUNT],
        "eps": [_POSITIVE], "delta": [_POSITIVE], "centre": [Interval(Real, 0, 1, closed="both")],
        "exponent": [_POSITIVE], "clamp": [_NONNEGATIVE], "cutoff": [Interval(Real, 0, 1, closed="neither")],
        "w_c": [_NONNEGATIVE], "w_s": [_NONNEGATIVE], "rho": [_NONNEGATIVE], "sigma_init": [_POSITIVE],
        "sigma_min": [_POSITIVE], "sigma_max": [_POSITIVE], "tol": [_POSITIVE], "max_iter": [_COUNT],
        "max_rounds": [_COUNT], "round_iter": [_COUNT], "reassign_tol": [Interval(Real, 0, 1, closed="both")],
        "smoothing": [_POSITIVE], "backoff": [_POSITIVE], "n_samples": [_COUNT],
        "random_state": [Interval(Integral, 0, None, closed="left")], "shrink_level": [_NONNEGATIVE, None],
        "shrink_shape": [_NONNEGATIVE, None], "kappa": [_POSITIVE], "sigma_prior": [_NONNEGATIVE, None],
        "silence_weight": [_NONNEGATIVE], "short_pause": [_NONNEGATIVE], "cv_folds": [_COUNT], "magnitude": ["boolean"],
        "magnitude_prior": [_NONNEGATIVE, None], "timebase": [Interval(Real, 0, 1, closed="both"), None],
        "asymmetric": ["boolean"], "closure": ["boolean", StrOptions({"rig"}), None],
        "boundary_error": [Interval(Real, 0, 1, closed="both"), None],
        "n_jobs": [Interval(Integral, 1, None, closed="left"), None],
    }

    def __init__(self, *, degree=3, max_modes=1, min_occurrences=10, eps=1e-4, delta=1e-12, centre=0.5,
                 exponent=1.0, clamp=0.0, cutoff=1e-2, w_c=1000.0, w_s=1.0, rho=1e-6, sigma_init=0.5,
                 sigma_min=0.05, sigma_max=3.0, tol=1e-4, max_iter=30, max_rounds=8, round_iter=3,
                 reassign_tol=0.025, smoothing=1.0, backoff=2.0, n_samples=5, random_state=0, shrink_level=None,
                 shrink_shape=None, kappa=2.0, sigma_prior=None, silence_weight=1.0, short_pause=0.1, cv_folds=5,
                 magnitude=True, magnitude_prior=1.0, timebase=None, asymmetric=False, closure=None,
                 boundary_error=None, n_jobs=None):
        self.degree, self.max_modes, self.min_occurrences = degree, max_modes, min_occurrences
        self.eps, self.delta, self.centre, self.exponent = eps, delta, centre, exponent
        self.clamp, self.cutoff, self.w_c, self.w_s, self.rho = clamp, cutoff, w_c, w_s, rho
        self.sigma_init, self.sigma_min, self.sigma_max = sigma_init, sigma_min, sigma_max
        self.tol, self.max_iter, self.max_rounds = tol, max_iter, max_rounds
        self.round_iter, self.reassign_tol = round_iter, reassign_tol
        self.smoothing, self.backoff, self.n_samples, self.random_state = smoothing, backoff, n_samples, random_state
        self.shrink_level, self.shrink_shape, self.kappa = shrink_level, shrink_shape, kappa
        self.sigma_prior, self.silence_weight, self.cv_folds = sigma_prior, silence_weight, cv_folds
        self.short_pause = short_pause
        self.magnitude, self.magnitude_prior, self.timebase = magnitude, magnitude_prior, timebase
        self.asymmetric, self.closure, self.n_jobs = asymmetric, closure, n_jobs
        self.boundary_error = boundary_error

    @one_blas_thread
    def fit(self, X, y, *, progress: bool = False) -> "DAM":
        """Train on takes: ``X`` their phone alignments, ``y`` their control curves (crossmap.Curves).

        ``progress`` shows a bar over the EM of each control and round (stderr).
        """
        check_params(self, DamError)
        if not self.sigma_min <= self.sigma_init <= self.sigma_max:
            raise DamError(f"sigma_init must lie in [sigma_min, sigma_max] = [{self.sigma_min}, {self.sigma_max}], "
                           f"got {self.sigma_init}")
        y = list(y)
        self.model_ = fit_dam(X, y, progress=progress, **self.get_params())
        self.controls_ = self.model_.controls
        self.training_range_ = training_range(y, self.controls_)
        return self

    def predict(self, alignment, fps: float | None = None, *, rig=None, ranges=None):
        """Curves (crossmap.Curves, the training controls) for ``alignment`` at ``fps`` (default: training fps).

        ``rig`` or ``ranges`` ({control: (lo, hi)}) clip the controls to the target's ranges; on a
        rig the lips also meet over every bilabial (:mod:`dam.synthesis.contact`) unless the model
        was trained with ``closure=False``.
        """
        from dam.synthesis.synth import synthesize

        check_is_fitted(self)
        return synthesize(self.model_, alignment, fps, rig=rig, ranges=ranges,
                          trained_range=getattr(self, "training_range_", None))


def _to_arrays(est: DAM):
    m = est.model_
    meta = {"controls": list(m.controls), "phones": list(m.phones), "fps": m.fps, "classes": list(CLASSES),
            "settings": m.settings, "training": m.training}
    arrays = {"n_modes": m.n_modes, "coef": m.coef, "sigma": m.sigma, "context_cost": m.context_cost,
              "counts": m.counts}
    if m.log_magnitude is not None:     # files without it are read as α = 1
        arrays["magnitude"] = m.magnitude
    if m.widths_after is not None:      # files without it are read as one width
        arrays["sigma_after"] = m.sigma_after
    if m.closure is not None:           # files without it synthesize without the closure
        arrays.update(zip(CLOSURE_ARRAYS, m.closure))
    if m.seal is not None:              # files without it synthesize without the seal
        arrays.update(zip(SEAL_ARRAYS, m.seal))
    if m.durations is not None:         # files without it synthesize from the phones as given
        arrays.update(zip(DURATION_ARRAYS, m.durations))
    return meta, arrays


def _from_arrays(est: DAM, meta, a) -> DAM:
    if list(meta.get("classes", CLASSES)) != list(CLASSES):
        raise DamError(f"dam model context classes {meta.get('classes')} differ from this dam's {list(CLASSES)}")
    # settings a model file predates take their defaults; a version 1 file trained without shrinkage
    # and without a prior on sigma (recorded as 0, not as today's cross-validated defaults)
    settings = dict(meta.get("settings", {}))
    if meta.get("model_format_version") == 1:
        settings = {"shrink_level": 0.0, "shrink_shape": 0.0, "sigma_prior": 0.0, **settings}
    # settings a file predates: what the DAM then did (one width, the fall-off in local time)
    settings = {**DAM().get_params(), "timebase": 0.0, "asymmetric": False, "closure": False, "short_pause": 0.0,
                "boundary_error": 0.0,
                **settings}
    est.set_params(**{k: settings[k] for k in ("timebase", "asymmetric", "closure", "short_pause", "boundary_error")
                      if k not in meta.get("params", {})})         # a chosen timebase stays None among the params
    est.model_ = DamModel(controls=header(meta, "controls"), phones=header(meta, "phones"), n_modes=a["n_modes"],
                          coef=a["coef"], sigma=a["sigma"], context_cost=a["context_cost"], counts=a["counts"],
                          fps=header(meta, "fps"), settings=settings, training=meta.get("training", {}),
                          magnitude=a["magnitude"] if "magnitude" in a else None,
                          sigma_after=a["sigma_after"] if "sigma_after" in a else None,
                          closure=tuple(a[n] for n in CLOSURE_ARRAYS) if CLOSURE_ARRAYS[0] in a else None,
                          seal=tuple(a[n] for n in SEAL_ARRAYS) if SEAL_ARRAYS[0] in a else None,
                          durations=tuple(a[n] for n in DURATION_ARRAYS) if DURATION_ARRAYS[0] in a else None)
    est.controls_ = est.model_.controls
    return est


register_model("dam", DAM, _to_arrays, _from_arrays)


@describe.register
def _(est: DAM) -> dict:
    """What ``dam info MODEL.npz`` prints: the model's size, its settings, per control the
    cross-validated shrinkage and its score, and the refitted folds' errors of the candidates."""
    from dam.synthesis.synth import closure_setting

    check_is_fitted(est)
    m = est.model_
    s = m.settings
    out = {"kind": "dam", "n_controls": len(m.controls), "n_phones": len(m.phones), "n_modes": m.n_units,
           "fps": m.fps, "degree": m.degree,
           "dominance": {k: s[k] for k in ("exponent", "centre", "clamp", "sigma_prior", "cutoff", "magnitude",
                                           "timebase", "asymmetric", "closure")},
           "pauses": {"short_pause": s.get("short_pause", 0.0), "silence_weight": s["silence_weight"]},
           "boundary_error": s.get("boundary_error", 0.0),
           "training": {k: m.training[k] for k in ("n_takes", "n_frames", "seconds") if k in m.training}}
    selection = m.training.get("selection")
    if selection:
        out["selection"] = {c: f"level {v['shrink_level']:g} s, shape {v['shrink_shape']:g} s, "
                               f"CV RMSE {v.get('cv_rmse', float('nan')):.4g} (unshrunk "
                               f"{v.get('cv_rmse_unshrunk', float('nan')):.4g}, flat means "
                               f"{v.get('cv_rmse_flat_means', float('nan')):.4g})" for c, v in selection.items()}
    else:
        out["shrinkage"] = {"level": s["shrink_level"], "shape": s["shrink_shape"]}
    if m.closure is not None or m.seal is not None:
        keyed = [] if m.closure is None else [m.phones[p]
                                              for p in np.flatnonzero(np.isfinite(m.closure[0]).any(axis=1))]
        sealed = [m.phones[p] for p in np.flatnonzero(sealed_phones(m.phones))] if m.seal is not None else []
        out["bilabials"] = {"keyed": keyed, "sealed": sealed,
                            "neither": [p for p in m.phones if p in BILABIALS and p not in keyed + sealed],
                            "seal_combinations": 0 if m.seal is None else int(round(np.trace(m.seal[1]))),
                            # where the keys and seal go (dam.synthesis.synth.own_closure)
                            "applied": ("to bare curves; on a rig its contact over the keys' holds instead"
                                        if closure_setting(m) is True
                                        else "on a rig only, its contact over the keys' holds")}
    refits = m.training.get("refit_cv")
    if refits:       # the refitted folds' held-out errors, relative to the curves' variance
        out["refit_cv"] = {candidate: round(float(e), 5) for candidate, e in refits.items()}
    return out
