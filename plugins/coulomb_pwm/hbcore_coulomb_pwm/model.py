"""The paper's torsional oscillator, Eq. (1), as an hbcore System.

::

          Tp sin(Ωτ)
             │
        ┌────▼────┐   θ
        │  inertia │──────►
        └┬──┬───┬─┘
         │  │   │
       k=1 2ζ  T_f = r·μs·sgn(θ')·N(τ)   (dry friction under the normal load N(τ))
         │  │   │
        ═╧══╧═══╧═  ground

    θ'' + 2ζθ' + θ + T_f(θ', τ) = Tp sin(Ωτ)

Load levels follow the paper: ``load = r·μs·Q/Tp`` so that ``Q = load·Tp/(r·μs)``.
"""

import hbcore

from . import loads as _loads
from .friction import DEFAULT_EPS, DEFAULT_PENALTY, ExactCoulomb, regularized_coulomb

__all__ = ["torsional_oscillator", "make_load", "FRICTION_LAWS", "LOAD_MODELS", "DEFAULTS"]

#: Paper defaults (ζ and Tp are not printed in the paper; see docs/reference_plugin.md).
DEFAULTS = {"zeta": 0.07, "Tp": 1.0, "r_mu": 1.0}

FRICTION_LAWS = ("exact", "regularized")
LOAD_MODELS = ("pwm", "pwm_exact", "fourier")


def make_load(load_model="pwm", *, Q=1.0, alpha=1.0, delay_phase=0.0, load_harmonics=50, d=None,
              kappa=1, clip=True):
    """A normal-load object by model name.

    Parameters
    ----------
    load_model : {'pwm', 'pwm_exact', 'fourier'}
        Truncated Eq. (10) series, exact rectangular pulse, or given coefficients ``d``.
    Q, alpha, delay_phase : float
        Pulse magnitude, duty ratio in [0, 1] and delay phase ``Ω·τg`` in [0, 2π).
    load_harmonics : int
        Harmonics of the ``pwm`` series (default 50, as in the paper).
    d : array_like, optional
        Coefficients of ``fourier`` in the layout ``[N0, sin1, cos1, ...]`` (index ``kappa``).
    clip : bool
        Clip a negative series to zero (default; see the loads module).
    """
    if load_model == "pwm":
        return _loads.FourierLoad.pwm(Q, alpha, delay_phase, load_harmonics, clip=clip)
    if load_model == "pwm_exact":
        return _loads.RectangularPulse(Q, alpha, delay_phase)
    if load_model == "fourier":
        if d is None:
            raise ValueError("`d` (Fourier coefficients of N) is required with load_model='fourier'.")
        return _loads.FourierLoad(d, kappa, clip)
    raise ValueError(f"`load_model` must be one of {list(LOAD_MODELS)}, got {load_model!r}.")


def friction_element(load, *, friction="exact", r_mu=1.0, zeta=0.07, Tp=1.0, eps=DEFAULT_EPS,
                     penalty=DEFAULT_PENALTY):
    """The friction element by law name (``'exact'`` DLFT or ``'regularized'`` tanh)."""
    if friction == "exact":
        return ExactCoulomb(load, r_mu=r_mu, penalty=penalty)
    if friction == "regularized":
        return regularized_coulomb(load, r_mu=r_mu, eps=eps, zeta=zeta, Tp=Tp)
    raise ValueError(f"`friction` must be one of {list(FRICTION_LAWS)}, got {friction!r}.")


def torsional_oscillator(load=1.0, *, zeta=0.07, Tp=1.0, r_mu=1.0, friction="exact",
                         eps=DEFAULT_EPS, penalty=DEFAULT_PENALTY):
    """The 1-DOF torsional oscillator with Coulomb friction under ``N(τ)`` (module diagram).

    Parameters
    ----------
    load : float, loads.FourierLoad or loads.RectangularPulse
        Normal load ``N`` (a float is constant).
    zeta, Tp, r_mu : float
        Damping ratio, forcing amplitude, ``r·μs``.
    friction : {'exact', 'regularized'}
    eps, penalty : float
        Relative tanh regularisation / DLFT penalty.

    Returns
    -------
    hbcore.System
    """
    if zeta < 0:
        raise ValueError(f"`zeta` must be >= 0, got {zeta!r}.")
    element = friction_element(load, friction=friction, r_mu=r_mu, zeta=zeta, Tp=Tp, eps=eps,
                               penalty=penalty)
    return hbcore.System(mass=1.0, damping=2.0 * zeta, stiffness=1.0, forcing={"sin": {1: Tp}},
                         nonlinearities=[element], name="torsional_coulomb")
