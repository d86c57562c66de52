"""Studies reproducing the paper (Sections 3-5, Figs. 2-6), plus a free frequency response.

Every scene writes a tidy CSV (one row per solved point: all parameters and the outputs), a JSON
of metadata and PNG figures (see :class:`hbcore.Scene`).  Method: harmonic balance with the
friction law chosen by ``friction`` (default the exact DLFT law), warm-started sweeps (no
continuation: friction does not fold the curves), validated against the exact event-driven
stick-slip integrator :mod:`hbcore_coulomb_pwm.reference` (``method = time_domain`` rows).

Load level: ``load = r·μs·Q/Tp`` as in the paper; ``Q = load·Tp/r_mu``.
"""

import math
import time

import numpy as np

import hbcore

from . import loads as _loads
from . import reference as _ref
from .friction import DEFAULT_EPS, DEFAULT_PENALTY
from .model import FRICTION_LAWS, LOAD_MODELS, make_load, torsional_oscillator

__all__ = ["SCENES", "build_system", "hbm_sweep", "oracle_points", "Fig2", "Fig3", "Fig4", "Fig5",
           "Fig6", "Claims", "Energy", "FRF"]

P = hbcore.Parameter
# Size bounds of the scene parameters: far above any study here, low enough that a typo such as
# `--set n_points=1e9` is refused with the allowed range instead of exhausting memory or time.
MAX_HARMONICS = 1000
MAX_POINTS = 1_000_000
MAX_FREQUENCIES = 10_000
MAX_ROWS = 1000
MAX_WORKERS = 64
TWO_PI = 2.0 * math.pi


def _common():
    """Parameters shared by every scene (system, friction law, load model, basis)."""
    return {
        "zeta": P(0.07, "viscous damping ratio ζ (not printed in the paper)", minimum=0.0),
        "Tp": P(1.0, "forcing amplitude Tp", minimum=0.0, strict_minimum=True),
        "r_mu": P(1.0, "r·μs (effective arm times friction coefficient)", minimum=0.0, strict_minimum=True),
        "friction": P("exact", "friction law", kind="str", choices=FRICTION_LAWS),
        "eps": P(DEFAULT_EPS, "relative tanh regularisation (friction=regularized)", minimum=0.0, strict_minimum=True),
        "penalty": P(DEFAULT_PENALTY, "DLFT penalty εp (friction=exact)", minimum=0.0, strict_minimum=True),
        "n_harmonics": P(25, "harmonics Nh of the HB response", kind="int", minimum=1, maximum=MAX_HARMONICS),
        "load_model": P("pwm", "normal load: pwm (Eq. 10 series), pwm_exact (rectangular pulse)", kind="str",
                        choices=("pwm", "pwm_exact")),
        "load_harmonics": P(50, "harmonics of the pwm series", kind="int", minimum=1, maximum=MAX_HARMONICS),
    }


def _omegas(params):
    if params.get("omegas"):
        return np.asarray(params["omegas"], dtype=float)
    return np.linspace(params["omega_min"], params["omega_max"], params["n_omega"])


def _omega_params(lo=0.1, hi=2.0, n=96):
    return {
        "omega_min": P(lo, "first frequency", minimum=0.0, strict_minimum=True),
        "omega_max": P(hi, "last frequency", minimum=0.0, strict_minimum=True),
        "n_omega": P(n, "number of frequencies", kind="int", minimum=1, maximum=MAX_FREQUENCIES),
        "omegas": P(None, "explicit frequencies (comma list; overrides omega_min/max/n)", kind="floats",
                    minimum=0.0, strict_minimum=True, max_items=MAX_FREQUENCIES),
    }


def _solver_param(n_oracle):
    return {"reference_solver": P("refine", "exact orbits of the time-domain references: refine (hbcore.refine seeded by "
                                  "HB; the oracle at n_oracle of them as the independent check) or oracle (the "
                                  "event-driven integrator at every point: the same numbers, 4x the time)",
                                  kind="str", choices=("refine", "oracle")),
            "n_oracle": P(n_oracle, "time-domain points also solved by the oracle as the check of refine's "
                          "(reference_solver=refine)", kind="int", minimum=0, maximum=MAX_FREQUENCIES)}


def _check_omegas(params):
    if not params.get("omegas") and params["omega_max"] < params["omega_min"]:
        raise ValueError(f"`omega_max` = {params['omega_max']} must be >= `omega_min` = {params['omega_min']}.")


# --------------------------------------------------------------------------------------------
# building blocks (module level: picklable for process executors)
# --------------------------------------------------------------------------------------------
def build_system(*, load=0.6, alpha=1.0, delay_phase=0.0, load_model="pwm", load_harmonics=50, d=None,
                 kappa=1, zeta=0.07, Tp=1.0, r_mu=1.0, friction="exact", eps=DEFAULT_EPS,
                 penalty=DEFAULT_PENALTY):
    """The oscillator for one parameter set (``load = r·μs·Q/Tp``; ``d`` overrides it with ``fourier``)."""
    if load_model == "fourier":
        N = make_load("fourier", d=d, kappa=kappa)
    else:
        N = make_load(load_model, Q=load * Tp / r_mu, alpha=alpha, delay_phase=delay_phase,
                      load_harmonics=load_harmonics)
    return torsional_oscillator(N, zeta=zeta, Tp=Tp, r_mu=r_mu, friction=friction, eps=eps, penalty=penalty)


def _system_kwargs(params, **extra):
    keys = ("load_model", "load_harmonics", "zeta", "Tp", "r_mu", "friction", "eps", "penalty")
    out = {k: params[k] for k in keys if k in params}
    out.update(extra)
    return out


def _basis(params, kappa=1):
    return hbcore.FourierBasis(params["n_harmonics"], params.get("subharmonic", 1) or kappa)


def hbm_sweep(params, omegas, *, tau_g=0.0, refine=False, exact_at=None, **system):
    """Warm-started HB sweep from a zero start (a full-stick start is singular for the DLFT law).

    With a delay ``tau_g > 0`` the load phase ``Ω·τg`` changes with Ω, so the system is rebuilt
    per point and each point warm-starts from the previous one.

    ``refine``: every point also gets the exact orbit's columns (:func:`exact_columns`);
    ``exact_at``: only the points at these frequencies get its stability columns.

    Returns
    -------
    list of dict
        Per point: omega, theta_rms, theta_rms_ac, theta_mean, converged, iterations, time_s,
        energy (Eq. 13, per response period) [+ stable, mu_max, theta_rms_exact, ...].
    """
    basis = _basis(params, system.get("kappa", 1))
    rows = []
    if tau_g == 0.0:
        fr = hbcore.frequency_response(build_system(**system), omegas, basis, x0=np.zeros(basis.n_coef))
        sols = [fr.solution(i) for i in range(len(fr))]
    else:
        sols, x0 = [], np.zeros(basis.n_coef)
        for om in omegas:
            s = hbcore.solve(build_system(delay_phase=math.fmod(om * tau_g, TWO_PI), **system), om, basis, x0=x0)
            sols.append(s)
            if s.success:
                x0 = s
    exact = set(np.round(np.atleast_1d(exact_at), 12)) if exact_at is not None else set()
    for s in sols:
        rows.append(dict(omega=float(s.omega), theta_rms=float(s.rms), theta_rms_ac=float(s.rms_ac),
                         theta_mean=float(s.mean), converged=bool(s.success), iterations=int(s.n_iter),
                         time_s=float(s.time), energy=float(s.dissipated_energy()) if s.success else float("nan")))
        if refine or round(float(s.omega), 12) in exact:
            rows[-1].update(exact_columns(s, rms=refine))
    return rows


#: Harmonics of the exact orbit's coefficients where a scene uses only its measures (rms, mean,
#: energy, stick fraction, multipliers: the orbit's own, whatever the count): one, so that they come
#: from the measures' own quadrature nodes instead of a finer sampling (a fifth of a series refine)
_UNUSED_HARMONICS = 1


def exact_columns(solution, *, rms=True):
    """Exact-orbit columns of one HB point (issue 10): ``stable``, ``mu_max`` and ``theta_rms_exact``.

    The HB solution seeds :func:`hbcore.refine` (event-driven shooting on the set-valued law);
    the multipliers are those of the exact orbit's monodromy with saltation matrices.  An
    unconverged point, or one whose orbit is not found, gets NaN/None and the refine status.
    """
    if not solution.success:
        return dict(stable=None, mu_max=float("nan"), exact_status="NOT_RUN",
                    **({"theta_rms_exact": float("nan")} if rms else {}))
    r = hbcore.refine(solution, n_harmonics=_UNUSED_HARMONICS)
    ok = r.success
    out = dict(stable=bool(r.stable) if ok else None,
               mu_max=float(np.max(np.abs(r.multipliers))) if ok else float("nan"), exact_status=r.status)
    if rms:
        out["theta_rms_exact"] = float(r.orbit.rms[0]) if ok else float("nan")
        out["stick_fraction_exact"] = float(r.stick_fraction[0]) if ok and len(r.stick_fraction) else float("nan")
    return out


