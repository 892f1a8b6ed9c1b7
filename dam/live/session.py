"""A live session: audio (or a scripted phone stream) in, frames out to every output, timed.

:func:`stream_audio` feeds chunks to :class:`~dam.live.phones.RecognizedPhones`; with
``realtime=True`` a chunk is handed over only when the audio it holds would have been spoken
(a file then behaves as a microphone does), and a microphone (:func:`mic_chunks`) is real time
by nature. :func:`stream_alignment` plays a known alignment phone by phone instead (no
recognition). Either way each update goes to :class:`~dam.live.synth.StreamingSynth` and the
frames it lets out go to the outputs at once.

The report times every frame: the audio reached when it left and the wall clock. A phone's
latency is measured from its end in the audio to the emission of its last frame (the last frame
before its end): in wall-clock time against the moment that audio was spoken when the session
runs in real time, in audio time otherwise (how far the audio had gone on: the delay a
real-time run adds to it is the processing time).
"""

from __future__ import annotations

import queue
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from dam.errors import DamError
from dam.live.phones import ChunkError, RecognizedPhones, ScriptedPhones, pcm_chunk
from dam.live.synth import DEFAULT_LOOKAHEAD, StreamingSynth
from dam.phones.alignment import Alignment
from dam.phones.arpabet import SIL

__all__ = ["LiveReport", "stream_audio", "stream_alignment", "file_chunks", "mic_chunks", "MalformedChunkWarning"]

CHUNK = 0.02  # seconds of audio per chunk


class MalformedChunkWarning(UserWarning):
    """An audio chunk could not be decoded and was skipped; the stream goes on."""


@dataclass
class LiveReport:
    """What a session did.

    Attributes
    ----------
    phones : Alignment, the final phones of the whole stream
    emitted_audio, emitted_wall : (n_frames,) audio seconds reached / wall clock (``time.perf_counter``)
        when each frame left
    start_wall : wall clock at audio time 0
    realtime : whether audio arrived at the pace it was spoken (wall-clock latencies are meaningful)
    fps, lookahead : float
    cpu_seconds : CPU time of the session (recognition, synthesis, outputs), start-up excluded
    malformed : chunks skipped
    words : transcript words recognized (empty for the phone loop and scripted streams)
    """

    phones: Alignment
    emitted_audio: np.ndarray
    emitted_wall: np.ndarray
    start_wall: float
    realtime: bool
    fps: float
    lookahead: float
    cpu_seconds: float
    malformed: int = 0
    words: list = field(default_factory=list)

    @property
    def duration(self) -> float:
        return self.phones.end

    @property
    def real_time_factor(self) -> float:
        return self.cpu_seconds / self.duration if self.duration > 0 else float("nan")

    def latencies(self, kind: str | None = None) -> np.ndarray:
        """(n_speech_phones,) seconds from each speech phone's end to the emission of its last frame;
        ``kind`` ``"wall"`` or ``"audio"`` (default: wall when real time)."""
        kind = kind or ("wall" if self.realtime else "audio")
        ends = np.array([p.end for p in self.phones.phones if p.label != SIL])
        last = np.minimum(np.ceil(ends * self.fps - 1e-9).astype(np.int64) - 1, len(self.emitted_audio) - 1)
        ok = last >= 0
        if kind == "wall":
            return self.emitted_wall[last[ok]] - (self.start_wall + ends[ok])
        return self.emitted_audio[last[ok]] - ends[ok]

    def summary(self) -> dict:
        """JSON-ready: latency p50/p95/max in ms, the real-time factor, counts."""
        lat = self.latencies() * 1000.0
        stats = ({"p50": round(float(np.percentile(lat, 50)), 1), "p95": round(float(np.percentile(lat, 95)), 1),
                  "max": round(float(lat.max()), 1)} if len(lat) else {"p50": None, "p95": None, "max": None})
        return {"n_frames": int(len(self.emitted_audio)), "fps": self.fps, "duration_s": round(self.duration, 3),
                "lookahead_ms": round(self.lookahead * 1000.0, 1), "latency_ms": stats,
                "latency_clock": "wall" if self.realtime else "audio", "n_speech_phones": int(len(lat)),
                "real_time_factor": round(self.real_time_factor, 4), "cpu_s": round(self.cpu_seconds, 3),
                "malformed_chunks": self.malformed, "phones": self.phones.labels, "words": list(self.words)}


class _Run:
    """Frames from a synthesizer to the outputs, each one timed when it leaves."""

    def __init__(self, synth: StreamingSynth, outputs):
        self.synth, self.outputs = synth, list(outputs)
        self.audio: list[float] = []
        self.wall: list[float] = []

    def emit(self, frames) -> None:
        if not len(frames):
            return
        for out in self.outputs:
            out.send(frames)
        now = time.perf_counter()
        self.audio += [frames.audio_time] * len(frames)
        self.wall += [now] * len(frames)

    def close(self) -> None:
        """The stream has ended: close every output (the recorder writes its file)."""
        for out in self.outputs:
            out.close()


def _pace(start: float, audio_time: float) -> None:
    """Sleep until ``audio_time`` seconds after ``start`` on the wall clock."""
    delay = start + audio_time - time.perf_counter()
    if delay > 0:
        time.sleep(delay)


