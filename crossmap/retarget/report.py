"""What a retarget left unexplained: residual statistics, and a report folder with pictures.

:func:`summary` is the stable, JSON-ready digest ``crossmap retarget --json`` prints: per-control
ranges, residual statistics in mm, flagged frames. :func:`write_report` writes a folder (atomically:
it appears whole or not at all)::

    index.html             links to everything below, with the pictures inline
    summary.json           summary()
    frames.csv             per frame: time, RMS and largest residual (mm), visible markers, flagged
                           (too few markers to solve on their own), over_limit (RMS above --max-residual)
    markers.csv            per marker: RMS, median and largest residual (mm), fraction of frames seen
    residuals.csv          per frame and marker: the residual in mm (empty where unseen)
    visibility.csv         per frame and marker: 1 seen, 0 unseen
    frame_rms.png          per-frame RMS over time, flagged frames and frames over the limit marked
    marker_rms.png         per-marker RMS
    visibility.png         the visibility pattern (markers x frames)
    curves.png             the solved control curves (one panel per control when there are
                           more than ten: no two curves share a colour)
    fitted_vs_captured.png the character posed with the fitted weights beside the captured points,
                           coloured by their error, at the worst, the median and the most
                           open-mouthed frames

A residual is the distance between a captured point and where the fitted weights put it, in the
space the route solves in: the character's (geometric route) or the actor's (key-face, trained).
"""

from __future__ import annotations

import csv
import html
import io
import json
from pathlib import Path

import numpy as np

from crossmap.errors import CrossmapError
from crossmap.io.atomic import atomic_dir
from crossmap.validation import convert_units
from crossmap.viz.plotstyle import MAX_PER_PANEL, plot_curves

__all__ = ["summary", "chosen_frames", "write_report", "over_limit", "frame_ranges", "SUMMARY_FORMAT",
           "SUMMARY_VERSION"]

SUMMARY_FORMAT = "crossmap-retarget-summary"
SUMMARY_VERSION = 1


def _mm(result) -> float:
    return float(convert_units(1.0, result.units, "mm"))


def _r(x, digits: int = 4):
    """A float rounded for JSON (None for NaN)."""
    x = float(x)
    return None if not np.isfinite(x) else round(x, digits)


def _marker_rms(res: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """(n_markers,) RMS residual over the frames each marker was seen in; NaN for a marker never
    seen (a site the capture lacks), without numpy's empty-slice warning."""
    n = seen.sum(axis=0)
    total = np.where(seen, res, 0.0) ** 2
    return np.where(n > 0, np.sqrt(total.sum(axis=0) / np.maximum(n, 1)), np.nan)


def frame_ranges(frames) -> str:
    """Sorted frame numbers as runs for a message: ``[3, 4, 5, 9]`` -> ``"3-5, 9"``."""
    runs: list[list[int]] = []
    for f in sorted(int(f) for f in frames):
        if runs and f == runs[-1][1] + 1:
            runs[-1][1] = f
        else:
            runs.append([f, f])
    return ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in runs)


def over_limit(result, max_residual: float | None) -> np.ndarray:
    """(n_frames,) bool: the frame's RMS marker residual exceeds ``max_residual`` mm (none without one)."""
    frame_rms = result.frame_rms * _mm(result)
    if max_residual is None:
        return np.zeros(len(frame_rms), dtype=bool)
    return np.isfinite(frame_rms) & (np.nan_to_num(frame_rms) > max_residual)


