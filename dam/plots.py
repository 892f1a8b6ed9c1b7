"""matplotlib figures (off-screen Agg, written atomically): curves against truth and baselines.

:func:`plot_comparison` is the paper's Figure 4: one control of a held-out sentence, the truth
against each method's synthesis, with the phones along the time axis.
"""

from __future__ import annotations

import os
from collections.abc import Mapping


from crossmap.io.atomic import atomic_file

from .errors import DamError
from .phones import BILABIALS, SIL

__all__ = ["plot_comparison"]

_STYLES = {"truth": dict(color="black", lw=2.2), "dam": dict(color="tab:red", lw=1.6),
           "cohen_massaro": dict(color="tab:blue", lw=1.3, ls="--"), "mmm": dict(color="tab:green", lw=1.3, ls="-.")}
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

    if control not in truth.names:
        raise DamError(f"control {control!r} is not in the curves ({', '.join(truth.names)})")
    fig = Figure(figsize=(11, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    for p in alignment.phones:
        if p.label in BILABIALS:
            ax.axvspan(p.start, p.end, color="0.9", lw=0)
        ax.axvline(p.start, color="0.85", lw=0.6)
    for name, curves in [("truth", truth), *predictions.items()]:
        if control not in curves.names:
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
