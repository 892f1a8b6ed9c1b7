"""Curve plots that read at a glance: no two curves of one panel look alike, and many controls get
small multiples instead of one crowded panel (matplotlib, used by :mod:`crossmap.retarget.report`
and :mod:`dam.show.plots`).

- :func:`curve_styles`: ``n`` distinct (colour, line style) pairs, the colours cycling fastest
  (``n <= 10``: ten colours, all solid lines); more curves than pairs is an error, not a repeat.
- :func:`plot_curves`: control curves over time, in one panel up to :data:`MAX_PER_PANEL`
  controls, else one small panel per control on a shared time axis.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from crossmap.errors import CrossmapError

__all__ = ["TAB10", "LINESTYLES", "HATCHES", "MAX_PER_PANEL", "curve_styles", "plot_curves"]

#: matplotlib's tab10, the default cycle
TAB10 = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:gray",
         "tab:olive", "tab:cyan")
LINESTYLES = ("-", "--", ":", "-.")
#: fills' counterpart of :data:`LINESTYLES` (stacked areas)
HATCHES = ("", "///", "...", "xx")
#: controls drawn in one panel before :func:`plot_curves` switches to small multiples
MAX_PER_PANEL = 10


def curve_styles(n: int, colours: Sequence[str] = TAB10) -> list[dict]:
    """``n`` matplotlib styles ``{"color", "ls", "hatch"}``, no (colour, line style) pair twice.

    The colours cycle fastest, so neighbours in the list differ in colour; after each full cycle
    of ``colours`` the line style (and the hatch, for fills) changes.
    """
    limit = len(colours) * len(LINESTYLES)
    if n > limit:
        raise CrossmapError(f"{n} curves in one panel cannot all look different ({len(colours)} colours x "
                            f"{len(LINESTYLES)} line styles = {limit}); draw fewer or use small multiples")
    return [{"color": colours[i % len(colours)], "ls": LINESTYLES[i // len(colours)],
             "hatch": HATCHES[i // len(colours)]} for i in range(n)]


def plot_curves(fig, times: np.ndarray, values: np.ndarray, controls: Sequence[str], *, title: str = "",
                ylabel: str = "weight") -> list:
    """Draw control curves into the matplotlib figure ``fig``; returns its axes.

    Parameters
    ----------
    fig : matplotlib Figure
    times : (n_frames,) seconds
    values : (n_frames, n_controls)
    controls : (n_controls,) the control names
    title, ylabel : str

    Up to :data:`MAX_PER_PANEL` controls share one panel (one style each, with a legend); more get
    one panel per control, in rows of four, on shared axes, each titled with its control.
    """
    values = np.asarray(values, dtype=np.float64).reshape(len(times), -1)
    if values.shape[1] != len(controls):
        raise CrossmapError(f"values has {values.shape[1]} columns but {len(controls)} controls")
    if len(controls) <= MAX_PER_PANEL:
        ax = fig.add_subplot(1, 1, 1)
        for k, style in enumerate(curve_styles(len(controls))):
            ax.plot(times, values[:, k], lw=1.0, color=style["color"], ls=style["ls"], label=controls[k])
        if len(controls):
            ax.legend(fontsize=7, ncol=min(5, len(controls)), loc="upper right")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        return [ax]
    cols = 4
    rows = -(-len(controls) // cols)
    axes = fig.subplots(rows, cols, sharex=True, sharey=True, squeeze=False).ravel()
    lo, hi = float(np.min(values)), float(np.max(values))
    pad = 0.05 * (hi - lo or 1.0)
    for k, (ax, name) in enumerate(zip(axes, controls)):
        ax.plot(times, values[:, k], lw=0.9, color="tab:blue")
        ax.set_title(name, fontsize=8, pad=2)
        ax.tick_params(labelsize=7)
        ax.set_ylim(lo - pad, hi + pad)
        ax.grid(alpha=0.3)
    for ax in axes[len(controls):]:
        ax.set_visible(False)
    for k in range(max(0, len(controls) - cols), len(controls)):   # the lowest panel of each column
        axes[k].xaxis.set_tick_params(labelbottom=True)
        axes[k].set_xlabel("time (s)", fontsize=8)
    for ax in axes[::cols]:
        ax.set_ylabel(ylabel, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return list(axes[:len(controls)])
