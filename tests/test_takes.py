"""The virtual actor: determinism, coverage, closure, multimodality, capture realism, files."""

import json
from collections import Counter

import numpy as np
import pytest
from sklearn.cluster import KMeans
from sklearn.metrics import adjusted_rand_score

import crossmap
from crossmap.characters import load_character
from dam.phones.alignment import read_textgrid
from dam.actor.articulation import STYLES
from dam.cli import main as dam_main
from dam.actor.takes import generate_takes, load_sentences, phone_occurrences, time_phones
from dam.errors import LexiconError
from dam.phones.arpabet import ARPABET, BILABIALS
from dam.phones.lexicon import Lexicon


@pytest.fixture(scope="module")
def rigs():
    return load_character("tilly"), load_character("actor")


@pytest.fixture(scope="module")
def default_corpus(rigs):
    """The default corpus (100 takes, seed 0) in memory."""
    return list(generate_takes(100, 0, *rigs))


def test_sentences_are_many_and_all_pronounceable():
    sentences = load_sentences()
    assert len(sentences) >= 120 and len(set(sentences)) == len(sentences)
    lex, rng = Lexicon(), np.random.default_rng(0)
    for s in sentences:
        time_phones(s, lex, rng)


def test_unknown_word_is_named(rigs):
    with pytest.raises(LexiconError, match="zorblax"):
        time_phones("The zorblax sang.", Lexicon(), np.random.default_rng(0))


def test_generation_is_deterministic(rigs):
    a = [t for t, _ in generate_takes(3, 7, *rigs)]
    b = [t for t, _ in generate_takes(3, 7, *rigs)]
    c = [t for t, _ in generate_takes(3, 8, *rigs)]
    for x, y in zip(a, b):
        assert x.sentence == y.sentence and x.styles == y.styles
        np.testing.assert_array_equal(x.truth.values, y.truth.values)
        np.testing.assert_array_equal(x.capture.points, y.capture.points)
    assert any(x.sentence != z.sentence or x.truth.n_frames != z.truth.n_frames for x, z in zip(a, c))


def test_default_split_duration_and_phone_coverage(default_corpus):
    train = [t for t, s in default_corpus if s == "train"]
    assert len(train) == 80 and len(default_corpus) == 100
    minutes = sum(t.alignment.end for t in train) / 60
    assert 8.0 <= minutes <= 12.0
    counts = Counter(p for t in train for p in t.alignment.labels)
    rare = {p: counts[p] for p in ARPABET if counts[p] < 10}
    assert not rare, f"phones with fewer than 10 training occurrences: {rare}"


def test_every_bilabial_closes_the_lips(default_corpus, rigs):
    character = rigs[0]
    apertures = [character.lip_aperture(t.truth.values) for t, _ in default_corpus]
    top = max(a.max() for a in apertures)
    n = 0
    for (take, _), ap in zip(default_corpus, apertures):
        times = take.truth.times
        for p in take.alignment.phones:
            if p.label in BILABIALS:
                inside = (times >= p.start) & (times < p.end)
                assert inside.any()
                assert ap[inside].min() < 0.05 * top, (take.id, p.label, p.start)
                n += 1
    assert n > 300


def test_phones_have_real_modes(default_corpus):
    """Per-occurrence curves cluster by the style they were drawn with (ground-truth modes)."""
    takes = [t for t, _ in default_corpus]
    clear = []
    for phone in sorted(STYLES):
        features, styles = phone_occurrences(takes, phone)
        k = len(set(styles))
        labels = KMeans(k, n_init=10, random_state=0).fit_predict(features)
        if adjusted_rand_score(styles, labels) >= 0.8:
            clear.append(phone)
    assert len(clear) >= 5, clear