def summary(result, *, route: str, capture: str | None = None, max_residual: float | None = None) -> dict:
    """The retarget digest: stable keys, numbers in mm and seconds.

    Parameters
    ----------
    result : crossmap.mapper.estimator.Retarget
    route : str
        The mapper's route.
    capture : str, optional
        The capture's file name, recorded as given.
    max_residual : float, optional
        The limit in mm on a frame's RMS marker residual: recorded (``max_residual_mm``), with
        every frame over it (``over_limit_frames``).
    """
    mm = _mm(result)
    w = result.curves.values
    frame_rms = result.frame_rms * mm
    res = result.residuals * mm
    seen = result.visible
    marker_rms = _marker_rms(res, seen)
    finite = np.isfinite(frame_rms)
    sol = result.solution
    lo_hi = zip(result.curves.controls, w.min(axis=0), w.max(axis=0), w.mean(axis=0))
    return {
        "format": SUMMARY_FORMAT, "format_version": SUMMARY_VERSION,
        "capture": capture, "route": route, "correspondence": result.method, "space": result.space,
        "n_frames": int(result.curves.n_frames), "fps": result.curves.fps,
        "duration_s": _r(result.curves.duration, 3), "n_markers": len(result.labels),
        "solve": {"mode": "per frame" if result.smooth == 0 else "whole take", "smooth": _r(result.smooth, 6),
                  "kkt": float(f"{sol.kkt:.3g}")},
        "controls": [{"name": n, "min": _r(a), "max": _r(b), "mean": _r(m), "solved": n not in result.unsolved}
                     for n, a, b, m in lo_hi],
        "residual_mm": {
            "rms": _r(np.sqrt(np.nanmean(res[seen] ** 2)) if seen.any() else np.nan),
            "frame_rms_median": _r(np.median(frame_rms[finite])) if finite.any() else None,
            "frame_rms_p95": _r(np.percentile(frame_rms[finite], 95)) if finite.any() else None,
            "frame_rms_max": _r(frame_rms[finite].max()) if finite.any() else None,
            "worst_frame": int(np.nanargmax(frame_rms)) if finite.any() else None,
            "worst_marker": result.labels[int(np.nanargmax(marker_rms))] if np.isfinite(marker_rms).any() else None,
            "worst_marker_rms": _r(np.nanmax(marker_rms)) if np.isfinite(marker_rms).any() else None,
        },
        "flagged_frames": [int(f) for f in np.flatnonzero(sol.flagged)],
        "max_residual_mm": max_residual,
        "over_limit_frames": [int(f) for f in np.flatnonzero(over_limit(result, max_residual))],
        "frames_without_markers": [int(f) for f in np.flatnonzero(~seen.any(axis=1))],
        "unsolved_controls": list(result.unsolved),
        "head": {"interpolated_frames": int(result.stabilized.diagnostics.interpolated.sum()),
                 "rigid_rms_mm_median": _r(np.nanmedian(result.stabilized.diagnostics.rms) * mm)
                 if np.isfinite(result.stabilized.diagnostics.rms).any() else None},
    }


def chosen_frames(result, rig) -> dict:
    """``{"worst": f, "median": f, "most open": f}``: the frames the report pictures.

    Worst and median by per-frame RMS residual; most open by the rig's lip aperture at the fitted
    weights (``rig.lip_aperture``; without lip regions, the frame whose captured points move the
    most from their neutral)."""
    rms = result.frame_rms
    finite = np.flatnonzero(np.isfinite(rms))
    if not len(finite):
        raise CrossmapError("no frame has a visible marker: nothing to picture")
    worst = int(finite[np.argmax(rms[finite])])
    median = int(finite[np.argmin(np.abs(rms[finite] - np.median(rms[finite])))])
    if "lips_upper" in rig.regions and "lips_lower" in rig.regions:
        opening = rig.lip_aperture(result.curves.select(rig.controls).values)
    else:
        opening = np.nanmean(np.linalg.norm(result.targets, axis=-1), axis=1)
    opening = np.where(np.isfinite(rms), opening, -np.inf)
    return {"worst": worst, "median": median, "most open": int(np.argmax(opening))}


def _csv(rows, header) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return out.getvalue()


def _num(x, digits: int = 4) -> str:
    return "" if not np.isfinite(x) else f"{x:.{digits}f}"


