"""Layer: analysis.  The Hill eigenvalues nearest the origin, by shift-invert Arnoldi on the companion pencil.

Hill's method needs ``2·n_dof`` of the ``2n`` eigenvalues of the pencil
``[[0, I], [−J, −J₁]] z = s [[I, 0], [0, J₂]] z`` (:mod:`hbcore.stability.hill`): the best
resolved copy of each Floquet exponent, whose periodic factor is concentrated at the lowest
harmonics.  Those copies are the eigenvalues nearest ``s = 0`` (a copy shifted by ``k``
harmonics lies ``k·Ω/ν`` further away, the truncation artefacts of the edge further still), so a
Krylov method on the inverse ``(A)⁻¹B`` finds them in a few steps where the general
eigensolver costs ``O((2n)³)``: 2.2 ms for the ``62 × 62`` pencil of a Duffing point at
``Nh = 15``, one solve with ``J`` and a dozen mat-vecs here.

The operator is ``(A)⁻¹B (z₁, z₂) = (−J⁻¹(J₁ z₁ + J₂ z₂), z₁)``, with ``J`` the
harmonic-balance Jacobian: one LU of ``J`` for the whole Krylov space.  :func:`nearest` returns the converged Ritz
pairs and the radius within which every eigenvalue has been found; the caller
(:meth:`hbcore.stability.Hill.analyse`) applies its selection rule to them and falls back to
the full eigenproblem whenever that rule cannot be decided on the subset.
"""

import math

import numpy as np
import scipy.linalg

__all__ = ["nearest"]

#: Relative residual ``‖Op z − θ z‖ / |θ|`` below which a Ritz pair counts as an eigenpair
#: (the eigenvalue then agrees with the dense solver's to ~1e-14 relative, measured).
CONVERGED = 1e-15


#: Reciprocal condition number of ``J`` below which the dense solver answers: the operator's
#: rounding, ``ε·κ(J)·‖(A)⁻¹B‖``, moves the eigenvalues away from 0 by ``ε κ |s|/|s_min|``
#: relative, too much for the dense solver's multipliers to ~1e-13 once ``κ ≳ 1e5`` (at a fold,
#: or a limit cycle, whose Jacobian is singular along the phase).
RCOND_MIN = 1e-5

_GETRF, _GETRS, _GECON = scipy.linalg.lapack.get_lapack_funcs(("getrf", "getrs", "gecon"), dtype=np.float64)


def _start(size):
    """A fixed start vector (the same Krylov space, hence the same answer, every run)."""
    v = np.cos(np.arange(1, size + 1) * 1.6180339887) + 0.25
    return v / np.linalg.norm(v)


def nearest(J, J1, J2, first, n_max, more=8):
    """Ritz pairs of the pencil nearest ``s = 0``, from Arnoldi on ``(A)⁻¹B``.

    Parameters
    ----------
    J, J1, J2 : ndarray, shape (n, n)
        The matrices of the quadratic eigenproblem ``(s² J₂ + s J₁ + J) p̂ = 0``.
    first : int
        Dimension of the Krylov space at the first look; ``more`` are added before each next.
    n_max : int
        Largest dimension (``< 2n``).

    Returns
    -------
    generator of (s, Z, radius)
        At each look: the converged eigenvalues ``s`` (k,), their eigenvectors ``Z`` (2n, k)
        (unit norm, largest component real, as LAPACK's) and the radius ``|s|`` below which no
        eigenvalue is missing (the nearest unconverged Ritz value; ``inf`` when all converged).
        Nothing is yielded when ``J`` is singular.
    """
    n = J.shape[0]
    lu, piv, info = _GETRF(J)
    if info != 0:
        return
    rcond, info = _GECON(lu, np.linalg.norm(J, 1))
    if info != 0 or not rcond >= RCOND_MIN:
        return  # J (nearly) singular: a fold, a limit cycle's phase direction; the dense solver answers
    # the operator (A)⁻¹B = [[−J⁻¹J₁, −J⁻¹J₂], [I, 0]] formed once: one LU with 2n right-hand sides
    top, info = _GETRS(lu, piv, np.hstack([J1, J2]))
    if info != 0 or not np.all(np.isfinite(top)):
        return
    top = -top
    m_max = min(int(n_max), 2 * n - 1)
    V = np.zeros((m_max + 1, 2 * n))  # the Krylov basis by rows
    H = np.zeros((m_max + 1, m_max))
    V[0] = _start(2 * n)
    j, m = 0, min(int(first), m_max)
    w = np.empty(2 * n)
    while True:
        for j in range(j, m):
            z = V[j]
            np.matmul(top, z, out=w[:n])
            w[n:] = z[:n]
            Vj = V[:j + 1]
            c = Vj @ w
            w -= c @ Vj
            c2 = Vj @ w  # Gram-Schmidt twice: orthogonal to rounding
            w -= c2 @ Vj
            H[:j + 1, j] = c + c2
            h = math.sqrt(w @ w)
            H[j + 1, j] = h
            if not h > 1e-14 * abs(c[-1]):
                return  # an invariant subspace or a breakdown (nan): leave it to the dense solver
            np.multiply(w, 1.0 / h, out=V[j + 1])
        j = m
        theta, Y = np.linalg.eig(H[:m, :m])
        with np.errstate(divide="ignore", invalid="ignore"):
            res = np.abs(H[m, m - 1] * Y[-1]) / np.abs(theta)
            s = 1.0 / theta
        ok = np.isfinite(s) & (res <= CONVERGED)
        radius = float(np.min(np.abs(s[~ok]))) if np.any(~ok) else np.inf
        Z = V[:m].T @ Y[:, ok]
        Z /= np.linalg.norm(Z, axis=0)
        big = Z[np.argmax(np.abs(Z), axis=0), np.arange(Z.shape[1])]
        Z *= (np.abs(big) / np.where(big != 0, big, 1.0))[None, :]
        yield s[ok], Z, radius
        if m >= m_max:
            return
        m = min(m + int(more), m_max)
