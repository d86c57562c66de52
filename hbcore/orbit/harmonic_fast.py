"""Layer: orbit.  The evaluation kernel of the common case of :class:`~hbcore.orbit.harmonic.HBProblem`.

Most problems are a dense system whose elements are symbolic laws (:class:`~hbcore.Nonlinearity`)
acting on one DOF each: no balance force, no several inputs, no internal state.  For them the
residual, the Jacobian and ``∂R/∂Ω`` are a few numpy calls each, and at small ``Nh`` (21
unknowns) the Python around the calls (the general assembly's per-element dispatch, the
:class:`~hbcore.ElementForces` and :class:`~hbcore.orbit.harmonic_terms.Evaluation` records, the
all-zero ``∂R/∂Ω`` terms) cost more than the arithmetic.  :class:`ScalarKernel` is chosen once,
at construction (:meth:`ScalarKernel.build`), and evaluates those problems with the same numpy
operations in the same order as the general path (the same values bit for bit, up to the sign of
a zero: tested); the records are built only when something asks for them (``evaluations``,
``element_samples``, low-rank changes, Hill stability).  Everything it does not cover stays
with the general path.
"""

import math

import numpy as np

from .._fft import bare_pocketfft
from ..elements import ElementForces, Nonlinearity
from .harmonic_linear import LINEAR_CSR_MIN_UNKNOWNS, SWAP, full_factor
from .harmonic_terms import Evaluation

__all__ = ["ScalarKernel"]

_SUM = np.add.reduce
_RFFT = bare_pocketfft()[0]  # FourierBasis.half_spectrum's kernel, without its argument checks
_FLOAT = np.dtype(float)
_PARTIALS = ("d_x", "d_v", "d_balance")


def _plain_law(plan):
    """Whether ``plan``'s element is a symbolic law evaluated as :class:`Nonlinearity` does it."""
    e = plan.element
    t = type(e)
    return (plan.unchecked is not None and not plan.balance and plan.scalar
            and t.evaluate_unchecked is Nonlinearity.evaluate_unchecked)


