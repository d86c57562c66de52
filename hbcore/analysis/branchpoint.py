"""Layer: analysis.  Branch points of response branches: their test function and the start of the crossing branch.

Detection
---------
On a branch of ``R(a, λ) = 0`` the continuation solves, at every point, the bordered system

    A(a, λ) = [ J    R_λ ]      (J = ∂R/∂a, R_λ = ∂R/∂λ, t the unit tangent)
              [ tᵀ    0  ]

``A`` is regular at every regular point of the curve, folds included (there ``J`` is singular
but ``[J, R_λ]`` still has rank ``n`` and ``t`` spans its null space).  At a simple branch point
two branches cross, ``[J, R_λ]`` has a two-dimensional null space and ``A`` is singular: ``det A``
changes sign there and only there (Keller; AUTO's and BifurcationKit's branch-point test of the
bordered Jacobian).  ``det J`` (equivalently ``Π(μ − 1)`` of the Floquet multipliers) changes
sign at folds *and* branch points, which is why the multiplier test alone cannot tell them
apart.  :class:`BorderedTest` is ``det A`` as a test function of the continuation, rescaled by
its value at the first point (``sign · exp(log|det A| − log|det A₀|)``: no overflow for large
problems, the same zeros); its zeros are located by the continuation like any test function.
A sign change where the located value is not small beside the bracketing values is a jump of
``J`` at a kink of a non-smooth law, not a zero, and is dropped (:func:`is_zero`).

Switching
---------
At the located point the two right null vectors of ``[J, R_λ]`` span the tangents of both
branches; ``t₁`` (the old branch's, from its neighbours' tangents) and ``φ ⟂ t₁`` are a basis,
``ψ`` the left null vector.  The tangent ``t₂ = α t₁ + β φ`` of the crossing branch solves the
algebraic branching equation ``ψᵀ D²R[t₂, t₂] = 0``, i.e. ``a₁₁α² + 2a₁₂αβ + a₂₂β² = 0`` with
``a_ij = ψᵀ D²R[v_i, v_j]`` (``D²R`` by central differences of ``[J, R_λ]``; ``a₁₁ ≈ 0`` since
``t₁`` is a root).  For a pitchfork of a symmetric system ``a₂₂ = 0`` and ``t₂ = φ`` (the
symmetry-breaking direction); for a transcritical point ``t₂`` is tilted.  The first point of
the new branch solves ``R = 0`` on the hyperplane ``⟨t₂, z − z*⟩ = ε``.
"""

import logging
import math

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from ..errors import ArgumentError, ConvergenceError
from ..fourier import FourierBasis
from ..newton import newton
from ..orbit.family import ResponseFamily
from ..stability import Hill
from .response import resample_coefficients

__all__ = ["BorderedTest", "branch_point_start", "branching_tangents", "is_zero", "period_doubled_start"]

logger = logging.getLogger(__name__)

#: A located zero of ``det A`` whose value exceeds this fraction of the bracketing values is a
#: jump (a kink of ``J``), not a zero.  Measured: smooth zeros come out at 1e-12 .. 1e-9 of the
#: bracket (Brent to the continuation's ``xtol``), the jumps at the Jenkins slip onset at 0.1 .. 1.
ZERO_FRACTION = 1e-4

#: The second singular value of ``[J, R_λ]`` at a branch point relative to the largest one:
#: above this the point is not a branch point of the problem (a fold or a regular point).
#: Measured at the located pitchfork of the symmetric 2-DOF Duffing: 1e-12 .. 1e-10.
NULL_FRACTION = 1e-6


def _signed_logdet(A):
    """``(sign, log|det A|)`` of a dense or sparse square matrix (LU)."""
    if not scipy.sparse.issparse(A):
        return np.linalg.slogdet(A)
    lu = scipy.sparse.linalg.splu(scipy.sparse.csc_matrix(A))
    d = lu.U.diagonal()
    if np.any(d == 0):
        return 0.0, -np.inf
    sign = np.prod(np.sign(d)) * _parity(lu.perm_r) * _parity(lu.perm_c)
    return float(sign), float(np.sum(np.log(np.abs(d))))


def _parity(perm):
    """``+1`` or ``−1``: the sign of a permutation (its cycles)."""
    perm = np.asarray(perm)
    seen = np.zeros(perm.size, dtype=bool)
    sign = 1
    for i in range(perm.size):
        if seen[i]:
            continue
        j, length = i, 0
        while not seen[j]:
            seen[j] = True
            j = perm[j]
            length += 1
        if length % 2 == 0:
            sign = -sign
    return sign


