"""Declaring systems and nonlinearities: symbolic compilation and input validation."""

import numpy as np
import pytest
import sympy

import hbcore
from hbcore.elements import SampleGrid


def _grid(n=16, omega=1.0):
    return SampleGrid(np.linspace(0, 2 * np.pi, n, endpoint=False), omega, 1, None)


def test_product_partials_match_sympy():
    nl = hbcore.Nonlinearity.product(u="x + 0.2*x**3", v="tanh(v/eps)", q="0.6 + 0.2*sin(phi)",
                                     params={"eps": 0.1})
    g = _grid()
    x = np.linspace(-1, 1, 16)
    v = np.linspace(-0.5, 0.7, 16)
    out = nl.evaluate(x, v, g)
    phi = g.load_phase(1)
    q = 0.6 + 0.2 * np.sin(phi)
    np.testing.assert_allclose(out.force, (x + 0.2 * x**3) * np.tanh(v / 0.1) * q)
    np.testing.assert_allclose(out.d_x, (1 + 0.6 * x**2) * np.tanh(v / 0.1) * q)
    np.testing.assert_allclose(out.d_v, (x + 0.2 * x**3) * (1 - np.tanh(v / 0.1) ** 2) / 0.1 * q)


def test_constant_partials_are_broadcast_or_skipped():
    nl = hbcore.Nonlinearity("2*x + 3")
    out = nl.evaluate(np.zeros(8), np.zeros(8), _grid(8))
    assert out.force.shape == (8,) and np.all(out.force == 3)
    assert out.d_x.shape == (8,) and np.all(out.d_x == 2)
    assert out.d_v is None  # identically zero: no FFT is spent on it


def test_q_as_fourier_coefficients_and_callable_agree_with_expression():
    d = [0.6, 0.2, 0.1, 0.3, -0.4]
    expr = "0.6 + 0.2*sin(phi) + 0.1*cos(phi) + 0.3*sin(2*phi) - 0.4*cos(2*phi)"
    g = _grid(32)
    x = np.linspace(-1, 1, 32)
    v = np.cos(np.linspace(0, 6, 32))
    ref = hbcore.Nonlinearity.product(v="v", q=expr).evaluate(x, v, g).force
    f1 = hbcore.Nonlinearity.product(v="v", q=d).evaluate(x, v, g).force
    fn = lambda phi: 0.6 + 0.2 * np.sin(phi) + 0.1 * np.cos(phi) + 0.3 * np.sin(2 * phi) - 0.4 * np.cos(2 * phi)
    f2 = hbcore.Nonlinearity.product(v="v", q=fn).evaluate(x, v, g).force
    np.testing.assert_allclose(f1, ref, atol=1e-14)
    np.testing.assert_allclose(f2, ref, atol=1e-14)


def test_sympy_objects_accepted():
    x, v = sympy.symbols("x v")
    nl = hbcore.Nonlinearity(x**3 + v)
    assert nl.evaluate(np.array([2.0]), np.array([1.0]), _grid(1)).force[0] == 9.0


