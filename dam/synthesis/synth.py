"""Synthesis with a trained DAM: modes by A*, then the normalized concatenation at any frame rate.

The phones' extents are vectorized numpy; which phones each frame sees, and the sum, are one
compiled loop over frames (:mod:`dam.model._kernels`); the A* over the mode graph runs only where
phones have several modes. Neither scipy nor scikit-learn is imported (scipy only when a model
re-estimates an aligner's boundaries, :func:`phone_times`), so a command line that synthesizes
starts fast.
"""

from __future__ import annotations

import numpy as np

from crossmap.core.curves import Curves

from dam.checks import as_alignment
from dam.errors import DamError
from dam.model import dominance as dm
from dam.model.closure import close_lips, seal_lips, sealed_phones
from dam.phones.alignment import Alignment, without_short_pauses
from dam.phones.arpabet import SIL, VISEME_CLASS
from dam.phones.boundaries import reestimated_times
from dam.synthesis.request import phone_indices, request
from dam.synthesis.search import node_costs, select_modes

__all__ = ["mode_costs", "choose_modes", "blend", "key_holds", "closure_setting", "own_closure", "phone_times",
           "synthesis_phones", "synthesize"]


def mode_costs(model, idx, labels, durations):
    """The animeme graph of a phone sequence (:func:`dam.synthesis.search.node_costs`), the
    sequence's edges counting as silence in the context.

    Parameters
    ----------
    model : DamModel
    idx : (n_phones,) index into ``model.phones``
    labels : the phone labels (their viseme classes are the context)
    durations : (n_phones,) seconds

    Returns
    -------
    unary : (n_phones, G), pair : (n_phones - 1, G, G)
    """
    classes = model.class_index
    cls = np.array([classes[VISEME_CLASS[p]] for p in labels], dtype=np.int64)
    sil = classes[VISEME_CLASS[SIL]]
    prev, nxt = np.r_[sil, cls[:-1]], np.r_[cls[1:], sil]
    G = model.context_cost.shape[-1]
    table = np.minimum(model.unit_offset[idx, None] + np.arange(G), model.n_units - 1)
    start, end = model.joints
    return node_costs(table, model.context_cost[idx, prev, nxt], durations, start, end,
                      w_c=model.settings["w_c"], w_s=model.settings["w_s"], time_unit=1.0 / model.fps)


def choose_modes(model, idx, labels, durations) -> np.ndarray:
    """Mode of each occurrence: the cheapest path through the animeme graph (A*,
    :func:`dam.synthesis.search.select_modes`).

    Parameters as :func:`mode_costs`.
    """
    if model.n_modes[idx].max() == 1:
        return np.zeros(len(idx), dtype=np.int64)
    return select_modes(*mode_costs(model, idx, labels, durations))[0]


def blend(model, times, starts, durations, idx, modes, decisions=None, closure: bool = True) -> np.ndarray:
    """The normalized concatenation of the model's animemes at ``times``
    (:func:`dam.model.dominance.concatenation` with the model's settings), with ``closure`` the
    bilabials closed (:func:`dam.model.closure.close_lips`, where the model learned their closure)
    and then sealed (:func:`dam.model.closure.seal_lips`, where it learned the seal), unclipped (the
    caller's :class:`~dam.synthesis.request.Request` brings a rig's lips together and clips to
    the training and target ranges).

    Parameters
    ----------
    model : DamModel
    times : (n_frames,) seconds
    starts, durations : (n_phones,) s_j, d_j
    idx : (n_phones,) index into ``model.phones``
    modes : (n_phones,) each occurrence's mode
    decisions : dict, optional
        The closures decided before (streaming, :func:`dam.model.closure.close_lips`).
    closure : bool
        Apply the model's own closure (:func:`own_closure`); False: the bilabials as the dominances give them.

    Returns
    -------
    (n_frames, n_controls) float64
    """
    st = model.settings
    values = dm.concatenation(times, starts, durations, model.sigma, model.coef, labels=idx,
                              units=model.unit_offset[idx] + modes, eps=st["eps"], delta=st["delta"],
                              centre=st["centre"], exponent=st["exponent"], cutoff=st["cutoff"], clamp=st["clamp"],
                              log_magnitude=model.log_magnitude, timebase=st["timebase"],
                              sigma_after=model.widths_after)
    if closure and model.closure is not None:
        close_lips(values, times, starts, durations, idx, *model.closure, decisions=decisions)
    if closure and model.seal is not None:
        seal_lips(values, times, starts, durations, sealed_phones(model.phones)[idx], *model.seal,
                  hold=key_holds(model, idx))
    return values


def key_holds(model, idx):
    """``(n_phones,)`` seconds each occurrence's closure key holds the lips (0 without a key), or
    None where the model has no keys: the seal's windows (:func:`dam.model.closure.seal_lips`)."""
    if model.closure is None:
        return None
    key, _, holds = model.closure
    return np.where(np.isfinite(key[idx]).any(axis=1), holds[idx], 0.0)


