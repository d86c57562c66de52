"""Maxwell element: a spring in series with a dashpot (linear viscoelasticity, with memory)::

              k           c
     x ──/\\/\\/\\/──[═══|── ground        f = k·(x − u) = c·u',   i.e.   f' = k·x' − (k/c)·f

Its force depends on the velocity history, ``f(τ) = ∫ k·e^{−(k/c)(τ−s)} x'(s) ds``, so it is an
element with internal state (the force itself, or the dashpot's position ``u``).  Settled under
``x = Re(X e^{iωτ})`` it is a complex stiffness::

    f = H(iω)·x,   H(iω) = k·iωc/(k + iωc),   i.e.  f = G(iω)·x',  G(iω) = k·c/(k + iωc).

Harmonic balance: the settled periodic force of the sampled velocity is exact harmonic by
harmonic (one FFT), and the consistent tangent is the circulant ``∂f/∂x'`` (``tangent_v``).
Time domain (:func:`hbcore.refine`, :func:`hbcore.simulate`, Hill with the internal state): the
hybrid law :class:`MaxwellLaw` (one state ``σ = f``, one mode, no guards).
"""

import numpy as np
import scipy.fft

import hbcore

from .jenkins import _direction, _positive

__all__ = ["Maxwell", "MaxwellLaw", "CirculantTangent"]


class CirculantTangent:
    """A (K, K) circulant operator given by its ``rfft`` multipliers (``shape`` and ``@`` only)."""

    def __init__(self, multipliers, K):
        self.multipliers = np.asarray(multipliers, dtype=complex)
        self.K = int(K)
        self.shape = (self.K, self.K)

    def __matmul__(self, M):
        M = np.asarray(M, dtype=float)
        mult = self.multipliers if M.ndim == 1 else self.multipliers[:, None]
        return scipy.fft.irfft(mult * scipy.fft.rfft(M, axis=0), n=self.K, axis=0)

    def toarray(self):
        return self @ np.eye(self.K)


class Maxwell(hbcore.HystereticElement):
    """Spring ``k`` in series with a dashpot ``c`` (see the module docstring).

    Parameters
    ----------
    stiffness : float
        ``k > 0``.
    damping : float
        ``c > 0``.
    direction : array_like, optional
    name : str, optional

    Notes
    -----
    :meth:`evaluate` needs samples uniform over one response period (the AFT grid, any count);
    a non-uniform grid (the monodromy method's Gauss points) is refused with a clear error: use
    Hill's method, which linearises the element with its state exactly.
    """

    time_varying = False

    def __init__(self, stiffness, damping, *, direction=None, name=None):
        self.stiffness = _positive("stiffness", stiffness)
        self.damping = _positive("damping", damping)
        self.direction = _direction(direction)
        self.name = name or "maxwell"

    def relaxation(self, omega):
        """``G(iω) = k·c/(k + iωc)`` (the force per unit velocity at angular frequency ω)."""
        omega = np.asarray(omega, dtype=float)
        return self.stiffness * self.damping / (self.stiffness + 1j * omega * self.damping)

    def complex_stiffness(self, omega):
        """``H(iω) = k·iωc/(k + iωc)``."""
        return 1j * np.asarray(omega, dtype=float) * self.relaxation(omega)

    def _spectrum(self, grid, K):
        tau = np.asarray(grid.tau, dtype=float)
        T = 2 * np.pi * grid.subharmonic / grid.omega
        if grid.key is None and K > 1:
            dt = np.diff(tau)
            if not np.allclose(dt, T / K, rtol=1e-9, atol=0):
                raise hbcore.EvaluationError(
                    f"{self!r}: evaluate needs samples uniform over one response period (the AFT grid); got "
                    f"{K} non-uniform times (the monodromy method's Gauss points?). Use stability='hill', "
                    "which linearises the element with its internal state exactly."
                )
        w = 2 * np.pi / T * np.arange(K // 2 + 1)
        return self.relaxation(w)

    def evaluate(self, x, v, grid, balance=None):
        v = np.asarray(v, dtype=float)
        K = v.size
        G = CirculantTangent(self._spectrum(grid, K), K)
        return hbcore.ElementForces(force=G @ v, tangent_v=G)

    def events(self):
        """The hybrid law (state ``σ = f``) for refine, simulate and Hill."""
        return MaxwellLaw(self.stiffness, self.damping, self.direction)

    def __repr__(self):
        return f"<Maxwell k={self.stiffness} c={self.damping}>"


class MaxwellLaw(hbcore.StatefulLaw):
    """``f = σ``, ``σ' = k·x' − (k/c)·σ``: one state, one mode, no guards."""

    n_states = 1
    switching = False

    def __init__(self, stiffness, damping, direction=None):
        self.k, self.c = float(stiffness), float(damping)
        self.direction = direction

    def initial_modes(self, x, v, s, tau, omega):
        return (0,)

    def force(self, mode, x, v, s, tau, omega):
        return float(s[0]), 0.0, 0.0, np.ones(1)

    def rate(self, mode, x, v, s, tau, omega):
        r = self.k / self.c
        return np.array([self.k * v - r * s[0]]), np.zeros(1), np.array([self.k]), np.array([[-r]])

    def guards(self, mode):
        return []

    def guard(self, mode, key, x, v, s, tau, omega):
        raise KeyError(key)

    def transition(self, mode, key, x, v, s, tau, omega):
        raise KeyError(key)

    def seed(self, x, v, grid):
        return self.orbit(x, v, grid)[0][:, 0]

    def orbit(self, x, v, grid):
        el = Maxwell(self.k, self.c)
        v = np.asarray(v, dtype=float)
        f = el.evaluate(x, v, grid).force
        return f[None, :], np.zeros((1, v.size), dtype=int)
