"""The analysis drivers of this tree against an older revision: same points, same Newton iterates.

Runs representative curves (sweeps with and without fold following, the cold start, multilevel,
condensed, continuation in Ω and in a law parameter, the sweep-or-continue driver, steady states
with stability, adaptive sweeps, a response map, limit cycles, a quasi-periodic
sweep) and exact orbits on the event-driven flow (``refine`` of the Coulomb/PWM reference case,
the Jenkins chain, the 2-D contact, a state-dependent switching law beside a smooth one, an exact
nonlinear mode, the saltation linear response, ``simulate``: every orbit's start, monodromy,
events and element energies) in two child processes, one with an older revision's ``hbcore`` (``git archive``, default
1ea0ec0, main before the drivers moved into ``hbcore/analysis/``), one with this tree, and compares
every recorded number: the curve's fields and, point by point, each solution's coefficients and
its Newton residual history (``residual_norms``, one entry per iterate).  Wall-clock fields are
left out.  Prints per case the largest absolute difference and whether every field is
bit-identical; then, over every curve's solution points, the largest coefficient difference of
the converged points and whether their iteration counts are the same (issue 22's rule: within
1e-12 or the same Newton iterates), apart from the last iterates of the points that did not
converge (not answers: any reordering of floating-point work moves them).

    python benchmarks/compare_drivers.py [--old REV]
"""

import dataclasses
import enum
import os
import pickle
import subprocess
import sys
import warnings

import numpy as np

from _revisions import command_line, old_and_new

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SKIP = {"time", "times", "problem", "basis", "raw", "orbit", "system", "elapsed", "family", "events", "row_times",
        "wall_time"}


def _plain(value, depth=0):
    """Numbers, strings and arrays of a result, recursively (dataclasses, tuples, dicts)."""
    if isinstance(value, enum.Enum):
        return str(value.value)
    if isinstance(value, (bool, int, float, complex, str, np.number, np.bool_)) or value is None:
        return value
    if isinstance(value, np.ndarray):
        return value.astype(object) if value.dtype == object else value.copy()
    if depth > 3:
        return None
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name), depth + 1) for f in dataclasses.fields(value)
                if f.name not in SKIP}
    if isinstance(value, (tuple, list)):
        return [_plain(v, depth + 1) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v, depth + 1) for k, v in value.items()}
    return None


def _curve(c):
    out = {"curve": _plain(c)}
    if hasattr(c, "solution"):
        pts = []
        for i in range(len(c.omega) if hasattr(c, "omega") else 0):
            try:
                s = c.solution(i)
            except Exception as exc:  # noqa: BLE001 - a point without a solution is recorded as such
                pts.append(type(exc).__name__)
                continue
            pts.append({"x": np.asarray(s.coefficients), "history": np.asarray(getattr(s, "residual_norms", ())),
                        "n_iter": getattr(s, "n_iter", None), "status": str(getattr(s, "status", ""))})
        out["points"] = pts
    return out


def _exact(r):
    """A refined point: the solution's fields, its orbit's start, monodromy, events, RMS and the
    energy each element takes (the element powers along the orbit)."""
    o = r.orbit
    return {"solution": _plain(r), "state0": np.asarray(o.state0), "monodromy": np.asarray(o.monodromy),
            "events": _plain([dict(e) for e in r.events]), "rms": np.asarray(o.rms),
            "energy": np.asarray(o.dissipated_energy())}


