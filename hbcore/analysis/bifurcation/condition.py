"""Layer: analysis.  The contract of a defining condition, its registry and what every one is given.

A bifurcation curve is an orbit problem, one defining condition and two free parameters (the
start branch's own parameter, Ω for forced responses, and λ), continued in λ by the generic
:class:`hbcore.continuation.Continuation`.  A **defining condition** is one class in one file of
this package (the extension contract, docs/bifurcations.md):

.. code-block:: python

    from .condition import DefiningCondition, register

    @register
    class Peak(DefiningCondition):
        kinds = ("peak",)                  # the start kinds it follows (start.kind, or kind=)

        def unknowns(self, setup):         # -> (base, z0): the orbit problem over z and its start
            ...
        def condition(self, setup, z0):    # -> the constraint stacked under it
            ...
        def read(self, z, lam):            # -> (omega, mu, coefficients (n_dof, n_coef))
            ...

and one line in ``hbcore/analysis/bifurcation/__init__.py`` that imports the file.  The curve's
problem is :meth:`~DefiningCondition.build`'s ``extend(base, constraint)``
(:func:`hbcore.orbit.constraints.extend`): the continuation protocol (``residual``,
``jacobian``, ``dlam`` over the unknowns ``z`` at the parameter λ) of an orbit problem with its
unknown frequency (:class:`~hbcore.orbit.constraints.UnknownFrequency`, built for the class by
:meth:`Setup.forced`) and the condition's equations (:class:`hbcore.orbit.singular.Singular` for
"this matrix is singular"); a condition that is not such a stack overrides ``build(setup) ->
(problem, z0)`` itself (:mod:`.branch_point`).  On a forced response, subclass
:class:`ForcedCondition` instead: it gives ``z = (a, Ω)``, the start and ``read``; the class
gives only ``condition(setup, z0)``, the constraint over ``z`` (:mod:`.fold` is the example, 20
lines).  Optional overrides: :meth:`~DefiningCondition.accepted` (after each accepted point;
by default the constraint's ``update``, if it has one: a :class:`~hbcore.orbit.singular.Singular`
refreshes its borders), :meth:`~DefiningCondition.test_functions` (codimension-2 test
functions ``f(z, λ, tangent, J)``, reported under their names), :meth:`~DefiningCondition.turning`
(the name of a turning point of the curve in λ: a cusp on a fold curve),
:meth:`~DefiningCondition.solution` (the orbit of a point) and :meth:`~DefiningCondition.extra`
(per-point values kept on the curve, e.g. the Neimark–Sacker angle).
"""

import functools
from dataclasses import dataclass

import numpy as np

from ...errors import ArgumentError
from ...orbit.constraints import UnknownFrequency, extend
from ...orbit.family import ResponseFamily, SystemProblems
from ...orbit.harmonic import HBProblem
from ...results import Solution
from ...system import System
from ..equilibria import parameter_family

__all__ = ["CONDITIONS", "DefiningCondition", "ForcedCondition", "OutsideDomain", "TwoParameterCondition", "Setup",
           "register"]

#: kind of start -> the DefiningCondition class that follows it (filled by :func:`register`).
CONDITIONS = {}


class OutsideDomain(ArgumentError):
    """The family refused a value the curve asked for (``family(λ)``, or the start branch's own
    parameter μ, raised): the curve's step left the family's domain.

    Attributes
    ----------
    name : str
        ``'λ'`` or ``'μ'``: which value was refused.
    value : float
    error : Exception
        The family's own exception.
    """

    def __init__(self, name, value, error):
        super().__init__(f"`family` refused {name} = {value!r}: {type(error).__name__}: {error}")
        self.name, self.value, self.error = name, float(value), error


def register(cls):
    """Class decorator: make ``cls`` the condition of every kind in ``cls.kinds``."""
    for kind in cls.kinds:
        CONDITIONS[kind] = cls
    return cls


