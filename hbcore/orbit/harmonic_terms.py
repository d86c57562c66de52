"""Layer: orbit.  The HB terms of elements with full tangents or several inputs.

The per-element constants (:class:`ElementPlan`) and evaluation record (:class:`Evaluation`) of the
HB assembly, the consistent-tangent block of an element with internal state (:func:`tangent_block`)
and the residual, Jacobian and ``∂R/∂Ω`` terms of elements with several inputs (``multi_*``), kept
apart from the hot path of :class:`hbcore.orbit.harmonic.HBProblem`, which calls them.
"""

import numpy as np

from ..elements import Nonlinearity
from ..errors import DeclarationError
from .assembly import kind_of, needs_balance

__all__ = ["ElementPlan", "Evaluation", "multi_blocks", "multi_domega", "multi_residual", "multi_setup",
           "multi_velocity_blocks", "synthesis_matrix", "tangent_block"]


class ElementPlan:
    """Per-element constants of the assembly (direction, support, balance flag, first-call check)."""

    __slots__ = ("index", "element", "w", "wtw", "support", "balance", "checked", "cols", "scalar", "d", "wd",
                 "bscale", "n_rows", "kinds", "sup_w", "cols_w", "rows_of", "evaluate", "unchecked")

    def __init__(self, index, element, w):
        self.index = index
        self.element = element
        self.w = w
        self.wtw = float(w @ w)
        self.support = np.nonzero(w)[0]
        kind = kind_of(element)
        self.balance = kind.balance
        #: the element's sampled states -> its forces and partials (the one element assembly)
        self.evaluate = kind.evaluator(element)
        #: a symbolic law evaluated as the law kind does (its own ``evaluate``): the residual takes
        #: the forces unchecked and checks their spectrum once (see ``_evaluate``)
        self.unchecked = (element.evaluate_unchecked
                          if (isinstance(element, Nonlinearity) and type(element).evaluate is Nonlinearity.evaluate
                              and self.evaluate == element.evaluate and not self.balance) else None)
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


class Evaluation:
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


# --------------------------------------------------------------------------------------------
# Elements with internal state (hbcore.HystereticElement): the consistent-tangent block.
# Kept apart from the hot path above: the only entry points are one test in `_blocks`
# and one in `domega`.
# --------------------------------------------------------------------------------------------

_SYNTHESIS = {}


def synthesis_matrix(basis):
    """``E`` with ``to_time(a) = E a``, shape (K, n_coef), cached per basis layout."""
    key = (basis.n_harmonics, basis.subharmonic, basis.n_samples)
    E = _SYNTHESIS.get(key)
    if E is None:
        E = _SYNTHESIS[key] = np.ascontiguousarray(basis.to_time(np.eye(basis.n_coef)).T)
    return E


def tangent_block(basis, forces, u):
    """``∂b/∂a = T G_x E + T G_v E ΩD`` for full sample tangents ``G`` (K, K), dense or sparse.

    ``E`` synthesises samples from coefficients and ``T`` (one real FFT) analyses them, so the
    block is the exact derivative of the element's force coefficients whatever coupling in time
    its state introduces; for a diagonal ``G`` it reduces to the product matrix ``P(g)``.
    ``u`` is the column factor of ``ΩD`` on sin/cos-swapped columns (``HBProblem._linear``).
    """
    E = synthesis_matrix(basis)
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
# Entry points: `multi_setup` (set-up), `multi_residual` (_evaluate), `multi_blocks` (_blocks,
# so dense and sparse assembly both get them) and `multi_domega` (domega).
# --------------------------------------------------------------------------------------------


def multi_setup(problem):
    """Indices of the multi-input elements (their direction matrices checked)."""
    idx = [i for i, e in enumerate(problem.elements) if kind_of(e).multi]
    for i in idx:
        W = np.asarray(problem.elements[i].directions, dtype=float)
        if W.ndim != 2 or W.shape[0] != problem.n_dof:
            raise DeclarationError(
                f"nonlinearities[{i}].directions must have shape ({problem.n_dof}, m), got {W.shape}."
            )
    if idx and any(needs_balance(e) for e in problem.elements):
        raise DeclarationError(
            "a system with both a balance-force (DLFT) element and an element with several inputs is not "
            "supported: the balance force would not see the several-input element's Jacobian. Use a "
            "regularised or stateful law for one of them."
        )
    return idx


