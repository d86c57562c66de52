"""One status type and one curve interface across every curve result (issue 12, item 7).

The same Duffing sweep read through every curve type gives the same rms and status; on every
curve type the measures are NaN exactly where a point is not an answer; every type has the
whole interface (and ``table``/``to_csv`` round-trip); old status spellings still compare equal.
"""

import csv

import numpy as np
import pytest

import hbcore
from hbcore.curves import INTERFACE, RESPONSE_INTERFACE
from hbcore.status import Status

BASIS = hbcore.FourierBasis(9)


def duffing(c=0.02, k3=0.1, force=0.2):
    """x'' + c x' + x + k3 x³ = force cos Ωt (issue 12's sweep at the defaults)."""
    return hbcore.System(mass=1.0, damping=c, stiffness=1.0, forcing={"cos": {1: force}},
                         nonlinearities=[hbcore.Nonlinearity("k3*x**3", params={"k3": k3})])


def duffing_row(c):
    return duffing(c=c)


def cubic_row(k3):
    return duffing(k3=k3)


#: One state per frequency here (below the lower fold Ω = 1.12758 of the issue's Duffing).
SINGLE = np.linspace(0.5, 1.05, 12)


def _ok(curve):
    return np.array([s.ok for s in np.ravel(curve.point_status)]).reshape(np.shape(curve.converged))


def _check_nan_rule(curve):
    """Every measure NaN exactly where the point is not an answer (one DOF: rms has the point shape)."""
    ok = _ok(curve)
    for name in ("rms", "rms_ac"):
        y = np.asarray(getattr(curve, name), dtype=float)
        assert y.shape == ok.shape, (type(curve).__name__, name, y.shape)
        np.testing.assert_array_equal(np.isnan(y), ~ok, err_msg=f"{type(curve).__name__}.{name}")


def _check_interface(curve, tmp_path, members=RESPONSE_INTERFACE):
    assert isinstance(curve, hbcore.Curve)
    missing = [m for m in members if not hasattr(curve, m)]
    assert not missing, f"{type(curve).__name__} lacks {missing}"
    ps = curve.point_status
    assert ps.dtype == object and ps.shape == np.shape(curve.converged) and not ps.flags.writeable
    assert all(isinstance(s, Status) for s in np.ravel(ps))
    assert isinstance(curve.curve_status, Status)
    assert curve.success == (curve.curve_status is Status.CONVERGED)
    assert np.shape(curve.n_iter) == np.shape(curve.converged)
    assert np.asarray(curve.values).shape[0] == np.shape(curve.converged)[-1]
    rows = curve.table()
    assert len(rows) == curve.n_points
    path = curve.to_csv(tmp_path / f"{type(curve).__name__}.csv")
    with open(path, newline="") as fh:
        read = list(csv.DictReader(fh))
    assert len(read) == curve.n_points and list(read[0]) == list(rows[0])
    assert [r["status"] for r in read] == [str(s) for s in np.ravel(ps)]
    return read


def test_the_same_sweep_reads_the_same_through_every_curve_type(tmp_path):
    system = duffing()
    fr = hbcore.frequency_response(system, SINGLE, BASIS)
    br = hbcore.continue_response(system, SINGLE, BASIS, mode="auto", stability="hill")
    grid = br.on_grid
    mp = hbcore.response_map(duffing_row, [0.02], SINGLE, BASIS)
    ss = hbcore.steady_states(system, SINGLE, BASIS)
    ad = hbcore.adaptive_response(system, SINGLE, rtol=1e-9, n_min=4, n_max=32)
    assert fr.curve_status is br.curve_status is mp.curve_status is ss.curve_status is Status.CONVERGED
    # the grid points of the continuation are the sweep's states (one state per Ω here)
    np.testing.assert_allclose(br.values[grid], SINGLE, rtol=0, atol=1e-12)
    np.testing.assert_allclose(br.rms[grid], fr.rms, rtol=1e-8)
    np.testing.assert_array_equal(mp.rms[0], fr.rms)              # the map's row *is* the sweep
    np.testing.assert_array_equal(mp.point_status[0], fr.point_status)
    np.testing.assert_allclose(ss.up.rms, fr.rms, rtol=1e-10)
    np.testing.assert_allclose(ss.branches[0].rms[ss.branches[0].on_grid], fr.rms, rtol=1e-8)
    # harmonics chosen per point to 1e-9 of the rms: the same numbers as Nh = 9 (resolved here)
    np.testing.assert_allclose(ad.rms, fr.rms, rtol=5e-10)  # measured 4.7e-11
    # the generic Branch under the ResponseBranch: same points, norm of the same coefficients
    np.testing.assert_array_equal(br.branch.values, br.values)
    np.testing.assert_allclose(br.branch.norm, np.linalg.norm(br.coefficients.reshape(br.n_points, -1), axis=1))
    for curve in (fr, br, mp, ad):
        assert all(s is Status.CONVERGED for s in np.ravel(curve.point_status))
        read = _check_interface(curve, tmp_path)
        assert all(r["status"] == "CONVERGED" for r in read)
    _check_interface(br.branch, tmp_path, INTERFACE)
    # the continuation computed stability: stable everywhere below the fold, in the table too
    assert br.stable.all() and all(r["stable"] is True for r in br.table())
    assert fr.stable is None and br.branch.stable is None


