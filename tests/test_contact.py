"""dam.synthesis.contact: the target rig's lips brought together over every bilabial, for every method."""

import numpy as np
import pytest

from crossmap.core.curves import Curves

from dam.errors import DamError
from dam.phones.alignment import Alignment
from dam.synthesis.contact import CONTACT_DAMPING, lip_contact, touch_lips

from fixtures import LIVE_LABELS, grid_rig, lip_model, random_alignment
from test_closure import FPS, LABELS, _timeline


def _touch(X, contact, bounds=None):
    """``X`` (n, K) touched as frames of one bilabial that spans them all."""
    t = np.arange(len(X)) / FPS
    return touch_lips(X.copy(), t, np.array([0.0]), np.array([t[-1] + 1.0]), np.array([True]), contact,
                      bounds=bounds)


def _gap_map(rig, controls):
    """``J`` (3 pairs, n_controls): the lips' gap vectors as a linear map of the weights, and over all
    the rig's controls."""
    up, lo = rig.region("lips_upper"), rig.region("lips_lower")
    full = np.column_stack([(rig.B[k][up] - rig.B[k][lo]).ravel() for k in range(rig.n_controls)])
    return full[:, [rig.index(c) for c in controls]], full


def _pose(controls, **w):
    x = np.zeros(len(controls))
    for k, v in w.items():
        x[controls.index(k)] = v
    return x


def test_lip_contact_needs_a_rig_whose_controls_move_its_lips_and_a_positive_damping():
    from crossmap.core.rig import Rig
    from crossmap.errors import RigError

    rig = grid_rig(3)
    lipless = Rig(rig.V, rig.F, rig.B, rig.controls, units=rig.units,
                  regions={k: v for k, v in rig.regions.items() if not k.startswith("lips_")})
    assert lip_contact(lipless, rig.controls) is None
    still = Rig(rig.V, rig.F, np.zeros_like(rig.B), rig.controls, regions=rig.regions, units=rig.units)
    assert lip_contact(still, rig.controls) is None
    with pytest.raises(RigError, match="nose"):
        lip_contact(rig, [rig.controls[0], "nose"])
    for bad in (0.0, -0.05, float("nan")):
        with pytest.raises(DamError, match="damping"):
            lip_contact(rig, rig.controls, damping=bad)


def test_the_contact_is_the_damped_least_squares_change_to_the_lips_at_rest():
    from scipy.linalg import lstsq

    rig = grid_rig(5, seed=3)
    controls = [rig.controls[i] for i in (3, 0, 4)]           # a model's controls, in its own order
    J, full = _gap_map(rig, controls)
    mu = CONTACT_DAMPING ** 2 * np.linalg.eigvalsh(full.T @ full)[-1]    # scaled by all the rig's
    X = np.random.default_rng(4).normal(size=(6, len(controls)))
    Y = _touch(X, lip_contact(rig, controls))
    for x, y in zip(X, Y):      # min ‖Δ‖² + ‖J (x + Δ)‖² / μ, as one least-squares system
        A = np.vstack([np.eye(len(controls)), J / np.sqrt(mu)])
        delta = lstsq(A, np.r_[np.zeros(len(controls)), -J @ x / np.sqrt(mu)])[0]
        np.testing.assert_allclose(y - x, delta, atol=1e-12)
    gap = lambda Z: np.linalg.norm(Z @ J.T, axis=-1)                        # noqa: E731
    assert (gap(Y) < 0.2 * gap(X)).all()


def test_the_bounded_contact_matches_a_bounded_solver_where_the_bounds_bind():
    from scipy.optimize import lsq_linear

    rig = grid_rig(5, seed=3)
    controls = list(rig.controls)
    J, full = _gap_map(rig, controls)
    mu = CONTACT_DAMPING ** 2 * np.linalg.eigvalsh(full.T @ full)[-1]
    bounds = np.array([[0.0, 1.0]] * len(controls))
    X = np.random.default_rng(5).uniform(0.0, 1.0, size=(40, len(controls)))
    free, bounded = _touch(X, lip_contact(rig, controls)), _touch(X, lip_contact(rig, controls), bounds)
    assert ((free < 0) | (free > 1)).any(axis=1).sum() > 5         # the bounds bind on several frames
    assert (bounded >= -1e-12).all() and (bounded <= 1 + 1e-12).all()
    cost = lambda x, y: np.sum((y - x) ** 2) + np.sum((J @ y) ** 2) / mu      # noqa: E731
    A = np.vstack([np.eye(len(controls)), J / np.sqrt(mu)])
    worse = []
    for x, y, z in zip(X, bounded, free):
        best = lsq_linear(A, np.r_[x, np.zeros(len(J))], bounds=(0.0, 1.0), tol=1e-12).x
        worse.append(cost(x, y) / cost(x, best) - 1)
        assert cost(x, y) <= cost(x, np.clip(z, 0.0, 1.0)) + 1e-12     # better than clipping afterwards
    assert np.median(worse) < 1e-9 and max(worse) < 0.05          # the optimum, or within 5% of it


