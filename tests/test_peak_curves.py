"""Resonance peaks: ``ResponseBranch.peak`` and peak curves ``bifurcation_curve(family, branch.peak(), span)``.

References: the closed-form peak of a linear oscillator, the closed-form peak of the
first-harmonic Duffing equations, and dense continuations (whose largest sampled value can only
lie below the true peak) for a Duffing oscillator with more harmonics and a friction damper.
"""

import dataclasses

import numpy as np
import pytest
import scipy.optimize

import hbcore
from hbcore.errors import ArgumentError


def linear(zeta):
    """``x'' + 2ζ x' + x = cos Ωt``: the amplitude peaks at Ω = √(1 − 2ζ²) with 1/(2ζ√(1 − ζ²))."""
    return hbcore.System(mass=1.0, damping=2 * zeta, stiffness=1.0, forcing={"cos": {1: 1.0}})


C_DUFFING, G_DUFFING = 0.1, 0.3


def duffing(force):
    """``x'' + 0.1 x' + x + 0.3 x³ = F cos Ωt`` (λ = F)."""
    return hbcore.System(mass=1.0, damping=C_DUFFING, stiffness=1.0, forcing={"cos": {1: force}},
                         nonlinearities=[hbcore.Nonlinearity(f"{G_DUFFING}*x**3")])


def friction_damper(normal_load):
    """A friction damper: the main mass (DOF 0, forced) carries a light damper mass (DOF 1) on a
    spring; the damper mass rubs on the ground, ``N·tanh(v/0.1)``.  Stuck (large N) the main mass
    sees both springs, free (N = 0) one: the peak is lowest in between."""
    M = np.diag([1.0, 0.05])
    K = np.array([[1.5, -0.5], [-0.5, 0.5]])
    friction = hbcore.Nonlinearity("N*tanh(v/eps)", params={"N": normal_load, "eps": 0.1}, direction=[0, 1],
                                   name="friction")
    return hbcore.System(M, np.diag([0.01, 0.0]), K, forcing={"cos": {1: np.array([0.05, 0.0])}},
                         nonlinearities=[friction])


def test_peak_of_a_linear_oscillator_against_the_closed_form():
    zeta = 0.1
    br = hbcore.continue_response(linear(zeta), (0.2, 2.0), hbcore.FourierBasis(1))
    p = br.peak("amplitude")
    assert p.kind == "peak" and p.located and br.values[p.index] <= p.value <= br.values[p.index + 1]
    assert abs(p.value - np.sqrt(1 - 2 * zeta ** 2)) < 1e-12  # measured 0
    assert abs(p.peak - 1 / (2 * zeta * np.sqrt(1 - zeta ** 2))) < 1e-11  # measured 0
    rms = br.peak("rms")  # the same point: rms = amplitude/√2 for one harmonic
    assert abs(rms.value - p.value) < 1e-12 and abs(rms.peak * np.sqrt(2) - p.peak) < 1e-11
    curve = hbcore.bifurcation_curve(linear, p, (0.02, 0.6), lam0=zeta)
    assert curve.success and curve.values.min() == 0.02 and curve.values.max() == 0.6
    z = curve.values
    assert np.max(np.abs(curve.omega - np.sqrt(1 - 2 * z ** 2))) < 1e-10  # measured 1.8e-12
    exact = 1 / (2 * z * np.sqrt(1 - z ** 2))
    assert np.max(np.abs(curve.extra["peak"] / exact - 1)) < 1e-9  # measured 1.7e-11
    # the orbit of a point is the forced response at that ζ and Ω
    sol = curve.solution(3)
    assert np.max(np.abs(sol.problem.residual(sol.coefficients.ravel(), sol.omega))) < 1e-10


def test_duffing_peak_curve_against_the_first_harmonic_closed_form():
    """With one harmonic the HB equations are ``[(1 − Ω² + ¾γA²)² + (cΩ)²] A² = F²``; along that
    curve A is largest where its Ω-derivative vanishes, ``1 − Ω² + ¾γA² = c²/2``, so the peak has
    ``((c²/2)² + c²Ω²) A² = F²`` with ``Ω² = 1 + ¾γA² − c²/2``: a hardening peak, next to the fold."""
    br = hbcore.continue_response(duffing(0.5), (0.5, 3.0), hbcore.FourierBasis(1))
    p = br.peak("amplitude")
    assert p.value < br.folds[0].value < p.value + 0.01  # the fold right after the peak
    curve = hbcore.bifurcation_curve(duffing, p, (0.05, 1.0), lam0=0.5)
    assert curve.success
    c, g = C_DUFFING, G_DUFFING

    def peak_amplitude(force):
        return scipy.optimize.brentq(lambda A: ((c * c / 2) ** 2 + c * c * (1 + 0.75 * g * A * A - c * c / 2)) * A * A
                                     - force ** 2, 1e-9, 100.0, xtol=1e-15)

    A = np.array([peak_amplitude(f) for f in curve.values])
    assert np.max(np.abs(curve.extra["peak"] - A)) < 1e-10  # measured 2.4e-12
    assert np.max(np.abs(curve.omega - np.sqrt(1 + 0.75 * g * A ** 2 - c * c / 2))) < 1e-11  # measured 1.2e-13


