"""The measurement channel and the context styles of the virtual actor (dam corpus options)."""

import dataclasses
import hashlib
import json
import re
from collections import Counter
from pathlib import Path

import ezc3d
import numpy as np
import pytest

import crossmap
from crossmap.characters import load_character
from dam.actor import channel as ch
from dam.actor.articulation import STYLES
from dam.actor.prosody import context_styles, prominence
from dam.actor.sentences import load_sentences, time_phones
from dam.actor.takes import generate_takes, write_corpus
from dam.cli import main as dam_main
from dam.corpus import read_corpus
from dam.errors import DamError
from dam.phones.alignment import Alignment, read_textgrid, without_short_pauses
from dam.phones.arpabet import SIL, VOWELS
from dam.phones.lexicon import Lexicon

#: Each file of `write_corpus(n_takes=3, seed=4, moss, actor, fps=25)` as the code made it before
#: the channel and styles options existed (commit b64c9ce): the sha256 of its text with the numbers
#: taken out, how many numbers it holds, and their sums under three weightings. Not its bytes: the
#: floats' last bits can follow the machine (on AVX-512 numpy's exp and log are its own, not libm's;
#: the byte digest made on one machine failed on another) and ezc3d stamps its version into every
#: C3D file it writes.
DEFAULT_CORPUS = json.loads((Path(__file__).parent / "default_corpus_b64c9ce.json").read_text())

_NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _parts(f):
    """A corpus file's text with its numbers taken out, and its numbers (n,) in order; a C3D file's
    labels, units and gaps, and its rate and marker positions."""
    if f.suffix == ".c3d":
        c = ezc3d.c3d(str(f))
        point, X = c["parameters"]["POINT"], c["data"]["points"][:3]
        text = json.dumps([point["LABELS"]["value"], point["UNITS"]["value"]]).encode()
        return text + np.packbits(np.isnan(X)).tobytes(), np.r_[point["RATE"]["value"], X[np.isfinite(X)]]
    data = f.read_bytes()
    return _NUMBER.sub(b"#", data), np.array([float(m) for m in _NUMBER.findall(data)])


def _sums(numbers):
    """Sums of ``numbers`` weighted by 1, their place and its square: a reordering changes them."""
    place = np.arange(len(numbers)) / max(len(numbers), 1)
    return [float(w @ numbers) for w in (np.ones_like(place), place, place ** 2)]


def _describe(folder):
    """Each file of a corpus folder as :data:`DEFAULT_CORPUS` holds it."""
    out = {}
    for f in sorted(folder.rglob("*")):
        if f.is_file():
            text, numbers = _parts(f)
            out[str(f.relative_to(folder))] = {"text": hashlib.sha256(text).hexdigest(), "n": len(numbers),
                                               "sums": _sums(numbers), "scale": float(np.abs(numbers).sum())}
    return out


@pytest.fixture(scope="module")
def rigs():
    return load_character("moss"), load_character("actor")


@pytest.fixture(scope="module")
def measured(rigs, tmp_path_factory):
    """A small corpus with the realistic channel and context styles, and its clean twin."""
    base = tmp_path_factory.mktemp("channel")
    kw = dict(n_takes=4, seed=2, character=rigs[0], actor=rigs[1], character_name="moss", actor_name="actor",
              fps=20.0)
    write_corpus(base / "clean", **kw)
    write_corpus(base / "measured", channel=ch.REALISTIC, **kw)
    return base


# -- bad options first --------------------------------------------------------------------------

@pytest.mark.parametrize("field, value, message", [
    ("tracker_noise", -1.0, "tracker-noise must be a number in [0, 1000]"),
    ("aligner_error", float("nan"), "aligner-error must be a number"),
    ("av_offset", "20", "av-offset must be a number"),
    ("lost_frames", 0.9, "lost-frames is a fraction in [0, 0.5]"),
    ("short_pauses", 1.5, "short-pauses is a probability in [0, 1]"),
    ("measure", "geometric", "measure must be one of trained, key-face"),
])
def test_bad_channel_options(field, value, message):
    with pytest.raises(DamError, match=message.replace("[", r"\[").replace("]", r"\]")):
        ch.Channel(**{field: value})


def test_corpus_cli_bad_channel_options(tmp_path, capsys):
    for bad, message in ((["--tracker-noise", "-0.5"], "tracker-noise must be"),
                         (["--lost-frames", "0.7"], "lost-frames is a fraction"),
                         (["--channel", "--short-pauses", "2"], "short-pauses is a probability"),
                         (["--av-offset", "inf"], "av-offset must be")):
        assert dam_main(["corpus", "--out", str(tmp_path / "c"), "--quiet"] + bad) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1
    assert dam_main(["corpus", "--out", str(tmp_path / "c"), "--measure", "key-face", "--quiet"]) == 2
    assert "--measure chooses how the channel measures" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        dam_main(["corpus", "--out", str(tmp_path / "c"), "--styles", "emphatic"])
    assert "invalid choice" in capsys.readouterr().err
    with pytest.raises(DamError, match="styles must be one of random, context"):
        next(generate_takes(1, 0, None, None, styles="emphatic"))
    assert not (tmp_path / "c").exists()


