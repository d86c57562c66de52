"""Problems of a family of systems built on the last one's structure (issues 21, 22).

``HBProblem.for_system`` and :class:`hbcore.orbit.family.SystemProblems` share what depends on
the structure alone (the basis's derivative matrix, the Kronecker pattern of the linear part,
the element plans of the same element objects) and rebuild the rest.  The reference is the
problem built from scratch, ``HBProblem(system, basis)``: residual, Jacobian and ``∂R/∂Ω`` must
be the same bit for bit, whether the structure is reused or a change of structure (a coupling
that vanishes, an element added) makes the build start over; and a bifurcation curve, a
response and a limit-cycle branch in a callable family are the same with the reuse on and off.
"""

import types

import numpy as np
import pytest

import hbcore
import hbcore.orbit.family as family_module
from hbcore.orbit.family import SystemProblems
from hbcore.orbit.harmonic import HBProblem


class BalanceTanh(hbcore.Element):
    """A smooth law on the balance force (its plan's columns follow the matrices)."""

    uses_balance_force = True

    def __init__(self, direction=None, F=0.3):
        self.direction = None if direction is None else np.asarray(direction, dtype=float)
        self.F = F

    def evaluate(self, x, v, grid, balance=None):
        z = (balance + 2.0 * v + 0.3 * x) / self.F
        d = 1.0 - np.tanh(z) ** 2
        return hbcore.ElementForces(self.F * np.tanh(z), d_x=0.3 * d, d_v=2.0 * d, d_balance=d)


CUBIC = hbcore.Nonlinearity("0.3*x**3 + 0.05*x*v", direction=[1.0, 0.0])
TANH = hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.2 + 0.05*cos(phi)", params={"eps": 0.3},
                                   direction=[0.0, 1.0])
BAL = BalanceTanh(direction=[1.0, -1.0])


def two_dof(lam, elements=(CUBIC, TANH), coupling=None):
    """A 2-DOF chain whose stiffness, damping and forcing depend on λ (coupling: k₁₂ = coupling(λ))."""
    k12 = -0.5 * (1.0 + lam) if coupling is None else coupling(lam)
    K = np.array([[2.0 + lam, k12], [k12, 1.5]])
    C = np.array([[0.05 + 0.01 * lam, 0.0], [0.0, 0.04]])
    return hbcore.System(mass=np.diag([1.0, 1.0 + 0.1 * lam]), damping=C, stiffness=K,
                         forcing={"cos": {1: [0.3 * (1.0 + lam), 0.0]}, "sin": {2: [0.0, 0.05]}},
                         nonlinearities=list(elements))


def _same_problem(p, q, n_dof):
    """Residual, dense Jacobian and ∂R/∂Ω of ``p`` and ``q`` bit for bit at two points."""
    rng = np.random.default_rng(7)
    for omega in (0.8, 1.3):
        x = 0.4 * rng.normal(size=p.n_unknowns)
        np.testing.assert_array_equal(p.residual(x, omega), q.residual(x, omega))
        np.testing.assert_array_equal(p.jacobian(x, omega, dense=True), q.jacobian(x, omega, dense=True))
        np.testing.assert_array_equal(p.domega(x, omega), q.domega(x, omega))
    np.testing.assert_array_equal(p.forcing, q.forcing)
    assert p.residual_scale == q.residual_scale and p.basis == q.basis and p.n_dof == q.n_dof == n_dof


@pytest.mark.parametrize("elements", [(CUBIC, TANH), (CUBIC, BAL), ()], ids=["laws", "balance", "linear"])
def test_for_system_is_the_problem_built_from_scratch(elements):
    basis = hbcore.FourierBasis(5)
    template = HBProblem(two_dof(0.0, elements), basis)
    for lam in (0.3, -0.2):
        sysl = two_dof(lam, elements)
        built = template.for_system(sysl)
        _same_problem(built, HBProblem(sysl, basis), 2)
        # the same patterns of M, C, K: the Kronecker structure is the template's, not a new one
        assert built._kron_structure is template._kron_structure
        template = built