def test_unconverged_points_are_nan_on_every_curve_type(tmp_path):
    # the Duffing swept without fold following (Nh = 5, a coarse grid: failures are the
    # expensive part): every point past the upper fold Ω ≈ 1.82 fails
    omegas = np.linspace(1.0, 2.2, 13)
    fr = hbcore.frequency_response(duffing(), omegas, hbcore.FourierBasis(5), folds="ignore")
    bad = ~_ok(fr)
    assert np.array_equal(bad, omegas > 1.82) and fr.curve_status is Status.PARTIAL and not fr.success
    assert {str(s) for s in np.asarray(fr.point_status)[bad]} <= {"MAX_ITER", "STAGNATED", "LINE_SEARCH", "SINGULAR", "STALLED"}
    _check_nan_rule(fr)
    assert np.isfinite(fr.raw_coefficients[bad]).all()  # the iterates are kept apart, for diagnosis
    # a map with a failing row: one Newton step solves the linear row (k3 = 0) from its linear
    # start, not the cubic one
    mp = hbcore.response_map(cubic_row, [0.0, 0.1], np.linspace(0.5, 1.6, 12), BASIS,
                             newton=hbcore.Newton(max_iter=1))
    assert mp.curve_status is Status.PARTIAL and mp.status == "PARTIAL"
    np.testing.assert_array_equal(_ok(mp), np.repeat([[True], [False]], 12, axis=1))
    _check_nan_rule(mp)
    # adaptive harmonics: a level that fails leaves NaN; a point that only missed rtol keeps its value
    ad = hbcore.adaptive_response(duffing(k3=2.0, force=0.5), np.linspace(0.8, 1.8, 6), rtol=1e-3, n_min=2,
                                  n_max=8, newton=hbcore.Newton(max_iter=3))
    assert (~_ok(ad)).any(), ad.status
    _check_nan_rule(ad)
    # the torus: a point with Ω1 = Ω2 is no torus (EQUAL_FREQUENCIES), failed solves are NaN too
    tor = duffing(c=0.2).replace(forcing={"cos": {(1, 0): 0.3, (0, 1): 0.3}})
    tr = hbcore.quasiperiodic_response(tor, np.array([0.8, np.sqrt(2.0), 1.0, 1.2]), np.sqrt(2.0),
                                       hbcore.TorusBasis(3), newton=hbcore.Newton(max_iter=1))
    assert tr.status[1] == "EQUAL_FREQUENCIES" and tr.parameter == "omega1"
    assert (~_ok(tr)).sum() >= 2
    _check_nan_rule(tr)
    failed = np.nonzero(~_ok(tr) & (np.arange(4) != 1))[0]
    assert failed.size and np.isnan(tr.coefficients[~_ok(tr)]).all() and np.isfinite(tr.raw_coefficients[failed]).all()
    for curve in (fr, mp, ad, tr):
        _check_interface(curve, tmp_path)
    # continuations keep converged points only: nothing NaN, everything CONVERGED
    br = hbcore.continue_response(duffing(), (0.5, 2.5), BASIS)
    cyc = _van_der_pol_branch()
    for curve in (br, cyc):
        assert _ok(curve).all()
        _check_nan_rule(curve)
        _check_interface(curve, tmp_path)
    assert cyc.curve_status is Status.CONVERGED and cyc.parameter == "c"


