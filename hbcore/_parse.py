"""Layer: foundation.  Safe parsing of law strings: Python's parser, a whitelist walk, sympy built by constructors.

A law string (``"0.1*x**3"``, ``"tanh(v/eps)"``) is parsed with :func:`ast.parse` in ``eval``
mode, which only builds a syntax tree and runs nothing.  The tree is then walked, and every node
must be one of a short list: numbers, declared names, ``+ - * / **``, and calls of the functions in
:data:`FUNCTIONS`.  The sympy expression is built directly from those nodes (``sympy.Integer``,
``sympy.Float``, the declared ``sympy.Symbol`` objects, sympy's arithmetic and function classes),
so no user text ever reaches ``eval``, ``exec``, ``sympify`` or ``parse_expr``.  Anything else
(attributes, indexing, lambdas, comprehensions, conditionals, ``and``/``or``/``not``,
comparisons, keyword arguments, strings, ...) is refused with a :class:`~hbcore.DeclarationError`
that names the argument, quotes the offending piece and says what is allowed.

The grammar and the function list are documented in ``docs/api.md`` ("Law strings").
"""

import ast
import math
import warnings

import sympy

from .errors import DeclarationError

__all__ = ["X", "V", "PHI", "OMEGA", "FUNCTIONS", "CONSTANTS", "MAX_LENGTH", "MAX_DEPTH", "MAX_EXPONENT", "MAX_DIGITS", "MAX_WORK", "MAX_TERMS", "law_size", "law_work", "parse_law", "check_law"]

#: Functions a law string may call: name -> (sympy function, number of arguments).
FUNCTIONS = {
    "sin": (sympy.sin, 1),
    "cos": (sympy.cos, 1),
    "tan": (sympy.tan, 1),
    "asin": (sympy.asin, 1),
    "acos": (sympy.acos, 1),
    "atan": (sympy.atan, 1),
    "atan2": (sympy.atan2, 2),
    "sinh": (sympy.sinh, 1),
    "cosh": (sympy.cosh, 1),
    "tanh": (sympy.tanh, 1),
    "asinh": (sympy.asinh, 1),
    "acosh": (sympy.acosh, 1),
    "atanh": (sympy.atanh, 1),
    "exp": (sympy.exp, 1),
    "log": (sympy.log, 1),
    "sqrt": (sympy.sqrt, 1),
    "Abs": (sympy.Abs, 1),
    "abs": (sympy.Abs, 1),
    "sign": (sympy.sign, 1),
    "Heaviside": (sympy.Heaviside, 1),
}

#: Named constants (a declared symbol or parameter of the same name takes precedence).
#: Symbols of the declaration language: displacement, velocity, load phase, frequency.  They live
#: here, below both the elements and their switching laws, so that neither imports the other.
X, V, PHI, OMEGA = sympy.symbols("x v phi omega", real=True)

CONSTANTS = {"pi": sympy.pi, "E": sympy.E}

#: Longest law string accepted, in characters.
MAX_LENGTH = 2000
#: Deepest nesting accepted (parentheses, calls, powers, unary signs; a chain ``a + b + c ...``
#: or ``a*b*c ...`` counts once).
MAX_DEPTH = 40
#: Largest magnitude of a numeric exponent (``x**1000`` is the limit; larger ones are not laws
#: but denial-of-service payloads: sympy would expand them exactly).
MAX_EXPONENT = 1000
#: Most decimal digits of an exact integer (a literal, or the numerator or denominator of an
#: exact intermediate such as ``10**999*10**999``): far beyond double precision (309 digits),
#: well below Python's 4300-digit conversion limit.
MAX_DIGITS = 400
_MAX_INT_BITS = int(MAX_DIGITS * 3.3219280948873626) + 1
#: Largest declaration work accepted (:func:`law_work`: nodes of the expression tree plus, for
#: every product, the square of its factors that depend on ``x``, ``v`` or ``omega``, which the
#: product rule multiplies).  sympy differentiates and compiles at a few thousand units per
#: second (``python benchmarks/bench_declaration.py`` prints the slowest law at this limit);
#: the laws of the tests, examples and plugins stay below 100.
MAX_WORK = 400
#: Most terms any part of a law may have once expanded (:func:`law_size`): ``(x + v + 1)**40``
#: (861 terms) passes, ``(x + v + 1)**1000`` (501501) is refused.  sympy expands parts of a law
#: internally (polynomial detection, some assumption queries), which took minutes beyond this.
MAX_TERMS = 1000

