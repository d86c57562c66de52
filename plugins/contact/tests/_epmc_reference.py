"""An independent event-driven EPMC shooting of a chain with one Jenkins element on DOF 0.

Nothing of hbcore's flow is used: ``scipy.integrate.solve_ivp`` (DOP853, events) integrates the
piecewise-linear dynamics ``M q'' + (C − 2ξωM) q' + K q + e₀ f = 0`` with the Jenkins force
``f = kt(q₀ − s)`` while the slider sticks (``s' = 0``) and ``f = ±Fs`` while it slips
(``s' = q₀'``), and ``scipy.optimize.fsolve`` solves the EPMC equations posed differently from
hbcore's: the orbit starts *at* the slider's reversal (``q₀' = 0`` at a maximum of ``q₀``, the
slider just stuck at the limit: ``s = q₀ − Fs/kt``), so the unknowns are ``q(0)``, ``q'(0)``
without DOF 0, ω and ξ; the equations are the closure of ``(q, q')`` and the modal amplitude
``a² = (2/T)∫(q − q̄)ᵀM(q − q̄)dτ``, integrated as two extra ODE states (``∫q``, ``∫qᵀMq``).
Valid while the slider slips somewhere in the period (not in full stick).
"""

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve


class JenkinsChain:
    """``M q'' + C q' + K q + e₀ f_J = 0`` with a Jenkins element (kt, Fs) on DOF 0."""

    def __init__(self, M, C, K, kt, Fs):
        self.M, self.C, self.K = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (M, C, K))
        self.Minv = np.linalg.inv(self.M)
        self.kt, self.Fs = float(kt), float(Fs)
        self.n = self.M.shape[0]

    def rhs(self, mode, c):
        n, M = self.n, self.M
        Ce = self.C - c * M

        def f(t, z):
            q, v, s = z[:n], z[n:2 * n], z[2 * n]
            fj = self.kt * (q[0] - s) if mode == 0 else mode * self.Fs
            r = -Ce @ v - self.K @ q
            r[0] -= fj
            a = self.Minv @ r
            sd = 0.0 if mode == 0 else v[0]
            return np.concatenate([v, a, [sd], q, [q @ M @ q]])

        return f

    def period(self, y0, T, c, rtol=1e-12, atol=1e-13):
        """Integrate ``(q, q', s)`` and the quadratures over ``[0, T]`` from the reversal state."""
        n = self.n
        z = np.concatenate([y0, np.zeros(n + 1)])
        t, mode = 0.0, 0  # just stuck at the reversal
        for _ in range(200):
            if mode == 0:
                def ev_p(t, z):
                    return self.Fs - self.kt * (z[0] - z[2 * n])

                def ev_m(t, z):
                    return self.Fs + self.kt * (z[0] - z[2 * n])

                evs = [ev_p, ev_m]
            else:
                def ev_v(t, z, m=mode):
                    return m * z[n]

                evs = [ev_v]
            for e in evs:
                e.terminal, e.direction = True, -1
            sol = solve_ivp(self.rhs(mode, c), (t, T), z, method="DOP853", rtol=rtol, atol=atol, events=evs)
            hit = [(float(te[0]), k) for k, te in enumerate(sol.t_events) if te.size and te[0] > t + 1e-13 * T]
            if not hit:
                return sol.y[:, -1]
            te, k = min(hit)
            sol = solve_ivp(self.rhs(mode, c), (t, te), z, method="DOP853", rtol=rtol, atol=atol)
            t, z = te, sol.y[:, -1].copy()
            if mode == 0:
                mode = 1 if k == 0 else -1
            else:
                mode = 0
                z[2 * n] = z[0] - np.sign(z[0] - z[2 * n]) * self.Fs / self.kt
        raise RuntimeError("too many events")

    def _state(self, u):
        n = self.n
        q0 = u[:n]
        v0 = np.concatenate([[0.0], u[n:2 * n - 1]])
        return np.concatenate([q0, v0, [q0[0] - self.Fs / self.kt]])

    def equations(self, u, amplitude):
        n = self.n
        omega, xi = u[2 * n - 1], u[2 * n]
        T = 2 * np.pi / omega
        y0 = self._state(u)
        z = self.period(y0, T, 2 * xi * omega)
        qbar = z[2 * n + 1:3 * n + 1] / T
        a2 = 2 * (z[3 * n + 1] / T - qbar @ self.M @ qbar)
        return np.concatenate([z[:n] - y0[:n], z[n + 1:2 * n] - y0[n + 1:2 * n], [z[n]],
                               [np.sqrt(a2) - amplitude]])[: 2 * n + 1]

    def mode(self, amplitude, guess):
        """``(ω, ξ, q(0))`` of the EPMC orbit of modal amplitude ``amplitude``.

        ``guess``: ``(q(0) (n,), q'(0) without DOF 0 (n−1,), ω, ξ)`` flattened."""
        u, info, ier, msg = fsolve(self.equations, np.asarray(guess, dtype=float), args=(amplitude,),
                                   xtol=1e-13, full_output=True)
        r = np.max(np.abs(self.equations(u, amplitude)))
        if ier != 1 and r > 1e-11:
            raise RuntimeError(f"reference EPMC did not converge: {msg} (|R| = {r:.2e})")
        n = self.n
        return float(u[2 * n - 1]), float(u[2 * n]), u[:n]