class BorderedTest:
    """``det [J, R_λ; tᵀ, 0]``, rescaled by its first value: the branch-point test function.

    Parameters
    ----------
    family : object
        Provides ``dlam(x, lam)`` (the problem protocol of :mod:`hbcore.continuation`).

    A continuation test function ``f(x, lam, tangent, J) -> float`` (module docstring).
    """

    def __init__(self, family):
        self.family = family
        self._ref = None
        self._A = None  # the dense bordered matrix, filled in place at each point

    def __call__(self, x, lam, tangent, J):
        r_lam = np.asarray(self.family.dlam(x, lam), dtype=float)
        if scipy.sparse.issparse(J):
            A = scipy.sparse.bmat([[J, r_lam.reshape(-1, 1)], [tangent.reshape(1, -1), None]], format="csc")
        else:
            # the entries np.vstack([np.column_stack([J, R_λ]), t]) stacks, written into one kept
            # array (the same matrix: the same determinant; two stacking calls fewer a point)
            n = r_lam.size
            A = self._A
            if A is None or A.shape[0] != n + 1:
                A = self._A = np.empty((n + 1, n + 1))
            A[:n, :n] = J
            A[:n, n] = r_lam
            A[n] = tangent
        sign, logdet = _signed_logdet(A)
        if sign == 0 or not math.isfinite(logdet):
            return 0.0
        if self._ref is None:
            self._ref = logdet
        # capped above so that a branch whose determinant grows by e^700 reads inf-free
        return float(sign * np.exp(min(logdet - self._ref, 700.0)))


def is_zero(value, values):
    """Is a located sign change of the bordered test a zero (not a jump at a kink)?

    ``value``: the test at the located point; ``values``: at the two bracketing points.
    """
    if value is None or values is None or None in values:
        return False
    return abs(value) <= ZERO_FRACTION * max(abs(values[0]), abs(values[1]))


def _augmented(family, z, n):
    """``[J, R_λ]`` at ``z = (x, λ)`` as a dense (n, n + 1) array."""
    J = family.jacobian(z[:n], z[n])
    J = J.toarray() if scipy.sparse.issparse(J) else np.asarray(J, dtype=float)
    return np.column_stack([J, family.dlam(z[:n], z[n])])


def branching_tangents(family, z, t_old):
    """The tangents of the two branches through the branch point ``z``.

    Parameters
    ----------
    family : object
        ``jacobian(x, lam)`` and ``dlam(x, lam)``.
    z : ndarray, shape (n + 1,)
        The located branch point ``(x, λ)``.
    t_old : ndarray, shape (n + 1,)
        The old branch's tangent (an estimate; projected onto the null space).

    Returns
    -------
    t_new : ndarray, shape (n + 1,)
        Unit tangent of the crossing branch.
    info : dict
        ``t_old`` (the projected old tangent), ``phi`` (the null vector orthogonal to it),
        ``singular_ratio`` (σ_{n−1}/σ_0 of ``[J, R_λ]``), ``abe`` (``a11, a12, a22``).

    Raises
    ------
    ArgumentError
        When ``[J, R_λ]`` has a one-dimensional null space at ``z`` (not a branch point).
    """
    n = z.size - 1
    B = _augmented(family, z, n)
    U, S, Vt = scipy.linalg.svd(B)
    # B is (n, n + 1): Vt[-1] spans its null space at a regular point; at a branch point the
    # smallest of its n singular values vanishes too and Vt[-2] joins it
    ratio = float(S[-1] / S[0]) if S.size and S[0] > 0 else 0.0  # B = 0: a fully degenerate point
    V2 = np.column_stack([Vt[-1], Vt[-2]])
    if ratio > NULL_FRACTION:
        raise ArgumentError(
            f"`point` is not a branch point of the problem: [J, R_λ] has a one-dimensional null space there "
            f"(σ_min/σ_max = {ratio:.3g} > {NULL_FRACTION:g}); pass a located 'branch_point' of the branch.")
    psi = U[:, -1]
    c = V2.T @ t_old
    t1 = V2 @ (c / np.linalg.norm(c))
    phi = V2 @ np.array([-c[1], c[0]]) / np.linalg.norm(c)
    if phi[np.argmax(np.abs(phi))] < 0:  # a reproducible orientation (the SVD's sign is arbitrary)
        phi = -phi
    h = 1e-5 * max(1.0, float(np.linalg.norm(z)))
    dB = {}
    for name, v in (("t", t1), ("p", phi)):
        dB[name] = (_augmented(family, z + h * v, n) - _augmented(family, z - h * v, n)) / (2 * h)
    a11 = psi @ dB["t"] @ t1
    a12 = 0.5 * (psi @ dB["t"] @ phi + psi @ dB["p"] @ t1)
    a22 = psi @ dB["p"] @ phi
    Q = np.array([[a11, a12], [a12, a22]])
    q, R = np.linalg.eigh(Q)
    scale = max(np.max(np.abs(q)), 1e-300)
    if q[0] * q[1] < -1e-12 * scale ** 2:
        # Q(α, β) = 0 on two lines: q0 u² + q1 w² = 0 in the eigen coordinates
        r = np.sqrt(-q[0] / q[1]) if abs(q[1]) >= abs(q[0]) else None
        lines = ([R @ np.array([1.0, r]), R @ np.array([1.0, -r])] if r is not None
                 else [R @ np.array([np.sqrt(-q[1] / q[0]), 1.0]), R @ np.array([-np.sqrt(-q[1] / q[0]), 1.0])])
        ab = min(lines, key=lambda d: abs(d[0]) / np.linalg.norm(d))  # the line furthest from t1
    else:
        logger.info("branch point: degenerate branching equation (a11, a12, a22 = %.3g, %.3g, %.3g); "
                    "perturbing along the null vector orthogonal to the tangent", a11, a12, a22)
        ab = np.array([0.0, 1.0])
    t2 = ab[0] * t1 + ab[1] * phi
    t2 /= np.linalg.norm(t2)
    if t2 @ phi < 0:
        t2 = -t2
    return t2, {"t_old": t1, "phi": phi, "singular_ratio": ratio, "abe": (float(a11), float(a12), float(a22))}


