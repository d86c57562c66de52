"""Layer: analysis.  Hill's dense solver: every eigenvalue of the companion form of the Hill pencil.

``[[0, I], [−J₂⁻¹J, −J₂⁻¹J₁]]`` (or the generalised form where ``M`` is singular, or the form
augmented with the internal states of elements with memory: :mod:`hbcore.stability.hill`'s module
docstring), ``2n`` eigenvalues and their periodic factors, for :class:`hbcore.stability.Hill`'s
selection rule (``spectrum='full'``, small problems, and wherever the nearest copies cannot decide it).
"""

import math

import numpy as np
import scipy.linalg

__all__ = ["dense_eigen", "memory_coupling", "unit_rows"]


def dense_eigen(J, J1, J2, memory, D, omega, J2inv=None, normalise=True):
    """Every eigenvalue of the companion pencil (dense solver): ``(s, P, R)`` as
    :meth:`hbcore.stability.Hill._eigen`.
    ``J2inv``: ``J₂⁻¹`` if known (``None``: computed; ``False``: ``J₂`` is the identity);
    ``normalise=False``: the periodic factors as the eigenvectors' upper halves, not scaled to
    unit norm (the selection rule does not depend on their scale)."""
    if memory:
        return augmented_eigen(J, J1, J2, memory, D, omega)
    n = J.shape[0]
    try:
        # M invertible (the usual case): a standard eigenproblem is faster and better scaled.
        if J2inv is None:
            J2inv = np.linalg.inv(J2)  # raises for a singular M: the generalised problem below
        A = _companion_template(n).copy()  # [[0, I], [·, ·]]
        if J2inv is False:  # M = I: J₂⁻¹X is X itself, bit for bit
            np.negative(J, out=A[n:, :n])
            np.negative(J1, out=A[n:, n:])
        else:
            np.negative(J2inv @ J, out=A[n:, :n])
            np.negative(J2inv @ J1, out=A[n:, n:])
        s, V = _eig(A)
    except np.linalg.LinAlgError:
        Z = np.zeros((n, n))
        I = np.eye(n)
        A = np.block([[Z, I], [-J, -J1]])
        B = np.block([[I, Z], [Z, J2]])
        s, V = scipy.linalg.eig(A, B)
        keep = np.isfinite(s)
        s, V = s[keep], V[:, keep]
    P = V[:n].T
    if not normalise:
        return s, P, None
    return s, unit_rows(P), None


def unit_rows(P):
    """``P`` (k, n) with each nonzero row scaled to unit norm."""
    norms = np.linalg.norm(P, axis=1)
    return P / np.where(norms > 0, norms, 1.0)[:, None]


_TEMPLATES = {}


def _companion_template(n):
    """(2n, 2n), read-only: zeros but the identity in the upper right block (copied per point)."""
    A = _TEMPLATES.get(n)
    if A is None:
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A.setflags(write=False)
        _TEMPLATES[n] = A
    return A


def _private_eig():
    """The generalised ufunc behind ``numpy.linalg.eig`` (the same LAPACK geev and results) when
    it answers as the public function on a probe, else ``None``.

    The module is private to numpy: a numpy that drops, renames or re-signs it keeps the public
    path instead of failing here or answering otherwise.
    """
    try:
        from numpy.linalg import _umath_linalg as private

        A = np.array([[0.0, 1.0], [-2.0, -0.1]])  # a complex pair: both return complex arrays
        w, v = private.eig(A, signature="d->DD")
        W, V = np.linalg.eig(A)
        if np.array_equal(w, W) and np.array_equal(v, V):
            return private
    except Exception:  # noqa: BLE001 - any failure of a private API means: use the public one
        pass
    return None  # pragma: no cover - a numpy whose private eig differs


_umath_linalg = _private_eig()


def _raise_nonconvergence(err, flag):
    raise np.linalg.LinAlgError("Eigenvalues did not converge")


def _eig(A):
    """``numpy.linalg.eig`` of the real square ``A`` (every eigenvalue and right eigenvector,
    complex, as that function computes them and with its floating-point error handling) without
    its Python checks: they cost about as much as the eigenproblem of a 22 × 22 companion form's
    set-up (a non-finite ``A`` goes to the public function, which says so)."""
    if _umath_linalg is None or not math.isfinite(float(A.sum())):
        return np.linalg.eig(A)
    with np.errstate(call=_raise_nonconvergence, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _umath_linalg.eig(A, signature="d->DD")


def augmented_eigen(J, J1, J2, memory, D, omega):
    """Hill with the internal states of elements with memory (see the module docstring).

    Returns ``(s, P, R)``: eigenvalues, periodic factors ``p̂`` (k, n) and internal-state factors
    (k, n_states, n_coef), jointly normalised."""
    N = J.shape[0]
    nc = D.shape[0]
    ns = sum(blk["Ps"].shape[0] for blk in memory.values())
    Ns = ns * nc
    Fr, Gp, Gu, Gs = memory_coupling(N, memory, D, omega)
    J2inv = np.linalg.inv(J2)
    A = np.zeros((2 * N + Ns, 2 * N + Ns))
    A[:N, N:2 * N] = np.eye(N)
    A[N:2 * N, :N] = -J2inv @ J
    A[N:2 * N, N:2 * N] = -J2inv @ J1
    A[N:2 * N, 2 * N:] = -J2inv @ Fr
    A[2 * N:, :N] = Gp
    A[2 * N:, N:2 * N] = Gu
    A[2 * N:, 2 * N:] = Gs
    s, V = np.linalg.eig(A)
    P = V[:N].T
    R = V[2 * N:].T
    norms = np.sqrt(np.linalg.norm(P, axis=1) ** 2 + np.linalg.norm(R, axis=1) ** 2)
    norms = np.where(norms > 0, norms, 1.0)[:, None]
    return s, P / norms, (R / norms).reshape(-1, ns, nc)


def memory_coupling(N, memory, D, omega):
    """``(F_σ, G_p, G_u, G_σ − I⊗ΩD)`` of the internal states of elements with memory (module
    docstring), shapes (N, N_s), (N_s, N), (N_s, N), (N_s, N_s) with ``N_s = n_states·n_coef``."""
    nc = D.shape[0]
    blocks = list(memory.values())
    ns = sum(blk["Ps"].shape[0] for blk in blocks)
    Ns = ns * nc
    Fr = np.zeros((N, Ns))
    Gp = np.zeros((Ns, N))
    Gu = np.zeros((Ns, N))
    Gs = np.zeros((Ns, Ns))
    PD = omega * D
    o = 0
    for blk in blocks:
        w = blk["w"]
        k = blk["Ps"].shape[0]
        for i in range(k):
            ri = slice((o + i) * nc, (o + i + 1) * nc)
            Fr[:, ri] += np.kron(w[:, None], blk["Ps"][i])
            Gp[ri] += np.kron(w[None, :], blk["Gx"][i] + blk["Gv"][i] @ PD)
            Gu[ri] += np.kron(w[None, :], blk["Gv"][i])
            for j in range(k):
                Gs[ri, (o + j) * nc:(o + j + 1) * nc] += blk["Gs"][i, j]
            Gs[ri, ri] -= PD
        o += k
    return Fr, Gp, Gu, Gs
