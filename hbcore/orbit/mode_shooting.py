"""Layer: orbit.  Shooting for a nonlinear mode (EPMC): the period map with ω and ξ unknown.

The Extended Periodic Motion Concept (Krack 2015) asks for a periodic orbit of the autonomous
system

    M q'' + (C − 2ξωM) q' + K q + Σ w f = 0

at a given modal amplitude: the artificial term ``−2ξωM q'`` feeds back the energy the
damping and the dissipative laws take per period, so ω (the modal frequency) and ξ (the modal
damping ratio) are unknowns.  Discretised by shooting on the event-driven flow
(:class:`~hbcore.orbit.flow.PeriodFlow`), the unknowns are ``x = (y0, ω, ξ)`` (``y0`` the state
``(q, q', s)`` at τ = 0) and the equations the composition (:func:`hbcore.orbit.constraints.extend`)

    ModeShooting:     φ_T(y0; ω, ξ) − y0 = 0,  T = 2π/ω         (dim equations)
    LinearConstraint: nᵀ(y0 − y*) = 0                             (phase: a section through y*)
    ExactModalAmplitude:   a(y0, ω, ξ) − a* = 0                        (the level)

:func:`mode_shooting_problem` builds it.  Jacobian of the closure: ``∂/∂y0 = Φ(T) − I`` (the
monodromy matrix with the saltation matrices of every switch), ``∂/∂ω = F(y(T))·dT/dω +
2ξ ∂y(T)/∂c``, ``∂/∂ξ = 2ω ∂y(T)/∂c`` with ``c = 2ξω``: the parameter sensitivity ``∂y/∂c`` is a
forward difference (one extra recorded integration without the variational equations, step
``1e-6·(ω + |c|)``; the flow has variational equations in the state only), the rest analytic.
The amplitude is measured on the exact orbit by the orbit's quadrature (8-point Gauss-Legendre
on every integrator step): with ``q = Re Σ ψₙ e^{inωτ}``,

    'all':   a² = Σ_{n≥1} ψₙᴴ M ψₙ = (2/T)∫ (q − q̄)ᵀ M (q − q̄) dτ      (every harmonic, Parseval)
    'first': a² = ψ₁ᴴ M ψ₁                                            (the first harmonic only)

and its gradient by the same quadrature of ``∂q(τ)/∂x``: ``Φ(τ)`` at the nodes
(:meth:`PeriodFlow.sample_monodromy`), ``−(τ/ω) q'(τ) + 2ξ ∂q/∂c`` for ω (at a fixed phase
``ωτ``), ``2ω ∂q/∂c`` for ξ.
"""

import math

import numpy as np

from .constraints import LinearConstraint, extend
from .exact import PeriodicOrbit
from .flow import PeriodFlow
from .hybrid import HybridSystem
from .modal import AMPLITUDE_DEFINITIONS  # the definitions of harmonic balance's modes: the same two

__all__ = ["AMPLITUDE_DEFINITIONS", "ExactModalAmplitude", "ModeShooting", "mode_shooting_problem"]



