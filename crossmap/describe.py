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


@describe.register
def _(capture: Capture) -> dict:
    from crossmap.markers.trackers import TRACKERS, tracker_of

    gaps = np.isnan(capture.points).any(axis=2)
    info = {
        "n_frames": capture.n_frames, "n_markers": capture.n_markers, "fps": capture.fps,
        "duration_s": capture.duration, "units": capture.units, "labels": list(capture.labels),
        "gap_fraction": float(gaps.mean()) if gaps.size else 0.0,
    }
    tracker = tracker_of(capture.labels)
    if tracker:   # landmarks: a range instead of hundreds of labels, and the frames the face was lost in
        info["labels"] = f"{capture.labels[0]} ... {capture.labels[-1]}"
        info = {"tracker": TRACKERS[tracker][2], **info, "frames_lost": int(gaps.all(axis=1).sum())}
    return info


@describe.register
def _(curves: Curves) -> dict:
    return {"n_frames": curves.n_frames, "n_controls": curves.n_controls, "fps": curves.fps,
            "duration_s": curves.duration, "controls": list(curves.controls),
            "min": curves.values.min(axis=0).round(6).tolist() if curves.n_frames else [],
            "max": curves.values.max(axis=0).round(6).tolist() if curves.n_frames else []}