def test_nonsmooth_law_needs_regularisation():
    with pytest.raises(hbcore.DeclarationError, match="regularize"):
        hbcore.Nonlinearity.product(v="sign(v)")
    with pytest.raises(hbcore.DeclarationError, match="Abs"):
        hbcore.Nonlinearity("Abs(x)*x")
    with pytest.raises(hbcore.DeclarationError, match="Heaviside"):
        hbcore.Nonlinearity("Heaviside(x)*x")
    tanh = hbcore.Nonlinearity.product(v="sign(v)", regularize="tanh", eps=1e-2)
    sq = hbcore.Nonlinearity.product(v="sign(v)", regularize="sqrt", eps=1e-2)
    v = np.array([0.05])
    assert tanh.evaluate(v * 0, v, _grid(1)).force[0] == pytest.approx(np.tanh(5.0))
    assert sq.evaluate(v * 0, v, _grid(1)).force[0] == pytest.approx(0.05 / np.sqrt(0.05**2 + 1e-4))
    # the homotopy scales the regularisation
    assert tanh.homotopy(10).params["eps"] == pytest.approx(0.1)


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: hbcore.Nonlinearity("x*y"), r"unknown symbol\(s\) \['y'\]"),
        (lambda: hbcore.Nonlinearity("x*k", params={"k": float("nan")}), "finite"),
        (lambda: hbcore.Nonlinearity("x*k", params={"k": np.inf}), "finite"),
        (lambda: hbcore.Nonlinearity("x", params={"x": 1.0}), "reserved"),
        (lambda: hbcore.Nonlinearity("x**", params={}), "not a valid expression"),
        (lambda: hbcore.Nonlinearity.product(u="v"), "`u`"),
        (lambda: hbcore.Nonlinearity.product(v="x"), "`v`"),
        (lambda: hbcore.Nonlinearity.product(q="x"), "`q`"),
        (lambda: hbcore.Nonlinearity.product(q=[1.0, 2.0]), "odd length"),
        (lambda: hbcore.Nonlinearity("x", kappa=0), "`kappa`"),
        (lambda: hbcore.Nonlinearity("x", kappa=1.5), "`kappa`"),
        (lambda: hbcore.Nonlinearity.product(v="sign(v)", regularize="cubic", eps=1e-2), "`regularize`"),
        (lambda: hbcore.Nonlinearity.product(v="sign(v)", regularize="tanh"), "`eps`"),
    ],
)
def test_bad_nonlinearity_declarations(call, match):
    with pytest.raises((hbcore.DeclarationError, ValueError, TypeError), match=match):
        call()


def test_kappa_must_divide_subharmonic():
    nl = hbcore.Nonlinearity.product(v="v", q="1 + 0.5*cos(phi)", kappa=2)
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[nl])
    with pytest.raises(hbcore.DeclarationError, match="multiple of the load index kappa = 2"):
        hbcore.solve(s, 1.0, hbcore.FourierBasis(3, subharmonic=1))
    with pytest.raises(hbcore.DeclarationError, match="kappa = 2"):
        hbcore.solve(s, 1.0, hbcore.FourierBasis(3, subharmonic=3))
    assert hbcore.solve(s, 1.0, hbcore.FourierBasis(3, subharmonic=2)).success


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(mass=np.nan, damping=0.1, stiffness=1.0), "`mass`"),
        (dict(mass=1.0, damping=np.inf, stiffness=1.0), "`damping`"),
        (dict(mass=np.eye(2), damping=0.1, stiffness=np.eye(2)), r"`damping` must be 2x2"),
        (dict(mass=1.0, damping=0.1, stiffness=1.0, forcing={"sine": {1: 1.0}}), "unknown key"),
        (dict(mass=1.0, damping=0.1, stiffness=1.0, forcing={"sin": {-1: 1.0}}), "order must be > 0"),
        (dict(mass=1.0, damping=0.1, stiffness=1.0, forcing={"sin": {1: np.nan}}), "finite"),
        (dict(mass=1.0, damping=0.1, stiffness=1.0, nonlinearities=["x**3"]), r"nonlinearities\[0\]"),
        (dict(mass=np.eye(2), damping=np.eye(2), stiffness=np.eye(2), nonlinearities=[hbcore.Nonlinearity("x")]),
         "direction"),
    ],
)
def test_bad_system_declarations(kwargs, match):
    with pytest.raises((hbcore.DeclarationError, ValueError, TypeError), match=match):
        hbcore.System(**kwargs)


def test_forcing_off_basis_is_refused():
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {0.5: 1.0}})
    with pytest.raises(hbcore.DeclarationError, match="subharmonic"):
        hbcore.solve(s, 1.0, hbcore.FourierBasis(3))
    assert hbcore.solve(s, 1.0, hbcore.FourierBasis(3, subharmonic=2)).success


@pytest.mark.parametrize("omega", [0.0, -1.0, np.nan, np.inf])
def test_bad_omega(omega):
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}})
    with pytest.raises((ValueError, TypeError), match="`omega`"):
        hbcore.solve(s, omega)


