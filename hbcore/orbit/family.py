"""Layer: orbit.  The harmonic-balance problem in one parameter, :class:`ResponseFamily`.

``R(a, λ) = 0`` of a :class:`~hbcore.System` on one :class:`~hbcore.FourierBasis` in the
generic problem protocol of :mod:`hbcore.continuation` (``residual``, ``jacobian``, ``dlam``),
for the parameters :func:`hbcore.continue_response` continues: ``'omega'``, a named parameter of
the nonlinearities (``∂R/∂p`` from the symbolic ``∂f/∂p``), ``'forcing_scale'`` (every forcing
amplitude times λ), ``'damping_scale'`` (the damping matrix times λ) or a callable family
``λ -> System`` (``∂R/∂λ`` by central differences).  :class:`StabilityTests` turns a stability
method into the per-point record and the three multiplier test functions of
:mod:`hbcore.branches`.
"""

import functools
from collections import OrderedDict

import numpy as np

from ..elements import Nonlinearity
from .harmonic import HBProblem
from .assembly import direction
from .problem import OrbitProblem
from ..system import System

__all__ = ["PARAMETERS", "REUSE_STRUCTURE", "ResponseFamily", "StabilityTests", "SystemProblems"]

#: The built-in continuation parameters (besides the nonlinearities' own and a callable family).
PARAMETERS = ("omega", "forcing_scale", "damping_scale")

#: :class:`SystemProblems` builds each problem on the last one's structure
#: (:meth:`HBProblem.for_system`); ``False`` builds every one from scratch (the same problems,
#: bit for bit: the reference the tests compare the reuse with).
REUSE_STRUCTURE = True


class SystemProblems:
    """``λ -> HBProblem``: the harmonic-balance problems of a family of systems on one basis.

    A continuation in λ asks for a problem at every corrector iterate and at ``λ ± h`` of each
    difference in λ, ~20 new values of λ a point.  Each new problem is built on the structure
    of the last one (:meth:`HBProblem.for_system`: the basis's derivative matrix and the
    Kronecker pattern of the linear part are shared where the patterns of ``M``, ``C``, ``K``
    are the same; the values, forcing and element plans are the system's own) and the last
    ``size`` are kept.  A family whose structure changes with λ gets problems built from
    scratch where it changes.  The problems equal ``HBProblem(systems(λ), basis)`` bit for bit.

    Parameters
    ----------
    systems : callable
        ``(*key) -> System``: ``λ -> System``, or ``(λ, μ) -> System`` for two parameters.
    basis : FourierBasis
    size : int
        Problems kept (least recently used dropped first).
    template : HBProblem or None
        A problem already built to build the first one on (e.g. a family's base problem).

    Raises
    ------
    TypeError
        When ``systems`` returns something else than an :class:`~hbcore.System`.
    """

    def __init__(self, systems, basis, *, size=64, template=None):
        self.systems = systems
        self.basis = basis
        self.size = int(size)
        self._last = template
        self._cache = OrderedDict()

    def __call__(self, *key):
        key = tuple(float(k) for k in key)
        p = self._cache.get(key)
        if p is not None:
            self._cache.move_to_end(key)
            return p
        sysl = self.systems(*key)
        if not isinstance(sysl, System):
            raise TypeError(f"the `parameter` family must return an hbcore.System, got {type(sysl).__name__}.")
        p = self.problem(sysl)
        self._cache[key] = p
        if len(self._cache) > self.size:
            self._cache.popitem(last=False)
        return p

    def problem(self, system):
        """The problem of ``system`` on the basis (not cached), on the last problem's structure."""
        last = self._last
        if REUSE_STRUCTURE and type(last) is HBProblem:  # (a condensed base builds plain problems, as before)
            p = last.for_system(system, self.basis)
        else:
            p = HBProblem(system, self.basis)
        self._last = p
        return p



