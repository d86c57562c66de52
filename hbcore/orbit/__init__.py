"""Layer: orbit.  Periodic-orbit problems (discretisations) and the one element assembly.

Layers (``docs/architecture.md``): declaration (:mod:`hbcore.system`, :mod:`hbcore.elements`,
:mod:`hbcore.switching`) -> **orbit** (this package) -> solvers (:mod:`hbcore.newton`,
:mod:`hbcore.continuation`) -> analyses.

Modules
-------
problem
    :class:`OrbitProblem`, the contract every discretisation meets.
assembly
    The one element dispatch: element kinds (:func:`~.assembly.kind_of`), time-domain forces.
harmonic
    :class:`HBProblem`, harmonic balance with AFT (its parts ``harmonic_linear``, ``harmonic_terms``,
    ``harmonic_lowrank``, ``harmonic_build``; condensation: :mod:`.condensed`).
torus
    :class:`QuasiPeriodicProblem`, harmonic balance on the torus (two base frequencies).
hybrid
    :class:`HybridSystem`, the event-driven (Filippov) vector field.
flow, shooting
    :class:`PeriodFlow`, one period of the event-driven flow; :class:`ShootingProblem` on it.
exact
    :func:`refine` and :class:`PeriodicOrbit`: the exact orbit by shooting, seeded by HB.
mode_shooting, exact_mode
    A nonlinear mode (EPMC) by shooting: ω and ξ unknown, a phase section, the modal amplitude
    measured on the exact orbit; :func:`refine` of a mode point.
constraints, amplitude, family
    Extra equations composed onto a problem (phase, arclength, an unknown frequency; a fixed
    amplitude with an unknown damping); a problem family in one parameter.
modal
    The extended periodic motion concept: a nonlinear mode's equations (unknown ω and modal
    damping ξ, phase, modal amplitude) and :func:`~.modal.modal_amplitude`.
"""

from .exact import STUCK_MESSAGE, STUCK_STATUS, PeriodicOrbit, refine, stuck_member, stuck_solution
from . import exact_mode  # noqa: F401  (registers refine of nonlinear-mode points)
from .problem import OrbitProblem
from .shooting import ShootingProblem, orbit_multipliers, shooting_problem

__all__ = ["OrbitProblem", "ShootingProblem", "refine", "PeriodicOrbit", "orbit_multipliers", "shooting_problem",
           "stuck_member", "stuck_solution", "STUCK_STATUS", "STUCK_MESSAGE"]