def test_repr_summaries():
    nl = hbcore.Nonlinearity("0.1*x**3", name="cubic")
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 0.2}}, nonlinearities=[nl], name="duffing")
    assert "duffing" in repr(s) and "1 nonlinear element" in repr(s)
    assert "cubic" in repr(nl)
    sol = hbcore.solve(s, 1.0, hbcore.FourierBasis(3))
    assert "converged" in repr(sol)


# --------------------------------------------------------------------------- forcing orders
from fractions import Fraction  # noqa: E402


@pytest.mark.parametrize(
    "order,expected",
    [(1, Fraction(1)), (1.0, Fraction(1)), (np.int64(2), Fraction(2)), (0.5, Fraction(1, 2)),
     (1.5, Fraction(3, 2)), (Fraction(1, 3), Fraction(1, 3)), (sympy.Rational(2, 3), Fraction(2, 3)),
     (sympy.Integer(3), Fraction(3)), ("3/2", Fraction(3, 2)), (" 1/3 ", Fraction(1, 3)), ("1.25", Fraction(5, 4))],
)
def test_forcing_orders_are_kept_exact(order, expected):
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {order: 1.0}})
    assert list(s.forcing["cos"]) == [expected]
    assert isinstance(s.forcing_orders()[0], Fraction)


@pytest.mark.parametrize(
    "order,match",
    [(1.0004, r"1\.0004 is not exact as a float"), (1 / 3, "not exact as a float"), (np.float64(0.3), "not exact"),
     ("1/0", "'1/0' divides by zero"), ("abc", "'abc' is not a number"), ("1e1000000", "out of range"),
     (float("nan"), "not finite"), (float("inf"), "not finite"), (True, "bool"), (None, "NoneType"),
     (1j, "complex"), (0, "must be > 0"), (-0.5, "must be > 0"), ("-3/2", "must be > 0")],
)
def test_inexact_or_bad_forcing_orders_are_refused(order, match):
    with pytest.raises(hbcore.DeclarationError, match=match) as info:
        hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {order: 1.0}})
    assert "`forcing['cos']`" in str(info.value)
    if "must be > 0" not in match:
        assert "Fraction(3, 2)" in str(info.value) and "'3/2'" in str(info.value)  # what is allowed


def test_exact_order_must_match_the_basis():
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {"1/3": 1.0}})
    with pytest.raises(hbcore.DeclarationError, match="1/3"):
        hbcore.solve(s, 1.0, hbcore.FourierBasis(4, subharmonic=2))
    sol = hbcore.solve(s, 0.9, hbcore.FourierBasis(4, subharmonic=3))
    # linear: the response is at Ω/3 only, amplitude 1/|1 − w² + 0.1iw| with w = 0.3
    w = 0.3
    assert sol.amplitudes[1] == pytest.approx(1 / abs(1 - w**2 + 0.1j * w), rel=1e-12)


# --------------------------------------------------------------------------- forcing amplitudes
TWO = dict(mass=np.eye(2), damping=0.1 * np.eye(2), stiffness=np.eye(2))


@pytest.mark.parametrize(
    "forcing,match",
    [({"cos": {1: 1.0}}, r"scalar 1\.0 on a 2-DOF system; give a vector of shape \(2,\)"),
     ({"const": 0.5}, r"`forcing\['const'\]` is the scalar 0\.5 on a 2-DOF"),
     ({"sin": {1: [1.0, 2.0, 3.0]}}, r"`forcing\['sin'\]\[1\]` must have shape \(2,\) \(one entry per DOF\), got shape \(3,\)"),
     ({"cos": {1: np.ones((2, 2))}}, r"shape \(2, 2\)"),
     ({"const": [1.0]}, r"shape \(1,\)"),
     ({"cos": {1: "1.0"}}, "real numbers"),
     ({"cos": {1: None}}, "real numbers"),
     ({"cos": {1: [1 + 1j, 0]}}, "complex")],
)
def test_forcing_amplitude_shapes_on_two_dofs(forcing, match):
    with pytest.raises((hbcore.DeclarationError, hbcore.ArgumentError, hbcore.ArgumentTypeError), match=match):
        hbcore.System(**TWO, forcing=forcing)


