"""Branch points on a non-smooth branch: an isotropic rotor with a radial clearance.

The rub's Jacobian jumps at the contact onset (a corner of the branch), and with it the Floquet
test ``Π(μ − 1)``, which changes sign there without passing zero; the bordered determinant
(``hbcore.analysis.branchpoint``) keeps its sign, so no branch point is reported.
"""

import numpy as np

import hbcore
from hbcore_contact import RadialRub


def test_no_branch_point_at_the_contact_corner():
    rub = RadialRub(np.eye(2), kn=20.0, gap=0.8, mu=0.1, eps=0.05)
    u = 0.15  # unbalance: a force rotating with Ω
    system = hbcore.System(mass=np.eye(2), damping=0.05 * np.eye(2), stiffness=np.eye(2),
                           forcing={"cos": {1: np.array([u, 0.0])}, "sin": {1: np.array([0.0, u])}},
                           nonlinearities=[rub])
    br = hbcore.continue_response(system, (0.6, 1.6), hbcore.FourierBasis(9, n_samples=256), stability="hill")
    kinds = [p.kind for p in br.special_points]
    assert kinds.count("corner") == 2 and kinds.count("fold") == 1  # measured: corners at Ω = 0.9045, 1.0860
    assert "branch_point" not in kinds
    plus = np.sign(br.branch.test_values["_mult_plus_one"])
    bordered = np.sign(br.branch.test_values["_bordered"])
    corner = max(br.points("corner"), key=lambda p: p.value)
    i = corner.index
    assert plus[i] != plus[i + 1]  # the multiplier test jumps at the corner ...
    assert np.all(bordered == bordered[0])  # ... the bordered determinant never changes sign
