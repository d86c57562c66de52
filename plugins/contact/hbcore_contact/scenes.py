"""Studies of the contact plugin (``hbcore run contact_jenkins``, ...), one per element family.

Each writes a tidy CSV (one row per solved point), a JSON of metadata (the parameters, and every
column's meaning and unit: :data:`COLUMNS`) and a PNG.  None is part of the default ``hbcore run`` (that job reproduces the paper).
"""

import time

import numpy as np

import hbcore

from . import models
from .contact2d import FrictionContact2D, RadialRub
from .gap import UnilateralGap, regularized_gap
from .jenkins import Iwan, Jenkins
from .reference import jenkins_periodic, rub_periodic, stick_section

__all__ = ["SCENES", "JenkinsFRF", "IwanMicroslip", "GapFRF", "Contact2DFRF", "RubFRF", "ContactModes"]

P = hbcore.Parameter

_DISP = "displacement (model units)"
#: Meaning and unit of every CSV column (the JSON sidecar's "columns"; docs/outputs.md).  The
#: models have no physical units: "model units" are those of the parameters.  Constant
#: parameters are in the JSON's "parameters", not on the rows.
_SHARED = {
    "method": ("hbm (harmonic balance) or time_domain (the plugin's event-driven / solve_ivp reference)", "text"),
    "omega": ("excitation frequency Ω", "rad per unit time"),
    "converged": ("the solve met its tolerance (HB: Newton; reference: periodicity)", "boolean"),
    "newton_steps": ("Newton steps of the point (HB) or shooting iterations (reference)", "dimensionless"),
    "hbm_rel_error": ("largest relative difference of the HB rms from the reference rms over the DOFs", "dimensionless"),
}
COLUMNS = {
    "contact_jenkins": dict(_SHARED, **{
        "rms_1": ("rms of DOF 1 over one period, mean included (NaN if not converged)", _DISP),
        "rms_2": ("rms of DOF 2 over one period, mean included (NaN if not converged)", _DISP),
        "energy": ("energy dissipated by the Jenkins element per period, Eq. (13) (HB rows only)",
                   "energy (model units)"),
        # refine=1 only: the exact orbit of the HB point (hbcore.refine, stick/slip as events)
        "rms_1_exact": ("rms of DOF 1 of the exact orbit (refine=1; NaN if not found)", _DISP),
        "rms_2_exact": ("rms of DOF 2 of the exact orbit (refine=1; NaN if not found)", _DISP),
        "stable": ("every Floquet |μ| of the exact orbit <= 1 + 1e-6 (refine=1)", "boolean"),
        "mu_max": ("largest Floquet |μ| of the exact orbit, saltation included (refine=1)", "dimensionless"),
        "stick_fraction_exact": ("fraction of the period the slider sticks on the exact orbit (refine=1)",
                                 "dimensionless"),
        "exact_status": ("status of hbcore.refine: CONVERGED, STUCK_CONTINUUM (slider stuck all period), ... "
                         "(refine=1)", "text"),
    }),
    "contact_modes": {
        "method": ("hbm (harmonic balance, hbcore.nonlinear_mode) or exact (hbcore.refine of the HB point: "
                   "event-driven EPMC shooting, ω and ξ unknown)", "text"),
        "amplitude": ("modal amplitude a, a² = Σ_{n≥1} ψₙᴴMψₙ over every harmonic", "displacement·√mass (model units)"),
        "omega": ("modal frequency ω (NaN if not converged)", "rad per unit time"),
        "damping_ratio": ("modal damping ratio ξ, the Jenkins element and C together (NaN if not converged)",
                          "dimensionless"),
        "rms_1": ("rms of DOF 1 (the light mass, the slider's) over one period (NaN if not converged)", _DISP),
        "rms_2": ("rms of DOF 2 over one period (NaN if not converged)", _DISP),
        "converged": ("the solve met its tolerance (HB: Newton; exact: the shooting)", "boolean"),
        "newton_steps": ("Newton steps of the point (HB, sub-steps included) or of the shooting (exact)",
                         "dimensionless"),
        "stick_fraction": ("fraction of the period the slider sticks on the exact orbit (exact rows)", "dimensionless"),
        "omega_rel_error": ("|ω_HB − ω_exact| / ω_exact at the refined amplitudes (on both rows)", "dimensionless"),
        "damping_rel_error": ("|ξ_HB − ξ_exact| / ξ_exact at the refined amplitudes (on both rows)", "dimensionless"),
        "time_s": ("wall time of the point (HB: its share of the march; exact: the refinement)", "s"),
    },
    "contact_iwan": {
        "amplitude": ("displacement amplitude X of the imposed x = X cos τ", _DISP),
        "amplitude_rel": ("X / δ_max (δ_max: displacement at which the last slider slips)", "dimensionless"),
        "energy": ("energy dissipated per cycle by the Iwan element (exact loop work)", "energy (model units)"),
        "energy_closed_form": ("energy per cycle of the continuous Iwan model (closed form)", "energy (model units)"),
        "backbone": ("backbone force at X of the discrete Iwan element", "force (model units)"),
        "backbone_closed_form": ("backbone force at X of the continuous Iwan model", "force (model units)"),
    },
    "contact_gap": {
        "law": ("exact (piecewise linear gap) or regularized (smooth law of width ε)", "text"),
        "omega": _SHARED["omega"],
        "rms": ("rms of the displacement over one period, mean included (continuation point)", _DISP),
        "stable": ("every Floquet multiplier inside the unit circle (exact law: monodromy; regularized: Hill)",
                   "boolean"),
    },
    "contact_2d": dict(_SHARED, **{
        "rms_t": ("rms of the tangential DOF, mean included (NaN if not converged)", _DISP),
        "rms_n": ("rms of the normal DOF, mean included (NaN if not converged)", _DISP),
        "min_normal_load": ("smallest normal contact force over the period (0 where the contact lifts off)",
                            "force (model units)"),
        "lift_off_fraction": ("fraction of the AFT samples with zero normal force (lift-off)", "dimensionless"),
    }),
    "contact_rub": dict(_SHARED, **{
        "rms_x": ("rms of the x displacement, mean included (NaN if not converged)", _DISP),
        "rms_y": ("rms of the y displacement, mean included (NaN if not converged)", _DISP),
        "max_radius": ("largest radial displacement |(x, y)| over the period", _DISP),
    }),
}


