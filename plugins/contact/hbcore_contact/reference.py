"""Time-domain references, written independently of harmonic balance.

:func:`jenkins_periodic` — event-driven integration of ``M q'' + C q' + K q + w f = p(τ)`` with
one Jenkins element ``f = kt·(wᵀq − y)`` (spring in series with a slider of limit ``Fs``):

* **stick**: the slider is fixed, ``y' = 0``; it leaves stick when ``|f|`` reaches ``Fs``
  (events ``f − Fs = 0`` rising, ``f + Fs = 0`` falling);
* **slip** at ``f = ±Fs``: the slider follows, ``y' = wᵀq'``; it sticks again when the
  coordinate velocity ``wᵀq'`` changes sign (event ``wᵀq' = 0``).

Each mode is a smooth linear ODE integrated by ``solve_ivp`` (DOP853) to its terminal event,
so no switch is smeared.  The periodic orbit is found by shooting on the period map of the
state ``(q, q', y)`` from a time where the orbit sticks (there the map is smooth), with a
finite-difference Jacobian (the state has only ``2n + 1`` entries).

:func:`rub_periodic` — ``solve_ivp`` of a system with a radial rub element (the penalty
``kn·(r − g)₊`` on ``r = |(dx, dy)|`` with Coulomb friction ``μ·N`` against the relative
tangential velocity, regularised as the element is), plain period marching plus shooting.
"""

import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ["PeriodicOrbit", "jenkins_periodic", "rub_periodic", "stick_section"]


@dataclass(frozen=True)
class PeriodicOrbit:
    """A periodic orbit sampled on the uniform grid ``τ_j = jT/K``.

    Attributes
    ----------
    tau : ndarray, shape (K,)
    q, v : ndarray, shape (n_dof, K)
    force : ndarray, shape (K,) or (m, K)
        Element force(s) along the orbit.
    success : bool
    residual : float
        ``max|P(z) − z|`` of the shooting at the end.
    n_newton : int
    time : float
        Wall time, s.
    """

    tau: np.ndarray
    q: np.ndarray
    v: np.ndarray
    force: np.ndarray
    success: bool
    residual: float
    n_newton: int
    time: float

    def rms(self):
        """RMS per DOF (mean included), shape (n_dof,)."""
        return np.sqrt(np.mean(self.q**2, axis=-1))


def _forcing(forcing, omega):
    terms = [(float(k), np.asarray(a, dtype=float), np.sin) for k, a in forcing.get("sin", {}).items()]
    terms += [(float(k), np.asarray(a, dtype=float), np.cos) for k, a in forcing.get("cos", {}).items()]
    const = np.asarray(forcing.get("const", 0.0), dtype=float)

    def p(t):
        out = const + 0.0
        for k, a, fn in terms:
            out = out + a * fn(k * omega * t)
        return out

    return p