@pytest.mark.parametrize("elements", [(CUBIC, TANH), (CUBIC, BAL)], ids=["laws", "balance"])
def test_with_elements_is_the_problem_built_from_scratch(elements):
    """The homotopy problems of a sweep's cold start (``with_elements``, on the problem's structure)."""
    basis = hbcore.FourierBasis(5)
    p = HBProblem(two_dof(0.2, elements), basis)
    for factor in (50.0, 7.0):
        laws = [e.homotopy(factor) or e for e in p.elements]
        q = p.with_elements(laws)
        _same_problem(q, HBProblem(p.system.replace(nonlinearities=tuple(laws)), p.basis), 2)
        assert q._kron_structure is p._kron_structure and q.elements == tuple(laws)


def test_a_change_of_structure_builds_the_problem_again():
    basis = hbcore.FourierBasis(4)
    # k12 = λ: the coupling is a structural zero at λ = 0 and not elsewhere
    systems = {lam: two_dof(lam, coupling=lambda lam: lam) for lam in (0.5, 0.0, 0.25)}
    first = HBProblem(systems[0.5], basis)
    at_zero = first.for_system(systems[0.0])
    _same_problem(at_zero, HBProblem(systems[0.0], basis), 2)
    assert at_zero._kron_structure is not first._kron_structure  # a pattern of its own
    assert at_zero._lin_nz.size < first._lin_nz.size  # (the coupling's entries are gone)
    back = at_zero.for_system(systems[0.25])
    _same_problem(back, HBProblem(systems[0.25], basis), 2)
    # other elements (one more law, then none): the plans are built again, the problems still equal
    more = back.for_system(two_dof(0.25, (CUBIC, TANH, BAL)))
    _same_problem(more, HBProblem(two_dof(0.25, (CUBIC, TANH, BAL)), basis), 2)
    assert more._plans is not back._plans
    _same_problem(more.for_system(two_dof(0.25, ())), HBProblem(two_dof(0.25, ()), basis), 2)
    # another number of DOFs, another basis: from scratch
    one = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 0.2}}, nonlinearities=[
        hbcore.Nonlinearity("0.5*x**3")])
    b2 = hbcore.FourierBasis(7, subharmonic=2)
    _same_problem(more.for_system(one, b2), HBProblem(one, b2), 1)


def test_for_system_enlarges_the_basis_as_a_new_problem_does():
    """A law that needs more samples than the basis has: the same enlarged basis either way."""
    basis = hbcore.FourierBasis(3)
    low = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 0.2}},
                        nonlinearities=[hbcore.Nonlinearity("0.5*x**3")])
    high = low.replace(nonlinearities=(hbcore.Nonlinearity("0.01*x**9"),))
    p = HBProblem(low, basis)
    q = p.for_system(high)
    ref = HBProblem(high, basis)
    assert ref.basis.n_samples > p.basis.n_samples  # the degree-9 law needs more samples
    _same_problem(q, ref, 1)
    _same_problem(q.for_system(low), HBProblem(low, basis), 1)


def test_system_problems_cache_and_type_check():
    basis = hbcore.FourierBasis(3)
    calls = []

    def systems(lam):
        calls.append(lam)
        return two_dof(lam)

    problems = SystemProblems(systems, basis, size=2)
    a = problems(0.1)
    assert problems(0.1) is a and calls == [0.1]
    problems(0.2), problems(0.3)  # 0.1 dropped (size 2)
    assert problems(0.1) is not a and calls == [0.1, 0.2, 0.3, 0.1]
    _same_problem(problems(0.1), HBProblem(two_dof(0.1), basis), 2)
    with pytest.raises(TypeError, match="must return an hbcore.System, got float"):
        SystemProblems(lambda lam: 1.0, basis)(0.0)


