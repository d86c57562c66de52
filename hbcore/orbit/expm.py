"""Layer: orbit.  Matrix exponentials of the linear segments of the event-driven flow.

:func:`expm_batch` is the Padé approximant over a stack of small matrices;
:class:`Propagator` serves ``expm(A·τ)`` of one constant segment matrix at many times from one
eigendecomposition (the closed-form segments of :class:`hbcore.orbit.flow.PeriodFlow`, whose
matrices recur at every Newton step and are cached by the flow).
"""

import numpy as np

__all__ = ["EIG_COND_MAX", "Propagator", "expm_batch"]


_PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
           129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
           40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


def expm_batch(A):
    """``expm`` of a stack of small matrices, shape (N, m, m), vectorised over the stack.

    Scaling and squaring with the degree-13 Padé approximant (Higham 2005, the algorithm of
    ``scipy.linalg.expm`` without its lower-degree shortcuts).  ``scipy.linalg.expm`` loops in
    Python over a stack: for the 1024+ Magnus steps of a stiff law (large ``‖hA‖``) that loop
    cost ~0.7 s per monodromy matrix, this costs a few ms.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[-1]
    norm = np.abs(A).sum(axis=-2).max(axis=-1)  # 1-norm per matrix
    with np.errstate(divide="ignore"):
        sq = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / _THETA13))).astype(int)
    A = A / (2.0 ** sq)[:, None, None]
    b = _PADE13
    eye = np.eye(n)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye
    E = np.linalg.solve(V - U, V + U)
    for k in range(int(sq.max(initial=0))):
        sel = sq > k
        E[sel] = E[sel] @ E[sel]
    return E


#: Eigenvector condition numbers up to which a segment's exponential is taken from its
#: eigendecomposition (:class:`Propagator`); beyond (a defective or nearly defective matrix: a
#: resonant forcing, a rigid-body mode) the Padé approximant of :func:`expm_batch` is used.
#: The round-off of ``V e^{Λτ} V⁻¹`` is about ``cond(V)·ε``: 1e4 keeps it below 1e-12.
EIG_COND_MAX = 1e4


def _phi3(x):
    """``e^x − 1 − x − x²/2`` (complex, elementwise) to a round-off of ``ε·|x|``.

    Directly where ``|x| >= 1e-3`` (the cancellation costs ``ε·|x|`` absolute: nothing against the
    ``x`` and ``x²`` terms it is added to), by its series below (``x⁷/7!`` and beyond: < 1e-15
    of ``x³/6``), where the absolute error must shrink with ``x³`` (a graze)."""
    x = np.asarray(x)
    out = np.expm1(x) - x - 0.5 * x * x
    small = np.abs(x) < 1e-3
    if small.any():
        xs = x[small]
        out[small] = xs * xs * xs * (1.0 / 6.0 + xs * (1.0 / 24.0 + xs * (1.0 / 120.0 + xs * (1.0 / 720.0))))
    return out


def _phi1(x):
    """``(e^x − 1)/x`` (complex, elementwise; 1 at 0)."""
    x = np.asarray(x)
    small = np.abs(x) < 1e-5
    out = np.expm1(np.where(small, 1.0, x)) / np.where(small, 1.0, x)
    if small.any():
        xs = x[small]
        out[small] = 1.0 + xs * (0.5 + xs / 6.0)
    return out


class Propagator:
    """``expm(A·τ)`` of one constant segment matrix ``A`` for many ``τ`` from one eigendecomposition
    (a product per time instead of a Padé approximant and its squarings), or :func:`expm_batch`
    when the eigenvectors are ill-conditioned (:data:`EIG_COND_MAX`).

    The first two Taylor terms are taken from ``A`` itself and only the rest from the
    eigenvectors, ``e^{Aτ} = I + Aτ + A²τ²/2 + V φ₃(Λτ) V⁻¹``: the increment over a short time is
    then as exact as ``A``'s own products (a velocity that leaves zero tangentially at a graze keeps
    its sign; the eigenvectors' round-off enters at ``O(τ³)``), as in the Padé form.

    A *free* state, one nothing depends on (a zero column of ``A``: a slipping slider's position,
    which only integrates the velocity), would make ``A`` defective with the constant input's
    zero eigenvalue; it is left out of the decomposition and integrated,
    ``s(τ) = s(0) + a_sᵀ ∫₀^τ z(σ) dσ`` with ``∫₀^τ e^{Aσ} dσ = V τφ₁(Λτ) V⁻¹`` on the rest."""

    __slots__ = ("A", "A2", "Ak", "w", "V", "Vinv", "keep", "free", "rows", "_heads")

    def __init__(self, A):
        self.A = A
        self.w = self.V = self.Vinv = None
        zero = ~np.any(A, axis=0)
        self.free = np.flatnonzero(zero)
        self.keep = np.flatnonzero(~zero)
        Ak = self.Ak = A[np.ix_(self.keep, self.keep)]
        self.rows = A[np.ix_(self.free, self.keep)]
        self.A2 = Ak @ Ak
        self._heads = {}
        if np.all(np.isfinite(A)):
            w, V = np.linalg.eig(Ak)
            try:
                Vinv = np.linalg.inv(V)
            except np.linalg.LinAlgError:  # exactly defective
                return
            if np.abs(V).sum(axis=0).max() * np.abs(Vinv).sum(axis=0).max() <= EIG_COND_MAX:  # cond₁(V)
                self.w, self.V, self.Vinv = w, V, Vinv

    def states(self, dts, z0):
        """``expm(A·dτ) z0`` for every ``dτ`` of ``dts`` (k,), shape (k, size)."""
        return self.orbit(z0)(dts)

    def orbit(self, z0, head=None):
        """The function ``dts (k,) -> expm(A·dτ) z0`` (k, size) of one start ``z0``; with ``head``
        only its first ``head`` components (k, head)."""
        z0 = np.asarray(z0, dtype=float)
        if self.V is None:
            full = lambda dts: expm_batch(self.A[None] * np.atleast_1d(np.asarray(dts, dtype=float))[:, None, None]) @ z0  # noqa: E731
            return full if head is None else (lambda dts: full(dts)[:, :head])
        if head is not None:
            return self._head(z0, int(head))
        zk = z0[self.keep]
        Ak = self.A[np.ix_(self.keep, self.keep)]
        c, d1, d2, VT = self.Vinv @ zk, Ak @ zk, 0.5 * (self.A2 @ zk), self.V.T
        free_rows = (self.rows @ self.V).T if self.free.size else None

        def at(dts):
            dts = np.atleast_1d(np.asarray(dts, dtype=float))[:, None]
            X = dts * self.w
            out = np.empty((dts.shape[0], z0.size))
            out[:, self.keep] = zk + dts * d1 + (dts * dts) * d2 + ((_phi3(X) * c) @ VT).real
            if free_rows is not None:
                out[:, self.free] = z0[self.free] + ((dts * _phi1(X) * c) @ free_rows).real
            return out

        return at

    def _head_data(self, head):
        """What :meth:`_head` needs of ``A`` alone for the components ``< head`` (cached: a segment
        matrix serves many segments)."""
        data = self._heads.get(head)
        if data is None:
            ik, jf = np.flatnonzero(self.keep < head), np.flatnonzero(self.free < head)
            # A is real: its complex eigenpairs come in conjugate pairs whose terms are conjugate,
            # so each pair is twice the real part of one (half the exponentials)
            half = self.w.imag >= 0
            data = self._heads[head] = (
                ik, self.Ak[ik], self.A2[ik], half, np.where(self.w.imag > 0, 2.0, 1.0)[half], self.w[half],
                self.V.T[half][:, ik], (self.rows[jf] @ self.V[:, half]).T if jf.size else None, self.keep[ik],
                self.free[jf])
        return data

    def _head(self, z0, head):
        """:meth:`orbit` restricted to the components ``< head`` (the same formula, fewer columns)."""
        zk = z0[self.keep]
        ik, Ak, A2, half, pair, w, VT, free_rows, kh, fh = self._head_data(head)
        c, d1, d2 = self.Vinv @ zk, Ak @ zk, 0.5 * (A2 @ zk)
        c = pair * c[half]

        def at(dts):
            dts = np.atleast_1d(np.asarray(dts, dtype=float))[:, None]
            X = dts * w
            out = np.empty((dts.shape[0], head))
            out[:, kh] = zk[ik] + dts * d1 + (dts * dts) * d2 + ((_phi3(X) * c) @ VT).real
            if free_rows is not None:
                out[:, fh] = z0[fh] + ((dts * _phi1(X) * c) @ free_rows).real
            return out

        return at

    def matrix(self, dt):
        """``expm(A·dt)``, shape (size, size)."""
        if self.V is None:
            return expm_batch(self.A[None] * dt)[0]
        Ak = self.A[np.ix_(self.keep, self.keep)]
        E = np.eye(self.A.shape[0])
        rest = ((self.V * _phi3(self.w * dt)) @ self.Vinv).real
        E[np.ix_(self.keep, self.keep)] += dt * Ak + (0.5 * dt * dt) * self.A2 + rest
        if self.free.size:
            E[np.ix_(self.free, self.keep)] = self.rows @ ((self.V * (dt * _phi1(self.w * dt))) @ self.Vinv).real
        return E