def test_an_adaptive_sweep_is_a_frequency_response_padded_into_its_largest_basis():
    """adaptive_response returns a FrequencyResponse (hbcore.AdaptiveResponse is that class): every
    point zero-padded into the largest level used, which changes no measure (bit for bit here), the
    per-point levels obey the ladder's stopping rule, and plain sweeps have the same fields."""
    system = duffing()
    ad = hbcore.adaptive_response(system, SINGLE, rtol=1e-9, n_min=4, n_max=32)
    assert hbcore.AdaptiveResponse is hbcore.FrequencyResponse and type(ad) is hbcore.FrequencyResponse
    assert isinstance(ad, hbcore.AdaptiveResponse) and isinstance(ad, hbcore.Curve)
    nh = ad.n_harmonics
    assert set(nh.tolist()) == {16, 32} and ad.basis.n_harmonics == 32 and ad.coefficients.shape == (12, 1, 65)
    assert "Nh=16..32 per point" in repr(ad)
    for i, sol in enumerate(ad.solutions):
        assert sol.basis.n_harmonics == nh[i]
        # zero-padding: the same coefficients, zeros above the point's level, the same rms exactly
        n_coef = sol.basis.n_coef
        np.testing.assert_array_equal(ad.coefficients[i, :, :n_coef], sol.coefficients)
        assert not ad.coefficients[i, :, n_coef:].any()
        assert ad.rms[i] == sol.rms and ad.rms_ac[i] == sol.rms_ac
        assert ad.solution(i).rms == sol.rms and ad.amplitudes[i, :nh[i] + 1].tolist() == list(sol.amplitudes)
    # independent solves at every level: the rms at the chosen level, and the stopping rule
    # (estimate of the module docstring from the last three levels <= rtol·rms; the closest call
    # here is 1.065x the threshold at Ω = 0.8, where the rule climbs to 32)
    for i, om in enumerate(SINGLE):
        r = {n: hbcore.solve(system, om, hbcore.FourierBasis(n)).rms for n in (4, 8, 16, 32)}
        e16 = hbcore.accuracy.SAFETY * max(abs(r[16] - r[8]), 0.5 * abs(r[8] - r[4]))
        assert nh[i] == (16 if e16 <= 1e-9 * r[16] else 32), (om, e16 / r[16])
        assert ad.rms[i] == pytest.approx(r[nh[i]], rel=1e-9)
        assert ad.estimate[i] <= 1e-9 * ad.rms[i]
    # a plain sweep has the same fields: one level everywhere, no estimates or per-level solutions
    fr = hbcore.frequency_response(system, SINGLE, BASIS)
    assert fr.n_harmonics.tolist() == [9] * 12 and fr.estimate is None and fr.solutions is None
    # the export: an adaptive sweep's table carries its levels and estimates, a plain one's does not
    rows = ad.table()
    assert [r["n_harmonics"] for r in rows] == nh.tolist() and [r["estimate"] for r in rows] == ad.estimate.tolist()
    assert "n_harmonics" not in fr.table()[0] and list(fr.table()[0]) == list(rows[0])[:-2]
    # multi-DOF: one rms per DOF, as on every sweep (the old AdaptiveResponse kept the largest)
    chain = hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.array([[2.0, -1.0], [-1.0, 2.0]]),
                          forcing={"cos": {1: [0.3, 0.0]}},
                          nonlinearities=[hbcore.Nonlinearity("0.5*x**3", direction=[1.0, 0.0])])
    two = hbcore.adaptive_response(chain, np.linspace(0.6, 1.8, 7), rtol=1e-6, n_min=3, n_max=24)
    assert two.rms.shape == (7, 2) and len(set(two.n_harmonics.tolist())) == 2
    for i, sol in enumerate(two.solutions):
        np.testing.assert_array_equal(two.rms[i], sol.rms)


def test_an_adaptive_sweep_follows_the_curve_through_the_folds():
    """The issue's Duffing swept up over Ω 0.5-2.5: the lowest level is the fold-following sweep, so
    every point is an answer on the branch frequency_response (Nh = 9) lands on, the jump past the
    upper fold included; without it the 7 points past the fold fail, as frequency_response's did."""
    omegas = np.linspace(0.5, 2.5, 21)
    ad = hbcore.adaptive_response(duffing(), omegas, rtol=1e-8, n_min=3, n_max=48)
    fr = hbcore.frequency_response(duffing(), omegas, BASIS)
    assert ad.status == "CONVERGED" and _ok(ad).all() and sorted(set(ad.n_harmonics.tolist())) == [12, 24, 48]
    np.testing.assert_allclose(ad.rms, fr.rms, rtol=1e-9)  # measured 2.3e-11: the same state at every Ω
    # the lowest level is that sweep on Nh = 3: its steps are in the counts, the finer levels add theirs
    low = hbcore.frequency_response(duffing(), omegas, hbcore.FourierBasis(3), multilevel=False)
    assert ad.jumped.tolist() == low.jumped.tolist() and (ad.iterations > low.iterations).all()
    assert ad.jumped.tolist() == fr.jumped.tolist() and ad.jumped.sum() == 1 and omegas[ad.jumped][0] == pytest.approx(1.9)
    # the folds passed, located on the lowest level (Nh = 3: 5.5e-6 from Nh = 9's), on the sweep's basis
    np.testing.assert_allclose([p.value for p in ad.folds], [p.value for p in fr.folds], rtol=1e-5)
    assert all(p.coefficients.shape == (1, ad.basis.n_coef) for p in ad.folds) and "located at Nh = 3" in ad.message
    plain = hbcore.adaptive_response(duffing(), omegas, rtol=1e-8, n_min=3, n_max=48, folds="ignore")
    lost = ~_ok(plain)
    assert lost.tolist() == (omegas > 1.82).tolist() and plain.jumped is None
    assert {str(s) for s in np.asarray(plain.status)[lost]} == {"FAILED"} and np.isnan(plain.rms[lost]).all()
    with pytest.raises(hbcore.ArgumentError, match=r"`folds` must be one of \[.follow., .ignore.\], got .yes."):
        hbcore.adaptive_response(duffing(), omegas, folds="yes")


