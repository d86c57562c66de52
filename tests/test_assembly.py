"""The one generic Jacobian assembly: finite-difference checks, sparse/dense choice, size guards."""

import numpy as np
import pytest
import scipy.sparse
import sympy

import hbcore
from hbcore import models
from hbcore.compile import compile_law


class BalanceTanh(hbcore.Element):
    """A smooth law on the balance force ``B``: ``F·tanh((B + εp·v + c·x)/F)`` (FD-checkable)."""

    uses_balance_force = True

    def __init__(self, direction=None, F=0.3, penalty=2.0, c=0.3):
        self.direction = None if direction is None else np.asarray(direction, dtype=float)
        self.F, self.penalty, self.c = F, penalty, c

    def evaluate(self, x, v, grid, balance=None):
        z = (balance + self.penalty * v + self.c * x) / self.F
        d = 1.0 - np.tanh(z) ** 2
        return hbcore.ElementForces(self.F * np.tanh(z), d_x=self.c * d, d_v=self.penalty * d, d_balance=d)


class Clip(hbcore.Element):
    """Set-valued Coulomb contact by DLFT, ``λ = clip(B + εp·v, −F, F)`` (a user law, not the plugin's)."""

    uses_balance_force = True

    def __init__(self, F, direction=None, penalty=10.0):
        self.F, self.penalty = F, penalty
        self.direction = None if direction is None else np.asarray(direction, dtype=float)

    def evaluate(self, x, v, grid, balance=None):
        pred = balance + self.penalty * v
        inside = (np.abs(pred) < self.F).astype(float)
        return hbcore.ElementForces(np.clip(pred, -self.F, self.F), d_v=self.penalty * inside, d_balance=inside)


def _fd(problem, a, omega, h=1e-6):
    return np.column_stack([(problem.residual(a + h * e, omega) - problem.residual(a - h * e, omega)) / (2 * h)
                            for e in np.eye(a.size)])


def _dense(J):
    return J.toarray() if scipy.sparse.issparse(J) else J


@pytest.mark.parametrize("sparse", [False, True])
def test_balance_and_local_elements_with_overlapping_directions_match_fd(sparse):
    """Balance element along a 2-DOF direction, a local law overlapping it, non-unit weights."""
    M = np.diag([1.0, 1.5, 0.7])
    K = np.array([[2.0, -1.0, 0.0], [-1.0, 2.5, -1.5], [0.0, -1.5, 1.5]])
    C = 0.05 * K + 0.02 * M
    w_bal = np.array([1.0, -0.5, 0.0])
    cubic = hbcore.Nonlinearity("0.4*x**3 + 0.1*x*v", direction=[0.0, 2.0, 1.0])
    tanh = hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.2 + 0.05*cos(phi)", params={"eps": 0.3},
                                       direction=[0.0, 0.0, 1.0])
    s = hbcore.System(M, C, K, forcing={"sin": {1: np.array([0.3, 0.0, 0.1])}},
                      nonlinearities=[BalanceTanh(w_bal), cubic, tanh])
    p = hbcore.HBProblem(s, hbcore.FourierBasis(4), sparse=sparse)
    omega = 0.83
    a = p.linear_solution(omega) + 0.1 * np.random.default_rng(3).standard_normal(p.n_unknowns)
    J = _dense(p.jacobian(a, omega))
    assert np.max(np.abs(J - _fd(p, a, omega))) <= 2e-8 * np.max(np.abs(J))


def test_one_dof_balance_law_with_non_unit_direction_matches_fd():
    s = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}, "const": 0.1},
                      nonlinearities=[BalanceTanh([2.0], F=0.5)])
    p = hbcore.HBProblem(s, hbcore.FourierBasis(6, subharmonic=2))
    omega = 0.6
    a = p.linear_solution(omega) + 0.05 * np.random.default_rng(4).standard_normal(p.n_unknowns)
    J = p.jacobian(a, omega)
    assert np.max(np.abs(J - _fd(p, a, omega))) <= 2e-8 * np.max(np.abs(J))


