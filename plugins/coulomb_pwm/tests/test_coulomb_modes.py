"""The nonlinear mode of the torsional oscillator under a constant load: HB, exact and closed form.

`coulomb_mode` is the closed form of the slipping EPMC orbit (module docstring of
`hbcore_coulomb_pwm.mode_scene`); `hbcore.refine` of a mode point is the event-driven EPMC
shooting of the core.  Only hbcore's public API is used.
"""

import csv
import json
import math

import numpy as np
import pytest

import hbcore
from hbcore_coulomb_pwm.mode_scene import Modes, coulomb_mode
from hbcore_coulomb_pwm.model import torsional_oscillator

ZETA, LOAD = 0.07, 0.3


@pytest.fixture(scope="module")
def curve():
    system = torsional_oscillator(LOAD, zeta=ZETA).replace(forcing=None)
    return hbcore.nonlinear_mode(system, np.geomspace(0.5, 20.0, 9), hbcore.FourierBasis(25))


def test_closed_form_orbit_closes_and_has_its_amplitude():
    # the closed form integrated in time (solve_ivp, the sign law per half-cycle) is periodic
    from scipy.integrate import solve_ivp

    w, xi, X = coulomb_mode(1.0, LOAD, ZETA)
    c = 2 * ZETA - 2 * xi * w

    def half(sign):  # θ'' = −cθ' − θ − F·sign while θ' has the sign `sign`
        return lambda t, y: [y[1], -c * y[1] - y[0] - LOAD * sign]

    T = 2 * math.pi / w
    first = solve_ivp(half(-1.0), (0, T / 2), [X, 0.0], method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True)
    second = solve_ivp(half(1.0), (T / 2, T), first.y[:, -1], method="DOP853", rtol=1e-12, atol=1e-13,
                       dense_output=True)
    assert abs(first.y[0, -1] + X) < 2e-12 and abs(first.y[1, -1]) < 2e-12  # the reversal at −X, T/2 (2e-13)
    sol = second
    assert abs(sol.y[0, -1] - X) < 6e-12 and abs(sol.y[1, -1]) < 6e-12  # measured 5.9e-13, 1.5e-13
    t = np.linspace(0, T / 2, 100001)[:-1]
    a = math.sqrt(np.mean(first.sol(t)[0] ** 2) + np.mean(second.sol(t + T / 2)[0] ** 2))
    assert abs(a - 1.0) < 2e-12  # measured 2.2e-13


@pytest.mark.parametrize("index", [0, 4, 8])  # a = 0.5, 3.2, 20
def test_refined_mode_equals_the_closed_form(curve, index):
    hb = curve.solution(index)
    exact = hbcore.refine(hb)
    assert exact.success and exact.stick_fraction[0] == 0.0
    w, xi, _ = coulomb_mode(hb.modal_amplitude, LOAD, ZETA)
    # measured: |Δω| 6e-16..7.6e-14, |Δξ| 7e-16..9.3e-13
    assert abs(exact.omega - w) < 1e-12
    assert abs(exact.damping_ratio - xi) < 1e-11
    assert abs(exact.rms - hb.modal_amplitude / math.sqrt(2)) < 7e-11  # mean 0; measured 7.3e-12
    # harmonic balance with the DLFT law at Nh = 25 is near, not equal (measured 1.9e-4..1.1e-2)
    assert 1e-7 < abs(hb.omega - w) / w < 2e-2


def test_modes_scene_tiny(tmp_path):
    Modes().run(tmp_path, {"n_amplitudes": "5", "n_exact": "2", "n_harmonics": "9"}, progress=False)
    rows = list(csv.DictReader(open(tmp_path / "modes.csv")))
    meta = json.load(open(tmp_path / "modes.json"))
    assert set(rows[0]) <= set(meta["columns"]["modes"])
    assert sum(r["method"] == "hbm" for r in rows) == 5
    exact = [r for r in rows if r["method"] == "exact"]
    assert len(exact) == 2 and all(r["converged"] == "True" for r in exact)
    assert meta["max_rel_error_exact"]["omega"] < 1.5e-12  # measured 1.4e-13
    assert meta["max_rel_error_exact"]["damping_ratio"] < 1.5e-10  # measured 1.5e-11
    assert 1e-3 < meta["max_rel_error_hbm"]["omega"] < 0.3  # Nh = 9: HB is visibly off (measured 2.9e-2)
    assert (tmp_path / "modes.png").stat().st_size > 5000


def test_modes_scene_refuses_amplitudes_that_stick(tmp_path):
    with pytest.raises(ValueError, match="a_min"):
        Modes().run(tmp_path, {"a_min": "0.2"}, progress=False)
