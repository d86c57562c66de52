"""Newton's low-rank step (``Newton(linear_solver='lowrank')``): Woodbury on a kept LU.

Three pieces, each checked against an independent dense computation: the Woodbury solve of
``(J₀ + U V) dx = r`` (hbcore/_krylov.py) against ``numpy.linalg.solve``; the problem's
``jacobian_change`` (the changed samples of the partials, in factored form) against two full
assemblies; and Newton with the low-rank step against Newton with a fresh LU every step (same
iterates, same root), on a generic semi-smooth system and on exact friction sweeps.
"""

import numpy as np
import pytest

import hbcore
from hbcore import models
from hbcore._krylov import WOODBURY_RTOL, RecycledLU
from hbcore.errors import ArgumentError
from hbcore.sweep import newton_at

# the user-written DLFT Coulomb law of the assembly tests (piecewise-constant partials)
from test_assembly import Clip  # noqa: E402  (tests/ is on sys.path under pytest)


class Bilinear(hbcore.Element):
    """A bilinear spring with a viscous part beyond the gap: ``k·max(x, 0) + c·v·[x > 0]``."""

    def __init__(self, k, c, direction=None):
        self.k, self.c = k, c
        self.direction = None if direction is None else np.asarray(direction, dtype=float)

    def evaluate(self, x, v, grid, balance=None):
        on = (x > 0).astype(float)
        return hbcore.ElementForces(self.k * np.maximum(x, 0.0) + self.c * v * on, d_x=self.k * on, d_v=self.c * on)


# ----------------------------------------------------------------------------- the Woodbury solve
def test_woodbury_solves_match_a_dense_solve_on_random_matrices():
    rng = np.random.default_rng(0)
    n = 80
    J0 = rng.standard_normal((n, n)) + 6.0 * np.eye(n)
    ws = RecycledLU()
    ws.factor(J0.copy(), ref="x0")
    r = rng.standard_normal(n)
    np.testing.assert_allclose(ws.solve_factored(r), np.linalg.solve(J0, r), rtol=1e-12, atol=1e-13)
    J = J0.copy()
    for k, rank in enumerate((3, 0, 5, 1)):  # the updates accumulate: J = J0 + U1 V1 + U2 V2 + ...
        U, V = rng.standard_normal((n, rank)), 0.3 * rng.standard_normal((rank, n))
        J += U @ V
        r = rng.standard_normal(n)
        dx = ws.solve_updated(U, V, r, ref=k)
        assert dx is not None and ws.ref == k
        np.testing.assert_allclose(dx, np.linalg.solve(J, r), rtol=0, atol=1e-11 * np.abs(np.linalg.solve(J, r)).max())
        assert np.linalg.norm(J @ dx - r) <= WOODBURY_RTOL * np.linalg.norm(r)
    assert ws.rank == 9 and ws.n_factor == 1 and ws.n_update == 4 and ws.n_update_rank == 9


def test_woodbury_reports_a_singular_update_and_forgets_its_state():
    rng = np.random.default_rng(1)
    n = 30
    J0 = rng.standard_normal((n, n)) + 5.0 * np.eye(n)
    ws = RecycledLU()
    ws.factor(J0.copy(), ref=0)
    # J0 + (J0 e1)(−e1ᵀ) = J0 (I − e1 e1ᵀ) is singular: capacitance 1 − 1 = 0
    U = J0[:, :1].copy()
    V = -np.eye(n)[:1]
    assert ws.solve_updated(U, V, rng.standard_normal(n), ref=1) is None
    assert ws.ref is None and ws.rank == 0 and ws.n_update_fail == 1
    with pytest.raises(RuntimeError, match="factor"):
        ws.solve_updated(U, V, np.ones(n))


def test_a_singular_jacobian_reached_by_an_update_stops_newton_with_singular():
    """Newton's low-rank step on J(x) = diag(2x): the change is known, the matrix at 0 singular."""

    def fun(x):
        return x**2 - 1.0

    def jac(x):
        return np.diag(2 * x)

    def jac_change(x, x_ref, *, max_rank=None):
        return np.eye(x.size), np.diag(2 * (x - x_ref))

    x0 = np.concatenate([np.full(3, 2.0), [0.0]])  # J(x0) is already singular: the LU says so
    res = hbcore.newton(fun, x0, jac=jac, jac_change=jac_change, options=hbcore.Newton(linear_solver="lowrank"))
    assert res.status == hbcore.NewtonStatus.SINGULAR