def test_a_limit_cycle_branch_is_a_response_branch_whose_frequency_is_free():
    """continue_limit_cycle returns a ResponseBranch (hbcore.CycleBranch is that class) with the
    cycle's ω per point.  x'' − (1 − c x²)x' + x: x → x/√c maps the cycles onto each other, so ω is
    the same for every c and rms·√c is constant: both read through the merged type, against the
    generic branch underneath and a direct limit_cycle solve."""
    cyc = _van_der_pol_branch()
    assert hbcore.CycleBranch is hbcore.ResponseBranch and type(cyc) is hbcore.ResponseBranch
    assert isinstance(cyc, hbcore.CycleBranch) and cyc.free_frequency and cyc.success
    br = hbcore.continue_response(duffing(), (0.5, 1.0), BASIS)
    assert not br.free_frequency
    # the old CycleBranch attributes, from the generic branch's unknowns x = (a, ω)
    x = cyc.branch.x
    np.testing.assert_array_equal(cyc.lam, cyc.branch.lam)
    np.testing.assert_array_equal(cyc.values, cyc.lam)
    np.testing.assert_array_equal(cyc.omega, x[:, -1])
    np.testing.assert_array_equal(cyc.coefficients.reshape(len(cyc), -1), x[:, :-1])
    np.testing.assert_array_equal(cyc.n_iter, cyc.branch.newton_iterations)
    np.testing.assert_allclose(cyc.period, 2 * np.pi / cyc.omega, rtol=1e-15)
    assert cyc.lam[0] == 1.0 and cyc.lam[-1] == pytest.approx(2.0, abs=1e-12) and len(cyc) > 5
    # the invariants of the scaling: one ω, rms ∝ 1/√c, the direct solve at c = 1
    direct = hbcore.limit_cycle(hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0,
                                              nonlinearities=[hbcore.Nonlinearity("x**2*v")]), 1.0,
                                hbcore.FourierBasis(7), amplitude=2.0)
    assert np.ptp(cyc.omega) < 1e-9 and abs(cyc.omega[0] - direct.omega) < 1e-10
    np.testing.assert_allclose(cyc.rms * np.sqrt(cyc.lam), direct.rms, rtol=1e-9)
    np.testing.assert_allclose(cyc.amplitudes[:, 1] * np.sqrt(cyc.lam), direct.amplitudes[1], rtol=1e-9)
    assert "limit cycles" in repr(cyc)
    with pytest.raises(ValueError, match="no problem family"):
        cyc.problem(0)


def test_a_cycle_fold_reads_as_a_response_special_point_and_as_the_generic_one():
    """x'' − (μ + x² − x⁴)x' + x: averaging puts the fold of cycles at μ = −1/8, amplitude 1."""
    def family(mu):
        return hbcore.System(mass=1.0, damping=-mu, stiffness=1.0,
                             nonlinearities=[hbcore.Nonlinearity("(-x**2 + x**4)*v")])

    (h,) = hbcore.find_hopf(family(0.0), (-0.5, 0.5), family)
    lam, sol = hbcore.hopf_cycle(family(0.0), h, family, amplitude=0.2, basis=hbcore.FourierBasis(15))
    cyc = hbcore.continue_limit_cycle(family(lam), sol, (-0.5, 0.3), family, lam0=lam, direction=-1,
                                      arclength=hbcore.PseudoArclength(ds=0.05, ds_max=0.1))
    assert cyc.parameter == "family"
    (fold,) = cyc.folds
    (raw,) = cyc.branch.special_points
    assert isinstance(fold, hbcore.ResponseSpecialPoint) and fold.raw is raw and fold.located
    assert fold.lam == fold.value == raw.lam and fold.x is raw.x and fold.data is raw.data
    assert fold.omega == raw.x[-1] and fold.index == raw.index
    np.testing.assert_array_equal(fold.coefficients.ravel(), raw.x[:-1])
    assert abs(fold.value + 0.125) < 1e-4 and abs(np.hypot(*fold.coefficients[0, 1:3]) - 1.0) < 1e-3
    assert cyc.values[fold.index] >= fold.value <= cyc.values[fold.index + 1]  # a turning point in λ


