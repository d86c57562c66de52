"""Layer: analysis.  Floquet stability of a periodic orbit; Hill's method (:class:`Hill`).

A periodic solution ``x*(τ)`` of ``M q'' + C q' + K q + Σ w f(wᵀq, wᵀq', τ) = p(τ)`` (period
``T = 2πν/Ω``) is perturbed, ``q = x* + Δ``; to first order

    M Δ'' + (C + Σ w wᵀ f_v(τ)) Δ' + (K + Σ w wᵀ f_x(τ)) Δ = 0,

a linear ``T``-periodic system whose monodromy matrix ``Φ(T)`` has the Floquet multipliers ``μ``
as eigenvalues.  The solution is (asymptotically) stable when every ``|μ| < 1``.  Two methods,
selectable by name through :data:`STABILITY_METHODS` or as a :class:`StabilityMethod` subclass:

``'hill'`` — :class:`Hill`
    Floquet ansatz ``Δ = e^{sτ} p(τ)`` with ``p`` in the Fourier basis of the solution
    (coefficients ``p̂``, layout of :mod:`hbcore.fourier`).  Since ``d/dτ = Ω D`` on the
    coefficients (``D`` is :meth:`~hbcore.FourierBasis.derivative_matrix`, i.e. ``d/d(Ωτ)``),

        [s² J₂ + s J₁ + J] p̂ = 0,
        J₂ = kron(M, I),   J₁ = kron(C, I) + 2Ω kron(M, D) + Σ_e kron(w wᵀ, P(∂f_e/∂x')),

    with ``J = ∂R/∂a`` the harmonic-balance Jacobian (:meth:`~hbcore.HBProblem.jacobian`) and
    ``P`` the product matrix (:meth:`~hbcore.FourierBasis.product_matrix`).  The quadratic
    eigenproblem is linearised in companion form ``[[0, I], [−J, −J₁]] z = s [[I, 0], [0, J₂]] z``,
    ``z = (p̂, s p̂)``.  Every Floquet exponent appears ``2H + 1`` times, shifted by
    ``i k Ω/ν`` (the shifted copy represents the *same* perturbation ``e^{sτ}p(τ)``), and the
    truncation adds spurious eigenvalues at the edge.  **Selection rule** (documented in
    ``docs/stability.md``):

    1. Sort all eigenvalues by the RMS harmonic index of their eigenvector,
       ``sqrt(Σ n² |P_n|² / Σ |P_n|²)`` over the complex harmonics ``P_n``, ``n = −H..H`` (ties by
       ``|c|``, the spectral centroid ``c = Σ n |P_n|² / Σ |P_n|²`` of Lazarus & Thomas 2010;
       SKHiPPR).  Among the copies of one exponent it is smallest for the copy with
       ``|c| <= 1/2``, the best resolved one; wide-band truncation artefacts come last, even
       real ones (every real eigenvector has ``c = 0`` exactly).  Candidates are first taken
       from the window ``|c| <= 1/2 + window_margin``.
    2. Walk down the list and accept an eigenvalue when the state it represents at ``τ = 0``,
       ``(Δ(0), Δ'(0)) ∈ ℂ^{2 n_dof}``, is linearly independent of the accepted ones (relative
       residual of the projection above ``independence_tol``).  A shifted copy represents the
       same solution, hence the same state, and is rejected, whatever its centroid; this is what
       keeps the two conjugate copies ``σ ± iΩ/(2ν)`` of a real negative multiplier (centroids
       ``±½``, an exact tie) from being counted twice.
    3. If fewer than ``2 n_dof`` are accepted (two multipliers about to collide make their
       Floquet solutions nearly parallel), complete with the remaining candidates of largest
       independence residual among those within one harmonic of the accepted centroids.

    **Elements with memory.**  An element with a full velocity tangent (``tangent_v``, the
    derivative of its settled periodic force with respect to all velocity samples) adds
    ``kron(w wᵀ, T G_v E)`` to ``J₁`` instead of ``P(∂f/∂x')``: the element's response to
    ``e^{sτ}p(τ)`` with its frequency dependence frozen at the harmonics, first order in ``s``
    (exact for memoryless and rate-independent laws).  An element that also declares a smooth
    hybrid law (:class:`hbcore.StatefulLaw` with :meth:`~hbcore.StatefulLaw.orbit` and no guards,
    e.g. a Maxwell element) is linearised **with its internal state** ``σ`` instead, which makes
    Hill exact for it: ``δf = f_x δx + f_v δx' + f_s δσ``, ``δσ' = g_x δx + g_v δx' + g_s δσ``
    sampled along the orbit, and the eigenproblem gains the harmonics ``r̂`` of ``δσ``::

        s p̂ = û,   s J₂ û = −J p̂ − J₁ û − F_σ r̂,   s r̂ = G_p p̂ + G_u û + (G_σ − I⊗ΩD) r̂,

    (``J``, ``J₁`` with the element's instantaneous ``f_x``, ``f_v`` in place of its periodic
    tangent), ``2 n_dof + n_states`` exponents selected by the same rule on the state
    ``(Δ(0), Δ'(0), δσ(0))``.

    Multipliers are ``exp(s T)``; exponents are reported mapped into the strip
    ``|Im s| <= Ω/(2ν)``.  For laws whose AFT is not exact (non-polynomial, sampled or
    discontinuous loads) the partials can be sampled on a finer grid (``oversample``).

``'monodromy'`` — :class:`Monodromy`
    Integrates the variational equation ``Φ' = A(τ)Φ``, ``Φ(0) = I``, over one period along the
    harmonic-balance orbit itself (``x*(τ)`` evaluated from the coefficients, so the reference
    is independent of any re-shooting).  Default integrator: the fourth-order commutator-free
    Magnus method at the Gauss points, ``Φ_{k+1} = exp(h/2 (A₁ + A₂) + √3 h²/12 [A₂, A₁]) Φ_k``,
    which preserves ``det Φ = exp(∫ tr A)`` exactly and keeps its order for coefficients that jump
    at step boundaries; or ``scipy.integrate.solve_ivp``.

:func:`floquet` returns a :class:`FloquetResult`; :func:`classify_crossing` names the loss of
stability between two points (fold ``+1``, period doubling ``−1``, Neimark-Sacker: a complex
pair); :func:`compare_methods` is the self-check that Hill and monodromy agree.

References
----------
Lazarus, A. & Thomas, O. (2010). A harmonic-based method for computing the stability of periodic
solutions of dynamical systems. C. R. Mécanique 338, 510-517.
"""

