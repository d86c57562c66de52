"""Jenkins and Iwan elements: closed forms, the exact periodic state, the consistent tangent."""

import numpy as np
import pytest

import hbcore
from hbcore_contact import play
from hbcore_contact.jenkins import Iwan, Jenkins

K = 1024
TAU = 2 * np.pi * np.arange(K) / K


def _march(x, r, periods=4):
    """Plain sequential return map from y = 0 (the reference the exact state must match)."""
    r = np.broadcast_to(r, x.shape)
    y = 0.0
    for _ in range(periods):
        out = np.empty_like(x)
        for k in range(x.size):
            y = min(max(y, x[k] - r[k]), x[k] + r[k])
            out[k] = y
    return out


@pytest.mark.parametrize("X", [0.01, 0.02, 0.025, 0.03, 0.1, 1.0, 7.5])
def test_energy_per_cycle_closed_form(X):
    el = Jenkins(200.0, 5.0)
    W = el.dissipated_energy(X * np.cos(TAU))
    expected = 4 * 5.0 * (X - 5.0 / 200.0) if X > 5.0 / 200.0 else 0.0
    assert abs(W - expected) <= 1e-10 * max(1.0, expected)


@pytest.mark.parametrize("seed", range(4))
def test_exact_periodic_state_equals_the_settled_march(seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.5, 2) * np.cos(TAU) + 0.3 * np.sin(3 * TAU + rng.uniform(0, 6)) + rng.uniform(-1, 1)
    r = rng.uniform(0.1, 0.4) * (1 + 0.4 * np.cos(2 * TAU)) if seed % 2 else rng.uniform(0.1, 0.4)
    st = play.periodic_play(x, r)
    assert st.slips
    assert np.max(np.abs(st.y - _march(x, r))) == 0.0   # max/min only: bit-identical


def _random_input(rng, trial):
    """Inputs of every kind the single-input road meets: smooth series, plateaus and ties (quantised:
    reversals at sample points), a load that drops the radius to zero in places, chattering noise."""
    K = 1024 if trial % 7 == 0 else int(rng.choice([7, 64, 1024]))
    t = 2 * np.pi * np.arange(K) / K
    x = sum(rng.normal() / (k + 1) * np.cos(k * t + rng.uniform(0, 6)) for k in range(int(rng.integers(1, 12))))
    if trial % 5 == 0:
        x = np.round(x * 8) / 8
    if trial % 7 == 0:
        x = rng.normal(size=K)
    r = rng.uniform(0, 0.7) * np.ptp(x)
    if trial % 3 == 0:
        r = r * (1 + 0.5 * np.cos(2 * t + rng.uniform(0, 6)))
        if trial % 9 == 0:
            r = np.maximum(r - 0.3 * np.ptp(x), 0.0)
    return x, np.broadcast_to(r, x.shape)


def test_single_input_road_is_bit_identical_to_the_scan_and_the_march():
    """One input takes the march from the sample of max l (module docstring), a batch the scan:
    every field of the state the same bit for bit, and y the settled sequential march's."""
    rng = np.random.default_rng(1)
    kinds = {"slips": 0, "sticks": 0, "chatters": 0}
    for trial in range(240):
        x, r = _random_input(rng, trial)
        one, batch = play.periodic_play(x, r), play.periodic_play(x[None], r[None])
        for name in ("y", "anchor", "sign", "weight", "slipping"):
            a, b = getattr(one, name), getattr(batch, name)
            b = b[:, 0] if name in ("anchor", "sign", "weight") else b[0]
            assert a.dtype == b.dtype and np.array_equal(a, b), (trial, name)
        assert bool(one.slips) == bool(batch.slips[0])
        if one.slips and x.size <= 64:
            assert np.array_equal(one.y, _march(x, r, periods=3)), trial
        reversals = np.count_nonzero(np.diff(one.sign[0][one.slipping]))  # slipping up, then down, ...
        kinds["chatters" if reversals > play.MAX_REVERSALS else "slips" if one.slips else "sticks"] += 1
    assert min(kinds.values()) >= 5, kinds  # every road taken (measured: 15 chatter, 167 slip, 58 stick)


def test_tangent_matches_finite_differences():
    el = Jenkins(200.0, 5.0)
    x = 0.1 * np.cos(TAU[::16]) + 0.04 * np.sin(2 * TAU[::16] + 0.3)
    G = el.evaluate(x, None, None).tangent_x.toarray()
    h = 1e-7
    fd = np.empty_like(G)
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = h
        fd[:, j] = (el.evaluate(x + e, None, None).force - el.evaluate(x - e, None, None).force) / (2 * h)
    assert np.max(np.abs(fd - G)) < 3e-10 * el.stiffness  # measured 2.9e-11 kt
    assert np.max(np.abs(G - np.diag(np.diag(G)))) == pytest.approx(el.stiffness)  # memory terms


def test_never_slipping_state_is_the_midpoint_and_continuous():
    el = Jenkins(200.0, 5.0)
    x = 0.02 * np.cos(TAU) + 0.3                          # 0.02 < Fs/kt = 0.025: sticks
    f = el.evaluate(x, None, None).force
    assert np.allclose(f, 200.0 * 0.02 * np.cos(TAU), atol=1e-12)   # centred on the mean
    f_edge = el.evaluate(0.025 * np.cos(TAU), None, None).force
    assert np.max(np.abs(f_edge - 5.0 * np.cos(TAU))) < 1e-14  # measured 8.9e-16


def test_bad_input_is_named():
    with pytest.raises(hbcore.DeclarationError, match="stiffness"):
        Jenkins(-1.0, 5.0)
    with pytest.raises(hbcore.DeclarationError, match="slip_force"):
        Jenkins(1.0, -5.0)
    with pytest.raises(hbcore.DeclarationError, match="n_sliders"):
        Iwan(1.0, 1.0, n_sliders=0)


def test_hb_jacobian_matches_finite_differences():
    M = np.diag([0.02, 1.0])
    Kmat = np.array([[40.0, -40.0], [-40.0, 640.0]])
    s = hbcore.System(mass=M, damping=0.002 * Kmat, stiffness=Kmat, forcing={"cos": {1: np.array([0.0, 10.0])}},
                      nonlinearities=[Jenkins(200.0, 5.0, direction=[1.0, 0.0])])
    basis = hbcore.FourierBasis(7, n_samples=1024)
    p = hbcore.HBProblem(s, basis)
    sol = hbcore.solve(s, 25.0, basis)
    assert sol.success
    a = sol.coefficients.ravel()
    J = p.jacobian(a, 25.0)
    fd = np.empty_like(J)
    for j in range(a.size):
        e = np.zeros(a.size)
        e[j] = 1e-8
        fd[:, j] = (p.residual(a + e, 25.0) - p.residual(a - e, 25.0)) / 2e-8
    assert np.max(np.abs(J - fd)) < 3e-11 * np.max(np.abs(J))  # measured 3.2e-12 relative
