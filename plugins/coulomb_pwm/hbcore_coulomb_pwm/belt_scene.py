"""Scene ``belt``: the stick-slip cycle of a mass on a belt against the belt velocity.

For each belt velocity the limit cycle is found by :func:`hbcore.limit_cycle` (frequency
unknown, warm-started from the previous velocity) with the exact DLFT Stribeck law or its
regularisation, and reported with its period, amplitude ``(max − min)/2`` and stick fraction.
``validate`` points are recomputed by the event-driven oracle
:mod:`hbcore_coulomb_pwm.reference_belt` (``method = time_domain`` rows; with the PWM load
``time_domain_pwm`` rows from the locked-cycle oracle, about 3 s per point with 10 load
harmonics and 30 s with 50).  The metadata also gives the belt velocity where steady sliding
loses stability (``hopf_v_belt``, :func:`hbcore.find_hopf` on the regularised law) beside its
closed form ``vs·ln((μs − μd)N/(2ζ vs))``.

With ``alpha < 1`` the normal load is the paper's PWM series (peak ``normal``, duty ``alpha``)
running at ``load_omega``: the system is then forced, and the stick-slip motion locked to the
carrier is solved by ``hbcore.solve`` at ``load_omega`` (``method = hbm_pwm`` rows).  The
errors against the oracle are in the metadata (``hbm_vs_time_domain``: ``period``,
``amplitude``, ``stick_fraction`` and the same with the prefix ``pwm_``).
"""

import time

import numpy as np

import hbcore

from .belt import belt_oscillator
from .model import make_load
from .reference_belt import solve_cycle, solve_locked_cycle

__all__ = ["Belt", "SCENES", "belt_cycles"]

P = hbcore.Parameter

#: Meaning and unit of every column of ``belt.csv`` (the JSON sidecar's "columns"; docs/outputs.md).
#: The model is normalised (unit mass and stiffness, normal load 1 by default).
BELT_COLUMNS = {
    "v_belt": ("belt velocity v_b", "dimensionless (normalised)"),
    "period": ("period of the limit cycle (hbm, time_domain) or of the locked cycle, 2π/load_omega (PWM)",
               "dimensionless (ω₀t)"),
    "omega": ("angular frequency of the cycle, 2π/period", "dimensionless (Ω/ω₀)"),
    "amplitude": ("half the peak-to-peak displacement, (max − min)/2 (NaN if not converged)",
                  "dimensionless (normalised)"),
    "mean": ("mean displacement over one period", "dimensionless (normalised)"),
    "rms": ("rms of the displacement over one period, mean included", "dimensionless (normalised)"),
    "stick_fraction": ("fraction of the period in stick (NaN for the regularised law)", "dimensionless"),
    "converged": ("the solve met its tolerance (HB: Newton; oracle: cycle closed)", "boolean"),
    "status": ("the solver's status (HB) or the oracle's message", "text"),
    "iterations": ("Newton steps (HB) or switching events of one cycle (oracle)", "dimensionless"),
    "time_s": ("wall time of the point", "s"),
    "method": ("hbm (limit cycle), time_domain (event-driven oracle), hbm_pwm / time_domain_pwm "
               "(PWM normal load at load_omega)", "text"),
}


def _measures(sol, element=None):
    tt = np.linspace(0.0, sol.period, 2048, endpoint=False)
    x = sol.displacement(tt)
    stick = float("nan")
    if element is not None and hasattr(element, "stick_fraction") and sol.success:
        stick = element.stick_fraction(sol.problem, sol.coefficients.ravel(), sol.omega)
    return dict(period=float(sol.period), omega=float(sol.omega), amplitude=float(0.5 * (x.max() - x.min())),
                mean=float(sol.mean), rms=float(sol.rms), stick_fraction=stick, converged=bool(sol.success),
                status=str(sol.status), iterations=int(sol.n_iter), time_s=float(sol.time))


def belt_cycles(v_belts, *, n_harmonics=40, friction="exact", normal=1.0, zeta=0.05, mu_s=0.4, mu_d=0.25,
                v_s=0.5, eps=1e-2, penalty=10.0):
    """Limit cycles for the belt velocities ``v_belts`` (warm-started), one row dict each."""
    basis = hbcore.FourierBasis(n_harmonics)
    newton = hbcore.Newton(ftol=1e-10, max_iter=100)
    rows, prev = [], None
    for vb in v_belts:
        sys = belt_oscillator(vb, normal, zeta=zeta, mu_s=mu_s, mu_d=mu_d, v_s=v_s, friction=friction,
                              eps=eps, penalty=penalty)
        starts = []
        if prev is not None:
            # the stick-slip amplitude grows about like v_b: scale the previous cycle's AC part
            x0 = prev[1].coefficients.copy()
            x0[:, 1:] *= vb / prev[0]
            starts.append((prev[1].omega, x0))
        # fresh start: a cosine of amplitude ~1.1 v_b about the mean friction force
        x0 = np.zeros((1, basis.n_coef))
        x0[0, 0] = 0.5 * normal * (mu_s + mu_d)
        x0[0, 2] = 1.1 * vb
        starts.append((1.0, x0))
        for om, x0 in starts:
            sol = hbcore.limit_cycle(sys, om, basis, x0=x0, newton=newton)
            if sol.success:
                break
        rows.append(dict(v_belt=float(vb), **_measures(sol, sys.nonlinearities[0])))
        if sol.success:
            prev = (vb, sol)
    return rows