def _fig(ncols=1):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.6 * ncols, 4.0))
    return fig, fig.subplots(1, ncols, squeeze=False)[0]


def _omegas(params):
    return np.linspace(params["omega_min"], params["omega_max"], params["n_omega"])


def _omega_params(lo, hi, n):
    return {"omega_min": P(lo, "first frequency", minimum=0.0, strict_minimum=True),
            "omega_max": P(hi, "last frequency", minimum=0.0, strict_minimum=True),
            "n_omega": P(n, "number of frequencies", kind="int", minimum=2, maximum=10_000)}


class _ContactScene(hbcore.Scene):
    def check(self, params):
        if "omega_min" in params and params["omega_max"] <= params["omega_min"]:
            raise ValueError(f"`omega_max` = {params['omega_max']} must be > `omega_min` = {params['omega_min']}.")

    def versions(self):
        from . import __version__

        return dict(super().versions(), **{"hbcore-contact": __version__})

    def compute(self, params, *, progress=None):
        """Run :meth:`_compute` under a progress bar of :meth:`units` units (``hbcore.ProgressBar``)."""
        with hbcore.ProgressBar(self.units(params), progress, label=self.name) as bar:
            return self._compute(params, bar)

    def units(self, params):
        """Units of work of similar cost: one sweep, continuation or time-domain point each."""
        return 1


def _validate_points(omegas, n):
    idx = np.unique(np.round(np.linspace(0, len(omegas) - 1, min(n, len(omegas)))).astype(int)) if n else []
    return [float(omegas[i]) for i in idx]


