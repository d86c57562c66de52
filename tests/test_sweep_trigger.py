"""The fold trigger of ``frequency_response(folds='follow')`` (issue 11 regression of issue 12).

A curve without folds must not enter continuation: the suspected silent jumps of a strongly
curved friction curve are checked by bisection (hbcore/analysis/sweep.py, ``_confirm_jump``) and dropped,
while the real jumps of the Duffing sweeps still lead to a crossing through both folds.
"""

import numpy as np
import pytest

import hbcore
from hbcore import sweep as _sweep

OMEGAS = np.linspace(0.2, 2.0, 91)


def tanh_friction():
    fric = hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.6", params={"eps": 1e-3})
    return hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[fric])


def test_fold_free_friction_sweep_does_not_enter_continuation(monkeypatch):
    suspected = []
    original = _sweep._jump_suspected

    def spy(*args):
        out = original(*args)
        suspected.append(out)
        return out

    monkeypatch.setattr(_sweep, "_jump_suspected", spy)
    basis = hbcore.FourierBasis(10)
    fr = hbcore.frequency_response(tanh_friction(), OMEGAS, basis)
    assert sum(suspected) >= 2  # the secant guard does fire on this curve (4 points measured) ...
    assert fr.success and fr.crossings.sum() == 0 and not fr.jumped.any() and fr.folds == ()
    ref = hbcore.frequency_response(tanh_friction(), OMEGAS, basis, folds="ignore")
    assert ref.success and ref.crossings.sum() == 0
    # ... the same states as the plain sweep, to Newton tolerance ...
    assert np.allclose(fr.coefficients, ref.coefficients, rtol=0, atol=1e-8)
    # ... for a few checking solves (415 against 400 steps measured; a crossing costs 50-350)
    extra = fr.iterations.sum() - ref.iterations.sum()
    assert 0 < extra <= 0.1 * ref.iterations.sum()


@pytest.mark.parametrize("order", [1, -1])
def test_real_jumps_are_still_crossed(order):
    duffing = hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, forcing={"cos": {1: 0.2}},
                            nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    omegas = np.linspace(0.5, 2.5, 81)[::order]
    fr = hbcore.frequency_response(duffing, omegas, hbcore.FourierBasis(9))
    assert fr.success and fr.jumped.sum() == 1
    k = int(np.flatnonzero(fr.jumped)[0])
    assert fr.crossings[k] == 1 and fr.crossings.sum() == 1  # one continuation, at the jump only
    assert sorted(round(p.value, 5) for p in fr.folds) == [1.12758, 1.81783]
    # the down-sweep's jump is silent (Newton converges on the upper branch from the secant):
    # found by the guard and confirmed by the bisection; the up-sweep's point fails outright
    assert fr.converged[k]


def test_a_fold_in_the_crossings_first_step_is_located():
    """The grid point before the jump lies 2.1e-4 below the upper fold (Ω = 1.715751): the crossing's
    first step already turns back, so no secant of the crossing shows the turn; the start tangent
    does.  Both folds, equal to a continuation's (measured 1.4e-11 apart; the first was lost before)."""
    duffing = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 0.5}},
                            nonlinearities=[hbcore.Nonlinearity("0.3*x**3")])
    basis = hbcore.FourierBasis(9)
    fr = hbcore.frequency_response(duffing, np.linspace(0.5, 3.0, 400), basis)
    ref = hbcore.continue_response(duffing, (0.5, 3.0), basis)
    assert fr.success and fr.jumped.sum() == 1 and len(fr.folds) == 2
    got, want = sorted(p.value for p in fr.folds), sorted(p.value for p in ref.folds)
    assert np.allclose(got, want, rtol=0, atol=1e-10)
    assert abs(got[1] - 1.715751) < 1e-6


def test_confirm_jump_tells_a_kink_from_a_jump():
    """The bisection on a toy problem: x(Ω) = |Ω − 1| (a kink) against a step at Ω = 1."""

    class Toy:
        residual_scale = 1.0

        def __init__(self, f):
            self.f = f

        def residual(self, x, om):
            return x - self.f(om)

        def jacobian(self, x, om):
            return np.eye(x.size)

    opts = hbcore.Newton()
    kink = Toy(lambda om: np.array([abs(om - 1.0)]))
    jump = Toy(lambda om: np.array([0.0 if om < 1.0 else 1.0]))
    hist = [(0.8, np.array([0.2])), (0.9, np.array([0.1]))]
    assert _sweep._confirm_jump(kink, hist, 1.1, np.array([0.1]), opts)[0] is False
    hist = [(0.8, np.array([0.0])), (0.9, np.array([0.0]))]
    assert _sweep._confirm_jump(jump, hist, 1.05, np.array([1.0]), opts)[0] is True
