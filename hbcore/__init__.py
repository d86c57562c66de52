"""Layer: application.  hbcore: periodic steady states of nonlinear, time-varying vibration systems by harmonic balance.

The top level (``__all__``, about 40 names) holds the verbs and core types a user needs first; the
rest lives in sub-namespaces, one a layer (docs/architecture.md):

==========================  ===================================================================
``hbcore.elements``         element kinds and their forces (declaration)
``hbcore.orbit``            orbit problems: harmonic balance, torus, shooting (discretisations)
``hbcore.solvers``          Newton and continuation (nothing about harmonic balance); at the
                            top level ``hbcore.newton`` and ``hbcore.continuation`` are the
                            functions, so their types are read from here
``hbcore.analysis``         the drivers: points, sweeps, branches, steady states, maps, cycles
``hbcore.stability``        Floquet multipliers: Hill, monodromy, saltation
``hbcore.results``          result types; ``hbcore.plot`` the plots
``hbcore.errors``           exceptions and warnings
``hbcore.scenes``,          studies and their files; the plugin manager
``hbcore.plugins``
==========================  ===================================================================

Every name the top level had before still imports from it for this release; :data:`ELSEWHERE`
maps each to the spelling to use.
"""

from . import _moved

_moved.install()  # old module paths (hbcore.sweep, ...) import the moved modules

from ._progress import ProgressBar
from .analysis import frequency_response, resample_coefficients, solve
from .orbit.condensed import CondensedProblem, solve_condensed
from .curves import Curve
from .status import Status, SweepStatus
from .continuation import (
    Branch,
    Continuation,
    ContinuationProblem,
    ContinuationStatus,
    PseudoArclength,
    SpecialPoint,
    continuation,
    sweep_or_continue,
)
from .elements import Element, ElementForces, HystereticElement, MultiInputElement, MultiInputForces, Nonlinearity, PeriodicMarch, SampleGrid
from .errors import (AliasingWarning, ArgumentError, ArgumentTypeError, ConvergenceError, DeclarationError,
                     EvaluationError, HBError, OutputError, PluginError, PluginWarning, StabilityWarning)
from .fourier import FourierBasis
from .hookspecs import hookimpl
from .newton import Newton, NewtonResult, NewtonStatus, newton
from .plugins import get_plugin_manager, get_registry, make_plugin_manager
from .orbit.harmonic import HBProblem
from .results import FrequencyResponse, Solution, TimeSolution
from .scenes import Parameter, Scene, SceneOutput, SceneResult, write_csv, write_figure, write_json
from .analysis.maps import ResponseMap, response_map
from .analysis.accuracy import AdaptiveResponse, AdaptiveSolution, ErrorEstimate, adaptive_response, estimate_error, estimate_errors, solve_adaptive
from .analysis import accuracy
from .system import System
from .stability import (
    STABILITY_METHODS,
    FloquetResult,
    Hill,
    Monodromy,
    Saltation,
    StabilityMethod,
    classify_crossing,
    compare_methods,
    floquet,
)
from .analysis.branches import ResponseBranch, ResponseSpecialPoint, continue_response, switch_branch
from .plot import plot_curve, plot_multipliers, plot_response
from .analysis.steady import SteadyStates, steady_states
from .analysis import linear_response
from . import models
from .models import Model, load_model
from .timedomain import TimeDomainModel, simulate
from . import constraints
from .analysis.limitcycle import (
    CycleBranch,
    CycleStability,
    HopfPoint,
    continue_limit_cycle,
    cycle_stability,
    find_hopf,
    hopf_cycle,
    limit_cycle,
)
from .analysis.bifurcation import bifurcation_curve
from .analysis.modes import nonlinear_mode
from .switching import CoulombSwitching, StatefulLaw, SwitchingLaw
from .orbit import OrbitProblem, PeriodicOrbit, refine
from .analysis.torus import (
    TorusBasis,
    TorusNonlinearity,
    TorusResponse,
    TorusSolution,
    quasiperiodic_response,
    solve_quasiperiodic,
)

_moved.bind()

# the sub-namespaces, so that ``hbcore.stability.Hill`` etc. resolve after ``import hbcore``
from . import analysis, elements, errors, plot, plugins, results, scenes, solvers, stability, status  # noqa: E402,F401

__version__ = "0.1.0"

#: The top level: the verbs and core types a user needs first (40 names, the limit: the contract
#: verbs nonlinear_mode, bifurcation_curve, linear_response and OrbitProblem are in).
__all__ = [
    # one point, curves, maps
    "solve", "frequency_response", "continue_response", "steady_states", "switch_branch", "response_map",
    "adaptive_response", "solve_adaptive",
    # self-excited and quasi-periodic
    "limit_cycle", "continue_limit_cycle", "find_hopf", "hopf_cycle", "solve_quasiperiodic",
    "quasiperiodic_response",
    # nonlinear modes
    "nonlinear_mode",
    # exact orbits, time domain, stability, plots, models
    "refine", "simulate", "floquet", "linear_response", "plot_response", "load_model",
    # bifurcations followed in a second parameter
    "bifurcation_curve",
    # declaration and options
    "System", "FourierBasis", "Nonlinearity", "Element", "TorusBasis", "Newton", "PseudoArclength", "OrbitProblem",
    # results
    "Solution", "FrequencyResponse", "ResponseBranch", "SteadyStates", "Curve", "Status",
    # errors, plugins, progress
    "HBError", "ConvergenceError", "hookimpl", "ProgressBar",
]

