"""Hill's best resolved copies refined alone (``spectrum='nearest'``, the default) against the full dense spectrum.

Both go through the same selection rule, so the multipliers must agree to the dense solver's
rounding wherever the fast path decides; where it cannot (two exponents about to collide, a
spectrum not resolved, a refinement that does not converge) it hands over to the dense solver.
"""

import numpy as np
import pytest

import hbcore
from hbcore.errors import ArgumentError
from hbcore.stability import Hill, floquet, match_multipliers
from hbcore.stability import hill, hill_nearest

FAST, FULL = Hill(), Hill(spectrum="full")


def _branch_points(system, span, basis, n=12):
    br = hbcore.continue_response(system, span, basis)
    idx = np.linspace(0, br.n_points - 1, n).astype(int)
    return [(br.problem(i), br.coefficients[i].ravel(), float(br.omega[i])) for i in idx]


def _duffing(c=0.1, k3=0.1, f=0.3):
    return hbcore.System(mass=1.0, damping=c, stiffness=1.0, forcing={"cos": {1: f}},
                         nonlinearities=[hbcore.Nonlinearity(f"{k3}*x**3")])


def _chain():
    return hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.array([[2.0, -1.0], [-1.0, 2.0]]),
                         forcing={"cos": {1: [0.3, 0.0]}},
                         nonlinearities=[hbcore.Nonlinearity("0.5*x**3", direction=[1.0, 0.0])])


def _friction():
    return hbcore.System(mass=1.0, damping=0.14, stiffness=1.0, forcing={"sin": {1: 1.0}},
                         nonlinearities=[hbcore.Nonlinearity.product(u="1", v="tanh(v/eps)", q="0.6 + 0.2*sin(phi)",
                                                                     params={"eps": 1e-2})])


CASES = {
    "duffing Nh 15": (_duffing(), (0.5, 2.5), hbcore.FourierBasis(15)),
    "hard duffing Nh 9": (_duffing(0.02, 2.0, 0.5), (0.6, 3.0), hbcore.FourierBasis(9)),
    "2-DOF chain Nh 7": (_chain(), (0.6, 1.8), hbcore.FourierBasis(7)),
    "friction tanh Nh 20": (_friction(), (0.3, 2.0), hbcore.FourierBasis(20)),
    "subharmonic nu 3": (_duffing(0.05, 0.3, 1.0), (2.5, 3.5), hbcore.FourierBasis(12, 3)),
}


#: Points of 12 the fast path decides (measured 12, 7, 8, 0, 12): friction tanh(v/1e-2) at Nh = 20 is
#: never resolved well enough (the copies one harmonic over have backward errors 6e-5-1e-3, and at
#: Ω = 0.997 a low-index eigenvalue that is a copy of nothing outranks an exponent).
MIN_DECIDED = {"duffing Nh 15": 11, "hard duffing Nh 9": 6, "2-DOF chain Nh 7": 7, "friction tanh Nh 20": 0,
               "subharmonic nu 3": 11}


def _gap(fast, full):
    """Largest distance between two multiplier sets paired optimally (equal moduli sort by rounding)."""
    a, b = match_multipliers(fast.multipliers, full.multipliers)
    return float(np.max(np.abs(a - b)))


def _counting(monkeypatch):
    decided = []
    nearest = Hill._analyse_nearest

    def counting(self, *args):
        out = nearest(self, *args)
        decided.append(out is not None)
        return out

    monkeypatch.setattr(Hill, "_analyse_nearest", counting)
    monkeypatch.setattr(hill._Hint, "FAILS", 10 ** 9)  # try every point
    monkeypatch.setattr(hill, "DENSE_MAX", 0)  # and every size (the dense solver is cheaper below 21 unknowns)
    return decided


@pytest.mark.parametrize("name", list(CASES))
def test_nearest_gives_the_dense_multipliers(name, monkeypatch):
    system, span, basis = CASES[name]
    decided = _counting(monkeypatch)
    worst = 0.0
    for problem, a, omega in _branch_points(system, span, basis):
        fast, full = FAST.analyse(problem, a, omega), FULL.analyse(problem, a, omega)
        worst = max(worst, _gap(fast, full))
        assert fast.n_unstable == full.n_unstable
        assert np.allclose(np.sort(np.abs(fast.centroids)), np.sort(np.abs(full.centroids)), atol=1e-9)
    # measured over the five cases: at most 6.9e-14 (ν = 3; the dense solver's rounding)
    assert worst < 5e-13, worst
    assert sum(decided) >= MIN_DECIDED[name]


