"""Summaries of crossmap objects as JSON-ready dicts (what ``crossmap ... info`` prints).

:func:`describe` dispatches on the type; other packages register their types
(``@describe.register``), as ``dam`` does for alignments.
"""

from __future__ import annotations

from functools import singledispatch

import numpy as np

from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.errors import CrossmapError
from crossmap.core.rig import Rig

__all__ = ["describe"]


@singledispatch
def describe(obj) -> dict:
    """A JSON-ready summary of ``obj`` (a Rig, Capture, Curves, or a registered type)."""
    raise CrossmapError(f"no summary for a {type(obj).__name__}")


@describe.register
def _(rig: Rig) -> dict:
    lo, hi = rig.bounds
    return {
        "n_verts": rig.n_verts, "n_faces": len(rig.F), "corners_per_face": int(rig.F.shape[1]),
        "n_controls": rig.n_controls, "units": rig.units, "diagonal": round(rig.diagonal, 6),
        "controls": [{"name": n, "range": [float(a), float(b)]} for n, (a, b) in zip(rig.controls, rig.ranges)],
        "bounds": {"min": lo.tolist(), "max": hi.tolist()},
        "n_sites": len(rig.sites), "sites": list(rig.sites.labels),
        "regions": {k: len(v) for k, v in rig.regions.items()},
    }


def _gap_runs(seen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per column of ``seen (n_frames, n)``: the number of runs of unseen frames, and the longest."""
    unseen = np.vstack([np.zeros((1, seen.shape[1]), bool), ~seen, np.zeros((1, seen.shape[1]), bool)]).astype(np.int8)
    edges = np.diff(unseen, axis=0)
    runs = (edges == 1).sum(axis=0)
    longest = np.zeros(seen.shape[1], dtype=np.int64)
    for m in np.flatnonzero(runs):
        starts, ends = np.flatnonzero(edges[:, m] == 1), np.flatnonzero(edges[:, m] == -1)
        longest[m] = (ends - starts).max()
    return runs, longest


@describe.register
def _(capture: Capture) -> dict:
    from crossmap.markers.trackers import TRACKERS, tracker_of

    seen = capture.visible
    with np.errstate(invalid="ignore"):
        lo = np.nanmin(capture.points, axis=(0, 1)) if seen.any() else np.full(3, np.nan)
        hi = np.nanmax(capture.points, axis=(0, 1)) if seen.any() else np.full(3, np.nan)
    info = {
        "n_frames": capture.n_frames, "n_markers": capture.n_markers, "fps": round(capture.fps, 6),
        "duration_s": round(capture.duration, 3), "start_s": round(capture.start, 3), "units": capture.units,
        "labels": list(capture.labels),
        "gap_fraction": round(float((~seen).mean()), 4) if seen.size else 0.0,
        "bounds": {"min": [round(float(v), 3) for v in lo], "max": [round(float(v), 3) for v in hi]},
    }
    tracker = tracker_of(capture.labels)
    if tracker:   # landmarks: a range instead of hundreds of labels, and the frames the face was lost in
        info["labels"] = f"{capture.labels[0]} ... {capture.labels[-1]}"
        return {"tracker": TRACKERS[tracker][2], **info, "frames_lost": int((~seen).all(axis=1).sum())}
    runs, longest = _gap_runs(seen)
    info["markers"] = [{"label": label, "missing_frames": int((~seen[:, m]).sum()), "gaps": int(runs[m]),
                        "longest_gap": int(longest[m])} for m, label in enumerate(capture.labels)]
    return info


@describe.register
def _(curves: Curves) -> dict:
    return {"n_frames": curves.n_frames, "n_controls": curves.n_controls, "fps": round(curves.fps, 6),
            "duration_s": round(curves.duration, 3), "controls": list(curves.controls),
            "min": curves.values.min(axis=0).round(6).tolist() if curves.n_frames else [],
            "max": curves.values.max(axis=0).round(6).tolist() if curves.n_frames else []}