def _away_from_switches(problem, a, omega, h):
    """True if no sample's DLFT prediction is within the finite-difference reach of ±F."""
    (x, v, forces), = problem.element_samples(a, omega)
    e = problem.elements[0]
    # |∂pred/∂a| <= penalty·|∂v/∂a| + |∂B/∂a|: bounded by a generous multiple of the norms
    reach = 10 * h * (e.penalty * (1 + omega * problem.basis.n_freq) + np.abs(problem.linear_jacobian(omega)).sum(1).max())
    pred = problem._evaluate(a, omega)[2][0].balance + e.penalty * v
    return np.min(np.abs(np.abs(pred) - e.F)) > reach


def test_dlft_element_through_the_generic_path_matches_fd():
    """A set-valued law written by a user (not the plugin) gets the exact Jacobian at a generic point."""
    s = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[Clip(0.6)])
    basis = hbcore.FourierBasis(8)
    omega = 0.45
    sol = hbcore.solve(s, omega, basis)
    assert sol.success
    p = hbcore.HBProblem(s, basis)
    rng = np.random.default_rng(5)
    h = 1e-8
    for _ in range(20):  # a generic point: no sample on the friction limit within the FD reach
        a = sol.coefficients.ravel() + 1e-2 * rng.standard_normal(p.n_unknowns)
        if _away_from_switches(p, a, omega, h):
            break
    else:
        pytest.fail("no generic point found")
    inside = p.element_samples(a, omega)[0][2].d_balance
    assert 0 < inside.sum() < inside.size  # the point sticks at some samples and slips at others
    J = p.jacobian(a, omega)
    assert np.max(np.abs(J - _fd(p, a, omega, h))) <= 1e-6 * np.max(np.abs(J))


def test_dlft_element_in_a_chain_matches_fd_sparse_and_condensed():
    n = 5
    chain = models.duffing_chain(n_dof=n, cubic_springs=[1], k3=0.5, force=0.4)
    w = np.eye(n)[4] - np.eye(n)[3]
    s = chain.replace(nonlinearities=chain.nonlinearities + (BalanceTanh(w),))
    basis = hbcore.FourierBasis(3)
    omega = 0.9
    dense = hbcore.HBProblem(s, basis, sparse=False)
    sparse = hbcore.HBProblem(s, basis, sparse=True)
    a = dense.linear_solution(omega) + 0.05 * np.random.default_rng(6).standard_normal(dense.n_unknowns)
    Jd = dense.jacobian(a, omega)
    np.testing.assert_allclose(sparse.jacobian(a, omega).toarray(), Jd, rtol=0, atol=1e-13 * np.abs(Jd).max())
    assert np.max(np.abs(Jd - _fd(dense, a, omega))) <= 2e-8 * np.abs(Jd).max()
    cp = hbcore.CondensedProblem(s, basis)
    y = cp.linear_solution(omega) + 0.05 * np.random.default_rng(7).standard_normal(cp.n_unknowns)
    Jc = cp.jacobian(y, omega)
    assert np.max(np.abs(Jc - _fd(cp, y, omega))) <= 2e-8 * np.abs(Jc).max()


