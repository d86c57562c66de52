"""Layer: foundation.  Recycled-factorisation Krylov solve for Newton's linear systems (``Newton(linear_solver=...)``).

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

Low-rank updates (``Newton(linear_solver='lowrank')``): when the caller can say how the
Jacobian changed since the factorised one, ``J = J₀ + U V`` with ``U`` (n, r), ``V`` (r, n),
the step is the Woodbury solve ``J⁻¹r = y − Z (I + V Z)⁻¹ V y``, ``y = J₀⁻¹r``, ``Z = J₀⁻¹U``:
no new assembly and no new factorisation, ``2n²`` flops per new column of ``U`` (kept from one
update to the next) against ``(2/3)n³`` for an LU.  Every such step is checked by its residual
``‖J dx − r‖ ≤ WOODBURY_RTOL·‖r‖`` (``J₀ dx`` from the kept factors ``P L U``: ``J₀`` itself is
not kept); a failed check, or a total rank above
``max_rank``, sends the caller back to a full Jacobian and a fresh factorisation.
"""

import numpy as np
import scipy.linalg
import scipy.linalg.blas
import scipy.linalg.lapack

_GETRF, _GETRS, _LASWP = scipy.linalg.lapack.get_lapack_funcs(("getrf", "getrs", "laswp"), dtype=np.float64)
_TRMV, = scipy.linalg.blas.get_blas_funcs(("trmv",), dtype=np.float64)

#: Relative residual ``‖J dx − r‖₂ / ‖r‖₂`` of a Krylov solve: far below what Newton's own
#: convergence test can see (it stops at ``‖R‖∞ <= ftol``), so the iterates are those of Newton.
RTOL = 1e-11


#: Relative residual a Woodbury step must meet (it is checked with the kept ``J₀``); measured
#: 1e-15 … 1e-13 on exact-friction Jacobians at Nh = 50 … 200.
WOODBURY_RTOL = 1e-10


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
    n_update, n_update_rank, n_update_fail : int
        Woodbury solves, the columns of ``U`` they added, and the checks that failed.
    ref : object
        Caller's tag of the matrix ``J₀ + U V`` the low-rank state holds (the iterate whose
        Jacobian it is), None when there is none.
    """

    def __init__(self, rtol=RTOL, max_iter=None):
        self.rtol = rtol
        self.max_iter = max_iter
        self._lu = None
        self._stale = False
        self.n_factor = self.n_krylov = self.n_solve = 0
        self.n_update = self.n_update_rank = self.n_update_fail = 0
        self._forget()

    # --- low-rank updates (issue 11, high Nh; lowrank) ---------------------------------------
    def _forget(self):
        self.ref = None
        self._based = False  # the held LU is the J₀ of the updates (factor), not a Krylov preconditioner
        self._U = self._V = self._Z = self._C = self._cap = None

    @property
    def rank(self):
        """Columns of ``U`` in the held ``J₀ + U V`` (0 after a factorisation)."""
        return 0 if self._U is None else self._U.shape[1]

    def factor(self, J, ref=None):
        """Factorise ``J`` (the ``J₀`` of the updates that follow) and drop the updates."""
        self._forget()
        self._factor(J)
        self._based = True
        self.ref = ref
        self.n_solve += 1

    def solve_factored(self, r):
        """``J₀⁻¹ r`` with the factorisation of :meth:`factor`."""
        return self._apply(r)

    def solve_updated(self, U, V, r, ref=None):
        """``(J₀ + U_all V_all)⁻¹ r`` after appending ``U`` (n, k), ``V`` (k, n) to the updates.

        Returns None (and forgets the low-rank state) when the capacitance matrix is singular
        or the solve misses :data:`WOODBURY_RTOL`: the caller then factorises a full Jacobian.
        """
        if not self._based:
            raise RuntimeError("solve_updated needs a factorisation (factor) first")
        self.n_solve += 1
        k = U.shape[1]
        if k:
            Zn = self._apply(U)
            new = V @ Zn
            new.flat[::k + 1] += 1.0
            if self._U is None:
                self._U, self._V, self._Z, self._C = U, V, Zn, new
            else:
                # the capacitance I + V Z grows by a border: O(n·m·k), not O(n·m²)
                m = self._U.shape[1]
                C = np.empty((m + k, m + k))
                C[:m, :m] = self._C
                C[:m, m:] = self._V @ Zn
                C[m:, :m] = V @ self._Z
                C[m:, m:] = new
                self._C = C
                self._U = np.concatenate([self._U, U], axis=1)
                self._V = np.concatenate([self._V, V])
                self._Z = np.concatenate([self._Z, Zn], axis=1)
            lu, piv, info = _GETRF(self._C)
            self._cap = None if info != 0 else (lu, piv)
            if self._cap is None:
                return self._fail()
        y = self._apply(r)
        if self._U is not None:
            t, info = _GETRS(self._cap[0], self._cap[1], self._V @ y)
            y -= self._Z @ t
        # the check: J dx − r with J₀ = P L U from the factors (2n² flops, as a mat-vec)
        res = self._product(y)
        if self._U is not None:
            res += self._U @ (self._V @ y)
        res -= r
        rn = float(np.linalg.norm(res))
        if not rn <= WOODBURY_RTOL * float(np.linalg.norm(r)):
            return self._fail()
        self.n_update += 1
        self.n_update_rank += k
        self.ref = ref
        return y

    def _product(self, y):
        """``J₀ y`` from the factors: ``P (L (U y))``."""
        lu, piv = self._lu
        z = _TRMV(lu, y, lower=0)
        z = _TRMV(lu, z, lower=1, diag=1)
        return _LASWP(z[:, None], piv, inc=-1)[:, 0]

    def _fail(self):
        self.n_update_fail += 1
        self._forget()
        return None
    # --- end of the low-rank updates ------------------------------------------------------------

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
        self._forget()  # the low-rank state refers to the factorisation being replaced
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
