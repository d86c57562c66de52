"""Refines of the reference plugin's clipped-series PWM points with their measures, for callgrind (issue 22).

The exact orbit (``hbcore.refine``, n_harmonics=1 as the scenes call it) of ``n`` HB points of the
claims' load (0.6) at duty ratio ``alpha`` and its rms, rms_ac, mean, energy and stick fraction,
inside one ``functools.reduce`` so that callgrind can count just them (deterministic on a shared
machine; the printed sums say the answers did not change, in valgrind's arithmetic):

    valgrind --tool=callgrind --trace-children=no --collect-atstart=no --toggle-collect=functools_reduce \
        python3.11 benchmarks/refine_series_measures.py series 0.4 4

(``python3.11`` the interpreter itself, not a launcher script: valgrind follows no children.)
"""
import functools
import sys

import numpy as np

import hbcore
from hbcore_coulomb_pwm import scenes as S


def main(kind="series", alpha=0.4, n=4):
    params = {k: p.default for k, p in S.Claims.parameters.items()}
    system = S._system_kwargs(params, load=0.6, alpha=alpha, load_model="pwm_exact" if kind == "exact" else "pwm",
                              friction="exact")
    basis = hbcore.FourierBasis(25, 1)
    fr = hbcore.frequency_response(S.build_system(**system), np.linspace(0.25, 0.75, n), basis,
                                   x0=np.zeros(basis.n_coef))
    sols = [fr.solution(i) for i in range(len(fr))]
    hbcore.refine(sols[0], n_harmonics=1)  # outside the count: lazy imports, first-call caches

    def one(acc, s):
        r = hbcore.refine(s, n_harmonics=1)
        acc.append((r.rms, r.rms_ac, r.mean, r.dissipated_energy(), r.stick_fraction[0]))
        return acc

    print(np.array(functools.reduce(one, sols, [])).sum(axis=0).tolist())


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "series", float(sys.argv[2]) if len(sys.argv) > 2 else 0.4,
         int(sys.argv[3]) if len(sys.argv) > 3 else 4)
