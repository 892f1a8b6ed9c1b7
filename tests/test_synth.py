"""Synthesis: bad input, unseen phones, frame rates, clipping, and the dense reference."""

import warnings

import numpy as np
import pytest

from crossmap.core.curves import Curves
from dam.model.dense import concatenate_dense
from dam.phones.alignment import Alignment
from dam.checks import UnseenPhoneWarning
from dam.errors import DamError
from dam.model.fitted import DamModel
from dam.synthesis.synth import choose_modes, synthesize
from dam.synthesis.request import phone_indices

from fixtures import grid_rig, random_alignment, random_model


# --- bad input -------------------------------------------------------------------------------

def test_bad_alignment_fps_modes_and_rig():
    rng = np.random.default_rng(0)
    m = random_model(rng)
    a = random_alignment(["SIL", "AA", "B", "SIL"], rng)
    with pytest.raises(DamError, match="overlap"):
        synthesize(m, [(0.0, 0.5, "AA"), (0.4, 1.0, "B")])
    with pytest.raises(DamError, match="fps must be a positive number"):
        synthesize(m, a, fps=0)
    with pytest.raises(DamError, match="modes must give each of the 4 phones"):
        synthesize(m, a, modes=[0, 0, 0])
    with pytest.raises(DamError, match="not in the rig: c0, c1, c2"):
        synthesize(m, a, rig=grid_rig(3))
    with pytest.raises(DamError, match="ranges lacks controls: c2"):
        synthesize(m, a, ranges={"c0": (0, 1), "c1": (0, 1)})


def test_unseen_phones_back_off_to_their_viseme_class_then_sil():
    rng = np.random.default_rng(1)
    m = random_model(rng)
    a = random_alignment(["SIL", "P", "AA", "OW", "SIL"], rng)    # P is bilabial like B; OW has no class-mate
    with pytest.warns(UnseenPhoneWarning, match="OW -> SIL, P -> B"):
        out = synthesize(m, a)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ref = synthesize(m, Alignment([(p.start, p.end, {"P": "B", "OW": "SIL"}.get(p.label, p.label))
                                       for p in a.phones]))
    np.testing.assert_array_equal(out.values, ref.values)
    no_sil = random_model(rng, phones=("AA", "B"))
    with pytest.raises(DamError, match="phone OW was never seen in training"):
        synthesize(no_sil, random_alignment(["AA", "OW"], rng))
    idx, unseen = phone_indices(m.phones, m.counts, ["T", "D"])
    assert unseen == {"D": "S" if m.counts[4] > m.counts[5] else "T"}   # the most frequent alveolar


# --- synthesis -------------------------------------------------------------------------------

def test_synthesis_equals_the_dense_reference_and_spans_the_alignment():
    rng = np.random.default_rng(2)
    m = random_model(rng, cutoff=1e-6)          # truncation at 1e-6 changes weights by less than atol
    labels = ["SIL"] + list(rng.choice(m.phones[1:], 40)) + ["SIL"]
    a = random_alignment(labels, rng)
    out = synthesize(m, a, fps=50)
    assert isinstance(out, Curves) and out.controls == m.controls and out.fps == 50 and out.start == 0
    assert out.n_frames == int(np.floor(a.end * 50)) + 1
    idx = np.array([m.phones.index(p) for p in labels])
    dense = concatenate_dense(out.times, a.starts, a.durations, m.sigma[idx], m.coef[m.unit_offset[idx]],
                                 clamp=m.settings["clamp"], exponent=m.settings["exponent"],
                                 timebase=m.settings["timebase"])
    np.testing.assert_allclose(out.values, dense, atol=1e-4)


def test_any_frame_rate_samples_the_same_function():
    rng = np.random.default_rng(3)
    m = random_model(rng)
    a = random_alignment(["SIL", "AA", "B", "IY", "S", "SIL"], rng)
    c30, c120 = synthesize(m, a, fps=30), synthesize(m, a, fps=120)
    np.testing.assert_allclose(c30.values, c120.values[::4][:c30.n_frames], atol=1e-12)


def test_clipping_to_rig_or_ranges():
    rng = np.random.default_rng(4)
    m = random_model(rng, K=3)
    rig = grid_rig(4)
    m = DamModel(controls=rig.controls[:3], phones=m.phones, n_modes=m.n_modes, coef=m.coef * 5, sigma=m.sigma,
                 context_cost=m.context_cost, counts=m.counts, fps=60.0,
                 settings={**m.settings, "closure": False})         # no lip contact on the rig: clipping only
    a = random_alignment(["SIL", "AA", "B", "IY", "SIL"], rng)
    free = synthesize(m, a)
    assert free.values.min() < 0 and free.values.max() > 1          # no clipping unless asked
    clipped = synthesize(m, a, rig=rig)
    np.testing.assert_allclose(clipped.values, np.clip(free.values, 0, 1))
    narrow = synthesize(m, a, ranges={n: (-0.5, 0.25) for n in m.controls})
    assert narrow.values.min() >= -0.5 and narrow.values.max() <= 0.25


