"""Stage 4 of the data flow: the harmonic-balance residual and its analytic Jacobian.

For unknowns ``A`` (shape (n_dof, n_coef), layout of :mod:`hbcore.fourier`) the residual of
Eq. (6b), generalised to matrices and any number of elements, is

    R(A, Ω) = K A + Ω C A Dᵀ + Ω² M A (D²)ᵀ + Σ_e w_e ⊗ b_e(A, Ω) − P,

with ``b_e = AFT[f_e(x_e, x_e', τ)]``, ``x_e = wᵀA`` sampled by an inverse FFT.  Its Jacobian is
Eq. (7)-(8): the linear dynamic stiffness ``kron(K, I) + Ω kron(C, D) + Ω² kron(M, D²)`` plus, per
element, ``kron(w wᵀ, P(∂f/∂x) + P(∂f/∂x') Ω D)`` where ``P(g)`` is the Toeplitz-plus-Hankel
product matrix of the sampled partial ``g`` (:meth:`FourierBasis.product_matrix`, one FFT).
``∂R/∂Ω`` is Eq. (9).  This is the only module that joins the basis and the element laws.
"""

import logging
import warnings

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from .elements import SampleGrid
from .errors import AliasingWarning, DeclarationError
from .fourier import FourierBasis

__all__ = ["HBProblem"]

logger = logging.getLogger(__name__)


def _times_D(P, orders, scale):
    """``P @ (scale·D)`` by column operations (D only couples the sin/cos pair of one harmonic)."""
    out = np.zeros_like(P)
    out[..., 1::2] = P[..., 2::2] * (orders * scale)
    out[..., 2::2] = -P[..., 1::2] * (orders * scale)
    return out


