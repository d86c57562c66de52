"""Layer: declaration.  The declaration of a system.

``M q'' + C q' + K q + Σ_e w_e f_e(w_eᵀq, w_eᵀq', τ) = p(τ)``, with ``n_dof`` degrees of freedom,
constant matrices, harmonic forcing ``p`` in multiples of ``Ω`` (sub-harmonics ``Ω/ν`` included)
and any number of nonlinear elements (:mod:`hbcore.elements`).  A 1-DOF system takes scalars.
"""

from dataclasses import dataclass, field, replace
from fractions import Fraction
import numbers
from collections.abc import Iterable

import numpy as np
import scipy.sparse

from . import _validate
from .elements import Element
from .errors import DeclarationError

__all__ = ["System"]


def _matrix(name, value, n=None):
    if scipy.sparse.issparse(value):
        # Kept sparse (CSR): large FE matrices must not be densified; HBProblem assembles a
        # sparse Jacobian and condensation factorises them per harmonic with sparse LU.
        arr = scipy.sparse.csr_matrix(value, dtype=float)
        if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
            raise DeclarationError(f"`{name}` must be a square matrix, got sparse shape {arr.shape}.")
        if not np.all(np.isfinite(arr.data)):
            raise DeclarationError(f"`{name}` must contain finite values only.")
        arr.sum_duplicates()
        arr.eliminate_zeros()
    else:
        arr = _validate.finite_array(name, value)
        if arr.ndim == 0:
            arr = arr.reshape(1, 1)
        if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
            raise DeclarationError(f"`{name}` must be a scalar or a square matrix, got shape {arr.shape}.")
    if arr.shape[0] == 0:
        raise DeclarationError(f"`{name}` must be at least 1x1 (a system has one DOF or more), got shape {arr.shape}.")
    if n is not None and arr.shape[0] != n:
        raise DeclarationError(f"`{name}` must be {n}x{n} like `mass`, got shape {arr.shape}.")
    return arr


#: A float order is taken at its exact binary value; it is accepted when that value is an integer
#: or a binary fraction k/2^j with 2^j <= this bound (0.5, 0.25, 1.5), i.e. when the float *is*
#: the fraction the user typed.  Anything else (1/3, 1.0004) must be given exactly.
_MAX_FLOAT_ORDER_DENOMINATOR = 1024
_ORDER_RULE = (
    "allowed are positive integers, fractions.Fraction(3, 2), sympy.Rational(3, 2), the string '3/2' "
    "(or '1.5'), or a float that is exactly an integer or a binary fraction such as 0.5"
)


def _order(where, value):
    """A forcing frequency in units of Ω as an exact ``Fraction``; never rounded.

    ``where`` names the argument in messages (``forcing['cos']``).
    """
    def refuse(why):
        return DeclarationError(f"`{where}` order {value!r} {why}; {_ORDER_RULE}.")

    if isinstance(value, bool):
        raise refuse("is a bool")
    if isinstance(value, Fraction):
        out = value
    elif isinstance(value, numbers.Integral):  # int, numpy and sympy integers
        out = Fraction(int(value))
    elif isinstance(value, numbers.Rational):  # sympy.Rational and other exact rationals
        out = Fraction(int(value.numerator), int(value.denominator))
    elif isinstance(value, str):
        text = value.strip()
        if len(text) > 40:
            raise refuse("is too long")
        try:
            out = Fraction(text)  # parses '3/2', '1.5', '2' exactly; evaluates nothing
        except ZeroDivisionError:
            raise refuse("divides by zero") from None
        except ValueError:
            raise refuse("is not a number") from None
        if out.denominator > 10**12 or abs(out) > 10**12:
            raise refuse("is out of range")
    elif isinstance(value, numbers.Real):  # float, numpy floats, sympy Float
        try:
            f = float(value)
        except (TypeError, ValueError, OverflowError):
            raise refuse("is not a real number") from None
        if not np.isfinite(f):
            raise refuse("is not finite")
        out = Fraction(f)  # exact binary value, no rounding
        if out.denominator > _MAX_FLOAT_ORDER_DENOMINATOR:
            raise refuse(
                f"is not exact as a float (its binary value is {out.numerator}/{out.denominator}); "
                "write the fraction you mean exactly"
            )
    else:
        raise refuse(f"is a {type(value).__name__}, not a number")
    if out <= 0:
        raise DeclarationError(f"`{where}` order must be > 0, got {value!r}; use 'const' for a static load.")
    return out


