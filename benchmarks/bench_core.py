"""Core engine benchmark: ms per frequency point of a warm sweep, FFT/Toeplitz-Hankel vs explicit Δ⁺.

Case: the paper's Coulomb oscillator θ'' + 0.14θ' + θ + load·tanh(θ'/ε)·N(τ) = sin Ωτ with
ε = 1e-3, under a constant load N = 0.6 and a PWM-like load (Eq. (10), α = 0.8, 50 harmonics,
Q = 0.6), swept over 91 frequencies in [0.2, 2] with a secant predictor.

Both formulations run in this process with the same sweep loop, the same Newton options and the
same sample count K, so the ratio isolates the residual/Jacobian assembly:

* ``fft``: hbcore's HBProblem (real FFT AFT, Jacobian from one FFT of the sampled partials);
* ``explicit``: the paper's Eqs. (5)-(8) literally: Δ (K × n) formed, b = Δ⁺T_f with the
  pseudo-inverse Δ⁺ = (ΔᵀΔ)⁻¹Δᵀ precomputed, ∂b/∂a = Δ⁺[diag(∂T/∂θ)Δ + diag(∂T/∂θ')ΩΔD].

Every figure is the median over ``--repeats`` sweeps (spread = min..max printed).

Two more tables (issue 11), each measured against a baseline in the same process:

* ``--step``: one Newton step of hbcore against the *bare-numpy floor* of the same step (one
  ``rfft`` and one ``irfft`` of K samples, LU factor and solve of the n × n Jacobian with
  ``scipy.linalg.lu_factor/lu_solve(check_finite=False)``, two mat-vecs), at Nh = 10 and 50, for
  the symbolic law tanh(v/1e-3) and the exact (DLFT) friction law.  "step" = the cost of one
  more Newton iteration (residual + Jacobian + LU solve + loop; difference of two solves that
  run exactly k and 3k iterations, no line search); "sweep/step" = the 91-point
  ``frequency_response`` wall time (``folds="ignore"``) divided by its Newton steps (predictor,
  convergence checks, result assembly included).  Floor and hbcore alternate ``--repeats`` times: medians.
  A second table says where a step goes (a fresh residual, the Jacobian, the LU solve; CPU µs,
  best of 7) and prints the sweeps' Newton steps and Σθ_rms (equal across versions that claim
  bit-identical results).
  "CPU" = the same ratio in CPU time (``time.process_time``), which leaves out the time other
  processes hold the core on a loaded machine (their cache pollution stays in).
* ``--high``: exact friction at high harmonic counts on the paper's 8 cases (benchmarks/
  _common.py): ms per point of the 11-point windows of bench_pareto (Nh = 100, 200, 500) with
  the multilevel predictor of ``frequency_response`` (default) and without it, alternating in
  this process, and cold single solves (Nh = 1000) with Newton's default linear solver (the
  recycled-LU Krylov solve at that size) and with ``linear_solver='lu'``, with the error of θ_rms against the exact
  oracle: the error-vs-time front; 4-point warm windows at Nh = 1000 on the four stick-slip
  cases with Newton's ``max_backtracks='auto'`` against the former 8 halvings; the
  ``HBProblem`` build against the former dense-Kronecker set-up (run in this process); and, if
  the optional peer ``harmonicbalance`` is installed, its time on its converged windows against
  hbcore's on the same law, Nh and window.
* ``--lowrank``: the 8 windows at Nh = 200 with Newton's ``linear_solver='auto'`` (the low-rank
  Woodbury step, from 200 unknowns) against ``'lu'`` (a fresh LU every step), alternating in
  this process, medians of ``--repeats`` (default 3) in wall and CPU time, with the full
  assemblies and Woodbury solves a point, the same-steps check and the largest state difference.

    python benchmarks/bench_core.py            # full table (Nh = 10, 50, 100)
    python benchmarks/bench_core.py --quick    # Nh = 10, 50 and 3 repeats
    python benchmarks/bench_core.py --step     # the step-vs-floor table only
    python benchmarks/bench_core.py --high [--plot front.png]   # the high-Nh front (and the peer) only
    python benchmarks/bench_core.py --folds    # folds='follow' vs 'ignore' on fold-free sweeps
    python benchmarks/bench_core.py --dft      # where dense DFT matrices / full product tables pay
    python benchmarks/bench_core.py --peer     # the harmonicbalance peer ratio only
    python benchmarks/bench_core.py --lowrank  # Nh = 200 windows: the low-rank Newton step vs a fresh LU
    python benchmarks/bench_core.py --drivers  # steady states, Hill, sweep and continuation overheads (issue 22)
    python benchmarks/bench_core.py --hill     # Hill's multipliers against the point's Newton solve only
    python benchmarks/bench_core.py --overheads main  # the two around-the-step ratios, main vs this tree
"""

import argparse
import os
import platform
import statistics
import sys
import time

import numpy as np
import scipy.linalg

sys.path.insert(0, __file__.rsplit("/", 1)[0])

import hbcore  # noqa: E402
from hbcore._threads import single_threaded_blas  # noqa: E402
from hbcore.newton import LOWRANK_MIN_UNKNOWNS  # noqa: E402


def pwm_coefficients(Q, alpha, n_harm, tau_g_phase=0.0):
    """Eq. (10) in the layout [p0, sin1, cos1, ...] (pulse on during [τg, τg + αP))."""
    c = np.zeros(2 * n_harm + 1)
    c[0] = Q * alpha
    n = np.arange(1, n_harm + 1)
    c[1::2] = -Q / (n * np.pi) * (np.cos(n * tau_g_phase + 2 * n * np.pi * alpha) - np.cos(n * tau_g_phase))
    c[2::2] = Q / (n * np.pi) * (np.sin(n * tau_g_phase + 2 * n * np.pi * alpha) - np.sin(n * tau_g_phase))
    return c


class ExplicitDeltaProblem:
    """The paper's explicit formulation (Eqs. (5)-(8)) for one element acting on θ (1 DOF).

    ``b = Δ⁺ T_f`` with ``Δ⁺ = (ΔᵀΔ)⁻¹Δᵀ`` and ``∂b/∂a = Δ⁺[diag(∂T/∂θ)Δ + diag(∂T/∂θ')ΩΔD]``;
    a balance-force (DLFT) element additionally gets ``B = Δ(p − Z a)`` and the term
    ``Δ⁺ diag(∂λ/∂B) Δ (−Z)``.  With ``per_omega=True`` Δ and Δ⁺ are rebuilt whenever Ω changes,
    as Eq. (5) reads (sample times τ_k of the current period); otherwise they are built once
    (the phases of a uniform grid do not depend on Ω), a generous baseline.
    """

    def __init__(self, problem, per_omega=False):
        self.basis = problem.basis
        self.hb = problem
        self.per_omega = per_omega
        self.element = problem.elements[0]
        s = problem.system
        self.m, self.c, self.k = float(s.mass[0, 0]), float(s.damping[0, 0]), float(s.stiffness[0, 0])
        self.p = problem.forcing[0]
        self.residual_scale = problem.residual_scale
        self.D = self.basis.derivative_matrix()
        self._omega = None
        self._cache = None
        self._build(1.0)

    def _build(self, omega):
        b = self.basis
        tau = b.time_samples(omega)
        k = np.arange(1, b.n_freq + 1)
        arg = np.outer(omega * tau / b.subharmonic, k)
        Delta = np.empty((b.n_samples, b.n_coef))
        Delta[:, 0] = 1.0
        Delta[:, 1::2] = np.sin(arg)
        Delta[:, 2::2] = np.cos(arg)
        self.Delta = Delta
        self.pinv = np.linalg.solve(Delta.T @ Delta, Delta.T)
        self.DeltaD = Delta @ self.D
        self._omega = omega

    def _linear(self, omega):
        D = self.D
        return omega**2 * self.m * (D @ D) + omega * self.c * D + self.k * np.eye(D.shape[0])

    def _eval(self, a, omega):
        if self.per_omega and omega != self._omega:
            self._build(omega)
        key = (a.tobytes(), omega)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        Z = self._linear(omega)
        theta = self.Delta @ a
        dtheta = omega * (self.DeltaD @ a)
        grid = self.hb.grid(omega)
        if self.element.uses_balance_force:
            out = self.element.evaluate(theta, dtheta, grid, balance=self.Delta @ (self.p - Z @ a))
        else:
            out = self.element.evaluate(theta, dtheta, grid)
        self._cache = (key, (out, Z))
        return out, Z

    def residual(self, a, omega):
        out, Z = self._eval(a, omega)
        return Z @ a + self.pinv @ out.force - self.p

    def jacobian(self, a, omega):
        out, Z = self._eval(a, omega)
        inner = np.zeros_like(self.Delta)
        if out.d_x is not None:
            inner += out.d_x[:, None] * self.Delta
        if out.d_v is not None:
            inner += out.d_v[:, None] * (omega * self.DeltaD)
        if out.d_balance is not None:
            inner -= out.d_balance[:, None] * (self.Delta @ Z)
        return Z + self.pinv @ inner


