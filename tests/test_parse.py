"""Law strings are parsed safely: an AST whitelist, no eval, the same sympy expressions as before."""

import ast
import os
import pathlib

import numpy as np
import pytest
import sympy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hbcore
from hbcore import _parse
from hbcore.elements import _RESERVED, SampleGrid

ROOT = pathlib.Path(__file__).resolve().parents[1]

PARAMS = ["eps", "mu", "k3", "alpha", "r", "q", "gamma", "c2", "m", "Tp", "zeta", "r_mu"]
SYMBOLS = dict(_RESERVED, **{k: sympy.Symbol(k, real=True) for k in PARAMS})

# Every law string written in the docs, examples, tests and the plugin (and a few more forms).
DOCUMENTED_LAWS = [
    "tanh(v/eps)", "0.1*x**3", "sign(v)", "k3*x**3", "x", "1", "0.6 + 0.2*sin(phi)", "eps*x",
    "cos(phi)", "r*sign(v)", "eps*cos(phi)*x + gamma*x**3", "alpha*x**3", "0.3*sign(v)",
    "-2*q*cos(phi)*x", "mu*tanh(v/eps)", "x*v", "x + 0.2*x**3", "1 + 0.2*x**2",
    "0.4 + 0.2*cos(phi) + 0.1*sin(2*phi)", "0.3 + 0.1*cos(phi)", "x**9", "m*x**2*v", "c2*v*Abs(v)",
    "Heaviside(x)*x", "Abs(x)*x", "2*x + 3", "0.05*x*v*cos(phi) + 0.01*omega*x**2",
    "v/sqrt(v**2 + eps**2)", "atan(v/eps)", "exp(0.2*x)", "sin(x)", "v**3", "1 + 0.3*x**2",
    "0.6 + 0.2*sin(phi) + 0.1*cos(phi) + 0.3*sin(2*phi) - 0.4*cos(2*phi)",
    "r_mu*tanh(v/(eps*Tp*omega/sqrt((1 - omega**2)**2 + (2*zeta*omega)**2)))",
    "x/2/3", "x - 1 - 2 - 3", "2**-1*x", "-x**2", "x**-0.5", "1e-3*x", "pi*x", "E**x", "+x",
    "atan2(v, x)", "log(1 + x**2)", "cosh(x) - sinh(x)", "abs(v)*v", "(x)", " x ",
]


@pytest.mark.parametrize("law", DOCUMENTED_LAWS)
def test_documented_laws_parse_to_the_same_expression_as_sympy(law):
    """The old path (sympy.parse_expr, an eval) on these trusted strings is the reference."""
    reference = sympy.parse_expr(law.strip(), local_dict=dict(SYMBOLS))
    got = _parse.parse_law("law", law, SYMBOLS)
    assert sympy.srepr(got) == sympy.srepr(reference)


def test_integer_literals_are_exact_and_decimals_are_doubles():
    e = _parse.parse_law("law", "3*x + 0.1", SYMBOLS)
    coeffs = e.as_coefficients_dict()
    assert coeffs[SYMBOLS["x"]] == 3 and isinstance(coeffs[SYMBOLS["x"]], sympy.Integer)
    const = e - 3 * SYMBOLS["x"]
    assert isinstance(const, sympy.Float) and float(const) == 0.1
    assert _parse.parse_law("law", "x/3", SYMBOLS) == SYMBOLS["x"] * sympy.Rational(1, 3)


def test_long_sums_and_products_are_not_deep():
    # 900 terms: far deeper than MAX_DEPTH if each + were a nesting level.
    law = "+".join(["x"] * 900)
    assert len(law) < _parse.MAX_LENGTH
    assert _parse.parse_law("law", law, SYMBOLS) == 900 * SYMBOLS["x"]
    assert _parse.parse_law("law", "*".join(["x"] * 600), SYMBOLS) == SYMBOLS["x"] ** 600
    assert _parse.parse_law("law", "1" + "/x" * 400, SYMBOLS) == SYMBOLS["x"] ** -400