def _amplitude(where, value, n):
    """A forcing amplitude as a float vector of shape (n,): a scalar only for one DOF."""
    arr = _validate.finite_array(where, value)
    if n == 1 and arr.size == 1 and arr.ndim <= 2:
        return arr.reshape(1).astype(float)
    if arr.ndim == 0:
        raise DeclarationError(
            f"`{where}` is the scalar {float(arr)!r} on a {n}-DOF system; give a vector of shape ({n},) "
            f"(e.g. [{float(arr)!r}] + [0.0]*{n - 1} to force the first DOF only)."
        )
    if arr.shape != (n,):
        raise DeclarationError(f"`{where}` must have shape ({n},) (one entry per DOF), got shape {arr.shape}.")
    return arr.astype(float)


def _elements(value):
    """The element list as a tuple; a single Element is accepted and wrapped."""
    if value is None:
        return ()
    if isinstance(value, Element):
        return (value,)
    if isinstance(value, (str, bytes, dict)) or not isinstance(value, Iterable):
        raise DeclarationError(
            f"`nonlinearities` must be a sequence of hbcore.Element objects (or one Element), got {value!r}."
        )
    return tuple(value)


def _torus_key(kind, order):
    """A two-frequency forcing key ``(k1, k2)``: two integers, not both zero (hbcore.torus)."""
    if (len(order) != 2 or any(isinstance(k, bool) or not isinstance(k, numbers.Integral) for k in order)
            or order == (0, 0)):
        raise DeclarationError(
            f"`forcing[{kind!r}]` key {order!r}: a two-frequency key must be a pair of integers (k1, k2), "
            "not both zero (frequency k1·ω1 + k2·ω2; see hbcore.solve_quasiperiodic)."
        )
    return (int(order[0]), int(order[1]))