@pytest.mark.parametrize("name", ["tilly", "ict"])
def test_the_contact_shuts_an_open_jaw_on_a_production_rig_inside_its_ranges(name, request):
    if name == "ict":
        rig = request.getfixturevalue("ict")[0]
    else:
        from crossmap.characters import load_character
        rig = load_character(name)
    controls = list(rig.controls)
    contact, ranges = lip_contact(rig, controls), np.asarray(rig.ranges, dtype=np.float64)
    rest = rig.lip_aperture(np.zeros(rig.n_controls))
    for w in ({"jawOpen": 0.5}, {"jawOpen": 0.3, "mouthSmile_L": 0.4, "mouthSmile_R": 0.4},
              {"jawOpen": 0.2, "mouthPucker": 0.6}):
        x = _pose(controls, **w)
        opened = rig.lip_aperture(x) - rest
        assert opened > 0.3                                       # cm: a vowel's open mouth
        for bounds, share in ((None, 0.02), (ranges, 0.03)):
            y = _touch(x[None], contact, bounds)[0]
            assert rig.lip_aperture(y) - rest < share * opened     # the lips meet as at rest
            assert y[controls.index("jawOpen")] < x[controls.index("jawOpen")]
    assert (_touch(x[None], contact, ranges) >= ranges[:, 0]).all()


def test_lips_that_meet_stay_and_what_hardly_moves_them_stays_whatever_the_models_controls():
    from crossmap.characters import load_character

    rig = load_character("tilly")
    shut = _pose(list(rig.controls), jawOpen=0.4, mouthClose=0.4)          # ARKit's closed jaw
    assert rig.lip_aperture(shut) < 0.01
    np.testing.assert_allclose(_touch(shut[None], lip_contact(rig, rig.controls))[0], shut, atol=1e-3)
    smiles = ["mouthSmile_L", "mouthSmile_R"]          # a model of the smile alone: the jaw is not its
    x = np.array([[0.5, 0.5]])
    np.testing.assert_allclose(_touch(x, lip_contact(rig, smiles)), x, atol=0.01)


def test_synthesis_on_a_rig_closes_every_bilabial_offline_and_streaming_with_frames_leaving_early():
    from crossmap.characters import load_character
    from dam.evaluate.metrics import closure_hits
    from dam.synthesis.synth import synthesize

    from test_live_synth import play

    rig = load_character("tilly")
    m = lip_model(7, timebase=0.0)
    m.coef[:, 0], m.coef[:, 1] = np.abs(m.coef[:, 0]) + 0.3, 0.0  # an open jaw in every phone, the lips apart
    m.sigma[:] = 0.02                                          # frames may leave before the lookahead
    for seed in (8, 9, 10):
        a = random_alignment(LIVE_LABELS, np.random.default_rng(seed))
        on_rig = synthesize(m, a, rig=rig)
        m.settings["closure"] = False
        clipped = synthesize(m, a, rig=rig)
        _, streamed_off, _ = play(m, a, lookahead=1e9, step=0.013, rig=rig)
        m.settings["closure"] = True
        np.testing.assert_allclose(streamed_off, clipped.values, rtol=0, atol=1e-12)
        t = on_rig.times
        inside = np.zeros(len(t), bool)
        for p in a.phones:
            if p.label in {"M", "B", "P"}:
                inside |= np.abs(t - 0.5 * (p.start + p.end)) <= 0.5 * max(p.end - p.start, 1 / 24) + 1e-9
        np.testing.assert_array_equal(on_rig.values[~inside], clipped.values[~inside])
        assert closure_hits(rig, on_rig, a) == (2, 2)
        assert closure_hits(rig, clipped, a, reference=on_rig)[0] == 0
        _, streamed, when = play(m, a, lookahead=1e9, step=0.013, rig=rig)
        np.testing.assert_allclose(streamed, on_rig.values, rtol=0, atol=1e-12)
        assert (when < a.end).mean() > 0.3


