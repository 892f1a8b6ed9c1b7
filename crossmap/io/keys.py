"""The key-face file (``keys.json``): which capture frames show the neutral and each key face.

The paper's cross-mapping has the actor perform the character's key faces; this file says where
in a capture (``keys.c3d`` beside it, unless ``capture`` names another file) each one is held::

    {"format": "crossmap-keys", "format_version": 1, "capture": "keys.c3d", "fps": 60,
     "neutral": [0, 19],
     "controls": {"jawOpen": [20, 39], "mouthSmile_L": 52, ...}}

A hold is an inclusive ``[first, last]`` frame range or a single frame. ``dam corpus`` writes
this file; an artist can write one by hand for a studio capture (``crossmap keys`` proposes
frames). Files written before the format was named (only ``neutral``, ``controls`` and
``frames``) are read too.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from crossmap.errors import CrossmapError, FormatError
from crossmap.validation import read_json_object
from crossmap.io.registry import register_format

__all__ = ["KeyFaces", "read_keys", "save_keys", "KEYS_FORMAT", "KEYS_VERSION"]

KEYS_FORMAT = "crossmap-keys"
KEYS_VERSION = 1


@dataclass(frozen=True)
class KeyFaces:
    """Frame ranges of the neutral and of each control's key face in one capture.

    Attributes
    ----------
    neutral : (first, last) inclusive frame range
    controls : dict name -> (first, last) inclusive frame range
    capture : str or None
        The capture file, relative to the keys file's folder.
    fps : float or None
        The capture's frame rate, when the writer knew it (checked against the capture).
    """

    neutral: tuple[int, int]
    controls: dict[str, tuple[int, int]] = field(default_factory=dict)
    capture: str | None = None
    fps: float | None = None

    def frame(self, name: str) -> int:
        """The representative (middle) frame of ``name``'s hold; ``"neutral"`` for the neutral."""
        first, last = self.neutral if name == "neutral" else self.controls[name]
        return (first + last) // 2

    def check(self, n_frames: int, control_names) -> None:
        """Raise :class:`CrossmapError` when a hold lies past ``n_frames`` or names a control that
        is not among ``control_names`` (the rig's)."""
        unknown = [n for n in self.controls if n not in set(control_names)]
        if unknown:
            raise CrossmapError(f"key faces name controls the rig lacks: {', '.join(unknown)}")
        late = [n for n, (_, last) in [("neutral", self.neutral), *self.controls.items()] if last >= n_frames]
        if late:
            raise CrossmapError(f"key-face frames past the capture's end (frame {n_frames - 1}): "
                                f"{', '.join(late)}")

    def to_dict(self) -> dict:
        out = {"format": KEYS_FORMAT, "format_version": KEYS_VERSION}
        if self.capture is not None:
            out["capture"] = self.capture
        if self.fps is not None:
            out["fps"] = self.fps
        out["neutral"] = list(self.neutral)
        out["controls"] = {n: list(r) for n, r in self.controls.items()}
        out["frames"] = {n: self.frame(n) for n in ("neutral", *self.controls)}
        return out


def _hold(path: Path, what: str, value) -> tuple[int, int]:
    """A frame or an inclusive [first, last] range as a (first, last) pair of ints >= 0."""
    if isinstance(value, bool):
        value = None
    if isinstance(value, int):
        value = [value, value]
    if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int) and not isinstance(v, bool)
                                                                  for v in value)):
        raise FormatError(path, f"{what} must be a frame number or a [first, last] frame range, got {value!r}")
    first, last = value
    if not 0 <= first <= last:
        raise FormatError(path, f"{what} range {value} must satisfy 0 <= first <= last")
    return first, last


def read_keys(path: str | Path) -> KeyFaces:
    """Read and validate a ``keys.json`` file; every error names it."""
    path = Path(path)
    data = read_json_object(path, format=KEYS_FORMAT, version=KEYS_VERSION)
    if "neutral" not in data or not isinstance(data.get("controls"), dict):
        raise FormatError(path, "a key-face file needs 'neutral' and a 'controls' object")
    controls = {str(n): _hold(path, f"controls.{n}", v) for n, v in data["controls"].items()}
    fps = data.get("fps")
    if fps is not None and not (isinstance(fps, (int, float)) and fps > 0):
        raise FormatError(path, f"fps must be a positive number, got {fps!r}")
    capture = data.get("capture")
    if capture is not None and not isinstance(capture, str):
        raise FormatError(path, f"capture must be a file name, got {capture!r}")
    return KeyFaces(_hold(path, "neutral", data["neutral"]), controls, capture,
                    None if fps is None else float(fps))


def save_keys(keys: KeyFaces, stream) -> None:
    """Write ``keys`` as JSON to a text stream."""
    stream.write(json.dumps(keys.to_dict(), indent=1))


register_format("keys", [".json"], load=read_keys, save={KeyFaces: save_keys}, binary=False)
