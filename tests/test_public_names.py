"""Public names no other test called, each checked against something that could be wrong.

Closed forms (linear oscillator: amplitude, Floquet multipliers e^{λT}), an independent
high-order solution for truncation estimates, finite differences for the time-domain Jacobian,
the convergence order of Newton, and the run files for scene results.
"""

import json
import os

import numpy as np
import pytest

import hbcore

C, K, F = 0.1, 1.0, 1.0


def linear(c=C):
    return hbcore.System(1.0, c, K, forcing={"sin": {1: F}})


def linear_rms(omega, c=C):
    return F / (np.sqrt(2) * abs(K - omega**2 + 1j * c * omega))


def duffing():
    return hbcore.System(1.0, 0.05, 1.0, forcing={"cos": {1: 0.18}}, nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])


# ------------------------------------------------------------------ newton, NewtonResult, NewtonStatus
def test_newton_converges_quadratically_to_sqrt2():
    r = hbcore.newton(lambda x: x**2 - 2, np.array([1.0]), jac=lambda x: np.diag(2 * x),
                      options=hbcore.Newton(ftol=1e-14))
    assert isinstance(r, hbcore.NewtonResult) and r.success and r.status is hbcore.NewtonStatus.CONVERGED
    assert r.x[0] == pytest.approx(np.sqrt(2), rel=1e-15)
    res = np.asarray(r.residual_norms)
    res = res[res > 1e-10]  # above rounding
    # e_{k+1} = e_k² / (2 x_k): the residual r = x² − 2 ≈ 2√2 e obeys r_{k+1} ≈ r_k² / 8
    assert res.size >= 4
    ratios = res[2:] / res[1:-1] ** 2
    assert np.all((ratios > 0.05) & (ratios < 0.2)), ratios
    assert r.n_fev >= r.n_iter and r.n_jev >= r.n_iter


@pytest.mark.parametrize("fun, jac, x0, status", [
    (lambda x: x**2 + 1, lambda x: np.diag(2 * x), [0.3], {"MAX_ITER", "STAGNATED", "LINE_SEARCH", "SINGULAR"}),  # no root
    (lambda x: x**2 - 2, lambda x: np.zeros((1, 1)), [1.0], {"SINGULAR"}),
    (lambda x: np.array([np.nan]), lambda x: np.eye(1), [1.0], {"NONFINITE"}),
])
def test_newton_failures_carry_a_status_and_message(fun, jac, x0, status):
    r = hbcore.newton(fun, np.array(x0), jac=jac, options=hbcore.Newton(max_iter=30))
    assert not r.success and r.status.name in status and r.message
    assert isinstance(r.status, hbcore.NewtonStatus) and r.status.value  # the enum explains itself
    with pytest.raises(hbcore.ConvergenceError):
        hbcore.newton(fun, np.array(x0), jac=jac, options=hbcore.Newton(max_iter=30), throw=True)


# ------------------------------------------------------------------ simulate -> TimeSolution, TimeDomainModel
def test_time_solution_of_the_linear_oscillator_is_the_closed_form():
    ts = hbcore.simulate(linear(), 0.8)
    assert isinstance(ts, hbcore.TimeSolution) and ts.success
    H = 1.0 / (K - 0.64 + 1j * C * 0.8)  # x = Im(F H e^{iΩτ})
    x = np.ravel(ts.x)  # one DOF
    np.testing.assert_allclose(x, (F * H * np.exp(1j * 0.8 * ts.tau)).imag, atol=5e-10)  # measured 9e-11
    assert np.sqrt(np.mean(x**2)) == pytest.approx(linear_rms(0.8), rel=5e-9)  # one period, no end point