def _exact_cases():
    """Exact orbits on the event-driven flow: refine of the Coulomb/PWM reference case (switching
    laws), of the Jenkins chain and the 2-D contact (stateful laws, one and several inputs), an
    exact nonlinear mode, the saltation linear response and ``simulate``."""
    import hbcore
    from hbcore_contact import models
    from hbcore_contact.contact2d import FrictionContact2D
    from hbcore_contact.jenkins import Jenkins
    from hbcore_coulomb_pwm import loads, reference as R
    from hbcore_coulomb_pwm.model import torsional_oscillator

    out = {}
    b25 = hbcore.FourierBasis(25)
    for label, load in (("pulse", R.pwm_load(0.6, 0.8)), ("N=0.6", 0.6),
                        ("d-vector", loads.FourierLoad([0.6, 0.2, 0.1, 0.3, -0.4]))):
        for w in (0.5, 1.5):
            out[f"refine {label} Ω={w}"] = _exact(hbcore.refine(hbcore.solve(torsional_oscillator(load, zeta=0.07), w, b25)))
    chain = models.two_dof_jenkins()
    for w in (25.0, 27.5):
        out[f"refine jenkins Ω={w}"] = _exact(hbcore.refine(hbcore.solve(chain, w, hbcore.FourierBasis(7, n_samples=1024))))
    contact = hbcore.System(mass=np.diag([1.0, 1.0]), damping=np.diag([0.05, 0.05]), stiffness=np.diag([1.0, 2.0]),
                            forcing={"cos": {1: np.array([1.0, 1.5])}, "const": np.array([0.0, 2.0])},
                            nonlinearities=[FrictionContact2D(np.eye(2), kt=1.0, kn=1.0, mu=0.3, gap=0.0)])
    out["refine contact 2-D"] = _exact(hbcore.refine(hbcore.solve(contact, 1.0, hbcore.FourierBasis(15, n_samples=1024))))
    one = hbcore.System(mass=[[1.0]], damping=[[0.01]], stiffness=[[1.0]], nonlinearities=[Jenkins(1.0, 0.2)])
    mode = hbcore.nonlinear_mode(one, np.geomspace(0.05, 2.0, 10)[4:6], hbcore.FourierBasis(15, n_samples=1024))
    m = hbcore.refine(mode.solution(1))
    out["exact mode jenkins"] = {"mode": _plain(m), "state0": np.asarray(m.orbit.state0),
                                 "monodromy": np.asarray(m.orbit.monodromy)}
    law = hbcore.Nonlinearity("r*sign(v)", params={"r": 0.5}, regularize="tanh", eps=1e-2)
    fr = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 1.0}}, nonlinearities=[law])
    ex = hbcore.refine(hbcore.solve(fr, 0.5, hbcore.FourierBasis(15, n_samples=512)))
    out["refine sign law"] = _exact(ex)
    els = [hbcore.Nonlinearity("r*(1 + x**2)*sign(v)", params={"r": 0.3}, regularize="tanh", eps=1e-2,
                               direction=[1.0, 0.0]), hbcore.Nonlinearity("0.5*x**3", direction=[1.0, -1.0])]
    mixed = hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.array([[2.0, -1.0], [-1.0, 2.0]]),
                          forcing={"cos": {1: [1.0, 0.3]}}, nonlinearities=els)  # a state-dependent branch, a smooth law
    out["refine mixed 2-DOF"] = _exact(hbcore.refine(hbcore.solve(mixed, 0.6, hbcore.FourierBasis(15, n_samples=512))))
    out["linear response saltation"] = {"r": _plain(hbcore.linear_response(ex, np.array([0.31, 1.77])))}
    out["simulate jenkins"] = {"r": _plain(hbcore.simulate(chain, 25.0, method="DOP853"))}
    out["simulate friction"] = {"r": _plain(hbcore.simulate(torsional_oscillator(0.6, zeta=0.07), 0.8))}
    return out


