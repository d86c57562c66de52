"""hbcore against its peers, ``harmonicbalance`` and pyHarm (``pyharm-os``), side by side in one process.

Cases (each built in hbcore and in each peer that has it: same equations, harmonics, time samples,
tolerance and points; the answers are compared):

* ``friction tanh``: θ'' + 0.14θ' + θ + 0.6·tanh(θ'/10⁻²) = sin Ωτ, a warm-started sweep over 91
  frequencies Ω ∈ [0.2, 2] (hbcore ``frequency_response``; ``harmonicbalance``: ``fouriersolve``
  point after point from the previous solution, as in bench_pareto; pyHarm has no regularised
  friction law, so the element its tutorial 5 has users write, a plugin with the analytic
  Jacobian, on the fixed-Ω sweep below);
* ``friction exact``: the same oscillator with Coulomb friction 0.6·sgn(θ') (hbcore: the reference
  plugin's ``ExactCoulomb``, a dynamic Lagrangian (DLFT) projection; pyHarm: ``DLFTFriction``, its
  DLFT with μN = 0.6, on a fixed-Ω sweep: ``nocontinuation`` corrector, ``previous`` predictor,
  constant step); ``harmonicbalance`` has no non-smooth law (its finite-difference Jacobian of a
  sign function is not a method): not comparable;
* ``Duffing continuation``: x'' + 0.05x' + x + 0.1x³ = 0.18 cos Ωτ, arclength continuation over
  Ω ∈ [0.5, 2.5] through both folds (hbcore ``continue_response``; pyHarm FRF with its tangent
  predictor, arclength corrector and acceptance step rule; ``harmonicbalance``
  ``PredictorCorrectorSolver``, secant predictor on a fixed arclength);
* ``Jenkins sweep``: the 2-DOF chain of issue 14 (``hbcore_contact.models.two_dof_jenkins``: a
  Jenkins element kt = 200, slip force 5 from the light mass to ground), 134 frequencies
  Ω ∈ [24, 28], Nh = 7, 1024 samples (pyHarm: its ``Jenkins`` element, μN₀ = 5, k = 200, the
  same fixed-Ω sweep as above); ``harmonicbalance`` has one scalar unknown per ``fouriersolve``
  and no memory elements: not comparable.

Same problems: the harmonic count and the time samples of each pair are the same (``harmonicbalance``
samples ``4·Nh + 1`` points, not configurable, so hbcore runs with that ``n_samples`` against it;
against pyHarm both use hbcore's default ``K``); the tolerance is hbcore's ‖R‖∞ ≤ 1e-10; both peers solve with
scipy ``root`` (``hybr``, xtol 1.5e-8: pyHarm's default solver, with its analytic Jacobian;
``harmonicbalance`` with its central-difference one), and pyHarm accepts hybr's "no progress" end
only at ‖R‖ ≤ 1e-10 (its ``NewtonRaphson`` has no line search and fails the exact friction's first
point).  The answer check:
on a fixed grid, the largest difference of the harmonic amplitudes |X_k| (k = 0..Nh, every DOF) over
all points; on a continuation, every peer point polished by hbcore's Newton at the peer's Ω from the
peer's coefficients, and the largest amplitude change (a peer point on hbcore's curve moves by
the tolerance only).

Timing: CPU time (``time.process_time``) of the whole call (system and problem construction
included), BLAS, OpenMP and numba on one thread (set before numpy is imported), every side run once
untimed first (numba's and jax's compilation, hbcore's compiled laws), then ``--rounds`` rounds that
alternate the order of the two sides; medians.  ``/proc/loadavg`` at the start and the end.

Peers are imported from their own directories, appended to ``sys.path`` after hbcore's
environment (so numpy and scipy are hbcore's): ``HBPEER_SITE`` (default ``/tmp/hbpeer/site``,
``harmonicbalance`` 0.2.0) and ``HBPEER_PYHARM`` (default ``/tmp/hbpeer/pyharm``:
``pip install --target /tmp/hbpeer/pyharm pyharm-os``).  A peer that is missing is skipped.

    python benchmarks/bench_peers.py [--rounds 5] [--nh 10 50] [--cases tanh exact duffing jenkins] [--profile]

``--profile`` adds hbcore's CPU time split into ``HBProblem`` builds, residuals, Jacobians,
``∂R/∂Ω`` and the driver around them (sweep or continuation loop, Newton, linear solves, events).
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy: one thread for every side (CPU time is summed over threads)
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
# pyHarm records its "kernel state" in ./.pyHarm/context.json unless told where: not in the tree
os.environ.setdefault("PYHARM_CONTEXT_FILE", os.path.join(os.environ.get("TMPDIR", "/tmp"), "hbcore-bench-pyharm.json"))

import argparse  # noqa: E402
import contextlib  # noqa: E402
import io  # noqa: E402
import logging  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import hbcore  # noqa: E402
from hbcore._threads import single_threaded_blas  # noqa: E402

from _drivers import _loadavg  # noqa: E402

HB_SITE = os.environ.get("HBPEER_SITE", "/tmp/hbpeer/site")
PYHARM_SITE = os.environ.get("HBPEER_PYHARM", "/tmp/hbpeer/pyharm")
TOL = 1e-10


def peers():
    """``{'harmonicbalance': version or None, 'pyHarm': version or None}`` after putting them on the path."""
    found = {}
    for site in (HB_SITE, PYHARM_SITE):
        if os.path.isdir(site) and site not in sys.path:
            sys.path.append(site)  # after hbcore's environment: numpy/scipy stay the ones hbcore uses
    try:
        import harmonicbalance.predictorcorrector  # noqa: F401
        from importlib.metadata import version
        found["harmonicbalance"] = version("harmonicbalance")
    except Exception:  # noqa: BLE001 - any failure to import means the peer is absent
        found["harmonicbalance"] = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import pyHarm.Maestro  # noqa: F401
        logging.disable(logging.CRITICAL)  # its per-point log lines are not part of the solve
        from importlib.metadata import version
        found["pyHarm"] = version("pyharm-os")
    except Exception:  # noqa: BLE001
        found["pyHarm"] = None
    return found


# --------------------------------------------------------------------------- answers
def amplitudes(coef):
    """|X_k|, k = 0..H, of hbcore-layout coefficients ``(..., 2H + 1)``: ``[a0, s1, c1, s2, c2, ...]``."""
    coef = np.asarray(coef, dtype=float)
    return np.concatenate([np.abs(coef[..., :1]), np.hypot(coef[..., 1::2], coef[..., 2::2])], axis=-1)


def _hb_layout(dc, cos, sin):
    out = np.empty(1 + 2 * len(cos))
    out[0], out[1::2], out[2::2] = dc, sin, cos
    return out


def _curve_coefficients(curve):
    """``(n_points, n_dof, n_coef)`` of a hbcore sweep or branch."""
    c = np.asarray(curve.coefficients, dtype=float)
    return c[:, None, :] if c.ndim == 2 else c


def polished_difference(system, basis, omegas, coefs):
    """Largest amplitude change when hbcore's Newton polishes each peer point (Ω, coefficients)."""
    worst, failed = 0.0, 0
    for om, c in zip(omegas, coefs):
        sol = hbcore.solve(system, float(om), basis, x0=np.asarray(c).reshape(system.n_dof, -1),
                           newton=hbcore.Newton(ftol=TOL))
        if not sol.success:
            failed += 1
            continue
        worst = max(worst, float(np.max(np.abs(amplitudes(sol.coefficients) - amplitudes(c)))))
    return worst, failed


