"""Property-based fuzzing of the declaration and solve boundaries: only hbcore's errors escape.

Each property feeds random (mostly bad) values to a public entry point and asserts that the call
either succeeds with a result that satisfies a checkable invariant, or raises a subclass of
``hbcore.HBError`` whose message quotes the argument in backticks.  Any other exception (a numpy
broadcast error, an OverflowError, a KeyError from sympy's printer, ...) fails the property.
"""

import math
from fractions import Fraction

import numpy as np
import pytest
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st

import hbcore

FUZZ = settings(max_examples=150, deadline=None, derandomize=True)  # the same examples on every run (CI); set derandomize=False to explore

_not_a_number = st.one_of(
    st.none(), st.booleans(), st.text(max_size=8), st.binary(max_size=4), st.complex_numbers(allow_nan=True),
    st.lists(st.floats(-10, 10), max_size=3), st.just(object()),
)
_weird = st.one_of(_not_a_number, st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6))
# Sizes stay small: a huge valid basis is the memory guard's business (issue 9 item 5), and
# allocating it here would only exhaust the machine.
_weird_size = st.one_of(_not_a_number, st.floats(-3, 9), st.sampled_from([float("nan"), float("inf"), -1e300]))
_order = st.one_of(
    st.integers(-3, 12), st.floats(allow_nan=True, allow_infinity=True), st.fractions(max_denominator=12),
    st.sampled_from(["3/2", "1/0", "abc", " 1/3 ", "1e400", "2", "-1", "0.25", "nan", "inf", "1/3/4"]),
    st.sampled_from([sympy.Rational(3, 2), sympy.Integer(2), sympy.Float(0.5), np.int64(2), np.float64(0.3)]),
    st.booleans(), st.none(), st.tuples(st.integers(-2, 2), st.integers(-2, 2)),
)
_amp = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.lists(st.floats(-1e3, 1e3), max_size=4),
    st.lists(st.floats(allow_nan=True), min_size=2, max_size=2), st.text(max_size=3), st.none(),
    st.just(np.ones((2, 2))), st.just([1 + 1j, 0.0]),
)


def _hb_error_names_an_argument(exc):
    assert isinstance(exc, hbcore.HBError), f"{type(exc).__name__} escaped: {exc}"
    assert "`" in str(exc), f"the message does not name the argument: {exc}"


def _accepted(call):
    """``call()``'s result, or ``None`` when it raised an hbcore error naming an argument."""
    try:
        return call()
    except Exception as exc:  # noqa: BLE001 - the property is about which class escapes
        _hb_error_names_an_argument(exc)
        return None


def _exact(order):
    """The exact rational an order denotes (None where it denotes none)."""
    if isinstance(order, (bool, np.bool_)) or order is None:
        return None
    if isinstance(order, str):
        try:
            return Fraction(order.strip())
        except (ValueError, ZeroDivisionError):
            return None
    if isinstance(order, (sympy.Rational, sympy.Integer)):
        return Fraction(int(order.p), int(order.q))
    try:
        return Fraction(float(order)) if isinstance(order, (float, np.floating, sympy.Float)) else Fraction(order)
    except (TypeError, ValueError, OverflowError):
        return None


def _valid_amp(n):
    return st.floats(-1e3, 1e3) if n == 1 else st.lists(st.floats(-1e3, 1e3), min_size=n, max_size=n)


@FUZZ
@given(n=st.sampled_from([1, 2]), kind=st.sampled_from(["sin", "cos"]),
       terms=st.dictionaries(_order, _amp, max_size=3), const=st.one_of(st.none(), _amp))
def test_fuzz_forcing_dicts(n, kind, terms, const):
    _check_forcing(n, kind, terms, const)


@FUZZ
@given(data=st.data(), n=st.sampled_from([1, 2]), kind=st.sampled_from(["sin", "cos"]))
def test_fuzz_forcing_orders_with_valid_amplitudes(data, n, kind):
    """Mostly accepted declarations: every accepted order is exactly the value given."""
    terms = data.draw(st.dictionaries(_order, _valid_amp(n), max_size=3))
    _check_forcing(n, kind, terms, data.draw(st.one_of(st.none(), _valid_amp(n))))


def _check_forcing(n, kind, terms, const):
    forcing = {kind: terms} if const is None else {kind: terms, "const": const}
    s = _accepted(lambda: hbcore.System(np.eye(n), 0.1 * np.eye(n), np.eye(n), forcing=forcing))
    if s is None:
        return
    for order, amp in terms.items():
        key = order if isinstance(order, tuple) else _exact(order)
        assert key in s.forcing[kind], (order, list(s.forcing[kind]))
        if not isinstance(order, tuple):
            # kept exact, never rounded: a float must have been an exact binary fraction
            assert key > 0 and key.denominator <= (1024 if isinstance(order, (float, np.floating, sympy.Float)) else 10**12)
        assert s.forcing[kind][key].shape == (n,)
        if n == 2:
            assert np.ndim(amp) == 1 and len(amp) == 2  # a scalar on two DOFs is never spread
    assert s.forcing["const"].shape == (n,)


_omega = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10**6), _weird)


