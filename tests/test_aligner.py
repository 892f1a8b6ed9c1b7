"""The pocketsphinx aligner: bad input first, then the committed fixture (Festival speech with the
synthesizer's own phone segments as ground truth), then pocketsphinx's own reference alignments of
real recordings in the shared folder (skipped when it is absent)."""

import json
import subprocess
import sys

import numpy as np
import pytest
import soundfile as sf

from crossmap.errors import CrossmapError
from dam.speech.decoding import DEFAULT_BEAMS
from dam.speech.aligner import (AlignedSpeech, Aligner, AlignmentError, AudioQualityWarning,
                                GuessedPronunciationWarning, NoSpeechWarning, align)
from dam.phones.lexicon import g2p_available
from dam.speech.audio import read_audio
from dam.phones.alignment import Alignment, read_textgrid, write_textgrid
from dam.cli import main
from dam.errors import DamError, FormatError, LexiconError
from dam.evaluate.metrics import phone_errors

from fixtures import ROOT, SHARED


DATA = ROOT / "dam" / "data" / "speech"
WAV, TEXT = DATA / "dashwood.wav", (DATA / "dashwood.txt").read_text()
REF = SHARED / "external" / "speech" / "pocketsphinx"
UTTERANCES = sorted(p.stem for p in REF.glob("*.phone.json")) if REF.is_dir() else []
UTTERANCES = [u.removesuffix(".phone") for u in UTTERANCES]
needs_shared = pytest.mark.skipif(not UTTERANCES, reason=f"shared recordings not found in {REF}")


@pytest.fixture(scope="module")
def aligner():
    return Aligner()  # one model load for the module


@pytest.fixture(scope="module")
def fixture_alignment(aligner):
    return aligner.align(WAV, TEXT)


def truth():
    """Festival's own segments of the fixture: (starts, labels)."""
    rows = [line.split("\t") for line in (DATA / "dashwood.phones.tsv").read_text().splitlines()]
    return np.array([float(r[0]) for r in rows]), [r[2] for r in rows]


def reference(utt):
    """pocketsphinx's phone alignment of a shared recording, adjacent silences merged: (starts, labels)."""
    ref = json.loads((REF / f"{utt}.phone.json").read_text())
    phones = []
    for p in (p for w in ref["w"] for p in w["w"]):
        if phones and p["t"] == "SIL" == phones[-1][1]:
            continue
        phones.append((p["b"], p["t"]))
    return np.array([b for b, _ in phones]), [t for _, t in phones]


# ---------------------------------------------------------------------------------------------
# Bad input


def test_missing_empty_corrupt_and_unsupported_files(aligner, tmp_path):
    with pytest.raises(FormatError, match="audio file not found"):
        aligner.align(tmp_path / "nope.wav", "hello")
    (tmp_path / "empty.wav").write_bytes(b"")
    with pytest.raises(FormatError, match="empty.wav: empty file"):
        aligner.align(tmp_path / "empty.wav", "hello")
    (tmp_path / "corrupt.wav").write_bytes(b"RIFF\x10\x00\x00\x00WAVEfmt garbage" + bytes(100))
    with pytest.raises(FormatError, match="corrupt.wav: not a readable audio file"):
        aligner.align(tmp_path / "corrupt.wav", "hello")
    (tmp_path / "notes.xyz").write_text("these are not samples\n" * 20)
    with pytest.raises(FormatError, match="expected WAV, FLAC or OGG"):
        aligner.align(tmp_path / "notes.xyz", "hello")
    (tmp_path / "odd.raw").write_bytes(bytes(101))
    with pytest.raises(FormatError, match="odd byte count"):
        aligner.align(tmp_path / "odd.raw", "hello")