# --------------------------------------------------------------------------- refused input
REFUSED = [
    # (law, a piece the message must quote, a word of the explanation)
    ("__import__('os').system('touch F') + x", "__import__('os').system('touch F')", "call"),
    ("().__class__", "().__class__", "attribute"),
    ("x.real", "x.real", "attribute"),
    ("x if v else 1", "x if v else 1", "Heaviside"),
    ("x and v", "x and v", "Heaviside"),
    ("x or v", "x or v", "Piecewise"),
    ("not x", "not x", "Heaviside"),
    ("x < 1", "x < 1", "sign"),
    ("x^2", "x^2", "**"),
    ("lambda: 1", "lambda: 1", "lambda"),
    ("[x for x in v]", "[x for x in v]", "comprehension"),
    ("x[0]", "x[0]", "subscript"),
    ("'a'", "'a'", "string"),
    ("f'{x}'", "f'{x}'", "string"),
    ("1j*x", "1j", "real"),
    ("sin(x, v)", "sin(x, v)", "exactly 1"),
    ("sin(x=1)", "sin(x=1)", "positional"),
    ("sin(*x)", "*x", "plain"),
    ("foo(x)", "foo(x)", "not a law function"),
    ("eval('1')", "eval('1')", "not a law function"),
    ("getattr(x, 'a')", "getattr(x, 'a')", "not a law function"),
    ("__builtins__", "__builtins__", "allowed are"),
    ("x // 2", "x // 2", "+ - * / **"),
    ("x % 2", "x % 2", "+ - * / **"),
    ("~x", "~x", "+ - * / **"),
    ("(x := 1)", "x := 1", "assignment"),
    ("(x, v)", "(x, v)", "tuple"),
    ("True*x", "True", "allowed are"),
    ("sin", "sin", "call it"),
    ("10**10**10", "10**10**10", "exponent"),
    ("x**100000", "x**100000", "exponent"),
    ("(10**1000)**1000", "10**1000", "bits"),  # the inner power is already beyond MAX_DIGITS
    ("1e400*x", "1e400", "finite"),
]


@pytest.mark.parametrize("law,piece,why", REFUSED)
def test_refused_constructs_name_argument_piece_and_rule(law, piece, why):
    with pytest.raises(hbcore.DeclarationError) as info:
        hbcore.Nonlinearity.product(u=law)
    msg = str(info.value)
    assert msg.startswith("`u` = "), msg
    assert repr(piece) in msg and why in msg, msg


@pytest.mark.parametrize(
    "law,match",
    [
        ("1/0", "not finite: it contains zoo"),
        ("0/0", "not finite: it contains nan"),
        ("log(0)*x", "not finite"),
        ("x/0", "not finite"),
        ("sqrt(-1)*x", "complex"),
        ("log(-2)", "complex"),
        ("10**400*x", "double precision"),
        ("y*z", r"unknown symbol\(s\) \['y', 'z'\]"),
        ("I*x", r"unknown symbol\(s\) \['I'\]"),
        ("oo", r"unknown symbol\(s\) \['oo'\]"),
        ("", "empty"),
        ("x**", "not a valid expression"),
        ("x;1", "not a valid expression"),
        ("import os", "not a valid expression"),
        ("x\x00", "not a valid expression"),
        ("9" * 2500, "limited to 2000"),
        ("-" * 300 + "x", "nested more than"),
        ("sin(" * 60 + "x" + ")" * 60, "nested more than"),
    ],
)
def test_refused_values(law, match):
    with pytest.raises(hbcore.DeclarationError, match=match):
        hbcore.Nonlinearity(law)


def test_payload_runs_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for kw in ("u", "v", "q"):
        with pytest.raises(hbcore.DeclarationError, match=f"`{kw}`"):
            hbcore.Nonlinearity.product(**{kw: "__import__('os').system('touch F') + x"})
    with pytest.raises(hbcore.DeclarationError, match="`expression`"):
        hbcore.Nonlinearity("__import__('os').system('touch F')")
    assert list(tmp_path.iterdir()) == []