def closure_setting(model):
    """The model's ``closure`` as synthesis reads it: True, False or ``"rig"`` (a trained model's is
    chosen; None, in settings made by hand from :class:`dam.DAM`'s defaults, is what training
    takes without folds to choose by: True)."""
    closure = model.settings.get("closure", True)
    return "rig" if closure == "rig" else closure is None or bool(closure)


def own_closure(model, rig, contact) -> bool:
    """Whether synthesis applies the model's own closure, its keys and seal (:func:`blend`): where
    no rig's lips are brought together (``contact``, :func:`dam.synthesis.contact.lip_contact`,
    None without a rig or on one without lip regions) and the model was trained with ``closure``
    True, or ``"rig"`` and synthesizes for a ``rig`` all the same. Given a rig's lips, the contact
    closes them over the keys' hold windows instead: on eight corpora of the virtual actor NRMSE
    up to 8% lower than with the keys and seal before it, as many bilabials closed
    (benchmarks/RESULTS.md, "The rig's contact instead of the keys"). ``"rig"`` is what the
    refitted folds choose where the keys and seal do not lower the held-out error of the curves
    themselves (:func:`dam.model.selection.choose_by_refits`): bare curves are then left as the
    dominances give them."""
    closure = closure_setting(model)
    return contact is None and (closure is True or (closure == "rig" and rig is not None))


def phone_times(model, starts, durations, idx) -> tuple[np.ndarray, np.ndarray]:
    """The starts and durations synthesis animates, ``(n_phones,)`` each: where the model's
    ``boundary_error`` is above 0 (an aligner's phones), re-estimated under its phones' duration
    priors (:func:`dam.phones.boundaries.reestimated_times`; ``idx`` indexes ``model.phones``)."""
    sigma_b = model.settings.get("boundary_error", 0.0)
    if not sigma_b or model.durations is None:
        return starts, durations
    return reestimated_times(starts, durations, *(a[idx] for a in model.durations), sigma_b)


def synthesis_phones(model, alignment):
    """The phones synthesis animates, as an Alignment (for pictures of them): the short pauses given
    to their neighbours (:func:`dam.phones.alignment.without_short_pauses`), the times of
    :func:`phone_times`."""
    alignment = without_short_pauses(as_alignment(alignment), model.settings.get("short_pause", 0.0))
    idx, _ = phone_indices(model.phones, model.counts, alignment.labels)
    given = alignment.starts
    starts, durations = phone_times(model, given, alignment.durations, idx)
    if starts is given:
        return alignment
    return Alignment(list(zip(starts, starts + durations, alignment.labels)),
                     [(w.start, w.end, w.label) for w in alignment.words])


def synthesize(model, alignment, fps: float | None = None, *, rig=None, ranges=None, modes=None,
               trained_range=None) -> Curves:
    """Control curves for an aligned phone sequence (as :func:`synthesis_phones` gives it: short
    pauses given away, an aligner's boundaries re-estimated where the model chose so).

    Parameters
    ----------
    model : DamModel
    alignment : Alignment or sequence of (start, end, label)
    fps : frame rate of the output (default: the training frame rate); frames ``i/fps`` from 0 to the end
    rig : crossmap.Rig, optional
        Bring the rig's lips together over every bilabial (:class:`~dam.synthesis.request.Request`,
        unless the model was trained without its closure; in place of the model's own closure,
        :func:`own_closure`) and clip each control to the rig's range; every model control must
        exist in the rig.
    ranges : {control: (lo, hi)}, optional
        Clip to these ranges instead.
    modes : (n_phones,) int, optional
        Use these modes instead of searching (e.g. a training take's own assignment), one per phone
        of :func:`synthesis_phones`.
    trained_range : (n_controls, 2) float, optional
        Each control's training range: the output stays inside it (and inside ``rig``'s or ``ranges``).

    Returns
    -------
    crossmap.Curves with the model's controls
    """
    alignment = without_short_pauses(as_alignment(alignment), model.settings.get("short_pause", 0.0))
    req = request(alignment, fps, trained_fps=model.fps, controls=model.controls, phones=model.phones,
                  counts=model.counts, rig=rig, ranges=ranges, trained_range=trained_range,
                  lips=closure_setting(model) is not False)
    idx, labels = req.phones, req.alignment.labels
    s, d = phone_times(model, req.alignment.starts, req.alignment.durations, idx)
    if modes is None:
        modes = choose_modes(model, idx, labels, d)
    else:
        modes = np.asarray(modes, dtype=np.int64)
        if modes.shape != idx.shape or (modes < 0).any() or (modes >= model.n_modes[idx]).any():
            raise DamError(f"modes must give each of the {len(idx)} phones (short pauses given to their "
                           f"neighbours) one of its modes")
    values = blend(model, req.times, s, d, idx, modes, closure=own_closure(model, rig, req.contact))
    return req.curves(values, model.controls, starts=s, durations=d, hold=key_holds(model, idx))