def _oracle_load(load, alpha, kind, params, d=None, kappa=1, delay_phase=0.0):
    if d is not None:
        return _loads.FourierLoad(d, kappa, True)
    Q = load * params["Tp"] / params["r_mu"]
    if kind == "exact":
        return _loads.RectangularPulse(Q, alpha, delay_phase)
    return _loads.FourierLoad.pwm(Q, alpha, delay_phase, params["load_harmonics"], clip=True)


def oracle_points(params, omegas, *, load=0.6, alpha=1.0, kind="series", d=None, kappa=1):
    """Exact time-domain steady states (event-driven stick-slip) over ``omegas``, warm-started.

    ``kind``: ``'series'`` (the clipped Eq. (10) series with ``load_harmonics``, as the paper's
    Runge-Kutta check) or ``'exact'`` (rectangular pulse).
    """
    N = _oracle_load(load, alpha, kind, params, d, kappa)
    rows = []
    res = _ref.sweep(omegas, N, zeta=params["zeta"], tp=params["Tp"], r_mu=params["r_mu"])
    for r in res:
        rows.append(dict(omega=float(r.omega), theta_rms=float(r.theta_rms), theta_rms_ac=float(r.theta_rms_ac),
                         theta_mean=float(r.theta_mean), converged=bool(r.success), iterations=int(r.n_periods),
                         time_s=float(r.time), energy=float(r.e_friction), stick_fraction=float(r.stick_fraction),
                         solver="oracle"))
    return rows


def exact_points(params, omegas, *, load=0.6, alpha=1.0, kind="series", d=None, kappa=1):
    """The exact periodic orbits over ``omegas`` by :func:`hbcore.refine` (event-driven shooting on
    the set-valued law), seeded by a warm-started HB sweep of the same load; rows as
    :func:`oracle_points`' (``solver`` = ``'refine'``), the oracle's where the seed or the
    shooting does not converge (``solver`` = ``'oracle'``).

    The same orbits as the oracle's: θ_rms to 3e-11 (measured on the claims' points), at a
    quarter (series: slip segments in closed form, the load's harmonics as forcing) to a third
    (pulse) of its cost.  ``iterations`` are the shooting's Newton steps.
    """
    omegas = np.atleast_1d(np.asarray(omegas, dtype=float))
    if d is not None:
        system = _system_kwargs(params, load_model="fourier", d=list(d), kappa=kappa, friction="exact")
    else:
        system = _system_kwargs(params, load=load, alpha=alpha, load_model="pwm_exact" if kind == "exact" else "pwm",
                                friction="exact")
    basis = hbcore.FourierBasis(params["n_harmonics"], kappa)  # the response's period is the load's
    fr = hbcore.frequency_response(build_system(**system), omegas, basis, x0=np.zeros(basis.n_coef))
    rows, missing = [], []
    for i in range(len(fr)):
        s = fr.solution(i)
        r = hbcore.refine(s, n_harmonics=_UNUSED_HARMONICS) if s.success else None
        if r is None or not r.success:
            missing.append(i)
            rows.append(None)
            continue
        rows.append(dict(omega=float(r.omega), theta_rms=float(r.rms), theta_rms_ac=float(r.rms_ac),
                         theta_mean=float(r.mean), converged=True, iterations=int(r.n_iter), time_s=float(r.time),
                         energy=float(r.dissipated_energy()),
                         stick_fraction=float(r.stick_fraction[0]) if len(r.stick_fraction) else 0.0, solver="refine"))
    if missing:
        ref = oracle_points(params, omegas[missing], load=load, alpha=alpha, kind=kind, d=d, kappa=kappa)
        for i, row in zip(missing, ref):
            rows[i] = row
    return rows


def _check_call(params, omega, kw):
    """The oracle's point at ``omega``, a check of refine's (:func:`check_summary`), as a pool call."""
    return _first_row, (params, [float(omega)]), kw


def _first_row(params, omegas, **kw):
    return oracle_points(params, omegas, **kw)[0]


def check_summary(mine, theirs):
    """The oracle at a few of the refined points, the independent check of :func:`exact_points`:
    refine's rows ``mine`` against the oracle's ``theirs`` (``solver = 'oracle'``) at the same
    points, the largest θ_rms and energy differences, absolute and relative (the scenes' JSON
    ``oracle_check``)."""
    d_th, d_e, rel = [0.0], [0.0], [0.0]
    for m, r in zip(mine, theirs):
        if r["converged"] and m["solver"] == "refine":
            d_th.append(abs(m["theta_rms"] - r["theta_rms"]))
            d_e.append(abs(m["energy"] - r["energy"]))
            rel.append(d_th[-1] / abs(r["theta_rms"]))
    return {"method": "exact orbits by hbcore.refine (seeded by HB); the event-driven oracle at these points",
            "points": len(theirs), "max_abs_theta_rms_difference": max(d_th),
            "max_rel_theta_rms_difference": max(rel), "max_abs_energy_difference": max(d_e)}


class _Batch:
    """The calls of one batch on a scene's pool (:meth:`hbcore.Scene.pool`), each with a tag and its
    progress units (HB sweeps, time-domain points); :meth:`run` gives ``{tag: [answer, ...]}``."""

    def __init__(self):
        self.calls, self.units, self.tags = [], [], []

    def add(self, tag, fn, *args, units=1, **kw):
        self.calls.append((fn, args, kw))
        self.units.append(units)
        self.tags.append(tag)

    def sweep(self, tag, params, omegas, kw, workers, solver):
        """A time-domain sweep (:func:`reference_calls`: its chunks, each a row list)."""
        calls, units = reference_calls(params, omegas, kw, workers, solver)
        self.calls += calls
        self.units += units
        self.tags += [tag] * len(calls)

    def check(self, tag, params, omega, kw):
        """The oracle's point at ``omega`` (a check of refine's, :func:`check_summary`): one row."""
        self.calls.append(_check_call(params, omega, kw))
        self.units.append(1)
        self.tags.append(tag)

    def run(self, pool, bar=None):
        """The batch on ``pool`` (the scene's, :meth:`hbcore.Scene.pool`: serial when it runs
        here), ``bar`` advanced by each call's units."""
        out = {}
        for tag, value in zip(self.tags, pool.map(_call, self.calls, bar=bar, units=self.units)):
            out.setdefault(tag, []).append(value)
        return out


def _joined(parts):
    """The rows of a sweep's chunks, in order."""
    return [r for part in parts for r in part]


def _alpha_grid(params, omegas, alphas, load):
    """HB sweeps over ``omegas`` for each duty ratio of ``alphas`` at ``load`` (one pool call)."""
    return [hbm_sweep(params, omegas, **_system_kwargs(params, load=load, alpha=float(a))) for a in alphas]


def _oracle_task(task):
    params, omegas, kw, solver = task
    return (exact_points if solver == "refine" else oracle_points)(params, omegas, **kw)


def _call(fn, args, kw):
    return fn(*args, **kw)


def reference_calls(params, omegas, kw, workers=1, solver="oracle"):
    """A time-domain sweep over ``omegas`` (:func:`exact_points` for ``solver = 'refine'``, else
    :func:`oracle_points`; ``kw`` their load arguments) as pool calls and their point counts: with
    ``workers > 1`` cut into ``min(workers, len(omegas))`` contiguous chunks, each its own
    warm-started sweep (the cut is part of the answer: a chunk's HB seed starts from zero).  The
    exact orbits are the expensive part of the studies: ~0.1 s a point of a 50-harmonic clipped
    series by refine (~0.5 s by the oracle), ~0.02 s for the exact pulse."""
    om = np.atleast_1d(np.asarray(omegas, dtype=float))
    parts = [om] if workers <= 1 else [p for p in np.array_split(om, min(workers, len(om))) if len(p)]
    return [(_oracle_task, ((params, p, kw, solver),), {}) for p in parts], [len(p) for p in parts]


def _subset(omegas, n):
    """``n`` frequencies of the HB grid itself (so HB and the reference compare point by point)."""
    if n <= 0:
        return np.array([])
    idx = np.unique(np.round(np.linspace(0, len(omegas) - 1, min(n, len(omegas)))).astype(int))
    return np.asarray(omegas)[idx]


def _tag(rows, **fields):
    return [dict(fields, **r) for r in rows]


def _fig(nrows=1, ncols=1, size=(6.4, 4.2)):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size[0] * ncols, size[1] * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _series(rows, key="theta_rms", **match):
    sel = [r for r in rows if all(r.get(k) == v for k, v in match.items())]
    return np.array([r["omega"] for r in sel]), np.array([r[key] for r in sel])


def _plot_hbm(ax, rows, *, color, label):
    """θ_rms(Ω) of HB rows with the exact orbit's stability where it was computed (``stable``
    column, :func:`exact_columns`): :func:`hbcore.plot_curve` draws it solid/dashed when every
    point has a verdict (``refine=1``), else marks the computed points (``n_stability``)."""
    stable = [r.get("stable") for r in rows]
    hbcore.plot_curve([r["omega"] for r in rows], [r["theta_rms"] for r in rows],
                      stable if any(v is not None for v in stable) else None, ax, color=color, label=label,
                      legend=False)


