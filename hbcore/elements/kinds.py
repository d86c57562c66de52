"""Layer: declaration.  Elements with internal state (hysteresis) and elements of several inputs.

See :mod:`hbcore.elements` for the contract they extend (:class:`~hbcore.Element`).
"""

import abc
from dataclasses import dataclass

import numpy as np

from .. import _validate
from ..errors import DeclarationError
from .base import Element

__all__ = ["HystereticElement", "MultiInputElement", "MultiInputForces", "PeriodicMarch"]



@dataclass(frozen=True)
class PeriodicMarch:
    """Outcome of :meth:`HystereticElement.march_periodic`.

    Attributes
    ----------
    force : ndarray, shape (K,)
        Settled periodic force samples (NaN when not ``settled``).
    tangent_x, tangent_v : ndarray, shape (K, K)
        ``∂f_k/∂x_j`` and ``∂f_k/∂x'_j`` of the settled periodic samples, the dependence of the
        periodic initial state on the samples included.
    d_x, d_v : ndarray, shape (K,)
        Instantaneous (per-sample) partials of the law.
    settled : bool
        The state repeated to ``tol`` after a whole period.
    n_periods : int
        Periods marched.
    mismatch : float
        ``max|s(T) − s(0)|`` of the last period marched.
    """

    force: np.ndarray
    tangent_x: np.ndarray
    tangent_v: np.ndarray
    d_x: np.ndarray
    d_v: np.ndarray
    settled: bool
    n_periods: int
    mismatch: float