DUFFING = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 0.5}},
                        nonlinearities=[hbcore.Nonlinearity("0.3*x**3")])


def duffing(F):
    return DUFFING.replace(forcing={"cos": {1: F}})


def duffing_stiff(k):
    """A family in the linear stiffness (the matrices' values change, the forcing does not)."""
    return DUFFING.replace(stiffness=k)


def _with_reuse(monkeypatch, flag, run):
    """``run()`` with the reuse on or off; checks that it was used (or not)."""
    built = []
    for_system = HBProblem.for_system

    def counted(self, system, basis=None):
        built.append(1)
        return for_system(self, system, basis)

    monkeypatch.setattr(family_module, "REUSE_STRUCTURE", flag)
    monkeypatch.setattr(HBProblem, "for_system", counted)
    out = run()
    monkeypatch.setattr(HBProblem, "for_system", for_system)
    assert (len(built) > 0) == flag
    return out


def test_fold_curve_of_a_callable_family_is_the_same_with_and_without_reuse(monkeypatch):
    basis = hbcore.FourierBasis(5)
    start = hbcore.continue_response(duffing(0.5), (0.5, 3.0), basis).folds[0]

    def run():
        return hbcore.bifurcation_curve(duffing, start, (0.3, 0.7), lam0=0.5)

    on, off = _with_reuse(monkeypatch, True, run), _with_reuse(monkeypatch, False, run)
    assert on.n_points == off.n_points > 5
    # measured: identical (0.0); the reuse changes no operation of the solve
    np.testing.assert_allclose(on.omega, off.omega, rtol=0, atol=1e-12)
    np.testing.assert_allclose(on.values, off.values, rtol=0, atol=1e-12)
    np.testing.assert_allclose(on.rms, off.rms, rtol=0, atol=1e-12)
    assert on.status == off.status


def test_response_and_cycle_families_are_the_same_with_and_without_reuse(monkeypatch):
    basis = hbcore.FourierBasis(5)

    def response():
        return hbcore.continue_response(DUFFING, (0.8, 1.2), basis, parameter=duffing_stiff, omega=1.3,
                                        max_points=25)

    on, off = _with_reuse(monkeypatch, True, response), _with_reuse(monkeypatch, False, response)
    assert on.n_points == off.n_points > 5
    np.testing.assert_allclose(on.rms, off.rms, rtol=0, atol=1e-12)  # measured: identical

    vdp = hbcore.System(mass=1.0, damping=-0.2, stiffness=1.0,
                        nonlinearities=[hbcore.Nonlinearity("mu*x**2*v", params={"mu": 0.2})])

    def vdp_at(mu):
        return vdp.replace(damping=-mu, nonlinearities=(vdp.nonlinearities[0].with_params(mu=mu),))

    cycle = hbcore.limit_cycle(vdp, 1.0, basis, amplitude=2.0)

    def cycles():
        return hbcore.continue_limit_cycle(vdp, cycle, (0.2, 1.0), vdp_at, lam0=0.2, max_points=15)

    on, off = _with_reuse(monkeypatch, True, cycles), _with_reuse(monkeypatch, False, cycles)
    assert on.n_points == off.n_points > 5
    np.testing.assert_allclose(on.omega, off.omega, rtol=0, atol=1e-12)  # measured: identical