# --------------------------------------------------------------------------- hbcore's problems
ZETA2, LOAD, EPS = 0.14, 0.6, 1e-2
DUFFING = dict(c=0.05, k3=0.1, f=0.18, span=(0.5, 2.5))
SWEEP = np.linspace(0.2, 2.0, 91)
JENKINS_SWEEP = np.linspace(24.0, 28.0, 134)


def tanh_system():
    law = hbcore.Nonlinearity.product(v="tanh(v/eps)", q=str(LOAD), params={"eps": EPS})
    return hbcore.System(1.0, ZETA2, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[law])


def exact_system():
    from hbcore_coulomb_pwm.model import torsional_oscillator

    return torsional_oscillator(LOAD, zeta=ZETA2 / 2, friction="exact")


def duffing_system():
    d = DUFFING
    return hbcore.System(mass=1.0, damping=d["c"], stiffness=1.0, forcing={"cos": {1: d["f"]}},
                         nonlinearities=[hbcore.Nonlinearity(f"{d['k3']}*x**3")])


def jenkins_system():
    from hbcore_contact import models

    return models.two_dof_jenkins()


def hb_sweep(make_system, omegas, nh, K):
    def run():
        fr = hbcore.frequency_response(make_system(), omegas, hbcore.FourierBasis(nh, n_samples=K),
                                       newton=hbcore.Newton(ftol=TOL))
        return dict(omega=np.asarray(fr.omega), coef=_curve_coefficients(fr), ok=bool(fr.success),
                    points=len(fr.omega), steps=int(np.sum(fr.iterations)))
    return run


