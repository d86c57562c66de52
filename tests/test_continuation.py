"""Tests of hbcore.continuation on problems with closed-form folds and branches."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.sparse
from hypothesis import given, settings
from hypothesis import strategies as st

from hbcore.continuation import (
    Branch,
    Continuation,
    ContinuationProblem,
    ContinuationStatus,
    PseudoArclength,
    continuation,
    sweep_or_continue,
)
from hbcore.errors import ConvergenceError
from hbcore.newton import Newton

FTOL = Newton().ftol  # corrector tolerance used everywhere below (default options)

# ---------------------------------------------------------------------------------------------
# problems with closed-form answers
# ---------------------------------------------------------------------------------------------

CIRCLE = ContinuationProblem(
    residual=lambda x, lam: np.array([x[0] ** 2 + lam**2 - 1.0]),
    jacobian=lambda x, lam: np.array([[2.0 * x[0]]]),
    dlam=lambda x, lam: np.array([2.0 * lam]),
)

# x³ − 3x − λ = 0: folds at (x, λ) = (−1, 2) and (1, −2); three solutions for |λ| < 2.
CUBIC = ContinuationProblem(
    residual=lambda x, lam: np.array([x[0] ** 3 - 3.0 * x[0] - lam]),
    jacobian=lambda x, lam: np.array([[3.0 * x[0] ** 2 - 3.0]]),
    dlam=lambda x, lam: np.array([-1.0]),
)


class ScaledFold:
    """R = [x1 − λ x2, x2³ − x2 − 100 λ]: λ spans only ±0.004 between the folds, x2 spans ±1.

    Folds at x2 = ∓1/√3, λ = ±2/(300√3); implemented as a class (the duck-typed protocol)
    that caches the Jacobian-free work shared between residual and jacobian.
    """

    lam_fold = 2.0 / (300.0 * math.sqrt(3.0))

    def residual(self, x, lam):
        return np.array([x[0] - lam * x[1], x[1] ** 3 - x[1] - 100.0 * lam])

    def jacobian(self, x, lam):
        return np.array([[1.0, -lam], [0.0, 3.0 * x[1] ** 2 - 1.0]])

    def dlam(self, x, lam):
        return np.array([-x[1], -100.0])


def residual_norms(problem, branch):
    return np.array([np.max(np.abs(problem.residual(x, lam))) for x, lam in zip(branch.x, branch.lam)])


def assert_branch_invariants(problem, branch, *, weights=None):
    """Invariants every computed branch must satisfy (BifurcationKit testBranch style)."""
    n = branch.x.shape[1]
    w = np.ones(n + 1) if weights is None else weights
    assert np.all(residual_norms(problem, branch) <= FTOL)
    t = branch.tangent
    # unit tangents in the scaled norm, in the null space of [J, R_λ], consistently oriented
    np.testing.assert_allclose(np.sum(w * t * t, axis=1), 1.0, rtol=1e-12)
    for x, lam, tk in zip(branch.x, branch.lam, t):
        J = problem.jacobian(x, lam)
        J = J.toarray() if scipy.sparse.issparse(J) else J
        assert np.max(np.abs(J @ tk[:n] + problem.dlam(x, lam) * tk[n])) < 1e-7
    assert np.all(np.sum(w * t[1:] * t[:-1], axis=1) > 0)
    # every special point lies between its bracketing points, and its test function changed sign
    for p in branch.special_points:
        i, j = p.data["bracket"]
        assert j == i + 1 == p.index + 1
        assert 0 <= i < branch.n_points - 1
        if p.kind == "fold":
            assert branch.tangent[i, n] * branch.tangent[j, n] <= 0
            assert abs(p.data["tangent"][n]) < 1e-8
        np.testing.assert_array_less(np.max(np.abs(problem.residual(p.x, p.lam))), FTOL * 10)


# ---------------------------------------------------------------------------------------------
# circle
# ---------------------------------------------------------------------------------------------


def test_circle_is_traced_once_around_with_both_folds_located():
    branch = continuation(CIRCLE, [0.9], 0.0)
    assert branch.status == "finished" and branch.success
    assert "closed" in branch.message
    assert_branch_invariants(CIRCLE, branch)
    # the start guess was corrected at fixed λ = 0
    assert branch.x[0, 0] == pytest.approx(1.0, abs=1e-12) and branch.lam[0] == 0.0
    # once around: the polar angle advances by 2π (plus at most one step of overlap)
    angle = np.unwrap(np.arctan2(branch.x[:, 0], branch.lam))
    turned = abs(angle[-1] - angle[0])
    assert 2 * math.pi <= turned <= 2 * math.pi + PseudoArclength().ds_max
    # direction=+1: λ increases first, so the fold at λ = +1 comes first
    assert [p.kind for p in branch.special_points] == ["fold", "fold"]
    lam_folds = [p.lam for p in branch.folds]
    # measured 0 and 0 (Brent on corrections from the straight line, before: 9.2e-14, 4.3e-13)
    assert lam_folds[0] == pytest.approx(1.0, abs=1e-14)
    assert lam_folds[1] == pytest.approx(-1.0, abs=1e-14)
    for p in branch.folds:
        assert abs(p.x[0]) < 1e-8
        assert p.located


def test_circle_user_test_function_is_located():
    branch = continuation(CIRCLE, [1.0], 0.0, test_functions={"diagonal": lambda x, lam, t, J: x[0] - lam})
    points = [p for p in branch.special_points if p.kind == "diagonal"]
    assert len(points) == 2
    r = 1 / math.sqrt(2)
    np.testing.assert_allclose([(p.x[0], p.lam) for p in points], [(r, r), (-r, -r)], rtol=0, atol=1e-14)  # measured 1.1e-16
    # stored per-point values flip sign exactly across each bracket
    values = branch.test_values["diagonal"]
    np.testing.assert_allclose(values, branch.x[:, 0] - branch.lam, atol=1e-14)
    for p in points:
        i, j = p.data["bracket"]
        assert values[i] * values[j] < 0
    assert_branch_invariants(CIRCLE, branch)


def test_test_function_that_vanishes_at_the_folds_coincides_with_them():
    branch = continuation(CIRCLE, [1.0], 0.0, test_functions={"x": lambda x, lam, t, J: x[0]})
    xs = [p for p in branch.special_points if p.kind == "x"]
    assert len(xs) == 2
    for p, fold in zip(xs, branch.folds):
        assert abs(p.x[0]) < 1e-8
        assert p.lam == pytest.approx(fold.lam, abs=1e-14)  # measured 0


# ---------------------------------------------------------------------------------------------
# cubic S-curve
# ---------------------------------------------------------------------------------------------


def test_cubic_passes_both_folds_and_stops_exactly_at_the_bounds():
    branch = continuation(CUBIC, [-2.0], -3.0, lam_bounds=(-3.0, 3.0))
    assert branch.success and "lam_bounds[1]" in branch.message
    assert_branch_invariants(CUBIC, branch)
    assert branch.lam[0] == -3.0 and branch.lam[-1] == 3.0
    x_end = np.roots([1, 0, -3, -3]).real.max()  # the real root of x³ − 3x − 3
    assert branch.x[-1, 0] == pytest.approx(x_end, abs=1e-14)  # measured 8.9e-16 (before 4.4e-15)
    assert branch.step_kind[-1] == "located"
    folds = branch.folds
    assert len(folds) == 2
    assert folds[0].lam == pytest.approx(2.0, abs=1e-14) and folds[0].x[0] == pytest.approx(-1.0, abs=1e-14)  # 0
    assert folds[1].lam == pytest.approx(-2.0, abs=1e-14) and folds[1].x[0] == pytest.approx(1.0, abs=1e-14)  # 0
    # x parametrises the S-curve, so it must increase monotonically along the branch
    assert np.all(np.diff(branch.x[:, 0]) > 0)
    assert branch.total_fev > 0 and branch.total_jev > 0 and branch.n_steps == branch.n_points - 1
    assert "fold ×2" in repr(branch)


def test_both_directions_are_joined_in_arclength_order():
    branch = continuation(CUBIC, [0.1], 0.0, direction="both", lam_bounds=(-3.0, 3.0))
    assert branch.success
    assert_branch_invariants(CUBIC, branch)
    # the -1 half (λ decreasing, x increasing) is reversed in front: x decreases along the branch
    assert np.all(np.diff(branch.x[:, 0]) < 0)
    assert branch.lam[0] == 3.0 and branch.lam[-1] == -3.0
    np.testing.assert_allclose(sorted(p.lam for p in branch.folds), [-2.0, 2.0], rtol=0, atol=1e-14)  # measured 2.2e-16
    assert [p.index for p in branch.special_points] == sorted(p.index for p in branch.special_points)
    i = int(np.nonzero(branch.step_kind == "start")[0][0])
    assert branch.lam[i] == 0.0 and branch.x[i, 0] == pytest.approx(0.0, abs=1e-12)
    assert branch.ds[0] == 0.0 and np.all(branch.ds[1:] > 0)
    np.testing.assert_allclose(branch.arclength[-1], np.sum(np.hypot(np.diff(branch.x[:, 0]), np.diff(branch.lam))))


def test_sparse_jacobian_gives_the_same_branch():
    sparse = ContinuationProblem(
        CUBIC.residual, lambda x, lam: scipy.sparse.csr_matrix(CUBIC.jacobian(x, lam)), CUBIC.dlam
    )
    dense = continuation(CUBIC, [-2.0], -3.0, lam_bounds=(-3.0, 3.0))
    branch = continuation(sparse, [-2.0], -3.0, lam_bounds=(-3.0, 3.0))
    np.testing.assert_allclose(branch.lam, dense.lam, rtol=0, atol=1e-14)  # measured 1.1e-16
    np.testing.assert_allclose([p.lam for p in branch.folds], [p.lam for p in dense.folds], rtol=0, atol=1e-14)  # measured 0


@settings(max_examples=15, deadline=None)
@given(
    a=st.floats(0.2, 3.0),
    r1=st.floats(-1.0, 1.0),
    delta=st.floats(0.3, 2.0),
    c=st.floats(-1.0, 1.0),
)
def test_random_cubic_s_curves_fold_at_the_roots_of_dlam_dx(a, r1, delta, c):
    # λ = p(x) with p'(x) = 3a (x − r1)(x − r2): folds at x = r1, r2 (λ = p(r1) max, p(r2) min)
    r2 = r1 + delta
    coeffs = np.array([a, -1.5 * a * (r1 + r2), 3 * a * r1 * r2, c])
    p = np.poly1d(coeffs)
    dp = p.deriv()
    problem = ContinuationProblem(
        lambda x, lam: np.array([p(x[0]) - lam]),
        lambda x, lam: np.array([[dp(x[0])]]),
        lambda x, lam: np.array([-1.0]),
    )
    x_start, x_end = r1 - delta, r2 + delta
    branch = continuation(problem, [x_start], p(x_start), lam_bounds=(p(x_start), p(x_end)))
    assert branch.success
    folds = branch.folds
    assert len(folds) == 2
    for fold, r in zip(folds, (r1, r2)):
        assert fold.x[0] == pytest.approx(r, abs=1e-13)  # measured <= 8.2e-15
        assert fold.lam == pytest.approx(p(r), abs=1e-8 * (1 + abs(p(r))))
    assert branch.x[-1, 0] == pytest.approx(x_end, abs=1e-13)  # measured <= 8.9e-16 on 30 draws (before 5.3e-11)


# ---------------------------------------------------------------------------------------------
# scaling and step control
# ---------------------------------------------------------------------------------------------


def test_variable_scaling_resolves_a_fold_in_a_small_parameter():
    problem = ScaledFold()
    theta, x_scale = 100.0, (0.01, 1.0)
    options = PseudoArclength(ds=0.02, ds_max=0.1, theta=theta, x_scale=x_scale)
    branch = continuation(problem, [0.0, -1.3], -0.01, lam_bounds=(-0.01, 0.01), arclength=options)
    assert branch.success and branch.lam[-1] == 0.01
    weights = options.weights(2)
    np.testing.assert_allclose(weights, [1e4, 1.0, 1e4])
    assert_branch_invariants(problem, branch, weights=weights)
    folds = branch.folds
    assert len(folds) == 2
    lf = ScaledFold.lam_fold
    assert folds[0].lam == pytest.approx(lf, abs=1e-12) and folds[1].lam == pytest.approx(-lf, abs=1e-12)
    assert folds[0].x[1] == pytest.approx(-1 / math.sqrt(3), abs=2e-14)  # measured 1.9e-15
    assert folds[0].x[0] == pytest.approx(lf * (-1 / math.sqrt(3)), abs=1e-12)
    # steps are measured in the scaled norm: a chord is at most ds_max / cos(max_angle) long,
    # so λ moves at most that over θ per step
    z = np.column_stack([branch.x, branch.lam])
    steps = np.sqrt(np.sum(weights * np.diff(z, axis=0) ** 2, axis=1))
    longest = options.ds_max / math.cos(options.max_angle)
    assert np.all(steps <= longest)
    assert np.max(np.abs(np.diff(branch.lam))) <= longest / theta
    # unscaled, the same options take steps up to ds_max in x2 alone: far fewer points, and the
    # λ-resolution is lost (this is what the scaling is for)
    plain = continuation(problem, [0.0, -1.3], -0.01, lam_bounds=(-0.01, 0.01), arclength=PseudoArclength(ds=0.02, ds_max=0.1))
    assert plain.n_points < branch.n_points / 2


def test_step_grows_by_the_newton_effort_rule_up_to_ds_max():
    # a straight line: the predictor is exact, Newton needs 0 iterations, so each accepted step
    # lengthens the next by `grow` (target / max(n_iter, 1) = 3, clipped to 2) until ds_max
    line = ContinuationProblem(
        lambda x, lam: np.array([x[0] - 2.0 * lam]), lambda x, lam: np.eye(1), lambda x, lam: np.array([-2.0])
    )
    options = PseudoArclength(ds=0.01, ds_max=0.3, grow=2.0)
    branch = continuation(line, [0.0], 0.0, arclength=options, max_points=10)
    assert branch.success and branch.n_points == 10 and "max_points" in branch.message
    expected = [0.0] + [min(0.01 * 2**k, 0.3) for k in range(9)]
    np.testing.assert_allclose(branch.ds, expected, rtol=1e-12)
    np.testing.assert_allclose(branch.newton_iterations, 0)
    np.testing.assert_allclose(branch.tangent[:, 1], 1 / math.sqrt(5), rtol=1e-12)


def test_stepper_can_be_driven_manually_and_records_per_point_values():
    cont = Continuation(CUBIC, [-2.0], -3.0, lam_bounds=(-3.0, 3.0), record=lambda x, lam: {"x2": x[0] ** 2})
    assert cont.status == "running" and cont.n_points == 1
    for _ in range(5):
        assert cont.step() == ContinuationStatus.RUNNING
    branch = cont.branch()
    assert isinstance(branch, Branch) and branch.n_points == 6
    np.testing.assert_allclose(branch.record["x2"], branch.x[:, 0] ** 2)
    assert cont.lam == branch.lam[-1]
    with pytest.raises(ValueError):
        branch.lam[0] = 1.0  # read-only arrays


def test_callback_can_stop_the_continuation():
    seen = []

    def callback(k, x, lam):
        seen.append(k)
        return lam > 0.5

    branch = continuation(CIRCLE, [1.0], 0.0, callback=callback)
    assert branch.success and "callback" in branch.message
    assert seen == list(range(branch.n_points))
    assert branch.lam[-1] > 0.5 and np.all(branch.lam[:-1] <= 0.5)


# ---------------------------------------------------------------------------------------------
# sweep_or_continue
# ---------------------------------------------------------------------------------------------


def test_sweep_switches_to_arclength_only_at_the_folds_and_keeps_all_grid_solutions():
    lams = np.linspace(-3.0, 3.0, 61)
    branch = sweep_or_continue(CUBIC, [-2.0], lams)
    assert branch.success and "end of `lams`" in branch.message
    assert_branch_invariants(CUBIC, branch)
    kind = branch.step_kind
    # plain sweep up to the first fold and after the second one
    non_natural = np.nonzero((kind != "natural") & (kind != "start"))[0]
    first, last = non_natural[0], non_natural[-1]
    assert np.all(kind[1:first] == "natural") and np.all(kind[last + 1 :] == "natural")
    assert branch.lam[first - 1] >= 1.8 and branch.lam[last + 1] <= -1.8
    assert np.sum(kind == "natural") >= 90
    # arclength steps only near the folds: the middle branch is crossed with few points
    assert np.sum(kind == "arclength") < 30
    np.testing.assert_allclose(sorted(p.lam for p in branch.folds), [-2.0, 2.0], rtol=0, atol=1e-14)  # measured 0
    # grid points lie exactly on the grid values, ordered by arclength
    grid = branch.on_grid
    assert set(np.round(branch.lam[grid], 12)) == set(np.round(lams, 12))
    assert np.all(np.min(np.abs(branch.lam[grid][:, None] - lams[None, :]), axis=1) == 0.0)
    at_zero = branch.x[grid & (branch.lam == lams[30]), 0]
    np.testing.assert_allclose(at_zero, [-math.sqrt(3), 0.0, math.sqrt(3)], rtol=0, atol=5e-13)  # measured 4.8e-14
    # one solution per grid value outside the fold interval, three strictly inside
    for value in lams:
        count = np.sum(grid & (branch.lam == value))
        if abs(value) > 2.0 + 1e-9:
            assert count == 1
        elif abs(value) < 2.0 - 1e-9:
            assert count == 3
    assert np.all(np.diff(branch.x[:, 0]) > 0)  # ordered along the curve


def test_located_grid_points_are_solutions_to_round_off():
    # the grid values a continuation crosses are one fixed-λ Newton solve from the Hermite
    # prediction, a step past ftol (events._at_value, _settle): the closed-form roots of
    # x³ − 3x − λ to round-off, where Brent's corrections and the polish left 9.4e-12 (residual
    # 2.8e-11); at λ = ±2 the double root is conditioned by √(residual) (1.6e-8 for both)
    lams = np.linspace(-3.0, 3.0, 61)
    branch = sweep_or_continue(CUBIC, [-2.0], lams)
    located = branch.step_kind == "located"
    assert np.sum(located) == 41
    errors = []
    for x, lam in zip(branch.x[located], branch.lam[located]):
        roots = np.roots([1.0, 0.0, -3.0, -lam])
        errors.append(np.min(np.abs(roots[np.abs(roots.imag) < 1e-9].real - x[0])) if abs(abs(lam) - 2.0) > 0.15 else 0.0)
        assert abs(x[0] ** 3 - 3.0 * x[0] - lam) < 2e-15  # measured <= 2.2e-16
    assert max(errors) < 3e-15  # measured 3.3e-16


def test_a_test_function_that_jumps_is_located_at_the_jump():
    # no zero to interpolate: the location narrows the bracket by bisection and hands it to
    # Brent (events._Fallback), which ends at the jump (the value there is ±1, not small)
    branch = continuation(CIRCLE, [1.0], 0.0, test_functions={"jump": lambda x, lam, t, J: 1.0 if lam > 0.3 else -1.0})
    jumps = [p for p in branch.special_points if p.kind == "jump"]
    assert len(jumps) == 2 and all(p.located for p in jumps)
    np.testing.assert_allclose([p.lam for p in jumps], 0.3, rtol=0, atol=1e-14)  # measured 5.6e-17
    assert sorted(abs(p.data["value"]) for p in jumps) == [1.0, 1.0]
    assert [p.x[0] > 0 for p in jumps] == [True, False]


def test_sweep_without_fold_never_uses_arclength():
    lams = np.linspace(0.0, 2.0, 21)
    branch = sweep_or_continue(CUBIC, [2.0], lams)  # upper branch, no fold for λ >= 0
    assert branch.success and branch.n_points == lams.size
    assert np.all(branch.step_kind[1:] == "natural") and np.all(branch.on_grid)
    np.testing.assert_array_equal(branch.lam, lams)
    assert branch.n_failed_steps == 0


def test_sweep_downwards_turns_at_the_fold_and_ends_where_the_curve_leaves_the_grid():
    # upper branch swept downwards: the fold at λ = −2 turns the curve back; the continuation
    # then follows the middle branch until it leaves [min(lams), max(lams)] at λ = 1
    lams = np.linspace(1.0, -2.5, 36)
    branch = sweep_or_continue(CUBIC, [2.0], lams)
    assert branch.success and "lam_bounds[1]" in branch.message
    assert_branch_invariants(CUBIC, branch)
    assert len(branch.folds) == 1 and branch.folds[0].lam == pytest.approx(-2.0, abs=1e-14)  # measured 0
    x_mid = [r.real for r in np.roots([1, 0, -3, -1]) if abs(r) < 1][0]
    assert branch.lam[-1] == 1.0 and branch.x[-1, 0] == pytest.approx(x_mid, abs=1e-14)  # measured 0 (before 1.1e-12)
    assert branch.on_grid[-1]
    # grid values below the fold have no solution; those in (−2, 1] have two
    grid = branch.on_grid
    assert not np.any(grid & (branch.lam < -2.0))
    assert np.sum(grid & (branch.lam == lams[10])) == 2


# ---------------------------------------------------------------------------------------------
# errors and failures
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(ds=2.0, ds_max=1.0), "ds"),
        (dict(ds_min=0.0), "ds_min"),
        (dict(ds=-0.1), "ds"),
        (dict(ds_max=float("nan")), "ds_max"),
        (dict(grow=0.5), "grow"),
        (dict(shrink=1.0), "shrink"),
        (dict(target_iterations=0), "target_iterations"),
        (dict(max_halvings=-1), "max_halvings"),
        (dict(theta=0.0), "theta"),
        (dict(x_scale=(1.0, 0.0)), "x_scale"),
        (dict(max_angle=2.0), "max_angle"),
        (dict(newton={"ftol": 1e-8}), "newton"),
    ],
)
def test_bad_options_name_the_argument(kwargs, name):
    with pytest.raises((ValueError, TypeError), match=f"`{name}`"):
        PseudoArclength(**kwargs)


def test_bad_options_message_echoes_the_values():
    with pytest.raises(ValueError, match=r"ds_min=1e-08, ds=2.0, ds_max=1.0"):
        PseudoArclength(ds=2.0, ds_max=1.0)
    assert dataclasses.replace(PseudoArclength(), x_scale=[1.0, 2.0]).x_scale == (1.0, 2.0)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: continuation(CIRCLE, [1.0], 0.0, direction=2), "direction"),
        (lambda: continuation(CIRCLE, [1.0], 0.0, direction="forward"), "direction"),
        (lambda: continuation(CIRCLE, [1.0], 0.0, lam_bounds=(1.0, -1.0)), "lam_bounds"),
        (lambda: continuation(CIRCLE, [1.0], 2.0, lam_bounds=(-1.0, 1.0)), "lam0"),
        (lambda: continuation(CIRCLE, [[1.0]], 0.0), "x0"),
        (lambda: continuation(CIRCLE, [1.0], 0.0, max_points=0), "max_points"),
        (lambda: continuation(object(), [1.0], 0.0), "problem"),
        (lambda: continuation(CIRCLE, [1.0], 0.0, test_functions={"fold": lambda *a: 0.0}), "test_functions"),
        (lambda: continuation(CIRCLE, [1.0], 0.0, arclength=PseudoArclength(x_scale=(1.0, 1.0))), "x_scale"),
        (lambda: sweep_or_continue(CUBIC, [2.0], [0.0, 1.0, 0.5]), "lams"),
        (lambda: sweep_or_continue(CUBIC, [2.0], [0.0]), "lams"),
        (lambda: sweep_or_continue(CUBIC, [2.0], [0.0, 1.0], fold_threshold=1.5), "fold_threshold"),
        (lambda: ContinuationProblem(CUBIC.residual, None, CUBIC.dlam), "jacobian"),
    ],
)
def test_bad_arguments_name_the_argument(call, name):
    with pytest.raises((ValueError, TypeError), match=f"`{name}`"):
        call()


def test_wrong_residual_shape_is_reported():
    bad = ContinuationProblem(lambda x, lam: np.zeros(2), CIRCLE.jacobian, CIRCLE.dlam)
    with pytest.raises(ValueError, match=r"`problem.residual` returned shape \(2,\)"):
        continuation(bad, [1.0], 0.0)


def test_unsolvable_start_fails_and_never_reports_success():
    no_root = ContinuationProblem(
        lambda x, lam: np.array([x[0] ** 2 + 1.0 + lam**2]),
        lambda x, lam: np.array([[2.0 * x[0]]]),
        lambda x, lam: np.array([2.0 * lam]),
    )
    branch = continuation(no_root, [0.5], 0.0)
    assert branch.status == "failed" and not branch.success and branch.n_points == 0
    assert "start point" in branch.message
    with pytest.raises(ConvergenceError, match="start point") as info:
        continuation(no_root, [0.5], 0.0, throw=True)
    assert isinstance(info.value.result, Branch)


def test_branch_that_cannot_be_continued_fails_at_ds_min():
    # the residual is undefined (NaN) for λ > 0.5: every step beyond is rejected and halved
    def residual(x, lam):
        return np.array([x[0] - lam + (np.nan if lam > 0.5 else 0.0)])

    problem = ContinuationProblem(residual, lambda x, lam: np.eye(1), lambda x, lam: np.array([-1.0]))
    options = PseudoArclength(max_halvings=40)
    branch = continuation(problem, [0.0], 0.0, arclength=options)
    assert branch.status == ContinuationStatus.FAILED and not branch.success
    assert "ds_min" in branch.message
    assert branch.n_failed_steps > 10
    assert 0.5 - 1e-6 <= branch.lam[-1] <= 0.5
    with pytest.raises(ConvergenceError):
        continuation(problem, [0.0], 0.0, arclength=options, throw=True)
    with pytest.raises(ConvergenceError):
        sweep_or_continue(problem, [0.0], np.linspace(0.0, 1.0, 11), arclength=options, throw=True)
    cont = Continuation(problem, [0.0], 0.0, arclength=options)
    while cont.status == "running":
        cont.step()
    with pytest.raises(RuntimeError, match="failed"):
        cont.step()


def test_forced_corrector_step_is_a_newton_result_with_the_step_in_its_history():
    """The corrector's ``min_steps=1`` (the location of folds and grid values) takes one Newton
    step from a guess already below ``ftol`` and reports it as a NewtonResult: on the circle,
    1e-11 off at λ = 0.6 (‖R‖∞ = 2·0.8·1e-11), the step lands at round-off (quadratic: ~1e-22
    in exact arithmetic), 1e-11 long, counted in n_iter, n_fev and n_jev."""
    from hbcore.newton import NewtonResult

    cont = Continuation(CIRCLE, [0.8], 0.6)
    guess = np.array([0.8 + 1e-11, 0.6])
    t = np.array([0.0, 1.0])  # the hyperplane λ = 0.6 through the guess
    res = cont._correct(guess, t, 0.0, guess, min_steps=1)
    assert isinstance(res, NewtonResult) and res.success
    assert res.n_iter == 1 and res.n_fev == 2 and res.n_jev == 1
    assert res.residual_norms.shape == (2,) and res.step_norms.shape == (1,)
    assert res.residual_norms[0] == pytest.approx(1.6e-11, rel=5e-5)  # measured 1.60000901e-11 (+1e-22, 0.8 + 1e-11 rounded)
    assert res.residual_norms[1] <= 2e-16  # measured 0 (the round-off of 0.8² + 0.6² − 1 is at most 1.1e-16)
    assert res.step_norms[0] == pytest.approx(1e-11, rel=1e-6)  # measured 1.00000008e-11
    assert abs(res.x[0] - 0.8) <= 2e-16 and res.x[1] == 0.6
