"""Layer: declaration.  :class:`Nonlinearity`, an element law declared symbolically.

Sympy or strings; sympy derives the partial derivatives and the law is compiled once to
vectorised numpy (:mod:`hbcore.compile`).
"""

import functools
import keyword
import logging
import math
import numbers
import unicodedata
from collections.abc import Mapping

import numpy as np
import sympy

from .. import _validate
from .._parse import FUNCTIONS, OMEGA, PHI, V, X, check_law, parse_law
from ..errors import DeclarationError, EvaluationError
from .base import Element, ElementForces, SampleGrid

__all__ = ["Nonlinearity", "RESERVED"]

logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# Symbolic declaration
# --------------------------------------------------------------------------------------------

#: Symbols of the declaration language (x, v, phi, omega): defined in :mod:`hbcore._parse`.
RESERVED = {"x": X, "v": V, "phi": PHI, "omega": OMEGA}
_NONSMOOTH = (sympy.sign, sympy.Abs, sympy.Heaviside)


def _regularizers(kind, eps):
    if kind == "tanh":
        return {
            sympy.sign: lambda z: sympy.tanh(z / eps),
            sympy.Abs: lambda z: z * sympy.tanh(z / eps),
            sympy.Heaviside: lambda z, *rest: (1 + sympy.tanh(z / eps)) / 2,
        }
    if kind == "sqrt":
        return {
            sympy.sign: lambda z: z / sympy.sqrt(z**2 + eps**2),
            sympy.Abs: lambda z: sympy.sqrt(z**2 + eps**2),
            sympy.Heaviside: lambda z, *rest: (1 + z / sympy.sqrt(z**2 + eps**2)) / 2,
        }
    raise DeclarationError(f"`regularize` must be one of ['sqrt', 'tanh'] or None, got {kind!r}.")


def _is_number(value):
    """A real number given as a law (Python or numpy; not a bool)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)) and not isinstance(value, sympy.Basic)


def _parse(name, expr, symbols):
    """``expr`` (a string, number or sympy expression) as a checked sympy expression in ``symbols``.

    Memoised on the argument's name, the input (and its type: ``1`` and ``1.0`` are different
    laws) and the symbol table: a family that declares the same law at every λ (a new load or
    new parameter values, ``λ -> System``) parses and checks it once (0.45 of 0.59 ms a system on
    the fig5_boundaries family).  The result is an immutable sympy expression; a refused law
    raises every time (errors are not memoised).
    """
    try:
        return _parse_memo(name, type(expr), expr, tuple(symbols.items()))
    except TypeError as exc:  # an unhashable input: refused (or parsed) by the plain path
        if "unhashable" not in str(exc):
            raise
        return _parse_unmemoised(name, expr, symbols)


@functools.lru_cache(maxsize=512)
def _parse_memo(name, kind, expr, symbols):
    return _parse_unmemoised(name, expr, dict(symbols))


def _parse_unmemoised(name, expr, symbols):
    if isinstance(expr, sympy.Basic):
        out = check_law(name, expr)
    elif _is_number(expr):
        out = sympy.Integer(int(expr)) if isinstance(expr, numbers.Integral) else sympy.Float(float(expr))
        out = check_law(name, out, expr)
    elif isinstance(expr, str):
        # Never sympify/parse_expr: they eval the string.  See hbcore/_parse.py.
        return parse_law(name, expr, symbols)
    else:
        raise DeclarationError(
            f"`{name}` must be a sympy expression, a string or a number, got {type(expr).__name__}."
        )
    # Rebind user symbols by (NFKC) name so that `sympy.Symbol('x')` and our real `x` are the same.
    subs = {s: symbols[_nfkc(s.name)] for s in out.free_symbols
            if _nfkc(s.name) in symbols and s != symbols[_nfkc(s.name)]}
    out = out.xreplace(subs) if subs else out
    unknown = sorted(s.name for s in out.free_symbols if s.name not in symbols)
    if unknown:
        allowed = sorted(symbols)
        raise DeclarationError(
            f"`{name}` = {expr!r} uses unknown symbol(s) {unknown}; allowed are {allowed} "
            "(declare parameters in `params`)."
        )
    return out


def _nfkc(name):
    """A name as Python's parser reads it (NFKC): ``'ｋ3'`` and ``'𝐤3'`` are ``'k3'`` in a law string."""
    return unicodedata.normalize("NFKC", name) if isinstance(name, str) else name


