"""Orbit layer (discretisation): event-driven (Filippov) integration of one period, monodromy, saltation.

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
from scipy.integrate import solve_ivp

from ..elements import MultiInputElement, SampleGrid
from ..errors import DeclarationError, HBError
from ..switching import StatefulLaw, hybrid_saltation

__all__ = ["HybridSystem", "PeriodFlow", "ZenoError", "expm_batch", "inverse_mass", "variational_matrix"]


class ZenoError(HBError):
    """Too many switching events in one period (an accumulation of events, Zeno behaviour)."""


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


_PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
           129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
           40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


def expm_batch(A):
    """``expm`` of a stack of small matrices, shape (N, m, m), vectorised over the stack.

    Scaling and squaring with the degree-13 Padé approximant (Higham 2005, the algorithm of
    ``scipy.linalg.expm`` without its lower-degree shortcuts).  ``scipy.linalg.expm`` loops in
    Python over a stack: for the 1024+ Magnus steps of a stiff law (large ``‖hA‖``) that loop
    cost ~0.7 s per monodromy matrix, this costs a few ms.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[-1]
    norm = np.abs(A).sum(axis=-2).max(axis=-1)  # 1-norm per matrix
    with np.errstate(divide="ignore"):
        sq = np.maximum(0, np.ceil(np.log2(np.maximum(norm, 1e-300) / _THETA13))).astype(int)
    A = A / (2.0 ** sq)[:, None, None]
    b = _PADE13
    eye = np.eye(n)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye
    E = np.linalg.solve(V - U, V + U)
    for k in range(int(sq.max(initial=0))):
        sel = sq > k
        E[sel] = E[sel] @ E[sel]
    return E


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
        self._law_inputs = []
        n_states = 0
        for i, e in enumerate(system.nonlinearities):
            td = e.time_domain()
            if isinstance(e, MultiInputElement) and td is None:
                W = MultiInputElement.check_directions(e.directions, e.n_inputs)
                if W.shape[0] != n:
                    raise DeclarationError(f"nonlinearities[{i}]: `directions` must have shape ({n}, {e.n_inputs}), "
                                           f"got {W.shape}.")
                law = e.events()
                if isinstance(law, StatefulLaw):  # several inputs with internal state (2-D contact)
                    k = int(law.n_states)
                    self.stateful.append((law, W, slice(2 * n + n_states, 2 * n + n_states + k)))
                    self._law_inputs.append(True)
                    n_states += k
                    continue
                if e.has_state or law is not None:
                    raise DeclarationError(
                        f"nonlinearities[{i}] ({e!r}) has several inputs and internal state but no hybrid law "
                        "(events() returning an hbcore.StatefulLaw); the event-driven integrator cannot "
                        "evaluate it (memoryless several-input elements need none)."
                    )
                self.multi.append((e, W))
                continue
            # 'exact' (refine): every declared switching is integrated event by event, a regularised
            # sign law by its exact branches; 'declared' (simulate): the law as declared, switching
            # only for elements that have no local time-domain law
            sw = e.events() if (laws == "exact" or td is None or td.uses_balance_force) else None
            if isinstance(sw, StatefulLaw):
                w = self._direction(i, e, sw, "a hybrid law", "coordinate wᵀq")
                k = int(sw.n_states)
                sl = slice(2 * n + n_states, 2 * n + n_states + k)
                self.stateful.append((sw, w[:, None], sl))
                self._law_inputs.append(False)
                n_states += k
                continue
            if sw is not None:
                self.switching.append((sw, self._direction(i, e, sw, "switching", "switching velocity wᵀq'")))
                continue
            law = td
            if law is None or law.uses_balance_force:
                hint = (" An element with internal state integrates through its hybrid law: return an "
                        "hbcore.StatefulLaw from events()." if getattr(e, "has_state", False) else "")
                raise DeclarationError(
                    f"nonlinearities[{i}] ({e!r}) has no time-domain law and declares no switching "
                    "(Element.events()); the event-driven integrator cannot evaluate it." + hint
                )
            w = np.ones(1) if law.direction is None else np.asarray(law.direction, dtype=float)
            self.smooth.append((law, w))
        #: state size: (q, q') and the internal states of the stateful elements
        self.n_states = n_states
        self.dim = 2 * n + n_states
        self.n_switching = len(self.switching)
        self._modes_cache = {}
        self._branches_constant = not self.multi and not self.stateful and all(getattr(sw, "state_independent", False) for sw, _ in self.switching)
        self.W = np.stack([w for _, w in self.switching], axis=1) if self.switching else np.zeros((n, 0))
        self.MW = self.Minv @ self.W
        f = system.forcing
        self._sin = [(float(k) * self.omega, np.asarray(a, dtype=float)) for k, a in f["sin"].items()]
        self._cos = [(float(k) * self.omega, np.asarray(a, dtype=float)) for k, a in f["cos"].items()]
        self._const = np.broadcast_to(np.asarray(f["const"], dtype=float), (n,)).copy()
        self._w_sin = np.array([wk for wk, _ in self._sin])
        self._amp_sin = np.stack([np.broadcast_to(a, (n,)) for _, a in self._sin], axis=1) if self._sin else None
        self._w_cos = np.array([wk for wk, _ in self._cos])
        self._amp_cos = np.stack([np.broadcast_to(a, (n,)) for _, a in self._cos], axis=1) if self._cos else None
        T = self.period
        br = {0.0}
        for sw, _ in self.switching:
            for b in np.atleast_1d(sw.time_breaks(self.omega, T)):
                b = float(b) % T
                if 1e-12 * T < b < T * (1 - 1e-12):
                    br.add(b)
        self.breaks = np.array(sorted(br) + [T])
        orders = [abs(k) for k, _ in self._sin + self._cos] or [self.omega]
        top = max(max(orders), max([sw.bandwidth(self.omega) for sw, _ in self.switching] or [0.0]))
        # While a contact sticks the state barely moves and the solver's steps grow: bound them so
        # that the exit condition (driven by p(τ) and the limit) is sampled ~16x per its period.
        self.stick_max_step = min(T / 16, 2 * math.pi / (16 * top)) if top > 0 else T / 16
        #: no smooth elements and state-independent branches: A(τ) is constant within a mode
        self.linear_modes = not self.smooth and self._branches_constant and not self.multi and not self.stateful
        #: ... and limits constant between breaks: each segment has a closed form (see _Exponential)
        self.closed_form = self.linear_modes and all(getattr(sw, "piecewise_constant", False)
                                                     for sw, _ in self.switching)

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

    def _local(self, k, y):
        """``(x, v)`` of stateful law ``k`` at state ``y``: floats (one input) or (m,) arrays."""
        W = self.stateful[k][1]
        x, v = W.T @ y[:self.n], W.T @ y[self.n:2 * self.n]
        return (x, v) if self._law_inputs[k] else (float(x[0]), float(v[0]))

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
        x, v = self._local(k, y)
        out, d_x, d_v, d_s = getattr(law, which)(self._state_modes(modes, k), x, v, y[sl], self._law_time(t),
                                                 self.omega)
        m, ns = W.shape[1], sl.stop - sl.start
        rows = m if which == "force" else ns
        return (np.atleast_1d(np.asarray(out, dtype=float)), np.asarray(d_x, dtype=float).reshape(rows, m),
                np.asarray(d_v, dtype=float).reshape(rows, m), np.asarray(d_s, dtype=float).reshape(rows, ns))

    def law_guard(self, k, mode, key, y, t):
        """``(h, ∂h/∂x (m,), ∂h/∂v (m,), ∂h/∂s (n_s,), ∂h/∂τ)`` of guard ``key`` of law ``k``."""
        law, W, sl = self.stateful[k]
        x, v = self._local(k, y)
        h, hx, hv, hs, ht = law.guard(mode, key, x, v, y[sl], self._law_time(t), self.omega)
        m = W.shape[1]
        return (float(h), np.asarray(hx, dtype=float).reshape(m), np.asarray(hv, dtype=float).reshape(m),
                np.atleast_1d(np.asarray(hs, dtype=float)), float(ht))

    def _state_modes(self, modes, k):
        """Mode tuple of stateful element ``k`` inside the full mode tuple."""
        sl = self.stateful[k][2]
        a = self.n_switching + sl.start - 2 * self.n
        return tuple(modes[a:a + sl.stop - sl.start])

    def _with_state_modes(self, modes, k, new):
        sl = self.stateful[k][2]
        a = self.n_switching + sl.start - 2 * self.n
        return tuple(modes[:a]) + tuple(int(c) for c in new) + tuple(modes[a + sl.stop - sl.start:])

    # ------------------------------------------------------------------ fields
    #: The piece ``[b_k, b_{k+1}]`` between time breaks being integrated (set by PeriodFlow).
    piece = None

    def _law_time(self, t):
        # Laws that jump at a break are evaluated inside the current piece: the integrator's last
        # stage sits exactly on the break and must see this piece's value, not the next one's.
        if self.piece is None:
            return t
        a, b = self.piece
        d = 1e-12 * self.period
        return min(max(t, a + d), b - d)

    def interval(self, j, x, t):
        """Stick interval ``(lo, hi)`` of switching element ``j`` at local coordinate ``x``."""
        return self.switching[j][0].stick_interval(x, self._law_time(t), self.omega)

    def forcing(self, t):
        """``p(τ)``, shape (n,)."""
        p = self._const + self._amp_sin @ np.sin(self._w_sin * t) if self._sin else self._const.copy()
        if self._cos:
            p = p + self._amp_cos @ np.cos(self._w_cos * t)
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
        if self.multi:
            grid = SampleGrid(np.array([t]), self.omega, self.subharmonic, None)
            for e, W in self.multi:
                out = e.evaluate_inputs((W.T @ q)[:, None], (W.T @ qd)[:, None], grid)
                r = r - W @ np.asarray(out.force, dtype=float)[:, 0]
                if jac:
                    if out.d_x is not None:
                        Kt += W @ np.asarray(out.d_x, dtype=float)[:, :, 0] @ W.T
                    if out.d_v is not None:
                        Ct += W @ np.asarray(out.d_v, dtype=float)[:, :, 0] @ W.T
        for k, (law, W, sl) in enumerate(self.stateful):
            f, fx, fv, fs = self.law_force(k, modes, y, t)
            r = r - W @ f
            if jac:
                Kt += W @ fx @ W.T
                Ct += W @ fv @ W.T
                Bs[:, sl.start - 2 * n:sl.stop - 2 * n] = W @ fs
        if self.smooth:
            grid = SampleGrid(np.array([t]), self.omega, self.subharmonic, None)
            for law, w in self.smooth:
                out = law.evaluate(np.array([w @ q]), np.array([w @ qd]), grid)
                r = r - w * float(np.asarray(out.force).ravel()[0])
                if jac:
                    ww = np.outer(w, w)
                    if out.d_x is not None:
                        Kt += ww * float(np.asarray(out.d_x).ravel()[0])
                    if out.d_v is not None:
                        Ct += ww * float(np.asarray(out.d_v).ravel()[0])
        tl = self._law_time(t)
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
        c = self._mode_data(modes)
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

    def _mode_data(self, modes):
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
        tl = self._law_time(t)
        for k, (law, W, sl) in enumerate(self.stateful):
            x, v = self._local(k, y)
            modes.extend(int(c) for c in law.initial_modes(x, v, y[sl], tl, self.omega))
        modes = tuple(modes)
        for j in range(self.n_switching):
            if modes[j] == 0:
                modes = modes[:j] + (self.decide(t, y, modes, j),) + modes[j + 1:]
        return self.release(t, y, modes)


