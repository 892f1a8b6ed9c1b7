"""dam.model.closure: bilabial closure keys learned from the curves, and synthesis that reaches them."""

import copy

import numpy as np
import pytest

from crossmap.core.curves import Curves

from dam.errors import DamError
from dam.model.closure import (OPEN_SHARE, SEAL_SPARE, close_lips, closure_keys, lip_seal, seal_directions, seal_lips,
                               sealed_phones)
from dam.model.stack import stack_takes
from dam.phones.alignment import Alignment, without_short_pauses

from fixtures import LIVE_LABELS, lip_model, random_alignment

FPS = 30.0
LABELS = ["SIL", "AA", "M", "IY", "B", "AA", "P", "IY", "SIL"]


def _timeline(rng):
    """A take's phone boundaries ``edges`` (LABELS, 70-140 ms each) and its frame times ``t``."""
    edges = np.r_[0.0, np.cumsum(rng.uniform(0.07, 0.14, len(LABELS)))]
    return edges, np.arange(int(edges[-1] * FPS)) / FPS


def _takes(rng, n_takes, shift=0.0):
    """Curves whose control 0 is 1 exactly during the true bilabials (lips shut) and control 1 a
    vowel's opening; the alignments returned have every inner boundary of a take moved by
    ``shift`` one way or the other (an audio-visual offset) plus jitter, as an aligner's (the
    truth's are returned too)."""
    truths, shifted, curves = [], [], []
    for _ in range(n_takes):
        edges, t = _timeline(rng)
        X = np.zeros((len(t), 2))
        for (s, e, p) in zip(edges[:-1], edges[1:], LABELS):
            inside = (t >= s) & (t < e)
            X[inside, 0] = p in ("M", "B", "P")
            X[inside, 1] = 0.8 if p in ("AA", "IY") else 0.0
        curves.append(Curves(X, ("mouthClose", "jawOpen"), FPS))
        truths.append(Alignment(list(zip(edges[:-1], edges[1:], LABELS))))
        moved = edges.copy()
        moved[1:-1] += rng.choice([-shift, shift]) + rng.uniform(-0.01, 0.01, len(edges) - 2)
        moved[-1] = len(t) / FPS
        shifted.append(Alignment(list(zip(moved[:-1], moved[1:], LABELS))))
    return truths, shifted, curves


def _shut(truths, curves, label):
    """Seconds the lips are shut in each true occurrence of ``label`` (its frames, 1/FPS each)."""
    return [np.count_nonzero((c.times >= q.start) & (c.times < q.end)) / FPS
            for a, c in zip(truths, curves) for q in a.phones if q.label == label]


def test_bad_closure_settings_and_arrays_are_refused():
    from dam.model.dam import DAM

    truths, _, curves = _takes(np.random.default_rng(0), 2)
    for bad in (0.5, "lips"):
        with pytest.raises(DamError, match="closure"):
            DAM(closure=bad).fit(truths, curves)
    m = lip_model()
    P, K = len(m.phones), len(m.controls)
    key, axis, zero = np.full((P, K), np.nan), np.zeros((P, K)), np.zeros(P)
    for closure, what in [((key, axis), "closure must be"),
                          ((key[:, :2], axis, zero), "closure_key must have shape"),
                          ((key, axis, -np.ones(P)), "closure_hold >= 0")]:
        with pytest.raises(DamError, match=what):
            lip_model(arrays={"closure": closure})
    half, leaning = key.copy(), axis.copy()
    half[0, 0], leaning[0, 1] = 1.0, 0.5          # control 1 not held, yet scored
    with pytest.raises(DamError, match="0 where the key is NaN"):
        lip_model(arrays={"closure": (half, leaning, zero)})
    half[0, 1] = np.inf
    with pytest.raises(DamError, match="closure_key must be finite or NaN"):
        lip_model(arrays={"closure": (half, axis, zero)})