def test_sympy_expressions_are_checked_too():
    xs = sympy.Symbol("x")
    with pytest.raises(hbcore.DeclarationError, match="complex"):
        hbcore.Nonlinearity(sympy.I * xs)
    with pytest.raises(hbcore.DeclarationError, match="not finite"):
        hbcore.Nonlinearity(sympy.zoo * xs)
    with pytest.raises(hbcore.DeclarationError, match="not an arithmetic expression"):
        hbcore.Nonlinearity(xs > 1)
    # a Piecewise passed as sympy keeps working (strings cannot spell one)
    pw = hbcore.Nonlinearity(sympy.Piecewise((xs, xs > 0), (0, True)))
    g = SampleGrid(np.zeros(2), 1.0)
    np.testing.assert_array_equal(pw.evaluate(np.array([-1.0, 2.0]), np.zeros(2), g).force, [0.0, 2.0])


@pytest.mark.parametrize("bad", [{"lambda": 1.0}, {"__x": 1.0}, {"sin": 1.0}, {1: 2.0}, {"a b": 1.0}])
def test_bad_parameter_names(bad):
    with pytest.raises(hbcore.DeclarationError, match="params"):
        hbcore.Nonlinearity("x", params=bad)
    with pytest.raises(hbcore.DeclarationError, match="params"):
        hbcore.Nonlinearity.product(u="x", params=bad)


def test_params_must_be_a_mapping():
    with pytest.raises(hbcore.DeclarationError, match="`params` must be a dict"):
        hbcore.Nonlinearity("x", params="k=1")


def test_a_parameter_named_like_a_constant_shadows_it():
    nl = hbcore.Nonlinearity("E*x", params={"E": 2.0})
    g = SampleGrid(np.zeros(1), 1.0)
    assert nl.evaluate(np.array([3.0]), np.zeros(1), g).force[0] == 6.0


# --------------------------------------------------------------------------- fuzzing
_TOKENS = ["x", "v", "phi", "omega", "eps", "y", "1", "0", "2.5", "1e308", "-", "+", "*", "/", "**",
           "^", "(", ")", ",", ".", "[", "]", "sin", "log", "sqrt", "Abs", "sign", "if", "else", "and",
           "or", "not", "<", "==", "lambda", ":", "'", "__class__", "__import__", "os", "system",
           "'touch F'", "__builtins__", "_", "j", "1j", "{", "}", "=", "@", "%", "~", " "]

_leaf = st.sampled_from(["x", "v", "phi", "omega", "eps", "1", "2", "0", "0.5", "1e-3", "pi", "y"])


def _tree():
    return st.recursive(
        _leaf,
        lambda kids: st.one_of(
            st.tuples(kids, st.sampled_from(["+", "-", "*", "/", "**", "^", "//", " and ", " or ", "<"]), kids)
            .map(lambda t: f"({t[0]}{t[1]}{t[2]})"),
            st.tuples(st.sampled_from(["sin", "cos", "exp", "log", "sqrt", "tanh", "Abs", "foo", "atan2",
                                       "__import__", "getattr"]), kids).map(lambda t: f"{t[0]}({t[1]})"),
            st.tuples(kids, kids, kids).map(lambda t: f"({t[0]} if {t[1]} else {t[2]})"),
            kids.map(lambda k: f"-{k}"),
            kids.map(lambda k: f"({k}).__class__"),
        ),
        max_leaves=12,
    )


def _only_hbcore_errors(law, **kw):
    try:
        out = hbcore.Nonlinearity(law, params={"eps": 0.1}, **kw)
    except hbcore.DeclarationError:
        return None
    assert isinstance(out.expression, sympy.Expr)
    return out


def _declare_in(directory, law):
    """Declare ``law`` with ``directory`` as the working directory; no file may appear there."""
    cwd = os.getcwd()
    os.chdir(directory)
    try:
        _only_hbcore_errors(law)
        assert not (directory / "F").exists()
    finally:
        os.chdir(cwd)


_FUZZ = settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])


@_FUZZ
@given(st.lists(st.sampled_from(_TOKENS), max_size=14).map("".join))
def test_fuzz_token_soup_only_declaration_errors(tmp_path, law):
    _declare_in(tmp_path, law)


