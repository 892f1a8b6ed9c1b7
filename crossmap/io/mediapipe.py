"""MediaPipe Face Mesh landmark tracks (``.npz`` or ``.json``) as captures in centimetres.

MediaPipe's Python API gives each frame's face as ``NormalizedLandmark`` s: ``x`` and ``y`` in
[0, 1] of the image width and height, ``z`` the depth relative to the head's centre in units
of the image width (smaller is nearer the camera); 468 landmarks, or 478 with the irises.
Two layouts hold a take::

    clip.npz   landmarks (n_frames, n_landmarks, 3) float, NaN in frames where the face was lost
               fps ()  float
               size (2,) image width, height in pixels
    clip.json  {"fps": 25.0, "size": [640, 480],
                "frames": [[{"x": 0.51, "y": 0.42, "z": -0.03}, ...], [], ...]}
               (a lost frame is an empty list or null)

Both are recognized by content: an ``.npz`` with ``landmarks`` and no ``meta`` (crossmap's own
NPZ files carry ``meta``), a JSON document with a ``"frames"`` list and no ``"format"`` field
(crossmap's own JSON documents carry one).

Metric scale. The landmarks are image measurements, so a length needs a reference: the face's
width, the distance between landmarks 234 and 454 (the sides of the face at the cheekbones),
which :data:`FACE_WIDTH_CM` sets to the adult bizygomatic breadth, 13.5 cm (about 14 for men
and 13 for women; MediaPipe's wheels do not ship the canonical face model to take it from).
Pass ``face_width=`` (``--face-width``) for a known face: lengths scale with it, and the
geometric route's similarity to the character absorbs any common scale anyway. The conversion is orthographic: pixels ``(xW, yH, zW)``
about the image centre, times centimetres per pixel, y up and z toward the camera. The scale is
taken per frame from the spread of the head-rigid landmarks (smoothed over a third of a
second), so a face that comes nearer the camera does not seem to grow. What orthography costs
(a perspective camera's nearer points look larger) is measured in ``benchmarks/trackers.py``.
"""

from __future__ import annotations

import json
import re
import zipfile
import zlib
from pathlib import Path

import numpy as np
from scipy.signal import savgol_filter

from crossmap.core.capture import Capture
from crossmap.errors import CaptureError, FormatError
from crossmap.validation import check_fps, reading
from crossmap.io.registry import register_format

__all__ = ["load_mediapipe_npz", "load_mediapipe_json", "save_mediapipe_npz", "save_mediapipe_json",
           "write_landmarks_npz", "write_landmarks_json", "frame_scale", "landmarks_to_cm",
           "cm_to_landmarks", "N_LANDMARKS", "FACE_WIDTH_CM", "WIDTH_LANDMARKS"]

#: Landmark counts Face Mesh gives: without and with the iris landmarks.
N_LANDMARKS = (468, 478)
#: The face's sides at the cheekbones, whose distance sets the metric scale.
WIDTH_LANDMARKS = (234, 454)
#: Their distance on an adult face, cm (bizygomatic breadth).
FACE_WIDTH_CM = 13.5
#: Landmarks the per-frame scale is measured on: the head-rigid ones of crossmap/data/trackers.json.
SCALE_LANDMARKS = (168, 6, 197, 195, 133, 362, 10, 151, 9, 8, 108, 337, 109, 338)
#: Frames of smoothing of the per-frame scale, per second of take.
_SMOOTH_S = 1 / 3
#: Where a writer puts the face: its width as a fraction of the image width.
_FACE_FRACTION = 0.4


def _check_landmarks(L: np.ndarray) -> np.ndarray:
    if L.ndim != 3 or L.shape[1] not in N_LANDMARKS or L.shape[2] != 3:
        raise CaptureError(f"landmarks must be (n_frames, 468 or 478, 3), got {L.shape}")
    if len(L) == 0:
        raise CaptureError("landmarks hold no frame")
    if np.isinf(L).any():
        raise CaptureError("landmarks contain infinite values (a lost face is NaN)")
    lost = np.isnan(L).any(axis=2).all(axis=1)
    if lost.all():
        raise CaptureError(f"the tracker lost the face in all {len(L)} frames (every landmark is NaN)")
    return L