def sweep(problem, omegas, options, return_x=False):
    """Warm-started secant sweep shared by both formulations; returns (iterations, converged).

    With ``return_x`` also the list of final iterates (one flat coefficient vector per point).
    """
    scale = problem.residual_scale
    hist = []
    iters = []
    ok = []
    xs = []
    x = problem.hb.linear_solution(omegas[0]) if hasattr(problem, "hb") else problem.linear_solution(omegas[0])
    for om in omegas:
        if len(hist) >= 2:
            (w0, x0), (w1, x1) = hist[-2:]
            x = x1 + (x1 - x0) * (om - w1) / (w1 - w0)
        elif hist:
            x = hist[-1][1]
        res = hbcore.newton(lambda a: problem.residual(a, om) / scale, x,
                            jac=lambda a: problem.jacobian(a, om) / scale, options=options)
        if not res.success and hist:  # one restart from the last converged point
            res2 = hbcore.newton(lambda a: problem.residual(a, om) / scale, hist[-1][1],
                                 jac=lambda a: problem.jacobian(a, om) / scale, options=options)
            res2_iters = res.n_iter + res2.n_iter
            res = res2
        else:
            res2_iters = res.n_iter
        iters.append(res2_iters)
        ok.append(res.success)
        xs.append(res.x)
        if res.success:
            hist.append((om, res.x.copy()))
            hist = hist[-2:]
    if return_x:
        return np.array(iters), np.array(ok), xs
    return np.array(iters), np.array(ok)


def _systems():
    """(label, law, system) for the benchmark cases; the exact law comes from the reference plugin."""
    cases = []
    for load_label, q, n_load in (("constant", 0.6, 0), ("pwm a=0.8", pwm_coefficients(0.6, 0.8, 50), 50)):
        tanh = hbcore.Nonlinearity.product(v="tanh(v/eps)", q=q if n_load else str(q), params={"eps": 1e-3})
        cases.append((load_label, "tanh 1e-3", n_load, hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}},
                                                                   nonlinearities=[tanh])))
        try:
            from hbcore_coulomb_pwm import loads as _loads
            from hbcore_coulomb_pwm.friction import ExactCoulomb
        except ImportError:  # plugin not installed: tanh cases only
            continue
        load = _loads.FourierLoad(q if n_load else [q])
        exact = ExactCoulomb(load)
        cases.append((load_label, "exact", n_load, hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}},
                                                               nonlinearities=[exact])))
    return cases


def run(nhs, repeats, n_omega=91):
    omegas = np.linspace(0.2, 2.0, n_omega)
    options = hbcore.Newton(ftol=1e-10, max_iter=60)
    rows = []
    for load_label, law, n_load, system in _systems():
        for nh in nhs:
            basis = hbcore.FourierBasis(nh)
            if n_load:
                # the PWM load has 50 harmonics: sample them all
                basis = hbcore.FourierBasis(nh, n_samples=max(basis.n_samples, 256))
            hb = hbcore.HBProblem(system, basis)
            variants = {"fft": _HBAdapter(hb), "explicit": ExplicitDeltaProblem(hb),
                        "explicit/Ω": ExplicitDeltaProblem(hb, per_omega=True)}
            times = {k: [] for k in variants}
            stats = {}
            with single_threaded_blas():
                for _ in range(repeats):
                    for name, prob in variants.items():
                        t0 = time.perf_counter()
                        it, ok = sweep(prob, omegas, options)
                        times[name].append((time.perf_counter() - t0) / n_omega * 1e3)
                        stats[name] = (np.mean(it), ok.mean())
            med = {k: statistics.median(v) for k, v in times.items()}
            rows.append(dict(load=load_label, law=law, nh=nh, K=basis.n_samples, fft=med["fft"],
                             fft_min=min(times["fft"]), fft_max=max(times["fft"]), it=stats["fft"][0],
                             conv=stats["fft"][1], explicit=med["explicit"], explicit_it=stats["explicit"][0],
                             explicit_omega=med["explicit/Ω"], ratio=med["explicit"] / med["fft"],
                             ratio_omega=med["explicit/Ω"] / med["fft"]))
    return rows


# --------------------------------------------------------------------------------------------
# One Newton step against the bare-numpy floor (issue 11)
# --------------------------------------------------------------------------------------------

def floor_step(nh, n_rep=400, clock=time.perf_counter):
    """Seconds of the bare-numpy floor of one Newton step at ``Nh`` (default K): see module docstring."""
    b = hbcore.FourierBasis(nh)
    K, n = b.n_samples, b.n_coef
    rng = np.random.default_rng(0)
    J = rng.standard_normal((n, n)) + n * np.eye(n)
    r = rng.standard_normal(n)
    x = rng.standard_normal(K)
    t0 = clock()
    for _ in range(n_rep):
        X = np.fft.rfft(x)
        np.fft.irfft(X, K)
        lu = scipy.linalg.lu_factor(J, check_finite=False)
        d = scipy.linalg.lu_solve(lu, r, check_finite=False)
        J @ d
        J @ r
    return (clock() - t0) / n_rep


def _step_systems():
    tanh = hbcore.Nonlinearity.product(v="tanh(v/eps)", q="0.6", params={"eps": 1e-3})
    out = [("tanh(v/1e-3)", hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[tanh]))]
    try:
        from hbcore_coulomb_pwm.friction import ExactCoulomb
    except ImportError:  # plugin not installed: the symbolic law only
        return out
    out.append(("exact (DLFT)", hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}},
                                              nonlinearities=[ExactCoulomb(0.6)])))
    return out


