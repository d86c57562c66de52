"""Layer: orbit.  The extended periodic motion concept (EPMC): a nonlinear mode as an orbit problem.

A nonlinear mode (Krack 2015) is a periodic solution of the *autonomous* system with a
self-excitation term that cancels the damping over a period,

    M q'' + (C − 2ξωM) q' + K q + Σ w f(wᵀq, wᵀq') = p₀,

with the modal frequency ω and the modal damping ratio ξ unknown.  With the harmonic-balance
residual ``R(A, ω)`` of :class:`~hbcore.HBProblem` (``R = K A + ω C A Dᵀ + ω² M A (D²)ᵀ + ...``)
the added term is ``−2ξω² M A Dᵀ``.  The level is fixed by the **modal amplitude** ``a``: with
``q(τ) = Re Σₙ ψₙ e^{inωτ}`` (``ψₙ = c_n − i s_n`` from the cosine and sine coefficients),

    a² = Σ_{n≥1} ψₙᴴ M ψₙ = Σ_{n≥1} (c_nᵀ M c_n + s_nᵀ M s_n)      (definition ``'all'``, NLvib's)

or the first harmonic alone (``'first'``).  As in NLvib the unknowns are scaled by ``a``: the
problem is posed over ``y = (Ψ, ω, ξ)`` with ``A = a Ψ`` and the parameter ``λ = log a``, so the
unknowns and the equations are O(1) at every level:

    E(y, λ) = [ R(aΨ, ω)/(a·s) − 2ξω² (M⊗D) Ψ / s ]      (n equations; s a stiffness scale)
              [ e_dᵀ Ψ                              ]      (phase: sine of harmonic 1 of DOF d)
              [ Ψᵀ G Ψ − 1                          ]      (modal amplitude, G = M ⊗ diag(harmonics))

Its Jacobian is analytic: ``∂/∂Ψ = (J_R(aΨ, ω) − 2ξω² M⊗D)/s``,
``∂/∂ω = (∂R/∂ω/a − 4ξω (M⊗D)Ψ)/s``,
``∂/∂ξ = −2ω² (M⊗D)Ψ/s``, ``∂/∂λ = (J_R Ψ − R/a)/s`` (the linear part is homogeneous of degree
one in ``A`` and drops out); the constraints' rows are ``e_d`` and ``2GΨ``.  Nothing here changes
the harmonic-balance discretisation; the march in ``a`` is :mod:`hbcore.analysis.modes`.
"""

import numpy as np
import scipy.sparse

from .. import _validate
from .constraints import LinearConstraint, extend

__all__ = ["AMPLITUDE_DEFINITIONS", "ModalAmplitude", "ModalProblem", "harmonic_weights", "modal_amplitude",
           "mode_problem"]

#: The modal-amplitude definitions: every harmonic (NLvib's) or the first alone.
AMPLITUDE_DEFINITIONS = ("all", "first")


def harmonic_weights(n_coef, definition="all"):
    """Weights of the coefficients in ``a²``, shape (n_coef,): 1 on the harmonics counted, 0 on the mean.

    Parameters
    ----------
    n_coef : int
        Coefficients per DOF (layout of :mod:`hbcore.fourier`, ``ν = 1``).
    definition : {'all', 'first'}
    """
    definition = _validate.one_of("definition", definition, AMPLITUDE_DEFINITIONS)
    w = np.zeros(int(n_coef))
    w[1:] = 1.0
    if definition == "first":
        w[3:] = 0.0
    return w