class _JenkinsOrbit:
    def __init__(self, M, C, K, forcing, omega, w, kt, Fs, rtol, atol):
        self.Minv = np.linalg.inv(np.asarray(M, dtype=float))
        self.C = np.asarray(C, dtype=float)
        self.K = np.asarray(K, dtype=float)
        self.n = self.K.shape[0]
        self.p = _forcing(forcing, omega)
        self.T = 2 * np.pi / omega
        self.w = np.asarray(w, dtype=float)
        self.kt, self.Fs = float(kt), float(Fs)
        self.rtol, self.atol = rtol, atol

    def force(self, z):
        n = self.n
        return self.kt * (self.w @ z[:n] - z[2 * n])

    def rhs(self, mode):
        n, w = self.n, self.w

        def f(t, z):
            q, v = z[:n], z[n:2 * n]
            fe = self.kt * (w @ q - z[2 * n]) if mode == 0 else mode * self.Fs
            a = self.Minv @ (self.p(t) - self.C @ v - self.K @ q - w * fe)
            return np.concatenate([v, a, [0.0 if mode == 0 else w @ v]])

        return f

    def events(self, mode):
        n, w = self.n, self.w
        if mode == 0:
            up = lambda t, z: self.force(z) - self.Fs  # noqa: E731
            dn = lambda t, z: self.force(z) + self.Fs  # noqa: E731
            up.terminal, up.direction = True, 1
            dn.terminal, dn.direction = True, -1
            return [up, dn], [1, -1]
        rev = lambda t, z: w @ z[n:2 * n]  # noqa: E731
        rev.terminal, rev.direction = True, -mode
        return [rev], [0]

    def run(self, z0, t0, t1, t_eval=None, mode=None):
        """Integrate from t0 to t1; returns (z(t1), samples at t_eval (2n+1, m), forces, modes)."""
        z = np.array(z0, dtype=float)
        f0 = self.force(z)
        if mode is None:
            mode = 0 if abs(f0) < self.Fs else int(np.sign(f0))
        t = t0
        ts, zs, fs = [], [], []
        n_events = 0
        while t < t1 - 1e-15 * self.T:
            evs, nxt = self.events(mode)
            te = None if t_eval is None else t_eval[(t_eval >= t) & (t_eval <= t1)]
            sol = solve_ivp(self.rhs(mode), (t, t1), z, method="DOP853", rtol=self.rtol, atol=self.atol,
                            events=evs, dense_output=True)
            if not sol.success:
                raise RuntimeError(f"jenkins reference: solve_ivp failed: {sol.message}")
            t_end = sol.t[-1]
            if te is not None and te.size:
                te = te[te <= t_end]
                if te.size:
                    zz = sol.sol(te)
                    ts.append(te)
                    zs.append(zz)
                    fe = self.kt * (self.w @ zz[:self.n] - zz[2 * self.n]) if mode == 0 else np.full(te.size, mode * self.Fs)
                    fs.append(fe)
                    t_eval = t_eval[t_eval > t_end]
            z = sol.y[:, -1].copy()
            t = t_end
            if sol.status == 1:  # an event ended the mode
                hit = [i for i, e in enumerate(sol.t_events) if e.size]
                mode = nxt[hit[0]]
                n_events += 1
                if mode == 0:  # stick: freeze the slider where the force is ±Fs
                    pass
                else:  # slip: keep y consistent with f = ±Fs exactly
                    z[2 * self.n] = self.w @ z[:self.n] - mode * self.Fs / self.kt
                if n_events > 10000:
                    raise RuntimeError("jenkins reference: more than 10000 switches in one run (chattering).")
        if ts:
            return z, np.concatenate(ts), np.concatenate(zs, axis=1), np.concatenate(fs), mode
        return z, None, None, None, mode



def _shoot(period_map, perturbed_map, z, tol, max_newton):
    """Newton on ``P(z) − z = 0`` with a forward-difference Jacobian of the period map.

    ``period_map`` gives ``P(z)`` at the iterate, ``perturbed_map`` at the perturbed states.
    Returns ``(z, converged, max|P(z) − z|, iterations)``; converged when the residual is at most
    ``tol·(1 + max|z₀|)``.
    """
    ok, res, it = False, np.inf, 0
    scale = 1.0 + np.max(np.abs(z))
    for it in range(1, max_newton + 1):
        Pz = period_map(z)
        r = Pz - z
        res = float(np.max(np.abs(r)))
        if res <= tol * scale:
            ok = True
            break
        J = np.empty((z.size, z.size))
        for j in range(z.size):
            h = 1e-7 * (1.0 + abs(z[j]))
            e = np.zeros(z.size)
            e[j] = h
            J[:, j] = (perturbed_map(z + e) - Pz) / h
        z = z - np.linalg.solve(J - np.eye(z.size), r)
    return z, ok, res, it

