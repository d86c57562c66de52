"""Layer: declaration.  The nonlinear element laws and their extension contract.

An *element* is a force law ``f(x, x', τ)`` acting on one local coordinate ``x = wᵀq`` of the
system (``w`` its direction vector; for one degree of freedom ``w = [1]``), returning its force
along ``w``.  Two kinds exist:

* :class:`Nonlinearity` — declared symbolically (sympy or strings), for example the paper's
  product form ``u(x)·v(x')·q(φ)``; sympy derives the partial derivatives and everything is compiled
  once to vectorised numpy (see :mod:`hbcore.compile`).
* any subclass of :class:`Element` — a law evaluated numerically at the AFT samples, for laws
  that are not products of smooth factors (exact set-valued Coulomb friction, say).

Both are consumed identically by every discretisation, through the one element assembly
(:mod:`hbcore.orbit.assembly`).  Modules: ``base`` (the contract), ``kinds`` (elements with
internal state or several inputs), ``law`` (the symbolic :class:`Nonlinearity`).
"""

from .base import Element, ElementForces, SampleGrid
from .kinds import HystereticElement, MultiInputElement, MultiInputForces, PeriodicMarch
from .law import RESERVED, Nonlinearity

_RESERVED = RESERVED  # the old spelling (tests/test_parse.py)

__all__ = ["Element", "ElementForces", "SampleGrid", "Nonlinearity", "HystereticElement", "PeriodicMarch", "MultiInputElement", "MultiInputForces"]
