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
    """The paper's explicit formulation (Eqs. (5)-(8)) for one product-form element u=1, v(θ'), q(τ)."""

    def __init__(self, problem):
        b = problem.basis
        self.basis = b
        self.hb = problem
        psi = b.phases()
        k = np.arange(1, b.n_freq + 1)
        self.Delta = np.empty((b.n_samples, b.n_coef))
        self.Delta[:, 0] = 1.0
        self.Delta[:, 1::2] = np.sin(np.outer(psi, k))
        self.Delta[:, 2::2] = np.cos(np.outer(psi, k))
        self.pinv = np.linalg.solve(self.Delta.T @ self.Delta, self.Delta.T)
        self.D = b.derivative_matrix()
        self.DeltaD = self.Delta @ self.D
        self.element = problem.elements[0]
        s = problem.system
        self.m, self.c, self.k = float(s.mass[0, 0]), float(s.damping[0, 0]), float(s.stiffness[0, 0])
        self.p = problem.forcing[0]
        self.residual_scale = problem.residual_scale
        self._cache = None

    def _eval(self, a, omega):
        key = (a.tobytes(), omega)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        theta = self.Delta @ a
        dtheta = omega * (self.DeltaD @ a)
        out = self.element.evaluate(theta, dtheta, self.hb.grid(omega))
        self._cache = (key, out)
        return out

    def residual(self, a, omega):
        out = self._eval(a, omega)
        D = self.D
        lin = omega**2 * self.m * (D @ (D @ a)) + omega * self.c * (D @ a) + self.k * a
        return lin + self.pinv @ out.force - self.p

    def jacobian(self, a, omega):
        out = self._eval(a, omega)
        D = self.D
        J = omega**2 * self.m * (D @ D) + omega * self.c * D + self.k * np.eye(D.shape[0])
        inner = np.zeros_like(self.Delta)
        if out.d_x is not None:
            inner += out.d_x[:, None] * self.Delta
        if out.d_v is not None:
            inner += out.d_v[:, None] * (omega * self.DeltaD)
        return J + self.pinv @ inner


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


def run(nhs, repeats, n_omega=91):
    omegas = np.linspace(0.2, 2.0, n_omega)
    options = hbcore.Newton(ftol=1e-10, max_iter=60)
    loads = {
        "constant": "0.6",
        "pwm a=0.8": pwm_coefficients(0.6, 0.8, 50),
    }
    rows = []
    for label, q in loads.items():
        fric = hbcore.Nonlinearity.product(v="tanh(v/eps)", q=q, params={"eps": 1e-3})
        system = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[fric])
        for nh in nhs:
            basis = hbcore.FourierBasis(nh)
            if not isinstance(q, str):
                # the PWM load has 50 harmonics: sample them all
                basis = hbcore.FourierBasis(nh, n_samples=max(basis.n_samples, 256))
            hb = hbcore.HBProblem(system, basis)
            ex = ExplicitDeltaProblem(hb)
            times = {"fft": [], "explicit": []}
            stats = {}
            with single_threaded_blas():
                for _ in range(repeats):
                    for name, prob in (("fft", hb), ("explicit", ex)):
                        t0 = time.perf_counter()
                        it, ok = sweep(prob if name == "explicit" else _HBAdapter(hb), omegas, options)
                        times[name].append((time.perf_counter() - t0) / n_omega * 1e3)
                        stats[name] = (np.mean(it), ok.mean())
            med = {k: statistics.median(v) for k, v in times.items()}
            rows.append((label, nh, basis.n_samples, med["fft"], min(times["fft"]), max(times["fft"]),
                         stats["fft"][0], stats["fft"][1], med["explicit"], stats["explicit"][0],
                         med["explicit"] / med["fft"]))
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
    print(f"hbcore {hbcore.__version__}, numpy {np.__version__}, python {platform.python_version()}, "
          f"{repeats} repeats, 91-point warm sweep, tanh friction eps=1e-3")
    hdr = (f"{'load':<10} {'Nh':>4} {'K':>5} | {'fft ms/pt':>9} {'(min..max)':>13} {'it/pt':>6} {'conv':>5} | "
           f"{'explicit ms/pt':>14} {'it/pt':>6} | {'ratio':>6}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r[0]:<10} {r[1]:>4} {r[2]:>5} | {r[3]:>9.3f} {f'({r[4]:.2f}..{r[5]:.2f})':>13} {r[6]:>6.1f} "
              f"{100 * r[7]:>4.0f}% | {r[8]:>14.3f} {r[9]:>6.1f} | {r[10]:>5.1f}x")
    return rows


if __name__ == "__main__":
    main()