def test_bad_seal_arrays_are_refused():
    K = len(lip_model().controls)
    centre, Q = np.zeros(K), np.zeros((K, K))
    Q[0, 0] = 1.0
    for seal, what in [((centre,), "seal must be"),
                       ((centre[:2], Q), "seal_centre must have shape"),
                       ((centre, Q[:2]), "seal_projector must have shape"),
                       ((centre, 2 * Q), "a projector"),
                       ((np.full(K, np.nan), Q), "must be finite")]:
        with pytest.raises(DamError, match=what):
            lip_model(arrays={"seal": seal})


def test_keys_find_the_closure_where_the_aligner_missed_it():
    truths, shifted, curves = _takes(np.random.default_rng(1), 6, shift=0.035)
    stack = stack_takes(shifted, curves)
    key, axis, hold = closure_keys(stack)
    for label in ("M", "B", "P"):
        p = stack.phones.index(label)
        # 35 ms off, a bilabial's own frames are partly open; the searched window finds them shut
        np.testing.assert_allclose(key[p], [1.0, 0.0], atol=1e-12)
        mean = np.nanmean(stack.values, axis=0)
        assert axis[p] @ (mean - key[p]) == pytest.approx(-1.0)      # the score: -1 at the mean frame
        durations = [q.duration for a in shifted for q in a.phones if q.label == label]
        assert hold[p] == pytest.approx(max(np.median(durations), np.median(_shut(truths, curves, label))))
    for label in ("SIL", "AA", "IY"):
        p = stack.phones.index(label)
        assert np.isnan(key[p]).all() and not axis[p].any() and hold[p] == 0
    stack.values[:, 0] = np.nan                      # a gap in every frame: nothing to learn from
    assert closure_keys(stack) is None


def test_a_key_holds_the_controls_the_closure_pins_and_leaves_those_that_follow_the_context():
    """A third control, spreading, takes in each bilabial the next phone's (it anticipates the
    vowel after, as in Keating's windows): its closures are as spread out as its frames, so the
    key leaves it to the animemes; the lips and the jaw (shut, 0) are held, and synthesis changes
    only them."""
    rng = np.random.default_rng(3)
    truths, shifted, curves = _takes(rng, 8, shift=0.035)
    spread = []
    for a, c in zip(truths, curves):
        level = rng.uniform(0.0, 1.0, len(a.phones))
        level[:-1] = np.where(np.isin(LABELS[:-1], ["M", "B", "P"]), level[1:], level[:-1])
        smile = level[np.searchsorted([q.end for q in a.phones], c.times, side="right").clip(0, len(level) - 1)]
        spread.append(Curves(np.column_stack([c.values, smile]), (*c.controls, "mouthSmile_L"), FPS))
    stack = stack_takes(shifted, spread)
    key, axis, hold = closure_keys(stack)
    for label in ("M", "B", "P"):
        p = stack.phones.index(label)
        np.testing.assert_allclose(key[p, :2], [1.0, 0.0], atol=1e-12)
        assert np.isnan(key[p, 2]) and axis[p, 2] == 0 and axis[p, 0] > 0
        mean = np.nanmean(stack.values, axis=0)
        assert axis[p, :2] @ (mean - key[p])[:2] == pytest.approx(-1.0)
    times = np.arange(30) / FPS
    open_ = np.tile([0.0, 0.5, 0.7], (30, 1))
    p = stack.phones.index("B")
    out = close_lips(open_.copy(), times, np.array([0.3]), np.array([0.06]), np.array([p]), key, axis, hold)
    held = (out != open_).any(axis=1)
    assert held.any() and (out[held, :2] == key[p, :2]).all() and (out[:, 2] == 0.7).all()