def test_a_law_declared_again_is_parsed_once(monkeypatch):
    """A family that declares its law at every λ: the string is parsed once, errors every time."""
    import hbcore.elements.law as law

    calls = []
    parse = law.parse_law

    def counted(name, text, symbols):
        calls.append(text)
        return parse(name, text, symbols)

    monkeypatch.setattr(law, "parse_law", counted)
    law._parse_memo.cache_clear()
    a = hbcore.Nonlinearity.product(u="x", v="tanh(v/(eps*k_fam))", q=lambda phi: 1.0 + 0.0 * phi,
                                    params={"eps": 0.1, "k_fam": 2.0})
    b = hbcore.Nonlinearity.product(u="x", v="tanh(v/(eps*k_fam))", q=lambda phi: 2.0 + 0.0 * phi,
                                    params={"eps": 0.3, "k_fam": 1.0})
    assert calls == ["x", "tanh(v/(eps*k_fam))"]  # the second declaration parsed nothing
    assert a.expression == b.expression and a.params != b.params
    x, v = np.array([0.5, -1.0]), np.array([0.2, 0.4])
    # the laws evaluate with their own parameters and loads (x·tanh(v/(eps·k))·q)
    fa = a.evaluate(x, v, hbcore.SampleGrid(np.array([0.1, 0.2]), 1.0, 1, None)).force
    fb = b.evaluate(x, v, hbcore.SampleGrid(np.array([0.1, 0.2]), 1.0, 1, None)).force
    np.testing.assert_allclose(fa, x * np.tanh(v / 0.2), rtol=1e-15)
    np.testing.assert_allclose(fb, 2.0 * x * np.tanh(v / 0.3), rtol=1e-15)
    # the number's type is part of the law: 2 and 2.0 are not the same expression
    two = hbcore.Nonlinearity.product(u=2, v="v").expression
    two_f = hbcore.Nonlinearity.product(u=2.0, v="v").expression
    assert str(two) == "2*v" and str(two_f) == "2.0*v"
    for _ in range(2):  # a refused law is refused every time (errors are not kept)
        with pytest.raises(hbcore.DeclarationError, match="unknown"):
            hbcore.Nonlinearity("x*undeclared_fam")


def test_stability_tests_keep_the_last_points_and_analyse_each_once():
    """StabilityTests keeps the last KEPT points' multipliers (least recently used out): a point
    visited again after others is not analysed again; one evicted is."""
    from hbcore.orbit.family import StabilityTests

    class Counting:
        calls = []

        def analyse(self, problem, x, omega):
            self.calls.append(float(x[0]))
            return types.SimpleNamespace(multipliers=np.array([x[0], 1.0 / (1.0 + x[0])]))

    family = types.SimpleNamespace(problem_at=lambda lam: None, omega=lambda lam: lam)
    stab = StabilityTests(family, Counting())
    points = [np.array([float(k), 0.0]) for k in range(StabilityTests.KEPT + 1)]
    for p in points[:3] + [points[0], points[1]] + points[3:StabilityTests.KEPT]:
        stab.result(p, 1.0)
    assert Counting.calls == [float(k) for k in range(StabilityTests.KEPT)]  # the revisits are cached
    stab.result(points[0], 1.0)  # used last: kept
    stab.result(points[StabilityTests.KEPT], 1.0)  # one more point: the least recently used (2) goes
    stab.result(points[2], 1.0)
    assert Counting.calls[StabilityTests.KEPT:] == [float(StabilityTests.KEPT), 2.0]
    assert stab.n_analyses == len(Counting.calls)
    assert stab.record(points[2], 1.0)["multipliers"][1] == 1.0 / 3.0


def test_steady_states_analyse_a_point_again_only_across_continuations(monkeypatch):
    """With the last points kept, steady_states' Hill analyses repeat a point only where separate
    continuations (each its own StabilityTests) meet: measured 114 analyses of 111 points at
    Nh = 7 (128 of 111 with one point kept)."""
    from hbcore.stability import Hill

    seen = []
    analyse = Hill.analyse

    def counted(self, problem, x, omega):
        seen.append((np.asarray(x, dtype=float).tobytes(), float(omega)))
        return analyse(self, problem, x, omega)

    monkeypatch.setattr(Hill, "analyse", counted)
    system = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 0.3}},
                           nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    hbcore.steady_states(system, np.linspace(0.5, 2.5, 46), hbcore.FourierBasis(7))
    assert len(set(seen)) >= 46
    assert len(seen) - len(set(seen)) <= 3