def record(path):
    """Run the cases with whatever ``hbcore`` is on the path; pickle plain values to ``path``."""
    import hbcore
    from hbcore_coulomb_pwm import model

    warnings.simplefilter("ignore")
    duff = hbcore.System(mass=1.0, damping=0.05, stiffness=1.0, forcing={"cos": {1: 0.18}},
                         nonlinearities=[hbcore.Nonlinearity("k3*x**3", params={"k3": 0.1})])
    hard = hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, forcing={"cos": {1: 0.5}},
                         nonlinearities=[hbcore.Nonlinearity("2.0*x**3")])
    fric = hbcore.System(mass=1.0, damping=0.14, stiffness=1.0, forcing={"sin": {1: 1.0}},
                         nonlinearities=[hbcore.Nonlinearity.product(u="1", v="tanh(v/eps)", q="0.6 + 0.2*sin(phi)",
                                                                     params={"eps": 1e-3})])
    exact = model.torsional_oscillator(0.6, zeta=0.07, friction="exact")
    chain = hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.array([[2.0, -1.0], [-1.0, 2.0]]),
                          forcing={"cos": {1: [0.3, 0.0]}},
                          nonlinearities=[hbcore.Nonlinearity("0.5*x**3", direction=[1.0, 0.0])])
    b7, b9 = hbcore.FourierBasis(7), hbcore.FourierBasis(9)
    w = np.linspace(0.5, 2.5, 41)
    out = {}
    out["sweep follow duffing"] = _curve(hbcore.frequency_response(duff, w, b9))
    out["sweep down duffing"] = _curve(hbcore.frequency_response(duff, w[::-1], b9))
    out["sweep ignore duffing"] = _curve(hbcore.frequency_response(duff, w, b9, folds="ignore"))
    out["sweep hard duffing"] = _curve(hbcore.frequency_response(hard, np.linspace(0.6, 3.0, 25), b7))
    out["sweep capped newton"] = _curve(hbcore.frequency_response(hard, np.linspace(0.6, 3.0, 13), b7,
                                                                  newton=hbcore.Newton(max_iter=4)))
    out["sweep friction"] = _curve(hbcore.frequency_response(fric, np.linspace(0.2, 2.0, 19), hbcore.FourierBasis(20)))
    out["sweep exact friction"] = _curve(hbcore.frequency_response(exact, np.linspace(0.3, 1.6, 14), hbcore.FourierBasis(16)))
    out["sweep multilevel"] = _curve(hbcore.frequency_response(exact, np.linspace(0.5, 1.2, 6), hbcore.FourierBasis(32),
                                                               multilevel=True))
    out["sweep condensed chain"] = _curve(hbcore.frequency_response(chain, np.linspace(0.6, 1.8, 13), b7, condense=True))
    out["sweep chain"] = _curve(hbcore.frequency_response(chain, np.linspace(0.6, 1.8, 13), b7))
    out["solve cold exact"] = {"x": _plain(hbcore.solve(exact, 0.8, hbcore.FourierBasis(64)))}
    out["continue omega"] = _curve(hbcore.continue_response(duff, (0.5, 2.5), b9, stability="hill"))
    out["continue auto"] = _curve(hbcore.continue_response(duff, (0.5, 2.5), b9, mode="auto", n_grid=41))
    out["continue k3"] = _curve(hbcore.continue_response(duff, (0.1, 1.0), b7, parameter="k3", omega=1.2))
    out["steady duffing"] = _curve(hbcore.steady_states(duff, w, b9))
    out["steady chain"] = _curve(hbcore.steady_states(chain, np.linspace(0.6, 1.8, 13), b7))
    for name, kw in {"adaptive duffing": dict(rtol=1e-9, n_min=4, n_max=32),
                     "adaptive ignore": dict(rtol=1e-9, n_min=4, n_max=32, folds="ignore"),
                     "adaptive failing": dict(rtol=1e-3, n_min=2, n_max=8, newton=hbcore.Newton(max_iter=3))}.items():
        system = hard if name == "adaptive failing" else duff
        out[name] = _curve(hbcore.adaptive_response(system, np.linspace(0.5, 1.9, 12), **kw))
    out["adaptive exact"] = _curve(hbcore.adaptive_response(exact, np.array([0.4, 0.6, 1.0, 1.5]), rtol=1e-2, n_max=64))
    out["map"] = {"map": _plain(hbcore.response_map(
        lambda f: hbcore.System(mass=1.0, damping=0.05, stiffness=1.0, forcing={"cos": {1: f}},
                                nonlinearities=[hbcore.Nonlinearity("0.1*x**3")]), [0.05, 0.1, 0.18],
        np.linspace(0.6, 1.8, 13), b7))}
    from hbcore.continuation import sweep_or_continue

    class Fold:  # R = (x0³ - x0 + λ, x1 - x0²): an S-curve with two folds in λ
        def residual(self, x, lam):
            return np.array([x[0] ** 3 - x[0] + lam, x[1] - x[0] ** 2])

        def jacobian(self, x, lam):
            return np.array([[3 * x[0] ** 2 - 1, 0.0], [-2 * x[0], 1.0]])

        def dlam(self, x, lam):
            return np.array([1.0, 0.0])

    for name, lams in {"sweep_or_continue S": np.linspace(-1.0, 1.0, 21),
                       "sweep_or_continue back": np.linspace(1.0, -1.0, 11)}.items():
        x0 = np.array([-1.3, 1.69]) if lams[0] < 0 else np.array([-1.3, 1.69])
        out[name] = {"b": _plain(sweep_or_continue(Fold(), x0, lams))}
    vdp = hbcore.System(mass=1.0, damping=-1.0, stiffness=1.0,
                        nonlinearities=[hbcore.Nonlinearity("c*x**2*v", params={"c": 1.0})])
    lc = hbcore.limit_cycle(vdp, 1.0, b7, amplitude=2.0)
    out["limit cycle"] = {"lc": _plain(lc)}
    out["cycles vdp"] = _curve(hbcore.continue_limit_cycle(vdp, lc, (1.0, 2.0), "c"))

    def family(mu):
        return hbcore.System(mass=1.0, damping=-mu, stiffness=1.0, nonlinearities=[hbcore.Nonlinearity("(-x**2 + x**4)*v")])

    (h,) = hbcore.find_hopf(family(0.0), (-0.5, 0.5), family)
    lam, sol = hbcore.hopf_cycle(family(0.0), h, family, amplitude=0.2, basis=hbcore.FourierBasis(15))
    out["hopf"] = {"lam": lam, "sol": _plain(sol)}
    out["cycles subcritical"] = _curve(hbcore.continue_limit_cycle(
        family(lam), sol, (-0.5, 0.3), family, lam0=lam, direction=-1, options=hbcore.PseudoArclength(ds=0.05, ds_max=0.1)))
    tsys = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 0.2}},
                         nonlinearities=[hbcore.Nonlinearity("0.2*x**3")])
    try:
        out["torus sweep"] = _curve(hbcore.quasiperiodic_response(tsys, np.linspace(0.7, 1.3, 7), 0.3 * np.sqrt(2),
                                                                  hbcore.TorusBasis((3, 3))))
    except TypeError as exc:
        out["torus sweep"] = repr(exc)
    out["torus sweep ω2, equal, capped"] = _curve(hbcore.quasiperiodic_response(
        tsys, 0.9, np.array([0.5, 0.7, 0.9, 1.1, 1.3]), hbcore.TorusBasis((3, 3)), newton=hbcore.Newton(max_iter=3)))
    out.update(_exact_cases())
    with open(path, "wb") as fh:
        pickle.dump(out, fh)