def _declare_params(params):
    """Validate ``params`` and return ``(values, symbols)``: a dict of floats and the symbol table.

    Names are NFKC-normalised once, here, as Python's parser normalises the names of a law
    string: the check, the messages and the compiled function all use the normalised name, and
    two keys that normalise alike (``'k'`` and ``'ｋ'``) are refused.
    """
    if params is None:
        params = {}
    if not isinstance(params, Mapping):
        raise DeclarationError(f"`params` must be a dict {{name: value}}, got {type(params).__name__}.")
    values = {}
    given = {}
    for raw, value in params.items():
        key = _nfkc(raw)
        if isinstance(key, str) and key in given:
            raise DeclarationError(
                f"parameter names {given[key]!r} and {raw!r} in `params` are the same name {key!r} once "
                "normalised (NFKC, as Python reads identifiers); keep one."
            )
        given[key] = raw
        if not isinstance(key, str) or not key.isidentifier() or keyword.iskeyword(key) or key.startswith("__"):
            raise DeclarationError(
                f"parameter names in `params` must be Python identifiers (not keywords, not dunder), got {key!r}."
            )
        if key in RESERVED:
            shown = repr(key) if key == raw else f"{raw!r} (read as {key!r})"
            raise DeclarationError(
                f"parameter name {shown} in `params` clashes with the reserved symbols {sorted(RESERVED)}."
            )
        if key in FUNCTIONS:
            raise DeclarationError(
                f"parameter name {key!r} in `params` is the name of a law function; choose another name."
            )
        try:
            values[key] = _validate.finite_float(f"params[{key!r}]", value)
        except (TypeError, ValueError) as exc:
            raise DeclarationError(str(exc)) from None
    symbols = dict(RESERVED)
    symbols.update({k: sympy.Symbol(k, real=True) for k in values})
    return values, symbols