class HystereticElement(Element):
    """Base class of an element with internal state (hysteresis: Jenkins, Iwan, Bouc-Wen, ...).

    Its force at a time depends on the history of the local displacement, not only on the
    current ``x, x', τ``.  Contract for implementers (in addition to :class:`Element`'s):

    1. :meth:`evaluate` receives the samples of **one whole response period in time order** (the
       AFT grid, or any ordered grid over one period such as the monodromy method's) and returns
       the force of the **settled periodic state**: the state after the last sample, wrapped
       round to the first, equals the state the march started from.  How the element finds that
       state is its own business: an exact periodic return map (a Jenkins slider's state is fixed
       by any sample where it slips; start the march there) or marching repeated periods until
       the state repeats (:meth:`march_periodic`, the generic, slower route).
    2. It returns the **consistent tangent**: ``ElementForces.tangent_x`` / ``tangent_v``, the
       derivatives of those settled samples with respect to *all* displacement / velocity
       samples, shape (K, K) (dense or ``scipy.sparse``), including how the periodic initial
       state moves with the samples.  The harmonic-balance Jacobian is then exact and Newton
       converges as for a memoryless law.  ``d_x`` / ``d_v`` carry the instantaneous tangent
       (stick: the spring; slip: zero), used by :class:`hbcore.Monodromy`.
    3. A state that does not settle is reported, never looped on without bound: return a force
       of NaN (after logging why); the residual becomes non-finite and the solve ends with
       status ``NONFINITE`` (``Solution.success`` is ``False``).
    4. :meth:`time_domain` returns ``None`` by default: the law has no pointwise form
       ``f(x, x', τ)`` for :func:`hbcore.simulate`; a plugin supplies its own integrator.
    """

    has_state = True
    #: Defaults of :meth:`march_periodic`.
    settle_tol = 1e-12
    max_periods = 200

    def time_domain(self):
        return None

    @staticmethod
    def march_periodic(step, state0, x, v, *, tol=None, max_periods=None):
        """March a per-sample state update over repeated periods until the state repeats.

        Parameters
        ----------
        step : callable ``step(s, k, x_k, v_k) -> (s_new, f_k, S, s_x, s_v, f_s, f_x, f_v)``
            One sample of the law: the new state ``s_new`` (shape (n_s,)), the force ``f_k`` and
            the partials ``S = ∂s_new/∂s`` (n_s, n_s), ``s_x, s_v = ∂s_new/∂x_k, ∂s_new/∂x'_k``
            (n_s,), ``f_s = ∂f_k/∂s`` (n_s,) (``s`` the state *before* the step), ``f_x, f_v``.
        state0 : array_like, shape (n_s,)
            Start of the first period.
        x, v : ndarray, shape (K,)
            Samples of one period, in time order.
        tol : float, optional
            Settled when ``max|s(T) − s(0)| <= tol·(1 + max|s|)`` (default :attr:`settle_tol`).
        max_periods : int, optional
            Give up after this many periods (default :attr:`max_periods`).

        Returns
        -------
        PeriodicMarch
            The tangent includes ``∂s(0)/∂(x, x')`` of the periodic state, from the period map's
            sensitivities: ``(I − Φ_s) ds0 = Φ_x dx + Φ_v dv`` (least squares when the periodic
            state is not unique, e.g. a slider that never slips).

        Notes
        -----
        A Python loop over the samples (``O(n_s K²)`` for the tangent): the generic route for a
        new law; a production element should find its periodic state exactly and vectorise.
        """
        tol = HystereticElement.settle_tol if tol is None else _validate.finite_float("tol", tol, minimum=0.0)
        max_periods = HystereticElement.max_periods if max_periods is None else _validate.positive_int(
            "max_periods", max_periods)
        x = np.asarray(x, dtype=float)
        v = np.zeros_like(x) if v is None else np.asarray(v, dtype=float)
        K = x.size
        s = np.atleast_1d(np.asarray(state0, dtype=float)).copy()
        n = 0
        mismatch = np.inf
        while n < max_periods:
            start = s.copy()
            for k in range(K):
                s = np.atleast_1d(step(s, k, x[k], v[k])[0]).astype(float)
            n += 1
            mismatch = float(np.max(np.abs(s - start)))
            if mismatch <= tol * (1.0 + float(np.max(np.abs(s)))):
                break
        settled = mismatch <= tol * (1.0 + float(np.max(np.abs(s))))
        if not settled:
            nan = np.full(K, np.nan)
            return PeriodicMarch(nan, np.full((K, K), np.nan), np.full((K, K), np.nan), nan, nan,
                                 False, n, mismatch)
        # One more period from the settled state with forward sensitivities.
        ns = s.size
        Phi_s = np.eye(ns)
        sx = np.zeros((ns, K))
        sv = np.zeros((ns, K))
        f = np.empty(K)
        fx_d = np.empty(K)
        fv_d = np.empty(K)
        Fs = np.empty((K, ns))       # ∂f_k/∂s(0)
        Fx = np.zeros((K, K))        # ∂f_k/∂x_j at fixed s(0)
        Fv = np.zeros((K, K))
        for k in range(K):
            s_new, fk, S, s_x, s_v, f_s, f_x, f_v = step(s, k, x[k], v[k])
            S = np.atleast_2d(np.asarray(S, dtype=float))
            f_s = np.atleast_1d(np.asarray(f_s, dtype=float))
            f[k], fx_d[k], fv_d[k] = fk, f_x, f_v
            Fs[k] = f_s @ Phi_s
            Fx[k] = f_s @ sx
            Fv[k] = f_s @ sv
            Fx[k, k] += f_x
            Fv[k, k] += f_v
            sx = S @ sx
            sv = S @ sv
            sx[:, k] += np.atleast_1d(s_x)
            sv[:, k] += np.atleast_1d(s_v)
            Phi_s = S @ Phi_s
            s = np.atleast_1d(np.asarray(s_new, dtype=float))
        A = np.eye(ns) - Phi_s
        ds0 = np.linalg.lstsq(A, np.hstack([sx, sv]), rcond=1e-10)[0]
        tangent_x = Fx + Fs @ ds0[:, :K]
        tangent_v = Fv + Fs @ ds0[:, K:]
        return PeriodicMarch(f, tangent_x, tangent_v, fx_d, fv_d, True, n + 1, mismatch)


