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

:func:`kind_of` returns the kind's adapter (:class:`ElementKind`); its flags ``balance``,
``stateful`` and ``multi`` are what the discretisations branch on.  A new kind is one adapter:
subclass :class:`ElementKind`, say which elements it :meth:`~ElementKind.matches`, and
:func:`register_kind` it (it is tried before the built-in ones).  The ``uses_balance_force``
attribute of :class:`hbcore.Element` keeps working: it is what the ``balance`` kind matches.

:func:`sampled_forces` is the one time-domain assembly: the force vector and its stiffness and
damping partials ``Σ W (∂f/∂x) Wᵀ`` at any set of states, used by the event-driven vector field
(:class:`hbcore.orbit.hybrid.HybridSystem`), :func:`hbcore.simulate` and the monodromy method.
"""

import numpy as np

from ..elements import HystereticElement, MultiInputElement

__all__ = ["ElementKind", "direction", "kind_of", "needs_balance", "register_kind", "sampled_forces"]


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


class _Multi(ElementKind):
    name, multi = "multi", True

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


def sampled_forces(entries, q, qd, grid, *, jac=True):
    """Force vector and partials of pointwise laws at ``m`` states.

    Parameters
    ----------
    entries : sequence of (law, W)
        A law with a pointwise form (:meth:`ElementKind.point_law`) and its input directions
        ``W``, shape (n, m_in): one column for a one-input law (``law.evaluate``), several for a
        several-input law (``law.evaluate_inputs``).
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
    for law, W in entries:
        if W.shape[1] > 1 or isinstance(law, MultiInputElement):
            out = law.evaluate_inputs(W.T @ q, W.T @ qd, grid)
            f += W @ np.asarray(out.force, dtype=float)
            if jac:
                for part, target in ((out.d_x, kx), (out.d_v, kv)):
                    if part is not None:
                        target += np.einsum("ai,ijk,bj->kab", W, np.asarray(part, dtype=float), W)
            continue
        w = W[:, 0]
        out = law.evaluate(w @ q, w @ qd, grid)
        f += np.outer(w, np.broadcast_to(np.asarray(out.force, dtype=float), (m,)))
        if jac:
            ww = np.outer(w, w)
            for part, target in ((out.d_x, kx), (out.d_v, kv)):
                if part is not None:
                    target += np.broadcast_to(np.asarray(part, dtype=float), (m,))[:, None, None] * ww
    return f, kx, kv
