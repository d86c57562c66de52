"""Newton's ``r0=`` (a start whose residual the caller has) and the sweep's multilevel starts.

The multilevel sweep ranks its candidate starts by their residual and hands the residuals to
Newton: the iterates must be those of Newton evaluating the start itself, bit for bit, with one
residual evaluation fewer per start so handed over.
"""

import warnings

import numpy as np
import pytest

import hbcore
from hbcore.errors import ArgumentError
from hbcore.newton import newton


def _arctan_system(x):
    # atan needs line-search halvings from far starts (the full Newton step overshoots)
    return np.array([np.arctan(x[0] - 1.0) + 0.1 * x[1] ** 3, x[1] + 0.5 * np.sin(x[0]) - 0.2])


def _arctan_jac(x):
    return np.array([[1.0 / (1.0 + (x[0] - 1.0) ** 2), 0.3 * x[1] ** 2], [0.5 * np.cos(x[0]), 1.0]])


def test_r0_gives_the_same_iterates_with_one_evaluation_fewer():
    x0 = np.array([5.0, 2.0])
    calls = []

    def fun(x):
        calls.append(x.copy())
        return _arctan_system(x)

    plain = newton(fun, x0, jac=_arctan_jac)
    n_plain = len(calls)
    calls.clear()
    given = newton(fun, x0, jac=_arctan_jac, r0=_arctan_system(x0))
    assert plain.success and given.success and plain.n_iter >= 3
    assert plain.n_fev > plain.n_iter + 1  # halvings were taken: the line search is exercised
    assert given.n_fev == plain.n_fev - 1 == len(calls) and n_plain == plain.n_fev
    assert not any(np.array_equal(c, x0) for c in calls)  # fun never called at the start
    assert given.n_iter == plain.n_iter and np.array_equal(given.x, plain.x)
    assert np.array_equal(given.residual_norms, plain.residual_norms)
    assert np.array_equal(given.step_norms, plain.step_norms)


def test_r0_already_converged_start_needs_no_evaluation():
    x_star = newton(_arctan_system, [2.0, 0.0], jac=_arctan_jac).x
    res = newton(_arctan_system, x_star, jac=_arctan_jac, r0=_arctan_system(x_star))
    assert res.success and res.n_iter == 0 and res.n_fev == 0 and res.n_jev == 0


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((2, 1)), 1.0])
def test_r0_of_the_wrong_shape_is_refused(bad):
    with pytest.raises(ArgumentError, match=r"`r0` must be fun\(x0\), of the shape of `x0` \(2,\), got shape"):
        newton(_arctan_system, [2.0, 0.0], jac=_arctan_jac, r0=bad)


def test_multilevel_sweep_hands_the_ranked_residuals_to_newton_same_iterates(monkeypatch):
    """Nh = 200 stick-slip window: every start handed over is ``fun(start)`` bit for bit, and the
    sweep without the hand-over (Newton evaluating each start) has the same iterates and states."""
    pytest.importorskip("hbcore_coulomb_pwm")
    from hbcore_coulomb_pwm import loads, model

    import hbcore.sweep as sweep

    system = model.torsional_oscillator(loads.FourierLoad.pwm(0.6, 0.8, 0.0, 50), zeta=0.07, friction="exact")
    omegas = 0.4 + 0.01 * (np.arange(11) - 5)
    basis = hbcore.FourierBasis(200)
    real = sweep._newton

    def run(hand_over):
        log = []

        def spy(fun, x0, *, r0=None, **kw):
            if r0 is not None:
                assert np.array_equal(r0, fun(np.array(x0, dtype=float)))  # the residual Newton would compute
            res = real(fun, x0, r0=r0 if hand_over else None, **kw)
            log.append((r0 is not None, res.n_iter, res.n_fev, res.x))
            return res

        monkeypatch.setattr(sweep, "_newton", spy)
        fr = hbcore.frequency_response(system, omegas, basis)  # multilevel 'auto': on from 128 harmonics
        monkeypatch.setattr(sweep, "_newton", real)
        return fr, log

    new, log_new = run(True)
    old, log_old = run(False)
    assert new.success and new.coarse_iterations.sum() > 0
    assert np.array_equal(new.iterations, old.iterations)
    assert np.array_equal(new.coefficients, old.coefficients)
    assert len(log_new) == len(log_old)
    handed = 0
    for (given, it, fev, x), (_, it_o, fev_o, x_o) in zip(log_new, log_old):
        assert it == it_o and np.array_equal(x, x_o)
        assert fev == fev_o - given
        handed += given
    assert handed >= 6  # the ranked starts Newton was run from (measured 10 on 6 multilevel points)


