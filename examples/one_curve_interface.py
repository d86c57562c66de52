r"""One Duffing response read through every curve type with the one interface (docs/results.md).

    x'' + 0.02 x' + x + 0.1 x³ = 0.2 cos(Ωt),   Nh = 9,   Ω = 0.5 ... 2.5

The same response is computed five ways — a sweep through the folds (``frequency_response``),
continuation with Hill stability (``continue_response``), a one-row map (``response_map``), a
sweep with the harmonic count chosen per point through the folds (``adaptive_response``) and a
plain sweep that does not follow folds (``folds='ignore'``, which
loses the branch) — and every result is read with the same members: ``status`` (how the whole
run ended), ``curve_status``, ``point_status``, ``rms`` (NaN where a point is not an answer),
``table()``/``to_csv``, ``plot()``.  The sweeps, adaptive or not, are one type
(``FrequencyResponse``).  Checks returned by :func:`main`: the curves agree where they are on the
same state; the sweep that does not follow folds is ``PARTIAL`` with NaN exactly at its failed
points.

Run ``python examples/one_curve_interface.py [--out-dir DIR] [--fast]``.
"""

import argparse
import os
import tempfile

import numpy as np

import hbcore


def duffing(c=0.02):
    return hbcore.System(mass=1.0, damping=c, stiffness=1.0, forcing={"cos": {1: 0.2}},
                         nonlinearities=[hbcore.Nonlinearity("0.1*x**3")])


def main(out_dir=None, fast=False):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    out_dir = out_dir or tempfile.mkdtemp(prefix="hbcore_")
    omegas = np.linspace(0.5, 2.5, 21 if fast else 81)
    basis = hbcore.FourierBasis(9)
    curves = {
        "sweep": hbcore.frequency_response(duffing(), omegas, basis),
        "branch": hbcore.continue_response(duffing(), omegas, basis, mode="auto", stability="hill"),
        "map": hbcore.response_map(duffing, [0.02], omegas, basis),
        "adaptive": hbcore.adaptive_response(duffing(), omegas, rtol=1e-8, n_min=3, n_max=48),
        "sweep_no_folds": hbcore.frequency_response(duffing(), omegas, basis, folds="ignore"),
    }
    out = {"files": {}, "curve_status": {}, "status": {}, "n_points": {}, "types": {}}
    for name, curve in curves.items():  # the same members on every type
        out["types"][name] = type(curve).__name__
        out["curve_status"][name] = str(curve.curve_status)
        out["status"][name] = str(curve.status)  # how the whole run ended (FINISHED: a continuation)
        out["n_points"][name] = curve.n_points
        out["files"][name] = curve.to_csv(os.path.join(out_dir, f"{name}.csv"))
    sweep, branch, one_row, lost = (curves[k] for k in ("sweep", "branch", "map", "sweep_no_folds"))
    # below the lower fold (Ω = 1.128) there is one state per Ω, and the branch passes there once,
    # at its start: its first grid points are the sweep's states
    below = omegas < 1.1
    first = branch.rms[branch.on_grid][: below.sum()]
    out["branch_vs_sweep"] = float(np.max(np.abs(first - sweep.rms[below])))
    out["map_vs_sweep"] = float(np.max(np.abs(one_row.rms[0] - sweep.rms)))
    adaptive = curves["adaptive"]
    # the same state at every Ω, the jump past the upper fold at the same point
    out["adaptive_vs_sweep"] = float(np.max(np.abs(adaptive.rms - sweep.rms) / sweep.rms))
    out["adaptive_jumps_with_sweep"] = bool(np.array_equal(adaptive.jumped, sweep.jumped) and sweep.jumped.any())
    out["adaptive_harmonics"] = sorted(set(adaptive.n_harmonics.tolist()))
    ok = np.array([s.ok for s in lost.point_status])
    out["lost_points"] = int((~ok).sum())
    out["nan_exactly_where_failed"] = bool(np.array_equal(np.isnan(lost.rms), ~ok))
    out["failed_statuses"] = sorted({str(s) for s in lost.point_status if not s.ok})
    out["unstable_points"] = int((~branch.stable).sum())
    fig = Figure(figsize=(11, 4))
    a1, a2 = fig.subplots(1, 2)
    branch.plot(a1, label="continue_response (Hill)")
    sweep.plot(a1, label="frequency_response", color="0.4")
    lost.plot(a2, label="folds='ignore' (NaN: gaps)")
    a2.set_xlim(omegas[0], omegas[-1])  # the lost points are a gap up to the end of the grid
    a1.set_title("one curve, two methods")
    a2.set_title(f"{out['lost_points']} points lost past the fold")
    fig.tight_layout()
    out["png"] = hbcore.write_figure(os.path.join(out_dir, "one_curve_interface.png"), fig)
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out-dir")
    parser.add_argument("--fast", action="store_true")
    args = parser.parse_args()
    res = main(args.out_dir, args.fast)
    for key, value in res.items():
        print(f"{key}: {value}")
