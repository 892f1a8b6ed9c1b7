"""Streaming phones: audio in 10–20 ms chunks, phones out as soon as they are stable.

Two sources give the same :class:`PhoneUpdate` stream:

- :class:`RecognizedPhones` decodes with pocketsphinx as the audio arrives (``process_raw`` per
  chunk). With a transcript it follows a grammar of the transcript's phones
  (:class:`dam.live.grammar.PhoneGrammar`), so the partial hypothesis is already a phone
  segmentation. Without a transcript, or once it is used up, pocketsphinx's phone loop
  (``allphone`` search with ``en-us-phone.lm.bin``) recognizes phones.
  WebRTC voice activity detection (pocketsphinx's ``Vad``) splits the stream into utterances:
  after ``min_pause`` of non-speech the utterance ends, its phones become final, and the pause is
  ``SIL`` (the mouth closes) until speech returns; the decoder restarts with a short pre-roll so
  the onset is not lost. A phone becomes final once the partial hypotheses have agreed on it
  (label, start and end) for ``stable`` seconds of audio and a later phone exists; later
  hypotheses may still move its end, and what they put after it follows it by position.
- :class:`ScriptedPhones` plays a known :class:`~dam.phones.alignment.Alignment` (a TextGrid) as if it
  were being recognized: at audio time ``τ`` the boundaries up to ``τ − reveal`` are known.

Each update carries the phones that became final since the last one (contiguous, never changed
again) and the provisional tail after them, whose last phone ends, provisionally, at the audio
time reached; with a transcript, also the labels of the phones expected next (``upcoming``: the
rest of the word being spoken and the words after it, silence skipped, since a transcript does not
say where the pauses fall, but for the one after its last word), so the synthesis can anticipate
what it has not heard yet.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np

from dam.errors import DamError
from dam.live.grammar import PhoneGrammar
from dam.phones.alignment import Alignment, Interval
from dam.phones.arpabet import ARPABET, SIL
from dam.speech.audio import SAMPLE_RATE, pcm16k
from dam.speech.decoding import FRAME_RATE, is_filler
from dam.speech.transcript import normalize_transcript

__all__ = ["PhoneUpdate", "ChunkError", "ScriptedPhones", "RecognizedPhones", "pcm_chunk", "UPCOMING"]

FRAME = 1.0 / FRAME_RATE  # pocketsphinx and VAD frame: 10 ms
#: Phones of the transcript a recognizer reports ahead (``PhoneUpdate.upcoming``): five of 80 ms reach
#: 400 ms past the audio (benchmarks/RESULTS.md, "Live lip-sync with the transcript's next phones":
#: virtual actor at 150 ms lookahead, streamed/offline NRMSE 1.127 without, 1.059 with five; a first
#: scan, which also told phones in pauses, gave 1.074 with three and 1.049 with eight).
UPCOMING = 5
_VAD_BYTES = int(SAMPLE_RATE * FRAME) * 2


class ChunkError(DamError):
    """An audio chunk that cannot be decoded (odd byte count, NaN, wrong shape); nothing of it was used."""


@dataclass(frozen=True)
class PhoneUpdate:
    """What a phone source knows after some audio.

    Attributes
    ----------
    time : float
        Audio seconds consumed so far (the provisional end of the last phone).
    final : tuple of Interval
        Phones that became final with this update, following the earlier final ones without a gap.
    provisional : tuple of Interval
        The phones after every final one, up to ``time``; they replace the previous update's tail.
    upcoming : tuple of str
        Labels of the phones expected after the provisional ones, nearest first (from a
        transcript; empty without one), ending in ``SIL`` where the transcript does: when they
        start is not known.
    """

    time: float
    final: tuple = ()
    provisional: tuple = ()
    upcoming: tuple = ()


def _phone_count(upcoming) -> int:
    """``upcoming`` checked: a count of phones to report ahead."""
    if not (isinstance(upcoming, (int, np.integer)) and upcoming >= 0):
        raise DamError(f"upcoming must be a count of phones >= 0, got {upcoming!r}")
    return int(upcoming)


def pcm_chunk(chunk, sample_rate: int = SAMPLE_RATE) -> bytes:
    """16 kHz 16-bit PCM bytes from a chunk: such bytes, or samples ``(n,)`` (int16, or float in
    [-1, 1]) at ``sample_rate``. Raises :class:`ChunkError` for what cannot be audio."""
    if isinstance(chunk, (bytes, bytearray, memoryview)):
        chunk = bytes(chunk)
        if len(chunk) % 2:
            raise ChunkError(f"audio chunk of {len(chunk)} bytes: 16-bit PCM needs an even byte count")
        if sample_rate == SAMPLE_RATE:
            return chunk
        chunk = np.frombuffer(chunk, dtype="<i2")
    x = np.asarray(chunk)
    if x.ndim != 1:
        raise ChunkError(f"audio chunk must be (n_samples,) mono, got shape {x.shape}")
    if np.issubdtype(x.dtype, np.integer):
        x = x / 32768.0
    elif not np.issubdtype(x.dtype, np.floating):
        raise ChunkError(f"audio chunk samples must be integers or floats, got {x.dtype}")
    if not np.isfinite(x).all():
        raise ChunkError("audio chunk contains NaN or infinite samples")
    return pcm16k(np.asarray(x, dtype=np.float64), sample_rate)


def _merge(phones):
    """Adjacent SILs merged; zero-length intervals dropped."""
    out = []
    for s, e, lab in phones:
        if e <= s + 1e-9:
            continue
        if out and lab == SIL and out[-1][2] == SIL:
            out[-1] = (out[-1][0], e, SIL)
        else:
            out.append((s, e, lab))
    return out


def _after_final(hypothesis, settled, final_end: float) -> list:
    """The phones of ``hypothesis`` (an utterance's ``(start, end, label)``, from its start) after
    those already final, which an earlier hypothesis ``settled`` (their labels) gave.

    A later hypothesis may move a final phone's end, or its silences (the last one, at the
    utterance's end, segments it anew): clipped by time at ``final_end``, an overhang came out a
    second time (``... OW Z D Z D``) and a moved boundary as a short pause. So while the speech
    phones begin with the final ones', the rest follows them at once; else every phone is left to
    be clipped by time.
    """
    said = [lab for lab in settled if lab != SIL]
    speech = [i for i, p in enumerate(hypothesis) if p[2] != SIL][:len(said)]
    if not (said and [hypothesis[i][2] for i in speech] == said):
        return list(hypothesis)
    rest = list(hypothesis[speech[-1] + 1:])
    if rest:
        rest[0] = (min(rest[0][0], final_end), *rest[0][1:])
    return rest


def _contiguous(phones, start: float, until: float | None = None) -> list:
    """``phones`` from ``start`` on: clipped to begin there, gaps filled with SIL (so is the time
    up to ``until``), adjacent SILs merged."""
    out, t = [], start
    for s, e, lab in phones:
        if e <= t + 1e-9:
            continue
        if s > t + 1e-9:
            out.append((t, s, SIL))
        out.append((max(s, t), e, lab))
        t = e
    if until is not None and until > t + 1e-9:
        out.append((t, until, SIL))
    return _merge(out)


class ScriptedPhones:
    """A known alignment streamed as if it were recognized (no recognition errors).

    Parameters
    ----------
    alignment : Alignment
    reveal : float
        Seconds after a boundary at which it becomes known (0: at once, a perfect recognizer).
    upcoming : int
        Labels of the next phones to report ahead while a speech phone is heard, silence skipped
        but for the alignment's last phone (what a transcript tells :class:`RecognizedPhones`,
        :data:`UPCOMING`); 0: none, as without a transcript.
    """

    def __init__(self, alignment: Alignment, *, reveal: float = 0.0, upcoming: int = 0):
        if not reveal >= 0:
            raise DamError(f"reveal must be >= 0 seconds, got {reveal!r}")
        self.alignment, self.reveal, self.upcoming = alignment, float(reveal), _phone_count(upcoming)
        self._sent = 0

    @property
    def end(self) -> float:
        return self.alignment.end

    def advance(self, time: float) -> PhoneUpdate:
        """The update at audio time ``time`` (non-decreasing from call to call)."""
        known = time - self.reveal
        phones = self.alignment.phones
        n_final = self._sent
        while n_final < len(phones) and phones[n_final].end <= known + 1e-9:
            n_final += 1
        final = tuple(phones[self._sent:n_final])
        self._sent = n_final
        tail = ()
        if n_final < len(phones) and phones[n_final].start <= known + 1e-9 and time > phones[n_final].start:
            tail = (Interval(phones[n_final].start, time, phones[n_final].label),)  # in progress: end unknown
        # as a transcript tells a recognizer: nothing in a pause (how long it lasts is unknown), the
        # pauses between words skipped, the one after the last word told
        speaking = tail and tail[0].label != SIL
        rest = phones[n_final + len(tail):] if speaking else []
        after = [p.label for p in rest if p.label != SIL] + ([SIL] if rest and rest[-1].label == SIL else [])
        return PhoneUpdate(time, final, tail, tuple(after[:self.upcoming]))

    def finish(self) -> PhoneUpdate:
        """Everything left, final."""
        update = PhoneUpdate(self.end, tuple(self.alignment.phones[self._sent:]))
        self._sent = len(self.alignment.phones)
        return update


class RecognizedPhones:
    """Phones recognized by pocketsphinx from audio fed in chunks.

    Parameters
    ----------
    transcript : str, optional
        What is said (normalized like :func:`dam.speech.transcript.normalize_transcript`); None: phone loop.
    lexicon : path, optional
        User pronunciations, CMUdict format (as :class:`dam.speech.aligner.Aligner`).
    stable : float
        Seconds of audio over which the partial hypotheses must agree on a phone before it is final.
    min_pause : float
        Non-speech (voice activity detection) this long ends an utterance: its phones become final
        and the pause is silence.
    preroll : float
        Audio before the detected onset fed to the decoder when an utterance starts.
    vad_mode : int
        WebRTC aggressiveness, 0 (loose) to 3 (strict).
    cmn_every : float
        Seconds of speech between updates of the cepstral mean from the utterance so far.
    upcoming : int
        Phones of the transcript reported ahead of the hypothesis (``PhoneUpdate.upcoming``).
    """

    def __init__(self, transcript: str | None = None, *, lexicon=None, stable: float = 0.03,
                 min_pause: float = 0.3, preroll: float = 0.1, vad_mode: int = 0, cmn_every: float = 0.5,
                 upcoming: int = UPCOMING):
        from pocketsphinx import Vad, get_model_path

        from dam.speech.aligner import Aligner

        self.transcript, self.stable, self.min_pause, self.preroll = transcript, stable, min_pause, preroll
        self.cmn_every = cmn_every
        self.upcoming = _phone_count(upcoming)
        aligner = Aligner(lexicon=lexicon)  # user lexicon, possessives and G2P, as offline alignment
        self._decoder = aligner.new_decoder(lm=None, cmn="live", fsgusefiller=False)
        self._decoder.add_allphone_file("phones", get_model_path("en-us/en-us-phone.lm.bin"))
        self._grammar = None
        self.words: list[str] = []
        if transcript is not None:
            known = lambda w: self._decoder.lookup_word(w) is not None  # noqa: E731
            self.words = normalize_transcript(transcript, known=known).words
            if not self.words:
                raise DamError(f"the transcript has no words to follow ({transcript[:60]!r})")
            aligner.pronunciations(self.words, decoder=self._decoder)
            self._grammar = PhoneGrammar(self._decoder, self.words)
        self._vad = Vad(vad_mode, SAMPLE_RATE, FRAME)
        self._pending = b""              # bytes short of a whole VAD frame
        self._samples = 0                # 16 kHz samples consumed (whole VAD frames)
        self._ring = collections.deque(maxlen=max(1, round(preroll / FRAME)))
        self._speech_run = self._silence_run = 0
        self._utt_start: float | None = None   # audio time of the open utterance's frame 0
        self._cmn_at = 0                 # decoder frame of the last cepstral mean update
        self._next_word = 0
        self._final_end = 0.0            # end of the last final phone
        self._agreed: list = []          # the open utterance's hypothesis, with the time each phone was first seen
        self._settled: list = []         # labels of the hypothesis that made the utterance's last phones final
        self._ahead: tuple = ()          # transcript phones expected after the hypothesis
        self.final: list[Interval] = []  # every final phone so far
        self.heard: list[str] = []       # transcript words completed, in order

    @property
    def time(self) -> float:
        return self._samples / SAMPLE_RATE

    @property
    def searching(self) -> str:
        """``transcript`` while the grammar has words left, else ``phones`` (the phone loop)."""
        return "transcript" if self._grammar is not None and self._next_word < len(self.words) else "phones"

    # -- utterances ---------------------------------------------------------------------------

    def _start(self, onset: float) -> None:
        if self.searching == "transcript":
            self._grammar.activate(self._next_word)
        else:
            self._decoder.activate_search("phones")
        self._utt_start = onset
        self._cmn_at = 0
        self._decoder.start_utt()
        self._agreed, self._settled = [], []

    def _hypothesis(self) -> list:
        """The open utterance's phones (absolute seconds), from its start to the last frame decoded."""
        if self._decoder.hyp() is None:
            return []
        t0, phones = self._utt_start, []
        for seg in self._decoder.seg():
            if seg.end_frame < seg.start_frame or seg.word.startswith("(NULL)"):
                continue  # null transitions of the grammar take no time
            word = seg.word
            label = SIL if is_filler(word) or word.startswith("+") or word == SIL else word.split("@")[0]
            if label not in ARPABET:
                label = SIL
            phones.append((t0 + seg.start_frame * FRAME, t0 + (seg.end_frame + 1) * FRAME, label,
                           int(word.split("@")[1]) if "@" in word else None))
        return phones

    def _end(self) -> list[Interval]:
        """Close the utterance: its phones become final (a trailing silence stays provisional)."""
        self._decoder.end_utt()
        phones = self._hypothesis()
        words = [w for *_, w in phones if w is not None]
        if words and self.searching == "transcript":
            last = max(words)
            self.heard += self.words[self._next_word:last + 1]
            self._next_word = last + 1
        self._utt_start = None
        rest = _after_final([(s, e, lab) for s, e, lab, _ in phones], self._settled, self._final_end)
        self._agreed, self._settled = [], []
        return self._finalize(rest)

    def _finalize(self, phones, until: float | None = None) -> list[Interval]:
        """Make ``phones`` final. Without ``until`` a trailing silence is held back (it lasts until
        speech resumes, and two silences in a row would be one phone offline); with it, silence
        fills up to ``until`` and everything is final."""
        out = _contiguous(phones, self._final_end, until)
        while until is None and out and out[-1][2] == SIL:
            out.pop()
        new = [Interval(s, e, lab) for s, e, lab in out]
        self.final += new
        if new:
            self._final_end = new[-1].end
        return new

    # -- feeding ------------------------------------------------------------------------------

    def feed(self, chunk, sample_rate: int = SAMPLE_RATE) -> PhoneUpdate:
        """Decode one chunk (see :func:`pcm_chunk`); returns what is known after it."""
        pcm = self._pending + pcm_chunk(chunk, sample_rate)
        whole = len(pcm) - len(pcm) % _VAD_BYTES
        self._pending = pcm[whole:]
        final: list[Interval] = []
        feed = []
        for i in range(0, whole, _VAD_BYTES):
            frame = pcm[i:i + _VAD_BYTES]
            speech = self._vad.is_speech(frame)
            self._speech_run = self._speech_run + 1 if speech else 0
            self._silence_run = 0 if speech else self._silence_run + 1
            self._samples += _VAD_BYTES // 2
            if self._utt_start is None:
                self._ring.append(frame)
                if self._speech_run >= 2:           # two voiced frames in a row: an onset
                    self._start(self.time - len(self._ring) * FRAME)
                    feed = list(self._ring)
                    self._ring.clear()
            else:
                feed.append(frame)
                if self._silence_run * FRAME >= self.min_pause:
                    self._decoder.process_raw(b"".join(feed))
                    feed = []
                    final += self._end()
        if self._utt_start is not None and feed:
            self._decoder.process_raw(b"".join(feed))
            if self._decoder.n_frames() - self._cmn_at >= self.cmn_every / FRAME:
                # the cepstral mean from the speech so far: live normalization otherwise waits for the
                # utterance's end (bench_live.py: PER against forced alignment 6.1% -> 5.8%, mouthClose
                # correlation with offline synthesis 0.817 -> 0.854)
                self._decoder.get_cmn(True)
                self._cmn_at = self._decoder.n_frames()
            final += self._settle()
        return PhoneUpdate(self.time, tuple(final), self._tail(), self._ahead if self._utt_start is not None else ())

    def _settle(self) -> list[Interval]:
        """Phones of the open utterance that the hypotheses agreed on for ``stable`` seconds."""
        full = self._hypothesis()
        self._ahead = self._expected(full)
        hyp = [(s, e, lab) for s, e, lab, _ in full]
        now = self.time
        agreed = []
        for k, p in enumerate(hyp):
            if k < len(self._agreed) and self._agreed[k][0] == p:
                agreed.append(self._agreed[k])
            else:
                agreed += [(q, now) for q in hyp[k:]]
                break
        self._agreed = agreed
        n = 0
        while n < len(agreed) - 1 and now - agreed[n][1] >= self.stable - 1e-9:
            n += 1
        new = self._finalize(_after_final([p for p, _ in agreed[:n]], self._settled, self._final_end))
        if new:
            self._settled = [p[2] for p, _ in agreed[:n]]
        return new

    def _expected(self, hypothesis) -> tuple:
        """The transcript's next ``upcoming`` phones after ``hypothesis``; none after a silence
        (how long it lasts is unknown) or without a transcript."""
        if self.searching != "transcript" or not self.upcoming or not hypothesis or hypothesis[-1][3] is None:
            return ()
        return self._grammar.expected(hypothesis, self.upcoming)

    def _tail(self) -> tuple:
        """The provisional phones after the final ones, the last one ending at the time reached.

        The decoder's hypothesis ends a few frames behind the audio (about 50 ms); while the voice
        goes on, the phone heard last is taken to go on over them, not a pause (with the DAM's
        short pauses given away, a pause there cost the streamed mouthPucker 0.820 -> 0.783 and
        the lip NRMSE against offline synthesis 0.524 -> 0.646, benchmarks/RESULTS.md)."""
        now = self.time
        heard = _after_final([p for p, _ in self._agreed], self._settled, self._final_end)
        rest = _contiguous(heard, self._final_end, now)
        if len(rest) >= 2 and heard and heard[-1][2] != SIL and rest[-1][2] == SIL and self._utt_start is not None \
                and self._silence_run * FRAME < rest[-1][1] - rest[-1][0] - 1e-9:
            rest[-2:] = [(rest[-2][0], now, rest[-2][2])]
        if rest:
            rest[-1] = (rest[-1][0], max(rest[-1][1], now), rest[-1][2])
        return tuple(Interval(s, e, lab) for s, e, lab in rest)

    def finish(self) -> PhoneUpdate:
        """End of the stream: the open utterance is closed and everything is final."""
        final = self._end() if self._utt_start is not None else []
        final += self._finalize([], self.time)
        return PhoneUpdate(self.time, tuple(final), ())

    def alignment(self) -> Alignment:
        """Every final phone so far as an Alignment (after :meth:`finish`: the whole stream)."""
        return Alignment([(p.start, p.end, p.label) for p in self.final])

