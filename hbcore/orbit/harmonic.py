"""Orbit layer (discretisation): the harmonic-balance residual and its analytic Jacobian.

For unknowns ``A`` (shape (n_dof, n_coef), layout of :mod:`hbcore.fourier`) the residual of
Eq. (6b), generalised to matrices and any number of elements, is

    R(A, Ω) = K A + Ω C A Dᵀ + Ω² M A (D²)ᵀ + Σ_e w_e ⊗ b_e(A, Ω) − P,

with ``b_e = AFT[f_e(x_e, x_e', τ)]``, ``x_e = wᵀA`` sampled by an inverse FFT.  Its Jacobian is
Eq. (7)-(8): the linear dynamic stiffness ``kron(K, I) + Ω kron(C, D) + Ω² kron(M, D²)`` plus, per
element, ``kron(w wᵀ, P(∂f/∂x) + P(∂f/∂x') Ω D)`` where ``P(g)`` is the Toeplitz-plus-Hankel
product matrix of the sampled partial ``g`` (:meth:`FourierBasis.product_matrix`).
``∂R/∂Ω`` is Eq. (9).  This is the only module that joins the basis and the element laws.

One assembly serves every element.  An element hands its samples of ``∂f/∂x``, ``∂f/∂x'`` and
(for ``uses_balance_force``) ``∂f/∂B`` to it through :class:`~hbcore.ElementForces`; the force and
those partials go through one real FFT together, and each partial enters the Jacobian as
``P(g)`` times a per-harmonic factor on its columns: ``1`` for ``∂f/∂x``, ``iΩn/ν`` (that is ``ΩD``)
for ``∂f/∂x'``, and ``−(wᵀZ_k)/wᵀw`` for ``∂f/∂B``, ``Z_k`` the dynamic stiffness of harmonic
``k`` (the linear part is block-diagonal over the harmonics).  Nothing in the assembly depends on
which law produced the partials.
"""

import functools
import logging
import warnings

import numpy as np
import scipy.fft
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from .. import _memory
from ..elements import ElementForces, SampleGrid
from ..errors import AliasingWarning, ArgumentTypeError, DeclarationError
from ..fourier import FourierBasis
from ..system import System

__all__ = ["HBProblem"]

logger = logging.getLogger(__name__)

#: The partials the Jacobian uses, in the order they are stacked for the FFT.
_PARTIALS = ("d_x", "d_v", "d_balance")
#: Which spectra of a non-balance element enter its Jacobian block as ``P·Π`` (the ∂f/∂x' one).
_SWAP = {("d_x",): (False,), ("d_v",): (True,), ("d_x", "d_v"): (False, True)}


# --- build-time structure of the linear Jacobian (issue 11, high Nh; speedhigh) ----------------
def _kron_nonzeros(mats, factors, n):
    """Flat non-zeros of ``Σ_i kron(A_i, B_i)`` (n × n) and each term's values there.

    ``mats``: the (n_dof, n_dof) matrices ``A_i``; ``factors``: the ``B_i``, each an
    (n_coef, n_coef) matrix (dense or sparse, without duplicate entries) or a vector (a diagonal).  Returns ``(nz, vals)``: ``nz`` the sorted
    flat indices where some term is non-zero (``np.flatnonzero`` order), ``vals`` one array per
    term, ``kron(A_i, B_i).ravel()[nz]`` bit for bit.  Built from the non-zeros of the factors:
    the dense Kronecker products cost O(n²) memory passes (0.3-0.4 s at Nh = 1000, 2001
    unknowns), this costs O(nnz).
    """
    rows, cols, terms = [], [], []
    for t, (A, B) in enumerate(zip(mats, factors)):
        A = np.asarray(A.toarray() if scipy.sparse.issparse(A) else A, dtype=float)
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
        rows.append((ai[:, None] * nb + bi[None, :]).ravel())
        cols.append((aj[:, None] * nb + bj[None, :]).ravel())
        terms.append((A[ai, aj][:, None] * bv[None, :]).ravel())
    flat = [r * n + c for r, c in zip(rows, cols)]
    nz = np.unique(np.concatenate(flat))
    vals = []
    for f, v in zip(flat, terms):
        out = np.zeros(nz.size)
        out[np.searchsorted(nz, f)] = v
        vals.append(out)
    keep = np.zeros(nz.size, dtype=bool)
    for v in vals:
        keep |= v != 0  # a product that underflowed to zero is no structural non-zero
    return nz[keep], tuple(v[keep] for v in vals)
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


def _full_factor(c):
    """Column factors ``c`` (..., n_coef) broadcast to (..., n_coef, n_coef), or ``c`` itself if large."""
    nc = c.shape[-1]
    if nc > FULL_FACTOR_MAX_COEF or c.size * nc > FULL_FACTOR_MAX_ENTRIES:
        return c
    return np.ascontiguousarray(np.broadcast_to(c[..., None, :], c.shape[:-1] + (nc, nc)))


