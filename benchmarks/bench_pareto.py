"""Run time vs error (the Pareto front) of every way hbcore offers to get θ_rms, against the exact oracle.

Case: θ'' + 2ζθ' + θ + load·sgn(θ')·N(τ) = sin Ωτ, ζ = 0.07 (see benchmarks/_common.py): constant
loads 0.1, 0.3, 0.6 and PWM α = 0.8 at 0.6, at Ω = 0.4 (stick-slip) and Ω = 1.5 (slip).
Error = |θ_rms − θ_rms,exact| / θ_rms,exact, θ_rms,exact from the event-driven oracle.

Settings (one marker per setting on the plot; time = median ms per point, error = max over cases):

* HB, exact (DLFT) friction: Nh = 5 … 500 at the default sample count K (Nh = 500 timed once,
  ~30 s of the full run, with the multilevel predictor and Newton's Krylov solve of the
  defaults; Nh = 1000 only as cold solves in bench_core.py --high: warm 11-point windows need
  50-470 Newton steps a point there, docs/benchmarks.md section 5); K = 128 … 1024 at Nh = 50;
* HB, regularised tanh friction: ε = 1e-2 … 1e-6 at Nh = 50, and Nh = 20, 100, 200 at ε = 1e-3;
* HB with the harmonic count chosen per point (``hbcore.adaptive_response``, exact friction,
  rtol = 3e-2 and 1e-2, Nh ≤ 128);
* HB (exact friction, Nh = 25, one cold point) refined by ``hbcore.refine`` to the exact orbit
  (event-driven shooting, ``docs/refine.md``): time = HB + refine per point;
* the paper's explicit Δ⁺ formulation (regularised ε = 1e-3, Nh = 50; benchmarks/bench_core.py);
* the peer ``harmonicbalance`` 0.2.0 (PyPI, optional extra ``benchmark``; scipy ``root`` with
  its central-difference Jacobian): regularised ε = 1e-2, 1e-3 with the same velocity scale,
  Nh = 10, 20, 50, the same warm-started window (its ``Fourier.dt()`` returns minus the
  derivative; the residual below corrects for that);
* time domain: ``hbcore.simulate`` (regularised ε = 1e-3 / 1e-4, LSODA, shooting or integration
  to steady state) and the exact oracle itself at a loose tolerance (rtol = 1e-6).

HB settings are timed as an 11-point warm-started sweep with the fig5 spacing (ΔΩ = 0.01)
centred on the case point (time per point = sweep time / 11; error at the centre).  Time-domain
settings are cold single-point solves (that is how they are used); they run on the N = 0.6
cases only (each costs seconds).

    python benchmarks/bench_pareto.py            # full
    python benchmarks/bench_pareto.py --quick    # fewer settings and repeats
"""

import argparse
import contextlib
import io
import logging
import sys
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])

import hbcore  # noqa: E402
from hbcore._threads import single_threaded_blas  # noqa: E402

import _common as C  # noqa: E402

N_SWEEP = 11
D_OMEGA = 0.01


@dataclass
class Setting:
    family: str
    label: str
    run: object  # run(case) -> (rms or None, converged)
    time_domain: bool = False
    max_repeats: int = None  # cap on repeats for the costly settings (Nh >= 500: one run)
    results: dict = field(default_factory=dict)  # case.name -> (rel error, [times per point], ok)

    def summary(self):
        errs = [r[0] for r in self.results.values()]
        meds = [np.median(r[1]) for r in self.results.values()]
        all_t = [t for r in self.results.values() for t in r[1]]
        ok = all(r[2] for r in self.results.values())
        return {
            "family": self.family, "label": self.label, "n_cases": len(errs),
            "max_err": max(errs) if errs else np.nan, "median_err": float(np.median(errs)) if errs else np.nan,
            "ms": 1e3 * float(np.median(meds)) if meds else np.nan,
            "ms_min": 1e3 * min(all_t) if all_t else np.nan, "ms_max": 1e3 * max(all_t) if all_t else np.nan,
            "ok": ok,
        }