# -- defaults unchanged ---------------------------------------------------------------------------

def test_default_corpus_is_the_one_before_the_options(rigs, tmp_path):
    write_corpus(tmp_path / "c", n_takes=3, seed=4, character=rigs[0], actor=rigs[1], character_name="moss",
                 actor_name="actor", fps=25.0)
    made = _describe(tmp_path / "c")
    assert sorted(made) == sorted(DEFAULT_CORPUS)
    for name, expected in DEFAULT_CORPUS.items():
        assert (made[name]["text"], made[name]["n"]) == (expected["text"], expected["n"]), name
        # room for a few ulps on every number (C3D's float32 among them); a change of many numbers
        # fails, and so does one number moved by more than 1e-8 of the file's absolute sum (1e-4 in
        # a truth CSV, 0.2 mm in a C3D file)
        np.testing.assert_allclose(made[name]["sums"], expected["sums"], rtol=0, atol=1e-8 * expected["scale"],
                                   err_msg=name)


# -- the channel's parts ------------------------------------------------------------------------

def test_tracker_noise_is_correlated_with_the_stated_rms_and_time_constant():
    fps, rms = 30.0, 0.7
    x = ch._ar1(20000, (3,), fps, rms, np.random.default_rng(0))
    assert x.std() == pytest.approx(rms, rel=0.05)
    lag1 = np.mean([np.corrcoef(x[1:, k], x[:-1, k])[0, 1] for k in range(3)])
    assert lag1 == pytest.approx(np.exp(-1 / (fps * ch.TRACKER_TAU)), abs=0.02)


def test_lost_frames_come_in_runs_of_the_stated_length():
    rng = np.random.default_rng(1)
    masks = [ch.lost_frames(500, 25.0, 0.05, rng) for _ in range(200)]
    assert np.mean([m.mean() for m in masks]) == pytest.approx(0.05, rel=0.25)
    lengths = [b - a + 1 for m in masks for a, b in ch.runs(m)]
    assert min(lengths) >= round(0.1 * 25) and np.median(lengths) >= 3
    assert not ch.lost_frames(500, 25.0, 0.0, rng).any()


def _speech(n_words=60, seed=0):
    """A long alignment of words of 2-4 phones, with one SIL at each end."""
    rng = np.random.default_rng(seed)
    phones, words, t = [(0.0, 0.3, SIL)], [], 0.3
    for w in range(n_words):
        t0 = t
        for _ in range(rng.integers(2, 5)):
            d = rng.uniform(0.05, 0.15)
            phones.append((t, t + d, str(rng.choice(["AA", "P", "S", "IY", "T", "M"]))))
            t += d
        words.append((t0, t, f"w{w}"))
    phones.append((t, t + 0.4, SIL))
    return Alignment(phones, words)


def test_aligner_error_has_the_stated_size_on_the_aligner_grid():
    truth = _speech()
    errors = []
    for seed in range(20):
        aligned, offset = ch.align(truth, ch.Channel(aligner_error=25.0), np.random.default_rng(seed))
        assert offset == 0.0 and aligned.labels == truth.labels
        assert aligned.end == truth.end and aligned.phones[0].start == 0.0
        inner = aligned.starts[1:]
        np.testing.assert_allclose(inner, np.round(inner / 0.01) * 0.01, atol=1e-9)
        assert aligned.durations.min() >= ch.ALIGNER_MIN_PHONE - 1e-9
        errors.append(aligned.starts[1:] - truth.starts[1:])
        assert [w.label for w in aligned.words] == [w.label for w in truth.words]
    mae = np.abs(np.concatenate(errors)).mean() * 1000
    assert 18 < mae < 32, mae     # 25 ms, less what the 30 ms minimum and the grid pull back