class _Plan:
    """Per-element constants of the assembly (direction, support, balance flag, first-call check)."""

    __slots__ = ("index", "element", "w", "wtw", "support", "balance", "checked", "cols", "scalar", "d", "wd",
                 "bscale", "n_rows", "kinds", "sup_w", "cols_w", "rows_of")

    def __init__(self, index, element, w):
        self.index = index
        self.element = element
        self.w = w
        self.wtw = float(w @ w)
        self.support = np.nonzero(w)[0]
        self.balance = bool(element.uses_balance_force)
        self.checked = False
        self.cols = None  # DOFs the balance force couples to (set by the problem)
        #: the element acts on DOF ``support[0]`` alone with weight ``w[support[0]]``
        self.scalar = self.support.size == 1
        # hot-path constants of a scalar element: its DOF, weight and balance-force factor
        self.d = int(self.support[0]) if self.support.size else 0
        self.wd = w[self.d] if self.support.size else 0.0
        self.bscale = -self.wd / self.wtw if self.scalar else None
        self.n_rows = 3 if self.balance else 2  # x, x' (and the balance force B) coefficients
        self.kinds = {}  # which partials an evaluation returned -> their names (see _evaluate)
        #: (DOF, weight) pairs of the support (Python ints: the Jacobian loops over them)
        self.sup_w = tuple((int(i), w[i]) for i in self.support)
        self.cols_w = ()  # the same for the balance-force columns (set with ``cols``)
        self.rows_of = {}  # kinds -> rows of d_x, d_v, d_balance in the spectrum (None if absent)