@dataclass(frozen=True)
class System:
    """A mechanical system ``M q'' + C q' + K q + Σ f_nl = p(τ)``.

    Parameters
    ----------
    mass, damping, stiffness : float, array_like or scipy.sparse matrix, shape (n_dof, n_dof)
        ``M``, ``C``, ``K``.  ``M`` must be invertible for time integration.  Sparse input is
        kept sparse (CSR; see :attr:`is_sparse`), dense input is stored as ``ndarray``.
    forcing : dict, optional
        ``{"sin": {order: amplitude}, "cos": {order: amplitude}, "const": amplitude}``; ``order`` is
        the frequency in units of ``Ω`` and is kept exact, never rounded: an integer, a
        ``fractions.Fraction`` / ``sympy.Rational``, a string ``"3/2"``, or a float that is exactly
        an integer or a binary fraction (``0.5`` is ``Ω/2``; ``1/3`` or ``1.0004`` are refused: write
        ``Fraction(1, 3)``).  It must be a harmonic ``n/ν`` of the basis the system is solved on.
        ``amplitude`` is a vector of shape (n_dof,); a scalar only for a 1-DOF system.  A key
        ``(k1, k2)`` (two integers) is a term at ``k1·ω1 + k2·ω2`` of a two-frequency forcing,
        solved by :func:`hbcore.solve_quasiperiodic`.  ``None``: no forcing (an autonomous system,
        see :func:`hbcore.limit_cycle`).
    nonlinearities : sequence of Element, or one Element, optional
    name : str, optional

    Examples
    --------
    >>> import hbcore
    >>> duffing = hbcore.System(mass=1.0, damping=0.05, stiffness=1.0,
    ...                         forcing={"cos": {1: 0.18}},
    ...                         nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    >>> duffing.n_dof
    1
    """

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    forcing: dict = field(default_factory=dict)
    nonlinearities: tuple = ()
    name: str = None

    def __post_init__(self):
        M = _matrix("mass", self.mass)
        n = M.shape[0]
        C = _matrix("damping", self.damping, n)
        K = _matrix("stiffness", self.stiffness, n)
        object.__setattr__(self, "mass", M)
        object.__setattr__(self, "damping", C)
        object.__setattr__(self, "stiffness", K)
        object.__setattr__(self, "forcing", self._normalise_forcing(self.forcing, n))
        if self.name is not None and not isinstance(self.name, str):
            raise DeclarationError(f"`name` must be a string or None, got {self.name!r}.")
        nls = _elements(self.nonlinearities)
        for i, e in enumerate(nls):
            if not isinstance(e, Element):
                raise DeclarationError(
                    f"`nonlinearities[{i}]` must be an hbcore.Element (e.g. hbcore.Nonlinearity), got {type(e).__name__}."
                )
            if getattr(e, "n_inputs", None) is not None and hasattr(e, "evaluate_inputs"):
                W = np.shape(e.directions)
                if len(W) != 2 or W[0] != n:
                    raise DeclarationError(
                        f"`nonlinearities[{i}].directions` must have shape ({n}, m) (one column per input), got {W}."
                    )
                continue
            w = e.direction
            if w is None and n != 1:
                raise DeclarationError(
                    f"`nonlinearities[{i}]` has no `direction`; a {n}-DOF system needs one of shape ({n},)."
                )
            if w is not None and np.shape(w) != (n,):
                raise DeclarationError(
                    f"`nonlinearities[{i}].direction` must have shape ({n},), got {np.shape(w)}."
                )
        object.__setattr__(self, "nonlinearities", nls)

    @staticmethod
    def _normalise_forcing(forcing, n):
        if forcing is None:
            return {"sin": {}, "cos": {}, "const": np.zeros(n)}
        if not isinstance(forcing, dict):
            raise DeclarationError(f"`forcing` must be a dict with keys 'sin', 'cos', 'const', got {forcing!r}.")
        unknown = sorted(set(forcing) - {"sin", "cos", "const"})
        if unknown:
            raise DeclarationError(f"`forcing` has unknown key(s) {unknown}; allowed are ['const', 'cos', 'sin'].")
        out = {"sin": {}, "cos": {}}
        for kind in ("sin", "cos"):
            given = {}  # normalised key -> the key as given
            terms = forcing.get(kind, {}) or {}
            if not isinstance(terms, dict):
                raise DeclarationError(f"`forcing[{kind!r}]` must be a dict {{order: amplitude}}, got {terms!r}.")
            for order, amp in terms.items():
                if isinstance(order, tuple):  # a torus key (k1, k2): frequency k1·ω1 + k2·ω2
                    k = _torus_key(kind, order)
                else:
                    k = _order(f"forcing[{kind!r}]", order)
                vec = _amplitude(f"forcing[{kind!r}][{order!r}]", amp, n)
                if k in out[kind]:  # 1, "1" and "2/2" are one frequency: say so rather than add them up
                    raise DeclarationError(
                        f"`forcing[{kind!r}]` keys {given[k]!r} and {order!r} are the same frequency "
                        f"{k}{'' if isinstance(k, tuple) else '·Ω'}; give each frequency once (add the amplitudes "
                        "yourself if that is what you mean)."
                    )
                given[k] = order
                out[kind][k] = vec
        const = forcing.get("const")
        out["const"] = np.zeros(n) if const is None else _amplitude("forcing['const']", const, n)
        return out

    @property
    def n_dof(self):
        return self.mass.shape[0]

    @property
    def is_sparse(self):
        """``True`` if any of ``M``, ``C``, ``K`` is stored as a scipy.sparse matrix."""
        return any(scipy.sparse.issparse(m) for m in (self.mass, self.damping, self.stiffness))

    def dense(self):
        """This system with dense ``ndarray`` matrices (itself if already dense)."""
        if not self.is_sparse:
            return self
        def _d(m):
            return m.toarray() if scipy.sparse.issparse(m) else m
        return replace(self, mass=_d(self.mass), damping=_d(self.damping), stiffness=_d(self.stiffness))

    def sparse(self):
        """This system with CSR ``M``, ``C``, ``K`` (for large chains and FE models)."""
        return replace(self, mass=scipy.sparse.csr_matrix(self.mass),
                       damping=scipy.sparse.csr_matrix(self.damping),
                       stiffness=scipy.sparse.csr_matrix(self.stiffness))

    def nonlinear_directions(self):
        """Directions ``w_e`` of the elements as columns, shape (n_dof, n_elements)."""
        n = self.n_dof
        cols = [np.ones(1) if e.direction is None else np.asarray(e.direction, dtype=float)
                for e in self.nonlinearities]
        return np.stack(cols, axis=1) if cols else np.zeros((n, 0))

    def replace(self, **changes):
        """A copy with some fields replaced (``dataclasses.replace``)."""
        return replace(self, **changes)

    def forcing_orders(self):
        """All forcing frequencies in units of Ω, sorted (torus keys ``(k1, k2)`` excluded)."""
        return sorted(k for k in set(self.forcing["sin"]) | set(self.forcing["cos"]) if not isinstance(k, tuple))

    def torus_forcing_keys(self):
        """The forcing keys ``(k1, k2)`` of a two-frequency (quasi-periodic) forcing, sorted."""
        return sorted(k for k in set(self.forcing["sin"]) | set(self.forcing["cos"]) if isinstance(k, tuple))

    def __repr__(self):
        label = f" {self.name!r}" if self.name else ""
        terms = [f"{kind} {str(k)}Ω" for kind in ("sin", "cos") for k in self.forcing[kind]]
        return (
            f"<System{label}: n_dof={self.n_dof}, {len(self.nonlinearities)} nonlinear element(s), "
            f"forcing [{', '.join(terms) or 'none'}]>"
        )
