"""Study: accuracy and Newton effort of the exact (DLFT) friction law vs its penalty εp.

The penalty only changes the truncated tail of the solution (at a converged HB point the first
Nh harmonics of λ − B vanish), so it is a numerical metric, not a physical parameter.  For three
cases of the reference plugin (constant loads 0.3 and 0.6, PWM α = 0.8 at 0.6) at six frequencies
this prints, per εp and Nh, the max / median relative θ_rms error against the exact stick-slip
oracle and the mean Newton steps per point.  Unconverged points are flagged (``ok False``).

    python benchmarks/study_dlft_penalty.py
"""

import numpy as np

import hbcore
from hbcore_coulomb_pwm import loads, model, reference

CASES = [("const0.3", 0.3, None), ("const0.6", 0.6, None), ("pwm0.6a0.8", 0.6, 0.8)]
OMEGAS = np.array([0.3, 0.45, 0.6, 0.9, 1.2, 1.6])


def _load(level, alpha):
    return level if alpha is None else loads.FourierLoad.pwm(level, alpha, n_harmonics=50)


def main(penalties=(3, 10, 30, 100, 300), harmonics=(25, 50)):
    refs = {name: np.array([reference.solve_periodic(om, _load(lev, a)).theta_rms for om in OMEGAS])
            for name, lev, a in CASES}
    rows = []
    for pen in penalties:
        for nh in harmonics:
            parts = []
            for name, lev, a in CASES:
                s = model.torsional_oscillator(_load(lev, a), friction="exact", penalty=pen)
                fr = hbcore.frequency_response(s, OMEGAS, hbcore.FourierBasis(nh, n_samples=256))
                err = np.abs(fr.rms / refs[name] - 1)
                parts.append(f"{name}: max {err.max():.1e} med {np.median(err):.1e} "
                             f"it {fr.iterations.mean():.1f} ok {fr.success}")
                rows.append((pen, nh, name, err.max(), np.median(err), fr.iterations.mean(), fr.success))
            print(f"εp={pen:<4} Nh={nh:<3} " + " | ".join(parts))
    return rows


if __name__ == "__main__":
    main()
