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


def test_one_blas_thread_limits_every_call_and_enters_the_limit_once_when_nested(monkeypatch):
    """The fits run with one BLAS thread, in their worker processes too; a call inside another
    (an EM inside a refit inside a fit) keeps the outer limit instead of paying for its own."""
    import threadpoolctl
    from threadpoolctl import threadpool_info

    from dam.checks import one_blas_thread

    threads, entered = [], []
    limits = threadpoolctl.threadpool_limits

    def counted(*args, **kwargs):
        entered.append(kwargs)
        return limits(*args, **kwargs)

    monkeypatch.setattr(threadpoolctl, "threadpool_limits", counted)

    @one_blas_thread
    def inner():
        threads.append(max(i["num_threads"] for i in threadpool_info()))

    @one_blas_thread
    def outer():
        inner()
        threads.append(max(i["num_threads"] for i in threadpool_info()))

    outer()
    inner()                                    # alone again: the limit is its own
    assert threads == [1, 1, 1] and len(entered) == 2
