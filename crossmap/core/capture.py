"""Captured marker (or vertex) tracks: ``X (n_frames, n_markers, 3)`` with NaN for gaps."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from crossmap.core.sampled import Sampled
from crossmap.errors import CaptureError
from crossmap.validation import check_fps, check_names, check_units, convert_units

__all__ = ["Capture", "convert_units", "to_y_up", "fullest_frame"]

#: Rotations taking a capture volume with the given up axis to y-up, z toward the camera.
_TO_Y_UP = {"y": np.eye(3), "z": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])}


def to_y_up(X: np.ndarray, up: str) -> np.ndarray:
    """Points ``X (..., 3)`` of a capture volume whose vertical axis is ``up`` (``"y"`` or ``"z"``,
    as Vicon writes C3D) in crossmap's y-up frame; a right-handed rotation, so nothing mirrors."""
    if up not in _TO_Y_UP:
        raise CaptureError(f"up must be 'y' or 'z', got {up!r}")
    return np.asarray(X, dtype=np.float64) @ _TO_Y_UP[up].T


def fullest_frame(X) -> int:
    """The first frame with the most visible markers of ``X (n_frames, n_markers, 3)``."""
    return int(np.argmax(np.isfinite(X[..., 0]).sum(axis=1)))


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
        check_units(units, CaptureError)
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
        """The same capture with lengths in ``units``."""
        check_units(units, CaptureError)
        return Capture(convert_units(self.points, self.units, units), self.labels, self.fps, units, self.start)

    def to_y_up(self, up: str) -> "Capture":
        """The capture turned from a volume whose vertical axis is ``up`` into y-up."""
        return Capture(to_y_up(self.points, up), self.labels, self.fps, self.units, self.start)

    def __repr__(self) -> str:
        return (f"Capture(n_frames={self.n_frames}, n_markers={self.n_markers}, fps={self.fps:g}, "
                f"units={self.units!r})")
