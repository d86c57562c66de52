"""Exception and warning types of hbcore, in one place.

Every error raised for bad input names the offending argument, the value received
and what is allowed, so that the message alone tells the user how to fix the call.
"""

__all__ = [
    "HBError",
    "DeclarationError",
    "ConvergenceError",
    "PluginError",
    "AliasingWarning",
]


class HBError(Exception):
    """Base class of all hbcore errors."""


class DeclarationError(HBError, ValueError):
    """A system, nonlinearity or basis was declared with invalid content."""


class ConvergenceError(HBError, RuntimeError):
    """A solve did not converge and the caller asked for an exception (``throw=True``)."""

    def __init__(self, message, result=None):
        super().__init__(message)
        #: The unconverged result object, for inspection.
        self.result = result


class PluginError(HBError):
    """A plugin could not be loaded, or registered a name twice."""


class AliasingWarning(UserWarning):
    """The AFT sample count is too small for the declared polynomial nonlinearity."""