def _rel_errors(hbm_rows, ref_rows):
    """max and median relative θ_rms error of HB vs the reference at the reference frequencies."""
    om_h, th_h = np.array([r["omega"] for r in hbm_rows]), np.array([r["theta_rms"] for r in hbm_rows])
    errs = []
    for r in ref_rows:
        j = int(np.argmin(np.abs(om_h - r["omega"])))
        if abs(om_h[j] - r["omega"]) < 1e-12 and r["converged"]:
            errs.append(abs(th_h[j] - r["theta_rms"]) / r["theta_rms"])
    errs = np.array(errs)
    return (float(errs.max()), float(np.median(errs))) if errs.size else (float("nan"), float("nan"))


class _PaperScene(hbcore.Scene):
    default_run = True

    def versions(self):
        from . import __version__

        out = super().versions()
        out["hbcore-coulomb-pwm"] = __version__
        return out


# --------------------------------------------------------------------------------------------
# Fig. 2: time-varying vs time-invariant normal load
# --------------------------------------------------------------------------------------------
class Fig2(_PaperScene):
    name = "fig2"
    title = "Fig. 2: time-varying (d=[0.6 0.2 0.1 0.3 -0.4]) vs time-invariant (d=[0.6]) responses, HBM + time domain"
    parameters = dict(_common(), **_omega_params(0.1, 2.0, 96), **{
        "d": P([0.6, 0.2, 0.1, 0.3, -0.4], "Fourier coefficients of N (layout [N0 sin1 cos1 ...])", kind="floats"),
        "kappa": P(1, "load index κ (period of N is 2πκ/Ω)", kind="int", minimum=1, maximum=100),
        "n_validate": P(24, "time-domain validation points", kind="int", minimum=0, maximum=MAX_FREQUENCIES),
        "workers": P(2, "processes for the time-domain validation (1: serial)", kind="int", minimum=1, maximum=MAX_WORKERS),
        "omega_load_plot": P(0.5, "Ω of the N(τ) panel", minimum=0.0, strict_minimum=True),
    }, **_solver_param(2))

    def check(self, params):
        _check_omegas(params)
        if len(params["d"]) % 2 != 1:
            raise ValueError(f"`d` must have odd length 1 + 2n, got {len(params['d'])}.")

    def compute(self, params, *, progress=None):
        omegas = _omegas(params)
        cases = {"time_varying": params["d"], "time_invariant": [params["d"][0]]}
        rows = []
        kappa = params["kappa"]
        val = _subset(omegas, params["n_validate"])
        checked = {}  # case -> (oracle rows, summary) of the check of refine's orbits
        solver = params["reference_solver"]
        picks = (_subset(np.arange(len(val)), params["n_oracle"]).astype(int)
                 if len(val) and solver == "refine" and params["n_oracle"] else [])
        # units: one HB sweep, one time-domain point (the references are the slow part)
        with hbcore.ProgressBar(len(cases) * (1 + len(val) + len(picks)), progress, label=self.name) as bar, \
                self.pool(params["workers"]) as pool:
            # per case its HB sweep, its references and the oracle's checks of them: one batch on the pool
            batch, loads = _Batch(), {}
            for case, d in cases.items():
                k = kappa if len(d) > 1 else 1
                loads[case] = kw = dict(d=list(d), kappa=k)
                batch.add(("hbm", case), hbm_sweep, dict(params, subharmonic=k), omegas,
                          **_system_kwargs(params, load_model="fourier", d=list(d), kappa=k))
                if len(val):
                    batch.sweep(("ref", case), params, val, kw, params["workers"], solver)
                for i in picks:
                    batch.check(("check", case, int(i)), params, val[int(i)], kw)
            bar.task(f"{len(cases)} HBM sweeps ({len(omegas)} Ω)"
                     + (f", time domain: {len(val)} points a case" if len(val) else "")
                     + (f", {len(picks)} oracle checks a case" if len(picks) else ""))
            done = batch.run(pool, bar)
            for case, d in cases.items():
                rows += _tag(done[("hbm", case)][0], case=case, method="hbm", d=" ".join(map(str, d)))
                if len(val):
                    ref = _joined(done[("ref", case)])
                    rows += _tag(ref, case=case, method="time_domain", d=" ".join(map(str, d)))
                    if len(picks):
                        theirs = [done[("check", case, int(i))][0] for i in picks]
                        checked[case] = (theirs, check_summary([ref[int(i)] for i in picks], theirs))
        err = _rel_errors([r for r in rows if r["case"] == "time_varying" and r["method"] == "hbm"],
                          [r for r in rows if r["case"] == "time_varying" and r["method"] == "time_domain"])
        # N(τ) over one load period at Ω = omega_load_plot
        om = params["omega_load_plot"]
        tau = np.linspace(0, TWO_PI * kappa / om, 801)
        Nl = _loads.FourierLoad(params["d"], kappa, clip=True)
        load_rows = [dict(omega=om, tau=float(t), N=float(Nl.raw(t * om / kappa)), N_clipped=float(Nl.at_time(t, om)))
                     for t in tau]
        fig, ax = _fig(1, 2)
        for case, style in (("time_varying", "-"), ("time_invariant", "x")):
            o, th = _series(rows, case=case, method="hbm")
            ax[0, 0].plot(o, th, style, ms=4, label=f"{case.replace('_', '-')} (HBM)")
        o, th = _series(rows, case="time_varying", method="time_domain")
        ax[0, 0].plot(o, th, "o", mfc="none", label="time-varying (exact time domain)")
        ax[0, 0].set(xlabel=r"$\Omega$", ylabel=r"$\theta_\mathrm{rms}$ (rad)", title="(a) frequency responses")
        ax[0, 0].legend(loc="lower center", bbox_to_anchor=(0.5, 1.1), ncols=2, fontsize="small")
        ax[0, 1].plot(tau, [r["N"] for r in load_rows], label="N(τ) series")
        ax[0, 1].plot(tau, [r["N_clipped"] for r in load_rows], "--", label="N₊ = max(N, 0) (used)")
        ax[0, 1].set(xlabel=r"$\tau$", ylabel=r"$N(\tau)$", title=f"(b) normal load at Ω = {om}")
        ax[0, 1].legend()
        meta = {"method": f"HBM ({params['friction']} friction, Nh={params['n_harmonics']}) swept without continuation; "
                          "validation: exact event-driven stick-slip integration",
                "hbm_vs_time_domain_rel_error": {"max": err[0], "median": err[1]},
                "load_min": float(min(r["N"] for r in load_rows)),
                "oracle_check": {case: dict(summary, rows=rows) for case, (rows, summary) in checked.items()} or None,
                "pool": pool.schedule}
        return hbcore.SceneOutput(tables={"fig2": rows, "fig2_load": load_rows}, figures={"fig2": fig}, metadata=meta,
                                  columns=_columns("fig2", "fig2_load"))


# --------------------------------------------------------------------------------------------
# Fig. 3: PWM reconstruction
# --------------------------------------------------------------------------------------------
class Fig3(_PaperScene):
    name = "fig3"
    title = "Fig. 3: PWM normal load reconstructed from the Eq. (10) series (Gibbs overshoot, negative excursion)"
    parameters = {
        "Q": P(1.0, "pulse magnitude Q", minimum=0.0),
        "alpha": P(0.8, "duty ratio α", minimum=0.0, maximum=1.0),
        "tau_g": P(0.0, "delay τg in [0, P)", minimum=0.0),
        "omega": P(0.5, "frequency Ω (P = 2π/Ω)", minimum=0.0, strict_minimum=True),
        "load_harmonics": P(50, "harmonics of the series", kind="int", minimum=1, maximum=MAX_HARMONICS),
        "n_points": P(2001, "samples over one period", kind="int", minimum=16, maximum=MAX_POINTS),
    }

    def check(self, params):
        period = TWO_PI / params["omega"]
        if params["tau_g"] >= period:
            raise ValueError(f"`tau_g` must be in [0, P) = [0, {period:.6g}), got {params['tau_g']}.")

    def compute(self, params, *, progress=None):
        om, Q, a, nh = params["omega"], params["Q"], params["alpha"], params["load_harmonics"]
        beta = om * params["tau_g"]
        series = _loads.FourierLoad.pwm(Q, a, beta, nh, clip=False)
        pulse = _loads.RectangularPulse(Q, a, beta)
        tau = np.linspace(0, TWO_PI / om, params["n_points"])
        # Q, α, τg, Ω and the harmonic count are constants: in the JSON's "parameters", not on every row
        rows = [dict(tau=float(t), N_series=float(series.raw(t * om)), N_clipped=float(max(series.raw(t * om), 0.0)),
                     N_exact=float(pulse.at_time(t, om))) for t in tau]
        g = _loads.gibbs_extremes(Q, a, beta, nh)
        summary = [dict(quantity="overshoot_max_N_minus_Q", value=g.overshoot, relative_to_Q=g.relative_overshoot,
                        phase=g.phase_max),
                   dict(quantity="negative_excursion_min_N", value=g.undershoot, relative_to_Q=g.relative_undershoot,
                        phase=g.phase_min),
                   dict(quantity="mean_N", value=float(series.d[0]), relative_to_Q=float(series.d[0]) / Q if Q else 0.0,
                        phase=float("nan"))]
        fig, ax = _fig()
        ax[0, 0].plot(tau, [r["N_exact"] for r in rows], "k-", lw=1, label="exact pulse")
        ax[0, 0].plot(tau, [r["N_series"] for r in rows], "-", label=f"Eq. (10), {nh} harmonics")
        ax[0, 0].axhline(0, color="grey", lw=0.5)
        ax[0, 0].set(xlabel=r"$\tau$", ylabel=r"$N(\tau)$", title=f"PWM load at Ω={om}, α={a}: overshoot {g.overshoot:.4f}, min {g.undershoot:.4f}")
        ax[0, 0].legend()
        meta = {"method": "Eq. (10) truncated series vs the exact rectangular pulse",
                "overshoot": g.overshoot, "negative_excursion": g.undershoot,
                "relative_overshoot": g.relative_overshoot, "relative_negative_excursion": g.relative_undershoot}
        return hbcore.SceneOutput(tables={"fig3": rows, "fig3_summary": summary}, figures={"fig3": fig}, metadata=meta,
                                  columns=_columns("fig3", "fig3_summary"))


