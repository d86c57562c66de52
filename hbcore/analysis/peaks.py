"""Layer: analysis.  Resonance peaks of response branches: :meth:`ResponseBranch.peak <hbcore.ResponseBranch.peak>`.

The peak of a measure (rms, the rms without the mean, a harmonic's amplitude; of one DOF) along
a branch ``R(a, μ) = 0`` is located to the solver's tolerance as the zero of the peak condition
``dm/ds = ∇m · t_a = 0`` (:class:`hbcore.orbit.peak.PeakCondition`) next to the branch's largest
point: one Newton solve of ``[R(a, μ); g(a, μ)] = 0`` over ``(a, μ)``.  The result is a
:class:`PeakPoint` (a :class:`~hbcore.ResponseSpecialPoint` of kind ``'peak'`` that also carries
the measure), the ``start`` of a resonance peak curve (:func:`hbcore.bifurcation_curve`).
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse

from ..errors import ArgumentError, ConvergenceError
from ..newton import Newton, newton
from ..orbit.constraints import extend
from ..orbit.peak import Measure, PeakCondition
from ..results import ResponseSpecialPoint

__all__ = ["PeakPoint", "branch_peak"]


@dataclass(frozen=True)
class PeakPoint(ResponseSpecialPoint):
    """The peak of a measure along a branch: a :class:`~hbcore.ResponseSpecialPoint` of kind ``'peak'``.

    Attributes (besides those of ResponseSpecialPoint)
    ----------
    measure : Measure
        What is maximal (``measure.describe()`` says it in words).
    peak : float
        The measure at the peak (the rms or the amplitude, not its square).
    parameter : str
        The branch's parameter (``'omega'`` for a frequency response).
    """

    measure: object = field(default=None, repr=False)
    peak: float = float("nan")
    parameter: str = "omega"


class _Free:
    """``R(a, μ)`` of a branch family over ``y = (a, μ)``: Jacobian ``[∂R/∂a, ∂R/∂μ]`` (the λ argument unused)."""

    def __init__(self, family):
        self.family = family

    def residual(self, y, lam=None):
        return self.family.residual(y[:-1], y[-1])

    def jacobian(self, y, lam=None):
        J = self.family.jacobian(y[:-1], y[-1])
        J = J.toarray() if scipy.sparse.issparse(J) else np.asarray(J, dtype=float)
        return np.column_stack([J, self.family.dlam(y[:-1], y[-1])])

    def dlam(self, y, lam=None):
        return np.zeros(y.size - 1)


def branch_peak(branch, measure="rms", *, dof=None, harmonic=None, newton_options=None):
    """The peak of ``measure`` along ``branch`` located to the Newton tolerance (a :class:`PeakPoint`).

    Parameters
    ----------
    branch : ResponseBranch
        Of :func:`hbcore.continue_response` (it carries its problem family).
    measure : {'rms', 'rms_ac', 'amplitude'}
    dof : int, optional
        Required for several DOFs.
    harmonic : int, optional
        For ``'amplitude'`` (default 1).
    newton_options : Newton, optional
        Default ``Newton(ftol=1e-12, max_iter=30)``.

    Raises
    ------
    ArgumentError
        The branch has fewer than 3 points, no problem family (a limit-cycle branch), or its
        largest value at one of its ends (no peak inside: widen the span).
    ConvergenceError
        The peak condition could not be solved next to the largest point.
    """
    if getattr(branch, "context", None) is None:
        raise ArgumentError("`branch` must be a ResponseBranch of hbcore.continue_response (it carries its problem); "
                            "a limit-cycle branch has none.")
    family = branch.context.family
    m = Measure(family.basis, family.base.n_dof, measure, dof=dof, harmonic=harmonic)
    n_points = branch.n_points
    if n_points < 3:
        raise ArgumentError(f"`branch` has {n_points} points; a peak needs at least 3.")
    flat = branch.coefficients.reshape(n_points, -1)
    values = m.value(flat)
    i = int(np.argmax(values))
    if i in (0, n_points - 1):
        raise ArgumentError(f"the {m.describe()} is largest at the {'start' if i == 0 else 'end'} of the branch "
                            f"(λ = {branch.values[i]:.6g}): no peak inside it; widen `span`.")
    options = Newton(ftol=1e-12, max_iter=30) if newton_options is None else newton_options
    tangents = branch.branch.tangent
    n = flat.shape[1]
    slope = np.array([m.gradient(flat[k]) @ tangents[k, :n] for k in (i - 1, i, i + 1)])
    index = i if slope[1] > 0 else i - 1  # the peak lies where dm/ds changes sign
    problem = _Free(family)
    y0 = np.append(flat[i], branch.values[i])
    cond = PeakCondition(problem, m, y0, 0.0)
    if cond.c @ tangents[i] < 0:  # orient the border along the branch
        cond.update(y0, 0.0)
    full = extend(problem, cond)
    res = newton(lambda y: full.residual(y, 0.0), y0, jac=lambda y: full.jacobian(y, 0.0), options=options)
    # the zero next to point i: no further from it than its neighbours are (else Newton went elsewhere)
    reach = 2.0 * max(np.linalg.norm(np.append(flat[k], branch.values[k]) - y0) for k in (i - 1, i + 1))
    if not res.success or np.linalg.norm(res.x - y0) > reach:
        raise ConvergenceError(f"the peak of the {m.describe()} next to λ = {branch.values[i]:.6g} could not be "
                               f"located ({res.message}); a finer branch (smaller `ds_max`) helps.", res)
    a, mu = res.x[:-1], float(res.x[-1])
    return PeakPoint(kind="peak", index=index, value=mu, omega=family.omega(mu),
                     coefficients=a.reshape(family.base.n_dof, family.base.n_coef).copy(), located=True,
                     measure=m, peak=float(m.value(a)), parameter=family.name)