def test_short_pauses_and_offset():
    truth = _speech(200)
    aligned, _ = ch.align(truth, ch.Channel(short_pauses=0.3), np.random.default_rng(3))
    pauses = [p for p in aligned.phones[1:-1] if p.label == SIL]
    assert 0.2 * 199 < len(pauses) < 0.4 * 199
    assert all(0.03 - 1e-9 <= p.duration <= 0.07 + 0.01 for p in pauses)
    assert [lab for lab in aligned.labels if lab != SIL] == [lab for lab in truth.labels if lab != SIL]
    short = _speech(3)
    offsets = [ch.align(short, ch.Channel(av_offset=20.0), np.random.default_rng(s))[1] for s in range(300)]
    assert np.std(offsets) * 1000 == pytest.approx(20.0, rel=0.15)
    shifted, offset = ch.align(truth, ch.Channel(av_offset=20.0), np.random.default_rng(5))
    np.testing.assert_allclose(shifted.starts[1:-1], np.round((truth.starts[1:-1] + offset) / 0.01) * 0.01, atol=1e-6)


def test_timing_given_the_aligned_phones_spreads_about_them_as_the_aligner_errs():
    aligned, _ = ch.align(_speech(), ch.Channel(aligner_error=25.0), np.random.default_rng(1))
    assert ch.timing_given(aligned, ch.Channel(), np.random.default_rng(0)).starts.tolist() == aligned.starts.tolist()
    channel = ch.Channel(aligner_error=25.0, av_offset=20.0)
    moves, offsets = [], []
    for seed in range(40):
        drawn = ch.timing_given(aligned, channel, np.random.default_rng(seed))
        assert drawn.labels == aligned.labels and drawn.end == aligned.end and drawn.phones[0].start == 0.0
        assert drawn.durations.min() >= ch.ALIGNER_MIN_PHONE - 1e-9
        assert [w.label for w in drawn.words] == [w.label for w in aligned.words]
        assert all(w.start in drawn.starts for w in drawn.words)      # words still span whole phones
        move = drawn.starts[1:] - aligned.starts[1:]
        moves.append(move)
        offsets.append(np.median(move))
    moves = np.concatenate(moves) - np.repeat(offsets, len(aligned) - 1)
    assert 18 < np.abs(moves).mean() * 1000 < 32      # the aligner's own error, as in align's test
    assert abs(np.mean(offsets)) * 1000 < 8 and 12 < np.std(offsets) * 1000 < 28    # about the aligned phones


def test_timing_given_phones_whose_pauses_were_given_back_keeps_every_word_whole():
    paused, _ = ch.align(_speech(), ch.Channel(aligner_error=25.0, short_pauses=0.5), np.random.default_rng(2))
    folded = without_short_pauses(paused, 0.1)
    assert len(folded) < len(paused)
    drawn = ch.timing_given(folded, ch.Channel(aligner_error=25.0), np.random.default_rng(0))
    assert [w.label for w in drawn.words] == [w.label for w in paused.words]
    edges = set(drawn.starts) | {drawn.end}
    assert all(w.start in edges and w.end in edges for w in drawn.words)
    inside = [any(w.start <= p.start and p.end <= w.end for w in drawn.words) for p in drawn.phones]
    assert all(inside[k] for k, p in enumerate(drawn.phones) if p.label != SIL)


# -- the corpus with the channel ----------------------------------------------------------------

def test_channel_corpus_keeps_the_truth_and_adds_the_measured_files(measured):
    clean, noisy = measured / "clean", measured / "measured"
    manifest = json.loads((noisy / "manifest.json").read_text())
    assert manifest["channel"] == dataclasses.asdict(ch.REALISTIC)
    assert manifest["measured"] == {"curves": ".measured.csv", "textgrid": ".aligned.TextGrid",
                                    "capture": ".tracked.c3d"}
    assert "channel" not in json.loads((clean / "manifest.json").read_text())
    for entry in manifest["takes"]:
        i = entry["id"]
        for suffix in (".truth.csv", ".TextGrid", ".c3d", ".actor.csv"):   # the truth is untouched
            assert (clean / "takes" / f"{i}{suffix}").read_bytes() == (noisy / "takes" / f"{i}{suffix}").read_bytes()
        truth = crossmap.load(noisy / "takes" / f"{i}.truth.csv")
        measured_curves = crossmap.load(noisy / "takes" / f"{i}.measured.csv")
        tracked = crossmap.load(noisy / "takes" / f"{i}.tracked.c3d")
        assert measured_curves.controls == truth.controls and measured_curves.n_frames == truth.n_frames
        rmse = np.sqrt(np.mean((measured_curves.values - truth.values) ** 2))
        assert 0.005 < rmse < 0.2 and rmse == pytest.approx(entry["measured_rmse"], abs=1e-6)
        lost = np.isnan(tracked.points).all(axis=(1, 2))
        assert ch.runs(lost) == entry["lost_frames"]
        aligned = read_textgrid(noisy / "takes" / f"{i}.aligned.TextGrid")
        assert abs(aligned.end - truth.times[-1]) < 2 / 20
    assert manifest["measured_rmse"]["train"] > 0 and manifest["measure_warnings"]