def test_modes_come_from_the_search_unless_given():
    rng = np.random.default_rng(5)
    m = random_model(rng, n_modes=[1, 3, 2, 1, 2, 1])
    a = random_alignment(["SIL", "AA", "B", "AA", "S", "T", "SIL"], rng)
    searched = synthesize(m, a)
    idx, _ = phone_indices(m.phones, m.counts, a.labels)
    chosen = choose_modes(m, idx, a.labels, a.durations)
    assert chosen.any()                     # the search picks other modes than the first ...
    np.testing.assert_allclose(searched.values, synthesize(m, a, modes=chosen).values)
    assert not np.allclose(searched.values, synthesize(m, a, modes=[0] * 7).values)   # ... and they matter
    with pytest.raises(DamError, match="one of its modes"):
        synthesize(m, a, modes=[0, 3, 0, 0, 0, 0, 0])


def test_a_dam_gives_short_pauses_to_their_neighbours_in_training_and_synthesis():
    """``short_pause``: a pause between words shorter than it is no pause of the mouth, for the
    trained model as for synthesis; 0 keeps every pause a phone (as files before it)."""
    from dam import DAM
    from dam.phones.alignment import without_short_pauses

    from fixtures import known_dam

    curves, aligns, *_ = known_dam(np.random.default_rng(3), n_takes=4)
    # a short pause between two speech phones of each take (its neighbours' time split)
    split = [Alignment([(p.start, p.end, p.label) for p in a.phones[:3]]
                       + [(a.phones[3].start, a.phones[3].start + 0.04, "SIL"), (a.phones[3].start + 0.04,
                                                                                 a.phones[3].end, a.phones[3].label)]
                       + [(p.start, p.end, p.label) for p in a.phones[4:]]) for a in aligns]
    kw = dict(max_iter=3, shrink_level=0.0, shrink_shape=0.0, sigma_prior=0.0, timebase=0.5)
    folded = DAM(**kw).fit(split, curves)
    np.testing.assert_allclose(folded.model_.coef, DAM(**kw).fit([without_short_pauses(a, 0.1) for a in split],
                                                                 curves).model_.coef)
    np.testing.assert_allclose(synthesize(folded.model_, split[0]).values,
                               synthesize(folded.model_, without_short_pauses(split[0], 0.1)).values)
    kept = DAM(short_pause=0.0, **kw).fit(split, curves)
    assert not np.allclose(kept.model_.coef, folded.model_.coef)
    with pytest.raises(DamError, match="short_pause"):
        DAM(short_pause=-1).fit(split, curves)


def test_a_boundary_error_re_estimates_the_phones_synthesized_from(tmp_path):
    """With ``boundary_error`` the phones are re-estimated under the training phones' durations
    (dam.phones.boundaries) before synthesis, the same as synthesizing the re-estimated phones; the
    model file keeps the priors, and one without them synthesizes the phones as given."""
    from dam.model.dam import DAM
    from dam.model.file import load_model, save_model
    from dam.phones.alignment import without_short_pauses
    from dam.phones.boundaries import reestimated_times
    from dam.synthesis.synth import synthesis_phones

    from fixtures import known_dam

    curves, aligns, *_ = known_dam(np.random.default_rng(5), n_takes=4)
    kw = dict(max_iter=3, shrink_level=0.0, shrink_shape=0.0, sigma_prior=0.0, timebase=0.5)
    given = DAM(boundary_error=0.0, **kw).fit(aligns, curves)
    moved = DAM(boundary_error=0.03, **kw).fit(aligns, curves)
    np.testing.assert_array_equal(given.model_.coef, moved.model_.coef)          # synthesis only
    assert DAM(**kw).fit(aligns, curves).model_.settings["boundary_error"] == 0.0  # no refits: as given
    m = moved.model_
    a = without_short_pauses(aligns[0], m.settings["short_pause"])
    at, _ = phone_indices(m.phones, m.counts, a.labels)
    starts, durations = reestimated_times(a.starts, a.durations, *(d[at] for d in m.durations), 0.03)
    moved_phones = Alignment(list(zip(starts, starts + durations, a.labels)))
    expect = synthesize(given.model_, moved_phones).values
    # what the pictures draw: the same phones, the words kept
    drawn = synthesis_phones(m, aligns[0])
    np.testing.assert_allclose(drawn.starts, starts)
    np.testing.assert_allclose(drawn.durations, durations)
    assert drawn.words == a.words
    np.testing.assert_array_equal(synthesize(m, aligns[0]).values, expect)
    assert not np.allclose(expect, synthesize(given.model_, aligns[0]).values)
    save_model(moved, tmp_path / "m.npz")
    back = load_model(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.predict(aligns[0]).values, moved.predict(aligns[0]).values)
    with np.load(tmp_path / "m.npz", allow_pickle=False) as z:             # a file from before the priors
        arrays = {k: z[k] for k in z.files if not k.startswith("duration_")}
    np.savez(tmp_path / "old.npz", **arrays)
    old = load_model(tmp_path / "old.npz")
    assert old.model_.durations is None
    np.testing.assert_array_equal(old.predict(aligns[0]).values, given.predict(aligns[0]).values)