def test_header_only_wav_and_bad_arrays(aligner, tmp_path):
    sf.write(tmp_path / "none.wav", np.zeros(0), 16000)
    with pytest.raises(DamError, match="no samples"):
        aligner.align(tmp_path / "none.wav", "hello")
    with pytest.raises(DamError, match="sample_rate is required"):
        aligner.align(np.zeros(16000), "hello")
    with pytest.raises(DamError, match="sample_rate must be a positive integer"):
        aligner.align(np.zeros(16000), "hello", sample_rate=0)
    with pytest.raises(DamError, match=r"got shape \(2, 2, 2\)"):
        aligner.align(np.zeros((2, 2, 2)), "hello", sample_rate=16000)
    with pytest.raises(DamError, match="NaN"):
        aligner.align(np.full(16000, np.nan), "hello", sample_rate=16000)
    with pytest.raises(DamError, match="says 16000 Hz"):
        aligner.align(WAV, TEXT, sample_rate=8000)


def test_silence_only(aligner):
    silence = np.zeros(3 * 16000)
    with pytest.raises(AlignmentError, match="no speech found"):
        aligner.align(silence, "hello world", sample_rate=16000)
    with pytest.warns(NoSpeechWarning):
        a = aligner.align(silence, sample_rate=16000)
    assert a.labels == ["SIL"] and a.end == 3.0 and a.words == () and a.info.recognized


def test_transcript_that_does_not_match_the_speech(aligner):
    with pytest.raises(AlignmentError, match="does not match the speech"):
        aligner.align(WAV, "the quick brown fox jumps over the lazy dog")
    with pytest.raises(AlignmentError, match="are words missing"):  # the last five words left out
        aligner.align(WAV, "Mr. Dashwood paid $10 in 1999")
    with pytest.raises(AlignmentError, match="no words to align"):
        aligner.align(WAV, "[laughter] <sil> ...")


def test_8khz_audio_warns_and_still_aligns(aligner, fixture_alignment):
    x, rate = sf.read(WAV)
    from scipy.signal import resample_poly

    with pytest.warns(AudioQualityWarning, match="8000 Hz"):
        a = aligner.align(resample_poly(x, 1, 2), TEXT, sample_rate=8000)
    assert a.info.sample_rate == 8000
    assert [w.label for w in a.words] == [w.label for w in fixture_alignment.words]


def test_unknown_words_are_all_listed(tmp_path):
    with pytest.raises(LexiconError, match="quuxly, zorblax") as e:
        Aligner(g2p=False).align(WAV, "Mr. Quuxly paid Zorblax $10")
    assert e.value.words == ["quuxly", "zorblax"]
    assert "user lexicon" in str(e.value)


def test_missing_lexicon_file_is_an_error(tmp_path):
    with pytest.raises((CrossmapError, FileNotFoundError), match="nope.dict"):
        Aligner(lexicon=tmp_path / "nope.dict")


def test_bad_beams():
    with pytest.raises(DamError, match="triples"):
        Aligner(beams=(1e-48, 1e-48))


# ---------------------------------------------------------------------------------------------
# The committed fixture


def test_fixture_matches_the_synthesizer_ground_truth(fixture_alignment):
    a = fixture_alignment
    starts, labels = truth()
    assert isinstance(a, Alignment) and isinstance(a, AlignedSpeech)
    assert a.labels == labels
    assert np.median(np.abs(a.starts - starts)) <= 0.010
    assert a.phones[0].start == 0.0 and a.end == pytest.approx(sf.info(WAV).duration, abs=1e-9)
    assert [w.label for w in a.words] == \
        "mister dashwood paid ten dollars in nineteen ninety nine and then he went home".split()
    info = a.info
    assert info.source == "transcript" and not info.recognized and not info.retried
    assert info.beams == DEFAULT_BEAMS and info.sample_rate == 16000 and info.score > -20
    json.dumps(info.to_dict())


def test_boundaries_are_shared_frame_times(fixture_alignment):
    p = fixture_alignment.phones
    assert all(a.end == b.start for a, b in zip(p, p[1:]))
    assert all(round(q.start * 100) / 100 == q.start for q in p)


def test_any_rate_and_channel_count(aligner, fixture_alignment):
    from scipy.signal import resample_poly

    x, _ = sf.read(WAV)
    stereo = np.column_stack([x, 0.5 * x]).astype(np.float32)
    a = aligner.align(resample_poly(stereo, 441, 160, axis=0), TEXT, sample_rate=44100)
    assert a.labels == fixture_alignment.labels
    assert np.median(np.abs(a.starts - fixture_alignment.starts)) <= 0.010
    assert a.info.sample_rate == 44100


