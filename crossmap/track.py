"""``crossmap track``: a video through MediaPipe Face Mesh into a landmark track, and its audio.

MediaPipe's Face Mesh solution (``mediapipe.solutions``, which bundles its landmark model) ships
only up to 0.10.21, and those wheels pin numpy < 2: installing it would downgrade crossmap's
own environment. So it lives in a tool environment of its own (``make mediapipe`` makes
``.tools/mediapipe-venv``), and :func:`track_video` runs :mod:`crossmap.mediapipe_worker` (a
script that imports only numpy, OpenCV and MediaPipe) with that environment's interpreter. The
worker writes the MediaPipe ``.npz`` layout of :mod:`crossmap.io.mediapipe`; the audio track is
extracted with imageio-ffmpeg as 16 kHz mono WAV, what ``dam align`` reads.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from importlib import resources
from pathlib import Path

from crossmap.errors import CrossmapError, FileAccessError, FormatError
from crossmap.io.atomic import atomic_file, scratch_file

__all__ = ["track_video", "extract_audio", "tool_python", "TOOL_PYTHON_ENV"]

#: environment variable naming the MediaPipe tool environment's interpreter
TOOL_PYTHON_ENV = "CROSSMAP_MEDIAPIPE_PYTHON"
_DEFAULT = Path(".tools") / "mediapipe-venv" / "bin" / "python"


def tool_python(python: str | os.PathLike | None = None) -> Path:
    """The MediaPipe tool environment's interpreter: ``python``, else ``$CROSSMAP_MEDIAPIPE_PYTHON``,
    else ``.tools/mediapipe-venv/bin/python`` under the current folder."""
    path = Path(python or os.environ.get(TOOL_PYTHON_ENV) or _DEFAULT)
    if not path.is_file():
        raise CrossmapError(f"MediaPipe's tool environment is not at {path}: run `make mediapipe` (a separate "
                            f"virtual environment, as mediapipe 0.10.21 pins numpy < 2) or pass --python / "
                            f"set {TOOL_PYTHON_ENV}")
    return path


def _one_line(text: str) -> str:
    lines = [line for line in text.strip().splitlines() if line.strip()]
    return lines[-1] if lines else "no message"


def track_video(video, out, *, python=None, fps: float | None = None) -> None:
    """Track the face of ``video`` with MediaPipe Face Mesh into ``out`` (MediaPipe ``.npz``).

    Raises
    ------
    FileAccessError
        ``video`` is missing.
    CrossmapError
        No tool environment, or the worker failed (its last line in the message).
    """
    video, out = Path(video), Path(out)
    if not video.is_file():
        raise FileAccessError(video, "no such file")
    if out.suffix.lower() != ".npz":
        raise CrossmapError(f"{out}: a landmark track is written as .npz")
    worker = resources.files("crossmap").joinpath("mediapipe_worker.py")
    with scratch_file(".npz") as tmp:
        cmd = [str(tool_python(python)), str(worker), str(video), "--out", tmp] + (["--fps", str(fps)] if fps else [])
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            raise FormatError(video, f"MediaPipe could not track it ({_one_line(run.stderr)})")
        with open(tmp, "rb") as src, atomic_file(out, "wb") as dst:
            shutil.copyfileobj(src, dst)


def extract_audio(video, out, *, rate: int = 16000) -> None:
    """The audio track of ``video`` as mono WAV at ``rate`` Hz in ``out`` (imageio-ffmpeg).

    Raises
    ------
    FormatError
        The video has no audio track, or ffmpeg cannot read it.
    """
    import imageio_ffmpeg

    video, out = Path(video), Path(out)
    if not video.is_file():
        raise FileAccessError(video, "no such file")
    with scratch_file(".wav") as tmp:
        cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-loglevel", "error", "-y", "-i", str(video), "-vn",
               "-ac", "1", "-ar", str(rate), "-f", "wav", tmp]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0 or not os.path.getsize(tmp):
            reason = _one_line(run.stderr) if run.stderr.strip() else "no audio track"
            raise FormatError(video, f"cannot extract its audio ({reason})")
        with open(tmp, "rb") as src, atomic_file(out, "wb") as dst:
            shutil.copyfileobj(src, dst)