def multi_residual(problem, A, omega, grid, per):
    """Σ over multi-input elements of ``W·AFT[f]``, shape (n_dof, n_coef); fills ``per``."""
    b = problem.basis
    out = np.zeros_like(A)
    K = b.n_samples
    for i in problem.multi_inputs:
        e = problem.elements[i]
        W = np.asarray(e.directions, dtype=float)
        a_loc = W.T @ A
        X = b.to_time(a_loc)
        V = omega * b.to_time(b.differentiate(a_loc))
        forces = kind_of(e).evaluate(e, X, V, grid)  # the one element assembly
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
        per[i] = Evaluation(a_loc, (X, V), forces, bcoef, None, None, ())
    return out


def swap_times_u(blk, u):
    """``blk·ΩD`` for blocks (..., n_coef, n_coef): sin/cos-swapped columns times ``u``."""
    swap = np.arange(blk.shape[-1])
    swap[1::2] += 1
    swap[2::2] -= 1
    return blk[..., swap] * u


def multi_local_jacobian(basis, forces, m, u):
    """``∂b_i/∂a_j`` of one element, shape (m, m, n_coef, n_coef)."""
    nc = basis.n_coef
    K = basis.n_samples
    J = np.zeros((m, m, nc, nc))
    if forces.has_tangent:
        E = synthesis_matrix(basis)
        Eb = np.kron(np.eye(m), E)  # (m·K, m·nc)
        for G, velocity in ((forces.tangent_x, False), (forces.tangent_v, True)):
            if G is None:
                continue
            if np.shape(G) != (m * K, m * K):
                raise FloatingPointError(f"an element tangent has shape {np.shape(G)}; expected ({m * K}, {m * K}).")
            GE = np.asarray(G @ Eb).reshape(m, K, m, nc)                    # [i, k, j, c]
            blk = basis.to_frequency(GE.transpose(0, 2, 3, 1))              # [i, j, c, a]
            blk = blk.transpose(0, 1, 3, 2)                                 # [i, j, a, c]
            J += swap_times_u(blk, u) if velocity else blk
        return J
    if forces.d_x is not None:
        J += basis.product_matrix(np.asarray(forces.d_x, dtype=float))
    if forces.d_v is not None:
        J += swap_times_u(basis.product_matrix(np.asarray(forces.d_v, dtype=float)), u)
    return J


def multi_blocks(problem, per, u):
    """``(row_dof, col_dof, block)`` of ``(W ⊗ I) ∂b/∂a (Wᵀ ⊗ I)`` for every multi-input element."""
    out = []
    for i in problem.multi_inputs:
        W = np.asarray(problem.elements[i].directions, dtype=float)
        Jl = multi_local_jacobian(problem.basis, per[i].forces, W.shape[1], u)
        sup = np.nonzero(np.any(W != 0, axis=1))[0]
        blocks = np.einsum("di,ijab,ej->deab", W[sup], Jl, W[sup])
        for r, d in enumerate(sup):
            for c, e in enumerate(sup):
                out.append((int(d), int(e), blocks[r, c]))
    return out


def multi_domega(problem, per, omega):
    """``∂R/∂Ω`` of the multi-input elements at fixed coefficients, shape (n_dof, n_coef)."""
    b = problem.basis
    out = np.zeros((problem.n_dof, problem.n_coef))
    for i in problem.multi_inputs:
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
    per = problem.evaluations(a, omega)
    total = None
    for i in problem.multi_inputs:
        forces = per[i].forces
        if forces.d_v is None:
            continue
        W = np.asarray(problem.elements[i].directions, dtype=float)
        Pv = problem.basis.product_matrix(np.asarray(forces.d_v, dtype=float))
        blk = np.einsum("di,ijab,ej->daeb", W, Pv, W).reshape(problem.n_unknowns, problem.n_unknowns)
        total = blk if total is None else total + blk
    return total
