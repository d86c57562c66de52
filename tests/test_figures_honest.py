"""Figures and summaries draw and say only what was computed (issue 23): line styles read back
against the branches' stability, fold markers against the folds, labels naming the DOF and the
unit, the SteadyStates summary's multi-state ranges against the per-Ω state counts."""

import numpy as np
import pytest
from matplotlib.figure import Figure

import hbcore

BASIS = hbcore.FourierBasis(5)


@pytest.fixture(scope="module")
def hardening():
    duffing = hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, forcing={"cos": {1: 0.2}},
                            nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    return hbcore.steady_states(duffing, np.linspace(0.5, 2.5, 81), BASIS)


def _axes():
    return Figure().subplots()


def _styled_points(ax):
    """(x, y) of the points drawn solid and of those drawn dashed (data lines only)."""
    solid, dashed = [], []
    for line in ax.get_lines():
        x, y = np.asarray(line.get_xdata(), dtype=float), np.asarray(line.get_ydata(), dtype=float)
        if x.size < 2:
            continue
        (solid if line.get_linestyle() == "-" else dashed if line.get_linestyle() == "--" else []).append((x, y))
    return solid, dashed


def test_steady_states_figure_draws_the_stability_it_computed(hardening):
    ss = hardening
    ax = _axes()
    ss.plot(ax)
    solid, dashed = _styled_points(ax)
    assert dashed, "the unstable middle branch must be drawn dashed"
    for br in ss.branches:
        assert br.stable is not None
        for i in range(br.n_points):
            w, r = float(br.omega[i]), float(br.rms[i])
            on = [any(np.any((x == w) & (y == r)) for x, y in lines) for lines in (solid, dashed)]
            # a point where stability changes ends one run and starts the next: drawn both ways
            neighbours = br.stable[max(i - 1, 0):i + 2]
            if np.all(neighbours == br.stable[i]):
                assert on == [bool(br.stable[i]), not br.stable[i]], (i, w, br.stable[i])
    # a fold marker at every fold, at the fold's Ω
    marks = [float(line.get_xdata()[0]) for line in ax.get_lines() if line.get_marker() == "o"
             and len(line.get_xdata()) == 1]
    assert sorted(marks) == pytest.approx(sorted(ss.folds), abs=1e-12) and len(ss.folds) == 2
    assert ax.get_ylabel() == r"$x_\mathrm{rms}$" and ax.get_xlabel() == r"$\Omega$"


def test_summary_states_the_multi_state_range_exactly(hardening):
    """Three states between the folds (1.12758, 1.81783), one elsewhere: the summary's range is
    the fold interval, and every grid Ω inside it (and only those) has more than one state."""
    ss = hardening
    count, _ = ss.n_states()
    (lo, hi), = ss.multistable_ranges()
    assert (lo, hi) == pytest.approx(ss.folds, abs=0)
    inside = (ss.omega > lo) & (ss.omega < hi)
    assert np.array_equal(count > 1, inside) and np.all(count[inside] == 3) and np.all(count[~inside] == 1)
    assert f"more than one state for Ω in [{lo:.6g}, {hi:.6g}];" in repr(ss)


def test_summary_lists_separate_ranges_separately():
    """Two separate multi-state ranges are two intervals, never one span over the single-state
    gap between them: the 2-DOF chain's two resonances, each bent over by its cubic spring."""
    s = hbcore.load_model("duffing_chain", n_dof=2, k3=0.5, force=0.15, damping=0.02)
    ss = hbcore.steady_states(s, np.linspace(0.4, 2.2, 73), hbcore.FourierBasis(3))
    count, _ = ss.n_states()
    ranges = ss.multistable_ranges()
    for w, c in zip(ss.omega, count):
        assert (c > 1) == any(a <= w <= b for a, b in ranges), (w, c, ranges)
    assert len(ranges) >= 2, (ranges, ss)
    single_between = [w for w, c in zip(ss.omega, count) if ranges[0][1] < w < ranges[1][0] and c == 1]
    assert single_between  # the gap the old "Ω in [min, max]" summary hid
    assert " ∪ " in repr(ss)


