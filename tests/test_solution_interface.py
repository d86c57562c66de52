"""One point-result interface (issue 20): Solution and TorusSolution have the same members
(curves.SOLUTION_INTERFACE), the torus' optional views None, its states the closed form's."""

import numpy as np
import pytest

import hbcore
from hbcore.curves import SOLUTION_INTERFACE

W = (1.3, np.sqrt(2.0))
C, F1, F2, P0 = 0.1, 0.3, 0.2, 0.5


def linear(forcing):
    return hbcore.System(mass=1.0, damping=C, stiffness=1.0, forcing=forcing)


def closed_form(tau, order):
    """d^order/dτ^order of the linear torus x = P0 + Σ Re(F_k e^{iω_kτ} / (1 − ω_k² + i c ω_k))."""
    out = np.zeros_like(tau) + (P0 if order == 0 else 0.0)
    for w, f in zip(W, (F1, F2)):
        out = out + np.real(f / (1 - w**2 + 1j * C * w) * (1j * w) ** order * np.exp(1j * w * tau))
    return out


def test_both_point_results_have_the_whole_interface():
    torus = hbcore.solve_quasiperiodic(linear({"cos": {(1, 0): F1, (0, 1): F2}}), W, hbcore.TorusBasis((2, 2)))
    sol = hbcore.solve(linear({"cos": {1: F1}}), W[0], hbcore.FourierBasis(2))
    for result in (torus, sol):
        missing = [m for m in SOLUTION_INTERFACE if not hasattr(result, m)]
        assert not missing, f"{type(result).__name__} lacks {missing}"
    assert torus.omega == W[0] and torus.n_dof == 1
    assert torus.period is None and torus.multipliers is None and torus.stable is None and torus.orbit is None


def test_the_torus_states_are_the_closed_form():
    torus = hbcore.solve_quasiperiodic(linear({"const": P0, "cos": {(1, 0): F1, (0, 1): F2}}), W,
                                       hbcore.TorusBasis((2, 2)))
    assert torus.success
    tau = np.linspace(0.0, 40.0, 301)
    for order, got in enumerate((torus.displacement(tau), torus.velocity(tau), torus.acceleration(tau))):
        assert np.max(np.abs(got - closed_form(tau, order))) < 2e-15  # measured 2.2e-16, 1.1e-16, 2.2e-16
    assert torus.mean == pytest.approx(P0, abs=1e-15)  # measured 0
    t, x, v = torus.time_series(64)
    assert t[-1] == pytest.approx(2 * np.pi / W[0] * 63 / 64) and np.max(np.abs(x - closed_form(t, 0))) < 2e-15