import logging
import math
import weakref
from dataclasses import dataclass, field

import numpy as np

from .. import _validate
from ..elements import SampleGrid
from ..orbit.assembly import direction, event_law, kind_of
from ..switching import StatefulLaw
from ..errors import ArgumentError
from .hill_dense import dense_eigen, memory_coupling, unit_rows
from .hill_nearest import (Pencil, centroids, cholesky_diagonal_above, collide, low_harmonics, near_pair, refined_copies, remember,
                           state_weights, to_harmonics, warm_starts)
from .method import StabilityMethod, check_local

__all__ = ["Hill", "HillPencil", "complex_harmonics"]

logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# Hill
# --------------------------------------------------------------------------------------------

# Finer problems for the partials, one per (problem, factor); weak keys so they die with it.
_FINE = weakref.WeakKeyDictionary()


def _fine_problem(problem, factor):
    if factor == 1:
        return problem
    per = _FINE.setdefault(problem, {})
    if factor not in per:
        from ..orbit.harmonic import HBProblem  # lazy: keeps the stability stage independent of assembly

        b = problem.basis
        per[factor] = HBProblem(problem.system, b.with_samples(factor * b.n_samples))
    return per[factor]


# Problems whose elements check_local has passed (it walks them all; the answer does not change).
_LOCAL = weakref.WeakKeyDictionary()

# kron(C, I), kron(M, D), kron(M, I) and D of a problem (they do not depend on the point).
_BLOCKS = weakref.WeakKeyDictionary()
# kron(M, I)⁻¹ of a problem (False when M = I; None when M is singular), computed once.
_J2INV = weakref.WeakKeyDictionary()