def hb_branch(make_system, span, nh, K):
    def run():
        br = hbcore.continue_response(make_system(), span, hbcore.FourierBasis(nh, n_samples=K),
                                      newton=hbcore.Newton(ftol=TOL))
        return dict(omega=np.asarray(br.omega), coef=_curve_coefficients(br), ok=bool(br.success),
                    points=br.n_points, steps=int(np.sum(br.newton_iterations)))
    return run


# --------------------------------------------------------------------------- harmonicbalance
def _quiet(fn, *a, **k):
    with contextlib.redirect_stdout(io.StringIO()):  # its solvers print their run time (@timer)
        return fn(*a, **k)


def hbal_tanh(omegas, nh):
    from harmonicbalance.fourier import Fourier
    from harmonicbalance.solvers import fouriersolve

    def run():
        Fs = Fourier(coeffs_sin=np.eye(nh)[0], omega=1.0, n=nh)
        X, out, ok = None, [], True
        for om in omegas:
            def residual(X):
                v = -X.dt()  # its Fourier.dt() is minus the derivative (bench_pareto checks it)
                return X.dt().dt() + ZETA2 * v + X + LOAD * v.nonlinearity(lambda s: np.tanh(s / EPS)) - Fs

            X0 = Fourier(omega=om, n=nh) if X is None else Fourier.from_coeffs(X.coeffs(), om)
            Fs.omega = om
            X, info = _quiet(fouriersolve, residual, X0, use_jac=True)
            ok &= bool(info.success)
            out.append(_hb_layout(X.coeff_dc, X.coeffs_cos, X.coeffs_sin))
        return dict(omega=np.asarray(omegas), coef=np.array(out)[:, None, :], ok=ok, points=len(out))
    return run


def hbal_duffing(nh, step):
    from harmonicbalance.fourier import Fourier
    from harmonicbalance.predictorcorrector import PredictorCorrectorSolver

    d = DUFFING

    def run():
        e1 = np.eye(nh)[0] * d["f"]

        def residual(X):
            v = -X.dt()
            return X.dt().dt() + d["c"] * v + X + d["k3"] * X.nonlinearity(lambda s: s**3) \
                - Fourier(coeffs_cos=e1, omega=X.omega, n=nh)

        pc = PredictorCorrectorSolver(residual, Fourier(omega=d["span"][0], n=nh), d["span"][0], d["span"][1],
                                      step, use_jac=True)
        sols = _quiet(pc.solve)
        inside = [X for X in sols if d["span"][0] <= X.omega <= d["span"][1]]
        return dict(omega=np.array([X.omega for X in inside]),
                    coef=np.array([_hb_layout(X.coeff_dc, X.coeffs_cos, X.coeffs_sin) for X in inside])[:, None, :],
                    ok=True, points=len(inside))
    return run


# --------------------------------------------------------------------------- pyHarm
def _pyharm_input(M, C, K, nh, nti, connectors, analysis):
    n = M.shape[0]
    return {
        "analysis": {"a": analysis},
        "system": {"type": "Base", "nh": nh, "nti": nti, "adim": {"status": False, "lc": 1.0, "wc": 1.0}},
        "substructures": {"s": {"matrix": {"M": M, "C": C, "K": K, "G": np.zeros((n, n))}, "ndofs": 1}},
        "connectors": connectors,
    }