def _van_der_pol_branch():
    basis = hbcore.FourierBasis(7)
    vdp = hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0,
                        nonlinearities=[hbcore.Nonlinearity("c*x**2*v", params={"c": 1.0})])
    start = hbcore.limit_cycle(vdp, 1.0, basis, amplitude=2.0)
    return hbcore.continue_limit_cycle(vdp, start, (1.0, 2.0), "c")


def test_one_status_type_and_the_old_spellings():
    sol = hbcore.solve(duffing(), 0.7, BASIS)
    assert sol.status is Status.CONVERGED and sol.status == "CONVERGED" and sol.status == "converged"
    assert hbcore.ContinuationStatus is Status
    br = hbcore.continue_response(duffing(), (0.5, 1.0), BASIS)
    assert br.status is Status.FINISHED and br.status == "finished" and br.branch.status == "FINISHED"
    assert br.status != "failed" and br.status in ("finished", "x")
    # from a start of the caller's own (a cold start would climb the ladder and ramp the forcing in)
    stuck = hbcore.solve(duffing(), 0.7, BASIS, x0=np.zeros((1, BASIS.n_coef)), newton=hbcore.Newton(max_iter=1))
    assert stuck.status is Status.MAX_ITER and not stuck.success and not stuck.status.ok
    assert Status.of(hbcore.NewtonStatus.SINGULAR) is Status.SINGULAR and Status("failed") is Status.FAILED
    # every Newton outcome has its Status (a NewtonStatus added without one would make Solution refuse it)
    assert {s.name for s in hbcore.NewtonStatus} <= set(Status.__members__)
    with pytest.raises(ValueError, match="`status` must be one of CONVERGED"):
        Status.of("DONE")
    with pytest.raises(ValueError, match="`status`"):
        hbcore.Solution(omega=1.0, coefficients=np.zeros((1, 3)), basis=hbcore.FourierBasis(1), success=True,
                        status="DONE", message="")
    assert f"{Status.PARTIAL}" == str(Status.PARTIAL) == "PARTIAL"
    est = hbcore.estimate_error(sol)
    assert est.status is Status.OK and est.status == "OK" and est.status.ok
    coarse = hbcore.estimate_error(hbcore.solve(duffing(), 0.7, hbcore.FourierBasis(1)))
    assert coarse.status is Status.TOO_FEW_HARMONICS and not coarse.status.ok


def test_status_means_how_the_whole_run_ended_and_still_reads_per_point_on_sweeps():
    import pickle

    omegas = np.linspace(1.0, 2.2, 13)
    fr = hbcore.frequency_response(duffing(), omegas, hbcore.FourierBasis(5), folds="ignore")
    st = fr.status
    n_bad = int((~fr.converged).sum())
    assert n_bad == 4  # every point past the upper fold (Ω ≈ 1.82), as in the NaN test above
    # the whole sweep's status, equal to curve_status, in every spelling
    assert isinstance(st, hbcore.SweepStatus) and st.curve is fr.curve_status is Status.PARTIAL
    assert st == "PARTIAL" and st == "partial" and st == Status.PARTIAL and Status.PARTIAL == st and "partial" == st
    assert st != "CONVERGED" and not st.ok and str(st) == f"{st}" == st.value == st.name == "PARTIAL"
    assert Status.of(st) is Status.PARTIAL
    # ... and the per-point tuple it was: index, iterate, len, membership, tuple equality, hash
    assert len(st) == 13 and tuple(st) == tuple(fr.point_status) and st == tuple(fr.point_status)
    assert all(st[i] is fr.point_status[i] for i in range(13)) and st[-1] == "MAX_ITER" and "MAX_ITER" in st
    assert set(st) == {Status.CONVERGED, Status.MAX_ITER} and hash(st) == hash(tuple(st))
    assert repr(st) == f"<SweepStatus.PARTIAL of 13 points: {13 - n_bad} CONVERGED, {n_bad} MAX_ITER>"
    back = pickle.loads(pickle.dumps(st))  # maps send sweeps between processes
    assert type(back) is hbcore.SweepStatus and back == st and back == "PARTIAL" and back.curve is Status.PARTIAL
    # every point fails: FAILED; every point converges: CONVERGED
    mp = hbcore.response_map(cubic_row, [0.0, 0.1], np.linspace(0.5, 1.6, 12), BASIS,
                             newton=hbcore.Newton(max_iter=1))
    good, bad = mp.responses
    assert good.status == "CONVERGED" and good.status.ok and bad.status == "FAILED" and len(bad.status) == 12
    assert mp.status == "PARTIAL" == mp.curve_status
    # the others: how the run ended (a continuation FINISHED; its curve_status says whether it is whole)
    br = hbcore.continue_response(duffing(), (0.5, 1.0), BASIS)
    sol = hbcore.solve(duffing(), 0.7, BASIS)
    for result, expected in ((sol, "CONVERGED"), (br, "FINISHED"), (br.branch, "FINISHED"), (mp, "PARTIAL"),
                             (fr, "PARTIAL"), (good, "CONVERGED")):
        assert Status.of(result.status) is Status(expected) and str(result.status) == expected
    for sweep in (fr, good, bad, mp):
        assert sweep.status == sweep.curve_status