def stream_audio(model, chunks, *, transcript: str | None = None, lexicon=None, lookahead: float = DEFAULT_LOOKAHEAD,
                 fps: float | None = None, rig=None, outputs=(), realtime: bool = False, sample_rate: int = 16000,
                 recognizer: RecognizedPhones | None = None, **recognizer_options) -> LiveReport:
    """Recognize phones from audio chunks and synthesize as they come.

    Parameters
    ----------
    model : DAM or DamModel
    chunks : iterable of audio chunks (16-bit PCM bytes or samples at ``sample_rate``, see
        :func:`dam.live.phones.pcm_chunk`); a chunk that is not audio is skipped with a
        :class:`MalformedChunkWarning`
    transcript, lexicon : what is said, user pronunciations (see :class:`RecognizedPhones`)
    lookahead, fps, rig : as :class:`StreamingSynth`
    outputs : objects with ``send(frames)`` and ``close()`` (:mod:`dam.live.outputs`, the server)
    realtime : hand each chunk over only when its audio would have been spoken
    recognizer : a ready :class:`RecognizedPhones` (its start-up then stays out of the timing)

    Returns
    -------
    LiveReport
    """
    phones = recognizer or RecognizedPhones(transcript, lexicon=lexicon, **recognizer_options)
    run = _Run(StreamingSynth(model, fps, lookahead=lookahead, rig=rig), outputs)
    malformed, warned = 0, False
    cpu0, start = time.process_time(), None
    for chunk in chunks:
        try:
            pcm = pcm_chunk(chunk, sample_rate)
        except ChunkError as e:
            malformed += 1
            if not warned:
                warnings.warn(f"audio chunk skipped, the stream goes on: {e}", MalformedChunkWarning, stacklevel=2)
                warned = True
            continue
        if start is None:
            start = time.perf_counter()
        if realtime:
            _pace(start, phones.time + len(pcm) / 32000.0)
        run.emit(run.synth.push(phones.feed(pcm)))
    run.emit(run.synth.push(phones.finish()))
    run.emit(run.synth.finish())
    run.close()
    return LiveReport(phones.alignment(), np.array(run.audio), np.array(run.wall), start or time.perf_counter(),
                      realtime, run.synth.fps, run.synth.lookahead, time.process_time() - cpu0, malformed,
                      list(phones.heard))


def stream_alignment(model, alignment: Alignment, *, step: float = 0.01, reveal: float = 0.0, upcoming: int = 0,
                     lookahead: float = DEFAULT_LOOKAHEAD, fps: float | None = None, rig=None, outputs=(),
                     realtime: bool = False) -> LiveReport:
    """Play a known alignment phone by phone (every ``step`` seconds of audio) through the
    streaming synthesis; see :class:`ScriptedPhones` for ``reveal`` and ``upcoming``."""
    source = ScriptedPhones(alignment, reveal=reveal, upcoming=upcoming)
    run = _Run(StreamingSynth(model, fps, lookahead=lookahead, rig=rig), outputs)
    cpu0, start = time.process_time(), time.perf_counter()
    for k in range(1, int(np.ceil(alignment.end / step - 1e-9)) + 1):
        t = min(k * step, alignment.end)
        if realtime:
            _pace(start, t)
        run.emit(run.synth.push(source.advance(t)))
    run.emit(run.synth.push(source.finish()))
    run.emit(run.synth.finish())
    run.close()
    return LiveReport(alignment, np.array(run.audio), np.array(run.wall), start, realtime, run.synth.fps,
                      run.synth.lookahead, time.process_time() - cpu0)


def file_chunks(path, chunk: float = CHUNK):
    """A recording as 16 kHz 16-bit PCM chunks of ``chunk`` seconds (any format
    :func:`dam.speech.audio.read_audio` reads)."""
    from dam.speech.audio import pcm16k, read_audio

    x, rate = read_audio(path)
    pcm = pcm16k(x, rate)
    n = 2 * max(1, int(round(chunk * 16000)))
    return (pcm[i:i + n] for i in range(0, len(pcm), n))


def mic_chunks(chunk: float = CHUNK, *, device=None, seconds: float | None = None):
    """Chunks from the default (or ``device``) microphone through sounddevice, until Ctrl-C or
    ``seconds`` of audio."""
    try:
        import sounddevice
    except (ImportError, OSError) as e:  # OSError: the PortAudio library is missing
        raise DamError(f"--mic needs sounddevice and PortAudio (pip install sounddevice): {e}") from None
    blocks: queue.Queue = queue.Queue()
    n = max(1, int(round(chunk * 16000)))
    try:
        stream = sounddevice.RawInputStream(samplerate=16000, channels=1, dtype="int16", blocksize=n, device=device,
                                            callback=lambda data, frames, t, status: blocks.put(bytes(data)))
    except Exception as e:  # PortAudioError: no input device
        raise DamError(f"--mic: no usable microphone ({e})") from None
    got = 0
    with stream:
        try:
            while seconds is None or got < seconds * 16000:
                block = blocks.get()
                got += len(block) // 2
                yield block
        except KeyboardInterrupt:
            return

