"""The virtual actor's articulation model against closed forms and its own stated rules."""

import numpy as np
import pytest

from dam.actor.articulation import (ARTICULATORS, OMEGA, PHONE_TARGETS, RATE, REST, STYLES, _second_order,
                              _window_targets, articulate, to_weights)
from dam.phones.arpabet import PHONES


def test_every_phone_has_targets_and_valid_styles():
    assert set(PHONE_TARGETS) == set(PHONES)
    for phone, styles in STYLES.items():
        assert abs(sum(s.p for s in styles) - 1) < 1e-9, phone
        for s in styles:
            assert set(s.scale) <= set(ARTICULATORS)


def test_tracker_is_the_critically_damped_step_response():
    """x(t) = u (1 - (1 + w t) e^{-w t}) for a unit step from rest, per articulator."""
    n = int(0.5 * RATE)
    u = np.ones((n, len(ARTICULATORS)))
    x = _second_order(u, np.zeros(len(ARTICULATORS)))
    t = np.arange(n) / RATE
    for a, w in enumerate(OMEGA):
        # zero-order-hold discretization is exact for a step input at the sample times
        np.testing.assert_allclose(x[:, a], 1 - (1 + w * t) * np.exp(-w * t), atol=1e-9)
        assert x[:, a].max() <= 1 + 1e-9  # critically damped: no overshoot


def test_window_rule_weak_phones_take_their_neighbours_values():
    centres = np.array([0.0, 1.0, 2.0])
    tau = np.array([[1.0], [5.0], [3.0]])
    strength = np.array([[0.9], [0.0], [0.9]])
    T = _window_targets(centres, tau, strength)
    assert T[1, 0] == pytest.approx(2.0)             # midway between the strong neighbours
    assert T[0, 0] == pytest.approx(1.0)             # a strong phone keeps its own target
    strength[1, 0] = 0.5                             # half-constrained: half its own, half context
    assert _window_targets(centres, tau, strength)[1, 0] == pytest.approx(5.0)  # anchors itself


def test_contact_closes_the_lips_exactly_in_the_weights():
    X = np.zeros((3, len(ARTICULATORS)))
    X[:, 0] = [0.2, 0.5, 0.9]        # jaw
    X[:, 1] = 1.0                    # lips at contact
    X[:, 2:] = 0.7                   # everything else busy
    names = ("jawOpen", "mouthClose", "mouthFunnel", "mouthUpperUp", "mouthLowerDown", "mouthRollLower",
             "mouthShrugLower", "jawForward", "mouthPucker")
    w = to_weights(X, np.zeros(3), names)
    np.testing.assert_allclose(w[:, 1], w[:, 0])      # mouthClose cancels jawOpen at the lips
    np.testing.assert_array_equal(w[:, 2:8], 0)       # no lip-parting shape while in contact
    assert (w[:, 8] > 0).all()                        # rounding still shows


def test_articulate_reaches_rest_in_silence_and_is_seeded():
    phones, starts, ends = ["SIL", "M", "AA", "SIL"], np.array([0, 0.5, 0.6, 0.8]), np.array([0.5, 0.6, 0.8, 1.6])
    t, X, pressure, styles = articulate(phones, starts, ends, np.random.default_rng(1))
    assert len(styles) == 4 and styles[0] == "" and styles[1] in ("pressed", "light")
    end = t > 1.4
    np.testing.assert_allclose(X[end].mean(axis=0)[[0, 2, 3]], REST[[0, 2, 3]], atol=0.03)
    assert X[(t > 0.5) & (t < 0.6), 1].max() == 1.0   # the bilabial reaches contact
    t2, X2, _, _ = articulate(phones, starts, ends, np.random.default_rng(1))
    np.testing.assert_array_equal(X, X2)
