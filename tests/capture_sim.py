"""Synthetic captures with known truth for the cross-mapping tests and benchmarks.

The virtual actor (``dam.actor``) renders the *actor's* face; these helpers render any rig's own
points (marker sites or vertices) the way an optical system would deliver them: rigid head motion,
Gaussian marker noise and dropout runs, in millimetres. They never change the virtual actor.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from crossmap import Capture

HEAD_CENTRE_MM = np.array([0.0, 1650.0, 0.0])


def smooth_motion(n: int, fps: float, amplitude: float, rng, dims: int = 3) -> np.ndarray:
    """(n, dims) sums of three random low-frequency sinusoids, peak about ``amplitude``."""
    t = np.arange(n) / fps
    f = rng.uniform(0.08, 0.6, size=(dims, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(dims, 3))
    a = rng.uniform(0.3, 1.0, size=(dims, 3))
    return amplitude * (a[..., None] * np.sin(2 * np.pi * f[..., None] * t + phase[..., None])).sum(axis=1).T / 2


def dropout_mask(rng, n_frames: int, n_markers: int, fraction: float, runs=(3, 40)) -> np.ndarray:
    """(n_frames, n_markers) bool, True where seen; gaps are runs of ``runs`` frames covering
    about ``fraction`` of the marker-frames."""
    seen = np.ones((n_frames, n_markers), bool)
    if fraction <= 0:
        return seen
    rate = fraction / np.mean(runs)
    starts = np.argwhere(rng.uniform(size=(n_frames, n_markers)) < rate)
    lengths = rng.integers(runs[0], runs[1], endpoint=True, size=len(starts))
    for (s, k), n in zip(starts, lengths):
        seen[s:s + n, k] = False
    return seen


def record(points, labels, fps: float, rng, *, units: str = "cm", noise_mm: float = 0.2,
           missing: float = 0.1, head_deg: float = 2.5, head_mm: float = 3.0):
    """Points ``(n_frames, n_points, 3)`` in ``units`` as a moving-head capture in mm.

    Returns the capture and the head poses ``(R (n, 3, 3), t (n, 3))`` in mm, with
    ``X = R p + t`` before noise.
    """
    scale = {"mm": 1.0, "cm": 10.0, "m": 1000.0}[units]
    n = len(points)
    R = Rotation.from_euler("YXZ", smooth_motion(n, fps, head_deg, rng), degrees=True).as_matrix()
    t = HEAD_CENTRE_MM + smooth_motion(n, fps, head_mm, rng)
    X = np.einsum("nij,nmj->nmi", R, np.asarray(points) * scale) + t[:, None]
    X += noise_mm * rng.standard_normal(X.shape)
    X[~dropout_mask(rng, n, X.shape[1], missing)] = np.nan
    return Capture(X, labels, fps, "mm"), (R, t)


def drive_curves(names, n_frames: int, fps: float, rng, *, prefixes=("jaw", "mouth"), peak=(0.3, 0.8)):
    """(n_frames, len(names)) weights: smooth random bursts on the controls whose names start with
    ``prefixes`` (each active about a third of the time, peaks in ``peak``), 0 elsewhere."""
    t = np.arange(n_frames) / fps
    W = np.zeros((n_frames, len(names)))
    for k, name in enumerate(names):
        if not name.startswith(tuple(prefixes)):
            continue
        f = rng.uniform(0.3, 1.2, size=2)
        phase = rng.uniform(0, 2 * np.pi, size=2)
        wave = 0.5 * (np.sin(2 * np.pi * f[0] * t + phase[0]) + np.sin(2 * np.pi * f[1] * t + phase[1]))
        W[:, k] = rng.uniform(*peak) * np.clip((wave - 0.3) / 0.7, 0.0, 1.0) ** 2
    return W
