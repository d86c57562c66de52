"""Layer: application.  hbcore's own plugin: built-in element laws, a model and a scene, registered like any plugin.

Listed in :data:`hbcore.plugins.BUILTIN_PLUGINS`; it uses the same hooks a third-party plugin
uses (see ``docs/plugins.md``).
"""

import numpy as np

from .elements import Nonlinearity
from .fourier import FourierBasis
from ._progress import ProgressBar
from .hookspecs import hookimpl
from .scenes import Parameter, Scene, SceneOutput
from .system import System
from .analysis.steady import SteadyStates
from .curves import Curve


def cubic_stiffness(k3=1.0, *, direction=None):
    """Duffing spring ``k3·x³``."""
    return Nonlinearity("k3*x**3", params={"k3": k3}, direction=direction, name="cubic_stiffness")


def quadratic_damping(c2=1.0, *, eps=1e-3, direction=None):
    """Quadratic damping ``c2·v·|v|`` (``|v|`` regularised as ``v·tanh(v/eps)``)."""
    return Nonlinearity("c2*v*Abs(v)", params={"c2": c2}, regularize="tanh", eps=eps,
                        direction=direction, name="quadratic_damping")


def duffing(*, zeta=0.05, k3=0.1, force=0.18):
    """Forced Duffing oscillator ``x'' + 2ζx' + x + k3·x³ = F cos Ωτ``."""
    return System(mass=1.0, damping=2 * zeta, stiffness=1.0, forcing={"cos": {1: force}},
                  nonlinearities=[cubic_stiffness(k3)], name="duffing")


class DuffingScene(Scene):
    """Every steady state of the Duffing oscillator with its stability (a small built-in study)."""

    name = "duffing"
    title = "Duffing oscillator: all steady states (sweeps up and down, continuation), Hill stability"
    parameters = {
        "zeta": Parameter(0.05, "viscous damping ratio", minimum=0.0),
        "k3": Parameter(0.1, "cubic stiffness"),
        "force": Parameter(0.18, "forcing amplitude"),
        "n_harmonics": Parameter(5, "harmonics of the response", kind="int", minimum=1, maximum=1000),
        "omega_min": Parameter(0.5, "first frequency", minimum=0.0, strict_minimum=True),
        "omega_max": Parameter(1.5, "last frequency", minimum=0.0, strict_minimum=True),
        "n_omega": Parameter(41, "number of frequencies", kind="int", minimum=2, maximum=10_000),
    }

    COLUMNS = {
        "duffing": {
            "omega": ("excitation frequency Ω", "rad per unit time"),
            "sweep": ("direction of the sweep: up (increasing Ω) or down", "dimensionless"),
            "x_rms": ("rms of x over one period, mean included (NaN if not converged)", "displacement"),
            "converged": Curve.COLUMNS["converged"],  # FrequencyResponse.converged, .iterations
            "iterations": Curve.COLUMNS["n_iter"],
            "jumped": ("the sweep passed a fold just before this point (hysteresis jump)", "boolean"),
        },
        # the table is SteadyStates.table(): its columns are that table's
        "duffing_states": SteadyStates.COLUMNS,
    }

    def check(self, params):
        if params["omega_max"] <= params["omega_min"]:
            raise ValueError(f"`omega_max` = {params['omega_max']} must be > `omega_min` = {params['omega_min']}.")

    def compute(self, params, *, progress=None):
        from .plot import plot_response
        from .analysis.steady import steady_states

        omegas = np.linspace(params["omega_min"], params["omega_max"], params["n_omega"])
        system = duffing(zeta=params["zeta"], k3=params["k3"], force=params["force"])
        with ProgressBar(1, progress, label=self.name) as bar:
            bar.task(f"steady states: sweeps and continuation over {len(omegas)} Ω")
            ss = steady_states(system, omegas, FourierBasis(params["n_harmonics"]))
            bar.update()
        rows = []
        for label, fr in (("up", ss.up), ("down", ss.down)):
            rows += [dict(omega=float(o), sweep=label, x_rms=float(r), converged=bool(c), iterations=int(n),
                          jumped=bool(j))
                     for o, r, c, n, j in zip(fr.omega, fr.rms, fr.converged, fr.iterations, fr.jumped)]
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6.4, 4.2))
        ax = fig.subplots()
        plot_response(ss, ax)
        ax.set_title(rf"$\zeta$ = {params['zeta']}, $k_3$ = {params['k3']}, $F$ = {params['force']}, "
                     rf"$N_h$ = {params['n_harmonics']}")
        return SceneOutput(tables={self.name: rows, "duffing_states": ss.table()},
                           figures={self.name: fig}, columns=self.COLUMNS,
                           metadata={"method": "hbcore.steady_states: sweeps up and down through folds, "
                                               "continuation over the grid, Hill stability",
                                     "folds": list(ss.folds), "status": ss.status, "message": ss.message})


@hookimpl
def hbcore_register_elements():
    return {"cubic_stiffness": cubic_stiffness, "quadratic_damping": quadratic_damping}


@hookimpl
def hbcore_register_models():
    return {"duffing": duffing}


@hookimpl
def hbcore_register_scenes():
    return {DuffingScene.name: DuffingScene}


@hookimpl
def hbcore_register_stability_methods():
    from .stability import Hill, Monodromy, Saltation

    return {m.name: m for m in (Hill, Monodromy, Saltation)}
