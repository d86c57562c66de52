"""Recycled-factorisation Krylov solve for Newton's linear systems (``Newton(linear_solver=...)``).

Generic linear algebra (no harmonic balance here).  A Newton step solves ``J dx = r``; with a
dense LU that costs ``(2/3)n³`` flops every step.  When consecutive Jacobians differ little —
successive Newton steps, or neighbouring points of a sweep — the LU ``M`` of an *earlier*
Jacobian is an excellent preconditioner: for ``J = M + E`` with ``E`` of numerical rank ``s``
GMRES on ``J M⁻¹`` converges in about ``s + 1`` iterations, each one mat-vec with ``J`` and
one pair of triangular solves with ``M`` (``4n²`` flops).  A non-smooth law whose sampled
state (stick/slip) changes at a few samples between steps gives exactly such low-rank changes.

Rule: keep the last factorisation; solve by right-preconditioned GMRES (restart-free, at most
``max_iter`` iterations, relative residual ``rtol``); when GMRES does not converge, factorise
the current ``J`` and solve directly; when it needed more than half its budget, factorise at
the next solve.  Sparse Jacobians are solved directly (``spsolve``) as before.
"""

import numpy as np
import scipy.linalg
import scipy.linalg.lapack

_GETRF, _GETRS = scipy.linalg.lapack.get_lapack_funcs(("getrf", "getrs"), dtype=np.float64)

#: Relative residual ``‖J dx − r‖₂ / ‖r‖₂`` of a Krylov solve: far below what Newton's own
#: convergence test can see (it stops at ``‖R‖∞ <= ftol``), so the iterates are those of Newton.
RTOL = 1e-11


class RecycledLU:
    """A dense factorisation kept between solves of one size, with the work counters.

    Parameters
    ----------
    rtol : float
        Relative residual of the Krylov solve.
    max_iter : int, optional
        GMRES iterations before a fresh factorisation; default ``n/8`` clipped to [10, 80]
        (an LU costs about ``n/6`` iterations).

    Attributes
    ----------
    n_factor, n_krylov, n_solve : int
        Factorisations, GMRES iterations and solves so far.
    """

    def __init__(self, rtol=RTOL, max_iter=None):
        self.rtol = rtol
        self.max_iter = max_iter
        self._lu = None
        self._stale = False
        self.n_factor = self.n_krylov = self.n_solve = 0

    def solve(self, J, r):
        """``J⁻¹ r`` (a new array); raises ``LinAlgError`` when a factorised ``J`` is singular."""
        self.n_solve += 1
        n = r.size
        if self._lu is not None and not self._stale and self._lu[0].shape == J.shape:
            budget = self.max_iter or max(10, min(80, n // 8))
            dx, k = self._gmres(J, r, budget)
            self.n_krylov += k
            if dx is not None:
                self._stale = k > budget // 2
                return dx
        self._factor(J)
        return self._apply(r)

    def _factor(self, J):
        lu, piv, info = _GETRF(J)
        self._lu = None
        if info != 0:
            raise np.linalg.LinAlgError("singular Jacobian")
        self._lu = (lu, piv)
        self._stale = False
        self.n_factor += 1

    def _apply(self, v):
        out, info = _GETRS(self._lu[0], self._lu[1], v)
        if info != 0:  # pragma: no cover - only for malformed arguments
            raise np.linalg.LinAlgError(f"getrs failed (info={info})")
        return out

    def _gmres(self, J, r, m):
        """Right-preconditioned GMRES from zero: ``(J M⁻¹) y = r``, ``dx = M⁻¹ y``.

        Returns ``(dx, iterations)``, ``dx`` None when ``m`` iterations did not reach ``rtol``
        or the Krylov space broke down on a non-finite value.
        """
        beta = float(np.linalg.norm(r))
        if not np.isfinite(beta):
            return None, 0
        if beta == 0.0:
            return np.zeros_like(r), 0
        n = r.size
        V = np.empty((m + 1, n))
        Z = np.empty((m, n))
        H = np.zeros((m + 1, m))
        cs, sn = np.zeros(m), np.zeros(m)
        g = np.zeros(m + 1)
        g[0] = beta
        V[0] = r / beta
        tol = self.rtol * beta
        for k in range(m):
            Z[k] = self._apply(V[k])
            w = J @ Z[k]
            # classical Gram-Schmidt twice: as stable as modified GS, two BLAS calls a pass
            h = V[:k + 1] @ w
            w -= h @ V[:k + 1]
            h2 = V[:k + 1] @ w
            w -= h2 @ V[:k + 1]
            h += h2
            hn = float(np.linalg.norm(w))
            H[:k + 1, k] = h
            H[k + 1, k] = hn
            for j in range(k):  # earlier Givens rotations on the new column
                t = cs[j] * H[j, k] + sn[j] * H[j + 1, k]
                H[j + 1, k] = -sn[j] * H[j, k] + cs[j] * H[j + 1, k]
                H[j, k] = t
            d = float(np.hypot(H[k, k], H[k + 1, k]))
            if d == 0.0 or not np.isfinite(d):
                return None, k + 1
            cs[k], sn[k] = H[k, k] / d, H[k + 1, k] / d
            H[k, k], H[k + 1, k] = d, 0.0
            g[k + 1] = -sn[k] * g[k]
            g[k] = cs[k] * g[k]
            if abs(g[k + 1]) <= tol or hn == 0.0:
                y = scipy.linalg.solve_triangular(H[:k + 1, :k + 1], g[:k + 1])
                return y @ Z[:k + 1], k + 1
            V[k + 1] = w / hn
        return None, m
