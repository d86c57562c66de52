"""Layer: orbit.  Harmonic balance condensed exactly onto the coordinates of the elements.

With constant ``M``, ``C``, ``K`` the linear part of the harmonic-balance residual is
block-diagonal over the harmonics: harmonic ``k`` (frequency ``ω_k = kΩ/ν``) sees the dynamic
stiffness ``Z_k = K − ω_k² M + i ω_k C`` acting on the complex amplitude ``Q_k = a_cos − i a_sin``
of every DOF (layout of :mod:`hbcore.fourier`).  The elements act only through the ``m`` local
coordinates ``y = Wᵀq`` (``W`` = the element directions as columns), so per harmonic

    Z_k Q_k + W B_k = P_k   ⇒   y_k = Wᵀ Z_k⁻¹ P_k − (Wᵀ Z_k⁻¹ W) B_k .

Multiplying by the condensed dynamic stiffness ``S_k = (Wᵀ Z_k⁻¹ W)⁻¹`` (an ``m × m`` Schur
complement; for unit-vector directions exactly the Schur complement of ``Z_k`` onto the
nonlinear DOFs) gives the reduced HB problem on ``m·n_coef`` unknowns

    R_red(y, Ω) = S(Ω) y − P_red(Ω) + b(y, Ω),   P_red,k = S_k Wᵀ Z_k⁻¹ P_k,

in which element ``e`` acts on reduced coordinate ``e`` alone.  Nothing is approximated: the
nonlinear solution of the reduced problem is that of the full one, and all DOFs are recovered by
``Q_k = Z_k⁻¹ (P_k − W B_k)`` (:meth:`CondensedProblem.recover`).  Per frequency the cost is one
factorisation of ``Z_k`` per harmonic (sparse LU for sparse systems: linear in ``n_dof`` for a
chain) and ``m + 1`` solves; Newton then works on ``m·n_coef`` unknowns only.

Input: a :class:`~hbcore.System` and a :class:`~hbcore.FourierBasis`; output: a
:class:`CondensedProblem` with the full :class:`~hbcore.HBProblem` protocol on the reduced
unknowns, plus :func:`solve_condensed` returning a :class:`~hbcore.Solution` on *all* DOFs.
"""

import logging
import time

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from .. import _validate
from ..errors import ConvergenceError, DeclarationError
from ..newton import Newton, newton as _newton
from .assembly import kind_of
from .harmonic import HBProblem
from ..results import Solution

__all__ = ["CondensedProblem", "solve_condensed"]

logger = logging.getLogger(__name__)


