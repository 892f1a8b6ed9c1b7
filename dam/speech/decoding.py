"""The pocketsphinx side of alignment: one utterance decoded, a decoder reset between files, beams,
and the frame intervals of a pass turned into seconds."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

from dam.phones.arpabet import SIL

__all__ = ["FRAME_RATE", "DEFAULT_BEAMS", "RETRY_BEAMS", "Pass", "is_filler", "decode", "fresh", "set_beams",
           "to_seconds"]


FRAME_RATE = 100  # frames per second: boundaries are multiples of 10 ms


#: pocketsphinx's own (beam, wbeam, pbeam)
DEFAULT_BEAMS = (1e-48, 7e-29, 1e-48)


#: Wider beams tried, in order, when the default ones lose the path through the transcript.
RETRY_BEAMS = ((1e-80, 1e-60, 1e-80), (1e-200, 1e-200, 1e-200))


@dataclass
class Pass:
    """One successful alignment pass, in frames: phone and word intervals, the mean score per
    speech frame, and the long pauses as (start, length, mean score per frame)."""

    phones: list
    words: list
    score: float | None
    pauses: list


def is_filler(word: str | None) -> bool:
    return word is None or word.startswith(("<", "[", "(NULL")) or word == ""


def decode(decoder, pcm: bytes) -> None:
    decoder.start_utt()
    decoder.process_raw(pcm, full_utt=True)
    decoder.end_utt()


def fresh(decoder, cmn: str) -> None:
    """Forget what earlier utterances left behind (noise statistics, cepstral means), so that each
    file aligns as in a newly made decoder: results do not depend on what was aligned before."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # "unnecessary" only for live audio
        decoder.start_stream()
    decoder.set_cmn(cmn)


def set_beams(decoder, beams) -> None:
    for key, value in zip(("beam", "wbeam", "pbeam"), beams):
        decoder.config[key] = value


def to_seconds(phones, words, duration: float):
    """Frame intervals -> seconds, each boundary computed once (``frame / 100``), so neighbours
    share the same float; the last phone is stretched (or a SIL added) to the end of the audio."""
    out = [(s / FRAME_RATE, e / FRAME_RATE, lab) for s, e, lab in phones]
    word_tier = [(s / FRAME_RATE, e / FRAME_RATE, w) for s, e, w in words]
    last_start, last_end, last = out[-1]
    end = max(duration, last_end)
    if last == SIL or end - last_end < 1.0 / FRAME_RATE:
        out[-1] = (last_start, end, last)
        if word_tier and word_tier[-1][1] == last_end and last != SIL:
            word_tier[-1] = (word_tier[-1][0], end, word_tier[-1][2])
    else:
        out.append((last_end, end, SIL))
    if out[0][0] > 0:
        out.insert(0, (0.0, out[0][0], SIL))
    return out, word_tier
