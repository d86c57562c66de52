"""Layer: foundation.  Exception and warning types of hbcore, in one place.

Every error raised for bad input names the offending argument, the value received
and what is allowed, so that the message alone tells the user how to fix the call.
"""

__all__ = [
    "HBError",
    "ArgumentError",
    "ArgumentTypeError",
    "DeclarationError",
    "EvaluationError",
    "ConvergenceError",
    "PluginError",
    "OutputError",
    "PublishError",
    "PluginWarning",
    "AliasingWarning",
    "StabilityWarning",
]


class HBError(Exception):
    """Base class of all hbcore errors."""


class ArgumentError(HBError, ValueError):
    """An argument has a value outside what is allowed (the message names it, the value and the rule)."""


class ArgumentTypeError(HBError, TypeError):
    """An argument has the wrong type (the message names it, what it got and what is allowed)."""


class DeclarationError(ArgumentError):
    """A system, nonlinearity or basis was declared with invalid content."""


class EvaluationError(HBError, FloatingPointError):
    """An element law gave NaN or inf at the samples; the message names the element and the sample.

    A finite declaration can still be undefined at some states (``log(x)`` at ``x = 0``,
    ``x**0.5`` for ``x < 0``) or overflow on a diverging iterate.  Raised outside Newton (time
    integration, stability); inside a harmonic-balance solve the point is reported ``NONFINITE``
    and the message is logged once instead, so that the line search can back off.
    """


class ConvergenceError(HBError, RuntimeError):
    """A solve did not converge and the caller asked for an exception (``throw=True``)."""

    def __init__(self, message, result=None):
        super().__init__(message)
        #: The unconverged result object, for inspection.
        self.result = result


class PluginError(HBError):
    """Plugin selection or registry misuse: an unknown name in ``HBCORE_LOAD_PLUGINS``, an unknown registry kind.

    A broken plugin does not raise: it is skipped with a :class:`PluginWarning`.
    """


class OutputError(HBError, ValueError):
    """An output directory cannot be used: not a directory, not writable, or locked by another run."""


class PublishError(OutputError):
    """Finished results could not be written (disk full, I/O error): nothing of that run was published.

    ``hbcore run`` exits 4 with a one-line message; the files of earlier runs are left intact.
    """


class PluginWarning(UserWarning):
    """A plugin was skipped (failed import, refused registration, bad hook answer, name taken)."""


class StabilityWarning(UserWarning):
    """Floquet multipliers that are only approximate for this system (Hill or monodromy on a slider)."""


class AliasingWarning(UserWarning):
    """The AFT sample count is too small for the declared polynomial nonlinearity."""