def test_time_domain_model_rhs_and_jacobian():
    s = hbcore.System(1.0, 0.05, 1.0, forcing={"cos": {1: 0.18}}, nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    model = hbcore.TimeDomainModel(s, 1.3)
    assert model.period == pytest.approx(2 * np.pi / 1.3)
    y, tau = np.array([0.7, -0.2]), 0.4
    x, v = y
    expected = [v, 0.18 * np.cos(1.3 * tau) - 0.05 * v - 1.0 * x - 0.1 * x**3]
    np.testing.assert_allclose(model.rhs(tau, y), expected, rtol=1e-13)
    h = 1e-6
    fd = np.column_stack([(model.rhs(tau, y + h * e) - model.rhs(tau, y - h * e)) / (2 * h) for e in np.eye(2)])
    np.testing.assert_allclose(model.jac(tau, y), fd, atol=1e-8)


# ------------------------------------------------------------------ floquet, FloquetResult, STABILITY_METHODS
@pytest.mark.parametrize("method", ["hill", "monodromy"])
def test_floquet_multipliers_of_the_linear_oscillator(method):
    assert {"hill", "monodromy"} <= set(hbcore.STABILITY_METHODS)
    assert issubclass(hbcore.STABILITY_METHODS[method], hbcore.StabilityMethod)
    omega = 0.8
    sol = hbcore.solve(linear(), omega, hbcore.FourierBasis(4))
    fl = hbcore.floquet(sol.problem, sol.coefficients, omega, method=method)
    assert isinstance(fl, hbcore.FloquetResult) and fl.success and fl.stable and fl.n_unstable == 0
    T = 2 * np.pi / omega
    lam = -C / 2 + 1j * np.sqrt(K - C**2 / 4)
    exact = np.sort_complex(np.exp(np.array([lam, np.conj(lam)]) * T))
    np.testing.assert_allclose(np.sort_complex(fl.multipliers), exact, atol=5e-14)  # measured ≤ 4e-15
    assert fl.period == pytest.approx(T)


# ------------------------------------------------------------------ truncation estimates
def test_estimate_errors_bound_the_true_truncation_error():
    s = duffing()
    omegas = np.array([0.9, 1.1, 1.3])
    fr = hbcore.frequency_response(s, omegas, hbcore.FourierBasis(4))
    est = hbcore.estimate_errors(fr)
    assert isinstance(est, hbcore.ErrorEstimate) and est.success and est.value.shape == omegas.shape
    assert est.levels == (4, 2, 1)
    np.testing.assert_allclose(est.relative, est.value / np.abs(fr.rms), rtol=1e-12)
    for i in range(omegas.size):
        one = hbcore.estimate_error(fr.solution(i))  # the per-point estimate is the same number
        assert est.value[i] == pytest.approx(one.value, rel=1e-6)
        true = abs(fr.rms[i] - hbcore.solve(s, omegas[i], hbcore.FourierBasis(32), x0=fr.solution(i)).rms)
        # an upper bound (measured: 3e-4, 1e-2, 3e-7 against true 4e-9, 3e-6, 1e-14 at Nh = 4)
        assert true <= est.value[i], (omegas[i], true, est.value[i])


def test_solve_adaptive_meets_its_tolerance():
    s = duffing()
    a = hbcore.solve_adaptive(s, 1.2, rtol=1e-6)
    assert isinstance(a, hbcore.AdaptiveSolution) and a.success
    ref = hbcore.solve(s, 1.2, hbcore.FourierBasis(64), x0=a.solution).rms
    assert abs(a.solution.rms - ref) <= 1e-6 * ref
    assert a.n_harmonics in a.ladder and a.n_harmonics < 64 and a.estimate <= 1e-6 * ref
    r = hbcore.adaptive_response(s, [0.9, 1.2], rtol=1e-6)
    assert isinstance(r, hbcore.AdaptiveResponse) and r.converged.all()
    assert r.rms[1] == pytest.approx(a.solution.rms, rel=1e-6)


# ------------------------------------------------------------------ ResponseMap
def _row(c):
    return linear(c)


def test_response_map_rows_are_closed_forms():
    omegas = np.array([0.5, 0.9, 1.4])
    m = hbcore.response_map(_row, [0.1, 0.3], omegas, hbcore.FourierBasis(2))
    assert isinstance(m, hbcore.ResponseMap) and m.success and m.shape == (2, 3) and len(m) == 2
    for i, c in enumerate(m.rows):
        np.testing.assert_allclose(m.rms[i], linear_rms(omegas, c), rtol=1e-12)
        fr, seconds = m[i]
        np.testing.assert_allclose(fr.rms, m.rms[i]) and seconds > 0
    assert m.time_per_point == pytest.approx(m.wall_time / 6)
    assert [float(t) for _, t in m] == list(m.row_times)


# ------------------------------------------------------------------ continue_response -> ResponseBranch
def test_response_branch_folds_are_special_points_with_multiplier_one():
    br = hbcore.continue_response(duffing(), (0.5, 2.5), hbcore.FourierBasis(5), stability="hill")
    assert isinstance(br, hbcore.ResponseBranch) and br.success
    assert len(br.folds) == 2
    for p in br.folds:
        assert isinstance(p, hbcore.ResponseSpecialPoint) and p.kind == "fold" and p.located
        assert abs(p.multiplier - 1.0) < 1e-8 and p.stability_change
        # the branch changes stability exactly at the fold's bracket
        assert br.stable[p.index] != br.stable[p.index + 1]


# ------------------------------------------------------------------ plugins, scenes
def test_get_plugin_manager_is_one_manager_built_from_the_environment(monkeypatch):
    from hbcore import plugins

    monkeypatch.setattr(plugins, "_GLOBAL", None)
    monkeypatch.setenv("HBCORE_LOAD_PLUGINS", "0")
    pm = hbcore.get_plugin_manager()
    assert hbcore.get_plugin_manager() is pm
    assert [n for n, _ in pm.list_name_plugin()] == list(plugins.BUILTIN_PLUGINS)
    assert hbcore.get_registry("scenes") == hbcore.get_registry("scenes", pm)


def test_scene_result_names_the_published_run(tmp_path):
    scene = hbcore.get_registry("scenes", hbcore.make_plugin_manager(load_entrypoints=False))["duffing"]()
    res = scene.run(tmp_path, {"n_omega": "3", "n_harmonics": "2"}, progress=False)
    assert isinstance(res, hbcore.SceneResult) and res.parameters["n_omega"] == 3
    assert [os.path.basename(f) for f in res.files][-1] == "duffing.manifest.json"
    manifest = json.loads((tmp_path / "duffing.manifest.json").read_text())
    assert manifest["run_id"] == res.run_id == res.metadata["run_id"]
    assert all(os.path.exists(f) for f in res.files)
    (tmp_path / "a_file").write_text("")
    with pytest.raises(hbcore.OutputError, match=r"`out_dir`.*not a directory"):
        scene.run(tmp_path / "a_file", {"n_omega": "3"})


# ------------------------------------------------------------------ the top level and the sub-namespaces
def test_top_level_is_small_and_every_other_name_has_one_spelling_that_works():
    assert len(hbcore.__all__) <= 40 and len(set(hbcore.__all__)) == len(hbcore.__all__)
    assert not set(hbcore.__all__) & set(hbcore.ELSEWHERE)
    for name, spelling in hbcore.ELSEWHERE.items():
        obj = hbcore  # the spelling to use, read as written after `import hbcore` alone
        for part in spelling.split(".")[1:]:
            obj = getattr(obj, part)
        # ... reaches the very object the old top-level name still gives
        assert obj is getattr(hbcore, name), (name, spelling)
    # the 109 names of the top level before the sub-namespaces, every one still importing from it
    # + the orbit contract and the verbs added since (their result types live in their sub-namespace)
    assert len((set(hbcore.__all__) | set(hbcore.ELSEWHERE)) - {"OrbitProblem", "bifurcation_curve",
                                                                "linear_response", "nonlinear_mode"}) == 109
    from hbcore import Hill, NewtonResult, TorusResponse, sweep_or_continue  # noqa: F401
    assert hbcore.solvers.newton is hbcore.newton and hbcore.Hill is hbcore.stability.Hill
