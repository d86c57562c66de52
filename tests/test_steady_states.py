"""Sweeps through folds, and every steady state with its stability (issue 12 items 1-2).

The reference case of the issue: x'' + 0.02x' + x + 0.1x³ = 0.2 cos Ωt, Nh = 9, 81 points over
Ω ∈ [0.5, 2.5].  "The right branch" is checked against things the sweep does not compute itself:
the number of coexisting states from continuation, the time-domain orbit (shooting) and its
monodromy multipliers.
"""

import csv
import logging

import numpy as np
import pytest

import hbcore

OMEGAS = np.linspace(0.5, 2.5, 81)
BASIS = hbcore.FourierBasis(9)


def duffing():
    return hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, forcing={"cos": {1: 0.2}},
                         nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])


def friction_duffing():
    """A hardening spring and regularised Coulomb friction: a friction sweep that folds."""
    fric = hbcore.Nonlinearity.product(u="1", v="tanh(v/eps)", q="0.05", params={"eps": 1e-2})
    return hbcore.System(mass=1.0, damping=0.03, stiffness=1.0, forcing={"cos": {1: 0.3}},
                         nonlinearities=[hbcore.Nonlinearity("0.1*x**3"), fric])


@pytest.fixture(scope="module")
def states():
    return hbcore.steady_states(duffing(), OMEGAS, BASIS)


def _rms_states(ss, omega):
    return sorted(r["rms"] for r in ss.states_at(omega))


def test_duffing_sweeps_converge_everywhere_and_pass_both_folds(states):
    assert isinstance(states, hbcore.SteadyStates)
    up, down = states.up, states.down
    assert up.success and down.success
    assert not np.any(np.isnan(up.rms)) and not np.any(np.isnan(down.rms))
    branch_folds = states.folds
    assert len(branch_folds) == 2
    for fr in (up, down):  # each sweep passes both folds on its way to the branch after the jump
        assert np.allclose(sorted(p.value for p in fr.folds), branch_folds, rtol=0, atol=1e-9)
        assert fr.jumped.sum() == 1


def test_duffing_sweeps_follow_the_branch_a_slow_sweep_follows(states):
    lo_fold, hi_fold = states.folds
    count, _ = states.n_states()
    assert set(count) == {1, 3}
    assert np.all((count == 3) == ((OMEGAS > lo_fold) & (OMEGAS < hi_fold)))
    down = states.down.rms[::-1]  # swept from 2.5 down
    assert np.array_equal(states.down.omega[::-1], OMEGAS)
    for i, om in enumerate(OMEGAS):
        rms = _rms_states(states, om)
        # up-sweep: the upper branch until its fold; down-sweep: the lower branch until its fold
        assert states.up.rms[i] == pytest.approx(rms[-1] if om < hi_fold else rms[0], rel=1e-7)
        assert down[i] == pytest.approx(rms[0] if om > lo_fold else rms[-1], rel=1e-7)
    # the jump of the up-sweep lands on the only state there is; the time domain agrees
    k = int(np.nonzero(states.up.jumped)[0][0])
    assert OMEGAS[k - 1] < hi_fold < OMEGAS[k] and count[k] == 1
    sim = hbcore.simulate(duffing(), float(OMEGAS[k]))
    assert sim.success and abs(sim.rms - states.up.rms[k]) < 1e-6 * sim.rms