class JenkinsFRF(_ContactScene):
    name = "contact_jenkins"
    title = "2-DOF system with a Jenkins element: HB sweep vs event-driven time-domain reference"
    parameters = dict(_omega_params(24.0, 28.0, 134), **{
        "forcing": P(10.0, "forcing amplitude on DOF 2", minimum=0.0),
        "kt": P(200.0, "Jenkins spring kt", minimum=0.0, strict_minimum=True),
        "slip_force": P(5.0, "slider limit μN", minimum=0.0),
        "n_harmonics": P(7, "harmonics Nh", kind="int", minimum=1, maximum=1000),
        "n_samples": P(1024, "AFT samples", kind="int", minimum=8, maximum=1 << 20),
        "validate": P(3, "time-domain reference points (0: none)", kind="int", minimum=0, maximum=10_000),
        "refine": P(False, "refine every point to the exact orbit (hbcore.refine, the slider's stick/slip "
                    "switches as events): adds rms_1_exact, rms_2_exact, stable, mu_max, stick_fraction_exact, "
                    "exact_status", kind="bool"),
    })

    def units(self, params):
        n = len(_omegas(params))
        return 1 + (n if params["refine"] else 0) + len(_validate_points(np.arange(n), params["validate"]))

    def _compute(self, params, bar):
        system = models.two_dof_jenkins(forcing=params["forcing"], kt=params["kt"], slip_force=params["slip_force"])
        basis = hbcore.FourierBasis(params["n_harmonics"], n_samples=params["n_samples"])
        om = _omegas(params)
        t0 = time.perf_counter()
        bar.task(f"HB sweep ({len(om)} Ω)")
        fr = hbcore.frequency_response(system, om, basis)
        bar.update()
        t_hb = time.perf_counter() - t0
        rows = []
        if params["refine"]:
            bar.task(f"exact orbits (refine) at {len(om)} Ω")
        for i in range(len(om)):
            s = fr.solution(i)
            rows.append(dict(method="hbm", omega=float(s.omega), rms_1=float(s.rms[0]), rms_2=float(s.rms[1]),
                             converged=bool(s.success), newton_steps=int(s.n_iter),
                             energy=float(s.dissipated_energy()) if s.success else float("nan")))
            if params["refine"]:
                rows[-1].update(_exact_columns(s))
                bar.update()
        errors = []
        el = system.nonlinearities[0]
        if params["validate"]:
            bar.task(f"event-driven references at {len(_validate_points(om, params['validate']))} Ω")
        for w in _validate_points(om, params["validate"]):
            s = hbcore.solve(system, w, basis)
            p = hbcore.HBProblem(system, s.basis)
            x, v, forces = p.element_samples(s.coefficients.ravel(), w)[0]
            j = stick_section(forces.d_x > 0)
            q = basis.to_time(s.coefficients)[:, j]
            qd = w * basis.to_time(basis.differentiate(s.coefficients))[:, j]
            ref = jenkins_periodic(system.mass, system.damping, system.stiffness,
                                   {"cos": {1: np.array([0.0, params["forcing"]])}}, w, el.direction, el.stiffness,
                                   el.slip_force, start=(q, qd, forces.force[j]),
                                   t_start=j * 2 * np.pi / w / basis.n_samples)
            rr = ref.rms()
            errors.append(float(np.max(np.abs(s.rms - rr) / rr)))
            rows.append(dict(method="time_domain", omega=w, rms_1=float(rr[0]), rms_2=float(rr[1]),
                             converged=bool(ref.success), newton_steps=int(ref.n_newton), energy=float("nan"),
                             hbm_rel_error=errors[-1]))
            bar.update()
        fig, ax = _fig()
        ax[0].plot(om, fr.rms[:, 0], "-", label="HB DOF 1")
        td = [r for r in rows if r["method"] == "time_domain"]
        ax[0].plot([r["omega"] for r in td], [r["rms_1"] for r in td], "o", mfc="none", label="event-driven")
        ax[0].set(xlabel="Ω", ylabel="rms of DOF 1 (model units)", title="Jenkins 2-DOF")
        ax[0].legend()
        meta = {"method": "HB sweep with the exact periodic Jenkins state and its consistent tangent; "
                          "event-driven shooting reference", "hbm_time_s": t_hb,
                "max_rel_error_vs_time_domain": max(errors) if errors else None,
                "newton_steps_mean": float(np.mean([r["newton_steps"] for r in rows if r["method"] == "hbm"]))}
        return hbcore.SceneOutput(columns={"contact_jenkins": COLUMNS["contact_jenkins"]},
                                  tables={"contact_jenkins": rows}, figures={"contact_jenkins": fig}, metadata=meta)