def test_sweep_status_derives_the_curve_status_once(monkeypatch):
    import pickle

    from hbcore import status as status_mod

    calls = []
    real = status_mod.curve_status
    monkeypatch.setattr(status_mod, "curve_status", lambda *a, **k: calls.append(1) or real(*a, **k))
    st = hbcore.SweepStatus(["CONVERGED", "MAX_ITER", "converged"])
    assert calls == [1] and st.curve is Status.PARTIAL
    for _ in range(3):  # comparisons, str, ok, name: no recomputation
        assert st == "PARTIAL" and st != Status.FAILED and not st.ok and str(st) == st.name == "PARTIAL"
    assert calls == [1]
    back = pickle.loads(pickle.dumps(st))
    assert calls == [1, 1] and back.curve is Status.PARTIAL and back == st and back.__dict__ == st.__dict__
    assert hbcore.SweepStatus([]).curve is Status.FAILED and hbcore.SweepStatus(["CONVERGED"]).curve is Status.CONVERGED
    with pytest.raises(AttributeError, match="immutable"):
        st._curve = Status.CONVERGED
    with pytest.raises(AttributeError, match="immutable"):
        del st._curve
    assert st.curve is Status.PARTIAL


def test_every_curve_plots_with_gaps_where_points_failed():
    import matplotlib

    matplotlib.use("Agg")
    fr = hbcore.frequency_response(duffing(), np.linspace(1.0, 2.2, 13), hbcore.FourierBasis(5), folds="ignore")
    ax = fr.plot()
    y = np.concatenate([ln.get_ydata() for ln in ax.get_lines() if ln.get_linestyle() == "-"])
    assert np.isnan(y).sum() == (~fr.converged).sum() > 0  # the failed points are gaps, not iterates
    mp = hbcore.response_map(duffing_row, [0.02, 0.05], np.linspace(0.5, 1.0, 4), hbcore.FourierBasis(3))
    ax = mp.plot()
    assert {ln.get_label() for ln in ax.get_lines()} >= {"row 0.02", "row 0.05"}
    ax = _van_der_pol_branch().plot()
    x = ax.get_lines()[0].get_xdata()
    assert x.min() == pytest.approx(1.0) and x.max() == pytest.approx(2.0)


def _coverage(fig, line, png, lo=0.2, hi=0.8, dpi=200):
    """Fraction of 1-px samples along the middle of ``line`` (from ``lo`` to ``hi`` of its length)
    whose pixel in the saved ``png`` has the line's colour: ~1 for a solid line, well below for dashes."""
    import matplotlib.colors
    import matplotlib.image

    img = matplotlib.image.imread(png)[..., :3]
    h = img.shape[0]
    # display coordinates at the figure's dpi, scaled to the dpi the PNG was saved with
    xy = line.get_transform().transform(np.column_stack([line.get_xdata(), line.get_ydata()])) * dpi / fig.dpi
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(lo * s[-1], hi * s[-1], 1.0)
    px = np.interp(t, s, xy[:, 0])
    py = np.interp(t, s, xy[:, 1])
    rgb = np.array(matplotlib.colors.to_rgb(line.get_color()))
    hits = 0
    for u, v in zip(px, py):
        r, c = int(round(h - v)), int(round(u))
        hits += bool(np.linalg.norm(img[r, c] - rgb) < 0.25)  # the centre-line pixel itself
    return hits / max(len(t), 1)