def _j2_inverse(problem, J2):
    if problem not in _J2INV:
        if np.array_equal(J2, np.eye(J2.shape[0])):
            inv = False
        else:
            try:
                inv = np.linalg.inv(J2)
            except np.linalg.LinAlgError:
                inv = None
        _J2INV[problem] = inv
    return _J2INV[problem]


def _constant_blocks(problem):
    out = _BLOCKS.get(problem)
    if out is None:
        s = problem.system
        if getattr(s, "is_sparse", False):
            s = s.dense()
        eye = np.eye(problem.n_coef)
        D = problem.basis.derivative_matrix()
        out = (np.kron(s.damping, eye), np.kron(s.mass, D), np.kron(s.mass, eye), D)
        for arr in out:
            arr.setflags(write=False)
        _BLOCKS[problem] = out
    return out


def _complex_harmonics(p, basis):
    """Complex harmonics ``P_n``, n = −H..H, of real-layout coefficients p (..., n_coef) (complex)."""
    return to_harmonics(p, basis.n_freq)


def complex_harmonics(p, basis):
    """Complex harmonics ``P_n``, ``n = −H..H``, of coefficients ``p`` (..., n_coef) in the layout
    of :mod:`hbcore.fourier` (real or complex entries): ``p(τ) = Σ_n P_n e^{i n ψ}``, ``ψ = Ωτ/ν``.
    Shape (..., 2H + 1), harmonic ``n`` at index ``H + n``."""
    return _complex_harmonics(p, basis)


