"""Layer: analysis.  The extension point of stability: :class:`StabilityMethod`, :class:`FloquetResult`.

Defined below :mod:`hbcore.stability` (the methods) and :mod:`hbcore.plugins` (the registry, which
checks that a plugin's registration is a :class:`StabilityMethod` subclass), so that neither of
those imports the other.  Both names are re-exported by :mod:`hbcore.stability` and ``hbcore``.
"""

import abc
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import DeclarationError
from ..orbit.assembly import needs_balance

__all__ = ["FloquetResult", "StabilityMethod", "check_local"]


# --------------------------------------------------------------------------------------------
# Result
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FloquetResult:
    """Floquet multipliers of one periodic solution.

    Attributes
    ----------
    multipliers : ndarray of complex, shape (2·n_dof,)
        Sorted by decreasing modulus (ties by argument).
    exponents : ndarray of complex, shape (2·n_dof,)
        ``log(μ)/T`` with ``Im`` in ``(−Ω/(2ν), Ω/(2ν)]`` (same order).
    period : float
        ``T = 2πν/Ω``.
    stable : bool
        ``method.is_stable(multipliers)``.
    n_unstable : int
        Multipliers with ``|μ| > 1 + tol``.
    method : str
    centroids : ndarray, shape (2·n_dof,) or None
        Hill only: spectral centroids of the selected eigenvectors (units of ``Ω/ν``);
        a centroid far from 0 (near ``H``) means the basis resolves the mode poorly.
    modes : ndarray of complex, shape (2·n_dof, n_dof, n_coef) or None
        Hill only: the periodic factors ``p̂`` of the selected exponents (unit norm).
    raw_exponents : ndarray of complex, shape (2·n_dof,) or None
        Hill only: the selected eigenvalues ``s`` themselves (not mapped into the strip), so that
        ``e^{sτ} p(τ)`` with ``p`` from ``modes`` is the Floquet solution.
    success : bool
    message : str
    """

    multipliers: np.ndarray
    exponents: np.ndarray
    period: float
    stable: bool
    n_unstable: int
    method: str
    centroids: np.ndarray = field(default=None, repr=False)
    modes: np.ndarray = field(default=None, repr=False)
    raw_exponents: np.ndarray = field(default=None, repr=False)
    success: bool = True
    message: str = "multipliers computed"

    @property
    def critical(self):
        """The multiplier of largest modulus."""
        return self.multipliers[0]

    @property
    def max_modulus(self):
        return float(np.abs(self.multipliers[0]))

    def __repr__(self):
        mu = ", ".join(f"{m.real:.4g}{m.imag:+.4g}j" for m in self.multipliers)
        state = "stable" if self.stable else f"UNSTABLE ({self.n_unstable})"
        return f"<FloquetResult ({self.method}) {state}: μ = [{mu}], T={self.period:.6g}>"


def _sort_multipliers(mu):
    mu = np.asarray(mu, dtype=complex)
    order = np.lexsort((np.arctan2(mu.imag, mu.real), -np.round(np.abs(mu), 12)))  # (np.angle's own arctan2)
    return order


def _exponents(mu, period, omega, nu):
    # log of the multiplier, imaginary part in (−π, π] -> Im s in (−Ω/(2ν), Ω/(2ν)].
    mu = mu.astype(complex, copy=False)
    if mu.all() and np.isfinite(mu).all():  # (np.errstate costs more than the logarithm here)
        return np.log(mu) / period
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(mu) / period


# --------------------------------------------------------------------------------------------
# Extension point
# --------------------------------------------------------------------------------------------


