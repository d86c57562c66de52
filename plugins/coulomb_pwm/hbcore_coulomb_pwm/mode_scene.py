"""Scene ``modes``: the nonlinear mode of the torsional oscillator under a constant normal load.

The free oscillator ``θ'' + 2ζθ' + θ + F·sgn(θ') = 0`` (``F = r·μs·N``, no forcing) has no
periodic motion: friction and damping take energy every cycle.  Its nonlinear mode by the
extended periodic motion concept (EPMC, :func:`hbcore.nonlinear_mode`) adds ``−2ξωθ'`` and asks
for the modal frequency ω and the modal damping ratio ξ at each modal amplitude ``a``
(``a² = Σ_{n≥1} |ψₙ|²``, every harmonic): harmonic balance with the exact DLFT law
(``method = hbm`` rows), refined at ``n_exact`` amplitudes to the exact EPMC orbit by
event-driven shooting (:func:`hbcore.refine` of a mode point, ``method = exact``), and compared
with the closed form of :func:`coulomb_mode` (``method = closed_form``).

Closed form.  While it slips the orbit is linear in each half-cycle, ``θ'' + cθ' + θ = ∓F`` with
the net damping ``c = 2ζ − 2ξω < 0``; started at a reversal ``θ = X > F`` it reaches ``−X`` after
half a period if ``(X + F)/(X − F) = exp(−cπ/(2ω_d))``.  With ``L = (2/π) ln((X + F)/(X − F))``:

    ω = ω_d = 1/√(1 + L²/4),      ξ = ζ/ω + L/2,

and ``a² = (2/T)∫θ² dτ`` of the half-cycle ``θ = F + (X − F)e^{−cτ/2}(cos ωτ + (c/2ω) sin ωτ)``
(Gauss-Legendre, 64 nodes: the integrand is smooth), solved for ``X`` at each ``a``.
"""

import math

import numpy as np
from scipy.optimize import brentq

import hbcore

from .model import torsional_oscillator

__all__ = ["Modes", "SCENES", "coulomb_mode"]

P = hbcore.Parameter

#: Meaning and unit of every column of ``modes.csv`` (the JSON sidecar's "columns"; docs/outputs.md).
MODE_COLUMNS = {
    "method": ("hbm (harmonic balance, nonlinear_mode), exact (hbcore.refine of the HB point: event-driven EPMC "
               "shooting) or closed_form (the slipping orbit's closed form)", "text"),
    "amplitude": ("modal amplitude a, a² = Σ_{n≥1}|ψₙ|² (every harmonic; unit inertia)", "rad (θ)"),
    "omega": ("modal frequency ω", "dimensionless (ω/ω₀)"),
    "damping_ratio": ("modal damping ratio ξ (viscous ζ and friction together)", "dimensionless"),
    "rms": ("rms of θ over one period, mean included (NaN if not converged)", "rad (θ)"),
    "converged": ("the solve met its tolerance (HB: Newton; exact: shooting); closed_form: true", "boolean"),
    "newton_steps": ("Newton steps of the point (HB, sub-steps included) or of the shooting (exact)", "dimensionless"),
    "omega_rel_error": ("|ω_HB − ω| / ω against the closed form (hbm and exact rows at the refined amplitudes)",
                        "dimensionless"),
    "damping_rel_error": ("|ξ_HB − ξ| / ξ against the closed form (hbm and exact rows at the refined amplitudes)",
                          "dimensionless"),
    "time_s": ("wall time of the point (HB: its share of the march; exact: the refinement)", "s"),
}


def coulomb_mode(amplitude, slip_force, zeta):
    """``(ω, ξ, X)`` of the exact EPMC orbit of ``θ'' + 2ζθ' + θ + F sgn θ' = 0`` at modal amplitude ``a``.

    Closed form of the module docstring (``X`` the reversal amplitude, ``> F``).

    Parameters
    ----------
    amplitude : float
        Modal amplitude ``a`` (every harmonic), ``> 0``.
    slip_force : float
        ``F = r·μs·N > 0``.
    zeta : float
        Viscous damping ratio ``ζ >= 0``.
    """
    F, z = float(slip_force), float(zeta)
    x, g = np.polynomial.legendre.leggauss(64)

    def props(X):
        L = 2.0 / math.pi * math.log((X + F) / (X - F))
        w = 1.0 / math.sqrt(1.0 + 0.25 * L * L)
        c = -w * L
        t = (x + 1.0) * math.pi / (2.0 * w)
        th = F + (X - F) * np.exp(-0.5 * c * t) * (np.cos(w * t) + c / (2.0 * w) * np.sin(w * t))
        a = math.sqrt(2.0 * float(np.sum(g * th**2)) / 2.0)  # (2/T)∫θ² over a half period T/2 = π/w
        return a, w, z / w + 0.5 * L

    X = brentq(lambda X: props(X)[0] - amplitude, F * (1.0 + 1e-13), 10.0 * (amplitude + F), xtol=1e-15,
               rtol=1e-15)
    a, w, xi = props(X)
    return w, xi, X


