"""Hill's eigenvalues nearest 0 (shift-invert Arnoldi, the default) against the full dense spectrum.

Both spectra go through the same selection rule, so the multipliers must agree to the dense
solver's rounding wherever the fast path decides; where it cannot (two eigenvalues about to
collide, an exponent not yet found) it hands over to the dense solver.
"""

import numpy as np
import pytest

import hbcore
from hbcore.errors import ArgumentError
from hbcore.stability import Hill, floquet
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


#: Points of 12 the fast path decides (measured 6-12 (8, 6, 0, 8, 12), none on the chain: its four exponents'
#: good copies lie beyond the space of at most n vectors it tries, so the dense solver answers).
MIN_DECIDED = {"duffing Nh 15": 7, "hard duffing Nh 9": 5, "2-DOF chain Nh 7": 0, "friction tanh Nh 20": 7,
               "subharmonic nu 3": 11}


@pytest.mark.parametrize("name", list(CASES))
def test_nearest_gives_the_dense_multipliers(name, monkeypatch):
    system, span, basis = CASES[name]
    decided = []
    nearest = Hill._analyse_nearest

    def counting(self, *args):
        out = nearest(self, *args)
        decided.append(out is not None)
        return out

    monkeypatch.setattr(Hill, "_analyse_nearest", counting)
    monkeypatch.setattr(hill._Hint, "FAILS", 10 ** 9)  # try every point
    worst = 0.0
    for problem, a, omega in _branch_points(system, span, basis):
        fast, full = FAST.analyse(problem, a, omega), FULL.analyse(problem, a, omega)
        worst = max(worst, float(np.max(np.abs(fast.multipliers - full.multipliers))))
        assert fast.n_unstable == full.n_unstable
        assert np.allclose(np.abs(fast.centroids), np.abs(full.centroids), atol=1e-9)
    # measured over the five cases: at most 6.6e-14 (ν = 3; the dense solver's rounding)
    assert worst < 5e-13, worst
    assert sum(decided) >= MIN_DECIDED[name]


def test_nearest_finds_the_eigenvalues_nearest_zero():
    """The Ritz values it reports converged are eigenvalues of the pencil, and every eigenvalue
    inside the reported radius is among them."""
    problem, a, omega = _branch_points(*CASES["duffing Nh 15"], n=5)[2]
    J, J1, J2 = FULL.matrices(problem, a, omega)
    s_all, _ = FULL.eigen(problem, a, omega)
    looks = list(hill_nearest.nearest(J, J1, J2, first=16, n_max=J.shape[0]))
    assert looks
    s, Z, radius = looks[-1]
    inside = np.sort_complex(s_all[np.abs(s_all) < radius])
    assert inside.size >= 2
    found = np.array([np.min(np.abs(s - x)) for x in inside])
    assert np.max(found) < 1e-12 * radius, found  # measured 2e-15
    n = J.shape[0]
    for k in range(s.size):  # (s² J₂ + s J₁ + J) p = 0 with p the top half of z
        p = Z[:n, k]
        r = (s[k] ** 2 * J2 + s[k] * J1 + J) @ p
        assert np.linalg.norm(r) < 1e-11 * np.linalg.norm(J) * np.linalg.norm(p)  # measured 1e-15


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


def test_a_singular_jacobian_goes_to_the_dense_solver():
    """A limit cycle's Jacobian is singular along the phase (the trivial multiplier 1): the
    shift-invert operator does not exist there, and the dense solver answers."""
    vdp = hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity("x**2*v")])
    sol = hbcore.limit_cycle(vdp, 1.0, hbcore.FourierBasis(15), amplitude=2.0)
    J, J1, J2 = FULL.matrices(sol.problem, sol.coefficients, sol.omega)
    assert not list(hill_nearest.nearest(J, J1, J2, first=16, n_max=J.shape[0]))
    fast = FAST.analyse(sol.problem, sol.coefficients, sol.omega)
    full = FULL.analyse(sol.problem, sol.coefficients, sol.omega)
    assert np.array_equal(fast.multipliers, full.multipliers)


def test_spectrum_is_checked():
    with pytest.raises(ArgumentError, match="spectrum"):
        Hill(spectrum="some")
