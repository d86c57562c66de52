"""Stage 8 of the data flow: Floquet stability of a periodic harmonic-balance solution.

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
import weakref
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp
from scipy.optimize import linear_sum_assignment

from . import _validate
from .elements import SampleGrid
from .errors import DeclarationError, HBError
from .orbit.hybrid import expm_batch as _expm_batch, variational_matrix
from .switching import StatefulLaw
# the extension point sits one layer down, where the plugin registry can check against it
from .stability_method import FloquetResult, StabilityMethod

__all__ = [
    "StabilityMethod",
    "Hill",
    "Monodromy",
    "Saltation",
    "FloquetResult",
    "stability_methods",
    "STABILITY_METHODS",
    "get_stability_method",
    "floquet",
    "classify_crossing",
    "compare_methods",
    "match_multipliers",
]

logger = logging.getLogger(__name__)


def check_local(problem, method):
    """Raise for a DLFT element; ``problem`` is an HBProblem or a System."""
    elements = problem.elements if hasattr(problem, "elements") else problem.nonlinearities
    for i, e in enumerate(elements):
        if e.uses_balance_force:
            raise DeclarationError(
                f"`stability`={method!r} needs local element laws f(x, x', τ), but nonlinearities[{i}] ({e!r}) "
                "uses the harmonic-balance balance force (a DLFT law: its force depends on the rest of the "
                "system, so the variational equation of the orbit is not defined by the element alone, and "
                "the set-valued stick/slip law needs saltation matrices at the switches): use "
                "`stability='saltation'` if the element declares its switching (Element.events()), or a "
                "regularised variant of the law (a local f(x, x', τ))."
            )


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
        from .orbit.harmonic import HBProblem  # lazy: keeps the stability stage independent of assembly

        b = problem.basis
        per[factor] = HBProblem(problem.system, b.with_samples(factor * b.n_samples))
    return per[factor]


def _exact_aft(problem):
    """True when every element reports an exact-AFT bound that the basis meets."""
    for e in problem.elements:
        r = e.required_samples(problem.basis)
        if r is None or r > problem.basis.n_samples:
            return False
    return True


def _complex_harmonics(p, basis):
    """Complex harmonics ``P_n``, n = −H..H, of real-layout coefficients p (..., n_coef) (complex)."""
    H = basis.n_freq
    out = np.zeros(p.shape[:-1] + (2 * H + 1,), dtype=complex)
    ps, pc = p[..., 1::2], p[..., 2::2]
    out[..., H] = p[..., 0]
    out[..., H + 1:] = 0.5 * (pc - 1j * ps)
    out[..., :H] = (0.5 * (pc + 1j * ps))[..., ::-1]
    return out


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
    """

    oversample: int = None
    independence_tol: float = 1e-2
    window_margin: float = 0.25
    tol: float = 1e-6
    name = "hill"

    def __post_init__(self):
        if self.oversample is not None:
            _validate.positive_int("oversample", self.oversample)
        _validate.finite_float("independence_tol", self.independence_tol, minimum=0.0, maximum=1.0)
        _validate.finite_float("tol", self.tol, minimum=0.0)

    def matrices(self, problem, a, omega):
        """``(J, J₁, J₂)`` of the quadratic eigenproblem, each (n, n)."""
        return self._matrices(problem, a, omega)[:3]

    def _matrices(self, problem, a, omega):
        check_local(problem, "hill")
        factor = self.oversample if self.oversample is not None else 1
        fine = _fine_problem(problem, int(factor))
        a = np.asarray(a, dtype=float).ravel()
        J = fine.jacobian(a, omega)
        if not isinstance(J, np.ndarray):  # sparse-mode HBProblem: Hill needs the dense matrix
            J = J.toarray()
        b = problem.basis
        nc = problem.n_coef
        s = problem.system
        if getattr(s, "is_sparse", False):
            s = s.dense()
        eye = np.eye(nc)
        D = b.derivative_matrix()
        J1 = np.kron(s.damping, eye) + 2.0 * omega * np.kron(s.mass, D)
        samples = fine.element_samples(a, omega)
        memory = _memory_states(fine, samples, omega)
        for idx, ((x, v, forces), e) in enumerate(zip(samples, fine.elements)):
            if getattr(e, "n_inputs", None) is not None:
                continue
            w = np.ones(1) if e.direction is None else np.asarray(e.direction, dtype=float)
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
        if getattr(fine, "_multi", None):  # elements with several inputs: W P(∂f/∂x') Wᵀ
            from .orbit.harmonic import multi_velocity_blocks

            blk = multi_velocity_blocks(fine, a, omega)
            if blk is not None:
                J1 += blk
        J2 = np.kron(s.mass, eye)
        return J, J1, J2, memory, D

    def eigen(self, problem, a, omega):
        """All Hill eigenvalues ``s`` (2n,) and periodic factors ``p̂`` (2n, n) (unselected)."""
        s, P, _ = self._eigen(problem, a, omega)
        return s, P

    def _eigen(self, problem, a, omega):
        J, J1, J2, memory, D = self._matrices(problem, a, omega)
        if memory:
            return _augmented_eigen(J, J1, J2, memory, D, omega)
        n = J.shape[0]
        Z = np.zeros((n, n))
        I = np.eye(n)
        try:
            # M invertible (the usual case): a standard eigenproblem is faster and better scaled.
            J2inv = np.linalg.inv(J2)
            A = np.block([[Z, I], [-J2inv @ J, -J2inv @ J1]])
            s, V = np.linalg.eig(A)
        except np.linalg.LinAlgError:
            A = np.block([[Z, I], [-J, -J1]])
            B = np.block([[I, Z], [Z, J2]])
            s, V = scipy.linalg.eig(A, B)
            keep = np.isfinite(s)
            s, V = s[keep], V[:, keep]
        P = V[:n].T
        norms = np.linalg.norm(P, axis=1)
        P = P / np.where(norms > 0, norms, 1.0)[:, None]
        return s, P, None

    def analyse(self, problem, a, omega):
        s, P, R = self._eigen(problem, a, omega)
        b = problem.basis
        n_dof = problem.n_dof
        m = 2 * n_dof + (0 if R is None else R.shape[1])
        H = b.n_freq
        Pr = P.reshape(P.shape[0], n_dof, b.n_coef)
        C = _complex_harmonics(Pr, b)  # (2n, n_dof, 2H+1)
        w = np.sum(np.abs(C) ** 2, axis=1)
        idx = np.arange(-H, H + 1)
        wsum = np.maximum(w.sum(axis=1), 1e-300)
        cent = (w @ idx) / wsum
        # RMS harmonic index: among the copies of one exponent it is smallest for the copy with
        # |c| <= 1/2 (E[(n-k)²] = E[n²] - 2kc + k²), and it ranks wide-band truncation artefacts
        # last even when their centroid is 0 (every real eigenvector has c = 0 exactly).
        spread = np.sqrt((w @ idx**2) / wsum)
        # Floquet state at τ = 0: Δ(0) = p(0), Δ'(0) = s p(0) + Ω D p(0).
        p0 = Pr[:, :, 0] + Pr[:, :, 2::2].sum(axis=2)
        dp0 = omega * (Pr[:, :, 1::2] @ b.orders)
        states = np.concatenate([p0, s[:, None] * p0 + dp0], axis=1)
        if R is not None:  # internal states of elements with memory: δσ(0)
            states = np.concatenate([states, R[:, :, 0] + R[:, :, 2::2].sum(axis=2)], axis=1)
        scale = np.linalg.norm(states, axis=1)
        states = states / np.where(scale > 0, scale, 1.0)[:, None]
        order = np.lexsort((np.abs(cent), spread))
        chosen = []
        Q = np.zeros((m, 0), dtype=complex)

        def residual(j):
            y = states[j]
            return float(np.linalg.norm(y - Q @ (Q.conj().T @ y))) if Q.shape[1] else float(np.linalg.norm(y))

        def accept(j):
            nonlocal Q
            chosen.append(j)
            y = states[j] - Q @ (Q.conj().T @ states[j]) if Q.shape[1] else states[j]
            ny = np.linalg.norm(y)
            if ny > 1e-14:
                Q = np.concatenate([Q, (y / ny)[:, None]], axis=1)

        # Every exponent has a copy with |c| <= 1/2 (copies' centroids differ by integers), so the
        # search starts in that window (plus a margin for truncation) and widens only if needed.
        window = 0.5 + self.window_margin
        greedy = True
        while len(chosen) < m:
            pool = [j for j in order if abs(cent[j]) <= window and j not in chosen]
            if greedy:
                for j in pool:
                    if len(chosen) == m:
                        break
                    if residual(j) > self.independence_tol:
                        accept(j)
                pool = [j for j in pool if j not in chosen]
                greedy = False
            # Step 3: a near-collision; complete with the most independent candidates.
            while len(chosen) < m and pool:
                j = max(pool, key=residual)
                pool.remove(j)
                accept(j)
                logger.debug("hill: selection completed by step 3 (near-collision of multipliers)")
            if window > H + 1:
                break
            window += 1.0
        chosen = np.asarray(chosen, dtype=int)
        T = b.period(omega)
        mu = np.exp(s[chosen] * T)
        return self._result(problem, omega, mu, centroids=cent[chosen], modes=Pr[chosen], raw=s[chosen])

    def multipliers(self, problem, a, omega):
        return self.analyse(problem, a, omega).multipliers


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
        law = e.events()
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
        w = np.ones(1) if e.direction is None else np.asarray(e.direction, dtype=float)
        out[idx] = {"w": w, "Px": b.product_matrix(fx), "Pv": b.product_matrix(fv), "Ps": b.product_matrix(fs),
                    "Gx": b.product_matrix(gx), "Gv": b.product_matrix(gv), "Gs": b.product_matrix(gs)}
    return out


