"""Sound for movies: a recording trimmed to an animation and muxed into its ``.mp4`` as AAC, and a
movie's streams as ffmpeg decodes them (what ``ffprobe`` would report), through imageio-ffmpeg's
bundled ffmpeg.

The clock: a movie made by :func:`crossmap.viz.animate` shows the curves from their first frame, so
``offset`` says which second of the recording plays with that frame (by default the curves'
``start``: curves synthesized from a recording keep its time axis). The sound is cut to exactly the
movie's length, with silence where the recording does not reach, so the two streams end together.
"""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from crossmap.errors import CrossmapError, FormatError
from crossmap.io.atomic import scratch_file
from crossmap.validation import reading

__all__ = ["Recording", "read_recording", "mux_audio", "Stream", "movie_streams", "decode_audio"]

_AAC_BITRATE = "160k"


@dataclass(frozen=True, eq=False)
class Recording:
    """A sound file's samples.

    Attributes
    ----------
    samples : (n_samples, n_channels) float32, in [-1, 1]
    rate : int, samples per second
    path : Path it was read from
    """

    samples: np.ndarray
    rate: int
    path: Path

    @property
    def duration(self) -> float:
        return len(self.samples) / self.rate

    def window(self, offset: float, duration: float) -> np.ndarray:
        """The samples from ``offset`` seconds for ``duration`` seconds, silence where the recording
        has none (before its start or past its end): ``(round(duration * rate), n_channels)``."""
        n = int(round(duration * self.rate))
        first = int(round(offset * self.rate))
        out = np.zeros((n, self.samples.shape[1]), dtype=np.float32)
        lo, hi = max(first, 0), min(first + n, len(self.samples))
        if hi > lo:
            out[lo - first:hi - first] = self.samples[lo:hi]
        return out


def read_recording(path) -> Recording:
    """Read a recording (WAV, FLAC, OGG: what libsndfile reads) for :func:`mux_audio`."""
    import soundfile

    path = Path(path)
    with reading(path):
        path.open("rb").close()  # a missing or unreadable file is an access error, not a format error
    try:
        samples, rate = soundfile.read(path, dtype="float32", always_2d=True)
    except (soundfile.LibsndfileError, RuntimeError, TypeError) as e:
        raise FormatError(path, f"not a sound file libsndfile reads (WAV, FLAC, OGG): {e}") from None
    if not len(samples):
        raise FormatError(path, "the recording has no samples")
    return Recording(samples, int(rate), path)


def _ffmpeg(args: list[str], what: str) -> subprocess.CompletedProcess:
    import imageio_ffmpeg

    r = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-hide_banner", *args], capture_output=True)
    if r.returncode != 0:
        tail = r.stderr.decode(errors="replace").strip().splitlines()[-1:] or ["no message"]
        raise CrossmapError(f"ffmpeg could not {what}: {tail[0]}")
    return r


def mux_audio(video: str, recording: Recording, offset: float, duration: float, out: str) -> None:
    """Write ``out``: the H.264 stream of the ``.mp4`` ``video`` (copied, not re-encoded) with
    ``duration`` seconds of ``recording`` from ``offset`` as AAC, both starting at 0."""
    import soundfile

    if not np.isfinite(offset):
        raise CrossmapError(f"offset must be a finite number of seconds, got {offset!r}")
    if offset >= recording.duration or offset + duration <= 0:
        raise CrossmapError(f"offset {offset:g} s puts the {duration:.3g} s movie outside the recording "
                            f"{recording.path} ({recording.duration:.3g} s)")
    with scratch_file(".wav") as wav:
        soundfile.write(wav, recording.window(offset, duration), recording.rate, subtype="PCM_16")
        _ffmpeg(["-loglevel", "error", "-i", video, "-i", wav, "-map", "0:v:0", "-map", "1:a:0", "-c:v", "copy",
                 "-c:a", "aac", "-b:a", _AAC_BITRATE, "-movflags", "+faststart", "-y", out], "add the sound")


@dataclass(frozen=True)
class Stream:
    """One stream of a movie: ``kind`` ("video" or "audio"), ``codec``, and its ``duration`` in
    seconds measured by decoding it (video: frames / frame rate; audio: samples / sample rate)."""

    kind: str
    codec: str
    duration: float
    rate: float


_STREAM = re.compile(r"Stream #0:(\d+)[^:]*: (Video|Audio): (\w+)[^\n]*?(?:, (\d+(?:\.\d+)?) (fps|Hz))")


def movie_streams(path) -> list[Stream]:
    """The video and audio streams of a movie file, each decoded to measure its duration."""
    import imageio_ffmpeg

    path = Path(path)
    with reading(path):
        path.open("rb").close()
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-hide_banner", "-i", str(path)],
                           capture_output=True).stderr.decode(errors="replace")
    streams = []
    for index, kind, codec, rate, _ in _STREAM.findall(probe):
        kind, rate = kind.lower(), float(rate)
        if kind == "video":
            frames, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
            duration = frames / rate
        else:
            duration = len(decode_audio(path, int(rate), stream=len([s for s in streams if s.kind == "audio"])))
            duration /= rate
        streams.append(Stream(kind, codec, duration, rate))
    if not streams:
        raise FormatError(path, "ffmpeg finds no video or audio stream in it")
    return streams


def decode_audio(path, rate: int, *, stream: int = 0) -> np.ndarray:
    """The audio stream ``stream`` of a movie or sound file as mono float32 samples at ``rate`` Hz."""
    r = _ffmpeg(["-loglevel", "error", "-i", str(path), "-map", f"0:a:{stream}", "-ac", "1", "-ar", str(int(rate)),
                 "-f", "f32le", "-"], f"decode the sound of {path}")
    return np.frombuffer(r.stdout, dtype="<f4").copy()