def test_refined_copies_are_eigenvalues_of_the_pencil():
    """Each refined copy is an eigenpair of the full pencil to rounding and one of the dense
    solver's eigenvalues, with its centroid in |c| <= 1/2."""
    problem, a, omega = _branch_points(*CASES["duffing Nh 15"], n=5)[2]
    J, J1, J2 = FULL.matrices(problem, a, omega)
    s_all, _ = FULL.eigen(problem, a, omega)
    H = problem.basis.n_freq
    pencil = hill_nearest.Pencil(J, J1, J2)
    s, P, safe = hill_nearest.good_copies(pencil, FAST._low_starts(problem, omega, J, J1, J2), 1, H, omega)
    assert s.size == 2 and np.all(safe)
    for x, p in zip(s, P):
        assert pencil.backward_error(x, p) < 1e-15  # measured 3e-19
        assert np.min(np.abs(s_all - x)) < 1e-13 * omega  # measured 8e-15·Ω
        assert abs(hill_nearest.centroid(hill_nearest.to_harmonics(p.reshape(1, -1), H))) <= 0.5


def test_shifted_copy_refines_to_the_good_copy():
    """A start one harmonic off (the copy s − iΩ, its factor at harmonic +1) ends on the best
    resolved copy: the selection's, not the one it started nearest."""
    problem, a, omega = _branch_points(*CASES["duffing Nh 15"], n=5)[1]
    J, J1, J2 = FULL.matrices(problem, a, omega)
    full = FULL.analyse(problem, a, omega)
    H = problem.basis.n_freq
    j = int(np.argmax(full.raw_exponents.imag))
    s0, p0 = full.raw_exponents[j], full.modes[j].ravel()
    C = hill_nearest.to_harmonics(p0.reshape(1, -1), H)
    start = hill_nearest.from_harmonics(hill_nearest._shift(C, -1), H).ravel()  # P'_n = P_{n-1}
    s, P, safe = hill_nearest.good_copies(hill_nearest.Pencil(J, J1, J2), [(s0 - 1j * omega, start)], 1, H, omega)
    assert np.min(np.abs(s - s0)) < 5e-14 * omega  # measured 5e-15·Ω


def test_near_period_doubling_the_fast_path_agrees(monkeypatch):
    """Damped Mathieu near the first instability tongue (multipliers near −1, exponents near the
    edge of the strip, ±iΩ/2): both copies σ ± iΩ/2 are candidates.  Fast and dense agree on
    both sides, the fast path deciding where the pair is apart and handing over where it is
    about to collide."""
    from scipy.special import mathieu_b

    q, c = 1.0, 0.02
    b1 = mathieu_b(1, q)
    decided = _counting(monkeypatch)
    for da in (-0.3, -0.1, -0.03, -1e-3, 1e-3, 0.03, 0.1, 0.3):
        s = hbcore.System(mass=1.0, damping=c, stiffness=b1 + da, forcing=None,
                          nonlinearities=[hbcore.Nonlinearity("-2*q*cos(phi)*x", params={"q": q})])
        p = hbcore.HBProblem(s, hbcore.FourierBasis(12))
        x = np.zeros(p.n_unknowns)
        fast, full = FAST.analyse(p, x, 2.0), FULL.analyse(p, x, 2.0)
        assert _gap(fast, full) < 2e-12, da  # measured 3.9e-13 (at |μ| = 3.5, beyond the tongue)
        assert fast.n_unstable == full.n_unstable
    assert sum(decided) >= 5, decided  # measured 6 of 8


def test_at_a_fold_the_fast_path_agrees():
    """At the located folds of a Duffing branch one multiplier is +1 (the Jacobian singular) and
    fast and dense agree there and at the branch points around them."""
    system, span, basis = CASES["duffing Nh 15"]
    br = hbcore.continue_response(system, span, basis)
    assert len(br.folds) == 2
    problem = br.problem(0)
    for fold in br.folds:
        a, omega = fold.coefficients.ravel(), float(fold.omega)
        fast, full = FAST.analyse(problem, a, omega), FULL.analyse(problem, a, omega)
        assert np.min(np.abs(fast.multipliers - 1.0)) < 1e-10  # the located fold: measured 7e-16
        assert _gap(fast, full) < 2e-13  # measured 2e-14
        for i in (fold.index - 1, fold.index, fold.index + 1, fold.index + 2):
            a, omega = br.coefficients[i].ravel(), float(br.omega[i])
            assert _gap(FAST.analyse(problem, a, omega), FULL.analyse(problem, a, omega)) < 1e-12


