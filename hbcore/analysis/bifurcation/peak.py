"""Layer: analysis.  The resonance peak of a forced response followed in λ (:class:`Peak`).

Unknowns ``z = (a, Ω)``, parameter λ::

    R(a, Ω; λ) = 0            (n)   the harmonic-balance equations of family(λ)
    ∇m(a) · t_a(a, Ω; λ) = 0  (1)   the measure stationary along the branch in Ω

``t`` is the tangent of the branch in Ω at fixed λ (the bordered solve of
:class:`hbcore.orbit.peak.PeakCondition`, which also gives the analytic gradient of the
condition from one directional difference of the Jacobian), ``m`` the measure the start was
located for (:meth:`hbcore.ResponseBranch.peak`: the rms, the rms without the mean, or one
harmonic's amplitude, of one DOF).  The curve's ``extra['peak']`` is the measure at the peak:
the peak amplitude against λ, e.g. the design curve of a friction damper against its normal
load; where that value is extreme along the curve (the damper's optimal load) the curve reports
a special point ``'peak_extremum'``.  Along the branch (not in Ω) the condition stays regular next to a fold, where a
hardening resonance peaks.
"""

import numpy as np

from ...errors import ArgumentError
from ...orbit.peak import Measure, PeakCondition
from .condition import ForcedCondition, register

__all__ = ["Peak"]


@register
class Peak(ForcedCondition):
    """Peak of a measure along a forced response in Ω (the start: ``branch.peak(...)``)."""

    kinds = ("peak",)

    def condition(self, setup, z0):
        start = setup.start
        measure = getattr(start, "measure", None)
        if not isinstance(measure, Measure):
            raise ArgumentError(f"`start` of a peak curve must be the PeakPoint of ResponseBranch.peak() (it carries "
                                f"the measure), got {start!r}.")
        if getattr(start, "parameter", "omega") != "omega":
            raise ArgumentError(f"`start` must be the peak of a branch in Ω (a peak curve follows resonance peaks); "
                                f"it is the peak of a branch in {start.parameter!r}.")
        if measure.weights.size != z0.size - 1:
            raise ArgumentError(f"the measure of `start` is for {measure.weights.size} coefficients, the basis has "
                                f"{z0.size - 1}: pass the basis of the start's branch.")
        self.measure = measure
        return PeakCondition(self.orbit, measure, z0, setup.lam0, name=f"peak: d({measure.describe()})/ds = 0")

    def extra(self, z, lam):
        return {"peak": float(self.measure.value(np.asarray(z)[:-1]))}

    def test_functions(self):
        """``'peak_extremum'``: the peak value extreme along the curve, ``∇m · ż_a = 0`` with ``ż``
        the curve's tangent (the optimum of a damper: the normal load of the lowest peak)."""
        weights = self.measure.weights

        def extremum(z, lam, tangent, J):
            a = np.asarray(z)[:weights.size]
            return float(2.0 * (weights * a) @ tangent[:weights.size])

        return {"peak_extremum": extremum}
