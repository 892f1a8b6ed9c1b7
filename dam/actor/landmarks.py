"""Video-tracker landmark tracks of the virtual actor, with ground truth.

A webcam or phone tracker (MediaPipe Face Mesh, OpenFace) sees the face through a perspective
camera and reports landmarks with its own errors. This module films a rig's face that way: the
surface points where MediaPipe puts its 478 landmarks on that character (``dam/data/landmarks.json``,
found by running MediaPipe on renders, ``tools/tracker_tables.py``) move with the rig's controls,
the head moves (turns of several degrees, a few centimetres, toward the camera too), a pinhole
camera projects them, and the tracker's errors are added:

- **jitter**: white noise per landmark and frame plus a slowly drifting per-landmark error (an
  AR(1) process, correlation 0.9 frame to frame), in pixels; depth (which a monocular tracker
  only estimates) gets ``DEPTH_NOISE`` times more;
- **lost frames**: runs of frames where the face is not found (NaN, as both trackers report it).

Two layouts come out, exactly as the trackers write them: MediaPipe's normalized landmarks
(``x, y`` in image fractions, ``z`` relative to the face's centre in image widths) for
:func:`crossmap.io.mediapipe.write_landmarks_npz` / ``_json``, and OpenFace's 68 iBUG landmarks
in camera millimetres (x right, y down, z away), the iBUG points being where their MediaPipe
counterparts sit (the ICT-FaceKit correspondence of the same tool).

This is test data, not a tracker model: the virtual actor's articulation is never adjusted.
"""

from __future__ import annotations

import functools
import json
import warnings
from dataclasses import dataclass
from importlib import resources

import numpy as np
from scipy.spatial.transform import Rotation

from crossmap.core.capture import Capture
from crossmap.core.rig import Rig
from crossmap.markers.embedding import embedding_basis, embedding_neutral

from dam.actor.takes import _smooth_motion

__all__ = ["Camera", "Jitter", "landmark_embedding", "landmark_points", "film", "to_mediapipe", "to_openface",
           "ibug_from_mediapipe", "DEPTH_NOISE"]

DEPTH_NOISE = 1.5


@dataclass(frozen=True)
class Camera:
    """A pinhole camera ``distance`` cm in front of the face; ``fov`` vertical degrees; ``size`` pixels."""

    distance: float = 50.0
    fov: float = 40.0
    size: tuple = (640, 480)

    @property
    def focal(self) -> float:
        return 0.5 * self.size[1] / np.tan(np.radians(self.fov) / 2)


@dataclass(frozen=True)
class Jitter:
    """Tracker errors: white and drifting pixel noise, lost-frame runs, head motion."""

    white_px: float = 0.4
    drift_px: float = 0.4
    lost: float = 0.03                  # fraction of frames in lost runs
    lost_run: tuple = (2, 8)            # frames per run
    head_deg: float = 8.0               # peak head turn
    head_cm: float = 2.0                # peak head travel (x, y, and toward the camera)


@functools.cache
def _table() -> dict:
    return json.loads(resources.files("dam").joinpath("data/landmarks.json").read_text(encoding="utf-8"))


def landmark_embedding(character: str) -> tuple[np.ndarray, np.ndarray]:
    """Faces (478,) and barycentric weights (478, corners) of MediaPipe's landmarks on a shipped
    character's neutral (``"actor"`` or ``"tilly"``)."""
    table = _table()
    if character not in table:
        raise KeyError(f"no landmark embedding for {character!r}; there are: "
                       + ", ".join(k for k, v in table.items() if isinstance(v, dict) and "faces" in v))
    return np.asarray(table[character]["faces"], dtype=np.int64), np.asarray(table[character]["bary"])


def ibug_from_mediapipe() -> np.ndarray:
    """(68,) the MediaPipe landmark standing for each iBUG-68 landmark."""
    m = _table()["ibug68_from_mediapipe"]
    return np.asarray([m[str(j)] for j in range(68)], dtype=np.int64)


