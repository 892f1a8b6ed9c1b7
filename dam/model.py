"""The trained DAM, the :class:`DAM` estimator, and the model file of every lip-sync estimator.

A model file is a crossmap NPZ file (``allow_pickle=False``): a JSON ``meta`` entry and numeric
arrays. ``meta`` holds ``kind`` (``dam``, ``cohen_massaro`` or ``mmm``), crossmap's container
``format_version`` and, from this module, ``model_format_version``, the estimator's parameters,
the control names, the phone set, the training frame rate, the training settings and the training
error. The kinds are registered with :func:`crossmap.io.npz.register_kind`, so
``crossmap.load("m.npz")`` returns the fitted estimator.

DAM arrays:

============  ==================================  =============================================
name          shape                               meaning
============  ==================================  =============================================
n_modes       (n_phones,) int64                   modes of each trained phone
coef          (n_units, n_controls, degree+1)     animeme coefficients, unit = phone-major mode
sigma         (n_phones, n_controls)              dominance width σ per phone and control
context_cost  (n_phones, n_classes, n_classes, G)  ``E_c = −log P(g | p, prev, next)``, inf = no mode
counts        (n_phones,) int64                   training occurrences of each phone
value_range   (n_controls, 2)                     lowest and highest training value of each control
                                                  (version 2; synthesis stays inside it)
============  ==================================  =============================================

Version 2 added ``value_range`` and the cross-validated choices in ``training["selection"]``;
version 1 files are still read (they synthesize without the range clip).
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
from sklearn.base import BaseEstimator

from crossmap.describe import describe
from crossmap.errors import FormatError
from crossmap.io import npz

from .checks import one_blas_thread
from .errors import DamError
from .phones import PHONES
from .modes import CLASSES
from .train import DEFAULTS, fit_dam

__all__ = ["MODEL_FORMAT_VERSION", "DamModel", "DAM", "save_model", "load_model", "check_fitted", "check_controls"]

MODEL_FORMAT_VERSION = 2


class DamModel:
    """Trained Dominated Animeme Models of every phone (the arrays of the module's table).

    Parameters
    ----------
    controls : sequence of str, n_controls
    phones : sequence of str, n_phones, the trained phones
    n_modes, coef, sigma, context_cost, counts : arrays, see the module docstring
    fps : float, training frame rate
    settings : dict, the training settings (:data:`dam.train.DEFAULTS`)
    training : dict, training statistics (error per control, iterations, time, cross-validated choices)
    value_range : (n_controls, 2), optional; synthesized values are clipped to it
    """

    def __init__(self, *, controls, phones, n_modes, coef, sigma, context_cost, counts, fps: float,
                 settings: Mapping, training: Mapping | None = None, value_range=None):
        self.controls = tuple(str(c) for c in controls)
        self.phones = tuple(str(p) for p in phones)
        self.n_modes = np.asarray(n_modes, dtype=np.int64)
        self.coef = np.asarray(coef, dtype=np.float64)
        self.sigma = np.asarray(sigma, dtype=np.float64)
        self.context_cost = np.asarray(context_cost, dtype=np.float64)
        self.counts = np.asarray(counts, dtype=np.int64)
        self.fps = float(fps)
        self.settings = {**DEFAULTS, **dict(settings)}
        self.training = dict(training or {})
        self.value_range = None if value_range is None else np.asarray(value_range, dtype=np.float64)
        self._check()
        self.unit_offset = np.r_[0, np.cumsum(self.n_modes)[:-1]].astype(np.int64)
        self.class_index = {c: i for i, c in enumerate(CLASSES)}
        self._joints = None

    def _check(self) -> None:
        P, K = len(self.phones), len(self.controls)
        if len(set(self.controls)) != K or K == 0:
            raise DamError(f"controls must be unique and non-empty, got {list(self.controls)}")
        bad = [p for p in self.phones if p not in PHONES]
        if bad or len(set(self.phones)) != P or P == 0:
            raise DamError(f"phones must be unique ARPAbet/SIL labels, got {list(self.phones)}")
        if self.n_modes.shape != (P,) or (self.n_modes < 1).any():
            raise DamError(f"n_modes must be ({P},) positive, got shape {self.n_modes.shape}")
        n_units, G = int(self.n_modes.sum()), int(self.n_modes.max())
        expect = {"coef": (self.coef, (n_units, K, None)), "sigma": (self.sigma, (P, K)),
                  "context_cost": (self.context_cost, (P, len(CLASSES), len(CLASSES), G)),
                  "counts": (self.counts, (P,))}
        for name, (a, shape) in expect.items():
            if a.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, a.shape)):
                raise DamError(f"{name} must have shape {tuple('*' if n is None else n for n in shape)}, "
                               f"got {a.shape}")
        if not (np.isfinite(self.coef).all() and np.isfinite(self.sigma).all() and (self.sigma > 0).all()):
            raise DamError("coef and sigma must be finite, sigma > 0")
        if self.value_range is not None and (self.value_range.shape != (K, 2) or not np.isfinite(
                self.value_range).all() or (self.value_range[:, 0] > self.value_range[:, 1]).any()):
            raise DamError(f"value_range must be ({K}, 2) finite with lo <= hi, got shape {self.value_range.shape}")
        if np.isnan(self.context_cost).any():
            raise DamError("context_cost contains NaN")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise DamError(f"fps must be positive, got {self.fps}")

    @property
    def degree(self) -> int:
        return self.coef.shape[-1] - 1

    @property
    def n_units(self) -> int:
        return self.coef.shape[0]

    @property
    def joints(self):
        """(start, end): animeme values and derivatives at ``u = 0, 1`` of every unit (cached)."""
        if self._joints is None:
            from .search import joint_derivatives

            self._joints = joint_derivatives(self.coef, clamp=self.settings["clamp"])
        return self._joints

    def __repr__(self) -> str:
        return (f"DamModel({len(self.phones)} phones, {self.n_units} modes, {len(self.controls)} controls, "
                f"degree {self.degree})")


def check_fitted(estimator, attribute: str) -> None:
    if not hasattr(estimator, attribute):
        raise DamError(f"this {type(estimator).__name__} is not fitted yet: call fit(curves_list, alignments) "
                       f"or load a model file")


class DAM(BaseEstimator):
    """Dominated Animeme Models (Chen et al.): per phone, modes of polynomial animemes weighted by
    dominance functions, trained by EM; synthesis picks modes by A* and concatenates.

    Parameters are those of :data:`dam.train.DEFAULTS` (see :func:`dam.train.fit_dam`).

    Attributes
    ----------
    model_ : DamModel
    controls_ : tuple of str
    """

    def __init__(self, *, degree=3, max_modes=1, min_occurrences=10, eps=1e-4, delta=1e-12, centre=0.5,
                 exponent=1.0, clamp=0.0, cutoff=1e-3, w_c=1000.0, w_s=1.0, rho=1e-6, sigma_init=0.5,
                 sigma_min=0.05, sigma_max=3.0, tol=1e-4, max_iter=30, max_rounds=8, round_iter=3,
                 reassign_tol=0.025, smoothing=1.0, backoff=2.0, n_samples=5, random_state=0, shrink_level=None,
                 shrink_shape=None, kappa=2.0, sigma_prior=None, silence_weight=1.0, cv_folds=5):
        self.degree, self.max_modes, self.min_occurrences = degree, max_modes, min_occurrences
        self.eps, self.delta, self.centre, self.exponent = eps, delta, centre, exponent
        self.clamp, self.cutoff, self.w_c, self.w_s, self.rho = clamp, cutoff, w_c, w_s, rho
        self.sigma_init, self.sigma_min, self.sigma_max = sigma_init, sigma_min, sigma_max
        self.tol, self.max_iter, self.max_rounds = tol, max_iter, max_rounds
        self.round_iter, self.reassign_tol = round_iter, reassign_tol
        self.smoothing, self.backoff, self.n_samples, self.random_state = smoothing, backoff, n_samples, random_state
        self.shrink_level, self.shrink_shape, self.kappa = shrink_level, shrink_shape, kappa
        self.sigma_prior, self.silence_weight, self.cv_folds = sigma_prior, silence_weight, cv_folds

    @one_blas_thread
    def fit(self, curves_list, alignments, *, progress: bool = False) -> "DAM":
        """Train on takes: ``curves_list`` (crossmap.Curves) and their phone ``alignments``."""
        self.model_ = fit_dam(curves_list, alignments, progress=progress, **self.get_params())
        self.controls_ = self.model_.controls
        return self

    def predict(self, alignment, fps: float | None = None, *, rig=None, ranges=None):
        """Curves (crossmap.Curves, the training controls) for ``alignment`` at ``fps`` (default: training fps).

        ``rig`` or ``ranges`` ({control: (lo, hi)}) clip the controls to the target's ranges.
        """
        from .synth import synthesize

        check_fitted(self, "model_")
        return synthesize(self.model_, alignment, fps, rig=rig, ranges=ranges)


# ---------------------------------------------------------------------------------------------
# Model files


def _header(est, method_meta: dict) -> dict:
    return {"model_format_version": MODEL_FORMAT_VERSION, "params": est.get_params(), **method_meta}


def _check_header(meta: dict, kind: str) -> None:
    version = meta.get("model_format_version")
    if not isinstance(version, int):
        raise DamError(f"{kind} model file has no model_format_version")
    if version > MODEL_FORMAT_VERSION:
        raise DamError(f"{kind} model_format_version {version} is newer than this dam supports "
                       f"({MODEL_FORMAT_VERSION}); upgrade dam to read it")


def _dam_to_arrays(est: DAM):
    check_fitted(est, "model_")
    m = est.model_
    meta = _header(est, {"controls": list(m.controls), "phones": list(m.phones), "fps": m.fps,
                         "classes": list(CLASSES), "settings": m.settings, "training": m.training})
    arrays = {"n_modes": m.n_modes, "coef": m.coef, "sigma": m.sigma, "context_cost": m.context_cost,
              "counts": m.counts}
    if m.value_range is not None:
        arrays["value_range"] = m.value_range
    return meta, arrays


def _dam_from_arrays(meta, a) -> DAM:
    _check_header(meta, "dam")
    if list(meta.get("classes", CLASSES)) != list(CLASSES):
        raise DamError(f"dam model context classes {meta.get('classes')} differ from this dam's {list(CLASSES)}")
    est = DAM(**_known_params(DAM, meta.get("params", {})))
    est.model_ = DamModel(controls=header(meta, "controls"), phones=header(meta, "phones"), n_modes=a["n_modes"],
                          coef=a["coef"], sigma=a["sigma"], context_cost=a["context_cost"], counts=a["counts"],
                          fps=header(meta, "fps"),
                          settings=_v1_settings(meta), training=meta.get("training", {}),
                          value_range=a["value_range"] if "value_range" in a else None)
    est.controls_ = est.model_.controls
    return est


def _v1_settings(meta: Mapping) -> dict:
    """The file's training settings; a version 1 file's lack the shrinkage, so it trained without
    (they are recorded as 0, not as today's cross-validated defaults)."""
    settings = dict(meta.get("settings", {}))
    if meta.get("model_format_version") == 1:
        settings.setdefault("shrink_level", 0.0)
        settings.setdefault("shrink_shape", 0.0)
    return settings


def header(meta: Mapping, key: str):
    """``meta[key]``, or a clear error naming the missing header field."""
    if key not in meta:
        raise DamError(f"model header lacks {key!r}")
    return meta[key]


def _known_params(cls, params: Mapping) -> dict:
    """The saved parameters the class still takes (a newer file may carry more); JSON lists back to tuples."""
    keys = cls().get_params().keys()
    return {k: tuple(v) if isinstance(v, list) else v for k, v in dict(params).items() if k in keys}


npz.register_kind("dam", DAM, _dam_to_arrays, _dam_from_arrays)


@describe.register
def _(est: DAM) -> dict:
    """What ``dam info MODEL.npz`` prints: the model's size, its settings, and per control the
    cross-validated shrinkage and its score."""
    check_fitted(est, "model_")
    m = est.model_
    s = m.settings
    out = {"kind": "dam", "n_controls": len(m.controls), "n_phones": len(m.phones), "n_modes": m.n_units,
           "fps": m.fps, "degree": m.degree,
           "dominance": {k: s[k] for k in ("exponent", "centre", "clamp", "sigma_prior", "cutoff")},
           "training": {k: m.training[k] for k in ("n_takes", "n_frames", "seconds") if k in m.training}}
    selection = m.training.get("selection")
    if selection:
        out["selection"] = {c: f"level {v['shrink_level']:g} s, shape {v['shrink_shape']:g} s, "
                               f"CV RMSE {v.get('cv_rmse', float('nan')):.4g} (unshrunk "
                               f"{v.get('cv_rmse_unshrunk', float('nan')):.4g}, flat means "
                               f"{v.get('cv_rmse_flat_means', float('nan')):.4g})" for c, v in selection.items()}
    else:
        out["shrinkage"] = {"level": s["shrink_level"], "shape": s["shrink_shape"]}
    return out


def _register_baselines() -> None:
    from . import baselines

    for kind, cls in (("cohen_massaro", baselines.CohenMassaro), ("mmm", baselines.MMM)):
        def to_arrays(est):
            check_fitted(est, "controls_")
            meta, arrays = est._to_arrays()
            return _header(est, meta), arrays

        def from_arrays(meta, arrays, _cls=cls, _kind=kind):
            _check_header(meta, _kind)
            return _cls._from_arrays(_known_params(_cls, meta.get("params", {})), meta, arrays)

        npz.register_kind(kind, cls, to_arrays, from_arrays)


_register_baselines()


def save_model(estimator, path: str | os.PathLike) -> None:
    """Write a fitted DAM, CohenMassaro or MMM to ``path`` (.npz), atomically (same as ``crossmap.save``)."""
    import crossmap

    if type(estimator).__name__ not in ("DAM", "CohenMassaro", "MMM"):
        raise DamError(f"cannot save a {type(estimator).__name__} as a lip-sync model")
    crossmap.save(estimator, path)


def load_model(path: str | os.PathLike):
    """Read a model file written by :func:`save_model` (or ``crossmap.save``)."""
    import crossmap

    obj = crossmap.load(path)
    if type(obj).__name__ not in ("DAM", "CohenMassaro", "MMM"):
        raise FormatError(path, f"holds a {type(obj).__name__}, not a lip-sync model")
    return obj


def check_controls(estimator, names) -> None:
    """A clear error when a model's controls are not those of a target (curves or rig names)."""
    have, want = list(estimator.controls_), list(names)
    if set(have) != set(want):
        raise DamError(f"the model's controls do not match the target's: the model lacks "
                       f"{', '.join(sorted(set(want) - set(have))) or 'none'}, the target lacks "
                       f"{', '.join(sorted(set(have) - set(want))) or 'none'}")