def _pwm_rows(params, v_belts, start_rows):
    basis = hbcore.FourierBasis(params["n_harmonics"])
    N = make_load("pwm", Q=params["normal"], alpha=params["alpha"], load_harmonics=params["load_harmonics"])
    rows, prev = [], None
    om = params["load_omega"]
    for vb in v_belts:
        sys = belt_oscillator(vb, N, zeta=params["zeta"], mu_s=params["mu_s"], mu_d=params["mu_d"],
                              v_s=params["v_s"], friction=params["friction"], eps=params["eps"], penalty=params["penalty"])
        x0 = prev
        if x0 is None:
            x0 = np.zeros(basis.n_coef)
            x0[0] = params["normal"] * params["mu_d"] * params["alpha"]
            x0[2] = max(vb, 0.05)
        sol = hbcore.solve(sys, om, basis, x0=x0, newton=hbcore.Newton(ftol=1e-10, max_iter=100))
        row = dict(v_belt=float(vb), **_measures(sol, sys.nonlinearities[0]))
        rows.append(row)
        if sol.success:
            prev = sol
    return rows


class Belt(hbcore.Scene):
    name = "belt"
    title = "Stick-slip limit cycle of a mass on a belt (Stribeck friction) vs belt velocity"
    default_run = False
    parameters = {
        "v_min": P(0.1, "smallest belt velocity", minimum=0.0, strict_minimum=True),
        "v_max": P(0.5, "largest belt velocity", minimum=0.0, strict_minimum=True),
        "n_v": P(9, "number of belt velocities", kind="int", minimum=1, maximum=10_000),
        "friction": P("exact", "friction law", kind="str", choices=("exact", "regularized")),
        "n_harmonics": P(40, "harmonics Nh", kind="int", minimum=1, maximum=1000),
        "normal": P(1.0, "normal load N (peak of the PWM pulse when alpha < 1)", minimum=0.0, strict_minimum=True),
        "zeta": P(0.05, "viscous damping ratio ζ", minimum=0.0),
        "mu_s": P(0.4, "static friction coefficient μs", minimum=0.0),
        "mu_d": P(0.25, "kinetic friction coefficient μd (<= μs)", minimum=0.0),
        "v_s": P(0.5, "Stribeck velocity vs", minimum=0.0, strict_minimum=True),
        "eps": P(1e-2, "tanh regularisation (absolute velocity) of friction=regularized", minimum=0.0,
                 strict_minimum=True),
        "penalty": P(10.0, "DLFT penalty εp (friction=exact)", minimum=0.0, strict_minimum=True),
        "validate": P(3, "oracle points (event-driven integrator, constant load)", kind="int", minimum=0, maximum=10_000),
        "alpha": P(1.0, "PWM duty ratio of the normal load (1: constant load, no PWM rows)", minimum=0.0,
                   maximum=1.0),
        "load_omega": P(1.0, "angular frequency of the PWM carrier (alpha < 1)", minimum=0.0, strict_minimum=True),
        "load_harmonics": P(50, "harmonics of the PWM series", kind="int", minimum=1, maximum=1000),
    }

    def check(self, params):
        if params["v_max"] < params["v_min"]:
            raise ValueError(f"`v_max` = {params['v_max']} must be >= `v_min` = {params['v_min']}.")
        if params["mu_d"] > params["mu_s"]:
            raise ValueError(f"`mu_d` = {params['mu_d']} must be <= `mu_s` = {params['mu_s']}.")

    def versions(self):
        from . import __version__

        return dict(super().versions(), **{"hbcore-coulomb-pwm": __version__})

    def compute(self, params, *, progress=None):
        v = np.linspace(params["v_min"], params["v_max"], params["n_v"])
        keys = ("friction", "n_harmonics", "normal", "zeta", "mu_s", "mu_d", "v_s", "eps", "penalty")
        kw = {k: params[k] for k in keys}
        t0 = time.perf_counter()
        idx = np.unique(np.linspace(0, v.size - 1, min(params["validate"], v.size)).round().astype(int)) \
            if params["validate"] else np.zeros(0, dtype=int)
        pwm = params["alpha"] < 1.0
        # units: one HB cycle sweep, one time-domain cycle
        with hbcore.ProgressBar((1 + len(idx)) * (1 + pwm), progress, label=self.name) as bar:
            bar.task(f"HBM limit cycles ({len(v)} belt speeds)")
            rows = [dict(r, method="hbm") for r in belt_cycles(v, **kw)]
            bar.update()
            t_hbm = time.perf_counter() - t0
            if params["validate"]:
                bar.task(f"time domain: {len(idx)} cycles")
                for vb in v[idx]:
                    r = solve_cycle(vb, normal=params["normal"], zeta=params["zeta"], mu_s=params["mu_s"],
                                    mu_d=params["mu_d"], v_s=params["v_s"])
                    rows.append(dict(v_belt=float(vb), period=r.period, omega=2 * np.pi / r.period,
                                     amplitude=r.amplitude, mean=r.mean, rms=r.rms, stick_fraction=r.stick_fraction,
                                     converged=r.success, status=r.message, iterations=r.n_events, time_s=r.time,
                                     method="time_domain"))
                    bar.update()
            if pwm:
                bar.task(f"HBM under the PWM load ({len(v)} belt speeds)")
                rows += [dict(r, method="hbm_pwm") for r in _pwm_rows(params, v, rows)]
                bar.update()
                if params["validate"]:
                    bar.task(f"time domain under the PWM load: {len(idx)} cycles")
                    N = make_load("pwm", Q=params["normal"], alpha=params["alpha"],
                                  load_harmonics=params["load_harmonics"])
                    for vb in v[idx]:
                        r = solve_locked_cycle(vb, N, params["load_omega"], zeta=params["zeta"], mu_s=params["mu_s"],
                                               mu_d=params["mu_d"], v_s=params["v_s"])
                        rows.append(dict(v_belt=float(vb), period=r.period, omega=params["load_omega"],
                                         amplitude=r.amplitude, mean=r.mean, rms=r.rms,
                                         stick_fraction=r.stick_fraction, converged=r.success, status=r.message,
                                         iterations=r.n_events, time_s=r.time, method="time_domain_pwm"))
                        bar.update()
        # the constant parameters (friction, Nh, load, ...) are in the JSON's "parameters", not on every row
        errors = {}
        for hm, tm, key in (("hbm", "time_domain", ""), ("hbm_pwm", "time_domain_pwm", "pwm_")):
            hb = {r["v_belt"]: r for r in rows if r["method"] == hm}
            for r in (r for r in rows if r["method"] == tm and r["converged"]):
                h = hb.get(r["v_belt"])
                if h and h["converged"]:
                    for q in ("period", "amplitude", "stick_fraction"):
                        errors.setdefault(key + q, []).append(
                            abs(h[q] - r[q]) / (1.0 if q == "stick_fraction" else abs(r[q])))
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 3, figsize=(13, 4), squeeze=False)
        for method, style in (("hbm", "-"), ("time_domain", "o"), ("hbm_pwm", "--"), ("time_domain_pwm", "s")):
            sel = [r for r in rows if r["method"] == method and r["converged"]]
            if not sel:
                continue
            vv = [r["v_belt"] for r in sel]
            for j, q in enumerate(("amplitude", "period", "stick_fraction")):
                ax[0, j].plot(vv, [r[q] for r in sel], style, mfc="none",
                              label={"hbm": "HB limit cycle", "time_domain": "event-driven oracle",
                                     "hbm_pwm": f"HB, PWM α={params['alpha']} at {params['load_omega']:g}",
                                     "time_domain_pwm": "oracle, PWM (locked)"}[method])
        for j, q in enumerate(("amplitude (max−min)/2", "period", "stick fraction")):
            ax[0, j].set(xlabel="belt velocity v_b", ylabel=q)
        ax[0, 0].legend(fontsize=8)
        fig.tight_layout()
        # where steady sliding loses stability: hbcore.find_hopf on the regularised law vs the closed form
        def family(vb):
            return belt_oscillator(vb, params["normal"], zeta=params["zeta"], mu_s=params["mu_s"], mu_d=params["mu_d"],
                                   v_s=params["v_s"], friction="regularized", eps=1e-3)

        hopf = hbcore.find_hopf(family(params["v_min"]), (params["v_min"], max(2.0, 2.0 * params["v_max"])), family)
        arg = (params["mu_s"] - params["mu_d"]) * params["normal"] / (2.0 * params["zeta"] * params["v_s"]) \
            if params["zeta"] > 0 else float("inf")
        for h in hopf:
            ax[0, 0].axvline(h.lam, color="0.6", ls=":", lw=1)
        meta = {"method": f"hbcore.limit_cycle ({params['friction']}, Nh={params['n_harmonics']}), warm-started in v_b",
                "hopf_v_belt": [h.lam for h in hopf],
                "hopf_v_belt_closed_form": params["v_s"] * float(np.log(arg)) if arg > 1.0 else None,
                "hbm_time_s": t_hbm,
                "hbm_vs_time_domain": {q: {"max": float(max(e))} for q, e in errors.items()}}
        return hbcore.SceneOutput(tables={"belt": rows}, figures={"belt": fig}, metadata=meta,
                                  columns={"belt": BELT_COLUMNS})


SCENES = (Belt,)