def test_raw_flac_and_ogg_files(aligner, fixture_alignment, tmp_path):
    x, rate = sf.read(WAV, dtype="int16")
    x.astype("<i2").tofile(tmp_path / "take.raw")
    sf.write(tmp_path / "take.flac", x, rate)
    sf.write(tmp_path / "take.ogg", x, rate)
    assert aligner.align(tmp_path / "take.raw", TEXT).labels == fixture_alignment.labels
    assert aligner.align(tmp_path / "take.flac", TEXT).labels == fixture_alignment.labels
    ogg = aligner.align(tmp_path / "take.ogg", TEXT)  # lossy: the same words, boundaries nearly so
    assert [w.label for w in ogg.words] == [w.label for w in fixture_alignment.words]
    y, r = read_audio(tmp_path / "take.raw")
    assert r == 16000 and len(y) == len(x)


def test_real_transcript_noise_tokens_and_optional_hesitation(aligner, fixture_alignment):
    messy = "MR. DASHWOOD [laughter] paid $10 (um) in 1999, <sil> and then {NOISE} he went home!"
    a = aligner.align(WAV, messy)
    assert a.labels == fixture_alignment.labels
    assert a.info.noise == ("[laughter]", "<sil>", "{NOISE}") and a.info.skipped == ("(um)",)


def test_long_pause_and_background_noise(aligner):
    """A 2 s pause inserted after "dollars", and white noise at 10 dB SNR over everything."""
    x, rate = sf.read(WAV)
    starts, labels = truth()
    cut = starts[labels.index("SIL", 1)]  # the pause after "dollars"
    i = int(round(cut * rate))
    y = np.concatenate([x[:i], np.zeros(2 * rate), x[i:]])
    y += np.random.default_rng(0).normal(0, x.std() / 10 ** (10 / 20), len(y))
    a = aligner.align(y, TEXT, sample_rate=rate)
    assert len(a.labels) == len(labels)  # alternate pronunciations may be chosen ("and" AE/AH N D)
    assert np.mean(np.array(a.labels) == np.array(labels)) >= 0.95
    shifted = np.where(starts > cut, starts + 2.0, starts)
    assert np.median(np.abs(a.starts - shifted)) <= 0.020
    long_sil = [p for p in a.phones if p.label == "SIL" and p.duration > 1.9]
    assert len(long_sil) == 1 and abs(long_sil[0].start - cut) < 0.05


def test_retries_with_wider_beams():
    a = Aligner(beams=(1e-5, 1e-5, 1e-5)).align(WAV, TEXT)
    assert a.info.retried and a.info.attempts[0] == (1e-5, 1e-5, 1e-5) and a.info.beams == a.info.attempts[-1]
    assert a.labels == truth()[1]


def test_no_transcript_recognizes_then_aligns(aligner):
    a = aligner.align(WAV)
    assert a.info.source == "recognized" and a.info.recognized
    assert [w.label for w in a.words] == list(a.info.words)
    ref = [p for p in truth()[1] if p != "SIL"]
    heard = [p for p in a.labels if p != "SIL"]
    assert phone_errors(heard, ref) / len(ref) <= 0.25


def test_user_lexicon_adds_and_overrides(tmp_path):
    lex = tmp_path / "names.dict"
    lex.write_text("# the way this speaker says them\nzorblax Z AO1 R B L AE2 K S\npaid P AY1 D\n"
                   "home HH OW1 M\nhome(2) HH AH1 M\n")
    aligner = Aligner(lexicon=lex, g2p=False)
    a = aligner.align(WAV, TEXT)
    paid = next(w for w in a.words if w.label == "paid")
    assert [p.label for p in a.phones if paid.start <= p.start < paid.end] == ["P", "AY", "D"]
    assert aligner.pronunciations(["zorblax", "zorblax's"]) == {}
    d = aligner._decoder("align")
    assert d.lookup_word("zorblax") == "Z AO R B L AE K S" and d.lookup_word("zorblax's").endswith("K S IH Z")
    assert d.lookup_word("paid(2)") is None  # the user's entry replaced all of pocketsphinx's