class Nonlinearity(Element):
    """A symbolically declared element law ``f(x, v, φ; params)``, optionally times a sampled load.

    Symbols: ``x`` the local displacement, ``v`` its velocity ``x'``, ``phi`` the load phase
    ``φ = Ωτ/κ``, ``omega`` the frequency ``Ω``, plus the names in ``params``.  Construct directly
    from a full expression or, as in the paper, with :meth:`product` ``u(x)·v(x')·q(φ)``.

    Parameters
    ----------
    expression : str or sympy.Expr
        The force law.
    params : dict, optional
        Named parameters and their (finite) values.  A parameter named ``eps`` is taken for a
        regularisation scale (scaled by :meth:`homotopy`) when the law is not a polynomial in it
        (``tanh(v/eps)``, ``sqrt(x**2 + eps**2)``); in ``eps*cos(phi)*x`` it is an amplitude.
    q : str, sympy.Expr, array_like or callable, optional
        A time factor multiplying the law: an expression of ``phi``; Fourier coefficients in the
        layout of Eq. (3a), ``[q0, q1 (sin φ), q2 (cos φ), q3 (sin 2φ), ...]``; or a vectorised
        periodic callable ``q(phi)`` (period 2π) that is sampled.
    kappa : int, optional
        Load index: ``q`` has period ``2πκ/Ω``.  The response index must be a multiple of it.
    direction : array_like, shape (n_dof,), optional
        Force direction ``w`` for multi-DOF systems.
    regularize : {'tanh', 'sqrt'}, optional
        How to replace non-differentiable ``sign``, ``Abs`` and ``Heaviside`` terms:
        ``sign(z) -> tanh(z/eps)`` or ``z/sqrt(z² + eps²)``.  Required when such terms occur.
    eps : float, optional
        The regularisation scale (required with ``regularize``).
    name : str, optional

    Raises
    ------
    DeclarationError
        For unknown symbols, non-finite parameters, a non-differentiable law without
        ``regularize``, or derivatives that cannot be compiled.
    """

    def __init__(self, expression, *, params=None, q=None, kappa=1, direction=None,
                 regularize=None, eps=None, name=None, _homotopy_params=None):
        self.kappa = _validate.positive_int("kappa", kappa)
        if name is not None and not isinstance(name, str):
            raise DeclarationError(f"`name` must be a string or None, got {name!r}.")
        self.name = name
        params, symbols = _declare_params(params)
        expr = _parse("expression", expression, symbols)
        homotopy = list(_homotopy_params or [])
        q_numeric = None
        if q is not None:
            if isinstance(q, (str, sympy.Basic)) or _is_number(q):
                qe = _parse("q", q, symbols)
                if qe.has(X) or qe.has(V):  # as in product(): q is the load factor, a function of phi
                    raise DeclarationError(f"`q` must depend on the load phase `phi` only, got {q!r}.")
                expr = expr * qe
            elif callable(q):
                q_numeric = ("callable", q)
            else:
                coef = _validate.finite_array("q", q, ndim=1)
                if coef.size % 2 != 1:
                    raise DeclarationError(
                        f"`q` Fourier coefficients must have odd length 1 + 2n (layout [q0, sin1, cos1, ...]), got {coef.size}."
                    )
                q_numeric = ("fourier", coef)
        # the law before regularisation: its branches drive event-driven integration (events())
        self._exact_expression = expr if any(expr.has(f) for f in _NONSMOOTH) else None
        if any(expr.has(f) for f in _NONSMOOTH):
            if regularize is None:
                found = sorted({type(a).__name__ for a in expr.atoms(*_NONSMOOTH)})
                raise DeclarationError(
                    f"`expression` contains the non-differentiable function(s) {found}; harmonic balance "
                    "needs a derivative. Pass `regularize='tanh'` or `'sqrt'` with an `eps`, write a smooth "
                    "law (e.g. tanh(v/eps)), or use an Element subclass with its own derivatives "
                    "(e.g. an exact friction element from a plugin)."
                )
            # the scale's name is reserved for it: never one of the user's parameters
            eps_name = next(n for n in ("eps", "eps_reg", *(f"eps_reg{i}" for i in range(2, len(params) + 3)))
                            if n not in params)
            params[eps_name] = _validate.finite_float("eps", eps, minimum=0.0, strict_minimum=True) if eps is not None else None
            if params[eps_name] is None:
                raise DeclarationError("`eps` is required with `regularize`, e.g. eps=1e-3.")
            eps_sym = sympy.Symbol(eps_name, real=True, positive=True)
            symbols[eps_name] = eps_sym
            for func, repl in _regularizers(regularize, eps_sym).items():
                expr = expr.replace(func, repl)
            expr = expr.xreplace({sympy.Symbol(eps_name, real=True): eps_sym})
            homotopy.append(eps_name)
        elif regularize is not None:
            raise DeclarationError(
                f"`regularize`={regularize!r} was given but the expression has no sign/Abs/Heaviside term."
            )
        if not homotopy and "eps" in params and not expr.is_polynomial(symbols["eps"]):
            # a parameter named eps is taken for a regularisation scale (tanh(v/eps),
            # sqrt(x**2 + eps**2), ...) only where the law is not a polynomial in it: in
            # eps*cos(phi)*x it is an amplitude, and scaling it would change the system, not
            # smooth it (sweeps start cold points by this homotopy, hbcore.sweep)
            homotopy.append("eps")
        self.expression = expr
        self.params = params
        self.param_names = tuple(params)
        self._symbols = symbols
        self._q_numeric = q_numeric
        self._homotopy_params = tuple(homotopy)
        self.direction = None if direction is None else _validate.finite_array("direction", direction, ndim=1)
        if self.direction is not None and not np.any(self.direction):
            raise DeclarationError("`direction` must not be the zero vector.")
        from ..compile import compile_law  # compile once, at declaration

        self._compiled = compile_law(self.expression, tuple(symbols[k] for k in self.param_names))
        self._load_cache = {}
        self._required = None

    # ---------------------------------------------------------------- constructors
    @classmethod
    def product(cls, u="1", v="1", q="1", *, params=None, kappa=1, direction=None,
                regularize=None, eps=None, name=None):
        """The paper's product form ``u(x)·v(x')·q(φ)`` (Section 3).

        ``u`` may use ``x``, ``v`` may use ``v`` (the velocity), and ``q`` is an expression of
        ``phi``, Fourier coefficients with index ``kappa`` (Eq. (3a)) or a callable ``q(phi)``.

        Examples
        --------
        >>> import hbcore
        >>> fric = hbcore.Nonlinearity.product(u="1", v="tanh(v/eps)", q="0.6 + 0.2*sin(phi)",
        ...                                    params={"eps": 1e-3})
        >>> fric.expression
        (0.2*sin(phi) + 0.6)*tanh(v/eps)
        """
        params, symbols = _declare_params(params)
        ue = _parse("u", u, symbols)
        ve = _parse("v", v, symbols)
        if ue.has(V) or ue.has(PHI):
            raise DeclarationError(f"`u` must depend on `x` (and parameters) only, got {u!r}.")
        if ve.has(X) or ve.has(PHI):
            raise DeclarationError(f"`v` must depend on the velocity `v` (and parameters) only, got {v!r}.")
        symbolic_q = isinstance(q, (str, sympy.Basic)) or _is_number(q)
        if symbolic_q:
            qe = _parse("q", q, symbols)
            if qe.has(X) or qe.has(V):
                raise DeclarationError(f"`q` must depend on the load phase `phi` only, got {q!r}.")
            return cls(ue * ve * qe, params=params, kappa=kappa, direction=direction,
                       regularize=regularize, eps=eps, name=name)
        return cls(ue * ve, params=params, q=q, kappa=kappa, direction=direction,
                   regularize=regularize, eps=eps, name=name)

    def with_params(self, **values):
        """A copy with some parameter values changed (the compiled code is shared)."""
        values = {_nfkc(k): val for k, val in values.items()}  # the names were normalised at declaration
        unknown = sorted(set(values) - set(self.params))
        if unknown:
            raise DeclarationError(f"unknown parameter(s) {unknown}; this law has {sorted(self.params)}.")
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.params = dict(self.params)
        new._switching = None  # the branches read the parameters: rebuild them for the copy
        for k, val in values.items():
            if k in self._homotopy_params:
                # regularisation scales must stay positive, as in the constructor
                new.params[k] = _validate.finite_float(k, val, minimum=0.0, strict_minimum=True)
            else:
                new.params[k] = _validate.finite_float(k, val)
        return new

    def events(self):
        """The switching law of the exact (unregularised) expression, or ``None`` when smooth.

        Raises
        ------
        DeclarationError
            When a ``sign``/``Abs``/``Heaviside`` argument is not ``c·v`` with ``c > 0``.
        """
        exact = getattr(self, "_exact_expression", None)
        if exact is None:
            return None
        if getattr(self, "_switching", None) is None:
            from ..switching import SymbolicSwitching

            numeric_load = self._q_numeric is not None
            self._switching = SymbolicSwitching(
                self, exact, tuple(self._symbols[k] for k in self.param_names),
                load_at=self._load_at if numeric_load else None,
                bandwidth=self._load_bandwidth if (self._compiled.uses_phase or numeric_load) else None)
        return self._switching

    def homotopy(self, factor):
        if not self._homotopy_params:
            return None
        return self.with_params(**{k: self.params[k] * factor for k in self._homotopy_params})

    # ---------------------------------------------------------------- evaluation
    def _load_at(self, tau, omega):
        """The load factor ``q`` at arbitrary times ``tau`` (shape of ``atleast_1d(tau)``), or ``None``.

        For the switching branches (:mod:`hbcore.switching`), which must not import this module.
        """
        return self._load_samples(SampleGrid(np.atleast_1d(np.asarray(tau, dtype=float)), omega, 1, None))

    def _load_samples(self, grid):
        if self._q_numeric is None:
            return None
        if grid.key is not None and grid.key in self._load_cache:
            return self._load_cache[grid.key]
        kind, data = self._q_numeric
        phi = grid.load_phase(self.kappa)
        if kind == "callable":
            qs = _sample_callable(data, phi)
        else:
            qs = _fourier_eval(data, phi)
        if grid.key is not None:
            self._load_cache[grid.key] = qs
        return qs

    def evaluate(self, x, v, grid, balance=None):
        """Force and partials at the samples.

        Non-finite values raise :class:`~hbcore.EvaluationError` naming the element and the sample,
        except on the AFT grid of a Newton iteration (``grid.key`` set), where they are returned
        (the line search backs off; the point ends ``NONFINITE``) and the message is logged once.
        """
        out, phi = self._outputs(x, v, grid)
        if not _all_finite(out):
            message = self._nonfinite_message(out, x, v, phi, grid)
            if grid.key is None:  # time integration, stability: no line search to back off
                raise EvaluationError(message)
            # On the AFT grid of a Newton iteration the values are returned: the line search backs
            # off, and a point that stays non-finite is reported NONFINITE in its result.  Say once
            # which element and where, since the result's message cannot.
            if not self._warned_nonfinite:
                self._warned_nonfinite = True
                logger.warning("%s (Newton backs off; an unconverged point is reported NONFINITE.)", message)
        return ElementForces(*out)

    def _outputs(self, x, v, grid):
        """``([f, f_x, f_v, f_Ω], phi)`` at the samples (``None`` for identically zero partials), unchecked."""
        phi = self._phases(grid) if self._compiled.uses_phase else 0.0
        out = self._compiled.partials(x, v, phi, grid.omega, [self.params[k] for k in self.param_names])
        if self._q_numeric is not None:
            qs = self._load_samples(grid)
            out = [None if o is None else o * qs for o in out]
        return out, phi

    def partials_function(self):
        """``fn(x, v, grid) -> [f, f_x, f_v, f_Ω]`` (``None`` for identically zero partials) on AFT grids.

        The values of :meth:`evaluate_unchecked` without the :class:`~hbcore.ElementForces`
        record and its nested calls, for an assembly that evaluates one law many times a second
        (``hbcore.orbit.harmonic_fast``).  A law without load phase, sampled load or constant
        entries calls its compiled code directly; any other law goes through
        :meth:`evaluate_unchecked`'s own steps.
        """
        c = self._compiled
        if (type(self)._outputs is not Nonlinearity._outputs or c.uses_phase or self._q_numeric is not None
                or any(c.constant[k] for k in c.live)):
            return lambda x, v, grid: self._outputs(x, v, grid)[0]
        fn, live, names = c.code, c.live, self.param_names

        def partials(x, v, grid):
            params = self.params
            out = [None, None, None, None]
            for k, o in zip(live, fn(x, v, 0.0, grid.omega, *[params[k] for k in names])):
                out[k] = o
            return out
        return partials

    def kernel_code(self):
        """``(fn, live, factors)`` for the small-problem kernel, or ``None`` (then :meth:`partials_function`).

        ``fn(x, w, omega)`` at the position samples ``x`` and the velocity samples at unit
        frequency ``w = x'/Ω`` returns the live outputs (``live``: 0 the force, 1-3 ``∂f/∂x``,
        ``∂f/∂x'``, ``∂f/∂Ω``), output ``live[i]`` being ``factors[i]·fn(...)[i]``
        (:meth:`~hbcore.compile.CompiledLaw.kernel_code`).  For the laws whose
        :meth:`partials_function` calls the compiled code directly (no load phase, sampled load
        or constant entries); the values are theirs to rounding.
        """
        c = self._compiled
        if (type(self)._outputs is not Nonlinearity._outputs or self._q_numeric is not None
                or type(self).evaluate_unchecked is not Nonlinearity.evaluate_unchecked):
            return None
        code = c.kernel_code([self.params[k] for k in self.param_names])
        return None if code is None else (code[0], c.live, code[1])

    def evaluate_unchecked(self, x, v, grid):
        """:meth:`evaluate` on an AFT grid (``grid.key`` set) without the finiteness check, for an
        assembly that checks the transformed forces itself and calls :meth:`evaluate` (same values,
        its warning) when they are not finite: one reduction instead of one per output."""
        return ElementForces(*self._outputs(x, v, grid)[0])

    _warned_nonfinite = False
    _phase_cache = None

    def _phases(self, grid):
        """Load phases of ``grid``; on an AFT grid they depend on its key alone: cached (private)."""
        if grid.key is None:
            return grid.load_phase(self.kappa)
        cache = self._phase_cache
        if cache is None:
            cache = self._phase_cache = {}
        key = (grid.key, self.kappa)
        phi = cache.get(key)
        if phi is None:
            phi = cache[key] = grid.load_phase(self.kappa)
        return phi

    def _nonfinite_message(self, outs, x, v, phi, grid):
        labels = ("the force", "∂f/∂x", "∂f/∂v", "∂f/∂omega")
        label, out = next((lab, o) for lab, o in zip(labels, outs) if o is not None and not np.isfinite(o).all())
        j = int(np.flatnonzero(~np.isfinite(np.ravel(out)))[0])
        at = lambda a: float(np.ravel(np.broadcast_to(a, np.shape(out)))[j])  # noqa: E731
        return (
            f"{self!r}: {label} is {at(out)} at sample {j} (x = {at(x):.6g}, v = {at(v):.6g}, "
            f"phi = {at(phi):.6g}, omega = {grid.omega:.6g}). The law is undefined or overflows there "
            "(log, sqrt, a power or a division at a singular point, or a diverging iterate): restrict its "
            "domain (e.g. log(1 + x**2)), regularise it, or start nearer the solution."
        )

    def parameter_derivative(self, name, x, v, grid):
        """``∂f/∂p`` for the parameter ``name`` at the samples, shape (K,)."""
        if name not in self.params:
            raise DeclarationError(f"unknown parameter {name!r}; this law has {sorted(self.params)}.")
        phi = grid.load_phase(self.kappa)
        out = self._compiled.dparam(name, x, v, phi, grid.omega, [self.params[k] for k in self.param_names])
        qs = self._load_samples(grid)
        return out * qs if qs is not None else out

    @property
    def time_varying(self):
        """``True`` when the law depends on the load phase ``phi`` (expression or ``q``)."""
        return bool(self._compiled.uses_phase or self._q_numeric is not None)

    def required_samples(self, basis):
        """Exact-AFT bound ``(p + 1)H + H_q + 1`` for a law polynomial in ``x, v`` (else ``None``)."""
        degree = self._compiled.degree
        if degree is None:
            return None
        load_h = self._load_bandwidth()
        if load_h is None:
            return None
        # A load harmonic m (of Ω/κ) is harmonic m·ν/κ of the response basis.
        return basis.required_samples(degree, load_h * basis.subharmonic // self.kappa)

    def _load_bandwidth(self):
        if self._required is not None:
            return self._required
        n = 4096
        phi = 2 * np.pi * np.arange(n) / n
        vals = np.ones(n)
        if self._compiled.uses_phase:
            rng = np.random.default_rng(1)
            x0, v0 = rng.uniform(0.3, 0.9, 2)
            f, *_ = self._compiled(np.full(n, x0), np.full(n, v0), phi, 1.0,
                                   [self.params[k] for k in self.param_names])
            vals = vals * f
        if self._q_numeric is not None:
            kind, data = self._q_numeric
            vals = vals * (_sample_callable(data, phi) if kind == "callable" else _fourier_eval(data, phi))
        spec = np.abs(np.fft.rfft(vals)) / n
        significant = np.nonzero(spec > 1e-12 * max(spec.max(), 1e-300))[0]
        top = int(significant.max()) if significant.size else 0
        # Not band-limited within the probe: the law has no finite exact-AFT bound.
        self._required = None if top > n // 4 else top
        return self._required

    def __repr__(self):
        label = f" {self.name!r}" if self.name else ""
        extra = ""
        if self._q_numeric is not None:
            extra = f" × q[{self._q_numeric[0]}]"
        return f"<Nonlinearity{label}: {self.expression}{extra}, params={self.params}, kappa={self.kappa}>"


def _all_finite(arrays):
    """Whether every array (``None`` skipped) is finite: one dot product each on the hot path.

    ``v·v`` is NaN or inf when ``v`` holds one; it also overflows for finite ``|v| > 1e154``, so
    only a non-finite sum is confirmed element by element.
    """
    total = 0.0
    for o in arrays:
        if o is not None:
            # ndarray.ravel, not np.ravel: the module-level wrapper costs more than the dot here
            f = o.ravel() if type(o) is np.ndarray else np.ravel(o)
            total += float(np.dot(f, f))
    if math.isfinite(total):
        return True
    return all(o is None or np.isfinite(o).all() for o in arrays)


def _sample_callable(q, phi):
    """Samples ``q(phi)`` of a callable load, checked: shape of ``phi``, finite, real."""
    try:
        raw = q(phi)
        qs = np.asarray(raw, dtype=float)
    except Exception as exc:  # the user's callable: any failure is reported as a declaration error
        raise DeclarationError(
            f"the callable `q` ({q!r}) failed on an array of {np.size(phi)} load phases: "
            f"{type(exc).__name__}: {exc}. It must map a float array phi to an array of the same shape."
        ) from exc
    try:
        qs = np.broadcast_to(qs, np.shape(phi)).copy()
    except ValueError:
        raise DeclarationError(
            f"the callable `q` returned shape {qs.shape} for phases of shape {np.shape(phi)}; "
            "it must be vectorised (same shape as phi, or a scalar)."
        ) from None
    if not np.all(np.isfinite(qs)):
        raise DeclarationError("the callable `q` returned non-finite values.")
    return qs


def _fourier_eval(coef, phi):
    """Evaluate coefficients in the layout [c0, sin1, cos1, sin2, ...] at phases ``phi``."""
    n = (coef.size - 1) // 2
    k = np.arange(1, n + 1)
    arg = np.multiply.outer(phi, k)
    return coef[0] + np.sin(arg) @ coef[1::2] + np.cos(arg) @ coef[2::2]
