"""Captured marker (or vertex) tracks: ``X (n_frames, n_markers, 3)`` with NaN for gaps."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ._sampled import Sampled, check_fps, check_names
from .errors import CaptureError

__all__ = ["Capture", "UNIT_SCALE", "convert_units"]

#: metres per unit
UNIT_SCALE = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


def convert_units(X: np.ndarray, src: str, dst: str) -> np.ndarray:
    """Scale lengths ``X`` from unit ``src`` to unit ``dst`` (``mm``, ``cm`` or ``m``)."""
    for u in (src, dst):
        if u not in UNIT_SCALE:
            raise CaptureError(f"units must be one of mm, cm, m; got {u!r}")
    return np.asarray(X, dtype=np.float64) * (UNIT_SCALE[src] / UNIT_SCALE[dst])


class Capture(Sampled):
    """Labelled 3-D marker tracks at a constant frame rate.

    Parameters
    ----------
    points : (n_frames, n_markers, 3) float64
        Positions; a marker that is not seen in a frame is NaN in all three coordinates.
    labels : sequence of str, length n_markers, unique
    fps : float > 0
    units : {"mm", "cm", "m"}
    start : float
        Time of frame 0 in seconds.
    """

    def __init__(self, points, labels: Sequence[str], fps: float, units: str = "mm", start: float = 0.0):
        X = np.array(points, dtype=np.float64)
        if X.ndim != 3 or X.shape[2] != 3:
            raise CaptureError(f"points must be (n_frames, n_markers, 3), got {X.shape}")
        labels = check_names(labels, "marker labels", X.shape[1], CaptureError)
        if np.isinf(X).any():
            raise CaptureError("points contain infinite values (gaps must be NaN)")
        # A gap is a whole marker: a half-NaN point is a gap too.
        X[np.isnan(X).any(axis=2)] = np.nan
        fps = check_fps(fps, CaptureError)
        if units not in UNIT_SCALE:
            raise CaptureError(f"units must be one of mm, cm, m; got {units!r}")
        self.points, self.labels, self.fps, self.units, self.start = X, labels, float(fps), units, float(start)

    @property
    def n_frames(self) -> int:
        return self.points.shape[0]

    @property
    def n_markers(self) -> int:
        return self.points.shape[1]

    @property
    def visible(self) -> np.ndarray:
        """(n_frames, n_markers) bool: marker seen in frame."""
        return ~np.isnan(self.points[..., 0])

    def index(self, label: str) -> int:
        try:
            return self.labels.index(label)
        except ValueError:
            raise CaptureError(f"no marker labelled {label!r}") from None

    def select(self, labels: Sequence[str]) -> "Capture":
        """The capture restricted to ``labels``, in that order."""
        missing = [s for s in labels if s not in self.labels]
        if missing:
            raise CaptureError(f"capture lacks markers: {', '.join(missing)}")
        idx = [self.labels.index(s) for s in labels]
        return Capture(self.points[:, idx], labels, self.fps, self.units, self.start)

    def to_units(self, units: str) -> "Capture":
        return Capture(convert_units(self.points, self.units, units), self.labels, self.fps, units, self.start)

    def __repr__(self) -> str:
        return (f"Capture(n_frames={self.n_frames}, n_markers={self.n_markers}, fps={self.fps:g}, "
                f"units={self.units!r})")
