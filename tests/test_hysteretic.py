"""Elements with internal state (HystereticElement): consistent tangent, settling, solve paths.

The element here is a Jenkins slider written through the generic per-sample route
(`HystereticElement.march_periodic`), so the core is tested without any plugin; the exact,
vectorised Jenkins of `plugins/contact` is checked against it.
"""

import numpy as np
import pytest

import hbcore


class MarchedJenkins(hbcore.HystereticElement):
    """Spring kt in series with a slider of limit Fs; state: the slider position y."""

    def __init__(self, kt, fs, direction=None, max_periods=50):
        self.kt, self.fs = float(kt), float(fs)
        self.direction = None if direction is None else np.asarray(direction, float)
        self.max_periods = max_periods

    def step(self, s, k, xk, vk):
        r = self.fs / self.kt
        y = s[0]
        lo, hi = xk - r, xk + r
        inside = lo <= y <= hi
        y_new = min(max(y, lo), hi)
        S = 1.0 if inside else 0.0
        return (np.array([y_new]), self.kt * (xk - y_new), [[S]], [1.0 - S], [0.0],
                [-self.kt * S], self.kt * S, 0.0)

    def evaluate(self, x, v, grid, balance=None):
        m = self.march_periodic(self.step, [0.0], x, v, max_periods=self.max_periods)
        return hbcore.ElementForces(force=m.force, d_x=m.d_x, tangent_x=m.tangent_x)


class Drifting(hbcore.HystereticElement):
    """A state that never repeats: s grows by 1e-3 a sample."""

    def evaluate(self, x, v, grid, balance=None):
        def step(s, k, xk, vk):
            return s + 1e-3, 0.0, [[1.0]], [0.0], [0.0], [0.0], 0.0, 0.0

        m = self.march_periodic(step, [0.0], x, v, max_periods=5)
        assert not m.settled and m.n_periods == 5
        return hbcore.ElementForces(force=m.force, d_x=m.d_x, tangent_x=m.tangent_x)


def _system(element, F=10.0):
    M = np.diag([0.02, 1.0])
    K = np.array([[40.0, -40.0], [-40.0, 640.0]])
    return hbcore.System(mass=M, damping=0.002 * K, stiffness=K, forcing={"cos": {1: np.array([0.0, F])}},
                         nonlinearities=[element])


def _fd_jacobian(problem, a, omega, h=1e-7):
    J = np.empty((a.size, a.size))
    for j in range(a.size):
        e = np.zeros(a.size)
        e[j] = h
        J[:, j] = (problem.residual(a + e, omega) - problem.residual(a - e, omega)) / (2 * h)
    return J


def test_march_tangent_matches_finite_differences():
    el = MarchedJenkins(200.0, 5.0)
    K = 64
    t = 2 * np.pi * np.arange(K) / K
    x = 0.1 * np.cos(t) + 0.03 * np.sin(2 * t)
    m = el.march_periodic(el.step, [0.0], x, None)
    assert isinstance(m, hbcore.PeriodicMarch) and m.settled
    assert m.force.shape == (K,) and m.n_periods >= 2  # a settled state repeats: at least two periods
    h = 1e-7
    fd = np.empty((K, K))
    for j in range(K):
        e = np.zeros(K)
        e[j] = h
        fd[:, j] = (el.march_periodic(el.step, [0.0], x + e, None).force
                    - el.march_periodic(el.step, [0.0], x - e, None).force) / (2 * h)
    # the slider slips (amplitude 0.1 > Fs/kt = 0.025): a unique periodic state, exact tangent
    assert np.max(np.abs(fd - m.tangent_x)) < 5e-10 * el.kt  # measured 5e-11 kt
    assert np.array_equal(np.diag(m.tangent_x), m.d_x)      # stick: kt, slip: 0
    # ... and the memory: each stick sample depends on the sample where the slider last slipped
    assert np.max(np.abs(m.tangent_x - np.diag(m.d_x))) == pytest.approx(el.kt)


def test_hb_jacobian_with_state_matches_finite_differences():
    el = MarchedJenkins(200.0, 5.0, direction=[1.0, 0.0])
    basis = hbcore.FourierBasis(3, n_samples=64)
    problem = hbcore.HBProblem(_system(el), basis)
    sol = hbcore.solve(_system(el), 25.0, basis)
    assert sol.success
    a = sol.coefficients.ravel() + 1e-3 * np.random.default_rng(0).standard_normal(sol.coefficients.size)
    J = problem.jacobian(a, 25.0)
    fd = _fd_jacobian(problem, a, 25.0)
    assert np.max(np.abs(J - fd)) < 2e-11 * np.max(np.abs(J))  # measured 1.9e-12 relative
    # ∂R/∂Ω: the law is rate independent, so only the linear part moves with Ω
    h = 1e-6
    dO = (problem.residual(a, 25.0 + h) - problem.residual(a, 25.0 - h)) / (2 * h)
    assert np.max(np.abs(problem.domega(a, 25.0) - dO)) < 1e-8 * np.max(np.abs(dO))  # measured 8.7e-10 relative


def test_state_that_never_settles_is_a_status_not_a_hang():
    sys1 = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"cos": {1: 1.0}},
                         nonlinearities=[Drifting()])
    sol = hbcore.solve(sys1, 1.0, hbcore.FourierBasis(2, n_samples=16))
    assert not sol.success and sol.status == "NONFINITE"


def test_simulate_refuses_an_element_with_state_by_name():
    el = MarchedJenkins(200.0, 5.0, direction=[1.0, 0.0])
    with pytest.raises(hbcore.DeclarationError, match=r"MarchedJenkins.*no time-domain law"):
        hbcore.simulate(_system(el), 25.0)