#: Every other name the top level had before the sub-namespaces, with the spelling to use.  They
#: still import from ``hbcore`` for this release (docs/api.md says the same, name by name).
ELSEWHERE = {
    "SweepStatus": "hbcore.status.SweepStatus",
    "ResponseMap": "hbcore.analysis.ResponseMap",
    "ResponseSpecialPoint": "hbcore.analysis.ResponseSpecialPoint",
    "plot_curve": "hbcore.plot.plot_curve",
    "plot_multipliers": "hbcore.plot.plot_multipliers",
    "estimate_errors": "hbcore.analysis.estimate_errors",
    "estimate_error": "hbcore.analysis.estimate_error",
    "accuracy": "hbcore.analysis.accuracy",
    "ErrorEstimate": "hbcore.analysis.ErrorEstimate",
    "AdaptiveSolution": "hbcore.analysis.AdaptiveSolution",
    "AdaptiveResponse": "hbcore.analysis.AdaptiveResponse",
    "compare_methods": "hbcore.stability.compare_methods",
    "classify_crossing": "hbcore.stability.classify_crossing",
    "StabilityMethod": "hbcore.stability.StabilityMethod",
    "STABILITY_METHODS": "hbcore.stability.STABILITY_METHODS",
    "Monodromy": "hbcore.stability.Monodromy",
    "Saltation": "hbcore.stability.Saltation",
    "Hill": "hbcore.stability.Hill",
    "FloquetResult": "hbcore.stability.FloquetResult",
    "AliasingWarning": "hbcore.errors.AliasingWarning",
    "ArgumentError": "hbcore.errors.ArgumentError",
    "ArgumentTypeError": "hbcore.errors.ArgumentTypeError",
    "EvaluationError": "hbcore.errors.EvaluationError",
    "DeclarationError": "hbcore.errors.DeclarationError",
    "PluginError": "hbcore.errors.PluginError",
    "PluginWarning": "hbcore.errors.PluginWarning",
    "StabilityWarning": "hbcore.errors.StabilityWarning",
    "OutputError": "hbcore.errors.OutputError",
    "Branch": "hbcore.solvers.Branch",
    "Continuation": "hbcore.solvers.Continuation",
    "ContinuationProblem": "hbcore.solvers.ContinuationProblem",
    "ContinuationStatus": "hbcore.solvers.ContinuationStatus",
    "continuation": "hbcore.solvers.continuation",
    "sweep_or_continue": "hbcore.solvers.sweep_or_continue",
    "newton": "hbcore.solvers.newton",
    "NewtonResult": "hbcore.solvers.NewtonResult",
    "NewtonStatus": "hbcore.solvers.NewtonStatus",
    "CondensedProblem": "hbcore.orbit.condensed.CondensedProblem",
    "solve_condensed": "hbcore.orbit.condensed.solve_condensed",
    "HBProblem": "hbcore.orbit.harmonic.HBProblem",
    "ElementForces": "hbcore.elements.ElementForces",
    "HystereticElement": "hbcore.elements.HystereticElement",
    "MultiInputElement": "hbcore.elements.MultiInputElement",
    "MultiInputForces": "hbcore.elements.MultiInputForces",
    "PeriodicMarch": "hbcore.elements.PeriodicMarch",
    "SampleGrid": "hbcore.elements.SampleGrid",
    "SwitchingLaw": "hbcore.switching.SwitchingLaw",
    "StatefulLaw": "hbcore.switching.StatefulLaw",
    "CoulombSwitching": "hbcore.switching.CoulombSwitching",
    "Model": "hbcore.models.Model",
    "models": "hbcore.models",
    "Parameter": "hbcore.scenes.Parameter",
    "Scene": "hbcore.scenes.Scene",
    "SceneOutput": "hbcore.scenes.SceneOutput",
    "SceneResult": "hbcore.scenes.SceneResult",
    "write_csv": "hbcore.scenes.write_csv",
    "write_figure": "hbcore.scenes.write_figure",
    "write_json": "hbcore.scenes.write_json",
    "get_plugin_manager": "hbcore.plugins.get_plugin_manager",
    "get_registry": "hbcore.plugins.get_registry",
    "make_plugin_manager": "hbcore.plugins.make_plugin_manager",
    "TimeDomainModel": "hbcore.timedomain.TimeDomainModel",
    "TimeSolution": "hbcore.results.TimeSolution",
    "resample_coefficients": "hbcore.analysis.resample_coefficients",
    "PeriodicOrbit": "hbcore.orbit.PeriodicOrbit",
    "constraints": "hbcore.orbit.constraints",
    "CycleBranch": "hbcore.analysis.CycleBranch",
    "CycleStability": "hbcore.analysis.CycleStability",
    "HopfPoint": "hbcore.analysis.HopfPoint",
    "cycle_stability": "hbcore.analysis.cycle_stability",
    "TorusNonlinearity": "hbcore.orbit.torus.TorusNonlinearity",
    "TorusResponse": "hbcore.analysis.TorusResponse",
    "TorusSolution": "hbcore.analysis.TorusSolution",
}