@dataclass(frozen=True)
class HillPencil:
    """``Z(s) = s² J₂ + s J₁ + J (+ F_σ (sI − G_σ')⁻¹ (G_p + s G_u))`` of one orbit (:meth:`Hill.pencil`).

    ``coupling`` is ``None`` or ``(F_σ, G_p, G_u, G_σ')`` of the internal states of elements with
    memory (module docstring: ``s r̂ = G_p p̂ + G_u s p̂ + G_σ' r̂`` eliminated); ``periodic_tangent``
    the indices of the elements with memory that enter by their periodic tangent instead (exact
    for ``T``-periodic perturbations, so for the multipliers, but not for a forced ``e^{sτ}``).
    """

    J: np.ndarray = field(repr=False)
    J1: np.ndarray = field(repr=False)
    J2: np.ndarray = field(repr=False)
    coupling: tuple = field(default=None, repr=False)
    periodic_tangent: tuple = ()

    def matrix(self, s):
        """``Z(s)`` for each ``s`` of ``s`` (m,), shape (m, N, N), complex."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))[:, None, None]
        Z = s**2 * self.J2 + s * self.J1 + self.J
        if self.coupling is not None:
            Fr, Gp, Gu, Gs = self.coupling
            eye = np.eye(Gs.shape[0])
            Z = Z + Fr @ np.linalg.solve(s * eye - Gs, Gp + s * Gu)
        return Z


@dataclass(frozen=True)
class Hill(StabilityMethod):
    """Floquet multipliers by Hill's method (module docstring: equations and selection rule).

    Parameters
    ----------
    oversample : int or None
        Sample the element partials on ``oversample·K`` points (``None``: 1).  Raise it for
        laws with a sampled, discontinuous time factor (Meissner: the DFT of the load then
        converges to its Fourier series); it does *not* help stiff regularised laws such as
        ``tanh(v/eps)``, whose HB orbit is accurate only at the ``K`` samples.
    independence_tol : float
        Step 2 of the selection rule: minimum relative residual for a new Floquet state.
    window_margin : float
        Candidates are first sought among centroids ``|c| <= 1/2 + window_margin``; the window
        widens by one harmonic at a time only if it holds too few independent ones.
    tol : float
        Stability tolerance on ``|μ|``.
    spectrum : {'nearest', 'full'}
        ``'nearest'`` (default): only the best resolved copy of each exponent, refined on the
        pencil (residual inverse iteration) from the last points' copies or from the pencil
        truncated to a few harmonics (:mod:`hbcore.stability.hill_nearest`), the full spectrum only where the
        selection cannot be decided on them, and for problems of at most ``DENSE_MAX`` (20)
        unknowns, where the dense solver is the cheaper (the same multipliers to ~1e-13,
        measured in tests/test_hill_nearest.py, at 1/2-1/11 of the dense cost at Nh = 15-50);
        ``'full'``: every eigenvalue of the companion pencil (the dense solver), as :meth:`eigen`.
    """

    oversample: int = None
    independence_tol: float = 1e-2
    window_margin: float = 0.25
    tol: float = 1e-6
    spectrum: str = "nearest"
    name = "hill"

    def __post_init__(self):
        if self.spectrum not in ("nearest", "full"):
            raise ArgumentError(f"`spectrum` must be 'nearest' or 'full', got {self.spectrum!r}.")
        if self.oversample is not None:
            _validate.positive_int("oversample", self.oversample)
        _validate.finite_float("independence_tol", self.independence_tol, minimum=0.0, maximum=1.0)
        _validate.finite_float("tol", self.tol, minimum=0.0)

    def matrices(self, problem, a, omega):
        """``(J, J₁, J₂)`` of the quadratic eigenproblem, each (n, n)."""
        J, J1, J2 = self._matrices(problem, a, omega)[:3]
        return J, J1, J2.copy()

    def _matrices(self, problem, a, omega):
        if not hasattr(problem, "element_samples"):
            raise TypeError(f"Hill's method needs a harmonic-balance problem (hbcore.HBProblem: its Jacobian and "
                            f"Fourier basis), got {type(problem).__name__}; use method='monodromy' on other orbits.")
        if problem not in _LOCAL:
            check_local(problem, "hill")
            _LOCAL[problem] = True
        factor = self.oversample if self.oversample is not None else 1
        fine = _fine_problem(problem, int(factor))
        a = np.asarray(a, dtype=float).ravel()
        J = fine.jacobian(a, omega)
        if not isinstance(J, np.ndarray):  # sparse-mode HBProblem: Hill needs the dense matrix
            J = J.toarray()
        C1, MD, J2, D = _constant_blocks(problem)
        J1 = C1 + 2.0 * omega * MD
        samples = fine.element_samples(a, omega)
        memory = _memory_states(fine, samples, omega)
        for idx, ((x, v, forces), e) in enumerate(zip(samples, fine.elements)):
            if getattr(forces, "d_v", None) is None and getattr(forces, "tangent_v", None) is None and idx not in memory:
                continue  # no velocity partial: nothing to add (checked first: the common case)
            if kind_of(e).multi:
                continue
            w = direction(e)
            ww = np.outer(w, w)
            if idx in memory:  # linearised with its state: swap the periodic tangent for f_x, f_v
                lin = memory[idx]
                Jx, Jv = _tangent_blocks(fine.basis, forces)
                PD = omega * D
                J = J - np.kron(ww, Jx + Jv @ PD) + np.kron(ww, lin["Px"] + lin["Pv"] @ PD)
                J1 += np.kron(ww, lin["Pv"])
                continue
            if forces.tangent_v is not None:  # memory: the full velocity tangent, T G_v E
                J1 += np.kron(ww, _tangent_blocks(fine.basis, forces)[1])
                continue
            if forces.d_v is None:
                continue
            # The partials live on the fine grid: its basis normalises the FFT by the fine K.
            J1 += np.kron(ww, fine.basis.product_matrix(forces.d_v))
        if getattr(fine, "multi_inputs", None):  # elements with several inputs: W P(∂f/∂x') Wᵀ
            from ..orbit.harmonic_terms import multi_velocity_blocks

            blk = multi_velocity_blocks(fine, a, omega)
            if blk is not None:
                J1 += blk
        return J, J1, J2, memory, D  # J2: the problem's read-only kron(M, I) (copied by the public calls)

    def pencil(self, problem, a, omega):
        """The Hill pencil ``Z(s) = s² J₂ + s J₁ + J`` of the orbit, with the internal states of
        elements with memory condensed into it (:class:`HillPencil`): ``Z(s) p̂ = f̂`` is the
        periodic factor of the response ``e^{sτ} p(τ)`` to the force ``e^{sτ} f(τ)``."""
        J, J1, J2, memory, D = self._matrices(problem, a, omega)
        fine = _fine_problem(problem, int(self.oversample or 1))
        periodic = tuple(i for i, (_, _, f) in enumerate(fine.element_samples(np.asarray(a, dtype=float).ravel(), omega))
                         if i not in memory and (f.has_tangent or f.tangent_v is not None))
        return HillPencil(J, J1, J2.copy(), memory_coupling(J.shape[0], memory, D, omega) if memory else None, periodic)

    def eigen(self, problem, a, omega):
        """All Hill eigenvalues ``s`` (2n,) and periodic factors ``p̂`` (2n, n) (unselected)."""
        s, P, _ = self._eigen(problem, a, omega)
        return s, P

    def _eigen(self, problem, a, omega):
        J, J1, J2, memory, D = self._matrices(problem, a, omega)
        return dense_eigen(J, J1, J2, memory, D, omega, _j2_inverse(problem, J2))

    def analyse(self, problem, a, omega):
        J, J1, J2, memory, D = self._matrices(problem, a, omega)
        if self.spectrum == "nearest" and not memory and J.shape[0] > DENSE_MAX and _NEAREST.try_on(problem):
            out = self._analyse_nearest(problem, a, omega, J, J1, J2)
            _NEAREST.outcome(problem, out is not None)
            if out is not None:
                return out
        s, P, R = dense_eigen(J, J1, J2, memory, D, omega, _j2_inverse(problem, J2), normalise=False)
        chosen, cent, Pr, _ = self._select(problem, omega, s, P, R)
        T = problem.basis.period(omega)
        mu = np.exp(s[chosen] * T)
        # the chosen factors scaled to unit norm (R, when present, came jointly normalised with P)
        modes = Pr[chosen] if R is not None else unit_rows(P[chosen]).reshape(-1, *Pr.shape[1:])
        return self._result(problem, omega, mu, centroids=cent[chosen], modes=modes, raw=s[chosen])

    def _analyse_nearest(self, problem, a, omega, J, J1, J2):
        """The selection on the best resolved copy of each exponent only, or ``None`` when that
        subset cannot decide it.  Starts: the copies refined at the last points of the same
        problem, extrapolated along the branch (:func:`~hbcore.stability.hill_nearest.warm_starts`),
        else the exponents the rule selects on the pencil truncated to the harmonics ``0..LOW·ν``
        (a dense eigenproblem of ``2·n_dof·(2·LOW·ν + 1)``); each is refined on the full pencil
        (:func:`hbcore.stability.hill_nearest.refined_copies`).  Decided when step 2 fills the
        first window with the refined copies alone, each resolved and with ``|c| <= 1/2`` (then
        no other copy of its exponent ranks before it), and no two of them about to collide
        (:func:`~hbcore.stability.hill_nearest.collide`: a nearly defective pair, whose
        multipliers the dense solver keeps as their exact sum and product).  The answer does not
        depend on the start: only converged eigenpairs of this point's pencil pass."""
        b = problem.basis
        n_dof, H = problem.n_dof, b.n_freq
        m = 2 * n_dof
        w = omega / b.subharmonic
        pencil = Pencil(J, J1, J2, unit_mass=_j2_inverse(problem, J2) is False)
        z = np.concatenate((np.ravel(a), (omega,)))  # the point, (a, Ω): where the branch is
        warm = warm_starts(problem, z, J.shape[0])
        for starts in ((warm,) if warm else ()) + (None,):
            if starts is None:
                starts = self._low_starts(problem, omega, J, J1, J2)
            cp = refined_copies(pencil, starts, n_dof, H, w)
            if cp is None or cp.s.size < m:
                continue
            if cp.s.size == m:
                Pr = self._decide(problem, omega, cp)
                if Pr is None:
                    continue
                s, cent = cp.s, cp.cent
                half_s, half_P = cp.half_s, cp.half_P
            else:
                chosen, cent, Pr, clean = self._select(problem, omega, cp.s, cp.P, None)
                if not (clean and np.max(np.abs(cent[chosen])) <= 0.5 and np.all(cp.safe[chosen])) \
                        or collide(cp.s[chosen], w):
                    continue
                s, cent, Pr = cp.s[chosen], cent[chosen], Pr[chosen]
                up = s.imag >= 0  # the next point's starts: the chosen copies only
                half_s, half_P = s[up], cp.P[chosen][up]
            remember(problem, z, half_s, half_P, w)
            return self._result(problem, omega, np.exp(s * b.period(omega)), centroids=cent, modes=Pr, raw=s)
        return None

    def _decide(self, problem, omega, cp):
        """The selection rule on exactly ``2·n_dof`` refined copies ``cp`` (a
        :class:`~hbcore.stability.hill_nearest.Copies`): their factors (k, n_dof, n_coef) when
        step 2 alone accepts every one (each resolved, ``|c| <= 1/2``, no collision), else
        ``None``.  Step 2's walk accepts all of them exactly when each state's residual after
        projecting out the states before it (in the rule's order) exceeds ``independence_tol``:
        the diagonal of the Cholesky factor of their Gram matrix (a few scalars: in Python)."""
        s, safe, cent, spread = cp.lists
        if not all(safe) or max(abs(c) for c in cent) > 0.5:
            return None
        b = problem.basis
        k = len(s)
        Pr = cp.P.reshape(k, problem.n_dof, b.n_coef)
        x = Pr.dot(state_weights(b))  # (k, n_dof, 2): p(0) and (D p)(0)/Ω
        p0 = x[:, :, 0]
        states = np.concatenate([p0, cp.s[:, None] * p0 + omega * x[:, :, 1]], axis=1)
        G = states.conj().dot(states.T).tolist()  # the Gram matrix of the states, unnormalised
        order = sorted(range(k), key=lambda j: (spread[j], abs(cent[j])))  # (np.lexsort's order: stable)
        scale = [1.0 / math.sqrt(G[j][j].real) if G[j][j].real > 0 else math.inf for j in order]
        if not cholesky_diagonal_above([[G[i][j] * si * sj for j, sj in zip(order, scale)]
                                         for i, si in zip(order, scale)], self.independence_tol):
            return None
        w = omega / b.subharmonic
        if near_pair(s, w):
            norms = np.sqrt(np.sum(states.real ** 2 + states.imag ** 2, axis=1))
            if collide(cp.s, w, states / norms[:, None]):
                return None
        return Pr

    def _low_starts(self, problem, omega, J, J1, J2):
        """The exponents the rule selects on the pencil truncated to the harmonics ``0..LOW·ν``,
        their factors padded to the full basis: a list of ``(s, p (n,))``."""
        b = problem.basis
        n_dof, H = problem.n_dof, b.n_freq
        low = min(H, LOW * b.subharmonic)
        ix = np.ix_(*(low_harmonics(n_dof, H, low),) * 2)
        s0, P0, _ = dense_eigen(J[ix], J1[ix], J2[ix], None, None, omega,
                                 False if _j2_inverse(problem, J2) is False else None)
        first = _selection(n_dof, low, b.orders[:low], omega, s0, P0, None, self.independence_tol,
                           self.window_margin)[0]
        starts = []
        for j in first:
            p = np.zeros((n_dof, 2 * H + 1), dtype=complex)
            p[:, :2 * low + 1] = P0[j].reshape(n_dof, 2 * low + 1)
            starts.append((s0[j], p.ravel()))
        return starts

    def _select(self, problem, omega, s, P, R):
        """The selection rule (module docstring) on eigenvalues ``s`` (k,) with periodic factors
        ``P`` (k, n) and internal-state factors ``R`` (or ``None``): ``(chosen, centroids,
        factors (k, n_dof, n_coef), clean)``; ``clean`` when step 2 alone filled the first window."""
        b = problem.basis
        return _selection(problem.n_dof, b.n_freq, b.orders, omega, s, P, R, self.independence_tol,
                          self.window_margin)

    def multipliers(self, problem, a, omega):
        return self.analyse(problem, a, omega).multipliers