def _child(tree, path):
    plugins = [os.path.join(tree, "plugins", p) for p in ("coulomb_pwm", "contact")]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([tree, *plugins]), MPLBACKEND="Agg")
    subprocess.run([sys.executable, os.path.abspath(__file__), "--record", path], env=env, check=True)


def _diff(a, b, where, report):
    """Walk two recorded values; append (where, what) for every difference; return max abs diff."""
    if isinstance(a, dict) and isinstance(b, dict):
        m = 0.0
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                report.append((f"{where}.{k}", "only on one side"))
                continue
            m = max(m, _diff(a[k], b[k], f"{where}.{k}", report))
        return m
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            report.append((where, f"length {len(a)} vs {len(b)}"))
            return np.inf
        return max([_diff(x, y, f"{where}[{i}]", report) for i, (x, y) in enumerate(zip(a, b))], default=0.0)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            report.append((where, f"shape {a.shape} vs {b.shape}"))
            return np.inf
        if a.dtype.kind in "fc" or b.dtype.kind in "fc":
            a, b = a.astype(complex), b.astype(complex)
            nan = np.isnan(a) & np.isnan(b)
            d = np.where(nan, 0.0, np.abs(a - b))
            d = float(np.nanmax(d)) if d.size else 0.0
            if not np.array_equal(a, b, equal_nan=True):
                report.append((where, f"max abs diff {d:.1e}"))
            return d
        if not np.array_equal(a, b):
            report.append((where, "DIFFERENT"))
            return np.inf
        return 0.0
    if isinstance(a, float) and isinstance(b, float):
        if a != b and not (np.isnan(a) and np.isnan(b)):
            report.append((where, f"{a!r} vs {b!r}"))
            return abs(a - b)
        return 0.0
    if a != b:
        report.append((where, f"{a!r} vs {b!r}"))
        return np.inf if not isinstance(a, (int, float, complex)) else abs(a - b)
    return 0.0