class ResponseFamily(OrbitProblem):
    """``R(a, λ)`` of a system family on one basis: an :class:`~hbcore.OrbitProblem` in ``λ``.

    Residuals are divided by the forcing scale of the base problem (as in :func:`hbcore.solve`).
    :meth:`at` (also spelt ``problem_at``) is the harmonic-balance problem of the system at ``λ``;
    :meth:`in_omega` is the family in Ω of a problem already built (what sweeps continue).

    Parameters
    ----------
    system : System
    basis : FourierBasis
    parameter : str or callable
        ``'omega'``, ``'forcing_scale'``, ``'damping_scale'``, a parameter of the
        nonlinearities, or ``λ -> System``.
    omega : float or None
        The fixed frequency (unused for ``'omega'``).
    """

    @classmethod
    def in_omega(cls, problem):
        """The family in Ω of ``problem`` (an :class:`~hbcore.HBProblem`, condensed or not), not rebuilt."""
        return cls(problem.system, problem.basis, "omega", None, problem=problem)

    def __init__(self, system, basis, parameter, omega, *, problem=None):
        self.system = system
        self.parameter = parameter
        self.omega_fixed = omega
        if callable(parameter) and not isinstance(parameter, str):
            self.kind = "family"
            self.family = parameter
            self.name = "family"
            base_system = None
        else:
            self.kind = parameter if parameter in PARAMETERS else "element"
            self.name = parameter
            base_system = system
        if self.kind == "element":
            owners = [i for i, e in enumerate(system.nonlinearities)
                      if isinstance(e, Nonlinearity) and parameter in e.params]
            if not owners:
                names = sorted({k for e in system.nonlinearities if isinstance(e, Nonlinearity) for k in e.params})
                raise ValueError(
                    f"`parameter` must be one of {list(PARAMETERS)}, a parameter of the nonlinearities "
                    f"{names} or a callable λ -> System, got {parameter!r}."
                )
            self.owners = owners
        self.base = problem if problem is not None else HBProblem(base_system if base_system is not None else system, basis)
        self.n_dof = self.base.n_dof
        self.basis = self.base.basis
        self.scale = self.base.residual_scale
        if self.kind == "damping_scale":
            D = self.basis.derivative_matrix()
            self._CD = np.kron(system.damping, D)
        self._problems = SystemProblems(self._system_at, self.basis, size=8, template=self.base)
        # bordered() fills the family in Ω of a dense problem (its assembly mode is fixed at construction)
        self._fills = self.kind == "omega" and not getattr(self.base, "sparse", False)

    # -- the system at λ ------------------------------------------------------------------
    def omega(self, lam):
        return float(lam) if self.kind == "omega" else float(self.omega_fixed)

    def problem_at(self, lam):
        """An :class:`HBProblem` of the system at λ (the base problem when λ does not change J)."""
        if self.kind in ("omega", "forcing_scale"):
            return self.base
        return self._problems(lam)

    def _system_at(self, key):
        """The system at λ = ``key`` (for the problems of :meth:`problem_at`)."""
        if self.kind == "damping_scale":
            return self.system.replace(damping=key * self.system.damping)
        if self.kind == "element":
            els = list(self.system.nonlinearities)
            for i in self.owners:
                els[i] = els[i].with_params(**{self.name: key})
            return self.system.replace(nonlinearities=tuple(els))
        return self.family(key)

    at = problem_at

    # -- protocol -------------------------------------------------------------------------
    def frequencies(self, x, lam):
        return self.problem_at(lam).frequencies(x, self.omega(lam))

    def states(self, x, lam, tau):
        return self.problem_at(lam).states(x, self.omega(lam), tau)

    # The three calls below run ~900 times a continuation of 70 points: the family in Ω (what
    # the sweeps and continue_response continue) goes straight to its base problem, without the
    # omega()/problem_at() calls (the same arithmetic: Ω = float(λ), the base problem's arrays
    # divided by the scale).
    def residual(self, x, lam):
        if self.kind == "omega":
            return self.base.residual(x, float(lam)) / self.scale
        om = self.omega(lam)
        if self.kind == "damping_scale":
            r = self.base.residual(x, om) + (lam - 1.0) * om * (self._CD @ x)
        elif self.kind == "forcing_scale":
            r = self.base.residual(x, om) + (1.0 - lam) * self.base.forcing.ravel()
        else:
            r = self.problem_at(lam).residual(x, om)
        return r / self.scale

    def jacobian(self, x, lam):
        if self.kind == "omega":
            return self.base.jacobian(x, float(lam)) / self.scale
        om = self.omega(lam)
        if self.kind == "damping_scale":
            return (self.base.jacobian(x, om) + (lam - 1.0) * om * self._CD) / self.scale
        if self.kind == "forcing_scale":
            return self.base.jacobian(x, om) / self.scale
        return self.problem_at(lam).jacobian(x, om) / self.scale

    def bordered(self, x, lam, row):
        """``[[∂R/∂x, ∂R/∂λ], [row]]`` filled in one dense array, shape (n + 1, n + 1), or ``None``
        (then the continuation assembles it from :meth:`jacobian` and :meth:`dlam`).

        The optional call of the continuation's problem protocol (:mod:`hbcore.continuation`),
        for the family in Ω with a dense Jacobian: the blocks copied in and divided by the scale in place (the
        same values as ``jacobian`` and ``dlam``, in the same order: ``J`` first).
        """
        if not self._fills:
            return None
        om = float(lam)
        J = self.base.jacobian(x, om)
        if type(J) is not np.ndarray:  # not met by HBProblem (dense ndarray unless sparse)
            J = np.asarray(J, dtype=float)
        n = J.shape[0]
        out = np.empty((n + 1, n + 1))
        out[:n, :n] = J
        out[:n, n] = self.base.domega(x, om)
        # the first n rows are one contiguous block: one in-place division by the scale, the
        # same quotients as dividing J and ∂R/∂Ω into the strided blocks (~25 % of the fill's
        # instructions fewer: no ufunc iterator over strided outputs)
        top = out[:n]
        top /= self.scale
        out[n] = row
        return out

    def dlam(self, x, lam):
        if self.kind == "omega":
            return self.base.domega(x, float(lam)) / self.scale
        om = self.omega(lam)
        if self.kind == "forcing_scale":
            return -self.base.forcing.ravel() / self.scale
        if self.kind == "damping_scale":
            return om * (self._CD @ x) / self.scale
        if self.kind == "element":
            p = self.problem_at(lam)
            grid = p.grid(om)
            samples = p.element_samples(x, om)
            out = np.zeros((p.n_dof, p.n_coef))
            for i in self.owners:
                e = p.elements[i]
                xs, vs, _ = samples[i]
                g = e.parameter_derivative(self.name, xs, vs, grid)
                w = direction(e)
                out += np.outer(w, p.basis.to_frequency(g))
            return out.ravel() / self.scale
        # Callable family: central difference, step relative to λ.
        h = 1e-6 * max(1.0, abs(lam))
        rp = self.problem_at(lam + h).residual(x, om)
        rm = self.problem_at(lam - h).residual(x, om)
        return (rp - rm) / (2.0 * h) / self.scale