def test_forcing_vectors_and_one_dof_scalars_still_work():
    s = hbcore.System(**TWO, forcing={"cos": {1: [1.0, 0.0]}, "const": [0.0, 0.5]})
    np.testing.assert_array_equal(s.forcing["const"], [0.0, 0.5])
    assert set(s.forcing["cos"]) == {1}
    one = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 2.0}, "const": [0.3]})
    assert one.forcing["cos"][1].shape == (1,) and one.forcing["const"][0] == 0.3


# --------------------------------------------------------------------------- elements list, names
def test_a_single_element_is_wrapped():
    nl = hbcore.Nonlinearity("0.1*x**3")
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 0.2}}, nonlinearities=nl)
    assert s.nonlinearities == (nl,)
    ref = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 0.2}}, nonlinearities=[nl])
    b = hbcore.FourierBasis(3)
    np.testing.assert_array_equal(hbcore.solve(s, 1.1, b).coefficients, hbcore.solve(ref, 1.1, b).coefficients)


@pytest.mark.parametrize("bad", [3, "x**3", {"a": 1}, b"x"])
def test_nonlinearities_must_be_a_sequence_of_elements(bad):
    with pytest.raises(hbcore.DeclarationError, match="`nonlinearities` must be a sequence"):
        hbcore.System(1.0, 0.1, 1.0, nonlinearities=bad)


@pytest.mark.parametrize("call", [lambda: hbcore.System(1.0, 0.1, 1.0, name=3),
                                  lambda: hbcore.Nonlinearity("x", name=["a"])])
def test_names_must_be_strings(call):
    with pytest.raises(hbcore.DeclarationError, match="`name` must be a string"):
        call()


def test_empty_matrices_are_refused():
    with pytest.raises(hbcore.DeclarationError, match="at least 1x1"):
        hbcore.System(np.ones((0, 0)), np.ones((0, 0)), np.ones((0, 0)))


@pytest.mark.parametrize("law,value", [(np.float64(2.5), 2.5), (np.int64(3), 3.0), (2, 2.0)])
def test_numpy_numbers_as_laws(law, value):
    nl = hbcore.Nonlinearity.product(u="x", q=law)
    assert nl.evaluate(np.array([2.0]), np.zeros(1), _grid(1)).force[0] == 2.0 * value


@pytest.mark.parametrize("value", ["1", b"1", None, [1.0], 1j])
def test_parameter_values_must_be_real_numbers(value):
    with pytest.raises(hbcore.DeclarationError, match=r"`params\['k'\]` must be a real number"):
        hbcore.Nonlinearity("k*x", params={"k": value})


# --------------------------------------------------------------------------- non-finite laws
@pytest.mark.parametrize(
    "law,label,x_bad",
    [("log(x)", "the force", 0.0), ("x**0.5", "the force", None), ("1/x", "the force", 0.0),
     ("(1 + x)**0.5", "∂f/∂x", -1.0)],
)
def test_law_undefined_at_a_sample_names_element_output_and_sample(law, label, x_bad):
    nl = hbcore.Nonlinearity(law, name="probe")
    x = np.array([1.0, 0.0, -1.0, 2.0])
    with np.errstate(all="ignore"), pytest.raises(hbcore.EvaluationError) as info:
        nl.evaluate(x, np.zeros(4), _grid(4))
    msg = str(info.value)
    assert "'probe'" in msg and label in msg and "omega = 1" in msg
    j = int(msg.split("at sample ")[1].split()[0])
    assert f"x = {x[j]:.6g}" in msg
    if x_bad is not None:
        assert x[j] == x_bad


