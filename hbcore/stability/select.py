"""Layer: analysis.  Choosing a method for an orbit, the registry, and what multipliers mean.

:func:`floquet` picks the method (a local method on an orbit with switching or sliding elements
goes to ``'saltation'``), :func:`get_stability_method` resolves a name through the plugin registry,
:func:`approximation_note` says when a local method is only approximate, and
:func:`classify_crossing` / :func:`compare_methods` / :func:`match_multipliers` read multipliers.
"""

import logging

import numpy as np
from scipy.optimize import linear_sum_assignment

from .. import _validate
from ..errors import HBError
from ..orbit.assembly import event_law, needs_balance
from ..switching import StatefulLaw
from .hill import Hill
from .method import StabilityMethod
from .monodromy import Monodromy, Saltation

__all__ = ["STABILITY_METHODS", "approximation_note", "classify_crossing", "compare_methods", "floquet",
           "get_stability_method", "match_multipliers", "stability_methods"]

logger = logging.getLogger(__name__)


def _switching_only(problem):
    """True when every element without a local law declares its switching (exact-law systems)."""
    elements = problem.elements if hasattr(problem, "elements") else problem.nonlinearities
    nonlocal_ = [e for e in elements if needs_balance(e)]
    return bool(nonlocal_) and all(event_law(e) is not None for e in nonlocal_)


def _sliders(problem):
    """Indices of the elements with memory that declare a hybrid law that switches (sliders)."""
    elements = problem.elements if hasattr(problem, "elements") else problem.nonlinearities
    out = []
    for i, e in enumerate(elements):
        if getattr(e, "has_state", False):
            law = event_law(e)
            if isinstance(law, StatefulLaw) and law.switching:
                out.append(i)
    return out


def _switching_memory(problem):
    """True when an element with memory declares a hybrid law that switches (a slider).

    Hill's and the monodromy method's linearisation of such an element (its periodic tangent,
    or the per-sample stick/slip stiffness) does not describe a decaying perturbation
    (``docs/stability.md`` gives a measured case)."""
    return bool(_sliders(problem))


def approximation_note(problem, method):
    """Why ``method``'s multipliers are only approximate for ``problem``, or ``''`` when they are not.

    A local method (Hill, monodromy) is approximate on a system with a slider (see
    :func:`floquet`, which routes such systems to ``'saltation'``).  Continuation keeps the
    method it is given and reports the approximation with this text (a
    :class:`~hbcore.StabilityWarning` and the branch's ``message``).

    Parameters
    ----------
    problem : HBProblem or System
    method : StabilityMethod or None

    Returns
    -------
    str
    """
    if method is None or not getattr(method, "local", True):
        return ""
    idx = _sliders(problem)
    if not idx:
        return ""
    elements = problem.elements if hasattr(problem, "elements") else problem.nonlinearities
    which = ", ".join(f"nonlinearities[{i}] ({type(elements[i]).__name__})" for i in idx)
    name = method.name or type(method).__name__
    return (f"stability={name!r} is approximate on this system: {which} is a slider (memory with a "
            f"switching law), which {name!r} linearises by its periodic tangent; that does not follow a "
            "decaying perturbation, so the stability flags and bifurcations are qualitative; "
            "stability='saltation' gives the exact orbit's multipliers (~2 s a point)")


# --------------------------------------------------------------------------------------------
# Registry and drivers
# --------------------------------------------------------------------------------------------

#: Built-in stability methods by name.  The registry proper is the plugin hook
#: ``hbcore_register_stability_methods`` (hbcore's own plugin registers these three); names
#: added to this dict still resolve, for code written before the hook.
STABILITY_METHODS = {"hill": Hill, "monodromy": Monodromy, "saltation": Saltation}


def stability_methods(pm=None):
    """All registered stability methods, ``{name: StabilityMethod subclass}`` (hook + built-ins)."""
    from ..plugins import get_registry  # lazy: plugins import hbcore's own modules

    out = dict(STABILITY_METHODS)
    try:
        out.update(get_registry("stability_methods", pm))
    except HBError:
        logger.warning("stability methods: plugin registry unavailable; using the built-ins")
    return out


def get_stability_method(spec, name="stability"):
    """A :class:`StabilityMethod` instance from a name, a subclass or an instance.

    Names are looked up in the ``stability_methods`` registry (:func:`stability_methods`).
    ``name`` is the caller's argument, quoted in the error (``floquet`` calls it ``method``).

    Raises
    ------
    ValueError
        For an unknown name or another type.
    """
    if isinstance(spec, StabilityMethod):
        return spec
    if isinstance(spec, type) and issubclass(spec, StabilityMethod):
        return spec()
    if isinstance(spec, str):
        methods = STABILITY_METHODS if spec in STABILITY_METHODS else stability_methods()
        if spec in methods:
            return methods[spec]()
        raise ValueError(
            f"`{name}` must be one of {sorted(methods)} or a StabilityMethod subclass/instance, got {spec!r}."
        )
    raise ValueError(
        f"`{name}` must be one of {sorted(STABILITY_METHODS)} or a StabilityMethod subclass/instance, "
        f"got {spec!r}."
    )