class Modes(hbcore.Scene):
    name = "modes"
    title = ("Nonlinear mode of the torsional oscillator under a constant normal load: ω(a), ξ(a) by HB (EPMC), "
             "exact (refined) and closed form")
    parameters = {
        "load": P(0.3, "constant normal load level (r·μs·N = load·r_mu)", minimum=0.0, strict_minimum=True),
        "zeta": P(0.07, "viscous damping ratio ζ", minimum=0.0),
        "r_mu": P(1.0, "r·μs", minimum=0.0, strict_minimum=True),
        "penalty": P(10.0, "DLFT penalty εp of the exact law", minimum=0.0, strict_minimum=True),
        "n_harmonics": P(25, "harmonics Nh", kind="int", minimum=1, maximum=1000),
        "a_min": P(0.5, "smallest modal amplitude (a > F: the orbit slips)", minimum=0.0, strict_minimum=True),
        "a_max": P(20.0, "largest modal amplitude", minimum=0.0, strict_minimum=True),
        "n_amplitudes": P(40, "amplitudes (log-spaced)", kind="int", minimum=2, maximum=100_000),
        "n_exact": P(6, "amplitudes refined to the exact orbit (and compared with the closed form)", kind="int",
                     minimum=0, maximum=100_000),
    }

    def check(self, params):
        if params["a_max"] <= params["a_min"]:
            raise ValueError(f"`a_max` = {params['a_max']} must be > `a_min` = {params['a_min']}.")
        F = params["load"] * params["r_mu"]
        if params["a_min"] <= F:
            raise ValueError(f"`a_min` = {params['a_min']} must be > the slip force load·r_mu = {F:.6g}: below it "
                             "the oscillator sticks at its reversals and the mode does not slip.")

    def versions(self):
        from . import __version__

        return dict(super().versions(), **{"hbcore-coulomb-pwm": __version__})

    def compute(self, params, *, progress=None):
        F = params["load"] * params["r_mu"]
        system = torsional_oscillator(params["load"], zeta=params["zeta"], r_mu=params["r_mu"],
                                      penalty=params["penalty"]).replace(forcing=None)
        amps = np.geomspace(params["a_min"], params["a_max"], params["n_amplitudes"])
        n = len(amps)
        picks = sorted(set(np.round(np.linspace(0, n - 1, params["n_exact"])).astype(int))) if params["n_exact"] else []
        with hbcore.ProgressBar(1 + len(picks), progress, label=self.name) as bar:
            bar.task(f"HB mode ({n} amplitudes)")
            curve = hbcore.nonlinear_mode(system, amps, hbcore.FourierBasis(params["n_harmonics"]))
            bar.update()
            rows = [dict(method="hbm", amplitude=float(a), omega=float(w), damping_ratio=float(x),
                         rms=float(r), converged=bool(c), newton_steps=int(k), time_s=float(t))
                    for a, w, x, r, c, k, t in zip(amps, curve.omega, curve.damping_ratio, curve.rms,
                                                   curve.converged, curve.iterations, curve.times)]
            errors = {"hbm": [], "exact": []}
            for i in picks:
                bar.task(f"exact orbit at a = {amps[i]:.4g}")
                hb = curve.solution(i)
                ex = hbcore.refine(hb) if hb.success else None
                w, xi, _ = coulomb_mode(amps[i], F, params["zeta"])
                rows.append(dict(method="closed_form", amplitude=float(amps[i]), omega=w, damping_ratio=xi,
                                 rms=float(amps[i]) / math.sqrt(2.0), converged=True, newton_steps=0, time_s=0.0))
                for method, s in (("hbm", hb), ("exact", ex)):
                    ok = s is not None and s.success
                    err = (abs(s.omega - w) / w, abs(s.damping_ratio - xi) / xi) if ok else (math.nan, math.nan)
                    errors[method].append(err)
                    if method == "hbm":
                        rows[i].update(omega_rel_error=err[0], damping_rel_error=err[1])
                        continue
                    rows.append(dict(method="exact", amplitude=float(amps[i]),
                                     omega=float(s.omega) if ok else math.nan,
                                     damping_ratio=float(s.damping_ratio) if ok else math.nan,
                                     rms=float(s.rms) if ok else math.nan, converged=bool(ok),
                                     newton_steps=int(s.n_iter) if s is not None else 0,
                                     omega_rel_error=err[0], damping_rel_error=err[1],
                                     time_s=float(s.time) if s is not None else 0.0))
                bar.update()
        fig = _figure(rows, curve)
        worst = {m: (max((e[0] for e in v), default=None), max((e[1] for e in v), default=None))
                 for m, v in errors.items()}
        meta = {"method": "EPMC by harmonic balance (hbcore.nonlinear_mode, exact DLFT law); hbcore.refine of the "
                          "mode points (event-driven shooting, ω and ξ unknown); closed form of the slipping orbit",
                "slip_force": F, "curve": curve.message,
                "max_rel_error_hbm": {"omega": worst["hbm"][0], "damping_ratio": worst["hbm"][1]},
                "max_rel_error_exact": {"omega": worst["exact"][0], "damping_ratio": worst["exact"][1]},
                "exact_time_s_mean": float(np.mean([r["time_s"] for r in rows if r["method"] == "exact"]))
                if picks else None}
        return hbcore.SceneOutput(tables={"modes": rows}, figures={"modes": fig}, metadata=meta,
                                  columns={"modes": MODE_COLUMNS})


def _figure(rows, curve):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 6.0))
    ax_w, ax_x = fig.subplots(2, 1, sharex=True)
    curve.plot((ax_w, ax_x), label=f"HB, Nh = {curve.basis.n_harmonics}", mark_special=False)
    for method, style in (("closed_form", dict(marker="s", ms=9, mfc="none", ls="none", color="k")),
                          ("exact", dict(marker="o", ms=5, ls="none", color="C3"))):
        sel = [r for r in rows if r["method"] == method]
        label = "closed form" if method == "closed_form" else "exact (refine)"
        ax_w.plot([r["amplitude"] for r in sel], [r["omega"] for r in sel], label=label, **style)
        ax_x.plot([r["amplitude"] for r in sel], [r["damping_ratio"] for r in sel], label=label, **style)
    ax_w.set_title("torsional oscillator, constant normal load: nonlinear mode")
    ax_w.legend(fontsize=8)
    return fig


SCENES = (Modes,)
