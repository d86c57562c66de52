"""hbcore's own plugin: built-in element laws, a model and a scene, registered like any plugin.

Listed in :data:`hbcore.plugins.BUILTIN_PLUGINS`; it uses the same hooks a third-party plugin
uses (see ``docs/plugins.md``).
"""

import numpy as np

from .analysis import frequency_response
from .elements import Nonlinearity
from .fourier import FourierBasis
from .hookspecs import hookimpl
from .scenes import Parameter, Scene, SceneOutput
from .system import System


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
    """Frequency response of the Duffing oscillator (a small built-in study)."""

    name = "duffing"
    title = "Duffing oscillator: rms frequency response by a warm-started sweep"
    parameters = {
        "zeta": Parameter(0.05, "viscous damping ratio", minimum=0.0),
        "k3": Parameter(0.1, "cubic stiffness"),
        "force": Parameter(0.18, "forcing amplitude"),
        "n_harmonics": Parameter(5, "harmonics of the response", kind="int", minimum=1, maximum=1000),
        "omega_min": Parameter(0.5, "first frequency", minimum=0.0, strict_minimum=True),
        "omega_max": Parameter(1.5, "last frequency", minimum=0.0, strict_minimum=True),
        "n_omega": Parameter(41, "number of frequencies", kind="int", minimum=1, maximum=10_000),
    }

    def compute(self, params, *, progress=None):
        omegas = np.linspace(params["omega_min"], params["omega_max"], params["n_omega"])
        fr = frequency_response(duffing(zeta=params["zeta"], k3=params["k3"], force=params["force"]),
                                omegas, FourierBasis(params["n_harmonics"]), progress=progress)
        rows = [dict(params, omega=float(o), theta_rms=float(r), converged=bool(c), iterations=int(n))
                for o, r, c, n in zip(fr.omega, fr.rms, fr.converged, fr.iterations)]
        return SceneOutput(tables={self.name: rows}, metadata={"method": "HBM sweep, no continuation"})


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