def test_solve_with_a_law_undefined_at_the_start_reports_nonfinite_and_names_the_element(caplog):
    nl = hbcore.Nonlinearity("log(x)", name="log spring")
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}}, nonlinearities=[nl])
    with np.errstate(all="ignore"), caplog.at_level("WARNING", logger="hbcore.elements"):
        sol = hbcore.solve(s, 1.0, hbcore.FourierBasis(3))
    assert not sol.success and sol.status == "NONFINITE"
    warned = [r.getMessage() for r in caplog.records if "log spring" in r.getMessage()]
    # the linear start is x = 10 sin(τ): log(0) = -inf at the first sample
    assert len(warned) == 1 and "the force is -inf at sample 0 (x = 0, v = 10," in warned[0]
    # time integration has no line search: it raises, with the same diagnosis
    with np.errstate(all="ignore"), pytest.raises(hbcore.EvaluationError, match="'log spring'"):
        hbcore.simulate(s, 1.0, max_periods=1)
    assert issubclass(hbcore.EvaluationError, FloatingPointError)


def test_a_law_overflowing_in_the_solve_is_reported_not_raised():
    """exp(3x) overflows at the linear start (|x| ~ 260): the result says so, the solve does not raise."""
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1e3}}, nonlinearities=[hbcore.Nonlinearity("exp(3*x)")])
    with np.errstate(all="ignore"):
        sol = hbcore.solve(s, 1.3, hbcore.FourierBasis(5))
    assert not sol.success and sol.status == "NONFINITE"
    assert sol.message == hbcore.NewtonStatus.NONFINITE.value


@pytest.mark.parametrize(
    "q,match",
    [(lambda p: 1 / 0, "ZeroDivisionError"), (lambda p: "a", "failed"), (lambda p: np.ones(3), r"returned shape \(3,\)"),
     (lambda p: p * np.nan, "non-finite")],
)
def test_callable_load_failures_are_declaration_errors(q, match):
    nl = hbcore.Nonlinearity.product(u="x", q=q)
    with pytest.raises(hbcore.DeclarationError, match=match):
        nl.evaluate(np.ones(8), np.zeros(8), _grid(8))


# --------------------------------------------------------------------------- frequencies, simulate
@pytest.mark.parametrize("omega", [1e300, 1e160, 2e100])
def test_huge_frequencies_are_refused_before_overflow(omega):
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}})
    with pytest.raises(hbcore.ArgumentError, match=r"`omega` must be <= 1e\+100"):
        hbcore.solve(s, omega, hbcore.FourierBasis(3))
    with pytest.raises(hbcore.ArgumentError, match=r"`omegas` must be <= 1e\+100"):
        hbcore.frequency_response(s, [1.0, omega], hbcore.FourierBasis(3))


@pytest.mark.parametrize("omegas,match", [([np.nan], "finite"), ([np.inf], "finite"), ([-1.0], "> 0"),
                                          ([], "at least one"), (None, "1-D array"), ("1,2", "1-D array"),
                                          ([[1.0]], "1-dimensional")])
def test_bad_frequency_lists(omegas, match):
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}})
    with pytest.raises((hbcore.ArgumentError, hbcore.ArgumentTypeError), match=match):
        hbcore.frequency_response(s, omegas, hbcore.FourierBasis(3))


def test_a_large_but_allowed_frequency_solves_to_the_closed_form():
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}})
    om = 1e40
    sol = hbcore.solve(s, om, hbcore.FourierBasis(2))
    assert sol.success
    assert sol.amplitudes[1] == pytest.approx(1 / abs(1 - om**2 + 0.1j * om), rel=1e-12)


@pytest.mark.parametrize("mass", [0.0, np.diag([1.0, 0.0])])
def test_simulate_refuses_a_singular_mass(mass):
    n = np.shape(mass)[0] if np.ndim(mass) else 1
    s = hbcore.System(mass, 0.1 * np.eye(n), np.eye(n), forcing={"cos": {1: np.ones(n)}})
    with pytest.raises(hbcore.DeclarationError, match=r"`system.mass` is singular .* invertible"):
        hbcore.simulate(s, 1.0)
    # harmonic balance accepts it: 0.1 q' + q = cos Ωτ for the massless DOF
    sol = hbcore.solve(s, 1.0, hbcore.FourierBasis(2))
    amp = np.atleast_2d(sol.amplitudes)[-1, 1]
    assert amp == pytest.approx(1 / abs(1 + 0.1j), rel=1e-12)


