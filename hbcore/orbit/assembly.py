"""Layer: orbit.  The one element dispatch, from sampled states to forces and partials.

Every discretisation (harmonic balance, the torus, shooting and the time-domain paths, the
monodromy method) asks this module what an element *is* and how its forces are evaluated at
states; none of them reads an element's flags itself.  An element is of one **kind**:

``law``
    a memoryless law ``f(x, x', τ)`` on one coordinate ``x = wᵀq`` (:class:`hbcore.Nonlinearity`);
``balance``
    a law that also receives the balance force ``B`` (a dynamic-Lagrangian, DLFT, contact law:
    its force depends on the rest of the system; no pointwise time-domain form of its own);
``stateful``
    an element with memory (:class:`hbcore.HystereticElement`): its force at the samples of a
    whole period is that of the settled periodic state, with a full sample-to-sample tangent;
``multi``
    a law on several coordinates ``x = Wᵀq`` at once (:class:`hbcore.MultiInputElement`).

:func:`kind_of` returns the kind's adapter (:class:`ElementKind`).  The adapter is the one place
that turns an element's sampled states into its forces and partials:
:meth:`ElementKind.evaluator` gives the function ``(x, v, grid[, balance=B]) ->``
:class:`~hbcore.ElementForces` that harmonic balance (:mod:`hbcore.orbit.harmonic`, its
several-input terms :mod:`hbcore.orbit.harmonic_terms`), the torus (:mod:`hbcore.orbit.torus`) and
the time-domain assembly below call; none of them calls an element's own methods.  What a
discretisation supplies is the states at its samples (and, for the ``balance`` kind, the balance
force); what it does with the forces and partials (AFT, Toeplitz products, a tangent) is its own.
The kind's flags ``balance``, ``stateful`` and ``multi`` say which states it needs.  A new kind is
one adapter: subclass :class:`ElementKind`, say which elements it :meth:`~ElementKind.matches`,
how they are evaluated (:meth:`~ElementKind.evaluator`, default ``element.evaluate``), for the
time-domain paths their pointwise law (:meth:`~ElementKind.point_law`) and, for the event-driven
field, their switching or stateful law (:meth:`~ElementKind.events`; below), and
:func:`register_kind` it (it is tried before the built-in ones).  The ``uses_balance_force``
attribute of :class:`hbcore.Element` keeps working: it is what the ``balance`` kind matches.

:func:`sampled_forces` is the one time-domain assembly of memoryless laws: the force vector and
its stiffness and damping partials ``Σ W (∂f/∂x) Wᵀ`` at any set of states, used by the
event-driven vector field (:class:`hbcore.orbit.hybrid.HybridSystem`), :func:`hbcore.simulate`
and the monodromy method; its entries come from :func:`pointwise` (a law, its input directions
and its kind).

**The event-driven field** (refine, simulate, exact modes, the saltation paths) also takes every
element's forces from here.  :meth:`ElementKind.hybrid_term` turns an element into its *term*
(:func:`hybrid_terms` for a system's elements), one adapter per way a force depends on the
orbit's mode:

:class:`PointwiseTerm`
    a memoryless law ``W f(Wᵀq, Wᵀq', τ)`` (its :func:`pointwise` entry);
:class:`SwitchingTerm`
    a :class:`~hbcore.switching.SwitchingLaw` on ``v = wᵀq'``: in slip mode ``±1`` the branch
    force ``w f_±`` and its partials, nothing while it sticks (mode 0: the stick force is the
    constraint's);
:class:`StatefulTerm`
    a :class:`~hbcore.switching.StatefulLaw` on ``x = Wᵀq`` with a state ``s`` in ``y = (q, q', s)``:
    its force ``W f`` and partials in ``(q, q', s)``, its rate ``s'`` with ``∂s'/∂y``, its guards
    with their gradients in ``y`` and its resets with ``∂y⁺/∂y`` (what the saltation matrices need).

A mode-dependent term answers ``forces(modes, q, q', y, τ, Ω, jac) -> (F, ∂F/∂q, ∂F/∂q', ∂F/∂s)``
(or ``None``: no force in this mode) and ``power(...)``; :class:`~hbcore.orbit.hybrid.HybridSystem`
only composes them (sums the forces, adds the constrained stick dynamics, the events and the
saltation matrices of :mod:`hbcore.orbit.flow`).  Which law an element integrates by comes from
its kind, :meth:`ElementKind.events` (default ``element.events()``; :func:`event_law`), so a kind
that builds an element's switching or stateful law from its data is again one adapter: the
event-driven field, ``refine`` and the routing of :func:`hbcore.floquet` use it unchanged.  A
term computes what does not change along the orbit (``w wᵀ``, its slices of the state and the
mode tuple) once, when the field is built: the field is evaluated at every integrator stage.
"""

