"""The lips meet on the target rig: bilabial closure from the rig's own lip vertices, for every method.

What the training closures hold (:mod:`dam.model.closure`) is learned from few and noisy frames:
on a fourth corpus of the virtual actor through the measurement channel, at 20 takes no seal was
found and M got no key (80.3% of the test bilabials closed), and at 80 a keyed B was left open
because the key's score counted a pressed mouth as shut over an open jaw (93.0%). A blend-shape rig
says exactly where its lips are: the gap between its paired ``lips_upper`` and ``lips_lower``
vertices is linear in the weights. So when a prediction is given the target rig
(:meth:`dam.synthesis.request.Request.curves`, the end of every estimator's ``predict``, and
streaming synthesis alike), every frame of a bilabial's window goes, by damped least squares in
the controls' own units, to where that gap is as at rest (the lips together on an ARKit rig),
before the clipping. On eight corpora of the virtual actor, after the DAM's learned closure, the
DAM then closed 94.4-100% of the test bilabials at every size, clean or through the channel
(76.4-100% before), its NRMSE within −0.5..+0.3%; Cohen–Massaro, MMM and phone-mean given the same
closed 85-100% (benchmarks/RESULTS.md, "The lips meet on the rig"). In place of the DAM's keys
and seal, over its keys' hold windows, it closes as many at NRMSE up to 8% lower
(:func:`dam.synthesis.synth.own_closure`; "The rig's contact instead of the keys"). A DAM trained
with ``closure: false`` does not get it.
"""

from __future__ import annotations

import numpy as np

from dam.errors import DamError
from dam.model.closure import sealed_frames

__all__ = ["CONTACT_DAMPING", "CONTACT_PASSES", "lip_contact", "touch_lips"]

#: Damping of the lips' contact on the rig (:func:`lip_contact`), as a share of the strongest way
#: the rig's controls open its lips: a control that moves the lips' gap much less than that (a
#: smile, a cheek puff) is left as synthesized, one that moves it much more (the jaw, mouthClose)
#: goes where the lips meet. On the virtual actor 0.02-0.2 closed the same bilabials within 0.15%
#: NRMSE (benchmarks/RESULTS.md, "The lips meet on the rig").
CONTACT_DAMPING = 0.05
#: Passes of the bounded contact (:func:`touch_lips`): each holds the controls the last left out of
#: their range at the bound and solves again for the others.
CONTACT_PASSES = 3


def lip_contact(rig, controls, *, damping: float = CONTACT_DAMPING):
    """The rig's lips brought together, for :func:`touch_lips`: the gap between the rig's paired
    ``lips_upper`` and ``lips_lower`` vertices is linear in the weights, ``g(x) = g₀ + J x`` (``J``
    the blend shapes' differences there; ``x`` a row of ``controls``, the rig's others at rest),
    and a frame moves by the change ``Δ`` that minimizes ``‖Δ‖² + ‖J (x + Δ)‖² / μ``, in the
    controls' own units, ``μ`` the share ``damping²`` of the largest eigenvalue of ``JᵀJ`` over
    all the rig's controls (:data:`CONTACT_DAMPING`): unbounded, ``Δ = −(JᵀJ + μ I)⁻¹ JᵀJ x``, and
    lips that meet as at rest move by nothing. The whole gap goes to rest, not only the opening: a
    lip roll or a funnel during a bilabial is undone too, as the lips press together.

    Parameters
    ----------
    rig : crossmap.Rig
    controls : sequence of str, n_controls, each one of the rig's
    damping : float > 0

    Returns
    -------
    (G, mu), or None where the rig has no ``lips_upper``/``lips_lower`` regions or nothing moves them:
    G : (n_controls, n_controls) float64, ``JᵀJ``
    mu : float
    """
    if not (np.isfinite(damping) and damping > 0):
        raise DamError(f"damping must be a positive number, got {damping!r}")
    if not {"lips_upper", "lips_lower"} <= set(rig.regions):
        return None
    upper, lower = rig.region("lips_upper"), rig.region("lips_lower")
    which = [rig.index(c) for c in controls]
    J = (rig.B[:, upper] - rig.B[:, lower]).reshape(rig.n_controls, -1).T       # (3 pairs, all the rig's)
    top = float(np.linalg.eigvalsh(J.T @ J)[-1])
    if not top > 0 or not J[:, which].any():
        return None
    return J[:, which].T @ J[:, which], damping ** 2 * top


def touch_lips(values, times, starts, durations, sealed, contact, hold=None, bounds=None):
    """Bring the rig's lips together (in place) over each sealed bilabial's window
    (:func:`dam.model.closure.sealed_frames`) by :func:`lip_contact`'s change, inside ``bounds``:
    a control the change takes out of its range is held at the bound and the others solved for
    again, :data:`CONTACT_PASSES` times (clipping afterwards would open the lips again: on
    ICT-FaceKit a jaw opened 0.5 closes to 0.079 cm, rest 0.074, but clipped to 0.147).

    Parameters
    ----------
    values : (n_frames, n_controls) float64, changed in place
    times : (n_frames,) seconds, increasing
    starts, durations : (n_phones,) s_j, d_j
    sealed : (n_phones,) bool, the bilabials
    contact : :func:`lip_contact`'s ``(G, mu)``
    hold : (n_phones,) seconds, optional: each occurrence's closure key's hold (0 without one)
    bounds : (n_controls, 2) float64, optional: the ranges the frames are clipped to afterwards

    Returns
    -------
    values
    """
    G, mu = contact
    inside = sealed_frames(times, starts, durations, sealed, hold)
    X = values[inside]
    A = G + mu * np.eye(len(G))
    Y = X - np.linalg.solve(A, G @ X.T).T
    held = np.zeros(X.shape, dtype=bool)        # the controls held at a bound, per frame
    for _ in range(CONTACT_PASSES if bounds is not None else 0):
        out = (Y < bounds[:, 0]) | (Y > bounds[:, 1])
        if not (out & ~held).any():
            break
        held |= out
        rows = np.flatnonzero(held.any(axis=1))
        h = held[rows]
        start = np.where(h, np.clip(Y[rows], bounds[:, 0], bounds[:, 1]), X[rows])
        # per frame, the normal equations of the free controls; a held one's row is the identity
        # and its right-hand side 0, so it stays at its bound
        system = np.where(~h[:, :, None] & ~h[:, None, :], A, 0.0) + h[:, :, None] * np.eye(len(G))
        Y[rows] = start - np.linalg.solve(system, np.where(h, 0.0, start @ G)[..., None])[..., 0]
    values[inside] = Y
    return values
