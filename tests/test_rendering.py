"""Plots and the progress bar, rendered: Agg backend, PNG written, opened and checked.

A plot test that only calls the function proves nothing; these check what is drawn (the line
data against the branch, the line style against stability, the markers against the special
points and the multipliers) and that the PNG is a real picture (not blank).
"""

import io
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import hbcore  # noqa: E402


@pytest.fixture(scope="module")
def duffing_branch():
    s = hbcore.System(1.0, 0.05, 1.0, forcing={"cos": {1: 0.18}}, nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])
    br = hbcore.continue_response(s, (0.5, 2.5), hbcore.FourierBasis(5), stability="hill")
    assert br.success and len(br.folds) == 2
    return br


def _png(fig, tmp_path, name):
    path = hbcore.write_figure(tmp_path / f"{name}.png", fig)
    plt.close(fig)
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    rgb = img[..., :3].reshape(-1, 3)
    # non-trivial: not one flat colour, and a fair number of ink (non-white) pixels
    ink = np.mean(np.any(rgb < 0.9, axis=1))
    assert rgb.std() > 0.05 and 0.005 < ink < 0.6, (rgb.std(), ink)
    return img


def test_plot_response_draws_the_branch_by_stability(duffing_branch, tmp_path):
    br = duffing_branch
    fig, ax = plt.subplots()
    assert hbcore.plot_response(br, ax, label="Nh = 5") is ax
    styles = [ln.get_linestyle() for ln in ax.get_lines()]
    curves = [ln for ln, st in zip(ax.get_lines(), styles) if st in ("-", "--") and len(ln.get_xdata())]
    legend = {ln.get_label(): ln.get_linestyle() for ln in ax.get_lines() if not len(ln.get_xdata())}
    assert legend == {"stable": "-", "unstable": "--"}  # the style legend entries (no data)
    # stable - unstable - stable between the two folds: three runs, the middle one dashed
    assert [ln.get_linestyle() for ln in curves] == ["-", "--", "-"]
    x = np.concatenate([ln.get_xdata() for ln in curves])
    y = np.concatenate([ln.get_ydata() for ln in curves])
    assert x.size == br.values.size + 2  # neighbouring runs share their end point
    np.testing.assert_allclose(np.unique(x), np.unique(br.values))
    unstable = np.nonzero(~br.stable)[0]  # the dashed run: first unstable point to the next stable one
    np.testing.assert_allclose(curves[1].get_xdata()[[0, -1]], br.values[[unstable[0], unstable[-1] + 1]])
    assert np.max(y) == pytest.approx(np.max(br.rms_ac.ravel() if br.rms_ac.ndim == 1 else br.rms_ac[:, 0]))
    # one marker per fold, at the fold's parameter value
    marks = [ln for ln in ax.get_lines() if ln.get_linestyle() in ("None", "none", "")]
    assert sorted(float(m.get_xdata()[0]) for m in marks) == pytest.approx(sorted(p.value for p in br.folds))
    _png(fig, tmp_path, "response")


def test_plot_multipliers_places_every_multiplier(duffing_branch, tmp_path):
    br = duffing_branch
    fig, ax = plt.subplots()
    hbcore.plot_multipliers(br.multipliers, ax)
    circle, inside, outside = ax.get_lines()[:3]
    np.testing.assert_allclose(np.hypot(circle.get_xdata(), circle.get_ydata()), 1.0, atol=1e-12)
    mu = np.ravel(br.multipliers)
    unstable = np.abs(mu) > 1 + 1e-6
    assert unstable.any() and (~unstable).any()  # the branch between the folds is unstable
    np.testing.assert_allclose(outside.get_xdata() + 1j * outside.get_ydata(), mu[unstable])
    np.testing.assert_allclose(inside.get_xdata() + 1j * inside.get_ydata(), mu[~unstable])
    _png(fig, tmp_path, "multipliers")


def test_progress_bar_renders_and_can_be_turned_off(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    with hbcore.ProgressBar(4, enabled=True, label="sweep") as bar:
        for _ in range(4):
            bar.update()
    text = err.getvalue()
    assert text.endswith("\n") and "\r" in text
    last = text.rstrip("\n").split("\r")[-1]
    assert last.startswith("sweep [" + "#" * 30 + "] 4/4")  # a full bar at the end
    frames = [f for f in text.split("\r") if f]
    # drawn at the start (issue 12), then at most every 0.1 s, and always at the end
    assert frames[0].startswith("sweep [" + "-" * 30 + "] 0/4")
    # off, and "auto" on a non-terminal stream: nothing written
    err.truncate(0), err.seek(0)
    for enabled in (False, None):
        with hbcore.ProgressBar(3, enabled=enabled) as bar:
            bar.update(3)
    assert err.getvalue() == ""
    # a callable receives (done, total) and nothing is drawn
    calls = []
    with hbcore.ProgressBar(2, enabled=lambda d, t: calls.append((d, t))) as bar:
        bar.update()
        bar.update()
    assert calls == [(1, 2), (2, 2)] and err.getvalue() == ""


def test_progress_of_a_sweep_and_a_map_reports_every_step():
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}})
    calls = []
    hbcore.frequency_response(s, np.linspace(0.5, 1.5, 7), hbcore.FourierBasis(1),
                              progress=lambda d, t: calls.append((d, t)))
    assert calls[-1] == (7, 7) and [d for d, _ in calls] == sorted(d for d, _ in calls)
    calls.clear()
    hbcore.response_map(_row, [0.1, 0.2, 0.3], np.array([0.8, 1.2]), hbcore.FourierBasis(1),
                        progress=lambda d, t: calls.append((d, t)))
    assert calls == [(1, 3), (2, 3), (3, 3)]


def _row(c):
    return hbcore.System(1.0, c, 1.0, forcing={"sin": {1: 1.0}})
