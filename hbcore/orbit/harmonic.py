"""Layer: orbit.  The harmonic-balance residual and its analytic Jacobian.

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
import math
import warnings

import numpy as np
import scipy.fft
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from ..elements import ElementForces, SampleGrid
from ..errors import AliasingWarning, ArgumentTypeError, DeclarationError
from ..fourier import FourierBasis
from ..system import System
from .problem import OrbitProblem
from .assembly import direction, kind_of, needs_balance
from .harmonic_linear import (FULL_FACTOR_MAX_COEF, FULL_FACTOR_MAX_ENTRIES, LINEAR_CSR_MIN_UNKNOWNS,  # noqa: F401
                              SWAP as _SWAP, LinearPart, full_factor, kron_nonzeros)
from .harmonic_build import Construction, basis_operators
from .harmonic_fast import ScalarKernel
from .harmonic_lowrank import LowRankChanges
from .harmonic_terms import (ElementPlan, Evaluation, multi_blocks, multi_domega, multi_residual,  # noqa: F401
                             multi_setup, multi_velocity_blocks, tangent_block)

__all__ = ["HBProblem"]

# old spellings (code written against hbcore.residual): the names that moved to the part modules
_kron_nonzeros, _full_factor, _Evaluation, _Plan = kron_nonzeros, full_factor, Evaluation, ElementPlan

logger = logging.getLogger(__name__)

_SUM = np.add.reduce

def _pair_swap(nc):
    """Indices swapping the sine and cosine of each harmonic pair: the residual's velocity
    coefficients are ``a[swap]·lin["vel"]``."""
    swap = np.arange(nc)
    swap[1::2], swap[2::2] = swap[2::2].copy(), swap[1::2].copy()
    return swap


#: The partials the Jacobian uses, in the order they are stacked for the FFT.
_PARTIALS = ("d_x", "d_v", "d_balance")


class HBProblem(Construction, LinearPart, LowRankChanges, OrbitProblem):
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
        tpl = self._template
        # built on a problem of the same elements (the same objects) on the same basis: what
        # depends on the elements and the basis alone is that problem's (for_system)
        same = (tpl is not None and tpl._given_basis == basis and tpl.n_dof == system.n_dof
                and len(tpl.elements) == len(system.nonlinearities)
                and all(a is b for a, b in zip(tpl.elements, system.nonlinearities)))
        if not same:
            for i, e in enumerate(system.nonlinearities):
                kappa = int(getattr(e, "kappa", 1))
                if nu % kappa:
                    raise DeclarationError(
                        f"`subharmonic` = {nu} must be a multiple of the load index kappa = {kappa} of "
                        f"nonlinearities[{i}] ({e!r}): the response period must contain whole load periods."
                    )
        # the forcing's columns (checked against the basis); the template's for the same keys
        keys = tuple((kind, tuple(system.forcing[kind])) for kind in ("sin", "cos"))
        if tpl is not None and tpl._given_basis == basis and tpl._forcing_keys == keys:
            slots = tpl._forcing_slots
        else:
            slots = self._forcing_columns(system, basis)
        self._forcing_keys, self._forcing_slots = keys, slots
        self._given_basis = basis  # before any enlargement: what for_system builds on
        if same:
            required = tpl._required
        else:
            required = [e.required_samples(basis) for e in system.nonlinearities]
            required = max((r for r in required if r is not None), default=0)
        self._required = required
        if required > basis.n_samples:
            if basis.auto_samples:
                k = int(2 ** int(np.ceil(np.log2(required))))
                logger.info("enlarging n_samples from %d to %d for exact AFT", basis.n_samples, k)
                basis = tpl.basis if same else FourierBasis(basis.n_harmonics, basis.subharmonic, k, auto_samples=True)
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
        if not same:
            self._check_sample_memory()
        nc = self.n_coef
        if sparse is not None and not isinstance(sparse, (bool, np.bool_)):
            raise ArgumentTypeError(f"`sparse` must be True, False or None, got {sparse!r}.")
        self._vel_swap = _pair_swap(nc)
        if tpl is not None and tpl.basis == basis:
            self._D = tpl._D  # the basis alone defines these (never modified)
            self._phases_nu = tpl._phases_nu
        else:
            self._D, self._phases_nu = basis_operators(basis)
        self._orders = basis.orders
        if same:
            W = tpl._W
        else:
            W = []
            for e in self.elements:
                if kind_of(e).multi:  # several inputs: their support, for the sparsity estimate only
                    W.append(np.any(np.asarray(e.directions, dtype=float) != 0, axis=1).astype(float))
                    continue
                W.append(direction(e))
        self._requested_sparse = sparse
        self.sparse = False if sparse is None else bool(sparse)
        if sparse is None:
            self.sparse = self._choose_sparse(system, W)
        self._setup_linear(system)
        P = np.zeros((system.n_dof, nc))
        P[:, 0] = system.forcing["const"]
        for kind, order, col in slots:
            P[:, col] += system.forcing[kind][order]
        self.forcing = P
        self._forcing_flat = P.ravel()
        self.residual_scale = float(np.max(np.abs(P))) or 1.0
        self._same_elements = same
        self._set_directions(W)
        self._cache_key = self._cache = None
        self._kcm = {}
        self._grid = None
        self._lin_cache = None
        self._coo_cache = None
        self._fast = ScalarKernel.build(self) if type(self) is HBProblem else None  # (subclasses: their own way)

    # ------------------------------------------------------------------ set-up
    def _set_directions(self, W):
        tpl = self._template
        if self.__dict__.get("_same_elements") and not any(p.balance for p in tpl._plans):
            # the same elements: the same plans (a balance element's columns follow the matrices)
            for name in ("_W", "_wtw", "_support", "multi_inputs", "_order", "_plans", "_n_local"):
                setattr(self, name, getattr(tpl, name))
            return
        self._W = list(W)
        self._wtw = [float(w @ w) for w in self._W]
        self._support = [np.nonzero(w)[0] for w in self._W]
        self.multi_inputs = multi_setup(self)  # elements with several inputs: their own section below
        self._order = sorted((i for i in range(len(self.elements)) if i not in self.multi_inputs),
                             key=lambda i: needs_balance(self.elements[i]))
        bal = [i for i in self._order if needs_balance(self.elements[i])]
        for x, i in enumerate(bal):
            for j in bal[x + 1:]:
                if abs(self._W[i] @ self._W[j]) > 1e-14 * np.sqrt(self._wtw[i] * self._wtw[j]):
                    raise DeclarationError(
                        f"nonlinearities[{i}] and nonlinearities[{j}] both use the balance force and have "
                        "non-orthogonal directions; the balance force of one would ignore the other. "
                        "Use orthogonal directions or a regularised law for one of them."
                    )
        self._plans = [ElementPlan(i, self.elements[i], self._W[i]) for i in self._order]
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

    def with_elements(self, elements):
        """A problem on the same basis with other element laws (for homotopies).

        Built on this problem's structure (:meth:`for_system`: the same matrices, forcing and
        basis, so the linear set-up is this one's), bit for bit the problem
        ``type(self)(system, self.basis, ...)`` builds from scratch.
        """
        return self.for_system(self.system.replace(nonlinearities=tuple(elements)), self.basis)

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

    _fast = None  # the problem's ScalarKernel (the common case, chosen once), or None: the general path

    def _cached(self, a, key):
        """The evaluation cache at ``key``: the last evaluation's, or the kernel's (its records on demand)."""
        if self._cache_key != key:
            self._fast.run(a, key)
        if self._cache is None:
            self._cache = self._fast.records()
        return self._cache

    def _evaluate(self, a, omega):
        a = np.asarray(a, dtype=float)
        key = (a.tobytes(), float(omega))
        if self._cache_key == key or self._fast is not None:
            return self._cached(a, key)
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
        if self.multi_inputs:  # several-input elements (see the end of the file)
            R += multi_residual(self, A, omega, grid, per)
        vel, swap = lin["vel"], self._vel_swap
        n_samples = b.n_samples
        # Elements without balance force first, added to R at once: the balance elements need
        # the force of everything else along their direction (forcing − linear − other elements).
        for p in self._plans:
            w = p.w
            unchecked = None
            rows = np.empty((p.n_rows, nc))
            if p.scalar:
                np.multiply(A[p.d], p.wd, out=rows[0])
            else:
                rows[0] = w[p.support] @ A[p.support]
            a_loc = rows[0]
            # x' coefficients Ω·D·a_loc (D couples the sin/cos pair of each harmonic): the sin/cos
            # swap of a_loc times ±Ωn/ν, in one gather and one product
            np.multiply(a_loc.take(swap), vel, out=rows[1])
            rows[1, 0] = 0.0
            if p.balance:
                if p.scalar:
                    np.multiply(R[p.d], p.bscale, out=rows[2])
                else:
                    rows[2] = -(w[p.support] @ R[p.support]) / p.wtw
                samples = b.synthesise(rows)
                forces = p.evaluate(samples[0], samples[1], grid, balance=samples[2])
            else:
                samples = b.synthesise(rows)
                unchecked = p.unchecked if grid.key is not None else None
                if unchecked is not None:
                    forces = unchecked(samples[0], samples[1], grid)
                else:
                    forces = p.evaluate(samples[0], samples[1], grid)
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
            if unchecked is not None and not (math.isfinite(_SUM(spec.ravel())) and (
                    forces.d_omega is None or math.isfinite(_SUM(forces.d_omega)))):
                # the law's own check (its warning, once) on the values just transformed; a
                # finite overflow of the sum alone is confirmed finite there
                p.evaluate(samples[0], samples[1], grid)
            bcoef = b.coefficients_from_rfft(spec[0])
            if p.balance:  # added after the loop: the next balance element must not see it
                bal = [] if bal is None else bal
                bal.append((p, bcoef))
            elif p.scalar:
                d = p.d
                R[d] += bcoef if p.wd == 1.0 else p.wd * bcoef
            else:
                R[p.support] += np.outer(w[p.support], bcoef)
            per[p.index] = Evaluation(a_loc, samples[:2], forces, bcoef, samples[2] if p.balance else None,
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
        if self._fast is not None:
            return self._fast.residual(a, omega)
        return self._evaluate(a, omega)[1].ravel()

    def element_coefficients(self, a, omega):
        """Force coefficients ``b_e`` of every element, list of arrays (n_coef,)."""
        return [p.coef for p in self._evaluate(a, omega)[2]]

    def evaluations(self, a, omega):
        """The per-element :class:`~hbcore.orbit.harmonic_terms.Evaluation` records at ``(a, Ω)`` (cached)."""
        return self._evaluate(a, omega)[2]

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
                    Jl = tangent_block(b, ev.forces, u)
                else:
                    # P(∂f/∂x) + P(∂f/∂x')·Π·diag(u): the kinds are among d_x, d_v, in this order
                    swap = _SWAP[ev.kinds]
                    Jl = psum(spectrum, swap, lin["factors"][swap])
                local.append((p, Jl))
                for i, wi in p.sup_w:
                    for j, wj in p.sup_w:
                        emit(i, j, Jl if (p.scalar and wi == 1.0) else (wi * wj) * Jl)
                continue
            self._balance_blocks(p, ev, spectrum, tangent, lin, local, psum, emit, change)
        if self.multi_inputs and change is None:
            out.extend(multi_blocks(self, per, u))
        return out

    def _balance_blocks(self, p, ev, spectrum, tangent, lin, local, psum, emit, change):
        """The blocks of balance element ``p`` (see :meth:`_blocks`), one per column DOF, to ``emit``.

        ``local`` holds the ``(plan, block)`` of the non-balance elements (the balance force sees
        them along ``w``); ``psum`` and ``emit`` are those of :meth:`_blocks`' mode.
        """
        b = self.basis
        nc = self.n_coef
        u = lin["u"]
        w = p.w
        rows = p.rows_of.get(ev.kinds)
        if rows is None:
            rows = p.rows_of[ev.kinds] = tuple(ev.kinds.index(k) if k in ev.kinds else None for k in _PARTIALS)
        ix, iv, ib = rows
        sx = None if ix is None else spectrum[ix]
        sv = None if iv is None else spectrum[iv]
        sb = None if ib is None else spectrum[ib]
        beta = lin[p.index][2]
        re, im = lin[(p.index, "full")]  # the column factors, broadcast over the rows (see full_factor)
        uf = lin["u_full"]
        Px = tangent_block(b, ev.forces, u) if tangent else None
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

    def jacobian(self, a, omega, *, dense=False):
        """``∂R/∂a`` (Eqs. (7)-(8)), shape (n, n).

        Dense ``ndarray``; in sparse mode (see the class) a CSR matrix unless ``dense=True``
        (Hill stability and other eigenvalue codes need the dense matrix).  Once
        :meth:`jacobian_change` has been called, the partials of a dense Jacobian are kept as its
        reference.
        """
        if self._fast is not None and not self._track_changes:
            return self._fast.jacobian(a, omega)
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
        if self._fast is not None:
            return self._fast.domega(a, omega)
        A, R, per, grid, _ = self._evaluate(a, omega)
        b = self.basis
        dR_lin = self._linear_residual_domega(A, omega)
        if self.multi_inputs:
            dR_lin = dR_lin + multi_domega(self, per, omega)
        nonbal = np.zeros_like(dR_lin)
        bal = None
        one = self.n_dof == 1
        for p in self._plans:  # non-balance elements first: balance ones need their sum
            w = p.w
            ev = per[p.index]
            forces = ev.forces
            g = np.zeros(b.n_samples)
            if forces.has_tangent:  # element with internal state: ∂f/∂x' is the full tangent
                if forces.tangent_v is not None:
                    g = g + forces.tangent_v @ b.synthesise(b.differentiate(ev.a_loc))
            elif forces.d_v is not None:
                # ∂x'/∂Ω at fixed coefficients is the velocity of unit frequency.
                g = g + forces.d_v * b.synthesise(b.differentiate(ev.a_loc))
            if forces.d_omega is not None:
                g = g + forces.d_omega
            if p.balance and forces.d_balance is not None:
                dB = -(w @ (dR_lin + nonbal)) / p.wtw
                g = g + forces.d_balance * b.to_time(dB)
            if p.balance and bal is None:
                bal = np.zeros_like(dR_lin)
            target = bal if p.balance else nonbal
            coef = b.coefficients_from_rfft(b.half_spectrum(g))
            if one:  # np.outer(w, coef) of one row: w₀·coef
                target[0] += w[0] * coef
            else:
                target += np.outer(w, coef)
        total = dR_lin + nonbal
        if bal is not None:
            total += bal
        return total.ravel()

    # ------------------------------------------------------------------ OrbitProblem
    def dlam(self, a, omega):
        """``∂R/∂Ω``, the derivative in the problem's parameter (:meth:`domega`)."""
        return self.domega(a, omega)

    def frequencies(self, a, omega):
        """``(Ω/ν,)``: the base frequency of the orbit (period ``2πν/Ω``)."""
        return (float(omega) / self.basis.subharmonic,)

    def coefficients(self, a, omega):
        """Fourier coefficients of every DOF of the system, shape (system.n_dof, n_coef)."""
        return self.unpack(a)

    def states(self, a, omega, tau):
        """``(q, q')``, each (system.n_dof, m), at the times ``tau`` (m,) from the Fourier series."""
        A = self.coefficients(a, omega)
        b = self.basis
        phase = float(omega) * np.asarray(tau, dtype=float) / b.subharmonic
        return b.evaluate(A, phase), float(omega) * b.evaluate(b.differentiate(A), phase)

    def __repr__(self):
        mode = ", sparse" if self.sparse else ""
        return f"<{type(self).__name__}: {self.system!r} on {self.basis!r}, {self.n_unknowns} unknowns{mode}>"


# for_system shares structure between HBProblems (a subclass such as CondensedProblem builds its own)
HBProblem._structure_type = HBProblem