def test_plot_png_has_dashes_exactly_where_floquet_says_unstable(tmp_path):
    """The Duffing branch (Hill stability): the dashed lines are the unstable runs and the PNG shows
    gaps along them; the stable runs are unbroken."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    br = hbcore.continue_response(duffing(), (0.5, 2.5), BASIS, stability="hill")
    assert (~br.stable).sum() > 10 and br.stable.sum() > 10
    ax = br.plot()
    fig = ax.figure
    png = tmp_path / "branch.png"
    fig.savefig(png, dpi=200)
    drawn = [ln for ln in ax.get_lines() if len(ln.get_xdata()) >= 3]
    dashed = [ln for ln in drawn if ln.get_linestyle() == "--"]
    solid = [ln for ln in drawn if ln.get_linestyle() == "-"]
    assert len(dashed) == 1 and len(solid) == 2  # one unstable run between the two stable ones
    # the dashed run is exactly the unstable points (plus the two points where the class flips)
    xs = np.asarray(dashed[0].get_xdata())
    unstable = br.values[~br.stable]
    assert np.isin(unstable, xs).all() and len(xs) == len(unstable) + 1
    for ln in solid:
        assert _coverage(fig, ln, png) > 0.95
    assert _coverage(fig, dashed[0], png) < 0.8
    plt.close(fig)
    # plot_curve, the same convention for stability computed elsewhere (plain arrays)
    x = np.linspace(0.0, 1.0, 101)
    flags = (x < 0.3) | (x > 0.7)
    ax = hbcore.plot_curve(x, np.sin(3 * x), flags, color="C3")
    png = tmp_path / "curve.png"
    ax.figure.savefig(png, dpi=200)
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) >= 3]
    assert [ln.get_linestyle() for ln in lines] == ["-", "--", "-"]
    assert _coverage(ax.figure, lines[1], png) < 0.8 and _coverage(ax.figure, lines[0], png) > 0.95
    assert {"stable", "unstable"} <= set(ax.get_legend_handles_labels()[1])
    plt.close(ax.figure)
    # a verdict at a few points only: the curve dash-dot (no verdict), the points marked, nothing extended
    sparse = np.full(x.size, None, dtype=object)
    sparse[[10, 50, 90]] = [True, False, True]
    ax = hbcore.plot_curve(x, np.sin(3 * x), sparse, color="C3")
    marks = {ln.get_marker(): ln for ln in ax.get_lines() if len(ln.get_xdata()) and ln.get_linestyle() == "None"}
    np.testing.assert_array_equal(marks["o"].get_xdata(), x[[10, 90]])
    np.testing.assert_array_equal(marks["x"].get_xdata(), x[[50]])
    assert not [ln for ln in ax.get_lines() if ln.get_linestyle() == "--" and len(ln.get_xdata())]
    assert [ln.get_linestyle() for ln in ax.get_lines() if len(ln.get_xdata()) > 3] == ["-."]
    plt.close(ax.figure)


def test_the_example_reads_every_curve_the_same_way(tmp_path):
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "examples" / "one_curve_interface.py"
    spec = importlib.util.spec_from_file_location("one_curve_interface", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    res = module.main(out_dir=tmp_path, fast=True)
    assert res["curve_status"] == {"sweep": "CONVERGED", "branch": "CONVERGED", "map": "CONVERGED",
                                   "adaptive": "CONVERGED", "sweep_no_folds": "PARTIAL"}
    assert res["status"] == dict(res["curve_status"], branch="FINISHED")
    assert res["types"] == {"sweep": "FrequencyResponse", "branch": "ResponseBranch", "map": "ResponseMap",
                            "adaptive": "FrequencyResponse", "sweep_no_folds": "FrequencyResponse"}
    assert res["branch_vs_sweep"] < 1e-8 and res["map_vs_sweep"] == 0.0  # measured 6.5e-12 and 0
    # Nh = 9 resolves Duffing's rms to ~1e-10 here, the adaptive sweep to its rtol 1e-8 (measured 2.3e-11
    # at 21 points, 9.5e-11 at 81; levels 12, 24 and 48), on the same branch through the jump
    assert res["adaptive_vs_sweep"] < 1e-9 and res["adaptive_jumps_with_sweep"]
    assert len(res["adaptive_harmonics"]) >= 2
    assert res["lost_points"] == 7 and res["nan_exactly_where_failed"] and res["failed_statuses"] == ["MAX_ITER", "STALLED"]
    assert res["unstable_points"] > 10
    for name, f in res["files"].items():
        with open(f) as fh:
            assert sum(1 for _ in fh) == res["n_points"][name] + 1
    assert pathlib.Path(res["png"]).stat().st_size > 20_000


def test_a_bifurcation_curve_has_the_whole_interface(tmp_path):
    """hbcore.bifurcation_curve's BifurcationCurve: a continuation curve (every point converged)
    with the interface, NaN rule and CSV round trip of every curve, and the orbit of each point."""
    def forced(force):
        return duffing(force=force)

    br = hbcore.continue_response(forced(0.2), (0.5, 2.5), BASIS)
    curve = hbcore.bifurcation_curve(forced, br.folds[0], (0.15, 0.25), lam0=0.2)
    assert isinstance(curve, hbcore.analysis.BifurcationCurve) and curve.success and len(curve) > 3
    _check_nan_rule(curve)
    read = _check_interface(curve, tmp_path)
    np.testing.assert_allclose([float(r["family"]) for r in read], curve.values, rtol=1e-15)
    np.testing.assert_allclose([float(r["omega"]) for r in read], curve.omega, rtol=1e-15)
    for i in (0, len(curve) - 1):
        assert curve.solution(i).rms == pytest.approx(curve.rms[i], rel=1e-14)


def test_a_nonlinear_mode_reads_as_every_curve(tmp_path):
    """hbcore.nonlinear_mode's curve (parameter: the modal amplitude) has the whole interface, NaN
    exactly where a point failed (x'' + 0.02x' + x − x³ has no orbit beyond its separatrix)."""
    system = hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity("-x**3")])
    mode = hbcore.nonlinear_mode(system, [0.1, 0.5, 1.5, 2.0], hbcore.FourierBasis(5))
    assert mode.parameter == "amplitude" and mode.curve_status is Status.PARTIAL
    assert _ok(mode).tolist() == [True, True, False, False]
    _check_nan_rule(mode)
    read = _check_interface(mode, tmp_path)
    assert [r["amplitude"] for r in read] == ["0.1", "0.5", "1.5", "2.0"] and read[2]["damping_ratio"] == "nan"
    assert isinstance(mode.solution(0), hbcore.results.ModeSolution) and mode.solution(0).omega == mode.omega[0]
    # the forced response synthesised from it: a curve over Ω (the points the mode converged at)
    syn = mode.forced_response([0.05])
    assert syn.parameter == "omega" and syn.curve_status is Status.CONVERGED and len(syn) > 2
    _check_nan_rule(syn)
    read = _check_interface(syn, tmp_path)
    assert [float(r["amplitude"]) for r in read] == syn.amplitude.tolist()


