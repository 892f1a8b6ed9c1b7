"""A trained DAM: the arrays of every phone's modes, animemes and dominance widths.

============  ==================================  =============================================
name          shape                               meaning
============  ==================================  =============================================
n_modes       (n_phones,) int64                   modes of each trained phone
coef          (n_units, n_controls, degree+1)     animeme coefficients, unit = phone-major mode
sigma         (n_phones, n_controls)              dominance width σ per phone and control (before the centre)
sigma_after   (n_phones, n_controls)              the width after the centre (``sigma``: one width)
magnitude     (n_phones, n_controls)              dominance magnitude α per phone and control (1: none)
context_cost  (n_phones, n_classes, n_classes, G)  ``E_c = −log P(g | p, prev, next)``, inf = no mode
counts        (n_phones,) int64                   training occurrences of each phone
============  ==================================  =============================================
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from dam.errors import DamError
from dam.model.animeme import joint_derivatives
from dam.model.modes import CLASSES
from dam.phones.arpabet import PHONES

__all__ = ["DamModel"]


#: The names of the closure's arrays in a model file (:mod:`dam.model.closure`)
CLOSURE_ARRAYS = ("closure_key", "closure_axis", "closure_hold")
#: The names of the lips' seal's arrays in a model file (:func:`dam.model.closure.lip_seal`)
SEAL_ARRAYS = ("seal_centre", "seal_projector")
#: The names of the duration prior's arrays in a model file (:mod:`dam.phones.boundaries`)
DURATION_ARRAYS = ("duration_mean", "duration_spread")


class DamModel:
    """Trained Dominated Animeme Models of every phone (the arrays of the module's table).

    Parameters
    ----------
    controls : sequence of str, n_controls
    phones : sequence of str, n_phones, the trained phones
    n_modes, coef, sigma, context_cost, counts : arrays, see the module docstring
    magnitude : (n_phones, n_controls), optional; default all 1 (DESIGN.md's dominance)
    sigma_after : (n_phones, n_controls), optional; default ``sigma`` (DESIGN.md's symmetric dominance)
    closure : (key, axis, hold), optional
        The bilabials' closure (:func:`dam.model.closure.closure_keys`: ``(n_phones, n_controls)``
        twice, ``(n_phones,)``); None: synthesis does not enforce it.
    seal : (centre, projector), optional
        The lips' seal of every bilabial, after its key (:func:`dam.model.closure.lip_seal`:
        ``(n_controls,)``, ``(n_controls, n_controls)``); None: synthesis does not enforce it.
    durations : (mean, spread), optional
        Each phone's duration prior from the training phones (:func:`dam.phones.boundaries.duration_stats`,
        ``(n_phones,)`` twice, NaN for none), which synthesis re-estimates the boundaries with where
        the settings' ``boundary_error`` is above 0; None: the phones as given.
    fps : float, training frame rate
    settings : dict, the training settings: every parameter of :class:`dam.DAM`
    training : dict, training statistics (error per control, iterations, time, cross-validated choices)
    """

    def __init__(self, *, controls, phones, n_modes, coef, sigma, context_cost, counts, fps: float,
                 settings: Mapping, training: Mapping | None = None, magnitude=None, sigma_after=None,
                 closure=None, seal=None, durations=None):
        self.controls = tuple(str(c) for c in controls)
        self.phones = tuple(str(p) for p in phones)
        self.n_modes = np.asarray(n_modes, dtype=np.int64)
        self.coef = np.asarray(coef, dtype=np.float64)
        self.sigma = np.asarray(sigma, dtype=np.float64)
        self.magnitude = np.ones_like(self.sigma) if magnitude is None else np.asarray(magnitude, dtype=np.float64)
        self._sigma_after = None if sigma_after is None else np.asarray(sigma_after, dtype=np.float64)
        self.context_cost = np.asarray(context_cost, dtype=np.float64)
        self.closure = None if closure is None else tuple(np.asarray(a, dtype=np.float64) for a in closure)
        self.seal = None if seal is None else tuple(np.asarray(a, dtype=np.float64) for a in seal)
        self.durations = None if durations is None else tuple(np.asarray(a, dtype=np.float64) for a in durations)
        self.counts = np.asarray(counts, dtype=np.int64)
        self.fps = float(fps)
        self.settings = dict(settings)
        self.training = dict(training or {})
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
                  "magnitude": (self.magnitude, (P, K)), "sigma_after": (self.sigma_after, (P, K)),
                  "context_cost": (self.context_cost, (P, len(CLASSES), len(CLASSES), G)),
                  "counts": (self.counts, (P,))}
        for name, (a, shape) in expect.items():
            if a.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, a.shape)):
                raise DamError(f"{name} must have shape {tuple('*' if n is None else n for n in shape)}, "
                               f"got {a.shape}")
        if not np.isfinite(self.coef).all():
            raise DamError("coef must be finite")
        for name in ("sigma", "sigma_after", "magnitude"):
            a = getattr(self, name)
            if not (np.isfinite(a).all() and (a > 0).all()):
                raise DamError(f"{name} must be finite and {name} > 0")
        if self.closure is not None:
            if len(self.closure) != 3:
                raise DamError(f"closure must be (key, axis, hold), got {len(self.closure)} arrays")
            for name, a, shape in zip(CLOSURE_ARRAYS, self.closure, ((P, K), (P, K), (P,))):
                if a.shape != shape:
                    raise DamError(f"{name} must have shape {shape}, got {a.shape}")
            key, axis, hold = self.closure
            if np.isinf(key).any() or (axis[np.isnan(key)] != 0).any() or not (
                    np.isfinite(axis).all() and np.isfinite(hold).all() and (hold >= 0).all()):
                raise DamError("closure_key must be finite or NaN (a control not held), closure_axis finite "
                               "and 0 where the key is NaN, closure_hold >= 0")
        if self.seal is not None:
            if len(self.seal) != 2:
                raise DamError(f"seal must be (centre, projector), got {len(self.seal)} arrays")
            for name, a, shape in zip(SEAL_ARRAYS, self.seal, ((K,), (K, K))):
                if a.shape != shape:
                    raise DamError(f"{name} must have shape {shape}, got {a.shape}")
            Q = self.seal[1]
            if not (all(np.isfinite(a).all() for a in self.seal) and np.allclose(Q @ Q, Q, atol=1e-8)):
                raise DamError("seal_centre and seal_projector must be finite, seal_projector a projector (Q Q = Q)")
        if self.durations is not None:
            if len(self.durations) != 2 or any(a.shape != (P,) for a in self.durations):
                raise DamError(f"durations must be (mean, spread), each of shape ({P},)")
            if any(np.isinf(a).any() or (a[np.isfinite(a)] < 0).any() for a in self.durations):
                raise DamError("duration_mean and duration_spread must be >= 0 or NaN (no prior)")
        if np.isnan(self.context_cost).any():
            raise DamError("context_cost contains NaN")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise DamError(f"fps must be positive, got {self.fps}")

    @property
    def log_magnitude(self):
        """(n_phones, n_controls) ``log α``, or None where every α is 1 (the DAM without magnitudes)."""
        return None if np.all(self.magnitude == 1.0) else np.log(self.magnitude)

    @property
    def sigma_after(self) -> np.ndarray:
        """(n_phones, n_controls) the widths after the centres (``sigma`` itself where there is one width)."""
        return self.sigma if self._sigma_after is None else self._sigma_after

    @property
    def widths_after(self):
        """(n_phones, n_controls) the widths after the centres, or None: one width (``sigma``) on both sides."""
        return self._sigma_after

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
            self._joints = joint_derivatives(self.coef, clamp=self.settings["clamp"])
        return self._joints

    def __repr__(self) -> str:
        return (f"DamModel({len(self.phones)} phones, {self.n_units} modes, {len(self.controls)} controls, "
                f"degree {self.degree})")