class _Evaluation:
    """Element evaluation at one point: local coefficients, samples, forces and their spectra."""

    __slots__ = ("a_loc", "samples", "forces", "coef", "balance", "spectrum", "kinds", "tangent")

    def __init__(self, a_loc, samples, forces, coef, balance, spectrum, kinds, tangent=False):
        self.tangent = tangent  # the element gave its full tangent (forces.has_tangent)
        self.a_loc = a_loc
        self.samples = samples  # (2, K): x, x'
        self.forces = forces
        self.coef = coef
        self.balance = balance
        self.spectrum = spectrum  # rfft(...).view(float) of the partials in `kinds`, (len(kinds), ·)
        self.kinds = kinds

    def __getitem__(self, i):
        # legacy tuple access (a_loc, xv, forces, bcoef, balance)
        return (self.a_loc, self.samples, self.forces, self.coef, self.balance)[i]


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
        Assemble the Jacobian as a ``scipy.sparse`` CSR matrix.  ``None`` (default): chosen from
        the sparsity of the assembled Jacobian (linear Kronecker part plus the element blocks),
        whatever the storage of ``M``, ``C``, ``K``: sparse when it has at least
        :attr:`SPARSE_MIN_UNKNOWNS` unknowns and at most a fraction :attr:`SPARSE_DENSITY` of
        non-zeros.  :meth:`jacobian` then returns CSR unless ``dense=True``.

    Raises
    ------
    DeclarationError
        For an inconsistent declaration, or when the dense Jacobian would not fit in memory
        (the message gives the estimate; see :mod:`hbcore._memory`).

    Notes
    -----
    Unknown vectors are flat, shape ``(n_dof * n_coef,)``, dof-major.  ``residual`` caches the
    element evaluations of the last point so that ``jacobian`` and ``domega`` at the same point
    reuse them (the Newton protocol calls them in that order); the linear parts are cached for
    the last frequency.

    The linear part is Kronecker-structured, ``kron(K, I) + Ω kron(C, D) + Ω² kron(M, D²)``;
    in sparse mode it costs ``O(nnz(M, C, K)·n_coef)`` memory instead of ``(n_dof·n_coef)²``.
    Each element adds ``s²`` dense ``(n_coef, n_coef)`` blocks, ``s`` the number of non-zeros
    of its direction (a balance-force element: ``s`` times the DOFs its balance force couples).
    For large linear parts with few nonlinear coordinates use :class:`hbcore.CondensedProblem`
    (exact per-harmonic condensation).

    Several elements with ``uses_balance_force`` must have mutually orthogonal directions
    (``w_eᵀw_f = 0``): each one's balance force excludes the others (checked).
    """

    #: Kept for compatibility: the former size rule of ``sparse=None`` (no longer used).
    SPARSE_THRESHOLD = 1500
    #: ``sparse=None`` selects sparse assembly from this many unknowns on ...
    SPARSE_MIN_UNKNOWNS = 400
    #: ... when at most this fraction of the Jacobian's entries can be non-zero.
    SPARSE_DENSITY = 0.1

    def __init__(self, system, basis, *, sparse=None):
        if not isinstance(system, System):
            raise ArgumentTypeError(f"`system` must be an hbcore.System, got {type(system).__name__}.")
        if not isinstance(basis, FourierBasis):
            raise ArgumentTypeError(f"`basis` must be an hbcore.FourierBasis, got {type(basis).__name__}.")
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
        if sparse is not None and not isinstance(sparse, (bool, np.bool_)):
            raise ArgumentTypeError(f"`sparse` must be True, False or None, got {sparse!r}.")
        # D as CSR (build time, issue 11): the dense (n_coef, n_coef) one costs 35 ms at Nh = 1000
        o = basis.orders
        self._D = scipy.sparse.csr_matrix(
            (np.concatenate([-o, o]), (np.concatenate([basis.sin_index, basis.cos_index]),
                                       np.concatenate([basis.cos_index, basis.sin_index]))),
            shape=(basis.n_coef, basis.n_coef))
        self._orders = basis.orders
        W = []
        for e in self.elements:
            if _is_multi(e):  # several inputs: their support, for the sparsity estimate only
                W.append(np.any(np.asarray(e.directions, dtype=float) != 0, axis=1).astype(float))
                continue
            W.append(np.ones(1) if e.direction is None else np.asarray(e.direction, dtype=float))
        self._requested_sparse = sparse
        self.sparse = False if sparse is None else bool(sparse)
        if sparse is None:
            self.sparse = self._choose_sparse(system, W)
        self._setup_linear(system)
        P = np.zeros((system.n_dof, nc))
        P[:, 0] = system.forcing["const"]
        for kind, offset in (("sin", -1), ("cos", 0)):
            for order, amp in system.forcing[kind].items():
                n = int(order * nu)
                P[:, 2 * n + offset] += amp
        self.forcing = P
        self._forcing_flat = P.ravel()
        self.residual_scale = float(np.max(np.abs(P))) or 1.0
        self._set_directions(W)
        self._cache_key = None
        self._cache = None
        self._kcm = {}
        # response phases times ν: the AFT sample times are these over Ω (FourierBasis.time_samples)
        self._phases_nu = basis.phases() * basis.subharmonic
        self._grid = None
        self._lin_cache = None
        self._coo_cache = None

    # ------------------------------------------------------------------ set-up
    def _choose_sparse(self, system, W):
        """Sparse assembly iff the assembled Jacobian is large and sparse enough (class docstring)."""
        n = self.n_unknowns
        if n < self.SPARSE_MIN_UNKNOWNS:
            return False
        nc = self.n_coef
        lin = None
        for m in (system.stiffness, system.damping, system.mass):
            pat = scipy.sparse.csr_matrix(m) != 0
            lin = pat if lin is None else (lin + pat)
        # per DOF pair of the linear part: at most 3 entries per row (I, D and D² patterns)
        nnz = 3.0 * nc * lin.nnz
        for e, w in zip(self.elements, W):
            s = np.count_nonzero(w)
            cols = s
            if e.uses_balance_force:
                coupled = np.asarray(abs(scipy.sparse.csr_matrix(w[None, :]) @ lin).todense()).ravel() != 0
                coupled[np.nonzero(w)[0]] = True
                cols = max(int(coupled.sum()), 1) if np.any(coupled) else system.n_dof
            nnz += float(s) * cols * nc * nc
        return nnz <= self.SPARSE_DENSITY * float(n) * n

    def _check_dense_memory(self):
        n = self.n_unknowns
        # the Kronecker factors K, C, M, the cached linear Jacobian, the Jacobian and its LU
        _memory.require(
            6 * 8.0 * n * n,
            f"`basis` with n_harmonics = {self.basis.n_harmonics} (n_coef = {self.n_coef}) on a system of "
            f"n_dof = {self.n_dof} gives {n} unknowns; its dense Jacobian ({n}² doubles, 6 copies)",
            "use fewer harmonics, `sparse=True` for a sparse system, or hbcore.CondensedProblem "
            "(condense=True) when few DOFs are nonlinear.",
        )

    def _set_directions(self, W):
        self._W = list(W)
        self._wtw = [float(w @ w) for w in self._W]
        self._support = [np.nonzero(w)[0] for w in self._W]
        self._multi = _multi_setup(self)  # elements with several inputs: their own section below
        self._order = sorted((i for i in range(len(self.elements)) if i not in self._multi),
                             key=lambda i: self.elements[i].uses_balance_force)
        bal = [i for i in self._order if self.elements[i].uses_balance_force]
        for x, i in enumerate(bal):
            for j in bal[x + 1:]:
                if abs(self._W[i] @ self._W[j]) > 1e-14 * np.sqrt(self._wtw[i] * self._wtw[j]):
                    raise DeclarationError(
                        f"nonlinearities[{i}] and nonlinearities[{j}] both use the balance force and have "
                        "non-orthogonal directions; the balance force of one would ignore the other. "
                        "Use orthogonal directions or a regularised law for one of them."
                    )
        self._plans = [_Plan(i, self.elements[i], self._W[i]) for i in self._order]
        self._n_local = sum(not p.balance for p in self._plans)
        for p in self._plans:
            if p.balance:
                p.cols = self._balance_columns(p)
                p.cols_w = tuple((int(d), p.w[d]) for d in p.cols)

    def _balance_columns(self, plan):
        """DOFs whose unknowns enter the balance force along ``plan.w`` (sorted)."""
        cols = set(plan.support.tolist())
        cols.update(np.nonzero(self._stiffness_row_pattern(plan.w))[0].tolist())
        for q in self._plans:
            if not q.balance and abs(q.w @ plan.w) > 0:
                cols.update(q.support.tolist())
        return np.array(sorted(cols), dtype=np.intp)

    def _stiffness_row_pattern(self, w):
        """Structural non-zeros of ``wᵀK``, ``wᵀC``, ``wᵀM`` combined, shape (n_dof,)."""
        s = self.system
        out = np.zeros(self.n_dof, dtype=bool)
        for m in (s.stiffness, s.damping, s.mass):
            out |= np.asarray(m.T @ w).ravel() != 0
        return out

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
            self._lin_nz, self._lin_vals = _kron_nonzeros(
                (system.stiffness, system.damping, system.mass), (np.ones(nc), D, D2), self.n_unknowns)

    # ------------------------------------------------------------------ helpers
    def unpack(self, a):
        """Flat unknowns (n_dof·n_coef,) -> (n_dof, n_coef)."""
        return np.asarray(a, dtype=float).reshape(self.n_dof, self.n_coef)

    def grid(self, omega):
        """The AFT :class:`SampleGrid` at ``omega``."""
        omega = float(omega)
        if self._grid is None or self._grid.omega != omega:
            b = self.basis
            self._grid = SampleGrid(self._phases_nu / omega, omega, b.subharmonic, (b.n_samples, b.subharmonic))
        return self._grid

    _lin_nz = None  # flat indices of the dense linear Jacobian's structural non-zeros (set-up)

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
        uf = _full_factor(u)
        # column factors of a non-balance block's terms (see _SWAP)
        cache = {"omega": omega, "u": u, "scaled": (scaled, neg), "u_full": uf,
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
                cache[(p.index, "full")] = (_full_factor(re), None if im is None else _full_factor(im))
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
        return s.damping @ dA + 2.0 * omega * (s.mass @ b.differentiate(dA))

    def with_elements(self, elements):
        """A problem on the same basis with other element laws (for homotopies)."""
        return type(self)(self.system.replace(nonlinearities=tuple(elements)), self.basis,
                          **self._init_options())

    def _init_options(self):
        return {"sparse": self._requested_sparse}

    # ------------------------------------------------------------------ evaluation
    def _check_forces(self, plan, forces):
        """Boundary check of an element's output, once per element and problem (not in the loop)."""
        K = self.basis.n_samples
        e = plan.element
        if not isinstance(forces, ElementForces):
            raise TypeError(f"element {e!r} returned {type(forces).__name__}, expected hbcore.ElementForces.")
        f = np.asarray(forces.force)
        if f.shape != (K,):
            raise DeclarationError(
                f"element {e!r} returned a force of shape {f.shape}; expected ({K},), one value per sample."
            )
        for name in _PARTIALS + ("d_omega",):
            g = getattr(forces, name)
            if g is not None and np.shape(g) not in ((), (K,)):
                raise DeclarationError(
                    f"element {e!r} returned `{name}` of shape {np.shape(g)}; expected ({K},), a scalar or None."
                )
        # Non-finite values are not refused here: they reach the residual and Newton stops with
        # its NONFINITE status (an element with state reports a state that never settles so).
        plan.checked = True

    def _evaluate(self, a, omega):
        a = np.asarray(a, dtype=float)
        key = (a.tobytes(), float(omega))
        if self._cache_key == key:
            return self._cache
        omega = key[1]
        nd, nc = self.n_dof, self.n_coef
        b = self.basis
        grid = self._grid if (self._grid is not None and self._grid.omega == omega) else self.grid(omega)
        lin = self._lin_cache
        if lin is None or lin["omega"] != omega:
            lin = self._linear(omega)
        A = a.reshape(nd, nc)
        R = self._linear_residual(A, omega)
        bal = None
        per = [None] * len(self.elements)
        if self._multi:  # several-input elements (see the end of the file)
            R += _multi_residual(self, A, omega, grid, per)
        scaled, neg_scaled = lin["scaled"]
        n_samples = b.n_samples
        # Elements without balance force first, added to R at once: the balance elements need
        # the force of everything else along their direction (forcing − linear − other elements).
        for p in self._plans:
            w = p.w
            rows = np.empty((p.n_rows, nc))
            if p.scalar:
                np.multiply(A[p.d], p.wd, out=rows[0])
            else:
                rows[0] = w[p.support] @ A[p.support]
            a_loc = rows[0]
            # x' coefficients Ω·D·a_loc (D couples the sin/cos pair of each harmonic)
            rows[1, 0] = 0.0
            np.multiply(a_loc[2::2], neg_scaled, out=rows[1, 1::2])
            np.multiply(a_loc[1::2], scaled, out=rows[1, 2::2])
            if p.balance:
                if p.scalar:
                    np.multiply(R[p.d], p.bscale, out=rows[2])
                else:
                    rows[2] = -(w[p.support] @ R[p.support]) / p.wtw
                samples = b._synthesise(rows)
                forces = p.element.evaluate(samples[0], samples[1], grid, balance=samples[2])
            else:
                samples = b._synthesise(rows)
                forces = p.element.evaluate(samples[0], samples[1], grid)
            if not p.checked:
                self._check_forces(p, forces)
            # the force and the partials the Jacobian needs, transformed together (one FFT, or
            # one dense DFT product for small K); an element with state gives its full tangent
            # instead of the diagonals d_x, d_v
            tangent = forces.tangent_x is not None or forces.tangent_v is not None
            if tangent:
                parts = (None, None, forces.d_balance if p.balance else None)
            else:
                parts = (forces.d_x, forces.d_v, forces.d_balance if p.balance else None)
            present = (parts[0] is not None, parts[1] is not None, parts[2] is not None)
            kinds = p.kinds.get(present)
            if kinds is None:
                kinds = p.kinds[present] = tuple(k for k, there in zip(_PARTIALS, present) if there)
            stack = np.empty((1 + len(kinds), n_samples))
            stack[0] = forces.force
            j = 1
            for g in parts:
                if g is not None:
                    stack[j] = g
                    j += 1
            spec = b.half_spectrum(stack)
            bcoef = b.coefficients_from_rfft(spec[0])
            if p.balance:  # added after the loop: the next balance element must not see it
                bal = [] if bal is None else bal
                bal.append((p, bcoef))
            elif p.scalar:
                d = p.d
                R[d] += bcoef if p.wd == 1.0 else p.wd * bcoef
            else:
                R[p.support] += np.outer(w[p.support], bcoef)
            per[p.index] = _Evaluation(a_loc, samples[:2], forces, bcoef, samples[2] if p.balance else None,
                                       spec[1:], kinds, tangent)
        for p, bcoef in bal or ():
            w = p.w
            if p.scalar:
                d = p.d
                R[d] += bcoef if p.wd == 1.0 else p.wd * bcoef
            else:
                R[p.support] += np.outer(w[p.support], bcoef)
        self._cache_key = key
        self._cache = (A, R, per, grid, None)
        return self._cache

    # ------------------------------------------------------------------ protocol
    def residual(self, a, omega):
        """``R(a, Ω)``, flat shape (n_dof·n_coef,)."""
        return self._evaluate(a, omega)[1].ravel()

    def element_coefficients(self, a, omega):
        """Force coefficients ``b_e`` of every element, list of arrays (n_coef,)."""
        return [p.coef for p in self._evaluate(a, omega)[2]]

    def element_samples(self, a, omega):
        """Per element: ``(x, v, ElementForces)`` at the AFT samples."""
        return [(p.samples[0], p.samples[1], p.forces) for p in self._evaluate(a, omega)[2]]

    def _blocks(self, a, omega, change=None):
        """The element blocks of the Jacobian: a list of ``(row_dof, col_dof, (n_coef, n_coef) block)``.

        Blocks with the same DOF pair are summed by the caller.  Non-balance element ``f``:
        ``w_d w_d' (P(∂f/∂x) + P(∂f/∂x')·ΩD)``.  Balance element ``e``: its own block plus, through
        ``∂B/∂a = −(wᵀ⊗I)(J_lin + Σ_f J_f)/wᵀw``, ``P(∂f/∂B)`` times the harmonic factors of the
        linear part (:meth:`_column_factors`) and times the non-balance blocks along ``w``.
        A factor ``i·y_k`` on the columns of harmonic ``k`` is a column scaling of ``P·Π``.

        ``change`` (see :meth:`jacobian_change`): ``{element index: (values (kinds, m), syn)}``,
        the changes of the partials at ``m`` samples; the same terms are then built in factored
        form, each block ``ana @ rows``: the list holds ``(element index, row_dof, col_dof,
        rows (m, n_coef))`` (elements without change are left out).
        """
        A, R, per, grid, _ = self._evaluate(a, omega)
        lin = self._linear(omega)
        u = lin["u"]
        b = self.basis
        psum = b.product_matrix_sum
        nc = self.n_coef
        out = []
        emit = lambda i, j, blk: out.append((i, j, blk))  # noqa: E731
        local = []  # (plan, block) of the non-balance elements, for the balance elements
        for p in self._plans:
            ev = per[p.index]
            tangent = ev.tangent
            if not ev.kinds and not tangent:
                continue
            spectrum = ev.spectrum
            if change is not None:
                # factored mode: the partials' changes at a few samples instead of the spectra
                # (no tangent, coupled or several-input elements here: _change_eligible)
                if p.index not in change:
                    continue
                spectrum, syn = change[p.index]
                psum = functools.partial(b.product_rows_sum, syn)
                tag = p.index
                out_append = out.append
                emit = lambda i, j, blk: out_append((tag, i, j, blk))  # noqa: E731
            w = p.w
            if not p.balance:
                if tangent:  # element with internal state: its full tangent (see the end of the file)
                    Jl = _tangent_block(b, ev.forces, u)
                else:
                    # P(∂f/∂x) + P(∂f/∂x')·Π·diag(u): the kinds are among d_x, d_v, in this order
                    swap = _SWAP[ev.kinds]
                    Jl = psum(spectrum, swap, lin["factors"][swap])
                local.append((p, Jl))
                for i, wi in p.sup_w:
                    for j, wj in p.sup_w:
                        emit(i, j, Jl if (p.scalar and wi == 1.0) else (wi * wj) * Jl)
                continue
            rows = p.rows_of.get(ev.kinds)
            if rows is None:
                rows = p.rows_of[ev.kinds] = tuple(ev.kinds.index(k) if k in ev.kinds else None for k in _PARTIALS)
            ix, iv, ib = rows
            sx = None if ix is None else spectrum[ix]
            sv = None if iv is None else spectrum[iv]
            sb = None if ib is None else spectrum[ib]
            beta = lin[p.index][2]
            re, im = lin[(p.index, "full")]  # the column factors, broadcast over the rows (see _full_factor)
            uf = lin["u_full"]
            Px = _tangent_block(b, ev.forces, u) if tangent else None
            coupled = [(q, Jf) for q, Jf in local if q.w @ w] if local else ()
            Pb = b.product_matrix_from_rfft(sb) if (coupled and sb is not None) else None
            L = spectrum.shape[-1]
            for c, (dof, wd) in enumerate(p.cols_w):
                # the terms of this column DOF's block, their spectra written into one buffer:
                # (row, swapped, column factor)
                gx = sx is not None and wd and not tangent
                if beta is not None:
                    # ΩD-type factors of ∂f/∂x' and of ∂f/∂B merge: one swapped term
                    gb = sb is not None and beta[c]
                    gv = sv is not None and wd
                    n_terms = (sb is not None) + bool(gx) + bool(gb or gv)
                else:
                    n_terms = (sb is not None) * 2 + bool(gx) + bool(sv is not None and wd)
                if n_terms:
                    buf = np.empty((n_terms, L))
                    swaps, factors = [], []
                    k = 0
                    if sb is not None:
                        buf[k] = sb
                        swaps.append(False)
                        factors.append(re[c])
                        k += 1
                    if gx:
                        np.multiply(sx, wd, out=buf[k])
                        swaps.append(False)
                        factors.append(None)
                        k += 1
                    if beta is not None:
                        if gb or gv:
                            g = buf[k]
                            if gb:
                                np.multiply(sb, beta[c], out=g)
                                if gv:  # g + wd·sv, and wd·sv is sv itself for wd = 1
                                    np.add(g, sv if wd == 1.0 else wd * sv, out=g)
                            else:
                                np.multiply(sv, wd, out=g)
                            swaps.append(True)
                            factors.append(uf)
                    else:
                        if sv is not None and wd:
                            np.multiply(sv, wd, out=buf[k])
                            swaps.append(True)
                            factors.append(uf)
                            k += 1
                        if sb is not None:
                            buf[k] = sb
                            swaps.append(True)
                            factors.append(im[c])
                    blk = psum(buf, tuple(swaps), factors)
                else:
                    blk = np.zeros((L, nc) if change is not None else (nc, nc))
                if Px is not None and w[dof]:
                    blk += w[dof] * Px
                if Pb is not None:
                    for q, Jf in coupled:
                        coupling = (q.w @ w) * q.w[dof] / p.wtw
                        if coupling:
                            blk -= coupling * (Pb @ Jf)
                for i, wi in p.sup_w:
                    emit(i, dof, blk if wi == 1.0 else wi * blk)
        if self._multi and change is None:
            out.extend(_multi_blocks(self, per, u))
        return out

    def jacobian(self, a, omega, *, dense=False):
        """``∂R/∂a`` (Eqs. (7)-(8)), shape (n, n).

        Dense ``ndarray``; in sparse mode (see the class) a CSR matrix unless ``dense=True``
        (Hill stability and other eigenvalue codes need the dense matrix).  Once
        :meth:`jacobian_change` has been called, the partials of a dense Jacobian are kept as its
        reference.
        """
        if self.sparse:
            J = self._sparse_jacobian(a, omega)
            return J.toarray() if dense else J
        blocks = self._blocks(a, omega)
        if self._track_changes:
            self._jac_ref = self._partials_now()
        nc = self.n_coef
        if self.n_dof == 1 and blocks:
            # the blocks are fresh arrays: accumulate into the first one (one pass fewer), the
            # linear part by its non-zeros alone when they are known
            J = blocks[0][2]
            nz = self._lin_cache.get("nz")  # _blocks brought the cache to this Ω
            if nz is not None and J.flags.c_contiguous:
                J.ravel()[nz[0]] += nz[1]
            else:
                J += self._dense_linear_jacobian(omega)
            for _, _, blk in blocks[1:]:
                J += blk
            return J
        J = self._dense_linear_jacobian(omega).copy()
        for i, j, blk in blocks:
            J[i * nc:(i + 1) * nc, j * nc:(j + 1) * nc] += blk
        return J

    # --- low-rank Jacobian changes (issue 11, high Nh; lowrank) ---------------------------------
    # The dense Jacobian is J_lin(Ω) plus element blocks that are linear in the sampled partials
    # (d_x, d_v, d_balance) at a given Ω.  A semi-smooth law (exact friction: piecewise-constant
    # partials) changes them only at the samples whose state changed between Newton steps, so
    # J(a) − J(a_ref) = U V of rank (changed samples) × (rows of the element's direction): the
    # same blocks built in factored form (FourierBasis.sample_vectors), no new assembly.
    _jac_ref = None  # (evaluation key, per-element partials) of the last dense Jacobian or change
    #: set by the first jacobian_change call: from then on jacobian() keeps its partials (a copy
    #: of K samples per partial, ~2 µs; a problem that never asks for changes does not pay it)
    _track_changes = False

    def _change_eligible(self):
        """Elements whose Jacobian blocks the factored mode of :meth:`_blocks` builds."""
        ok = self.__dict__.get("_change_ok")
        if ok is None:
            ok = not self.sparse and not self._multi and not any(
                p.balance and any(not q.balance and q.w @ p.w for q in self._plans) for p in self._plans)
            self._change_ok = ok
        return ok

    def _partials_now(self):
        """``(key, partials)`` of the cached evaluation, or None when no change can be formed."""
        if not self._change_eligible():
            return None
        per = self._cache[2]
        parts = []
        for p in self._plans:
            ev = per[p.index]
            if ev.tangent:
                return None
            f = ev.forces
            # copies: an element may hand out a buffer it reuses at the next call
            parts.append(tuple(None if g is None else np.array(g, dtype=float)
                               for g in (f.d_x, f.d_v, f.d_balance if p.balance else None)))
        return self._cache_key, parts

    def jacobian_change(self, a, omega, a_ref, *, max_rank=None):
        """``J(a) − J(a_ref)`` at one ``omega`` as a low-rank product ``U @ V``, or None.

        ``a_ref`` must be the point of the last :meth:`jacobian` or :meth:`jacobian_change`
        call at the same ``omega`` (the partials there are kept from the first call of this
        method on, which therefore returns None); then the change comes from the
        samples where the elements' partials differ (compared sample by sample), in factored
        form (:meth:`FourierBasis.sample_vectors`), without assembling ``J(a)``.  ``a`` becomes
        the reference of the next call.

        Parameters
        ----------
        a, a_ref : ndarray, shape (n,)
        omega : float
        max_rank : int, optional
            Return None rather than a change of more columns.

        Returns
        -------
        (U, V) with U (n, r), V (r, n), or None
            None when ``a_ref`` is not the kept reference, the problem is sparse, an element
            gives a full tangent, has several inputs or is coupled to a balance element, the
            set of partials an element returns changed, or the rank exceeds ``max_rank``.
        """
        omega = float(omega)
        self._track_changes = True
        ref = self._jac_ref
        if ref is None or ref[0] != (np.asarray(a_ref, dtype=float).tobytes(), omega):
            return None
        self._evaluate(a, omega)
        now = self._partials_now()
        if now is None:
            return None
        change = {}
        K = self.basis.n_samples
        rank = 0
        for p, old, new in zip(self._plans, ref[1], now[1]):
            if any((g is None) != (h is None) for g, h in zip(old, new)):
                return None
            pairs = [(np.broadcast_to(g, (K,)), np.broadcast_to(h, (K,))) for g, h in zip(old, new) if g is not None]
            if not pairs:
                continue
            mask = pairs[0][0] != pairs[0][1]
            for g, h in pairs[1:]:
                mask |= g != h
            idx = np.flatnonzero(mask)
            if not idx.size:
                continue
            rank += idx.size * p.support.size
            if max_rank is not None and rank > max_rank:
                return None
            values = np.stack([h[idx] - g[idx] for g, h in pairs])
            ana, syn = self.basis.sample_vectors(idx)
            change[p.index] = (values, syn, ana)
        self._jac_ref = now
        nc, n = self.n_coef, self.n_unknowns
        if not change:
            return np.zeros((n, 0)), np.zeros((0, n))
        blocks = self._blocks(a, omega, change={k: v[:2] for k, v in change.items()})
        groups = {}  # (element, row DOF) -> its column block of U and row block of V
        for e, i, j, rows in blocks:
            Vb = groups.get((e, i))
            if Vb is None:
                Vb = groups[(e, i)] = np.zeros((rows.shape[0], n))
            Vb[:, j * nc:(j + 1) * nc] += rows
        U = np.zeros((n, sum(v.shape[0] for v in groups.values())))
        c = 0
        for (e, i), Vb in groups.items():
            m = Vb.shape[0]
            U[i * nc:(i + 1) * nc, c:c + m] = change[e][2]
            c += m
        return U, np.concatenate(list(groups.values()))
    # --- end of the low-rank Jacobian changes -------------------------------------------------

    def dense_jacobian(self, a, omega):
        """``∂R/∂a`` as a dense ndarray, shape (n, n), whatever the assembly mode."""
        return self.jacobian(a, omega, dense=True)

    def _sparse_jacobian(self, a, omega):
        """CSR assembly: the linear Kronecker part plus the dense element blocks as COO triplets."""
        blocks = self._blocks(a, omega)
        J = self._linear(omega)["J"]
        if not blocks:
            return J.copy()
        nc = self.n_coef
        pattern = tuple((i, j) for i, j, _ in blocks)
        if self._coo_cache is None or self._coo_cache[0] != pattern:
            loc = np.arange(nc)
            rr = np.concatenate([np.repeat(i * nc + loc, nc) for i, _ in pattern])
            cc = np.concatenate([np.tile(j * nc + loc, nc) for _, j in pattern])
            self._coo_cache = (pattern, rr, cc)
        _, rr, cc = self._coo_cache
        vals = np.concatenate([blk.ravel() for _, _, blk in blocks])
        return (J + scipy.sparse.csr_matrix((vals, (rr, cc)), shape=J.shape)).tocsr()

    def domega(self, a, omega):
        """``∂R/∂Ω`` (Eq. (9)), flat shape (n,)."""
        A, R, per, grid, _ = self._evaluate(a, omega)
        b = self.basis
        dR_lin = self._linear_residual_domega(A, omega)
        if self._multi:
            dR_lin = dR_lin + _multi_domega(self, per, omega)
        nonbal = np.zeros_like(dR_lin)
        bal = np.zeros_like(dR_lin)
        for p in self._plans:  # non-balance elements first: balance ones need their sum
            w = p.w
            ev = per[p.index]
            forces = ev.forces
            g = np.zeros(b.n_samples)
            if forces.has_tangent:  # element with internal state: ∂f/∂x' is the full tangent
                if forces.tangent_v is not None:
                    g = g + forces.tangent_v @ b.to_time(b.differentiate(ev.a_loc))
            elif forces.d_v is not None:
                # ∂x'/∂Ω at fixed coefficients is the velocity of unit frequency.
                g = g + forces.d_v * b.to_time(b.differentiate(ev.a_loc))
            if forces.d_omega is not None:
                g = g + forces.d_omega
            if p.balance and forces.d_balance is not None:
                dB = -(w @ (dR_lin + nonbal)) / p.wtw
                g = g + forces.d_balance * b.to_time(dB)
            target = bal if p.balance else nonbal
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
# Kept apart from the hot path above: the only entry points are one test in `_blocks`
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


