"""Coulomb friction ``T_f = r·μs·sgn(θ')·N(τ)`` (paper Eqs. (2)-(3b)) as hbcore elements.

Two laws, both selectable by name (registry ``elements``):

``exact`` — :class:`ExactCoulomb` (default)
    The set-valued law, stick enforced, no ε: a velocity-level dynamic Lagrangian (DLFT)
    projection.  At the AFT samples, with ``B(τ)`` the balance force of the rest of the system
    (forcing minus inertia, damping and stiffness, supplied by the core because
    ``uses_balance_force = True``)::

        λ(τ) = clip(B(τ) + εp·θ'(τ), −F(τ), F(τ)),      F = r·μs·N₊(τ)

    Where the prediction ``B + εp θ'`` lies inside the friction cone, the contact sticks and
    ``λ`` transmits whatever is needed (``∂λ/∂B = 1``, ``∂λ/∂θ' = εp``); outside, it slips
    at the limit (both derivatives 0).  At a converged HB solution the first ``Nh`` harmonics of
    ``λ − B`` vanish, so ``εp θ'`` only survives in the truncated tail: εp is a numerical penalty
    (a Newton metric), not a physical parameter.  Default ``εp = 10``: over εp = 1, 3, 10 the
    converged θ_rms moves by less than the truncation error of the harmonic count, and 10 was
    the most accurate against the exact reference on the paper's cases
    (``docs/reference_plugin.md`` gives the numbers).
``regularized`` — :func:`regularized_coulomb`
    The smooth law ``r·μs·N(τ)·tanh(θ'/(ε·V))`` through the symbolic product path
    :meth:`hbcore.Nonlinearity.product` (``u = 1``, ``v = tanh``, ``q = N``), with ε relative to the
    velocity amplitude ``V(Ω) = Tp·Ω/|1 − Ω² + 2iζΩ|`` of the frictionless response (a closed-form,
    smooth scale valid over the whole sweep).  Converges to the exact law as ε → 0 but
    needs more Newton steps as ε shrinks.

Normal loads (:mod:`hbcore_coulomb_pwm.loads`): a negative truncated series is clipped to
``N₊ = max(N, 0)`` by default (loss of contact: no friction; see the loads module); the exact
rectangular pulse is sampled by *cell averages* on the AFT grid (no Gibbs overshoot).
"""

import numpy as np

import hbcore

from . import loads as _loads

__all__ = ["ExactCoulomb", "regularized_coulomb", "LoadSampler", "DEFAULT_PENALTY", "DEFAULT_EPS"]

#: Default DLFT penalty εp (see the module docstring).
DEFAULT_PENALTY = 10.0
#: Default relative regularisation ε of the tanh law.
DEFAULT_EPS = 1e-3

_TWO_PI = 2.0 * np.pi


class LoadSampler:
    """Samples a normal load ``N(φ)`` at load phases, with an optional delay ``τg`` in time.

    On a full uniform grid of ``K`` phases (the AFT grid) an exact pulse is cell-averaged over
    cells of width ``2π/K``; anywhere else it is evaluated pointwise.  Fourier loads are
    evaluated pointwise (clipped or raw as the load says).

    Parameters
    ----------
    load : loads.FourierLoad, loads.RectangularPulse or float
        A float is a constant load.
    """

    def __init__(self, load):
        if isinstance(load, (int, float, np.integer, np.floating)) and not isinstance(load, bool):
            if load < 0:
                raise ValueError(f"a constant normal load must be >= 0, got {load!r}.")
            load = _loads.FourierLoad([float(load)])
        if not isinstance(load, (_loads.FourierLoad, _loads.RectangularPulse)):
            raise TypeError(
                f"`load` must be a loads.FourierLoad, loads.RectangularPulse or a float, got {type(load).__name__}."
            )
        self.load = load
        self.kappa = int(getattr(load, "kappa", 1))

    def __call__(self, phi):
        phi = np.asarray(phi, dtype=float)
        if isinstance(self.load, _loads.RectangularPulse):
            k = phi.size
            if phi.ndim == 1 and k >= 8:
                expected = _TWO_PI * np.arange(k) / k
                if np.allclose(np.mod(phi, _TWO_PI), expected, atol=1e-9):
                    return self.load.cell_average(phi, _TWO_PI / k)
            return self.load.value(phi)
        return self.load.value(phi)

    def __repr__(self):
        return f"LoadSampler({self.load!r})"


