"""The animeme (dam.model.animeme): the clamped polynomial, its derivatives and its basis."""

import numpy as np
from numpy.polynomial import polynomial as npoly

from dam.model.animeme import animeme, animeme_powers


def test_animeme_derivative_beyond_degree_is_zero():
    assert np.all(animeme(np.linspace(0, 1, 5), np.ones(3), order=3) == 0)


def test_animeme_is_the_clamped_polynomial_and_its_derivatives():
    rng = np.random.default_rng(0)
    a = rng.normal(size=4)
    u = np.linspace(-3, 4, 71)
    uc = np.clip(u, -1, 2)
    np.testing.assert_allclose(animeme(u, a), npoly.polyval(uc, a), atol=1e-12)
    inside = (u >= -1) & (u <= 2)
    for r in (1, 2):
        got = animeme(u, a, order=r)
        np.testing.assert_allclose(got[inside], npoly.polyval(u[inside], npoly.polyder(a, r)), atol=1e-10)
        assert np.all(got[~inside] == 0)
    np.testing.assert_allclose(animeme_powers(u, 3) @ a, animeme(u, a), atol=1e-12)
