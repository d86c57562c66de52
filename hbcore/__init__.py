"""hbcore: periodic steady states of nonlinear, time-varying vibration systems by harmonic balance."""

from .errors import AliasingWarning, ConvergenceError, DeclarationError, HBError, PluginError
from .fourier import FourierBasis
from .newton import Newton, NewtonResult, NewtonStatus, newton

__version__ = "0.1.0"

__all__ = [
    "AliasingWarning",
    "ConvergenceError",
    "DeclarationError",
    "FourierBasis",
    "HBError",
    "Newton",
    "NewtonResult",
    "NewtonStatus",
    "PluginError",
    "newton",
]