def _selection(n_dof, H, orders, omega, s, P, R, independence_tol, window_margin):
    """:meth:`Hill._select` on a basis of ``H`` pairs of frequencies ``orders`` (H,) (units of Ω)."""
    m = 2 * n_dof + (0 if R is None else R.shape[1])
    k = P.shape[0]
    Pr = P.reshape(k, n_dof, 2 * H + 1)
    # Spectral centroid c and RMS harmonic index of each factor, from its coefficients directly
    # (hill_nearest.centroids).  The RMS index: among the copies of one exponent it is smallest
    # for the copy with |c| <= 1/2 (E[(n-k)²] = E[n²] - 2kc + k²), and it ranks wide-band
    # truncation artefacts last even when their centroid is 0 (every real eigenvector has c = 0 exactly).
    cent, spread = centroids(Pr, H)
    # Floquet state at τ = 0: Δ(0) = p(0), Δ'(0) = s p(0) + Ω D p(0), by one product.
    x = Pr.dot(_state_map(H, orders))  # (k, n_dof, 2): p(0) and (D p)(0)/Ω
    p0 = x[:, :, 0]
    states = np.concatenate([p0, s[:, None] * p0 + omega * x[:, :, 1]], axis=1)
    if R is not None:  # internal states of elements with memory: δσ(0)
        states = np.concatenate([states, R[:, :, 0] + R[:, :, 2::2].sum(axis=2)], axis=1)
    v = states.view(np.float64)
    scale = np.sqrt((v * v).sum(axis=1))
    states = states / np.where(scale > 0, scale, 1.0)[:, None]
    acent = np.abs(cent)
    order = np.lexsort((acent, spread)).tolist()
    acent = acent.tolist()
    chosen = []
    basis = []  # orthonormal rows spanning the accepted states

    def project_out(j):
        y = states[j]
        for q in basis:
            y = y - q * np.vdot(q, y)
        return y, math.sqrt(np.vdot(y, y).real)

    def accept(j, y=None, ny=None):
        chosen.append(j)
        if y is None:
            y, ny = project_out(j)
        if ny > 1e-14:
            basis.append(y / ny)

    # Every exponent has a copy with |c| <= 1/2 (copies' centroids differ by integers), so the
    # search starts in that window (plus a margin for truncation) and widens only if needed.
    window = 0.5 + window_margin
    greedy = True
    clean = False
    while len(chosen) < m:
        taken = set(chosen)
        pool = [j for j in order if acent[j] <= window and j not in taken]
        if greedy:
            for j in pool:
                if len(chosen) == m:
                    break
                y, ny = project_out(j)
                if ny > independence_tol:
                    accept(j, y, ny)
            taken = set(chosen)
            pool = [j for j in pool if j not in taken]
            greedy = False
            clean = len(chosen) == m
        # Step 3: a near-collision; complete with the most independent candidates.
        while len(chosen) < m and pool:
            j = max(pool, key=lambda i: project_out(i)[1])
            pool.remove(j)
            accept(j)
            logger.debug("hill: selection completed by step 3 (near-collision of multipliers)")
        if window > H + 1:
            break
        window += 1.0
    return np.asarray(chosen, dtype=int), cent, Pr, clean


