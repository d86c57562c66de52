"""The hybrid time-domain law of parallel Jenkins sliders (Jenkins, Iwan) for event-driven use.

Harmonic balance evaluates a slider through the exact periodic play operator (:mod:`.play`);
:func:`hbcore.refine` and :func:`hbcore.simulate` need the slider as a *hybrid* law instead
(:class:`hbcore.StatefulLaw`): the state is the slider positions ``y_i``, each in a mode::

    stick (0):   f_i = k_i·(x − y_i),  y_i' = 0;   leaves when ±k_i(x − y_i) rises to φ_i
                 (guard h = φ_i ∓ k_i(x − y_i) falling through 0)  ->  slip ±1
    slip (±1):   f_i = ±φ_i,           y_i' = x';  sticks when x' reverses
                 (guard h = ±x' falling through 0)  ->  stick, reset y_i = x ∓ φ_i/k_i

The reset at the stick entry puts the slider exactly where the force equals the limit, so a
perturbation of ``y_i`` made while it slips is forgotten (the slip force does not depend on it);
its saltation matrix has the row ``δy_i⁺ = δx``.  The limits are constant (a prescribed normal
load ``N(φ)`` would make the slip-to-stick guard depend on ``N'``: not provided).
"""

import numpy as np

import hbcore

from .play import periodic_play

__all__ = ["SliderLaw"]


class SliderLaw(hbcore.StatefulLaw):
    """``n`` Jenkins sliders in parallel on one coordinate (stiffnesses ``k_i``, limits ``φ_i``).

    Parameters
    ----------
    stiffness : array_like, shape (n,)
    limits : array_like, shape (n,)
    direction : ndarray or None
    """

    #: stick: f = k(x − s), s' = 0; slip: f = ±φ, s' = x'; guards φ ∓ k(x − s) and ±x' falling
    affine = True

    def __init__(self, stiffness, limits, direction=None):
        self.k = np.atleast_1d(np.asarray(stiffness, dtype=float))
        self.F = np.broadcast_to(np.atleast_1d(np.asarray(limits, dtype=float)), self.k.shape).copy()
        self.direction = direction
        self.n_states = self.k.size

    def initial_modes(self, x, v, s, tau, omega):
        f = self.k * (x - s)
        at_limit = np.abs(f) >= self.F * (1.0 - 1e-10)
        slip = at_limit & (np.sign(f) * v > 0)
        return tuple(int(np.sign(f[i])) if slip[i] else 0 for i in range(self.n_states))

    def force(self, mode, x, v, s, tau, omega):
        m = np.asarray(mode)
        stick = m == 0
        f = float(np.sum(np.where(stick, self.k * (x - s), m * self.F)))
        return f, float(self.k[stick].sum()), 0.0, np.where(stick, -self.k, 0.0)

    def rate(self, mode, x, v, s, tau, omega):
        slip = (np.asarray(mode) != 0).astype(float)
        return slip * v, np.zeros(self.n_states), slip, np.zeros((self.n_states, self.n_states))

    def guards(self, mode):
        out = []
        for i, m in enumerate(mode):
            if m == 0:
                out += [(("exit", i, 1), -1), (("exit", i, -1), -1)]
            else:
                out.append((("reverse", i, m), -1))
        return out

    def guard(self, mode, key, x, v, s, tau, omega):
        kind, i, side = key
        hs = np.zeros(self.n_states)
        if kind == "exit":
            hs[i] = side * self.k[i]
            return float(self.F[i] - side * self.k[i] * (x - s[i])), -side * float(self.k[i]), 0.0, hs, 0.0
        return float(side * v), 0.0, float(side), hs, 0.0

    def transition(self, mode, key, x, v, s, tau, omega):
        kind, i, side = key
        new = list(mode)
        s_new = np.array(s, dtype=float)
        Rx = np.zeros(self.n_states)
        Rs = np.eye(self.n_states)
        if kind == "exit":
            new[i] = side
        else:  # stick where the force equals the limit: the slip-time position is forgotten
            new[i] = 0
            s_new[i] = x - side * self.F[i] / self.k[i]
            Rx[i], Rs[i, i] = 1.0, 0.0
        return tuple(new), s_new, Rx, np.zeros(self.n_states), Rs

    def seed(self, x, v, grid):
        x = np.asarray(x, dtype=float)
        st = periodic_play(np.broadcast_to(x, (self.n_states, x.size)), (self.F / self.k)[:, None])
        return np.asarray(st.y)[:, 0]