# --------------------------------------------------------------------------------------------
# Fig. 4: effect of the duty ratio
# --------------------------------------------------------------------------------------------
class Fig4(_PaperScene):
    name = "fig4"
    title = "Fig. 4: θ_rms(Ω) for α = 0.4, 0.8, 1.0 (HBM) and α = 0.8 in the time domain"
    parameters = dict(_common(), **_omega_params(0.1, 2.0, 96), **{
        "load": P(0.6, "load level r·μs·Q/Tp", minimum=0.0),
        "alphas": P([0.4, 0.8, 1.0], "duty ratios (HBM)", kind="floats", minimum=0.0, maximum=1.0),
        "alpha_validate": P(0.8, "duty ratio validated in the time domain", minimum=0.0, maximum=1.0),
        "n_validate": P(20, "time-domain validation points", kind="int", minimum=0, maximum=MAX_FREQUENCIES),
        "workers": P(2, "processes for the time-domain validation (1: serial)", kind="int", minimum=1, maximum=MAX_WORKERS),
        "n_stability": P(4, "points per HBM curve with the exact orbit's Floquet stability (0: none)",
                         kind="int", minimum=0, maximum=MAX_FREQUENCIES),
    }, **_solver_param(2))

    def check(self, params):
        _check_omegas(params)

    def compute(self, params, *, progress=None):
        omegas = _omegas(params)
        rows = []
        stab_at = _subset(omegas, params["n_stability"])
        val = _subset(omegas, params["n_validate"])
        kind = "exact" if params["load_model"] == "pwm_exact" else "series"
        solver = params["reference_solver"]
        kw = dict(load=params["load"], alpha=params["alpha_validate"], kind=kind)
        picks = (_subset(np.arange(len(val)), params["n_oracle"]).astype(int)
                 if len(val) and solver == "refine" and params["n_oracle"] else [])
        # units: one HB sweep, one exact-orbit stability point, one time-domain point
        total = len(params["alphas"]) * (1 + len(stab_at)) + len(val) + len(picks)
        with hbcore.ProgressBar(total, progress, label=self.name) as bar, self.pool(params["workers"]) as pool:
            # the HB curves (with their exact-orbit stabilities), the references and the oracle's
            # checks of them: one batch on the pool
            batch = _Batch()
            for a in params["alphas"]:
                batch.add(("hbm", a), hbm_sweep, params, omegas, exact_at=stab_at, units=1 + len(stab_at),
                          **_system_kwargs(params, load=params["load"], alpha=a))
            if len(val):
                batch.sweep("ref", params, val, kw, params["workers"], solver)
            for i in picks:
                batch.check(("check", int(i)), params, val[int(i)], kw)
            bar.task(f"{len(params['alphas'])} HBM sweeps ({len(omegas)} Ω"
                     + (f", exact-orbit stability at {len(stab_at)} Ω" if len(stab_at) else "") + ")"
                     + (f", time domain [{kind}] α = {params['alpha_validate']}: {len(val)} points" if len(val) else "")
                     + (f", {len(picks)} oracle checks" if len(picks) else ""))
            done = batch.run(pool, bar)
            for a in params["alphas"]:
                rows += _tag(done[("hbm", a)][0], alpha=a, method="hbm")
            check = None
            if len(val):
                ref = _joined(done["ref"])
                rows += _tag(ref, alpha=params["alpha_validate"], method="time_domain")
                if len(picks):
                    checked = [done[("check", int(i))][0] for i in picks]
                    check = check_summary([ref[int(i)] for i in picks], checked)
                    check["rows"] = checked
        err = _rel_errors([r for r in rows if r["method"] == "hbm" and r["alpha"] == params["alpha_validate"]],
                          [r for r in rows if r["method"] == "time_domain"])
        fig, ax = _fig()
        for k, a in enumerate(params["alphas"]):  # α by colour: the line style is the stability's
            _plot_hbm(ax[0, 0], [r for r in rows if r["alpha"] == a and r["method"] == "hbm"], color=f"C{k % 10}",
                      label=rf"$\alpha$ = {a} (HBM)")
        o, th = _series(rows, method="time_domain")
        alphas = list(params["alphas"])  # the reference in the colour of its HBM curve
        k = alphas.index(params["alpha_validate"]) if params["alpha_validate"] in alphas else len(alphas)
        ax[0, 0].plot(o, th, "o", mfc="none", color=f"C{k % 10}",
                      label=rf"$\alpha$ = {params['alpha_validate']} (exact time domain)")
        ax[0, 0].set(xlabel=r"$\Omega$", ylabel=r"$\theta_\mathrm{rms}$ (rad)", title=rf"$r\mu_s Q/T_p$ = {params['load']}")
        ax[0, 0].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize="small")
        stab = [r for r in rows if r.get("stable") is not None]
        meta = {"method": f"HBM ({params['friction']}, Nh={params['n_harmonics']}, load {params['load_model']}) + exact time domain",
                "hbm_vs_time_domain_rel_error": {"max": err[0], "median": err[1]},
                "stability": {"method": "saltation (exact orbit, hbcore.refine)", "points": len(stab),
                              "unstable": sum(1 for r in stab if not r["stable"]),
                              "max_mu": max((r["mu_max"] for r in stab), default=float("nan"))},
                "oracle_check": check, "pool": pool.schedule}
        return hbcore.SceneOutput(tables={"fig4": rows}, figures={"fig4": fig}, metadata=meta, columns=_columns("fig4"))


# --------------------------------------------------------------------------------------------
# Figs. 5-6: maps θ_rms(α, Ω)
# --------------------------------------------------------------------------------------------
def _map_params(loads_default):
    # The paper's map resolution (41 α × 200 Ω) at Nh = 50: the benchmarks measure ~1.4 ms per
    # point serially and ~0.8 ms with two processes, so a panel costs ~6-12 s.
    return dict(_common(), **_omega_params(0.1, 2.0, 200), **{
        "n_harmonics": P(50, "harmonics Nh of the HB response", kind="int", minimum=1, maximum=MAX_HARMONICS),
        "loads": P(loads_default, "load levels r·μs·Q/Tp (one panel each)", kind="floats", minimum=0.0),
        "alpha_min": P(0.0, "smallest duty ratio", minimum=0.0, maximum=1.0),
        "alpha_max": P(1.0, "largest duty ratio", minimum=0.0, maximum=1.0),
        "n_alpha": P(41, "duty-ratio rows", kind="int", minimum=1, maximum=MAX_ROWS),
        "tau_g": P(0.0, "delay τg (the paper's maps use 0)", minimum=0.0, maximum=0.0),
        "workers": P(2, "processes for the rows (1: serial)", kind="int", minimum=1, maximum=MAX_WORKERS),
    })


def _map_rows(params, progress, label, info=None):
    """The map's rows, its α and Ω grids; ``info`` (a dict) gets what the pool chose (``schedule``,
    ``n_workers``) and the map's wall time."""
    omegas = _omegas(params)
    alphas = np.linspace(params["alpha_min"], params["alpha_max"], params["n_alpha"])
    basis = _basis(params)
    jobs = [dict(_system_kwargs(params, load=L, alpha=float(a))) for L in params["loads"] for a in alphas]
    # hbcore's own pool ('process'): on SIGINT/SIGTERM it stops its workers without a
    # concurrent.futures manager thread racing with their death (see hbcore.maps._RowPool)
    executor = "process" if params["workers"] > 1 else None
    results = response_map(jobs, omegas, basis, executor=executor, max_workers=params["workers"],
                           progress=progress, label=label)
    if info is not None:
        info.update(schedule=results.schedule, n_workers=int(results.n_workers), wall_time_s=float(results.wall_time))
    rows = []
    for job, (fr, elapsed) in zip(jobs, results):
        for i in range(len(fr)):
            rows.append(dict(load=job["load"], alpha=job["alpha"], method="hbm", omega=float(fr.omega[i]),
                             theta_rms=float(fr.rms[i]), theta_rms_ac=float(fr.rms_ac[i]), converged=bool(fr.converged[i]),
                             iterations=int(fr.iterations[i]), time_s=float(fr.times[i])))
    return rows, alphas, omegas


