"""The orbit layer: periodic-orbit problems (discretisations) and the one element assembly.

Layers (``docs/architecture.md``): declaration (:mod:`hbcore.system`, :mod:`hbcore.elements`,
:mod:`hbcore.switching`) -> **orbit** (this package) -> solvers (:mod:`hbcore.newton`,
:mod:`hbcore.continuation`) -> analyses.

Modules
-------
harmonic
    :class:`HBProblem`, harmonic balance with AFT (condensation: :mod:`.condensed`).
torus
    :class:`QuasiPeriodicProblem`, harmonic balance on the torus (two base frequencies).
hybrid
    :class:`HybridSystem`, the event-driven (Filippov) vector field, and :class:`PeriodFlow`.
exact
    :func:`refine` and :class:`PeriodicOrbit`: the exact orbit by shooting, seeded by HB.
constraints, family
    Extra equations composed onto a problem; a problem family in one parameter.
"""

from .exact import (STUCK_MESSAGE, STUCK_STATUS, PeriodicOrbit, orbit_multipliers, refine, shooting_problem,
                    stuck_member, stuck_solution)

__all__ = ["refine", "PeriodicOrbit", "orbit_multipliers", "shooting_problem", "stuck_member", "stuck_solution",
           "STUCK_STATUS", "STUCK_MESSAGE"]
