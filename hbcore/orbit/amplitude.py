"""Layer: orbit.  A fixed harmonic amplitude, and the damping that lets a free orbit have it.

A free (unforced) orbit of ``M q'' + μ C q' + K q + Σ w f = 0`` exists at a given amplitude only
for one damping scale ``μ`` (the one at which the energy the damping takes over a period is
zero), at one frequency ω.  With the unknowns ``z = (a, ω, μ)`` that is the composition

    extend(free_parameter(UnknownFrequency(R(a, ω; μ))), phase, HarmonicAmplitude)

of the generic pieces of :mod:`hbcore.orbit.constraints` (what nonlinear modes and amplitude-
controlled analyses pose); no discretisation is changed by it.
"""

import numpy as np

from .. import _validate
from .constraints import LinearConstraint, UnknownFrequency, extend, free_parameter
from .harmonic import HBProblem

__all__ = ["HarmonicAmplitude", "unknown_damping"]


class HarmonicAmplitude:
    """``s_k² + c_k² − A² = 0``: harmonic ``k`` of DOF ``dof`` has the amplitude ``A``.

    A constraint of the :mod:`hbcore.orbit.constraints` protocol over unknowns ``z`` whose first
    ``n_dof·n_coef`` entries are the Fourier coefficients (layout of :mod:`hbcore.fourier`).

    Parameters
    ----------
    n_coef : int
        Coefficients per DOF.
    n_unknowns : int
        Length of ``z``.
    amplitude : float
        ``A > 0``.
    dof, harmonic : int
        Which DOF, and which harmonic ``k >= 1`` (the index in the basis's frequencies).
    """

    n_equations = 1

    def __init__(self, n_coef, n_unknowns, amplitude, *, dof=0, harmonic=1):
        self.amplitude = _validate.finite_float("amplitude", amplitude)
        if self.amplitude <= 0:
            raise ValueError(f"`amplitude` must be > 0, got {amplitude!r}.")
        k = _validate.positive_int("harmonic", harmonic)
        self.i_sin = _validate.positive_int("dof", dof, minimum=0) * int(n_coef) + 2 * k - 1
        self.i_cos = self.i_sin + 1
        if self.i_cos >= n_unknowns:
            raise ValueError(f"`dof` = {dof}, `harmonic` = {harmonic} lie outside the {n_unknowns} unknowns.")
        self.n_unknowns = int(n_unknowns)
        self.name = f"amplitude of harmonic {k}, dof {dof}"

    def residual(self, z, lam=None):
        s, c = z[self.i_sin], z[self.i_cos]
        return np.array([s * s + c * c - self.amplitude**2])

    def jacobian(self, z, lam=None):
        row = np.zeros((1, self.n_unknowns))
        row[0, self.i_sin], row[0, self.i_cos] = 2.0 * z[self.i_sin], 2.0 * z[self.i_cos]
        return row

    def dlam(self, z, lam=None):
        return np.zeros(1)


def unknown_damping(system, basis, amplitude, *, dof=0, harmonic=1):
    """The free orbit of amplitude ``amplitude`` and the damping scale ``μ`` that allows it.

    Parameters
    ----------
    system : System
        Autonomous (no forcing); its damping matrix ``C`` is scaled by the unknown ``μ``.
    basis : FourierBasis
    amplitude : float
        Amplitude of harmonic ``harmonic`` of DOF ``dof``; its sine coefficient is set to zero
        (the phase condition), so the orbit starts at a maximum of that harmonic.

    Returns
    -------
    Extended
        Square problem over ``z = (a, ω, μ)`` (shape ``n_dof·n_coef + 2``): solve it with
        ``hbcore.newton(*problem.at(None), z0)``.
    """
    base = HBProblem(system, basis)

    def scaled(mu):
        return HBProblem(system.replace(damping=mu * system.damping), base.basis)

    freed = free_parameter(UnknownFrequency(base, scaled))
    n = base.n_unknowns + 2
    amp = HarmonicAmplitude(base.n_coef, n, amplitude, dof=dof, harmonic=harmonic)
    row = np.zeros(n)
    row[amp.i_sin] = 1.0
    return extend(freed, LinearConstraint(row, name="phase: sine of the amplitude's harmonic"), amp)