import numpy as np

from ..elements import HystereticElement, MultiInputElement
from ..errors import DeclarationError
from ..switching import StatefulLaw

__all__ = ["ElementKind", "PointwiseTerm", "StatefulTerm", "SwitchingTerm", "direction", "element_entries", "event_law",
           "hybrid_terms", "kind_of", "needs_balance", "pointwise", "register_kind", "sampled_forces"]


class ElementKind:
    """Adapter of one kind of element (module docstring).

    Attributes
    ----------
    name : str
    balance : bool
        ``evaluate`` takes and differentiates in the balance force (harmonic balance only).
    stateful : bool
        The force at the samples of one period is that of a settled state (full tangents).
    multi : bool
        Several inputs ``Wᵀq``: ``evaluate_inputs`` and the element's ``directions`` (n, m).
    """

    name = "law"
    balance = False
    stateful = False
    multi = False

    @staticmethod
    def matches(element):
        """Whether ``element`` is of this kind."""
        return True

    def inputs(self, element, n_dof):
        """The input directions ``W``, shape (n_dof, m); ``None`` direction means ``w = [1]``."""
        if self.multi:
            return MultiInputElement.check_directions(element.directions, element.n_inputs)
        return direction(element)[:, None]

    def point_law(self, element):
        """A law with a pointwise form ``f(x, x', τ)`` for time integrators, or ``None``."""
        law = element.time_domain()
        return None if law is None or needs_balance(law) else law

    def evaluator(self, element):
        """The function that turns ``element``'s sampled states into its forces and partials.

        ``f(x, v, grid) -> ElementForces`` with ``x, v`` of shape (n_samples,) (a ``balance`` kind
        is also given ``balance=`` the balance-force samples; a ``multi`` kind gets ``X, V`` of
        shape (m, n_samples) and returns :class:`~hbcore.MultiInputForces`).  A discretisation
        takes it once per problem and calls it on every evaluation (no dispatch on the hot path).
        """
        return element.evaluate

    def evaluate(self, element, x, v, grid, balance=None):
        """``element``'s forces and partials at the sampled states (:meth:`evaluator` called once)."""
        f = self.evaluator(element)
        return f(x, v, grid) if balance is None else f(x, v, grid, balance=balance)

    def events(self, element):
        """The element's event-driven law: a :class:`~hbcore.switching.SwitchingLaw` (branches
        switching at ``wᵀq' = 0``), a :class:`~hbcore.switching.StatefulLaw` (modes of an internal
        state) or ``None`` (smooth); default ``element.events()``."""
        return element.events()

    def hybrid_term(self, element, index, n_dof, *, laws="exact"):
        """The element's term in the event-driven field (:class:`SwitchingTerm`,
        :class:`StatefulTerm` or :class:`PointwiseTerm`), ``index`` its place in the system.

        ``laws='exact'`` (refine): every law that :meth:`events` gives is integrated event by event,
        a regularised ``sign`` law by its exact branches; ``'declared'`` (simulate): the element's
        own time-domain law, its events only where it has none.
        """
        td = element.time_domain()
        law = self.events(element) if (laws == "exact" or td is None or needs_balance(td)) else None
        if isinstance(law, StatefulLaw):
            w = _hybrid_direction(index, element, law, "a hybrid law", "coordinate wᵀq", n_dof)
            return StatefulTerm(law, w[:, None], index, several=False)
        if law is not None:
            return SwitchingTerm(law, _hybrid_direction(index, element, law, "switching", "switching velocity wᵀq'",
                                                        n_dof), index)
        point = self.point_law(element)
        if point is None:
            hint = (" An element with internal state integrates through its hybrid law: return an "
                    "hbcore.StatefulLaw from events()." if getattr(element, "has_state", False) else "")
            raise DeclarationError(
                f"nonlinearities[{index}] ({element!r}) has no time-domain law and declares no switching "
                "(Element.events()); the event-driven integrator cannot evaluate it." + hint
            )
        return PointwiseTerm(point, direction(point)[:, None], index)


