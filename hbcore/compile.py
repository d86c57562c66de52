"""Layer: declaration.  Compile a symbolic element law to vectorised numpy, once.

``compile_law(f, params)`` differentiates ``f(x, v, phi, omega; params)`` with sympy, checks that
every derivative is printable (no unevaluated ``Derivative``, ``Subs`` or ``DiracDelta``), and
lambdifies the tuple ``(f, ∂f/∂x, ∂f/∂v, ∂f/∂Ω)`` in one function with common-subexpression
elimination, leaving out the partials that vanish identically (:meth:`CompiledLaw.partials`
returns ``None`` for them and fills only constant entries, for which sympy returns scalars).
Compiled laws are cached by expression, so copies of a law (``with_params``, homotopy steps)
share the same code.

Nothing here expands a law: the polynomial degree in ``x, v`` is read from the expression's
structure (:func:`_degree_bound`), and sympy's exact ``as_poly`` is asked only when the law has
at most 100 terms once expanded (the declaration checks refuse any law with a part beyond
``hbcore._parse.MAX_TERMS``: ``(x + v + 1)**1000`` is refused in milliseconds instead of
expanding for minutes).
"""

import functools
import threading

import numpy as np
import sympy
from sympy.printing.numpy import NumPyPrinter

from ._parse import law_size
from .errors import DeclarationError

__all__ = ["CompiledLaw", "compile_law"]

_X, _V, _PHI, _OMEGA = sympy.symbols("x v phi omega", real=True)

# The exact degree (sympy's as_poly, which expands) is asked up to this many expanded terms; beyond,
# the structural bound (measured: as_poly of (x + v + 1)**40, 861 terms, takes about a second).
_EXACT_DEGREE_TERMS = 100


def _degree_bound(expr, gens=(_X, _V)):
    """Total degree in ``gens`` read from the structure, or ``None`` when not a polynomial in them.

    An upper bound of the exact degree (equal unless terms cancel on expansion); costs one walk
    of the expression tree, never an expansion.
    """
    if not expr.has(*gens):
        return 0
    if expr in gens:
        return 1
    if expr.is_Add:
        degrees = [_degree_bound(a, gens) for a in expr.args]
        return None if None in degrees else max(degrees)
    if expr.is_Mul:
        degrees = [_degree_bound(a, gens) for a in expr.args]
        return None if None in degrees else sum(degrees)
    if expr.is_Pow:
        base, exp = expr.args
        if exp.has(*gens) or not (exp.is_Integer and exp >= 0):
            return None
        d = _degree_bound(base, gens)
        return None if d is None else d * int(exp)
    return None  # a function of x or v (sin(x), tanh(v/eps), ...)


def _degree(expr):
    """Total polynomial degree in ``x, v`` (``None`` if not a polynomial in them), without large expansions."""
    if not (expr.has(_X) or expr.has(_V)):
        return 0
    bound = _degree_bound(expr)
    if bound is None or law_size(expr, {})[1] > _EXACT_DEGREE_TERMS:
        return bound
    poly = expr.as_poly(_X, _V)  # exact (terms may cancel); small enough to expand
    if poly is None or any(c.has(_X) or c.has(_V) for c in poly.coeffs()):
        return None
    return poly.total_degree()


def _printable(expr):
    """``expr`` with integers beyond 2**53 as floats: printed as Python ints they overflow numpy's
    int64 and reach numpy's functions as objects (``tanh(10**300)``: a TypeError at evaluation)."""
    big = {i: sympy.Float(i) for i in expr.atoms(sympy.Integer) if abs(i) > 2**53}
    return expr.xreplace(big) if big else expr


class _Printer(NumPyPrinter):
    """numpy code with ``s**3`` and ``s**4`` of a symbol as products, ``(s*s*s)``.

    numpy's ``power`` by a scalar 3 or 4 calls ``pow`` per sample (about 4x a multiply pass at
    64 samples, callgrind); ``s**2`` is numpy's ``square`` already.  Only plain symbols (the
    arguments and the common subexpressions ``x0, x1, ...`` of ``cse=True``): a compound base
    would be evaluated once per factor.  The product differs from ``pow`` by rounding (within
    2 ulp).
    """

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.args
        if exp.is_Integer and 3 <= exp <= 4 and base.is_Symbol:
            return "(" + "*".join([self._print(base)] * int(exp)) + ")"
        return super()._print_Pow(expr, rational=rational)


class _KernelPrinter(_Printer):
    """:class:`_Printer` with floats printed to round trip (``repr``): the kernel's code has the
    law's parameters substituted as numbers (sympy's own printing keeps 15 digits)."""

    def _print_Float(self, expr):
        return repr(float(expr))


