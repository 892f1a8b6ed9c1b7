"""What every constant-frame-rate track (capture, curves) shares: its time line."""

from __future__ import annotations

import numpy as np


class Sampled:
    """Mixin for tracks with ``n_frames`` frames at ``fps`` starting at ``start`` seconds."""

    fps: float
    start: float

    @property
    def n_frames(self) -> int:
        raise NotImplementedError

    @property
    def duration(self) -> float:
        """Seconds covered by the frames."""
        return self.n_frames / self.fps

    @property
    def times(self) -> np.ndarray:
        """(n_frames,) seconds."""
        return self.start + np.arange(self.n_frames) / self.fps
