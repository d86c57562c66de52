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

    python benchmarks/bench_core.py            # full table (Nh = 10, 50, 100)
    python benchmarks/bench_core.py --quick    # Nh = 10, 50 and 3 repeats
"""

import argparse
import os
import platform
import statistics
import time

import numpy as np

import hbcore
from hbcore._threads import single_threaded_blas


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


class _HBAdapter:
    def __init__(self, hb):
        self.hb = hb
        self.residual_scale = hb.residual_scale

    def residual(self, a, om):
        return self.hb.residual(a, om)

    def jacobian(self, a, om):
        return self.hb.jacobian(a, om)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeats", type=int, default=None)
    args = ap.parse_args(argv)
    nhs = [10, 50] if args.quick else [10, 50, 100]
    repeats = args.repeats or (3 if args.quick else 5)
    rows = run(nhs, repeats)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"hbcore {hbcore.__version__}, numpy {np.__version__}, python {platform.python_version()}, "
          f"{repeats} repeats, 91-point warm sweep, load average {load:.2f}")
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
    return rows


if __name__ == "__main__":
    main()
