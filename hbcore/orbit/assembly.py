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
how they are evaluated (:meth:`~ElementKind.evaluator`, default ``element.evaluate``) and, for the
time-domain paths, their pointwise law (:meth:`~ElementKind.point_law`), and
:func:`register_kind` it (it is tried before the built-in ones).  The ``uses_balance_force``
attribute of :class:`hbcore.Element` keeps working: it is what the ``balance`` kind matches.

:func:`sampled_forces` is the one time-domain assembly: the force vector and its stiffness and
damping partials ``Σ W (∂f/∂x) Wᵀ`` at any set of states, used by the event-driven vector field
(:class:`hbcore.orbit.hybrid.HybridSystem`), :func:`hbcore.simulate` and the monodromy method;
its entries come from :func:`pointwise` (a law, its input directions and its kind).
"""

import numpy as np

from ..elements import HystereticElement, MultiInputElement

__all__ = ["ElementKind", "direction", "element_entries", "kind_of", "needs_balance", "pointwise", "register_kind",
           "sampled_forces"]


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


class _Multi(ElementKind):
    name, multi = "multi", True

    def evaluator(self, element):
        return element.evaluate_inputs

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
