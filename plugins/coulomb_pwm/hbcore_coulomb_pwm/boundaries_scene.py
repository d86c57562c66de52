"""Scene ``fig5_boundaries``: the curves a fig5 map shows only in its pixels, computed as curves.

Per load panel, three computations:

1. **The map** of :class:`~hbcore_coulomb_pwm.scenes.Fig5` (rows of α, each a warm-started sweep
   in Ω), drawn as there.
2. **The search for boundaries**: ``n_scan`` rows are continued in Ω with Hill stability and
   branch points (``hbcore.continue_response``, the regularised law); every fold, period
   doubling or branch point found on them is followed in α by ``hbcore.bifurcation_curve`` and
   drawn.  On this oscillator none is found, which is structural: one DOF with dissipative
   friction has ``|μ₁μ₂| ≤ exp(−2ζT) < 1`` (no Neimark–Sacker), and its rows do not fold (no
   jump); the map has no unstable or jump region, and the scene says so rather than drawing any.
3. **The resonance ridge**: the peak of θ_rms along the branch (``ResponseBranch.peak``),
   followed in α by ``hbcore.bifurcation_curve`` (the peak condition, regularised law,
   ``curve_eps``).  The PWM load sampled by the AFT has kinks in α (a sample crossing a pulse
   edge or a zero of the clipped series), where the curve can stop: a piece that would need a
   step below ``curve_ds_min`` stops (with the default of the continuation, 1e-8, a piece
   crawled into a kink: 48 of its 54 points within 1e-5 of α = 0.4939); it is then restarted
   ``restart_step`` further on from a new peak, and drawn piece by piece.

The metadata gives the CPU of the map, of the ridge and of the boundary search (``cpu_map_s``,
``cpu_ridge_s``, ``cpu_scan_s``: this process's CPU time, the map's with that of its worker
processes; where the platform cannot tell a child's CPU time and the map ran on workers, the sum
of its points' solve times, which are wall times) and ``cpu_ratio_map_over_ridge``.
"""

import time

try:
    import resource
except ImportError:  # (not on Windows)
    resource = None

import numpy as np

import hbcore

from .scenes import POINT_COLUMNS, P, _PaperScene, _check_omegas, _columns, _contour, _fig, _map_params
from .scenes import _map_rows, _system_kwargs, build_system

__all__ = ["Fig5Boundaries", "SCENES", "ridge"]

#: Meaning and unit of every column of ``fig5_boundaries.csv`` (the curves).
CURVE_COLUMNS = {
    "kind": ("ridge (the resonance peak of θ_rms followed in α) or the kind of a bifurcation curve", "text"),
    "piece": ("number of the continuation piece (a curve restarted past a kink of the sampled load)",
              "dimensionless"),
    **{k: POINT_COLUMNS[k] for k in ("load", "alpha", "omega")},
    "theta_rms": ("rms of θ at the curve's point (on the ridge: the peak)", "rad"),
}

#: Special points of a row that start a boundary curve.
BOUNDARY_KINDS = ("fold", "period_doubling", "branch_point", "neimark_sacker")


def _family(params, load):
    """``α -> System`` of one panel with the regularised law of the curves."""
    kwargs = _system_kwargs(params, load=load, friction="regularized", eps=params["curve_eps"])

    def family(alpha):
        return build_system(alpha=float(alpha), **kwargs)

    return family