def floquet(problem, a, omega, *, method="hill"):
    """Floquet multipliers of the periodic solution ``a`` of ``problem`` at ``omega``.

    Parameters
    ----------
    problem : HBProblem
    a : array_like, shape (n_dof·n_coef,) or (n_dof, n_coef)
        Coefficients of a (converged) periodic solution.
    omega : float
    method : str, StabilityMethod subclass or instance
        ``'hill'`` (default) or ``'monodromy'`` (see the module docstring).  Systems with
        exact set-valued elements or with sliders (elements with memory whose hybrid law
        switches, e.g. Jenkins) go to ``'saltation'`` (the exact orbit's multipliers) instead.

    Returns
    -------
    FloquetResult

    Examples
    --------
    >>> import numpy as np, hbcore
    >>> sys = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 1.0}})
    >>> sol = hbcore.solve(sys, 0.8, hbcore.FourierBasis(3))
    >>> fl = hbcore.floquet(sol.problem, sol.coefficients, sol.omega)
    >>> bool(fl.stable), bool(abs(abs(fl.multipliers[0]) - np.exp(-0.05 * fl.period)) < 1e-12)
    (True, True)
    """
    m = get_stability_method(method, name="method")
    if getattr(m, "local", True) and (_switching_only(problem) or _switching_memory(problem)):
        # exact set-valued laws and sliders have no local variational equation along the HB
        # orbit: the exact orbit's monodromy with saltation matrices is the defined answer
        logger.debug("floquet: %s needs local laws; using 'saltation' for the switching elements", m.name)
        m = Saltation(tol=m.tol)
    omega = _validate.frequency("omega", omega)
    a = np.asarray(a, dtype=float).ravel()
    if a.size != problem.n_unknowns:
        raise ValueError(f"`a` must have {problem.n_unknowns} entries, got {a.size}.")
    return m.analyse(problem, a, omega)


def match_multipliers(mu, ref):
    """Pair two multiplier sets optimally (min total distance); returns ``(mu[i], ref[j])`` reordered."""
    mu = np.asarray(mu, dtype=complex)
    ref = np.asarray(ref, dtype=complex)
    cost = np.abs(mu[:, None] - ref[None, :])
    i, j = linear_sum_assignment(cost)
    return mu[i], ref[j]


def compare_methods(problem, a, omega, *, methods=("hill", "monodromy")):
    """Self-check: the largest distance between the multipliers of two methods at one point.

    Returns
    -------
    (float, FloquetResult, FloquetResult)
        ``max|μ_hill − μ_monodromy|`` after optimal pairing, and both results.
    """
    r1 = floquet(problem, a, omega, method=methods[0])
    r2 = floquet(problem, a, omega, method=methods[1])
    m1, m2 = match_multipliers(r1.multipliers, r2.multipliers)
    return float(np.max(np.abs(m1 - m2))), r1, r2


def classify_crossing(mu_before, mu_after, *, tol=1e-6):
    """Name the change of stability between two consecutive multiplier sets.

    The number of multipliers outside the unit circle changes by an odd number when a real
    multiplier crosses: ``'fold'`` when it crosses at ``+1`` (a saddle-node, or a branch point),
    ``'period_doubling'`` at ``−1``.  An even change with a complex crossing multiplier is a
    ``'neimark_sacker'`` (a complex pair crosses).  ``None`` when the count does not change.

    Parameters
    ----------
    mu_before, mu_after : array_like of complex, shape (m,)

    Returns
    -------
    (str or None, complex)
        The kind and the crossing multiplier (the one of the more unstable set closest to the
        unit circle from outside).
    """
    a = np.asarray(mu_before, dtype=complex)
    b = np.asarray(mu_after, dtype=complex)
    na = int(np.sum(np.abs(a) > 1 + tol))
    nb = int(np.sum(np.abs(b) > 1 + tol))
    if na == nb:
        return None, complex("nan")
    more = b if nb > na else a
    out = more[np.abs(more) > 1 + tol]
    mu = out[np.argmin(np.abs(out))]
    diff = abs(nb - na)
    if diff % 2 == 1 or abs(mu.imag) <= 1e-3 * abs(mu):
        kind = "fold" if mu.real > 0 else "period_doubling"
    else:
        kind = "neimark_sacker"
    return kind, complex(mu)