class StabilityTests:
    """Multipliers per point (cached: record and test functions share one computation).

    The last :attr:`KEPT` points are kept, not one: event location and the record go back to a
    point after visiting another (17 of 119 analyses along ``steady_states``' Duffing row were
    repeats with a single key).
    """

    KEPT = 8

    def __init__(self, family, method):
        self.family = family
        self.method = method
        self._results = OrderedDict()
        self.n_analyses = 0

    def result(self, x, lam):
        x = np.asarray(x, dtype=float)
        key = (x.tobytes(), float(lam))
        value = self._results.get(key)
        if value is None:
            value = self.method.analyse(self.family.problem_at(lam), x, self.family.omega(lam))
            self.n_analyses += 1
            if len(self._results) >= self.KEPT:
                self._results.popitem(last=False)  # the least recently used
            self._results[key] = value
        else:
            self._results.move_to_end(key)
        return value

    def record(self, x, lam):
        return {"multipliers": self.result(x, lam).multipliers}

    def functions(self):
        def plus(x, lam, tangent, J):
            return float(np.prod(self.result(x, lam).multipliers - 1.0).real)

        def minus(x, lam, tangent, J):
            return float(np.prod(self.result(x, lam).multipliers + 1.0).real)

        def ns(x, lam, tangent, J):
            mu = self.result(x, lam).multipliers
            i, j = _pairs(mu.size)
            return float(np.prod(mu[i] * mu[j] - 1.0).real)

        # μ_i μ_j − 1 over all pairs: a complex pair gives |μ|² − 1, so the product vanishes where
        # it crosses the unit circle; with one DOF it is det Φ − 1 (valid too: the real
        # reciprocal pairs it also catches are filtered in _special_points).
        return {"_mult_plus_one": plus, "_mult_minus_one": minus, "_mult_unit_pair": ns}


@functools.lru_cache(maxsize=16)
def _pairs(n):
    """``np.triu_indices(n, 1)``, read-only: the index pairs ``i < j`` of ``n`` multipliers."""
    i, j = np.triu_indices(n, 1)
    i.setflags(write=False)
    j.setflags(write=False)
    return i, j