def ridge(params, load):
    """The resonance ridge of one panel: a list of ``hbcore.bifurcation_curve`` pieces (peak curves in α).

    Starts at the middle of ``[alpha_min, alpha_max]`` and goes both ways; a piece that stops
    before the end is followed by one restarted ``restart_step`` further on.
    """
    family = _family(params, load)
    basis = hbcore.FourierBasis(params["curve_harmonics"])
    window = (params["peak_omega_min"], params["peak_omega_max"])
    lo, hi = params["alpha_min"], params["alpha_max"]
    arclength = hbcore.PseudoArclength(ds=0.02, ds_min=params["curve_ds_min"], ds_max=params["curve_ds_max"])
    pieces = []
    for direction in (-1, +1):
        a = 0.5 * (lo + hi)
        for _ in range(params["max_restarts"] + 1):
            if not lo <= a <= hi or (direction < 0 and a == lo) or (direction > 0 and a == hi):
                break
            branch = hbcore.continue_response(family(a), window, basis, x0=np.zeros(basis.n_coef))
            span = (lo, a) if direction < 0 else (a, hi)
            piece = hbcore.bifurcation_curve(family, branch.peak("rms"), span, lam0=a, arclength=arclength)
            if piece.n_points:
                pieces.append(piece)
            if piece.success or not piece.n_points:
                break
            reached = piece.values.min() if direction < 0 else piece.values.max()
            a = min(max(reached + direction * params["restart_step"], lo), hi)
    return pieces


def boundaries(params, load):
    """Bifurcation curves started from the special points of ``n_scan`` rows: ``(curves, found)``."""
    family = _family(params, load)
    basis = hbcore.FourierBasis(params["curve_harmonics"])
    curves, found = [], {}
    lo, hi = params["alpha_min"], params["alpha_max"]
    for a in np.linspace(lo, hi, params["n_scan"] + 2)[1:-1]:
        br = hbcore.continue_response(family(a), (params["omega_min"], params["omega_max"]), basis,
                                      x0=np.zeros(basis.n_coef), stability="hill")
        for p in br.special_points:
            if p.kind not in BOUNDARY_KINDS:
                continue
            found[p.kind] = found.get(p.kind, 0) + 1
            try:
                curves.append(hbcore.bifurcation_curve(family, p, (lo, hi), lam0=float(a), basis=basis))
            except hbcore.ArgumentError:  # a kind without a defining condition yet (Neimark–Sacker)
                continue
    return curves, found


def _cpu():
    """CPU seconds of this process and of its children that have ended (a map's workers)."""
    if resource is None:
        return time.process_time()
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + r.ru_utime + r.ru_stime


def _curve_rows(load, kind, curves):
    rows = []
    for k, c in enumerate(curves):
        rms = c.extra["peak"] if "peak" in c.extra else c.rms
        for i in range(c.n_points):
            rows.append(dict(load=load, kind=kind, piece=k, alpha=float(c.values[i]), omega=float(c.omega[i]),
                             theta_rms=float(rms[i])))
    return rows


