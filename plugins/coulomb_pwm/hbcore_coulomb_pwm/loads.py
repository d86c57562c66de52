"""Normal-load models N(tau) for the Coulomb oscillator under a periodic load.

All models are written in terms of the *load phase*

    phi = Omega * tau / kappa,

where ``kappa`` is the load's sub-harmonic index (``kappa = 1`` for the PWM
load of the paper, whose period equals the forcing period P = 2*pi/Omega).

Layout of Fourier coefficient vectors (paper Eq. 3a)::

    d = [N0, N1, N2, N3, N4, ...]
    N(phi) = N0 + sum_n ( d[2n-1] * sin(n*phi) + d[2n] * cos(n*phi) )

PWM coefficients (paper Eq. 10)
-------------------------------
The pulse has magnitude ``Q``, duty ratio ``alpha`` and delay ``tau_g``; it
is ON on ``[tau_g, tau_g + alpha*P)`` of each period, i.e. on the phase
interval ``[beta, beta + 2*pi*alpha)`` with ``beta = Omega*tau_g``.  Direct
projection gives::

    p0  = Q*alpha
    p_n = (1/pi) int_beta^{beta+2 pi alpha} Q sin(n phi) dphi
        = -Q/(n pi) [cos(n beta + 2 n pi alpha) - cos(n beta)]
    q_n = (1/pi) int_beta^{beta+2 pi alpha} Q cos(n phi) dphi
        =  Q/(n pi) [sin(n beta + 2 n pi alpha) - sin(n beta)]

which is exactly Eq. (10) of the paper, so its sign conventions are
consistent with a pulse that switches ON at ``tau_g`` (verified against a
numerical projection in ``tests/test_loads.py``).  In the ``d`` layout,
``d[2n-1] = p_n`` (sine) and ``d[2n] = q_n`` (cosine).

Negative normal load
--------------------
A truncated series dips below zero next to the pulse edges (Gibbs
phenomenon: about -0.09 Q for 50 harmonics).  A negative normal load has no
physical meaning for a unilateral contact; here the *default* is to clip,
``N+ = max(N, 0)``: the surfaces lose contact and transmit no friction.  The
raw series can be kept (``clip=False``) to reproduce an HBM that uses the
truncated series verbatim; note that a negative "friction limit" makes the
set-valued friction law ill-posed (friction then drives the motion), so the
raw option is intended for comparison only.

The exact rectangular pulse (:class:`RectangularPulse`) has no Gibbs
overshoot; use :meth:`RectangularPulse.cell_average` for sampled (AFT)
methods and :meth:`RectangularPulse.edge_times` for event detection.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

__all__ = [
    "evaluate_fourier",
    "clip_load",
    "pwm_coefficients",
    "FourierLoad",
    "RectangularPulse",
    "GibbsExtremes",
    "gibbs_extremes",
]

_log = logging.getLogger(__name__)
TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------
def _finite_scalar(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    return v


def _check_magnitude(q) -> float:
    q = _finite_scalar("magnitude", q)
    if q < 0.0:
        raise ValueError(f"magnitude must be >= 0 (a normal load magnitude), got {q!r}")
    return q


def _check_duty(alpha) -> float:
    a = _finite_scalar("duty", alpha)
    if not 0.0 <= a <= 1.0:
        raise ValueError(f"duty must lie in [0, 1], got {a!r}")
    return a


def _check_n_harmonics(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f"n_harmonics must be an integer >= 1, got {n!r}")
    if n < 1:
        raise ValueError(f"n_harmonics must be an integer >= 1, got {n!r}")
    return int(n)


def _check_omega(omega) -> float:
    w = _finite_scalar("omega", omega)
    if w <= 0.0:
        raise ValueError(f"omega must be > 0, got {w!r}")
    return w


def _delay_to_phase(tau_g, omega) -> float:
    """Convert a time delay tau_g in [0, 2 pi / omega) to the phase Omega*tau_g."""
    w = _check_omega(omega)
    tg = _finite_scalar("tau_g", tau_g)
    period = TWO_PI / w
    if not 0.0 <= tg < period:
        raise ValueError(
            f"tau_g must lie in [0, P) with P = 2*pi/omega = {period!r}, got {tg!r}"
        )
    return w * tg


def _check_delay_phase(beta) -> float:
    b = _finite_scalar("delay_phase", beta)
    if not 0.0 <= b < TWO_PI:
        raise ValueError(f"delay_phase must lie in [0, 2*pi), got {b!r}")
    return b


def _check_coefficients(d) -> np.ndarray:
    arr = np.asarray(d, dtype=float)
    if arr.ndim != 1 or arr.size < 1 or arr.size % 2 == 0:
        raise ValueError(
            "d must be a 1-D array of odd length 2*n+1 in the layout "
            f"[N0, sin1, cos1, sin2, cos2, ...], got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError("d must contain only finite values, got non-finite entries")
    return arr


# ----------------------------------------------------------------------------
# Fourier series
# ----------------------------------------------------------------------------
def evaluate_fourier(d, phi) -> np.ndarray:
    """Evaluate a Fourier series in the paper's layout (Eq. 3a).

    Parameters
    ----------
    d : array_like, shape (2*n+1,)
        ``[N0, N1 (sin phi), N2 (cos phi), N3 (sin 2phi), ...]``.
    phi : array_like, shape (...)
        Load phase(s) ``Omega*tau/kappa``.

    Returns
    -------
    ndarray, shape (...)
        The raw (unclipped) series value.
    """
    d = _check_coefficients(d)
    phi = np.asarray(phi, dtype=float)
    n = np.arange(1, (d.size - 1) // 2 + 1)
    arg = phi[..., None] * n
    return d[0] + np.sin(arg) @ d[1::2] + np.cos(arg) @ d[2::2]


def clip_load(values) -> np.ndarray:
    """Contact-preserving clip ``N+ = max(N, 0)`` (separation => no friction).

    Parameters
    ----------
    values : array_like, shape (...)

    Returns
    -------
    ndarray, shape (...)
    """
    return np.maximum(np.asarray(values, dtype=float), 0.0)


def pwm_coefficients(magnitude, duty, delay_phase=0.0, n_harmonics=50) -> np.ndarray:
    """Truncated Fourier coefficients of the PWM load, paper Eq. (10).

    Parameters
    ----------
    magnitude : float
        Pulse magnitude ``Q >= 0``.
    duty : float
        Duty ratio ``alpha`` in [0, 1].
    delay_phase : float, optional
        ``beta = Omega*tau_g`` in [0, 2*pi).  Use :func:`RectangularPulse.from_delay`
        or ``omega*tau_g`` to convert a time delay.
    n_harmonics : int, optional
        Number of harmonics (>= 1), default 50.

    Returns
    -------
    d : ndarray, shape (2*n_harmonics+1,)
        ``[p0, p1, q1, p2, q2, ...]`` (sine before cosine, as in Eq. 3a).
    """
    q = _check_magnitude(magnitude)
    a = _check_duty(duty)
    b = _check_delay_phase(delay_phase)
    nh = _check_n_harmonics(n_harmonics)
    n = np.arange(1, nh + 1, dtype=float)
    d = np.empty(2 * nh + 1)
    d[0] = q * a
    d[1::2] = -q / (n * math.pi) * (np.cos(n * b + 2 * n * math.pi * a) - np.cos(n * b))
    d[2::2] = q / (n * math.pi) * (np.sin(n * b + 2 * n * math.pi * a) - np.sin(n * b))
    return d


@dataclass(frozen=True, eq=False)
class FourierLoad:
    """Normal load given by a Fourier series in load phase ``Omega*tau/kappa``.

    Parameters
    ----------
    d : ndarray, shape (2*n+1,)
        Coefficients, layout of Eq. (3a).
    kappa : int
        Sub-harmonic index of the load (load period ``2*pi*kappa/Omega``).
    clip : bool
        If True (default) the load is ``max(N, 0)`` (loss of contact, see
        module docstring); if False the raw series is used.
    """

    d: np.ndarray
    kappa: int = 1
    clip: bool = True

    def __post_init__(self):
        object.__setattr__(self, "d", _check_coefficients(self.d).copy())
        self.d.setflags(write=False)
        k = self.kappa
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"kappa must be an integer >= 1, got {k!r}")
        object.__setattr__(self, "kappa", int(k))
        object.__setattr__(self, "clip", bool(self.clip))

    @classmethod
    def pwm(cls, magnitude, duty, delay_phase=0.0, n_harmonics=50, clip=True) -> "FourierLoad":
        """Truncated PWM series (Eq. 10) as a load, ``kappa = 1``."""
        return cls(pwm_coefficients(magnitude, duty, delay_phase, n_harmonics), 1, clip)

    @property
    def n_harmonics(self) -> int:
        return (self.d.size - 1) // 2

    def value(self, phi) -> np.ndarray:
        """Load at phase(s) ``phi`` (clipped if ``self.clip``), shape of ``phi``."""
        raw = evaluate_fourier(self.d, phi)
        return clip_load(raw) if self.clip else raw

    def raw(self, phi) -> np.ndarray:
        """Unclipped series at phase(s) ``phi``, shape of ``phi``."""
        return evaluate_fourier(self.d, phi)

    def at_time(self, tau, omega) -> np.ndarray:
        """Load at time(s) ``tau`` for forcing frequency ``omega``."""
        return self.value(np.asarray(tau, dtype=float) * _check_omega(omega) / self.kappa)


# ----------------------------------------------------------------------------
# exact rectangular pulse
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class RectangularPulse:
    """Exact rectangular PWM pulse (value ``Q`` when ON, 0 when OFF).

    The pulse is ON on the phase interval ``[beta, beta + 2*pi*alpha)``
    (mod 2*pi) of the load phase ``phi = Omega*tau`` (``kappa = 1``), i.e. on
    ``[tau_g, tau_g + alpha*P)`` in time.

    Parameters
    ----------
    magnitude : float
        ``Q >= 0``.
    duty : float
        ``alpha`` in [0, 1].
    delay_phase : float
        ``beta = Omega*tau_g`` in [0, 2*pi).
    """

    magnitude: float
    duty: float
    delay_phase: float = 0.0
    kappa: int = field(default=1, init=False)

    def __post_init__(self):
        object.__setattr__(self, "magnitude", _check_magnitude(self.magnitude))
        object.__setattr__(self, "duty", _check_duty(self.duty))
        object.__setattr__(self, "delay_phase", _check_delay_phase(self.delay_phase))

    @classmethod
    def from_delay(cls, magnitude, duty, tau_g, omega) -> "RectangularPulse":
        """Build from a time delay ``tau_g`` in ``[0, 2*pi/omega)``."""
        return cls(magnitude, duty, _delay_to_phase(tau_g, omega))

    # -- pointwise --------------------------------------------------------
    def _shifted(self, phi):
        return np.mod(np.asarray(phi, dtype=float) - self.delay_phase, TWO_PI)

    def value(self, phi) -> np.ndarray:
        """Pointwise pulse value at phase(s) ``phi``; shape of ``phi``.

        ON on the half-open interval ``[beta, beta + 2 pi alpha)``.
        """
        on = self._shifted(phi) < TWO_PI * self.duty
        return np.where(on, self.magnitude, 0.0)

    def at_time(self, tau, omega) -> np.ndarray:
        """Pointwise value at time(s) ``tau``."""
        return self.value(np.asarray(tau, dtype=float) * _check_omega(omega))

    # -- cell averages (AFT) ----------------------------------------------
    def _on_measure(self, x) -> np.ndarray:
        """Q times the ON measure of the phase interval [beta, x] (monotone)."""
        y = np.asarray(x, dtype=float) - self.delay_phase
        turns = np.floor(y / TWO_PI)
        rem = y - turns * TWO_PI
        width = TWO_PI * self.duty
        return self.magnitude * (turns * width + np.minimum(rem, width))

    def cell_average(self, phi, h) -> np.ndarray:
        """Exact average over the cells ``[phi_k - h/2, phi_k + h/2)``.

        Free of Gibbs overshoot; intended for sampled (AFT) harmonic balance.

        Parameters
        ----------
        phi : array_like, shape (K,)
            Cell centres (load phase).
        h : float or array_like broadcastable to (K,)
            Cell widths, > 0 (typically ``2*pi/K``).

        Returns
        -------
        ndarray, shape (K,)
            Values in [0, Q].
        """
        h = np.asarray(h, dtype=float)
        if not np.all(np.isfinite(h)) or np.any(h <= 0):
            raise ValueError(f"h must be finite and > 0, got {h!r}")
        phi = np.asarray(phi, dtype=float)
        if not np.all(np.isfinite(phi)):
            raise ValueError("phi must be finite, got non-finite entries")
        avg = (self._on_measure(phi + h / 2) - self._on_measure(phi - h / 2)) / h
        # differences of the cumulative measure carry rounding of order eps*|phi|/h
        return np.clip(avg, 0.0, self.magnitude)

    # -- edges -------------------------------------------------------------
    def edge_phases(self) -> np.ndarray:
        """Phases in [0, 2*pi) where the pulse switches, sorted.

        Returns
        -------
        ndarray, shape (0,) or (2,)
            Empty when ``duty`` is 0 or 1 (or ``magnitude`` is 0): no edges.
        """
        if self.duty in (0.0, 1.0) or self.magnitude == 0.0:
            return np.empty(0)
        rise = self.delay_phase
        fall = math.fmod(self.delay_phase + TWO_PI * self.duty, TWO_PI)
        return np.sort(np.array([rise, fall]))

    def edge_times(self, omega) -> np.ndarray:
        """Edge times within one period ``[0, 2*pi/omega)``, sorted, shape (0,) or (2,)."""
        return self.edge_phases() / _check_omega(omega)

    def coefficients(self, n_harmonics=50) -> np.ndarray:
        """Truncated Fourier coefficients (Eq. 10), shape (2*n_harmonics+1,)."""
        return pwm_coefficients(self.magnitude, self.duty, self.delay_phase, n_harmonics)


# ----------------------------------------------------------------------------
# Gibbs numbers (Fig. 3)
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class GibbsExtremes:
    """Extremes of a truncated PWM series.

    Attributes
    ----------
    overshoot : float
        ``max N - Q`` (>= 0 for a pulse with edges).
    undershoot : float
        ``min N`` (most negative excursion; negative for a pulse with edges).
    phase_max, phase_min : float
        Load phases where they occur.
    magnitude : float
        ``Q`` used.
    """

    overshoot: float
    undershoot: float
    phase_max: float
    phase_min: float
    magnitude: float

    @property
    def relative_overshoot(self) -> float:
        return self.overshoot / self.magnitude if self.magnitude else 0.0

    @property
    def relative_undershoot(self) -> float:
        return self.undershoot / self.magnitude if self.magnitude else 0.0


def gibbs_extremes(magnitude=1.0, duty=0.8, delay_phase=0.0, n_harmonics=50,
                   n_grid=200_000) -> GibbsExtremes:
    """Overshoot above ``Q`` and most negative value of the truncated PWM series.

    Defaults reproduce Fig. 3b of the paper (alpha = 0.8, tau_g = 0, 50
    harmonics; Omega only rescales time and does not change the numbers).
    The extremes are located on a uniform grid of ``n_grid`` phases and then
    polished with a bounded scalar optimisation.

    Returns
    -------
    GibbsExtremes
    """
    d = pwm_coefficients(magnitude, duty, delay_phase, n_harmonics)
    if not isinstance(n_grid, (int, np.integer)) or n_grid < 16:
        raise ValueError(f"n_grid must be an integer >= 16, got {n_grid!r}")
    phi = np.linspace(0.0, TWO_PI, int(n_grid), endpoint=False)
    vals = evaluate_fourier(d, phi)
    h = phi[1] - phi[0]

    def polish(i, sign):
        res = minimize_scalar(lambda x: -sign * float(evaluate_fourier(d, x)),
                              bounds=(phi[i] - h, phi[i] + h), method="bounded",
                              options={"xatol": 1e-13})
        x = float(res.x)
        return x, float(evaluate_fourier(d, x))

    xmax, vmax = polish(int(np.argmax(vals)), +1.0)
    xmin, vmin = polish(int(np.argmin(vals)), -1.0)
    q = float(magnitude)
    return GibbsExtremes(overshoot=vmax - q, undershoot=vmin,
                         phase_max=math.fmod(xmax, TWO_PI) % TWO_PI,
                         phase_min=math.fmod(xmin, TWO_PI) % TWO_PI, magnitude=q)