def _pyharm_solver():
    # its default solver (scipy ``root``, hybr, with pyHarm's analytic Jacobian); hybr's "no progress"
    # end (status 5) at a point whose residual is already at round-off counts as converged when
    # ‖R‖ <= TOL (its NewtonRaphson, without a line search, fails the exact friction's first point)
    return {"solver": "scipyroot", "solver_options": {"end_status_accepted": [1, 5], "residual_tolerance": TOL}}


def pyharm_sweep(omegas):
    """Fixed-Ω sweep: no continuation, the previous point as predictor, a constant step.

    ``ds_min`` below the step (its stopper ends a run after two steps at ``ds_min``); a point that
    fails would be retried with the same step for ever, so the stopper has a timeout (wall clock:
    10 minutes, room for numba's first compilation on a loaded machine).
    """
    ds = float(omegas[1] - omegas[0])
    return {"study": "frf", "puls_inf": float(omegas[0]), "puls_sup": float(omegas[-1]) - 0.5 * ds,
            "ds0": ds, "ds_min": 0.5 * ds, "ds_max": ds, "sign_ds": 1, "verbose": False, "stepsizer": "constant",
            "predictor": "previous", "corrector": "nocontinuation", "stopper": "bounds",
            "stopper_options": {"timeout": {"status": True, "timeout": "00:00:10:00"}}, **_pyharm_solver()}


def pyharm_continuation(span, ds0, ds_max):
    return {"study": "frf", "puls_inf": span[0], "puls_sup": span[1], "ds0": ds0, "ds_min": 1e-6, "ds_max": ds_max,
            "sign_ds": 1, "verbose": False, "stepsizer": "acceptance", "predictor": "tangent",
            "corrector": "arc_length", "stopper": "bounds", **_pyharm_solver()}


def _pyharm_run(idata, n_dof):
    from pyHarm.Maestro import Maestro

    def run():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numba's contiguity performance notes
            m = Maestro(idata)
            m.operate()
        sols = [s for s in m.nls["a"].SolList if s.flag_accepted]
        dofs = m.system.expl_dofs
        harm, cs, node = (dofs[k].to_numpy() for k in ("harm", "cs", "node_num"))
        idx = np.where(harm == 0, 0, 2 * harm - (cs == "s"))  # pyHarm [c_k, s_k] -> hbcore [s_k, c_k]
        coef = np.zeros((len(sols), n_dof, idx.max() + 1))
        for i, s in enumerate(sols):
            coef[i, node, idx] = s.x[:-1][: len(idx)]
        return dict(omega=np.array([s.x[-1] for s in sols]), coef=coef, points=len(sols),
                    ok=len(sols) == len(m.nls["a"].SolList), )
    return run


def _pyharm_tanh_element():
    """pyHarm has no regularised friction law; its tutorial 5 adds one as a plugin element: this is it.

    ``R += Pᵀ·DFT⁻¹[μN·tanh(v(t)/ε)]`` with ``v(t)`` from ``Ω∇`` of the element's coefficients, and
    its analytic Jacobian in pyHarm's own AFT matrices (``D['ft']``, ``D['tf']``), written as its
    built-in ``GeneralOrderElement`` writes a polynomial one.
    """
    from pyHarm.Elements.NodeToNodeElements.NodeToNodeElement import NodeToNodeElement

    class TanhFriction(NodeToNodeElement):
        factory_keyword = "bench_tanh_friction"

        def __post_init__(self):
            self.mu, self.N0, self.eps = self.data["mu"], self.data["N0"], self.data["eps"]

        def __flag_update__(self):
            self.flag_nonlinear = True
            self.flag_AFT = True

        def adim(self, lc, wc):
            self.flag_adim = True

        def _velocity(self, xg, om):
            P = self.Pdir[0] @ (self.Pslave - self.Pmaster)
            return P, P @ xg[self.indices], ((om * self.nabla) @ (P @ xg[self.indices])) @ self.D["ft"]

        def evalResidual(self, xg, om):
            P, _, v = self._velocity(xg, om)
            self.R = P.T @ ((self.mu * self.N0 * np.tanh(v / self.eps)) @ self.D["tf"])
            return self.R

        def evalJacobian(self, xg, om):
            P, xl, v = self._velocity(xg, om)
            g = self.mu * self.N0 / self.eps / np.cosh(v / self.eps) ** 2
            dfdv = ((self.D["ft"] * g) @ self.D["tf"]).T
            self.J = P.T @ dfdv @ (om * self.nabla) @ P
            self.dJdom = P.T @ (dfdv @ (self.nabla @ xl))
            return self.J, self.dJdom

    return TanhFriction


