"""hbcore: periodic steady states of nonlinear, time-varying vibration systems by harmonic balance.

The public API is the list below; everything else is private.  Data flow (one module a stage):
``System`` (declaration) -> ``FourierBasis`` (layout, AFT) -> compiled element laws ->
``HBProblem`` (residual, Jacobian) -> ``newton`` -> ``Solution`` / ``FrequencyResponse``.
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
from .switching import CoulombSwitching, StatefulLaw, SwitchingLaw
from .orbit import PeriodicOrbit, refine
from .torus import (
    TorusBasis,
    TorusNonlinearity,
    TorusResponse,
    TorusSolution,
    quasiperiodic_response,
    solve_quasiperiodic,
)

_moved.bind()

__version__ = "0.1.0"

__all__ = [
    "Status",
    "SweepStatus",
    "Curve",
    "steady_states",
    "SteadyStates",
    "ResponseSpecialPoint",
    "plot_response",
    "plot_curve",
    "plot_multipliers",
    "solve_adaptive",
    "estimate_errors",
    "estimate_error",
    "adaptive_response",
    "accuracy",
    "ErrorEstimate",
    "AdaptiveSolution",
    "AdaptiveResponse",
    "switch_branch",
    "floquet",
    "continue_response",
    "compare_methods",
    "classify_crossing",
    "StabilityMethod",
    "STABILITY_METHODS",
    "ResponseBranch",
    "Monodromy",
    "Saltation",
    "Hill",
    "FloquetResult",
    "AliasingWarning",
    "ArgumentError",
    "ArgumentTypeError",
    "EvaluationError",
    "Branch",
    "CondensedProblem",
    "Continuation",
    "ContinuationProblem",
    "ContinuationStatus",
    "ConvergenceError",
    "DeclarationError",
    "Element",
    "ElementForces",
    "HystereticElement",
    "MultiInputElement",
    "MultiInputForces",
    "PeriodicMarch",
    "FourierBasis",
    "FrequencyResponse",
    "HBError",
    "HBProblem",
    "Model",
    "Newton",
    "NewtonResult",
    "NewtonStatus",
    "Nonlinearity",
    "Parameter",
    "PluginError",
    "PluginWarning",
    "StabilityWarning",
    "OutputError",
    "ProgressBar",
    "PseudoArclength",
    "ResponseMap",
    "SampleGrid",
    "Scene",
    "SceneOutput",
    "SceneResult",
    "write_csv",
    "write_figure",
    "write_json",
    "Solution",
    "System",
    "TimeDomainModel",
    "TimeSolution",
    "continuation",
    "frequency_response",
    "get_plugin_manager",
    "get_registry",
    "hookimpl",
    "load_model",
    "make_plugin_manager",
    "models",
    "newton",
    "resample_coefficients",
    "response_map",
    "simulate",
    "refine",
    "PeriodicOrbit",
    "SwitchingLaw",
    "StatefulLaw",
    "CoulombSwitching",
    "solve",
    "solve_condensed",
    "sweep_or_continue",
    "constraints",
    "CycleBranch",
    "CycleStability",
    "HopfPoint",
    "continue_limit_cycle",
    "cycle_stability",
    "find_hopf",
    "hopf_cycle",
    "limit_cycle",
    "TorusBasis",
    "TorusNonlinearity",
    "TorusResponse",
    "TorusSolution",
    "quasiperiodic_response",
    "solve_quasiperiodic",
]