def _augmented_eigen(J, J1, J2, memory, D, omega):
    """Hill with the internal states of elements with memory (see the module docstring).

    Returns ``(s, P, R)``: eigenvalues, periodic factors ``p̂`` (k, n) and internal-state factors
    (k, n_states, n_coef), jointly normalised."""
    N = J.shape[0]
    nc = D.shape[0]
    blocks = list(memory.values())
    ns = sum(blk["Ps"].shape[0] for blk in blocks)
    Ns = ns * nc
    Fr = np.zeros((N, Ns))
    Gp = np.zeros((Ns, N))
    Gu = np.zeros((Ns, N))
    Gs = np.zeros((Ns, Ns))
    PD = omega * D
    o = 0
    for blk in blocks:
        w = blk["w"]
        k = blk["Ps"].shape[0]
        for i in range(k):
            ri = slice((o + i) * nc, (o + i + 1) * nc)
            Fr[:, ri] += np.kron(w[:, None], blk["Ps"][i])
            Gp[ri] += np.kron(w[None, :], blk["Gx"][i] + blk["Gv"][i] @ PD)
            Gu[ri] += np.kron(w[None, :], blk["Gv"][i])
            for j in range(k):
                Gs[ri, (o + j) * nc:(o + j + 1) * nc] += blk["Gs"][i, j]
            Gs[ri, ri] -= PD
        o += k
    J2inv = np.linalg.inv(J2)
    A = np.zeros((2 * N + Ns, 2 * N + Ns))
    A[:N, N:2 * N] = np.eye(N)
    A[N:2 * N, :N] = -J2inv @ J
    A[N:2 * N, N:2 * N] = -J2inv @ J1
    A[N:2 * N, 2 * N:] = -J2inv @ Fr
    A[2 * N:, :N] = Gp
    A[2 * N:, N:2 * N] = Gu
    A[2 * N:, 2 * N:] = Gs
    s, V = np.linalg.eig(A)
    P = V[:N].T
    R = V[2 * N:].T
    norms = np.sqrt(np.linalg.norm(P, axis=1) ** 2 + np.linalg.norm(R, axis=1) ** 2)
    norms = np.where(norms > 0, norms, 1.0)[:, None]
    return s, P / norms, (R / norms).reshape(-1, ns, nc)


