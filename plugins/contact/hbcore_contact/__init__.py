"""hbcore plugin: friction and contact elements with memory and with several inputs.

Hook implementations only; the laws live in :mod:`.jenkins` (Jenkins, Iwan), :mod:`.gap`
(unilateral gap, exact and regularised), :mod:`.contact2d` (2-D friction with a normal
contact, radial rub), the exact periodic play operator in :mod:`.play`, time-domain references
in :mod:`.reference` and the studies in :mod:`.scenes`.  Imports nothing but public ``hbcore``
names.  Documentation: ``docs/contact.md``.
"""

import hbcore

__version__ = "0.1.0"


@hbcore.hookimpl
def hbcore_register_elements():
    from . import jenkins

    return {"jenkins": jenkins.Jenkins, "iwan": jenkins.Iwan}
