"""Reference plugin of hbcore: Coulomb friction under a PWM normal load (the paper's system).

This module holds the hook implementations only; the code lives in :mod:`.friction`,
:mod:`.loads`, :mod:`.model`, :mod:`.reference` (exact time-domain oracle) and :mod:`.scenes`;
the self-excited belt case in :mod:`.belt`, :mod:`.reference_belt` and :mod:`.belt_scene`; the
fig5 map's curves in :mod:`.boundaries_scene`.
It imports nothing but public ``hbcore`` names.
"""

import hbcore

__version__ = "0.1.0"


@hbcore.hookimpl
def hbcore_register_elements():
    from . import belt, friction

    return {"coulomb_exact": friction.ExactCoulomb, "coulomb_regularized": friction.regularized_coulomb,
            "belt_exact": belt.ExactBeltFriction, "belt_regularized": belt.regularized_belt_friction}


@hbcore.hookimpl
def hbcore_register_loads():
    from . import loads, model

    return {
        "pwm": loads.FourierLoad.pwm,
        "pwm_exact": loads.RectangularPulse,
        "fourier": loads.FourierLoad,
    }


@hbcore.hookimpl
def hbcore_register_models():
    from . import belt, model

    return {"torsional_coulomb": model.torsional_oscillator, "mass_on_belt": belt.belt_oscillator}


@hbcore.hookimpl
def hbcore_register_scenes():
    from . import belt_scene, boundaries_scene, mode_scene, scenes

    return {cls.name: cls for cls in scenes.SCENES + belt_scene.SCENES + mode_scene.SCENES + boundaries_scene.SCENES}