def _exact_columns(solution):
    """Columns of the exact orbit of one HB point (``hbcore.refine``); NaN/None where not found."""
    nan = float("nan")
    if not solution.success:
        return dict(rms_1_exact=nan, rms_2_exact=nan, stable=None, mu_max=nan, stick_fraction_exact=nan,
                    exact_status="NOT_RUN")
    r = hbcore.refine(solution)
    ok = r.success
    rms = r.orbit.rms if ok else [nan, nan]
    return dict(rms_1_exact=float(rms[0]), rms_2_exact=float(rms[1]), stable=bool(r.stable) if ok else None,
                mu_max=float(np.max(np.abs(r.multipliers))) if ok else nan,
                stick_fraction_exact=float(r.stick_fraction[0]) if ok else nan, exact_status=r.status)


class IwanMicroslip(_ContactScene):
    name = "contact_iwan"
    title = "Iwan model: backbone and energy per cycle vs the closed forms (microslip ∝ X³)"
    parameters = {
        "kt": P(100.0, "initial stiffness", minimum=0.0, strict_minimum=True),
        "slip_force": P(2.0, "macroslip force", minimum=0.0, strict_minimum=True),
        "n_sliders": P(200, "parallel Jenkins elements", kind="int", minimum=1, maximum=10_000),
        "amplitudes": P([0.05, 0.1, 0.2, 0.3, 0.5, 0.8, 1.0, 1.5], "amplitudes in units of δ_max", kind="floats",
                        minimum=0.0, strict_minimum=True),
    }

    def units(self, params):
        return len(params["amplitudes"])

    def _compute(self, params, bar):
        el = Iwan(params["kt"], params["slip_force"], n_sliders=params["n_sliders"])
        tau = 2 * np.pi * np.arange(2048) / 2048
        rows = []
        bar.task(f"periodic states of {params['n_sliders']} sliders at {len(params['amplitudes'])} amplitudes")
        for a in params["amplitudes"]:
            X = a * el.delta_max
            W = el.dissipated_energy(X * np.cos(tau))
            Wc = (2 / 3 * el.stiffness * X**3 / el.delta_max if X <= el.delta_max
                  else 4 * el.slip_force * (X - 2 * el.delta_max / 3))  # continuous Iwan, macroslip beyond δ_max
            rows.append(dict(amplitude=X, amplitude_rel=a, energy=W, energy_closed_form=Wc,
                             backbone=float(el.backbone(np.array([X]))[0]),
                             backbone_closed_form=float(Iwan.backbone_closed_form(X, el.stiffness, el.slip_force))))
            bar.update()
        small = [r for r in rows if r["amplitude_rel"] <= 0.3]
        slope = (float(np.polyfit(np.log([r["amplitude"] for r in small]), np.log([r["energy"] for r in small]), 1)[0])
                 if len(small) >= 2 else None)
        fig, ax = _fig(2)
        ax[0].loglog([r["amplitude"] for r in rows], [r["energy"] for r in rows], "o", label="Iwan, n sliders")
        ax[0].loglog([r["amplitude"] for r in rows], [r["energy_closed_form"] for r in rows], "-", label="closed form")
        ax[0].set(xlabel="X", ylabel="energy per cycle", title=f"microslip slope {slope:.3f}" if slope else "energy")
        ax[0].legend()
        x = np.linspace(0, 1.3, 100) * el.delta_max
        ax[1].plot(x, el.backbone(x), label="discrete")
        ax[1].plot(x, Iwan.backbone_closed_form(x, el.stiffness, el.slip_force), "--", label="closed form")
        ax[1].set(xlabel="x", ylabel="force", title="backbone")
        ax[1].legend()
        return hbcore.SceneOutput(columns={"contact_iwan": COLUMNS["contact_iwan"]},
                                  tables={"contact_iwan": rows}, figures={"contact_iwan": fig},
                                  metadata={"method": "exact periodic states of the parallel sliders, exact loop work",
                                            "microslip_slope": slope})