_HINT_CONDITIONAL = (
    "conditionals and logic are not part of the law grammar: write switches with "
    "Heaviside(z) (a step) or sign(z), which `regularize=` smooths, or pass a sympy "
    "Piecewise expression directly"
)


def _allowed(symbols):
    names = sorted(symbols)
    consts = sorted(set(CONSTANTS) - set(symbols))
    return (
        f"allowed are numbers, the names {names}"
        + (f", the constants {consts}" if consts else "")
        + ", + - * / ** and parentheses, and calls of "
        + ", ".join(sorted(FUNCTIONS, key=str.lower))
    )


class _Builder:
    """One parse: the source text, the symbol table, and the unknown names met so far."""

    def __init__(self, name, text, symbols):
        self.name = name
        self.text = text
        self.symbols = symbols
        self.unknown = []
        self.measured = {}  # node -> measures (law_size), shared by the checks of this parse

    def fail(self, node, what, hint=None):
        piece = ast.get_source_segment(self.text, node) if hasattr(node, "lineno") else None
        piece = piece if piece else type(node).__name__
        msg = f"`{self.name}` = {self.text!r}: {what} {piece!r} is not allowed"
        msg += f"; {hint}." if hint else f"; {_allowed(self.symbols)}."
        raise DeclarationError(msg)

    # ------------------------------------------------------------------ nodes
    def build(self, node, depth):
        if depth > MAX_DEPTH:
            raise DeclarationError(
                f"`{self.name}` = {self.text!r} is nested more than {MAX_DEPTH} levels deep; "
                "simplify the law or pass a sympy expression."
            )
        if isinstance(node, ast.Constant):
            return self.constant(node)
        if isinstance(node, ast.Name):
            return self.name_(node)
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.UAdd):
                return self.build(node.operand, depth + 1)
            if isinstance(node.op, ast.USub):
                return -self.build(node.operand, depth + 1)
            if isinstance(node.op, ast.Not):
                self.fail(node, "the boolean operator", _HINT_CONDITIONAL)
            self.fail(node, "the operator", "allowed operators are + - * / ** (unary + and -)")
        if isinstance(node, ast.BinOp):
            return self.sized(self.binop(node, depth))
        if isinstance(node, ast.Call):
            return self.sized(self.call(node, depth))
        if isinstance(node, ast.BoolOp):
            self.fail(node, "the boolean expression", _HINT_CONDITIONAL)
        if isinstance(node, ast.IfExp):
            self.fail(node, "the conditional expression", _HINT_CONDITIONAL)
        if isinstance(node, ast.Compare):
            self.fail(node, "the comparison", _HINT_CONDITIONAL)
        if isinstance(node, ast.Attribute):
            self.fail(node, "the attribute access", None)
        if isinstance(node, ast.Subscript):
            self.fail(node, "the subscript", None)
        if isinstance(node, (ast.JoinedStr, ast.FormattedValue)):
            self.fail(node, "the string", None)
        kinds = {
            ast.Lambda: "the lambda", ast.ListComp: "the comprehension", ast.SetComp: "the comprehension",
            ast.DictComp: "the comprehension", ast.GeneratorExp: "the generator expression",
            ast.Tuple: "the tuple", ast.List: "the list", ast.Dict: "the dict", ast.Set: "the set",
            ast.Starred: "the starred expression", ast.NamedExpr: "the assignment expression",
            ast.Await: "await", ast.Yield: "yield", ast.YieldFrom: "yield", ast.Slice: "the slice",
        }
        self.fail(node, kinds.get(type(node), f"the construct ({type(node).__name__})"), None)

    def constant(self, node):
        value = node.value
        if isinstance(value, bool) or value is None or value is Ellipsis:
            self.fail(node, "the constant", None)
        if isinstance(value, int):
            if value.bit_length() > _MAX_INT_BITS:
                self.fail(node, "the integer", f"integers are limited to {MAX_DIGITS} digits")
            return sympy.Integer(value)
        if isinstance(value, float):
            if not math.isfinite(value):
                self.fail(node, "the number (not finite in double precision)",
                          "numbers must be finite doubles (|value| < 1.8e308)")
            return sympy.Float(value)
        if isinstance(value, complex):
            self.fail(node, "the complex number", "laws are real: use real numbers only")
        self.fail(node, "the string" if isinstance(value, (str, bytes)) else "the constant", None)

    def name_(self, node):
        ident = node.id
        if ident in self.symbols:
            return self.symbols[ident]
        if ident in CONSTANTS:
            return CONSTANTS[ident]
        if ident in FUNCTIONS:
            self.fail(node, "the function name without a call", f"call it, e.g. {ident}(x)")
        if ident.startswith("__"):
            self.fail(node, "the name", None)
        if ident not in self.unknown:
            self.unknown.append(ident)
        # Placeholder so the walk can go on and report every unknown name at once.
        return sympy.Dummy(ident)

    def binop(self, node, depth):
        op = node.op
        if isinstance(op, (ast.Add, ast.Sub)) or isinstance(op, (ast.Mult, ast.Div)):
            # Walk a left-leaning chain a + b - c + ... iteratively: long sums are not deep.
            group = (ast.Add, ast.Sub) if isinstance(op, (ast.Add, ast.Sub)) else (ast.Mult, ast.Div)
            chain = []
            left = node
            while isinstance(left, ast.BinOp) and isinstance(left.op, group):
                chain.append((left.op, left.right))
                left = left.left
            # One Add (Mul) of all the terms (factors): building it a term at a time re-sorts a
            # growing sum each time (quadratic: seconds for a 2000-character sum); sympy's
            # flattening makes the one call give the same canonical expression.
            parts = [self.build(left, depth + 1)]
            for op_i, right in reversed(chain):
                rhs = self.build(right, depth + 1)
                if isinstance(op_i, ast.Sub):
                    rhs = -rhs
                elif isinstance(op_i, ast.Div):
                    rhs = 1 / rhs
                parts.append(rhs)
                if group[0] is ast.Mult:
                    self.check_digits(node, sympy.Mul(*(p for p in parts if p.is_Number)))
            out = (sympy.Add if group[0] is ast.Add else sympy.Mul)(*parts)
            return self.check_digits(node, out)
        if isinstance(op, ast.Pow):
            base = self.build(node.left, depth + 1)
            exponent = self.build(node.right, depth + 1)
            self.check_power(node, base, exponent)
            return self.check_digits(node, base**exponent)
        if isinstance(op, ast.BitXor):
            self.fail(node, "the operator ^ in", "write powers with ** (x**2); ^ is not a power here")
        symbol = {ast.FloorDiv: "//", ast.Mod: "%", ast.MatMult: "@", ast.LShift: "<<", ast.RShift: ">>",
                  ast.BitOr: "|", ast.BitAnd: "&"}.get(type(op), type(op).__name__)
        self.fail(node, f"the operator {symbol} in", "allowed operators are + - * / **")

    def check_power(self, node, base, exponent):
        if exponent.is_Number and abs(exponent) > MAX_EXPONENT:
            self.fail(node, "the power", f"numeric exponents must not exceed {MAX_EXPONENT} in magnitude")
        if base.is_Rational and exponent.is_Rational and abs(base) not in (0, 1):
            bits = float(abs(exponent)) * math.log2(max(abs(base.p), abs(base.q)))
            if bits > _MAX_INT_BITS:  # refused before sympy computes it
                self.fail(node, "the power", f"its exact value would have about {int(bits)} bits, more than "
                                             f"{MAX_DIGITS} digits")

    def sized(self, value):
        """Check each built node's size at once, so that sympy never evaluates a function of a huge part."""
        _check_size(self.name, value, self.text, self.measured)
        return value

    def check_digits(self, node, value):
        """Refuse an exact number (or a product's coefficient) with more than :data:`MAX_DIGITS` digits."""
        number = value if value.is_Rational else (value.as_coeff_Mul()[0] if value.is_Mul else None)
        if number is not None and number.is_Rational and max(abs(number.p), number.q).bit_length() > _MAX_INT_BITS:
            self.fail(node, "the number", f"exact numbers are limited to {MAX_DIGITS} digits (about "
                                          f"{_digits(number)}); laws need numbers that fit in double precision")
        return value

    def call(self, node, depth):
        func = node.func
        names = ", ".join(sorted(FUNCTIONS, key=str.lower))
        if not isinstance(func, ast.Name):
            self.fail(node, "the call", f"only the law functions are callable, by name: {names}")
        if func.id not in FUNCTIONS:
            self.fail(node, "the call", f"{func.id!r} is not a law function; the law functions are {names}")
        fn, arity = FUNCTIONS[func.id]
        if node.keywords:
            self.fail(node, "the call with keyword arguments", f"{func.id} takes {arity} positional argument(s)")
        for arg in node.args:
            if isinstance(arg, ast.Starred):
                self.fail(arg, "the starred argument", f"{func.id} takes {arity} plain argument(s)")
        if len(node.args) != arity:
            self.fail(node, "the call", f"{func.id} takes exactly {arity} argument(s), got {len(node.args)}")
        return fn(*(self.build(a, depth + 1) for a in node.args))


