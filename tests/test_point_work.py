"""Solution and TorusSolution keep their solve's work in one shared definition (results.PointWork)."""

import dataclasses

import numpy as np
import pytest

import hbcore
from hbcore.analysis import TorusSolution
from hbcore.results import PointWork

WORK = {"n_iter", "n_fev", "n_jev", "residual_norms", "time", "problem", "last_iterate"}


def _names(cls):
    return {f.name for f in dataclasses.fields(cls)}


def test_both_point_results_have_the_shared_work_fields_keyword_only():
    assert _names(PointWork) == WORK
    for cls in (hbcore.Solution, TorusSolution):
        assert WORK <= _names(cls)
        assert all(f.kw_only for f in dataclasses.fields(cls) if f.name in WORK), cls


def test_a_seventh_positional_argument_is_refused_not_put_in_another_field():
    args = (1.0, np.zeros((1, 3)), hbcore.FourierBasis(1), True, "CONVERGED", "")
    assert hbcore.Solution(*args, n_iter=3).n_iter == 3
    with pytest.raises(TypeError):
        hbcore.Solution(*args, 3)  # was n_iter; would now be `multipliers` if it were positional


@pytest.mark.parametrize("cls, first", [(hbcore.Solution, 1.0), (TorusSolution, (1.0, 1.5))])
def test_shared_post_init_and_aliases(cls, first):
    coef = np.arange(3.0).reshape(1, 3)
    ok = cls(first, coef, None, True, "converged", "", residual_norms=np.array([1e-2, 3e-13]), n_fev=5)
    assert ok.status is hbcore.Status.CONVERGED  # the name in any case, stored as the Status
    assert ok.converged is True and ok.residual_norm == 3e-13 and ok.n_fev == 5
    assert ok.last_iterate is None and np.array_equal(ok.coefficients, coef)
    bad = cls(first, coef, None, False, "MAX_ITER", "capped")
    assert np.isnan(bad.coefficients).all() and np.array_equal(bad.last_iterate, coef)
    assert np.isnan(bad.residual_norm)  # no history recorded