class Fig5Boundaries(_PaperScene):
    name = "fig5_boundaries"
    # beyond the paper: on request (`hbcore run fig5_boundaries`), not part of the default study
    # (it added 19 s to the main job's 91 s)
    default_run = False
    title = "Fig. 5 with its curves: stability boundaries, jumps (none) and the resonance ridge over the maps"
    parameters = dict(_map_params([0.1, 0.6]), **{
        "curve_harmonics": P(12, "harmonics Nh of the curves and the scanned rows", kind="int", minimum=1,
                             maximum=200),
        "curve_eps": P(0.05, "relative tanh regularisation of the curves' law (the peak condition needs a smooth law)",
                       minimum=0.0, strict_minimum=True),
        "curve_ds_max": P(0.1, "largest continuation step of the curves", minimum=0.0, strict_minimum=True),
        "curve_ds_min": P(1e-4, "smallest continuation step of the ridge: a piece that needs a shorter one (at a kink "
                          "of the sampled load in α) stops there and is restarted `restart_step` further on",
                          minimum=0.0, strict_minimum=True),
        "peak_omega_min": P(0.5, "first frequency of the branches whose peak starts the ridge", minimum=0.0,
                            strict_minimum=True),
        "peak_omega_max": P(1.6, "last frequency of those branches", minimum=0.0, strict_minimum=True),
        "restart_step": P(0.01, "α step past a point where a ridge piece stopped", minimum=0.0, strict_minimum=True),
        "max_restarts": P(4, "restarts of the ridge per direction", kind="int", minimum=0, maximum=100),
        "n_scan": P(2, "rows continued with stability to search for boundaries", kind="int", minimum=0, maximum=100),
    })

    def check(self, params):
        _check_omegas(params)
        if params["peak_omega_max"] <= params["peak_omega_min"]:
            raise hbcore.ArgumentError(f"`peak_omega_max` = {params['peak_omega_max']} must be > `peak_omega_min` = "
                                       f"{params['peak_omega_min']}.")
        if params["alpha_max"] <= params["alpha_min"]:
            raise hbcore.ArgumentError(f"`alpha_max` = {params['alpha_max']} must be > `alpha_min` = "
                                       f"{params['alpha_min']} (the curves follow α).")

    def compute(self, params, *, progress=None):
        c0 = _cpu()
        rows, alphas, omegas = _map_rows(params, progress, self.name)
        # (the points' times are wall times: on a busy machine several times the CPU they took)
        cpu_map = (_cpu() - c0 if resource is not None or params["workers"] == 1
                   else float(sum(r["time_s"] for r in rows)))
        curve_rows, found, stopped = [], {}, 0
        panels = []
        cpu_ridge = cpu_scan = 0.0
        for L in params["loads"]:
            c0 = time.process_time()
            pieces = ridge(params, L)
            c1 = time.process_time()
            bifs, kinds = boundaries(params, L)
            cpu_ridge, cpu_scan = cpu_ridge + c1 - c0, cpu_scan + time.process_time() - c1
            stopped += sum(not p.success for p in pieces)
            for k, v in kinds.items():
                found[k] = found.get(k, 0) + v
            curve_rows += _curve_rows(L, "ridge", pieces)
            for c in bifs:
                curve_rows += _curve_rows(L, c.kind, [c])
            panels.append((L, pieces, bifs))
        fig = self._figure(rows, alphas, omegas, panels)
        n_map = len(rows)
        meta = {
            "method": (f"map: rows of α, each a warm-started sweep ({params['friction']}, Nh={params['n_harmonics']}); "
                       f"curves: hbcore.bifurcation_curve in α (regularised law, ε = {params['curve_eps']}, "
                       f"Nh={params['curve_harmonics']})"),
            "points": n_map, "curve_points": len(curve_rows),
            "cpu_map_s": cpu_map, "cpu_ridge_s": cpu_ridge, "cpu_scan_s": cpu_scan,
            "cpu_ratio_map_over_ridge": cpu_map / cpu_ridge if cpu_ridge > 0 else float("nan"),
            "boundary_points_found": found,
            "boundaries": ("none: no fold, period doubling or branch point on the scanned rows (one DOF with "
                           "dissipative friction cannot have a Neimark-Sacker point), so the map has no unstable or "
                           "jump region" if not found else f"followed from {found}"),
            "ridge_pieces_stopped": stopped,
        }
        return hbcore.SceneOutput(tables={"fig5_boundaries_map": rows, self.name: curve_rows},
                                  figures={self.name: fig}, metadata=meta,
                                  columns=_columns("fig5_boundaries_map", **{self.name: CURVE_COLUMNS}))

    @staticmethod
    def _figure(rows, alphas, omegas, panels):
        n = len(panels)
        fig, ax = _fig(1, n, size=(6.0, 4.4))
        for k, (L, pieces, bifs) in enumerate(panels):
            a = ax[0, k]
            _contour(a, rows, L, alphas, omegas, rf"({chr(97 + k)}) $r\mu_s Q/T_p$ = {L}")
            for j, c in enumerate(pieces):
                a.plot(c.omega, c.values, color="w", lw=1.8, label="resonance ridge" if j == 0 else None)
            for c in bifs:
                a.plot(c.omega, c.values, color="r", lw=1.5, label=c.kind)
            if pieces or bifs:
                a.legend(loc="upper right", fontsize=8)
        return fig


SCENES = (Fig5Boundaries,)