def parse_law(name, text, symbols):
    """Parse the law string ``text`` into a sympy expression without evaluating any code.

    Parameters
    ----------
    name : str
        The argument the string was given as (``'expression'``, ``'u'``, ``'v'``, ``'q'``, ...),
        quoted in error messages.
    text : str
        The law, in the grammar of ``docs/api.md`` ("Law strings").
    symbols : dict of str -> sympy.Symbol
        The names the law may use (reserved symbols and declared parameters).

    Returns
    -------
    sympy.Expr

    Raises
    ------
    DeclarationError
        For a syntax error, a construct outside the grammar, an unknown name, a string longer
        than :data:`MAX_LENGTH` or nested deeper than :data:`MAX_DEPTH`, or a law whose value is
        not a finite real expression (``1/0``, ``sqrt(-1)``, ...).
    """
    if not isinstance(text, str):
        raise DeclarationError(f"`{name}` must be a string here, got {type(text).__name__}.")
    if len(text) > MAX_LENGTH:
        raise DeclarationError(
            f"`{name}` is {len(text)} characters long; law strings are limited to {MAX_LENGTH} "
            "(pass a sympy expression for longer laws)."
        )
    if not text.strip():
        raise DeclarationError(f"`{name}` = {text!r} is empty; give an expression such as '1' or 'x**3'.")
    try:
        # Leading/trailing whitespace and line breaks are harmless; ast does the rest.
        with warnings.catch_warnings():  # "invalid decimal literal" etc.: the error below says it
            warnings.simplefilter("ignore", SyntaxWarning)
            tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        where = f" (column {exc.offset})" if exc.offset else ""
        raise DeclarationError(f"`{name}` = {text!r} is not a valid expression: {exc.msg}{where}.") from None
    except (ValueError, RecursionError, MemoryError) as exc:  # null bytes, pathological nesting
        raise DeclarationError(
            f"`{name}` = {text!r} is not a valid expression ({type(exc).__name__}); "
            f"law strings are plain arithmetic of at most {MAX_DEPTH} nested levels."
        ) from None
    builder = _Builder(name, text.strip(), symbols)
    out = builder.build(tree.body, 0)
    if builder.unknown:
        raise DeclarationError(
            f"`{name}` = {text!r} uses unknown symbol(s) {builder.unknown}; allowed are {sorted(symbols)} "
            "(declare parameters in `params`)."
        )
    return check_law(name, out, text)