def _tables(result, max_residual: float | None) -> dict[str, str]:
    mm = _mm(result)
    res = result.residuals * mm
    seen = result.visible
    times = result.curves.times
    frame_rms = result.frame_rms * mm
    with np.errstate(invalid="ignore"):
        frame_max = np.where(seen.any(axis=1), np.nanmax(np.where(seen, res, -np.inf), axis=1), np.nan)
    flagged = result.solution.flagged
    over = over_limit(result, max_residual)
    frames = [(f, f"{times[f]:.4f}", _num(frame_rms[f]), _num(frame_max[f]), int(seen[f].sum()), int(flagged[f]),
               int(over[f]) if max_residual is not None else "") for f in range(len(res))]
    markers = []
    for m, label in enumerate(result.labels):
        r = res[seen[:, m], m]
        markers.append((label, _num(np.sqrt(np.mean(r ** 2))) if len(r) else "", _num(np.median(r)) if len(r) else "",
                        _num(r.max()) if len(r) else "", f"{seen[:, m].mean():.4f}"))
    return {
        "frames.csv": _csv(frames, ["frame", "time_s", "rms_mm", "max_mm", "n_visible", "flagged", "over_limit"]),
        "markers.csv": _csv(markers, ["marker", "rms_mm", "median_mm", "max_mm", "seen_fraction"]),
        "residuals.csv": _csv(([f, *(_num(x) for x in row)] for f, row in enumerate(res)), ["frame", *result.labels]),
        "visibility.csv": _csv(([f, *row.astype(int)] for f, row in enumerate(seen)), ["frame", *result.labels]),
    }