# ------------------------------------------------------------------------------- sparse or dense
def test_sparse_or_dense_follows_the_assembled_sparsity_not_the_storage():
    basis = hbcore.FourierBasis(50)
    law = hbcore.Nonlinearity("0.5*x**3", direction=np.eye(10)[9])
    chain = models.linear_chain(n_dof=10).replace(nonlinearities=(law,))
    dense_chain = chain.dense()
    assert not dense_chain.is_sparse
    # 1010 unknowns, a tridiagonal linear part and one 101x101 block: sparse though declared dense
    assert hbcore.HBProblem(dense_chain, basis).sparse
    assert hbcore.HBProblem(chain.sparse(), basis).sparse
    # a small sparse-declared system, or one whose Jacobian is mostly filled, is assembled dense
    assert not hbcore.HBProblem(chain.sparse(), hbcore.FourierBasis(5)).sparse
    full = np.ones(10) / np.sqrt(10)
    filled = dense_chain.replace(nonlinearities=(hbcore.Nonlinearity("0.5*x**3", direction=full),))
    assert not hbcore.HBProblem(filled, basis).sparse
    one = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[Clip(0.3)])
    assert not hbcore.HBProblem(one, hbcore.FourierBasis(300)).sparse
    # both assemblies give the same matrix
    p_s = hbcore.HBProblem(dense_chain, hbcore.FourierBasis(6), sparse=True)
    p_d = hbcore.HBProblem(dense_chain, hbcore.FourierBasis(6), sparse=False)
    a = 0.1 * np.random.default_rng(8).standard_normal(p_s.n_unknowns)
    np.testing.assert_allclose(p_s.jacobian(a, 1.1).toarray(), p_d.jacobian(a, 1.1), rtol=0, atol=1e-13)


# ------------------------------------------------------------------------------- size guards
def _table_bytes(basis):
    return sum(v.nbytes for v in vars(basis).values() if isinstance(v, np.ndarray))


def test_fourier_tables_grow_linearly_with_the_harmonic_count():
    small, large = hbcore.FourierBasis(1000), hbcore.FourierBasis(4000)
    ratio = _table_bytes(large) / _table_bytes(small)
    assert 3.5 < ratio < 4.5  # O(H): 4x the harmonics, 4x the bytes (O(H²) would be 16x)
    assert _table_bytes(hbcore.FourierBasis(5000)) < 5e6  # was 0.69 GB with (H, H) index tables


def test_product_matrix_unchanged_by_the_o_h_tables():
    """Against the definition: column j of P(g) is to_frequency(g · to_time(e_j)), aliasing included."""
    rng = np.random.default_rng(9)
    for nh, nu, k in ((7, 1, 15), (6, 2, 25), (20, 1, None)):
        b = hbcore.FourierBasis(nh, nu, k)
        g = rng.standard_normal((2, b.n_samples))
        P = b.product_matrix(g)
        E = np.eye(b.n_coef)
        for i in range(2):
            np.testing.assert_allclose(P[i], b.to_frequency(g[i] * b.to_time(E)).T, rtol=0, atol=1e-14)
        perm = np.arange(b.n_coef)
        perm[1::2] += 1
        perm[2::2] -= 1
        np.testing.assert_array_equal(b.product_matrix_from_rfft(b.half_spectrum(g), swap=True), P[..., perm])
        # the full FFT spectrum gives the same matrix (the dense DFT of small K agrees to rounding)
        spec = np.fft.rfft(g, axis=-1).view(float)
        np.testing.assert_allclose(b.product_matrix_from_rfft(spec, swap=True), P[..., perm], rtol=0, atol=1e-14)


def test_memory_guard_names_the_argument_and_the_estimate(monkeypatch):
    with pytest.raises(hbcore.DeclarationError, match=r"`n_harmonics` = 1000000000.*needs about"):
        hbcore.FourierBasis(10**9)
    monkeypatch.setenv("HBCORE_MAX_MEMORY", "1e8")
    s = hbcore.System(np.eye(3), 0.1 * np.eye(3), np.eye(3), forcing={"sin": {1: np.ones(3)}},
                      nonlinearities=[hbcore.Nonlinearity("x**3", direction=np.ones(3))])
    with pytest.raises(hbcore.DeclarationError, match=r"n_harmonics = 500 .*n_dof = 3.*3003 unknowns.*needs about 433 MB"):
        hbcore.HBProblem(s, hbcore.FourierBasis(500))
    hbcore.HBProblem(s, hbcore.FourierBasis(20))  # 123 unknowns fit
    monkeypatch.setenv("HBCORE_MAX_MEMORY", "lots")
    with pytest.raises(hbcore.DeclarationError, match="HBCORE_MAX_MEMORY"):
        hbcore.FourierBasis(3)


