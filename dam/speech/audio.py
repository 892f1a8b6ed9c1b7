"""Reading speech for the aligner: any file soundfile reads (or raw 16-bit PCM, or an array),
mixed to mono, resampled to the acoustic model's 16 kHz, and checked for speech at all."""

from __future__ import annotations

import os
from math import gcd
from pathlib import Path

import numpy as np

from dam.errors import DamError, FormatError

__all__ = ["SAMPLE_RATE", "RAW_SUFFIXES", "read_audio", "pcm16k", "has_speech"]


SAMPLE_RATE = 16000  # the en-us acoustic model's rate


RAW_SUFFIXES = (".raw", ".pcm")


def read_audio(audio, sample_rate: int | None = None) -> tuple[np.ndarray, int]:
    """Load audio as float mono samples at their own rate.

    Parameters
    ----------
    audio : path or array
        A WAV/FLAC/OGG file (anything soundfile reads), a raw 16-bit little-endian PCM file
        (``.raw``/``.pcm``, ``sample_rate`` Hz, default 16000), or samples ``(n_samples,)`` or
        ``(n_samples, n_channels)`` (int16 or float in [-1, 1]) with ``sample_rate``.
    sample_rate : int, optional
        Required for arrays; for raw files the default is 16000; files with a header carry their own.

    Returns
    -------
    x : (n_samples,) float64
    rate : int
    """
    if isinstance(audio, (str, os.PathLike)):
        path = Path(audio)
        if not path.is_file():
            raise FormatError(path, "audio file not found")
        if path.stat().st_size == 0:
            raise FormatError(path, "empty file; expected audio (WAV, FLAC, OGG or raw 16-bit PCM)")
        if path.suffix.lower() in RAW_SUFFIXES:
            data = path.read_bytes()
            if len(data) % 2:
                raise FormatError(path, f"raw PCM must be 16-bit samples, got an odd byte count ({len(data)})")
            x, rate = np.frombuffer(data, dtype="<i2"), sample_rate or SAMPLE_RATE
        else:
            import soundfile

            try:
                x, rate = soundfile.read(str(path), dtype="float64", always_2d=True)
            except Exception as e:  # soundfile raises LibsndfileError, RuntimeError or TypeError
                raise FormatError(path, f"not a readable audio file ({e}); expected WAV, FLAC or OGG, "
                                        f"or raw 16-bit PCM named {'/'.join(RAW_SUFFIXES)}") from None
            if sample_rate is not None and sample_rate != rate:
                raise DamError(f"sample_rate={sample_rate} given, but {path} says {rate} Hz")
        name = str(path)
    else:
        if sample_rate is None:
            raise DamError("sample_rate is required when audio is an array")
        x, rate, name = np.asarray(audio), sample_rate, "audio array"
    if not (isinstance(rate, (int, np.integer)) and rate > 0):
        raise DamError(f"sample_rate must be a positive integer, got {rate!r}")
    if x.ndim not in (1, 2):
        raise DamError(f"{name}: samples must be (n_samples,) or (n_samples, n_channels), got shape {x.shape}")
    if np.issubdtype(x.dtype, np.integer):
        x = x / float(-np.iinfo(x.dtype).min)
    elif not np.issubdtype(x.dtype, np.floating):
        raise DamError(f"{name}: samples must be integers or floats, got {x.dtype}")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 2:
        x = x.mean(axis=1)
    if x.size == 0:
        raise DamError(f"{name}: no samples; expected speech")
    if not np.isfinite(x).all():
        raise DamError(f"{name}: samples contain NaN or infinity")
    return x, int(rate)


def pcm16k(x: np.ndarray, rate: int) -> bytes:
    """(n_samples,) float at ``rate`` -> 16 kHz 16-bit PCM bytes (polyphase resampling)."""
    if rate != SAMPLE_RATE:
        from scipy.signal import resample_poly

        g = gcd(SAMPLE_RATE, rate)
        x = resample_poly(x, SAMPLE_RATE // g, rate // g)
    return np.clip(np.rint(x * 32768.0), -32768, 32767).astype("<i2").tobytes()


def has_speech(pcm: bytes) -> bool:
    """Whether WebRTC voice activity detection finds any speech frame."""
    from pocketsphinx import Vad

    vad = Vad(Vad.LOOSE, SAMPLE_RATE)
    n = vad.frame_bytes
    return any(vad.is_speech(pcm[i:i + n]) for i in range(0, len(pcm) - n + 1, n))
