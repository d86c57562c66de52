"""hbcore plugin: friction and contact elements with memory and with several inputs.

Hook implementations only; the laws live in :mod:`.jenkins` (Jenkins, Iwan; their hybrid law in
:mod:`.sliders`), :mod:`.gap` (unilateral gap, exact and regularised), :mod:`.maxwell` (spring
and dashpot in series), :mod:`.contact2d` (2-D friction with a normal
contact, radial rub), the exact periodic play operator in :mod:`.play`, ready-made systems in
:mod:`.models`, time-domain references in :mod:`.reference` and the studies in :mod:`.scenes`.
Imports nothing but public ``hbcore`` names.  Documentation: ``docs/contact.md``.
"""

import hbcore

from .contact2d import FrictionContact2D, RadialRub
from .gap import UnilateralGap, regularized_gap
from .jenkins import Iwan, Jenkins
from .maxwell import Maxwell

__version__ = "0.1.0"

# the elements, as docs/contact.md spells them (hbcore_contact.Jenkins(...)); the modules stay importable
__all__ = ["Jenkins", "Iwan", "UnilateralGap", "regularized_gap", "FrictionContact2D", "RadialRub", "Maxwell"]


@hbcore.hookimpl
def hbcore_register_elements():
    from . import contact2d, gap, jenkins, maxwell

    return {
        "jenkins": jenkins.Jenkins,
        "iwan": jenkins.Iwan,
        "unilateral_gap": gap.UnilateralGap,
        "unilateral_gap_regularized": gap.regularized_gap,
        "friction_contact_2d": contact2d.FrictionContact2D,
        "radial_rub": contact2d.RadialRub,
        "maxwell": maxwell.Maxwell,
    }


@hbcore.hookimpl
def hbcore_register_models():
    from . import models

    return {"two_dof_jenkins": models.two_dof_jenkins}


@hbcore.hookimpl
def hbcore_register_scenes():
    from . import scenes

    return {cls.name: cls for cls in scenes.SCENES}