def _count(v):
    if isinstance(v, dict):
        return sum(_count(x) for x in v.values())
    if isinstance(v, list):
        return sum(_count(x) for x in v)
    return np.asarray(v).size if isinstance(v, np.ndarray) else 1


def _points_summary(before, after):
    """Issue 22's rule on the recorded solution points of every curve: ``(converged, unconverged)``.

    ``converged``: ``(count, largest coefficient difference, [(case, index, old, new) of iteration
    counts or residual-history lengths that differ])`` over points CONVERGED on the old side (a
    point converged there and not here counts as an infinite difference); ``unconverged``: the
    count of the others (their last iterates are not answers, and any reordering of
    floating-point work moves them: their differences are in the per-case lines).
    """
    n_ok = n_bad = 0
    d_ok = d_bad = 0.0
    counts = []
    for name, rec in before.items():
        new = after.get(name)
        if not isinstance(rec, dict) or not isinstance(new, dict) or "points" not in rec:
            continue
        for i, (p, q) in enumerate(zip(rec["points"], new.get("points", []))):
            if not (isinstance(p, dict) and isinstance(q, dict)):
                continue
            if p["status"] != "CONVERGED":
                n_bad += 1
                continue
            x, y = np.asarray(p["x"]), np.asarray(q["x"])
            if x.shape != y.shape or q["status"] != "CONVERGED":
                d = np.inf
            else:  # a NaN on one side only is a difference (np.max of NaN would hide it)
                d = 0.0 if np.array_equal(x, y, equal_nan=True) else float(np.nan_to_num(np.max(np.abs(x - y)), nan=np.inf))
            n_ok, d_ok = n_ok + 1, max(d_ok, d)
            if p["n_iter"] != q["n_iter"] or len(p["history"]) != len(q["history"]):
                counts.append((name, i, p["n_iter"], q["n_iter"]))
    return (n_ok, d_ok, counts), n_bad


def main(old):
    before, after = old_and_new(ROOT, old, _child, ["hbcore", "plugins"])
    print(f"revision {old} vs this tree ({ROOT})")
    worst = 0.0
    for name in before:
        report = []
        d = _diff(before[name], after.get(name), name, report)
        worst = max(worst, d)
        verdict = "bit-identical" if not report else f"max abs diff {d:.1e}"
        print(f"{name:<24} {_count(before[name]):>7} numbers  {verdict}")
        for where, what in report[:8]:
            print(f"    {where}: {what}")
    print(f"largest difference over all cases: {worst:.1e}")
    (n_ok, d_ok, counts), n_bad = _points_summary(before, after)
    print(f"converged points: {n_ok}, largest coefficient difference {d_ok:.1e}, "
          f"{len(counts)} with another iteration count{': ' + str(counts[:5]) if counts else ''}")
    print(f"points that did not converge (not answers; their differences are in the lines above): {n_bad}")
    met = d_ok <= 1e-12 and not counts
    print(f"converged points within 1e-12 with the same iteration counts (issue 22's rule): {'yes' if met else 'NO'}")


if __name__ == "__main__":
    command_line(__doc__, "1ea0ec0", record, main)