def _check_size(size) -> np.ndarray:
    try:
        size = np.asarray(size, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise CaptureError(f"size must be (image width, height) in pixels, got {size!r}") from None
    if size.shape != (2,) or not (np.isfinite(size) & (size > 0)).all():
        raise CaptureError(f"size must be (image width, height) in pixels, two positive numbers, got {size.tolist()}")
    return size


def _pixels(L: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Normalized landmarks -> pixels about the image centre, y up, z toward the camera."""
    W, H = size
    return np.stack([(L[..., 0] - 0.5) * W, (0.5 - L[..., 1]) * H, -L[..., 2] * W], axis=-1)


def _spread(P: np.ndarray) -> np.ndarray:
    """(n_frames,) RMS distance of each frame's points ``P (n_frames, n, 3)`` to their centroid."""
    return np.sqrt(((P - P.mean(axis=1, keepdims=True)) ** 2).sum(axis=2).mean(axis=1))


def frame_scale(P: np.ndarray, fps: float, face_width: float) -> np.ndarray:
    """(n_frames,) centimetres per pixel for pixel landmarks ``P (n_frames, n_landmarks, 3)``.

    The take's median face width (:data:`WIDTH_LANDMARKS`) is ``face_width`` cm; each frame's
    scale follows the spread of :data:`SCALE_LANDMARKS`, smoothed by a straight-line fit over
    ``_SMOOTH_S`` seconds (Savitzky–Golay); lost frames take their neighbours' scale.
    """
    seen = np.isfinite(P[:, SCALE_LANDMARKS]).all(axis=(1, 2)) & np.isfinite(P[:, WIDTH_LANDMARKS]).all(axis=(1, 2))
    width = np.linalg.norm(P[seen, WIDTH_LANDMARKS[0]] - P[seen, WIDTH_LANDMARKS[1]], axis=1)
    spread = np.full(len(P), np.nan)
    spread[seen] = _spread(P[seen][:, SCALE_LANDMARKS])
    if not seen.any() or not np.median(width) > 0:
        raise CaptureError("the face has no width in any frame (landmarks 234 and 454 coincide)")
    frames = np.arange(len(P))
    spread = np.interp(frames, frames[seen], spread[seen])
    n = min(int(round(_SMOOTH_S * fps)) | 1, len(P) - 1 + len(P) % 2)       # odd, at most n_frames
    if n >= 3:   # a local straight-line fit: a face moving steadily toward the camera keeps its size
        spread = savgol_filter(spread, n, 1, mode="interp")
    return face_width * (np.median(_spread(P[seen][:, SCALE_LANDMARKS])) / np.median(width)) / spread


def landmarks_to_cm(landmarks, size, fps: float, *, face_width: float = FACE_WIDTH_CM) -> np.ndarray:
    """Normalized Face Mesh landmarks -> ``X (n_frames, n_landmarks, 3)`` centimetres, y up.

    Parameters
    ----------
    landmarks : (n_frames, 468 | 478, 3) float, NaN where the face was lost
    size : (2,) image width and height, pixels
    fps : float
    face_width : float
        The face's width (landmarks 234 to 454) in cm.
    """
    L = _check_landmarks(np.asarray(landmarks, dtype=np.float64))
    size = _check_size(size)
    if not (np.isfinite(face_width) and face_width > 0):
        raise CaptureError(f"face_width must be a positive number of cm, got {face_width!r}")
    P = _pixels(L, size)
    return P * frame_scale(P, check_fps(fps, CaptureError), face_width)[:, None, None]


def cm_to_landmarks(X, size, fps: float, *, face_width: float = FACE_WIDTH_CM) -> np.ndarray:
    """The inverse of :func:`landmarks_to_cm` for a face whose rigid landmarks keep their spread:
    ``X (n_frames, n_landmarks, 3)`` cm -> normalized landmarks, the face ``face_width`` cm wide
    filling ``_FACE_FRACTION`` of the image width."""
    X = _check_landmarks(np.asarray(X, dtype=np.float64))
    W, H = _check_size(size)
    width = np.nanmedian(np.linalg.norm(X[:, WIDTH_LANDMARKS[0]] - X[:, WIDTH_LANDMARKS[1]], axis=1))
    k = face_width / (_FACE_FRACTION * W) * (width / face_width)   # cm per pixel
    P = X / k
    return np.stack([P[..., 0] / W + 0.5, 0.5 - P[..., 1] / H, -P[..., 2] / W], axis=-1)


def _capture(path: Path, L, size, fps, face_width) -> Capture:
    with reading(path):
        X = landmarks_to_cm(L, size, fps, face_width=face_width)
        return Capture(X, [f"mp{i}" for i in range(X.shape[1])], fps, "cm")


def _load_npz(path: Path, face_width: float) -> Capture:
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError) as e:
        raise FormatError(path, f"not a readable NPZ file ({e})") from None
    for key, what in (("landmarks", "(n_frames, n_landmarks, 3) normalized landmarks"),
                      ("fps", "the frame rate"), ("size", "the image (width, height) in pixels")):
        if key not in arrays:
            raise FormatError(path, f"MediaPipe landmark file lacks {key!r}: {what}")
    try:
        fps = float(arrays["fps"])
    except (TypeError, ValueError):
        raise FormatError(path, f"fps must be one number, got an array of shape {arrays['fps'].shape}") from None
    return _capture(path, arrays["landmarks"], arrays["size"], fps, face_width)


def _frame(path: Path, i: int, frame) -> list:
    if frame is None:
        return []
    if not isinstance(frame, list):
        raise FormatError(path, f"frame {i} is not a list of landmarks")
    try:
        return [(p["x"], p["y"], p["z"]) for p in frame]
    except (TypeError, KeyError) as e:
        raise FormatError(path, f"frame {i}: each landmark must be an object with x, y and z ({e!r} missing)") from None


def _load_json(path: Path, face_width: float) -> Capture:
    try:
        with reading(path):
            doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise FormatError(path, f"invalid JSON: {e}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("frames"), list):
        raise FormatError(path, "expected a MediaPipe landmark document {\"fps\", \"size\", \"frames\": [...]}")
    for key, what in (("fps", "the frame rate"), ("size", "the image [width, height] in pixels")):
        if key not in doc:
            raise FormatError(path, f"MediaPipe landmark file lacks {key!r}: {what}")
    frames = [_frame(path, i, f) for i, f in enumerate(doc["frames"])]
    counts = {len(f) for f in frames} - {0}
    if len(counts) > 1:
        raise FormatError(path, f"frames hold different numbers of landmarks: {sorted(counts)}")
    n = counts.pop() if counts else N_LANDMARKS[0]
    L = np.full((len(frames), n, 3), np.nan)
    try:
        for i, f in enumerate(frames):
            if f:
                L[i] = f
    except (TypeError, ValueError):
        raise FormatError(path, f"frame {i} has a non-numeric coordinate") from None
    return _capture(path, L, doc["size"], doc["fps"], face_width)


def load_mediapipe_npz(path: str | Path, face_width: float = FACE_WIDTH_CM) -> Capture:
    """Read a MediaPipe Face Mesh ``.npz`` track (see the module docstring) into a
    :class:`Capture` in cm labelled ``mp0`` ... ``mp467`` (or ``mp477``), NaN where lost."""
    path = Path(path)
    with reading(path):
        path.open("rb").close()
    return _load_npz(path, face_width)


def load_mediapipe_json(path: str | Path, face_width: float = FACE_WIDTH_CM) -> Capture:
    """Read a MediaPipe Face Mesh JSON track, as :func:`load_mediapipe_npz` reads ``.npz``."""
    path = Path(path)
    with reading(path):
        path.open("rb").close()
    return _load_json(path, face_width)


def _sniff_npz(path: Path) -> bool:
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
    except zipfile.BadZipFile:
        return False
    return "landmarks.npy" in names and "meta.npy" not in names


_FRAMES = re.compile(rb'"frames"\s*:\s*\[')


def _sniff_json(path: Path) -> bool:
    """A ``"frames": [`` list in a document without crossmap's ``"format"`` field."""
    with open(path, "rb") as f:
        head = f.read(1 << 16)
    return _FRAMES.search(head) is not None and b'"format"' not in head


def _normalized(capture: Capture, size, face_width: float) -> np.ndarray:
    expected = [f"mp{i}" for i in range(capture.n_markers)]
    if capture.n_markers not in N_LANDMARKS or list(capture.labels) != expected:
        raise CaptureError(f"a MediaPipe file holds landmarks mp0 ... mp467 (or mp477) in order; the capture "
                           f"has {capture.n_markers} markers ({', '.join(capture.labels[:3])}, ...)")
    return cm_to_landmarks(capture.to_units("cm").points, size, capture.fps, face_width=face_width)


def write_landmarks_npz(stream, landmarks, fps: float, size) -> None:
    """Normalized landmarks ``(n_frames, 468 | 478, 3)`` (NaN where lost) as a MediaPipe ``.npz``."""
    L = _check_landmarks(np.asarray(landmarks, dtype=np.float64))
    size = _check_size(size)
    np.savez_compressed(stream, landmarks=L, fps=np.float64(check_fps(fps, CaptureError)),
                        size=size.astype(np.int64))


def write_landmarks_json(stream, landmarks, fps: float, size) -> None:
    """Normalized landmarks as MediaPipe JSON to a text stream (a lost frame as ``[]``)."""
    L = _check_landmarks(np.asarray(landmarks, dtype=np.float64))
    size = _check_size(size)
    frames = [[] if np.isnan(f).any() else [{"x": x, "y": y, "z": z} for x, y, z in f.tolist()] for f in L]
    json.dump({"fps": check_fps(fps, CaptureError), "size": [int(v) for v in size], "frames": frames}, stream)


def save_mediapipe_npz(capture: Capture, stream, *, size=(640, 480), face_width: float = FACE_WIDTH_CM) -> None:
    """Write a landmark capture (labels ``mp<index>``) as a MediaPipe ``.npz`` to a binary stream,
    the face ``face_width`` cm wide filling 40% of an image of ``size`` pixels."""
    write_landmarks_npz(stream, _normalized(capture, size, face_width), capture.fps, size)


def save_mediapipe_json(capture: Capture, stream, *, size=(640, 480), face_width: float = FACE_WIDTH_CM) -> None:
    """Write a landmark capture as MediaPipe JSON to a text stream (lost frames as ``[]``)."""
    write_landmarks_json(stream, _normalized(capture, size, face_width), capture.fps, size)


register_format("mediapipe-npz", [".npz"], load=load_mediapipe_npz, save={Capture: save_mediapipe_npz}, sniff=_sniff_npz)
register_format("mediapipe-json", [".json"], load=load_mediapipe_json, save={Capture: save_mediapipe_json},
                binary=False, sniff=_sniff_json)
