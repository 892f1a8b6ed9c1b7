"""Forced alignment of recorded speech with pocketsphinx: words first, then phones, in 10 ms frames.

This follows ``pocketsphinx align -phone_align yes``: a finite-state grammar of the transcript's
words (with optional silence, noise and alternate pronunciations between them) is decoded, then a
second, state-level pass over the same audio aligns the phones of the words found. Pauses,
breaths and noise become ``SIL``. Without a transcript, pocketsphinx's bundled en-us language
model recognizes the words first (as Rhubarb Lip Sync does), and what it heard is aligned.

Audio of any sample rate and channel count (WAV, FLAC, OGG through soundfile; raw 16-bit
little-endian PCM) is mixed to mono and resampled to the acoustic model's 16 kHz.

Examples
--------
>>> from dam.speech.aligner import Aligner                                  # doctest: +SKIP
>>> aligner = Aligner(lexicon="names.dict")       # loads the model once, on first use
>>> a = aligner.align("take1.wav", "Mr. Dashwood paid 10 dollars.")
>>> a.labels[:4], a.info.source, a.info.retried
(['SIL', 'M', 'IH', 'S'], 'transcript', False)
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path


from crossmap.validation import reading

from dam.errors import DamError, FormatError, LexiconError
from dam.phones.alignment import Alignment
from dam.phones.arpabet import SIL
from dam.phones.lexicon import base_word, g2p, g2p_available, merged_dictionary, possessive, read_user_lexicon
from dam.speech.audio import SAMPLE_RATE, has_speech, pcm16k, read_audio
from dam.speech.decoding import (DEFAULT_BEAMS, FRAME_RATE, RETRY_BEAMS, Pass, decode, fresh, is_filler, set_beams,
                                 to_seconds)
from dam.speech.transcript import normalize_transcript

__all__ = ["AlignmentError", "AudioQualityWarning",
           "NoSpeechWarning", "GuessedPronunciationWarning", "AlignmentInfo", "AlignedSpeech", "Aligner",
           "align", "read_transcript"]


_LONG_PAUSE = 20  # frames: a pause this long must fit the silence model, or it hides untranscribed speech


class AlignmentError(DamError):
    """The transcript could not be aligned to the audio (it does not match the speech)."""


class AudioQualityWarning(UserWarning):
    """The audio is usable but will align less accurately (e.g. sampled below 16 kHz)."""


class NoSpeechWarning(UserWarning):
    """Nothing was recognized: the alignment is silence from start to end."""


class GuessedPronunciationWarning(UserWarning):
    """Words missing from every lexicon were given grapheme-to-phoneme pronunciations."""


@dataclass(frozen=True)
class AlignmentInfo:
    """How an alignment was obtained.

    Attributes
    ----------
    source : {"transcript", "recognized"}
        Whether the words were given or recognized by the language model.
    words : tuple of str
        The words aligned, as the lexicon spells them (normalized or recognized).
    beams : (beam, wbeam, pbeam)
        The pocketsphinx beams of the pass that succeeded.
    attempts : tuple of (beam, wbeam, pbeam)
        Every beam setting tried, in order; more than one means the defaults failed.
    score : float or None
        Mean acoustic score per speech frame, relative to the best senone of each frame
        (pocketsphinx log units; 0 is best, clean read speech scores about -10, a wrong
        transcript about -60). None when there was no speech.
    sample_rate : int
        Rate of the input before resampling to 16 kHz.
    duration : float
        Length of the input in seconds (the alignment's end).
    noise : tuple of str
        Noise tokens of the transcript that were dropped (``[laughter]``, ``<sil>``).
    skipped : tuple of str
        Optional (bracketed) hesitations that were not heard.
    guessed : dict of str -> tuple of str
        Pronunciations made up by grapheme-to-phoneme conversion, per word.
    """

    source: str
    words: tuple[str, ...]
    beams: tuple[float, float, float]
    attempts: tuple[tuple[float, float, float], ...]
    score: float | None
    sample_rate: int
    duration: float
    noise: tuple[str, ...] = ()
    skipped: tuple[str, ...] = ()
    guessed: dict = field(default_factory=dict)

    @property
    def recognized(self) -> bool:
        return self.source == "recognized"

    @property
    def retried(self) -> bool:
        return len(self.attempts) > 1

    def to_dict(self) -> dict:
        """JSON-ready: lists instead of tuples, plus ``recognized`` and ``retried``."""
        d = asdict(self)
        d.update(recognized=self.recognized, retried=self.retried,
                 guessed={w: list(p) for w, p in self.guessed.items()})
        return d


class AlignedSpeech(Alignment):
    """An :class:`~dam.phones.alignment.Alignment` of recorded speech that also says how it was made.

    It is an Alignment (TextGrid writing and synthesis take it as is); ``info`` is an
    :class:`AlignmentInfo`. A subclass rather than a wrapper keeps ``align(...) -> Alignment``.
    """

    def __init__(self, phones, words=(), *, info: AlignmentInfo):
        super().__init__(phones, words)
        self.info = info


class Aligner:
    """Forced aligner holding one pocketsphinx decoder (loaded on first use, reused after).

    Parameters
    ----------
    lexicon : path, optional
        User pronunciation file, CMUdict format (``WORD  PH1 PH2 ...``, ``WORD(2) ...`` for
        variants); its words replace pocketsphinx's entries or add new ones.
    g2p : bool
        Guess pronunciations of words found in no lexicon with gruut's offline model when it
        is installed (``pip install crossmap-dam[g2p]``), warning which words were guessed.
        False: such words are an error.
    beams : (beam, wbeam, pbeam)
        First-pass beams (pocketsphinx's defaults).
    retry_beams : sequence of (beam, wbeam, pbeam)
        Wider beams tried in turn when the transcript cannot be followed through the audio.
    min_score : float
        Lowest mean acoustic score per speech frame accepted (see :attr:`AlignmentInfo.score`);
        below it the transcript is taken not to match the speech.
    """

    def __init__(self, *, lexicon=None, g2p: bool = True, beams=DEFAULT_BEAMS, retry_beams=RETRY_BEAMS,
                 min_score: float = -50.0):
        self.lexicon = lexicon
        self.g2p = g2p
        self.beams = tuple(beams)
        self.retry_beams = tuple(tuple(b) for b in retry_beams)
        self.min_score = min_score
        if len(self.beams) != 3 or any(len(b) != 3 for b in self.retry_beams):
            raise DamError("beams must be (beam, wbeam, pbeam) triples")
        self._user = read_user_lexicon(lexicon) if lexicon is not None else {}
        self._decoders: dict[str, object] = {}
        self._initial_cmn: dict[str, str] = {}
        self._guessed: dict[str, tuple[str, ...]] = {}

    # The decoders are built lazily: the aligner's (no language model) and the recognizer's.
    @contextlib.contextmanager
    def _dict_path(self):
        from pocketsphinx import get_model_path

        if not self._user:
            yield get_model_path("en-us/cmudict-en-us.dict")
            return
        with tempfile.TemporaryDirectory(prefix="dam-lexicon-") as tmp:
            path = Path(tmp) / "merged.dict"
            merged_dictionary(self._user, path)
            yield str(path)

    def new_decoder(self, **config):
        """A new pocketsphinx Decoder over this aligner's dictionary (the user lexicon merged in),
        configured by ``config`` (e.g. ``lm=None, cmn="live"``: one fed audio as it arrives)."""
        from pocketsphinx import Decoder

        with self._dict_path() as dict_path:
            return Decoder(dict=dict_path, loglevel="FATAL", **config)

    def _decoder(self, kind: str):
        if kind not in self._decoders:
            from pocketsphinx import get_model_path

            options = {"lm": None, "bestpath": False} if kind == "align" else \
                {"lm": get_model_path("en-us/en-us.lm.bin")}
            decoder = self.new_decoder(**options)
            self._decoders[kind] = decoder
            self._initial_cmn[kind] = decoder.get_cmn()
        return self._decoders[kind]

    def pronunciations(self, words: Sequence[str], decoder=None) -> dict[str, list[str]]:
        """Make every word pronounceable; returns the grapheme-to-phoneme guesses made.

        Lookup order: the user lexicon, pocketsphinx's CMUdict (the ``cmudict`` package has no
        word it lacks), a possessive ``'s`` on a known word, then (``g2p=True``) the G2P model.
        The words go into the aligner's own decoder, or into ``decoder`` (one from :meth:`new_decoder`).

        Raises
        ------
        LexiconError
            Listing every word that none of them could pronounce.
        """
        decoder = self._decoder("align") if decoder is None else decoder
        guessed, missing = {}, []
        for word in dict.fromkeys(words):
            if word in self._guessed:  # added to the decoder by an earlier call
                guessed[word] = self._guessed[word]
            if decoder.lookup_word(word) is not None:
                continue
            phones, guess = None, False
            base = decoder.lookup_word(word[:-2]) if word.endswith("'s") else None
            if base is not None:
                phones = possessive(base.split())
            if phones is None and self.g2p:
                phones, guess = g2p(word), True
            if phones is None:
                missing.append(word)
                continue
            decoder.add_word(word, " ".join(phones), True)
            if guess:
                guessed[word] = self._guessed[word] = tuple(phones)
        if missing:
            hint = ("CMUdict; no grapheme-to-phoneme fallback: pip install 'crossmap-dam[g2p]'"
                    if self.g2p and not g2p_available() else "CMUdict")
            if self.lexicon is not None:
                hint += f" and {self.lexicon}"
            raise LexiconError(missing, source=hint)
        if guessed:
            warnings.warn("pronunciations guessed by grapheme-to-phoneme conversion (add them to a user lexicon "
                          "to fix them): " + ", ".join(f"{w} {' '.join(p)}" for w, p in guessed.items()),
                          GuessedPronunciationWarning, stacklevel=3)
        return guessed

    def _word_pass(self, pcm: bytes, words: list[str], optional: list[bool]) -> list[str] | None:
        """Decode the transcript's grammar with optional words; the words heard in order, or None."""
        decoder = self._decoder("align")
        fresh(decoder, self._initial_cmn["align"])
        # Epsilon arcs make the bracketed hesitations optional; their segments have no word, so the
        # state-level pass cannot start from this one: _phone_pass realigns the words heard.
        arcs = [(i, i + 1, 0.5 if opt else 1.0, w) for i, (w, opt) in enumerate(zip(words, optional))]
        arcs += [(i, i + 1, 0.5) for i, opt in enumerate(optional) if opt]
        decoder.add_fsg("_optional", decoder.create_fsg("_optional", 0, len(words), arcs))
        decoder.activate_search("_optional")
        decode(decoder, pcm)
        if decoder.hyp() is None:
            return None
        heard = [base_word(s.word) for s in decoder.seg() if not is_filler(s.word)]
        required = [w for w, opt in zip(words, optional) if not opt]
        it = iter(heard)  # the required words must all be there, in order
        return heard if all(any(h == r for h in it) for r in required) else None

    def _phone_pass(self, pcm: bytes, words: list[str]) -> Pass | None:
        """Word pass over exactly ``words``, then the state-level pass; None if the path was lost."""
        decoder = self._decoder("align")
        fresh(decoder, self._initial_cmn["align"])
        decoder.set_align_text(" ".join(words))
        decode(decoder, pcm)
        if decoder.hyp() is None or [base_word(s.word) for s in decoder.seg() if not is_filler(s.word)] != words:
            return None
        decoder.set_alignment()
        decode(decoder, pcm)
        phones, word_tier, pauses, score, speech = [], [], [], 0, 0
        for w in decoder.get_alignment():
            filler = is_filler(w.name)
            if not filler:
                word_tier.append((w.start, w.start + w.duration, base_word(w.name)))
            for p in w:
                label = SIL if filler or p.name.startswith("+") else p.name
                if label != SIL:
                    score, speech = score + p.score, speech + p.duration
                elif p.duration >= _LONG_PAUSE:
                    pauses.append((p.start, p.duration, p.score / p.duration))
                if phones and label == SIL and phones[-1][2] == SIL:
                    phones[-1] = (phones[-1][0], p.start + p.duration, SIL)
                else:
                    phones.append((p.start, p.start + p.duration, label))
        return Pass(phones, word_tier, score / speech if speech else None, pauses)

    def _recognize(self, pcm: bytes) -> list[str]:
        decoder = self._decoder("recognize")
        fresh(decoder, self._initial_cmn["recognize"])
        decode(decoder, pcm)
        return [base_word(s.word) for s in decoder.seg() if not is_filler(s.word)]

    def _mismatch(self, name: str, words, why: str) -> AlignmentError:
        return AlignmentError(f"{name}: the transcript does not match the speech ({why}); check the transcript "
                              f"({' '.join(words[:8])}{' ...' if len(words) > 8 else ''})")

    def align(self, audio, text: str | None = None, *, sample_rate: int | None = None) -> AlignedSpeech:
        """Align speech to its transcript, or to what the language model recognizes in it.

        Parameters
        ----------
        audio : path or array
            See :func:`read_audio`.
        text : str, optional
            The transcript, as written (it is normalized). None: recognize the words first.
        sample_rate : int, optional
            Rate of an array or raw PCM file.

        Returns
        -------
        AlignedSpeech
            Contiguous phones (ARPAbet or ``SIL``) and words from 0 to the end of the audio, on
            10 ms frame boundaries (the last one is the end of the audio); ``info`` says how.

        Raises
        ------
        FormatError
            Missing, empty, corrupt or unsupported audio file.
        LexiconError
            Words no lexicon (nor the G2P fallback) can pronounce.
        AlignmentError
            The transcript does not match the speech, or a transcript was given for silence.
        """
        x, rate = read_audio(audio, sample_rate)
        name = str(audio) if isinstance(audio, (str, os.PathLike)) else "the audio"
        duration = len(x) / rate
        if rate < SAMPLE_RATE:
            warnings.warn(f"{name}: {rate} Hz audio has nothing above {rate // 2} Hz, the acoustic model expects "
                          f"16 kHz; alignment will be less accurate", AudioQualityWarning, stacklevel=2)
        pcm = pcm16k(x, rate)
        transcript = None
        if text is not None:
            decoder = self._decoder("align")
            transcript = normalize_transcript(text, known=lambda w: decoder.lookup_word(w) is not None)
            words, optional = transcript.words, [t.optional for t in transcript.tokens]
            if not words:
                raise AlignmentError(f"the transcript for {name} has no words to align ({text[:60]!r})")
            if not has_speech(pcm):
                raise AlignmentError(f"{name}: no speech found (silence only), but the transcript has words "
                                     f"({' '.join(words[:8])})")
        else:
            words = self._recognize(pcm) if has_speech(pcm) else []
            optional = [False] * len(words)
        base = dict(source="transcript" if transcript else "recognized", sample_rate=rate, duration=duration,
                    noise=transcript.noise if transcript else ())
        if not words:
            warnings.warn(f"{name}: no speech recognized; the alignment is silence", NoSpeechWarning, stacklevel=2)
            info = AlignmentInfo(words=(), beams=self.beams, attempts=(self.beams,), score=None, **base)
            return AlignedSpeech([(0.0, duration, SIL)], info=info)
        guessed = self.pronunciations(words)
        attempts, result, heard = [], None, None
        decoder = self._decoder("align")
        try:
            for beams in (self.beams, *self.retry_beams):
                attempts.append(beams)
                set_beams(decoder, beams)
                heard = self._word_pass(pcm, words, optional) if any(optional) else words
                result = self._phone_pass(pcm, heard) if heard is not None else None
                if result is not None:
                    break
        finally:
            set_beams(decoder, self.beams)
        if result is None:
            raise self._mismatch(name, words, f"it could not be followed through the audio even with beams "
                                              f"widened to {attempts[-1][0]:g}")
        if result.score is not None and result.score < self.min_score:
            raise self._mismatch(name, words, f"mean acoustic score {result.score:.1f} per speech frame, below "
                                              f"the {self.min_score:g} a matching recording reaches")
        for start, length, pause_score in result.pauses:
            if pause_score < self.min_score:
                raise self._mismatch(name, words, f"{length / FRAME_RATE:.2f} s of sound at {start / FRAME_RATE:.2f} s "
                                                  f"fits no word of it; are words missing?")
        info = AlignmentInfo(words=tuple(heard), beams=attempts[-1], attempts=tuple(attempts), score=result.score,
                             skipped=_skipped(transcript.tokens, heard) if transcript else (), guessed=guessed,
                             **base)
        return AlignedSpeech(*to_seconds(result.phones, result.words, duration), info=info)


def _skipped(tokens, heard: list[str]) -> tuple[str, ...]:
    """The optional tokens that the word pass did not hear (walking both sequences in order)."""
    skipped, j = [], 0
    for tok in tokens:
        if j < len(heard) and heard[j] == tok.text:
            j += 1
        elif tok.optional:
            skipped.append(tok.original)
    return tuple(skipped)


def align(audio, text: str | None = None, *, lexicon=None, sample_rate: int | None = None, **options) -> AlignedSpeech:
    """Align one recording; see :meth:`Aligner.align`. Options go to :class:`Aligner`.

    For many files, make one :class:`Aligner` and call its ``align``: the model loads once.
    """
    return Aligner(lexicon=lexicon, **options).align(audio, text, sample_rate=sample_rate)


def read_transcript(path: str | os.PathLike) -> str:
    """The text of a transcript file (UTF-8); errors name the file."""
    path = Path(path)
    try:
        with reading(path):
            return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FormatError(path, "not a UTF-8 text transcript") from None