class ExactCoulomb(hbcore.Element):
    """Set-valued Coulomb friction by a velocity-level DLFT projection (see module docstring).

    Parameters
    ----------
    load : loads.FourierLoad, loads.RectangularPulse or float
        Normal load ``N``.
    r_mu : float
        ``r·μs >= 0``.
    penalty : float
        DLFT penalty ``εp > 0`` (default :data:`DEFAULT_PENALTY`).
    direction : array_like, optional
        Force direction for multi-DOF systems.
    """

    uses_balance_force = True
    name = "exact"

    def __init__(self, load, *, r_mu=1.0, penalty=DEFAULT_PENALTY, direction=None):
        self.sampler = LoadSampler(load)
        self.kappa = self.sampler.kappa
        r_mu = float(r_mu)
        if not np.isfinite(r_mu) or r_mu < 0:
            raise ValueError(f"`r_mu` must be a finite number >= 0, got {r_mu!r}.")
        penalty = float(penalty)
        if not np.isfinite(penalty) or penalty <= 0:
            raise ValueError(f"`penalty` must be a finite number > 0, got {penalty!r}.")
        self.r_mu = r_mu
        self.penalty = penalty
        self.direction = None if direction is None else np.asarray(direction, dtype=float)
        self._cache = {}
        self._bounds = {}

    @property
    def time_varying(self):
        """``False`` under a constant load: the law is then autonomous (nonlinear modes, cycles)."""
        load = self.sampler.load
        return not (isinstance(load, _loads.FourierLoad) and load.n_harmonics == 0)

    def limit(self, grid):
        """Friction limit ``F = r·μs·N₊`` at the samples of ``grid``, shape (K,)."""
        if grid.key is not None and grid.key in self._cache:
            return self._cache[grid.key]
        F = self.r_mu * self.sampler(grid.load_phase(self.kappa))
        if grid.key is not None:
            self._cache[grid.key] = F
        return F

    def evaluate(self, x, v, grid, balance=None):
        if balance is None:
            raise hbcore.DeclarationError(
                "ExactCoulomb needs the balance force (harmonic balance only); integrate in time with "
                "hbcore_coulomb_pwm.reference.solve_periodic or use friction='regularized'."
            )
        bounds = self._bounds.get(grid.key) if grid.key is not None else None
        if bounds is None:  # (F, −F), cached with F on the AFT grid
            F = self.limit(grid)
            bounds = (F, -F)
            if grid.key is not None:
                self._bounds[grid.key] = bounds
        F, neg = bounds
        pred = balance + self.penalty * v
        lam = np.maximum(pred, neg)  # np.clip's wrapper costs ~3x on these sizes
        np.minimum(lam, F, out=lam)
        inside = (np.abs(pred) < F).astype(float)
        return hbcore.ElementForces(lam, d_v=self.penalty * inside, d_balance=inside)

    def time_domain(self):
        return None

    def events(self):
        """The set-valued law for event-driven integration: ``f± = ±F(τ)``, ``F = r·μs·N₊(τ)``.

        Time breaks are the pulse edges (exact pulse) or the zeros of a clipped series (where
        ``N₊`` has a kink); the bandwidth is the series' highest harmonic.
        """
        if getattr(self, "_switching", None) is None:
            self._switching = hbcore.CoulombSwitching(
                self._limit_at, direction=self.direction, breaks=self._breaks, bandwidth=self._bandwidth,
                vectorized=True, piecewise_constant=self._piecewise_constant(),
                harmonics=self._limit_harmonics if self._series_load() else None)
        return self._switching

    def _series_load(self):
        load = self.sampler.load
        return isinstance(load, _loads.FourierLoad) and load.n_harmonics > 0

    def _limit_harmonics(self, tau, omega):
        """``F = r·μs·N₊`` on the piece of ``τ`` as a series: the load's own (``N`` > 0 there) or
        zero (a clipped piece); the pieces are cut at the zeros of ``N`` (:meth:`_breaks`)."""
        load = self.sampler.load
        k = np.arange(1, load.n_harmonics + 1)
        d = np.asarray(load.d, dtype=float)
        if load.clip and float(load.raw(np.array([omega * tau / self.kappa]))[0]) <= 0.0:
            return 0.0, k * (omega / self.kappa), np.zeros(k.size), np.zeros(k.size)
        return self.r_mu * float(d[0]), k * (omega / self.kappa), self.r_mu * d[1::2], self.r_mu * d[2::2]

    def _piecewise_constant(self):
        load = self.sampler.load
        return isinstance(load, _loads.RectangularPulse) or (isinstance(load, _loads.FourierLoad)
                                                             and load.n_harmonics == 0)

    def _limit_at(self, tau, omega):
        """``F(τ)`` at one instant (a float; the integrator's right-hand side) or at an array of them."""
        load = self.sampler.load
        if np.ndim(tau):
            return self.r_mu * np.asarray(load.value(np.asarray(tau, dtype=float) * omega / self.kappa), dtype=float)
        phase = omega * tau / self.kappa
        if isinstance(load, _loads.FourierLoad):
            # scalar arithmetic, no temporary arrays beyond the harmonics
            d = load.d
            if load.n_harmonics == 0:
                val = float(d[0])
            else:
                k = np.arange(1, load.n_harmonics + 1) * phase
                val = float(d[0] + np.dot(d[1::2], np.sin(k)) + np.dot(d[2::2], np.cos(k)))
            return self.r_mu * (max(val, 0.0) if load.clip else val)
        return self.r_mu * float(load.value(np.array([phase]))[0])

    def _bandwidth(self, omega):
        load = self.sampler.load
        return getattr(load, "n_harmonics", 0) * omega / self.kappa

    def _breaks(self, omega, period):
        load = self.sampler.load
        load_period = _TWO_PI * self.kappa / omega
        n_rep = int(round(period / load_period))
        if isinstance(load, _loads.RectangularPulse):
            base = load.edge_times(omega)
        elif isinstance(load, _loads.FourierLoad) and load.clip and load.n_harmonics:
            # the zeros in phase do not depend on Ω: found once an element (every refine of a sweep asks)
            if getattr(self, "_phase_zeros", None) is None:
                self._phase_zeros = _sign_changes(lambda ph: load.raw(ph), 64 * load.n_harmonics)
            base = self._phase_zeros * self.kappa / omega
        else:
            base = np.zeros(0)
        return np.concatenate([base + k * load_period for k in range(n_rep)]) if base.size else base

    def __repr__(self):
        return f"<ExactCoulomb r_mu={self.r_mu} penalty={self.penalty} load={self.sampler.load!r}>"