class _Multi(ElementKind):
    name, multi = "multi", True

    def evaluator(self, element):
        return element.evaluate_inputs

    def hybrid_term(self, element, index, n_dof, *, laws="exact"):
        if element.time_domain() is not None:
            return super().hybrid_term(element, index, n_dof, laws=laws)
        W = MultiInputElement.check_directions(element.directions, element.n_inputs)
        if W.shape[0] != n_dof:
            raise DeclarationError(f"nonlinearities[{index}]: `directions` must have shape ({n_dof}, "
                                   f"{element.n_inputs}), got {W.shape}.")
        law = self.events(element)
        if isinstance(law, StatefulLaw):  # several inputs with internal state (2-D contact)
            return StatefulTerm(law, W, index, several=True)
        if getattr(element, "has_state", False) or law is not None:
            raise DeclarationError(
                f"nonlinearities[{index}] ({element!r}) has several inputs and internal state but no hybrid law "
                "(events() returning an hbcore.StatefulLaw); the event-driven integrator cannot "
                "evaluate it (memoryless several-input elements need none)."
            )
        return PointwiseTerm(element, W, index, multi=True)

    @staticmethod
    def matches(element):
        return isinstance(element, MultiInputElement) or (
            hasattr(element, "evaluate_inputs") and getattr(element, "n_inputs", None) is not None)


class _Stateful(ElementKind):
    name, stateful = "stateful", True

    @staticmethod
    def matches(element):
        return isinstance(element, HystereticElement) or bool(getattr(element, "has_state", False))


class _Balance(ElementKind):
    name, balance = "balance", True

    @staticmethod
    def matches(element):
        return bool(getattr(element, "uses_balance_force", False))


_KINDS = [_Multi(), _Stateful(), _Balance()]
_LAW = ElementKind()


def register_kind(kind):
    """Add an element kind (an :class:`ElementKind` instance), tried before the built-in kinds."""
    if not isinstance(kind, ElementKind):
        raise TypeError(f"`kind` must be an hbcore.orbit.assembly.ElementKind, got {type(kind).__name__}.")
    _KINDS.insert(0, kind)
    return kind


def kind_of(element):
    """The :class:`ElementKind` of ``element`` (the first registered kind that matches)."""
    for kind in _KINDS:
        if kind.matches(element):
            return kind
    return _LAW


def event_law(element):
    """The event-driven law of ``element`` (its kind's :meth:`ElementKind.events`): a switching
    law, a stateful law or ``None``."""
    return kind_of(element).events(element)


def needs_balance(element):
    """Whether ``element`` takes the balance force (its kind's ``balance`` flag)."""
    return kind_of(element).balance


def direction(element):
    """The direction ``w`` of a one-input element, float array (n_dof,); ``None`` means ``[1.]``."""
    w = getattr(element, "direction", None)
    return np.ones(1) if w is None else np.asarray(w, dtype=float)


def pointwise(law, W):
    """An entry of :func:`sampled_forces`: ``(law, W, its evaluator, several inputs?)``.

    ``law`` has a pointwise form (an element's :meth:`ElementKind.point_law`, or a several-input
    element), ``W`` its input directions, shape (n, m_in)."""
    kind = kind_of(law)
    return law, W, kind.evaluator(law), bool(W.shape[1] > 1 or kind.multi)


def element_entries(elements, n_dof):
    """The :func:`pointwise` entries of ``elements`` themselves on ``n_dof`` coordinates (the
    monodromy method, the equilibria and the start of a limit cycle evaluate the elements at
    states of their own)."""
    return [pointwise(e, kind_of(e).inputs(e, n_dof)) for e in elements]


