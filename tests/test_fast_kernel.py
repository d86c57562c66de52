"""The evaluation kernel of the common case (hbcore/orbit/harmonic_fast.py) against the general path.

``HBProblem`` evaluates dense problems of one-DOF symbolic laws by :class:`ScalarKernel`; the
general assembly stays for everything else.  Both are run here on the same points.  On an FFT
basis (here Nh 60, K 256) the kernel does the same numpy operations in the same order: residual,
Jacobian, ``∂R/∂Ω`` and the evaluation records agree exactly.  On a dense-DFT basis (K <= 128)
:class:`DenseKernel` takes the same sums by other products (one matrix a frequency, the dense
analysis matrix): they agree to rounding, relative to the largest entry (measured maxima on
the cases below beside each tolerance).  The kernel's Jacobian and ``∂R/∂Ω`` are also checked
against central differences of its residual.
"""

import logging

import numpy as np
import pytest

import hbcore
from hbcore.elements import ElementForces
from hbcore.orbit.harmonic_fast import DenseKernel

# DenseKernel against the general path: max |difference| / max |entry| (measured on the cases below)
ROUNDING = {"residual": 5e-15,   # measured 5.1e-16
            # P(∂f/∂x') of tanh(v/1e-2): the partial amplifies the rounding of x' (measured 2.1e-14;
            # 2.1e-15 at the other points)
            "jacobian": 2e-13,
            "domega": 3e-15,     # measured 3.2e-16
            "a_loc": 0.0,        # measured 0 (the same products)
            "samples": 4e-15,    # measured 3.6e-16
            "coef": 5e-15,       # measured 5.3e-16
            # the partials' spectra: ∂f/∂x' of tanh(v/1e-2) amplifies the samples' rounding by
            # |v|/eps (measured 4.6e-13)
            "spectrum": 5e-12}


def _close(fast, x, y, what):
    """Exact on the FFT path; within ``ROUNDING[what]`` of the largest entry on the dense one."""
    if not isinstance(fast._fast, DenseKernel):
        np.testing.assert_array_equal(x, y)
        return
    x, y = np.asarray(x), np.asarray(y)
    assert x.shape == y.shape
    if y.size:
        assert np.max(np.abs(x - y)) <= ROUNDING[what] * np.max(np.abs(y))


