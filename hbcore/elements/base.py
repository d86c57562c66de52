"""Layer: declaration.  The element contract: :class:`Element`, its sample grid and its forces.

See :mod:`hbcore.elements` for the kinds of element and how they are consumed.
"""

import abc
from dataclasses import dataclass

import numpy as np


__all__ = ["Element", "ElementForces", "SampleGrid"]


@dataclass(frozen=True)
class SampleGrid:
    """Times at which an element is evaluated.

    Attributes
    ----------
    tau : ndarray, shape (K,)
        Sample times.
    omega : float
        Excitation frequency ``Ω``.
    subharmonic : int
        Response index ``ν`` (the response period is ``2πν/Ω``).
    key : tuple or None
        For the AFT grid of a basis ``(n_samples, subharmonic)``: the phases of the samples then
        depend on nothing else, so an element may cache its load samples under this key.
        ``None`` for arbitrary (time-domain) grids.
    """

    tau: np.ndarray
    omega: float
    subharmonic: int = 1
    key: tuple = None

    def load_phase(self, kappa=1):
        """Load phase ``φ = Ωτ/κ`` (mod 2π) of an element whose time dependence has period ``2πκ/Ω``."""
        if self.key is not None:
            n_samples, nu = self.key
            j = np.arange(n_samples)
            # Exact rational phases of the AFT grid: independent of Ω and free of round-off drift.
            return 2.0 * np.pi * np.mod(j * nu, n_samples * kappa) / (n_samples * kappa)
        return np.mod(self.omega * np.asarray(self.tau, dtype=float) / kappa, 2.0 * np.pi)


@dataclass(frozen=True, init=False)
class ElementForces:
    """Force of an element and its partial derivatives at the samples, each of shape (K,).

    ``None`` means identically zero.  ``d_balance`` is used only by elements with
    ``uses_balance_force = True`` (see :class:`Element`).

    ``tangent_x`` and ``tangent_v`` (elements with internal state, :class:`HystereticElement`)
    are the *full* derivatives ``∂f_k/∂x_j`` and ``∂f_k/∂x'_j`` of the settled periodic force
    samples with respect to all displacement / velocity samples, shape (K, K): an ndarray, a
    ``scipy.sparse`` matrix or any object with ``shape`` and ``@`` (a product with a (K, n)
    array), so a structured tangent need not be formed.  When one of them is given, the harmonic-balance Jacobian uses the
    pair (``None`` in the pair meaning zero) instead of the diagonals ``d_x``, ``d_v``; those
    still carry the *instantaneous* tangent of the law (what a time integrator or the
    monodromy matrix needs).
    """

    force: np.ndarray
    d_x: np.ndarray = None
    d_v: np.ndarray = None
    d_omega: np.ndarray = None
    d_balance: np.ndarray = None
    tangent_x: object = None
    tangent_v: object = None

    def __init__(self, force, d_x=None, d_v=None, d_omega=None, d_balance=None, tangent_x=None, tangent_v=None):
        # Built once per element and residual: the frozen dataclass's generated __init__ (one
        # object.__setattr__ per field) costs twice these plain instance-dict stores.
        d = self.__dict__
        d["force"] = force
        d["d_x"] = d_x
        d["d_v"] = d_v
        d["d_omega"] = d_omega
        d["d_balance"] = d_balance
        d["tangent_x"] = tangent_x
        d["tangent_v"] = tangent_v

    @property
    def has_tangent(self):
        """``True`` when the full sample-to-sample tangent is given (an element with state)."""
        return self.tangent_x is not None or self.tangent_v is not None


class Element(abc.ABC):
    """Base class of a nonlinear element law evaluated at sample times.

    Contract for implementers:

    1. Implement :meth:`evaluate` ``(x, v, grid, balance=None) -> ElementForces``; ``x`` and ``v``
       are the local displacement and velocity samples, shape (K,), and ``grid`` a
       :class:`SampleGrid`.  Return the force and its partials ``∂f/∂x``, ``∂f/∂x'``, ``∂f/∂Ω``
       (``None`` where zero).  Vectorise over the samples; never loop in Python.
    2. Set ``kappa`` (class or instance attribute, default 1) to the index of the element's explicit
       time dependence: its period is ``2πκ/Ω``.  The response index ``ν`` must be a multiple of it.
    3. Set ``direction`` to the force direction ``w`` (shape (n_dof,)) for multi-DOF systems; ``None``
       means ``w = [1]``.
    4. Optionally set ``uses_balance_force = True``: :meth:`evaluate` then also receives ``balance``,
       the samples of the force the rest of the system exerts along ``w`` at the current iterate
       (forcing minus linear and other element forces, divided by ``wᵀw``), and may return its
       derivative ``d_balance``.  This is how a dynamic-Lagrangian (DLFT) law enforces a
       set-valued constraint exactly.  Such elements cannot be integrated in time by
       :func:`hbcore.simulate` unless they also accept ``balance=None``.
    5. Optionally override :meth:`required_samples` (exact-AFT sample bound; ``None`` if unknown),
       :meth:`homotopy` (a copy with a regularisation scaled by a factor, used by sweeps to
       retry hard points) and :meth:`time_domain` (a law usable by time integrators).
    6. Set ``time_varying`` to ``False`` if the law does not depend explicitly on ``τ`` (no load
       phase), ``True`` if it does.  :func:`hbcore.limit_cycle` (an autonomous system, the
       frequency unknown) accepts only elements that declare ``False``; ``None`` means undeclared.
    """

    kappa = 1
    direction = None
    uses_balance_force = False
    name = None
    time_varying = None

    @abc.abstractmethod
    def evaluate(self, x, v, grid, balance=None):
        """Force and partial derivatives at the samples; see the class contract."""

    def required_samples(self, basis):
        """Smallest AFT sample count for which this law is transformed exactly, or ``None``."""
        return None

    def homotopy(self, factor):
        """A copy whose regularisation is ``factor`` times larger, or ``None`` if it has none."""
        return None

    def time_domain(self):
        """The law to use for time integration (default: the element itself)."""
        return self

    def events(self):
        """Optional: the element's set-valued switching law (:class:`hbcore.switching.SwitchingLaw`).

        Elements that jump when their direction velocity ``wᵀq'`` changes sign return their
        branches here, so that :func:`hbcore.refine` and :func:`hbcore.floquet` integrate them
        event by event (Filippov sense) with saltation matrices.  Default ``None``: smooth.
        """
        return None

    def __repr__(self):
        label = self.name or type(self).__name__
        return f"<{type(self).__name__} {label!r} kappa={self.kappa}>"