def _digits(number):
    """``'about N digits'`` text for an exact rational, without converting it to a string."""
    return f"{int(max(abs(number.p), number.q).bit_length() * 0.30103) + 1} digits"


# The sympy classes a law may contain: those the string grammar builds, plus Piecewise and the
# relations and logic of its conditions (a sympy law may spell a switch that way).
_FUNCTION_CLASSES = tuple({fn for fn, _ in FUNCTIONS.values() if isinstance(fn, type)})
_STRUCTURE = (sympy.Symbol, sympy.Number, sympy.Add, sympy.Mul, sympy.Pow, sympy.Piecewise,
              sympy.core.numbers.Pi, sympy.core.numbers.Exp1, sympy.core.numbers.ImaginaryUnit,
              sympy.core.numbers.NegativeInfinity, sympy.core.numbers.Infinity,
              sympy.core.numbers.ComplexInfinity, sympy.core.numbers.NaN,
              sympy.functions.elementary.piecewise.ExprCondPair, sympy.core.relational.Relational,
              sympy.logic.boolalg.BooleanFunction, sympy.logic.boolalg.BooleanAtom)


def _foreign(expr):
    """The first node of ``expr`` outside the law language (an undefined function, ``Integral``, ...), or ``None``."""
    stack, seen = [expr], set()
    while stack:
        node = stack.pop()
        if not isinstance(node, sympy.Basic):
            return node
        if not isinstance(node, _STRUCTURE + _FUNCTION_CLASSES):
            return node
        seen.add(node)  # shared subexpressions are walked once (a DAG can stand for a huge tree)
        stack.extend(a for a in node.args if a not in seen)
    return None