class ModeShooting:
    """``φ_T(y0; ω, ξ) − y0`` over ``x = (y0, ω, ξ)``: the closure of an EPMC orbit (rectangular).

    A problem of the :mod:`hbcore.orbit.constraints` protocol (``dim`` equations, ``dim + 2``
    unknowns): compose a phase condition and an amplitude onto it.  One recorded integration
    (with the variational equations) serves the residual, the Jacobian and the quadratures at
    the same ``x``; the ``∂/∂c`` difference is a second one, made only for a Jacobian.

    Parameters
    ----------
    system : System
        The free (unforced) system; its damping ``C`` is kept, ``−2ξωM`` is added.
    subharmonic : int
    rtol, atol : float
        Integrator tolerances.
    max_events : int
    budget : tuple or None
        ``(max_periods, deadline)`` of :attr:`PeriodFlow.budget`, shared by every flow made.
    """

    def __init__(self, system, *, subharmonic=1, rtol=1e-10, atol=1e-12, max_events=2000, budget=None):
        if getattr(system, "is_sparse", False):
            system = system.dense()
        self.system = system
        self.subharmonic = int(subharmonic)
        self.n_dof = system.n_dof
        self.rtol, self.atol, self.max_events = rtol, atol, max_events
        self.budget = budget
        self.dim = HybridSystem(system, 1.0, self.subharmonic).dim
        self.n_unknowns = self.dim + 2
        self.n_fev = 0
        self.n_periods = 0
        self._runs = {}
        self._orbits = {}

    # ------------------------------------------------------------------ flows
    def effective_system(self, omega, xi):
        """The system with damping ``C − 2ξωM`` (the EPMC orbit is its free periodic orbit)."""
        return self.system.replace(damping=self.system.damping - 2.0 * xi * omega * self.system.mass)

    def flow(self, omega, c):
        """The :class:`PeriodFlow` of period ``2πν/ω`` with damping ``C − cM``."""
        h = HybridSystem(self.system.replace(damping=self.system.damping - c * self.system.mass), omega,
                         self.subharmonic)
        f = PeriodFlow(h, rtol=self.rtol, atol=self.atol, max_events=self.max_events)
        f.budget = self.budget
        return f

    def _run(self, x, *, shifted=False):
        """The recorded period at ``x`` (``shifted``: at ``c + δc``, no variational equations)."""
        x = np.asarray(x, dtype=float)
        key = (x.tobytes(), shifted)
        if key not in self._runs:
            if len(self._runs) > 6:
                self._runs.pop(next(iter(self._runs)))
            y0, omega, xi = x[:self.dim], float(x[self.dim]), float(x[self.dim + 1])
            c = 2.0 * xi * omega
            dc = self.fd_step(omega, c) if shifted else 0.0
            flow = self.flow(omega, c + dc)
            if self.budget is not None:
                flow.n_periods = self.n_periods
            rec = flow.run(y0, variational=not shifted, record=True)
            self.n_fev += flow.n_fev
            self.n_periods += 1
            self._runs[key] = (flow, rec, dc)
        return self._runs[key]

    @staticmethod
    def fd_step(omega, c):
        """Forward-difference step in ``c = 2ξω``: ``1e-6·(ω + |c|)`` (``c/ω = 2ξ`` is O(1) or less):
        the truncation error is ~1e-6 relative, the integrator's ~rtol/1e-6 (1e-4 at rtol 1e-10;
        measured 3e-5 on a Jenkins oscillator): Newton's rate, not the solution, depends on it."""
        return 1e-6 * (abs(omega) + abs(c))

    def orbit(self, x):
        """The recorded period at ``x`` as a :class:`~hbcore.orbit.exact.PeriodicOrbit` (cached: its
        quadrature serves the amplitude, its gradient and the result)."""
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        if key not in self._orbits:
            if len(self._orbits) > 3:
                self._orbits.pop(next(iter(self._orbits)))
            flow, rec, _ = self._run(x)
            y0 = x[:self.dim]
            self._orbits[key] = PeriodicOrbit(
                state0=y0.copy(), period=flow.h.period, monodromy=rec["Phi"], events=tuple(rec["events"]),
                stick_fraction=rec["stick_time"] / flow.h.period, fully_stuck=bool(rec["fully_stuck"]),
                residual=float(np.max(np.abs(rec["y"] - y0))), segments=rec["segments"], flow=flow)
        return self._orbits[key]

    # ------------------------------------------------------------------ protocol
    def residual(self, x, lam=None):
        """``φ_T(y0) − y0``, shape (dim,)."""
        x = np.asarray(x, dtype=float)
        return self._run(x)[1]["y"] - x[:self.dim]

    def sensitivity_c(self, x):
        """``(∂y(T)/∂c (dim,), flow and record at c + δc, δc)`` by the forward difference."""
        _, rec, _ = self._run(x)
        flow_s, rec_s, dc = self._run(x, shifted=True)
        return (rec_s["y"] - rec["y"]) / dc, flow_s, rec_s, dc

    def jacobian(self, x, lam=None):
        """``[Φ(T) − I, ∂R/∂ω, ∂R/∂ξ]``, shape (dim, dim + 2); held internal states get unit rows."""
        x = np.asarray(x, dtype=float)
        flow, rec, _ = self._run(x)
        omega, xi = float(x[self.dim]), float(x[self.dim + 1])
        d = self.dim
        J = np.zeros((d, d + 2))
        J[:, :d] = rec["Phi"] - np.eye(d)
        yc = self.sensitivity_c(x)[0]
        h = flow.h
        end = rec["segments"][-1].modes if rec["segments"] else rec["modes0"]
        F = h.field(h.period, rec["y"], end)
        J[:, d] = F * (-h.period / omega) + 2.0 * xi * yc
        J[:, d + 1] = 2.0 * omega * yc
        held = rec.get("stuck_states")
        if held is not None and held.size:  # a slider stuck all period: free in an interval (ShootingProblem)
            J[held] = 0.0
            J[held, held] = 1.0
        return J

    def dlam(self, x, lam=None):
        return np.zeros(self.dim)

    def node_sensitivities(self, x, n_per_period=0):
        """The orbit's quadrature and ``∂q/∂x`` at its nodes at a fixed phase ``θ = ωτ``.

        Returns
        -------
        t, w : ndarray, shape (K,)
            Nodes and weights of :meth:`PeriodicOrbit.quadrature`.
        y : ndarray, shape (2·n_dof, K)
            ``(q, q')`` at the nodes.
        D : ndarray, shape (n_dof, K, dim + 2)
            ``∂q(θ/ω)/∂x``: columns ``y0`` (from ``Φ(τ)``), ω, ξ.
        """
        x = np.asarray(x, dtype=float)
        n, d = self.n_dof, self.dim
        omega, xi = float(x[d]), float(x[d + 1])
        flow, rec, _ = self._run(x)
        t, w, y = self.orbit(x).nodes(n_per_period)
        D = np.empty((n, t.size, d + 2))
        if rec["Phi"] is not None:
            D[:, :, :d] = flow.sample_monodromy(rec["segments"], t)[:, :n, :].transpose(1, 0, 2)
        _, flow_s, rec_s, dc = self.sensitivity_c(x)
        qc = (flow_s.sample(rec_s["segments"], t)[:n] - y[:n]) / dc
        D[:, :, d] = -(t / omega) * y[n:2 * n] + 2.0 * xi * qc
        D[:, :, d + 1] = 2.0 * omega * qc
        return t, w, y, D


