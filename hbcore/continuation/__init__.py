"""Layer: solvers.  Generic pseudo-arclength continuation of ``R(x, λ) = 0``.

Input: a *problem* (residual, Jacobian and parameter derivative) and a start point; output: a
:class:`Branch` (struct-of-arrays, plus special points such as folds).  The package knows nothing
about harmonic balance; it imports only :mod:`hbcore.newton`, :mod:`hbcore._validate` and
:mod:`hbcore.errors`.  Modules: ``options`` (problem adapter, options, status), ``branch``
(results), ``geometry`` (bordered systems), ``stepper`` (:class:`Continuation` and its public
stepper protocol), ``events`` (location inside a step), ``drivers`` (:func:`continuation`,
:func:`sweep_or_continue`).

Problem protocol
----------------
Any object with three methods (duck-typed; plain functions can be wrapped in
:class:`ContinuationProblem`)::

    residual(x, lam) -> ndarray, shape (n,)          R(x, λ)
    jacobian(x, lam) -> ndarray or sparse, (n, n)    ∂R/∂x
    dlam(x, lam)     -> ndarray, shape (n,)          ∂R/∂λ

``x`` is a float ndarray of shape ``(n,)`` and ``lam`` a float.  The continuation calls
``jacobian`` (then ``dlam``) right after ``residual`` at the same point whenever it needs both,
so an implementation may cache the work shared by the three.  A sparse ``jacobian`` is accepted
(the bordered systems are then assembled with :func:`scipy.sparse.bmat`).  Optionally::

    bordered(x, lam, row) -> ndarray (n + 1, n + 1) or None    [[∂R/∂x, ∂R/∂λ], [row]]

fills the dense bordered matrix of the corrector and the tangent in one array (the values
``jacobian`` and ``dlam`` give, without their separate arrays); ``None`` declines (then they are
called).  :class:`hbcore.orbit.family.ResponseFamily` has it for the family in Ω.

The maths in one place
----------------------
Write ``z = (x, λ)`` with ``n + 1`` components and use the scaled inner product

    ⟨a, b⟩_W = Σᵢ aᵢ bᵢ / sᵢ² + θ² a_λ b_λ,     ‖a‖_W = √⟨a, a⟩_W,

where ``s = x_scale`` (per component) and ``θ = theta`` are options of :class:`PseudoArclength`.
Scaling makes the arclength measure comparable between variables of very different size (a
λ that moves by 1e-3 while ``x`` moves by 1 needs ``θ ≈ 1e3``).

*Tangent.*  The tangent ``t`` of the curve at ``z`` spans the null space of ``[J, R_λ]``.  It is
the solution of the bordered system

    [ J          R_λ ] τ = [ 0 ]
    [ (W t_prev)ᵀ    ]     [ 1 ],          t = τ / ‖τ‖_W,

with ``t_prev`` the previous tangent (at the start: the λ unit vector times ``direction``).  The
last row fixes ``⟨t_prev, τ⟩_W = 1 > 0``, so the orientation is inherited automatically: no sign
flips at folds, and ``⟨t_prev, t⟩_W = 1/‖τ‖_W`` is the cosine of the turning angle.  The bordered
matrix stays regular at simple folds (where ``J`` alone is singular).

*Predictor–corrector.*  From the accepted point ``z_k`` with tangent ``t_k`` the predictor is
``z_pred = z_k + ds·t_k``; the corrector solves the extended system

    R(x, λ) = 0,      ⟨t_k, z − z_pred⟩_W = 0

(the hyperplane through the prediction, orthogonal to the tangent; equivalently
``⟨t_k, z − z_k⟩_W = ds``) with the generic :func:`hbcore.newton.newton`: the arclength equation
is composed onto the residual, Newton itself is not modified.

*Step control.*  A corrected point is accepted when Newton converged, the turning angle is at most
``max_angle`` and the correction ``‖z − z_pred‖_W`` is at most ``ds`` (guards against jumping to
another branch).  After acceptance ``ds ← clip(ds · clip(target_iterations / max(n_iter, 1),
shrink, grow), ds_min, ds_max)``: fewer Newton iterations than the target lengthen the step,
more shorten it.  A rejected step is retried with ``ds ← shrink · ds`` (halving by default), at
most ``max_halvings`` times and never below ``ds_min``; then the continuation stops with status
``'failed'`` (never a silent success).

*Special points.*  A test function ``g`` is evaluated at every accepted point; a sign change
between consecutive points brackets a zero.  Folds use ``g = t_λ`` (the λ-component of the
tangent: it vanishes where the curve turns back in λ).  The zero is located on the arclength
parameter ``σ`` of the step by inverse interpolation of ``g`` (from the zero of the cubic
Hermite interpolant of ``λ(σ)`` for a fold; Brent's method, :func:`scipy.optimize.brentq`, where
it stalls or a correction fails): each evaluation corrects the point on the hyperplane
``⟨t_k, z − z_k⟩_W = σ`` (the same extended Newton system) from the Hermite interpolant of the
points and tangents already there, computes its tangent and evaluates ``g``.  This needs no
second derivatives of ``R`` and works the same for user test functions.  Exact points where the
branch crosses requested λ values (``lam_grid``) or leaves ``lam_bounds`` are one fixed-λ Newton
solve from the Hermite prediction at the interpolated ``σ`` (Brent on ``λ(σ)`` where that fails).
"""

from .branch import Branch, SpecialPoint
from .drivers import continuation, sweep_or_continue
from .march import March, PointRecord
from .options import ContinuationProblem, ContinuationStatus, PseudoArclength
from .stepper import Continuation

__all__ = [
    "Branch",
    "Continuation",
    "ContinuationProblem",
    "ContinuationStatus",
    "PseudoArclength",
    "SpecialPoint",
    "continuation",
    "sweep_or_continue",
]