@dataclass
class Setup:
    """What the driver hands a condition.

    Attributes
    ----------
    family : callable
        ``λ -> System``.
    lam0 : float
        λ of the start point.
    start : object
        The start point as given (a ResponseSpecialPoint, a HopfPoint, ...).
    basis : FourierBasis or None
    parameter : str or callable or None
        The start branch's own parameter where it is not Ω (a Hopf point's: a law parameter
        name, or ``(system, μ) -> System``).
    newton : Newton
    pair : (System, str) or None
        The ``family`` argument when it was a system and a parameter name (then the forced
        problem's ``∂R/∂λ`` is analytic).
    """

    family: object
    lam0: float
    start: object
    basis: object
    parameter: object
    newton: object
    pair: object = None

    def __post_init__(self):
        # the orbit and the condition's problems (another basis) ask for the same λ values
        self._systems = functools.lru_cache(maxsize=64)(self.family)

    def system(self, lam):
        """The system at λ (checked to be an hbcore.System); :class:`OutsideDomain` where the
        family raises (a ValueError or ArithmeticError: its refusal of that λ)."""
        try:
            sysl = self._systems(float(lam))
        except (ValueError, ArithmeticError) as exc:
            raise OutsideDomain("λ", lam, exc) from exc
        if not isinstance(sysl, System):
            raise ArgumentError(f"`family` must return an hbcore.System, got {type(sysl).__name__} at λ = {lam!r}.")
        return sysl

    def two_parameters(self):
        """``(λ, μ) -> System``: the family at λ with the start branch's own parameter (``parameter``:
        a law parameter name, or ``(system, μ) -> System``) set to μ; cached."""
        param = self.parameter
        if param is None:
            raise ArgumentError("`parameter` is required with this start: the parameter its branch was computed in "
                                "(as given to find_hopf or continue_limit_cycle: a law parameter name, or a callable "
                                "(system, μ) -> System).")
        if isinstance(param, str):
            try:  # a name the laws do not have is refused now, not at the first step
                parameter_family(self.system(self.lam0), param)
            except ValueError as exc:
                raise ArgumentError(str(exc)) from None

        @functools.lru_cache(maxsize=256)  # the differences of a step ask for the same (λ, μ) again
        def systems(lam, mu):
            sysl = self.system(lam)
            try:
                if callable(param) and not isinstance(param, str):
                    return param(sysl, float(mu))
                return parameter_family(sysl, param)(float(mu))
            except (ValueError, ArithmeticError) as exc:
                raise OutsideDomain("μ", mu, exc) from exc

        return systems

    def forced(self, basis=None):
        """``R(a, Ω; λ)`` over ``y = (a, Ω)``: the family's HB problem with Ω among the unknowns."""
        basis = self.basis if basis is None else basis
        if self.pair is not None:
            return FamilyFrequency(ResponseFamily(self.pair[0], basis, self.pair[1], 1.0))
        # the λ values of a step come back (λ ± h of ∂/∂λ for R and for the condition, the
        # located points): keep more problems than UnknownFrequency's own cache of 8; each new
        # one is built on the last one's structure
        problems = SystemProblems(self.system, basis, size=64)
        return UnknownFrequency(problems(self.lam0), problems)


class FamilyFrequency(UnknownFrequency):
    """``R(a, Ω; λ)`` over ``y = (a, Ω)`` of a :class:`~hbcore.orbit.family.ResponseFamily` in a
    named parameter: its analytic ``∂R/∂λ`` (a law parameter's ``∂f/∂p``, the forcing itself for
    ``'forcing_scale'``) at the Ω of each point, and its cache of the problems at λ."""

    #: ``dlam`` is analytic: :class:`~hbcore.orbit.singular.JacobianBlock` may difference it
    directional_dlam = True

    def __init__(self, family):
        super().__init__(family.base, family.problem_at)
        self.rf = family

    def dlam(self, x, lam):
        self.rf.omega_fixed = float(x[-1])  # the family's Ω is this point's
        return self.rf.dlam(x[:-1], lam) * (self.rf.scale / self.scale)

    def residual(self, x, lam):
        if self.rf.kind == "forcing_scale":  # one problem for every λ
            return self.rf.base.residual(x[:-1], x[-1]) / self.scale + (1.0 - lam) * self.rf.base.forcing.ravel() / self.scale
        return super().residual(x, lam)