def sampled_forces(entries, q, qd, grid, *, jac=True):
    """Force vector and partials of pointwise laws at ``m`` states.

    Parameters
    ----------
    entries : sequence
        :func:`pointwise` entries (a law with a pointwise form and its input directions ``W``,
        shape (n, m_in): one column for a one-input law, several for a several-input law), or
        plain ``(law, W)`` pairs (their kind looked up on each call).
    q, qd : ndarray, shape (n, m)
        Displacements and velocities.
    grid : SampleGrid
        The ``m`` times.
    jac : bool
        Also return the partials.

    Returns
    -------
    f : ndarray, shape (n, m)
        ``Σ W f(Wᵀq, Wᵀq', τ)``.
    kx, kv : ndarray, shape (m, n, n), or None
        ``Σ W (∂f/∂x) Wᵀ`` and ``Σ W (∂f/∂x') Wᵀ`` per state (``None`` without ``jac``).
    """
    n, m = q.shape
    f = np.zeros((n, m))
    kx = np.zeros((m, n, n)) if jac else None
    kv = np.zeros((m, n, n)) if jac else None
    for entry in entries:
        law, W, evaluate, multi = entry if len(entry) == 4 else pointwise(*entry)
        if multi:
            out = evaluate(W.T @ q, W.T @ qd, grid)
            f += W @ np.asarray(out.force, dtype=float)
            if jac:
                for part, target in ((out.d_x, kx), (out.d_v, kv)):
                    if part is not None:
                        target += np.einsum("ai,ijk,bj->kab", W, np.asarray(part, dtype=float), W)
            continue
        w = W[:, 0]
        out = evaluate(w @ q, w @ qd, grid)
        f += np.outer(w, np.broadcast_to(np.asarray(out.force, dtype=float), (m,)))
        if jac:
            ww = np.outer(w, w)
            for part, target in ((out.d_x, kx), (out.d_v, kv)):
                if part is not None:
                    target += np.broadcast_to(np.asarray(part, dtype=float), (m,))[:, None, None] * ww
    return f, kx, kv


# ------------------------------------------------------------------ the event-driven field
def _hybrid_direction(index, element, law, what, coordinate, n_dof):
    """The direction ``w`` (n_dof,) of an event-driven law (its own, else the element's)."""
    w = law.direction if law.direction is not None else element.direction
    if w is None:
        if n_dof != 1:
            raise DeclarationError(
                f"nonlinearities[{index}] ({element!r}) declares {what} but no direction; a {n_dof}-DOF system "
                f"needs the direction w of its {coordinate}."
            )
        w = np.ones(1)
    w = np.asarray(w, dtype=float)
    if w.shape != (n_dof,) or not np.any(w):
        raise DeclarationError(f"nonlinearities[{index}]: {what} direction must be a non-zero ({n_dof},) vector, "
                               f"got {w!r}.")
    return w


class PointwiseTerm:
    """A memoryless law in the event-driven field, ``W f(Wᵀq, Wᵀq', τ)`` (one :func:`pointwise`
    entry; its forces come from :func:`sampled_forces`).

    Attributes
    ----------
    law, W : the law with a pointwise form and its input directions, shape (n, m_in)
    multi : bool
        Several inputs (a several-input element's own law).
    index : int
        Its place in ``system.nonlinearities``.
    """

    role = "pointwise"

    def __init__(self, law, W, index, *, multi=False):
        self.law, self.W, self.index, self.multi = law, W, int(index), bool(multi)
        self.entry = pointwise(law, W)