def landmark_points(rig: Rig, character: str, w) -> np.ndarray:
    """(n_frames, 478, 3) landmark surface points of ``rig`` (the shipped ``character``) at
    weights ``w (n_frames, n_controls)``, in the rig's units and head frame."""
    faces, bary = landmark_embedding(character)
    base = embedding_neutral(rig, faces, bary)
    A = embedding_basis(rig, faces, bary).reshape(len(faces), 3, rig.n_controls)
    return base + np.einsum("nck,tk->tnc", A, np.asarray(w, dtype=np.float64))


def film(points_cm: np.ndarray, fps: float, rng: np.random.Generator, *, camera: Camera = Camera(),
         jitter: Jitter = Jitter()) -> tuple[np.ndarray, np.ndarray]:
    """The landmarks of a moving head in the camera: pixels and depth, with the tracker's errors.

    Parameters
    ----------
    points_cm : (n_frames, n, 3) float
        Landmarks in the head frame (cm, y up, the face looking along +z).
    fps : float
    rng : numpy Generator

    Returns
    -------
    uvz : (n_frames, n, 3) float64
        Pixel column, pixel row and depth along the view axis (cm); NaN in lost frames.
    centre_depth : (n_frames,) float64
        Depth of the face's centre (the landmarks' mean), which MediaPipe's z is relative to.
    """
    P = np.asarray(points_cm, dtype=np.float64)
    n = len(P)
    centre = np.nanmean(P[0], axis=0)
    R = Rotation.from_euler("YXZ", _smooth_motion(n, fps, jitter.head_deg, rng) * [1.0, 0.6, 0.4],
                            degrees=True).as_matrix()
    t = _smooth_motion(n, fps, jitter.head_cm, rng)
    X = np.einsum("nij,nmj->nmi", R, P - centre) + t[:, None]           # camera-centred, face at origin
    depth = camera.distance - X[..., 2]
    f, (W, H) = camera.focal, camera.size
    uvz = np.stack([W / 2 + f * X[..., 0] / depth, H / 2 - f * X[..., 1] / depth, depth], axis=-1)
    drift = np.zeros(P.shape)
    for k in range(1, n):
        drift[k] = 0.9 * drift[k - 1] + np.sqrt(1 - 0.81) * jitter.drift_px * rng.standard_normal(P.shape[1:])
    noise = jitter.white_px * rng.standard_normal(P.shape) + drift
    px_per_cm = f / depth.mean(axis=1)                                    # (n,)
    uvz[..., :2] += noise[..., :2]
    uvz[..., 2] += DEPTH_NOISE * noise[..., 2] / px_per_cm[:, None]
    lost = np.zeros(n, bool)
    for _ in range(rng.poisson(jitter.lost * n / np.mean(jitter.lost_run))):
        length = int(rng.integers(*jitter.lost_run, endpoint=True))
        start = int(rng.integers(0, max(1, n - length)))
        lost[start:start + length] = True
    uvz[lost] = np.nan
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # lost frames have no centre
        return uvz, np.nanmean(uvz[..., 2], axis=1)


def to_mediapipe(uvz: np.ndarray, centre_depth: np.ndarray, camera: Camera = Camera()) -> np.ndarray:
    """Pixels and depth -> MediaPipe's normalized landmarks (n_frames, n, 3): ``x, y`` image
    fractions, ``z`` depth relative to the face's centre in image widths at the centre's scale."""
    W, H = camera.size
    z = (uvz[..., 2] - centre_depth[:, None]) * (camera.focal / centre_depth[:, None]) / W
    return np.stack([uvz[..., 0] / W, uvz[..., 1] / H, z], axis=-1)


def to_openface(uvz: np.ndarray, fps: float, camera: Camera = Camera(), *, start: float = 0.0) -> Capture:
    """Pixels and depth of the 68 iBUG landmarks -> OpenFace's camera-space points as the capture
    :func:`crossmap.io.openface.save_openface` writes (labels ``of0`` ... ``of67``, cm, y up)."""
    W, H = camera.size
    x = (uvz[..., 0] - W / 2) * uvz[..., 2] / camera.focal
    y = -(uvz[..., 1] - H / 2) * uvz[..., 2] / camera.focal
    X = np.stack([x, y, -uvz[..., 2]], axis=-1)        # y up, z toward the camera (the camera at 0)
    return Capture(X, [f"of{j}" for j in range(X.shape[1])], fps, "cm", start)
