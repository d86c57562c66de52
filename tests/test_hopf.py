"""Hopf points of equilibria, the cycle born there (normal form), continuation of cycles."""

import numpy as np
import pytest

import hbcore


def rayleigh(mu):
    """x'' − (μ − x²) x' + x = 0: Hopf at μ = 0, ω = 1; averaging gives amplitude 2√μ."""
    return hbcore.System(mass=1.0, damping=-mu, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity("x**2*v")])


def test_hopf_point_is_located():
    (h,) = hbcore.find_hopf(rayleigh(0.0), (-0.5, 0.5), rayleigh)
    assert isinstance(h, hbcore.HopfPoint)
    assert abs(h.lam) < 1e-12 and abs(h.omega - 1.0) < 1e-12
    # the cycle is born at the trivial equilibrium along x (the critical eigenvector, real-scaled)
    assert np.all(h.equilibrium == 0.0) and abs(h.eigenvector[0] - 1.0) < 1e-12
    assert abs(h.direction - 0.5) < 1e-9  # Re s = μ/2 (measured 7e-11)
    # a 2-DOF case with a known crossing: damping c1 = λ on the first of two coupled masses,
    # negative damping -0.1 on the second: Hopf where the modal damping vanishes
    def chain(lam):
        return hbcore.System(mass=np.eye(2), damping=np.diag([lam, -0.1]),
                             stiffness=np.array([[2.0, -1.0], [-1.0, 2.0]]),
                             nonlinearities=[hbcore.Nonlinearity("x**2*v", direction=[0.0, 1.0])])
    hs = hbcore.find_hopf(chain(0.0), (0.0, 1.0), chain)
    assert len(hs) >= 1
    h = hs[0]
    lam_eig = np.linalg.eigvals(np.block([[np.zeros((2, 2)), np.eye(2)],
                                          [-chain(h.lam).stiffness, -chain(h.lam).damping]]))
    assert np.min(np.abs(lam_eig.real)) < 1e-15  # measured 2.8e-17
    assert np.min(np.abs(np.abs(lam_eig.imag) - h.omega)) < 1e-14  # measured 0


def test_hopf_normal_form_square_root_law():
    """Amplitude² ∝ (μ − μ_H): the branch from the Hopf point gives A/√μ → 2 (averaging), and the
    log-log slope of A against μ is 1/2 near the bifurcation."""
    (h,) = hbcore.find_hopf(rayleigh(0.0), (-0.5, 0.5), rayleigh)
    eps = np.array([0.01, 0.02, 0.04, 0.08])
    lams = []
    for e in eps:
        lam, sol = hbcore.hopf_cycle(rayleigh(0.0), h, rayleigh, amplitude=e, basis=hbcore.FourierBasis(12))
        assert sol.success and lam > 0  # supercritical: the cycle lives where the equilibrium is unstable
        assert abs(sol.coefficients[0, 2] - e) < 1e-13
        lams.append(lam)
    lams = np.array(lams)
    slope = np.polyfit(np.log(lams), np.log(eps), 1)[0]
    assert abs(slope - 0.5) < 5e-8  # measured 4.4e-9
    assert np.all(np.abs(eps / np.sqrt(lams) - 2.0) < 1e-3)


def test_cycle_continuation_from_hopf_matches_direct_solves():
    (h,) = hbcore.find_hopf(rayleigh(0.0), (-0.5, 0.5), rayleigh)
    basis = hbcore.FourierBasis(15)
    lam, sol = hbcore.hopf_cycle(rayleigh(0.0), h, rayleigh, amplitude=0.2, basis=basis)
    br = hbcore.continue_limit_cycle(rayleigh(lam), sol, (lam, 1.0), rayleigh,
                                     arclength=hbcore.PseudoArclength(ds=0.05, ds_max=0.2))
    assert isinstance(br, hbcore.CycleBranch) and isinstance(br.branch, hbcore.Branch)
    assert br.success, br.message
    assert abs(br.lam[-1] - 1.0) < 1e-12
    assert len(br) == br.lam.size == br.omega.size and np.allclose(br.period, 2 * np.pi / br.omega)
    # the end point is the cycle limit_cycle finds directly at μ = 1
    direct = hbcore.limit_cycle(rayleigh(1.0), 1.0, basis, amplitude=2.0)
    assert abs(br.omega[-1] - direct.omega) < 2e-13  # measured 2.2e-14
    assert abs(br.amplitudes[-1, 1] - direct.amplitudes[1]) < 2e-12  # measured 1.6e-13
    # continuation in a named law parameter: x'' − (1 − c x²)x' + x, amplitude ∝ 1/√c exactly
    vdp = hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0,
                        nonlinearities=[hbcore.Nonlinearity("c*x**2*v", params={"c": 1.0})])
    start = hbcore.limit_cycle(vdp, 1.0, basis, amplitude=2.0)
    br2 = hbcore.continue_limit_cycle(vdp, start, (1.0, 4.0), "c")
    assert br2.success
    scaled = br2.amplitudes[:, 1] * np.sqrt(br2.lam)
    assert np.ptp(scaled) < 1e-8 and np.ptp(br2.omega) < 1e-8


def test_bad_parameter_is_named():
    with pytest.raises(ValueError, match="parameter"):
        hbcore.find_hopf(rayleigh(0.0), (-0.5, 0.5), "nope")


def test_subcritical_hopf_branch_turns_at_its_fold():
    """x'' − (μ + x² − x⁴)x' + x = 0: subcritical Hopf at μ = 0; averaging gives μ = −A²/4 + A⁴/8, a fold
    of cycles at μ = −1/8, A = 1 (measured: −0.124993, 0.99994).  The branch from the Hopf point grows
    towards μ < 0, turns at the fold (located by the continuation) and continues as the stable large
    cycle; the small cycles before the fold are unstable."""
    def family(mu):
        return hbcore.System(mass=1.0, damping=-mu, stiffness=1.0,
                             nonlinearities=[hbcore.Nonlinearity("(-x**2 + x**4)*v")])

    (h,) = hbcore.find_hopf(family(0.0), (-0.5, 0.5), family)
    basis = hbcore.FourierBasis(15)
    lam, sol = hbcore.hopf_cycle(family(0.0), h, family, amplitude=0.2, basis=basis)
    assert lam < 0  # subcritical: the small cycle lives where the equilibrium is stable
    br = hbcore.continue_limit_cycle(family(lam), sol, (-0.5, 0.3), family, lam0=lam, direction=-1,
                                     arclength=hbcore.PseudoArclength(ds=0.05, ds_max=0.1))
    assert br.success and abs(br.lam[-1] - 0.3) < 1e-12
    folds = [p for p in br.branch.special_points if p.kind == "fold"]
    assert len(folds) == 1
    assert abs(folds[0].lam + 0.125) < 1e-4 and abs(np.hypot(folds[0].x[1], folds[0].x[2]) - 1.0) < 1e-3

    def stable(j):
        s = hbcore.Solution(omega=br.omega[j], coefficients=br.coefficients[j], basis=br.basis, success=True,
                            status="CONVERGED", message="", problem=hbcore.HBProblem(family(br.lam[j]), br.basis))
        return hbcore.cycle_stability(s).stable

    assert not stable(1) and stable(len(br) - 1)