def _tangent_block(basis, forces, u):
    """``∂b/∂a = T G_x E + T G_v E ΩD`` for full sample tangents ``G`` (K, K), dense or sparse.

    ``E`` synthesises samples from coefficients and ``T`` (one real FFT) analyses them, so the
    block is the exact derivative of the element's force coefficients whatever coupling in time
    its state introduces; for a diagonal ``G`` it reduces to the product matrix ``P(g)``.
    ``u`` is the column factor of ``ΩD`` on sin/cos-swapped columns (``HBProblem._linear``).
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
            swap = np.arange(basis.n_coef)
            swap[1::2] += 1
            swap[2::2] -= 1
            blk = blk[:, swap] * u  # blk·ΩD
        J = blk if J is None else J + blk
    return J


# --------------------------------------------------------------------------------------------
# Elements with several inputs (hbcore.MultiInputElement): W (n_dof, m), forces (m, K).
# Entry points: `_is_multi` (set-up), `_multi_residual` (_evaluate), `_multi_blocks` (_blocks,
# so dense and sparse assembly both get them) and `_multi_domega` (domega).
# --------------------------------------------------------------------------------------------


def _is_multi(element):
    return getattr(element, "n_inputs", None) is not None and hasattr(element, "evaluate_inputs")


def _multi_setup(problem):
    """Indices of the multi-input elements (their direction matrices checked)."""
    idx = [i for i, e in enumerate(problem.elements) if _is_multi(e)]
    for i in idx:
        W = np.asarray(problem.elements[i].directions, dtype=float)
        if W.ndim != 2 or W.shape[0] != problem.n_dof:
            raise DeclarationError(
                f"nonlinearities[{i}].directions must have shape ({problem.n_dof}, m), got {W.shape}."
            )
    if idx and any(e.uses_balance_force for e in problem.elements):
        raise DeclarationError(
            "a system with both a balance-force (DLFT) element and an element with several inputs is not "
            "supported: the balance force would not see the several-input element's Jacobian. Use a "
            "regularised or stateful law for one of them."
        )
    return idx


def _multi_residual(problem, A, omega, grid, per):
    """Σ over multi-input elements of ``W·AFT[f]``, shape (n_dof, n_coef); fills ``per``."""
    b = problem.basis
    out = np.zeros_like(A)
    K = b.n_samples
    for i in problem._multi:
        e = problem.elements[i]
        W = np.asarray(e.directions, dtype=float)
        a_loc = W.T @ A
        X = b.to_time(a_loc)
        V = omega * b.to_time(b.differentiate(a_loc))
        forces = e.evaluate_inputs(X, V, grid)
        f = np.asarray(forces.force, dtype=float)
        if f.shape != X.shape:
            raise DeclarationError(f"element {e!r} returned a force of shape {f.shape}; expected {X.shape}.")
        for name in ("d_x", "d_v"):
            g = getattr(forces, name)
            if g is not None and np.shape(g) != (W.shape[1], W.shape[1], K):
                raise DeclarationError(
                    f"element {e!r} returned `{name}` of shape {np.shape(g)}; expected {(W.shape[1], W.shape[1], K)}."
                )
        bcoef = b.to_frequency(f)
        out += W @ bcoef
        per[i] = _Evaluation(a_loc, (X, V), forces, bcoef, None, None, ())
    return out


def _swap_times_u(blk, u):
    """``blk·ΩD`` for blocks (..., n_coef, n_coef): sin/cos-swapped columns times ``u``."""
    swap = np.arange(blk.shape[-1])
    swap[1::2] += 1
    swap[2::2] -= 1
    return blk[..., swap] * u


def _multi_local_jacobian(basis, forces, m, u):
    """``∂b_i/∂a_j`` of one element, shape (m, m, n_coef, n_coef)."""
    nc = basis.n_coef
    K = basis.n_samples
    J = np.zeros((m, m, nc, nc))
    if forces.has_tangent:
        E = _synthesis_matrix(basis)
        Eb = np.kron(np.eye(m), E)  # (m·K, m·nc)
        for G, velocity in ((forces.tangent_x, False), (forces.tangent_v, True)):
            if G is None:
                continue
            if np.shape(G) != (m * K, m * K):
                raise FloatingPointError(f"an element tangent has shape {np.shape(G)}; expected ({m * K}, {m * K}).")
            GE = np.asarray(G @ Eb).reshape(m, K, m, nc)                    # [i, k, j, c]
            blk = basis.to_frequency(GE.transpose(0, 2, 3, 1))              # [i, j, c, a]
            blk = blk.transpose(0, 1, 3, 2)                                 # [i, j, a, c]
            J += _swap_times_u(blk, u) if velocity else blk
        return J
    if forces.d_x is not None:
        J += basis.product_matrix(np.asarray(forces.d_x, dtype=float))
    if forces.d_v is not None:
        J += _swap_times_u(basis.product_matrix(np.asarray(forces.d_v, dtype=float)), u)
    return J


def _multi_blocks(problem, per, u):
    """``(row_dof, col_dof, block)`` of ``(W ⊗ I) ∂b/∂a (Wᵀ ⊗ I)`` for every multi-input element."""
    out = []
    for i in problem._multi:
        W = np.asarray(problem.elements[i].directions, dtype=float)
        Jl = _multi_local_jacobian(problem.basis, per[i].forces, W.shape[1], u)
        sup = np.nonzero(np.any(W != 0, axis=1))[0]
        blocks = np.einsum("di,ijab,ej->deab", W[sup], Jl, W[sup])
        for r, d in enumerate(sup):
            for c, e in enumerate(sup):
                out.append((int(d), int(e), blocks[r, c]))
    return out


def _multi_domega(problem, per, omega):
    """``∂R/∂Ω`` of the multi-input elements at fixed coefficients, shape (n_dof, n_coef)."""
    b = problem.basis
    out = np.zeros((problem.n_dof, problem.n_coef))
    for i in problem._multi:
        W = np.asarray(problem.elements[i].directions, dtype=float)
        ev = per[i]
        X = ev.samples[0]
        forces = ev.forces
        unit = b.to_time(b.differentiate(ev.a_loc))  # ∂x'/∂Ω at fixed coefficients
        g = np.zeros_like(X)
        if forces.has_tangent:
            if forces.tangent_v is not None:
                g = g + np.asarray(forces.tangent_v @ unit.ravel()).reshape(X.shape)
        elif forces.d_v is not None:
            g = g + np.einsum("ijk,jk->ik", forces.d_v, unit)
        if forces.d_omega is not None:
            g = g + forces.d_omega
        out += W @ b.to_frequency(g)
    return out


def multi_velocity_blocks(problem, a, omega):
    """``Σ (W ⊗ I) P(∂f/∂x') (Wᵀ ⊗ I)`` of the multi-input elements (Hill's ``J₁`` term), (n, n) or None."""
    per = problem._evaluate(a, omega)[2]
    total = None
    for i in problem._multi:
        forces = per[i].forces
        if forces.d_v is None:
            continue
        W = np.asarray(problem.elements[i].directions, dtype=float)
        Pv = problem.basis.product_matrix(np.asarray(forces.d_v, dtype=float))
        blk = np.einsum("di,ijab,ej->daeb", W, Pv, W).reshape(problem.n_unknowns, problem.n_unknowns)
        total = blk if total is None else total + blk
    return total