def _shared_squares(exprs):
    """``sympy.cse`` of ``exprs`` with the square of a symbol shared by its higher integer powers.

    A law and its ``∂f/∂x`` often hold ``x**3`` and ``x**2`` (Duffing): with ``s = x**2``
    computed once, ``x**3`` is ``s*x``, one product instead of two (the same product
    ``(x*x)*x`` the ``(x*x*x)`` of :class:`_Printer` takes).
    """
    exprs = list(exprs)
    powers = {}
    for e in exprs:
        for pw in e.atoms(sympy.Pow):
            if pw.base.is_Symbol and pw.exp.is_Integer and pw.exp >= 2:
                powers.setdefault(pw.base, set()).add(int(pw.exp))
    first = []
    for base in sorted(powers, key=str):
        exps = powers[base]
        if 2 not in exps or len(exps) < 2:
            continue
        sq = sympy.Dummy(f"{base}2")
        table = {base**n: sq**(n // 2) * base**(n % 2) for n in exps}
        exprs = [e.xreplace(table) for e in exprs]
        first.append((sq, base**2))
    reps, red = sympy.cse(exprs)
    return first + reps, red


def _lambdify(args, expr, printer=None):
    """``sympy.lambdify`` to numpy with common-subexpression elimination (and ``printer``)."""
    if printer is None:
        return sympy.lambdify(args, expr, modules="numpy", cse=True)
    return sympy.lambdify(args, expr, modules="numpy", cse=True, printer=printer)


def _check_printable(label, expr):
    bad = expr.atoms(sympy.Derivative, sympy.Subs, sympy.DiracDelta)
    if bad:
        raise DeclarationError(
            f"{label} of the law contains {sorted(map(str, bad))}, which cannot be evaluated "
            "numerically; regularise the law (e.g. `regularize='tanh'`) or supply an Element "
            "subclass with its own derivatives."
        )


#: Kernel codes (:meth:`CompiledLaw.kernel_code`) kept per compiled law, the last parameter tuples.
KERNEL_CODES_KEPT = 16
_KERNEL_LOCK = threading.Lock()


class CompiledLaw:
    """A compiled law: ``law(x, v, phi, omega, param_values) -> (f, f_x, f_v, f_omega)``.

    Each output has the broadcast shape of ``x``, ``v`` and ``phi``.  Attributes: ``expression``,
    ``derivatives`` (the sympy expressions), ``param_symbols``, ``uses_phase``, ``uses_omega``,
    ``degree`` (total polynomial degree in ``x, v`` or ``None``; exact up to 100 expanded
    terms, beyond them an upper bound read from the structure).
    """

    def __init__(self, expr, param_symbols):
        self.expression = expr
        self.param_symbols = tuple(param_symbols)
        derivs = (sympy.diff(expr, _X), sympy.diff(expr, _V), sympy.diff(expr, _OMEGA))
        for label, d in zip(("∂f/∂x", "∂f/∂v", "∂f/∂omega"), derivs):
            _check_printable(label, d)
        self.derivatives = derivs
        #: Which of the partials vanish identically (lets the residual skip their FFTs).
        self.zero = tuple(d == 0 for d in derivs)
        self.uses_phase = expr.has(_PHI)
        self.uses_omega = expr.has(_OMEGA)
        self.degree = _degree(expr)
        self._args = (_X, _V, _PHI, _OMEGA) + self.param_symbols
        outputs = (expr,) + derivs
        #: Entries that depend on none of x, v, phi: sympy returns scalars for them.
        self.constant = tuple(not o.has(_X, _V, _PHI) for o in outputs)
        #: The outputs computed (0 the force, 1-3 the partials): those not identically zero.
        self.live = self._live = (0,) + tuple(k + 1 for k, z in enumerate(self.zero) if not z)
        self._outputs = tuple(_printable(outputs[k]) for k in self._live)
        self._fn = _lambdify(self._args, self._outputs)
        self._code = None
        self._kernel = {}
        self._dparam = {}

    @property
    def code(self):
        """``code(x, v, phi, omega, *param_values)`` -> the ``live`` outputs, for the small-problem kernel.

        The same expressions compiled with :class:`_Printer` (``x**3`` as ``(x*x*x)``: within
        2 ulp of the ``pow`` the other paths take), on first use; a constant entry is a scalar
        (see :meth:`partials`).  The time integrators, the general assembly and
        :meth:`partials` keep the ``pow`` code.
        """
        if self._code is None:
            self._code = _lambdify(self._args, self._outputs, _Printer)
        return self._code

    def kernel_code(self, param_values):
        """``(fn, factors)`` of the small-problem kernel for these parameter values, or ``None``.

        ``fn(x, w, omega)`` returns the ``live`` outputs (see :meth:`partials`) at samples ``x``
        and ``w = x'/Ω`` (the velocity at unit frequency: ``v = Ω·w``), each divided by its
        numeric factor ``factors[i]``: output ``i`` is ``factors[i]·fn(...)[i]``.  The parameters
        are substituted as numbers (printed to round trip) and the factors pulled out of the
        expressions, so the kernel folds them into its constant matrices instead of a product
        a sample; the square of ``x`` or ``v`` is shared by their higher powers
        (:func:`_shared_squares`).  The values are those of :meth:`partials` to rounding.
        ``None`` for a law with load phase or with a live entry constant at these values (the
        kernel's other path).  Built on first use per parameter tuple; the last
        :data:`KERNEL_CODES_KEPT` tuples are kept (the law is shared by every element of its
        expression, and a map over a law parameter makes a new tuple at every point).
        """
        key = tuple(float(p) for p in param_values)
        with _KERNEL_LOCK:
            if key in self._kernel:
                return self._kernel[key]
        out = self._kernel_code(key)
        with _KERNEL_LOCK:  # elements built in threads: the eviction reads and pops the dict
            if key not in self._kernel and len(self._kernel) >= KERNEL_CODES_KEPT:
                self._kernel.pop(next(iter(self._kernel)))  # the oldest
            self._kernel[key] = out
        return out

    def _kernel_code(self, key):
        """:meth:`kernel_code` for the parameter tuple ``key``, built."""
        if self.uses_phase or any(self.constant[k] for k in self._live):
            return None
        subs = {s: sympy.Float(p) for s, p in zip(self.param_symbols, key)}
        subs[_V] = _OMEGA * _V
        factors, exprs = [], []
        for o in self._outputs:
            o = o.xreplace(subs)
            if not o.has(_X, _V):  # constant at these parameter values (``0*x**3``): a scalar
                return None
            c, g = sympy.factor_terms(o).as_coeff_Mul()
            if c == 1 or not c.is_Number or not g.has(_X, _V, _OMEGA):
                c, g = sympy.Integer(1), o
            factors.append(float(c))
            exprs.append(g)
        fn = sympy.lambdify((_X, _V, _OMEGA), exprs, modules="numpy", cse=_shared_squares, printer=_KernelPrinter)
        return fn, tuple(factors)

    def partials(self, x, v, phi, omega, param_values):
        """``(f, f_x, f_v, f_omega)`` with ``None`` for the partials that vanish identically.

        The hot-path form of :meth:`__call__`: nothing is computed or broadcast for a zero
        partial; a constant entry becomes a filled array of the shape of ``x``; the others are
        returned as the lambdified code produced them (arrays of the sample shape, since they
        depend on ``x``, ``v`` or the array ``phi``).
        """
        out = [None, None, None, None]
        for k, o in zip(self._live, self._fn(x, v, phi, omega, *param_values)):
            out[k] = np.full(np.shape(x), float(o)) if self.constant[k] else o
        return out

    def __call__(self, x, v, phi, omega, param_values):
        """All four outputs, each broadcast to the common shape of ``x``, ``v`` and ``phi``."""
        shape = np.broadcast_shapes(np.shape(x), np.shape(v), np.shape(phi))
        return tuple(
            np.zeros(shape) if o is None else np.broadcast_to(np.asarray(o, dtype=float), shape)
            for o in self.partials(x, v, phi, omega, param_values)
        )

    def dparam(self, name, x, v, phi, omega, param_values):
        """``∂f/∂p`` for the parameter called ``name``, broadcast like ``x``."""
        fn = self._dparam.get(name)
        if fn is None:
            sym = next((s for s in self.param_symbols if s.name == name), None)
            if sym is None:
                raise DeclarationError(f"the law has no parameter {name!r}.")
            d = sympy.diff(self.expression, sym)
            _check_printable(f"∂f/∂{name}", d)
            fn = _lambdify(self._args, _printable(d))  # (the pow code, as partials)
            self._dparam[name] = fn
        shape = np.broadcast_shapes(np.shape(x), np.shape(v), np.shape(phi))
        return np.broadcast_to(np.asarray(fn(x, v, phi, omega, *param_values), dtype=float), shape)

    def __repr__(self):
        return f"CompiledLaw({self.expression}; args={[str(a) for a in self._args]})"


@functools.lru_cache(maxsize=256)
def compile_law(expr, param_symbols=()):
    """Compile ``expr`` (a sympy expression in x, v, phi, omega and ``param_symbols``) once.

    Parameters
    ----------
    expr : sympy.Expr
    param_symbols : tuple of sympy.Symbol

    Returns
    -------
    CompiledLaw

    Raises
    ------
    DeclarationError
        If a derivative cannot be evaluated numerically.
    """
    return CompiledLaw(expr, param_symbols)