class DefiningCondition:
    """Base class of a defining condition (module docstring: the contract).

    Parameters
    ----------
    setup : Setup
    """

    #: start kinds this condition follows
    kinds = ()
    #: the curve's kind (default the first of ``kinds``)
    name = None
    #: the Floquet multiplier that defines the point (``refine=True`` reports the exact orbit's
    #: distance to it), or None
    multiplier = None

    def __init__(self, setup):
        self.setup = setup
        self.kind = self.name or self.kinds[0]
        self.problem, self.z0 = self.build(setup)

    def build(self, setup):
        """``(problem, z0)``: the square continuation problem in λ and the start unknowns.

        ``extend(base, constraint)`` of the :meth:`unknowns` problem and the :meth:`condition`
        stacked under it (kept as ``self.constraint``); a condition of another form overrides this."""
        base, z0 = self.unknowns(setup)
        self.constraint = self.condition(setup, z0)
        return extend(base, self.constraint), z0

    def unknowns(self, setup):
        """``(base, z0)``: the problem the condition is stacked under (the continuation protocol
        over all of ``z``, one row short per condition equation) and the start ``z0``."""
        raise NotImplementedError

    def condition(self, setup, z0):
        """The constraint over ``z`` (the constraints protocol), e.g. a :class:`~hbcore.orbit.singular.Singular`."""
        raise NotImplementedError

    def read(self, z, lam):
        """``(omega, mu, coefficients)`` of the point ``z`` at λ (``mu``: the start branch's
        parameter, Ω for forced responses)."""
        raise NotImplementedError

    def accepted(self, z, lam):
        """Called after each accepted point: the constraint's ``update(z, lam)``, if it has one
        (the borders of a :class:`~hbcore.orbit.singular.Singular`)."""
        update = getattr(getattr(self, "constraint", None), "update", None)
        if update is not None:
            update(z, lam)

    def test_functions(self):
        """``{name: f(z, lam, tangent, J)}``: zeros located and reported under ``name``."""
        return {}

    def stop(self, z, lam):
        """A reason to end the curve at the accepted point ``z`` ('' to go on)."""
        return ""

    def turning(self):
        """Name of a turning point of the curve in λ."""
        return "turning_point"

    def extra(self, z, lam):
        """Per-point scalars kept on the curve (``{name: float}``)."""
        return {}

    def solution(self, z, lam):
        """The orbit at point ``z``: a converged :class:`~hbcore.Solution` on the setup's basis."""
        omega, _, coefficients = self.read(z, lam)
        basis = self.setup.basis
        return Solution(omega=float(omega), coefficients=np.array(coefficients), basis=basis, success=True,
                        status="CONVERGED", message=f"the {self.kind} point at λ = {lam:.12g}",
                        problem=HBProblem(self.setup.system(lam), basis))


class TwoParameterCondition(DefiningCondition):
    """A condition on a branch computed in its own parameter μ (the ``parameter=`` of
    ``bifurcation_curve``: a branch of limit cycles, of equilibria), which the curve frees:
    ``z`` holds μ and ``self.systems(λ, μ)`` is the system at a point (:meth:`Setup.two_parameters`).

    A subclass implements :meth:`branch_unknowns` (in place of ``unknowns``) and ``condition``;
    the orbit of a point is built on its system at ``(λ, μ)`` (:meth:`point_problem`).
    """

    def unknowns(self, setup):
        self.systems = setup.two_parameters()
        return self.branch_unknowns(setup.start, setup.basis)

    def branch_unknowns(self, start, basis):
        """``(base, z0)`` of :meth:`~DefiningCondition.unknowns`, from the start point and the basis."""
        raise NotImplementedError

    def point_problem(self, lam, mu, basis):
        """The harmonic-balance problem of the point at ``(λ, μ)`` on ``basis``."""
        return HBProblem(self.systems(float(lam), float(mu)), basis)


class ForcedCondition(DefiningCondition):
    """A condition on a forced periodic response: unknowns ``z = (a, Ω)`` of :meth:`Setup.forced`.

    A subclass implements :meth:`~DefiningCondition.condition` (the constraint stacked under
    ``R(a, Ω; λ)``, e.g. a :class:`~hbcore.orbit.singular.Singular`, kept as ``self.constraint``
    and told every accepted point through its ``update``, if it has one).
    """

    def unknowns(self, setup):
        self.orbit = setup.forced()
        start = setup.start
        return self.orbit, np.append(np.asarray(start.coefficients, dtype=float).ravel(), float(start.omega))

    def read(self, z, lam):
        omega = float(z[-1])
        return omega, omega, z[:-1].reshape(self.orbit.n_dof, self.orbit.n_coef)
