"""Synthesis with a trained DAM: modes by A*, then the normalized concatenation at any frame rate.

The index work (which phones each frame sees) is vectorized numpy; the sum itself is one compiled
loop over frames (:mod:`dam._kernels`); the A* over the mode graph runs only where phones have
several modes. Neither scipy nor scikit-learn is imported, so a command line that synthesizes
starts fast.
"""

from __future__ import annotations

import numpy as np

from crossmap.curves import Curves

from . import dominance as dm
from .checks import as_alignment, frame_times, target_ranges, warn_unseen
from .errors import DamError
from .phones import SIL, VISEME_CLASS
from .search import node_costs, select_modes

__all__ = ["phone_indices", "mode_costs", "choose_modes", "synthesize"]


def phone_indices(phones, counts, labels) -> tuple[np.ndarray, dict[str, str]]:
    """Index of each label in the trained ``phones``; unseen phones back off to the most frequent
    trained phone of their viseme class, else to SIL.

    Parameters
    ----------
    phones : sequence of str, the trained phones
    counts : (n_phones,) training occurrences of each
    labels : sequence of str, the phones to synthesize

    Returns
    -------
    idx : (n_labels,) int
    unseen : {phone: stand-in} for every unseen phone
    """
    index = {p: i for i, p in enumerate(phones)}
    unseen = {}
    for p in set(labels) - set(index):
        same = [q for q in phones if VISEME_CLASS[q] == VISEME_CLASS[p]]
        if same:
            unseen[p] = max(same, key=lambda q: (counts[index[q]], q))
        elif SIL in index:
            unseen[p] = SIL
        else:
            raise DamError(f"phone {p} was never seen in training, nor any phone of its viseme class "
                           f"({VISEME_CLASS[p]}), nor SIL; the model knows: {', '.join(phones)}")
    idx = np.array([index[p] if p in index else index[unseen[p]] for p in labels], dtype=np.int64)
    return idx, unseen


def mode_costs(model, idx, labels, durations):
    """The animeme graph of a phone sequence (:func:`dam.search.node_costs`), the sequence's
    edges counting as silence in the context.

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
    """Mode of each occurrence: the cheapest path through the animeme graph (A*, :func:`dam.search.select_modes`).

    Parameters as :func:`mode_costs`.
    """
    if model.n_modes[idx].max() == 1:
        return np.zeros(len(idx), dtype=np.int64)
    return select_modes(*mode_costs(model, idx, labels, durations))[0]


def synthesize(model, alignment, fps: float | None = None, *, rig=None, ranges=None, modes=None) -> Curves:
    """Control curves for an aligned phone sequence.

    Parameters
    ----------
    model : DamModel
    alignment : Alignment or sequence of (start, end, label)
    fps : frame rate of the output (default: the training frame rate); frames ``i/fps`` from 0 to the end
    rig : crossmap.Rig, optional
        Clip each control to the rig's range; every model control must exist in the rig.
    ranges : {control: (lo, hi)}, optional
        Clip to these ranges instead.
    modes : (n_phones,) int, optional
        Use these modes instead of searching (e.g. a training take's own assignment).

    Returns
    -------
    crossmap.Curves with the model's controls
    """
    alignment = as_alignment(alignment)
    fps = model.fps if fps is None else fps
    times = frame_times(alignment, fps)
    bounds = target_ranges(model.controls, rig, ranges)
    labels = alignment.labels
    idx, unseen = phone_indices(model.phones, model.counts, labels)
    warn_unseen(unseen)
    s, d = alignment.starts, alignment.durations
    if modes is None:
        modes = choose_modes(model, idx, labels, d)
    else:
        modes = np.asarray(modes, dtype=np.int64)
        if modes.shape != idx.shape or (modes < 0).any() or (modes >= model.n_modes[idx]).any():
            raise DamError(f"modes must give each of the {len(idx)} phones one of its modes")
    units = model.unit_offset[idx] + modes
    st = model.settings
    values = dm.concatenation(times, s, d, model.sigma, model.coef, labels=idx, units=units, eps=st["eps"],
                              delta=st["delta"], centre=st["centre"], exponent=st["exponent"], cutoff=st["cutoff"],
                              clamp=st["clamp"])
    if bounds is not None:
        np.clip(values, bounds[:, 0], bounds[:, 1], out=values)
    return Curves(values, model.controls, fps)