def test_the_hold_is_how_long_the_lips_stay_shut_not_how_long_the_aligner_made_the_phone():
    """An aligner that gives bilabials 30 ms (pocketsphinx's shortest phone): the hold is the
    closures' own width in the curves, not the 30 ms that would reach a frame at most."""
    truths, _, curves = _takes(np.random.default_rng(2), 8)
    short = []
    for a in truths:
        phones = [(q.start, q.end, q.label) for q in a.phones]
        for k, (s, e, label) in enumerate(phones):
            if label in ("M", "B", "P"):      # 30 ms about the middle, the neighbours take the rest
                mid = 0.5 * (s + e)
                phones[k - 1] = (phones[k - 1][0], mid - 0.015, phones[k - 1][2])
                phones[k + 1] = (mid + 0.015, phones[k + 1][1], phones[k + 1][2])
                phones[k] = (mid - 0.015, mid + 0.015, label)
        short.append(Alignment(phones))
    stack = stack_takes(short, curves)
    key, axis, hold = closure_keys(stack)
    labels = stack.phones
    for label in ("M", "B", "P"):
        assert hold[labels.index(label)] == pytest.approx(np.median(_shut(truths, curves, label)))
        assert hold[labels.index(label)] > 0.06


def test_a_key_leaves_out_the_occurrences_an_aligner_put_on_an_open_mouth():
    """Where no closed frame is there to find (two of eight B occurrences: their lips never meet
    within the search), the pick is an open frame; the key is the mean of the more closed ones
    (OPEN_SHARE left out), so it is shut where most of them are, not pulled open."""
    truths, shifted, curves = _takes(np.random.default_rng(2), 8, shift=0.035)
    for c, a in zip(curves[:2], truths[:2]):
        b = next(q for q in a.phones if q.label == "B")
        c.values[(c.times >= b.start) & (c.times < b.end), 0] = 0.0
    stack = stack_takes(shifted, curves)
    b = stack.phones.index("B")
    assert OPEN_SHARE >= 2 / 8
    assert closure_keys(stack)[0][b][0] == pytest.approx(1.0)       # the mean of all would be 0.75


