"""Newton's recycled-LU Krylov solve (``Newton(linear_solver=...)``, hbcore/_krylov.py).

It must give Newton's own iterates (the Krylov residual is far below what Newton can see), with
fewer factorisations, on a generic dense problem and on exact friction at a high harmonic count.
"""

import numpy as np
import pytest

import hbcore
from hbcore._krylov import RecycledLU
from hbcore.errors import ArgumentError


def _problem(n=300, seed=1):
    """A dense, mildly nonlinear system with a known root ``x* = 1``: A(x − 1) + 0.1 (x³ − 1)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) / np.sqrt(n) + 3.0 * np.eye(n)

    def fun(x):
        return A @ (x - 1.0) + 0.1 * (x**3 - 1.0)

    def jac(x):
        return A + np.diag(0.3 * x**2)

    return fun, jac, np.full(n, 3.0)


def test_krylov_gives_newtons_iterates_with_fewer_factorisations():
    fun, jac, x0 = _problem()
    lu = hbcore.newton(fun, x0, jac=jac, options=hbcore.Newton(linear_solver="lu"))
    ws = RecycledLU()
    kr = hbcore.newton(fun, x0, jac=jac, options=hbcore.Newton(linear_solver="krylov"), workspace=ws)
    assert lu.success and kr.success and kr.n_iter == lu.n_iter >= 4
    assert np.abs(kr.x - 1.0).max() < 1e-12 and np.abs(lu.x - 1.0).max() < 1e-12
    # the residual histories agree until round-off dominates
    big = lu.residual_norms > 1e-8
    assert np.allclose(kr.residual_norms[big], lu.residual_norms[big], rtol=1e-6)
    assert ws.n_solve == kr.n_iter and 1 <= ws.n_factor < kr.n_iter and ws.n_krylov > 0
    # the shared factorisation carries over to the next solve (a sweep's next point)
    before = ws.n_factor
    again = hbcore.newton(fun, x0 * 0.9, jac=jac, options=hbcore.Newton(linear_solver="krylov"), workspace=ws)
    assert again.success and ws.n_factor - before < again.n_iter


def test_auto_keeps_lu_below_the_threshold_and_singular_is_reported():
    fun, jac, x0 = _problem(n=50)
    ws = RecycledLU()
    res = hbcore.newton(fun, x0, jac=jac, options=hbcore.Newton(), workspace=ws)  # 'auto', n < 800
    assert res.success and ws.n_solve == 0
    sing = hbcore.newton(lambda x: x**2 - 1.0, np.zeros(900), jac=lambda x: np.diag(2 * x),
                         options=hbcore.Newton(linear_solver="krylov"))  # J(0) = 0
    assert sing.status == hbcore.NewtonStatus.SINGULAR


def test_bad_linear_solver_is_refused():
    with pytest.raises(ArgumentError, match="linear_solver"):
        hbcore.Newton(linear_solver="qr")


def test_exact_friction_at_nh500_same_solution_as_lu_and_the_oracle():
    pytest.importorskip("hbcore_coulomb_pwm")
    from hbcore_coulomb_pwm import model, reference

    system = model.torsional_oscillator(0.6, zeta=0.07, friction="exact")
    basis = hbcore.FourierBasis(500)  # 1001 unknowns: 'auto' takes the Krylov solve
    auto = hbcore.solve(system, 0.4, basis)
    lu = hbcore.solve(system, 0.4, basis, newton=hbcore.Newton(linear_solver="lu"))
    assert auto.success and lu.success and auto.n_iter == lu.n_iter
    assert np.abs(auto.coefficients - lu.coefficients).max() < 1e-12  # measured 1e-16
    ref = reference.solve_periodic(0.4, 0.6, zeta=0.07).theta_rms
    assert abs(auto.rms - ref) < 0.4 / 500 * ref  # measured 8.9e-5 = 0.045/Nh
