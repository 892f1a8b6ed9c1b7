"""Synthesis with a trained DAM: modes by A*, then the normalized concatenation at any frame rate.

The index work (which phones each frame sees) is vectorized numpy; the sum itself is one compiled
loop over frames (:mod:`dam.model._kernels`); the A* over the mode graph runs only where phones have
several modes. Neither scipy nor scikit-learn is imported, so a command line that synthesizes
starts fast.
"""

from __future__ import annotations

import numpy as np

from crossmap.core.curves import Curves

from dam.errors import DamError
from dam.model import dominance as dm
from dam.phones.arpabet import SIL, VISEME_CLASS
from dam.synthesis.request import request
from dam.synthesis.search import node_costs, select_modes

__all__ = ["choose_modes", "synthesize"]


def choose_modes(model, idx, labels, durations) -> np.ndarray:
    """Mode of each occurrence: the cheapest path through the animeme graph (A*, :func:`dam.synthesis.search.select_modes`).

    Parameters
    ----------
    model : DamModel
    idx : (n_phones,) index into ``model.phones``
    labels : the phone labels (their viseme classes are the context)
    durations : (n_phones,) seconds
    """
    n_modes = model.n_modes[idx]
    if n_modes.max() == 1:
        return np.zeros(len(idx), dtype=np.int64)
    classes = model.class_index
    cls = np.array([classes[VISEME_CLASS[p]] for p in labels], dtype=np.int64)
    sil = classes[VISEME_CLASS[SIL]]
    prev, nxt = np.r_[sil, cls[:-1]], np.r_[cls[1:], sil]
    G = model.context_cost.shape[-1]
    table = np.minimum(model.unit_offset[idx, None] + np.arange(G), model.n_units - 1)
    start, end = model.joints
    unary, pair = node_costs(table, model.context_cost[idx, prev, nxt], durations, start, end,
                             w_c=model.settings["w_c"], w_s=model.settings["w_s"], time_unit=1.0 / model.fps)
    return select_modes(unary, pair)[0]


def synthesize(model, alignment, fps: float | None = None, *, rig=None, ranges=None, modes=None,
               trained_range=None) -> Curves:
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
    trained_range : (n_controls, 2) float, optional
        Each control's training range: the output stays inside it (and inside ``rig``'s or ``ranges``).

    Returns
    -------
    crossmap.Curves with the model's controls
    """
    req = request(alignment, fps, trained_fps=model.fps, controls=model.controls, phones=model.phones,
                  counts=model.counts, rig=rig, ranges=ranges, trained_range=trained_range)
    idx, labels = req.phones, req.alignment.labels
    s, d = req.alignment.starts, req.alignment.durations
    if modes is None:
        modes = choose_modes(model, idx, labels, d)
    else:
        modes = np.asarray(modes, dtype=np.int64)
        if modes.shape != idx.shape or (modes < 0).any() or (modes >= model.n_modes[idx]).any():
            raise DamError(f"modes must give each of the {len(idx)} phones one of its modes")
    units = model.unit_offset[idx] + modes
    st = model.settings
    values = dm.concatenation(req.times, s, d, model.sigma, model.coef, labels=idx, units=units, eps=st["eps"],
                              delta=st["delta"], centre=st["centre"], exponent=st["exponent"], cutoff=st["cutoff"],
                              clamp=st["clamp"], log_magnitude=model.log_magnitude)
    return req.curves(values, model.controls)