def pyharm_tanh(omegas, nh, nti):
    conn = {"f": {"type": "SinusForcing", "connect": {"s": [0]}, "dirs": [0], "amp": 1.0},
            "fr": {"type": "bench_tanh_friction", "connect": {"s": [0]}, "dirs": [0], "mu": 1.0, "N0": LOAD,
                   "eps": EPS}}
    one = np.ones((1, 1))
    idata = _pyharm_input(one, ZETA2 * one, one, nh, nti, conn, pyharm_sweep(omegas))
    idata["plugin"] = [_pyharm_tanh_element()]
    return _pyharm_run(idata, 1)


def pyharm_exact(omegas, nh, nti):
    conn = {"f": {"type": "SinusForcing", "connect": {"s": [0]}, "dirs": [0], "amp": 1.0},
            "fr": {"type": "DLFTFriction", "connect": {"s": [0]}, "dirs": [0], "mu": 1.0, "N0": LOAD, "eps": 10.0}}
    one = np.ones((1, 1))
    return _pyharm_run(_pyharm_input(one, ZETA2 * one, one, nh, nti, conn, pyharm_sweep(omegas)), 1)


def pyharm_duffing(nh, nti, ds0, ds_max):
    d = DUFFING
    conn = {"f": {"type": "CosinusForcing", "connect": {"s": [0]}, "dirs": [0], "amp": d["f"]},
            "k3": {"type": "CubicSpring", "connect": {"s": [0]}, "dirs": [0], "k": d["k3"]}}
    one = np.ones((1, 1))
    return _pyharm_run(_pyharm_input(one, d["c"] * one, one, nh, nti, conn,
                                     pyharm_continuation(d["span"], ds0, ds_max)), 1)


def pyharm_jenkins(omegas, nh, nti):
    from hbcore_contact.models import TWO_DOF_JENKINS as P

    K = P["stiffness"]
    conn = {"f": {"type": "CosinusForcing", "connect": {"s": [1]}, "dirs": [0], "amp": 10.0},
            "j": {"type": "Jenkins", "connect": {"s": [0]}, "dirs": [0], "mu": 1.0, "N0": P["slip_force"],
                  "k": P["kt"]}}
    return _pyharm_run(_pyharm_input(P["mass"], P["damping_ratio"] * K, K, nh, nti, conn, pyharm_sweep(omegas)), 2)