@FUZZ
@given(omega=_omega)
def test_fuzz_solve_frequency(omega):
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}})
    sol = _accepted(lambda: hbcore.solve(s, omega, hbcore.FourierBasis(2)))
    if sol is None:
        return
    w = float(omega)
    assert 0 < w <= 1e100
    # linear oscillator: |a_1| = 1/|1 − Ω² + 0.1iΩ| (to round-off; the residual is scaled)
    assert sol.amplitudes[1] == pytest.approx(1 / abs(1 - w**2 + 0.1j * w), rel=1e-9)


@FUZZ
@given(omegas=st.one_of(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
                        st.lists(st.floats(1e-3, 1e3), min_size=1, max_size=3), _weird))
def test_fuzz_frequency_lists(omegas):
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}})
    fr = _accepted(lambda: hbcore.frequency_response(s, omegas, hbcore.FourierBasis(1)))
    if fr is None:
        return
    w = np.asarray(omegas, dtype=float)
    np.testing.assert_allclose(fr.amplitudes[:, 1], 1 / np.abs(1 - w**2 + 0.1j * w), rtol=1e-9)


@FUZZ
@given(nh=st.one_of(st.integers(-3, 8), _weird_size), nu=st.one_of(st.integers(-1, 4), _weird_size),
       ns=st.one_of(st.none(), st.integers(-1, 40), _weird_size))
def test_fuzz_basis_arguments(nh, nu, ns):
    b = _accepted(lambda: hbcore.FourierBasis(nh, subharmonic=nu, n_samples=ns))
    if b is None:
        return
    assert b.n_harmonics == int(nh) >= 1 and b.subharmonic == int(nu) >= 1
    assert b.n_samples >= 2 * b.n_harmonics * b.subharmonic + 1


@FUZZ
@given(kappa=st.one_of(st.integers(-2, 4), _weird), eps=st.one_of(st.floats(allow_nan=True), _weird),
       k=st.one_of(st.floats(allow_nan=True, allow_infinity=True), _weird),
       regularize=st.one_of(st.sampled_from(["tanh", "sqrt", None]), _weird))
def test_fuzz_nonlinearity_options(kappa, eps, k, regularize):
    nl = _accepted(lambda: hbcore.Nonlinearity("k*sign(v)", params={"k": k}, kappa=kappa, regularize=regularize, eps=eps))
    if nl is None:
        return
    assert nl.kappa == int(kappa) and regularize in ("tanh", "sqrt")
    e, kk = float(eps), float(k)
    assert e > 0 and math.isfinite(kk)
    v = np.array([0.3 * e])
    f = nl.evaluate(np.zeros(1), v, hbcore.SampleGrid(np.zeros(1), 1.0)).force[0]
    expected = kk * (np.tanh(0.3) if regularize == "tanh" else 0.3 / np.sqrt(0.09 + 1.0))
    assert f == pytest.approx(expected, rel=1e-12, abs=1e-300)


@FUZZ
@given(rtol=st.one_of(st.floats(allow_nan=True, allow_infinity=True), _weird),
       subharmonic=st.one_of(st.integers(-1, 3), _weird_size), method=st.one_of(st.sampled_from(["RK45", "x"]), _weird))
def test_fuzz_simulate_options_fail_fast(rtol, subharmonic, method):
    """Bad options are refused before any integration (only valid ones reach solve_ivp)."""
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}})
    def real(z):
        return isinstance(z, (int, float)) and not isinstance(z, bool) and math.isfinite(z)

    good = (real(rtol) and rtol > 0 and method == "RK45"
            and real(subharmonic) and subharmonic >= 1 and float(subharmonic).is_integer())
    if good:
        return  # valid: integrating here would only measure the integrator
    with pytest.raises(hbcore.HBError) as info:
        hbcore.simulate(s, 1.0, rtol=rtol, subharmonic=subharmonic, method=method, max_periods=1)
    _hb_error_names_an_argument(info.value)


# Law strings of the grammar with hostile parts (high powers of sums, nested powers, long
# products, huge integers): each declares or is refused with a DeclarationError, never hangs
# (issue 24: the audit's (x+v+1)**1000 took > 180 s) and never lets another exception out.
_atom = st.sampled_from(["x", "v", "phi", "omega", "k", "2", "0.5", "10**300", "999999999"])
_law = st.recursive(
    _atom,
    lambda inner: st.one_of(
        st.tuples(inner, st.sampled_from(["+", "-", "*", "/"]), inner).map(lambda t: f"({t[0]}{t[1]}{t[2]})"),
        st.tuples(inner, st.sampled_from([2, 3, 40, 300, 1000, -1])).map(lambda t: f"({t[0]})**{t[1]}"),
        st.tuples(st.sampled_from(["sin", "tanh", "exp", "sqrt", "atan"]), inner).map(lambda t: f"{t[0]}({t[1]})"),
    ),
    max_leaves=12,
)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(law=_law)
def test_fuzz_hostile_law_strings(law):
    nl = _accepted(lambda: hbcore.Nonlinearity(law, params={"k": 1.3}))
    if nl is None:
        return
    x = np.array([0.3, -0.2])
    try:
        with np.errstate(all="ignore"):
            f = nl.evaluate(x, 0.5 * x, hbcore.SampleGrid(np.zeros(2), 1.1)).force
    except hbcore.EvaluationError:  # sqrt(x) at x < 0: undefined there, said so
        return
    assert f.shape == (2,) and np.isfinite(f).all()