def newton_step(system, nh, omega=0.8, k=10, n_rep=5, clock=time.perf_counter):
    """Seconds of one more Newton iteration: (T(3k iterations) − T(k iterations)) / 2k, medians of ``n_rep``."""
    basis = hbcore.FourierBasis(nh)
    p = hbcore.HBProblem(system, basis)
    x0 = hbcore.solve(system, omega, basis).coefficients.ravel() + 1e-3
    scale = p.residual_scale

    def run(m):
        # ftol below round-off and xtol = 0: exactly m iterations (each residual, Jacobian, solve)
        opt = hbcore.Newton(ftol=1e-300, xtol=0.0, max_iter=m, line_search=False)
        t0 = clock()
        res = hbcore.newton(lambda a: p.residual(a, omega) / scale, x0,
                            jac=lambda a: p.jacobian(a, omega) / scale, options=opt)
        dt = clock() - t0
        assert res.n_iter == m, res.status
        return dt

    long, short = [], []
    for _ in range(n_rep):
        short.append(run(k))
        long.append(run(3 * k))
    return (statistics.median(long) - statistics.median(short)) / (2 * k)


def cpu_step_ratio(system, nh, n_rep=5):
    """Step and floor in CPU time (``time.process_time``): what other processes' load leaves out."""
    floor = statistics.median(floor_step(nh, clock=time.process_time) for _ in range(n_rep))
    step = newton_step(system, nh, n_rep=n_rep, clock=time.process_time)
    return step, floor


def _plain_sweep(system, omegas, basis):
    """``frequency_response`` without its fold-following stage (a Newton-step measure, not a fold test)."""
    try:
        return hbcore.frequency_response(system, omegas, basis, folds="ignore")
    except TypeError:  # versions before the fold-following sweep
        return hbcore.frequency_response(system, omegas, basis)


def step_vs_floor(nhs=(10, 50), repeats=5, n_omega=91):
    omegas = np.linspace(0.2, 2.0, n_omega)
    rows = []
    with single_threaded_blas():
        for nh in nhs:
            for label, system in _step_systems():
                fl, st, sw, ms, its = [], [], [], [], []
                for _ in range(repeats):  # alternate: floor and hbcore see the same machine load
                    fl.append(floor_step(nh))
                    st.append(newton_step(system, nh))
                    t0 = time.perf_counter()
                    fr = _plain_sweep(system, omegas, hbcore.FourierBasis(nh))
                    wall = time.perf_counter() - t0
                    sw.append(wall / fr.iterations.sum())
                    ms.append(1e3 * wall / n_omega)
                    its.append(fr.iterations.mean())
                    assert fr.success
                f, s_, w = (statistics.median(v) for v in (fl, st, sw))
                b_step, b_floor = cpu_step_ratio(system, nh)
                rows.append(dict(law=label, nh=nh, floor_us=1e6 * f, step_us=1e6 * s_, ratio=s_ / f,
                                 cpu_floor_us=1e6 * b_floor, cpu_step_us=1e6 * b_step, cpu_ratio=b_step / b_floor,
                                 sweep_step_us=1e6 * w, sweep_ratio=w / f, ms_pt=statistics.median(ms),
                                 ms_min=min(ms), ms_max=max(ms), it_pt=statistics.median(its),
                                 steps=int(fr.iterations.sum()), rms_sum=float(np.sum(fr.rms)),
                                 **step_parts(system, nh)))
    return rows


def step_parts(system, nh, omega=0.8, n=200, repeats=7):
    """Where a step goes, CPU µs (best of ``repeats``): a fresh residual, the Jacobian at the same
    point (the residual's evaluation cached, as Newton calls it) and the LU solve of Newton."""
    import importlib

    newton_module = importlib.import_module("hbcore.newton")
    basis = hbcore.FourierBasis(nh)
    p = hbcore.HBProblem(system, basis)
    a = hbcore.solve(system, omega, basis).coefficients.ravel() + 1e-3

    def best(fn):
        return _best_us(fn, n=n, repeats=repeats, clock=time.process_time)

    def fresh_residual():
        p._cache_key = None  # a new iterate: the whole evaluation
        p.residual(a, omega)

    r = p.residual(a, omega)
    J = p.jacobian(a, omega)
    return dict(res_us=best(fresh_residual), jac_us=best(lambda: p.jacobian(a, omega)),
                solve_us=best(lambda: newton_module._linear_solve(J, r)))