def test_capture_has_rigid_head_noise_and_gaps(default_corpus, rigs):
    take = default_corpus[0][0]
    cap = take.capture
    assert cap.units == "mm" and cap.labels == rigs[1].sites.labels
    gaps = np.isnan(cap.points[..., 0])
    assert 0 < gaps.mean() < 0.05
    rigid = [cap.index(s) for s in ("Forehead_C", "Temple_L", "Temple_R", "NoseBridge")]
    P = cap.points[:, rigid]
    ok = ~np.isnan(P[..., 0]).any(axis=1)
    d = np.linalg.norm(P[ok, :, None] - P[ok, None, :], axis=-1)
    spread = d.std(axis=0)[np.triu_indices(4, 1)]
    assert (spread < 0.6).all() and (spread > 0.1).all()  # rigid up to ~0.2 mm noise per marker
    head_travel = np.ptp(np.nanmean(P, axis=1), axis=0)
    assert (head_travel > 1.0).any()  # the head moves by a few mm


def test_label_swap_fault(rigs):
    take = next(iter(generate_takes(1, 0, *rigs, label_swaps=1.0)))[0]
    clean = next(iter(generate_takes(1, 0, *rigs)))[0]
    np.testing.assert_array_equal(take.truth.values, clean.truth.values)
    assert not np.array_equal(take.capture.points, clean.capture.points, equal_nan=True)


def test_corpus_cli_writes_every_file(tmp_path, capsys):
    out = tmp_path / "corpus"
    assert dam_main(["corpus", "--out", str(out), "--takes", "4", "--seed", "2", "--character", "moss",
                     "--quiet", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["takes"] == 4 and summary["train"] == 3
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["character"] == "moss" and manifest["actor"] == "actor" and manifest["seed"] == 2
    assert manifest["fps"] == 60 and len(manifest["marker_set"]) == 40 and manifest["generator_version"] >= 1
    moss = load_character("moss")
    for entry in manifest["takes"]:
        base = out / "takes" / entry["id"]
        cap = crossmap.load(base.with_suffix(".c3d"))
        truth = crossmap.load(out / "takes" / f"{entry['id']}.truth.csv")
        actor = crossmap.load(out / "takes" / f"{entry['id']}.actor.csv")
        alignment = read_textgrid(base.with_suffix(".TextGrid"))
        assert truth.controls == moss.controls and actor.n_frames == truth.n_frames == cap.n_frames
        assert abs(alignment.end - cap.duration) < 2 / 60
        assert base.with_suffix(".txt").read_text().strip() == entry["sentence"]
        assert len(entry["styles"]) == len(alignment)
    keys = json.loads((out / "keys.json").read_text())
    kcap = crossmap.load(out / "keys.c3d")
    assert list(keys["controls"]) == list(moss.controls)
    assert kcap.n_frames == keys["controls"][moss.controls[-1]][1] + 1
    # the actor's key frame for jawOpen opens the lips; the neutral frame does not
    ulip, llip = kcap.index("ULip_C"), kcap.index("LLip_C")
    gap = lambda f: np.linalg.norm(kcap.points[f, ulip] - kcap.points[f, llip])  # noqa: E731
    assert gap(keys["frames"]["jawOpen"]) > gap(keys["frames"]["neutral"]) + 10.0  # mm


def test_corpus_cli_bad_input(tmp_path, capsys):
    assert dam_main(["corpus", "--out", str(tmp_path / "c"), "--takes", "0", "--quiet"]) == 2
    assert "takes must be between 1" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()
    for bad, message in ((["--fps", "0"], "fps must be a positive number"), (["--fps", "nan"], "fps must be"),
                         (["--label-swaps", "2"], "probability in [0, 1]"), (["--seed", "-1"], "seed must be")):
        assert dam_main(["corpus", "--out", str(tmp_path / "c"), "--quiet"] + bad) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "thesis.txt").write_text("precious")
    assert dam_main(["corpus", "--out", str(tmp_path / "docs"), "--takes", "1", "--quiet"]) == 2
    assert "has no manifest.json; refusing to replace it" in capsys.readouterr().err
    assert (tmp_path / "docs" / "thesis.txt").read_text() == "precious"