class GapFRF(_ContactScene):
    name = "contact_gap"
    title = "Oscillator with a unilateral gap: exact and regularised law, continuation through the folds"
    parameters = dict({k: v for k, v in _omega_params(5.0, 11.0, 2).items() if k != "n_omega"}, **{
        "stiffness": P(1000.0, "gap stiffness k", minimum=0.0, strict_minimum=True),
        "gap": P(10.0, "gap g", minimum=0.0),
        "k0": P(50.0, "linear stiffness", minimum=0.0, strict_minimum=True),
        "damping": P(0.5, "viscous damping", minimum=0.0),
        "forcing": P(60.0, "forcing amplitude", minimum=0.0),
        "eps": P(0.05, "regularisation ε of the smooth law", minimum=0.0, strict_minimum=True),
        "n_harmonics": P(15, "harmonics Nh", kind="int", minimum=1, maximum=1000),
    })

    def units(self, params):
        return 2

    def _compute(self, params, bar):
        rows = []
        branches = {}
        for law in ("exact", "regularized"):
            bar.task(f"continuation, {law} law")
            el = (UnilateralGap(params["stiffness"], params["gap"]) if law == "exact"
                  else regularized_gap(params["stiffness"], params["gap"], eps=params["eps"]))
            system = hbcore.System(mass=1.0, damping=params["damping"], stiffness=params["k0"],
                                   forcing={"cos": {1: params["forcing"]}}, nonlinearities=[el])
            br = hbcore.continue_response(system, (params["omega_min"], params["omega_max"]),
                                          hbcore.FourierBasis(params["n_harmonics"], n_samples=512),
                                          # the exact gap's flow is C¹ (the force is continuous, its slope
                                          # jumps): the monodromy of the variational equations is exact,
                                          # while Hill's truncated matrix misjudges points near the kink
                                          stability="monodromy" if law == "exact" else "hill")
            branches[law] = br
            bar.update()
            for w, r, st in zip(br.omega, np.atleast_2d(br.rms.T).T, br.stable):
                rows.append(dict(law=law, omega=float(w), rms=float(np.ravel(r)[0]), stable=bool(st)))
        fig, ax = _fig()
        # the stability computed: stable solid, unstable (the middle branch between the folds)
        # dashed, folds marked; the two laws told apart by colour
        for (law, br), color in zip(branches.items(), ("C0", "C1")):
            hbcore.plot_response(br, ax[0], color=color, label=f"{law} ({len(br.folds)} folds)", legend=False,
                                 unit="model units")
        ax[0].set(title="unilateral gap")
        ax[0].legend(fontsize="small")
        meta = {"method": "pseudo-arclength continuation", **{f"folds_{k}": [float(p.value) for p in b.folds]
                                                                for k, b in branches.items()}}
        return hbcore.SceneOutput(columns={"contact_gap": COLUMNS["contact_gap"]},
                                  tables={"contact_gap": rows}, figures={"contact_gap": fig}, metadata=meta)


