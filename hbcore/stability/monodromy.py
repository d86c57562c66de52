"""Layer: analysis.  The time-domain methods, :class:`Monodromy` and :class:`Saltation`.

Both use only the :class:`~hbcore.OrbitProblem` contract of the orbit they are given: its
states on a time grid (:meth:`~hbcore.OrbitProblem.states`) and, for the monodromy method, the
stiffness and damping partials of the one element assembly
(:func:`hbcore.orbit.assembly.sampled_forces`); the saltation method refines the orbit to the
exact one and takes the eigenvalues of its event-driven monodromy matrix.  Equations:
:mod:`hbcore.stability.hill` (module docstring).
"""

from dataclasses import dataclass, replace

import numpy as np
from scipy.integrate import solve_ivp

from .. import _validate
from ..elements import SampleGrid
from ..errors import HBError
from ..orbit.assembly import element_entries, sampled_forces
from ..orbit.flow import expm_batch
from ..orbit.hybrid import variational_matrix
from .method import StabilityMethod, check_local

__all__ = ["Monodromy", "Saltation"]


# --------------------------------------------------------------------------------------------
# Monodromy
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Monodromy(StabilityMethod):
    """Floquet multipliers from the monodromy matrix integrated along the HB orbit.

    Parameters
    ----------
    n_steps : int or None
        Magnus steps per response period; default ``max(1024, 64·H)`` rounded up to a multiple of
        ``8·ν`` (so that steps end where piecewise-constant loads of period ``2π/Ω·κ`` usually jump:
        at quarters, halves and eighths of the load period).
    integrator : {'magnus', 'solve_ivp'}
        Fourth-order Magnus (default) or adaptive ``scipy.integrate.solve_ivp``.
    method, rtol, atol : str, float, float
        Options of ``solve_ivp``.
    tol : float
        Stability tolerance on ``|μ|``.
    """

    n_steps: int = None
    integrator: str = "magnus"
    method: str = "DOP853"
    rtol: float = 1e-11
    atol: float = 1e-12
    tol: float = 1e-6
    name = "monodromy"

    def __post_init__(self):
        if self.n_steps is not None:
            _validate.positive_int("n_steps", self.n_steps)
        _validate.one_of("integrator", self.integrator, {"magnus", "solve_ivp"})

    def _steps(self, basis):
        if self.n_steps is not None:
            return int(self.n_steps)
        base = 8 * basis.subharmonic
        n = max(1024, 64 * basis.n_freq)
        return int(-(-n // base) * base)

    def system_matrix(self, problem, a, omega, tau):
        """``A(τ)`` of the variational equation at times ``tau`` (m,), shape (m, 2n_dof, 2n_dof).

        The states come from the problem (:meth:`~hbcore.OrbitProblem.states`), the stiffness and
        damping partials from the one element assembly (:func:`hbcore.orbit.assembly.sampled_forces`).
        """
        s = problem.system
        tau = np.asarray(tau, dtype=float)
        q, qd = problem.states(a, omega, tau)
        entries = element_entries(problem.elements, s.n_dof)
        grid = SampleGrid(tau, float(omega), problem.basis.subharmonic, None)
        _, kx, kv = sampled_forces(entries, q, qd, grid)
        return variational_matrix(np.linalg.inv(s.mass), s.stiffness + kx, s.damping + kv)

    def matrix(self, problem, a, omega):
        """The monodromy matrix ``Φ(T)``, shape (2n_dof, 2n_dof)."""
        check_local(problem, "monodromy")
        a = np.asarray(a, dtype=float).ravel()
        T = problem.basis.period(omega)
        m = 2 * problem.n_dof
        if self.integrator == "solve_ivp":
            def rhs(t, y):
                A = self.system_matrix(problem, a, omega, np.array([t]))[0]
                return (A @ y.reshape(m, m)).ravel()

            sol = solve_ivp(rhs, (0.0, T), np.eye(m).ravel(), method=self.method, rtol=self.rtol,
                            atol=self.atol)
            if not sol.success:
                raise RuntimeError(f"monodromy: solve_ivp failed: {sol.message}")
            return sol.y[:, -1].reshape(m, m)
        N = self._steps(problem.basis)
        h = T / N
        c = np.array([0.5 - np.sqrt(3) / 6, 0.5 + np.sqrt(3) / 6])
        t0 = np.arange(N) * h
        A = self.system_matrix(problem, a, omega, (t0[:, None] + c * h).ravel()).reshape(N, 2, m, m)
        A1, A2 = A[:, 0], A[:, 1]
        Om = 0.5 * h * (A1 + A2) + (np.sqrt(3) / 12.0) * h**2 * (A2 @ A1 - A1 @ A2)
        E = expm_batch(Om)
        Phi = np.eye(m)
        for k in range(N):
            Phi = E[k] @ Phi
        return Phi

    def multipliers(self, problem, a, omega):
        return np.linalg.eigvals(self.matrix(problem, a, omega))


# --------------------------------------------------------------------------------------------
# Saltation (exact non-smooth orbits)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Saltation(StabilityMethod):
    """Floquet multipliers of the *exact* orbit: event-driven monodromy with saltation matrices.

    The HB solution seeds :func:`hbcore.refine` (shooting on the Filippov period map); the
    multipliers are the eigenvalues of its monodromy matrix, which carries a saltation matrix at
    every switch and the constrained (reduced) dynamics during stick (``docs/refine.md``).  The
    method for laws HB only approximates — set-valued friction, DLFT elements that declare their
    switching (``Element.events()``); for smooth laws it equals Hill and monodromy.

    Parameters
    ----------
    rtol, atol : float
        Integrator tolerances of the shooting.
    tol : float
        Stability tolerance on ``|μ|``.
    """

    rtol: float = 1e-10
    atol: float = 1e-12
    tol: float = 1e-6
    name = "saltation"
    local = False

    def analyse(self, problem, a, omega):
        from ..orbit import refine  # lazy: the orbit layer sits above the stability stage
        from ..results import Solution

        coef = np.asarray(a, dtype=float).reshape(problem.n_dof, problem.n_coef)
        seed = Solution(omega=float(omega), coefficients=coef, basis=problem.basis, success=True,
                        status="CONVERGED", message="seed", problem=problem)
        r = refine(seed, rtol=self.rtol, atol=self.atol, stability_tol=self.tol)
        if not r.success:
            raise HBError(f"saltation: the exact orbit was not found at Ω={omega:g}: {r.message}")
        out = self._result(problem, omega, np.asarray(r.multipliers, dtype=complex))
        if r.status != "CONVERGED":
            out = replace(out, message=r.message)
        return out

    def multipliers(self, problem, a, omega):
        return self.analyse(problem, a, omega).multipliers