# --------------------------------------------------------------------------------------------
# Monodromy
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Monodromy(StabilityMethod):
    """Floquet multipliers from the monodromy matrix integrated along the HB orbit.

    Parameters
    ----------
    n_steps : int or None
        Magnus steps per response period; default ``max(1024, 64·H)`` rounded up to a multiple of
        ``8·ν`` (so that steps end where piecewise-constant loads of period ``2π/Ω·κ`` usually jump:
        at quarters, halves and eighths of the load period).
    integrator : {'magnus', 'solve_ivp'}
        Fourth-order Magnus (default) or adaptive ``scipy.integrate.solve_ivp``.
    method, rtol, atol : str, float, float
        Options of ``solve_ivp``.
    tol : float
        Stability tolerance on ``|μ|``.
    """

    n_steps: int = None
    integrator: str = "magnus"
    method: str = "DOP853"
    rtol: float = 1e-11
    atol: float = 1e-12
    tol: float = 1e-6
    name = "monodromy"

    def __post_init__(self):
        if self.n_steps is not None:
            _validate.positive_int("n_steps", self.n_steps)
        _validate.one_of("integrator", self.integrator, {"magnus", "solve_ivp"})

    def _steps(self, basis):
        if self.n_steps is not None:
            return int(self.n_steps)
        base = 8 * basis.subharmonic
        n = max(1024, 64 * basis.n_freq)
        return int(-(-n // base) * base)

    def system_matrix(self, problem, a, omega, tau):
        """``A(τ)`` of the variational equation at times ``tau`` (m,), shape (m, 2n_dof, 2n_dof)."""
        b = problem.basis
        s = problem.system
        n = problem.n_dof
        A_coef = problem.unpack(a)
        tau = np.asarray(tau, dtype=float)
        phase = omega * tau / b.subharmonic
        q = b.evaluate(A_coef, phase)  # (n_dof, m)
        qd = omega * b.evaluate(b.differentiate(A_coef), phase)
        Kt = np.broadcast_to(s.stiffness, (tau.size, n, n)).copy()
        Ct = np.broadcast_to(s.damping, (tau.size, n, n)).copy()
        grid = SampleGrid(tau, float(omega), b.subharmonic, None)
        for e in problem.elements:
            if getattr(e, "n_inputs", None) is not None and hasattr(e, "evaluate_inputs"):
                W = np.asarray(e.directions, dtype=float)  # several inputs: W (∂f/∂x) Wᵀ per sample
                mf = e.evaluate_inputs(W.T @ q, W.T @ qd, grid)
                for part, target in ((mf.d_x, Kt), (mf.d_v, Ct)):
                    if part is not None:
                        target += np.einsum("ai,ijk,bj->kab", W, np.asarray(part, dtype=float), W)
                continue
            w = np.ones(1) if e.direction is None else np.asarray(e.direction, dtype=float)
            forces = e.evaluate(w @ q, w @ qd, grid)
            ww = np.outer(w, w)
            if forces.d_x is not None:
                Kt += np.asarray(forces.d_x, dtype=float)[:, None, None] * ww
            if forces.d_v is not None:
                Ct += np.asarray(forces.d_v, dtype=float)[:, None, None] * ww
        return variational_matrix(np.linalg.inv(s.mass), Kt, Ct)

    def matrix(self, problem, a, omega):
        """The monodromy matrix ``Φ(T)``, shape (2n_dof, 2n_dof)."""
        check_local(problem, "monodromy")
        a = np.asarray(a, dtype=float).ravel()
        T = problem.basis.period(omega)
        m = 2 * problem.n_dof
        if self.integrator == "solve_ivp":
            def rhs(t, y):
                A = self.system_matrix(problem, a, omega, np.array([t]))[0]
                return (A @ y.reshape(m, m)).ravel()

            sol = solve_ivp(rhs, (0.0, T), np.eye(m).ravel(), method=self.method, rtol=self.rtol,
                            atol=self.atol)
            if not sol.success:
                raise RuntimeError(f"monodromy: solve_ivp failed: {sol.message}")
            return sol.y[:, -1].reshape(m, m)
        N = self._steps(problem.basis)
        h = T / N
        c = np.array([0.5 - np.sqrt(3) / 6, 0.5 + np.sqrt(3) / 6])
        t0 = np.arange(N) * h
        A = self.system_matrix(problem, a, omega, (t0[:, None] + c * h).ravel()).reshape(N, 2, m, m)
        A1, A2 = A[:, 0], A[:, 1]
        Om = 0.5 * h * (A1 + A2) + (np.sqrt(3) / 12.0) * h**2 * (A2 @ A1 - A1 @ A2)
        E = _expm_batch(Om)
        Phi = np.eye(m)
        for k in range(N):
            Phi = E[k] @ Phi
        return Phi

    def multipliers(self, problem, a, omega):
        return np.linalg.eigvals(self.matrix(problem, a, omega))


# --------------------------------------------------------------------------------------------
# Saltation (exact non-smooth orbits)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Saltation(StabilityMethod):
    """Floquet multipliers of the *exact* orbit: event-driven monodromy with saltation matrices.

    The HB solution seeds :func:`hbcore.refine` (shooting on the Filippov period map); the
    multipliers are the eigenvalues of its monodromy matrix, which carries a saltation matrix at
    every switch and the constrained (reduced) dynamics during stick (``docs/refine.md``).  The
    method for laws HB only approximates — set-valued friction, DLFT elements that declare their
    switching (``Element.events()``); for smooth laws it equals Hill and monodromy.

    Parameters
    ----------
    rtol, atol : float
        Integrator tolerances of the shooting.
    tol : float
        Stability tolerance on ``|μ|``.
    """

    rtol: float = 1e-10
    atol: float = 1e-12
    tol: float = 1e-6
    name = "saltation"
    local = False

    def analyse(self, problem, a, omega):
        from .orbit import refine  # lazy: the orbit layer sits above the stability stage
        from .results import Solution

        coef = np.asarray(a, dtype=float).reshape(problem.n_dof, problem.n_coef)
        seed = Solution(omega=float(omega), coefficients=coef, basis=problem.basis, success=True,
                        status="CONVERGED", message="seed", problem=problem)
        r = refine(seed, rtol=self.rtol, atol=self.atol, stability_tol=self.tol)
        if not r.success:
            raise HBError(f"saltation: the exact orbit was not found at Ω={omega:g}: {r.message}")
        out = self._result(problem, omega, np.asarray(r.multipliers, dtype=complex))
        if r.status != "CONVERGED":
            out = replace(out, message=r.message)
        return out

    def multipliers(self, problem, a, omega):
        return self.analyse(problem, a, omega).multipliers


def _switching_only(problem):
    """True when every element without a local law declares its switching (exact-law systems)."""
    elements = problem.elements if hasattr(problem, "elements") else problem.nonlinearities
    nonlocal_ = [e for e in elements if e.uses_balance_force]
    return bool(nonlocal_) and all(e.events() is not None for e in nonlocal_)


def _sliders(problem):
    """Indices of the elements with memory that declare a hybrid law that switches (sliders)."""
    elements = problem.elements if hasattr(problem, "elements") else problem.nonlinearities
    out = []
    for i, e in enumerate(elements):
        if getattr(e, "has_state", False):
            law = e.events()
            if isinstance(law, StatefulLaw) and law.switching:
                out.append(i)
    return out


def _switching_memory(problem):
    """True when an element with memory declares a hybrid law that switches (a slider).

    Hill's and the monodromy method's linearisation of such an element (its periodic tangent,
    or the per-sample stick/slip stiffness) does not describe a decaying perturbation: on the
    2-DOF Jenkins case at Ω = 24.5 Hill gives max|μ| = 0.861 at every Nh, the exact orbit's
    saltation-corrected monodromy 0.769 (``docs/stability.md``)."""
    return bool(_sliders(problem))


def approximation_note(problem, method):
    """Why ``method``'s multipliers are only approximate for ``problem``, or ``''`` when they are not.

    A local method (Hill, monodromy) is approximate on a system with a slider (see
    :func:`floquet`, which routes such systems to ``'saltation'``).  Continuation keeps the
    method it is given and reports the approximation with this text (a
    :class:`~hbcore.StabilityWarning` and the branch's ``message``).

    Parameters
    ----------
    problem : HBProblem or System
    method : StabilityMethod or None

    Returns
    -------
    str
    """
    if method is None or not getattr(method, "local", True):
        return ""
    idx = _sliders(problem)
    if not idx:
        return ""
    elements = problem.elements if hasattr(problem, "elements") else problem.nonlinearities
    which = ", ".join(f"nonlinearities[{i}] ({type(elements[i]).__name__})" for i in idx)
    name = method.name or type(method).__name__
    # measured on the contact plugin's 2-DOF Jenkins branch, Ω = 24-28, Nh = 7 (docs/stability.md)
    return (f"stability={name!r} is approximate on this system: {which} is a slider (memory with a "
            f"switching law), which {name!r} linearises by its periodic tangent; that does not follow a "
            "decaying perturbation (2-DOF Jenkins: Hill max|μ| 0.86-0.88 against the exact orbit's "
            "0.65-1.0), so the stability flags and bifurcations are qualitative; "
            "stability='saltation' gives the exact orbit's multipliers (~2 s a point)")


# --------------------------------------------------------------------------------------------
# Registry and drivers
# --------------------------------------------------------------------------------------------

#: Built-in stability methods by name.  The registry proper is the plugin hook
#: ``hbcore_register_stability_methods`` (hbcore's own plugin registers these three); names
#: added to this dict still resolve, for code written before the hook.
STABILITY_METHODS = {"hill": Hill, "monodromy": Monodromy, "saltation": Saltation}


def stability_methods(pm=None):
    """All registered stability methods, ``{name: StabilityMethod subclass}`` (hook + built-ins)."""
    from .plugins import get_registry  # lazy: plugins import hbcore's own modules

    out = dict(STABILITY_METHODS)
    try:
        out.update(get_registry("stability_methods", pm))
    except HBError:
        logger.warning("stability methods: plugin registry unavailable; using the built-ins")
    return out


def get_stability_method(spec, name="stability"):
    """A :class:`StabilityMethod` instance from a name, a subclass or an instance.

    Names are looked up in the ``stability_methods`` registry (:func:`stability_methods`).
    ``name`` is the caller's argument, quoted in the error (``floquet`` calls it ``method``).

    Raises
    ------
    ValueError
        For an unknown name or another type.
    """
    if isinstance(spec, StabilityMethod):
        return spec
    if isinstance(spec, type) and issubclass(spec, StabilityMethod):
        return spec()
    if isinstance(spec, str):
        methods = STABILITY_METHODS if spec in STABILITY_METHODS else stability_methods()
        if spec in methods:
            return methods[spec]()
        raise ValueError(
            f"`{name}` must be one of {sorted(methods)} or a StabilityMethod subclass/instance, got {spec!r}."
        )
    raise ValueError(
        f"`{name}` must be one of {sorted(STABILITY_METHODS)} or a StabilityMethod subclass/instance, "
        f"got {spec!r}."
    )


def floquet(problem, a, omega, *, method="hill"):
    """Floquet multipliers of the periodic solution ``a`` of ``problem`` at ``omega``.

    Parameters
    ----------
    problem : HBProblem
    a : array_like, shape (n_dof·n_coef,) or (n_dof, n_coef)
        Coefficients of a (converged) periodic solution.
    omega : float
    method : str, StabilityMethod subclass or instance
        ``'hill'`` (default) or ``'monodromy'`` (see the module docstring).  Systems with
        exact set-valued elements or with sliders (elements with memory whose hybrid law
        switches, e.g. Jenkins) go to ``'saltation'`` (the exact orbit's multipliers) instead.

    Returns
    -------
    FloquetResult

    Examples
    --------
    >>> import numpy as np, hbcore
    >>> sys = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 1.0}})
    >>> sol = hbcore.solve(sys, 0.8, hbcore.FourierBasis(3))
    >>> fl = hbcore.floquet(sol.problem, sol.coefficients, sol.omega)
    >>> bool(fl.stable), bool(abs(abs(fl.multipliers[0]) - np.exp(-0.05 * fl.period)) < 1e-12)
    (True, True)
    """
    m = get_stability_method(method, name="method")
    if getattr(m, "local", True) and (_switching_only(problem) or _switching_memory(problem)):
        # exact set-valued laws and sliders have no local variational equation along the HB
        # orbit: the exact orbit's monodromy with saltation matrices is the defined answer
        logger.debug("floquet: %s needs local laws; using 'saltation' for the switching elements", m.name)
        m = Saltation(tol=m.tol)
    omega = _validate.frequency("omega", omega)
    a = np.asarray(a, dtype=float).ravel()
    if a.size != problem.n_unknowns:
        raise ValueError(f"`a` must have {problem.n_unknowns} entries, got {a.size}.")
    return m.analyse(problem, a, omega)


def match_multipliers(mu, ref):
    """Pair two multiplier sets optimally (min total distance); returns ``(mu[i], ref[j])`` reordered."""
    mu = np.asarray(mu, dtype=complex)
    ref = np.asarray(ref, dtype=complex)
    cost = np.abs(mu[:, None] - ref[None, :])
    i, j = linear_sum_assignment(cost)
    return mu[i], ref[j]


def compare_methods(problem, a, omega, *, methods=("hill", "monodromy")):
    """Self-check: the largest distance between the multipliers of two methods at one point.

    Returns
    -------
    (float, FloquetResult, FloquetResult)
        ``max|μ_hill − μ_monodromy|`` after optimal pairing, and both results.
    """
    r1 = floquet(problem, a, omega, method=methods[0])
    r2 = floquet(problem, a, omega, method=methods[1])
    m1, m2 = match_multipliers(r1.multipliers, r2.multipliers)
    return float(np.max(np.abs(m1 - m2))), r1, r2


def classify_crossing(mu_before, mu_after, *, tol=1e-6):
    """Name the change of stability between two consecutive multiplier sets.

    The number of multipliers outside the unit circle changes by an odd number when a real
    multiplier crosses: ``'fold'`` when it crosses at ``+1`` (a saddle-node, or a branch point),
    ``'period_doubling'`` at ``−1``.  An even change with a complex crossing multiplier is a
    ``'neimark_sacker'`` (a complex pair crosses).  ``None`` when the count does not change.

    Parameters
    ----------
    mu_before, mu_after : array_like of complex, shape (m,)

    Returns
    -------
    (str or None, complex)
        The kind and the crossing multiplier (the one of the more unstable set closest to the
        unit circle from outside).
    """
    a = np.asarray(mu_before, dtype=complex)
    b = np.asarray(mu_after, dtype=complex)
    na = int(np.sum(np.abs(a) > 1 + tol))
    nb = int(np.sum(np.abs(b) > 1 + tol))
    if na == nb:
        return None, complex("nan")
    more = b if nb > na else a
    out = more[np.abs(more) > 1 + tol]
    mu = out[np.argmin(np.abs(out))]
    diff = abs(nb - na)
    if diff % 2 == 1 or abs(mu.imag) <= 1e-3 * abs(mu):
        kind = "fold" if mu.real > 0 else "period_doubling"
    else:
        kind = "neimark_sacker"
    return kind, complex(mu)