_STATE_MAPS = {}


def _state_map(H, orders):
    """(2H + 1, 2), read-only, per (H, orders): the coefficients' weights in ``p(0)`` (1 on the
    mean and the cosines) and in ``(D p)(0)`` over Ω (the order on the sines)."""
    key = (H, np.asarray(orders, dtype=float).tobytes())
    W = _STATE_MAPS.get(key)
    if W is None:
        W = np.zeros((2 * H + 1, 2))
        W[0, 0] = 1.0
        W[2::2, 0] = 1.0
        W[1::2, 1] = orders
        W.setflags(write=False)
        _STATE_MAPS[key] = W
    return W


class _Hint:
    """Where the fast path keeps failing (a spectrum not resolved well enough for it, e.g. a stiff
    friction law's) it is skipped for a while:
    after ``FAILS`` failures in a row on one problem, the next ``SKIP`` points go straight to the
    dense solver, then it is tried again.  Only the cost depends on it: both paths give the same
    multipliers (tests/test_hill_nearest.py)."""

    FAILS, SKIP = 3, 16

    def __init__(self):
        self._state = weakref.WeakKeyDictionary()  # problem -> [failures in a row, points to skip]

    def try_on(self, problem):
        st = self._state.setdefault(problem, [0, 0])
        if st[1] > 0:
            st[1] -= 1
            return False
        return True

    def outcome(self, problem, decided):
        st = self._state.setdefault(problem, [0, 0])
        st[0] = 0 if decided else st[0] + 1
        if st[0] >= self.FAILS:
            st[:] = [0, self.SKIP]