class HBProblem:
    """Residual, Jacobian and ``∂R/∂Ω`` of one system on one Fourier basis.

    Parameters
    ----------
    system : System
    basis : FourierBasis
        If its sample count was chosen automatically and a polynomial law needs more samples to
        be transformed exactly, it is enlarged; if the caller set it, an
        :class:`~hbcore.AliasingWarning` says how many samples are needed.
    sparse : bool or None, optional
        Assemble the Jacobian as a ``scipy.sparse`` CSR matrix.  ``None`` (default): sparse when
        the system matrices are sparse or there are more than
        :attr:`SPARSE_THRESHOLD` unknowns with ``n_dof > 1``; a 1-DOF problem is always dense.
        :meth:`jacobian` then returns CSR unless ``dense=True``.

    Notes
    -----
    Unknown vectors are flat, shape ``(n_dof * n_coef,)``, dof-major.  ``residual`` caches the
    element evaluations of the last point so that ``jacobian`` and ``domega`` at the same point
    reuse them (the Newton protocol calls them in that order).

    The linear part is Kronecker-structured, ``kron(K, I) + Ω kron(C, D) + Ω² kron(M, D²)``;
    in sparse mode it costs ``O(nnz(M, C, K)·n_coef)`` memory instead of ``(n_dof·n_coef)²``.
    Each element adds ``s²`` dense ``(n_coef, n_coef)`` blocks, ``s`` the number of non-zeros
    of its direction.  For large linear parts with few nonlinear coordinates use
    :class:`hbcore.CondensedProblem` (exact per-harmonic condensation).

    Several elements with ``uses_balance_force`` must have mutually orthogonal directions
    (``w_eᵀw_f = 0``): each one's balance force excludes the others (checked).
    """

    #: Above this many unknowns (and ``n_dof > 1``) ``sparse=None`` selects sparse assembly.
    SPARSE_THRESHOLD = 1500

    def __init__(self, system, basis, *, sparse=None):
        if not isinstance(basis, FourierBasis):
            raise TypeError(f"`basis` must be an hbcore.FourierBasis, got {type(basis).__name__}.")
        nu = basis.subharmonic
        for i, e in enumerate(system.nonlinearities):
            kappa = int(getattr(e, "kappa", 1))
            if nu % kappa:
                raise DeclarationError(
                    f"`subharmonic` = {nu} must be a multiple of the load index kappa = {kappa} of "
                    f"nonlinearities[{i}] ({e!r}): the response period must contain whole load periods."
                )
        for kind in ("sin", "cos"):
            for order in system.forcing[kind]:
                if isinstance(order, tuple):
                    raise DeclarationError(
                        f"forcing {kind} key {order} is a two-frequency (torus) key; solve such a system with "
                        "hbcore.solve_quasiperiodic(system, (omega1, omega2), basis)."
                    )
                n = order * nu
                if n.denominator != 1 or n > basis.n_freq:
                    raise DeclarationError(
                        f"forcing {kind} at {order}·Ω is not among the harmonics n/{nu}·Ω, n = 1..{basis.n_freq}, "
                        "of the basis; raise `subharmonic` or `n_harmonics`."
                    )
        required = [e.required_samples(basis) for e in system.nonlinearities]
        required = max((r for r in required if r is not None), default=0)
        if required > basis.n_samples:
            if basis.auto_samples:
                k = int(2 ** int(np.ceil(np.log2(required))))
                logger.info("enlarging n_samples from %d to %d for exact AFT", basis.n_samples, k)
                basis = FourierBasis(basis.n_harmonics, basis.subharmonic, k, auto_samples=True)
            else:
                warnings.warn(
                    f"`n_samples` = {basis.n_samples} is below the aliasing bound {required} of the "
                    "declared polynomial nonlinearity: AFT will alias harmonics into the residual. "
                    f"Use n_samples >= {required} (or leave it unset).",
                    AliasingWarning,
                    stacklevel=3,
                )
        self.system = system
        self.basis = basis
        self.n_dof = system.n_dof
        self.n_coef = basis.n_coef
        self.n_unknowns = self.n_dof * self.n_coef
        self.elements = tuple(system.nonlinearities)
        nc = self.n_coef
        if sparse is None:
            sparse = self.n_dof > 1 and (system.is_sparse or self.n_unknowns > self.SPARSE_THRESHOLD)
        elif not isinstance(sparse, (bool, np.bool_)):
            raise TypeError(f"`sparse` must be True, False or None, got {sparse!r}.")
        self.sparse = bool(sparse)
        self._D = basis.derivative_matrix()
        self._orders = basis.orders
        self._setup_linear(system)
        P = np.zeros((system.n_dof, nc))
        P[:, 0] = system.forcing["const"]
        for kind, offset in (("sin", -1), ("cos", 0)):
            for order, amp in system.forcing[kind].items():
                n = int(order * nu)
                P[:, 2 * n + offset] += amp
        self.forcing = P
        self.residual_scale = float(np.max(np.abs(P))) or 1.0
        W = []
        for e in self.elements:
            W.append(np.ones(1) if e.direction is None else np.asarray(e.direction, dtype=float))
        self._set_directions(W)
        self._cache_key = None
        self._cache = None
        self._grid = None
        self._lin_cache = None

    def _set_directions(self, W):
        self._W = list(W)
        self._wtw = [float(w @ w) for w in self._W]
        self._support = [np.nonzero(w)[0] for w in self._W]
        self._order = sorted(range(len(self.elements)), key=lambda i: self.elements[i].uses_balance_force)
        bal = [i for i in self._order if self.elements[i].uses_balance_force]
        for x, i in enumerate(bal):
            for j in bal[x + 1:]:
                if abs(self._W[i] @ self._W[j]) > 1e-14 * np.sqrt(self._wtw[i] * self._wtw[j]):
                    raise DeclarationError(
                        f"nonlinearities[{i}] and nonlinearities[{j}] both use the balance force and have "
                        "non-orthogonal directions; the balance force of one would ignore the other. "
                        "Use orthogonal directions or a regularised law for one of them."
                    )

    def _setup_linear(self, system):
        """Kronecker factors of the linear Jacobian (dense or CSR)."""
        nc = self.n_coef
        D = self._D
        if not self.sparse and system.is_sparse:
            system = system.dense()
        self.system = system
        if self.sparse:
            eye = scipy.sparse.identity(nc, format="csr")
            Ds = scipy.sparse.csr_matrix(D)
            kron = scipy.sparse.kron
            self._JK = kron(scipy.sparse.csr_matrix(system.stiffness), eye, format="csr")
            self._JC = kron(scipy.sparse.csr_matrix(system.damping), Ds, format="csr")
            self._JM = kron(scipy.sparse.csr_matrix(system.mass), Ds @ Ds, format="csr")
        else:
            eye = np.eye(nc)
            self._JK = np.kron(system.stiffness, eye)
            self._JC = np.kron(system.damping, D)
            self._JM = np.kron(system.mass, D @ D)

    # ------------------------------------------------------------------ helpers
    def unpack(self, a):
        """Flat unknowns (n_dof·n_coef,) -> (n_dof, n_coef)."""
        return np.asarray(a, dtype=float).reshape(self.n_dof, self.n_coef)

    def grid(self, omega):
        """The AFT :class:`SampleGrid` at ``omega``."""
        omega = float(omega)
        if self._grid is None or self._grid.omega != omega:
            b = self.basis
            self._grid = SampleGrid(b.time_samples(omega), omega, b.subharmonic, (b.n_samples, b.subharmonic))
        return self._grid

    def _dense_linear_jacobian(self, omega):
        """The dense linear Jacobian at ``omega``, cached: Newton steps at one Ω share it.

        Internal callers must not modify the returned array (copy first).
        """
        omega = float(omega)
        if self._lin_cache is None or self._lin_cache[0] != omega:
            self._lin_cache = (omega, self._JK + omega * self._JC + omega**2 * self._JM)
        return self._lin_cache[1]

    def linear_force(self, A, omega):
        """``K A + Ω C A Dᵀ + Ω² M A (D²)ᵀ``, shape (n_dof, n_coef)."""
        if not self.sparse and self.n_unknowns <= 2000:
            # one mat-vec with the cached linear Jacobian beats three derivative passes
            return (self._dense_linear_jacobian(omega) @ np.ravel(A)).reshape(self.n_dof, self.n_coef)
        b = self.basis
        dA = b.differentiate(A)
        ddA = b.differentiate(dA)
        s = self.system
        return s.stiffness @ A + omega * (s.damping @ dA) + omega**2 * (s.mass @ ddA)

    def linear_jacobian(self, omega, *, dense=False):
        """``∂R_lin/∂a``, shape (n, n): ndarray, or CSR in sparse mode unless ``dense``."""
        if not self.sparse:
            return self._dense_linear_jacobian(omega).copy()
        J = self._JK + omega * self._JC + omega**2 * self._JM
        if dense and scipy.sparse.issparse(J):
            return J.toarray()
        return J

    def _linear_residual(self, A, omega):
        """``R_lin(A, Ω) − P``, shape (n_dof, n_coef)."""
        return self.linear_force(A, omega) - self.forcing

    def _linear_residual_domega(self, A, omega):
        """``∂(R_lin − P)/∂Ω`` at fixed ``A``, shape (n_dof, n_coef)."""
        b = self.basis
        s = self.system
        dA = b.differentiate(A)
        return s.damping @ dA + 2.0 * omega * (s.mass @ b.differentiate(dA))

    def with_elements(self, elements):
        """A problem on the same basis with other element laws (for homotopies)."""
        return type(self)(self.system.replace(nonlinearities=tuple(elements)), self.basis,
                          **self._init_options())

    def _init_options(self):
        return {"sparse": self.sparse}

    def _evaluate(self, a, omega):
        a = np.asarray(a, dtype=float)
        key = (a.tobytes(), float(omega))
        if self._cache_key == key:
            return self._cache
        A = self.unpack(a)
        b = self.basis
        grid = self.grid(omega)
        R = self._linear_residual(A, omega)
        nonbal = np.zeros_like(R)
        bal = np.zeros_like(R)
        per = [None] * len(self.elements)
        one_dof = self.n_dof == 1
        for i in self._order:  # elements without balance force first: the others need their sum
            e = self.elements[i]
            w = self._W[i]
            a_loc = A[0] * w[0] if one_dof else w @ A
            xv = b.to_time(np.stack([a_loc, omega * b.differentiate(a_loc)]))
            balance = None
            if e.uses_balance_force:
                # Force the rest of the system exerts along w: forcing − linear − other elements.
                balance = b.to_time(-(w @ (R + nonbal)) / self._wtw[i])
                forces = e.evaluate(xv[0], xv[1], grid, balance=balance)
            else:
                forces = e.evaluate(xv[0], xv[1], grid)
            f = np.asarray(forces.force, dtype=float)
            # an element with state reports a state that never settles as NaN: let it reach the
            # residual so that Newton stops with a NONFINITE status instead of an exception
            if f.shape != xv[0].shape or not (np.isfinite(f).all() or getattr(e, "has_state", False)):
                raise FloatingPointError(
                    f"element {e!r} returned a force of shape {f.shape} (expected {xv[0].shape}) or non-finite values."
                )
            bcoef = b.to_frequency(f)
            target = bal if e.uses_balance_force else nonbal
            if one_dof:
                target[0] += w[0] * bcoef
            else:
                target += np.outer(w, bcoef)
            per[i] = (a_loc, xv, forces, bcoef, balance)
        R += nonbal
        R += bal
        self._cache_key = key
        self._cache = (A, R, per, grid, None)
        return self._cache

    # ------------------------------------------------------------------ protocol
    def residual(self, a, omega):
        """``R(a, Ω)``, flat shape (n_dof·n_coef,)."""
        return self._evaluate(a, omega)[1].ravel()

    def element_coefficients(self, a, omega):
        """Force coefficients ``b_e`` of every element, list of arrays (n_coef,)."""
        return [p[3] for p in self._evaluate(a, omega)[2]]

    def element_samples(self, a, omega):
        """Per element: ``(x, v, ElementForces)`` at the AFT samples."""
        return [(p[1][0], p[1][1], p[2]) for p in self._evaluate(a, omega)[2]]

    def _local_jacobian(self, forces, omega):
        """``P(∂f/∂x) + P(∂f/∂x') Ω D`` (n_coef, n_coef) or None."""
        b = self.basis
        if forces.has_tangent:  # element with internal state: its full tangent (see the end of the file)
            return _tangent_block(b, forces, omega)
        parts = [g for g in (forces.d_x, forces.d_v) if g is not None]
        if not parts:
            return None
        Ps = b.product_matrix(np.stack(parts))
        J = np.zeros((self.n_coef, self.n_coef))
        k = 0
        if forces.d_x is not None:
            J += Ps[k]
            k += 1
        if forces.d_v is not None:
            J += _times_D(Ps[k], self._orders, omega)
        return J

    def _add_block(self, J, w, w_right, block):
        nc = self.n_coef
        if self.n_dof == 1:
            J += (w[0] * w_right[0]) * block
            return
        for i in np.nonzero(w)[0]:
            for j in np.nonzero(w_right)[0]:
                J[i * nc:(i + 1) * nc, j * nc:(j + 1) * nc] += (w[i] * w_right[j]) * block

    def jacobian(self, a, omega, *, dense=False):
        """``∂R/∂a`` (Eqs. (7)-(8)), shape (n, n).

        Dense ``ndarray``; in sparse mode (see the class) a CSR matrix unless ``dense=True``
        (Hill stability and other eigenvalue codes need the dense matrix).
        """
        if self.sparse:
            J = self._sparse_jacobian(a, omega)
            return J.toarray() if dense else J
        A, R, per, grid, _ = self._evaluate(a, omega)
        J = self.linear_jacobian(omega)
        nc = self.n_coef
        base = None
        linear_base = True  # is J still the bare linear Jacobian? (1-DOF fast path below)
        for i in self._order:
            e = self.elements[i]
            w = self._W[i]
            forces = per[i][2]
            Pb = None
            ratio = None  # set when ∂λ/∂x' = ratio·∂λ/∂B (then Jl = ratio·Pb·ΩD)
            if (e.uses_balance_force and forces.d_x is None and forces.d_v is not None
                    and forces.d_balance is not None):
                # DLFT laws have ∂λ/∂x' = εp·∂λ/∂B: share one product matrix when proportional.
                db = np.asarray(forces.d_balance, dtype=float)
                j = int(np.argmax(np.abs(db)))
                ratio = forces.d_v[j] / db[j] if db[j] != 0 else None
                if ratio is not None and np.array_equal(forces.d_v, ratio * db):
                    Pb = self.basis.product_matrix(db)
                    Jl = None if self.n_dof == 1 and linear_base else _times_D(ratio * Pb, self._orders, omega)
                else:
                    ratio = None
                    Jl = self._local_jacobian(forces, omega)
            else:
                Jl = self._local_jacobian(forces, omega)
            if not e.uses_balance_force:
                if Jl is not None:
                    self._add_block(J, w, w, Jl)
                    linear_base = False
                continue
            if self.n_dof == 1 and linear_base and forces.d_balance is not None:
                # 1 DOF, nothing but the linear part in the balance force: P(∂λ/∂B) times the
                # linear Jacobian k·I + Ωc·D + Ω²m·D² by column operations instead of a dense
                # product (D couples sin/cos pairs, D² is diagonal) -- the maps' hot path.
                if Pb is None:
                    Pb = self.basis.product_matrix(forces.d_balance)
                s = self.system
                k, c, m = float(s.stiffness[0, 0]), float(s.damping[0, 0]), float(s.mass[0, 0])
                d2 = np.zeros(nc)
                d2[1::2] = d2[2::2] = -self._orders**2
                g = -(w[0] / self._wtw[i])
                # _times_D is linear in its scale: the damping column of P·Z and the velocity
                # term ratio·P·ΩD of a proportional law fold into one pass
                scale_D = g * omega * c + (w[0] * ratio * omega if ratio is not None else 0.0)
                rows = Pb * (g * (k + omega**2 * m * d2)) + _times_D(Pb, self._orders, scale_D)
                if Jl is not None:
                    rows += w[0] * Jl
                J += w[0] * rows
                linear_base = False
                continue
            # DLFT-type element: its force depends on the balance force of the rest of the system,
            # B = -(wᵀ ⊗ I)(R_lin − P + Σ non-balance)/wᵀw, so it couples to every unknown.  B
            # excludes the other balance elements, so their rows must not enter: use a snapshot.
            if base is None:
                n_bal = sum(1 for k in self._order if self.elements[k].uses_balance_force)
                base = J.copy() if n_bal > 1 else J
            sup = self._support[i]
            rows = np.zeros((nc, self.n_unknowns))
            if forces.d_balance is not None:
                wJ = sum(w[d] * base[d * nc:(d + 1) * nc, :] for d in sup)
                if Pb is None:
                    Pb = self.basis.product_matrix(forces.d_balance)
                rows -= Pb @ wJ / self._wtw[i]
            if Jl is not None:
                for d in sup:
                    rows[:, d * nc:(d + 1) * nc] += w[d] * Jl
            for d in sup:
                J[d * nc:(d + 1) * nc, :] += w[d] * rows
        return J

    def dense_jacobian(self, a, omega):
        """``∂R/∂a`` as a dense ndarray, shape (n, n), whatever the assembly mode."""
        return self.jacobian(a, omega, dense=True)

    def _sparse_jacobian(self, a, omega):
        """CSR assembly: linear Kronecker part plus the per-element dense blocks as COO triplets."""
        A, R, per, grid, _ = self._evaluate(a, omega)
        nc = self.n_coef
        J = self.linear_jacobian(omega)
        rr, cc, vv = [], [], []
        loc = np.arange(nc)
        bal = []
        for i in self._order:
            e = self.elements[i]
            Jl = self._local_jacobian(per[i][2], omega)
            if e.uses_balance_force:
                bal.append((i, Jl))
                continue
            if Jl is None:
                continue
            w, sup = self._W[i], self._support[i]
            for p in sup:
                for q in sup:
                    rr.append(np.repeat(p * nc + loc, nc))
                    cc.append(np.tile(q * nc + loc, nc))
                    vv.append((w[p] * w[q] * Jl).ravel())
        if rr:
            J = J + scipy.sparse.csr_matrix(
                (np.concatenate(vv), (np.concatenate(rr), np.concatenate(cc))), shape=J.shape)
        base = J
        br, bc, bv = [], [], []
        for i, Jl in bal:
            w, sup = self._W[i], self._support[i]
            forces = per[i][2]
            # Rows of the linear + non-balance Jacobian along w (few non-zero columns: the DOFs
            # coupled to the support of w), then the dense DLFT rows on those columns only.
            wJ = None
            for d in sup:
                blk = w[d] * base[d * nc:(d + 1) * nc, :]
                wJ = blk if wJ is None else wJ + blk
            wJ = wJ.tocsr()  # CSR: `indices` are column indices
            cols = np.unique(np.concatenate([wJ.indices] + [d * nc + loc for d in sup]))
            sub = wJ[:, cols].toarray()
            rows = np.zeros((nc, cols.size))
            if forces.d_balance is not None:
                rows -= self.basis.product_matrix(forces.d_balance) @ sub / self._wtw[i]
            if Jl is not None:
                for d in sup:
                    rows[:, np.searchsorted(cols, d * nc + loc)] += w[d] * Jl
            for d in sup:
                br.append(np.repeat(d * nc + loc, cols.size))
                bc.append(np.tile(cols, nc))
                bv.append((w[d] * rows).ravel())
        if bal:
            J = base + scipy.sparse.csr_matrix(
                (np.concatenate(bv), (np.concatenate(br), np.concatenate(bc))), shape=J.shape)
        return J.tocsr()

    def domega(self, a, omega):
        """``∂R/∂Ω`` (Eq. (9)), flat shape (n,)."""
        A, R, per, grid, _ = self._evaluate(a, omega)
        b = self.basis
        dR_lin = self._linear_residual_domega(A, omega)
        nonbal = np.zeros_like(dR_lin)
        bal = np.zeros_like(dR_lin)
        for i in self._order:  # non-balance elements first: balance ones need their sum
            e = self.elements[i]
            w = self._W[i]
            a_loc, xv, forces, _, _ = per[i]
            g = np.zeros(b.n_samples)
            if forces.has_tangent:  # element with internal state: ∂f/∂x' is the full tangent
                if forces.tangent_v is not None:
                    g = g + forces.tangent_v @ b.to_time(b.differentiate(a_loc))
            elif forces.d_v is not None:
                # ∂x'/∂Ω at fixed coefficients is the velocity of unit frequency.
                g = g + forces.d_v * b.to_time(b.differentiate(a_loc))
            if forces.d_omega is not None:
                g = g + forces.d_omega
            if e.uses_balance_force and forces.d_balance is not None:
                dB = -(w @ (dR_lin + nonbal)) / self._wtw[i]
                g = g + forces.d_balance * b.to_time(dB)
            target = bal if e.uses_balance_force else nonbal
            target += np.outer(w, b.to_frequency(g))
        return (dR_lin + nonbal + bal).ravel()

    def linear_solution(self, omega):
        """Solution of the linear part alone (elements removed), flat (n,): a start for Newton."""
        J = self.linear_jacobian(omega)
        rhs = self.forcing.ravel()
        if scipy.sparse.issparse(J):
            try:
                lu = scipy.sparse.linalg.splu(J.tocsc())
                return lu.solve(rhs)
            except RuntimeError:  # exactly singular (undamped resonance)
                return scipy.sparse.linalg.lsqr(J, rhs)[0]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
                lu = scipy.linalg.lu_factor(J, check_finite=False)
            if np.any(np.diag(lu[0]) == 0):
                raise np.linalg.LinAlgError
            return scipy.linalg.lu_solve(lu, rhs, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            # undamped resonance: the minimum-norm answer is still a usable start
            return np.linalg.lstsq(J, rhs, rcond=None)[0]

    def __repr__(self):
        mode = ", sparse" if self.sparse else ""
        return f"<{type(self).__name__}: {self.system!r} on {self.basis!r}, {self.n_unknowns} unknowns{mode}>"


# --------------------------------------------------------------------------------------------
# Elements with internal state (hbcore.HystereticElement): the consistent-tangent block.
# Kept apart from the hot path above: the only entry points are one test in `_local_jacobian`
# and one in `domega`.
# --------------------------------------------------------------------------------------------

_SYNTHESIS = {}


def _synthesis_matrix(basis):
    """``E`` with ``to_time(a) = E a``, shape (K, n_coef), cached per basis layout."""
    key = (basis.n_harmonics, basis.subharmonic, basis.n_samples)
    E = _SYNTHESIS.get(key)
    if E is None:
        E = _SYNTHESIS[key] = np.ascontiguousarray(basis.to_time(np.eye(basis.n_coef)).T)
    return E


def _tangent_block(basis, forces, omega):
    """``∂b/∂a = T G_x E + T G_v E ΩD`` for full sample tangents ``G`` (K, K), dense or sparse.

    ``E`` synthesises samples from coefficients and ``T`` (one real FFT) analyses them, so the
    block is the exact derivative of the element's force coefficients whatever coupling in time
    its state introduces; for a diagonal ``G`` it reduces to the product matrix ``P(g)``.
    """
    E = _synthesis_matrix(basis)
    J = None
    for G, velocity in ((forces.tangent_x, False), (forces.tangent_v, True)):
        if G is None:
            continue
        if np.shape(G) != (basis.n_samples, basis.n_samples):
            raise FloatingPointError(
                f"an element tangent has shape {np.shape(G)}; expected ({basis.n_samples}, {basis.n_samples})."
            )
        blk = basis.to_frequency(np.asarray(G @ E).T).T
        if velocity:
            blk = _times_D(blk, basis.orders, omega)
        J = blk if J is None else J + blk
    return J
