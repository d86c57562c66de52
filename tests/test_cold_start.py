"""The cold first point of a sweep: solved along the regularisation homotopy (hbcore.sweep, "Cold start")."""

import numpy as np
import pytest

import hbcore
from hbcore import sweep as sweep_module


def _tanh_friction(eps=1e-3):
    fric = hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.6", params={"eps": eps})
    return hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[fric])


def test_a_parameter_named_eps_is_a_regularisation_only_where_the_law_is_not_polynomial_in_it():
    assert hbcore.Nonlinearity("eps*cos(phi)*x + gamma*x**3", params={"eps": 0.1, "gamma": 1.0}).homotopy(10) is None
    assert hbcore.Nonlinearity("x**2*v*(1 + eps*sin(phi))", params={"eps": 0.0}).homotopy(10) is None
    tanh = hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.6", params={"eps": 1e-3})
    assert tanh.homotopy(10).params["eps"] == pytest.approx(1e-2)
    gap = hbcore.Nonlinearity("k*((x - g) + sqrt((x - g)**2 + eps**2))/2", params={"k": 1e3, "g": 10.0, "eps": 1e-2})
    assert gap.homotopy(10).params["eps"] == pytest.approx(0.1)
    # a declared regularisation keeps its homotopy whatever the parameter is called
    sign = hbcore.Nonlinearity("0.5*sign(v)", regularize="tanh", eps=1e-3)
    assert sign.homotopy(10).params["eps"] == pytest.approx(1e-2)


def test_the_cold_point_by_homotopy_is_the_direct_solution_with_less_work():
    system = _tanh_friction()
    basis = hbcore.FourierBasis(20)
    omegas = [0.2, 0.22]
    fr = hbcore.frequency_response(system, omegas, basis)
    # a start given by the caller is used as it is: the direct damped Newton from the same vector
    linear = hbcore.HBProblem(system, basis).linear_solution(0.2)
    direct = hbcore.frequency_response(system, omegas, basis, x0=linear)
    assert fr.success and direct.success
    scale = np.max(np.abs(direct.coefficients[0]))
    assert np.max(np.abs(fr.coefficients[0] - direct.coefficients[0])) <= 1e-10 * scale
    assert np.max(np.abs(fr.coefficients[1] - direct.coefficients[1])) <= 1e-10 * scale
    # the first direct step needed more than COLD_FIRST_HALVINGS halvings: one fall-back
    assert fr.retries[0] == 1
    # measured: 32 Newton steps (direct attempt included) against 50 for the direct start, which
    # the retry ladder's stall test stops once it crawls (it ran to max_iter = 50 before: 80 in
    # all) and the ladder's homotopy then rescues
    assert fr.iterations[0] <= 0.75 * direct.iterations[0]


def test_solve_starts_cold_as_a_sweep_does():
    system = _tanh_friction()
    basis = hbcore.FourierBasis(20)
    sol = hbcore.solve(system, 0.2, basis)
    fr = hbcore.frequency_response(system, [0.2, 0.22], basis)
    assert sol.success
    assert np.array_equal(sol.coefficients, fr.coefficients[0])
    assert sol.n_iter == fr.iterations[0]


def test_an_easy_cold_start_is_the_direct_newton_bit_for_bit():
    # at Ω = 1.5 (slip) the direct start converges in a few full steps: kept as it is
    system = _tanh_friction(eps=1e-2)
    basis = hbcore.FourierBasis(10)
    fr = hbcore.frequency_response(system, [1.5, 1.51], basis)
    linear = hbcore.HBProblem(system, basis).linear_solution(1.5)
    direct = hbcore.frequency_response(system, [1.5, 1.51], basis, x0=linear)
    assert fr.success and direct.success
    assert np.array_equal(fr.coefficients, direct.coefficients)
    assert np.array_equal(fr.iterations, direct.iterations)
    assert fr.retries[0] == 0


def test_a_law_without_regularisation_starts_as_before():
    # parametric Duffing: its eps is an amplitude, not a regularisation; no homotopy exists and
    # the first point is the direct solve, bit for bit
    nl = hbcore.Nonlinearity("eps*cos(phi)*x + gamma*x**3", params={"eps": 0.2, "gamma": 0.1})
    assert nl.homotopy(sweep_module.COLD_HOMOTOPY[0]) is None
    system = hbcore.System(1.0, 0.05, 1.0, forcing={"cos": {1: 0.1}}, nonlinearities=[nl])
    basis = hbcore.FourierBasis(7)
    fr = hbcore.frequency_response(system, [0.9, 0.95], basis)
    sol = hbcore.solve(system, 0.9, basis)
    assert fr.converged[0] and sol.success
    assert np.array_equal(fr.coefficients[0], sol.coefficients)
    assert fr.iterations[0] == sol.n_iter


def test_a_cold_point_that_does_not_converge_is_reported_not_passed_off():
    system = _tanh_friction()
    fr = hbcore.frequency_response(system, [0.2], hbcore.FourierBasis(10), newton=hbcore.Newton(max_iter=2))
    assert not fr.converged[0]
    assert fr.status[0] != "CONVERGED"
    assert np.isnan(fr.rms[0])
    assert fr.residual[0] > 1e-10