# --------------------------------------------------------------------------------------------
# Elements with several inputs
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MultiInputForces:
    """Forces of an element with ``m`` inputs and their partials at the ``K`` samples.

    Attributes
    ----------
    force : ndarray, shape (m, K)
        ``f_i`` along input ``i`` (the system receives ``W f``).
    d_x, d_v : ndarray, shape (m, m, K), optional
        Per-sample partials ``∂f_i/∂x_j``, ``∂f_i/∂x'_j`` (``None``: zero).
    d_omega : ndarray, shape (m, K), optional
    tangent_x, tangent_v : optional
        For inputs with internal state (see :class:`HystereticElement`): the full derivatives of
        the settled samples, shape (m·K, m·K), component-major (row ``i·K + k``, column
        ``j·K + l``), as an ndarray, ``scipy.sparse`` matrix or any object with ``shape`` and
        ``@``.  When given, the Jacobian uses them instead of ``d_x``, ``d_v``.
    """

    force: np.ndarray
    d_x: np.ndarray = None
    d_v: np.ndarray = None
    d_omega: np.ndarray = None
    tangent_x: object = None
    tangent_v: object = None

    @property
    def has_tangent(self):
        return self.tangent_x is not None or self.tangent_v is not None


class MultiInputElement(Element):
    """Base class of an element acting on several coordinates together (2-D contact, radial rub).

    Contract for implementers:

    1. Set ``directions``, shape (n_dof, m): column ``i`` is the direction ``w_i`` of input ``i``;
       the element sees the relative coordinates ``x = Wᵀq`` (m of them) and their velocities,
       and its force vector ``f`` (m,) acts on the system as ``W f`` (action = reaction).
       Validate it with :meth:`check_directions`.
    2. Implement :meth:`evaluate_inputs` ``(X, V, grid) -> MultiInputForces`` with ``X, V`` of
       shape (m, K), returning the force (m, K) and the partials ``∂f_i/∂x_j``, ``∂f_i/∂x'_j``
       (m, m, K); vectorise over samples.
    3. An input with internal state (a slider) returns the full tangents ``tangent_x`` /
       ``tangent_v`` (m·K, m·K) of its settled periodic state, as :class:`HystereticElement`
       does for one input; set ``has_state = True`` then (a state that never settles: NaN).
    4. :meth:`time_domain` returns ``None`` unless the law has a pointwise form; the harmonic-
       balance core (residual, Jacobian, ``∂R/∂Ω``, Hill and monodromy stability) handles it.
    """

    directions = None
    has_state = False

    @property
    def n_inputs(self):
        """Number of inputs ``m``."""
        return int(np.shape(self.directions)[1])

    @staticmethod
    def check_directions(directions, n_inputs):
        """``directions`` as a float array of shape (n_dof, n_inputs), or a DeclarationError."""
        try:
            W = np.asarray(directions, dtype=float)
        except (TypeError, ValueError):
            raise DeclarationError(f"`directions` must be a numeric matrix, got {directions!r}.") from None
        if W.ndim == 1 and n_inputs == 1:
            W = W[:, None]
        if W.ndim != 2 or W.shape[1] != n_inputs:
            raise DeclarationError(
                f"`directions` must have shape (n_dof, {n_inputs}) (one column per input), got shape {W.shape}."
            )
        if not np.all(np.isfinite(W)):
            raise DeclarationError("`directions` must contain finite values only.")
        zero = [i for i in range(n_inputs) if not np.any(W[:, i])]
        if zero:
            raise DeclarationError(f"`directions` column(s) {zero} are zero: every input needs a direction.")
        return W

    def evaluate(self, x, v, grid, balance=None):
        raise DeclarationError(
            f"{type(self).__name__} has {self.n_inputs} inputs: call evaluate_inputs(X, V, grid) with X, V of "
            f"shape ({self.n_inputs}, K)."
        )

    @abc.abstractmethod
    def evaluate_inputs(self, X, V, grid):
        """Forces (m, K) and partials (m, m, K) at the samples; see the class contract."""

    def time_domain(self):
        return None
