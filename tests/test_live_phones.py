"""Streaming phones (dam.live.phones): malformed chunks named, then the recognizer on the committed
recording against the offline aligner (phones final once and never revised, the transcript's words heard)."""

import numpy as np
import pytest

from dam.errors import DamError
from dam.evaluate.metrics import phone_errors
from dam.examples import recorded_sentence
from dam.live.phones import UPCOMING, ChunkError, RecognizedPhones, _after_final, _contiguous, pcm_chunk
from dam.live.session import file_chunks
from dam.speech.aligner import Aligner

from fixtures import SHARED

WAV, TEXT = recorded_sentence()
_REF = SHARED / "external" / "speech" / "pocketsphinx"   # the aligner tests' recordings, when present
RECORDINGS = [WAV] + sorted(_REF.glob("*.wav"))


def test_bad_chunks_are_named():
    with pytest.raises(ChunkError, match="3 bytes: 16-bit PCM needs an even byte count"):
        pcm_chunk(b"abc")
    with pytest.raises(ChunkError, match="NaN or infinite"):
        pcm_chunk(np.array([0.0, np.nan]))
    with pytest.raises(ChunkError, match=r"mono, got shape \(2, 2\)"):
        pcm_chunk(np.zeros((2, 2)))
    with pytest.raises(ChunkError, match="integers or floats, got <U1"):
        pcm_chunk(np.array(["a"]))
    assert pcm_chunk(np.array([0.5, -0.5])) == np.array([16384, -16384], "<i2").tobytes()
    assert len(pcm_chunk(np.zeros(441), 44100)) == 2 * 160  # resampled to 16 kHz


def test_a_transcript_without_words_is_an_error():
    with pytest.raises(DamError, match="no words to follow"):
        RecognizedPhones("[noise] ...")


def test_a_later_hypothesis_continues_after_the_final_phones_by_position():
    """A hypothesis that moved a final phone's end, later or earlier, or dropped a silence among
    the final phones, goes on right after them: no overhang repeated, no gap made a pause."""
    final_end, settled = 1.0, ["SIL", "AA", "SIL", "T"]
    later = [(0.0, 0.1, "SIL"), (0.1, 0.5, "AA"), (0.5, 0.6, "SIL"), (0.6, 1.05, "T"), (1.05, 1.2, "AH")]
    earlier = later[:3] + [(0.6, 0.95, "T"), (0.95, 1.2, "AH")]
    resegmented = [(0.0, 0.1, "SIL"), (0.1, 0.55, "AA"), (0.55, 1.04, "T"), (1.04, 1.1, "SIL"), (1.1, 1.2, "AH")]
    for hyp in (later, earlier):
        assert _contiguous(_after_final(hyp, settled, final_end), final_end) == [(1.0, 1.2, "AH")]
    assert _contiguous(_after_final(resegmented, settled, final_end), final_end) == [(1.0, 1.1, "SIL"),
                                                                                     (1.1, 1.2, "AH")]
    # by time (the old way) the first two would stream T again, or a 50 ms pause before AH
    assert _contiguous(later, final_end) == [(1.0, 1.05, "T"), (1.05, 1.2, "AH")]
    # labels that disagree with the final ones: left to be clipped by time
    other = later[:3] + [(0.6, 1.05, "D"), (1.05, 1.2, "AH")]
    assert _after_final(other, settled, final_end) == other
    # a gap is a pause, and silence fills up to the time reached
    assert _contiguous([(1.2, 1.3, "M")], 1.0, until=1.5) == [(1.0, 1.2, "SIL"), (1.2, 1.3, "M"), (1.3, 1.5, "SIL")]


@pytest.fixture(scope="module")
def dashwood_stream():
    rp = RecognizedPhones(TEXT)
    updates = [rp.feed(c) for c in file_chunks(WAV, 0.02)]
    updates.append(rp.finish())
    return rp, updates


def test_recognized_phones_follow_the_transcript_and_are_never_revised(dashwood_stream):
    rp, updates = dashwood_stream
    final = [p for u in updates for p in u.final]
    assert final == rp.final                           # reported once, never changed after
    a = rp.alignment()                                 # contiguous from 0 to the end of the audio
    assert a.phones[0].start == 0 and abs(a.end - 5.165) < 0.011
    for u in updates[:-1]:
        assert u.provisional and abs(u.provisional[-1].end - u.time) < 1e-9
        assert abs(u.provisional[0].start - (u.final[-1].end if u.final else u.provisional[0].start)) < 1e-9
    ref = Aligner().align(WAV, TEXT)
    assert phone_errors(a.labels, ref.labels) / len(ref) <= 0.05
    starts = np.abs(np.subtract.outer(a.starts, ref.starts)).min(axis=1)
    assert np.median(starts) <= 0.015
    assert rp.heard == list(ref.info.words)


def _left_out(labels, prons) -> float:
    """How few of the words' phones (in order, one pronunciation each) ``labels`` leave out, with
    none added (inf: not so); a phone the hypotheses squeezed to nothing is left out."""
    best = {0: 0}                                      # position in labels -> fewest left out so far
    for word in prons:
        after = {}
        for pr in word:
            at = dict(best)
            for ph in pr:                              # each phone heard next, or left out
                step = {i: n + 1 for i, n in at.items()}
                for i, n in at.items():
                    if i < len(labels) and labels[i] == ph:
                        step[i + 1] = min(step.get(i + 1, n), n)
                at = step
            for i, n in at.items():
                after[i] = min(after.get(i, n), n)
        best = after
    return best.get(len(labels), float("inf"))


@pytest.mark.parametrize("wav", RECORDINGS, ids=lambda w: w.stem)
def test_recognized_speech_phones_are_the_transcripts_phones_once_each(wav):
    """On real speech the streamed speech phones are the transcript's, in order, none added and
    at most 5% left out (three of the shared recordings once streamed a final phone's overhang
    again, ``... OW Z D Z D``; this stays a guard only where the shared recordings are)."""
    rp = RecognizedPhones(wav.with_suffix(".txt").read_text())
    for c in file_chunks(wav):
        rp.feed(c)
    rp.finish()
    speech = [p.label for p in rp.final if p.label != "SIL"]
    assert _left_out(speech, rp._grammar.prons) <= 0.05 * len(speech)


def test_with_a_transcript_the_next_phones_are_told_ahead(dashwood_stream):
    """While speech goes on, each update names the transcript's next phones, then the pause after
    its last word: those the recognizer then reports (most of the time: a pronunciation or a pause
    can differ), never during a pause."""
    rp, updates = dashwood_stream
    speech = [p for p in rp.final if p.label != "SIL"]
    told = hits = 0
    for u in updates[:-1]:
        if not u.upcoming:
            continue
        assert len(u.upcoming) <= UPCOMING
        # the phones after the last one the tail has heard, as recognized in the end
        heard = [p for p in u.provisional if p.label != "SIL"][-1:] or [p for p in rp.final if p.end <= u.time][-1:]
        after = [p.label for p in speech if p.start >= heard[0].start + 1e-9] + ["SIL"]
        told += 1
        hits += tuple(after[:len(u.upcoming)]) == u.upcoming
    assert told > 0.3 * len(updates) and hits / told >= 0.8
    assert any(u.upcoming[-1:] == ("SIL",) for u in updates[:-1])     # the end was told ahead
    with pytest.raises(DamError, match="upcoming must be a count of phones >= 0"):
        RecognizedPhones(TEXT, upcoming=-1)
