"""Layer: analysis.  The drivers that compose solvers on an orbit problem into answers.

Everything a user calls to get a point, a curve or a map lives here, one module a driver:

=================  ===========================================================================
``response``       :func:`solve` one frequency, :func:`frequency_response` over many
``sweep``          the point solver (warm start, predictor, retries) and the frequency sweep
``branches``       :func:`continue_response`, :func:`switch_branch`: branches with stability
``steady``         :func:`steady_states`: every steady state over a range, each classified
``accuracy``       error estimates and the adaptive harmonic count
``maps``           :func:`response_map`: rows of sweeps, serial, in processes or on a cluster
``limitcycle``     limit cycles, their continuation, Hopf points and the cycles born there
=================  ===========================================================================

The layers below (declaration, orbit problems, Newton and continuation) know nothing of these;
results and plots sit above.  ``hbcore.analysis.solve`` etc. keep their old meaning: the names
of the former ``hbcore.analysis`` module are read from :mod:`hbcore.analysis.response`.
"""

from . import response
from .response import frequency_response, resample_coefficients, solve

__all__ = ["solve", "frequency_response", "resample_coefficients"]


def __getattr__(name):
    # The former module ``hbcore.analysis`` (now ``.response``) exposed its constants and helpers
    # (``MULTILEVEL_HARMONICS``, ``DEFAULT_N_HARMONICS``, ...): they still read from here.
    try:
        return getattr(response, name)
    except AttributeError:
        raise AttributeError(f"module 'hbcore.analysis' has no attribute {name!r}") from None