class ScalarKernel:
    """Residual, Jacobian and ``∂R/∂Ω`` of a dense problem of one-DOF symbolic laws (module docstring).

    Holds the state of the last evaluation (the problem's cache key marks it): per element its
    ``(x, x')`` coefficient rows, samples, law outputs, half-spectra (force first) and force
    coefficients.
    """

    __slots__ = ("problem", "basis", "plans", "n_dof", "n_coef", "n_samples", "one", "state", "R", "grid",
                 "lin", "kron", "swap", "xv_idx", "dvec", "dvec_swapped", "analysis", "synthesis", "ones",
                 "neg_ou", "full_ou")

    @classmethod
    def build(cls, problem):
        """The kernel of ``problem``, or ``None`` when the general path must evaluate it."""
        if problem.sparse or problem.multi_inputs or not all(_plain_law(p) for p in problem._plans):
            return None
        return cls(problem)

    def __init__(self, problem):
        self.problem = problem
        b = self.basis = problem.basis
        self.plans = tuple(problem._plans)
        self.n_dof, self.n_coef, self.n_samples = problem.n_dof, problem.n_coef, b.n_samples
        nc = self.n_coef
        self.swap = problem._vel_swap
        # one gather gives both coefficient rows of an element: a_loc and its sin/cos swap
        self.xv_idx = np.concatenate([np.arange(nc), self.swap])
        # D·a = a[swap]·dvec, the products of FourierBasis.differentiate (−o on sines, o on cosines)
        dvec = np.zeros(nc)
        dvec[1::2] = -b.orders
        dvec[2::2] = b.orders
        self.dvec = dvec
        self.dvec_swapped = dvec[self.swap]
        self.one = self.n_dof == 1
        self.state = None
        self.synthesis = b.dense_synthesis  # (n_coef, K), or None: an inverse FFT
        # coefficients_from_rfft as one product (FourierBasis.analysis_matrix) where the synthesis
        # is one (small K): its O(K·H) products outgrow the gather-and-scale beyond (Nh 200, K 1024:
        # 0.4 M against 401)
        self.analysis = None if self.synthesis is None else b.analysis_matrix()
        self.lin = None
        # u = Ω·ou, the column factor of ΩD on swapped columns (HBProblem._linear: +Ωn/ν on the
        # sines, −Ωn/ν on the cosines); −ou with 0 on the mean gives the x' row factors
        ou = np.zeros(nc)
        ou[1::2] = b.orders
        ou[2::2] = -b.orders
        self.neg_ou = -ou
        self.neg_ou[0] = 0.0
        self.ones = np.ones(nc)
        self.full_ou = full_factor(ou)
        # the dense Kronecker factors (built at the first evaluation; None: the problem's _linear)
        self.kron = () if problem.n_unknowns < LINEAR_CSR_MIN_UNKNOWNS and problem._lin_nz is not None else None

    # ------------------------------------------------------------------ evaluation
    def _lin(self, omega):
        """``(J for the mat-vec, dense J, x' row factors xv)`` at ``omega``, kept for the last Ω.

        Below ``LINEAR_CSR_MIN_UNKNOWNS`` the dense linear Jacobian is ``K + Ω·C + Ω²·M`` of the
        dense Kronecker factors, the operations of ``HBProblem._linear_values`` on every entry
        (exact zeros off its non-zeros); larger problems take the problem's own ``_linear``
        (its CSR mat-vec).
        """
        lin = self.lin
        if lin is not None and lin[0] == omega:
            return lin
        if self.kron is not None:
            if not self.kron:
                pb = self.problem
                n = pb.n_unknowns
                self.kron = tuple(np.zeros((n, n)) for _ in range(3))
                for dense, vals in zip(self.kron, pb._lin_vals):
                    dense.ravel()[pb._lin_nz] = vals
            Jk, Jc, Jm = self.kron
            J = Jc * omega
            J += Jk
            J += Jm * omega**2
            Jmv = J
        else:
            full = self.problem._linear(omega)
            J, Jmv = full["J"], full.get("Jr", full["J"])
        # the factors of the (x, x') rows: 1 on a_loc, the velocity factors −u on its swap (the
        # mean's 0: HBProblem._evaluate sets that coefficient to zero)
        xv = np.concatenate((self.ones, omega * self.neg_ou))
        lin = self.lin = (omega, Jmv, J, xv, None)
        return lin

    def _factors(self, omega):
        """The column factors of the Jacobian's terms (``HBProblem._linear``'s ``"factors"``) at ``omega``."""
        lin = self._lin(omega)
        factors = lin[4]
        if factors is None:
            uf = self.full_ou * omega  # full_factor(u), u = Ω·ou
            factors = {(False,): (None,), (True,): (uf,), (False, True): (None, uf)}
            self.lin = lin[:4] + (factors,)
        return factors

    def run(self, a, key):
        """Evaluate at ``a`` (float ndarray (n,)) and ``key = (a.tobytes(), Ω)``; sets the problem's cache key."""
        pb = self.problem
        omega = key[1]
        grid = pb._grid
        if grid is None or grid.omega != omega:
            grid = pb.grid(omega)
        lin = self._lin(omega)
        nc = self.n_coef
        one = self.one
        R = lin[1].dot(a)  # (ndarray.dot: np.dot and @ cost 2-4x its dispatch here)
        R -= pb._forcing_flat
        Rd = None if one else R.reshape(self.n_dof, nc)
        A = None if one else a.reshape(self.n_dof, nc)
        b = self.basis
        xv = lin[3]
        vel = xv[nc:]
        E = self.synthesis
        dense = E is not None
        idx = self.xv_idx
        K = self.n_samples
        ana = self.analysis
        state = []
        prev = None
        for p in self.plans:
            d, wd = p.d, p.wd
            if prev is not None and prev[0] == d and prev[1] == wd:
                rows, samples = prev[2], prev[3]  # the same DOF and weight: the same samples
            else:
                rows = (a if one else A[d]).take(idx)
                if wd == 1.0:
                    rows *= xv
                else:  # (a·w)·vel, in HBProblem._evaluate's order
                    rows *= wd
                    rows[nc:] *= vel
                rows = rows.reshape(2, nc)
                samples = rows.dot(E) if dense else b.synthesise(rows)
                prev = (d, wd, rows, samples)
            forces = p.unchecked(samples[0], samples[1], grid)
            if not p.checked:
                pb._check_forces(p, forces)
            f, fx, fv, fo = forces.force, forces.d_x, forces.d_v, forces.d_omega
            present = (fx is not None, fv is not None, False)
            kinds = p.kinds.get(present)
            if kinds is None:
                kinds = p.kinds[present] = tuple(k for k, there in zip(_PARTIALS, present) if there)
            parts = [f]
            if fx is not None:
                parts.append(fx)
            if fv is not None:
                parts.append(fv)
            n_rows = len(parts)
            try:
                stack = np.concatenate(parts)
                ok = stack.size == n_rows * K and stack.dtype == _FLOAT
            except ValueError:  # a scalar partial: broadcast into its row as _evaluate does
                ok = False
            if ok:
                stack = stack.reshape(n_rows, K)
            else:
                stack = np.empty((n_rows, K))
                for j, g in enumerate(parts):
                    stack[j] = g
            spec = _RFFT(stack).view(float)
            flat = spec.ravel()
            if not (math.isfinite(flat.dot(flat)) and (fo is None or math.isfinite(_SUM(fo)))):
                # the law's own check (its warning, once) on the values just transformed (a sum
                # of squares beyond 1e308 is confirmed finite there)
                p.evaluate(samples[0], samples[1], grid)
            # the force's coefficients: FourierBasis.coefficients_from_rfft as one product with
            # its gather-and-scale matrix (one non-zero a column: the same products)
            bcoef = spec[0].dot(ana) if ana is not None else b.coefficients_from_rfft(spec[0])
            if one:
                R += bcoef if wd == 1.0 else wd * bcoef
            else:
                Rd[d] += bcoef if wd == 1.0 else wd * bcoef
            state.append((p, rows, samples, forces, spec, kinds, bcoef))
        self.state, self.R, self.grid = state, R, grid
        pb._cache_key = key
        pb._cache = None  # the records, on demand (records())

    def records(self):
        """The problem's evaluation cache ``(A, R, per, grid, None)`` of the last :meth:`run`."""
        pb = self.problem
        per = [None] * len(pb.elements)
        for p, rows, samples, forces, spec, kinds, bcoef in self.state:
            per[p.index] = Evaluation(rows[0], samples, forces, bcoef, None, spec[1:], kinds, False)
        key = pb._cache_key
        A = np.frombuffer(key[0], dtype=float).reshape(self.n_dof, self.n_coef)  # (read-only, as cached)
        return (A, self.R.reshape(self.n_dof, self.n_coef), per, self.grid, None)

    def _at(self, a, omega):
        """Evaluate unless ``(a, Ω)`` is the cached point."""
        pb = self.problem
        if type(a) is not np.ndarray or a.dtype != _FLOAT:
            a = np.asarray(a, dtype=float)
        key = (a.tobytes(), float(omega))
        if pb._cache_key != key:
            self.run(a, key)
        return key[1]

    # ------------------------------------------------------------------ protocol
    def residual(self, a, omega):
        self._at(a, omega)
        return self.R  # (flat; shared with the cache, as HBProblem's view of it is)

    def _blocks(self, omega):
        """``(DOF, block)`` of every element with partials: ``w_d²·(P(∂f/∂x) + P(∂f/∂x')·ΩD)``, fresh arrays."""
        factors = self._factors(omega)
        psum = self.basis.product_matrix_sum
        for p, rows, samples, forces, spec, kinds, bcoef in self.state:
            if kinds:
                swap = SWAP[kinds]
                Jl = psum(spec[1:], swap, factors[swap])
                yield p.d, (Jl if p.wd == 1.0 else (p.wd * p.wd) * Jl)

    def jacobian(self, a, omega):
        omega = self._at(a, omega)
        blocks = self._blocks(omega)
        Jlin = self.lin[2]
        if self.one:
            J = None
            for _, blk in blocks:
                if J is None:
                    # the first block is fresh: the linear part is added into it (the other
                    # entries of the dense linear Jacobian are zeros)
                    J = blk
                    J += Jlin
                else:
                    J += blk
            return Jlin.copy() if J is None else J
        J = Jlin.copy()
        nc = self.n_coef
        for d, blk in blocks:
            J[d * nc:(d + 1) * nc, d * nc:(d + 1) * nc] += blk
        return J

    def domega(self, a, omega):
        omega = self._at(a, omega)
        pb = self.problem
        b = self.basis
        # the unknowns of the cached point (the caller's array may have changed since)
        a = np.frombuffer(pb._cache_key[0], dtype=float)
        nc = self.n_coef
        if self.one and pb._cm_scalar is not None:
            # HBProblem._linear_residual_domega's one-DOF form: c·Da + 2Ω·m·D²a
            c, m = pb._cm_scalar
            dvec = self.dvec
            dA = a.take(self.swap)
            dA *= dvec
            d2 = a * self.dvec_swapped  # (Da)[swap] = a·dvec[swap]: the same products, no second gather
            d2 *= dvec
            if m != 1.0:  # (a product by 1.0 is exact: skipped)
                d2 *= m
            d2 *= 2.0 * omega
            if c != 1.0:
                dA *= c
            dA += d2
            dR = dA
        else:
            dR = pb._linear_residual_domega(a.reshape(self.n_dof, nc), omega).ravel()
        nonbal = None
        E = self.synthesis
        for p, rows, samples, forces, spec, kinds, bcoef in self.state:
            fv, fo = forces.d_v, forces.d_omega
            if fv is None and fo is None:
                continue  # its ∂b/∂Ω is the transform of zeros: exact zeros
            g = None
            if fv is not None:
                # ∂x'/∂Ω at fixed coefficients: the velocity of unit frequency
                da = rows[0].take(self.swap)
                da *= self.dvec
                g = fv * (da.dot(E) if E is not None else b.synthesise(da))
            if fo is not None:
                g = fo if g is None else g + fo
            spectrum = b.half_spectrum(np.asarray(g, dtype=float))
            ana = self.analysis
            coef = spectrum.dot(ana) if ana is not None else b.coefficients_from_rfft(spectrum)
            if p.wd != 1.0 or not self.one:
                coef = p.wd * coef  # (HBProblem.domega multiplies by the weight; by 1.0 it is exact)
            if nonbal is None:
                nonbal = coef if self.one else np.zeros_like(dR)
                if self.one:
                    continue
            if self.one:
                nonbal += coef
            else:
                nonbal[p.d * nc:(p.d + 1) * nc] += coef
        return dR if nonbal is None else dR + nonbal
