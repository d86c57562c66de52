"""Layer: orbit.  The Kronecker-structured linear operator of HB.

``kron(K, I) + Ω kron(C, D) + Ω² kron(M, D²)`` as :class:`LinearPart`, the part of
:class:`hbcore.orbit.harmonic.HBProblem` that does not involve the elements: its set-up, its
values and column factors per Ω, its action on coefficients (dense, CSR or sparse), its
derivative in Ω and the linear solution.  A mixin: the state it uses is the problem's.
"""

import threading
import warnings

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg


__all__ = ["FULL_FACTOR_MAX_COEF", "FULL_FACTOR_MAX_ENTRIES", "KronStructure", "LINEAR_CSR_MIN_UNKNOWNS",
           "LinearPart", "SWAP", "full_factor", "kron_nonzeros"]

#: Which spectra of a non-balance element enter its Jacobian block as ``P·Π`` (the ∂f/∂x' one).
SWAP = {("d_x",): (False,), ("d_v",): (True,), ("d_x", "d_v"): (False, True)}


# --- build-time structure of the linear Jacobian ------------------------------------------------
class KronStructure:
    """Where ``Σ_i kron(A_i, B_i)`` (n × n) can be non-zero, from the patterns of the ``A_i``.

    ``mats``: the (n_dof, n_dof) matrices ``A_i``; ``factors``: the ``B_i``, each an
    (n_coef, n_coef) matrix (dense or sparse, without duplicate entries) or a vector (a
    diagonal).  The structure depends on the non-zero patterns of the ``A_i`` and on the
    ``B_i`` alone, so a system whose matrices change values but not patterns (the system of a
    family at another λ) reuses it: :meth:`nonzeros` of its matrices is what
    :func:`kron_nonzeros` would return for them, bit for bit (the same products, placed the
    same way).
    """

    def __init__(self, mats, factors, n):
        self.n = n
        self.patterns = tuple(self.pattern(A) for A in mats)
        self._terms = []  # per term: (rows, cols of A's non-zeros, B's values)
        flat = []
        for A, B in zip(mats, factors):
            A = self._dense(A)
            if scipy.sparse.issparse(B):
                B = B.tocoo()
                bi, bj, bv = B.row, B.col, B.data.astype(float)
            elif np.ndim(B) == 1:
                B = np.asarray(B, dtype=float)
                bi = np.flatnonzero(B)
                bj, bv = bi, B[bi]
            else:
                B = np.asarray(B, dtype=float)
                bi, bj = np.nonzero(B)
                bv = B[bi, bj]
            ai, aj = np.nonzero(A)
            nb = B.shape[0]
            rows = (ai[:, None] * nb + bi[None, :]).ravel()
            cols = (aj[:, None] * nb + bj[None, :]).ravel()
            flat.append(rows * n + cols)
            self._terms.append((ai, aj, bv))
        self.nz = np.unique(np.concatenate(flat))
        self._slots = tuple(np.searchsorted(self.nz, f) for f in flat)

    @staticmethod
    def _dense(A):
        return np.asarray(A.toarray() if scipy.sparse.issparse(A) else A, dtype=float)

    @classmethod
    def pattern(cls, A):
        """The structural non-zeros of ``A`` (bool, (n_dof, n_dof)): what the structure depends on."""
        return cls._dense(A) != 0

    def fits(self, mats):
        """Whether ``mats`` have the non-zero patterns this structure was built from."""
        return len(mats) == len(self.patterns) and all(
            np.array_equal(self.pattern(A), p) for A, p in zip(mats, self.patterns))

    def nonzeros(self, mats):
        """``(nz, vals)`` of :func:`kron_nonzeros` for matrices ``mats`` of this structure's patterns."""
        vals = []
        for A, (ai, aj, bv), slots in zip(mats, self._terms, self._slots):
            out = np.zeros(self.nz.size)
            out[slots] = (self._dense(A)[ai, aj][:, None] * bv[None, :]).ravel()
            vals.append(out)
        keep = np.zeros(self.nz.size, dtype=bool)
        for v in vals:
            keep |= v != 0  # a product that underflowed to zero is no structural non-zero
        return self.nz[keep], tuple(v[keep] for v in vals)


#: The :class:`KronStructure` of the linear Jacobian per (basis, non-zero patterns of M, C, K):
#: a sweep or continuation builds its problems per call (~65 µs a structure at Nh = 10-15, most of
#: it scipy's COO view of ``D``); the structure depends on the patterns and the basis alone.
_STRUCTURES = {}
_STRUCTURES_KEPT = 8
_STRUCTURES_LOCK = threading.Lock()


