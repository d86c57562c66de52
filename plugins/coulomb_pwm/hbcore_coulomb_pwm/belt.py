r"""Self-excited friction: a mass on a moving belt with a velocity-weakening (Stribeck) law.

::

          belt ──► v_b  (constant)
        ══════════════════════
          │ friction F = N·μ(|v_r|)·sgn(v_r),   v_r = v_b − x'
        ┌─▼──────┐
        │ m = 1  │──► x
        └┬──┬────┘
       k=1  2ζ
        ═╧══╧═  ground

    x'' + 2ζx' + x = N(τ)·μ(|v_b − x'|)·sgn(v_b − x'),
    μ(s) = μd + (μs − μd)·exp(−s/vs)              (Stribeck: static μs, kinetic μd < μs)

The friction falls as the slip speed grows: energy flows in from the belt.  The equilibrium
``x* = N μ(v_b) − 2ζv_b`` (steady slip) has the effective damping ``2ζ + N μ'(v_b)`` with
``μ' < 0``: it is unstable below the critical belt speed ``v_c = vs·ln((μs − μd)N/(2ζ vs))`` (a
Hopf point; 0.549 for the defaults).  Below it the motion is a stick-slip limit cycle (stick: the mass rides with the belt, ``x' = v_b``, while the spring and damper force
``x + 2ζv_b`` stays below ``μs N``).  With a constant ``N`` the system is autonomous: the cycle
is found by :func:`hbcore.limit_cycle` with its period unknown.

Two laws, the same force on the left-hand side (``f = −F``):

``exact`` — :class:`ExactBeltFriction`
    DLFT projection with stick at the belt velocity (the plugin's :class:`~.friction.ExactCoulomb`
    with ``θ'`` replaced by the relative velocity ``x' − v_b``)::

        pred = B + εp·(x' − v_b)
        stick, |pred| < μs·N:   f = pred                     (∂f/∂B = 1, ∂f/∂x' = εp)
        slip:                   f = sgn(pred)·N·μ(|x' − v_b|)  (∂f/∂x' = sgn(pred)·N·μ'(s)·sgn(x' − v_b))

    At a converged HB solution the harmonics of ``f − B`` vanish on stick, so stick holds at
    ``x' = v_b`` up to the truncation; on slip the force is the Stribeck value.
``regularized`` — :func:`regularized_belt_friction`
    ``−N·μ(|v_r|)·sign(v_r)`` through :class:`hbcore.Nonlinearity` with ``regularize='tanh'``
    (``sign -> tanh(·/ε)``, ``|·| -> (·)tanh(·/ε)``).

A time-varying ``N(φ)`` (the paper's PWM load) makes the system forced at the load frequency;
it is solved by ``hbcore.solve`` at the load frequency (the stick-slip cycle locks onto it) or
on the torus with the load's own frequency.
"""

import numpy as np

import hbcore

from .friction import DEFAULT_PENALTY, LoadSampler

__all__ = ["ExactBeltFriction", "regularized_belt_friction", "belt_oscillator", "stribeck", "BELT_DEFAULTS"]

#: Belt case defaults: μs = 0.4, μd = 0.25, vs = 0.5, ζ = 0.05, N = 1.
BELT_DEFAULTS = {"mu_s": 0.4, "mu_d": 0.25, "v_s": 0.5, "zeta": 0.05, "normal": 1.0}


def stribeck(s, mu_s, mu_d, v_s):
    """``μ(s) = μd + (μs − μd)·exp(−s/vs)`` and its derivative ``μ'(s)``, for slip speed ``s >= 0``."""
    e = np.exp(-np.asarray(s, dtype=float) / v_s)
    return mu_d + (mu_s - mu_d) * e, -(mu_s - mu_d) / v_s * e


def _check(mu_s, mu_d, v_s, v_belt):
    for name, val in (("mu_s", mu_s), ("mu_d", mu_d), ("v_s", v_s), ("v_belt", v_belt)):
        if not np.isfinite(val) or val < 0 or (name == "v_s" and val == 0):
            raise ValueError(f"`{name}` must be a finite number {'> 0' if name == 'v_s' else '>= 0'}, got {val!r}.")
    if mu_d > mu_s:
        raise ValueError(f"`mu_d` = {mu_d} must be <= `mu_s` = {mu_s} (kinetic below static friction).")