class _Segment:
    __slots__ = ("t0", "t1", "modes", "sol")

    def __init__(self, t0, t1, modes, sol):
        self.t0, self.t1, self.modes, self.sol = t0, t1, modes, sol


class PeriodFlow:
    """One period of the event-driven flow from a state (the period map and its Jacobian).

    Parameters
    ----------
    hybrid : HybridSystem
    rtol, atol : float
        ``solve_ivp`` (DOP853) tolerances.
    max_events : int
        Switching events allowed per period; more raise :class:`ZenoError`.
    """

    def __init__(self, hybrid, *, rtol=1e-10, atol=1e-12, max_events=2000, method="DOP853"):
        self.h = hybrid
        self.rtol, self.atol = float(rtol), float(atol)
        self.max_events = int(max_events)
        self.method = method
        self.n_fev = 0
        self._locked = False

    def _events(self, t0, y0, modes):
        h = self.h
        n = h.n
        evs = []
        for j, (sw, w) in enumerate(h.switching):
            s = modes[j]
            if s != 0:
                start_zero = abs(float(w @ y0[n:2 * n])) <= 1e-12 * (1.0 + float(np.max(np.abs(y0[n:2 * n]))))

                def ev(t, z, s=s, w=w, start_zero=start_zero):
                    v = s * float(w @ z[n:2 * n])
                    if start_zero:
                        # a slip that starts from v = 0 (reversal, stick exit): same roots, positive
                        # start, so the start itself is not taken for an event
                        return 1.0 if t <= t0 else v / (t - t0)
                    return v

                ev.terminal, ev.direction = True, -1
                evs.append(("v", j, ev))
            else:
                for side in (1, -1):
                    def ev(t, z, j=j, sw=sw, w=w, side=side):
                        _, lam, _ = h.evaluate(t, z[:2 * n], modes)
                        lo, hi = h.interval(j, float(w @ z[:n]), t)
                        return (hi - lam[j]) if side > 0 else (lam[j] - lo)

                    ev.terminal, ev.direction = True, -1
                    evs.append(("exit", j, ev, side))
        for k, (law, W, sl) in enumerate(h.stateful):
            mode = h._state_modes(modes, k)
            for key, direction in law.guards(mode):
                def ev(t, z, k=k, mode=mode, key=key):
                    return h.law_guard(k, mode, key, z, t)[0]

                ev.terminal, ev.direction = True, direction
                evs.append(("guard", k, ev, key))
        return evs

    def _integrate(self, t0, t1, y0, Phi0, modes, variational, dense):
        h = self.h
        m = h.dim
        if h.closed_form and t1 - t0 > 1e-14 * h.period and not h._mode_data(modes)["frozen"]:
            return self._exponential(t0, t1, y0, Phi0, modes, variational)
        if variational and h.linear_modes:
            # A is constant in a mode (linear M, C, K; branches ±F(τ)): Φ = expm(A Δτ) Φ0 exactly,
            # and only the state is integrated (cheaper steps, step size set by y alone)
            te, y, _, ev, sol = self._integrate(t0, t1, y0, None, modes, False, dense)
            if te - t0 <= 0:
                return te, y, Phi0, ev, sol
            A = h._mode_data(modes)["A_lin"]
            return te, y, expm_batch((A * (te - t0))[None])[0] @ Phi0, ev, sol  # numpy Padé: fast for 2x2

        n2 = 2 * h.n
        if variational:
            def rhs(t, z):
                qdd, _, A = h.evaluate(t, z[:m], modes, jac=True)
                parts = [z[h.n:n2], qdd]
                if h.n_states:
                    parts.append(h.rates(t, z[:m], modes)[0])
                parts.append((A @ z[m:].reshape(m, m)).ravel())
                return np.concatenate(parts)
            z0 = np.concatenate([y0, Phi0.ravel()])
        else:
            def rhs(t, z):
                qdd, _, _ = h.evaluate(t, z, modes)
                if h.n_states:
                    return np.concatenate([z[h.n:n2], qdd, h.rates(t, z, modes)[0]])
                return np.concatenate([z[h.n:n2], qdd])
            z0 = y0
        jac = None
        if not variational and self.method in ("Radau", "BDF", "LSODA"):
            def jac(t, z):  # stiff regularised laws: the implicit methods get A(τ) itself
                return h.evaluate(t, z, modes, jac=True)[2]
        if t1 - t0 <= 1e-14 * h.period:  # nothing left of this piece
            return t1, y0, Phi0, None, _Still(y0, m)
        h.piece = (t0, t1)
        evs = [] if self._locked else self._events(t0, y0, modes)
        if h._mode_data(modes)["frozen"]:
            return self._frozen(t0, t1, y0, Phi0, evs, variational, m)
        # a sticking contact (or slider) barely moves the state: bound the step so exits are found
        max_step = h.stick_max_step if any(s == 0 for s in modes) else np.inf
        sol = solve_ivp(rhs, (t0, t1), z0, method=self.method, rtol=self.rtol, atol=self.atol,
                        events=[e[2] for e in evs] or None, dense_output=dense, max_step=max_step,
                        **({"jac": jac} if jac is not None else {}))
        self.n_fev += sol.nfev
        if sol.status == -1:
            raise RuntimeError(f"solve_ivp failed at τ={sol.t[-1]:.6g}: {sol.message}")
        hit = None
        if sol.status == 1:
            for k, e in enumerate(evs):
                if sol.t_events[k].size:
                    te = float(sol.t_events[k][0])
                    if hit is None or te < hit[0]:
                        hit = (te, k, sol.y_events[k][0])
        if hit is None:
            z = sol.y[:, -1]
            return float(sol.t[-1]), z[:m].copy(), (z[m:].reshape(m, m) if variational else None), None, sol
        te, k, z = hit
        return te, z[:m].copy(), (z[m:].reshape(m, m).copy() if variational else None), evs[k], sol

    def _exponential(self, t0, t1, y0, Phi0, modes, variational):
        """Closed-form segment of a linear mode with constant limits: ``z = (y, cos ω_kτ, sin ω_kτ, 1)``
        obeys ``z' = Â z`` with a constant ``Â``, so ``z(τ) = expm(Â(τ−τ0)) z(τ0)``; events are
        bracketed on a grid (64 points a period) and polished by ``brentq``; ``Φ`` is the
        leading block of the same exponential."""
        from scipy.optimize import brentq

        h = self.h
        n, m = h.n, 2 * h.n
        h.piece = (t0, t1)
        c = h._mode_data(modes)
        P = c["P"] if c["P"] is not None else np.eye(n)
        tm = 0.5 * (t0 + t1)
        rconst = h._const.copy()
        for j, (sw, w) in enumerate(h.switching):
            if modes[j] != 0:
                rconst = rconst - w * sw.branch(modes[j], 0.0, 0.0, tm, h.omega)[0]
        freqs = [(wk, a, None) for wk, a in h._sin] + [(wk, None, a) for wk, a in h._cos]
        size = m + 2 * len(freqs) + 1
        Ah = np.zeros((size, size))
        Ah[:m, :m] = c["A_lin"]
        B = P @ h.Minv
        for k, (wk, a_sin, a_cos) in enumerate(freqs):
            ic, is_ = m + 2 * k, m + 2 * k + 1  # (cos ω τ, sin ω τ)' = (−ω sin, ω cos)
            Ah[ic, is_], Ah[is_, ic] = -wk, wk
            if a_sin is not None:
                Ah[n:m, is_] = B @ a_sin
            if a_cos is not None:
                Ah[n:m, ic] = B @ a_cos
        Ah[n:m, size - 1] = B @ rconst
        z0 = np.concatenate([y0] + [[np.cos(wk * t0), np.sin(wk * t0)] for wk, _, _ in freqs] + [[1.0]])

        def states(ts):
            E = expm_batch(Ah[None] * (np.asarray(ts) - t0)[:, None, None])
            return E @ z0  # (k, size)

        evs = [] if self._locked else self._events(t0, y0, modes)
        k = max(3, int(math.ceil(64 * (t1 - t0) / h.period)) + 1)
        grid = np.linspace(t0, t1, k)
        Z = states(grid)
        hit = None
        for e in evs:
            fn = e[2]
            g = np.array([fn(t, z[:m]) for t, z in zip(grid, Z)])
            bad = np.nonzero(g[1:] <= 0)[0]
            if not bad.size:
                continue
            i = int(bad[0]) + 1
            f = lambda t, fn=fn: fn(t, states(np.array([t]))[0][:m])  # noqa: E731
            te = grid[i] if g[i] == 0 or f(grid[i - 1]) <= 0 else brentq(f, grid[i - 1], grid[i], xtol=1e-15, rtol=1e-15)
            if hit is None or te < hit[0]:
                hit = (te, e)
        te, ev = (t1, None) if hit is None else hit
        E = expm_batch(Ah[None] * (te - t0))[0]
        y = (E @ z0)[:m]
        Phi = E[:m, :m] @ Phi0 if variational else None
        self.n_fev += k
        return te, y, Phi, ev, _Closed(states, t0, te, m)

    def _frozen(self, t0, t1, y0, Phi0, evs, variational, m):
        """Every coordinate locked (sticking directions span the space): the state is constant,
        ``Φ(τ) = [[I, (τ−τ0)I], [0, I]] Φ0``, and the exits are roots of functions of τ alone,
        bracketed on a grid of a quarter of the sticking step and polished by ``brentq``."""
        from scipy.optimize import brentq

        n = self.h.n
        z = np.asarray(y0, dtype=float)
        k = max(2, int(math.ceil((t1 - t0) / (self.h.stick_max_step / 4))) + 1)
        grid = np.linspace(t0, t1, k)
        hit = None
        many = self._margins_on_grid(grid, z, evs)
        for idx, e in enumerate(evs):
            fn = e[2]
            g = many[idx] if many is not None else np.array([fn(t, z) for t in grid])
            self.n_fev += k
            bad = np.nonzero(g <= 0)[0]
            if bad.size:
                i = int(bad[0])
                if i == 0 or g[i] == 0:
                    te = grid[i]
                else:
                    te = brentq(lambda t: fn(t, z), grid[i - 1], grid[i], xtol=1e-15, rtol=1e-15)
                if hit is None or te < hit[0]:
                    hit = (te, e)
        te, ev = (t1, None) if hit is None else hit
        Phi = None
        if variational:
            U = np.eye(m)
            U[:n, n:] = (te - t0) * np.eye(n)
            Phi = U @ Phi0
        return te, z.copy(), Phi, ev, _Still(z, m)

    def _margins_on_grid(self, grid, z, evs):
        """Exit margins of a locked state at all grid times in one pass, or ``None`` (then the
        scalar event functions are sampled): needs no smooth elements, every element sticking."""
        h = self.h
        if h.smooth or h.multi or h.stateful or any(e[0] != "exit" for e in evs):
            return None
        n = h.n
        q = z[:n]
        p = np.broadcast_to(h._const[:, None], (n, grid.size)).copy()
        if h._sin:
            p += h._amp_sin @ np.sin(np.outer(h._w_sin, grid))
        if h._cos:
            p += h._amp_cos @ np.cos(np.outer(h._w_cos, grid))
        r = p - (h.K @ q)[:, None]
        modes = (0,) * len(h.switching)
        c = h._mode_data(modes)
        lam = c["Ginv_Wt"] @ (h.Minv @ r)  # (n_stuck, k), stuck = all elements here
        d = 1e-12 * h.period
        a, b = h.piece if h.piece is not None else (grid[0], grid[-1])
        tl = np.clip(grid, a + d, b - d)
        out = []
        cache = {}
        for e in evs:
            j, side = e[1], e[3]
            if j not in cache:
                sw, w = h.switching[j]
                cache[j] = sw.stick_intervals(float(w @ q), tl, h.omega)
            lo, hi = cache[j]
            row = c["stuck"].index(j)
            out.append((hi - lam[row]) if side > 0 else (lam[row] - lo))
        return out

    def run(self, y0, *, variational=True, record=False, locked=False, vtol=None):
        """Integrate one period from ``y0`` (at τ = 0).

        Parameters
        ----------
        y0 : ndarray, shape (2n,)
        variational : bool
            Also integrate ``Φ`` (with saltation).
        record : bool
            Keep the dense segments and the event list.
        locked : bool
            Every switching element sticks the whole period (no exits): the locked dynamics of a
            fully stuck orbit.
        vtol : float, optional
            ``|v_e| <= vtol`` at τ = 0 counts as on the switching surface.

        Returns
        -------
        dict
            ``y`` (2n,) at τ = T, ``Phi`` (2n, 2n) or None, ``events`` (list of dicts),
            ``segments``, ``stick_time`` per element, ``modes0``, ``fully_stuck``.
        """
        h = self.h
        m = h.dim
        nsw = h.n_switching
        T = h.period
        self._locked = bool(locked)
        y = np.array(y0, dtype=float)
        if vtol is None:
            vtol = 1e-11 * (1.0 + float(np.max(np.abs(y))))
        Phi = np.eye(m) if variational else None
        if locked:
            modes = (0,) * len(h.switching)
        else:
            modes = h.initial_modes(0.0, y, vtol)
        if any(s == 0 for s in modes[:nsw]):
            S0 = h.stick_projector(modes)
            y = S0 @ y if np.any(y[h.n:] != 0) else y  # on the surface (the M-orthogonal projection)
            Phi = S0 @ Phi if variational else None
        modes0 = modes
        events, segments = [], []
        stick_time = np.zeros(len(modes))  # Filippov elements, then the stateful components
        t = 0.0
        n_events = 0
        same_time = 0
        for b1 in h.breaks[1:]:
            while t < b1:
                t_new, y_new, Phi_new, ev, sol = self._integrate(t, b1, y, Phi, modes, variational, record)
                for j, s in enumerate(modes):
                    if s == 0:
                        stick_time[j] += t_new - t
                if record:
                    segments.append(_Segment(t, t_new, modes, sol.sol))
                same_time = same_time + 1 if t_new - t <= 1e-12 * T else 0
                t, y = t_new, y_new
                if variational:
                    Phi = Phi_new
                if ev is None:
                    t = b1
                    break
                n_events += 1
                if n_events > self.max_events or same_time > 50:
                    raise ZenoError(
                        f"more than {self.max_events if n_events > self.max_events else 50} switching events "
                        f"{'per period' if n_events > self.max_events else 'at one instant'} near τ={t:.6g} "
                        "(an accumulation of events: Zeno behaviour, or a chattering contact)."
                    )
                kind, j = ev[0], ev[1]
                old = modes
                if kind == "guard":
                    modes, y, Phi, ev_rec = self._guard(t, y, Phi, modes, j, ev[3], variational)
                    events.append(ev_rec)
                    # guards that sit at zero at this instant and are crossing fire now: a root at a
                    # segment's start is invisible to the next integration (parallel sliders that
                    # reverse together)
                    for _ in range(4 * h.n_states):
                        due = self._due_guard(t, y, modes)
                        if due is None:
                            break
                        modes, y, Phi, ev_rec = self._guard(t, y, Phi, modes, due[0], due[1], variational)
                        events.append(ev_rec)
                    continue
                if kind == "v":
                    new_j = h.decide(t, y, modes, j)
                    if new_j == modes[j]:  # grazing: the velocity touches zero and turns back
                        new_j = -modes[j] if new_j != 0 else 0
                    modes = h.release(t, y, modes[:j] + (new_j,) + modes[j + 1:])
                    if modes[j] == 0:
                        y = h.stick_projector(modes) @ y  # land exactly on the surface
                    if variational:
                        w = h.switching[j][1]
                        normal = np.zeros(m)
                        normal[h.n:2 * h.n] = w
                        S = h.switching[j][0].saltation(h.field(t, y, old), h.field(t, y, modes), normal)
                        Phi = S @ Phi
                else:
                    side = ev[3]
                    modes = h.release(t, y, modes[:j] + (side,) + modes[j + 1:])
                    # tangential exit: the field is continuous, S = I
                events.append({"time": t, "element": j, "kind": _event_kind(old[j], modes[j]),
                               "from": old[j], "to": modes[j]})
            # a time break: sticking contacts may have to let go (S = I at a fixed time)
            if b1 < T and not locked:
                k = int(np.searchsorted(h.breaks, b1))
                h.piece = (b1, float(h.breaks[min(k + 1, len(h.breaks) - 1)]))
                new = h.release(b1, y, modes)
                if new != modes:
                    for j in range(len(new)):
                        if new[j] != modes[j]:
                            events.append({"time": b1, "element": j, "kind": _event_kind(modes[j], new[j]),
                                           "from": modes[j], "to": new[j]})
                    modes = new
        fw = [e for e in events if e["element"] < nsw]
        fully = bool(h.switching) and all(s == 0 for s in modes0[:nsw]) and not fw
        # internal states that are free along the orbit (a slider stuck the whole period): every
        # nearby value is periodic, δs(T) = δs(0) and nothing else depends on it — a unit row of Φ
        stuck_states = np.zeros(0, dtype=int)
        if Phi is not None and h.n_states:
            rows = Phi[2 * h.n:] - np.eye(m)[2 * h.n:]
            stuck_states = 2 * h.n + np.nonzero(np.max(np.abs(rows), axis=1) <= 1e-13)[0]
        state_stuck = bool(h.stateful) and stuck_states.size == h.n_states
        return {"y": y, "Phi": Phi, "events": events, "segments": segments, "stick_time": stick_time,
                "modes0": modes0, "fully_stuck": fully, "state_stuck": state_stuck,
                "stuck_states": stuck_states, "n_events": n_events}

    def _due_guard(self, t, y, modes):
        """``(k, key)`` of a stateful guard that is zero at ``(t, y)`` and crossing in its direction
        in the current mode (``direction·dh/dt > 0`` beyond round-off), or ``None``."""
        h = self.h
        n = h.n
        F = h.field(t, y, modes)
        aq = 1.0 + float(np.max(np.abs(y[:n])))
        av = 1.0 + float(np.max(np.abs(y[n:2 * n])))
        aF = 1.0 + float(np.max(np.abs(F)))
        for k, (law, W, sl) in enumerate(h.stateful):
            mode = h._state_modes(modes, k)
            for key, direction in law.guards(mode):
                g, gx, gv, gs, gt = h.law_guard(k, mode, key, y, t)
                gx, gv = W @ gx, W @ gv  # gradients in q, q'
                as_ = 1.0 + float(np.max(np.abs(y[sl]))) if gs.size else 1.0
                scale = float(np.abs(gx).sum()) * aq + float(np.abs(gv).sum()) * av + float(np.abs(gs).sum()) * as_
                if abs(g) > 1e-9 * scale:
                    continue
                rate = float(gx @ F[:n]) + float(gv @ F[n:2 * n]) + float(gs @ F[sl]) + gt
                rscale = (float(np.abs(gx).sum()) + float(np.abs(gv).sum()) + float(np.abs(gs).sum())) * aF
                if direction == 0 or direction * rate < -1e-9 * rscale:
                    continue
                if direction * rate > 1e-9 * rscale:
                    return k, key
        return None

    def _guard(self, t, y, Phi, modes, k, key, variational):
        """Apply guard ``key`` of stateful element ``k`` at ``t``: new modes, reset state, saltation."""
        h = self.h
        n, m = h.n, h.dim
        law, W, sl = h.stateful[k]
        mode = h._state_modes(modes, k)
        x, v = h._local(k, y)
        ns, mi = sl.stop - sl.start, W.shape[1]
        new_mode, s_new, Rx, Rv, Rs = law.transition(mode, key, x, v, y[sl], h._law_time(t), h.omega)
        Rx = np.asarray(Rx, dtype=float).reshape(ns, mi)
        Rv = np.asarray(Rv, dtype=float).reshape(ns, mi)
        y_new = y.copy()
        y_new[sl] = s_new
        new_modes = h.release(t, y_new, h._with_state_modes(modes, k, new_mode))
        if variational:
            _, hx, hv, hs, ht = h.law_guard(k, mode, key, y, t)
            grad = np.zeros(m)
            grad[:n] = W @ hx
            grad[n:2 * n] = W @ hv
            grad[sl] = hs
            R = np.eye(m)
            R[sl] = 0.0
            R[sl, :n] = Rx @ W.T
            R[sl, n:2 * n] = Rv @ W.T
            R[sl, sl] = np.asarray(Rs, dtype=float).reshape(ns, ns)
            S = hybrid_saltation(h.field(t, y, modes), h.field(t, y_new, new_modes), grad, ht, R)
            Phi = S @ Phi
        comp = [i for i in range(len(mode)) if mode[i] != new_mode[i]]
        c = comp[0] if comp else 0
        rec = {"time": t, "element": h.n_switching + k, "component": c, "kind": _event_kind(mode[c], new_mode[c]),
               "from": mode[c], "to": int(new_mode[c])}
        return new_modes, y_new, Phi, rec

    def sample(self, segments, tau):
        """States ``y(τ)`` at sorted times ``tau`` from recorded segments, shape (dim, len(tau))."""
        m = self.h.dim
        out = np.empty((m, len(tau)))
        tau = np.asarray(tau, dtype=float)
        edges = np.array([s.t1 for s in segments])
        idx = np.minimum(np.searchsorted(edges, tau, side="right"), len(segments) - 1)
        for k in np.unique(idx):
            sel = idx == k
            out[:, sel] = segments[k].sol(tau[sel])[:m]
        return out


class _Closed:
    """Dense output of a closed-form segment (callable like solve_ivp's ``sol``, with ``ts``)."""

    def __init__(self, states, t0, t1, m):
        self._states, self._m = states, m
        self.ts = np.linspace(t0, t1, max(3, 1 + int(np.ceil(32 * (t1 - t0) / max(t1 - t0, 1e-300)))))
        self.sol = self

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return self._states(t)[:, : self._m].T


class _Still:
    """Stand-in for an empty segment's solve_ivp result."""

    def __init__(self, y, m):
        self.sol = lambda t, y=y: np.repeat(np.asarray(y)[:, None], np.size(t), axis=1)
        self.sol.ts = None


def _event_kind(before, after):
    if after == 0:
        return "stick"
    if before == 0:
        return "stick_exit"
    return "reversal"
