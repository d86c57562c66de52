"""hbcore: periodic steady states of nonlinear, time-varying vibration systems by harmonic balance.

The public API is the list below; everything else is private.  Data flow (one module a stage):
``System`` (declaration) -> ``FourierBasis`` (layout, AFT) -> compiled element laws ->
``HBProblem`` (residual, Jacobian) -> ``newton`` -> ``Solution`` / ``FrequencyResponse``.
"""

from .analysis import frequency_response, resample_coefficients, solve
from .elements import Element, ElementForces, Nonlinearity, SampleGrid
from .errors import AliasingWarning, ConvergenceError, DeclarationError, HBError, PluginError
from .fourier import FourierBasis
from .newton import Newton, NewtonResult, NewtonStatus, newton
from .residual import HBProblem
from .results import FrequencyResponse, Solution, TimeSolution
from .system import System
from .timedomain import TimeDomainModel, simulate

__version__ = "0.1.0"

__all__ = [
    "AliasingWarning",
    "ConvergenceError",
    "DeclarationError",
    "Element",
    "ElementForces",
    "FourierBasis",
    "FrequencyResponse",
    "HBError",
    "HBProblem",
    "Newton",
    "NewtonResult",
    "NewtonStatus",
    "Nonlinearity",
    "PluginError",
    "SampleGrid",
    "Solution",
    "System",
    "TimeDomainModel",
    "TimeSolution",
    "frequency_response",
    "newton",
    "resample_coefficients",
    "simulate",
    "solve",
]
