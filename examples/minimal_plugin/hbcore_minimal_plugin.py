"""A minimal third-party hbcore plugin (see docs/plugins.md): one module, one entry point."""

import numpy as np

import hbcore


def softening_spring(k3=-0.05):
    """A softening cubic spring ``k3·x³`` declared symbolically."""
    return hbcore.Nonlinearity("k3*x**3", params={"k3": k3}, name="softening_spring")


def softening_oscillator(*, zeta=0.05, force=0.1, k3=-0.05):
    """``x'' + 2ζx' + x + k3·x³ = F cos Ωτ``."""
    return hbcore.System(mass=1.0, damping=2 * zeta, stiffness=1.0, forcing={"cos": {1: force}},
                         nonlinearities=[softening_spring(k3)], name="softening")


class Peak(hbcore.Scene):
    """Peak rms amplitude of the softening oscillator over a frequency grid."""

    name = "minimal_peak"
    title = "peak rms of a softening oscillator"
    parameters = {"n_omega": hbcore.Parameter(21, "frequencies", kind="int", minimum=2)}

    def compute(self, params, *, progress=None):
        omegas = np.linspace(0.7, 1.3, params["n_omega"])
        fr = hbcore.frequency_response(softening_oscillator(), omegas, hbcore.FourierBasis(3))
        rows = [dict(params, omega=float(o), theta_rms=float(r)) for o, r in zip(fr.omega, fr.rms)]
        return hbcore.SceneOutput(tables={self.name: rows})


@hbcore.hookimpl
def hbcore_register_elements():
    return {"softening_spring": softening_spring}


@hbcore.hookimpl
def hbcore_register_models():
    return {"softening": softening_oscillator}


@hbcore.hookimpl
def hbcore_register_scenes():
    return [Peak]