def test_dam_reads_and_scores_the_measured_corpus(measured, capsys):
    corpus = read_corpus(measured / "measured", curves=".measured.csv", textgrid=".aligned.TextGrid")
    (aligned, curves), = corpus.pairs("test")
    assert aligned.labels != read_corpus(measured / "measured").pairs("test")[0][0].labels or \
        not np.allclose(aligned.starts, read_corpus(measured / "measured").pairs("test")[0][0].starts)
    with pytest.raises(crossmap.errors.FormatError, match=r"take000\.nope\.TextGrid"):
        read_corpus(measured / "measured", textgrid=".nope.TextGrid")
    args = ["compare", str(measured / "measured"), "--methods", "mmm", "--quiet", "--json",
            "--curves", ".measured.csv", "--textgrid", ".aligned.TextGrid"]
    assert dam_main(args) == 0
    against_measured = json.loads(capsys.readouterr().out)["methods"]["mmm"]["mean"]["nrmse"]
    assert dam_main(args + ["--truth", ".truth.csv"]) == 0
    against_truth = json.loads(capsys.readouterr().out)["methods"]["mmm"]["mean"]["nrmse"]
    assert against_truth != against_measured
    model = measured / "pm.npz"
    assert dam_main(["train", str(measured / "measured"), "--method", "phone-mean", "--out", str(model), "--quiet",
                     "--curves", ".measured.csv", "--textgrid", ".aligned.TextGrid"]) == 0
    capsys.readouterr()
    scores = {}
    for extra in ([], ["--truth", ".truth.csv"]):
        assert dam_main(["eval", str(model), str(measured / "measured"), "--json", "--curves", ".measured.csv",
                         "--textgrid", ".aligned.TextGrid"] + extra) == 0
        scores[bool(extra)] = json.loads(capsys.readouterr().out)["mean"]["nrmse"]
    assert scores[True] != scores[False]


def test_compare_needs_a_truth_per_test_take(measured):
    from dam.evaluate.compare import compare

    pairs = read_corpus(measured / "clean").pairs("train")
    with pytest.raises(DamError, match="truth has 1 takes but test has 2"):
        compare(pairs[:1], pairs[1:3], methods=["phone_mean"], truth=pairs[:1])


def test_key_face_measure_uses_no_truth(rigs, tmp_path):
    write_corpus(tmp_path / "kf", n_takes=2, seed=1, character=rigs[0], actor=rigs[1], character_name="moss",
                 actor_name="actor", fps=20.0, channel=ch.Channel(tracker_noise=0.5, measure="key-face"))
    manifest = json.loads((tmp_path / "kf" / "manifest.json").read_text())
    assert manifest["channel"]["measure"] == "key-face" and not manifest["test"]
    for entry in manifest["takes"]:
        assert (tmp_path / "kf" / "takes" / f"{entry['id']}.measured.csv").is_file()
        assert 0.01 < entry["measured_rmse"] < 0.4 and entry["lost_frames"] == []


# -- context styles -----------------------------------------------------------------------------

def test_context_styles_keep_the_random_mix_but_follow_the_prosody():
    lexicon, rng = Lexicon(), np.random.default_rng(11)
    drawn, stressed, unstressed = Counter(), Counter(), Counter()
    for sentence in load_sentences():
        alignment = time_phones(sentence, lexicon, rng)
        styles = context_styles(sentence, alignment, lexicon, rng)
        scores = prominence(sentence, lexicon)
        for p, s, score in zip(alignment.labels, styles, scores):
            assert (s == "") == (p not in STYLES)
            if p in VOWELS:
                drawn[s] += 1
                (stressed if score.score >= 1 else unstressed)[s] += 1
    n = sum(drawn.values())
    for style in STYLES["AA"]:
        assert drawn[style.name] / n == pytest.approx(style.p, abs=0.06), (style.name, drawn)
    reduced = lambda c: c["reduced"] / sum(c.values())  # noqa: E731
    assert reduced(unstressed) > 2 * reduced(stressed)
    with pytest.raises(DamError, match="not those of the sentence"):
        context_styles("The cat sat.", time_phones("A dog ran.", lexicon, rng), lexicon, rng)


def test_context_styles_are_used_for_the_takes(rigs):
    (take, _), = generate_takes(1, 3, *rigs, styles="context")
    (again, _), = generate_takes(1, 3, *rigs, styles="context")
    assert take.styles == again.styles
    text = prominence(take.sentence, Lexicon())
    vowels = [(s, p.score) for s, p in zip(take.styles, text) if p.phone in VOWELS]
    assert {s for s, _ in vowels} <= {"emphatic", "plain", "reduced"}