def modal_amplitude(coefficients, mass, definition="all"):
    """The modal amplitude ``a`` of harmonic-balance coefficients (module docstring).

    Parameters
    ----------
    coefficients : array_like, shape (..., n_dof, n_coef)
        Fourier coefficients (layout of :mod:`hbcore.fourier`, ``ν = 1``); leading axes are
        points.
    mass : array_like or sparse, shape (n_dof, n_dof)
        The mass matrix ``M`` (symmetric; a number for one DOF).
    definition : {'all', 'first'}
        ``a² = Σ_{n≥1} ψₙᴴ M ψₙ`` over every harmonic (NLvib's), or over the first alone.

    Returns
    -------
    float or ndarray, shape (...)
    """
    A = np.asarray(coefficients, dtype=float)
    M = mass.toarray() if scipy.sparse.issparse(mass) else np.atleast_2d(np.asarray(mass, dtype=float))
    w = harmonic_weights(A.shape[-1], definition)
    a2 = np.einsum("...ik,ij,...jk,k->...", A, M, A, w)
    out = np.sqrt(np.maximum(a2, 0.0))
    return float(out) if out.ndim == 0 else out


def harmonic_shares(coefficients, mass):
    """Each harmonic's share of ``a²`` (definition ``'all'``), shape (..., H): sums to one."""
    A = np.asarray(coefficients, dtype=float)
    M = mass.toarray() if scipy.sparse.issparse(mass) else np.asarray(mass, dtype=float)
    per = np.einsum("...ik,ij,...jk->...k", A, M, A)[..., 1:]
    per = per[..., 0::2] + per[..., 1::2]
    total = np.sum(per, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return per / total


class ModalAmplitude:
    """``Ψᵀ G Ψ − 1 = 0`` over ``y = (Ψ, ω, ξ)``: the scaled coefficients have modal amplitude one.

    A constraint of the :mod:`hbcore.orbit.constraints` protocol; ``G = M ⊗ diag(w)`` with the
    weights of :func:`harmonic_weights`.

    Parameters
    ----------
    mass : array_like, shape (n_dof, n_dof)
    n_coef : int
    n_unknowns : int
        Length of ``y`` (at least ``n_dof·n_coef``).
    definition : {'all', 'first'}
    """

    n_equations = 1

    def __init__(self, mass, n_coef, n_unknowns, definition="all"):
        M = mass.toarray() if scipy.sparse.issparse(mass) else np.asarray(mass, dtype=float)
        self.definition = _validate.one_of("definition", definition, AMPLITUDE_DEFINITIONS)
        self.G = scipy.sparse.kron(scipy.sparse.csr_matrix(M), scipy.sparse.diags(harmonic_weights(n_coef, definition)),
                                   format="csr")
        self.n = self.G.shape[0]
        self.n_unknowns = int(n_unknowns)
        self.name = f"modal amplitude ({self.definition})"

    def residual(self, y, lam=None):
        psi = y[:self.n]
        return np.array([psi @ (self.G @ psi) - 1.0])

    def jacobian(self, y, lam=None):
        row = np.zeros((1, self.n_unknowns))
        row[0, :self.n] = 2.0 * (self.G @ y[:self.n])
        return row

    def dlam(self, y, lam=None):
        return np.zeros(1)


class ModalProblem:
    """The scaled EPMC equations ``E(y, λ)`` over ``y = (Ψ, ω, ξ)``, ``λ = log a`` (module docstring).

    ``n`` equations and ``n + 2`` unknowns (the constraints protocol): compose the phase and
    the amplitude with :func:`mode_problem`.

    Parameters
    ----------
    problem : HBProblem
        Harmonic balance of the system as the user gave it (``subharmonic`` 1).
    scale : float
        ``s > 0``, divides the equations (a stiffness of the system: the residual then has the
        size of ``Ψ``).
    """

    def __init__(self, problem, scale=1.0):
        self.base = problem
        self.system = problem.system
        self.basis = problem.basis
        self.n_dof, self.n_coef = problem.n_dof, problem.n_coef
        self.n = problem.n_unknowns
        self.n_unknowns = self.n + 2
        self.scale = _validate.finite_float("scale", scale, minimum=0.0, strict_minimum=True)
        M = self.system.mass
        M = scipy.sparse.csr_matrix(M)
        # differentiate acts on each row: of the identity it gives Dᵀ
        D = scipy.sparse.csr_matrix(self.basis.differentiate(np.eye(self.n_coef)).T)
        self._MD = scipy.sparse.kron(M, D, format="csr")  # (M⊗D) Ψ: the coefficients of M q'/ω
        if not problem.sparse:
            self._MD = self._MD.toarray()

    def split(self, y):
        """``(Ψ (n,), ω, ξ)`` of ``y``."""
        return y[:self.n], float(y[self.n]), float(y[self.n + 1])

    def coefficients(self, y, lam):
        """The physical coefficients ``A = e^λ Ψ``, shape (n_dof, n_coef)."""
        return (np.exp(lam) * y[:self.n]).reshape(self.n_dof, self.n_coef)

    def residual(self, y, lam):
        """``E(y, λ)`` (the n harmonic-balance equations), shape (n,)."""
        psi, om, xi = self.split(y)
        a = np.exp(lam)
        R = self.base.residual(a * psi, om)
        return (R / a - (2.0 * xi * om * om) * (self._MD @ psi)) / self.scale

    def jacobian(self, y, lam):
        """``[∂E/∂Ψ, ∂E/∂ω, ∂E/∂ξ]``, shape (n, n + 2) (dense, or CSR for a sparse problem)."""
        return self.jacobian_and_dlam(y, lam)[0]

    def dlam(self, y, lam):
        """``∂E/∂λ = (J_R Ψ − R/a)/s``, shape (n,)."""
        return self.jacobian_and_dlam(y, lam)[1]

    def jacobian_and_dlam(self, y, lam):
        """:meth:`jacobian` and :meth:`dlam` from one evaluation of the harmonic-balance Jacobian."""
        psi, om, xi = self.split(y)
        a = np.exp(lam)
        p = self.base
        R = p.residual(a * psi, om)  # the protocol: jacobian and dlam reuse this evaluation
        J = p.jacobian(a * psi, om)
        mdpsi = self._MD @ psi
        cols = np.column_stack([p.dlam(a * psi, om) / a - (4.0 * xi * om) * mdpsi, -2.0 * om * om * mdpsi])
        d_lam = (J @ psi - R / a) / self.scale
        Jpsi = J - (2.0 * xi * om * om) * self._MD
        if scipy.sparse.issparse(Jpsi):
            return scipy.sparse.hstack([Jpsi, scipy.sparse.csr_matrix(cols)], format="csr") / self.scale, d_lam
        return np.hstack([Jpsi, cols]) / self.scale, d_lam

    def __repr__(self):
        return f"<ModalProblem {self.system!r}, {self.n_unknowns} unknowns (Ψ, ω, ξ)>"


def mode_problem(problem, *, phase_dof=0, definition="all", scale=1.0):
    """The square EPMC problem: :class:`ModalProblem` + the phase + :class:`ModalAmplitude`.

    Parameters
    ----------
    problem : HBProblem
        Of the unforced system (``subharmonic`` 1).
    phase_dof : int
        DOF whose first-harmonic sine coefficient vanishes (the time origin at its peak).
    definition : {'all', 'first'}
    scale : float
        Divides the harmonic-balance equations (:class:`ModalProblem`).

    Returns
    -------
    Extended
        Over ``y = (Ψ, ω, ξ)`` (shape ``n_dof·n_coef + 2``) in ``λ = log a``.
    """
    mp = ModalProblem(problem, scale)
    d = _validate.positive_int("phase_dof", phase_dof, minimum=0)
    if d >= mp.n_dof:
        raise ValueError(f"`phase_dof` must be < n_dof = {mp.n_dof}, got {d}.")
    row = np.zeros(mp.n_unknowns)
    row[d * mp.n_coef + 1] = 1.0
    amp = ModalAmplitude(problem.system.mass, mp.n_coef, mp.n_unknowns, definition)
    return extend(mp, LinearConstraint(row, name=f"phase: sin1 of dof {d}"), amp)