def _systems():
    duffing = hbcore.System(1.0, 0.05, 1.0, forcing={"cos": {1: 0.18}},
                            nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    friction = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[
        hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.6 + 0.2*sin(phi)", params={"eps": 1e-2})])
    # two laws on one DOF (shared samples), a sampled Fourier load, a ∂f/∂Ω, a constant ∂f/∂x
    # and a law without x or x' dependence (no Jacobian block)
    mixed = hbcore.System(1.0, 0.05, 1.3, forcing={"sin": {1: 1.0}}, nonlinearities=[
        hbcore.Nonlinearity("0.1*x**3 + 0.05*x*v + 0.01*omega*x"),
        hbcore.Nonlinearity.product(v="tanh(v/eps)", q=[0.6, 0.1, 0.2], params={"eps": 1e-2}),
        hbcore.Nonlinearity("0.3*x + 0.1*cos(phi)"),
        hbcore.Nonlinearity("0.2*sin(phi)")])
    M = np.diag([1.0, 2.0])
    K = np.array([[2.0, -1.0], [-1.0, 1.5]])
    two_dof = hbcore.System(M, 0.02 * K + 0.01 * M, K, forcing={"cos": {1: [0.3, 0.1]}}, nonlinearities=[
        hbcore.Nonlinearity("0.5*x**3", direction=[0.0, 2.0]),
        hbcore.Nonlinearity("0.2*tanh(v/0.01) + cos(phi)*x", direction=[1.0, 0.0])])
    # the benchmarks' friction law: a time-invariant tanh, called through its kernel code (x' = Ω·w inside)
    tanh = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[
        hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.6", params={"eps": 1e-2}),
        hbcore.Nonlinearity("x**4 - 0.3*x**2*v + 2.5*v**3")])
    return {"duffing": duffing, "friction": friction, "mixed": mixed, "two_dof": two_dof, "tanh": tanh}


SYSTEMS = _systems()


def _pair(system, basis):
    fast = hbcore.HBProblem(system, basis)
    general = hbcore.HBProblem(system, basis)
    general._fast = None  # the general assembly on the same problem
    assert fast._fast is not None
    return fast, general


@pytest.mark.parametrize("name", sorted(SYSTEMS))
@pytest.mark.parametrize("nh, nu", [(3, 1), (10, 1), (4, 2), (60, 1)])
def test_kernel_equals_general_path(name, nh, nu):
    basis = hbcore.FourierBasis(nh, nu)
    fast, general = _pair(SYSTEMS[name], basis)
    rng = np.random.default_rng(3)
    for i in range(4):
        a = 0.3 * rng.standard_normal(fast.n_unknowns)
        omega = 0.7 + 0.2 * i
        for method in ("residual", "jacobian", "domega"):
            _close(fast, getattr(fast, method)(a, omega), getattr(general, method)(a, omega), method)
        # the records built on demand are the general path's
        for e, g in zip(fast.evaluations(a, omega), general.evaluations(a, omega)):
            assert e.kinds == g.kinds
            for field in ("a_loc", "samples", "coef", "spectrum"):
                _close(fast, getattr(e, field), getattr(g, field), field)
            for field in ("force", "d_x", "d_v", "d_omega"):
                x, y = getattr(e.forces, field), getattr(g.forces, field)
                assert (x is None) == (y is None)
                if x is not None:
                    # the law at samples within rounding (∂f/∂x' as the spectra: its steepness)
                    _close(fast, x, y, "spectrum")
        # an evaluation by the general entry points, then the kernel's at the same point
        _close(fast, fast.element_coefficients(a, omega + 0.01)[0], general.element_coefficients(a, omega + 0.01)[0],
               "coef")
        _close(fast, fast.jacobian(a, omega + 0.01), general.jacobian(a, omega + 0.01), "jacobian")


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_kernel_jacobian_and_domega_match_finite_differences(name):
    p = hbcore.HBProblem(SYSTEMS[name], hbcore.FourierBasis(8))
    assert p._fast is not None
    rng = np.random.default_rng(5)
    a = 0.4 * rng.standard_normal(p.n_unknowns)
    omega = 0.9
    J = p.jacobian(a, omega)
    n = p.n_unknowns

    def central(f, h):
        return (f(h) - f(-h)) / (2 * h)

    def richardson(f, h=1e-5):  # O(h⁴): the steep tanh(v/1e-2) needs it to resolve ~1e-11
        return (4 * central(f, h / 2) - central(f, h)) / 3

    fd = np.column_stack([richardson(lambda h, j=j: p.residual(a + h * np.eye(n)[j], omega)) for j in range(n)])
    # measured 1.6e-11 to 2.2e-11 of the largest entry
    assert np.max(np.abs(fd - J)) < 2e-10 * np.max(np.abs(J))
    dR = p.domega(a, omega)
    fd_om = richardson(lambda h: p.residual(a, omega + h))
    # measured 1.0e-11 to 2.2e-11 of the largest entry
    assert np.max(np.abs(fd_om - dR)) < 2e-10 * np.max(np.abs(dR))


@pytest.mark.parametrize("law, factors", [
    (hbcore.Nonlinearity("0.1*x**3"), (0.1, 0.3)),
    (hbcore.Nonlinearity("0.1*x**3 + 0.05*x*v + 0.01*omega*x"), (1.0, 1.0, 0.05, 0.01)),
    (hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.6", params={"eps": 1e-2}), (0.6, 60.0)),
    (hbcore.Nonlinearity("x**4 - 0.3*x**2*v + 2.5*v**3"), (1.0, 1.0, 1.0))])
def test_kernel_code_is_the_law_with_its_factors_pulled_out(law, factors):
    fn, live, fac = law.kernel_code()
    np.testing.assert_allclose(fac, factors, rtol=1e-15)
    rng = np.random.default_rng(0)
    x, w, omega = rng.standard_normal(64), 0.3 * rng.standard_normal(64), 1.3
    ref = law._compiled.partials(x, omega * w, 0.0, omega, [law.params[k] for k in law.param_names])
    for g, k, c in zip(fn(x, w, omega), live, fac):
        # the same expressions to rounding: measured 0 to 1.8e-16 of the largest value
        assert np.max(np.abs(c * g - ref[k])) <= 2e-15 * np.max(np.abs(ref[k]))
    # a law with load phase or a constant partial keeps the other path
    assert hbcore.Nonlinearity("0.3*x + 0.1*cos(phi)").kernel_code() is None
    assert hbcore.Nonlinearity("0.3*x + v**3").kernel_code() is None
    assert hbcore.Nonlinearity("k*x**3", params={"k": 0.0}).kernel_code() is None


def test_kernel_codes_of_a_parameter_map_are_kept_to_a_bound():
    """A compiled law is shared by every element of its expression: a map over its parameter makes
    a new kernel code at every value, and the law keeps the last KERNEL_CODES_KEPT of them; each
    code, new or evicted and rebuilt, is the law at its own value (the factor is k·3 of 3k·x²)."""
    from hbcore import compile as hbcompile

    values = np.linspace(0.05, 0.5, 3 * hbcompile.KERNEL_CODES_KEPT)
    x = np.linspace(-1.0, 1.0, 7)
    law = None
    for k in list(values) + [values[0]]:  # the first value again, after its eviction
        law = hbcore.Nonlinearity("k*x**3", params={"k": float(k)})
        fn, live, fac = law.kernel_code()
        out = dict(zip(live, (c * g for g, c in zip(fn(x, 0 * x, 1.0), fac))))
        # measured 0 over the 48 values (a rounding apart would be <= 1.7e-16 here)
        assert np.max(np.abs(out[0] - k * x**3)) <= 1e-15 and np.max(np.abs(out[1] - 3 * k * x**2)) <= 1e-15
    assert len(law._compiled._kernel) == hbcompile.KERNEL_CODES_KEPT


class _Cubic(hbcore.Element):
    """A user element with its own evaluate: the general path."""

    def evaluate(self, x, v, grid, balance=None):
        return ElementForces(0.1 * x**3, d_x=0.3 * x**2)


class _Logged(hbcore.Nonlinearity):
    """A symbolic law whose evaluate is overridden: the general path (it must see every call)."""

    calls = 0

    def evaluate(self, x, v, grid, balance=None):
        type(self).calls += 1
        return super().evaluate(x, v, grid, balance)


def test_kernel_chosen_only_for_what_it_covers():
    basis = hbcore.FourierBasis(5)
    assert hbcore.HBProblem(SYSTEMS["duffing"], basis)._fast is not None
    assert hbcore.HBProblem(SYSTEMS["duffing"], basis, sparse=True)._fast is None
    user = SYSTEMS["duffing"].replace(nonlinearities=(_Cubic(),))
    assert hbcore.HBProblem(user, basis)._fast is None
    logged = hbcore.HBProblem(SYSTEMS["duffing"].replace(nonlinearities=(_Logged("0.1*x**3"),)), basis)
    assert logged._fast is None
    logged.residual(np.full(basis.n_coef, 0.1), 1.0)
    assert _Logged.calls == 1
    # a law on two DOFs at once (a direction with two non-zeros): the general path
    M = np.eye(2)
    spread = hbcore.System(M, 0.1 * M, M, forcing={"cos": {1: [0.3, 0.1]}},
                           nonlinearities=[hbcore.Nonlinearity("0.5*x**3", direction=[1.0, -1.0])])
    assert hbcore.HBProblem(spread, basis)._fast is None
    # and the user element's answers are the kernel's for the same law
    a = 0.3 * np.random.default_rng(0).standard_normal(basis.n_coef)
    kernel = hbcore.HBProblem(SYSTEMS["duffing"], basis)
    _close(kernel, kernel.residual(a, 1.1), hbcore.HBProblem(user, basis).residual(a, 1.1), "residual")


def test_kernel_nonfinite_values_warn_once_and_reach_the_residual(caplog):
    law = hbcore.Nonlinearity("sqrt(x + 0.5)")
    system = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 0.5}}, nonlinearities=[law])
    p = hbcore.HBProblem(system, hbcore.FourierBasis(4))
    assert p._fast is not None
    a = np.zeros(p.n_unknowns)
    a[2] = 2.0  # x dips below -0.5: the law is undefined there
    with caplog.at_level(logging.WARNING, logger="hbcore"), np.errstate(invalid="ignore"):
        r1 = p.residual(a, 1.0)
        a[2] = 3.0
        r2 = p.residual(a, 1.0)
    assert not np.all(np.isfinite(r1)) and not np.all(np.isfinite(r2))
    warned = [r for r in caplog.records if "sqrt" in r.getMessage() and "NONFINITE" in r.getMessage()]
    assert len(warned) == 1
    a[2] = 0.2
    assert np.all(np.isfinite(p.residual(a, 1.0)))


def test_kernel_evaluations_follow_the_point_not_the_callers_array():
    p = hbcore.HBProblem(SYSTEMS["friction"], hbcore.FourierBasis(6))
    general = hbcore.HBProblem(SYSTEMS["friction"], hbcore.FourierBasis(6))
    general._fast = None
    a = 0.2 * np.random.default_rng(1).standard_normal(p.n_unknowns)
    kept = a.copy()
    p.residual(a, 0.8)
    a += 1.0  # the caller reuses its array: ∂R/∂Ω at the cached point is that of `kept`
    _close(p, p.domega(kept, 0.8), general.domega(kept, 0.8), "domega")
    _close(p, p.jacobian(kept, 0.8), general.jacobian(kept, 0.8), "jacobian")
