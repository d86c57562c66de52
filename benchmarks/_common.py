"""Shared pieces of the benchmarks: the paper's cases, the exact oracle, timing statistics.

The case is the torsional oscillator θ'' + 2ζθ' + θ + load·sgn(θ')·N(τ) = sin Ωτ, ζ = 0.07
(hbcore_coulomb_pwm.model), at a low-Ω stick-slip and a high-Ω slip point for the constant
loads 0.1, 0.3, 0.6 and the PWM load α = 0.8 at 0.6 (the paper's Eq. (10) series, 50 harmonics,
clipped at zero; the oracle integrates exactly the same load).  The oracle is the plugin's
event-driven stick-slip integrator (hbcore_coulomb_pwm.reference.solve_periodic, ~1e-9).
"""

import os
import statistics
import time
from dataclasses import dataclass

import numpy as np

ZETA = 0.07
#: (label, load level, duty ratio α); α = 1 is a constant load.
LOADS = (("N=0.1", 0.1, 1.0), ("N=0.3", 0.3, 1.0), ("N=0.6", 0.6, 1.0), ("PWM a=0.8 N=0.6", 0.6, 0.8))
#: low-Ω stick-slip and high-Ω slip points.
OMEGAS = (("low", 0.4), ("high", 1.5))


@dataclass(frozen=True)
class Case:
    label: str
    load: float
    alpha: float
    omega: float

    @property
    def name(self):
        return f"{self.label} Ω={self.omega:g}"


def cases():
    return [Case(lab, L, a, om) for lab, L, a in LOADS for _, om in OMEGAS]


def hb_load(case):
    """The normal load object of the HB model (float for a constant load)."""
    from hbcore_coulomb_pwm import loads

    return case.load if case.alpha >= 1 else loads.FourierLoad.pwm(case.load, case.alpha, 0.0, 50)


def build_system(case, friction="exact", **kw):
    from hbcore_coulomb_pwm import model

    return model.torsional_oscillator(hb_load(case), zeta=ZETA, friction=friction, **kw)


def load_samples(case, n):
    """``N(φ)`` at ``n`` equally spaced phases (for the peer and the explicit formulation)."""
    load = hb_load(case)
    if isinstance(load, float):
        return np.full(n, load)
    return load.value(2 * np.pi * np.arange(n) / n)


def reference(case, **kw):
    """Exact oracle θ_rms at the case point (ReferenceResult)."""
    from hbcore_coulomb_pwm import reference as ref

    return ref.solve_periodic(case.omega, hb_load(case), zeta=ZETA, **kw)


def timed(fn, repeats, clock=time.perf_counter):
    """Run ``fn()`` ``repeats`` times; returns (last result, list of times by ``clock``: wall
    times by default, CPU times with ``time.process_time``)."""
    times = []
    out = None
    for _ in range(repeats):
        t0 = clock()
        out = fn()
        times.append(clock() - t0)
    return out, times


def spread(values):
    """``(median, min, max)`` of a list."""
    return statistics.median(values), min(values), max(values)


def load_average():
    try:
        return os.getloadavg()
    except OSError:  # pragma: no cover - not on every platform
        return (float("nan"),) * 3


def machine_line():
    import platform

    import hbcore

    la = load_average()
    return (f"hbcore {hbcore.__version__}, numpy {np.__version__}, python {platform.python_version()}, "
            f"{os.cpu_count()} cores, load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}")


def fmt_ms(med, lo, hi):
    return f"{med:.3g} ({lo:.3g}..{hi:.3g})"


def markdown_table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        out.append("| " + " | ".join(str(c) for c in r) + " |")
    return "\n".join(out)