_NEAREST = _Hint()

#: Harmonics (per ν) of the truncated pencil whose selected exponents start the refinement.
LOW = 3

#: Up to this many unknowns the dense solver is the cheaper (measured along the Duffing branch of
#: ``bench_core.py --hill``, load ~14: 17 unknowns, Nh = 8, dense 0.76 ms a point against 0.99
#: with the fast path deciding 57 of 58; 23 unknowns, Nh = 11, dense 1.26 against 0.93).
DENSE_MAX = 20

def _tangent_blocks(basis, forces):
    """``(T G_x E, T G_v E)`` (n_coef, n_coef) of one element's forces on ``basis``'s grid: the
    full tangents when given, else the product matrices of the per-sample partials."""
    nc = basis.n_coef
    K = basis.n_samples
    E = basis.to_time(np.eye(nc)).T  # (K, n_coef): synthesis

    def block(full, diag):
        if full is not None:
            return basis.to_frequency(np.asarray(full @ E, dtype=float).T).T
        if diag is not None:
            return basis.product_matrix(np.broadcast_to(np.asarray(diag, dtype=float), (K,)))
        return np.zeros((nc, nc))

    if forces.has_tangent:
        return block(forces.tangent_x, None), block(forces.tangent_v, None)
    return block(None, forces.d_x), block(None, forces.d_v)