def response_map(jobs, omegas, basis, *, executor=None, max_workers=None, progress=None, label="response_map"):
    """:func:`hbcore.response_map` with this plugin's :func:`build_system` as the row builder.

    A thin spelling, not a second implementation: ``jobs`` are the rows (dicts of
    :func:`build_system` arguments), and the result is the same :class:`hbcore.ResponseMap`
    (iterating it yields ``(FrequencyResponse, seconds)`` per row).  Each row starts as
    :func:`hbcore.frequency_response` does without ``x0``; ``executor`` (``'process'`` with
    ``max_workers``, or a ``concurrent.futures`` executor) spreads rows over processes.
    """
    return hbcore.response_map(_zero_start_build, jobs, omegas, basis, executor=executor, max_workers=max_workers,
                               progress=progress, newton=None, label=label)


def _zero_start_build(**kwargs):
    return build_system(**kwargs)


def _contour(ax, rows, load, alphas, omegas, title):
    Z = np.full((len(alphas), len(omegas)), np.nan)
    ia = {round(float(a), 12): i for i, a in enumerate(alphas)}
    io = {round(float(o), 12): j for j, o in enumerate(omegas)}
    for r in rows:
        if r["load"] == load and r["converged"]:
            Z[ia[round(r["alpha"], 12)], io[round(r["omega"], 12)]] = r["theta_rms"]
    cs = ax.contourf(omegas, alphas, Z, levels=20, cmap="viridis")
    ax.contour(omegas, alphas, Z, levels=20, colors="k", linewidths=0.3)
    ax.figure.colorbar(cs, ax=ax, label=r"$\theta_\mathrm{rms}$ (rad)")
    ax.set(xlabel=r"$\Omega$", ylabel=r"$\alpha$", title=title)