# --------------------------------------------------------------------------- the table
def pairs(nhs, cases, found):
    """``(case, Nh, peer, hbcore run, peer run, system, basis of the peer's samples, grid?)`` rows."""
    out = []
    for nh in nhs:
        K = hbcore.FourierBasis(nh).n_samples
        if "tanh" in cases and found["harmonicbalance"]:
            k = 4 * nh + 1
            out.append(("friction tanh(v/1e-2), 91-pt sweep", nh, "harmonicbalance", hb_sweep(tanh_system, SWEEP, nh, k),
                        hbal_tanh(SWEEP, nh), tanh_system, hbcore.FourierBasis(nh, n_samples=k), True))
        if "tanh" in cases and found["pyHarm"]:
            out.append(("friction tanh(v/1e-2), 91-pt sweep", nh, "pyHarm", hb_sweep(tanh_system, SWEEP, nh, K),
                        pyharm_tanh(SWEEP, nh, K), tanh_system, hbcore.FourierBasis(nh, n_samples=K), True))
        if "exact" in cases and found["pyHarm"]:
            out.append(("friction exact (DLFT), 91-pt sweep", nh, "pyHarm", hb_sweep(exact_system, SWEEP, nh, K),
                        pyharm_exact(SWEEP, nh, K), exact_system, hbcore.FourierBasis(nh, n_samples=K), True))
        if "duffing" in cases:
            if found["pyHarm"]:
                out.append(("Duffing continuation", nh, "pyHarm", hb_branch(duffing_system, DUFFING["span"], nh, K),
                            pyharm_duffing(nh, K, 0.05, 0.2), duffing_system, hbcore.FourierBasis(nh, n_samples=K),
                            False))
            if found["harmonicbalance"]:
                k = 4 * nh + 1
                out.append(("Duffing continuation", nh, "harmonicbalance",
                            hb_branch(duffing_system, DUFFING["span"], nh, k), hbal_duffing(nh, 0.15),
                            duffing_system, hbcore.FourierBasis(nh, n_samples=k), False))
    if "jenkins" in cases and found["pyHarm"]:
        out.append(("Jenkins chain, 134-pt sweep", 7, "pyHarm", hb_sweep(jenkins_system, JENKINS_SWEEP, 7, 1024),
                    pyharm_jenkins(JENKINS_SWEEP, 7, 1024), jenkins_system, hbcore.FourierBasis(7, n_samples=1024),
                    True))
    return out


def _timed(fn):
    c0 = time.process_time()
    out = fn()
    return time.process_time() - c0, out


def measure(rows, rounds):
    results = []
    with single_threaded_blas():
        first = [(_timed(r[3]), _timed(r[4])) for r in rows]  # compilation, caches, imports
        times = [([], []) for _ in rows]
        answers = [[f[0][1], f[1][1]] for f in first]
        for k in range(rounds):
            for i, r in enumerate(rows):
                order = (0, 1) if (k + i) % 2 == 0 else (1, 0)  # alternate who runs first
                for side in order:
                    dt, out = _timed(r[3 + side])
                    times[i][side].append(dt)
                    answers[i][side] = out  # the checks read the last timed run's answers
        for r, (t_hb, t_peer), ((c_hb, _), (c_peer, _)), (a, b) in zip(rows, times, first, answers):
            if r[7] and len(a["omega"]) == len(b["omega"]) and np.allclose(a["omega"], b["omega"]):
                diff = float(np.max(np.abs(amplitudes(a["coef"]) - amplitudes(b["coef"]))))
                how, failed = "same grid", 0
            else:
                diff, failed = polished_difference(r[5](), r[6], b["omega"], b["coef"])
                how = "peer points polished"
            hb_ms, peer_ms = 1e3 * statistics.median(t_hb), 1e3 * statistics.median(t_peer)
            results.append(dict(case=r[0], nh=r[1], peer=r[2], hb_ms=hb_ms, peer_ms=peer_ms, ratio=peer_ms / hb_ms,
                                hb_first=1e3 * c_hb, peer_first=1e3 * c_peer, hb_pts=a["points"], peer_pts=b["points"],
                                hb_ok=a["ok"], peer_ok=b["ok"], diff=diff, how=how, failed=failed,
                                scale=float(np.max(amplitudes(a["coef"])))))
    return results


class _Split:
    """CPU time inside ``HBProblem`` construction and its evaluations while active (outermost calls only).

    The rest of a run is the driver's: the sweep or continuation loop, Newton's bookkeeping and
    linear solves, predictors, event location, result assembly.
    """

    METHODS = ("__init__", "residual", "jacobian", "domega")

    def __enter__(self):
        from hbcore.orbit.harmonic import HBProblem

        self.cls, self.saved, self.t, self.n, self.depth = HBProblem, {}, {}, {}, [0]
        for name in self.METHODS:
            orig = self.saved[name] = getattr(HBProblem, name)
            self.t[name], self.n[name] = 0.0, 0
            setattr(HBProblem, name, self._wrap(name, orig))
        return self

    def _wrap(self, name, orig):
        def timed(*a, **k):
            if self.depth[0]:
                return orig(*a, **k)
            self.depth[0] += 1
            c0 = time.process_time()
            try:
                return orig(*a, **k)
            finally:
                self.t[name] += time.process_time() - c0
                self.n[name] += 1
                self.depth[0] -= 1
        return timed

    def __exit__(self, *exc):
        for name, orig in self.saved.items():
            setattr(self.cls, name, orig)
        return False


