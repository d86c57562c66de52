"""Work counters per point on every curve (issue 20): ``n_iter``, ``n_fev`` and ``n_jev``.

Each curve's per-point ``n_fev`` and ``n_jev`` must add up to the calls of the problem's residual
and Jacobian that the whole computation made, counted by wrapping the methods of the class (so
that every problem object counts: the coarse level, homotopy stages, a fold crossing, a
forcing ramp).  A counter that forgets a retry, a start search or a crossing fails here.
"""

import contextlib

import numpy as np
import pytest

import hbcore
from hbcore.orbit.harmonic import HBProblem


def duffing(c=0.02, k3=0.1, force=0.2):
    return hbcore.System(mass=1.0, damping=c, stiffness=1.0, forcing={"cos": {1: force}},
                         nonlinearities=[hbcore.Nonlinearity("k3*x**3", params={"k3": k3})])


def friction(eps=1e-2, load=0.5):
    """The peer benchmark's regularised friction oscillator (stiff: cold starts climb the ladder)."""
    return hbcore.System(mass=1.0, damping=0.05, stiffness=1.0, forcing={"cos": {1: 1.0}},
                         nonlinearities=[hbcore.Nonlinearity("mu*tanh(v/eps)", params={"mu": load, "eps": eps})])


@contextlib.contextmanager
def counted(monkeypatch, cls=HBProblem):
    """Count every call of ``cls.residual`` and ``cls.jacobian`` (on any instance)."""
    calls = {"residual": 0, "jacobian": 0}
    for name in calls:
        original = getattr(cls, name)

        def wrapper(self, *args, _original=original, _name=name, **kwargs):
            calls[_name] += 1
            return _original(self, *args, **kwargs)

        monkeypatch.setattr(cls, name, wrapper)
    yield calls
    monkeypatch.undo()


def check_sums(curve, calls):
    n_fev, n_jev = np.asarray(curve.n_fev), np.asarray(curve.n_jev)
    assert n_fev.shape == np.shape(curve.converged) == n_jev.shape
    assert n_fev.dtype.kind == "i" and n_jev.dtype.kind == "i"
    assert int(n_fev.sum()) == calls["residual"] > 0
    assert int(n_jev.sum()) == calls["jacobian"] > 0
    # Newton evaluates the residual at least once a step and once more at its start
    assert np.all(n_fev >= np.asarray(curve.n_iter) + 1)


def test_sweep_counts_every_evaluation_through_folds(monkeypatch):
    # the Duffing sweep up through its fold: crossings, jump checks and the retry ladder
    omegas = np.linspace(0.8, 2.5, 41)
    with counted(monkeypatch) as calls:
        fr = hbcore.frequency_response(duffing(c=0.05, force=0.3), omegas, hbcore.FourierBasis(5))
    assert fr.success and fr.folds and np.any(fr.crossings)
    check_sums(fr, calls)
    i = int(np.argmax(fr.crossings))  # a point reached by a crossing costs more than a secant step
    assert fr.n_fev[i] > np.median(fr.n_fev)
    assert fr.solution(i).n_fev == fr.n_fev[i]


def test_cold_friction_sweep_and_solve_count_the_ladder_and_the_coarse_level(monkeypatch):
    # a stiff tanh law: the cold first point climbs the regularisation homotopy (other problem
    # objects), Nh = 64 switches the multilevel predictor on (a coarse problem per point)
    system = friction(eps=1e-3)
    basis = hbcore.FourierBasis(64, n_samples=512)
    omegas = np.linspace(0.6, 1.4, 9)
    with counted(monkeypatch) as calls:
        fr = hbcore.frequency_response(system, omegas, basis, multilevel=True)
    assert fr.success and fr.coarse_iterations is not None and np.any(fr.coarse_iterations)
    check_sums(fr, calls)
    with counted(monkeypatch) as calls:
        sol = hbcore.solve(system, 0.8, basis)
    assert sol.success
    assert sol.n_fev == calls["residual"] and sol.n_jev == calls["jacobian"]
    assert sol.n_fev > len(sol.residual_norms)  # the coarse start and the ladder count too