class Contact2DFRF(_ContactScene):
    name = "contact_2d"
    title = "2-D friction contact: tangential response with the normal load following the normal motion"
    parameters = dict(_omega_params(0.5, 1.8, 40), **{
        "kt": P(5.0, "tangential contact stiffness", minimum=0.0, strict_minimum=True),
        "kn": P(10.0, "normal contact stiffness", minimum=0.0, strict_minimum=True),
        "mu": P(0.3, "friction coefficient", minimum=0.0),
        "preload": P(2.0, "static normal force on the normal DOF", minimum=0.0),
        "normal_forcing": P(1.5, "harmonic normal force amplitude", minimum=0.0),
        "tangential_forcing": P(0.6, "tangential force amplitude", minimum=0.0),
        "n_harmonics": P(15, "harmonics Nh", kind="int", minimum=1, maximum=1000),
    })

    def _compute(self, params, bar):
        el = FrictionContact2D(np.eye(2), kt=params["kt"], kn=params["kn"], mu=params["mu"], gap=0.0)
        system = hbcore.System(mass=np.eye(2), damping=np.diag([0.05, 0.1]), stiffness=np.diag([1.0, 4.0]),
                               forcing={"cos": {1: np.array([params["tangential_forcing"], params["normal_forcing"]])},
                                        "const": np.array([0.0, params["preload"]])},
                               nonlinearities=[el])
        basis = hbcore.FourierBasis(params["n_harmonics"], n_samples=1024)
        om = _omegas(params)
        bar.task(f"HB sweep ({len(om)} Ω)")
        fr = hbcore.frequency_response(system, om, basis)
        bar.update()
        rows = []
        for i in range(len(om)):
            s = fr.solution(i)
            X, V, forces = s.problem.element_samples(s.coefficients.ravel(), s.omega)[0]
            rows.append(dict(omega=float(s.omega), rms_t=float(s.rms[0]), rms_n=float(s.rms[1]),
                             min_normal_load=float(forces.force[1].min()),
                             lift_off_fraction=float(np.mean(forces.force[1] == 0.0)),
                             converged=bool(s.success), newton_steps=int(s.n_iter)))
        fig, ax = _fig()
        ax[0].plot(om, fr.rms[:, 0], label="tangential")
        ax[0].plot(om, fr.rms[:, 1], label="normal")
        ax[0].set(xlabel="Ω", ylabel="rms (model units)", title="2-D friction contact")
        ax[0].legend()
        return hbcore.SceneOutput(columns={"contact_2d": COLUMNS["contact_2d"]},
                                  tables={"contact_2d": rows}, figures={"contact_2d": fig},
                                  metadata={"method": "HB sweep, exact periodic slider with limit μ·N(τ)"})