def test_close_lips_takes_the_key_where_no_frame_closes_and_leaves_closed_lips_alone():
    times = np.arange(30) / FPS
    key, axis, hold = np.array([[1.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([0.1])
    idx, s, d = np.array([0]), np.array([0.3]), np.array([0.06])
    open_ = np.tile([0.0, 0.5], (30, 1))                       # score -1: the mean mouth

    def close(values, hold=hold, s=s, d=d):
        return close_lips(values.copy(), times, s, d, idx, key, axis, hold)

    out = close(open_)
    window = (times >= 0.33 - 0.05 - 1e-9) & (times <= 0.33 + 0.05 + 1e-9)   # max(d, hold) / 2 each side
    np.testing.assert_allclose(out[window], key[0].repeat(window.sum()).reshape(2, -1).T)
    np.testing.assert_array_equal(out[~window], open_[~window])
    shut = open_.copy()
    shut[10, 0] = 1.0                                          # one frame as closed as the key
    np.testing.assert_array_equal(close(shut), shut)
    shut[10, 0] = 0.99
    np.testing.assert_allclose(close(shut)[window], out[window])
    # a phone between two frames, with no hold: the nearer frame closes
    short = close(open_, hold=np.array([0.0]), s=np.array([0.341]), d=np.array([0.004]))
    assert np.flatnonzero((short != open_).any(axis=1)).tolist() == [10]


def test_a_dam_trained_on_late_phones_still_closes_every_bilabial(tmp_path):
    from dam.model.dam import DAM
    from dam.model.file import load_model, save_model

    rng = np.random.default_rng(2)
    train_truths, shifted, curves = _takes(rng, 10, shift=0.04)
    truths, test_shifted, _ = _takes(rng, 4, shift=0.04)
    fast = dict(shrink_level=0.1, shrink_shape=0.1, sigma_prior=1.0, timebase=0.5, max_iter=10)
    plain = DAM(closure=False, **fast).fit(shifted, curves)
    closing = DAM(**fast).fit(shifted, curves)
    assert plain.model_.closure is None and closing.model_.closure is not None

    def shut(est):
        """Fraction of the test bilabials in whose true interval mouthClose reaches 0.9."""
        hits = []
        for truth, aligned in zip(truths, test_shifted):
            pred = est.predict(aligned, FPS)
            for p in truth.phones:
                if p.label in ("M", "B", "P"):
                    inside = (pred.times >= p.start) & (pred.times < p.end)
                    hits.append(pred.values[inside, 0].max() >= 0.9)
        return np.mean(hits)

    assert shut(plain) < 0.5 and shut(closing) == 1.0
    # trained on the true phones the DAM closes by itself: it learns no key, and nothing is held
    exact = DAM(**fast).fit(train_truths, curves)
    assert exact.model_.closure is None
    save_model(closing, tmp_path / "m.npz")
    loaded = load_model(tmp_path / "m.npz")
    for a, b in zip(loaded.model_.closure, closing.model_.closure):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(loaded.predict(test_shifted[0]).values, closing.predict(test_shifted[0]).values)
    save_model(plain, tmp_path / "plain.npz")      # no closure arrays: synthesized as the paper's DAM
    assert load_model(tmp_path / "plain.npz").model_.closure is None


def _closing_model(seed, **settings):
    """A random lip DAM whose B has a closure key far beyond what its animemes reach (so a window
    that takes it is plain to see)."""
    base = lip_model(seed, **settings)
    P, K = len(base.phones), len(base.controls)
    key, axis, hold = np.full((P, K), np.nan), np.zeros((P, K)), np.zeros(P)
    b = base.phones.index("B")
    key[b], axis[b, 1], hold[b] = 0.0, 1.0, 0.12
    key[b, 1] = 2.0
    return base, lip_model(seed, arrays={"closure": (key, axis, hold)}, **settings), key[b]


def test_streaming_closes_the_lips_as_offline_synthesis_does():
    from dam.synthesis.synth import synthesize

    from test_live_synth import play

    base, m, key = _closing_model(4)
    a = random_alignment(LIVE_LABELS, np.random.default_rng(6))
    idx, values, _ = play(m, a, lookahead=1e9, step=0.013)
    offline = synthesize(m, a).values
    np.testing.assert_allclose(values, offline, rtol=0, atol=1e-12)
    assert np.abs(offline - synthesize(base, a).values).max() > 0.5
    # at a bounded lookahead, with phones expected ahead: every frame with the key lies in a B's
    # hold window, and each window is closed whole or not at all, though it leaves in parts
    t = np.arange(len(offline)) / m.fps
    windows = [(p.start + p.duration / 2 - h, p.start + p.duration / 2 + h)       # as synthesized: short pauses given away
               for p in without_short_pauses(a, m.settings["short_pause"]).phones if p.label == "B"
               for h in [max(p.duration, 0.12) / 2]]
    for upcoming in (0, 3):
        idx, values, _ = play(m, a, lookahead=0.15, step=0.01, upcoming=upcoming)
        keyed = np.all(values == key, axis=1)
        assert keyed.any()
        inside = np.zeros(len(t), bool)
        for lo, hi in windows:
            w = (t >= lo - 1e-9) & (t <= hi + 1e-9)
            inside |= w
            assert keyed[w].all() or not keyed[w].any()
        assert not keyed[~inside].any()


def test_streaming_with_narrow_dominance_and_closure_is_exactly_offline():
    from dam.synthesis.synth import synthesize

    from test_live_synth import play

    _, m, _ = _closing_model(5, timebase=0.0)
    m.sigma[:] = 0.05                                  # frames may leave before the lookahead
    a = random_alignment(LIVE_LABELS, np.random.default_rng(6))
    idx, values, when = play(m, a, lookahead=10.0)
    np.testing.assert_allclose(values, synthesize(m, a).values, atol=1e-12)
    assert (when < a.end).mean() > 0.3


def _jaw_takes(rng, n_takes):
    """Curves in which the lips close over the jaw: in a bilabial mouthClose equals jawOpen, which
    sits anywhere in [0, 0.6] (the vowels around); a vowel opens the jaw with the lips apart
    (mouthClose 0); mouthSmile_L takes a value per take (the speaker's mood), through closures and
    vowels alike. True phones."""
    alignments, curves = [], []
    for _ in range(n_takes):
        edges, t = _timeline(rng)
        X = np.zeros((len(t), 3))
        X[:, 2] = rng.uniform(0.0, 1.0)
        for (s, e, p) in zip(edges[:-1], edges[1:], LABELS):
            inside = (t >= s) & (t < e)
            jaw = rng.uniform(0.0, 0.6) if p in ("M", "B", "P") else rng.uniform(0.3, 0.9) if p != "SIL" else 0.0
            X[inside, :2] = [jaw, jaw if p in ("M", "B", "P") else 0.0]
        curves.append(Curves(X, ("jawOpen", "mouthClose", "mouthSmile_L"), FPS))
        alignments.append(Alignment(list(zip(edges[:-1], edges[1:], LABELS))))
    return alignments, curves


def test_the_seal_is_what_every_closure_holds_and_its_least_change_in_units_of_spread():
    """No control is pinned by these closures (the jaw and the smile vary through them), yet each
    holds mouthClose = jawOpen: the seal is that one combination, a closure stays as it is, and a
    frame with the lips apart moves onto it by the least change in units of each control's spread
    (against Lagrange's solution for the one constraint)."""
    rng = np.random.default_rng(7)
    alignments, curves = _jaw_takes(rng, 10)
    # a mirrored pair, as a rig's left and right: every frame holds their difference, not a seal
    curves = [Curves(np.column_stack([c.values, c.values[:, 2]]), (*c.controls, "mouthSmile_R"), FPS)
              for c in curves]
    stack = stack_takes(alignments, curves)
    centre, Q = lip_seal(stack)
    np.testing.assert_allclose(Q @ Q, Q, atol=1e-12)
    assert np.linalg.matrix_rank(Q, tol=1e-9) == 1
    assert centre[0] == pytest.approx(centre[1])
    closed = np.array([[0.1, 0.1, 0.9, 0.9], [0.55, 0.55, 0.2, 0.2]])
    np.testing.assert_allclose(closed - (closed - centre) @ Q, closed, atol=1e-9)
    x = np.array([0.5, 0.2, 0.3, 0.3])
    sealed = x - (x - centre) @ Q
    spread = np.nanstd(stack.values, axis=0)
    lam = (x[0] - x[1]) / (spread[0] ** 2 + spread[1] ** 2)
    np.testing.assert_allclose(sealed, [x[0] - lam * spread[0] ** 2, x[1] + lam * spread[1] ** 2, x[2], x[3]],
                               atol=1e-9)
    stack.values[:, 0] = np.nan                     # a gap in every frame: nothing to learn from
    assert lip_seal(stack) is None
    # one take holds 3 closures (one per bilabial) in 3 dimensions, two takes d + SEAL_SPARE = 6
    few = [stack_takes(*_jaw_takes(np.random.default_rng(7), n)) for n in (1, 2)]
    assert lip_seal(few[0], min_count=1) is None
    assert np.linalg.matrix_rank(lip_seal(few[1], min_count=1)[1], tol=1e-9) == 1
    # closures that hold nothing: the bilabials' lips drawn as the vowels' are, apart over the jaw
    loose = []
    for a, c in zip(alignments, curves):
        X = c.values.copy()
        for q in a.phones:
            if q.label in ("M", "B", "P"):
                X[(c.times >= q.start) & (c.times < q.end), :2] = [rng.uniform(0.3, 0.9), 0.0]
        loose.append(Curves(X, c.controls, FPS))
    assert lip_seal(stack_takes(alignments, loose)) is None


def test_few_closures_that_hold_nothing_seldom_make_a_seal_and_as_few_that_hold_one_do():
    """Closures drawn from the frames themselves hold nothing: with as few as the seal takes
    (d + SEAL_SPARE in d dimensions) fewer than 1.5% of draws make one; the same number holding
    one combination (to 1% of its spread) finds it."""
    rng = np.random.default_rng(3)
    for d in (2, 6, 14):
        n, chance, found = d + SEAL_SPARE, 0, 0
        for _ in range(800):
            Z = rng.normal(size=(600, d)) * rng.uniform(0.2, 2.0, d)
            picks = Z[rng.choice(600, n, replace=False)]
            chance += seal_directions(Z, picks) is not None
            held = picks.copy()
            held[:, 0] = held[:, 1] * Z[:, 0].std() / Z[:, 1].std() + rng.normal(0, 0.01 * Z[:, 0].std(), n)
            D = seal_directions(Z, held)
            found += D is not None and D.shape[1] == 1
        assert chance / 800 < 0.015, (d, chance)
        assert found / 800 > 0.95, (d, found)
    assert seal_directions(Z, held[: 14 + SEAL_SPARE - 1]) is None     # one closure short of a held one


def test_seal_lips_moves_the_frames_of_the_sealed_bilabials_only():
    centre, Q = np.array([0.3, 0.3, 0.5]), np.zeros((3, 3))
    Q[:2, :2] = [[0.5, -0.5], [-0.5, 0.5]]          # mouthClose = jawOpen, equal spreads
    times = np.arange(30) / FPS
    values = np.tile([0.6, 0.1, 0.4], (30, 1))
    starts, durations = np.array([0.2, 0.5]), np.array([0.1, 0.1])
    out = seal_lips(values.copy(), times, starts, durations, np.array([True, False]), centre, Q)
    inside = (times >= 0.2 - 1e-9) & (times < 0.3 - 1e-9)      # the next phone's first frame stays
    np.testing.assert_allclose(out[inside], np.tile([0.35, 0.35, 0.4], (inside.sum(), 1)))
    np.testing.assert_array_equal(out[~inside], values[~inside])
    # an aligner's 30 ms phone between two frames: the frames within SEAL_MIN of its middle
    out = seal_lips(values.copy(), times, np.array([0.405]), np.array([0.03]), np.array([True]), centre, Q)
    assert np.flatnonzero((out != values).any(axis=1)).tolist() == [12, 13]
    m = lip_model()
    sealed = sealed_phones(m.phones)        # every bilabial, keyed or not
    assert [m.phones[p] for p in np.flatnonzero(sealed)] == sorted({"M", "B", "P"}, key=m.phones.index)


def test_a_dam_seals_its_bilabials_offline_streaming_and_from_its_file(tmp_path):
    from crossmap.describe import describe
    from dam.model.dam import DAM
    from dam.model.file import load_model, save_model
    from dam.synthesis.synth import synthesize

    from test_live_synth import play

    alignments, curves = _jaw_takes(np.random.default_rng(8), 10)
    fast = dict(shrink_level=0.1, shrink_shape=0.1, sigma_prior=1.0, timebase=0.5, max_iter=10)
    est = DAM(**fast).fit(alignments, curves)
    m = est.model_
    bilabials = {"M", "B", "P"}
    keyed = {m.phones[p] for p in np.flatnonzero(np.isfinite(m.closure[0]).any(axis=1))}
    assert m.seal is not None and keyed < bilabials     # true phones: the model closes some by itself, no key
    test, _ = _jaw_takes(np.random.default_rng(9), 1)
    a = test[0]
    sealed = synthesize(m, a).values
    m.seal, seal = None, m.seal
    free = synthesize(m, a).values
    m.seal = seal
    t = np.arange(len(sealed)) / m.fps
    inside = np.zeros(len(t), bool)
    for p in a.phones:
        if p.label in bilabials:
            inside |= (t >= p.start - 1e-9) & (t <= p.end + 1e-9)
    np.testing.assert_array_equal(sealed[~inside], free[~inside])
    np.testing.assert_allclose(sealed[inside, 0], sealed[inside, 1], atol=1e-9)
    assert np.abs(free[inside, 0] - free[inside, 1]).max() > 0.02     # the animemes alone come near
    _, streamed, _ = play(m, a, lookahead=1e9, step=0.013)
    np.testing.assert_allclose(streamed, sealed, rtol=0, atol=1e-12)
    # a key pinning mouthClose alone, the jaw left to the vowels: the seal closes the lips over the jaw
    key, axis, hold = (x.copy() for x in m.closure)
    key[:, 0], axis[:, 0] = np.nan, 0.0
    hold[m.phones.index("P")] = 0.3             # held past the phone: the seal covers the hold
    with_key = copy.copy(m)
    with_key.closure = (key, axis, hold)
    keyed_P, in_P = np.zeros(len(t), bool), np.zeros(len(t), bool)
    for p in a.phones:
        if p.label == "P":
            keyed_P |= np.abs(t - 0.5 * (p.start + p.end)) < 0.15 - 1e-9
            in_P |= (t >= p.start) & (t < p.end)
    assert (keyed_P & ~in_P).any()
    offline = synthesize(with_key, a).values
    closed = offline[keyed_P]
    np.testing.assert_allclose(closed[:, 0], closed[:, 1], atol=1e-9)
    _, streamed, _ = play(with_key, a, lookahead=1e9, step=0.013)      # the hold's seal streamed alike
    np.testing.assert_allclose(streamed, offline, rtol=0, atol=1e-12)
    with_key.seal = None
    pinned = synthesize(with_key, a).values[keyed_P]
    assert np.abs(pinned[:, 0] - pinned[:, 1]).max() > 0.02
    save_model(est, tmp_path / "m.npz")
    loaded = load_model(tmp_path / "m.npz").model_
    for x, y in zip(loaded.seal, m.seal):
        np.testing.assert_array_equal(x, y)
    info = describe(est)["bilabials"]                # what dam info prints
    assert set(info["sealed"]) == bilabials and info["seal_combinations"] == 1
    assert set(info["keyed"]) == keyed and info["neither"] == []
    assert info["applied"].startswith("to bare curves")         # closure True: no folds were refitted
    est.model_.seal = None                          # too few closures for a seal: said, not hidden
    assert set(describe(est)["bilabials"]["neither"]) == bilabials - keyed


def test_streaming_seals_as_offline_synthesis_does_while_frames_leave_early():
    from dam.synthesis.synth import synthesize

    from test_live_synth import play

    K = len(lip_model().controls)
    centre, Q = np.full(K, 0.3), np.zeros((K, K))
    Q[:2, :2] = [[0.5, -0.5], [-0.5, 0.5]]          # mouthClose = jawOpen
    m = lip_model(5, timebase=0.0, arrays={"seal": (centre, Q)})
    m.sigma[:] = 0.05                                 # frames may leave before the lookahead
    a = random_alignment(LIVE_LABELS, np.random.default_rng(6))
    _, values, when = play(m, a, lookahead=10.0)
    offline = synthesize(m, a).values
    np.testing.assert_allclose(values, offline, atol=1e-12)
    assert (when < a.end).mean() > 0.3
    m.seal = None
    assert np.abs(offline - synthesize(m, a).values).max() > 0.05


def test_the_folds_keep_the_closure_where_it_lowers_their_error_and_leave_it_to_a_rig_where_not():
    from dam.model.dam import DAM

    truths, shifted, curves = _takes(np.random.default_rng(2), 12, shift=0.04)
    # true phones: the seal lowers the held-out error; phones 40 ms off: a held key raises it
    for phones, chosen in ((truths, True), (shifted, "rig")):
        m = DAM(max_iter=10).fit(phones, curves).model_
        cv = m.training["refit_cv"]
        [closed] = [k for k in cv if k.endswith(", closure")]
        assert m.settings["closure"] == chosen and (cv[closed] < cv[closed.removesuffix(", closure")]) == (chosen is True)
    assert m.closure is not None        # learned all the same: a rig's contact closes over its keys' hold windows
    # a boundary error given: the closure judged on the phones re-estimated with it, as synthesized
    given = DAM(max_iter=10, boundary_error=0.02).fit(shifted, curves).model_
    cv = given.training["refit_cv"]
    [closed] = [k for k in cv if k.endswith(", closure")]
    assert closed.endswith(", boundary_error 0.02, closure") and closed.removesuffix(", closure") in cv
    assert given.settings["closure"] == (True if cv[closed] < cv[closed.removesuffix(", closure")] else "rig")
    # no folds to refit (one take), or nothing left to choose by them: the closure, unvalidated
    fixed = dict(sigma_prior=1.0, timebase=0.5, max_iter=5)
    assert DAM(max_iter=5).fit(shifted[:1], curves[:1]).model_.settings["closure"] is True
    assert DAM(**fixed).fit(shifted, curves).model_.settings["closure"] is True
    assert DAM(closure=np.True_, **fixed).fit(shifted, curves).model_.settings["closure"] is True


def test_a_rig_brings_the_lips_together_in_place_of_the_keys_and_seal_and_a_closure_for_a_rig_leaves_bare_curves():
    from crossmap.characters import load_character
    from crossmap.core.rig import Rig
    from dam.synthesis.contact import lip_contact, touch_lips
    from dam.synthesis.request import phone_indices
    from dam.synthesis.synth import key_holds, synthesis_phones, synthesize

    from test_live_synth import play

    rig = load_character("tilly")
    base, m, _ = _closing_model(4)
    for_rig = copy.copy(m)
    for_rig.settings = {**m.settings, "closure": "rig"}
    a = random_alignment(LIVE_LABELS, np.random.default_rng(6))
    bare = synthesize(base, a).values
    assert np.abs(synthesize(m, a).values - bare).max() > 0.5          # the key, without a rig
    np.testing.assert_array_equal(synthesize(for_rig, a).values, bare)
    np.testing.assert_allclose(play(for_rig, a, lookahead=1e9, step=0.013)[1], bare, rtol=0, atol=1e-12)
    # on the rig the contact closes the lips over the key's hold window, the key itself not applied
    on_rig = synthesize(m, a, rig=rig).values
    bounds = np.array([rig.ranges[rig.index(c)] for c in m.controls])
    b = synthesis_phones(m, a)
    expected = touch_lips(bare.copy(), np.arange(len(bare)) / m.fps, b.starts, b.durations, sealed_phones(b.labels),
                          lip_contact(rig, m.controls), hold=key_holds(m, phone_indices(m.phones, m.counts, b.labels)[0]),
                          bounds=bounds)
    np.testing.assert_allclose(on_rig, np.clip(expected, *bounds.T), rtol=0, atol=1e-12)
    assert np.abs(on_rig - np.clip(bare, *bounds.T)).max() > 0.1
    np.testing.assert_array_equal(synthesize(for_rig, a, rig=rig).values, on_rig)
    for model in (m, for_rig):
        np.testing.assert_allclose(play(model, a, lookahead=1e9, step=0.013, rig=rig)[1], on_rig, rtol=0, atol=1e-12)
    # a rig without lip regions brings nothing together: there the keys close the lips, for a rig too
    lipless = Rig(rig.V, rig.F, rig.B, rig.controls, ranges=rig.ranges, units=rig.units,
                  regions={k: v for k, v in rig.regions.items() if not k.startswith("lips_")})
    keyed = synthesize(m, a, rig=lipless).values
    np.testing.assert_allclose(keyed, np.clip(synthesize(m, a).values, *bounds.T), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(synthesize(for_rig, a, rig=lipless).values, keyed)
