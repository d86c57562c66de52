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

from ..elements import MultiInputElement, SampleGrid
from ..errors import DeclarationError
from ..switching import StatefulLaw
from .assembly import direction, kind_of, needs_balance, pointwise, sampled_forces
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
        self.smooth, self.switching, self.multi, self.stateful = [], [], [], []
        # per stateful law: True when it takes several inputs (arrays x, v of shape (m,)), False
        # for one input (floats); its entry in `stateful` holds W of shape (n, m) either way
        self.law_inputs = []
        # the index in system.nonlinearities of each entry of smooth/switching/multi/stateful
        self._index = {"smooth": [], "switching": [], "multi": [], "stateful": []}
        n_states = 0
        for i, e in enumerate(system.nonlinearities):
            td = e.time_domain()
            kind = kind_of(e)
            if kind.multi and td is None:
                W = MultiInputElement.check_directions(e.directions, e.n_inputs)
                if W.shape[0] != n:
                    raise DeclarationError(f"nonlinearities[{i}]: `directions` must have shape ({n}, {e.n_inputs}), "
                                           f"got {W.shape}.")
                law = e.events()
                if isinstance(law, StatefulLaw):  # several inputs with internal state (2-D contact)
                    k = int(law.n_states)
                    self.stateful.append((law, W, slice(2 * n + n_states, 2 * n + n_states + k)))
                    self._index["stateful"].append(i)
                    self.law_inputs.append(True)
                    n_states += k
                    continue
                if e.has_state or law is not None:
                    raise DeclarationError(
                        f"nonlinearities[{i}] ({e!r}) has several inputs and internal state but no hybrid law "
                        "(events() returning an hbcore.StatefulLaw); the event-driven integrator cannot "
                        "evaluate it (memoryless several-input elements need none)."
                    )
                self.multi.append((e, W))
                self._index["multi"].append(i)
                continue
            # 'exact' (refine): every declared switching is integrated event by event, a regularised
            # sign law by its exact branches; 'declared' (simulate): the law as declared, switching
            # only for elements that have no local time-domain law
            sw = e.events() if (laws == "exact" or td is None or needs_balance(td)) else None
            if isinstance(sw, StatefulLaw):
                w = self._direction(i, e, sw, "a hybrid law", "coordinate wᵀq")
                k = int(sw.n_states)
                sl = slice(2 * n + n_states, 2 * n + n_states + k)
                self.stateful.append((sw, w[:, None], sl))
                self._index["stateful"].append(i)
                self.law_inputs.append(False)
                n_states += k
                continue
            if sw is not None:
                self.switching.append((sw, self._direction(i, e, sw, "switching", "switching velocity wᵀq'")))
                self._index["switching"].append(i)
                continue
            law = kind.point_law(e)
            if law is None:
                hint = (" An element with internal state integrates through its hybrid law: return an "
                        "hbcore.StatefulLaw from events()." if getattr(e, "has_state", False) else "")
                raise DeclarationError(
                    f"nonlinearities[{i}] ({e!r}) has no time-domain law and declares no switching "
                    "(Element.events()); the event-driven integrator cannot evaluate it." + hint
                )
            self.smooth.append((law, direction(law)))
            self._index["smooth"].append(i)
        #: state size: (q, q') and the internal states of the stateful elements
        self.n_states = n_states
        self.dim = 2 * n + n_states
        self.n_switching = len(self.switching)
        #: the pointwise laws (several-input ones, then the smooth ones) for the one assembly
        self._pointwise = [pointwise(e, W) for e, W in self.multi] + [pointwise(law, w[:, None]) for law, w in self.smooth]
        self._modes_cache = {}
        self._branches_constant = not self.multi and not self.stateful and all(getattr(sw, "state_independent", False) for sw, _ in self.switching)
        self.W = np.stack([w for _, w in self.switching], axis=1) if self.switching else np.zeros((n, 0))
        self.MW = self.Minv @ self.W
        self._set_forcing(system.forcing)
        T = self.period
        br = {0.0}
        for sw, _ in self.switching:
            for b in np.atleast_1d(sw.time_breaks(self.omega, T)):
                b = float(b) % T
                if 1e-12 * T < b < T * (1 - 1e-12):
                    br.add(b)
        self.breaks = np.array(sorted(br) + [T])
        orders = [abs(k) for k, _ in self.sin_terms + self.cos_terms] or [self.omega]
        top = max(max(orders), max([sw.bandwidth(self.omega) for sw, _ in self.switching] or [0.0]))
        # While a contact sticks the state barely moves and the solver's steps grow: bound them so
        # that the exit condition (driven by p(τ) and the limit) is sampled ~16x per its period.
        self.stick_max_step = min(T / 16, 2 * math.pi / (16 * top)) if top > 0 else T / 16
        #: no smooth elements and state-independent branches: A(τ) is constant within a mode
        self.linear_modes = not self.smooth and self._branches_constant and not self.multi and not self.stateful
        self.affine_states = self._only_affine_states()
        #: ... and limits constant between breaks, or only affine sliders: each segment has a closed form
        self.closed_form = self.affine_states or (self.linear_modes and all(
            getattr(sw, "piecewise_constant", False) for sw, _ in self.switching))

    def _only_affine_states(self):
        """The only nonlinear elements are stateful laws affine in every mode (sliders,
        ``StatefulLaw.affine``): each segment is linear time-invariant in ``(q, q', s)``."""
        return (bool(self.stateful) and not self.smooth and not self.multi and not self.switching
                and all(getattr(law, "affine", False) for law, _, _ in self.stateful))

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

    def _direction(self, i, e, law, what, coordinate):
        """The direction ``w`` (n,) of an event-driven law (its own, else the element's)."""
        w = law.direction if law.direction is not None else e.direction
        n = self.n
        if w is None:
            if n != 1:
                raise DeclarationError(
                    f"nonlinearities[{i}] ({e!r}) declares {what} but no direction; a {n}-DOF system needs "
                    f"the direction w of its {coordinate}."
                )
            w = np.ones(1)
        w = np.asarray(w, dtype=float)
        if w.shape != (n,) or not np.any(w):
            raise DeclarationError(f"nonlinearities[{i}]: {what} direction must be a non-zero ({n},) vector, "
                                   f"got {w!r}.")
        return w

    def local_inputs(self, k, y):
        """``(x, v)`` of stateful law ``k`` at state ``y``: floats (one input) or (m,) arrays."""
        W = self.stateful[k][1]
        x, v = W.T @ y[:self.n], W.T @ y[self.n:2 * self.n]
        return (x, v) if self.law_inputs[k] else (float(x[0]), float(v[0]))

    def law_force(self, k, modes, y, t):
        """``(f (m,), f_x (m, m), f_v (m, m), f_s (m, n_s))`` of stateful law ``k``."""
        return self._law_call(k, "force", modes, y, t)

    def law_rate(self, k, modes, y, t):
        """``(s' (n_s,), ∂s'/∂x (n_s, m), ∂s'/∂v (n_s, m), ∂s'/∂s (n_s, n_s))`` of stateful law ``k``."""
        return self._law_call(k, "rate", modes, y, t)

    def _law_call(self, k, which, modes, y, t):
        """``law.force`` or ``law.rate`` of stateful law ``k`` with its partials as float arrays
        of the documented shapes (rows: m for the force, n_s for the rate)."""
        law, W, sl = self.stateful[k]
        x, v = self.local_inputs(k, y)
        out, d_x, d_v, d_s = getattr(law, which)(self.state_modes(modes, k), x, v, y[sl], self.law_time(t),
                                                 self.omega)
        m, ns = W.shape[1], sl.stop - sl.start
        rows = m if which == "force" else ns
        return (np.atleast_1d(np.asarray(out, dtype=float)), np.asarray(d_x, dtype=float).reshape(rows, m),
                np.asarray(d_v, dtype=float).reshape(rows, m), np.asarray(d_s, dtype=float).reshape(rows, ns))

    def law_guard(self, k, mode, key, y, t):
        """``(h, ∂h/∂x (m,), ∂h/∂v (m,), ∂h/∂s (n_s,), ∂h/∂τ)`` of guard ``key`` of law ``k``."""
        law, W, sl = self.stateful[k]
        x, v = self.local_inputs(k, y)
        h, hx, hv, hs, ht = law.guard(mode, key, x, v, y[sl], self.law_time(t), self.omega)
        m = W.shape[1]
        return (float(h), np.asarray(hx, dtype=float).reshape(m), np.asarray(hv, dtype=float).reshape(m),
                np.atleast_1d(np.asarray(hs, dtype=float)), float(ht))

    def state_modes(self, modes, k):
        """Mode tuple of stateful element ``k`` inside the full mode tuple."""
        sl = self.stateful[k][2]
        a = self.n_switching + sl.start - 2 * self.n
        return tuple(modes[a:a + sl.stop - sl.start])

    def with_state_modes(self, modes, k, new):
        sl = self.stateful[k][2]
        a = self.n_switching + sl.start - 2 * self.n
        return tuple(modes[:a]) + tuple(int(c) for c in new) + tuple(modes[a + sl.stop - sl.start:])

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
        return self.switching[j][0].stick_interval(x, self.law_time(t), self.omega)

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
        for k, (law, W, sl) in enumerate(self.stateful):
            f, fx, fv, fs = self.law_force(k, modes, y, t)
            r = r - W @ f
            if jac:
                Kt += W @ fx @ W.T
                Ct += W @ fv @ W.T
                Bs[:, sl.start - 2 * n:sl.stop - 2 * n] = W @ fs
        tl = self.law_time(t)
        for j, (sw, w) in enumerate(self.switching):
            s = modes[j]
            if s == 0:
                continue
            f, fx, fv = sw.branch(s, float(w @ q), float(w @ qd), tl, self.omega)
            r = r - w * f
            if jac and (fx or fv):
                if Kt is None:
                    Kt, Ct = self.K.copy(), self.C.copy()
                ww = np.outer(w, w)
                Kt += ww * fx
                Ct += ww * fv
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
        n = self.n
        sd = np.zeros(self.n_states)
        J = np.zeros((self.n_states, self.dim)) if jac else None
        for k, (law, W, sl) in enumerate(self.stateful):
            a, b = sl.start - 2 * n, sl.stop - 2 * n
            r, rx, rv, rs = self.law_rate(k, modes, y, t)
            sd[a:b] = r
            if jac:
                J[a:b, :n] = rx @ W.T
                J[a:b, n:2 * n] = rv @ W.T
                J[a:b, sl] = rs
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
        for entry, i in zip(self._pointwise, self._index["multi"] + self._index["smooth"]):
            grid = grid or SampleGrid(np.array([t]), self.omega, self.subharmonic, None)
            f, _, _ = sampled_forces([entry], q[:, None], qd[:, None], grid, jac=False)
            out[i] = float(f[:, 0] @ qd)
        for k, i in enumerate(self._index["stateful"]):
            f = self.law_force(k, modes, y, t)[0]
            out[i] = float(f @ (self.stateful[k][1].T @ qd))
        tl = self.law_time(t)
        for j, ((sw, w), i) in enumerate(zip(self.switching, self._index["switching"])):
            if modes[j] != 0:
                v = float(w @ qd)
                out[i] = sw.branch(modes[j], float(w @ q), v, tl, self.omega)[0] * v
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
        w = self.switching[j][1]
        lo, hi = self.interval(j, float(w @ y[: self.n]), t)
        if lam[j] > hi:
            return 1
        if lam[j] < lo:
            return -1
        return 0

    def release(self, t, y, modes):
        """Release sticking elements whose force is outside their interval; returns new modes."""
        modes = list(modes)
        for _ in range(len(modes) + 1):
            _, lam, _ = self.evaluate(t, y, modes)
            changed = False
            for j in range(self.n_switching):
                if modes[j] != 0:
                    continue
                w = self.switching[j][1]
                lo, hi = self.interval(j, float(w @ y[: self.n]), t)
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
        for sw, w in self.switching:
            v = float(w @ y[n:2 * n])
            modes.append(0 if abs(v) <= vtol else (1 if v > 0 else -1))
        tl = self.law_time(t)
        for k, (law, W, sl) in enumerate(self.stateful):
            x, v = self.local_inputs(k, y)
            modes.extend(int(c) for c in law.initial_modes(x, v, y[sl], tl, self.omega))
        modes = tuple(modes)
        for j in range(self.n_switching):
            if modes[j] == 0:
                modes = modes[:j] + (self.decide(t, y, modes, j),) + modes[j + 1:]
        return self.release(t, y, modes)