class RubFRF(_ContactScene):
    name = "contact_rub"
    title = "Rotor with a radial clearance (rub on |(dx, dy)|): HB sweep vs time-domain runs"
    parameters = dict(_omega_params(0.6, 1.4, 33), **{
        "kn": P(20.0, "contact stiffness", minimum=0.0, strict_minimum=True),
        "gap": P(0.8, "radial clearance", minimum=0.0, strict_minimum=True),
        "mu": P(0.1, "friction coefficient", minimum=0.0),
        "eps": P(0.05, "friction regularisation (velocity scale)", minimum=0.0, strict_minimum=True),
        "unbalance": P(0.15, "unbalance force amplitude", minimum=0.0),
        "ky": P(1.4, "stiffness in y (x: 1)", minimum=0.0, strict_minimum=True),
        "n_harmonics": P(25, "harmonics Nh", kind="int", minimum=1, maximum=1000),
        "validate": P(2, "time-domain reference points (0: none)", kind="int", minimum=0, maximum=10_000),
    })

    def units(self, params):
        return 1 + len(_validate_points(np.arange(len(_omegas(params))), params["validate"]))

    def _compute(self, params, bar):
        rub = RadialRub(np.eye(2), kn=params["kn"], gap=params["gap"], mu=params["mu"], eps=params["eps"])
        u = params["unbalance"]
        forcing = {"cos": {1: np.array([u, 0.0])}, "sin": {1: np.array([0.0, u])}}
        system = hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.diag([1.0, params["ky"]]),
                               forcing=forcing, nonlinearities=[rub])
        basis = hbcore.FourierBasis(params["n_harmonics"], n_samples=1024)
        om = _omegas(params)
        bar.task(f"HB sweep ({len(om)} Ω)")
        fr = hbcore.frequency_response(system, om, basis)
        bar.update()
        rows = []
        for i in range(len(om)):
            s = fr.solution(i)
            r = np.hypot(*s.basis.to_time(s.coefficients))
            rows.append(dict(method="hbm", omega=float(s.omega), rms_x=float(s.rms[0]), rms_y=float(s.rms[1]),
                             max_radius=float(r.max()), converged=bool(s.success)))
        errors = []
        if params["validate"]:
            bar.task(f"time-domain references at {len(_validate_points(om, params['validate']))} Ω")
        for w in _validate_points(om, params["validate"]):
            s = hbcore.solve(system, w, basis)
            q0 = basis.to_time(s.coefficients)[:, 0]
            v0 = w * basis.to_time(basis.differentiate(s.coefficients))[:, 0]
            ref = rub_periodic(system.mass, system.damping, system.stiffness, forcing, w, rub.force_on_dofs,
                               start=(q0, v0), transient_periods=5)
            rr = ref.rms()
            errors.append(float(np.max(np.abs(s.rms - rr) / rr)))
            rows.append(dict(method="time_domain", omega=w, rms_x=float(rr[0]), rms_y=float(rr[1]),
                             max_radius=float(np.hypot(*ref.q).max()), converged=bool(ref.success),
                             hbm_rel_error=errors[-1]))
            bar.update()
        fig, ax = _fig()
        ax[0].plot(om, fr.rms[:, 0], label="HB x")
        ax[0].plot(om, fr.rms[:, 1], label="HB y")
        td = [r for r in rows if r["method"] == "time_domain"]
        ax[0].plot([r["omega"] for r in td], [r["rms_x"] for r in td], "o", mfc="none", label="time domain x")
        ax[0].set(xlabel="Ω", ylabel="rms (model units)", title="radial rub")
        ax[0].legend()
        return hbcore.SceneOutput(columns={"contact_rub": COLUMNS["contact_rub"]},
                                  tables={"contact_rub": rows}, figures={"contact_rub": fig},
                                  metadata={"method": "HB sweep; solve_ivp shooting reference",
                                            "max_rel_error_vs_time_domain": max(errors) if errors else None})


