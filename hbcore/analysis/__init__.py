"""Layer: analysis.  The drivers that compose solvers on an orbit problem into answers.

Everything a user calls to get a point, a curve or a map lives here, one module a driver:

==================  ==========================================================================
``response``        :func:`solve` one frequency, :func:`frequency_response` over many
``sweep``           the point solver (warm start, predictor, retries) and the frequency sweep
``branches``        :func:`continue_response`, :func:`switch_branch`: branches with stability
``steady``          :func:`steady_states`: every steady state over a range, each classified
``accuracy``        error estimates and the adaptive harmonic count
``maps``            :func:`response_map`: rows of sweeps, serial, in processes or on a cluster
``limitcycle``      limit cycles, their continuation, the cycles born at Hopf points
``equilibria``      equilibria of autonomous systems, their linearisation, Hopf points
``torus``           quasi-periodic solves and the sweep of one base frequency
``bifurcation``     :func:`bifurcation_curve`: a special point followed in a second parameter
``linear_response`` :func:`linear_response`: the harmonic transfer function of a steady state
``modes``           :func:`nonlinear_mode`: nonlinear modes (EPMC) over the modal amplitude
==================  ==========================================================================

Every sweep over a grid here is a policy of the one steppable march,
:class:`hbcore.continuation.march.March` (a solver: it knows nothing of harmonic balance).
The layers below (declaration, orbit problems, Newton and continuation) know nothing of these;
results and plots sit above.  ``hbcore.analysis.solve`` etc. keep their old meaning: the names
of the former ``hbcore.analysis`` module are read from :mod:`hbcore.analysis.response`.
"""

from . import response
from .response import frequency_response, resample_coefficients, solve
from ..continuation.march import March, PointRecord
from .branches import ResponseBranch, ResponseSpecialPoint, continue_response, switch_branch
from .steady import SteadyStates, steady_states
from .maps import ResponseMap, response_map
from .accuracy import (AdaptiveResponse, AdaptiveSolution, ErrorEstimate, adaptive_response, estimate_error,
                       estimate_errors, solve_adaptive)
from .torus import TorusResponse, TorusSolution, quasiperiodic_response, solve_quasiperiodic
from .limitcycle import (CycleBranch, CycleStability, HopfPoint, continue_limit_cycle, cycle_stability, find_hopf,
                         hopf_cycle, limit_cycle)
from .bifurcation import BifurcationCurve, bifurcation_curve
from .linear_response import LinearResponse, linear_response
from .modes import linear_modes, nonlinear_mode
from ..modal import NonlinearMode
from ..results import ModeSolution

__all__ = ["solve", "frequency_response", "resample_coefficients", "continue_response", "switch_branch",
           "steady_states", "response_map", "adaptive_response", "solve_adaptive", "estimate_error",
           "estimate_errors", "limit_cycle", "continue_limit_cycle", "find_hopf", "hopf_cycle", "cycle_stability",
           "ResponseBranch", "ResponseSpecialPoint", "SteadyStates", "ResponseMap", "AdaptiveResponse",
           "AdaptiveSolution", "ErrorEstimate", "CycleBranch", "CycleStability", "HopfPoint", "March", "PointRecord",
           "solve_quasiperiodic", "quasiperiodic_response", "TorusSolution", "TorusResponse",
           "bifurcation_curve", "BifurcationCurve", "linear_response", "LinearResponse",
           "nonlinear_mode", "linear_modes", "NonlinearMode", "ModeSolution"]


def __getattr__(name):
    # The former module ``hbcore.analysis`` (now ``.response``) exposed its constants and helpers
    # (``MULTILEVEL_HARMONICS``, ``DEFAULT_N_HARMONICS``, ...): they still read from here.
    try:
        return getattr(response, name)
    except AttributeError:
        raise AttributeError(f"module 'hbcore.analysis' has no attribute {name!r}") from None
