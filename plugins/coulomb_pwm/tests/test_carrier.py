"""A free-running carrier (frf ``load_omega``): the oscillator's quasi-periodic response on the torus."""

import csv
import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hbcore
from hbcore_coulomb_pwm.scenes import FRF, build_system

ZETA, D = 0.07, [0.5, 0.1, 0.25]


def test_locked_ratio_matches_the_periodic_path():
    """load_omega = Ω/2 is the locked load of index κ = 2: along θ = (Ωτ, Ωτ/2) the torus solution is
    the ν = 2 periodic solution (measured max differences 8.9e-3, 3.5e-3, 1.0e-3, 1.7e-4 at
    N = (6,3), (10,5), (14,7), (20,10); a sharp tanh law, ε = 0.05·V)."""
    sys = build_system(load_model="fourier", d=D, kappa=2, friction="regularized", eps=0.05)
    ref = hbcore.solve(sys, 1.2, hbcore.FourierBasis(40, subharmonic=2))
    assert ref.success
    t = np.linspace(0.0, 4 * np.pi / 1.2, 400)
    errs = []
    for n in ((6, 3), (10, 5), (20, 10)):
        sol = hbcore.solve_quasiperiodic(sys, (1.2, 0.6), hbcore.TorusBasis(n))
        assert sol.success
        errs.append(np.max(np.abs(sol.displacement(t) - ref.displacement(t))))
    assert errs[0] > errs[1] > errs[2] and errs[2] < 4e-4


def test_incommensurate_carrier_against_time_integration():
    """Ω = 1.2, carrier at 0.7: DOP853 from rest (rtol 1e-10) against the torus solution N = (20, 10),
    pointwise on [300, 400] (measured 1.7e-4) and as a Hann-window rms over [300, 700] (5.5e-5;
    windows of 400 and 800 agree to 6e-7)."""
    eps = 0.05
    sys = build_system(load_model="fourier", d=D, kappa=1, friction="regularized", eps=eps)
    om, w2 = 1.2, 0.7
    V = om / np.sqrt((1 - om ** 2) ** 2 + (2 * ZETA * om) ** 2)

    def f(t, y):
        N = max(D[0] + D[1] * np.sin(w2 * t) + D[2] * np.cos(w2 * t), 0.0)
        return [y[1], np.sin(om * t) - 2 * ZETA * y[1] - y[0] - N * np.tanh(y[1] / (eps * V))]

    r = solve_ivp(f, (0.0, 700.0), [0.0, 0.0], method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    sol = hbcore.solve_quasiperiodic(sys, (om, w2), hbcore.TorusBasis((20, 10)))
    assert sol.success
    tt = np.linspace(300.0, 400.0, 2001)
    assert np.max(np.abs(sol.displacement(tt) - r.sol(tt)[0])) < 4e-4
    tt = np.linspace(300.0, 700.0, 16001)
    w = np.sin(np.pi * (tt - 300.0) / 400.0) ** 2
    assert abs(np.sqrt(np.sum(w * r.sol(tt)[0] ** 2) / np.sum(w)) - sol.rms) < 2e-4


def test_frf_scene_with_load_omega(tmp_path):
    FRF().run(tmp_path, {"load_omega": "0.7", "omegas": "0.5,0.7,1.0,1.5", "torus_harmonics": "8,4"},
              progress=False)
    rows = list(csv.DictReader(open(tmp_path / "frf.csv")))
    assert [r["method"] for r in rows] == ["hbm_torus"] * 4
    assert [r["status"] for r in rows] == ["CONVERGED", "EQUAL_FREQUENCIES", "CONVERGED", "CONVERGED"]
    meta = json.load(open(tmp_path / "frf.json"))
    assert meta["n_not_converged"] == 1 and "torus" in meta["method"]
    # the exact law on the torus agrees with the regularised one to the regularisation's order
    reg = FRF().run(tmp_path / "reg", {"load_omega": "0.7", "omegas": "1.0", "torus_harmonics": "8,4",
                                       "friction": "regularized"}, progress=False)
    rr = list(csv.DictReader(open(tmp_path / "reg" / "frf.csv")))
    assert abs(float(rr[0]["theta_rms"]) - float(rows[2]["theta_rms"])) < 0.02
    with pytest.raises(ValueError, match="load_omega"):
        FRF().run(tmp_path / "bad", {"load_omega": "0.7", "validate": "2"}, progress=False)