def print_step_table(rows):
    print("| law | Nh | floor µs | step µs | step/floor | CPU floor / step µs | CPU step/floor | sweep µs/step | "
          "sweep/floor | ms/point (min..max) | it/pt |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['law']} | {r['nh']} | {r['floor_us']:.0f} | {r['step_us']:.0f} | **{r['ratio']:.2f}×** | "
              f"{r['cpu_floor_us']:.0f} / {r['cpu_step_us']:.0f} | **{r['cpu_ratio']:.2f}×** | "
              f"{r['sweep_step_us']:.0f} | {r['sweep_ratio']:.2f}× | {r['ms_pt']:.2f} ({r['ms_min']:.2f}..{r['ms_max']:.2f}) | "
              f"{r['it_pt']:.2f} |")
    if "res_us" not in rows[0]:
        return
    print("\nWhere a step goes (CPU µs, best of 7; the step's rest is Newton's loop and the interleaving):"
          " and the sweeps' identity check\n")
    print("| law | Nh | residual | Jacobian | LU solve | rest of the CPU step | sweep Newton steps | Σ θ_rms over the sweep |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        rest = r["cpu_step_us"] - r["res_us"] - r["jac_us"] - r["solve_us"]
        print(f"| {r['law']} | {r['nh']} | {r['res_us']:.1f} | {r['jac_us']:.1f} | {r['solve_us']:.1f} | {rest:.1f} | "
              f"{r['steps']} | {r['rms_sum']:.12f} |")


def _best_us(fn, n=2000, repeats=7, clock=time.perf_counter):
    """Best-of-``repeats`` µs per call of ``fn`` (the minimum filters other processes' load)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = clock()
        for _ in range(n):
            fn()
        best = min(best, (clock() - t0) / n)
    return 1e6 * best


def transform_crossover(dft_nhs=(5, 10, 16, 20, 31, 50, 100), nhs=(10, 20, 30, 40, 50, 100)):
    """The two size switches of hbcore.fourier, measured: dense DFT vs FFT, full tables vs strided.

    Returns two lists of rows: per Nh (default K) the cost of one synthesis of 3 rows (x, x', the
    balance force: what a residual does per element) by inverse FFT and by a dense DFT matrix; per Nh the cost of a two-term
    Jacobian block (``product_matrix_sum``, as for ∂f/∂x and ∂f/∂x') by full gather tables and
    by the O(H) strided form.
    """
    from hbcore import fourier as F

    rng = np.random.default_rng(0)
    dft = []
    with single_threaded_blas():
        for nh in dft_nhs:
            b = hbcore.FourierBasis(nh)
            k = b.n_samples
            rows = rng.standard_normal((3, b.n_coef))
            if not b._dense:  # the table of the other path, for the measurement
                object.__setattr__(b, "_syn_mat", F._synthesis_matrix(b.n_freq, k))
            dense = _best_us(lambda: b.synthesise(rows))
            object.__setattr__(b, "_dense", not b._dense)
            fft = _best_us(lambda: b.synthesise(rows))
            if b._dense:  # the basis chose the FFT: the second run was the dense one
                fft, dense = dense, fft
            dft.append(dict(nh=nh, K=k, fft=fft, dense=dense, chosen="dense" if k <= F.DENSE_DFT_MAX_SAMPLES else "fft"))
        pm = []
        for nh in nhs:
            b = hbcore.FourierBasis(nh)
            spec = b.half_spectrum(rng.standard_normal((2, b.n_samples)))
            u = rng.standard_normal(b.n_coef)
            full = F._full_tables(b, b.n_freq, False), F._full_tables(b, b.n_freq, True)
            object.__setattr__(b, "_pm_sum_cache", {})
            object.__setattr__(b, "_pm_full", full)
            t_full = _best_us(lambda: b.product_matrix_sum(spec, (False, True), (None, u)), n=500)
            object.__setattr__(b, "_pm_full", None)
            object.__setattr__(b, "_pm_sum_cache", {})
            t_str = _best_us(lambda: b.product_matrix_sum(spec, (False, True), (None, u)), n=500)
            pm.append(dict(nh=nh, nc=b.n_coef, full=t_full, strided=t_str,
                           chosen="full" if b.n_coef <= F.PM_TABLE_MAX_COEF else "strided"))
    return dft, pm


def print_crossover(dft, pm):
    print("| Nh | K | inverse FFT synthesis µs | dense DFT µs | dense/FFT | chosen |")
    print("|---|---|---|---|---|---|")
    for r in dft:
        print(f"| {r['nh']} | {r['K']} | {r['fft']:.1f} | {r['dense']:.1f} | {r['dense'] / r['fft']:.2f} | {r['chosen']} |")
    print("\n| Nh | n_coef | full tables µs | strided µs | full/strided | chosen |")
    print("|---|---|---|---|---|---|")
    for r in pm:
        print(f"| {r['nh']} | {r['nc']} | {r['full']:.1f} | {r['strided']:.1f} | {r['full'] / r['strided']:.2f} | {r['chosen']} |")


# --------------------------------------------------------------------------------------------
# High harmonic counts: the error-vs-time front against the exact oracle, and the peer
# --------------------------------------------------------------------------------------------

def _window_run(system, c, basis, multilevel):
    om = c.omega + 0.01 * (np.arange(11) - 5)
    t0 = time.perf_counter()
    fr = hbcore.frequency_response(system, om, basis, multilevel=multilevel)
    dt = (time.perf_counter() - t0) / om.size
    coarse = int(fr.coarse_iterations.sum()) if fr.coarse_iterations is not None else 0
    return dict(t=dt, rms=fr.rms[om.size // 2], fine=(int(fr.iterations.sum()) - coarse) / om.size,
                coarse=coarse / om.size, ok=bool(fr.success))


def _cold_run(system, c, basis, linear_solver):
    t0 = time.perf_counter()
    sol = hbcore.solve(system, c.omega, basis, newton=hbcore.Newton(linear_solver=linear_solver))
    return dict(t=time.perf_counter() - t0, rms=sol.rms, fine=sol.n_iter, coarse=0, ok=bool(sol.success))


def _warm_run(system, c, basis, backtracks):
    """A 4-point window ending past the case (ΔΩ = 0.01, cold first point), Newton's line-search depth given."""
    om = c.omega + 0.01 * (np.arange(4) - 2)
    t0 = time.perf_counter()
    fr = hbcore.frequency_response(system, om, basis, newton=hbcore.Newton(max_backtracks=backtracks))
    dt = (time.perf_counter() - t0) / om.size
    coarse = int(fr.coarse_iterations.sum()) if fr.coarse_iterations is not None else 0
    return dict(t=dt, rms=fr.rms[2], fine=(int(fr.iterations.sum()) - coarse) / om.size,
                coarse=coarse / om.size, ok=bool(fr.success), steps=[int(i) for i in fr.iterations])


def high_nh(window_nhs=(100, 200, 500), cold_nhs=(1000,), repeats=1, log=None, warm_nhs=()):
    """Exact friction at high Nh on the 8 cases: the front, with and without the multilevel predictor.

    Windows compare ``multilevel=True`` (Nh/4) with ``False``; ``'auto'`` is the first from
    ``MULTILEVEL_HARMONICS``.  Cold solves compare Newton's ``linear_solver='auto'`` with ``'lu'``.
    ``warm_nhs``: 4-point warm windows (the cold first point and three warm ones, ΔΩ = 0.01, the
    case at the third) on the four stick-slip cases (Ω = 0.4), Newton's ``max_backtracks='auto'``
    (30 halvings from 800 unknowns) against the former 8.

    Windows: the 11-point sweeps of bench_pareto (ΔΩ = 0.01, centred on the case), time per point
    = sweep / 11 (cold first point included); cold: one ``hbcore.solve`` without ``x0`` (its
    coarse start included).  The two variants alternate per case in this process; "fine"/"coarse" = Newton steps per point on each level (a cold start's
    coarse-start steps are counted as fine, as ``iterations`` does).
    """
    import _common as C

    cases = C.cases()
    ref = {c.name: C.reference(c).theta_rms for c in cases}
    rows = []
    kinds = [(nh, "window") for nh in window_nhs] + [(nh, "cold") for nh in cold_nhs] + [(nh, "warm") for nh in warm_nhs]
    with single_threaded_blas():
        for nh, kind in kinds:
            basis = hbcore.FourierBasis(nh)
            window = kind == "window"
            # windows: multilevel 'auto' vs off; cold solves: Newton's linear solver 'auto' vs 'lu';
            # warm windows: Newton's line-search depth 'auto' vs the former 8 halvings
            modes = {"window": (True, False), "cold": ("auto", "lu"), "warm": ("auto", 8)}[kind]
            run = {"window": _window_run, "cold": _cold_run, "warm": _warm_run}[kind]
            per = {m: [] for m in modes}
            for c in cases:
                if kind == "warm" and c.omega > 1.0:
                    continue
                system = C.build_system(c, "exact")
                for mode in modes:
                    runs = [run(system, c, basis, mode) for _ in range(repeats)]
                    best = min(runs, key=lambda r: r["t"])
                    best["err"] = abs(best["rms"] - ref[c.name]) / ref[c.name]
                    per[mode].append(best)
                    if log is not None:
                        what = {"window": "multilevel", "cold": "linear_solver", "warm": "max_backtracks"}[kind]
                        log(f"  Nh={nh} {c.name} {what}={mode}: {1e3 * best['t']:.1f} ms/pt, fine {best['fine']:.1f}"
                            f" coarse {best['coarse']:.1f} steps/pt, err {best['err']:.2e}"
                            + (f", steps per point {best['steps']}" if "steps" in best else ""))
            base = {"window": False, "cold": "lu", "warm": 8}[kind]
            for mode in modes:
                r = per[mode]
                ts = [x["t"] for x in r]
                label = {"window": "11-pt window", "cold": "cold solve", "warm": "4-pt warm window"}[kind]
                rows.append(dict(nh=nh, mode=label, multilevel=mode,
                                 ms=1e3 * statistics.median(ts), ms_mean=1e3 * statistics.mean(ts), ms_max=1e3 * max(ts),
                                 max_err=max(x["err"] for x in r), median_err=statistics.median(x["err"] for x in r),
                                 fine=statistics.mean(x["fine"] for x in r), coarse=statistics.mean(x["coarse"] for x in r),
                                 ok=all(x["ok"] for x in r),
                                 ratio=(statistics.mean(x["t"] for x in per[base])
                                        / statistics.mean(ts) if mode in (True, "auto") else None),
                                 default=(mode == "auto" or (window and (mode is True) == (nh >= hbcore.analysis.MULTILEVEL_HARMONICS)))))
    return rows


# --- the low-rank Newton step on the Nh = 200 windows (issue 11; lowrank) ----------------------
class _StepCounter:
    """Counts full Jacobian assemblies and Woodbury solves (wraps two methods while active)."""

    def __enter__(self):
        from hbcore import _krylov, residual

        self.full = self.woodbury = self.rank = 0
        self._saved = (residual.HBProblem.jacobian, _krylov.RecycledLU.solve_updated)
        jac, upd = self._saved

        def jacobian(problem, a, omega, **kw):
            self.full += problem.n_unknowns >= self.min_n
            return jac(problem, a, omega, **kw)

        def solve_updated(ws, U, V, r, ref=None):
            out = upd(ws, U, V, r, ref=ref)
            if out is not None:
                self.woodbury += 1
                self.rank += U.shape[1]
            return out

        residual.HBProblem.jacobian = jacobian
        _krylov.RecycledLU.solve_updated = solve_updated
        return self

    def __exit__(self, *exc):
        from hbcore import _krylov, residual

        residual.HBProblem.jacobian, _krylov.RecycledLU.solve_updated = self._saved
        return False


def lowrank_windows(nh=200, repeats=3, log=None):
    """The 8 11-point windows at ``nh``: Newton's ``linear_solver='auto'`` (the low-rank step) vs ``'lu'``.

    Both with the default multilevel predictor, alternating per case and repeat in this process;
    ms/point = median over ``repeats`` of sweep time / 11 (cold first point included).  Counted
    on the fine level (``n >= LOWRANK_MIN_UNKNOWNS``) in the last 'auto' repeat: full Jacobian
    assemblies (each with an LU) and Woodbury solves per point, mean Woodbury rank; the largest
    difference of the converged coefficients between the two solvers.
    """
    import _common as C

    basis = hbcore.FourierBasis(nh)
    rows = []
    with single_threaded_blas():
        for c in C.cases():
            system = C.build_system(c, "exact")
            om = c.omega + 0.01 * (np.arange(11) - 5)
            t = {"auto": [], "lu": []}
            cpu = {"auto": [], "lu": []}
            out = {}
            for _ in range(repeats):
                for mode in ("auto", "lu"):
                    counter = _StepCounter()
                    counter.min_n = LOWRANK_MIN_UNKNOWNS
                    with counter:
                        t0, c0 = time.perf_counter(), time.process_time()
                        fr = hbcore.frequency_response(system, om, basis, newton=hbcore.Newton(linear_solver=mode))
                        t[mode].append((time.perf_counter() - t0) / om.size)
                        cpu[mode].append((time.process_time() - c0) / om.size)
                    out[mode] = (fr, counter)
            (fa, ca), (fl, _) = out["auto"], out["lu"]
            coarse = int(fa.coarse_iterations.sum()) if fa.coarse_iterations is not None else 0
            row = dict(case=c.name, auto=1e3 * statistics.median(t["auto"]), lu=1e3 * statistics.median(t["lu"]),
                       auto_cpu=1e3 * statistics.median(cpu["auto"]), lu_cpu=1e3 * statistics.median(cpu["lu"]),
                       fine=(int(fa.iterations.sum()) - coarse) / om.size, coarse=coarse / om.size,
                       full=ca.full / om.size, woodbury=ca.woodbury / om.size,
                       rank=ca.rank / max(ca.woodbury, 1),
                       same_steps=bool(np.array_equal(fa.iterations, fl.iterations)),
                       dev=float(np.abs(fa.coefficients - fl.coefficients).max()),
                       ok=bool(fa.success and fl.success))
            rows.append(row)
            if log is not None:
                log(f"  Nh={nh} {c.name}: auto {row['auto']:.1f} ms/pt, lu {row['lu']:.1f} ms/pt, "
                    f"full {row['full']:.2f} + Woodbury {row['woodbury']:.2f} steps/pt (rank {row['rank']:.1f})")
    return rows


def print_lowrank_table(rows, nh=200):
    print(f"| Nh = {nh} window | auto (low-rank) ms/pt wall (CPU) | lu ms/pt wall (CPU) | lu ÷ auto wall (CPU) | "
          "fine steps/pt | coarse steps/pt | full J + LU /pt | Woodbury /pt (mean rank) | same steps | max |Δa| | converged |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['auto']:.1f} ({r['auto_cpu']:.1f}) | {r['lu']:.1f} ({r['lu_cpu']:.1f}) | "
              f"{r['lu'] / r['auto']:.2f}× ({r['lu_cpu'] / r['auto_cpu']:.2f}×) | {r['fine']:.2f} | "
              f"{r['coarse']:.2f} | {r['full']:.2f} | {r['woodbury']:.2f} ({r['rank']:.1f}) | "
              f"{'yes' if r['same_steps'] else 'no'} | {r['dev']:.1e} | {'yes' if r['ok'] else 'no'} |")

    def summary(key):
        v = [r[key] for r in rows]
        return f"{statistics.median(v):.1f} / {statistics.mean(v):.1f} ({max(v):.1f})", statistics.mean(v)

    (aw, am), (ac, acm) = summary("auto"), summary("auto_cpu")
    (bw, bm), (bc, bcm) = summary("lu"), summary("lu_cpu")
    print(f"| **all 8** | **{aw}**, CPU {ac} | {bw}, CPU {bc} | {bm / am:.2f}× ({bcm / acm:.2f}×) (means) | | | | | | | |")
    print("(all 8: median / mean (worst window) of the ms/pt column; CPU = time.process_time, which leaves out the "
          "time other processes hold the core)")
# --- end of the low-rank windows ----------------------------------------------------------------


def print_high_table(rows):
    print("| exact friction | per point | variant | ms/point median / mean (max) | fine steps/pt | coarse steps/pt | "
          "baseline ÷ default (mean time) | max rel. err | median rel. err | all converged |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ratio = f"{r['ratio']:.2f}×" if r["ratio"] is not None else ""
        if r["mode"] == "cold solve":
            ml = {"auto": "linear_solver auto", "lu": "linear_solver lu"}[r["multilevel"]]
        elif r["mode"] == "4-pt warm window":
            ml = f"max_backtracks {r['multilevel']}"
        else:
            ml = "multilevel on" if r["multilevel"] else "multilevel off"
        if r["default"]:
            ml = f"**{ml} (default)**"
        print(f"| Nh = {r['nh']} | {r['mode']} | {ml} | {r['ms']:.1f} / {r['ms_mean']:.1f} ({r['ms_max']:.1f}) | "
              f"{r['fine']:.2f} | {r['coarse']:.2f} | {ratio} | {r['max_err']:.2e} | {r['median_err']:.2e} | "
              f"{'yes' if r['ok'] else 'no'} |")


# --- activeset (issue 11): Newton steps at stick-slip points, the multilevel rule ------------------
STICK_SLIP_CENTRES = (0.3, 0.35, 0.4, 0.45, 0.5, 0.6, 0.7)


def stick_slip_rule(nh=200, centres=STICK_SLIP_CENTRES, repeats=3, log=None):
    """Fine / coarse Newton steps and time of stick-slip windows: multilevel rule 2 against the former 3.

    The 4 loads of the paper's cases × ``centres`` (11-point windows, ΔΩ = 0.01, cold first point
    included; exact friction, ``multilevel='auto'``), with ``hbcore.sweep.MULTILEVEL_MIN_STEPS`` = 2
    (the default) and 3 (the former rule) alternating in this process; steps are deterministic,
    times the median of ``repeats`` runs.  Returns one dict per rule.
    """
    import _common as C
    from hbcore import sweep as S

    rules = (S.MULTILEVEL_MIN_STEPS, 3)
    out = {r: dict(rule=r, fine=0, coarse=0, t=0.0, windows=0, ok=True, max_ms=0.0, diff=0.0) for r in rules}
    basis = hbcore.FourierBasis(nh)
    default = S.MULTILEVEL_MIN_STEPS
    try:
        with single_threaded_blas():
            for lab, load, alpha in C.LOADS:
                for w in centres:
                    system = C.build_system(C.Case(lab, load, alpha, w), "exact")
                    om = w + 0.01 * (np.arange(11) - 5)
                    states = {}
                    for r in rules:
                        S.MULTILEVEL_MIN_STEPS = r
                        ts = []
                        for _ in range(repeats):
                            t0 = time.perf_counter()
                            fr = hbcore.frequency_response(system, om, basis)
                            ts.append(time.perf_counter() - t0)
                        ci = fr.coarse_iterations if fr.coarse_iterations is not None else 0 * fr.iterations
                        o = out[r]
                        o["fine"] += int((fr.iterations - ci).sum())
                        o["coarse"] += int(ci.sum())
                        o["t"] += statistics.median(ts)
                        o["max_ms"] = max(o["max_ms"], 1e3 * statistics.median(ts) / om.size)
                        o["windows"] += 1
                        o["ok"] &= bool(fr.success)
                        states[r] = fr.coefficients
                        if log is not None:
                            log(f"  Nh={nh} {lab} Ω={w:g} rule {r}: fine {list(map(int, fr.iterations - ci))}, "
                                f"{1e3 * statistics.median(ts) / om.size:.1f} ms/pt")
                    d = float(np.nanmax(np.abs(states[rules[0]] - states[rules[1]])))
                    out[rules[0]]["diff"] = max(out[rules[0]]["diff"], d)
    finally:
        S.MULTILEVEL_MIN_STEPS = default
    return [out[r] for r in rules]


def print_stick_slip_table(rows, nh):
    base = rows[-1]
    print(f"| Nh = {nh}, {rows[0]['windows']} windows | fine steps | coarse steps | ms/pt (sum of medians / points) | "
          "worst window ms/pt | old ÷ new time | max state diff | all converged |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        pts = 11 * r["windows"]
        label = f"MULTILEVEL_MIN_STEPS = {r['rule']}" + (" (default)" if r is rows[0] else " (former)")
        ratio = f"{base['t'] / r['t']:.2f}×" if r is rows[0] else ""
        diff = f"{r['diff']:.1e}" if r is rows[0] else ""
        print(f"| {label} | {r['fine']} | {r['coarse']} | {1e3 * r['t'] / pts:.1f} | {r['max_ms']:.1f} | {ratio} | {diff} | "
              f"{'yes' if r['ok'] else 'no'} |")
# --- end of the activeset part ------------------------------------------------------------------


def build_cost(nhs=(200, 500, 1000), repeats=5):
    """HBProblem construction (exact friction, N = 0.1) against the former dense Kronecker set-up.

    The baseline, run in this process: the three ``numpy.kron`` factors of the linear Jacobian
    and the scan of their non-zeros that ``HBProblem`` did before (build-time code replaced by
    ``residual._kron_nonzeros``).  Medians of ``repeats``; "first" = the first call of each in
    a fresh state (fresh pages: what a cold solve pays).
    """
    import _common as C
    from hbcore.residual import HBProblem

    system = C.build_system(C.cases()[0], "exact")
    rows = []
    for nh in nhs:
        basis = hbcore.FourierBasis(nh)

        def old():
            D = basis.derivative_matrix()
            D2 = np.zeros(basis.n_coef)
            D2[1::2] = D2[2::2] = -basis.orders**2
            s = system.dense() if system.is_sparse else system
            JK, JC, JM = (np.kron(s.stiffness, np.eye(basis.n_coef)), np.kron(s.damping, D),
                          np.kron(s.mass, np.diag(D2)))
            nz = np.flatnonzero((JK != 0) | (JC != 0) | (JM != 0))
            return nz, tuple(m.ravel()[nz] for m in (JK, JC, JM))

        t_new, t_old = [], []
        for _ in range(repeats):  # alternate: both see the same load
            t0 = time.perf_counter()
            HBProblem(system, basis)
            t_new.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            old()
            t_old.append(time.perf_counter() - t0)
        rows.append(dict(nh=nh, new=1e3 * statistics.median(t_new), old=1e3 * statistics.median(t_old),
                         new_first=1e3 * t_new[0], old_first=1e3 * t_old[0]))
    return rows


def print_build_table(rows):
    print("| Nh | HBProblem build ms (first) | former dense-kron set-up alone ms (first) | ratio (median) |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['nh']} | {r['new']:.1f} ({r['new_first']:.1f}) | {r['old']:.1f} ({r['old_first']:.1f}) | "
              f"{r['old'] / r['new']:.1f}× |")


def _hb_window(case, nh, eps):
    """hbcore on the peer's window: what ``bench_pareto.hb_setting('regularized', nh, eps=eps)`` runs, returning the sweep."""
    import _common as C
    import bench_pareto as BP

    system = C.build_system(case, friction="regularized", eps=eps)
    return hbcore.frequency_response(system, BP._window(case), hbcore.FourierBasis(nh))


def peer_ratio(settings=((10, 1e-2), (20, 1e-2), (50, 1e-2), (20, 1e-3), (50, 1e-3)), repeats=1, per_case=None):
    """hbcore vs ``harmonicbalance`` on the peer's converged windows (same law, Nh, window); None if absent.

    With ``repeats`` > 1 each side's time is its best of ``repeats`` runs (load spikes filtered).
    ``per_case``: a list that receives one dict per (setting, case) the peer converged on, with
    both times and hbcore's Newton steps on the cold first point and on the 10 warm points
    (which case is the weak one, and why).
    """
    try:
        import harmonicbalance  # noqa: F401
    except ImportError:
        return None
    import _common as C
    import bench_pareto as BP

    rows = []
    with single_threaded_blas():
        for nh, eps in settings:
            peer = BP.peer_setting(nh, eps)
            ratios, cpu_ratios = [], []
            for c in C.cases():
                t_peer = t_ours = c_peer = c_ours = float("inf")
                for _ in range(repeats):  # alternate: both sides see the same machine load
                    t0, c0 = time.perf_counter(), time.process_time()
                    _, ok, _ = peer(c)
                    t_peer, c_peer = min(t_peer, time.perf_counter() - t0), min(c_peer, time.process_time() - c0)
                    if not ok:
                        break
                    t0, c0 = time.perf_counter(), time.process_time()
                    fr = _hb_window(c, nh, eps)
                    t_ours, c_ours = min(t_ours, time.perf_counter() - t0), min(c_ours, time.process_time() - c0)
                if not ok:
                    continue
                ratios.append(t_peer / t_ours)
                cpu_ratios.append(c_peer / c_ours)
                if per_case is not None:
                    per_case.append(dict(nh=nh, eps=eps, case=c.name, peer_ms=1e3 * t_peer, ours_ms=1e3 * t_ours,
                                         ratio=t_peer / t_ours, cpu_ratio=c_peer / c_ours, cold=int(fr.iterations[0]),
                                         warm=int(fr.iterations[1:].sum()), warm_max=int(fr.iterations[1:].max()),
                                         ok=bool(fr.success)))
            rows.append(dict(nh=nh, eps=eps, n=len(ratios), median=statistics.median(ratios) if ratios else np.nan,
                             min=min(ratios) if ratios else np.nan,
                             cpu_median=statistics.median(cpu_ratios) if cpu_ratios else np.nan,
                             cpu_min=min(cpu_ratios) if cpu_ratios else np.nan))
    return rows


def print_peer_cases(cases, worst=8):
    """The ``worst`` (setting, case) pairs by ratio, with hbcore's Newton steps."""
    print("| tanh ε | Nh | case | peer ms | hbcore ms | hbcore faster (wall) | (CPU time) | Newton steps: cold point / 10 warm (max) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in sorted(cases, key=lambda r: r["ratio"])[:worst]:
        print(f"| {r['eps']:g} | {r['nh']} | {r['case']} | {r['peer_ms']:.1f} | {r['ours_ms']:.1f} | {r['ratio']:.1f}× | "
              f"{r['cpu_ratio']:.1f}× | {r['cold']} / {r['warm']} ({r['warm_max']}) |")


def plot_high(rows, path):
    """Error-vs-time front of the default settings (max and median over the 8 cases), written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    windows = {r["nh"] for r in rows if r["mode"] == "11-pt window"}
    best = [r for r in rows if r["default"] and (r["mode"] == "11-pt window"
                                                  or (r["mode"] == "cold solve" and r["nh"] not in windows))]
    warm = [r for r in rows if r["default"] and r["mode"] == "4-pt warm window"]
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    t = [r["ms_mean"] for r in best]
    ax.loglog(t, [r["max_err"] for r in best], "o-", label="max over the 8 cases (Nh = 1000: cold solves)")
    ax.loglog(t, [r["median_err"] for r in best], "s--", label="median")
    for r in warm:
        ax.loglog([r["ms_mean"]], [r["max_err"]], "x", ms=9, color="C3",
                  label=f"Nh = {r['nh']} warm 4-pt windows, 4 stick-slip cases (max)")
        ax.annotate(f"Nh={r['nh']} warm", (r["ms_mean"], r["max_err"]), textcoords="offset points",
                    xytext=(-70, -4), fontsize=8)
    for r, x in zip(best, t):
        ax.annotate(f"Nh={r['nh']}", (x, r["max_err"]), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel("ms per point (mean over the cases)")
    ax.set_ylabel(r"relative error of $\theta_\mathrm{rms}$")
    ax.set_title("exact friction, high Nh, against the event-driven oracle", fontsize=9)
    ax.legend(fontsize=8)
    tmp = f"{path}.tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def fold_trigger(repeats=5, n_omega=91):
    """Cost of ``folds='follow'`` (the default) against ``folds='ignore'`` on fold-free sweeps.

    The 91-point sweeps of ``--step`` (Ω ∈ [0.2, 2]); both variants alternate ``repeats`` times in
    this process (medians).  A curve without folds should cost what the plain sweep costs: the
    suspected jumps are checked by bisection and no continuation is started (``crossings``).
    """
    omegas = np.linspace(0.2, 2.0, n_omega)
    rows = []
    with single_threaded_blas():
        for nh in (10, 50):
            for label, system in _step_systems():
                t = {"follow": [], "ignore": []}
                out = {}
                for _ in range(repeats):
                    for folds in t:
                        t0 = time.perf_counter()
                        fr = hbcore.frequency_response(system, omegas, hbcore.FourierBasis(nh), folds=folds)
                        t[folds].append(1e3 * (time.perf_counter() - t0) / n_omega)
                        out[folds] = fr
                f, g = out["follow"], out["ignore"]
                rows.append(dict(law=label, nh=nh, follow=statistics.median(t["follow"]),
                                 ignore=statistics.median(t["ignore"]),
                                 ratio=statistics.median(t["follow"]) / statistics.median(t["ignore"]),
                                 it_follow=int(f.iterations.sum()), it_ignore=int(g.iterations.sum()),
                                 crossings=int(f.crossings.sum()), ok=f.success and g.success,
                                 same=bool(np.allclose(f.coefficients, g.coefficients, rtol=0, atol=1e-8))))
    return rows


def print_fold_table(rows):
    print("| law | Nh | follow ms/pt | ignore ms/pt | follow/ignore | Newton steps follow / ignore | crossings | same states |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['law']} | {r['nh']} | {r['follow']:.2f} | {r['ignore']:.2f} | **{r['ratio']:.2f}×** | "
              f"{r['it_follow']} / {r['it_ignore']} | {r['crossings']} | {'yes' if r['same'] else 'no'} |")


def print_peer_table(rows):
    if rows is None:
        print("peer `harmonicbalance` not installed (pip install harmonicbalance): skipped")
        return
    print("| tanh ε | Nh | windows the peer converged | hbcore faster, median | min | CPU-time ratio, median | min |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['eps']:g} | {r['nh']} | {r['n']}/8 | {r['median']:.1f}× | {r['min']:.1f}× | "
              f"{r['cpu_median']:.1f}× | {r['cpu_min']:.1f}× |")


class _HBAdapter:
    def __init__(self, hb):
        self.hb = hb
        self.residual_scale = hb.residual_scale

    def residual(self, a, om):
        return self.hb.residual(a, om)

    def jacobian(self, a, om):
        return self.hb.jacobian(a, om)


# --- overhead (issue 11): Newton's driver loop against a baseline copy of hbcore/newton.py -------
def _baseline_newton(path):
    """``newton`` of the ``newton.py`` at ``path`` (e.g. main's), imported inside the hbcore package."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("hbcore._newton_baseline", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.newton


def driver_ab(baseline_path, nhs=(10, 50), k=20, repeats=7):
    """CPU µs of one Newton step, this tree's ``hbcore.newton`` against the baseline's, alternating.

    The step of :func:`newton_step` (line search off, exactly ``k`` and ``3k`` iterations, the
    difference over ``2k``), CPU time (``time.process_time``), ``repeats`` pairs in alternating
    order (a control run with this tree's own newton.py as the baseline shows the noise); the
    median and the best of each, their ratio, and whether both reach the same iterates bit for bit
    (a line-searched default-options solve from a perturbed start, and the exactly-``3k`` one).
    """
    base = _baseline_newton(baseline_path)
    rows = []
    with single_threaded_blas():
        for nh in nhs:
            for label, system in _step_systems():
                basis = hbcore.FourierBasis(nh)
                p = hbcore.HBProblem(system, basis)
                omega = 0.8
                x0 = hbcore.solve(system, omega, basis).coefficients.ravel() + 1e-3
                scale = p.residual_scale

                def fun(a):
                    return p.residual(a, omega) / scale

                def jac(a):
                    return p.jacobian(a, omega) / scale

                def timed(solver, m):
                    opt = hbcore.Newton(ftol=1e-300, xtol=0.0, max_iter=m, line_search=False)
                    t0 = time.process_time()
                    res = solver(fun, x0, jac=jac, options=opt)
                    return time.process_time() - t0, res

                t = {"new": [], "base": []}
                pair = (("new", hbcore.newton), ("base", base))
                for i in range(repeats):
                    for key, solver in pair if i % 2 == 0 else pair[::-1]:  # ABBA: no order bias
                        short, _ = timed(solver, k)
                        long, _ = timed(solver, 3 * k)
                        t[key].append((long - short) / (2 * k))
                same = True
                for start in (x0, 1.5 * x0 + 0.05):
                    a, b = hbcore.newton(fun, start, jac=jac), base(fun, start, jac=jac)
                    same &= bool(a.n_iter == b.n_iter and a.n_fev == b.n_fev and np.array_equal(a.x, b.x)
                                 and np.array_equal(a.residual_norms, b.residual_norms))
                a, b = timed(hbcore.newton, 3 * k)[1], timed(base, 3 * k)[1]
                same &= bool(np.array_equal(a.x, b.x) and np.array_equal(a.residual_norms, b.residual_norms))
                med = {key: 1e6 * statistics.median(v) for key, v in t.items()}
                best = {key: 1e6 * min(v) for key, v in t.items()}
                rows.append(dict(law=label, nh=nh, new=med["new"], base=med["base"], new_best=best["new"],
                                 base_best=best["base"], same=same))
    return rows


def print_driver_table(rows):
    print("| law | Nh | baseline step µs CPU, median (best) | this tree | baseline ÷ this, median (best) | same iterates |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['law']} | {r['nh']} | {r['base']:.1f} ({r['base_best']:.1f}) | {r['new']:.1f} ({r['new_best']:.1f}) | "
              f"{r['base'] / r['new']:.3f}× ({r['base_best'] / r['new_best']:.3f}×) | {'yes' if r['same'] else 'NO'} |")
# --- end of the driver-loop comparison ----------------------------------------------------------


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--step", action="store_true", help="only the step-vs-floor table")
    ap.add_argument("--high", action="store_true", help="only the high-Nh front and the peer")
    ap.add_argument("--plot", default=None, help="with --high: write the error-vs-time front PNG here")
    ap.add_argument("--folds", action="store_true", help="only the cost of folds='follow' on fold-free sweeps")
    ap.add_argument("--dft", action="store_true", help="only the measured size switches of hbcore.fourier")
    ap.add_argument("--peer", action="store_true", help="only the harmonicbalance peer ratio")
    ap.add_argument("--lowrank", action="store_true",
                    help="only the Nh = 200 windows: Newton's low-rank step ('auto') against 'lu'")
    ap.add_argument("--stick-slip", type=int, default=None, metavar="NH",
                    help="only the multilevel rule on 28 stick-slip windows at NH harmonics (e.g. 200)")
    ap.add_argument("--drivers", action="store_true",
                    help="only the drivers' cases (benchmarks/_drivers.py): steady_states vs continuation, Hill vs "
                         "Newton per point, a sweep's step vs the floor, a continuation point vs its steps")
    ap.add_argument("--hill", action="store_true",
                    help="only Hill's multipliers against the point's Newton solve (benchmarks/_drivers.py): Duffing "
                         "at Nh 5, 15, 50 and a 2-DOF chain")
    ap.add_argument("--overheads", default=None, metavar="REV",
                    help="only the two around-the-step ratios of --drivers (warm sweep per step / floor, continuation "
                         "point / its steps), revision REV (git archive) against this tree, alternating child "
                         "processes (--rounds, default 3)")
    ap.add_argument("--rounds", type=int, default=3, help="child processes a side for --overheads")
    ap.add_argument("--driver", default=None, metavar="NEWTON_PY",
                    help="only Newton's driver loop: this tree's step against the newton.py at NEWTON_PY "
                         "(e.g. a checkout of main), CPU time, alternating")
    args = ap.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 5)

    def machine():
        load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
        return (f"hbcore {hbcore.__version__}, numpy {np.__version__}, python {platform.python_version()}, "
                f"{os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")

    print(machine())
    if args.overheads:
        import _drivers

        _drivers.print_overheads_ab(args.overheads, rounds=args.rounds, repeats=args.repeats or 3)
        return None
    if args.drivers:
        import _drivers

        _drivers.report(floor_step, newton_step, repeats=repeats)
        print(machine())
        return None
    if args.hill:
        import _drivers

        print()
        _drivers.hill_table(repeats=repeats)
        print(machine())
        return None
    if args.driver:
        reps = args.repeats or 7
        print(f"\nNewton's driver loop: this tree against {args.driver} ({reps} alternating repeats):\n")
        print_driver_table(driver_ab(args.driver, repeats=reps))
        print(machine())
        return None
    if args.stick_slip:
        print(f"\nStick-slip windows, multilevel rule 2 vs 3 ({repeats} alternating repeats, medians):\n")
        print_stick_slip_table(stick_slip_rule(args.stick_slip, repeats=repeats), args.stick_slip)
        print(machine())
        return None
    if args.folds:
        print(f"\nfolds='follow' (default) vs folds='ignore' on fold-free 91-point sweeps ({repeats} alternating repeats, medians):\n")
        print_fold_table(fold_trigger(repeats=repeats))
        print(machine())
        return None
    if args.peer:
        print(f"\nPeer harmonicbalance (same regularised law, Nh and window; {repeats} repeats, best):\n")
        cases = []
        rows = peer_ratio(repeats=repeats, per_case=cases)
        print_peer_table(rows)
        if rows is not None:
            print("\nThe weakest windows (hbcore's time includes the system build and the cold first point):\n")
            print_peer_cases(cases)
        print(machine())
        return None
    if args.lowrank:
        reps = args.repeats or 3
        print(f"\nExact friction, Nh = 200 windows: linear_solver 'auto' (low-rank) vs 'lu' ({reps} alternating repeats, medians):\n")
        print_lowrank_table(lowrank_windows(repeats=reps, log=print))
        print(machine())
        return None
    if args.dft:
        print("\nSize switches of hbcore.fourier (best of 7, µs per call):\n")
        print_crossover(*transform_crossover())
        print(machine())
        return None
    if args.step or not args.high:
        print(f"\nOne Newton step vs the bare-numpy floor ({repeats} alternating repeats, medians):\n")
        print_step_table(step_vs_floor(repeats=repeats))
    if args.high:
        print("\nExact friction at high Nh against the exact oracle:\n")
        print("HBProblem build against the former dense Kronecker set-up (same process, medians of 5):\n")
        print_build_table(build_cost())
        print()
        rows = high_nh(window_nhs=(100, 200) if args.quick else (100, 200, 500),
                       cold_nhs=(500,) if args.quick else (1000,), log=print,
                       warm_nhs=() if args.quick else (1000,))
        print()
        print_high_table(rows)
        print(machine())
        if args.plot:
            plot_high(rows, args.plot)
            print(f"front written to {args.plot}")
        print("\nPeer harmonicbalance (same regularised law, Nh and window):\n")
        print_peer_table(peer_ratio())
    if args.step or args.high:
        print(machine())
        return None
    nhs = [10, 50] if args.quick else [10, 50, 100]
    rows = run(nhs, repeats)
    print(f"\n{machine()}\n{repeats} repeats, 91-point warm sweep")
    hdr = (f"{'load':<10} {'law':<9} {'Nh':>4} {'K':>4} | {'fft ms/pt':>9} {'(min..max)':>13} {'it/pt':>5} {'conv':>5} | "
           f"{'Δ⁺ ms/pt':>8} {'ratio':>6} | {'Δ⁺(Ω) ms/pt':>11} {'ratio':>6}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        spread = f"({r['fft_min']:.2f}..{r['fft_max']:.2f})"
        print(f"{r['load']:<10} {r['law']:<9} {r['nh']:>4} {r['K']:>4} | {r['fft']:>9.3f} {spread:>13} {r['it']:>5.1f} "
              f"{100 * r['conv']:>4.0f}% | {r['explicit']:>8.3f} {r['ratio']:>5.1f}x | {r['explicit_omega']:>11.3f} "
              f"{r['ratio_omega']:>5.1f}x")
    print("Δ⁺: Δ and its pseudo-inverse built once; Δ⁺(Ω): rebuilt for every Ω as Eq. (5) reads.")
    print(machine())
    return rows


if __name__ == "__main__":
    main()