@pytest.mark.skipif(not g2p_available(), reason="gruut (the G2P extra) not installed")
def test_g2p_fallback_guesses_and_says_so():
    aligner, text = Aligner(), "Mr. Dashwood paid $10 in 1999, and then he went hoam."
    with pytest.warns(GuessedPronunciationWarning, match="hoam"):
        a = aligner.align(WAV, text)
    assert set(a.info.guessed) == {"hoam"} and a.info.guessed["hoam"][0] == "HH"
    assert a.words[-1].label == "hoam"
    with pytest.warns(GuessedPronunciationWarning, match="hoam"):  # still said on the next call
        assert aligner.align(WAV, text).info.guessed == a.info.guessed


def test_textgrid_round_trip(fixture_alignment, tmp_path):
    write_textgrid(fixture_alignment, tmp_path / "take.TextGrid")
    back = read_textgrid(tmp_path / "take.TextGrid")
    assert back.labels == fixture_alignment.labels
    np.testing.assert_array_equal(back.starts, fixture_alignment.starts)
    assert [w.label for w in back.words] == [w.label for w in fixture_alignment.words]


def test_align_function_is_the_one_shot_form(fixture_alignment):
    assert align(WAV, TEXT).labels == fixture_alignment.labels


# ---------------------------------------------------------------------------------------------
# CLI