class StabilityMethod(abc.ABC):
    """Base class of a Floquet-stability method.

    Contract for implementers:

    1. Implement :meth:`multipliers` ``(problem, a, omega) -> ndarray of complex, shape (2·n_dof,)``
       for an :class:`~hbcore.HBProblem`, flat coefficients ``a`` (n_dof·n_coef,) of a periodic
       solution at frequency ``omega``; the period is ``problem.basis.period(omega)``.
    2. Keep :meth:`is_stable` (``max|μ| <= 1 + tol``) or override it, e.g. for an autonomous
       system whose trivial multiplier 1 must be ignored.
    3. Be a frozen dataclass whose fields are the method's options, with a class attribute ``name``
       (the registry key); register it in :data:`STABILITY_METHODS` or pass the class/instance.
    4. Optionally override :meth:`analyse` to return diagnostics (centroids, modes) in the
       :class:`FloquetResult`; the default wraps :meth:`multipliers`.
    """

    name = None
    tol = 1e-6
    #: Needs local element laws f(x, x', τ) (Hill, monodromy); ``False`` for methods that handle
    #: set-valued / balance-force elements themselves (saltation).
    local = True

    @abc.abstractmethod
    def multipliers(self, problem, a, omega):
        """Floquet multipliers, shape (2·n_dof,), complex."""

    def is_stable(self, multipliers):
        """True when every ``|μ| <= 1 + tol``."""
        return bool(np.all(np.abs(multipliers) <= 1.0 + self.tol))

    def n_unstable(self, multipliers):
        return int(np.sum(np.abs(multipliers) > 1.0 + self.tol))

    def analyse(self, problem, a, omega):
        """A :class:`FloquetResult` (default: from :meth:`multipliers`)."""
        mu = np.asarray(self.multipliers(problem, a, omega), dtype=complex)
        return self._result(problem, omega, mu)

    def _result(self, problem, omega, mu, centroids=None, modes=None, raw=None):
        mu = np.asarray(mu, dtype=complex)
        T = problem.basis.period(omega)
        mod = np.abs(mu).tolist()
        cls = type(self)
        if (all(map(math.isfinite, mod)) and cls.is_stable is StabilityMethod.is_stable
                and cls.n_unstable is StabilityMethod.n_unstable):
            # a few finite multipliers: _sort_multipliers' order (np.round(x, 12) is rint(x·1e12)/1e12,
            # Python's round is half-even too), the base class's tests on the moduli, in Python
            z = mu.tolist()
            order = sorted(range(len(z)), key=lambda j: (-(round(mod[j] * 1e12) / 1e12), math.atan2(z[j].imag, z[j].real)))
            lim = 1.0 + self.tol
            unstable = sum(m > lim for m in mod)
            stable = all(m <= lim for m in mod)
            if order != list(range(len(z))):
                mu = mu[order]
            else:
                order = None
            exponents = np.log(mu) / T if all(mod) else _exponents(mu, T, omega, problem.basis.subharmonic)
        else:
            order = _sort_multipliers(mu)
            mu = mu[order]
            exponents = _exponents(mu, T, omega, problem.basis.subharmonic)
            stable, unstable = self.is_stable(mu), self.n_unstable(mu)

        def ordered(x):
            return None if x is None else (np.asarray(x) if order is None else np.asarray(x)[order])

        return FloquetResult(
            multipliers=mu,
            exponents=exponents,
            period=T,
            stable=bool(stable),
            n_unstable=int(unstable),
            method=self.name or type(self).__name__,
            centroids=ordered(centroids),
            modes=ordered(modes),
            raw_exponents=ordered(raw),
        )


def check_local(problem, method):
    """Raise for a DLFT element; ``problem`` is an HBProblem or a System."""
    elements = problem.elements if hasattr(problem, "elements") else problem.nonlinearities
    for i, e in enumerate(elements):
        if needs_balance(e):
            raise DeclarationError(
                f"`stability`={method!r} needs local element laws f(x, x', τ), but nonlinearities[{i}] ({e!r}) "
                "uses the harmonic-balance balance force (a DLFT law: its force depends on the rest of the "
                "system, so the variational equation of the orbit is not defined by the element alone, and "
                "the set-valued stick/slip law needs saltation matrices at the switches): use "
                "`stability='saltation'` if the element declares its switching (Element.events()), or a "
                "regularised variant of the law (a local f(x, x', τ))."
            )