@pytest.mark.parametrize("folds", ["follow", "ignore"])
def test_adaptive_points_count_every_level(monkeypatch, folds):
    omegas = np.linspace(0.8, 1.6, 9)
    with counted(monkeypatch) as calls:
        fr = hbcore.adaptive_response(duffing(c=0.1, force=0.05), omegas, rtol=1e-6, n_min=2, n_max=16, folds=folds)
    assert fr.success and np.all(fr.n_harmonics > 2)  # each point solved on several levels
    check_sums(fr, calls)
    assert all(s.n_fev > 0 for s in fr.solutions)


class _Cubic:
    """R(x, λ) = x³ − 3x − λ, an S-curve with folds at λ = ±2 (counted calls)."""

    def __init__(self):
        self.calls = {"residual": 0, "jacobian": 0}

    def residual(self, x, lam):
        self.calls["residual"] += 1
        return x ** 3 - 3 * x - lam

    def jacobian(self, x, lam):
        self.calls["jacobian"] += 1
        return np.array([[3 * x[0] ** 2 - 3]])

    def dlam(self, x, lam):
        return np.array([-1.0])


@pytest.mark.parametrize("direction", [1, "both"])
def test_branch_counts_per_point(direction):
    prob = _Cubic()
    lam0 = -3.0 if direction == 1 else 0.0
    x0 = np.array([np.roots([1, 0, -3, 3]).real.min() if direction == 1 else 0.0])
    br = hbcore.continuation(prob, x0, lam0, direction=direction, lam_bounds=(-3.0, 3.0))
    assert br.success and len(br.folds) == 2
    check_sums(br, prob.calls)
    assert br.total_fev == prob.calls["residual"] and br.total_jev == prob.calls["jacobian"]
    located = np.flatnonzero(br.step_kind == "located")
    assert located.size and np.all(br.n_fev[1:] > 0)


def test_response_branch_counts_the_start_and_the_continuation(monkeypatch):
    with counted(monkeypatch) as calls:
        br = hbcore.continue_response(duffing(c=0.05, force=0.3), (0.8, 2.5), hbcore.FourierBasis(5))
    assert br.success and len(br.folds) == 2
    check_sums(br, calls)
    assert br.total_fev == calls["residual"]


def test_torus_sweep_counts_retries_and_coarse_starts(monkeypatch):
    from hbcore.orbit.torus import QuasiPeriodicProblem

    system = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {(1, 0): 0.3, (0, 1): 0.3}},
                           nonlinearities=[hbcore.Nonlinearity("k3*x**3", params={"k3": 0.5})])
    with counted(monkeypatch, QuasiPeriodicProblem) as calls:
        tr = hbcore.quasiperiodic_response(system, np.linspace(0.8, 1.2, 5), np.sqrt(2), hbcore.TorusBasis((3, 3)))
    assert tr.success
    check_sums(tr, calls)


def test_map_counts_are_its_rows(monkeypatch):
    with counted(monkeypatch) as calls:
        mp = hbcore.response_map(lambda k3: duffing(k3=k3), [0.05, 0.1], np.linspace(0.5, 1.1, 7),
                                 hbcore.FourierBasis(5))
    assert mp.n_fev.shape == mp.shape == mp.n_jev.shape
    check_sums(mp, calls)


def test_steady_states_totals(monkeypatch):
    with counted(monkeypatch) as calls:
        ss = hbcore.steady_states(duffing(c=0.05, force=0.3), np.linspace(0.8, 2.5, 18), hbcore.FourierBasis(5),
                                  stability=False)
    assert ss.success
    curves = list(ss.branches) + [ss.up, ss.down]
    assert ss.total_fev == sum(int(np.sum(c.n_fev)) for c in curves) == calls["residual"]
    assert ss.total_jev == sum(int(np.sum(c.n_jev)) for c in curves) == calls["jacobian"]
