"""Folds on exact non-smooth laws: one reported fold per turn of the curve, not numerical pairs.

The exact unilateral gap k·max(x − g, 0) (k = 1000, g = 10) on x'' + 0.5x' + 50x = 60 cos Ωτ
bends the resonance to the right: the curve turns back twice (Ω ≈ 8.63 and 7.40).  Its
Jacobian jumps whenever an AFT sample crosses the gap, which flips the sign of the fold test
function t_λ near the turning point without the curve turning (the sign changes come in close
pairs); the reported folds must be the two turns.
"""

import numpy as np

import hbcore


class Gap(hbcore.Element):
    def __init__(self, k, g):
        self.k, self.g = k, g

    def evaluate(self, x, v, grid, balance=None):
        c = x > self.g
        return hbcore.ElementForces(force=self.k * np.where(c, x - self.g, 0.0), d_x=self.k * c)


def _branch(element):
    system = hbcore.System(mass=1.0, damping=0.5, stiffness=50.0, forcing={"cos": {1: 60.0}},
                           nonlinearities=[element])
    return hbcore.continue_response(system, (5.0, 12.0), hbcore.FourierBasis(15, n_samples=512))


def test_exact_gap_reports_the_two_turns_of_the_curve():
    br = _branch(Gap(1000.0, 10.0))
    lam = br.omega
    tl = np.asarray(br.branch.tangent)[:, -1]          # t_λ at every point
    # the raw test function does change sign more often than the curve turns (the pairs)
    assert np.count_nonzero(np.diff(np.sign(tl)) != 0) > 2
    turns = np.count_nonzero(np.diff(np.sign(np.diff(lam))) != 0)
    assert turns == 2
    folds = sorted(p.value for p in br.folds)
    assert len(folds) == 2
    # at the turns: the largest λ of the resonance peak and the smallest λ of the overhang
    i_max = int(np.argmax(np.where(np.ravel(br.rms) > 5, lam, -np.inf)))
    assert abs(folds[1] - lam[i_max]) < 2e-3
    assert 7.3 < folds[0] < 7.5


def test_regularised_gap_folds_agree_with_the_exact_ones():
    exact = sorted(p.value for p in _branch(Gap(1000.0, 10.0)).folds)
    smooth = hbcore.Nonlinearity("k*((x - g) + sqrt((x - g)**2 + eps**2))/2",
                                 params={"k": 1000.0, "g": 10.0, "eps": 1e-2})
    reg = sorted(p.value for p in _branch(smooth).folds)
    assert len(reg) == 2
    assert np.allclose(exact, reg, atol=5e-3)
