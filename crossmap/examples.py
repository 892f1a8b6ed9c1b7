"""Example data: captures with known truth, made from the committed characters.

Any rig's own points (marker sites or vertices) recorded the way an optical system delivers them
(:func:`record`: rigid head motion, Gaussian marker noise and dropout runs, in millimetres), driven
by smooth random bursts of its jaw and mouth controls (:func:`drive_curves`). :func:`example_takes`
and :func:`example_key_faces` put them together as a notebook or a test wants them: the ``actor``
face performing, its markers captured, and the same performance as the truth on a character's
controls. (The virtual actor of :mod:`dam.actor` speaks sentences; these are not speech.)

::

    from crossmap import examples
    takes = examples.example_takes(4)          # [(capture, truth curves), ...]
    keys_capture, keys = examples.example_key_faces()
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


from crossmap.core.capture import Capture
from crossmap.core.curves import Curves
from crossmap.io.keys import KeyFaces

__all__ = ["record", "drive_curves", "smooth_motion", "dropout_mask", "example_takes", "example_key_faces"]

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


def example_takes(n_takes: int = 4, *, seconds: float = 6.0, fps: float = 60.0, actor: str = "actor",
                  character: str = "tilly", seed: int = 0, noise_mm: float = 0.2,
                  missing: float = 0.05) -> list[tuple[Capture, Curves]]:
    """Takes of the ``actor`` face performing random jaw and mouth bursts, with the truth.

    Each take starts neutral (half a second at rest, seen whole, then the bursts fade in), as a
    take recorded for retargeting does.

    Returns
    -------
    list of (Capture, Curves)
        Each take's markers (the actor's 40 sites, mm, moving head, noise and gaps) and the
        performance on the ``character``'s controls (the controls both rigs share; the others 0).
    """
    from crossmap.characters import load_character

    actor_rig, char_rig = load_character(actor), load_character(character)
    rng = np.random.default_rng(seed)
    n = int(round(seconds * fps))
    takes = []
    rest = int(round(0.5 * fps))
    fade = np.clip((np.arange(n) - rest) / rest, 0.0, 1.0)[:, None] ** 2
    for _ in range(n_takes):
        W = drive_curves(actor_rig.controls, n, fps, rng) * fade
        capture, _ = record(actor_rig.site_positions(W), actor_rig.sites.labels, fps, rng, units=actor_rig.units,
                            noise_mm=noise_mm, missing=0.0)
        seen = dropout_mask(rng, n, capture.n_markers, missing)
        seen[:rest] = True
        capture.points[~seen] = np.nan
        shared = {name: W[:, k] for k, name in enumerate(actor_rig.controls)}
        truth = np.column_stack([shared.get(name, np.zeros(n)) for name in char_rig.controls])
        takes.append((capture, Curves(truth, char_rig.controls, fps)))
    return takes


def example_key_faces(*, actor: str = "actor", character: str = "tilly", hold: int = 20, fps: float = 60.0,
                      seed: int = 0, noise_mm: float = 0.2) -> tuple[Capture, KeyFaces]:
    """The ``actor`` holding the neutral and each of the ``character``'s controls it shares at weight
    1, ``hold`` frames each: the key-face route's capture and its key-face file."""
    from crossmap.characters import load_character

    actor_rig, char_rig = load_character(actor), load_character(character)
    names = [name for name in char_rig.controls if name in actor_rig.controls]
    poses = [np.zeros(actor_rig.n_controls)] + [actor_rig.weights(**{name: 1.0}) for name in names]
    W = np.repeat(np.stack(poses), hold, axis=0)
    capture, _ = record(actor_rig.site_positions(W), actor_rig.sites.labels, fps, np.random.default_rng(seed),
                        units=actor_rig.units, noise_mm=noise_mm, missing=0.0)
    holds = [(i * hold, (i + 1) * hold - 1) for i in range(len(poses))]
    return capture, KeyFaces(holds[0], dict(zip(names, holds[1:])), capture="keys.c3d", fps=fps)
