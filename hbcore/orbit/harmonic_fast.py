"""Layer: orbit.  The evaluation kernel of the common case of :class:`~hbcore.orbit.harmonic.HBProblem`.

Most problems are a dense system whose elements are symbolic laws (:class:`~hbcore.Nonlinearity`)
acting on one DOF each: no balance force, no several inputs, no internal state.  For them the
residual, the Jacobian and ``∂R/∂Ω`` are a few numpy calls each, and at small ``Nh`` (21
unknowns) the Python around the calls (the general assembly's per-element dispatch, the
:class:`~hbcore.ElementForces` and :class:`~hbcore.orbit.harmonic_terms.Evaluation` records, the
all-zero ``∂R/∂Ω`` terms) cost more than the arithmetic.  :class:`ScalarKernel` is chosen once,
at construction (:meth:`ScalarKernel.build`); the records are built only when something asks
for them (``evaluations``, ``element_samples``, low-rank changes, Hill stability).  On an FFT
basis it does the general path's numpy operations in the same order (the same values bit for
bit, up to the sign of a zero: tested); on a dense-DFT basis (``K <= 128``) with a dense linear
Jacobian, :class:`DenseKernel` takes the same sums by fewer, larger products (equal to rounding:
tested).  Everything else stays with the general path.
"""

import math

import numpy as np

from .._fft import bare_pocketfft
from ..elements import ElementForces, Nonlinearity
from .harmonic_linear import LINEAR_CSR_MIN_UNKNOWNS, SWAP, full_factor
from .harmonic_terms import Evaluation

__all__ = ["DenseKernel", "ScalarKernel"]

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


def _kinds(p, fx, fv):
    """The names of the partials present (``fx``, ``fv`` not ``None``) of plan ``p``, cached on the plan."""
    present = (fx is not None, fv is not None, False)
    kinds = p.kinds.get(present)
    if kinds is None:
        kinds = p.kinds[present] = tuple(k for k, there in zip(_PARTIALS, present) if there)
    return kinds


def _partial_rows(parts, K):
    """The present partials of ``parts = [f, f_x, f_v, f_Ω]`` as rows (T, K); a scalar broadcasts into its row."""
    present = [g for g in parts[1:3] if g is not None]
    stack = np.empty((len(present), K))
    for j, g in enumerate(present):
        stack[j] = g
    return stack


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
        if (problem.basis.dense_synthesis is not None and problem._lin_nz is not None
                and problem.n_unknowns < LINEAR_CSR_MIN_UNKNOWNS):
            return DenseKernel(problem)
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

    def _grid(self, omega):
        """The problem's AFT grid at ``omega`` (kept by the problem for the last Ω)."""
        grid = self.problem._grid
        return grid if grid is not None and grid.omega == omega else self.problem.grid(omega)

    def run(self, a, key):
        """Evaluate at ``a`` (float ndarray (n,)) and ``key = (a.tobytes(), Ω)``; sets the problem's cache key."""
        pb = self.problem
        omega = key[1]
        grid = self._grid(omega)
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
            kinds = _kinds(p, fx, fv)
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


