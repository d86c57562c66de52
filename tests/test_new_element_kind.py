"""A new element written by a plugin (tests/_polynomial_spring.py) works in every discretisation
through the one element assembly, without a change to any of them: closed form, analytic-vs-FD
Jacobian, time integration, Floquet by two methods, the torus, the plugin registry."""

import numpy as np
import pytest

import hbcore
import _polynomial_spring as plugin
from hbcore.orbit import assembly
from _polynomial_spring import PolynomialSpring

K3, K5 = 0.4, 0.1


def system(force, damping=0.0):
    return hbcore.System(1.0, damping, 1.0, forcing={"cos": {1: force}},
                         nonlinearities=[PolynomialSpring([0.0, 0.0, K3, 0.0, K5])])


def symbolic(force, damping=0.0):
    return hbcore.System(1.0, damping, 1.0, forcing={"cos": {1: force}},
                         nonlinearities=[hbcore.Nonlinearity(f"{K3}*x**3 + {K5}*x**5")])


def test_one_harmonic_is_the_closed_form_backbone_relation():
    """x'' + x + k3x³ + k5x⁵ = F cos ωτ, x = A cos ωτ: F = A(1 − ω²) + ¾k3A³ + ⅝k5A⁵ (cos⁵ has
    10/16 cos)."""
    A, omega = 0.6, 1.3
    F = A * (1 - omega**2) + 0.75 * K3 * A**3 + 0.625 * K5 * A**5
    sol = hbcore.solve(system(F), omega, hbcore.FourierBasis(1), x0=np.array([0.0, 0.0, 0.9 * A]))
    assert sol.success
    a0, s1, c1 = np.ravel(sol.coefficients)
    assert abs(c1 - A) < 1e-15 and abs(s1) < 1e-16 and abs(a0) < 1e-16  # measured 1.1e-16, 2.5e-18, 0


def test_many_harmonics_agree_with_the_same_law_declared_symbolically():
    b = hbcore.FourierBasis(9)
    mine = hbcore.solve(system(0.3, 0.05), 1.4, b)
    ref = hbcore.solve(symbolic(0.3, 0.05), 1.4, b)
    assert mine.success and ref.success
    np.testing.assert_allclose(mine.coefficients, ref.coefficients, atol=1e-15)  # measured 3e-20 (round-off apart)


def test_analytic_jacobian_matches_central_differences():
    p = hbcore.HBProblem(system(0.3, 0.05), hbcore.FourierBasis(5))
    a = 0.3 * np.random.default_rng(2).standard_normal(p.n_unknowns)
    J = p.jacobian(a, 1.2, dense=True)
    h = 1e-6
    fd = np.column_stack([(p.residual(a + h * e, 1.2) - p.residual(a - h * e, 1.2)) / (2 * h)
                          for e in np.eye(p.n_unknowns)])
    np.testing.assert_allclose(J, fd, atol=5e-9)  # measured 8.6e-10


def test_time_integration_reaches_the_harmonic_balance_orbit():
    """simulate() integrates the element's time-domain law (the same object) with solve_ivp."""
    s = system(0.3, 0.05)
    sim = hbcore.simulate(s, 1.4)
    hb = hbcore.solve(s, 1.4, hbcore.FourierBasis(15))
    assert sim.success and hb.success
    assert float(np.ravel(sim.rms)[0]) == pytest.approx(float(np.ravel(hb.rms)[0]), rel=1e-10)  # measured 1.3e-11


def test_hill_and_monodromy_give_the_same_multipliers():
    s = system(0.3, 0.05)
    sol = hbcore.solve(s, 1.4, hbcore.FourierBasis(9))
    hill = hbcore.floquet(sol.problem, sol.coefficients, 1.4, method="hill")
    mono = hbcore.floquet(sol.problem, sol.coefficients, 1.4, method="monodromy")
    np.testing.assert_allclose(np.sort_complex(hill.multipliers), np.sort_complex(mono.multipliers),
                               atol=2e-12)  # measured 1.7e-13


def test_the_torus_sees_it_as_the_symbolic_law():
    w = (1.0, np.sqrt(2.0))
    forcing = {"cos": {(1, 0): 0.2, (0, 1): 0.2}}
    mine = hbcore.solve_quasiperiodic(system(0.0, 0.1).replace(forcing=forcing), w, hbcore.TorusBasis((4, 4)))
    ref = hbcore.solve_quasiperiodic(symbolic(0.0, 0.1).replace(forcing=forcing), w, hbcore.TorusBasis((4, 4)))
    assert mine.success and ref.success
    np.testing.assert_allclose(mine.coefficients, ref.coefficients, atol=1e-15)  # measured 1.1e-16


def test_the_plugin_registers_the_element():
    pm = hbcore.make_plugin_manager(load_entrypoints=False, plugins=[plugin])
    assert hbcore.get_registry("elements", pm)["polynomial_spring"] is PolynomialSpring


