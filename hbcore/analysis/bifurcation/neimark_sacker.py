"""Layer: analysis.  The Neimark–Sacker point of a forced periodic response followed in λ.

A pair of Floquet multipliers ``e^{±iθ}`` on the unit circle: Hill's pencil
``Z(s) = s² J₂ + s J₁ + J`` of the orbit (:meth:`hbcore.stability.Hill.pencil`) is singular at
the exponent ``s = iκ``, ``θ = κT``.  Unknowns ``z = (a, Ω, κ)``, parameter λ::

    R(a, Ω; λ) = 0               (n)   harmonic balance of family(λ)
    Re σ = Im σ = 0              (2)   Z(iκ) singular (the complex bordered test)

``κ`` starts from the critical multiplier at the start point, on the copy in ``(0, Ω/(2ν))``
(the others are shifted by multiples of ``iΩ/ν``); ``curve.extra['theta']`` is the angle
``θ = κ·2πν/Ω`` per point.  Along the curve κ may pass ``Ω/(2ν)`` (θ past π: the pair passes
−1 on the unit circle and goes on, as on the forced van der Pol oscillator, where shooting
confirms the points beyond) and θ grows past π; the multipliers' angle is θ folded into
``[0, π]``.  ``Z`` depends on ``a`` through ``J₁`` as well as ``J``, so ``wᴴ(∂Z/∂z)v`` is a
central difference of ``wᴴ Z v`` per unknown (one pencil per coordinate and side: for a few
dozen unknowns).  Codimension-2 points reported, on every copy of the exponent: the strong
resonances ``'resonance_1_4'``, ``'resonance_1_3'``, ``'resonance_1_2'`` where the folded angle
passes π/2, 2π/3, π, and ``'resonance_1_1'`` where θ passes a multiple of 2π; the curve ends
where κ changes sign (θ through 0: the pair meets at +1, the curve turns in λ and beyond it
would retrace itself with the conjugate pair).
"""

import numpy as np

from ...errors import ArgumentError
from ...orbit.singular import MatrixFunction, Singular
from ...stability import Hill
from .condition import ForcedCondition, register

__all__ = ["NeimarkSacker"]


class _Padded:
    """The orbit problem over ``y = (a, Ω)`` seen over ``z = (a, Ω, κ)`` (κ enters no equation of it)."""

    def __init__(self, orbit):
        self.orbit = orbit

    def residual(self, z, lam):
        return self.orbit.residual(z[:-1], lam)

    def jacobian(self, z, lam):
        J = self.orbit.jacobian(z[:-1], lam)
        return np.hstack([J, np.zeros((J.shape[0], 1))])

    def dlam(self, z, lam):
        return self.orbit.dlam(z[:-1], lam)


class _Pencil(MatrixFunction):
    """``Z(iκ)`` of the orbit ``a`` at ``(Ω, λ)`` over ``y = (a, Ω, κ)``."""

    complex = True

    def __init__(self, orbit):
        self.orbit = orbit
        self.hill = Hill()

    def matrix(self, y, lam):
        a, omega, kappa = y[:-2], float(y[-2]), float(y[-1])
        return self.hill.pencil(self.orbit.at(lam), a, omega).matrix(1j * kappa)[0]


@register
class NeimarkSacker(ForcedCondition):
    """Neimark–Sacker (torus) bifurcation: multipliers ``e^{±iθ}``."""

    kinds = ("neimark_sacker",)

    #: the sign of κ along the curve (set at its first accepted point)
    _kappa_sign = None

    def unknowns(self, setup):
        """``z = (a, Ω, κ)``: the forced response's unknowns and the critical exponent's Im κ."""
        orbit, y0 = super().unknowns(setup)
        return _Padded(orbit), np.append(y0, self._kappa0(setup, y0))

    def condition(self, setup, z0):
        return Singular(_Pencil(self.orbit), z0, setup.lam0, name="neimark-sacker: Z(iκ) singular")

    def _kappa0(self, setup, z0):
        """Im of the critical exponent at the start, on the copy in (0, Ω/(2ν))."""
        a, omega = z0[:-1], float(z0[-1])
        res = Hill().analyse(self.orbit.at(setup.lam0), a, omega)
        mu = np.asarray(res.multipliers)
        k = int(np.argmin(np.abs(np.abs(mu) - 1.0) + 10.0 * (np.abs(mu.imag) < 1e-6 * np.abs(mu))))
        if abs(mu[k].imag) < 1e-6 * abs(mu[k]):
            raise ArgumentError(f"`start` is not a neimark_sacker point: no complex multiplier pair near the unit "
                                f"circle (multipliers {np.round(mu, 6).tolist()}).")
        T = self.setup.basis.period(omega)
        return abs(float(np.angle(mu[k]))) / T

    def read(self, z, lam):
        omega = float(z[-2])
        return omega, omega, z[:-2].reshape(self.orbit.n_dof, self.orbit.n_coef)

    def extra(self, z, lam):
        return {"theta": float(z[-1]) * self.setup.basis.period(float(z[-2]))}

    def test_functions(self):
        """The strong resonances where the multipliers' angle (θ folded into [0, π]: the exponent
        iκ is one of the copies iκ + i·mΩ/ν) passes 2π/q: each test function vanishes, with a
        sign change, on every copy, so a curve whose κ moves on past Ω/(2ν) (θ past π: the
        pair passes −1 and comes back on the unit circle) reports them again.  ``resonance_1_1``
        (θ ≡ 0) is ``sin(θ/2)``, ``resonance_1_2`` (θ ≡ π) ``cos(θ/2)``, 1:3 and 1:4
        ``cos θ − cos(2π/q)``."""
        def theta(z):
            return float(z[-1]) * self.setup.basis.period(float(z[-2]))

        def resonance(target):
            return lambda z, lam, tangent, J: float(np.cos(theta(z)) - np.cos(target))

        return {"resonance_1_2": lambda z, lam, tangent, J: float(np.cos(theta(z) / 2)),
                "resonance_1_3": resonance(2 * np.pi / 3), "resonance_1_4": resonance(np.pi / 2),
                "resonance_1_1": lambda z, lam, tangent, J: float(np.sin(theta(z) / 2))}

    def stop(self, z, lam):
        """The curve ends where θ passes 0 (the 1:1 resonance): beyond it the pencil's real κ
        retraces the curve with the conjugate pair."""
        if self._kappa_sign is None:
            self._kappa_sign = np.sign(z[-1])
        if np.sign(z[-1]) != self._kappa_sign:
            return "the curve reached θ = 0, a 1:1 resonance (the multiplier pair meets at +1): it ends there"
        return ""
