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