def test_cli_align(tmp_path, capsys):
    out = tmp_path / "take.TextGrid"
    assert main(["align", str(WAV), "--transcript", str(DATA / "dashwood.txt"), "--out", str(out)]) == 0
    assert "aligned 14 words" in capsys.readouterr().out
    assert read_textgrid(out).labels == truth()[1]
    assert main(["align", str(WAV), "--text", TEXT, "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["source"] == "transcript" and info["n_words"] == 14 and info["retried"] is False


@pytest.mark.parametrize("argv, message", [
    (["dam/data/speech/dashwood.txt", "--text", "hello"], "not a readable audio file"),
    (["dam/data/speech/dashwood.wav", "--transcript", "nope.txt"], "nope.txt: cannot read: No such file"),
    (["dam/data/speech/dashwood.wav", "--text", "the quick brown fox jumps over the lazy dog"],
     "does not match the speech"),
])
def test_cli_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "take.TextGrid"
    out.write_text("previous result")
    assert main(["align", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and message in err
    assert out.read_text() == "previous result" and list(tmp_path.iterdir()) == [out]


def test_cli_never_writes_over_its_transcript(tmp_path, capsys):
    transcript = tmp_path / "dashwood.txt"
    transcript.write_text((DATA / "dashwood.txt").read_text())
    assert main(["align", str(WAV), "--transcript", str(transcript), "--out", str(transcript)]) == 2
    assert "dashwood.txt: is --transcript this command reads" in capsys.readouterr().err
    assert transcript.read_text() == (DATA / "dashwood.txt").read_text()


def test_cli_process_prints_no_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "dam.cli", "align", str(tmp_path / "nope.wav"), "--text", "hi",
                        "--out", str(tmp_path / "x.TextGrid")], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and r.stderr.startswith("dam: ")
    assert not (tmp_path / "x.TextGrid").exists()


# ---------------------------------------------------------------------------------------------
# pocketsphinx's own reference alignments of real recordings (shared folder)


@needs_shared
@pytest.mark.parametrize("utt", UTTERANCES)
def test_reference_phone_alignments(aligner, utt):
    a = aligner.align(REF / f"{utt}.wav", (REF / f"{utt}.txt").read_text())
    starts, labels = reference(utt)
    assert a.labels == labels
    assert np.median(np.abs(a.starts - starts)) <= 0.010


@needs_shared
def test_reference_raw_pcm(aligner):
    a = aligner.align(REF / "goforward.raw", "go forward 10 meters")
    assert [w.label for w in a.words] == ["go", "forward", "ten", "meters"] and not a.info.retried


@needs_shared
@pytest.mark.slow
def test_reference_no_transcript_phone_error_rate(aligner):
    errors = total = 0
    for utt in UTTERANCES:
        a = aligner.align(REF / f"{utt}.wav")
        assert a.info.recognized
        ref = [p for p in reference(utt)[1] if p != "SIL"]
        errors += phone_errors([p for p in a.labels if p != "SIL"], ref)
        total += len(ref)
    assert errors / total <= 0.25  # measured 0.155 (benchmarks/RESULTS.md)


def _noisy(utt, snr_db, seed):
    x, rate = sf.read(REF / f"{utt}.wav")
    return x + np.random.default_rng(seed).normal(0, x.std() / 10 ** (snr_db / 20), len(x)), rate


@needs_shared
@pytest.mark.parametrize("utt", UTTERANCES[:1])
def test_reference_recording_with_noise_added(aligner, utt):
    """10 dB SNR white noise: the same words, boundaries close to the clean reference; at 5 dB
    the default beams lose the path and the wider ones find it."""
    text = (REF / f"{utt}.txt").read_text()
    words = [w.label for w in aligner.align(REF / f"{utt}.wav", text).words]
    noisy = aligner.align(*_noisy(utt, 10, 0)[:1], text, sample_rate=16000)
    assert [w.label for w in noisy.words] == words  # pauses may come and go: compare word starts
    ref_starts = [w["b"] for w in json.loads((REF / f"{utt}.phone.json").read_text())["w"] if w["t"] != "<sil>"]
    assert np.median(np.abs(np.array([w.start for w in noisy.words]) - ref_starts)) <= 0.020
    very = aligner.align(*_noisy(utt, 5, 0)[:1], text, sample_rate=16000)
    assert very.info.retried and [w.label for w in very.words] == words


@needs_shared
@pytest.mark.slow
@pytest.mark.parametrize("utt", UTTERANCES)
def test_reference_recordings_with_noise_added(aligner, utt):
    text = (REF / f"{utt}.txt").read_text()
    words = [w.label for w in aligner.align(REF / f"{utt}.wav", text).words]
    for snr in (20, 10, 5):
        x, rate = _noisy(utt, snr, 1)
        assert [w.label for w in aligner.align(x, text, sample_rate=rate).words] == words


def _recordings(folder):
    import shutil

    folder.mkdir()
    for stem in ("one", "two"):
        shutil.copy(DATA / "dashwood.wav", folder / f"{stem}.wav")
        shutil.copy(DATA / "dashwood.txt", folder / f"{stem}.txt")
    (folder / "bad.wav").write_bytes(b"RIFF not really")
    (folder / "bad.txt").write_text("mister dashwood")
    return folder


def test_align_batch_reports_a_corrupt_file_and_writes_the_others(tmp_path, capsys):
    folder = _recordings(tmp_path / "rec")
    assert main(["align-batch", str(folder), "--out", str(tmp_path / "tg"), "--quiet", "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert len(report["done"]) == 2 and [f["input"] for f in report["failed"]] == [
        f"{folder / 'bad.wav'} + {folder / 'bad.txt'}"]
    assert "bad.wav: not a readable audio file" in report["failed"][0]["error"]
    assert sorted(p.name for p in (tmp_path / "tg").iterdir()) == ["one.TextGrid", "two.TextGrid"]
    assert read_textgrid(tmp_path / "tg" / "one.TextGrid").labels == read_textgrid(tmp_path / "tg" / "two.TextGrid").labels
    (folder / "bad.wav").unlink()
    (tmp_path / "tg" / "two.TextGrid").unlink()
    before = (tmp_path / "tg" / "one.TextGrid").stat().st_mtime_ns
    assert main(["align-batch", str(folder), "--out", str(tmp_path / "tg"), "--quiet", "--resume", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert len(report["skipped"]) == 1 and len(report["done"]) == 1
    assert (tmp_path / "tg" / "one.TextGrid").stat().st_mtime_ns == before


def test_align_batch_on_two_dask_workers(tmp_path):
    folder = _recordings(tmp_path / "rec")
    (folder / "bad.wav").unlink()
    r = subprocess.run([sys.executable, "-m", "dam.cli", "align-batch", str(folder), "--out", str(tmp_path / "tg"),
                        "--jobs", "2", "--quiet", "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert len(json.loads(r.stdout)["done"]) == 2
