"""Layer: solvers.  Options, problem adapter and status of the generic continuation (no harmonic balance here)."""

import math
from dataclasses import dataclass

import numpy as np

from .. import _validate
from ..newton import Newton
from ..status import Status

__all__ = ["ContinuationProblem", "ContinuationStatus", "PseudoArclength", "check_lam_bounds", "check_problem"]

_PROTOCOL = ("residual", "jacobian", "dlam")


#: State of a continuation: the one result status, :class:`hbcore.Status` (``RUNNING``,
#: ``FINISHED``, ``FAILED``; compares equal to its name in any case, ``status == 'failed'``).
ContinuationStatus = Status


# ----------------------------------------------------------------------------------------------
# problem adapter and options
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ContinuationProblem:
    """Adapter that turns three plain callables into a continuation problem.

    Parameters
    ----------
    residual : callable ``residual(x, lam) -> ndarray, shape (n,)``
    jacobian : callable ``jacobian(x, lam) -> ndarray or sparse matrix, shape (n, n)``
        ``∂R/∂x``.
    dlam : callable ``dlam(x, lam) -> ndarray, shape (n,)``
        ``∂R/∂λ``.
    """

    residual: object
    jacobian: object
    dlam: object

    def __post_init__(self):
        for name in _PROTOCOL:
            if not callable(getattr(self, name)):
                raise TypeError(f"`{name}` must be callable, got {getattr(self, name)!r}.")


@dataclass(frozen=True)
class PseudoArclength:
    """Options of pseudo-arclength continuation (frozen: use ``dataclasses.replace``).

    Parameters
    ----------
    ds : float
        Initial step length (in the scaled norm ``‖·‖_W``, see the module docstring).
    ds_min, ds_max : float
        Bounds of the step length; ``0 < ds_min <= ds <= ds_max``.
    grow : float
        Largest factor by which an accepted step may lengthen the next one (``>= 1``).
    shrink : float
        Smallest adaptation factor after an accepted step, and the factor applied after a
        rejected step (``0 < shrink < 1``; 0.5 halves the step).
    target_iterations : int
        Newton iterations aimed at per corrector solve: the next step is scaled by
        ``target_iterations / n_iter`` clipped to ``[shrink, grow]``.
    max_halvings : int
        Rejected attempts (each followed by ``ds ← shrink·ds``) allowed in one step before the
        continuation fails.
    theta : float
        Weight of λ in the arclength norm (``> 0``).
    x_scale : float or array_like, shape (n,)
        Typical size of each component of ``x``; the norm divides ``x`` by it (``> 0``).
    max_angle : float
        Largest turning angle (radians, in ``(0, π/2]``) between consecutive tangents; a step
        that turns more is rejected and retried shorter; one whose angle stays above it however
        short the step is across a corner of a non-smooth branch and is accepted (the corner
        test of :meth:`Continuation.step`; reported as a special point ``'corner'``).
    newton : Newton
        Options of the corrector (and of the start-point correction and of the location of
        special points).
    """

    ds: float = 0.05
    ds_min: float = 1e-8
    ds_max: float = 0.5
    grow: float = 2.0
    shrink: float = 0.5
    target_iterations: int = 3
    max_halvings: int = 20
    theta: float = 1.0
    x_scale: object = 1.0
    max_angle: float = 0.5
    newton: Newton = Newton(max_iter=10)

    def __post_init__(self):
        ds_min = _validate.finite_float("ds_min", self.ds_min, minimum=0.0, strict_minimum=True)
        ds = _validate.finite_float("ds", self.ds, minimum=0.0, strict_minimum=True)
        ds_max = _validate.finite_float("ds_max", self.ds_max, minimum=0.0, strict_minimum=True)
        if not ds_min <= ds <= ds_max:
            raise ValueError(
                "`ds_min` <= `ds` <= `ds_max` is required, got "
                f"ds_min={ds_min!r}, ds={ds!r}, ds_max={ds_max!r}."
            )
        _validate.finite_float("grow", self.grow, minimum=1.0)
        shrink = _validate.finite_float("shrink", self.shrink, minimum=0.0, strict_minimum=True)
        if shrink >= 1.0:
            raise ValueError(f"`shrink` must be < 1, got {shrink!r}.")
        _validate.positive_int("target_iterations", self.target_iterations)
        _validate.positive_int("max_halvings", self.max_halvings, minimum=0)
        _validate.finite_float("theta", self.theta, minimum=0.0, strict_minimum=True)
        _validate.finite_float(
            "max_angle", self.max_angle, minimum=0.0, maximum=math.pi / 2, strict_minimum=True
        )
        if not isinstance(self.newton, Newton):
            raise TypeError(f"`newton` must be a hbcore.Newton options object, got {self.newton!r}.")
        scale = _validate.finite_array("x_scale", self.x_scale)
        if scale.ndim > 1 or scale.size == 0 or np.any(scale <= 0):
            raise ValueError(
                f"`x_scale` must be a positive number or a 1-D array of positive numbers, got {self.x_scale!r}."
            )
        # Store a hashable, immutable value (tuples compare cleanly in the dataclass __eq__).
        object.__setattr__(self, "x_scale", float(scale) if scale.ndim == 0 else tuple(map(float, scale)))

    def weights(self, n):
        """Diagonal of the metric ``W``: ``(1/x_scale², θ²)``, shape ``(n + 1,)``."""
        if type(self.x_scale) is float:  # (one scale, the usual case: the same numbers without np.append)
            w = np.full(n + 1, 1.0 / (self.x_scale * self.x_scale))
            w[n] = self.theta**2
            return w
        scale = np.asarray(self.x_scale, dtype=float)
        if scale.ndim == 0:
            scale = np.full(n, float(scale))
        if scale.shape != (n,):
            raise ValueError(
                f"`x_scale` has {scale.size} entries but the problem has n = {n} unknowns."
            )
        return np.append(1.0 / scale**2, self.theta**2)


#: ``PseudoArclength()``, the options of a call without any (frozen: one instance serves every
#: call; a construction validates every field, ~50 µs)
ARCLENGTH_DEFAULT = PseudoArclength()


def check_problem(problem):
    """Raise a TypeError naming the missing method unless ``problem`` has the three callables."""
    for name in _PROTOCOL:
        if not callable(getattr(problem, name, None)):
            raise TypeError(
                "`problem` must provide callables residual(x, lam), jacobian(x, lam) and "
                f"dlam(x, lam); {type(problem).__name__} has no callable `{name}`. "
                "Wrap plain functions in ContinuationProblem(residual, jacobian, dlam)."
            )


def check_lam_bounds(bounds):
    """``(lo, hi)`` as floats with ``lo < hi`` (errors name the argument ``lam_bounds``)."""
    try:
        lo, hi = bounds
        lo, hi = float(lo), float(hi)
    except (TypeError, ValueError):
        raise TypeError(f"`lam_bounds` must be a pair (lo, hi) of numbers, got {bounds!r}.") from None
    if np.isnan(lo) or np.isnan(hi) or not lo < hi:
        raise ValueError(f"`lam_bounds` must satisfy lo < hi, got {bounds!r}.")
    return lo, hi