def test_stability_classes_match_hill_and_time_domain_monodromy(states):
    br, = states.branches
    assert br.success and br.stable is not None
    lo_fold, hi_fold = states.folds
    mid = 1.5
    rows = states.states_at(mid)
    assert [r["stable"] for r in sorted(rows, key=lambda r: r["rms"])] == [True, False, True]
    assert [r["n_unstable"] for r in sorted(rows, key=lambda r: r["rms"])] == [0, 1, 0]
    # Every grid state in the hysteresis range: the Hill class equals the class from the
    # time-domain orbit's monodromy matrix (shooting started at the HB state).
    idx = np.nonzero(br.on_grid & (br.omega > lo_fold + 0.05) & (br.omega < hi_fold - 0.05))[0][::7]
    assert idx.size >= 5 and not np.all(br.stable[idx]) and np.any(br.stable[idx])
    system = duffing()
    for i in idx:
        a = br.coefficients[i]
        x0 = np.array([BASIS.evaluate(a, np.zeros(1))[0, 0], br.omega[i] * BASIS.evaluate(BASIS.differentiate(a), np.zeros(1))[0, 0]])
        sim = hbcore.simulate(system, float(br.omega[i]), steady_state="shooting", transient_periods=0, x0=x0,
                              monodromy=True)
        assert sim.period_change < 1e-8 and abs(sim.rms - br.rms[i]) < 1e-5 * br.rms[i]  # the same orbit
        mu = np.linalg.eigvals(sim.monodromy)
        assert bool(np.all(np.abs(mu) < 1.0)) == bool(br.stable[i])
        assert sim.success == bool(br.stable[i])  # simulate reports an unstable orbit as such
        assert np.sort(np.abs(mu)) == pytest.approx(np.sort(np.abs(br.multipliers[i])), rel=1e-8)  # measured 1e-9


def test_unconverged_points_are_nan_and_warned_once(caplog):
    """The old behaviour (`folds='ignore'`): the sweep loses the branch at the fold."""
    with caplog.at_level(logging.WARNING, logger="hbcore"):
        fr = hbcore.frequency_response(duffing(), OMEGAS, BASIS, folds="ignore")
    bad = ~fr.converged
    assert bad.sum() > 10 and np.all(OMEGAS[bad] > 1.8)
    assert np.all(np.isnan(fr.rms[bad])) and np.all(np.isnan(fr.amplitudes[bad]))
    assert np.all(np.isnan(fr.coefficients[bad])) and np.all(np.isfinite(fr.raw_coefficients))
    assert np.all(np.isfinite(fr.rms[~bad]))
    warnings = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == 1 and "folds='follow'" in warnings[0].getMessage()
    assert not np.isfinite(fr.solution(int(np.nonzero(bad)[0][0])).rms)


def test_friction_sweep_through_folds():
    system = friction_duffing()
    fr = hbcore.frequency_response(system, OMEGAS, hbcore.FourierBasis(15))
    assert fr.success and len(fr.folds) == 2 and fr.jumped.sum() == 1
    br = hbcore.continue_response(system, (0.5, 2.5), hbcore.FourierBasis(15))
    assert br.success
    assert np.allclose(sorted(p.value for p in fr.folds), sorted(p.value for p in br.folds), atol=1e-8)
    k = int(np.nonzero(fr.jumped)[0][0])
    sim = hbcore.simulate(system, float(OMEGAS[k]))  # one state beyond the fold: the sweep is on it
    # Nh = 15 truncation of the tanh law: 1.7e-3 measured (7e-5 at Nh = 30, 2e-6 at Nh = 60)
    assert abs(sim.rms - fr.rms[k]) < 3e-3 * sim.rms


def test_multidof_chain_sweep_through_folds():
    system = hbcore.models.duffing_chain(n_dof=3, cubic_springs=[0], k3=0.5, force=0.1, damping=0.02)
    omegas = np.linspace(0.2, 2.0, 91)
    basis = hbcore.FourierBasis(5)
    fr = hbcore.frequency_response(system, omegas, basis)
    assert fr.success and fr.rms.shape == (91, 3)
    assert len(fr.folds) == 4 and fr.jumped.sum() == 2  # two resonances bend over, each jumps once
    br = hbcore.continue_response(system, (0.2, 2.0), basis)
    assert np.allclose(sorted(p.value for p in fr.folds), sorted(p.value for p in br.folds), atol=1e-7)
    ref = hbcore.frequency_response(system, omegas, basis, folds="ignore")
    assert (~ref.converged).sum() > 0  # without following the folds the same sweep loses points
    same = ref.converged & ~np.cumsum(fr.jumped).astype(bool)  # before the first jump both agree
    assert np.allclose(fr.rms[same], ref.rms[same], rtol=1e-9)