def _kron_structure(basis, mats, D, D2, n):
    """The :class:`KronStructure` of ``kron(K, I) + Ω kron(C, D) + Ω² kron(M, D²)`` on ``basis``
    (``D``, ``D2`` its derivative matrix and the diagonal of ``D²``) for the patterns of ``mats``,
    shared by the problems of equal bases and patterns (read-only)."""
    patterns = tuple(KronStructure.pattern(A) for A in mats)
    key = (basis, n) + tuple((p.shape, p.tobytes()) for p in patterns)
    with _STRUCTURES_LOCK:  # problems built in threads: the eviction reads and pops the dict
        struct = _STRUCTURES.get(key)
        if struct is None:
            struct = KronStructure(mats, (np.ones(D2.size), D, D2), n)
            if len(_STRUCTURES) >= _STRUCTURES_KEPT:
                _STRUCTURES.pop(next(iter(_STRUCTURES)))  # the oldest
            _STRUCTURES[key] = struct
    return struct


def kron_nonzeros(mats, factors, n):
    """Flat non-zeros of ``Σ_i kron(A_i, B_i)`` (n × n) and each term's values there.

    ``mats``, ``factors`` as :class:`KronStructure`'s.  Returns ``(nz, vals)``: ``nz`` the sorted
    flat indices where some term is non-zero (``np.flatnonzero`` order), ``vals`` one array per
    term, ``kron(A_i, B_i).ravel()[nz]`` bit for bit.  Built from the non-zeros of the factors:
    the dense Kronecker products cost O(n²) memory passes (0.3-0.4 s at Nh = 1000, 2001
    unknowns), this costs O(nnz).
    """
    return KronStructure(mats, factors, n).nonzeros(mats)
# --- end of the build-time structure ----------------------------------------------------------


#: From this many unknowns the residual applies the dense linear Jacobian by its non-zeros (a CSR
#: mat-vec, 3 per row and DOF coupling): measured on exact friction, 1 DOF, a dense mat-vec 26 µs
#: against 4.5 µs at 401 unknowns (27 % of a residual), 1040 µs against 8 µs at 2001 (88 %),
#: 2.2 against 3.7 µs at 101 (hence dense below).
LINEAR_CSR_MIN_UNKNOWNS = 200


#: Column factors of Jacobian blocks up to this many coefficients per DOF are stored broadcast
#: over the rows, (n_coef, n_coef), once per Ω: multiplying a block by a full array takes numpy's
#: contiguous loop, about half the time of the broadcast row (measured 0.6 vs 1.7 µs at n_coef
#: = 21, 4.6 vs 9.4 µs at 101, same products); above, the memory (n_coef² per factor) is not worth it.
FULL_FACTOR_MAX_COEF = 201
#: ... and at most this many entries in all (a balance force coupling many DOFs has one factor
#: row per DOF): 4 MB.
FULL_FACTOR_MAX_ENTRIES = 2**19


def full_factor(c):
    """Column factors ``c`` (..., n_coef) broadcast to (..., n_coef, n_coef), or ``c`` itself if large."""
    nc = c.shape[-1]
    if nc > FULL_FACTOR_MAX_COEF or c.size * nc > FULL_FACTOR_MAX_ENTRIES:
        return c
    out = np.empty(c.shape[:-1] + (nc, nc))
    out[...] = c[..., None, :]  # (the assignment broadcasts: no broadcast_to view and copy)
    return out