def test_unresolved_spectra_go_to_the_dense_solver(monkeypatch):
    """Without the checks that the copies one harmonic over are eigenpairs too, the fast path
    would answer on the friction case and get a multiplier wrong: at Ω ≈ 0.997 the two real
    exponents of lowest RMS index are converged eigenpairs of the pencil, but the rule picks a
    low-index eigenvalue that is a copy of nothing (−0.998 + 0.630i, in units of Ω) over the
    second of them (−1.581): the checks are what keep it exact."""
    system, span, basis = CASES["friction tanh Nh 20"]
    points = _branch_points(system, span, basis)
    problem, a, omega = points[9]
    H = basis.n_freq
    s_all, P_all = FULL.eigen(problem, a, omega)
    C = hill_nearest.to_harmonics(P_all.reshape(s_all.size, 1, -1), H)
    w = np.sum(np.abs(C) ** 2, axis=1)
    spread = (w @ np.arange(-H, H + 1) ** 2) / w.sum(axis=1)
    real = [j for j in np.argsort(spread) if s_all[j].imag == 0][:2]
    pencil = hill_nearest.Pencil(*FULL.matrices(problem, a, omega))
    starts = [(s_all[j], P_all[j]) for j in real]
    full = FULL.analyse(problem, a, omega)
    monkeypatch.setattr(hill_nearest, "RESOLVED", np.inf)
    monkeypatch.setattr(hill_nearest, "EXACT", np.inf)
    unchecked = hill_nearest.refined_copies(pencil, starts, 1, H, omega)
    Pr = FAST._decide(problem, omega, unchecked)
    assert Pr is not None  # decided, without the checks
    wrong = FAST._result(problem, omega, np.exp(unchecked.s * basis.period(omega)))
    assert _gap(wrong, full) > 1e-6  # measured 1.9e-3
    monkeypatch.undo()
    assert not np.any(hill_nearest.refined_copies(pencil, starts, 1, H, omega).safe)
    _counting(monkeypatch)
    checked = max(_gap(FAST.analyse(p, a, om), FULL.analyse(p, a, om)) for p, a, om in points)
    assert checked < 1e-12


def test_collisions_go_to_the_dense_solver():
    """Mathieu at a transition curve: a multiplier pair about to collide at −1 (a nearly
    defective pair) is left to the dense solver, whose trace stays exact there."""
    from scipy.special import mathieu_b

    q = 1.0
    a = mathieu_b(3, q) + 1e-9
    s = hbcore.System(mass=1.0, damping=0.0, stiffness=a, forcing=None,
                      nonlinearities=[hbcore.Nonlinearity("-2*q*cos(phi)*x", params={"q": q})])
    p = hbcore.HBProblem(s, hbcore.FourierBasis(12))
    x = np.zeros(p.n_unknowns)
    fast, full = floquet(p, x, 2.0, method=FAST), floquet(p, x, 2.0, method=FULL)
    assert np.array_equal(fast.multipliers, full.multipliers)


def test_a_limit_cycle_agrees():
    """A limit cycle's Jacobian is singular along the phase (the trivial multiplier 1): whichever
    path answers, the multipliers are the dense solver's."""
    vdp = hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity("x**2*v")])
    sol = hbcore.limit_cycle(vdp, 1.0, hbcore.FourierBasis(15), amplitude=2.0)
    fast = FAST.analyse(sol.problem, sol.coefficients, sol.omega)
    full = FULL.analyse(sol.problem, sol.coefficients, sol.omega)
    assert _gap(fast, full) < 1e-12
    assert np.min(np.abs(full.multipliers - 1.0)) < 1e-8


def test_spectrum_is_checked():
    with pytest.raises(ArgumentError, match="spectrum"):
        Hill(spectrum="some")