def test_a_registered_element_kind_is_what_the_discretisations_branch_on():
    """A new element kind is one adapter in hbcore/orbit/assembly.py: a law that does not set
    ``uses_balance_force`` but whose kind, registered by a plugin, takes the balance force is
    assembled by harmonic balance exactly as the flagged law (residual and Jacobian bit for bit),
    and the local stability methods refuse it alike."""
    from hbcore.orbit import assembly
    from hbcore_coulomb_pwm.friction import ExactCoulomb

    class Unflagged(ExactCoulomb):
        uses_balance_force = False

    class BalanceByKind(assembly.ElementKind):
        name, balance = "balance by its kind", True

        @staticmethod
        def matches(element):
            return isinstance(element, Unflagged)

    assert assembly.kind_of(Unflagged(0.5)).name == "law"  # before the registration: a plain law
    assembly.register_kind(BalanceByKind())
    assert assembly.kind_of(Unflagged(0.5)).balance and assembly.kind_of(ExactCoulomb(0.5)).name == "balance"

    def problem(element):
        s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}}, nonlinearities=[element])
        return hbcore.HBProblem(s, hbcore.FourierBasis(7))

    flagged, by_kind = problem(ExactCoulomb(0.5)), problem(Unflagged(0.5))
    a = np.random.default_rng(3).standard_normal(flagged.n_unknowns)
    assert np.array_equal(flagged.residual(a, 1.1), by_kind.residual(a, 1.1))
    assert np.array_equal(flagged.jacobian(a, 1.1, dense=True), by_kind.jacobian(a, 1.1, dense=True))
    with pytest.raises(hbcore.DeclarationError, match="balance force"):
        hbcore.Monodromy().multipliers(by_kind, a, 1.1)


class TabulatedSpring(hbcore.Element):
    """A plugin's element with a contract of its own: ``spring(x) -> (f, df/dx)`` (a memoryless
    spring on ``wᵀq``); its ``evaluate`` is not the way in, its kind's adapter is."""

    time_varying = False

    def __init__(self, k3, k5):
        self.k3, self.k5 = k3, k5

    def spring(self, x):
        return self.k3 * x**3 + self.k5 * x**5, 3 * self.k3 * x**2 + 5 * self.k5 * x**4

    def evaluate(self, x, v, grid, balance=None):
        raise AssertionError("a discretisation called the element instead of its kind's adapter")

    def required_samples(self, basis):
        return basis.required_samples(5)


class SpringKind(assembly.ElementKind):
    """The one adapter the new kind needs (hbcore/orbit/assembly.py's contract)."""

    name = "spring table"

    @staticmethod
    def matches(element):
        return isinstance(element, TabulatedSpring)

    def evaluator(self, element):
        def evaluate(x, v, grid, balance=None):
            f, df = element.spring(np.asarray(x, dtype=float))
            return hbcore.ElementForces(f, d_x=df)

        return evaluate


@pytest.fixture
def spring_kind(monkeypatch):
    monkeypatch.setattr(assembly, "_KINDS", list(assembly._KINDS))  # the registration ends with the test
    return assembly.register_kind(SpringKind())


def test_an_element_kind_is_one_adapter_that_every_discretisation_uses(spring_kind):
    """Harmonic balance (residual, Jacobian), the torus, the monodromy method and time
    integration reach the element only through its kind's evaluator: they give the symbolic law's
    numbers, and the element's own ``evaluate`` (which raises) is never called."""
    table = hbcore.System(1.0, 0.05, 1.0, forcing={"cos": {1: 0.3}}, nonlinearities=[TabulatedSpring(K3, K5)])
    ref = symbolic(0.3, 0.05)
    b = hbcore.FourierBasis(9)
    p, q = hbcore.HBProblem(table, b), hbcore.HBProblem(ref, b)
    a = 0.3 * np.random.default_rng(4).standard_normal(p.n_unknowns)
    # measured 1.1e-15 of entries up to 82 (the symbolic law on the small-problem kernel: its dense
    # analysis and synthesis products against the general path's FFT)
    np.testing.assert_allclose(p.residual(a, 1.4), q.residual(a, 1.4), rtol=0, atol=1e-14)
    np.testing.assert_allclose(p.jacobian(a, 1.4, dense=True), q.jacobian(a, 1.4, dense=True), rtol=0,
                               atol=1e-14)  # measured 1.8e-15 (x³, x⁵ evaluated apart)
    sol, sref = hbcore.solve(table, 1.4, b), hbcore.solve(ref, 1.4, b)
    assert sol.success and abs(sol.coefficients - sref.coefficients).max() < 1e-15  # measured 1e-25 (coefficients ~0.5: round-off)
    mono = hbcore.floquet(sol.problem, sol.coefficients, 1.4, method="monodromy")
    hill = hbcore.floquet(sref.problem, sref.coefficients, 1.4, method="hill")
    np.testing.assert_allclose(np.sort_complex(mono.multipliers), np.sort_complex(hill.multipliers),
                               atol=2e-12)  # measured 1.7e-13
    sim = hbcore.simulate(table, 1.4)
    assert sim.success and float(np.ravel(sim.rms)[0]) == pytest.approx(float(np.ravel(sol.rms)[0]), rel=1e-10)  # measured 1.4e-11
    w = (1.0, np.sqrt(2.0))
    forcing = {"cos": {(1, 0): 0.2, (0, 1): 0.2}}
    tor = hbcore.solve_quasiperiodic(table.replace(forcing=forcing, damping=0.1), w, hbcore.TorusBasis((4, 4)))
    tref = hbcore.solve_quasiperiodic(ref.replace(forcing=forcing, damping=0.1), w, hbcore.TorusBasis((4, 4)))
    assert tor.success and abs(tor.coefficients - tref.coefficients).max() < 1e-15  # measured 1.1e-16