def _sign_changes(fun, n):
    """Phases in [0, 2π) where the periodic ``fun`` changes sign (bracketed on n points, brentq)."""
    from scipy.optimize import brentq

    phi = _TWO_PI * np.arange(n + 1) / n
    val = np.asarray(fun(phi), dtype=float)
    out = []
    for k in np.nonzero(np.sign(val[:-1]) * np.sign(val[1:]) < 0)[0]:
        out.append(brentq(lambda p: float(fun(np.array([p]))[0]), phi[k], phi[k + 1], xtol=1e-15))
    return np.array(out)


def velocity_scale_expression():
    """The sympy string of ``V(Ω) = Tp·Ω/|1 − Ω² + 2iζΩ|`` (parameters ``Tp``, ``zeta``)."""
    return "Tp*omega/sqrt((1 - omega**2)**2 + (2*zeta*omega)**2)"


def regularized_coulomb(load, *, r_mu=1.0, eps=DEFAULT_EPS, zeta=0.07, Tp=1.0, direction=None):
    """Regularised Coulomb friction ``r·μs·N(φ)·tanh(θ'/(ε·V(Ω)))`` (symbolic product path).

    Parameters
    ----------
    load : loads.FourierLoad, loads.RectangularPulse or float
    r_mu : float
    eps : float
        Relative regularisation ``ε > 0``: the velocity scale is ``ε·V(Ω)``.
    zeta, Tp : float
        Damping ratio and forcing amplitude of the oscillator (they set ``V(Ω)``).

    Returns
    -------
    hbcore.Nonlinearity
    """
    eps = float(eps)
    if not np.isfinite(eps) or eps <= 0:
        raise ValueError(f"`eps` must be a finite number > 0, got {eps!r}.")
    sampler = LoadSampler(load)
    law = f"r_mu*tanh(v/(eps*{velocity_scale_expression()}))"
    return hbcore.Nonlinearity.product(
        u="1", v=law, q=sampler, kappa=sampler.kappa, direction=direction, name="regularized",
        params={"r_mu": float(r_mu), "eps": eps, "zeta": float(zeta), "Tp": float(Tp)},
    )
