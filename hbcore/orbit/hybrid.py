"""Layer: orbit.  The event-driven (Filippov) vector field of a system, its modes and events.

The system ``M q'' + C q' + K q + Σ_smooth w f(wᵀq, wᵀq', τ) + Σ_switching w_e f_e = p(τ)`` is
integrated in first-order form ``y = (q, q')``, ``y' = F_m(τ, y)``, where the *mode* ``m`` holds
one entry per switching element (:class:`hbcore.switching.SwitchingLaw`): ``+1`` / ``−1`` while it
slips on that branch, ``0`` while it sticks.  With ``W_S`` the directions of the sticking
elements, the sliding (constrained) dynamics keep ``W_Sᵀq'' = 0`` by the forces

    λ = G⁻¹ W_Sᵀ M⁻¹ r,   G = W_Sᵀ M⁻¹ W_S,   q'' = M⁻¹ (r − W_S λ),

``r`` being everything else (forcing, linear part, smooth and slipping elements).  Events:

* a slipping element reaches ``v_e = wᵀq' = 0``: the stick force ``λ_e`` it would need decides —
  inside its interval ``[f₋, f₊]`` it sticks, above (below) it slips on ``+`` (``−``);
* a sticking element's ``λ_e`` reaches an end of its interval: it slips towards that end;
* a time break of a law (pulse edge): the sticking elements are re-checked.

Elements **with internal state** (:class:`hbcore.switching.StatefulLaw`, e.g. a Jenkins slider)
extend the state to ``y = (q, q', s)``: each state component is in a mode of its own (slider:
stick / slip), its force and rate ``s'`` are smooth in a mode, and its guards ``h(x, v, s, τ)``
(slider: ``|kt(x − y_s)|`` reaching the slip force, the velocity reversing) are terminal events;
at a guard the law's reset maps the state and the monodromy matrix jumps by
``S = R_y + (F⁺ − R_y F⁻)∇hᵀ/(∇hᵀF⁻ + ∂h/∂τ)`` (:func:`hbcore.switching.hybrid_saltation`).
Memoryless elements with several inputs (:class:`hbcore.MultiInputElement`, ``W`` of shape
(n, m)) act as ``W f(Wᵀq, Wᵀq', τ)`` with the Jacobian blocks ``W (∂f/∂x) Wᵀ``.

Every element's force and partials in a mode come from the one element assembly
(:mod:`hbcore.orbit.assembly`): each element is a *term* built by its kind
(:meth:`~hbcore.orbit.assembly.ElementKind.hybrid_term`: memoryless, switching or stateful), and
:class:`HybridSystem` only composes the terms with the linear part, the constrained stick dynamics
below and the modes; :mod:`hbcore.orbit.flow` locates the events and applies the saltation.

Perturbations follow ``Φ' = A_m(τ) Φ`` (the variational matrix of :func:`variational_matrix`,
projected by the constraint while sticking) and jump by the saltation matrix at every switch:
``S = I + (F⁺ − F⁻) nᵀ / (nᵀF⁻)`` with ``n = (0, w_e)`` for ``v_e = 0`` (a reversal, or the entry
into stick, where it projects the perturbation onto the surface); ``S = I`` at a stick exit (the
field is continuous there: the exit is tangential) and at a fixed-time break.

Assumptions (stated in ``docs/refine.md``): no state jumps (no impacts); stick exits are found
by sign changes at step ends, the step being bounded by the laws' time bandwidth while a contact
sticks; sticking directions are linearly independent (``G`` invertible); the decision at an event
treats the switching elements one at a time (the others keep their mode) and then releases any
sticking element whose force leaves its interval — no linear complementarity problem is solved.
"""

import math

import numpy as np

from ..elements import SampleGrid
from ..errors import DeclarationError
from .assembly import hybrid_terms, sampled_forces
from .flow import PeriodFlow, ZenoError, expm_batch