def _reference_newton(fun, jac, x0, opt):
    """The damped Newton of hbcore.newton as first written (every norm, a negated step): the
    oracle the driver loop's bookkeeping shortcuts must reproduce bit for bit."""
    from hbcore.newton import NewtonStatus, _linear_solve

    x = np.array(x0, dtype=float)
    r = fun(x)
    n_fev, n_iter = 1, 0
    rn, xn = float(np.max(np.abs(r))), float(np.max(np.abs(x)))
    norms, steps = [rn], []
    while True:
        if not np.isfinite(rn):
            return x, NewtonStatus.NONFINITE, n_iter, n_fev, norms, steps
        if rn <= opt.ftol:
            return x, NewtonStatus.CONVERGED, n_iter, n_fev, norms, steps
        if n_iter >= opt.max_iter:
            return x, NewtonStatus.MAX_ITER, n_iter, n_fev, norms, steps
        try:
            dx = -_linear_solve(jac(x), r)
        except np.linalg.LinAlgError:
            return x, NewtonStatus.SINGULAR, n_iter, n_fev, norms, steps
        dx_norm = float(np.max(np.abs(dx)))
        if not np.isfinite(dx_norm):
            return x, NewtonStatus.SINGULAR, n_iter, n_fev, norms, steps
        n_iter += 1
        step, r2 = 1.0, float(np.dot(r, r))
        x_new = x + dx
        r_new = fun(x_new)
        n_fev += 1
        if opt.line_search:
            accepted = float(np.dot(r_new, r_new)) <= (1 - 1e-4 * step) * r2
            full = x_new, r_new
            k = 0
            while not accepted and k < opt.backtracks(x.size):
                step *= 0.5
                x_try = x + step * dx
                r_try = fun(x_try)
                n_fev += 1
                k += 1
                if float(np.dot(r_try, r_try)) <= (1 - 1e-4 * step) * r2:
                    accepted, x_new, r_new = True, x_try, r_try
            if not accepted:
                if not opt.accept_uphill:
                    return x, NewtonStatus.LINE_SEARCH, n_iter, n_fev, norms, steps
                step, (x_new, r_new) = 1.0, full
        sn = step * dx_norm
        steps.append(sn)
        x_scale = xn
        x, r = x_new, r_new
        rn = float(np.max(np.abs(r)))
        norms.append(rn)
        xn = float(np.max(np.abs(x)))
        if sn <= opt.xtol * (1.0 + xn) and sn <= 0.5 * max(xn, x_scale) and rn > opt.ftol:
            return x, NewtonStatus.STAGNATED, n_iter, n_fev, norms, steps