def _describe(node):
    """How a refused node is named in a message: its class, and an undefined function's name."""
    if isinstance(node, sympy.core.function.AppliedUndef):
        return f"the undefined function {str(type(node).__name__)[:80]!r}"
    kind = type(node).__name__
    return f"{'an' if kind[:1] in 'AEIOU' else 'a'} {kind}"


def _multinomial(k, n, cap):
    """``C(n + k - 1, k - 1)``, the terms of ``(a_1 + ... + a_k)**n`` expanded, saturating above ``cap``."""
    total = 1
    for i in range(1, k):
        total = total * (n + i) // i
        if total > cap:
            return cap + 1
    return total


def law_size(expr, memo):
    """``(work, terms)`` of ``expr``: declaration work (:func:`law_work`) and the largest expansion.

    ``terms`` is the most terms any subexpression would have once expanded (a sum counts its
    terms, a product multiplies them, an integer power of a sum of ``k`` terms gives the
    multinomial count): sympy expands subexpressions internally (``as_poly``, ``Mod``/``gcd``
    in its assumption queries), so no part may be too large to expand.  ``memo`` maps nodes to
    their measures (shared across the calls of one parse); one walk of the DAG, saturating counts.
    """
    known = _SIZES.get(expr)
    if known is not None:  # the same law declared again (a sweep of systems, a map's rows)
        return known
    gens = (X, V, OMEGA)
    cap = 10 * MAX_TERMS
    stack = [(expr, False)]
    while stack:
        node, ready = stack.pop()
        if node in memo:
            continue
        if not ready:
            stack.append((node, True))
            stack.extend((a, False) for a in node.args if a not in memo)
            continue
        args = node.args
        sub = [memo[a] for a in args]
        dep = node in gens if not args else any(m[3] for m in sub)
        work = 1 + sum(m[0] for m in sub)
        if node.is_Add:
            terms = min(sum(m[1] for m in sub), cap + 1)
        elif node.is_Mul:
            work += sum(1 for m in sub if m[3]) ** 2
            terms = 1
            for m in sub:
                terms = min(terms * m[1], cap + 1)
        elif node.is_Pow and args[1].is_Integer and args[1] > 1:
            terms = _multinomial(sub[0][1], int(args[1]), cap)
        else:
            terms = 1
        memo[node] = (work, terms, max([terms] + [m[2] for m in sub]), dep)
    work, _, largest, _ = memo[expr]
    if len(_SIZES) >= _SIZES_MAX:
        _SIZES.clear()
    _SIZES[expr] = (work, largest)
    return work, largest


#: ``law_size`` of the expressions measured so far (sympy expressions hash by structure), so a
#: law declared again costs a lookup, not a walk: building a System is part of every solve's
#: cost when a study rebuilds it per point.  Bounded; cleared when full.
_SIZES = {}
_SIZES_MAX = 4096


def law_work(expr):
    """The declaration work of ``expr`` in the units of :data:`MAX_WORK` (one walk of its DAG).

    The nodes of the expression *tree* (a subexpression shared ``n`` times counts ``n`` times:
    sympy's derivatives and printer see the tree) plus ``m**2`` for every product of ``m``
    factors that depend on ``x``, ``v`` or ``omega`` (the product rule gives ``m`` products of
    ``m`` factors).  Never expands anything.
    """
    return law_size(expr, {})[0]