# ----------------------------------------------------------------- a generic semi-smooth Newton
def _semismooth(n=120, seed=2):
    """``A x + d·max(x, 0) − b = 0``: the Jacobian ``A + diag(d·[x > 0])`` changes where x changes sign."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) / np.sqrt(n) + 2.0 * np.eye(n)
    d = 1.0 + rng.random(n)
    b = rng.standard_normal(n)
    calls = {"jac": 0, "change": 0}

    def fun(x):
        return A @ x + d * np.maximum(x, 0.0) - b

    def jac(x):
        calls["jac"] += 1
        return A + np.diag(d * (x > 0))

    def jac_change(x, x_ref, *, max_rank=None):
        calls["change"] += 1
        idx = np.flatnonzero((x > 0) != (x_ref > 0))
        if max_rank is not None and idx.size > max_rank:
            return None
        U = np.eye(n)[:, idx]
        return U, (d[idx] * ((x[idx] > 0).astype(float) - (x_ref[idx] > 0)))[:, None] * U.T

    return fun, jac, jac_change, calls


def test_lowrank_newton_follows_the_lu_iterates_with_one_factorisation():
    fun, jac, jac_change, calls = _semismooth()
    x0 = np.zeros(120) - 0.5
    lu = hbcore.newton(fun, x0, jac=jac, options=hbcore.Newton(linear_solver="lu"))
    calls.update(jac=0, change=0)
    ws = RecycledLU()
    lr = hbcore.newton(fun, x0, jac=jac, jac_change=jac_change, options=hbcore.Newton(linear_solver="lowrank"),
                       workspace=ws)
    assert lu.success and lr.success and lr.n_iter == lu.n_iter >= 3
    assert np.abs(lr.x - lu.x).max() < 1e-12 and np.abs(fun(lr.x)).max() < 1e-10
    big = lu.residual_norms > 1e-8
    np.testing.assert_allclose(lr.residual_norms[big], lu.residual_norms[big], rtol=1e-8)
    # every step is an assembled Jacobian or a Woodbury solve; the first and the change of more
    # than n/4 = 30 signs (the second step) are assembled, the rest are Woodbury solves
    assert calls["jac"] == ws.n_factor == 2 and ws.n_update == lr.n_iter - 2 >= 1 and calls["change"] == lr.n_iter - 1
    # 'auto' with a jac_change takes the low-rank step from LOWRANK_MIN_UNKNOWNS, the LU below
    calls.update(jac=0, change=0)
    auto = hbcore.newton(fun, x0, jac=jac, jac_change=jac_change)
    assert auto.n_iter == lu.n_iter and calls["change"] == 0 and calls["jac"] == lu.n_iter  # n = 120 < 200
    # without jac_change 'lowrank' is the plain LU
    calls.update(jac=0, change=0)
    plain = hbcore.newton(fun, x0, jac=jac, options=hbcore.Newton(linear_solver="lowrank"))
    assert plain.n_iter == lu.n_iter and calls["jac"] == lu.n_iter


def test_a_change_above_the_rank_budget_assembles_the_full_jacobian():
    fun, jac, jac_change, calls = _semismooth(n=240, seed=3)
    x0 = np.full(240, -3.0)  # the first step flips ~half of the signs: far above n/4 = 60
    lr = hbcore.newton(fun, x0, jac=jac, jac_change=jac_change, options=hbcore.Newton(linear_solver="lowrank"))
    lu = hbcore.newton(fun, x0, jac=jac, options=hbcore.Newton(linear_solver="lu"))
    assert lr.success and lr.n_iter == lu.n_iter and np.abs(lr.x - lu.x).max() < 1e-12
    assert calls["jac"] >= 2  # the first step and at least the big change


def test_bad_linear_solver_names_the_argument_the_value_and_the_choices():
    with pytest.raises(ArgumentError, match=r"`linear_solver` must be one of \['auto', 'krylov', 'lowrank', 'lu'\], got 'woodbury'"):
        hbcore.Newton(linear_solver="woodbury")


# ----------------------------------------------------------- the problem's changed-sample detection
def _check_change(p, a, b, omega, rtol=1e-13):
    # the first call only switches the reference keeping on (nothing to compare with yet)
    assert p.jacobian_change(a, omega, a) is None
    Ja = p.jacobian(a, omega)
    uv = p.jacobian_change(b, omega, a)
    assert uv is not None
    U, V = uv
    D = p.jacobian(b, omega) - Ja
    assert np.abs(D - U @ V).max() <= rtol * np.abs(Ja).max()
    return U.shape[1]


def test_change_of_a_one_dof_dlft_law_has_the_rank_of_the_changed_samples():
    s = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[Clip(0.6)])
    basis = hbcore.FourierBasis(16)
    omega = 0.45
    sol = hbcore.solve(s, omega, basis)
    p = hbcore.HBProblem(s, basis)
    a = sol.coefficients.ravel()
    rng = np.random.default_rng(5)
    b = a + 2e-2 * rng.standard_normal(a.size)
    flips = np.count_nonzero(p.element_samples(a, omega)[0][2].d_balance != p.element_samples(b, omega)[0][2].d_balance)
    assert 0 < flips < basis.n_samples
    assert _check_change(p, a, b, omega) == flips  # one column per changed sample
    # no change: rank 0; the reference moved to b with the call above
    U, V = p.jacobian_change(b, omega, b)
    assert U.shape == (p.n_unknowns, 0) and V.shape == (0, p.n_unknowns)
    # not the kept reference, another frequency, or a rank budget exceeded: None
    assert p.jacobian_change(a, omega, a) is None
    assert p.jacobian_change(a, omega + 0.01, b) is None
    assert p.jacobian_change(a, omega, b, max_rank=flips - 1) is None


def test_change_on_several_dofs_matches_two_full_assemblies():
    """A balance law on one direction, local laws (two weights, a smooth one and a bilinear one) on others."""
    M = np.diag([1.0, 1.5, 0.7, 1.2])
    K = np.array([[2.0, -1.0, 0, 0], [-1.0, 2.5, -1.5, 0], [0, -1.5, 2.5, -1.0], [0, 0, -1.0, 1.0]])
    C = 0.05 * K + 0.02 * M
    w_bal = np.array([1.0, -0.5, 0.0, 0.0])
    w_loc = np.array([0.0, 0.0, 2.0, 1.0])  # orthogonal to w_bal: not coupled through B
    laws = [Clip(0.2, direction=w_bal), Bilinear(0.8, 0.1, direction=w_loc),
            hbcore.Nonlinearity("0.3*x**3", direction=[0.0, 0.0, 0.0, 1.0])]
    s = hbcore.System(M, C, K, forcing={"sin": {1: np.array([0.3, 0.0, 0.1, 0.0])}}, nonlinearities=laws)
    p = hbcore.HBProblem(s, hbcore.FourierBasis(5), sparse=False)
    omega = 0.83
    rng = np.random.default_rng(3)
    a = p.linear_solution(omega) + 0.1 * rng.standard_normal(p.n_unknowns)
    b = a + 0.05 * rng.standard_normal(p.n_unknowns)
    rank = _check_change(p, a, b, omega)
    assert rank > 0
    # the piecewise laws alone: their changes are a few samples, the rank stays small
    s2 = s.replace(nonlinearities=laws[:2])
    p2 = hbcore.HBProblem(s2, hbcore.FourierBasis(5), sparse=False)
    r2 = _check_change(p2, a, b, omega)
    assert 0 < r2 < 2 * 2 * p2.basis.n_samples // 2


def test_change_of_a_condensed_problem_matches_two_full_assemblies():
    n = 5
    chain = models.duffing_chain(n_dof=n, cubic_springs=[1], k3=0.5, force=0.4)
    w = np.eye(n)[4] - np.eye(n)[3]
    s = chain.replace(nonlinearities=(Clip(0.15, direction=w),))
    cp = hbcore.CondensedProblem(s, hbcore.FourierBasis(6))
    omega = 0.9
    rng = np.random.default_rng(7)
    y = cp.linear_solution(omega) + 0.05 * rng.standard_normal(cp.n_unknowns)
    z = y + 0.02 * rng.standard_normal(cp.n_unknowns)
    assert _check_change(cp, y, z, omega) > 0


def test_no_change_is_offered_where_the_factored_form_does_not_apply():
    law = hbcore.Nonlinearity("0.5*x**3", direction=np.eye(10)[9])
    chain = models.duffing_chain(n_dof=10, cubic_springs=[1], k3=0.5, force=0.4)
    s = chain.replace(nonlinearities=(law,))
    sp = hbcore.HBProblem(s, hbcore.FourierBasis(3), sparse=True)
    a = sp.linear_solution(0.8)
    sp.jacobian_change(a, 0.8, a)
    sp.jacobian(a, 0.8)
    assert sp.jacobian_change(a, 0.8, a) is None  # sparse assembly
    # a balance law coupled to a local law along its direction (the B-chain term is not factored)
    s = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}},
                      nonlinearities=[Clip(0.6), hbcore.Nonlinearity("0.2*x**3")])
    p = hbcore.HBProblem(s, hbcore.FourierBasis(4))
    a = p.linear_solution(0.5)
    p.jacobian_change(a, 0.5, a)
    p.jacobian(a, 0.5)
    assert p.jacobian_change(a, 0.5, a) is None


# ----------------------------------------------------------------------- exact friction sweeps
@pytest.mark.parametrize("nh", [100, 150])
def test_exact_friction_sweep_lowrank_lands_on_the_lu_states(nh):
    pytest.importorskip("hbcore_coulomb_pwm")
    from hbcore_coulomb_pwm import model

    system = model.torsional_oscillator(0.3, zeta=0.07, friction="exact")
    basis = hbcore.FourierBasis(nh)
    om = 0.38 + 0.01 * np.arange(4)
    lu = hbcore.frequency_response(system, om, basis, newton=hbcore.Newton(linear_solver="lu"))
    lr = hbcore.frequency_response(system, om, basis, newton=hbcore.Newton(linear_solver="lowrank"))
    assert lu.success and lr.success
    assert np.array_equal(lr.iterations, lu.iterations)
    assert np.abs(lr.coefficients - lu.coefficients).max() < 1e-12  # measured ~3e-16


def test_exact_friction_steps_at_one_point_are_woodbury_solves():
    pytest.importorskip("hbcore_coulomb_pwm")
    from hbcore_coulomb_pwm import model

    system = model.torsional_oscillator(0.3, zeta=0.07, friction="exact")
    basis = hbcore.FourierBasis(100)
    p = hbcore.HBProblem(system, basis)
    x0 = hbcore.solve(system, 0.39, basis).coefficients.ravel()
    ws = RecycledLU()
    res = newton_at(p, 0.40, x0, hbcore.Newton(), ws)  # 'auto': 201 unknowns, the low-rank step
    lu = newton_at(p, 0.40, x0, hbcore.Newton(linear_solver="lu"))
    assert res.success and res.n_iter == lu.n_iter >= 4
    assert np.abs(res.x - lu.x).max() < 1e-12
    # the problem keeps references from its first jacobian_change call (step 2) on: steps 1-2
    # are assembled, the others Woodbury solves
    assert ws.n_factor == 2 and ws.n_update == res.n_iter - 2 and ws.n_update_fail == 0
    again = newton_at(p, 0.41, res.x, hbcore.Newton(), ws)  # the next point: one assembly
    assert again.success and ws.n_factor == 3 and ws.n_update == res.n_iter - 2 + again.n_iter - 1


# ------------------------------------------------- the residual's linear part by its non-zeros
@pytest.mark.parametrize("n_dof, nh", [(1, 150), (4, 30)])
def test_linear_residual_by_csr_matches_the_dense_linear_jacobian(n_dof, nh):
    """From LINEAR_CSR_MIN_UNKNOWNS the residual applies J_lin as CSR: the same numbers as the dense product."""
    from hbcore.residual import LINEAR_CSR_MIN_UNKNOWNS

    if n_dof == 1:
        s = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[Clip(0.6)])
    else:  # a coupled chain: several non-zeros per row of every DOF block
        s = hbcore.System(np.diag(1.0 + 0.1 * np.arange(n_dof)), 0.02 * np.eye(n_dof) + 0.01 * np.ones((n_dof, n_dof)),
                          2.0 * np.eye(n_dof) - 0.5 * (np.eye(n_dof, k=1) + np.eye(n_dof, k=-1)),
                          forcing={"sin": {1: np.ones(n_dof)}}, nonlinearities=[Clip(0.3, direction=np.eye(n_dof)[0])])
    p = hbcore.HBProblem(s, hbcore.FourierBasis(nh), sparse=False)
    assert p.n_unknowns >= LINEAR_CSR_MIN_UNKNOWNS
    omega = 0.7
    a = np.random.default_rng(8).standard_normal(p.n_unknowns)
    dense = p.linear_jacobian(omega) @ a - p.forcing.ravel()
    R = p._linear_residual(a.reshape(p.n_dof, p.n_coef), omega).ravel()
    assert "Jr" in p._linear(omega)
    np.testing.assert_allclose(R, dense, rtol=0, atol=1e-14 * np.abs(dense).max())
    np.testing.assert_allclose(p.linear_force(a.reshape(p.n_dof, p.n_coef), omega).ravel(), dense + p.forcing.ravel(),
                               rtol=0, atol=1e-14 * np.abs(dense).max())