def test_near_pairs_with_orthogonal_states_are_decided(monkeypatch):
    """Two exponents within COLLIDE·Ω/ν (up to a shift) whose Floquet states are nearly
    orthogonal (condition number <= COLLIDE_KAPPA) are not a nearly defective pair: the fast
    path decides them, and its multipliers are the dense solver's (the 2-DOF chain at Nh = 15,
    the copy of one mode's exponent near the other's conjugate: 4 such points of the branch's 80,
    measured condition numbers 1.2, gaps 1.8e-14-4.9e-14)."""
    system, basis = _chain(), hbcore.FourierBasis(15)
    br = hbcore.continue_response(system, (0.6, 1.8), basis)
    problem = br.problem(0)
    decided = _counting(monkeypatch)
    seen = {}
    collide = hill_nearest.collide

    def spy(s, omega_nu, states=None):
        out = collide(s, omega_nu, states)
        d = s[:, None] - s[None, :]
        d = np.abs(d - 1j * omega_nu * np.round(d.imag / omega_nu)) + np.diag(np.full(s.size, np.inf))
        seen["near"] = states is not None and d.min() < hill_nearest.COLLIDE * omega_nu and not out
        return out

    monkeypatch.setattr(hill, "collide", spy)
    near = 0
    for i in range(br.n_points):
        a, omega = br.coefficients[i].ravel(), float(br.omega[i])
        seen.clear()
        fast = FAST.analyse(problem, a, omega)
        if decided[-1] and seen.get("near"):
            near += 1
            assert _gap(fast, FULL.analyse(problem, a, omega)) < 5e-13  # measured <= 4.9e-14
    assert near >= 2, near


def test_an_ill_conditioned_near_pair_goes_to_the_dense_solver(monkeypatch):
    """Undamped Mathieu, q = 5, 1e-6 below a₀: two real multipliers 1.02 and 0.98 (exponents
    0.0064·Ω apart, their states' condition number 12.8).  Refined from the dense solver's own
    eigenpairs they converge, but 1.6e-11 from the dense multipliers (whose product stays det Φ =
    1 to rounding): the pair is left to the dense solver, and deciding it would be wrong by that."""
    from scipy.special import mathieu_a

    q = 5.0
    s = hbcore.System(mass=1.0, damping=0.0, stiffness=mathieu_a(0, q) - 1e-6, forcing=None,
                      nonlinearities=[hbcore.Nonlinearity("-2*q*cos(phi)*x", params={"q": q})])
    p = hbcore.HBProblem(s, hbcore.FourierBasis(12))
    x = np.zeros(p.n_unknowns)
    fast, full = FAST.analyse(p, x, 2.0), FULL.analyse(p, x, 2.0)
    assert np.array_equal(fast.multipliers, full.multipliers)
    assert abs(full.multipliers[0] * full.multipliers[1] - 1.0) < 1e-12  # det Φ = 1, undamped
    pencil = hill_nearest.Pencil(*FULL.matrices(p, x, 2.0))
    cp = hill_nearest.refined_copies(pencil, list(zip(full.raw_exponents, full.modes.reshape(2, -1))), 1, 12, 2.0)
    assert cp is not None and cp.s.size == 2
    assert FAST._decide(p, 2.0, cp) is None
    monkeypatch.setattr(hill_nearest, "COLLIDE_KAPPA", np.inf)
    assert FAST._decide(p, 2.0, cp) is not None
    wrong = FAST._result(p, 2.0, np.exp(cp.s * p.basis.period(2.0)))
    assert _gap(wrong, full) > 1e-12  # measured 1.6e-11


def test_along_a_branch_one_lu_a_copy(monkeypatch):
    """Along a branch each copy starts from the last points' copies extrapolated along it, and
    one LU of Z(σ) serves its refinement at most points: on the Duffing branch at Nh = 15
    (58 points) 1.31 complex and 0.88 real LUs a point (a complex pair needs one refinement, two
    real exponents two, in real arithmetic), 1.51 per refinement (Newton's method took 3.2
    complex LUs a point)."""
    system, span, basis = CASES["duffing Nh 15"]
    br = hbcore.continue_response(system, span, basis)
    problem = br.problem(0)
    count = {"complex": 0, "real": 0, "refine": 0}

    def counted(f, key):
        def call(*args, **kw):
            count[key] += 1
            return f(*args, **kw)
        return call

    monkeypatch.setattr(hill_nearest, "_ZGETRF", counted(hill_nearest._ZGETRF, "complex"))
    monkeypatch.setattr(hill_nearest, "_DGETRF", counted(hill_nearest._DGETRF, "real"))
    monkeypatch.setattr(hill_nearest.Pencil, "refine", counted(hill_nearest.Pencil.refine, "refine"))
    for i in range(br.n_points):
        FAST.analyse(problem, br.coefficients[i].ravel(), float(br.omega[i]))
    n = br.n_points
    assert count["complex"] / n < 1.6 and count["real"] / n < 1.1  # measured 1.31, 0.88
    assert (count["complex"] + count["real"]) / count["refine"] < 1.7  # measured 1.51