class Fig5(_PaperScene):
    name = "fig5"
    title = "Fig. 5: maps θ_rms(α, Ω), τg = 0, light (0.1) and heavy (0.6) load"
    parameters = _map_params([0.1, 0.6])

    def check(self, params):
        _check_omegas(params)

    def compute(self, params, *, progress=None):
        pool = {}
        rows, alphas, omegas = _map_rows(params, progress, self.name, pool)
        n = len(params["loads"])
        ncols = 2 if n > 1 else 1
        nrows = int(math.ceil(n / ncols))
        fig, ax = _fig(nrows, ncols, size=(6.0, 4.4))
        for k, L in enumerate(params["loads"]):
            _contour(ax[k // ncols, k % ncols], rows, L, alphas, omegas, rf"({chr(97 + k)}) $r\mu_s Q/T_p$ = {L}")
        for k in range(n, nrows * ncols):
            ax[k // ncols, k % ncols].set_visible(False)
        n_fail = sum(not r["converged"] for r in rows)
        meta = {"method": f"HBM map: rows of α, each a warm-started sweep ({params['friction']}, Nh={params['n_harmonics']})",
                "unconverged_points": n_fail, "points": len(rows), "pool": pool}
        return hbcore.SceneOutput(tables={self.name: rows}, figures={self.name: fig}, metadata=meta,
                                  columns=_columns(self.name))


class Fig6(Fig5):
    name = "fig6"
    title = "Fig. 6: maps θ_rms(α, Ω), τg = 0, r·μs·Q/Tp = 0.2, 0.3, 0.4, 0.5"
    parameters = _map_params([0.2, 0.3, 0.4, 0.5])


# --------------------------------------------------------------------------------------------
# claims table
# --------------------------------------------------------------------------------------------
def _bands(omegas, diff):
    """Ω intervals where ``diff < 0`` with edges from linear interpolation of ``diff``."""
    out = []
    neg = diff < 0
    i, n = 0, len(omegas)
    while i < n:
        if not neg[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and neg[j + 1]:
            j += 1
        lo = omegas[i] if i == 0 else omegas[i - 1] + (omegas[i] - omegas[i - 1]) * diff[i - 1] / (diff[i - 1] - diff[i])
        hi = omegas[j] if j == n - 1 else omegas[j] + (omegas[j + 1] - omegas[j]) * diff[j] / (diff[j] - diff[j + 1])
        out.append((float(lo), float(hi)))
        i = j + 1
    return out


#: Meaning and unit of the per-point columns of every table (the JSON sidecar's "columns";
#: docs/reference_plugin.md).  The model is normalised (Eq. 1: unit inertia and stiffness), so
#: time, frequency and θ carry the units of the normalisation; constant parameters are in the
#: JSON's "parameters", not on the rows.
POINT_COLUMNS = {
    "omega": ("excitation frequency Ω", "dimensionless (Ω/ω₀)"),
    "theta_rms": ("rms of θ over one response period, mean included (NaN if not converged)", "rad"),
    "theta_rms_ac": ("rms of θ with the mean removed", "rad"),
    "theta_mean": ("mean of θ over one response period", "rad"),
    "converged": ("the solve met its tolerance (HB: Newton; time domain: periodicity)", "boolean"),
    "iterations": ("Newton steps (HB, refine) or integrated periods (oracle)", "dimensionless"),
    "time_s": ("wall time of the point", "s"),
    "energy": ("friction energy dissipated per response period, Eq. (13)", "dimensionless (normalised)"),
    "stick_fraction": ("fraction of the period in stick (time domain)", "dimensionless"),
    "solver": ("how a time-domain row was computed: refine (hbcore.refine, event-driven shooting seeded by HB) "
               "or oracle (the plugin's event-driven integrator, reference.py)", "text"),
    "method": ("hbm (harmonic balance), time_domain (exact event-driven orbit: refine or the oracle, see solver) "
               "or hbm_torus", "text"),
    "case": ("which load of the figure: time_varying or time_invariant", "text"),
    "d": ("Fourier coefficients of the normal load N [N0 sin1 cos1 ...]", "dimensionless (normalised)"),
    "alpha": ("duty ratio α of the PWM load", "dimensionless"),
    "load": ("load level r·μs·Q/Tp", "dimensionless"),
    "reference_load": ("load model of the reference: exact (pulse), series (clipped Eq. 10) or the HB model",
                       "text"),
    "part": ("which claim the point belongs to", "text"),
    "row_id": ("row number, referenced by claims.csv", "dimensionless"),
    "tau": ("time τ within one load period", "dimensionless (ω₀t)"),
    "N": ("normal load N(τ) of the series", "dimensionless (normalised)"),
    "N_clipped": ("N₊ = max(N, 0), the load used", "dimensionless (normalised)"),
    "N_series": ("Eq. (10) series", "dimensionless (normalised)"),
    "N_exact": ("exact rectangular pulse", "dimensionless (normalised)"),
    "quantity": ("which Gibbs number", "text"),
    "value": ("the number", "dimensionless (normalised)"),
    "relative_to_Q": ("value divided by the pulse magnitude Q", "dimensionless"),
    "phase": ("phase Ωτ where it occurs", "rad"),
    "theta_rms_exact": ("rms of θ of the exact non-smooth orbit (hbcore.refine)", "rad"),
    "stick_fraction_exact": ("stick fraction of the exact orbit", "dimensionless"),
    "stable": ("all Floquet multipliers of the exact orbit inside the unit circle", "boolean"),
    "mu_max": ("largest Floquet multiplier modulus of the exact orbit", "dimensionless"),
    "exact_status": ("status of the exact-orbit refinement", "text"),
}

#: The extra columns of ``frf.csv`` with ``--set load_omega=`` (a free-running carrier: the
#: quasi-periodic response on the torus, :mod:`.carrier`).  Its measures are torus averages.
TORUS_COLUMNS = dict(POINT_COLUMNS, **{
    "status": ("status of the quasi-periodic solve (EQUAL_FREQUENCIES: Ω = load_omega, not a torus)", "text"),
    "theta_rms": ("rms of θ averaged over the torus, mean included (NaN if not converged)", "rad"),
    "theta_rms_ac": ("rms of θ averaged over the torus, mean removed", "rad"),
    "theta_mean": ("mean of θ over the torus", "rad"),
    "energy": ("not computed on the torus (always NaN)", "dimensionless (normalised)"),
})


def _columns(*stems, **extra):
    """``columns=`` of a SceneOutput: the point columns for every table stem."""
    out = {stem: POINT_COLUMNS for stem in stems}
    out.update(extra)
    return out


#: Verdict thresholds on |deviation| (%): the paper prints two or three digits, read off plots.
AGREEMENT = ((5.0, "agrees"), (15.0, "roughly agrees"))


def _deviation(paper, ours):
    """Deviation of ours from the paper's value, in % of the paper's value."""
    return float(100.0 * (ours - paper) / abs(paper)) if np.isfinite(ours) else float("nan")


def _band_deviation(paper, bands):
    """Largest edge difference (% of the paper band's centre) to the closest of our bands."""
    lo, hi = (float(v) for v in paper.split("-"))
    if not bands:
        return float("nan")
    mid = 0.5 * (lo + hi)
    best = min(bands, key=lambda b: max(abs(b[0] - lo), abs(b[1] - hi)))
    return float(100.0 * max(abs(best[0] - lo), abs(best[1] - hi)) / mid)


def _verdict(deviation):
    if not np.isfinite(deviation):
        return "no value"
    for limit, word in AGREEMENT:
        if abs(deviation) <= limit:
            return word
    return "differs"


#: Columns of claims.csv (also in the JSON sidecar and docs/reference_plugin.md).
CLAIM_COLUMNS = {
    "claim": ("the paper's statement", "text"),
    "method": ("how we computed it: hbm, or time_domain[exact|series] (the event-driven oracle)", "text"),
    "paper": ("the paper's number", "as quoted"),
    "ours": ("our number (with the context needed to read it)", "as quoted"),
    "deviation_pct": ("(ours - paper)/|paper| in %; bands: largest edge difference in % of the band centre",
                      "percent"),
    "agreement": ("verdict on |deviation|: agrees <= 5 %, roughly agrees <= 15 %, else differs", "text"),
    "rows": ("the rows of claims_points.csv the number comes from", "text"),
}


def _fmt_bands(b):
    return "; ".join(f"{lo:.3f}-{hi:.3f}" for lo, hi in b) if b else "none"


class Claims(_PaperScene):
    name = "claims"
    title = "The paper's quoted numbers beside ours (HBM and the exact time-domain reference)"
    parameters = dict(_common(), **{
        "load": P(0.6, "load level of Fig. 4 / Fig. 5b", minimum=0.0),
        "band_omega_min": P(0.15, "band search: first Ω", minimum=0.0, strict_minimum=True),
        "band_omega_max": P(0.85, "band search: last Ω", minimum=0.0, strict_minimum=True),
        "band_n_omega": P(29, "band search: frequencies", kind="int", minimum=3, maximum=MAX_FREQUENCIES),
        "omega_ratio": P(0.45, "Ω of the quoted ratio θ(α=1)/θ(α=0.8)", minimum=0.0, strict_minimum=True),
        "omega_quote": P(0.53, "Ω of the quoted θ_rms(α=0.8) under heavy load", minimum=0.0, strict_minimum=True),
        "loads": P([0.1, 0.2, 0.3, 0.4, 0.5, 0.6], "loads of the optimal-α search", kind="floats", minimum=0.0),
        "opt_omega_min": P(0.15, "optimal-α search: first Ω", minimum=0.0, strict_minimum=True),
        "opt_omega_max": P(1.0, "optimal-α search: last Ω", minimum=0.0, strict_minimum=True),
        "opt_n_omega": P(35, "optimal-α search: frequencies", kind="int", minimum=3, maximum=MAX_FREQUENCIES),
        "opt_n_alpha": P(19, "optimal-α search: HBM duty ratios in [0.1, 1]", kind="int", minimum=3, maximum=MAX_ROWS),
        "opt_n_alpha_ref": P(11, "optimal-α refinement in the time domain: α in [0.5, 1]", kind="int", minimum=3, maximum=MAX_ROWS),
        "workers": P(2, "processes for the time-domain references (1: serial)", kind="int", minimum=1, maximum=MAX_WORKERS),
        "references": P("exact,series", "time-domain loads: comma list of exact (pulse), series (clipped Eq. 10)",
                        kind="str"),
    }, **_solver_param(8))

    def check(self, params):
        refs = [r.strip() for r in params["references"].split(",") if r.strip()]
        bad = sorted(set(refs) - {"exact", "series"})
        if bad or not refs:
            raise ValueError(f"`references` must be a comma list of ['exact', 'series'], got {params['references']!r}.")

    def compute(self, params, *, progress=None):
        refs = [r.strip() for r in params["references"].split(",") if r.strip()]
        L = params["load"]
        band_om = np.linspace(params["band_omega_min"], params["band_omega_max"], params["band_n_omega"])
        pts = []  # every solved point, with a row_id

        def add(rows, **fields):
            out = []
            for r in rows:
                r = dict(**fields, **r)
                r["row_id"] = len(pts)
                pts.append(r)
                out.append(r)
            return out

        claims = []
        methods = [("hbm", None)] + [("time_domain", k) for k in refs]
        om_all = np.unique(np.concatenate([band_om, [params["omega_ratio"], params["omega_quote"]]]))
        # units: one HB sweep, one time-domain point (what takes the time: ~0.02-0.6 s each)
        solver = params["reference_solver"]
        # the oracle checks refine at the quoted points (Ω of the ratio and of the quoted value, α 0.8 and 1)
        quoted = [(a, int(np.argmin(np.abs(om_all - q)))) for a in (0.8, 1.0)
                  for q in (params["omega_ratio"], params["omega_quote"])]
        picks = [(kind, a, i) for a, i in quoted for kind in refs][:params["n_oracle"] if solver == "refine" else 0]
        n_units = (3 + 3 * len(refs) * len(om_all) + len(picks)
                   + len(params["loads"]) * (params["opt_n_alpha"] + len(refs) * params["opt_n_alpha_ref"]))
        keys = [(m, k, a) for m, k in methods for a in (0.4, 0.8, 1.0)]
        opt_om = np.linspace(params["opt_omega_min"], params["opt_omega_max"], params["opt_n_omega"])
        alphas = np.linspace(0.1, 1.0, params["opt_n_alpha"])
        alphas_ref = np.linspace(0.5, 1.0, params["opt_n_alpha_ref"])
        with hbcore.ProgressBar(n_units, progress, label=self.name) as bar, self.pool(params["workers"]) as pool:
            # Every point is computed first, on the scene's pool in two batches (the second needs the
            # optimal-α grids' Ω*), then the rows are numbered and the claims read in the order below.
            # 1: the bands' HB sweeps and time-domain sweeps (one grid + the two quoted Ω), the
            # optimal-α HB grids, the oracle's check points
            batch = _Batch()
            for key in keys:
                method, kind, a = key
                if method == "hbm":
                    batch.add(key, hbm_sweep, params, om_all, **_system_kwargs(params, load=L, alpha=a))
                else:
                    batch.sweep(key, params, om_all, dict(load=L, alpha=a, kind=kind), params["workers"], solver)
            for Lk in params["loads"]:
                batch.add(("grid", Lk), _alpha_grid, params, opt_om, alphas, Lk, units=len(alphas))
            for kind, a, i in picks:
                batch.check(("check", kind, a, i), params, om_all[i], dict(load=L, alpha=a, kind=kind))
            n_loads = len(params["loads"])
            bar.task(f"{len(keys)} band sweeps ({len(om_all)} Ω), optimal-α HBM grids at {n_loads} "
                     f"load{'s' if n_loads != 1 else ''} ({len(alphas)} α × {len(opt_om)} Ω), {len(picks)} oracle checks")
            done = batch.run(pool, bar)
            # 2: the time-domain optimal α at each load's Ω*
            stars, batch = {}, _Batch()
            for Lk in params["loads"]:
                grid = done[("grid", Lk)][0]
                th1 = np.array([r["theta_rms"] for r in grid[-1]])
                ratio = np.array([[r["theta_rms"] for r in g] for g in grid]) / th1
                stars[Lk] = np.unravel_index(np.argmin(ratio), ratio.shape), ratio
                for kind in refs:
                    for a in alphas_ref:
                        batch.sweep((Lk, kind), params, [float(opt_om[stars[Lk][0][1]])],
                                    dict(load=Lk, alpha=float(a), kind=kind), params["workers"], solver)
            bar.task(f"time-domain optimal α: {len(batch.calls)} points")
            done.update(batch.run(pool, bar))
            schedule = pool.schedule
        # 1-3: bands, ratio, quoted value (all on one frequency grid + the two quoted Ω)
        res = {}
        for key in keys:
            method, kind, a = key
            res[key] = add(_joined(done[key]), part="fig4_points", method=method, reference_load=kind or params["load_model"],
                           load=L, alpha=a)
        for method, kind in methods:
            label = method if kind is None else f"{method}[{kind}]"
            r1 = res[(method, kind, 1.0)]
            th1 = np.array([r["theta_rms"] for r in r1])
            om = np.array([r["omega"] for r in r1])
            sel = (om >= params["band_omega_min"]) & (om <= params["band_omega_max"])
            for a, paper in ((0.4, "0.31-0.52"), (0.8, "0.24-0.65")):
                th = np.array([r["theta_rms"] for r in res[(method, kind, a)]])
                b = _bands(om[sel], (th - th1)[sel])
                ids = [r["row_id"] for r in res[(method, kind, a)]]
                claims.append(dict(claim=f"Ω band where α={a} beats α=1 (load {L})", method=label, paper=paper,
                                   ours=_fmt_bands(b), deviation_pct=_band_deviation(paper, b), rows=f"claims_points.csv row_id {ids[0]}-{ids[-1]} vs "
                                   f"{r1[0]['row_id']}-{r1[-1]['row_id']}"))
            for quote_om, a_num, a_den in ((params["omega_ratio"], 1.0, 0.8),):
                i = int(np.argmin(np.abs(om - quote_om)))
                num, den = res[(method, kind, a_num)][i], res[(method, kind, a_den)][i]
                claims.append(dict(claim=f"θ_rms(α=1)/θ_rms(α=0.8) at Ω={quote_om}", method=label, paper="1.5",
                                   ours=f"{num['theta_rms'] / den['theta_rms']:.3f}",
                                   deviation_pct=_deviation(1.5, num['theta_rms'] / den['theta_rms']),
                                   rows=f"claims_points.csv row_id {num['row_id']}, {den['row_id']}"))
            i = int(np.argmin(np.abs(om - params["omega_quote"])))
            r8, r10 = res[(method, kind, 0.8)][i], res[(method, kind, 1.0)][i]
            claims.append(dict(claim=f"θ_rms(α=0.8) at Ω={params['omega_quote']}, load {L}", method=label, paper="0.591",
                               ours=f"{r8['theta_rms']:.3f}", deviation_pct=_deviation(0.591, r8['theta_rms']), rows=f"claims_points.csv row_id {r8['row_id']}"))
            claims.append(dict(claim=f"reduction from α=1 at Ω={params['omega_quote']}", method=label, paper="35 %",
                               ours=f"{100 * (1 - r8['theta_rms'] / r10['theta_rms']):.1f} % (θ(α=1) = {r10['theta_rms']:.3f}; paper implies 0.909)",
                               deviation_pct=_deviation(35.0, 100 * (1 - r8['theta_rms'] / r10['theta_rms'])),
                               rows=f"claims_points.csv row_id {r8['row_id']}, {r10['row_id']}"))
        # 4: α of maximum attenuation per load
        for Lk in params["loads"]:
            grid = {}
            for a, rows in zip(alphas, done[("grid", Lk)][0]):
                grid[a] = add(rows, part="optimal_alpha_hbm", method="hbm", reference_load=params["load_model"], load=Lk,
                              alpha=float(a))
            (ia, io), ratio = stars[Lk]
            best = grid[alphas[ia]][io]
            ref1 = grid[alphas[-1]][io]
            claims.append(dict(claim=f"α of maximum attenuation, load {Lk}", method="hbm", paper="about 0.8",
                               ours=f"α={alphas[ia]:.3f} at Ω={opt_om[io]:.3f} (θ/θ(α=1) = {ratio[ia, io]:.3f}; α step {alphas[1] - alphas[0]:.3f})",
                               deviation_pct=_deviation(0.8, alphas[ia]),
                               rows=f"claims_points.csv row_id {best['row_id']}, {ref1['row_id']}"))
            om_star = float(opt_om[io])
            for kind in refs:
                rr = [dict(r[0], alpha=float(a)) for r, a in zip(done[(Lk, kind)], alphas_ref)]
                rr = add(rr, part="optimal_alpha_time_domain", method="time_domain", reference_load=kind, load=Lk)
                th = np.array([r["theta_rms"] for r in rr])
                j = int(np.nanargmin(th))
                claims.append(dict(claim=f"α of maximum attenuation, load {Lk}", method=f"time_domain[{kind}]",
                                   paper="about 0.8",
                                   ours=f"α={alphas_ref[j]:.3f} at Ω={om_star:.3f} (θ/θ(α=1) = {th[j] / th[-1]:.3f}; α step {alphas_ref[1] - alphas_ref[0]:.3f})",
                                   deviation_pct=_deviation(0.8, alphas_ref[j]),
                                   rows=f"claims_points.csv row_id {rr[j]['row_id']}, {rr[-1]['row_id']}"))
        check = None
        if picks:  # after every other row: the row ids the claims name are those of the oracle run
            checked = [done[("check", kind, a, i)][0] for kind, a, i in picks]
            check = check_summary([res[("time_domain", kind, a)][i] for kind, a, i in picks], checked)
            for (kind, a, _), r in zip(picks, checked):
                add([r], part="oracle_check", method="time_domain", reference_load=kind, load=L, alpha=a)
        for c in claims:
            c["agreement"] = _verdict(c["deviation_pct"])
        fig, ax = _fig()
        colours = {a: f"C{k}" for k, a in enumerate(sorted({key[2] for key in res}))}
        markers = {k: m for k, m in zip(refs, ("o", "s", "^"))}
        for (method, kind, a), rows in res.items():
            if a == 1.0 and method != "hbm" and kind != refs[0]:
                continue
            o = [r["omega"] for r in rows]
            style = "-" if method == "hbm" else markers[kind]
            ax[0, 0].plot(o, [r["theta_rms"] for r in rows], style, ms=4, mfc="none", color=colours[a],
                          label=rf"$\alpha$={a} {method}{'' if kind is None else '[' + kind + ']'}")
        ax[0, 0].set(xlabel=r"$\Omega$", ylabel=r"$\theta_\mathrm{rms}$ (rad)", title=f"claims: load {L}")
        ax[0, 0].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7)
        return hbcore.SceneOutput(tables={"claims": claims, "claims_points": pts}, figures={"claims": fig},
                                  columns=_columns("claims_points", claims=CLAIM_COLUMNS),
                                  metadata={"method": "HBM sweeps and exact time-domain references; bands by linear "
                                            "interpolation of θ(α) − θ(1) on the frequency grid", "claims": claims,
                                            "oracle_check": check, "pool": schedule})


# --------------------------------------------------------------------------------------------
# energy, Eq. (13)
# --------------------------------------------------------------------------------------------
class Energy(_PaperScene):
    name = "energy"
    title = "Eq. (13): friction energy dissipated per period vs α (stick-slip argument)"
    parameters = dict(_common(), **{
        "load": P(0.6, "load level", minimum=0.0),
        "omegas": P([0.3, 0.45, 0.53, 1.2], "frequencies", kind="floats", minimum=0.0, strict_minimum=True),
        "n_alpha": P(10, "duty ratios in [0.1, 1]", kind="int", minimum=2, maximum=MAX_ROWS),
        "workers": P(2, "processes for the time-domain references (1: serial)", kind="int", minimum=1, maximum=MAX_WORKERS),
        "reference": P(True, "also solve in the exact time domain (pulse kind follows load_model)", kind="bool"),
    }, **_solver_param(2))

    def compute(self, params, *, progress=None):
        alphas = np.linspace(0.1, 1.0, params["n_alpha"])
        rows = []
        kind = "exact" if params["load_model"] == "pwm_exact" else "series"
        # units: one HB sweep, one time-domain point (the references take ~all the time)
        n_ref = len(alphas) * len(params["omegas"]) if params["reference"] else 0
        solver, n_om = params["reference_solver"], len(params["omegas"])
        # the oracle also solves a few of refine's points, spread over (α, Ω): the independent check
        flat = _subset(np.arange(n_ref), params["n_oracle"] if solver == "refine" else 0).astype(int)
        picks = [(int(i) // n_om, int(i) % n_om) for i in flat]
        with hbcore.ProgressBar(len(alphas) + n_ref + len(picks), progress, label=self.name) as bar, \
                self.pool(params["workers"]) as pool:
            bar.task(f"HBM sweeps: {len(alphas)} α × {len(params['omegas'])} Ω")
            for a in alphas:
                rows += _tag(hbm_sweep(params, params["omegas"], **_system_kwargs(params, load=params["load"], alpha=float(a))),
                             alpha=float(a), method="hbm")
                bar.update()
            check = None
            if params["reference"]:
                # the references and the oracle's checks of them: one batch on the pool
                batch = _Batch()
                for ia, a in enumerate(alphas):
                    batch.sweep(ia, params, params["omegas"], dict(load=params["load"], alpha=float(a), kind=kind),
                                params["workers"], solver)
                for ia, j in picks:
                    batch.check(("check", ia, j), params, params["omegas"][j],
                                dict(load=params["load"], alpha=float(alphas[ia]), kind=kind))
                bar.task(f"time domain [{kind}] {len(alphas)} α: {n_ref} points, {len(picks)} oracle checks")
                done = batch.run(pool, bar)
                refs = [_joined(done[ia]) for ia in range(len(alphas))]
                for a, ref in zip(alphas, refs):
                    rows += _tag(ref, alpha=float(a), method="time_domain")
                if picks:
                    checked = [done[("check", ia, j)][0] for ia, j in picks]
                    check = check_summary([refs[ia][j] for ia, j in picks], checked)
                    check["rows"] = [dict(r, alpha=float(alphas[ia])) for r, (ia, _) in zip(checked, picks)]
        fig, ax = _fig(1, 2)
        for om in params["omegas"]:
            sel = [r for r in rows if r["omega"] == om and r["method"] == "hbm"]
            line, = ax[0, 0].plot([r["alpha"] for r in sel], [r["energy"] for r in sel], "-", label=f"Ω={om} HBM")
            ax[0, 1].plot([r["alpha"] for r in sel], [r["theta_rms"] for r in sel], "-", color=line.get_color(), label=f"Ω={om}")
            selr = [r for r in rows if r["omega"] == om and r["method"] == "time_domain"]
            if selr:
                ax[0, 0].plot([r["alpha"] for r in selr], [r["energy"] for r in selr], "o", mfc="none", color=line.get_color())
        ax[0, 0].set(xlabel=r"$\alpha$", ylabel=r"$E_\mathrm{dissipated}$ per period (Eq. 13)", title="friction dissipation (o: time domain)")
        ax[0, 1].set(xlabel=r"$\alpha$", ylabel=r"$\theta_\mathrm{rms}$ (rad)", title="response")
        ax[0, 0].legend(fontsize=7)
        ax[0, 1].legend(fontsize=7)
        return hbcore.SceneOutput(tables={"energy": rows}, figures={"energy": fig}, columns=_columns("energy"),
                                  metadata={"method": "Solution.dissipated_energy (HBM) and the exact orbit's (hbcore.refine, "
                                                      "or the oracle's e_friction)", "oracle_check": check,
                                            "pool": pool.schedule})


# --------------------------------------------------------------------------------------------
# frf: one response, every parameter settable
# --------------------------------------------------------------------------------------------
class FRF(hbcore.Scene):
    name = "frf"
    title = "One frequency response of the Coulomb/PWM oscillator, every parameter settable"
    default_run = False
    parameters = dict(_common(), **_omega_params(0.1, 2.0, 96), **{
        "load": P(0.6, "load level r·μs·Q/Tp", minimum=0.0),
        "alpha": P(0.8, "duty ratio α", minimum=0.0, maximum=1.0),
        "tau_g": P(0.0, "delay τg in [0, P) for every Ω (the pulse is on during [τg, τg + αP))", minimum=0.0),
        "load_model": P("pwm", "normal load model", kind="str", choices=LOAD_MODELS),
        "d": P([0.6], "Fourier coefficients of N for load_model=fourier", kind="floats"),
        "kappa": P(1, "load index κ of load_model=fourier", kind="int", minimum=1, maximum=100),
        "subharmonic": P(None, "response index ν (default κ)", kind="int", minimum=1, maximum=100),
        "validate": P(0, "time-domain validation points (0: none)", kind="int", minimum=0, maximum=MAX_FREQUENCIES),
        "refine": P(False, "refine every point to the exact orbit (event-driven shooting): adds theta_rms_exact, "
                    "stable, mu_max (largest |Floquet multiplier|)", kind="bool"),
        "n_stability": P(0, "points with the exact orbit's stability only (stable, mu_max; 0: none)",
                         kind="int", minimum=0, maximum=MAX_FREQUENCIES),
        "load_omega": P(None, "the load's own angular frequency (free-running PWM carrier; quasi-periodic "
                        "response on the torus). Left out: locked to Ω/κ", minimum=0.0, strict_minimum=True),
        "torus_harmonics": P([10, 5], "harmonics (N1, N2) of Ω and of the carrier on the torus (load_omega set)",
                             kind="ints", minimum=1, maximum=MAX_HARMONICS),
    })

    def check(self, params):
        _check_omegas(params)
        if params.get("load_omega") is not None:
            # a free-running carrier: a quasi-periodic response on the torus (hbcore_coulomb_pwm.carrier)
            if len(params["torus_harmonics"]) != 2:
                raise ValueError(f"`torus_harmonics` must be two integers N1,N2, got {params['torus_harmonics']}.")
            for name in ("tau_g", "validate", "refine", "n_stability"):
                if params[name]:
                    raise ValueError(f"`{name}` is not available with `load_omega` (the response is quasi-periodic; "
                                     "the oracle computes periodic orbits).")
            if params["load_model"] == "fourier" and params["kappa"] != 1:
                raise ValueError("`kappa` has no meaning with `load_omega`: the load runs at load_omega itself.")
        om = _omegas(params)
        if params["tau_g"] >= TWO_PI / om.max():
            raise ValueError(f"`tau_g` must be in [0, P) for every Ω, i.e. < 2π/Ω_max = {TWO_PI / om.max():.6g}, got {params['tau_g']}.")
        if len(params["d"]) % 2 != 1:
            raise ValueError(f"`d` must have odd length 1 + 2n, got {len(params['d'])}.")
        nu = params["subharmonic"] or params["kappa"]
        if params["load_model"] == "fourier" and nu % params["kappa"]:
            raise ValueError(f"`subharmonic` = {nu} must be a multiple of `kappa` = {params['kappa']}.")

    def versions(self):
        from . import __version__

        return dict(super().versions(), **{"hbcore-coulomb-pwm": __version__})

    def compute(self, params, *, progress=None):
        omegas = _omegas(params)
        fourier = params["load_model"] == "fourier"
        kw = _system_kwargs(params, load=params["load"], alpha=params["alpha"])
        if fourier:
            kw.update(d=params["d"], kappa=params["kappa"])
        p = dict(params, subharmonic=params["subharmonic"] or params["kappa"])
        t0 = time.perf_counter()
        if params.get("load_omega") is not None:
            return self._free_carrier(params, omegas, kw, t0)
        val = _subset(omegas, params["validate"])
        with hbcore.ProgressBar(1 + len(val), progress, label=self.name) as bar:
            bar.task(f"HBM sweep ({len(omegas)} Ω" + (", refined" if params["refine"] else "") + ")")
            rows = _tag(hbm_sweep(p, omegas, tau_g=params["tau_g"], refine=params["refine"],
                                  exact_at=_subset(omegas, params["n_stability"]), **kw),
                        method="hbm", d=" ".join(map(str, params["d"])))
            bar.update()
            t_hbm = time.perf_counter() - t0
            if params["validate"]:
                bar.task(f"time domain: {len(val)} points")
                if params["tau_g"] == 0.0:
                    kind = "exact" if params["load_model"] == "pwm_exact" else "series"
                    ref = oracle_points(params, val, load=params["load"], alpha=params["alpha"], kind=kind,
                                        d=params["d"] if fourier else None, kappa=params["kappa"])
                else:
                    ref = []
                    for om in val:
                        N = _oracle_load(params["load"], params["alpha"], "exact" if params["load_model"] == "pwm_exact" else "series",
                                         params, delay_phase=math.fmod(om * params["tau_g"], TWO_PI))
                        r = _ref.solve_periodic(om, N, zeta=params["zeta"], tp=params["Tp"], r_mu=params["r_mu"])
                        ref.append(dict(omega=om, theta_rms=r.theta_rms, theta_rms_ac=r.theta_rms_ac, theta_mean=r.theta_mean,
                                        converged=r.success, iterations=r.n_periods, time_s=r.time, energy=r.e_friction,
                                        stick_fraction=r.stick_fraction))
                rows += _tag(ref, method="time_domain", d=" ".join(map(str, params["d"])))
                bar.update(len(val))
        fig, ax = _fig()
        _plot_hbm(ax[0, 0], [r for r in rows if r["method"] == "hbm"], color="C0", label="HBM")
        o, th = _series(rows, method="time_domain")
        if len(o):
            ax[0, 0].plot(o, th, "o", mfc="none", label="exact time domain")
        ax[0, 0].set(xlabel=r"$\Omega$", ylabel=r"$\theta_\mathrm{rms}$ (rad)", title=f"{params['load_model']}, load {params['load']}, α {params['alpha']}")
        ax[0, 0].legend()
        meta = {"method": f"HBM sweep ({params['friction']}, Nh={params['n_harmonics']}), no continuation",
                "hbm_time_s": t_hbm,
                "frequencies": {"from": "omegas" if params.get("omegas") else "omega_min, omega_max, n_omega",
                                "n": int(len(omegas)), "min": float(np.min(omegas)), "max": float(np.max(omegas))}}
        return hbcore.SceneOutput(tables={"frf": rows}, figures={"frf": fig}, metadata=meta, columns=_columns("frf"))

    def _free_carrier(self, params, omegas, kw, t0):
        """``load_omega`` set: the quasi-periodic sweep on the torus (:mod:`.carrier`)."""
        from .carrier import torus_sweep

        n1, n2 = params["torus_harmonics"]
        rows = _tag(torus_sweep(build_system(**kw), omegas, params["load_omega"], harmonics=(n1, n2)),
                    method="hbm_torus", d=" ".join(map(str, params["d"])))
        for r in rows:
            del r["load_omega"]  # a constant: in the JSON's "parameters"
        fig, ax = _fig()
        ok = [r for r in rows if r["converged"]]
        ax[0, 0].plot([r["omega"] for r in ok], [r["theta_rms"] for r in ok], "-", label="HBM on the torus")
        ax[0, 0].axvline(params["load_omega"], color="0.6", ls=":", lw=1)
        ax[0, 0].set(xlabel=r"$\Omega$", ylabel=r"$\theta_\mathrm{rms}$ (rad, torus average)",
                     title=f"carrier at {params['load_omega']:g}, load {params['load']}, α {params['alpha']}")
        ax[0, 0].legend()
        meta = {"method": f"quasi-periodic HBM sweep on the torus ({params['friction']}, N = ({n1}, {n2}))",
                "hbm_time_s": time.perf_counter() - t0,
                "n_not_converged": sum(1 for r in rows if not r["converged"])}
        return hbcore.SceneOutput(tables={"frf": rows}, figures={"frf": fig}, metadata=meta,
                                  columns={"frf": TORUS_COLUMNS})


SCENES = (Fig2, Fig3, Fig4, Fig5, Fig6, Claims, Energy, FRF)