class SwitchingTerm:
    """A switching law (:class:`hbcore.switching.SwitchingLaw`) on ``v = wᵀq'`` in the event-driven
    field: in slip mode ``±1`` its branch ``w f_±(wᵀq, wᵀq', τ)`` and the partials ``w wᵀ ∂f/∂x``,
    ``w wᵀ ∂f/∂x'``; while it sticks (mode 0) its force is the constraint's (``hybrid.py``).

    Attributes
    ----------
    law, w : the law and its direction, shape (n,)
    index : int
        Its place in ``system.nonlinearities``.
    mode : int
        Its entry in the mode tuple (set by :meth:`place`).
    """

    role = "switching"

    def __init__(self, law, w, index):
        self.law, self.w, self.index = law, w, int(index)
        self.ww = np.outer(w, w)  # the rank-one partials' pattern, once (the field is evaluated per stage)
        self.mode = None

    def place(self, mode):
        """Put the term at entry ``mode`` of the mode tuple."""
        self.mode = int(mode)

    def forces(self, modes, q, qd, y, tau, omega, jac):
        """``(F (n,), ∂F/∂q (n, n) or None, ∂F/∂q' or None, None)`` in ``modes``, or ``None`` while it
        sticks (no partials when the branch has none)."""
        side = modes[self.mode]
        if side == 0:
            return None
        f, fx, fv = self.law.branch(side, float(self.w @ q), float(self.w @ qd), tau, omega)
        if jac and (fx or fv):
            return self.w * f, self.ww * fx, self.ww * fv, None
        return self.w * f, None, None, None

    def power(self, modes, q, qd, y, tau, omega):
        """``f v``, the power it takes at ``(q, q')`` (none while it sticks: ``v = 0``)."""
        side = modes[self.mode]
        if side == 0:
            return 0.0
        v = float(self.w @ qd)
        return self.law.branch(side, float(self.w @ q), v, tau, omega)[0] * v

    def powers(self, modes, tau, QD, omega):
        """:meth:`power` at the times ``tau`` (k,) of one mode set, velocities ``QD`` (n, k), in one
        call of the law's vectorised branch (``branches_at``); ``None`` when it has none."""
        side = modes[self.mode]
        if side == 0:
            return np.zeros(np.size(tau))
        at = getattr(self.law, "branches_at", None)
        f = None if at is None else at(side, tau, omega)
        return None if f is None else f * (self.w @ QD)


