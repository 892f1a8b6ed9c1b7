"""Live sessions (dam.live.session): a pause in the speech is silence, a malformed chunk is skipped
and the stream goes on, and the microphone source (sounddevice stood in for)."""

import sys
import types

import numpy as np
import pytest
import soundfile as sf

from dam.errors import DamError
from dam.examples import recorded_sentence
from dam.live.outputs import CurvesRecorder
from dam.live.phones import RecognizedPhones
from dam.live.session import MalformedChunkWarning, file_chunks, mic_chunks, stream_audio
from dam.phones.arpabet import SIL
from dam.speech.transcript import normalize_transcript

from fixtures import lip_model

WAV, TEXT = recorded_sentence()


def test_a_pause_is_silence_and_the_transcript_goes_on_after_it():
    x, rate = sf.read(WAV, dtype="float64")
    audio = np.r_[x, np.zeros(rate), x]
    rp = RecognizedPhones(TEXT + " " + TEXT)
    report = stream_audio(lip_model(), (audio[i:i + 320] for i in range(0, len(audio), 320)), recognizer=rp)
    pause = [p for p in report.phones.phones if p.label == SIL and p.start < len(x) / rate + 0.5 < p.end]
    assert pause and pause[0].duration >= 0.9       # the mouth rests through the pause
    assert rp.heard == 2 * normalize_transcript(TEXT).words        # both sentences heard, word for word


def test_a_malformed_chunk_is_skipped_and_the_stream_goes_on():
    chunks = list(file_chunks(WAV, 0.02))[:150]       # "Mr. Dashwood paid $10 in 1999": the grammar ends at any word
    model = lip_model()
    rec_clean, rec_bad = CurvesRecorder(model.controls, 60), CurvesRecorder(model.controls, 60)
    clean = stream_audio(model, chunks, transcript=TEXT, outputs=[rec_clean])
    bad = chunks[:50] + [b"\x01", np.array([np.nan] * 10)] + chunks[50:100] + [np.zeros((3, 2))] + chunks[100:]
    with pytest.warns(MalformedChunkWarning, match="even byte count"):
        report = stream_audio(model, bad, transcript=TEXT, outputs=[rec_bad])
    assert report.malformed == 3 and report.phones.labels == clean.phones.labels
    np.testing.assert_array_equal(rec_bad.curves().values, rec_clean.curves().values)


def test_the_microphone_source_reads_blocks_until_told_to_stop(monkeypatch):
    """sounddevice's input stream stood in for by one that plays the recording's first 0.1 s."""
    pcm = b"".join(list(file_chunks(WAV, 0.02))[:5])

    class Stream:
        def __init__(self, *, samplerate, channels, dtype, blocksize, device, callback):
            assert (samplerate, channels, dtype) == (16000, 1, "int16")
            self.blocksize, self.callback = blocksize, callback

        def __enter__(self):
            n = 2 * self.blocksize
            for i in range(0, len(pcm), n):
                self.callback(pcm[i:i + n], self.blocksize, None, None)
            return self

        def __exit__(self, *exc):
            return False

    monkeypatch.setitem(sys.modules, "sounddevice", types.SimpleNamespace(RawInputStream=Stream))
    assert b"".join(mic_chunks(0.02, seconds=0.1)) == pcm

    def no_device(**kwargs):
        raise RuntimeError("Error querying device -1")

    monkeypatch.setitem(sys.modules, "sounddevice", types.SimpleNamespace(RawInputStream=no_device))
    with pytest.raises(DamError, match="--mic: no usable microphone"):
        next(mic_chunks())