class ExactModalAmplitude:
    """``a(x) − a* = 0``: the modal amplitude of the exact orbit (all harmonics, or the first).

    A constraint of the :mod:`hbcore.orbit.constraints` protocol over the unknowns of a
    :class:`ModeShooting` (the definitions and the gradient: module docstring).

    Parameters
    ----------
    shooting : ModeShooting
    amplitude : float
        ``a* > 0``.
    definition : {'all', 'first'}
    """

    n_equations = 1

    def __init__(self, shooting, amplitude, *, definition="all"):
        if definition not in AMPLITUDE_DEFINITIONS:
            raise ValueError(f"`definition` must be one of {AMPLITUDE_DEFINITIONS}, got {definition!r}.")
        self.shooting = shooting
        self.amplitude = float(amplitude)
        self.definition = definition
        self.M = np.asarray(shooting.system.mass, dtype=float)
        self.name = f"modal amplitude ({definition} harmonics) = {self.amplitude:.6g}"

    def _n_per_period(self):
        # the first harmonic's weight cos(ωτ) needs nodes of its own on long (stuck) steps
        return 16 if self.definition == "first" else 0

    def _parts(self, t, w, q, omega):
        """``(u, a²)``: ``a² = Σ_k w_k (stuff)`` and the (n, K) weights ``u`` with ``∂a² = Σ u·∂q``."""
        if self.definition == "all":
            qm = q - (q * w).sum(axis=1, keepdims=True)
            Mq = self.M @ qm
            return 4.0 * Mq * w, 2.0 * float((qm * Mq * w).sum())
        theta = omega * t / self.shooting.subharmonic
        cs = 2.0 * (q * (w * np.cos(theta))).sum(axis=1)
        sn = 2.0 * (q * (w * np.sin(theta))).sum(axis=1)
        a2 = float(cs @ self.M @ cs + sn @ self.M @ sn)
        u = 2.0 * (2.0 * w) * ((self.M @ cs)[:, None] * np.cos(theta) + (self.M @ sn)[:, None] * np.sin(theta))
        return u, a2

    def measure(self, x):
        """The modal amplitude of the orbit at ``x``."""
        t, w, y = self.shooting.orbit(x).nodes(self._n_per_period())
        q = y[:self.shooting.n_dof]
        return math.sqrt(max(self._parts(t, w, q, float(x[self.shooting.dim]))[1], 0.0))

    def residual(self, x, lam=None):
        return np.array([self.measure(x) - self.amplitude])

    def jacobian(self, x, lam=None):
        """``∂a/∂x``, shape (1, dim + 2)."""
        sh = self.shooting
        t, w, y, D = sh.node_sensitivities(x, self._n_per_period())
        u, a2 = self._parts(t, w, y[:sh.n_dof], float(x[sh.dim]))
        grad = np.einsum("nk,nkj->j", u, D)
        return (grad / (2.0 * math.sqrt(max(a2, 1e-300))))[None, :]

    def dlam(self, x, lam=None):
        return np.zeros(1)


def mode_shooting_problem(shooting, section_point, section_normal, amplitude, *, definition="all"):
    """The square EPMC shooting problem over ``x = (y0, ω, ξ)`` (module docstring).

    Parameters
    ----------
    shooting : ModeShooting
    section_point : ndarray, shape (dim,)
        ``y*``, a point of the phase section (the seed's state there).
    section_normal : ndarray, shape (2·n_dof,)
        ``n`` on ``(q, q')``: the section is ``nᵀ(y0 − y*) = 0`` (transversal: the flow's
        direction at the seed).
    amplitude : float
    definition : {'all', 'first'}

    Returns
    -------
    Extended
        ``dim + 2`` equations over ``dim + 2`` unknowns.
    """
    n2 = 2 * shooting.n_dof
    row = np.zeros(shooting.n_unknowns)
    row[:n2] = np.asarray(section_normal, dtype=float)
    phase = LinearConstraint(row, value=float(row[:n2] @ np.asarray(section_point, dtype=float)[:n2]),
                             name="phase: the section through the seed, across the flow")
    return extend(shooting, phase, ExactModalAmplitude(shooting, amplitude, definition=definition))