class StatefulTerm:
    """A law with internal state (:class:`hbcore.switching.StatefulLaw`) on ``x = Wᵀq`` in the
    event-driven field: in its modes the force ``W f(x, x', s, τ)`` with the partials ``W f_x Wᵀ``,
    ``W f_v Wᵀ``, ``W f_s``, and the rate ``s'`` with ``∂s'/∂(q, q', s)``.

    Attributes
    ----------
    law, W : the law and its input directions, shape (n, m)
    several : bool
        The law takes ``(m,)`` arrays (several inputs); ``False``: floats (one input, ``m = 1``).
    index : int
        Its place in ``system.nonlinearities``.
    n_states : int
    states, modes : slice
        Its state in ``y = (q, q', s)`` and its entries in the mode tuple (set by :meth:`place`).
    """

    role = "stateful"

    def __init__(self, law, W, index, *, several):
        self.law, self.W, self.index, self.several = law, W, int(index), bool(several)
        self.n_states = int(law.n_states)
        self.n, self.m = W.shape
        self.states = self.modes = self.columns = None

    def place(self, state, mode):
        """Put the state at ``y[state:state + n_states]`` and the modes at ``modes[mode:...]``."""
        k = self.n_states
        self.states, self.modes = slice(state, state + k), slice(mode, mode + k)
        self.columns = slice(state - 2 * self.n, state - 2 * self.n + k)  # its columns of s alone

    def inputs(self, y):
        """``(x, v)`` at the state ``y``: floats (one input) or (m,) arrays."""
        n = self.n
        x, v = self.W.T @ y[:n], self.W.T @ y[n:2 * n]
        return (x, v) if self.several else (float(x[0]), float(v[0]))

    def _call(self, which, rows, modes, y, tau, omega):
        x, v = self.inputs(y)
        out, d_x, d_v, d_s = which(tuple(modes[self.modes]), x, v, y[self.states], tau, omega)
        m, ns = self.m, self.n_states
        return (np.atleast_1d(np.asarray(out, dtype=float)), np.asarray(d_x, dtype=float).reshape(rows, m),
                np.asarray(d_v, dtype=float).reshape(rows, m), np.asarray(d_s, dtype=float).reshape(rows, ns))

    def force(self, modes, y, tau, omega):
        """``(f (m,), f_x (m, m), f_v (m, m), f_s (m, n_s))`` of the law in ``modes``."""
        return self._call(self.law.force, self.m, modes, y, tau, omega)

    def forces(self, modes, q, qd, y, tau, omega, jac):
        """``(F (n,), ∂F/∂q (n, n), ∂F/∂q' (n, n), ∂F/∂s (n, n_s))`` in ``modes`` (partials ``None``
        without ``jac``)."""
        f, fx, fv, fs = self._call(self.law.force, self.m, modes, y, tau, omega)
        W = self.W
        if not jac:
            return W @ f, None, None, None
        return W @ f, W @ fx @ W.T, W @ fv @ W.T, W @ fs

    def add_rates(self, sd, J, modes, y, tau, omega):
        """Write ``s'`` into its rows of ``sd`` (n_states,) and, unless ``J`` is ``None``, ``∂s'/∂y``
        into its rows of ``J`` (n_states, dim)."""
        rows, n, W = self.columns, self.n, self.W
        r, rx, rv, rs = self._call(self.law.rate, self.n_states, modes, y, tau, omega)
        sd[rows] = r
        if J is not None:
            J[rows, :n] = rx @ W.T
            J[rows, n:2 * n] = rv @ W.T
            J[rows, self.states] = rs

    def guard(self, mode, key, y, tau, omega):
        """``(h, ∂h/∂x (m,), ∂h/∂v (m,), ∂h/∂s (n_s,), ∂h/∂τ)`` of guard ``key`` in ``mode``."""
        x, v = self.inputs(y)
        h, hx, hv, hs, ht = self.law.guard(mode, key, x, v, y[self.states], tau, omega)
        m = self.m
        return (float(h), np.asarray(hx, dtype=float).reshape(m), np.asarray(hv, dtype=float).reshape(m),
                np.atleast_1d(np.asarray(hs, dtype=float)), float(ht))

    def guard_gradient(self, mode, key, y, tau, omega, dim):
        """``(h, ∇h (dim,), ∂h/∂τ)`` of guard ``key`` in ``mode``, the gradient in ``y = (q, q', s)``."""
        h, hx, hv, hs, ht = self.guard(mode, key, y, tau, omega)
        n, W = self.n, self.W
        grad = np.zeros(dim)
        grad[:n] = W @ hx
        grad[n:2 * n] = W @ hv
        grad[self.states] = hs
        return h, grad, ht

    def reset(self, mode, key, y, tau, omega, *, jac=True):
        """``(new modes, y⁺ (dim,), ∂y⁺/∂y (dim, dim) or None without jac)`` after guard ``key``
        fired in ``mode``: the law's transition of its own state, the rest of ``y`` kept."""
        x, v = self.inputs(y)
        sl, ns, m, n, W = self.states, self.n_states, self.m, self.n, self.W
        new_mode, s_new, Rx, Rv, Rs = self.law.transition(mode, key, x, v, y[sl], tau, omega)
        y_new = y.copy()
        y_new[sl] = s_new
        if not jac:
            return new_mode, y_new, None
        R = np.eye(y.size)
        R[sl] = 0.0
        R[sl, :n] = np.asarray(Rx, dtype=float).reshape(ns, m) @ W.T
        R[sl, n:2 * n] = np.asarray(Rv, dtype=float).reshape(ns, m) @ W.T
        R[sl, sl] = np.asarray(Rs, dtype=float).reshape(ns, ns)
        return new_mode, y_new, R

    def power(self, modes, q, qd, y, tau, omega):
        """``f · v``, the power it takes at the state ``y``."""
        return float(self.force(modes, y, tau, omega)[0] @ (self.W.T @ qd))

    def seed(self, Q, V, grid):
        """The law's settled state at τ = 0 from one period of samples ``Q, V`` (n, K), (n_states,)."""
        x, v = self.W.T @ Q, self.W.T @ V  # (m, K): one row for a single input
        if not self.several:
            x, v = x[0], v[0]
        return np.atleast_1d(np.asarray(self.law.seed(x, v, grid), dtype=float))


def hybrid_terms(elements, n_dof, *, laws="exact"):
    """The terms of ``elements`` in the event-driven field: each element's kind's
    :meth:`ElementKind.hybrid_term`, in the order of ``elements``."""
    return [kind_of(e).hybrid_term(e, i, n_dof, laws=laws) for i, e in enumerate(elements)]
