"""The merged curve types against the types they replaced (issue 12): same numbers, field by field.

``hbcore.AdaptiveResponse`` and ``hbcore.CycleBranch`` became aliases of ``FrequencyResponse`` and
``ResponseBranch``.  This script extracts an older revision's ``hbcore`` (``git archive``, default
6e5f55f, the last commit with the old types) into a temporary folder, records the same results
there and here in two child processes, and prints per case and field whether they are bit-identical
(or the largest relative difference).  Cases: ``adaptive_response`` on a Duffing oscillator (levels
16/32), a sweep whose levels fail (``Newton(max_iter=3)``), the reference plugin's exact friction
law (levels 16-64) and a 2-DOF chain (levels 12/24); ``continue_limit_cycle`` on van der Pol in a
law parameter and on a subcritical Hopf branch through its fold.  A multi-DOF ``rms`` is compared
as the old type stored it (the largest over the DOFs).  The new adaptive sweep is recorded with its
default ``folds='follow'`` and with ``folds='ignore'`` (the old ladder).

    python benchmarks/compare_merged_curves.py [--old REV]

Last run (2026-12-17, on 2e86c15): every CycleBranch field bit-identical (lam, omega, rms,
rms_ac, amplitudes, period, n_iter, special points, status).  Adaptive: with ``folds='ignore'``
every field bit-identical on all four cases; with the default ``folds='follow'`` levels,
statuses and ``converged`` bit-identical, rms bit-identical on the 1-DOF cases and within 3.5e-12
on the 2-DOF chain, the estimates (differences of nearly equal rms values) within 6e-12 absolute
(up to 30 % of the smallest estimates, at rtol 1e-9/1e-6): the lowest level comes from
frequency_response's Newton path, a different converged iterate.
"""

import inspect
import os
import pickle
import subprocess
import sys

import numpy as np

from _revisions import command_line, old_and_new

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _duffing(hbcore, c=0.02, k3=0.1, force=0.2):
    return hbcore.System(mass=1.0, damping=c, stiffness=1.0, forcing={"cos": {1: force}},
                         nonlinearities=[hbcore.Nonlinearity("k3*x**3", params={"k3": k3})])


def record(path):
    """Run the cases with whatever ``hbcore`` is on the path; pickle plain arrays to ``path``."""
    import hbcore
    from hbcore_coulomb_pwm import model

    chain = hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.array([[2.0, -1.0], [-1.0, 2.0]]),
                          forcing={"cos": {1: [0.3, 0.0]}},
                          nonlinearities=[hbcore.Nonlinearity("0.5*x**3", direction=[1.0, 0.0])])
    cases = {
        "adaptive duffing": (_duffing(hbcore), np.linspace(0.5, 1.05, 12), dict(rtol=1e-9, n_min=4, n_max=32)),
        "adaptive failing levels": (_duffing(hbcore, k3=2.0, force=0.5), np.linspace(0.8, 1.8, 6),
                                    dict(rtol=1e-3, n_min=2, n_max=8, newton=hbcore.Newton(max_iter=3))),
        "adaptive exact friction": (model.torsional_oscillator(0.6, zeta=0.07, friction="exact"),
                                    np.array([0.4, 0.6, 1.0, 1.5]), dict(rtol=1e-2, n_max=64)),
        "adaptive 2-DOF chain": (chain, np.linspace(0.6, 1.8, 7), dict(rtol=1e-6, n_min=3, n_max=24)),
    }
    variants = [("", {})]
    if "folds" in inspect.signature(hbcore.adaptive_response).parameters:
        variants.append((" [folds='ignore']", {"folds": "ignore"}))
    out = {}
    for name, (system, omegas, kw) in cases.items():
        for suffix, extra in variants:
            a = hbcore.adaptive_response(system, omegas, **kw, **extra)
            rms = np.asarray(a.rms)
            out[name + suffix] = dict(rms=rms if rms.ndim == 1 else np.max(np.abs(rms), axis=-1),
                                      n_harmonics=np.asarray(a.n_harmonics), converged=np.asarray(a.converged),
                                      status=[str(s) for s in a.status], estimate=np.asarray(a.estimate))
    basis = hbcore.FourierBasis(7)
    vdp = hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0,
                        nonlinearities=[hbcore.Nonlinearity("c*x**2*v", params={"c": 1.0})])
    branches = {"cycles van der Pol in c": hbcore.continue_limit_cycle(
        vdp, hbcore.limit_cycle(vdp, 1.0, basis, amplitude=2.0), (1.0, 2.0), "c")}

    def family(mu):
        return hbcore.System(mass=1.0, damping=-mu, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity("(-x**2 + x**4)*v")])

    (h,) = hbcore.find_hopf(family(0.0), (-0.5, 0.5), family)
    lam, sol = hbcore.hopf_cycle(family(0.0), h, family, amplitude=0.2, basis=hbcore.FourierBasis(15))
    branches["cycles subcritical Hopf"] = hbcore.continue_limit_cycle(
        family(lam), sol, (-0.5, 0.3), family, lam0=lam, direction=-1, options=hbcore.PseudoArclength(ds=0.05, ds_max=0.1))
    for name, br in branches.items():
        out[name] = dict(lam=br.lam, omega=br.omega, rms=br.rms, rms_ac=br.rms_ac, amplitudes=br.amplitudes,
                         period=br.period, n_iter=np.asarray(br.n_iter), status=str(br.status),
                         special_lam=np.array([p.lam for p in br.special_points]),
                         special_x=np.array([np.asarray(p.x) for p in br.special_points]))
    with open(path, "wb") as fh:
        pickle.dump(out, fh)


def _child(tree, path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([tree, os.path.join(tree, "plugins", "coulomb_pwm")]))
    subprocess.run([sys.executable, os.path.abspath(__file__), "--record", path], env=env, check=True,
                   stderr=subprocess.DEVNULL)


def _same(a, b):
    if isinstance(a, np.ndarray):
        if a.shape != b.shape:
            return f"shape {a.shape} vs {b.shape}"
        if np.array_equal(a, b, equal_nan=True):
            return "bit-identical"
        if a.dtype.kind == "f":
            diff = np.abs(a - b)
            d = np.nanmax(diff / np.maximum(np.abs(a), np.finfo(float).tiny))
            return f"max rel diff {d:.2e} (max abs {np.nanmax(diff):.1e}, values up to {np.nanmax(np.abs(a)):.1e})"
        return "DIFFERENT"
    return "bit-identical" if a == b else f"DIFFERENT ({a!r} vs {b!r})"


def main(old):
    before, after = old_and_new(ROOT, old, _child, ["hbcore", "plugins/coulomb_pwm"])
    print(f"old revision {old} vs this tree")
    for name, fields in after.items():
        ref = before[name.replace(" [folds='ignore']", "")]
        print(f"{name}:")
        for field, value in fields.items():
            print(f"    {field:<12} {_same(ref[field], value)}")


if __name__ == "__main__":
    command_line(__doc__, "6e5f55f", record, main, what="revision with the old types")