class DenseKernel(ScalarKernel):
    """:class:`ScalarKernel` of a small problem (dense DFT basis, dense linear Jacobian): one product a point.

    At ``Nh = 10`` (21 unknowns, 64 samples) a numpy call costs more than its arithmetic, so the
    kernel is built to make few of them.  Everything linear in the unknowns is one product
    ``M·a``, ``M`` kept for the last ``Ω``: it stacks the linear Jacobian ``J(Ω) = K + ΩC + Ω²M``,
    ``∂J/∂Ω = C + 2ΩM`` and, per (DOF, weight) of the elements, the synthesis of ``x`` and of
    ``w = x'/Ω`` (the velocity at unit frequency: nothing in ``M`` but ``J`` changes with
    ``Ω``).  A law is called through :meth:`~hbcore.Nonlinearity.kernel_code` where it has one:
    its parameters substituted, ``x' = Ω·w`` inside the code, each output's numeric factor
    folded into the constant matrix that takes it (the force's into the dense analysis matrix
    :attr:`~hbcore.FourierBasis.dense_analysis`, the partials' into the Jacobian's gather
    signs), so ``0.1·x³`` and ``0.3·x²`` cost two products a sample; other laws go through
    :meth:`~hbcore.Nonlinearity.partials_function`.  No sample grid is built unless a law or a
    record needs it.  A Jacobian takes the partials' spectra by the FFT (their product matrices
    keep the FFT's exact zeros for constant samples; the dense DFT's rounding there moved a
    continuation's step count), the finiteness check on the FFT's mean (a sample's inf or NaN
    reaches it), the product matrices by one gather of the full product tables, the column
    factors of ``ΩD`` and the outputs' factors and weights folded into the gather's signs (kept
    for the last ``Ω``).  ``∂R/∂Ω`` is the
    linear part from ``M·a`` plus the elements' ``∂f/∂x'·w (+ ∂f/∂Ω)``, from the samples
    already there.

    The values are the general path's up to rounding (the same sums, other products and
    another order; tests/test_fast_kernel.py states the measured difference).
    """

    __slots__ = ("M", "omega", "w", "lin_vals", "lin_idx", "ana_T", "out", "progs", "jplans", "uf",
                 "full_tables", "n", "dom_progs")

    def __init__(self, problem):
        super().__init__(problem)
        n, nc, K = problem.n_unknowns, self.n_coef, self.n_samples
        self.n = n
        E = self.synthesis
        # x' at unit frequency: (D·a)·E = a·Ev0 with Ev0[j] = dvec[swap j]·E[swap j]
        Ev0 = (self.dvec[:, None] * E)[self.swap]
        groups = []  # the distinct (DOF, weight) of the elements: one set of samples each
        for p in self.plans:
            if (p.d, p.wd) not in groups:
                groups.append((p.d, p.wd))
        # rows: J (n), ∂J/∂Ω (n), then per group x, w = x'/Ω (K each)
        self.M = M = np.zeros((2 * n + 2 * K * len(groups), n))
        for g, (d, wd) in enumerate(groups):
            r = 2 * n + 2 * K * g
            cols = slice(d * nc, (d + 1) * nc)
            M[r:r + K, cols] = (E * wd).T
            M[r + K:r + 2 * K, cols] = (Ev0 * wd).T
        self.omega = None
        # J and ∂J/∂Ω at the linear Jacobian's structural non-zeros, one product with (1, Ω, Ω²):
        # rows (k, c, m) give k + Ωc + Ω²m, rows (c, 2m, 0) give c + 2Ωm
        nz = problem._lin_nz
        k, c, m = problem._lin_vals
        self.lin_idx = np.concatenate([nz, nz + n * n])
        self.lin_vals = np.concatenate([np.stack([k, c, m], axis=1), np.stack([c, 2.0 * m, np.zeros_like(m)], axis=1)])
        self.w = np.ones(3)
        T = self.ana_T = self.basis.dense_analysis
        self.out = self.uf = None
        # per element: (plan, first sample row, code, direct, positions of (f, f_x, f_v, f_Ω) in the
        # code's outputs, analysis matrix of the force, factors c_k·w_d of the outputs, DOF offset,
        # analysis matrices of ∂f/∂x'·w and ∂f/∂Ω for ∂R/∂Ω)
        progs = []
        for p in self.plans:
            r = 2 * n + 2 * K * groups.index((p.d, p.wd))
            kc = p.element.kernel_code()
            if kc is None:
                code, direct, pos, c = p.element.partials_function(), False, (0, 1, 2, 3), [1.0] * 4
            else:
                code, live, fac = kc
                direct, pos, c = True, [None] * 4, [1.0] * 4
                for j, kk in enumerate(live):
                    pos[kk], c[kk] = j, fac[j]
            cw = [ck * p.wd for ck in c]
            scaled = [T if f == 1.0 else T * f for f in cw]
            progs.append((p, r, code, direct, tuple(pos), scaled[0], tuple(c), p.d * nc, scaled[2], scaled[3]))
        self.progs = tuple(progs)
        # the elements whose ∂f/∂x' or ∂f/∂Ω may be there (∂R/∂Ω loops over them alone)
        self.dom_progs = tuple(i for i, pr in enumerate(progs) if not pr[3] or pr[4][2] is not None
                               or pr[4][3] is not None)
        self.jplans = [None] * len(progs)  # per element: its Jacobian's gather (on the first Jacobian)
        full = (self.basis.product_tables(False), self.basis.product_tables(True))
        self.full_tables = None if full[0] is None else full

    # ------------------------------------------------------------------ evaluation
    def _at_omega(self, omega):
        """Fill the ``Ω`` rows of ``M`` (``J`` and ``∂J/∂Ω``) for ``omega``."""
        w = self.w
        w[1] = omega
        w[2] = omega * omega
        self.M.ravel()[self.lin_idx] = self.lin_vals.dot(w)
        self.omega = omega
        self.uf = None

    def _samples(self, prog, omega):
        """The element's samples ``(x, x')`` of the last evaluation (``x'`` fresh)."""
        r, K = prog[1], self.n_samples
        return self.out[r:r + K], self.out[r + K:r + 2 * K] * omega

    def _warn(self, progs, omega):
        """The laws' own checks (each warns once) on the samples of the last evaluation."""
        grid = self._grid(omega)
        for prog in progs:
            prog[0].evaluate(*self._samples(prog, omega), grid)

    def run(self, a, key):
        """Evaluate at ``a`` (float ndarray (n,)) and ``key = (a.tobytes(), Ω)``; sets the problem's cache key."""
        pb = self.problem
        omega = key[1]
        if self.omega != omega:
            self._at_omega(omega)
        out = self.out = self.M.dot(a)
        R = out[:self.n]
        R -= pb._forcing_flat
        K = self.n_samples
        one = self.one
        state = []
        for prog in self.progs:
            p, r = prog[0], prog[1]
            x = out[r:r + K]
            w = out[r + K:r + 2 * K]
            if not p.checked:
                pb._check_forces(p, p.unchecked(x, w * omega, self._grid(omega)))
            parts = prog[2](x, w, omega) if prog[3] else prog[2](x, w * omega, self._grid(omega))
            bcoef = parts[0].dot(prog[5])  # (the force's factor and weight are in the matrix)
            if one:
                R += bcoef
            else:
                d = prog[7]
                R[d:d + self.n_coef] += bcoef
            state.append(parts)
        if not math.isfinite(R.dot(R)):
            # the laws' own check (their warning, once); a sum of squares beyond 1e308 is
            # confirmed finite there
            self._warn(self.progs, omega)
        self.state, self.R = state, R
        pb._cache_key = key
        pb._cache = None  # the records, on demand (records())

    def residual(self, a, omega):
        # (ScalarKernel.residual with its _at inline: this call runs a few hundred times a continuation)
        if type(a) is not np.ndarray or a.dtype != _FLOAT:
            a = np.asarray(a, dtype=float)
        key = (a.tobytes(), float(omega))
        if self.problem._cache_key != key:
            self.run(a, key)
        return self.R

    def _partials(self, prog, parts):
        """``[f, f_x, f_v, f_Ω]`` of the law (``None`` where absent), the factors applied."""
        full = [None] * 4
        for k, (j, c) in enumerate(zip(prog[4], prog[6])):
            g = None if j is None else parts[j]
            if g is not None:
                full[k] = g if c == 1.0 else c * g
        return full

    def records(self):
        """The problem's evaluation cache ``(A, R, per, grid, None)`` of the last :meth:`run`."""
        pb = self.problem
        per = [None] * len(pb.elements)
        A = np.frombuffer(pb._cache_key[0], dtype=float).reshape(self.n_dof, self.n_coef)  # (read-only, as cached)
        omega = pb._cache_key[1]
        K = self.n_samples
        for prog, parts in zip(self.progs, self.state):
            p = prog[0]
            full = self._partials(prog, parts)
            samples = np.stack(self._samples(prog, omega))
            spectra = self.basis.half_spectrum(_partial_rows(full, K))
            per[p.index] = Evaluation(np.multiply(A[p.d], p.wd), samples, ElementForces(*full), full[0].dot(self.ana_T),
                                      None, spectra, _kinds(p, full[1], full[2]), False)
        return (A, self.R.reshape(self.n_dof, self.n_coef), per, self._grid(omega), None)

    # ------------------------------------------------------------------ protocol
    def _jplan(self, i, prog, kinds):
        """Element ``i``'s Jacobian gather ``[kinds, idx, sgn, Ω, sgn at Ω, buffer]``.

        ``idx`` and ``sgn`` (2T, n_coef, n_coef), the Toeplitz and Hankel part of each term, read the full product tables of the terms'
        half-spectra (T, L) flattened; ``sgn`` carries the
        factors ``c·w_d²`` of the outputs and, on the swapped (``∂f/∂x'``) term, the column
        factors ``u/Ω`` of ``ΩD``; ``sgn at Ω`` the last ``Ω`` (kept for the last Ω)."""
        full = self.full_tables
        L = 2 * (self.n_samples // 2 + 1)
        wd2 = prog[0].wd * prog[0].wd
        c = prog[6]
        terms = [sw for sw, there in zip((False, True), kinds) if there]
        idx = np.concatenate([full[sw][0] + t * L for t, sw in enumerate(terms)])
        sgn = np.concatenate([full[sw][1] * (self.full_ou * (c[2] * wd2)) if sw else full[sw][1] * (c[1] * wd2)
                              for sw in terms])
        buf = np.empty((2, self.n_samples)) if len(terms) == 2 else None
        jp = self.jplans[i] = [kinds, idx, sgn, None, None, buf]
        return jp

    def _block(self, i, prog, parts, omega):
        """``w_d²·(P(∂f/∂x) + P(∂f/∂x')·ΩD)`` of element ``i``, a fresh array, or ``None`` without partials."""
        pos = prog[4]
        px, pv = pos[1], pos[2]
        fx = None if px is None else parts[px]
        fv = None if pv is None else parts[pv]
        kinds = (fx is not None, fv is not None)
        jp = self.jplans[i]
        if jp is None or jp[0] != kinds:
            if not (kinds[0] or kinds[1]):
                return None
            if self.full_tables is None:  # n_coef beyond PM_TABLE_MAX_COEF: the strided assembly
                return self._strided_block(prog, parts, omega)
            jp = self._jplan(i, prog, kinds)
        if jp[3] != omega:
            if fv is None:
                jp[4] = jp[2]
            else:
                jp[4] = jp[2] * omega if fx is None else np.concatenate((jp[2][:2], jp[2][2:] * omega))
            jp[3] = omega
        if fx is None or fv is None:
            src = _RFFT(fv if fx is None else fx).view(float)
            ok = math.isfinite(src[0])  # the samples' sum: not finite if a sample is not
        else:
            stack = jp[5]
            stack[0] = fx
            stack[1] = fv
            src = _RFFT(stack).view(float)
            ok = math.isfinite(src[0, 0] + src[1, 0])
        if not ok:
            self._warn((prog,), omega)  # the law's warning, once
        g = src.take(jp[1])  # (2T, n_coef, n_coef): the Toeplitz and Hankel part of each term
        g *= jp[4]
        blk = g[0]
        blk += g[1]
        if len(g) == 4:
            blk += g[2]
            blk += g[3]
        return blk

    def _strided_block(self, prog, parts, omega):
        full = self._partials(prog, parts)
        kinds = tuple(k for k, g in zip(_PARTIALS, full[1:3]) if g is not None)
        swap = SWAP[kinds]
        if self.uf is None:
            self.uf = self.full_ou * omega
        blk = self.basis.product_matrix_sum(_RFFT(_partial_rows(full, self.n_samples)).view(float), swap,
                                            tuple(self.uf if sw else None for sw in swap))
        wd = prog[0].wd
        return blk if wd == 1.0 else (wd * wd) * blk

    def jacobian(self, a, omega):
        omega = self._at(a, omega)
        Jlin = self.M[:self.n]
        if self.one and len(self.progs) == 1:  # (the common case without the loop's frame)
            J = self._block(0, self.progs[0], self.state[0], omega)
            if J is None:
                return Jlin.copy()
            J += Jlin  # (the block is fresh)
            return J
        J = None
        nc = self.n_coef
        for i, (prog, parts) in enumerate(zip(self.progs, self.state)):
            blk = self._block(i, prog, parts, omega)
            if blk is None:
                continue
            if self.one:
                if J is None:
                    J = blk  # fresh: the linear part is added into it
                    J += Jlin
                else:
                    J += blk
            else:
                if J is None:
                    J = Jlin.copy()
                d = prog[7]
                J[d:d + nc, d:d + nc] += blk
        return Jlin.copy() if J is None else J

    def domega(self, a, omega):
        omega = self._at(a, omega)
        n = self.n
        K = self.n_samples
        nc = self.n_coef
        out = self.out
        dR = None
        for i in self.dom_progs:
            prog, parts = self.progs[i], self.state[i]
            pos = prog[4]
            fv = None if pos[2] is None else parts[pos[2]]
            fo = None if pos[3] is None else parts[pos[3]]
            if fv is None and fo is None:
                continue  # its ∂b/∂Ω is the transform of zeros: exact zeros
            coef = None
            if fv is not None:
                r = prog[1]
                # ∂f/∂x' · ∂x'/∂Ω (the velocity at unit frequency), its factor and weight in the matrix
                coef = (fv * out[r + K:r + 2 * K]).dot(prog[8])
            if fo is not None:
                if not math.isfinite(_SUM(fo)):
                    self._warn((prog,), omega)  # the law's warning, once
                co = np.asarray(fo, dtype=float).dot(prog[9])
                if coef is None:
                    coef = co
                else:
                    coef += co
            if self.one:
                if dR is None:
                    dR = coef
                    dR += out[n:2 * n]
                else:
                    dR += coef
            else:
                if dR is None:
                    dR = out[n:2 * n].copy()
                d = prog[7]
                dR[d:d + nc] += coef
        return out[n:2 * n].copy() if dR is None else dR