def branch_point_start(family, z, t_old, perturbation, options):
    """The first point of the crossing branch: ``R = 0`` on ``⟨t₂, z − z*⟩ = perturbation``.

    Returns ``(x, lam, t2, info)``; raises :class:`~hbcore.ConvergenceError` when Newton fails.
    """
    t2, info = branching_tangents(family, z, t_old)
    n = z.size - 1

    def fun(w):
        return np.append(family.residual(w[:n], w[n]), t2 @ (w - z) - perturbation)

    def jac(w):
        return np.vstack([_augmented(family, w, n), t2])

    sol = newton(fun, z + perturbation * t2, jac=jac, options=options)
    if not sol.success:
        raise ConvergenceError(f"switch_branch: the first point of the crossing branch did not converge "
                               f"({sol.message}); try a smaller `perturbation`.", sol)
    return sol.x[:n], float(sol.x[n]), np.sign(perturbation) * t2, info


def period_doubled_start(family, system, point, n_harmonics, perturbation, options):
    """The first point of the period-doubled branch (:func:`hbcore.switch_branch`).

    Returns ``(family2, x, lam, tangent)``: the family on ``FourierBasis(n_harmonics, 2ν)`` and
    the point on it, ``perturbation`` from the old solution along the critical Hill mode.
    """
    b1 = family.basis
    b2 = FourierBasis(n_harmonics, 2 * b1.subharmonic)
    lam = point.value
    om = family.omega(lam)
    # Critical mode from Hill (whatever method the branch used): the copy closest to -1.
    res = Hill().analyse(family.problem_at(lam), point.coefficients.ravel(), om)
    j = int(np.argmin(np.abs(res.multipliers + 1.0)))
    mode = res.modes[j]
    s_im = float(res.raw_exponents[j].imag)
    half = om / (2 * b1.subharmonic)
    s_im = half * (2 * np.round((s_im / half - 1) / 2) + 1)  # nearest odd multiple of Ω/(2ν)
    tau = b2.time_samples(om)
    phase1 = om * tau / b1.subharmonic
    z = (b1.evaluate(mode.real, phase1) + 1j * b1.evaluate(mode.imag, phase1)) * np.exp(1j * s_im * tau)
    rot = np.exp(-0.5j * np.angle(np.sum(z * z)))  # phase that makes the real part largest
    delta = b2.to_frequency((rot * z).real).ravel()
    delta /= np.linalg.norm(delta)
    # The same parameter family on the doubled basis.
    param = family.family if family.kind == "family" else family.parameter
    fam2 = ResponseFamily(system, b2, param, family.omega_fixed)
    a_star = resample_coefficients(point.coefficients, b1, fam2.basis).ravel()
    n = a_star.size

    def fun(w):
        return np.append(fam2.residual(w[:n], w[n]), delta @ (w[:n] - a_star) - perturbation)

    def jac(w):
        return np.vstack([_augmented(fam2, w, n), np.append(delta, 0.0)])

    sol = newton(fun, np.append(a_star + perturbation * delta, lam), jac=jac, options=options)
    if not sol.success:
        raise ConvergenceError(f"switch_branch: the first point of the ν={b2.subharmonic} branch did not converge "
                               f"({sol.message}); try a smaller `perturbation`.", sol)
    return fam2, sol.x[:n], float(sol.x[n]), np.append(delta, 0.0)
