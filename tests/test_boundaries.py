"""dam.phones.boundaries: an aligner's boundaries re-estimated under each phone's duration prior."""

import numpy as np
import pytest

from dam.errors import DamError
from dam.phones.alignment import Alignment
from dam.phones.boundaries import DURATION_KAPPA, MIN_DURATION, duration_stats, reestimated_times

LABELS = ["SIL", "AA", "B", "IY", "SIL", "T", "AA", "SIL"]


def _alignment(rng, labels=LABELS):
    edges = np.r_[0.0, np.cumsum(rng.uniform(0.05, 0.2, len(labels)))]
    return Alignment(list(zip(edges[:-1], edges[1:], labels)), [(edges[1], edges[4], "abby")])


def _times(a, mean, spread, sigma_b):
    return reestimated_times(a.starts, a.durations, mean, spread, sigma_b)


def _prior(labels):
    table = {"AA": (0.12, 0.03), "B": (0.07, 0.02), "IY": (0.10, 0.03), "T": (0.06, 0.02)}
    return (np.array([table.get(p, (np.nan, np.nan))[0] for p in labels]),
            np.array([table.get(p, (np.nan, np.nan))[1] for p in labels]))


def test_bad_priors_and_errors_are_refused():
    a = _alignment(np.random.default_rng(0))
    mean, spread = _prior(LABELS)
    with pytest.raises(DamError, match="each of the 8 phones one duration prior, got shapes \\(7,\\)"):
        _times(a, mean[:-1], spread, 0.02)
    for bad in (-0.01, np.nan):
        with pytest.raises(DamError, match="sigma_b must be a boundary error in seconds >= 0"):
            _times(a, mean, spread, bad)


def test_the_boundaries_are_the_least_squares_of_the_aligner_and_the_durations():
    """Against the dense least-squares problem the module docstring states (the ends kept, pauses free)."""
    a = _alignment(np.random.default_rng(1))
    mean, spread = _prior(LABELS)
    sigma_b = 0.02
    starts, durations = _times(a, mean, spread, sigma_b)
    b = np.r_[a.starts, a.end]
    n = len(LABELS)
    rows, rhs = [], []
    for i in range(1, n):                                  # the aligner's inner boundaries
        r = np.zeros(n - 1)
        r[i - 1] = 1 / sigma_b
        rows.append(r)
        rhs.append(b[i] / sigma_b)
    for j in np.flatnonzero(np.isfinite(mean)):            # each phone's duration, the ends known
        r, c = np.zeros(n - 1), mean[j]
        if j + 1 < n:
            r[j] += 1
        else:
            c -= b[-1]
        if j > 0:
            r[j - 1] -= 1
        else:
            c += b[0]
        rows.append(r / spread[j])
        rhs.append(c / spread[j])
    expect = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    np.testing.assert_allclose(starts[1:], expect, atol=1e-12)
    assert starts[0] == a.starts[0] and starts[-1] + durations[-1] == pytest.approx(a.end, abs=1e-15)
    np.testing.assert_allclose(starts[1:], starts[:-1] + durations[:-1])               # contiguous
    np.testing.assert_array_equal(_times(a, mean, spread, 0.0)[0], a.starts)
    # a precise aligner keeps its boundaries; a vague one gives the prior's durations
    np.testing.assert_allclose(_times(a, mean, spread, 1e-6)[0], a.starts, atol=1e-8)
    _, vague = _times(a, mean, spread, 10.0)
    speech = np.isfinite(mean)
    np.testing.assert_allclose(vague[speech], mean[speech], atol=1e-3)


def test_no_phone_is_made_shorter_than_the_aligner_frame():
    a = Alignment([(0.0, 0.30, "AA"), (0.30, 0.32, "B"), (0.32, 0.34, "IY")])
    starts, durations = _times(a, np.array([0.05, 0.2, 0.05]), np.array([0.001, 0.001, 0.001]), 1.0)
    assert durations.min() >= MIN_DURATION - 1e-12 and starts[-1] + durations[-1] == pytest.approx(a.end)


