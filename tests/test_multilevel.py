"""The multilevel predictor of ``frequency_response`` (issue 11, high harmonic counts).

Exact (DLFT) Coulomb friction on the paper's oscillator: the multilevel sweep must land on the
states of the plain sweep (the exact law is piecewise linear: both reach the same root to
round-off), with fewer fine Newton steps on a stick-slip window, and agree with the exact
event-driven oracle within the documented truncation bound (0.4/Nh at stick-slip points,
docs/reference_plugin.md).
"""

import numpy as np
import pytest

import hbcore
from hbcore.errors import ArgumentError

pytest.importorskip("hbcore_coulomb_pwm")
from hbcore_coulomb_pwm import loads, model, reference  # noqa: E402

ZETA = 0.07


def _pwm_case():
    load = loads.FourierLoad.pwm(0.6, 0.8, 0.0, 50)
    return load, model.torsional_oscillator(load, zeta=ZETA, friction="exact")


def test_multilevel_sweep_lands_on_the_plain_sweep_states_with_fewer_fine_steps():
    load, system = _pwm_case()
    omegas = 0.4 + 0.01 * (np.arange(11) - 5)  # the stick-slip window of docs/benchmarks.md
    basis = hbcore.FourierBasis(100)
    plain = hbcore.frequency_response(system, omegas, basis, multilevel=False)
    multi = hbcore.frequency_response(system, omegas, basis, multilevel=True)  # 25 coarse harmonics
    auto = hbcore.frequency_response(system, omegas, basis)  # 'auto': off below 128 harmonics
    assert auto.coarse_iterations is None and np.array_equal(auto.iterations, plain.iterations)
    assert plain.success and multi.success
    assert plain.coarse_iterations is None and multi.coarse_iterations.sum() > 0
    assert np.abs(multi.coefficients - plain.coefficients).max() < 3e-15  # measured 2.2e-16
    fine = multi.iterations - multi.coarse_iterations
    assert np.all(fine >= 1)
    # measured 84 plain against 67 fine (+ 32 coarse on 25 harmonics) steps
    assert fine.sum() <= 0.9 * plain.iterations.sum()
    ref = reference.solve_periodic(0.4, load, zeta=ZETA).theta_rms
    assert abs(multi.rms[5] - ref) < 0.4 / 100 * ref  # measured 3.1e-4 = 0.03/Nh


def test_nh200_stick_slip_point_agrees_with_the_oracle():
    load, system = _pwm_case()
    omegas = np.array([0.39, 0.395, 0.4])
    fr = hbcore.frequency_response(system, omegas, hbcore.FourierBasis(200))  # 'auto': on
    assert fr.success and fr.coarse_iterations is not None
    ref = reference.solve_periodic(0.4, load, zeta=ZETA).theta_rms
    assert abs(fr.rms[-1] - ref) < 0.4 / 200 * ref  # measured 3.2e-5 (0.006/Nh)


def test_forced_multilevel_passes_the_same_folds():
    """Through folds (history restarts, coarse re-anchoring): the same states and folds."""
    duffing = hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, forcing={"cos": {1: 0.2}},
                            nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    omegas = np.linspace(0.5, 2.5, 81)
    basis = hbcore.FourierBasis(9)
    plain = hbcore.frequency_response(duffing, omegas, basis)  # 'auto': off at 9 harmonics
    multi = hbcore.frequency_response(duffing, omegas, basis, multilevel=3)
    assert plain.coarse_iterations is None and multi.coarse_iterations.sum() > 0
    assert plain.success and multi.success
    assert [round(p.value, 5) for p in multi.folds] == [round(p.value, 5) for p in plain.folds] == [1.81783, 1.12758]
    assert np.allclose(multi.rms, plain.rms, rtol=1e-8)
    assert np.array_equal(multi.jumped, plain.jumped)


@pytest.mark.parametrize("bad", ["yes", 0, 9, 20, 2.5])
def test_multilevel_is_validated(bad):
    system = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}})
    with pytest.raises(ArgumentError, match="`multilevel`"):
        hbcore.frequency_response(system, [0.9, 1.0], hbcore.FourierBasis(9), multilevel=bad)


def test_coarse_level_after_two_step_points_saves_fine_steps_on_the_same_states(monkeypatch):
    """``MULTILEVEL_MIN_STEPS = 2``: the coarse level also serves the point after a 2-step one.

    On the Nh = 200 PWM stick-slip window of docs/benchmarks.md section 5 the former rule (3) let
    the coarse level idle after 2-step points and the next points took 9, 5 and 11 fine steps
    (67 in all); with 2 they take 4, 2 and 2 (50).  Same roots: the law is piecewise linear.
    """
    import hbcore.sweep as sweep

    _, system = _pwm_case()
    omegas = 0.4 + 0.01 * (np.arange(11) - 5)
    basis = hbcore.FourierBasis(200)
    assert sweep.MULTILEVEL_MIN_STEPS == 2
    new = hbcore.frequency_response(system, omegas, basis)  # 'auto': on from 128 harmonics
    monkeypatch.setattr(sweep, "MULTILEVEL_MIN_STEPS", 3)
    old = hbcore.frequency_response(system, omegas, basis)
    assert new.success and old.success
    fine_new = (new.iterations - new.coarse_iterations).sum()
    fine_old = (old.iterations - old.coarse_iterations).sum()
    assert fine_new <= 0.85 * fine_old  # measured 50 against 67
    assert np.abs(new.coefficients - old.coefficients).max() < 1e-12