def test_labels_name_the_dof_and_the_unit():
    s = hbcore.load_model("duffing_chain", n_dof=2, k3=0.5, force=0.1, damping=0.05)
    ss = hbcore.steady_states(s, np.linspace(0.5, 2.0, 31), hbcore.FourierBasis(3))
    ax = _axes()
    ss.plot(ax, dof=1)
    assert ax.get_ylabel() == r"$q_{1,\mathrm{rms}}$" and "x_" not in ax.get_ylabel()
    ax = _axes()
    hbcore.plot_response(ss.up, ax, dof=0, measure="mean", unit="m")
    assert ax.get_ylabel() == r"$\bar{q}_{0}$ (m)"
    ax = _axes()
    hbcore.plot_curve([1.0, 2.0], [0.1, 0.2], ax=ax, symbol=r"\theta", unit="rad")
    assert ax.get_ylabel() == r"$\theta_\mathrm{rms}$ (rad)"


def test_several_branches_are_named_in_the_legend(hardening):
    ss = hardening
    ax = _axes()
    ss.plot(ax)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    if len(ss.branches) > 1:
        assert all(f"branch {k}" in labels for k in range(len(ss.branches)))
    assert "stable" in labels and "unstable" in labels and "fold" in labels


def test_partial_verdicts_draw_no_stability_between_the_judged_points():
    """fig4's case: stability judged at a few points.  The line is dash-dot ('stability not
    computed'), the judged points are marked; a verdict at every point draws solid/dashed runs."""
    x = np.linspace(0.0, 1.0, 9)
    y = x**2
    partial = [None, True, None, None, False, None, None, True, None]
    ax = _axes()
    hbcore.plot_curve(x, y, partial, ax)
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 1 and ln.get_linestyle() != "None"]
    assert [ln.get_linestyle() for ln in lines] == ["-."]
    drawn = {ln.get_marker(): list(ln.get_xdata()) for ln in ax.get_lines() if ln.get_marker() in ("o", "x")
             and len(ln.get_xdata())}
    assert drawn == {"o": [x[1], x[7]], "x": [x[4]]}
    assert "stability not computed" in [t.get_text() for t in ax.get_legend().get_texts()]
    full = [True] * 4 + [False] * 3 + [True] * 2
    ax = _axes()
    hbcore.plot_curve(x, y, full, ax)
    styles = [(ln.get_linestyle(), list(ln.get_xdata())) for ln in ax.get_lines()
              if len(ln.get_xdata()) > 1 and ln.get_linestyle() != "None"]
    assert styles == [("-", list(x[:5])), ("--", list(x[4:8])), ("-", list(x[7:]))]


def test_summary_sees_a_multi_state_range_between_two_grid_points():
    """The built-in Duffing scene's case: its two folds (1.10016, 1.10338) lie between two grid
    frequencies 0.025 apart, so no grid Ω has three states; the range is still stated, and the
    branch itself crosses the midpoint three times (an independent count)."""
    from hbcore.builtin import duffing

    ss = hbcore.steady_states(duffing(), np.linspace(0.5, 1.5, 41), BASIS)
    assert np.all(ss.n_states()[0] == 1)
    (lo, hi), = ss.multistable_ranges()
    assert (lo, hi) == pytest.approx(ss.folds, abs=0) and hi - lo < 0.025
    mid = 0.5 * (lo + hi)
    crossings = sum(int(np.sum(np.diff(np.sign(br.omega - mid)) != 0)) for br in ss.branches)
    assert crossings == 3
    assert "up to 3 states at one Ω" in repr(ss) and f"[{lo:.6g}, {hi:.6g}]" in repr(ss)