def profile(rows, repeats=3):
    """Per row: hbcore's CPU ms split into problem builds, residuals, Jacobians, ∂R/∂Ω and the rest."""
    print("\nWhere hbcore's time goes (CPU ms a run, medians of "
          f"{repeats}; calls in brackets; 'driver' = everything outside HBProblem):\n")
    print("| case | Nh | total | HBProblem builds | residuals | Jacobians | ∂R/∂Ω | driver (rest) |")
    print("|---|---|---|---|---|---|---|---|")
    seen = set()
    with single_threaded_blas():
        for r in rows:
            key = (r[0], r[1], r[6].n_samples)
            if key in seen:
                continue
            seen.add(key)
            r[3]()
            runs = []
            for _ in range(repeats):
                with _Split() as sp:
                    dt, _ = _timed(r[3])
                runs.append((dt, dict(sp.t), dict(sp.n)))
            dt, t, n = sorted(runs, key=lambda x: x[0])[len(runs) // 2]
            inside = sum(t.values())
            cells = " | ".join(f"{1e3 * t[m]:.1f} ({n[m]})" for m in _Split.METHODS)
            print(f"| {r[0]} (K = {r[6].n_samples}) | {r[1]} | {1e3 * dt:.1f} | {cells} | "
                  f"{1e3 * (dt - inside):.1f} ({100 * (dt - inside) / dt:.0f} %) |")


def print_table(results):
    print("| case | Nh | peer | hbcore ms (points) | peer ms (points) | peer / hbcore | a point: peer / hbcore | "
          "largest amplitude difference (largest amplitude) | first call ms hbcore / peer |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in results:
        flag = "" if r["hb_ok"] and r["peer_ok"] else " (not all converged: hbcore "
        if flag:
            flag += f"{'yes' if r['hb_ok'] else 'no'}, peer {'yes' if r['peer_ok'] else 'no'})"
        fail = f", {r['failed']} not polished" if r["failed"] else ""
        per_point = (r["peer_ms"] / r["peer_pts"]) / (r["hb_ms"] / r["hb_pts"])
        print(f"| {r['case']} | {r['nh']} | {r['peer']} | {r['hb_ms']:.1f} ({r['hb_pts']}) | "
              f"{r['peer_ms']:.1f} ({r['peer_pts']}) | **{r['ratio']:.1f}×**{flag} | {per_point:.1f}× | "
              f"{r['diff']:.1e} ({r['how']}{fail}; {r['scale']:.3g}) | {r['hb_first']:.0f} / {r['peer_first']:.0f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--nh", type=int, nargs="+", default=[10, 50])
    ap.add_argument("--profile", action="store_true", help="also split hbcore's time (problem, evaluations, driver)")
    ap.add_argument("--cases", nargs="+", default=["tanh", "exact", "duffing", "jenkins"],
                    choices=["tanh", "exact", "duffing", "jenkins"])
    args = ap.parse_args(argv)
    found = peers()
    import numpy
    import scipy

    print(f"/proc/loadavg at start: {_loadavg()}")
    print(f"hbcore {hbcore.__file__}; numpy {numpy.__version__}, scipy {scipy.__version__}; "
          + ", ".join(f"{k} {v or 'not installed (skipped)'}" for k, v in found.items()))
    print(f"CPU time, medians of {args.rounds} alternating rounds, one thread each\n")
    rows = pairs(args.nh, args.cases, found)
    results = measure(rows, args.rounds)
    print_table(results)
    if args.profile:
        profile(rows)
    print(f"\n/proc/loadavg at end: {_loadavg()}")
    return results


if __name__ == "__main__":
    main()