class LinearPart:
    """The linear operator of :class:`~hbcore.orbit.harmonic.HBProblem` (module docstring)."""

    #: the problem whose structure this one is being built on (set during construction only)
    _template = None

    def _stiffness_row_pattern(self, w):
        """Structural non-zeros of ``wᵀK``, ``wᵀC``, ``wᵀM`` combined, shape (n_dof,)."""
        s = self.system
        out = np.zeros(self.n_dof, dtype=bool)
        for m in (s.stiffness, s.damping, s.mass):
            out |= np.asarray(m.T @ w).ravel() != 0
        return out
    _cm_scalar = None  # (c, m) of a dense one-DOF system (set-up)

    def _setup_linear(self, system):
        """Kronecker factors of the linear Jacobian (dense or CSR)."""
        nc = self.n_coef
        D = self._D
        # D² is diagonal, -(n/ν)² on both entries of a pair: no (threaded, on a busy machine slow) matmul
        D2 = np.zeros(nc)
        D2[1::2] = D2[2::2] = -self._orders**2
        if not self.sparse and system.is_sparse:
            system = system.dense()
        self.system = system
        if self.sparse:
            eye = scipy.sparse.identity(nc, format="csr")
            kron = scipy.sparse.kron
            self._JK = kron(scipy.sparse.csr_matrix(system.stiffness), eye, format="csr")
            self._JC = kron(scipy.sparse.csr_matrix(system.damping), D, format="csr")
            self._JM = kron(scipy.sparse.csr_matrix(system.mass), scipy.sparse.diags(D2, format="csr"), format="csr")
        else:
            self._check_dense_memory()
            # At most 3·n_coef non-zeros per DOF pair (I, D and D² patterns): a new frequency
            # fills them into zeros, and the Jacobian adds them alone, instead of n² passes.
            mats = (system.stiffness, system.damping, system.mass)
            # a problem built on another's structure (HBProblem.for_system) reuses it when the
            # patterns of M, C, K and the basis are the same: only the values are new
            tpl = self._template
            struct = None if tpl is None else tpl.__dict__.get("_kron_structure")
            if struct is not None and (struct.n != self.n_unknowns or tpl.basis != self.basis):
                struct = None
            if struct is not None and all(np.array_equal(a, b) for a, b in zip(mats, tpl._kron_mats)):
                # the same matrices (a family in the forcing or the laws): the same non-zeros
                self._lin_nz, self._lin_vals = tpl._lin_nz, tpl._lin_vals
            else:
                if struct is None or not struct.fits(mats):
                    struct = _kron_structure(self.basis, mats, D, D2, self.n_unknowns)
                self._lin_nz, self._lin_vals = struct.nonzeros(mats)
            self._kron_structure, self._kron_mats = struct, mats
            if (tpl is not None and struct is tpl.__dict__.get("_kron_structure")
                    and "_lin_csr_struct" in tpl.__dict__ and np.array_equal(self._lin_nz, tpl._lin_nz)):
                self._lin_csr_struct = tpl._lin_csr_struct  # (row pointers, columns: of _lin_nz alone)
            if self.n_dof == 1:  # ∂R_lin/∂Ω by the two scalars (_linear_residual_domega)
                self._cm_scalar = (float(system.damping[0, 0]), float(system.mass[0, 0]))
    def _linear_matrix(self, omega):
        """The linear Jacobian at ``omega`` (dense or CSR), freshly assembled."""
        if self._lin_nz is None:
            return self._JK + omega * self._JC + omega**2 * self._JM
        J = np.zeros((self.n_unknowns, self.n_unknowns))
        J.ravel()[self._lin_nz] = self._linear_values(omega)
        return J
    def _linear_values(self, omega):
        """The dense linear Jacobian's entries at its structural non-zeros ``_lin_nz``."""
        k, c, m = self._lin_vals
        return k + omega * c + omega**2 * m
    def _column_factors(self, plan, omega):
        """Harmonic factors ``−(wᵀZ_k)_{d'}/wᵀw`` of ``∂B/∂a`` on the columns of DOFs ``plan.cols``.

        ``Z_k = K − (kΩ/ν)² M + i(kΩ/ν) C`` is the dynamic stiffness of harmonic ``k``: the linear
        Jacobian's harmonic-``k`` block of DOFs (d, d') is ``[[Re, −Im], [Im, Re]]`` of
        ``Z_k[d, d']`` on (sin, cos) rows and columns.

        Returns ``(re, im, beta)``: ``re`` (n_cols, n_coef) scales the columns of ``P(∂f/∂B)``;
        the imaginary part scales the columns of ``P(∂f/∂B)·Π`` (see
        :meth:`FourierBasis.product_matrix_from_rfft`), given either as ``im`` (n_cols, n_coef) or,
        when it is ``beta·Ωn/ν`` as for ``M``, ``C``, ``K`` systems (``beta = −(wᵀC)_{d'}/wᵀw``),
        as ``beta`` (n_cols,), so that it merges with the ``ΩD`` factor of ``∂f/∂x'``.
        """
        kcm = self._kcm.get(plan.index)
        if kcm is None:  # −(wᵀK, wᵀC, wᵀM)/wᵀw on the columns: fixed for the problem
            s = self.system
            w = plan.w
            kcm = self._kcm[plan.index] = tuple(np.asarray(mat.T @ w).ravel()[plan.cols] / plan.wtw
                                                for mat in (s.stiffness, s.damping, s.mass))
        k, c, m = kcm
        sq = np.empty(self.n_coef)
        sq[0] = 0.0
        sq[1::2] = sq[2::2] = (omega * self._orders) ** 2
        re = -(k[:, None] - sq[None, :] * m[:, None])
        return re, None, -c
    def _linear(self, omega):
        """Linear parts at ``omega``, cached for the last frequency (Newton steps at one Ω share them).

        A dict: ``"J"`` the linear Jacobian (dense or CSR; never modify it), ``"u"`` the column
        factor of ``ΩD`` on swapped columns, and per balance-force element its
        :meth:`_column_factors`.
        """
        omega = float(omega)
        cache = self._lin_cache
        if cache is not None and cache["omega"] == omega:
            return cache
        u = np.zeros(self.n_coef)
        scaled = omega * self._orders
        neg = -scaled
        u[1::2] = scaled
        u[2::2] = neg
        uf = full_factor(u)
        # the velocity factors of the residual's x' row (HBProblem._evaluate): −Ωn/ν on the sines,
        # +Ωn/ν on the cosines of the swapped coefficients (exact negations of u's)
        vel = np.negative(u)
        # column factors of a non-balance block's terms (see SWAP)
        cache = {"omega": omega, "u": u, "scaled": (scaled, neg), "vel": vel, "u_full": uf,
                 "factors": {(False,): (None,), (True,): (uf,), (False, True): (None, uf)}}
        if self._lin_nz is not None and not self.sparse:
            # the dense linear Jacobian from its structural non-zeros, computed once for both uses
            vals = self._linear_values(omega)
            J = np.zeros((self.n_unknowns, self.n_unknowns))
            J.ravel()[self._lin_nz] = vals
            cache["J"] = J
            cache["nz"] = (self._lin_nz, vals)
            if self.n_unknowns >= LINEAR_CSR_MIN_UNKNOWNS:
                cache["Jr"] = self._linear_csr(vals)
        else:
            cache["J"] = self._linear_matrix(omega)
        for p in self._plans:
            if p.balance:
                re, im, beta = cache[p.index] = self._column_factors(p, omega)
                cache[(p.index, "full")] = (full_factor(re), None if im is None else full_factor(im))
        self._lin_cache = cache
        return cache
    def _linear_csr(self, vals):
        """The dense linear Jacobian's non-zeros ``vals`` as CSR (for the residual's mat-vec).

        ``_lin_nz`` is sorted (row-major), so ``vals`` is already in CSR order: only the row
        pointers and column indices, fixed for the problem, are built (once).
        """
        n = self.n_unknowns
        struct = self.__dict__.get("_lin_csr_struct")
        if struct is None:
            nz = self._lin_nz
            struct = self._lin_csr_struct = (nz % n, np.searchsorted(nz // n, np.arange(n + 1)))
        return scipy.sparse.csr_matrix((vals, struct[0], struct[1]), shape=(n, n), copy=False)
    def _dense_linear_jacobian(self, omega):
        """The dense linear Jacobian at ``omega``, cached (internal callers must copy before modifying)."""
        J = self._linear(omega)["J"]
        return J.toarray() if scipy.sparse.issparse(J) else J
    def linear_force(self, A, omega):
        """``K A + Ω C A Dᵀ + Ω² M A (D²)ᵀ``, shape (n_dof, n_coef)."""
        A = np.asarray(A, dtype=float)
        lin = self._linear(omega)
        return (lin.get("Jr", lin["J"]) @ A.ravel()).reshape(self.n_dof, self.n_coef)
    def linear_jacobian(self, omega, *, dense=False):
        """``∂R_lin/∂a``, shape (n, n): ndarray, or CSR in sparse mode unless ``dense``."""
        J = self._linear(omega)["J"]
        if scipy.sparse.issparse(J):
            return J.toarray() if dense else J.copy()
        return J.copy()
    def _linear_residual(self, A, omega):
        """``R_lin(A, Ω) − P``, shape (n_dof, n_coef)."""
        # on the flat unknowns: the linear Jacobian is cached per Ω
        lin = self._lin_cache
        if lin is None or lin["omega"] != omega:
            lin = self._linear(omega)
        R = lin.get("Jr", lin["J"]) @ A.ravel()
        R -= self._forcing_flat
        return R.reshape(self.n_dof, self.n_coef)
    def _linear_residual_domega(self, A, omega):
        """``∂(R_lin − P)/∂Ω`` at fixed ``A``, shape (n_dof, n_coef)."""
        b = self.basis
        s = self.system
        dA = b.differentiate(A)
        if self._cm_scalar is not None:
            # one DOF: the 1×1 products c·dA and m·D²A of the matrix form below, in place (a
            # continuation asks for ∂R/∂Ω at every corrector step)
            c, m = self._cm_scalar
            d2 = b.differentiate(dA)
            d2 *= m
            d2 *= 2.0 * omega
            dA *= c
            dA += d2
            return dA
        return s.damping @ dA + 2.0 * omega * (s.mass @ b.differentiate(dA))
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