def test_solution_i_on_every_curve():
    """``curve.solution(i)`` (a contract name) on every curve type: the point's state, which solves
    the curve's equations there (measured: HB residuals 2e-17 on the branch, 1e-16 on the cycle,
    the torus' 3e-13; the generic branch's circle 0.0), with its work and status."""
    b = hbcore.FourierBasis(5)
    br = hbcore.continue_response(duffing(), (0.5, 2.5), b, stability=True)
    s = br.solution(7)
    assert isinstance(s, hbcore.Solution) and s.success and s.stable == bool(br.stable[7])
    assert np.max(np.abs(s.problem.residual(s.coefficients.ravel(), s.omega))) < 1e-12
    assert s.rms == br.rms[7] and s.n_iter == br.newton_iterations[7] and br.solution(-1).omega == br.omega[-1]
    cyc = _van_der_pol_branch()
    c = cyc.solution(3)
    vdp = hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0,
                        nonlinearities=[hbcore.Nonlinearity("c*x**2*v", params={"c": float(cyc.values[3])})])
    assert c.problem is None and c.omega == cyc.omega[3]
    assert np.max(np.abs(hbcore.HBProblem(vdp, cyc.basis).residual(c.coefficients.ravel(), c.omega))) < 1e-9
    mp = hbcore.response_map(lambda k: duffing(k3=k), [0.05, 0.1], np.linspace(0.5, 2.0, 11), b)
    assert mp.solution(1, 3).rms == mp.rms[1, 3] and mp.solution((1, 3)).omega == mp.solution(14).omega == mp.omega[3]
    tor = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {(1, 0): 0.3, (0, 1): 0.3}},
                        nonlinearities=[hbcore.Nonlinearity("k3*x**3", params={"k3": 0.5})])
    tr = hbcore.quasiperiodic_response(tor, np.linspace(0.8, 1.2, 3), np.sqrt(2), hbcore.TorusBasis((3, 3)))
    t = tr.solution(2)
    assert isinstance(t, hbcore.TorusSolution) and t.success and t.omegas == (tr.omega1[2], tr.omega2[2])
    assert np.array_equal(t.coefficients, tr.coefficients[2]) and t.rms == tr.rms[2]

    class Circle:  # x² + λ² = 1, the generic continuation's own kind of problem
        def residual(self, x, lam):
            return np.array([x[0] ** 2 + lam ** 2 - 1.0])

        def jacobian(self, x, lam):
            return np.array([[2.0 * x[0]]])

        def dlam(self, x, lam):
            return np.array([2.0 * lam])

    g = hbcore.continuation(Circle(), np.array([1.0]), 0.0, lam_bounds=(-0.5, 0.5))
    p = g.solution(3)
    assert p.success and p.lam == g.lam[3] and abs(p.x[0] ** 2 + p.lam ** 2 - 1.0) < 1e-12
    for curve in (br, cyc, tr, g):
        with pytest.raises(IndexError, match="outside the curve's"):
            curve.solution(curve.n_points)
        with pytest.raises(TypeError, match="integer point index"):
            curve.solution(1.5)
