"""Layer: analysis.  Floquet multipliers of a periodic orbit, by Hill, monodromy or saltation.

Stability methods take an :class:`~hbcore.OrbitProblem`: :class:`Hill` needs the harmonic one
(its Jacobian and Fourier basis, :mod:`.hill`), :class:`Monodromy` and :class:`Saltation` use the
orbit's states (:mod:`.monodromy`); :func:`floquet` picks (:mod:`.select`).  A new method is a
:class:`StabilityMethod` subclass (:mod:`.method`) registered by the plugin hook
``hbcore_register_stability_methods``.  Every name keeps its old path (``hbcore.stability.Hill`` ...).
"""

from .hill import Hill
from .method import FloquetResult, StabilityMethod, check_local
from .monodromy import Monodromy, Saltation
from .select import (STABILITY_METHODS, approximation_note, classify_crossing, compare_methods, floquet,
                     get_stability_method, match_multipliers, stability_methods)

__all__ = [
    "StabilityMethod",
    "Hill",
    "Monodromy",
    "Saltation",
    "FloquetResult",
    "stability_methods",
    "STABILITY_METHODS",
    "get_stability_method",
    "floquet",
    "classify_crossing",
    "compare_methods",
    "match_multipliers",
    "approximation_note",
    "check_local",
]
