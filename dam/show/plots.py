"""matplotlib figures (off-screen Agg, written atomically): curves against truth and baselines,
the modes of a phone, the dominance functions of a sentence.

:func:`plot_comparison` is the paper's Figure 4: one control of a held-out sentence, the truth
against each method's synthesis, with the phones along the time axis. :func:`plot_modes` draws
one phone's modes (their animemes) and its dominance shape; :func:`plot_dominance` draws how
the phones of a sentence share the control over time, the picture that explains coarticulation.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np

from crossmap.io.atomic import atomic_file
from crossmap.viz.plotstyle import LINESTYLES, curve_styles

from dam.errors import DamError
from dam.phones.arpabet import BILABIALS, SIL

__all__ = ["plot_comparison", "plot_modes", "plot_dominance", "mode_counts", "sentence_dominance",
           "MAIN_LIP_CONTROLS"]

_STYLES = {"truth": dict(color="black", lw=2.2), "dam": dict(color="tab:red", lw=1.6),
           "cohen_massaro": dict(color="tab:blue", lw=1.3, ls="--"), "mmm": dict(color="tab:green", lw=1.3, ls="-.")}
# one colour per phone occurrence, neighbours distinct (tab10 without its grey); after nine phones
# the line style changes (crossmap.viz.plotstyle.curve_styles), so no two phones look alike
_PHONE_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink",
                  "tab:olive", "tab:cyan")
_LABELS = {"truth": "truth", "dam": "DAM", "cohen_massaro": "Cohen-Massaro", "mmm": "MMM"}


def plot_comparison(truth, predictions: Mapping, alignment, path: str | os.PathLike, *, control: str = "jawOpen",
                    title: str | None = None, dpi: int = 120) -> None:
    """Write a PNG of ``control``: truth and each prediction over one take, phones labelled.

    Parameters
    ----------
    truth : crossmap.Curves
    predictions : {method: crossmap.Curves}, e.g. ``{"dam": ..., "cohen_massaro": ..., "mmm": ...}``
    alignment : Alignment of the take
    path : output .png
    control : the control to show (default the lip-opening control, jawOpen)
    title : str, optional
    """
    from matplotlib.figure import Figure  # no pyplot: the figure renders with Agg, no display, no global state

    if control not in truth.controls:
        raise DamError(f"control {control!r} is not in the curves ({', '.join(truth.controls)})")
    fig = Figure(figsize=(11, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    for p in alignment.phones:
        if p.label in BILABIALS:
            ax.axvspan(p.start, p.end, color="0.9", lw=0)
        ax.axvline(p.start, color="0.85", lw=0.6)
    for name, curves in [("truth", truth), *predictions.items()]:
        if control not in curves.controls:
            raise DamError(f"{name} curves lack control {control!r}")
        ax.plot(curves.times, curves[control], label=_LABELS.get(name, name), **_STYLES.get(name, {}))
    lo, hi = ax.get_ylim()
    for p in alignment.phones:
        if p.label != SIL:
            ax.text(0.5 * (p.start + p.end), hi, p.label, ha="center", va="bottom", fontsize=7, rotation=90)
    ax.set_ylim(lo, hi + 0.12 * (hi - lo))
    ax.set_xlim(truth.times[0], truth.times[-1])
    ax.set_xlabel("time (s)   (grey: bilabials)")
    ax.set_ylabel(control)
    fig.legend(loc="lower center", ncol=len(predictions) + 1, fontsize=8, frameon=False)
    if title:
        ax.set_title(title, fontsize=10, pad=22)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    with atomic_file(path, "wb") as f:
        fig.savefig(f, format="png", dpi=dpi)


#: The lip controls a modes plot shows by default (those the model has, in this order).
MAIN_LIP_CONTROLS = ("jawOpen", "mouthClose", "mouthPucker", "mouthFunnel", "mouthSmile_L", "mouthStretch_L")


def _dam_model(model_or_estimator):
    """The DamModel of a fitted DAM estimator, or the DamModel itself."""
    model = getattr(model_or_estimator, "model_", model_or_estimator)
    if not all(hasattr(model, a) for a in ("coef", "sigma", "n_modes", "phones", "controls")):
        raise DamError(f"expected a fitted DAM or a DamModel, got {type(model_or_estimator).__name__}"
                       + (" (not fitted yet: call fit)" if hasattr(model_or_estimator, "get_params") else ""))
    return model


def _control_index(model, control: str) -> int:
    if control not in model.controls:
        raise DamError(f"control {control!r} is not one of the model's controls ({', '.join(model.controls)})")
    return model.controls.index(control)


def mode_counts(model) -> np.ndarray | None:
    """Training occurrences of every mode, (n_units,) int64, recovered from the context statistics.

    The model keeps ``E_c = −log P(g | p, prev, next)`` (:func:`dam.model.modes.context_costs`). In a
    context the phone never occurred in, that probability is the phone's smoothed prior
    ``P(g | p) = (N(p, g) + α) / (N(p) + α G_p)`` exactly, so ``N(p, g)`` follows from it and
    ``N(p)`` (``model.counts``). None when some phone of several modes occurred in every context
    (no context holds the prior alone), or the counts so found do not add up to ``N(p)``.
    """
    alpha = float(model.settings["smoothing"])
    out = []
    for p, (G, n) in enumerate(zip(model.n_modes, model.counts)):
        if G == 1:
            out.append([n])
            continue
        rows = np.exp(-model.context_cost[p, :, :, :G].reshape(-1, G))
        # the prior is the row most contexts share (all the unseen ones); seen contexts differ from it
        keys, inverse, freq = np.unique(np.round(rows, 12), axis=0, return_inverse=True, return_counts=True)
        if freq.max() < 2:
            return None
        prior = rows[np.flatnonzero(inverse.ravel() == np.argmax(freq))[0]]
        counts = np.rint(prior * (n + alpha * G) - alpha).astype(np.int64)
        if counts.sum() != n or (counts < 0).any():
            return None
        out.append(counts)
    return np.concatenate(out).astype(np.int64)


def plot_modes(model_or_estimator, phone: str, path: str | os.PathLike, *, controls=None, dpi: int = 110) -> None:
    """Write a PNG of the modes of ``phone``: each mode's animeme ``A(u)``, ``u`` in [0, 1], for a
    few lip controls (one panel each), and the phone's dominance shape over its neighbourhood.

    Parameters
    ----------
    model_or_estimator : fitted DAM or DamModel
    phone : ARPAbet label the model was trained on (``"M"``, ``"UW"``, ``"SIL"``...)
    path : output .png
    controls : sequence of str, optional
        Controls to show; default those of :data:`MAIN_LIP_CONTROLS` the model has (else its first four).
    """
    from matplotlib.figure import Figure

    from dam.model import dominance as dm
    from dam.model.dense import dense_dominance
    from dam.model.animeme import animeme

    model = _dam_model(model_or_estimator)
    if phone not in model.phones:
        raise DamError(f"phone {phone!r} was not trained; the model knows {', '.join(model.phones)}")
    if controls is None:
        controls = [c for c in MAIN_LIP_CONTROLS if c in model.controls] or list(model.controls[:4])
    controls = list(controls)
    if not controls:
        raise DamError("controls is empty: name at least one control to plot")
    ks = [_control_index(model, c) for c in controls]
    p = model.phones.index(phone)
    G, first = int(model.n_modes[p]), int(model.unit_offset[p])
    counts = mode_counts(model)
    st = model.settings
    u = np.linspace(0.0, 1.0, 101)
    n_cols = min(3, len(ks) + 1)
    n_rows = -(-(len(ks) + 1) // n_cols)
    fig = Figure(figsize=(4.1 * n_cols, 2.9 * n_rows))
    axes = [fig.add_subplot(n_rows, n_cols, i + 1) for i in range(len(ks) + 1)]
    # one style per mode, then one per control of the dominance panel: no pair repeats
    styles = curve_styles(G + len(ks))
    for ax, k, name in zip(axes, ks, controls):
        for g in range(G):
            ax.plot(u, animeme(u, model.coef[first + g, k], clamp=st["clamp"]), color=styles[g]["color"],
                    ls=styles[g]["ls"], lw=1.8)
        ax.set_title(name, fontsize=10)
        ax.set_xlim(0, 1)
        ax.set_xlabel("u = (t - s) / d  (phone start 0, end 1)", fontsize=8)
        ax.grid(alpha=0.3)
    # dominance is per (phone, control), shared by the modes; it reaches past the phone's ends
    ax = axes[len(ks)]
    wide = np.linspace(-1.0, 2.0, 301)
    for j, (k, name) in enumerate(zip(ks, controls)):
        sigma, after = model.sigma[p, k], model.sigma_after[p, k]
        # for a phone of TIME_UNIT, whose time scale is 1 at any timebase
        D = dense_dominance(wide, dm.TIME_UNIT, sigma, eps=st["eps"], centre=st["centre"], exponent=st["exponent"],
                            log_magnitude=np.log(model.magnitude[p, k]), timebase=st["timebase"], sigma_after=after)
        widths = f"σ={sigma:.2f}" if after == sigma else f"σ={sigma:.2f}/{after:.2f}"
        ax.plot(wide, D, lw=1.4, color=styles[G + j]["color"], ls=styles[G + j]["ls"], label=f"{name} ({widths})")
    ax.axvspan(0, 1, color="0.92", lw=0)
    typical = f", a {1000 * dm.TIME_UNIT:.0f} ms phone" if st["timebase"] else ""
    ax.set_title(f"dominance D(u) (grey: the phone{typical})", fontsize=10)
    ax.set_xlabel("u", fontsize=8)
    ax.set_ylim(0, None)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)   # beside: keeps the tails visible
    for ax in axes[len(ks) + 1:]:
        ax.set_visible(False)
    labels = [f"mode {g}" + ("" if counts is None else f" ({counts[first + g]} occurrences)") for g in range(G)]
    handles = [axes[0].lines[g] for g in range(G)]
    fig.legend(handles, labels, loc="lower center", ncol=G, fontsize=9, frameon=False)
    fig.suptitle(f"{phone}: {G} mode{'s' if G > 1 else ''} of animemes, {int(model.counts[p])} training "
                 f"occurrences", fontsize=11)
    fig.tight_layout(rect=(0, 0.05, 1, 0.95))
    with atomic_file(path, "wb") as f:
        fig.savefig(f, format="png", dpi=dpi)


def sentence_dominance(model, alignment, times, control: str):
    """Each phone's dominance over a sentence for one control, raw and normalized.

    Parameters
    ----------
    model : DamModel
    alignment : Alignment
    times : (n_frames,) seconds
    control : str

    Returns
    -------
    D : (n_frames, n_phones) ``D_{j,k}(t)``, unnormalized
    W : (n_frames, n_phones) ``D̃_{j,k}(t)``, the weights synthesis blends the animemes with
        (:func:`dam.model.dominance.dominance`, its cut-off included; each row sums to 1)
    """
    from dam.model import dominance as dm
    from dam.model.dense import dense_dominance
    from dam.synthesis.request import phone_indices

    k = _control_index(model, control)
    idx, _ = phone_indices(model.phones, model.counts, alignment.labels)
    st = model.settings
    sigma, sigma_after = model.sigma[idx][:, [k]], model.sigma_after[idx][:, [k]]
    lm = np.log(model.magnitude[idx][:, [k]])
    s, d = alignment.starts, alignment.durations
    dom = dm.dominance(times, s, d, sigma, eps=st["eps"], delta=st["delta"], centre=st["centre"],
                       exponent=st["exponent"], cutoff=st["cutoff"], log_magnitude=lm, timebase=st["timebase"],
                       sigma_after=None if model.widths_after is None else sigma_after)
    W = np.zeros((len(times), len(s)))
    W[dom.pattern.rows, dom.pattern.cols] = dom.normalized[0]
    u = (np.asarray(times)[:, None] - s) / d
    D = dense_dominance(u, d, sigma[:, 0], eps=st["eps"], centre=st["centre"], exponent=st["exponent"],
                        log_magnitude=lm[:, 0], timebase=st["timebase"], sigma_after=sigma_after[:, 0])
    return D, W


def plot_dominance(model_or_estimator, alignment, path: str | os.PathLike, *, control: str = "jawOpen",
                   span: tuple[float, float] | None = None, fps: float = 200.0, title: str | None = None,
                   dpi: int = 110) -> None:
    """Write a PNG of the dominance functions of a sentence: why a phone's neighbours shape it.

    Three panels over the sentence, one colour per phone occurrence: each phone's dominance
    ``D_j(t)`` (how far its influence reaches, σ per phone), the normalized weights ``D̃_j(t)``
    (stacked: at every instant they share 1), and the synthesized curve of ``control`` with
    each phone's own animeme drawn over its interval (the curve is their dominance-weighted blend).

    Parameters
    ----------
    model_or_estimator : fitted DAM or DamModel
    alignment : Alignment (or (start, end, label) triples)
    path : output .png
    control : the control whose dominance to draw (default jawOpen)
    span : (start, end) seconds, optional
        Draw this part of the sentence only (computed on the whole sentence): a long sentence's
        labels stay readable.
    fps : sampling of the curves, per second
    title : str, optional
    """
    from matplotlib.figure import Figure

    from dam.model.animeme import animeme
    from dam.checks import as_alignment, frame_times
    from dam.synthesis.synth import choose_modes, synthesis_phones, synthesize
    from dam.synthesis.request import phone_indices

    model = _dam_model(model_or_estimator)
    k = _control_index(model, control)
    given = as_alignment(alignment)
    alignment = synthesis_phones(model, given)          # the phones the blend drawn is made of
    if not (np.isfinite(fps) and fps > 0):
        raise DamError(f"fps must be positive, got {fps!r}")
    times = frame_times(alignment, fps)
    if span is not None:
        lo, hi = map(float, span)
        if not (times[0] <= lo < hi and lo < times[-1]):
            raise DamError(f"span must be (start, end) with start < end inside the sentence "
                           f"(0 to {times[-1]:.3g} s), got {span!r}")
    else:
        lo, hi = times[0], times[-1]
    # the dominance peaks in a cusp at each phone's centre when its exponent is below 1: sample there too
    at = np.union1d(times, alignment.starts + model.settings["centre"] * alignment.durations)
    at = at[at <= times[-1]]
    D, W = sentence_dominance(model, alignment, at, control)
    idx, _ = phone_indices(model.phones, model.counts, alignment.labels)
    modes = choose_modes(model, idx, alignment.labels, alignment.durations)
    units = model.unit_offset[idx] + modes
    # from the phones as given: synthesize makes them these phones itself (re-estimating them twice moves them)
    curve = synthesize(model, given, fps, modes=modes)[control]
    # the phones drawn: those the span shows, by their interval or their share of the control
    shown = (at >= lo) & (at <= hi)
    drawn = [j for j, p in enumerate(alignment.phones)
             if (p.end > lo and p.start < hi) or (shown.any() and W[shown, j].max() > 1e-3)]
    if len(drawn) > len(_PHONE_COLOURS) * len(LINESTYLES):
        raise DamError(f"{len(drawn)} phones to draw, more than {len(_PHONE_COLOURS) * len(LINESTYLES)} "
                       "can look different: draw a part of the sentence (span=(start, end))")
    styles = dict(zip(drawn, curve_styles(len(drawn), _PHONE_COLOURS)))
    fig = Figure(figsize=(12, 7.2))
    ax_d, ax_w, ax_c = (fig.add_subplot(3, 1, i + 1) for i in range(3))
    for j in drawn:
        ax_d.plot(at, D[:, j], color=styles[j]["color"], ls=styles[j]["ls"], lw=1.2)
    fills = ax_w.stackplot(at, W[:, drawn].T, colors=[styles[j]["color"] for j in drawn], lw=0)
    for j, fill in zip(drawn, fills):
        fill.set_hatch(styles[j]["hatch"])
        fill.set_edgecolor("white")   # the hatch's colour: the fill shows through it
    ax_c.plot(times, curve, color="black", lw=2.0, label=f"{control}: the blend (DAM synthesis)")
    for j in drawn:
        p = alignment.phones[j]
        inside = (times >= p.start) & (times <= p.end)
        u = (times[inside] - p.start) / (p.end - p.start)
        ax_c.plot(times[inside], animeme(u, model.coef[units[j], k], clamp=model.settings["clamp"]),
                  color=styles[j]["color"], ls=styles[j]["ls"], lw=1.0)
    ax_c.plot([], [], color="0.4", lw=1.0, label="each phone's animeme on its own interval (the phone's colour)")
    for ax in (ax_d, ax_w, ax_c):
        for p in alignment.phones:
            ax.axvline(p.start, color="0.85", lw=0.6, zorder=0)
        ax.set_xlim(lo, min(hi, times[-1]))
    peak = max(1.0, float(D[shown][:, drawn].max()) if shown.any() else 1.0)   # magnitudes lift peaks past 1
    ax_d.set_ylim(0, 1.25 * peak)
    for j in drawn:
        p = alignment.phones[j]
        if p.end <= lo or p.start >= hi:
            continue
        ax_d.text(0.5 * (max(p.start, lo) + min(p.end, hi)), 1.08 * peak, p.label, ha="center", va="bottom", fontsize=7,
                  color=styles[j]["color"], rotation=90 if p.end - p.start < 0.025 * (hi - lo) else 0)
    ax_d.set_ylabel("dominance D")
    ax_w.set_ylabel("normalized D")
    ax_w.set_ylim(0, 1)
    ax_c.set_ylabel(control)
    ax_c.set_xlabel("time (s)")
    ax_c.legend(fontsize=8, loc="upper right")
    fig.suptitle(title or f"dominance of every phone on {control}", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    with atomic_file(path, "wb") as f:
        fig.savefig(f, format="png", dpi=dpi)
