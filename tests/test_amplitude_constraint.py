"""A new constraint composed on the orbit layer without touching a discretisation: a fixed amplitude
with the damping scale as an unknown (hbcore/orbit/amplitude.py), against closed forms."""

import numpy as np
import pytest

import hbcore
from hbcore.orbit.amplitude import HarmonicAmplitude, unknown_damping


def _solve(problem, z0):
    fun, jac = problem.at(None)
    res = hbcore.newton(fun, z0, jac=jac)
    assert res.success, res.message
    return res.x


def test_linear_oscillator_needs_zero_net_damping():
    """x'' + μ·0.1 x' + 4x = 0 has a free periodic orbit only at μ = 0, at ω = 2, any amplitude."""
    b = hbcore.FourierBasis(3)
    problem = unknown_damping(hbcore.System(1.0, 0.1, 4.0), b, 0.7)
    z0 = np.zeros(b.n_coef + 2)
    z0[1], z0[2], z0[-2], z0[-1] = 0.05, 0.63, 1.8, 0.4
    z = _solve(problem, z0)
    assert abs(z[-2] - 2.0) < 2e-14  # measured 2.2e-15
    assert abs(z[-1]) < 2e-12  # measured 1.7e-13
    assert abs(z[2] - 0.7) < 1e-14 and np.max(np.abs(np.delete(z[:-2], 2))) < 1e-14


@pytest.mark.parametrize("c3", [0.05, 0.2])
def test_duffing_with_cubic_damping_one_harmonic_is_the_energy_balance(c3):
    """x'' + μc x' + c3 x'³ + x + k3 x³ = 0 with x = A cos ωτ (one harmonic): the cosine balance is
    the backbone ω² = 1 + ¾k3A², the sine balance (energy) μ = −¾ c3 A² ω² / c."""
    k3, c, A = 0.5, 0.1, 0.8
    s = hbcore.System(1.0, c, 1.0, nonlinearities=[hbcore.Nonlinearity(f"{k3}*x**3 + {c3}*v**3")])
    b = hbcore.FourierBasis(1)
    z0 = np.zeros(b.n_coef + 2)
    z0[2], z0[-2], z0[-1] = A, 1.1, -0.5
    z = _solve(unknown_damping(s, b, A), z0)
    w = np.sqrt(1.0 + 0.75 * k3 * A**2)
    assert abs(z[-2] - w) < 1e-14  # measured 0
    assert z[-1] == pytest.approx(-0.75 * c3 * A**2 * w**2 / c, abs=1e-14)  # measured 7e-16, 1.6e-15


def test_many_harmonics_the_damping_balances_the_energy_of_the_orbit_found():
    """With 7 harmonics there is no closed form, but the energy balance holds on any periodic orbit:
    ∮ (μ c v + c3 v³) v dτ = 0, i.e. μ = −c3⟨v⁴⟩/(c⟨v²⟩) from the orbit's own states."""
    k3, c, c3, A = 0.5, 0.1, 0.05, 0.8
    s = hbcore.System(1.0, c, 1.0, nonlinearities=[hbcore.Nonlinearity(f"{k3}*x**3 + {c3}*v**3")])
    b = hbcore.FourierBasis(7)
    problem = unknown_damping(s, b, A)
    z0 = np.zeros(b.n_coef + 2)
    z0[2], z0[-2], z0[-1] = A, 1.1, -0.5
    z = _solve(problem, z0)
    cycle = problem.problem.problem  # free_parameter(UnknownFrequency(...))
    tau = np.arange(4096) * 2 * np.pi / z[-2] / 4096
    _, v = cycle.states(z[:-1], z[-1], tau)
    assert z[-1] == pytest.approx(-c3 * np.mean(v**4) / (c * np.mean(v**2)), abs=2e-13)  # measured 2e-14
    # the higher harmonics move the answer away from the one-harmonic closed form (by ~3 %)
    assert abs(z[-1] - (-0.2976)) > 1e-3
    assert np.hypot(z[1], z[2]) == pytest.approx(A, abs=1e-14)


def test_the_amplitude_constraint_jacobian_and_arguments():
    g = HarmonicAmplitude(5, 12, 0.3, dof=1, harmonic=2)
    z = np.random.default_rng(1).standard_normal(12)
    fd = np.array([(g.residual(z + 1e-7 * e) - g.residual(z - 1e-7 * e))[0] / 2e-7 for e in np.eye(12)])
    np.testing.assert_allclose(g.jacobian(z)[0], fd, atol=1e-9)  # measured 6.6e-11
    assert (g.i_sin, g.i_cos) == (5 + 3, 5 + 4)
    with pytest.raises(ValueError, match="amplitude"):
        HarmonicAmplitude(5, 12, -1.0)
    with pytest.raises(ValueError, match="outside"):
        HarmonicAmplitude(5, 9, 1.0, dof=1, harmonic=2)