def test_an_unseen_bilabial_touches_the_lips_offline_and_streaming_alike():
    from crossmap.characters import load_character
    from dam.evaluate.metrics import closure_hits
    from dam.phones.arpabet import BILABIALS, PHONES
    from dam.synthesis.synth import synthesize

    from test_live_synth import play

    from fixtures import LIPS, random_model

    rig = load_character("tilly")
    phones = [p for p in PHONES if p not in BILABIALS]           # no bilabial trained: B stands in as SIL
    m = random_model(np.random.default_rng(3), phones=phones, K=len(LIPS), controls=LIPS)
    m.coef[:, 0], m.coef[:, 1] = np.abs(m.coef[:, 0]) + 0.3, 0.0
    a = random_alignment(LIVE_LABELS, np.random.default_rng(4))
    with pytest.warns(UserWarning, match="B"):
        offline = synthesize(m, a, rig=rig)
    assert closure_hits(rig, offline, a) == (2, 2)
    with pytest.warns(UserWarning, match="B"):
        _, streamed, _ = play(m, a, lookahead=1e9, step=0.013, rig=rig)
    np.testing.assert_allclose(streamed, offline.values, rtol=0, atol=1e-12)


def test_every_method_given_the_rig_brings_its_lips_together_inside_its_training_range():
    from crossmap.characters import load_character
    from dam.baselines.phone_mean import PhoneMean
    from dam.evaluate.metrics import closure_hits

    rng = np.random.default_rng(10)
    alignments, curves = [], []
    for _ in range(3):          # the jaw open through every phone but SIL, the lips apart in the bilabials
        edges, t = _timeline(rng)
        X = np.zeros((len(t), 2))
        for (s, e, p) in zip(edges[:-1], edges[1:], LABELS):
            X[(t >= s) & (t < e)] = [0.0, 0.0] if p == "SIL" else [0.5, 0.1]
        curves.append(Curves(X, ("jawOpen", "mouthClose"), FPS))
        alignments.append(Alignment(list(zip(edges[:-1], edges[1:], LABELS))))
    rig = load_character("tilly")
    est = PhoneMean().fit(alignments, curves)
    a = alignments[0]
    free, on_rig = est.predict(a), est.predict(a, rig=rig)
    assert closure_hits(rig, free, a, reference=on_rig) == (0, 3)
    assert closure_hits(rig, on_rig, a) == (3, 3)      # mouthClose never above 0.1 in training: the jaw shuts
    bilabial = np.zeros(free.n_frames, bool)
    for p in a.phones:
        if p.label in {"M", "B", "P"}:
            bilabial |= (free.times >= p.start - 1e-9) & (free.times < p.end - 1e-9)
    np.testing.assert_array_equal(on_rig.values[~bilabial], free.values[~bilabial])
    assert (on_rig.values[bilabial, 0] < 0.2).all() and (on_rig.values[bilabial, 1] <= 0.1 + 1e-12).all()


def test_streaming_waits_for_a_short_bilabials_window_before_its_frames_leave():
    """A bilabial shorter than SEAL_MIN touches frames before its own start: streaming must not let
    them leave before it is heard (the phones here follow each other in 6 ms)."""
    from crossmap.characters import load_character
    from dam.synthesis.synth import synthesize

    from test_live_synth import play

    rig = load_character("tilly")
    m = lip_model(5, timebase=0.0)
    m.sigma[:] = 0.005
    m.coef[:, 0], m.coef[:, 1] = np.abs(m.coef[:, 0]) + 0.3, 0.0
    for s0 in np.linspace(0.3, 0.317, 6):
        a = Alignment([(0, .2, "SIL"), (.2, s0 - .006, "AA"), (s0 - .006, s0, "T"), (s0, s0 + .006, "B"),
                       (s0 + .006, .5, "IY"), (.5, .7, "SIL")])
        offline = synthesize(m, a, rig=rig).values
        _, streamed, when = play(m, a, lookahead=1e9, step=0.002, rig=rig)
        np.testing.assert_allclose(streamed, offline, rtol=0, atol=1e-12)
        assert (when < a.end - 0.1).any()                    # frames did leave early
