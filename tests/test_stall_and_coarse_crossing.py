"""The stall test of Newton and the fold crossing on the coarse level (issue 23: a high-harmonic
sweep that never finished).

At Nh = 1000 on exact friction a failed point ran ~300 Newton steps through the retry ladder and
then a fold crossing that took 200 continuation points (190 s) without arriving; the ladder now
stops runs that crawl (``Newton(stall=)``, status ``STALLED``) and, in a multilevel sweep, the
crossing runs on the coarse level and is polished on the fine one (docs/benchmarks.md, section 5).
"""

import dataclasses

import numpy as np
import pytest

import hbcore
from hbcore.builtin import duffing
from hbcore.errors import ArgumentError
from hbcore.newton import STALL_WINDOW  # noqa: F401


def test_stall_test_stops_a_run_without_progress_after_its_window():
    """``x² + 1 = 0`` has no real root: Newton wanders above its best residual (1.0004, step 3)."""
    fun, jac = (lambda x: x**2 + 1), (lambda x: np.diag(2 * x))
    x0 = np.array([0.3])
    off = hbcore.newton(fun, x0, jac=jac)  # a bare call: 'auto' is off
    on = hbcore.newton(fun, x0, jac=jac, options=hbcore.Newton(stall=True))
    assert off.status.name == "MAX_ITER" and off.n_iter == 50
    best = int(np.argmin(on.residual_norms))
    assert on.status.name == "STALLED" and not on.success and on.n_iter == best + 25  # window max(20, 50 // 2)
    np.testing.assert_array_equal(on.residual_norms, off.residual_norms[: on.n_iter + 1])  # same iterates


def test_stall_test_counts_only_plateaus():
    from hbcore.newton import _stalled

    opt = hbcore.Newton(max_iter=50)  # plateau window max(20, 25) = 25
    crawl = [0.95 ** k for k in range(41)]  # slow but steady: never stalled (semi-smooth runs
    assert not _stalled(crawl, 40, opt)     # crawl and then converge superlinearly)
    flat = [1.0, 0.5] + [0.5] * 25  # best 0.5 at step 1, nothing better in the 25 steps since
    assert not _stalled(flat[:-1], 25, opt) and _stalled(flat, 26, opt)
    bounce = [1.0, 0.1] + [0.2, 0.3] * 13  # uphill steps after a best: stalled at the window
    assert _stalled(bounce[:27], 26, opt)
    assert not _stalled(bounce[:27], 26, hbcore.Newton(max_iter=60))  # window 30


@pytest.mark.parametrize("bad", ["yes", 1, None, "AUTO"])
def test_stall_option_is_validated(bad):
    with pytest.raises(ArgumentError, match="`stall` must be 'auto', True or False"):
        hbcore.Newton(stall=bad)


def test_stalled_is_a_point_status():
    assert hbcore.Status.of(hbcore.NewtonStatus.STALLED) is hbcore.Status.STALLED
    assert not hbcore.Status.STALLED.ok


