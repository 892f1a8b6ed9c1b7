"""Every estimator keeps scikit-learn's constructor contract (its own checks), so clone, get_params,
set_params and grid searches work on it."""

import pytest
from sklearn.base import clone
from sklearn.utils.estimator_checks import (check_get_params_invariance, check_no_attributes_set_in_init,
                                            check_parameters_default_constructible, check_set_params)

from crossmap import CrossMapper
from dam import DAM, MMM, CohenMassaro

ESTIMATORS = [CrossMapper(), DAM(), CohenMassaro(), MMM()]


@pytest.mark.parametrize("estimator", ESTIMATORS, ids=lambda e: type(e).__name__)
@pytest.mark.parametrize("check", [check_no_attributes_set_in_init, check_parameters_default_constructible,
                                   check_get_params_invariance, check_set_params], ids=lambda c: c.__name__)
def test_constructor_contract(estimator, check):
    check(type(estimator).__name__, clone(estimator))


@pytest.mark.parametrize("estimator", ESTIMATORS, ids=lambda e: type(e).__name__)
def test_every_parameter_is_constrained(estimator):
    """scikit-learn checks each parameter in fit (_parameter_constraints), none by hand."""
    assert set(estimator._parameter_constraints) == set(estimator.get_params())