def _window(case):
    return case.omega + D_OMEGA * (np.arange(N_SWEEP) - N_SWEEP // 2)


def hb_setting(friction, n_harmonics, n_samples=None, **kw):
    def run(case):
        system = C.build_system(case, friction=friction, **kw)
        basis = hbcore.FourierBasis(n_harmonics, n_samples=n_samples)
        fr = hbcore.frequency_response(system, _window(case), basis)
        return float(fr.rms[N_SWEEP // 2]), bool(fr.converged.all()), N_SWEEP
    return run


def adaptive_setting(rtol, n_max):
    def run(case):
        system = C.build_system(case, friction="exact")
        A = hbcore.adaptive_response(system, _window(case), rtol=rtol, n_max=n_max)
        # a point that hit n_max without meeting rtol is still an answer (flagged, not failed)
        ok = all(st in ("CONVERGED", "TOLERANCE_NOT_MET") for st in A.status)
        return float(A.rms[N_SWEEP // 2]), ok, N_SWEEP
    return run


def explicit_setting(n_harmonics, eps):
    from bench_core import ExplicitDeltaProblem, sweep

    def run(case):
        system = C.build_system(case, friction="regularized", eps=eps)
        basis = hbcore.FourierBasis(n_harmonics)
        ex = ExplicitDeltaProblem(hbcore.HBProblem(system, basis))
        with single_threaded_blas():
            _, ok, xs = sweep(ex, _window(case), hbcore.Newton(), return_x=True)
        return float(basis.rms(xs[N_SWEEP // 2])), bool(ok.all()), N_SWEEP
    return run


def peer_available():
    try:
        import harmonicbalance.solvers  # noqa: F401
    except ImportError:
        return False
    return True


def peer_setting(n_harmonics, eps):
    """The ``harmonicbalance`` package on the same regularised law (velocity scale ε·V(Ω))."""
    from harmonicbalance.fourier import Fourier
    from harmonicbalance.solvers import fouriersolve

    def run(case):
        Fs = Fourier(coeffs_sin=np.eye(n_harmonics)[0], omega=1.0, n=n_harmonics)
        n_t = 4 * n_harmonics + 1  # the package's time grid (oversampling 4)
        N_t = C.load_samples(case, n_t)
        X = None
        rms = []
        ok = True
        for om in _window(case):
            V = eps * om / np.hypot(1 - om**2, 2 * C.ZETA * om)

            def residual(X, om=om, V=V):
                # harmonicbalance 0.2.0's Fourier.dt() returns minus the derivative (checked
                # against sin/cos): the velocity is -X.dt(); X.dt().dt() is the acceleration.
                v = -X.dt()
                fric = v.nonlinearity(lambda s: np.tanh(s / V) * N_t)
                return X.dt().dt() + 2 * C.ZETA * v + X + fric - Fs

            X0 = Fourier(omega=om, n=n_harmonics) if X is None else Fourier.from_coeffs(X.coeffs(), om)
            Fs.omega = om
            with contextlib.redirect_stdout(io.StringIO()):  # fouriersolve prints its run time
                X, info = fouriersolve(residual, X0, use_jac=True)
            ok &= bool(info.success)
            rms.append(np.sqrt(X.coeff_dc**2 + 0.5 * np.sum(X.coeffs_cos**2 + X.coeffs_sin**2)))
        return float(rms[N_SWEEP // 2]), ok, N_SWEEP
    return run


def refine_setting(n_harmonics):
    """HB at ``n_harmonics`` (cold point) then ``hbcore.refine``: the exact orbit (issue 10)."""
    def run(case):
        system = C.build_system(case, friction="exact")
        sol = hbcore.solve(system, case.omega, hbcore.FourierBasis(n_harmonics))
        if not sol.success:
            return float("nan"), False, 1
        r = hbcore.refine(sol)
        return float(r.orbit.rms[0]), bool(r.success), 1
    return run


def simulate_setting(eps, steady_state, rtol):
    def run(case):
        system = C.build_system(case, friction="regularized", eps=eps)
        ts = hbcore.simulate(system, case.omega, steady_state=steady_state, rtol=rtol, atol=rtol * 1e-2,
                             tol=max(1e-9, rtol * 10), n_harmonics=10)
        return float(ts.rms), bool(ts.success), 1
    return run


def oracle_setting(rtol):
    def run(case):
        r = C.reference(case, rtol=rtol, atol=rtol, tol=max(1e-11, rtol * 10))
        return float(r.theta_rms), bool(r.success), 1
    return run


def settings(quick=False):
    S = []
    nhs = (5, 10, 20, 50, 100) if quick else (5, 10, 20, 35, 50, 100, 200, 500)
    for nh in nhs:
        S.append(Setting("HB exact", f"exact Nh={nh}", hb_setting("exact", nh), max_repeats=1 if nh >= 500 else None))
    for K in ((128, 512) if quick else (128, 512, 1024)):
        S.append(Setting("HB exact, K", f"exact Nh=50 K={K}", hb_setting("exact", 50, n_samples=K)))
    for eps in ((1e-2, 1e-3, 1e-4) if quick else (1e-2, 1e-3, 1e-4, 1e-6)):
        S.append(Setting("HB tanh", f"tanh eps={eps:g} Nh=50", hb_setting("regularized", 50, eps=eps)))
    for nh in ((20,) if quick else (20, 100, 200)):
        S.append(Setting("HB tanh", f"tanh eps=0.001 Nh={nh}", hb_setting("regularized", nh, eps=1e-3)))
    for rtol in ((1e-2,) if quick else (3e-2, 1e-2)):
        S.append(Setting("HB adaptive", f"adaptive exact rtol={rtol:g} Nh<=128", adaptive_setting(rtol, 128)))
    S.append(Setting("HB + refine", "exact Nh=25 + refine (event-driven shooting)", refine_setting(25)))
    S.append(Setting("explicit Δ⁺", "explicit Δ⁺ tanh eps=0.001 Nh=50", explicit_setting(50, 1e-3)))
    if peer_available():
        for nh, eps in ([(10, 1e-2), (20, 1e-2), (20, 1e-3)] if quick else
                        [(10, 1e-2), (20, 1e-2), (50, 1e-2), (20, 1e-3), (50, 1e-3)]):
            S.append(Setting("peer harmonicbalance", f"harmonicbalance tanh eps={eps:g} Nh={nh}", peer_setting(nh, eps)))
    for eps, ss, rtol in ([(1e-3, "shooting", 1e-8), (1e-3, "integrate", 1e-8)] if quick else
                          [(1e-3, "shooting", 1e-6), (1e-3, "shooting", 1e-9), (1e-3, "integrate", 1e-9),
                           (1e-4, "shooting", 1e-9)]):
        S.append(Setting("time domain", f"simulate {ss} tanh eps={eps:g} rtol={rtol:g}",
                         simulate_setting(eps, ss, rtol), time_domain=True))
    S.append(Setting("time domain", "exact oracle rtol=1e-6", oracle_setting(1e-6), time_domain=True))
    return S


def run(quick=False, repeats=None, log=print):
    repeats = repeats or (3 if quick else 5)
    cases = C.cases()
    t0 = time.perf_counter()
    refs = {c.name: C.reference(c).theta_rms for c in cases}
    log(f"oracle: {len(cases)} points in {time.perf_counter() - t0:.1f} s")
    S = settings(quick)
    td_cases = [c for c in cases if c.label == "N=0.6"]
    for s in S:
        for c in (td_cases if s.time_domain else cases):
            reps = 1 if (s.time_domain and quick) else (2 if s.time_domain else repeats)
            reps = min(reps, s.max_repeats or reps)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                (rms, ok, n_pts), times = C.timed(lambda: s.run(c), reps)
            err = abs(rms - refs[c.name]) / refs[c.name]
            s.results[c.name] = (err, [t / n_pts for t in times], ok)
        sm = s.summary()
        log(f"  {s.label:<44} {sm['ms']:9.3f} ms/pt  max err {sm['max_err']:.2e}  {'ok' if sm['ok'] else 'FAILED points'}")
    return S, refs, repeats


def pareto(summaries):
    """Indices of the non-dominated settings (time, max error), sorted by time."""
    idx = sorted(range(len(summaries)), key=lambda i: summaries[i]["ms"])
    front, best = [], np.inf
    for i in idx:
        if summaries[i]["ok"] and summaries[i]["max_err"] < best:
            front.append(i)
            best = summaries[i]["max_err"]
    return front


def recommend(summaries, targets=(1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 1e-4)):
    """For each target error, the fastest setting whose max error over the cases meets it."""
    out = []
    for t in targets:
        ok = [s for s in summaries if s["ok"] and s["max_err"] <= t]
        best = min(ok, key=lambda s: s["ms"]) if ok else None
        out.append((t, best))
    return out


def tables(S, refs, repeats):
    sums = [s.summary() for s in S]
    front = set(pareto(sums))
    rows = []
    for i, sm in enumerate(sums):
        rows.append([sm["family"], sm["label"], C.fmt_ms(sm["ms"], sm["ms_min"], sm["ms_max"]),
                     f"{sm['max_err']:.2e}", f"{sm['median_err']:.2e}", sm["n_cases"],
                     "yes" if sm["ok"] else "NO", "**front**" if i in front else ""])
    t1 = C.markdown_table(["family", "setting", "ms/point median (min..max)", "max rel. err", "median rel. err",
                           "cases", "all converged", "Pareto"], rows)
    rec = []
    for t, best in recommend(sums):
        rec.append([f"{t:g}", best["label"] if best else "— (none reaches it)",
                    f"{best['ms']:.3g}" if best else "", f"{best['max_err']:.2e}" if best else ""])
    t2 = C.markdown_table(["target rel. error of θ_rms", "fastest setting meeting it on every case", "ms/point",
                           "max rel. err"], rec)
    # per-case errors of the HB exact Nh ladder (shows stick-slip vs slip)
    names = list(refs)
    per = []
    for s in S:
        if s.family == "HB exact":
            per.append([s.label] + [f"{s.results[n][0]:.1e}" for n in names])
    t3 = C.markdown_table(["setting"] + names, per)
    ratios = []
    by_label = {sm["label"]: sm for sm in sums}
    hb50 = by_label.get("exact Nh=50")
    tanh50 = by_label.get("tanh eps=0.001 Nh=50")
    ex = by_label.get("explicit Δ⁺ tanh eps=0.001 Nh=50")
    if tanh50 and ex:
        ratios.append(["explicit Δ⁺ / hbcore, same law (tanh ε=1e-3, Nh=50)", f"{ex['ms'] / tanh50['ms']:.1f}x",
                       f"{ex['max_err']:.2e} vs {tanh50['max_err']:.2e}"])
    ratios += peer_ratios(S)
    t4 = C.markdown_table(["ratio (same run)", "time ratio", "max rel. err (baseline vs hbcore)"], ratios)
    return sums, t1, t2, t3, t4


def peer_ratios(S):
    """Per case: each converged peer point against the fastest HB setting with equal or better error.

    Returns table rows ``[description, time ratio, errors]`` plus a summary row (median, min).
    """
    hb = [s for s in S if s.family.startswith("HB")]
    rows, ratios = [], []
    for p in (s for s in S if s.family == "peer harmonicbalance"):
        for case, (err, times, ok) in p.results.items():
            if not ok:
                rows.append([f"{p.label}, {case}", "peer did not converge", f"{err:.1e}"])
                continue
            cand = [(np.median(h.results[case][1]), h) for h in hb
                    if case in h.results and h.results[case][2] and h.results[case][0] <= err]
            if not cand:
                rows.append([f"{p.label}, {case}", "no HB setting as accurate", f"{err:.1e}"])
                continue
            t_hb, h = min(cand, key=lambda c: c[0])
            r = np.median(times) / t_hb
            ratios.append(r)
            rows.append([f"{p.label}, {case} vs {h.label}", f"{r:.1f}x", f"{err:.1e} vs {h.results[case][0]:.1e}"])
    if ratios:
        rows.append(["**peer / hbcore at equal or better error, over converged peer points**",
                     f"median {np.median(ratios):.1f}x, min {np.min(ratios):.1f}x", f"{len(ratios)} points"])
    return rows


def plot(S, path=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sums = [s.summary() for s in S]
    fig, ax = plt.subplots(figsize=(8.5, 5.5))
    markers = {"HB exact": "o-", "HB exact, K": "s", "HB tanh": "^", "HB adaptive": "P", "explicit Δ⁺": "D",
               "peer harmonicbalance": "v-", "time domain": "*"}
    fams = []
    for s in sums:
        if s["family"] not in fams:
            fams.append(s["family"])
    for fam in fams:
        pts = [s for s in sums if s["family"] == fam]
        if fam in ("HB exact", "peer harmonicbalance"):
            pts = sorted(pts, key=lambda s: s["ms"])
        line, = ax.plot([p["ms"] for p in pts], [p["max_err"] for p in pts], markers.get(fam, "o"), label=fam, ms=7)
        bad = [p for p in pts if not p["ok"]]
        if bad:  # settings with unconverged points: hollow white markers on top
            ax.plot([p["ms"] for p in bad], [p["max_err"] for p in bad], markers.get(fam, "o")[0], ms=5,
                    color="white", zorder=3)
        for p in pts:
            ax.annotate(p["label"].replace("exact ", "").replace("tanh ", "").replace("harmonicbalance ", "hb "),
                        (p["ms"], p["max_err"]), fontsize=6, xytext=(3, 3), textcoords="offset points")
    front = pareto(sums)
    ax.plot([sums[i]["ms"] for i in front], [sums[i]["max_err"] for i in front], "k--", lw=0.8, label="Pareto front")
    ax.set(xscale="log", yscale="log", xlabel="time per point (ms, median)",
           ylabel="max relative error of θ_rms over the cases",
           title="Run time vs error (exact oracle); white centre: some points did not converge")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7)
    return fig


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    print(C.machine_line())
    S, refs, repeats = run(args.quick, args.repeats)
    _, t1, t2, t3, t4 = tables(S, refs, repeats)
    print(f"\n{repeats} repeats (time-domain settings: fewer), max error over the cases\n")
    for t in (t1, t2, t3, t4):
        print(t, "\n")
    print(C.machine_line())


if __name__ == "__main__":
    main()