@pytest.mark.parametrize("seed", range(12))
def test_driver_loop_reproduces_the_reference_newton_bit_for_bit(seed):
    """Random smooth and kinked systems, stagnating (large xtol, a double root), converging,
    capped and line-search-failing solves: the same iterates, statuses and histories (the 60
    solves hold each of these four statuses, stagnation 12 times or more)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 6))
    A = rng.standard_normal((n, n)) + 2.0 * np.eye(n)
    b, c = rng.standard_normal(n), rng.standard_normal(n)
    kinked, double_root = seed % 3 == 1, seed % 3 == 2

    def fun(x):
        if double_root:
            return (A @ x) ** 2
        return A @ x + 0.8 * np.tanh(3.0 * x) + (0.3 * np.abs(x) if kinked else 0.1 * x ** 3) - b

    def jac(x):
        if double_root:
            return 2.0 * (A @ x)[:, None] * A
        d = 2.4 * (1.0 - np.tanh(3.0 * x) ** 2) + (0.3 * np.sign(x) if kinked else 0.3 * x ** 2)
        return A + np.diag(d)

    stagnated = 0
    for opt in (hbcore.Newton(), hbcore.Newton(xtol=1e-3, ftol=1e-30), hbcore.Newton(line_search=False, max_iter=7),
                hbcore.Newton(accept_uphill=False, max_backtracks=2), hbcore.Newton(xtol=0.0, ftol=1e-300, max_iter=9)):
        x0 = 3.0 * c
        x, status, n_iter, n_fev, norms, steps = _reference_newton(fun, jac, x0, opt)
        res = newton(fun, x0, jac=jac, options=opt)
        assert res.status is status and res.n_iter == n_iter and res.n_fev == n_fev
        assert np.array_equal(res.x, x)
        assert np.array_equal(res.residual_norms, norms) and np.array_equal(res.step_norms, steps)
        stagnated += status.name == "STAGNATED"
    if double_root:
        assert stagnated >= 1  # the linear convergence to a double root stagnates under xtol = 1e-3


def test_inf_norms_by_blas_equal_the_ufunc_maximum_and_keep_nan_and_overflow():
    """‖v‖∞ from BLAS idamax where v·v proves v finite (newton._norm_finite) is the ufunc
    maximum exactly; a NaN, an infinity or squares that overflow (1e200: v·v = inf) take the
    ufunc, so a NaN still reads NaN and a huge finite residual its true size."""
    from hbcore.newton import _max_abs, _norm_finite, _self_dot

    rng = np.random.default_rng(5)
    cases = [rng.standard_normal(n) * 10.0 ** rng.integers(-150, 150, n) for n in (1, 2, 7, 21, 101, 1001)]
    cases += [np.zeros(4), np.array([-3.0, 3.0]), np.array([1.0, np.nan, 2.0]), np.array([1.0, -np.inf]),
              np.array([1e200, -3e200, 2.0]), np.arange(12.0)[::3], np.empty(0)]
    for v in cases:
        with np.errstate(over="ignore", invalid="ignore"):
            v2 = float(np.dot(v, v))
        # r·r as Newton forms it (BLAS ddot on a contiguous v, numpy's product on a strided or
        # empty one): numpy's product bit for bit, inf where the squares overflow, NaN for a NaN
        assert _self_dot(v) == v2 or (np.isnan(v2) and np.isnan(_self_dot(v))), (v, v2)
        got, want = _norm_finite(v, v2), _max_abs(v)
        assert got == want or (np.isnan(got) and np.isnan(want)), (v, got, want)
    # through Newton: a residual of 3e200 (whose r·r overflows) is reported as it is, without
    # numpy's "overflow encountered in dot" warning; a NaN as NONFINITE
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = newton(lambda x: np.array([3e200 + 0.0 * x[0], 1.0]), np.zeros(2),
                     jac=lambda x: np.eye(2), options=hbcore.Newton(max_iter=1))
    assert res.residual_norms[0] == 3e200 and res.n_iter == 1
    res = newton(lambda x: np.array([np.nan, 1.0]), np.zeros(2), jac=lambda x: np.eye(2))
    assert res.status.name == "NONFINITE" and np.isnan(res.residual_norms[0])
    # a Jacobian with a NaN gives a NaN step: SINGULAR, as the ufunc maximum decided it
    res = newton(lambda x: x - 1.0, np.zeros(2), jac=lambda x: np.array([[1.0, 0.0], [np.nan, 1.0]]))
    assert res.status.name == "SINGULAR"


def test_ddot_is_numpys_product_bit_for_bit():
    """newton.ddot (BLAS ddot through f2py), which the continuation's inner products and its
    corrector's arclength equation use, is ``a.dot(b)`` bit for bit on flat contiguous vectors
    (any difference would move every continuation point): random vectors of 1-2 001 entries
    over 20 decades, and the sum-of-squares case."""
    from hbcore.newton import ddot

    rng = np.random.default_rng(11)
    for n in (1, 2, 3, 5, 8, 13, 21, 22, 23, 64, 101, 257, 1001, 2001):
        for _ in range(30):
            a = rng.standard_normal(n) * 10.0 ** rng.uniform(-10, 10)
            b = rng.standard_normal(n)
            assert ddot(a, b) == a.dot(b) and ddot(a, a) == a.dot(a), n
            assert type(ddot(a, b)) is float