class ContactModes(_ContactScene):
    name = "contact_modes"
    title = ("2-DOF Jenkins chain: nonlinear mode (EPMC) from full stick to macroslip, backbone ω(a) and modal "
             "damping ξ(a), HB and exact")
    parameters = {
        "kt": P(200.0, "Jenkins spring kt", minimum=0.0, strict_minimum=True),
        "slip_force": P(5.0, "slider limit μN", minimum=0.0, strict_minimum=True),
        "damping": P(0.002, "stiffness-proportional damping, C = damping·K", minimum=0.0),
        "a_min": P(1e-2, "smallest modal amplitude", minimum=0.0, strict_minimum=True),
        "a_max": P(10.0, "largest modal amplitude", minimum=0.0, strict_minimum=True),
        "n_amplitudes": P(60, "amplitudes (log-spaced)", kind="int", minimum=2, maximum=100_000),
        "n_harmonics": P(7, "harmonics Nh", kind="int", minimum=1, maximum=1000),
        "n_samples": P(512, "AFT samples", kind="int", minimum=8, maximum=1 << 20),
        "n_exact": P(8, "amplitudes refined to the exact orbit (event-driven EPMC shooting)", kind="int", minimum=0,
                     maximum=100_000),
    }

    def check(self, params):
        if params["a_max"] <= params["a_min"]:
            raise ValueError(f"`a_max` = {params['a_max']} must be > `a_min` = {params['a_min']}.")

    def units(self, params):
        return 1 + min(params["n_exact"], params["n_amplitudes"])

    def _compute(self, params, bar):
        system = models.two_dof_jenkins(forcing=None, kt=params["kt"], slip_force=params["slip_force"],
                                        damping=params["damping"])
        amps = np.geomspace(params["a_min"], params["a_max"], params["n_amplitudes"])
        basis = hbcore.FourierBasis(params["n_harmonics"], n_samples=params["n_samples"])
        bar.task(f"HB mode ({len(amps)} amplitudes)")
        curve = hbcore.nonlinear_mode(system, amps, basis)
        bar.update()
        rows = [dict(method="hbm", amplitude=float(a), omega=float(w), damping_ratio=float(x), rms_1=float(r[0]),
                     rms_2=float(r[1]), converged=bool(c), newton_steps=int(k), time_s=float(t))
                for a, w, x, r, c, k, t in zip(amps, curve.omega, curve.damping_ratio, curve.rms, curve.converged,
                                               curve.iterations, curve.times)]
        picks = _validate_points(np.arange(len(amps)), params["n_exact"])
        errors = []
        for i in (int(p) for p in picks):
            bar.task(f"exact orbit at a = {amps[i]:.4g}")
            hb = curve.solution(i)
            ex = hbcore.refine(hb) if hb.success else None
            ok = ex is not None and ex.success
            err = ((abs(hb.omega - ex.omega) / ex.omega, abs(hb.damping_ratio - ex.damping_ratio) / ex.damping_ratio)
                   if ok else (float("nan"), float("nan")))
            errors.append(err)
            rows[i].update(omega_rel_error=err[0], damping_rel_error=err[1])
            rms = ex.rms if ok else [float("nan")] * 2
            rows.append(dict(method="exact", amplitude=float(amps[i]), omega=float(ex.omega) if ok else float("nan"),
                             damping_ratio=float(ex.damping_ratio) if ok else float("nan"), rms_1=float(rms[0]),
                             rms_2=float(rms[1]), converged=ok, newton_steps=int(ex.n_iter) if ex is not None else 0,
                             stick_fraction=float(ex.stick_fraction[0]) if ok else float("nan"),
                             omega_rel_error=err[0], damping_rel_error=err[1],
                             time_s=float(ex.time) if ex is not None else 0.0))
            bar.update()
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6.4, 6.0))
        ax_w, ax_x = fig.subplots(2, 1, sharex=True)
        curve.plot((ax_w, ax_x), label=f"HB, Nh = {params['n_harmonics']}", mark_special=False)
        ex_rows = [r for r in rows if r["method"] == "exact"]
        for ax, key in ((ax_w, "omega"), (ax_x, "damping_ratio")):
            ax.plot([r["amplitude"] for r in ex_rows], [r[key] for r in ex_rows], "o", color="C3",
                    label="exact (refine)")
        ax_w.set_title("2-DOF Jenkins chain: nonlinear mode 0")
        ax_w.legend(fontsize=8)
        finite = [e for e in errors if np.isfinite(e[0])]
        meta = {"method": "EPMC by harmonic balance (hbcore.nonlinear_mode; the exact periodic Jenkins state and "
                          "its consistent tangent); hbcore.refine of the mode points (event-driven shooting, the "
                          "slider's stick/slip as events, ω and ξ unknown)", "curve": curve.message,
                "max_rel_error_hbm": {"omega": max((e[0] for e in finite), default=None),
                                      "damping_ratio": max((e[1] for e in finite), default=None)},
                "exact_time_s_mean": float(np.mean([r["time_s"] for r in ex_rows])) if ex_rows else None}
        return hbcore.SceneOutput(columns={"contact_modes": COLUMNS["contact_modes"]}, tables={"contact_modes": rows},
                                  figures={"contact_modes": fig}, metadata=meta)


SCENES = (JenkinsFRF, IwanMicroslip, GapFRF, Contact2DFRF, RubFRF, ContactModes)