class ExactBeltFriction(hbcore.Element):
    """Stribeck friction against a belt at ``v_belt``, stick enforced by DLFT (module docstring).

    Parameters
    ----------
    v_belt : float
        Belt velocity ``v_b >= 0``.
    load : float, loads.FourierLoad or loads.RectangularPulse
        Normal load ``N`` (a float is constant: the system is then autonomous).
    mu_s, mu_d, v_s : float
        Stribeck law.
    penalty : float
        DLFT penalty ``εp > 0``.
    direction : array_like, optional
    """

    uses_balance_force = True
    name = "belt_exact"

    def __init__(self, v_belt, load=1.0, *, mu_s=0.4, mu_d=0.25, v_s=0.5, penalty=DEFAULT_PENALTY, direction=None):
        v_belt, mu_s, mu_d, v_s = float(v_belt), float(mu_s), float(mu_d), float(v_s)
        _check(mu_s, mu_d, v_s, v_belt)
        penalty = float(penalty)
        if not np.isfinite(penalty) or penalty <= 0:
            raise ValueError(f"`penalty` must be a finite number > 0, got {penalty!r}.")
        self.constant = isinstance(load, (int, float, np.integer, np.floating)) and not isinstance(load, bool)
        self.sampler = LoadSampler(load)
        self.kappa = self.sampler.kappa
        self.time_varying = not self.constant
        self.v_belt, self.mu_s, self.mu_d, self.v_s, self.penalty = v_belt, mu_s, mu_d, v_s, penalty
        self.direction = None if direction is None else np.asarray(direction, dtype=float)
        self._cache = {}

    def normal(self, grid):
        """Normal load ``N`` at the samples of ``grid``."""
        if self.constant:
            return float(self.sampler.load.value(np.zeros(1))[0])
        if grid.key is not None and grid.key in self._cache:
            return self._cache[grid.key]
        N = self.sampler(grid.load_phase(self.kappa))
        if grid.key is not None:
            self._cache[grid.key] = N
        return N

    def evaluate(self, x, v, grid, balance=None):
        if balance is None:
            raise hbcore.DeclarationError(
                "ExactBeltFriction needs the balance force (harmonic balance only); integrate in time with "
                "hbcore_coulomb_pwm.reference_belt or use the regularized law."
            )
        N = self.normal(grid)
        rel = v - self.v_belt
        pred = balance + self.penalty * rel
        mu, dmu = stribeck(np.abs(rel), self.mu_s, self.mu_d, self.v_s)
        limit = self.mu_s * N
        inside = np.abs(pred) < limit
        sgn = np.sign(pred)
        force = np.where(inside, pred, sgn * N * mu)
        d_v = np.where(inside, self.penalty, sgn * N * dmu * np.sign(rel))
        return hbcore.ElementForces(force=force, d_v=d_v, d_balance=inside.astype(float))

    def stick_fraction(self, problem, a, omega):
        """Fraction of the AFT samples in stick (inside the cone) at the solution ``a``."""
        for e, (x, v, forces) in zip(problem.elements, problem.element_samples(a, omega)):
            if e is self:
                return float(np.mean(forces.d_balance))
        raise ValueError("this element is not part of `problem`.")

    def time_domain(self):
        return None

    def __repr__(self):
        return (f"<ExactBeltFriction v_belt={self.v_belt} mu_s={self.mu_s} mu_d={self.mu_d} v_s={self.v_s} "
                f"penalty={self.penalty} load={self.sampler.load!r}>")


def regularized_belt_friction(v_belt, load=1.0, *, mu_s=0.4, mu_d=0.25, v_s=0.5, eps=1e-3, direction=None):
    """The Stribeck belt law ``−N·μ(|v_b − x'|)·sign(v_b − x')`` regularised by ``tanh(·/ε)``.

    ``eps`` is absolute (a velocity).  A float ``load`` gives a time-invariant law
    (``time_varying = False``: :func:`hbcore.limit_cycle` accepts it).

    Returns
    -------
    hbcore.Nonlinearity
    """
    v_belt, mu_s, mu_d, v_s = float(v_belt), float(mu_s), float(mu_d), float(v_s)
    _check(mu_s, mu_d, v_s, v_belt)
    law = "-(mud + (mus - mud)*exp(-Abs(vb - v)/vs))*sign(vb - v)"
    params = {"mus": mu_s, "mud": mu_d, "vs": v_s, "vb": v_belt}
    constant = isinstance(load, (int, float, np.integer, np.floating)) and not isinstance(load, bool)
    if constant:
        return hbcore.Nonlinearity(f"Nn*({law})", params=dict(params, Nn=float(load)), regularize="tanh",
                                   eps=eps, direction=direction, name="belt_regularized")
    sampler = LoadSampler(load)
    return hbcore.Nonlinearity(law, params=params, q=sampler, kappa=sampler.kappa, regularize="tanh", eps=eps,
                               direction=direction, name="belt_regularized")


def belt_oscillator(v_belt, load=1.0, *, zeta=0.05, mu_s=0.4, mu_d=0.25, v_s=0.5, friction="exact",
                    eps=1e-3, penalty=DEFAULT_PENALTY):
    """The mass on a belt (module diagram) as an autonomous :class:`hbcore.System` (``forcing=None``).

    Parameters
    ----------
    v_belt : float
    load : float or a load of :mod:`hbcore_coulomb_pwm.loads`
    zeta, mu_s, mu_d, v_s : float
    friction : {'exact', 'regularized'}
    eps, penalty : float

    Returns
    -------
    hbcore.System
    """
    if not np.isfinite(zeta) or zeta < 0:
        raise ValueError(f"`zeta` must be a finite number >= 0, got {zeta!r}.")
    if friction == "exact":
        el = ExactBeltFriction(v_belt, load, mu_s=mu_s, mu_d=mu_d, v_s=v_s, penalty=penalty)
    elif friction == "regularized":
        el = regularized_belt_friction(v_belt, load, mu_s=mu_s, mu_d=mu_d, v_s=v_s, eps=eps)
    else:
        raise ValueError(f"`friction` must be one of ['exact', 'regularized'], got {friction!r}.")
    return hbcore.System(mass=1.0, damping=2.0 * zeta, stiffness=1.0, forcing=None, nonlinearities=[el],
                         name="mass_on_belt")