@_FUZZ
@given(_tree())
def test_fuzz_expression_trees_only_declaration_errors(law):
    out = _only_hbcore_errors(law, regularize="tanh", eps=1e-2) if "Abs" in law else _only_hbcore_errors(law)
    tree = ast.parse(law, mode="eval")
    forbidden = (ast.BoolOp, ast.IfExp, ast.Compare, ast.Attribute)
    if any(isinstance(n, forbidden) for n in ast.walk(tree)) or "^" in law or "//" in law or "y" in law:
        assert out is None, f"{law!r} must be refused"


def _valid_tree():
    leaf = st.sampled_from(["x", "v", "phi", "omega", "eps", "1", "2", "3", "0.5", "1e-3", "pi"])
    return st.recursive(
        leaf,
        lambda kids: st.one_of(
            st.tuples(kids, st.sampled_from(["+", "-", "*", "/"]), kids).map(lambda t: f"({t[0]}{t[1]}{t[2]})"),
            st.tuples(kids, st.sampled_from(["2", "3", "-1", "0.5"])).map(lambda t: f"{t[0]}**{t[1]}"),
            st.tuples(st.sampled_from(["sin", "cos", "exp", "tanh", "atan", "sinh"]), kids)
            .map(lambda t: f"{t[0]}({t[1]})"),
            kids.map(lambda k: f"-{k}"),
        ),
        max_leaves=10,
    )


@_FUZZ
@given(_valid_tree())
def test_fuzz_valid_laws_match_sympy_exactly(law):
    reference = sympy.parse_expr(law, local_dict=dict(SYMBOLS))  # trusted: built by the strategy
    try:
        got = _parse.parse_law("law", law, SYMBOLS)
    except hbcore.DeclarationError:
        # only for a law that really is not a finite real double expression (a division by an
        # exact zero, exp(1e-3**-1) = 2e434, ...): the same check refuses sympy's own parse
        with pytest.raises(hbcore.DeclarationError):
            _parse.check_law("law", reference)
        return
    assert sympy.srepr(got) == sympy.srepr(reference)


@_FUZZ
@given(st.text(max_size=40))
def test_fuzz_arbitrary_text(tmp_path, law):
    _declare_in(tmp_path, law)


# --------------------------------------------------------------------------- architecture
_EVALUATORS = {"eval", "exec", "compile", "sympify", "parse_expr", "S", "__import__"}


def _library_files():
    yield from sorted((ROOT / "hbcore").glob("*.py"))
    for path in sorted((ROOT / "plugins").rglob("*.py")):
        if "tests" not in path.parts:
            yield path
    yield from sorted((ROOT / "examples").rglob("*.py"))


def _evaluator_uses(source):
    """(line, name) of every call of an evaluator and every ``from ... import`` of one."""
    out = []
    for node in ast.walk(ast.parse(source)):
        name = None
        if isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
        elif isinstance(node, ast.ImportFrom):
            name = next(iter(sorted({a.name for a in node.names} & _EVALUATORS)), None)
        if name in _EVALUATORS:
            out.append((node.lineno, name))
    return sorted(out)


def test_no_string_reaches_an_evaluator():
    """No library, plugin or example code calls eval/exec/compile/sympify/parse_expr/S(...).

    (sympy's lambdify execs code it generated from an expression tree; that tree is built by
    hbcore/_parse.py from a whitelist, so no user text reaches it.)
    """
    offenders = [f"{path.relative_to(ROOT)}:{line} {name}"
                 for path in _library_files() for line, name in _evaluator_uses(path.read_text())]
    assert not offenders, f"user strings must go through hbcore._parse.parse_law: {offenders}"


def test_the_evaluator_scan_finds_planted_uses():
    src = "import sympy\nsympy.sympify(s)\nfrom sympy import parse_expr\neval(t)\nsympy.S('x')\nx.evaluate(1)\n"
    assert _evaluator_uses(src) == [(2, "sympify"), (3, "parse_expr"), (4, "eval"), (5, "S")]