def _dense_peak(system, span, basis, measure):
    """The largest sampled value of a dense continuation (ds <= 2e-3) and its Ω."""
    br = hbcore.continue_response(system, span, basis, arclength=hbcore.PseudoArclength(ds=1e-3, ds_max=2e-3),
                                  max_points=20000)
    values = measure(br)
    k = int(np.argmax(values))
    return values[k], br.omega[k]


@pytest.mark.slow
def test_duffing_peak_curve_against_dense_continuations():
    basis = hbcore.FourierBasis(5)
    p = hbcore.continue_response(duffing(0.5), (0.5, 3.0), basis).peak("amplitude")
    curve = hbcore.bifurcation_curve(duffing, p, (0.05, 1.0), lam0=0.5)
    for force in (0.2, 0.5, 0.9):
        j = int(np.argmin(np.abs(curve.values - force)))
        peak, omega = _dense_peak(duffing(curve.values[j]), (0.5, 3.5), basis, lambda b: b.amplitudes[:, 1])
        # a sample never exceeds the peak; measured 1.3e-6, 1.4e-8, 3.0e-7 below it
        assert 0 <= curve.extra["peak"][j] - peak < 1e-5
        assert abs(curve.omega[j] - omega) < 1e-3  # measured 7e-5, 6e-6, 2.5e-5


def test_friction_damper_peak_curve_against_dense_continuations():
    basis = hbcore.FourierBasis(5)
    branch = hbcore.continue_response(friction_damper(0.05), (0.5, 2.0), basis)
    p = branch.peak("amplitude", dof=0)
    curve = hbcore.bifurcation_curve((friction_damper(0.05), "N"), p, (0.04, 0.3))
    assert curve.success and curve.parameter == "N"
    amplitude = p.measure.value
    for load in (0.05, 0.2):
        j = int(np.argmin(np.abs(curve.values - load)))
        peak, omega = _dense_peak(friction_damper(curve.values[j]), (0.8, 1.4), basis,
                                  lambda b: amplitude(b.coefficients.reshape(b.n_points, -1)))
        assert 0 <= curve.extra["peak"][j] - peak < 2e-6  # measured 1.1e-7, 2.2e-7
        assert abs(curve.omega[j] - omega) < 1e-3  # measured 9.7e-5, 8.7e-5
    # the optimal normal load: the lowest peak of the curve, located as a special point
    (opt,) = curve.points("peak_extremum")
    lowest = amplitude(opt.coefficients.ravel())
    assert lowest <= curve.extra["peak"].min()
    for load in (opt.value - 0.005, opt.value + 0.005):  # an independent look on either side
        peak, _ = _dense_peak(friction_damper(load), (0.8, 1.4), basis,
                              lambda b: amplitude(b.coefficients.reshape(b.n_points, -1)))
        assert peak > lowest


def test_peak_bad_input():
    br = hbcore.continue_response(friction_damper(0.05), (0.5, 2.0), hbcore.FourierBasis(3))
    with pytest.raises(ArgumentError, match="`dof` is required"):
        br.peak("amplitude")
    with pytest.raises(ArgumentError, match="`measure` must be one of"):
        br.peak("energy", dof=0)
    with pytest.raises(ArgumentError, match="`harmonic` must be <= n_harmonics = 3"):
        br.peak("amplitude", dof=0, harmonic=4)
    with pytest.raises(ArgumentError, match="`harmonic` applies to measure='amplitude' only"):
        br.peak("rms", dof=0, harmonic=1)
    with pytest.raises(ArgumentError, match="`dof` must be < n_dof = 2"):
        br.peak("rms", dof=2)
    rising = hbcore.continue_response(linear(0.1), (0.2, 0.8), hbcore.FourierBasis(1))
    with pytest.raises(ArgumentError, match="largest at the end of the branch"):
        rising.peak()
    # a peak curve needs the PeakPoint (its measure) of a branch in Ω
    duff = hbcore.continue_response(duffing(0.5), (0.5, 3.0), hbcore.FourierBasis(1))
    with pytest.raises(ArgumentError, match="must be the PeakPoint of ResponseBranch.peak"):
        hbcore.bifurcation_curve(duffing, duff.folds[0], (0.1, 1.0), lam0=0.5, kind="peak")
    p = duff.peak("amplitude")
    with pytest.raises(ArgumentError, match="must be the peak of a branch in Ω"):
        hbcore.bifurcation_curve(duffing, dataclasses.replace(p, parameter="forcing_scale"), (0.1, 1.0), lam0=0.5)