def test_duration_stats_shrink_rare_phones_toward_every_speech_phone():
    a = Alignment([(0.0, 0.2, "SIL"), (0.2, 0.3, "AA"), (0.3, 0.36, "B"), (0.36, 0.5, "AA"), (0.5, 0.9, "SIL")])
    mean, spread = duration_stats([a], ["SIL", "AA", "B", "IY"])
    every = np.array([0.1, 0.06, 0.14])
    aa = np.array([0.1, 0.14])
    m_aa = (aa.sum() + DURATION_KAPPA * every.mean()) / (2 + DURATION_KAPPA)
    assert mean[1] == pytest.approx(m_aa)
    assert spread[1] == pytest.approx(np.sqrt((((aa - m_aa) ** 2).sum() + DURATION_KAPPA * every.var())
                                             / (2 + DURATION_KAPPA)))
    assert np.isnan(mean[[0, 3]]).all() and np.isnan(spread[[0, 3]]).all()     # silence, and unseen IY


def test_two_phones_speech_at_the_ends_and_no_priors():
    """One inner boundary has a closed form; speech phones at the sequence's ends pull on the kept
    ends (the end terms); with no prior at all the phones come back as they were."""
    a = Alignment([(0.0, 0.2, "AA"), (0.2, 0.3, "B")])
    w = 1 / np.array([0.03, 0.02]) ** 2
    wb = 1 / 0.02 ** 2
    expect = (wb * 0.2 + w[0] * (0.0 + 0.12) + w[1] * (0.3 - 0.07)) / (wb + w.sum())
    starts, durations = _times(a, np.array([0.12, 0.07]), np.array([0.03, 0.02]), 0.02)
    assert starts[1] == pytest.approx(expect) and starts[1] + durations[1] == pytest.approx(0.3)
    speech = Alignment([(0.0, 0.1, "AA"), (0.1, 0.15, "B"), (0.15, 0.4, "IY")])
    mean, spread = np.array([0.12, 0.07, 0.10]), np.array([0.03, 0.02, 0.03])
    got, _ = _times(speech, mean, spread, 0.02)
    b = np.array([0.0, 0.1, 0.15, 0.4])
    wd, wb = 1 / spread ** 2, 1 / 0.02 ** 2
    G = np.array([[wb + wd[0] + wd[1], -wd[1]], [-wd[1], wb + wd[1] + wd[2]]])
    r = np.array([wb * b[1] + wd[0] * (b[0] + mean[0]) - wd[1] * mean[1],
                  wb * b[2] + wd[1] * mean[1] + wd[2] * (b[3] - mean[2])])
    np.testing.assert_allclose(got[1:], np.linalg.solve(G, r), atol=1e-12)
    pauses = Alignment([(0.0, 0.003, "SIL"), (0.003, 0.5, "SIL")])
    np.testing.assert_array_equal(_times(pauses, np.full(2, np.nan), np.full(2, np.nan), 0.02)[0], pauses.starts)


def test_phones_the_solve_makes_too_short_take_their_minimum_from_the_others():
    a = Alignment([(0.0, 0.45, "AA"), (0.45, 0.46, "B"), (0.46, 0.9, "IY")])
    starts, durations = _times(a, np.array([0.45, 0.0, 0.45]), np.array([0.001, 1.0, 0.001]), 0.02)
    assert durations.min() >= MIN_DURATION - 1e-12 and starts[0] == 0.0
    assert starts[-1] + durations[-1] == pytest.approx(0.9)
    _, tight = _times(Alignment([(0.0, 0.01, "AA"), (0.01, 0.02, "B")]), np.array([0.0, 0.02]),
                      np.array([0.001, 0.001]), 1.0)
    np.testing.assert_allclose(tight, [MIN_DURATION, MIN_DURATION])
    # three phones in 25 ms cannot all keep it: the aligner's phones as they were
    squeezed = Alignment([(0.0, 0.005, "AA"), (0.005, 0.01, "B"), (0.01, 0.025, "IY")])
    np.testing.assert_array_equal(_times(squeezed, np.array([0.02, 0.0, 0.0]), np.full(3, 0.001), 1.0)[0],
                                  squeezed.starts)
