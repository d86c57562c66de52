"""Stage 2 of the data flow: the truncated Fourier basis and the AFT operators.

Coefficient layout
------------------
This is the one place where the layout is defined; every other module refers here.
For ``n_harmonics = Nh`` and ``subharmonic = ν`` the response of one degree of freedom is

.. math::

    x(τ) = a_0 + \\sum_{n=1}^{H} \\big(a_{2n-1} \\sin(\\tfrac{n}{ν} Ωτ) + a_{2n} \\cos(\\tfrac{n}{ν} Ωτ)\\big),
    \\qquad H = N_h ν,

exactly as Eq. (4) of the paper: ``a = [a0, a1, a2, ...]`` has ``n_coef = 2H + 1`` entries, the
sine coefficient of frequency ``(n/ν)Ω`` at index ``2n-1`` and the cosine one at ``2n``.  A system
with ``n_dof`` degrees of freedom stores its unknowns dof-major: an array of shape
``(n_dof, n_coef)`` flattened row by row.

Time samples
------------
One response period is ``T = 2πν/Ω``.  AFT samples it at ``τ_j = jT/K``, ``j = 0..K-1``, i.e. at the
response phases ``ψ_j = Ωτ_j/ν = 2πj/K``.  ``to_time`` is an inverse real FFT and
``to_frequency`` a real FFT; no explicit ``Δ`` or pseudo-inverse is formed.

Aliasing rule
-------------
A product of harmonics up to ``H`` with a polynomial law of degree ``p`` (in ``x`` and ``x'``) and a
time factor with harmonics up to ``H_q`` (in units of ``Ω/ν``) has harmonics up to ``pH + H_q``.
The DFT of ``K`` samples folds frequency ``m`` onto ``|m - jK|``, so the first ``H`` harmonics are
exact iff ``K > (p + 1)H + H_q``.  ``K >= 2H + 1`` is needed to represent the basis at all.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.fft

from . import _validate

__all__ = ["FourierBasis", "default_n_samples"]


def default_n_samples(n_freq):
    """Default AFT sample count for ``n_freq`` harmonics: the smallest power of two >= 4H + 2.

    Four-fold oversampling makes a cubic law with a constant time factor alias-free and keeps
    the Toeplitz-plus-Hankel Jacobian blocks (which need harmonics up to ``2H``) free of wrap-around;
    powers of two keep the FFTs at their fastest.
    """
    return int(2 ** int(np.ceil(np.log2(4 * n_freq + 2))))


@dataclass(frozen=True)
class FourierBasis:
    """Truncated Fourier basis with sub-harmonic index (see the module docstring for the layout).

    Parameters
    ----------
    n_harmonics : int
        ``Nh >= 1``: the highest frequency kept is ``Nh·Ω``.
    subharmonic : int, optional
        ``ν >= 1``: the response period is ``2πν/Ω`` and the frequency spacing ``Ω/ν``.
    n_samples : int, optional
        AFT sample count ``K`` per response period.  Default :func:`default_n_samples`.
        Must be at least ``2H + 1``.

    Attributes
    ----------
    n_freq : int
        ``H = Nh·ν``, the number of sine/cosine pairs.
    n_coef : int
        ``2H + 1``, the length of one degree of freedom's coefficient vector.
    orders : ndarray, shape (H,)
        Frequencies of the pairs in units of ``Ω``: ``n/ν``.

    Examples
    --------
    >>> import numpy as np, hbcore
    >>> b = hbcore.FourierBasis(n_harmonics=3)
    >>> a = np.zeros(b.n_coef); a[2] = 1.0          # cos(Ωτ)
    >>> x = b.to_time(a)
    >>> bool(np.allclose(b.to_frequency(x), a))
    True
    """

    n_harmonics: int
    subharmonic: int = 1
    n_samples: int = None
    #: True when ``n_samples`` was chosen by the basis, False when the user set it.
    auto_samples: bool = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        nh = _validate.positive_int("n_harmonics", self.n_harmonics)
        nu = _validate.positive_int("subharmonic", self.subharmonic)
        n_freq = nh * nu
        if self.n_samples is None:
            k = default_n_samples(n_freq)
            auto = True if self.auto_samples is None else self.auto_samples
        else:
            k = _validate.positive_int("n_samples", self.n_samples)
            auto = bool(self.auto_samples) if self.auto_samples is not None else False
            if k < 2 * n_freq + 1:
                raise ValueError(
                    f"`n_samples` must be >= 2*n_harmonics*subharmonic + 1 = {2 * n_freq + 1} "
                    f"to represent {n_freq} harmonics, got {k}."
                )
        object.__setattr__(self, "n_harmonics", nh)
        object.__setattr__(self, "subharmonic", nu)
        object.__setattr__(self, "n_samples", k)
        object.__setattr__(self, "auto_samples", auto)
        H = n_freq
        n = np.arange(1, H + 1)
        object.__setattr__(self, "_k", n)
        object.__setattr__(self, "_orders", n / nu)
        # Index tables of the Toeplitz (k - j) and Hankel (k + j) parts of a product matrix,
        # taken modulo K so that the assembled Jacobian is the exact derivative of the
        # discrete AFT (aliasing included), not of its continuous idealisation.
        object.__setattr__(self, "_idx_minus", (n[:, None] - n[None, :]) % k)
        object.__setattr__(self, "_idx_plus", (n[:, None] + n[None, :]) % k)

    # ------------------------------------------------------------------ layout
    @property
    def n_freq(self):
        """``H = Nh·ν``: the number of sine/cosine pairs."""
        return self.n_harmonics * self.subharmonic

    @property
    def n_coef(self):
        """``2H + 1``: coefficients per degree of freedom."""
        return 2 * self.n_freq + 1

    @property
    def orders(self):
        """Frequencies of the pairs in units of Ω, ``n/ν`` for n = 1..H, shape (H,)."""
        return self._orders

    @property
    def sin_index(self):
        """Indices of the sine coefficients, shape (H,)."""
        return 2 * self._k - 1

    @property
    def cos_index(self):
        """Indices of the cosine coefficients, shape (H,)."""
        return 2 * self._k

    def with_samples(self, n_samples):
        """A copy with another sample count (marked as chosen by the caller)."""
        return FourierBasis(self.n_harmonics, self.subharmonic, n_samples, auto_samples=False)

    def with_harmonics(self, n_harmonics):
        """A copy with another harmonic count, keeping the sample-count policy."""
        if self.auto_samples:
            return FourierBasis(n_harmonics, self.subharmonic)
        return FourierBasis(n_harmonics, self.subharmonic, self.n_samples)

    # ------------------------------------------------------------------ grids
    def period(self, omega):
        """Response period ``T = 2πν/Ω``."""
        return 2.0 * np.pi * self.subharmonic / omega

    def phases(self):
        """Response phases ``ψ_j = 2πj/K`` of the AFT samples, shape (K,)."""
        return 2.0 * np.pi * np.arange(self.n_samples) / self.n_samples

    def time_samples(self, omega):
        """AFT sample times ``τ_j = jT/K`` over one response period, shape (K,)."""
        return self.phases() * self.subharmonic / omega

    # ------------------------------------------------------------------ AFT
    def _spectrum(self, a, scale=1.0):
        """Half-spectrum ``X_k = (a_cos - i a_sin)/2`` (times ``scale``), shape (..., K//2 + 1)."""
        a = np.asarray(a, dtype=float)
        H = self.n_freq
        spec = np.zeros(a.shape[:-1] + (self.n_samples // 2 + 1,), dtype=complex)
        # fill real and imaginary parts through a float view: no complex temporaries
        view = spec.view(float)
        view[..., 0] = scale * a[..., 0]
        view[..., 2 : 2 * H + 2 : 2] = (0.5 * scale) * a[..., 2::2]
        view[..., 3 : 2 * H + 3 : 2] = (-0.5 * scale) * a[..., 1::2]
        return spec

    def to_time(self, a):
        """Inverse AFT half: coefficients (..., n_coef) -> samples (..., K)."""
        if np.shape(a)[-1] != self.n_coef:
            raise ValueError(
                f"`a` must have last dimension n_coef = {self.n_coef}, got shape {np.shape(a)}."
            )
        # the factor K of numpy's normalised inverse is folded into the spectrum
        return scipy.fft.irfft(self._spectrum(a, self.n_samples), n=self.n_samples, axis=-1)

    def to_frequency(self, x):
        """Forward AFT half: samples (..., K) -> coefficients (..., n_coef) of the first H harmonics."""
        x = np.asarray(x, dtype=float)
        if x.shape[-1] != self.n_samples:
            raise ValueError(
                f"`x` must have last dimension n_samples = {self.n_samples}, got shape {x.shape}."
            )
        view = scipy.fft.rfft(x, axis=-1).view(float)  # interleaved (re, im)
        H = self.n_freq
        inv = 1.0 / self.n_samples
        out = np.empty(x.shape[:-1] + (self.n_coef,))
        out[..., 0] = inv * view[..., 0]
        out[..., 1::2] = (-2.0 * inv) * view[..., 3 : 2 * H + 3 : 2]
        out[..., 2::2] = (2.0 * inv) * view[..., 2 : 2 * H + 2 : 2]
        return out

    def evaluate(self, a, phase):
        """Evaluate the series at arbitrary response phases ``ψ = Ωτ/ν``.

        Parameters
        ----------
        a : array_like, shape (..., n_coef)
        phase : array_like, shape (m,)

        Returns
        -------
        ndarray, shape (..., m)
        """
        a = np.asarray(a, dtype=float)
        phase = np.atleast_1d(np.asarray(phase, dtype=float))
        arg = np.outer(self._k, phase)
        return (
            a[..., :1]
            + a[..., 1::2] @ np.sin(arg)
            + a[..., 2::2] @ np.cos(arg)
        )

    # ------------------------------------------------------------------ operators
    def derivative_matrix(self):
        """The differentiator ``D`` of Eq. (6a): ``d/d(Ωτ)`` in coefficient space, (n_coef, n_coef)."""
        D = np.zeros((self.n_coef, self.n_coef))
        o = self.orders
        D[self.sin_index, self.cos_index] = -o
        D[self.cos_index, self.sin_index] = o
        return D

    def differentiate(self, a, order=1):
        """Apply ``D**order`` to coefficients of shape (..., n_coef) without forming ``D``."""
        out = np.asarray(a, dtype=float)
        o = self.orders
        for _ in range(order):
            prev = out
            out = np.empty_like(prev)
            out[..., 0] = 0.0
            out[..., 1::2] = -o * prev[..., 2::2]
            out[..., 2::2] = o * prev[..., 1::2]
        return out.copy() if order == 0 else out

    def product_matrix(self, g):
        """Matrix of ``a -> to_frequency(g * to_time(a))`` for sampled ``g``.

        It is the Toeplitz-plus-Hankel matrix of the harmonics of ``g`` (indices ``k-j`` and
        ``k+j``, modulo ``K``), assembled from one FFT of ``g``: the nonlinear Jacobian block
        ``∂b/∂a = P(∂f/∂x) + P(∂f/∂x') Ω D`` of Eq. (8) without any dense K-by-n product.

        Parameters
        ----------
        g : array_like, shape (..., K)

        Returns
        -------
        ndarray, shape (..., n_coef, n_coef)
        """
        g = np.asarray(g, dtype=float)
        K = self.n_samples
        # Real FFT, then the full spectrum's real and imaginary parts by conjugate symmetry
        # (G[K-j] = conj G[j]): real gathers are ~1.5x faster than complex ones (hot path).
        G = np.fft.rfft(g, axis=-1) / K
        tail = slice(1, K - G.shape[-1] + 1)
        Gr = np.concatenate([G.real, G.real[..., tail][..., ::-1]], axis=-1)
        Gi = np.concatenate([G.imag, -G.imag[..., tail][..., ::-1]], axis=-1)
        H = self.n_freq
        Rm, Rp = Gr[..., self._idx_minus], Gr[..., self._idx_plus]
        Im, Ip = Gi[..., self._idx_minus], Gi[..., self._idx_plus]
        out = np.empty(g.shape[:-1] + (self.n_coef, self.n_coef))
        gr, gi = Gr[..., 1 : H + 1], Gi[..., 1 : H + 1]
        out[..., 0, 0] = Gr[..., 0]
        out[..., 0, 2::2] = gr
        out[..., 0, 1::2] = -gi
        out[..., 2::2, 0] = 2.0 * gr
        out[..., 1::2, 0] = -2.0 * gi
        out[..., 2::2, 2::2] = Rm + Rp
        out[..., 2::2, 1::2] = Im - Ip
        out[..., 1::2, 2::2] = -(Im + Ip)
        out[..., 1::2, 1::2] = Rm - Rp
        return out

    def rms(self, a, *, include_mean=True):
        """RMS over one response period from the coefficients (Parseval), shape a.shape[:-1]."""
        a = np.asarray(a, dtype=float)
        ac = 0.5 * np.sum(a[..., 1:] ** 2, axis=-1)
        if include_mean:
            ac = ac + a[..., 0] ** 2
        return np.sqrt(ac)

    def amplitudes(self, a):
        """Harmonic amplitudes ``[|a0|, sqrt(a1²+a2²), ...]``, shape (..., H + 1)."""
        a = np.asarray(a, dtype=float)
        out = np.empty(a.shape[:-1] + (self.n_freq + 1,))
        out[..., 0] = np.abs(a[..., 0])
        out[..., 1:] = np.hypot(a[..., 1::2], a[..., 2::2])
        return out

    def required_samples(self, degree, load_harmonics=0):
        """Smallest ``K`` that makes AFT exact for a polynomial law of ``degree`` (module docstring)."""
        return int(degree + 1) * self.n_freq + int(load_harmonics) + 1
