"""The flow's matrix exponentials (hbcore/orbit/expm.py) against scipy's ``expm``.

``Propagator`` serves ``expm(A·τ)`` of a segment matrix from its eigendecomposition, with the
first Taylor terms from ``A`` itself, free states integrated, and the Padé stack as fallback.
"""

import numpy as np
import pytest
import scipy.linalg

from hbcore.orbit.expm import Propagator, expm_batch


def _segment_matrix(rng, free=()):
    """A damped 2-DOF block, a sin/cos input at ω = 1.3 and a constant input, like the flow's ``Â``."""
    A = np.zeros((8, 8))
    A[:4, :4] = 0.5 * rng.normal(size=(4, 4)) - 0.3 * np.eye(4)
    A[4, 5], A[5, 4] = -1.3, 1.3
    A[:4, 4:7] = rng.normal(size=(4, 3))
    A[:4, 7] = rng.normal(size=4)  # the constant input ("1" never changes: its row stays zero)
    for i in free:  # a state nothing depends on (a slipping slider's position)
        A[:, i] = 0.0
        A[i, :4] = rng.normal(size=4) * (np.arange(4) != i)
    return A


@pytest.mark.parametrize("free", [(), (3,)])
def test_propagator_matches_scipy_expm(free):
    rng = np.random.default_rng(3)
    A = _segment_matrix(rng, free)
    P = Propagator(A)
    assert P.V is not None and list(P.free) == list(free)
    z0 = rng.normal(size=8)
    z0[6] = z0[7] = 1.0
    dts = np.array([0.0, 1e-9, 1e-3, 0.3, 2.0, 6.0])
    states = P.states(dts, z0)
    for dt, z in zip(dts, states):
        E = scipy.linalg.expm(A * dt)
        scale = np.max(np.abs(E))
        assert np.max(np.abs(P.matrix(dt) - E)) < 2e-14 * scale  # measured up to 5.3e-15 relative
        assert np.max(np.abs(z - E @ z0)) < 2e-14 * scale * np.max(np.abs(z0))  # measured 1.9e-15


def test_a_component_that_leaves_zero_tangentially_keeps_its_sign():
    """A graze: ``z_j(0) = 0`` and ``z_j'(0) = (A z0)_j = 0``, so ``z_j(τ) = (A²z0)_j τ²/2 + O(τ³)``.
    The first Taylor terms come from ``A`` itself: the tiny ``z_j`` is right relative to its own
    size (a plain ``V e^{Λτ} V⁻¹ z0`` leaves a round-off of ``ε·|z0|`` there, of either sign)."""
    rng = np.random.default_rng(4)
    A = _segment_matrix(rng)
    z0 = rng.normal(size=8)
    z0[6] = z0[7] = 1.0
    j = 1
    z0[j] = 0.0
    A[j, :] -= (A[j] @ z0) / (z0 @ z0) * z0  # (A z0)_j = 0 to round-off (kept in the series below)
    P = Propagator(A)
    powers = [z0]
    for _ in range(6):
        powers.append(A @ powers[-1])
    for dt in (1e-12, 1e-8, 1e-5):
        series = sum(p[j] * dt**k / np.prod(np.arange(1, k + 1)) for k, p in enumerate(powers) if k >= 1)
        assert abs(P.states([dt], z0)[0][j] - series) < 3e-15 * abs(series)  # measured 0 .. 3.4e-16


def test_a_defective_matrix_falls_back_to_the_pade_stack():
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])  # a Jordan block
    A[0, 0] = A[1, 1] = 1e-9  # and nearly so: eigenvectors with cond ~1e9
    P = Propagator(A)
    assert P.V is None
    z0 = np.array([1.0, -2.0, 0.5])
    for dt in (0.1, 3.0):
        E = scipy.linalg.expm(A * dt)
        assert np.max(np.abs(P.matrix(dt) - E)) < 2e-15 * np.max(np.abs(E))  # measured 2.0e-16
        assert np.max(np.abs(P.states([dt], z0)[0] - E @ z0)) < 6e-15 * np.max(np.abs(E @ z0))  # 6.5e-16
    assert np.array_equal(P.matrix(0.7), expm_batch(A[None] * 0.7)[0])
