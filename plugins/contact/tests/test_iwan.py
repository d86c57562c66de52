"""Iwan model: backbone and periodic loop against the closed forms, microslip energy ∝ X³."""

import numpy as np
import pytest

from hbcore_contact.jenkins import Iwan

KT, FS = 100.0, 2.0
TAU = 2 * np.pi * np.arange(2048) / 2048


def _B(z):
    return Iwan.backbone_closed_form(z, KT, FS)


def test_backbone_against_the_closed_form():
    el = Iwan(KT, FS, n_sliders=50)
    x = np.linspace(0, 1.2, 97) * el.delta_max
    # measured 9.6e-5·Fs at n = 50 (midpoint discretisation of the slip-force density)
    assert np.max(np.abs(el.backbone(x) - _B(x))) < 2e-4 * FS
    assert el.backbone(np.array([2 * el.delta_max]))[0] == pytest.approx(FS, rel=2e-15)   # macroslip


@pytest.mark.parametrize("amp", [0.1, 0.5, 0.9])
def test_periodic_loop_follows_masing_on_the_closed_form(amp):
    el = Iwan(KT, FS, n_sliders=50)
    X = amp * el.delta_max
    x = X * np.cos(TAU)
    f = el.evaluate(x, None, None).force
    descending = np.sin(TAU) >= 0
    ref = np.where(descending, _B(X) - 2 * _B((X - x) / 2), -_B(X) + 2 * _B((X + x) / 2))
    assert np.max(np.abs(f - ref)) < 4e-4 * FS           # measured 2e-4·Fs


def test_microslip_energy_is_cubic_in_the_amplitude():
    el = Iwan(KT, FS, n_sliders=200)
    X = np.geomspace(0.05, 0.3, 6) * el.delta_max
    W = np.array([el.dissipated_energy(a * np.cos(TAU)) for a in X])
    slope = np.polyfit(np.log(X), np.log(W), 1)[0]
    assert abs(slope - 3.0) < 0.02
    assert np.allclose(W, 2 / 3 * KT * X**3 / el.delta_max, rtol=0.02)


def test_iwan_tangent_matches_finite_differences():
    el = Iwan(KT, FS, n_sliders=12)
    x = 0.6 * el.delta_max * np.cos(TAU[::32]) + 0.1 * el.delta_max * np.sin(2 * TAU[::32])
    G = el.evaluate(x, None, None).tangent_x.toarray()
    fd = np.empty_like(G)
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = 1e-9
        fd[:, j] = (el.evaluate(x + e, None, None).force - el.evaluate(x - e, None, None).force) / 2e-9
    assert np.max(np.abs(fd - G)) < 4e-8 * KT  # measured 3.9e-9 KT (finite differences)


def test_iwan_in_a_sweep_converges_with_the_exact_jacobian():
    import hbcore

    el = Iwan(KT, FS, n_sliders=20)
    system = hbcore.System(mass=1.0, damping=0.2, stiffness=50.0, forcing={"cos": {1: 3.0}}, nonlinearities=[el])
    basis = hbcore.FourierBasis(7, n_samples=512)
    fr = hbcore.frequency_response(system, np.linspace(8.0, 14.0, 25), basis)
    assert fr.converged.all()
    steps = np.array([fr.solution(i).n_iter for i in range(25)])
    assert steps.max() <= 12
    sol = fr.solution(12)
    p = hbcore.HBProblem(system, basis)
    a = sol.coefficients.ravel()
    J = p.jacobian(a, sol.omega)
    fd = np.empty_like(J)
    for j in range(a.size):
        e = np.zeros(a.size)
        e[j] = 1e-8
        fd[:, j] = (p.residual(a + e, sol.omega) - p.residual(a - e, sol.omega)) / 2e-8
    assert np.max(np.abs(J - fd)) < 1e-10 * np.max(np.abs(J))  # measured 8e-12 relative
