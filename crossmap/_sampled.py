"""What every constant-frame-rate track (capture, curves) shares: its time line and checks."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import CrossmapError


def check_names(names: Sequence[str], what: str, count: int, error=CrossmapError) -> tuple[str, ...]:
    """Names as a tuple of str; ``count`` of them, unique."""
    names = tuple(str(n) for n in names)
    if len(names) != count:
        raise error(f"{what} has {len(names)} entries but the data has {count}")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise error(f"duplicate {what}: {', '.join(dup)}")
    return names


def check_fps(fps, error=CrossmapError) -> float:
    if not (np.isfinite(fps) and fps > 0):
        raise error(f"fps must be a positive number, got {fps!r}")
    return float(fps)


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
