"""Control curves: ``values (n_frames, n_controls)`` sampled at a constant frame rate."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from crossmap.core.sampled import Sampled
from crossmap.errors import CurvesError
from crossmap.validation import check_fps, check_names

__all__ = ["Curves"]


class Curves(Sampled):
    """Named control curves (blend-shape weights) over time.

    Parameters
    ----------
    values : (n_frames, n_controls) float64
    controls : sequence of str, length n_controls, unique
        The control each column animates.
    fps : float > 0
    start : float
        Time of frame 0 in seconds.
    """

    def __init__(self, values, controls: Sequence[str], fps: float, start: float = 0.0):
        W = np.array(values, dtype=np.float64)
        if W.ndim != 2:
            raise CurvesError(f"values must be (n_frames, n_controls), got {W.shape}")
        controls = check_names(controls, "control names", W.shape[1], CurvesError)
        if not np.isfinite(W).all():
            bad = sorted({controls[k] for k in np.flatnonzero(~np.isfinite(W).all(axis=0))})
            raise CurvesError(f"curve values contain NaN or infinite values (controls {', '.join(bad)})")
        fps = check_fps(fps, CurvesError)
        self.values, self.controls, self.fps, self.start = W, controls, float(fps), float(start)

    @property
    def names(self) -> tuple[str, ...]:
        """Alias of :attr:`controls` (the name of earlier versions)."""
        return self.controls

    @property
    def n_frames(self) -> int:
        return self.values.shape[0]

    @property
    def n_controls(self) -> int:
        return self.values.shape[1]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.controls.index(name)]
        except ValueError:
            raise CurvesError(f"no curve named {name!r}; curves are {', '.join(self.controls)}") from None

    def select(self, names: Sequence[str]) -> "Curves":
        """Curves for ``names`` in that order; a name this object lacks is an error."""
        return Curves(np.column_stack([self[n] for n in names]) if names else np.zeros((self.n_frames, 0)),
                      names, self.fps, self.start)

    def resample(self, fps: float) -> "Curves":
        """Linear resampling onto a new constant frame rate over the same time span."""
        n = max(1, int(round(self.duration * fps)))
        t = self.start + np.arange(n) / fps
        cols = [np.interp(t, self.times, self.values[:, k]) for k in range(self.n_controls)]
        return Curves(np.column_stack(cols) if cols else np.zeros((n, 0)), self.controls, fps, self.start)

    def slice(self, t0: float, t1: float) -> "Curves":
        """Frames with ``t0 <= time < t1``."""
        keep = (self.times >= t0) & (self.times < t1)
        first = int(np.argmax(keep)) if keep.any() else 0
        return Curves(self.values[keep], self.controls, self.fps, self.start + first / self.fps)

    def __repr__(self) -> str:
        return f"Curves(n_frames={self.n_frames}, n_controls={self.n_controls}, fps={self.fps:g})"