def _memory_states(fine, samples, omega):
    """Per-sample linearisation of elements with a smooth hybrid law along the orbit.

    Returns ``{element index: dict}`` with the product matrices ``Px``, ``Pv`` (n_coef, n_coef)
    of ``f_x``, ``f_v``, ``Ps`` (n_s, n_coef, n_coef) of ``f_s``, ``Gx``, ``Gv`` (n_s, ...) of
    ``g_x``, ``g_v``, ``Gs`` (n_s, n_s, ...) of ``g_s``, and the direction ``w``; elements whose
    law switches (guards along the orbit) or gives no orbit states are left out (they keep the
    periodic tangent).
    """
    b = fine.basis
    out = {}
    for idx, ((x, v, forces), e) in enumerate(zip(samples, fine.elements)):
        if not getattr(e, "has_state", False) or getattr(e, "n_inputs", None) is not None:
            continue
        law = event_law(e)
        if not isinstance(law, StatefulLaw):
            continue
        grid = SampleGrid(b.time_samples(omega), omega, b.subharmonic, (b.n_samples, b.subharmonic))
        orbit = law.orbit(x, v, grid)
        if orbit is None:
            continue
        S, modes = (np.atleast_2d(np.asarray(o)) for o in orbit)
        K, ns = x.size, int(law.n_states)
        fx, fv = np.empty(K), np.empty(K)
        fs = np.empty((ns, K))
        gx, gv = np.empty((ns, K)), np.empty((ns, K))
        gs = np.empty((ns, ns, K))
        switching = False
        for k in range(K):
            mode = tuple(int(c) for c in modes[:, k])
            if law.guards(mode):
                switching = True
                break
            f = law.force(mode, float(x[k]), float(v[k]), S[:, k], float(grid.tau[k]), omega)
            r = law.rate(mode, float(x[k]), float(v[k]), S[:, k], float(grid.tau[k]), omega)
            fx[k], fv[k], fs[:, k] = f[1], f[2], f[3]
            gx[:, k], gv[:, k], gs[:, :, k] = r[1], r[2], np.atleast_2d(r[3])
        if switching:
            continue
        w = direction(e)
        out[idx] = {"w": w, "Px": b.product_matrix(fx), "Pv": b.product_matrix(fv), "Ps": b.product_matrix(fs),
                    "Gx": b.product_matrix(gx), "Gv": b.product_matrix(gv), "Gs": b.product_matrix(gs)}
    return out
