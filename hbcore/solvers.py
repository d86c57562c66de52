"""Layer: solvers.  The generic solvers by one name: Newton's method and continuation.

``hbcore.newton`` is the function (a module of that name is shadowed by it at the top level),
so the Newton types are read from here: ``hbcore.solvers.newton``, ``Newton``, ``NewtonResult``,
``NewtonStatus``; continuation's are in :mod:`hbcore.continuation` and re-exported here.
Nothing here knows about harmonic balance.
"""

from .continuation import (Branch, Continuation, ContinuationProblem, ContinuationStatus, PseudoArclength,
                           SpecialPoint, continuation, sweep_or_continue)
from .newton import Newton, NewtonResult, NewtonStatus, newton

__all__ = ["newton", "Newton", "NewtonResult", "NewtonStatus", "continuation", "sweep_or_continue", "Continuation",
           "ContinuationProblem", "ContinuationStatus", "PseudoArclength", "Branch", "SpecialPoint"]