def _plots(result, folder: Path, max_residual: float | None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mm = _mm(result)
    t = result.curves.times
    seen = result.visible
    flagged = result.solution.flagged
    frame_rms = result.frame_rms * mm

    fig, ax = plt.subplots(figsize=(10, 3.2), dpi=110)
    ax.plot(t, frame_rms, lw=0.8, color="#1f6fb4", label="RMS residual per frame")
    if flagged.any():
        ax.plot(t[flagged], np.nan_to_num(frame_rms[flagged]), "x", color="#c0392b", ms=4,
                label=f"flagged: too few markers ({int(flagged.sum())})")
    if max_residual is not None:
        over = over_limit(result, max_residual)
        ax.axhline(max_residual, color="#e67e22", lw=0.8, ls="--", label=f"--max-residual {max_residual:g} mm")
        if over.any():
            ax.plot(t[over], frame_rms[over], "o", mfc="none", color="#e67e22", ms=4,
                    label=f"over the limit ({int(over.sum())})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("RMS residual (mm)")
    ax.set_ylim(bottom=0)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("marker residual per frame")
    fig.tight_layout()
    fig.savefig(folder / "frame_rms.png")
    plt.close(fig)

    marker_rms = _marker_rms(result.residuals * mm, seen)
    n = len(result.labels)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.18 * n + 2), 3.4), dpi=110)
    if n <= 120:
        ax.bar(np.arange(n), np.nan_to_num(marker_rms), color="#1f6fb4")
        ax.set_xticks(np.arange(n), result.labels, rotation=90, fontsize=6)
    else:  # dense tracks: a sorted profile instead of unreadable bars
        ax.plot(np.sort(np.nan_to_num(marker_rms))[::-1], color="#1f6fb4")
        ax.set_xlabel(f"tracks, sorted ({n})")
    ax.set_ylabel("RMS residual (mm)")
    ax.set_title("residual per marker")
    fig.tight_layout()
    fig.savefig(folder / "marker_rms.png")
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(10, max(2.5, min(8.0, 0.08 * n + 1.5))), dpi=110)
    ax.imshow(seen.T, aspect="auto", interpolation="nearest", cmap="Greys_r", vmin=0, vmax=1,
              extent=(t[0], t[-1] + 1 / result.curves.fps, n - 0.5, -0.5))
    if n <= 60:
        ax.set_yticks(np.arange(n), result.labels, fontsize=5)
    ax.set_xlabel("time (s)")
    ax.set_title(f"visibility: white seen, black missing ({(~seen).mean():.1%} missing)")
    fig.tight_layout()
    fig.savefig(folder / "visibility.png")
    plt.close(fig)

    w = result.curves.values
    active = [k for k in range(w.shape[1]) if np.ptp(w[:, k]) > 1e-6]
    rows = 1 if len(active) <= MAX_PER_PANEL else -(-len(active) // 4)
    fig = plt.figure(figsize=(10, 3.6 if rows == 1 else 1.5 * rows + 0.8), dpi=110)
    plot_curves(fig, t, w[:, active], [result.curves.controls[k] for k in active], title="solved control curves"
                + ("" if len(active) == w.shape[1] else f" (the {w.shape[1] - len(active)} constant ones left out)"))
    fig.tight_layout()
    fig.savefig(folder / "curves.png")
    plt.close(fig)


def _vertex_tracks(result) -> np.ndarray | None:
    from crossmap.markers.labels import bare_label
    from crossmap.markers.vertices import VERTEX_LABEL

    if result.method != "vertices":
        return None
    hits = [VERTEX_LABEL.fullmatch(bare_label(label)) for label in result.labels]
    return np.array([int(h.group(1)) if h else -1 for h in hits], dtype=np.int64)


_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:1200px}} img{{max-width:100%;border:1px solid #ccc}}
td,th{{padding:2px 10px;text-align:left}}</style></head><body>
<h1>{title}</h1>
<table>{rows}</table>
<h2>Fitted versus captured</h2>
<p>The character posed with the fitted weights (left) and the captured points (right), coloured by
their distance from the fit in mm, at the worst, the median and the most open-mouthed frames.</p>
<img src="fitted_vs_captured.png" alt="fitted versus captured">
<h2>Residuals</h2>
<img src="frame_rms.png" alt="per-frame RMS"><img src="marker_rms.png" alt="per-marker RMS">
<h2>Visibility</h2><img src="visibility.png" alt="visibility pattern">
<h2>Curves</h2><img src="curves.png" alt="control curves">
<h2>Files</h2><ul>{files}</ul>
</body></html>
"""


def write_report(result, rig, out, *, route: str, capture: str | None = None,
                 max_residual: float | None = None) -> Path:
    """Write the report folder ``out`` (replaced atomically). Returns its ``index.html``.

    ``max_residual`` (mm) is recorded in the summary, marks frames over it in ``frames.csv`` and
    on the per-frame plot."""
    from crossmap.viz import render_fit

    info = summary(result, route=route, capture=capture, max_residual=max_residual)
    frames = chosen_frames(result, rig)
    out = Path(out)
    with atomic_dir(out, marker="index.html") as tmp:
        (tmp / "summary.json").write_text(json.dumps(info, indent=1), encoding="utf-8")
        for name, text in _tables(result, max_residual).items():
            (tmp / name).write_text(text, encoding="utf-8")
        _plots(result, tmp, max_residual)
        render_fit(rig, result, frames, tmp / "fitted_vs_captured.png", vertex_tracks=_vertex_tracks(result),
                   title=capture or "")
        res = info["residual_mm"]
        rows = [("capture", capture or ""), ("route", f"{route} ({result.method}, {result.space} space)"),
                ("frames", f"{info['n_frames']} at {info['fps']:g} fps ({info['duration_s']} s), "
                           f"{info['n_markers']} markers"),
                ("solve", f"{info['solve']['mode']}, smooth {info['solve']['smooth']}"),
                ("residual RMS (mm)", f"{res['rms']}; per frame median {res['frame_rms_median']}, "
                                      f"95% {res['frame_rms_p95']}, max {res['frame_rms_max']} "
                                      f"(frame {res['worst_frame']})"),
                ("worst marker", f"{res['worst_marker']} ({res['worst_marker_rms']} mm RMS)"),
                ("flagged frames (too few markers)", str(len(info["flagged_frames"]))),
                ("frames over the limit", "no limit given" if max_residual is None else
                 f"{len(info['over_limit_frames'])} over {max_residual:g} mm"
                 + (f": {frame_ranges(info['over_limit_frames'])}" if info["over_limit_frames"] else "")),
                ("pictured frames", ", ".join(f"{k} {v}" for k, v in frames.items()))]
        if result.unsolved:
            rows.append(("unsolved controls", ", ".join(result.unsolved)))
        files = sorted(p.name for p in tmp.iterdir())
        (tmp / "index.html").write_text(_PAGE.format(
            title=html.escape(f"Retarget report: {capture or 'capture'}"),
            rows="".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows),
            files="".join(f'<li><a href="{html.escape(n)}">{html.escape(n)}</a></li>' for n in files + ["index.html"])),
            encoding="utf-8")
    return out / "index.html"