# ------------------------------------------------------------------------------- law wrapper
def test_compiled_law_computes_no_zero_partial():
    x, v = sympy.symbols("x v", real=True)
    law = compile_law(sympy.tanh(v / 3) + 2 * x)
    assert law.zero == (False, False, True)
    xs, vs = np.linspace(-1, 1, 8), np.linspace(0, 2, 8)
    f, fx, fv, fo = law.partials(xs, vs, 0.0, 1.0, [])
    assert fo is None
    np.testing.assert_array_equal(fx, np.full(8, 2.0))  # a constant partial, filled
    np.testing.assert_allclose(fv, (1 - np.tanh(vs / 3) ** 2) / 3, rtol=1e-15)
    np.testing.assert_allclose(f, np.tanh(vs / 3) + 2 * xs, rtol=1e-15)
    # the broadcasting form keeps its contract
    assert [o.shape for o in law(xs, vs, 0.0, 1.0, [])] == [(8,)] * 4


def test_newton_does_not_call_a_tiny_scale_solution_stagnated():
    """Ω = 1.4e22: the answer is ~5e-45; the first step from a warm start of size 2e-28 lands on 0."""
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}})
    b = hbcore.FourierBasis(1)
    p = hbcore.HBProblem(s, b)
    w1, w2 = 6.4752574267391e13, 1.3658058726240753e22
    x1 = hbcore.solve(s, w1, b).coefficients.ravel()
    r = hbcore.newton(lambda a: p.residual(a, w2), x1, jac=lambda a: p.jacobian(a, w2))
    assert r.success, r.status
    np.testing.assert_allclose(r.x[2], -1 / (w2**2 - 1), rtol=1e-12)  # cos amplitude, closed form
    assert r.n_iter == 2


def test_element_forces_stays_a_frozen_dataclass():
    """ElementForces has its own (cheaper) __init__ but the dataclass contract: positional and
    keyword construction, defaults None, frozen, replace, equality by fields."""
    import dataclasses

    f = np.arange(3.0)
    a = hbcore.ElementForces(f, None, 2 * f, d_balance=f)
    assert [fl.name for fl in dataclasses.fields(a)] == ["force", "d_x", "d_v", "d_omega", "d_balance",
                                                         "tangent_x", "tangent_v"]
    assert a.d_x is None and a.d_omega is None and a.tangent_v is None and not a.has_tangent
    assert np.array_equal(a.d_v, 2 * f) and a.d_balance is f
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.force = f
    b = dataclasses.replace(a, tangent_x=np.eye(3))
    assert b.has_tangent and b.d_v is a.d_v
    assert hbcore.ElementForces(force=1.0) == hbcore.ElementForces(1.0)
    with pytest.raises(TypeError):
        hbcore.ElementForces()


def test_broadcast_column_factors_are_bounded_in_memory():
    """Jacobian column factors are kept broadcast over the rows (faster scaling) only while small:
    never for n_coef > FULL_FACTOR_MAX_COEF or more than FULL_FACTOR_MAX_ENTRIES entries."""
    from hbcore import residual as R

    small = R._full_factor(np.arange(21.0))
    assert small.shape == (21, 21) and np.array_equal(small[7], np.arange(21.0))
    rows = np.ones((3, 21))
    assert R._full_factor(rows).shape == (3, 21, 21)
    wide = np.ones(R.FULL_FACTOR_MAX_COEF + 2)
    assert R._full_factor(wide) is wide
    many = np.ones((R.FULL_FACTOR_MAX_ENTRIES // 101 ** 2 + 1, 101))  # one factor row per coupled DOF
    assert R._full_factor(many) is many