def test_steady_states_plot_and_exports(states, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image
    import matplotlib.pyplot as plt

    ax = states.plot()
    labels = ax.get_legend_handles_labels()[1]
    assert {"stable", "unstable", "fold"} <= set(labels)
    styles = {line.get_linestyle() for line in ax.get_lines() if len(line.get_xdata()) > 2}
    assert styles == {"-", "--"}
    assert ax.get_xlabel() == r"$\Omega$" and "rms" in ax.get_ylabel()
    png = tmp_path / "steady.png"
    ax.figure.savefig(png, dpi=60)
    plt.close(ax.figure)
    img = matplotlib.image.imread(png)
    assert img.ndim == 3 and img.shape[0] > 100 and np.std(img[..., :3]) > 0.05  # not blank
    # a FrequencyResponse plots too (was AttributeError), as does the generic Branch
    ax = hbcore.plot_response(states.up)
    assert ax.get_lines() and "fold" in ax.get_legend_handles_labels()[1]
    plt.close(ax.figure)
    ax = states.branches[0].branch.plot()
    plt.close(ax.figure)
    path = states.to_csv(tmp_path / "states.csv", grid_only=True)
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == sum(states.n_states()[0])
    assert {"branch", "omega", "rms", "stable", "n_unstable"} <= set(rows[0])
    import pandas  # in the test extra: this check never skips

    df = states.to_dataframe()
    assert isinstance(df, pandas.DataFrame) and len(df) == sum(b.n_points for b in states.branches)
    grid = states.to_dataframe(grid_only=True)  # the same numbers as the CSV, column by column
    assert list(grid.columns) == list(rows[0]) and len(grid) == len(rows)
    np.testing.assert_array_equal(grid["omega"].to_numpy(), [float(r["omega"]) for r in rows])
    np.testing.assert_allclose(grid["rms"].to_numpy(), [float(r["rms"]) for r in rows], rtol=1e-12)
    assert list(grid["stable"]) == [r["stable"] == "True" for r in rows]


def test_steady_states_finds_a_branch_the_first_continuation_misses():
    """Upper fold outside the grid: the first continuation runs along the upper branch only; the
    down-sweep's lower states seed a second branch (lower + unstable, joined at the lower fold)."""
    grid = np.linspace(0.5, 1.7, 49)
    ss = hbcore.steady_states(duffing(), grid, BASIS)
    assert ss.success and len(ss.branches) == 2 and len(ss.folds) == 1
    count, stable = ss.n_states()
    lo_fold = ss.folds[0]
    assert np.all((count == 3) == (grid > lo_fold)) and np.all(stable == np.where(count == 3, 2, 1))


def test_steady_sweeps_skip_the_substeps_and_keep_their_states():
    """steady_states sweeps one problem up and down and sends a point its warm starts cannot
    reach to the fold crossing at once (issue 22): every state equals frequency_response's bit
    for bit, with fewer Newton steps where the up-sweep passes the upper fold (measured at this
    case: 336 -> 192 at that point, 544 -> 400 over the up-sweep)."""
    ss = hbcore.steady_states(duffing(), OMEGAS, BASIS, stability=False)
    for fr, grid in ((ss.up, OMEGAS), (ss.down, OMEGAS[::-1])):
        plain = hbcore.frequency_response(duffing(), grid, BASIS)
        assert np.array_equal(fr.converged, plain.converged) and fr.converged.all()
        assert np.array_equal(fr.coefficients, plain.coefficients)
        assert np.all(fr.iterations <= plain.iterations)
    plain_up = hbcore.frequency_response(duffing(), OMEGAS, BASIS)
    fold = int(np.argmax(plain_up.crossings))
    assert plain_up.crossings[fold] == 1 and ss.up.iterations[fold] < plain_up.iterations[fold]
    assert int(np.sum(ss.up.iterations)) < int(np.sum(plain_up.iterations))