def _check_size(name, expr, shown, memo):
    """Refuse ``expr`` beyond :data:`MAX_WORK` or :data:`MAX_TERMS` (before sympy works on it)."""
    work, terms = law_size(expr, memo)
    if terms > MAX_TERMS:
        raise DeclarationError(
            f"`{name}` = {_quote(shown)[:120]} is too large to declare: a part of it has "
            f"{'more than ' + str(10 * MAX_TERMS) if terms > 10 * MAX_TERMS else 'about ' + str(terms)} terms once expanded "
            f"(a power of a sum: (a + b + c)**n has (n+1)(n+2)/2), at most {MAX_TERMS}; sympy would take minutes "
            "and gigabytes on it. Lower the exponent or write the law in fewer terms."
        )
    if work > MAX_WORK:
        raise DeclarationError(
            f"`{name}` = {_quote(shown)[:120]} is too large to declare: about {work} units of work "
            f"(expression nodes, plus the squared factor counts of its products), at most {MAX_WORK}; "
            "sympy would take seconds to minutes to differentiate and compile it. Simplify or factor the "
            "law, split it into several Nonlinearity elements, or write an Element subclass."
        )


def _quote(shown):
    """``repr`` of what a message quotes, safe for sympy objects holding huge integers."""
    if isinstance(shown, str):
        return repr(shown)
    try:
        return repr(str(shown)[:200])
    except ValueError:  # an integer beyond Python's str() digit limit
        return "(a sympy expression)"


def check_law(name, expr, shown=None):
    """Refuse expressions that are not finite real laws (``zoo``, ``nan``, ``oo``, ``I``, huge numbers).

    Applies to parsed strings and to sympy expressions passed directly: these may contain only
    what a law string can spell (numbers, symbols, ``+ * **``, the functions of
    :data:`FUNCTIONS`, ``pi``, ``E``) and ``Piecewise`` with relational conditions.  An
    undefined function (whose name would be printed as code), an ``Integral``, a
    ``Derivative`` or any other sympy object is refused before anything is compiled.
    ``shown`` is what the message quotes (default: the expression).
    """
    shown = expr if shown is None else shown
    if isinstance(expr, sympy.Basic):
        node = _foreign(expr)
        if node is not None:
            raise DeclarationError(
                f"`{name}` contains {_describe(node)}, which is not part of the law language; laws may use "
                f"numbers, symbols, + - * / **, pi, E, Piecewise and the functions "
                f"{', '.join(sorted(FUNCTIONS, key=str.lower))} (write an Element subclass for anything else)."
            )
    if isinstance(expr, sympy.Basic):
        _check_size(name, expr, shown, {})
    if not isinstance(expr, sympy.Expr):
        raise DeclarationError(
            f"`{name}` = {_quote(shown)} is a {type(expr).__name__}, not an arithmetic expression "
            "(relations and logic are not laws; use Heaviside/sign or Piecewise)."
        )
    bad = [a for a in (sympy.zoo, sympy.nan, sympy.oo, -sympy.oo) if expr.has(a)]
    if bad:
        raise DeclarationError(
            f"`{name}` = {_quote(shown)} is not finite: it contains {', '.join(map(str, bad))} "
            "(a division by zero, log(0), ...); laws must be finite expressions."
        )
    if expr.has(sympy.I):
        raise DeclarationError(
            f"`{name}` = {_quote(shown)} is complex (it contains the imaginary unit after simplification, "
            f"e.g. sqrt of a negative number): {expr}; laws must be real."
        )
    for number in expr.atoms(sympy.Number):
        try:
            ok = math.isfinite(float(number))
        except (OverflowError, TypeError, ValueError):
            ok = False
        if not ok:
            text = _digits(number) if number.is_Rational else str(number)[:40]
            raise DeclarationError(
                f"`{name}` = {_quote(shown)} contains the number {'of ' + text if number.is_Rational else text}, which "
                "does not fit in double precision; use numbers of magnitude below 1.8e308."
            )
    return expr
