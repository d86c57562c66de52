"""Calibration of the a-posteriori error estimate (hbcore.accuracy) against the exact oracle.

For every case of benchmarks/_common.py plus extra Ω points, and Nh = 12, 25, 50, 100 (exact
DLFT friction), prints the true relative error of θ_rms, the estimate and their ratio
(estimate / true; < 1 means an underestimate).  The table in docs/accuracy.md comes from here.

    python benchmarks/calibrate_accuracy.py
"""

import sys

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])

import hbcore  # noqa: E402

import _common as C  # noqa: E402


def run(nhs=(12, 25, 50, 100), omegas=(0.3, 0.4, 0.6, 0.9, 1.2, 1.5, 1.8)):
    rows = []
    for label, load, alpha in C.LOADS:
        for om in omegas:
            case = C.Case(label, load, alpha, om)
            exact = C.reference(case).theta_rms
            system = C.build_system(case)
            for nh in nhs:
                sol = hbcore.solve(system, om, hbcore.FourierBasis(nh))
                est = sol.error_estimate()
                true = abs(sol.rms - exact) / exact
                rows.append((case.name, nh, true, est.relative, est.relative / max(true, 1e-12)))
    return rows


def main():
    rows = run()
    print(C.machine_line())
    print(C.markdown_table(["case", "Nh", "true rel. err", "estimate", "estimate / true"],
                           [[r[0], r[1], f"{r[2]:.1e}", f"{r[3]:.1e}", f"{r[4]:.2f}"] for r in rows]))
    by = {}
    for r in rows:
        by.setdefault(r[1], []).append(r[4])
    print()
    print(C.markdown_table(["Nh", "cases", "min ratio", "median ratio", "max ratio", "underestimates (< 1)"],
                           [[nh, len(v), f"{min(v):.2f}", f"{np.median(v):.2f}", f"{max(v):.1f}",
                             sum(x < 1 for x in v)] for nh, v in sorted(by.items())]))


if __name__ == "__main__":
    main()