__all__ = ["HybridSystem", "PeriodFlow", "ZenoError", "expm_batch", "inverse_mass", "variational_matrix"]


def inverse_mass(mass):
    """``M⁻¹`` for the first-order form; a singular ``M`` (a massless DOF) is refused clearly.

    Raises
    ------
    DeclarationError
        When ``M`` is singular.
    """
    M = np.asarray(mass, dtype=float)
    # A singular M (a massless DOF) has no first-order form y' = F(τ, y): refuse it clearly.
    if np.linalg.matrix_rank(M) < M.shape[0]:
        raise DeclarationError(
            f"`system.mass` is singular (rank {np.linalg.matrix_rank(M)} < n_dof = {M.shape[0]}); time "
            "integration needs an invertible mass matrix. Give every DOF a mass (harmonic balance, "
            "hbcore.solve, accepts a singular M)."
        )
    return np.linalg.inv(M)


def variational_matrix(Minv, stiffness, damping, projector=None):
    """``A = [[0, I], [−P M⁻¹ K_t, −P M⁻¹ C_t]]`` of the variational equation ``Φ' = AΦ``.

    The one construction of A(τ) in hbcore (time-domain shooting, monodromy along an HB orbit,
    event-driven refinement).

    Parameters
    ----------
    Minv : ndarray, shape (n, n)
    stiffness, damping : ndarray, shape (n, n) or (m, n, n)
        Tangent stiffness ``K + Σ w wᵀ ∂f/∂x`` and damping ``C + Σ w wᵀ ∂f/∂x'``, one or a stack.
    projector : ndarray, shape (n, n), optional
        ``P = I − M⁻¹W G⁻¹Wᵀ`` while contacts stick (constrained dynamics); default ``I``.

    Returns
    -------
    ndarray, shape (2n, 2n) or (m, 2n, 2n)
    """
    Kt = np.asarray(stiffness, dtype=float)
    Ct = np.asarray(damping, dtype=float)
    n = Minv.shape[0]
    B = Minv if projector is None else projector @ Minv
    out = np.zeros(Kt.shape[:-2] + (2 * n, 2 * n))
    out[..., :n, n:] = np.eye(n)
    out[..., n:, :n] = -B @ Kt
    out[..., n:, n:] = -B @ Ct
    return out


def _zero_limit(law, tau, omega):
    """The limit of a law given as a series (:meth:`~hbcore.CoulombSwitching.limit_harmonics`) is
    zero on the piece of ``tau``: a slipping element's force ``side·F`` is zero all along it."""
    if not getattr(law, "piecewise_harmonic", False):
        return False
    c0, _, a, b = law.limit_harmonics(tau, omega)
    return c0 == 0.0 and not np.any(a) and not np.any(b)