def test_fold_crossing_runs_on_the_coarse_level_and_lands_on_the_plain_sweep(monkeypatch):
    import hbcore.analysis.sweep as sweep

    monkeypatch.setattr(sweep, "COARSE_CROSSING_HARMONICS", 16)  # 128 by default: a small case here
    system = duffing(zeta=0.02, k3=0.1, force=0.15)  # hardening: folds near 1.28 (up) and 1.10
    omegas = np.linspace(0.8, 2.0, 61)
    basis = hbcore.FourierBasis(16)
    plain = hbcore.frequency_response(system, omegas, basis, multilevel=False)
    multi = hbcore.frequency_response(system, omegas, basis, multilevel=True)  # coarse: 4 harmonics
    assert plain.success and multi.success
    assert np.array_equal(plain.jumped, multi.jumped) and plain.jumped.sum() == 1
    # every state the same to the Newton tolerance (measured 1.1e-10)
    assert np.abs(plain.coefficients - multi.coefficients).max() < 1e-9
    i = int(np.flatnonzero(multi.crossings)[0])
    assert multi.coarse_iterations[i] >= 20  # the crossing's continuation steps, on the coarse level
    folds_p = sorted(p.omega for p in plain.special_points if p.kind == "fold")
    folds_m = sorted(p.omega for p in multi.special_points if p.kind == "fold")
    assert len(folds_p) == len(folds_m) == 2
    # located on 4 harmonics: within 1e-5 of the fine folds (measured 2.4e-6 and 3e-8)
    assert np.max(np.abs(np.subtract(folds_p, folds_m))) < 1e-5
    for p in multi.special_points:  # the coarse level's coefficients, padded to the sweep's basis
        assert p.coefficients.shape == (1, basis.n_coef)
        assert np.all(p.coefficients[:, 2 * 4 + 1:] == 0.0)
    monkeypatch.setattr(sweep, "COARSE_CROSSING_HARMONICS", 17)  # below it: the fine crossing
    fine = hbcore.frequency_response(system, omegas, basis, multilevel=True)
    assert sorted(p.omega for p in fine.special_points if p.kind == "fold") == pytest.approx(folds_p, abs=1e-9)


def test_sweep_ladder_turns_the_stall_test_on_unless_told():
    from hbcore.analysis.sweep import PointSolver

    problem = hbcore.HBProblem(duffing(), hbcore.FourierBasis(3))
    assert PointSolver(problem, hbcore.Newton()).options.stall is True
    assert PointSolver(problem, hbcore.Newton(stall=False)).options.stall is False
    assert dataclasses.replace(hbcore.Newton(), stall=True).stall is True


def test_stall_test_is_lenient_on_plateaus_that_semi_smooth_runs_end_by_a_jump():
    from hbcore.newton import _stalled

    # the shape measured on exact friction at Nh = 1000, Ω = 0.7: a fast start, then 30 steps at
    # 2e-5 (it converged by a jump at step 82 with max_iter 300)
    norms = [1e-3 * 0.5 ** k for k in range(6)] + [2e-5] * 30
    n = len(norms) - 1
    assert not _stalled(norms, n, hbcore.Newton(max_iter=300))  # plateau window 150
    assert _stalled(norms, n, hbcore.Newton(max_iter=50))  # window 25: it could not end by 50


def test_a_crawling_semi_smooth_run_is_not_stopped():
    """Exact (DLFT) friction, Nh = 50, from zero: 20 steps crawl from 1 to 0.03 (the rate of a
    failing run), then superlinear convergence at step 30; the stall test leaves it alone."""
    pytest.importorskip("hbcore_coulomb_pwm")
    from hbcore_coulomb_pwm import model

    load = model.make_load("pwm_exact", Q=0.6, alpha=0.8)
    b = hbcore.FourierBasis(50)
    sol = hbcore.solve(model.torsional_oscillator(load), 0.45, b, x0=np.zeros(b.n_coef))
    assert sol.success and sol.n_iter == 30


@pytest.mark.slow
def test_exact_friction_sweep_at_1000_harmonics_finishes():
    """The issue's case: the exact law at Nh = 1000 with the default options (docs/benchmarks.md
    states its time: 33 s CPU for 20 points at load 11, of which Ω = 0.7 fails honestly; it never finished
    before)."""
    pytest.importorskip("hbcore_coulomb_pwm")
    from hbcore_coulomb_pwm import loads, model

    system = model.torsional_oscillator(loads.FourierLoad.pwm(0.6, 0.8, 0.0, 50), zeta=0.07, friction="exact")
    fr = hbcore.frequency_response(system, np.linspace(0.1, 2.0, 20), hbcore.FourierBasis(1000))
    assert fr.converged.sum() >= 19
    assert all(s.name in ("CONVERGED", "STALLED", "MAX_ITER") for s in fr.point_status)
