"""Ready-made systems of the contact plugin (registry ``models``)."""

import numpy as np

import hbcore

from .jenkins import Jenkins

__all__ = ["TWO_DOF_JENKINS", "two_dof_jenkins"]

#: The 2-DOF Jenkins case of issue 14 (NLvib's chain, forced): see :func:`two_dof_jenkins`.
TWO_DOF_JENKINS = {
    "mass": np.diag([0.02, 1.0]),
    "stiffness": np.array([[40.0, -40.0], [-40.0, 640.0]]),
    "damping_ratio": 0.002,  # C = 0.002·K
    "forcing": {"cos": {1: np.array([0.0, 10.0])}},
    "kt": 200.0,
    "slip_force": 5.0,
}


def two_dof_jenkins(*, forcing=10.0, kt=200.0, slip_force=5.0, damping=0.002, element=None):
    """Two masses (0.02 light, 1 heavy), a Jenkins element from the light one to ground.

    ``M = diag(0.02, 1)``, springs 40 (between the masses) and 600 (heavy mass to ground),
    ``C = damping·K``, ``forcing·cos Ωτ`` on the heavy mass, Jenkins ``kt`` in series with a
    slider ``slip_force`` on DOF 1.  The first mode is at 24.2 with the slider free and 25.2 with
    it stuck: the issue's range Ω = 24-28 crosses stick-slip into full stick.

    Parameters
    ----------
    forcing : float or None
        Amplitude of ``cos Ωτ`` on the heavy mass; ``None``: the free (unforced) chain, whose
        nonlinear mode :func:`hbcore.nonlinear_mode` computes (scene ``contact_modes``).
    element : hbcore.Element, optional
        Replace the Jenkins element (e.g. by a memoryless law for comparisons).
    """
    prm = TWO_DOF_JENKINS
    K = prm["stiffness"]
    el = element if element is not None else Jenkins(kt, slip_force, direction=[1.0, 0.0])
    force = None if forcing is None else {"cos": {1: np.array([0.0, float(forcing)])}}
    return hbcore.System(mass=prm["mass"], damping=float(damping) * K, stiffness=K, forcing=force,
                         nonlinearities=[el], name="two_dof_jenkins")