def stick_section(sticking):
    """Index of the middle of the longest run of ``True`` in the cyclic boolean samples ``sticking``.

    The shooting section of :func:`jenkins_periodic` must lie well inside a stick interval (the
    period map is smooth there); the middle of the list of sticking samples can fall next to a
    switch when the slider sticks twice a period.  Returns 0 when it never sticks.
    """
    s = np.asarray(sticking, dtype=bool)
    K = s.size
    if not s.any():
        return 0
    if s.all():
        return K // 2
    start = int(np.argmin(s))  # a slipping sample: runs do not wrap from here
    best, best_len, run, run_start = 0, 0, 0, 0
    for i in range(1, K + 1):
        k = (start + i) % K
        if s[k]:
            if run == 0:
                run_start = i
            run += 1
            if run > best_len:
                best_len, best = run, run_start
        else:
            run = 0
    return int((start + best + (best_len - 1) // 2) % K)


def jenkins_periodic(M, C, K, forcing, omega, direction, stiffness, slip_force, *, start, t_start=0.0,
                     n_samples=1024, transient_periods=3, tol=1e-10, max_newton=15, rtol=1e-11, atol=1e-13):
    """Periodic orbit of a linear system with one Jenkins element, by event-driven shooting.

    Parameters
    ----------
    M, C, K : array_like, shape (n, n)
    forcing : dict
        ``{"cos": {order: vector}, "sin": {...}, "const": vector}`` as :class:`hbcore.System`.
    omega : float
    direction : array_like, shape (n,)
        ``w``: the element acts on ``wᵀq`` with force ``w·f``.
    stiffness, slip_force : float
    start : tuple ``(q, v, f)``
        A guess of the state at ``t_start`` (e.g. from a harmonic-balance solution), preferably
        at a time where the slider sticks (``|f| < Fs``).
    t_start : float
        Time of the Poincaré section.
    n_samples : int
        Output samples over the period ``τ_j = jT/K``.

    Returns
    -------
    PeriodicOrbit
    """
    t_wall = time.perf_counter()
    orb = _JenkinsOrbit(M, C, K, forcing, omega, direction, stiffness, slip_force, rtol, atol)
    n = orb.n
    q0, v0, f0 = start
    f0 = float(np.clip(f0, -0.999 * orb.Fs, 0.999 * orb.Fs))
    z = np.concatenate([np.asarray(q0, float), np.asarray(v0, float), [orb.w @ np.asarray(q0, float) - f0 / orb.kt]])
    T = orb.T
    t0 = float(t_start)
    for _ in range(transient_periods):
        z = orb.run(z, t0, t0 + T)[0]
    # The unperturbed state may start inside stick (mode 0); perturbed states let the run decide.
    z, ok, res, it = _shoot(lambda y: orb.run(y, t0, t0 + T, mode=0 if abs(orb.force(y)) < orb.Fs else None)[0],
                            lambda y: orb.run(y, t0, t0 + T)[0], z, tol, max_newton)
    tau = np.arange(n_samples) * T / n_samples
    shifted = np.where(tau >= t0, tau, tau + T)
    order = np.argsort(shifted)
    _, ts, zs, fs, _ = orb.run(z, t0, t0 + T * (1 + 1e-12), t_eval=np.sort(shifted))
    back = np.empty_like(order)
    back[order] = np.arange(n_samples)
    zs = zs[:, back]
    fs = fs[back]
    return PeriodicOrbit(tau, zs[:n], zs[n:2 * n], fs, ok, res, it, time.perf_counter() - t_wall)


def rub_periodic(M, C, K, forcing, omega, force_fn, *, start, n_samples=1024, transient_periods=50, tol=1e-9,
                 max_newton=15, rtol=1e-10, atol=1e-12):
    """Periodic orbit of ``M q'' + C q' + K q + g(q, q') = p(τ)`` by period marching plus shooting.

    Parameters
    ----------
    force_fn : callable ``force_fn(q, v) -> ndarray (n,)``
        The nonlinear force on the DOFs (here the radial rub, written directly in x, y).
    start : tuple ``(q, v)``
        Initial state at τ = 0.

    Returns
    -------
    PeriodicOrbit
    """
    t_wall = time.perf_counter()
    Minv = np.linalg.inv(np.asarray(M, float))
    C = np.asarray(C, float)
    K = np.asarray(K, float)
    n = K.shape[0]
    p = _forcing(forcing, omega)
    T = 2 * np.pi / omega

    def rhs(t, z):
        q, v = z[:n], z[n:]
        return np.concatenate([v, Minv @ (p(t) - C @ v - K @ q - force_fn(q, v))])

    def period(z, t_eval=None):
        sol = solve_ivp(rhs, (0.0, T), z, method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval)
        if not sol.success:
            raise RuntimeError(f"rub reference: solve_ivp failed: {sol.message}")
        return sol

    z = np.concatenate([np.asarray(start[0], float), np.asarray(start[1], float)])
    for _ in range(transient_periods):
        z = period(z).y[:, -1]
    end_state = lambda y: period(y).y[:, -1]  # noqa: E731
    z, ok, res, it = _shoot(end_state, end_state, z, tol, max_newton)
    tau = np.arange(n_samples) * T / n_samples
    sol = period(z, t_eval=tau)
    q, v = sol.y[:n], sol.y[n:]
    forces = np.stack([force_fn(q[:, j], v[:, j]) for j in range(n_samples)], axis=1)
    return PeriodicOrbit(tau, q, v, forces, ok, res, it, time.perf_counter() - t_wall)