def _to_complex(A):
    """Real layout (..., n_coef) -> complex harmonic amplitudes (..., H + 1), ``Q_k = a_c − i a_s``."""
    out = np.empty(A.shape[:-1] + ((A.shape[-1] + 1) // 2,), dtype=complex)
    out[..., 0] = A[..., 0]
    out[..., 1:] = A[..., 2::2] - 1j * A[..., 1::2]
    return out


def _to_real(Q):
    """Inverse of :func:`_to_complex`: (..., H + 1) -> (..., n_coef)."""
    out = np.empty(Q.shape[:-1] + (2 * Q.shape[-1] - 1,))
    out[..., 0] = Q[..., 0].real
    out[..., 2::2] = Q[..., 1:].real
    out[..., 1::2] = -Q[..., 1:].imag
    return out


class CondensedProblem(HBProblem):
    """The HB problem condensed exactly onto the local coordinates of the elements.

    Parameters
    ----------
    system : System
        ``M``, ``C``, ``K`` dense or sparse; at least one element.  ``Z_k`` must be invertible
        for every harmonic ``k`` (in particular ``K`` for the mean, ``k = 0``): a free rigid-body
        mode needs a (soft) grounding spring.
    basis : FourierBasis

    Attributes
    ----------
    n_dof : int
        Number of reduced coordinates ``m`` (one per element); unknowns are flat
        ``(m·n_coef,)``, coordinate-major, in the layout of :mod:`hbcore.fourier`.
    n_full_dof : int
        DOFs of the system.
    directions : ndarray, shape (n_full_dof, m)
        ``W``.

    Notes
    -----
    Every :class:`~hbcore.HBProblem` method works on the reduced unknowns ``y``: ``residual``,
    ``jacobian`` (dense, ``(m·n_coef)²``), ``domega``, ``linear_jacobian``, ``unpack``,
    ``element_samples``, ``grid``, ``residual_scale``, ``linear_solution``.  :meth:`recover`
    maps a reduced solution to the coefficients of all DOFs, shape (n_full_dof, n_coef).
    The per-harmonic factors are cached for the last frequency (Newton calls stay at one Ω).

    Examples
    --------
    >>> import numpy as np, hbcore
    >>> chain = hbcore.models.duffing_chain(n_dof=5, cubic_springs=[4])
    >>> cp = hbcore.CondensedProblem(chain, hbcore.FourierBasis(3))
    >>> cp.n_dof, cp.n_full_dof
    (1, 5)
    """

    def __init__(self, system, basis):
        if not system.nonlinearities:
            raise DeclarationError("`system` has no nonlinear element: nothing to condense onto; use hbcore.solve.")
        super().__init__(system, basis, sparse=False)

    def _init_options(self):
        return {}

    def _setup_linear(self, system):
        # No Kronecker matrices of the full system: that is the point of condensing.
        self.system = system
        n = system.n_dof
        self.n_full_dof = n
        self._sparse_system = system.is_sparse
        if system.is_sparse:
            self._M, self._C, self._K = (scipy.sparse.csc_matrix(m) for m in (system.mass, system.damping, system.stiffness))
        else:
            self._M, self._C, self._K = system.mass, system.damping, system.stiffness
        for i, e in enumerate(system.nonlinearities):
            if kind_of(e).multi:
                raise DeclarationError(
                    f"nonlinearities[{i}] ({e!r}) has several inputs; condensation handles one-input elements "
                    "only: use hbcore.solve / HBProblem (sparse assembly) instead."
                )
        self.directions = system.nonlinear_directions()
        m = self.directions.shape[1]
        self.n_dof = m
        self.n_unknowns = m * self.n_coef
        self._hcache = None
        self._hcache_omega = None

    def _set_directions(self, W):
        # Reduced coordinates: element e acts along the e-th unit vector.
        self.full_forcing = self.forcing
        self._P_complex = _to_complex(self.forcing)  # (n_full, H+1)
        m = len(W)
        super()._set_directions(list(np.eye(m)))

    # ------------------------------------------------------------------ per-harmonic algebra
    def _harmonics(self, omega, need_derivative=False):
        """Cached per-harmonic data at ``omega``: S, Y_lin, U_W, U_P (and dS, dP_red)."""
        omega = float(omega)
        if self._hcache_omega == omega and (not need_derivative or "dS" in self._hcache):
            return self._hcache
        W = self.directions
        n, m = W.shape
        kk = np.concatenate([[0.0], self._orders])  # k/ν
        nh = kk.size
        U = np.empty((nh, n, m + 1), dtype=complex)
        V = np.empty((nh, n, m + 1), dtype=complex) if need_derivative else None
        rhs = np.empty((n, m + 1), dtype=complex)
        rhs[:, :m] = W
        if not self._sparse_system and n <= 64:
            # Small dense systems: one batched LAPACK call over the harmonics beats a Python loop.
            wk = kk * omega
            Z = (self._K[None] - (wk**2)[:, None, None] * self._M[None]
                 + 1j * wk[:, None, None] * self._C[None])
            R = np.broadcast_to(rhs, (nh, n, m + 1)).copy()
            R[:, :, m] = self._P_complex.T
            U = np.linalg.solve(Z, R)
            if need_derivative:
                dZ = kk[:, None, None] * (-2.0 * wk[:, None, None] * self._M[None] + 1j * self._C[None])
                V = np.linalg.solve(Z, dZ @ U)
        for k in (range(nh) if self._sparse_system or n > 64 else ()):
            wk = kk[k] * omega
            rhs[:, m] = self._P_complex[:, k]
            if self._sparse_system:
                Z = (self._K - wk**2 * self._M + 1j * wk * self._C).tocsc()
                try:
                    lu = scipy.sparse.linalg.splu(Z)
                except RuntimeError:
                    raise np.linalg.LinAlgError(
                        f"dynamic stiffness Z_k is singular at harmonic k/ν = {kk[k]:g}, Ω = {omega:g} "
                        "(rigid-body mode or undamped resonance); condensation needs it invertible."
                    ) from None
                U[k] = lu.solve(rhs)
                if need_derivative:
                    dZ = kk[k] * (-2.0 * wk * self._M + 1j * self._C)
                    V[k] = lu.solve(np.asarray(dZ @ U[k]))
            else:
                Z = self._K - wk**2 * self._M + 1j * wk * self._C
                lu = scipy.linalg.lu_factor(Z, check_finite=False)
                if np.any(np.abs(np.diag(lu[0])) == 0.0):
                    raise np.linalg.LinAlgError(
                        f"dynamic stiffness Z_k is singular at harmonic k/ν = {kk[k]:g}, Ω = {omega:g} "
                        "(rigid-body mode or undamped resonance); condensation needs it invertible."
                    )
                U[k] = scipy.linalg.lu_solve(lu, rhs, check_finite=False)
                if need_derivative:
                    dZ = kk[k] * (-2.0 * wk * self._M + 1j * self._C)
                    V[k] = scipy.linalg.lu_solve(lu, dZ @ U[k], check_finite=False)
        WT = W.T
        Hm = np.einsum("ni,knj->kij", W, U[:, :, :m])  # Wᵀ Z⁻¹ W, (nh, m, m)
        Ylin = np.einsum("ni,kn->ki", W, U[:, :, m])  # Wᵀ Z⁻¹ P, (nh, m)
        S = np.linalg.inv(Hm)
        out = {"S": S, "Ylin": Ylin, "U": U}
        if need_derivative:
            # dH = −Wᵀ Z⁻¹ dZ Z⁻¹ W;  dS = −S dH S;  dY = −Wᵀ Z⁻¹ dZ Z⁻¹ P;  P_red = S Y.
            dH = -np.einsum("ni,knj->kij", W, V[:, :, :m])
            dY = -np.einsum("ni,kn->ki", W, V[:, :, m])
            dS = -S @ dH @ S
            out["dS"] = dS
            out["dPred"] = np.einsum("kij,kj->ki", dS, Ylin) + np.einsum("kij,kj->ki", S, dY)
        del WT
        out["Pred"] = np.einsum("kij,kj->ki", S, Ylin)
        self._hcache, self._hcache_omega = out, omega
        return out

    # ------------------------------------------------------------------ linear part
    def linear_force(self, A, omega):
        """``S(Ω) y`` in the real layout, shape (m, n_coef)."""
        h = self._harmonics(omega)
        return _to_real(np.einsum("kij,jk->ik", h["S"], _to_complex(A)))

    def _linear_residual(self, A, omega):
        h = self._harmonics(omega)
        return _to_real(np.einsum("kij,jk->ik", h["S"], _to_complex(A)) - h["Pred"].T)

    def _linear_residual_domega(self, A, omega):
        h = self._harmonics(omega, need_derivative=True)
        return _to_real(np.einsum("kij,jk->ik", h["dS"], _to_complex(A)) - h["dPred"].T)

    def linear_jacobian(self, omega, *, dense=False):
        """``∂(S y)/∂y``, dense, shape (m·n_coef, m·n_coef)."""
        S = self._harmonics(omega)["S"]
        m, nc = self.n_dof, self.n_coef
        J = np.zeros((m, nc, m, nc))
        J[:, 0, :, 0] = S[0].real
        a = np.moveaxis(S[1:].real, 0, -1)  # (m, m, H)
        b = np.moveaxis(S[1:].imag, 0, -1)
        si, ci = np.arange(1, nc, 2), np.arange(2, nc, 2)
        # F = S Y with Y = y_c − i y_s: f_s = Re S y_s − Im S y_c, f_c = Im S y_s + Re S y_c.
        J[:, si, :, si] = np.moveaxis(a, -1, 0)
        J[:, si, :, ci] = -np.moveaxis(b, -1, 0)
        J[:, ci, :, si] = np.moveaxis(b, -1, 0)
        J[:, ci, :, ci] = np.moveaxis(a, -1, 0)
        return J.reshape(m * nc, m * nc)

    def _linear_matrix(self, omega):
        return self.linear_jacobian(omega)

    def _harmonic_stiffness(self, w, omega):
        """``wᵀS_k`` for k = 0..H, (m, H+1) complex: the condensed dynamic stiffness along ``w``."""
        return np.einsum("d,kde->ek", w, self._harmonics(omega)["S"])

    def _column_factors(self, plan, omega):
        # S_k is a general complex matrix: real and imaginary parts as separate column factors
        z = -self._harmonic_stiffness(plan.w, omega)[plan.cols] / plan.wtw
        re = np.empty((z.shape[0], self.n_coef))
        im = np.zeros_like(re)
        re[:, 0] = z[:, 0].real
        re[:, 1::2] = re[:, 2::2] = z[:, 1:].real
        im[:, 1::2] = z[:, 1:].imag
        im[:, 2::2] = -z[:, 1:].imag
        return re, im, None

    def _stiffness_row_pattern(self, w):
        return np.ones(self.n_dof, dtype=bool)  # S_k couples every reduced coordinate

    def linear_solution(self, omega):
        """Local coordinates of the linear response ``Wᵀ Z⁻¹ P``, flat (m·n_coef,)."""
        return _to_real(self._harmonics(omega)["Ylin"].T).ravel()

    # ------------------------------------------------------------------ recovery
    def coefficients(self, y, omega):
        """Coefficients of all DOFs (:meth:`recover`), shape (n_full_dof, n_coef)."""
        return self.recover(y, omega)

    def reduce(self, coefficients):
        """Local coordinates ``Wᵀ A`` of full coefficients (n_full_dof, n_coef), flat (m·n_coef,)."""
        A = np.asarray(coefficients, dtype=float).reshape(self.n_full_dof, self.n_coef)
        return (self.directions.T @ A).ravel()

    def recover(self, y, omega):
        """Coefficients of all DOFs from a reduced solution ``y``.

        Parameters
        ----------
        y : array_like, shape (m·n_coef,) or (m, n_coef)
        omega : float

        Returns
        -------
        ndarray, shape (n_full_dof, n_coef)
            ``Q_k = Z_k⁻¹ (P_k − W B_k)`` per harmonic, in the layout of :mod:`hbcore.fourier`.
        """
        y = np.asarray(y, dtype=float).ravel()
        B = np.stack(self.element_coefficients(y, omega))  # (m, nc): element e on coordinate e
        U = self._harmonics(omega)["U"]
        m = self.n_dof
        Bc = _to_complex(B)  # (m, H+1)
        Q = U[:, :, m] - np.einsum("knj,jk->kn", U[:, :, :m], Bc)  # (H+1, n)
        return _to_real(Q.T)


def solve_condensed(system, omega, basis, *, x0=None, newton=None, throw=False):
    """Periodic steady state by harmonic balance on the condensed problem, recovered on all DOFs.

    Parameters
    ----------
    system : System
    omega : float
    basis : FourierBasis
    x0 : array_like, shape (m·n_coef,), optional
        Start on the *reduced* coordinates; default the linear response.
    newton : Newton, optional
    throw : bool

    Returns
    -------
    Solution
        ``coefficients`` of shape (n_dof, n_coef) on all DOFs; ``problem`` is the
        :class:`CondensedProblem` (its ``element_samples`` take the reduced coordinates
        ``problem.reduce(coefficients)``).  ``residual_norms`` are those of the reduced problem.
    """
    omega = _validate.frequency("omega", omega)
    opts = newton if newton is not None else Newton()
    t0 = time.perf_counter()
    cp = CondensedProblem(system, basis)
    start = cp.linear_solution(omega) if x0 is None else _validate.finite_array("x0", x0).ravel()
    scale = cp.residual_scale
    res = _newton(lambda a: cp.residual(a, omega) / scale, start,
                  jac=lambda a: cp.jacobian(a, omega) / scale, options=opts)
    coef = cp.recover(res.x, omega)
    sol = Solution(omega=omega, coefficients=coef, basis=cp.basis, success=bool(res.success),
                   status=res.status.name, message=res.message, n_iter=res.n_iter, n_fev=res.n_fev,
                   n_jev=res.n_jev, residual_norms=res.residual_norms, time=time.perf_counter() - t0,
                   problem=None)
    if throw and not sol.success:
        raise ConvergenceError(f"condensed harmonic balance did not converge at Ω={omega}: {sol.message}", sol)
    return sol