@pytest.mark.parametrize("kw,match", [({"rtol": -1.0}, "`rtol`"), ({"rtol": "a"}, "`rtol`"), ({"atol": 0.0}, "`atol`"),
                                      ({"tol": np.nan}, "`tol`"), ({"transient_periods": -1}, "`transient_periods`"),
                                      ({"method": ["RK45"]}, "`method`")])
def test_simulate_options_are_validated(kw, match):
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}})
    with pytest.raises((hbcore.ArgumentError, hbcore.ArgumentTypeError), match=match):
        hbcore.simulate(s, 1.0, **kw)


@pytest.mark.parametrize("omega", [1e-9, 1e-50, 1e-300])
def test_simulate_refuses_a_period_of_millions_of_oscillations(omega):
    s = hbcore.System(1.0, 0.1, 4.0, forcing={"cos": {1: 1.0}})
    with pytest.raises(hbcore.ArgumentError, match=r"`omega` = .* too slow to integrate") as info:
        hbcore.simulate(s, omega)
    # the fastest linear mode is √K/M = 2: the period 2π/Ω spans 2/Ω oscillations
    reported = float(str(info.value).split("spans about ")[1].split()[0])
    assert reported == pytest.approx(2.0 / omega, rel=0.05)


def test_simulate_at_a_slow_but_allowed_frequency_matches_the_closed_form():
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}})
    om = 0.05  # 20 oscillations of the free mode per period: allowed
    sol = hbcore.simulate(s, om, rtol=1e-9, atol=1e-11, n_harmonics=3)
    assert sol.success
    assert sol.amplitudes[1] == pytest.approx(1 / abs(1 - om**2 + 0.1j * om), rel=1e-6)


@pytest.mark.parametrize("nu, kappa", [(1, 1), (2, 1), (2, 2), (3, 1), (4, 2)])
def test_aft_load_phase_is_omega_tau_over_kappa_for_every_subharmonic(nu, kappa):
    """The keyed (AFT) grid's exact rational phases equal Ωτ/κ on the basis' sample times, ν > 1 too.

    The response period is 2πν/Ω: over it the load (period 2πκ/Ω) turns ν/κ times.  Measured
    agreement 1e-15 (round-off of Ωτ/κ mod 2π): checked at 1e-12.
    """
    basis = hbcore.FourierBasis(6, subharmonic=nu)
    omega = 1.37
    tau = basis.time_samples(omega)
    keyed = SampleGrid(tau, omega, nu, (basis.n_samples, nu)).load_phase(kappa)
    plain = SampleGrid(tau, omega, nu, None).load_phase(kappa)
    dist = np.abs(np.angle(np.exp(1j * (keyed - plain))))
    assert np.max(dist) < 1e-12, np.max(dist)
    # over one response period (K samples and one more step) the load turns nu/kappa times
    turns = (np.unwrap(keyed)[-1] - keyed[0]) * basis.n_samples / (basis.n_samples - 1) / (2 * np.pi)
    assert abs(turns - nu / kappa) < 1e-12, turns
    # an element's load samples on the AFT grid: q(φ) with φ = Ωτ/κ
    nl = hbcore.Nonlinearity.product(u="x", q="0.6 + 0.2*sin(phi)", kappa=kappa)
    x = np.ones(basis.n_samples)
    out = nl.evaluate(x, 0 * x, SampleGrid(tau, omega, nu, (basis.n_samples, nu)))
    np.testing.assert_allclose(out.force, 0.6 + 0.2 * np.sin(omega * tau / kappa), rtol=0, atol=1e-12)