class HybridSystem:
    """First-order Filippov form of a system at one frequency.

    Parameters
    ----------
    system : System
    omega : float
    subharmonic : int
    laws : {'exact', 'declared'}
        ``'exact'``: elements that declare switching are integrated by their set-valued law
        (also a regularised ``sign`` law); ``'declared'``: each element's own time-domain law,
        switching only where there is none.

    Raises
    ------
    DeclarationError
        An element with neither a time-domain law nor declared switching (``events()``), or a
        switching element without a direction in a multi-DOF system.
    """

    def __init__(self, system, omega, subharmonic=1, *, laws="exact"):
        if laws not in ("exact", "declared"):
            raise ValueError(f"`laws` must be 'exact' or 'declared', got {laws!r}.")
        if getattr(system, "is_sparse", False):
            system = system.dense()
        self.system = system
        self.omega = float(omega)
        self.subharmonic = int(subharmonic)
        self.period = 2.0 * math.pi * self.subharmonic / self.omega
        n = self.n = system.n_dof
        self.M, self.C, self.K = system.mass, system.damping, system.stiffness
        self.Minv = inverse_mass(self.M)
        # the terms of the elements, from the one assembly (each element's kind builds its own)
        terms = hybrid_terms(system.nonlinearities, n, laws=laws)
        groups = {"pointwise": [], "switching": [], "stateful": []}
        for term in terms:
            groups[term.role].append(term)
        #: the switching (SwitchingTerm) and stateful (StatefulTerm) terms, in the mode tuple's order
        self.switching, self.stateful = groups["switching"], groups["stateful"]
        #: the memoryless terms with several inputs and with one (PointwiseTerm)
        self.multi = [t for t in groups["pointwise"] if t.multi]
        self.smooth = [t for t in groups["pointwise"] if not t.multi]
        self.n_switching = len(self.switching)
        n_states = 0
        for j, term in enumerate(self.switching):
            term.place(j)
        for term in self.stateful:
            term.place(2 * n + n_states, self.n_switching + n_states)
            n_states += term.n_states
        #: state size: (q, q') and the internal states of the stateful elements
        self.n_states = n_states
        self.dim = 2 * n + n_states
        #: the pointwise laws (several-input ones, then the smooth ones) for the one assembly
        self._pointwise_terms = self.multi + self.smooth
        self._pointwise = [t.entry for t in self._pointwise_terms]
        #: the mode-dependent terms, in the order their forces are added
        self._mode_terms = self.stateful + self.switching
        self._modes_cache = {}
        self._branches_constant = not self.multi and not self.stateful and all(
            getattr(t.law, "state_independent", False) for t in self.switching)
        self.W = np.stack([t.w for t in self.switching], axis=1) if self.switching else np.zeros((n, 0))
        self.MW = self.Minv @ self.W
        self._set_forcing(system.forcing)
        T = self.period
        br = {0.0}
        for t in self.switching:
            for b in np.atleast_1d(t.law.time_breaks(self.omega, T)):
                b = float(b) % T
                if 1e-12 * T < b < T * (1 - 1e-12):
                    br.add(b)
        self.breaks = np.array(sorted(br) + [T])
        orders = [abs(k) for k, _ in self.sin_terms + self.cos_terms] or [self.omega]
        top = max(max(orders), max([t.law.bandwidth(self.omega) for t in self.switching] or [0.0]))
        # While a contact sticks the state barely moves and the solver's steps grow: bound them so
        # that the exit condition (driven by p(τ) and the limit) is sampled ~16x per its period.
        self.stick_max_step = min(T / 16, 2 * math.pi / (16 * top)) if top > 0 else T / 16
        #: no smooth elements and state-independent branches: A(τ) is constant within a mode
        self.linear_modes = not self.smooth and self._branches_constant and not self.multi and not self.stateful
        self.affine_states = self._only_affine_states()
        #: ... and limits constant (or series) between breaks, or only affine sliders: closed-form segments
        self.closed_form = self.affine_states or (self.linear_modes and all(
            getattr(t.law, "piecewise_constant", False) or getattr(t.law, "piecewise_harmonic", False) for t in self.switching))

    def _only_affine_states(self):
        """The only nonlinear elements are stateful laws affine in every mode (sliders,
        ``StatefulLaw.affine``): each segment is linear time-invariant in ``(q, q', s)``."""
        return (bool(self.stateful) and not self.smooth and not self.multi and not self.switching
                and all(getattr(t.law, "affine", False) for t in self.stateful))

    def _set_forcing(self, f):
        """The harmonic forcing terms of ``system.forcing`` ``f`` as frequency/amplitude arrays."""
        n = self.n
        self.sin_terms = [(float(k) * self.omega, np.asarray(a, dtype=float)) for k, a in f["sin"].items()]
        self.cos_terms = [(float(k) * self.omega, np.asarray(a, dtype=float)) for k, a in f["cos"].items()]
        self.const_force = np.broadcast_to(np.asarray(f["const"], dtype=float), (n,)).copy()
        self.w_sin = np.array([wk for wk, _ in self.sin_terms])
        self.amp_sin = np.stack([np.broadcast_to(a, (n,)) for _, a in self.sin_terms], axis=1) if self.sin_terms else None
        self.w_cos = np.array([wk for wk, _ in self.cos_terms])
        self.amp_cos = np.stack([np.broadcast_to(a, (n,)) for _, a in self.cos_terms], axis=1) if self.cos_terms else None

    def local_inputs(self, k, y):
        """``(x, v)`` of stateful law ``k`` at state ``y``: floats (one input) or (m,) arrays."""
        return self.stateful[k].inputs(y)

    def law_guard(self, k, mode, key, y, t):
        """``(h, ∂h/∂x (m,), ∂h/∂v (m,), ∂h/∂s (n_s,), ∂h/∂τ)`` of guard ``key`` of law ``k``."""
        return self.stateful[k].guard(mode, key, y, self.law_time(t), self.omega)

    def guard_gradient(self, k, mode, key, y, t):
        """``(h, ∇h (dim,), ∂h/∂τ)`` of guard ``key`` of stateful law ``k`` at the state ``y`` (dim,)."""
        return self.stateful[k].guard_gradient(mode, key, y, self.law_time(t), self.omega, self.dim)

    def reset(self, k, mode, key, y, t, *, jac=True):
        """``(new law modes, y⁺, ∂y⁺/∂y or None)`` after guard ``key`` of stateful law ``k`` fired."""
        return self.stateful[k].reset(mode, key, y, self.law_time(t), self.omega, jac=jac)

    def state_modes(self, modes, k):
        """Mode tuple of stateful element ``k`` inside the full mode tuple."""
        return tuple(modes[self.stateful[k].modes])

    def with_state_modes(self, modes, k, new):
        sl = self.stateful[k].modes
        return tuple(modes[:sl.start]) + tuple(int(c) for c in new) + tuple(modes[sl.stop:])

    # ------------------------------------------------------------------ fields
    #: The piece ``[b_k, b_{k+1}]`` between time breaks being integrated (set by PeriodFlow).
    piece = None

    def law_time(self, t):
        # Laws that jump at a break are evaluated inside the current piece: the integrator's last
        # stage sits exactly on the break and must see this piece's value, not the next one's.
        if self.piece is None:
            return t
        a, b = self.piece
        d = 1e-12 * self.period
        return min(max(t, a + d), b - d)

    def interval(self, j, x, t):
        """Stick interval ``(lo, hi)`` of switching element ``j`` at local coordinate ``x``."""
        return self.switching[j].law.stick_interval(x, self.law_time(t), self.omega)

    def forcing(self, t):
        """``p(τ)``, shape (n,)."""
        p = self.const_force + self.amp_sin @ np.sin(self.w_sin * t) if self.sin_terms else self.const_force.copy()
        if self.cos_terms:
            p = p + self.amp_cos @ np.cos(self.w_cos * t)
        return p

    def evaluate(self, t, y, modes, jac=False):
        """Acceleration, stick forces and (optionally) ``A(τ)`` in mode ``modes``.

        Returns
        -------
        qdd : ndarray, shape (n,)
        lam : ndarray, shape (n_switching,)
            Stick forces of the sticking elements (NaN for the slipping ones).
        A : ndarray, shape (2n, 2n) or None
        """
        n = self.n
        q, qd = y[:n], y[n:2 * n]
        r = self.forcing(t) - self.C @ qd - self.K @ q
        linear = not jac or (not self.smooth and self._branches_constant)
        Kt = None if linear else self.K.copy()
        Ct = None if linear else self.C.copy()
        Bs = np.zeros((n, self.n_states)) if (jac and self.n_states) else None
        if self._pointwise:
            grid = SampleGrid(np.array([t]), self.omega, self.subharmonic, None)
            f, kx, kv = sampled_forces(self._pointwise, q[:, None], qd[:, None], grid, jac=jac)
            r = r - f[:, 0]
            if jac:
                Kt += kx[0]
                Ct += kv[0]
        tl = self.law_time(t)
        for term in self._mode_terms:  # the mode-dependent forces and partials, from the assembly
            out = term.forces(modes, q, qd, y, tl, self.omega, jac)
            if out is None:
                continue
            F, FX, FV, FS = out
            r = r - F
            if FX is not None:
                if Kt is None:
                    Kt, Ct = self.K.copy(), self.C.copy()
                Kt += FX
                Ct += FV
            if FS is not None:
                Bs[:, term.columns] = FS
        a0 = self.Minv @ r
        c = self.mode_data(modes)
        lam = np.full(len(self.switching), np.nan)
        if c["stuck"]:
            ls = c["Ginv_Wt"] @ a0
            lam[c["stuck"]] = ls
            qdd = a0 - c["MW"] @ ls
        else:
            qdd = a0
        A = None
        if jac:
            A = c["A_lin"] if Kt is None else variational_matrix(self.Minv, Kt, Ct, c["P"])
            if self.n_states:
                Af = np.zeros((self.dim, self.dim))
                Af[:2 * n, :2 * n] = A
                B = self.Minv if c["P"] is None else c["P"] @ self.Minv
                Af[n:2 * n, 2 * n:] = -B @ Bs
                Af[2 * n:] = self.rates(t, y, modes, jac=True)[1]
                A = Af
        return qdd, lam, A

    def rates(self, t, y, modes, jac=False):
        """``s'`` of the stateful elements (n_states,) and, with ``jac``, ``∂s'/∂y`` (n_states, dim)."""
        sd = np.zeros(self.n_states)
        J = np.zeros((self.n_states, self.dim)) if jac else None
        tl = self.law_time(t)
        for term in self.stateful:
            term.add_rates(sd, J, modes, y, tl, self.omega)
        return sd, J

    _branches_constant = False

    def mode_data(self, modes):
        modes = tuple(modes)
        c = self._modes_cache.get(modes)
        if c is None:
            n = self.n
            stuck = [j for j in range(self.n_switching) if modes[j] == 0]
            c = {"stuck": stuck, "P": None}
            if stuck:
                W, MW = self.W[:, stuck], self.MW[:, stuck]
                Ginv_Wt = np.linalg.solve(W.T @ MW, W.T)
                c.update(MW=MW, Ginv_Wt=Ginv_Wt, P=np.eye(n) - MW @ Ginv_Wt)
            # laws without state dependence (Coulomb: f± = ±F(τ)) leave A constant in a mode
            c["A_lin"] = variational_matrix(self.Minv, self.K, self.C, c["P"])
            c["frozen"] = (bool(stuck) and not self.n_states and not self.multi
                           and np.linalg.matrix_rank(self.W[:, stuck]) == n)
            self._modes_cache[modes] = c
        return c

    def element_powers(self, t, y, modes):
        """``f_e · v_e``, the power each element of ``system.nonlinearities`` takes from the motion
        at ``(τ, y)`` in ``modes``, shape (n_elements,) (what :meth:`hbcore.Solution.dissipated_energy`
        integrates over an exact orbit).  A sticking switching element takes none: its velocity
        is zero whatever its stick force."""
        n = self.n
        q, qd = y[:n], y[n:2 * n]
        out = np.zeros(len(self.system.nonlinearities))
        grid = None
        for term in self._pointwise_terms:
            grid = grid or SampleGrid(np.array([t]), self.omega, self.subharmonic, None)
            f, _, _ = sampled_forces([term.entry], q[:, None], qd[:, None], grid, jac=False)
            out[term.index] = float(f[:, 0] @ qd)
        tl = self.law_time(t)
        for term in self._mode_terms:
            out[term.index] = term.power(modes, q, qd, y, tl, self.omega)
        return out

    def element_powers_many(self, ts, Y, modes):
        """:meth:`element_powers` at the times ``ts`` (k,) of one mode set, states ``Y`` (dim, k):
        shape (n_elements, k); ``None`` unless every element is a switching law whose branches
        take an array of times (:meth:`hbcore.CoulombSwitching.branches_at`)."""
        if self._pointwise_terms or self.stateful:
            return None
        out = np.zeros((len(self.system.nonlinearities), ts.size))
        for term in self.switching:
            if modes[term.mode] != 0 and ts.size and _zero_limit(term.law, 0.5 * (ts[0] + ts[-1]), self.omega):
                continue  # slipping where its limit is zero on the whole piece (a clipped load): no force
            p = term.powers(modes, ts, Y[self.n:2 * self.n], self.omega)
            if p is None:
                return None
            out[term.index] = p
        return out

    def field(self, t, y, modes):
        """``F_m(τ, y)``, shape (dim,) = (2n + n_states,)."""
        qdd, _, _ = self.evaluate(t, y, modes)
        if self.n_states:
            return np.concatenate([y[self.n:2 * self.n], qdd, self.rates(t, y, modes)[0]])
        return np.concatenate([y[self.n:2 * self.n], qdd])

    def stick_projector(self, modes):
        """Saltation of entering stick in ``modes``: ``I − [0; M⁻¹W] G⁻¹ [0, Wᵀ]``, shape (dim, dim)."""
        n = self.n
        S = np.eye(self.dim)
        stuck = [j for j in range(self.n_switching) if modes[j] == 0]
        if stuck:
            W = self.W[:, stuck]
            MW = self.MW[:, stuck]
            S[n:2 * n, n:2 * n] -= MW @ np.linalg.solve(W.T @ MW, W.T)
        return S

    def decide(self, t, y, modes, j):
        """New mode of element ``j`` at ``v_j = 0`` (others fixed): 0 (stick) or ±1 (slip)."""
        trial = list(modes)
        trial[j] = 0
        _, lam, _ = self.evaluate(t, y, trial)
        lo, hi = self.interval(j, float(self.switching[j].w @ y[: self.n]), t)
        if lam[j] > hi:
            return 1
        if lam[j] < lo:
            return -1
        return 0

    def release(self, t, y, modes):
        """Release sticking elements whose force is outside their interval; returns new modes."""
        if all(modes[j] != 0 for j in range(self.n_switching)):
            return tuple(modes)  # nothing sticks: nothing to release (and no field to evaluate)
        modes = list(modes)
        for _ in range(len(modes) + 1):
            _, lam, _ = self.evaluate(t, y, modes)
            changed = False
            for j in range(self.n_switching):
                if modes[j] != 0:
                    continue
                lo, hi = self.interval(j, float(self.switching[j].w @ y[: self.n]), t)
                slack = 1e-12 * (1.0 + abs(lo) + abs(hi))  # round-off at an exit found by root finding
                if lam[j] > hi + slack:
                    modes[j], changed = 1, True
                elif lam[j] < lo - slack:
                    modes[j], changed = -1, True
                if changed:
                    break
            if not changed:
                break
        return tuple(modes)

    def initial_modes(self, t, y, vtol):
        """Modes at a state: the sign of each ``v_e``, or the Filippov decision where ``|v_e| <= vtol``."""
        modes = []
        n = self.n
        for term in self.switching:
            v = float(term.w @ y[n:2 * n])
            modes.append(0 if abs(v) <= vtol else (1 if v > 0 else -1))
        tl = self.law_time(t)
        for term in self.stateful:
            x, v = term.inputs(y)
            modes.extend(int(c) for c in term.law.initial_modes(x, v, y[term.states], tl, self.omega))
        modes = tuple(modes)
        for j in range(self.n_switching):
            if modes[j] == 0:
                modes = modes[:j] + (self.decide(t, y, modes, j),) + modes[j + 1:]
        return self.release(t, y, modes)
