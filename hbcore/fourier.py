"""Layer: declaration.  The truncated Fourier basis and the AFT operators.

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
``to_frequency`` a real FFT (for ``K <= DENSE_DFT_MAX_SAMPLES`` ``to_time`` is one product with a
dense real DFT matrix, cheaper there than an FFT call); no pseudo-inverse is formed.

Aliasing rule
-------------
A product of harmonics up to ``H`` with a polynomial law of degree ``p`` (in ``x`` and ``x'``) and a
time factor with harmonics up to ``H_q`` (in units of ``Ω/ν``) has harmonics up to ``pH + H_q``.
The DFT of ``K`` samples folds frequency ``m`` onto ``|m - jK|``, so the first ``H`` harmonics are
exact iff ``K > (p + 1)H + H_q``.  ``K >= 2H + 1`` is needed to represent the basis at all.
"""

import functools
from dataclasses import dataclass, field

import numpy as np
import scipy.fft

from . import _memory, _validate
from ._fft import bare_pocketfft
from .errors import ArgumentError
from .fourier_lowrank import LowRankProducts

__all__ = ["FourierBasis", "default_n_samples"]

#: Memory one element's AFT needs per sample during a solve (FourierBasis checks one element,
#: HBProblem every element of its system).
AFT_BYTES_PER_SAMPLE = 400


#: Sample counts up to this synthesise samples (``to_time``, the inverse half of the AFT) by a
#: dense real DFT matrix instead of an inverse FFT (chosen once per basis).  Measured crossover
#: (``python benchmarks/bench_core.py --dft``: one synthesis of 3 rows, single-threaded BLAS,
#: 2-core machine): the matmul costs 0.1-0.5x the FFT call at K = 32-128, more than it at
#: K = 256, where the O(K·H) work outgrows the FFT's fixed ~10 µs per call.  The analysis half
#: (``to_frequency``, the product matrices) stays a real FFT at every K: the FFT maps constant
#: samples to exact zeros, so an exactly singular Jacobian (a fully stuck friction orbit) stays
#: exactly singular and Newton reports SINGULAR.  (A dense analysis from rounded synthesis rows
#: was measured 2-30x less accurate, 1e-14-1e-13 against 5e-15; the correctly rounded
#: :attr:`FourierBasis.dense_analysis` is as accurate as the FFT, and the small-problem kernel
#: takes the force coefficients by it.)
DENSE_DFT_MAX_SAMPLES = 128


#: Bases with up to this many coefficients per DOF also hold full (n_coef, n_coef) gather tables
#: of the product matrix (Toeplitz and Hankel part): a Jacobian block is then one gather and a
#: few contiguous passes, without the negative-stride adds of the O(H) assembly.  Measured
#: (``bench_core.py --dft`` and one-term blocks, 2-core machine): 0.6x the strided cost at
#: n_coef = 21, 0.7-0.9x at 41, even at 61, 1.3x at 81 and 1.9x at 201.
PM_TABLE_MAX_COEF = 41


_bare_pocketfft = bare_pocketfft  # the old name (tests/test_fourier.py)
_RFFT, _IRFFT = bare_pocketfft()
_FLOAT = np.dtype(float)


def default_n_samples(n_freq):
    """Default AFT sample count for ``n_freq`` harmonics: the smallest power of two >= 4H + 2.

    Four-fold oversampling makes a cubic law with a constant time factor alias-free and keeps
    the Toeplitz-plus-Hankel Jacobian blocks (which need harmonics up to ``2H``) free of wrap-around;
    powers of two keep the FFTs at their fastest.
    """
    return int(2 ** int(np.ceil(np.log2(4 * n_freq + 2))))


def _set_tables(basis, H, K):
    """Attach the O(H) gather tables of the AFT and of the product matrix to ``basis``."""
    put = lambda name, value: object.__setattr__(basis, name, value)  # noqa: E731 (frozen dataclass)
    n = np.arange(1, H + 1)
    # synthesis: coefficients -> interleaved (re, im) half-spectrum entries 0..H, times K
    syn_idx = np.zeros(2 * H + 2, dtype=np.intp)
    syn_scale = np.zeros(2 * H + 2)
    syn_scale[0] = K
    syn_idx[2::2], syn_scale[2::2] = 2 * n, 0.5 * K
    syn_idx[3::2], syn_scale[3::2] = 2 * n - 1, -0.5 * K
    put("_syn_idx", syn_idx)
    put("_syn_scale", syn_scale)
    # analysis: interleaved half-spectrum -> coefficients, divided by K
    inv = 1.0 / K
    ana_idx = np.zeros(2 * H + 1, dtype=np.intp)
    ana_scale = np.full(2 * H + 1, inv)
    ana_idx[1::2], ana_scale[1::2] = 2 * n + 1, -2.0 * inv
    ana_idx[2::2], ana_scale[2::2] = 2 * n, 2.0 * inv
    put("_ana_idx", ana_idx)
    put("_ana_scale", ana_scale)
    # Product matrix.  Harmonic m of the full spectrum (0 <= m <= 2H < K) as (re, im) positions
    # in the interleaved half-spectrum: beyond K/2 by conjugate symmetry G[m] = conj G[K - m].
    m = np.arange(2 * H + 1)
    mirrored = m > K // 2
    src = np.where(mirrored, K - m, m)
    re, im = 2 * src, 2 * src + 1
    im_sign = np.where(mirrored, -1.0, 1.0)
    # Toeplitz entries t_ab[q], q = i - j + H - 1, and Hankel entries h_ab[q], q = i + j - 2
    # (i, j = 1..H; a, b = 0 for sin, 1 for cos: row kind, column kind).
    q = np.arange(2 * H - 1)
    d = np.abs(q - (H - 1))
    s = np.sign(q - (H - 1)).astype(float)
    p = q + 2
    one = np.ones_like(s)
    t_idx = np.array([[re[d], im[d]], [im[d], re[d]]])
    t_sgn = np.array([[one, -s * im_sign[d]], [s * im_sign[d], one]])
    h_idx = np.array([[re[p], im[p]], [im[p], re[p]]])
    h_sgn = np.array([[-one, -im_sign[p]], [-im_sign[p], one]])
    # Stored so that a row (i, a) of either part over the columns (j, b), interleaved as in the
    # layout, is one contiguous run: Toeplitz reversed in q, v_a[2r + b] = t_ab[2H - 2 - r]
    # (row i starts at 2(H - i) and moves back by 2 per row), Hankel w_a[2q + b] = h_ab[q].
    v_idx = t_idx[:, :, ::-1].transpose(0, 2, 1).reshape(2, -1)
    v_sgn = t_sgn[:, :, ::-1].transpose(0, 2, 1).reshape(2, -1)
    w_idx = h_idx.transpose(0, 2, 1).reshape(2, -1)
    w_sgn = h_sgn.transpose(0, 2, 1).reshape(2, -1)
    idx = np.concatenate([v_idx.ravel(), w_idx.ravel()])
    sgn = np.concatenate([v_sgn.ravel(), w_sgn.ravel()])
    # first row (mean of the product: G0, then Gr_j on cos_j and -Gi_j on sin_j) and first
    # column (2·Gr_i on cos_i, -2·Gi_i on sin_i) of the matrix
    row_idx = np.zeros(2 * H + 1, dtype=np.intp)
    row_sgn = np.ones(2 * H + 1)
    row_idx[2::2], row_idx[1::2], row_sgn[1::2] = re[n], im[n], -im_sign[n]
    col_idx = np.empty(2 * H, dtype=np.intp)
    col_sgn = np.empty(2 * H)
    col_idx[1::2], col_sgn[1::2] = re[n], 2.0
    col_idx[0::2], col_sgn[0::2] = im[n], -2.0 * im_sign[n]
    put("_pm_idx", np.concatenate([idx.ravel(), row_idx, col_idx]))
    put("_pm_sgn", np.concatenate([sgn.ravel(), row_sgn, col_sgn]) * inv)
    # The same with the sin and cos columns of every harmonic swapped (P·Π): the Jacobian
    # applies the ΩD-type factors of the columns this way, by contiguous column scaling.
    sw_v_idx = t_idx[:, ::-1, ::-1].transpose(0, 2, 1).reshape(2, -1)
    sw_v_sgn = t_sgn[:, ::-1, ::-1].transpose(0, 2, 1).reshape(2, -1)
    sw_w_idx = h_idx[:, ::-1].transpose(0, 2, 1).reshape(2, -1)
    sw_w_sgn = h_sgn[:, ::-1].transpose(0, 2, 1).reshape(2, -1)
    swap = np.arange(2 * H + 1)
    swap[1::2] += 1
    swap[2::2] -= 1
    put("_pm_idx_swap", np.concatenate([sw_v_idx.ravel(), sw_w_idx.ravel(), row_idx[swap], col_idx]))
    put("_pm_sgn_swap", np.concatenate([sw_v_sgn.ravel(), sw_w_sgn.ravel(), row_sgn[swap], col_sgn]) * inv)
    dense = K <= DENSE_DFT_MAX_SAMPLES
    put("_dense", dense)
    if dense:
        put("_syn_mat", _shared_matrix(H, K, False))
    if 2 * H + 1 <= PM_TABLE_MAX_COEF:
        put("_pm_full", tuple(_full_tables(basis, H, swap) for swap in (False, True)))
    else:
        put("_pm_full", None)
    put("_pm_sum_cache", {})


def _synthesis_matrix(H, K, scale=None):
    """``E`` (2H+1, K) with ``to_time(a) = a @ E``, for small ``K`` (one matmul instead of an FFT call).

    Rows: the mean, then sin and cos of harmonic n.  The phases are reduced modulo K and the
    entries computed in extended precision where the platform has it, then rounded: correctly
    rounded entries keep the synthesis as accurate as the inverse FFT.  ``scale`` (2H+1,), given
    as exact numbers, multiplies the rows before the rounding (the analysis matrix: 1/K, 2/K).
    """
    n = np.arange(1, H + 1)
    m = np.mod(np.outer(n, np.arange(K)), K).astype(np.longdouble)
    phase = (2 * np.longdouble("3.14159265358979323846264338327950288") / K) * m
    syn = np.empty((2 * H + 1, K), dtype=np.longdouble)
    syn[0] = 1.0
    syn[1::2] = np.sin(phase)
    syn[2::2] = np.cos(phase)
    if scale is not None:
        syn *= np.asarray(scale, dtype=np.longdouble)[:, None]
    return syn.astype(float)


@functools.lru_cache(maxsize=32)
def _shared_matrix(H, K, analysis):
    """:func:`_synthesis_matrix` (``analysis``: scaled by 1/K, 2/K and transposed, (K, 2H+1)) of
    ``(H, K)``, built once per process and read-only: every basis of that size shares it (a sweep
    or continuation builds its basis and problems per call; the longdouble sines cost ~0.2 ms a
    matrix at K = 64, a tenth of a Nh = 10 continuation's problem set-up)."""
    if analysis:
        scale = [1.0 / np.longdouble(K)] + [2.0 / np.longdouble(K)] * (2 * H)
        M = np.ascontiguousarray(_synthesis_matrix(H, K, scale).T)
    else:
        M = _synthesis_matrix(H, K)
    M.setflags(write=False)
    return M


def _strided_parts(g, H, nc):
    """The Toeplitz and Hankel parts of the product-matrix rows 1.. as strided views of ``g``.

    ``g`` (p, len) holds the gathered short vectors of :func:`_set_tables` (any dtype); returns
    ``(toeplitz, hankel)``, each (p, H, 2, 2H): row harmonic, row kind, columns 1..2H.
    """
    L = 2 * (2 * H - 1)
    it = g.itemsize
    sp = g.strides[0]
    shape = (g.shape[0], H, 2, 2 * H)
    toeplitz = np.ndarray(shape, g.dtype, g, 2 * (H - 1) * it, (sp, -2 * it, L * it, it))
    hankel = np.ndarray(shape, g.dtype, g, 2 * L * it, (sp, 2 * it, L * it, it))
    return toeplitz, hankel


def _block_view(o, H, nc):
    """Rows and columns 1.. of the (p, n_coef, n_coef) C-contiguous ``o`` as (p, H, 2, 2H)."""
    it = o.itemsize
    return np.ndarray((o.shape[0], H, 2, 2 * H), o.dtype, o, (nc + 1) * it,
                      (nc * nc * it, 2 * nc * it, nc * it, it))


def _full_tables(basis, H, swap):
    """Full gather tables ``(idx, sgn)``, each (2, n_coef, n_coef): ``P = Σ_part sgn·spectrum[idx]``.

    Built with the same strided views as the O(H) assembly (so the two cannot disagree); the
    first row and column have one part only (the other has sign 0).
    """
    nc = 2 * H + 1
    m = 8 * (2 * H - 1)
    tables = []
    for src, dtype in ((basis._pm_idx_swap if swap else basis._pm_idx, np.intp),
                       (basis._pm_sgn_swap if swap else basis._pm_sgn, float)):
        g = np.ascontiguousarray(src, dtype=dtype)[None, :]
        out = np.zeros((2, nc, nc), dtype=dtype)
        out[0, 0, :] = g[0, m:m + nc]
        out[0, 1:, 0] = g[0, m + nc:]
        toeplitz, hankel = _strided_parts(g, H, nc)
        _block_view(out[0:1], H, nc)[...] = toeplitz
        _block_view(out[1:2], H, nc)[...] = hankel
        tables.append(out)
    return tuple(tables)


@dataclass(frozen=True)
class FourierBasis(LowRankProducts):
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
        if self.auto_samples is not None:
            _validate.flag("auto_samples", self.auto_samples)
        n_freq = nh * nu
        if self.n_samples is None:
            k = default_n_samples(n_freq)
            auto = True if self.auto_samples is None else self.auto_samples
        else:
            k = _validate.positive_int("n_samples", self.n_samples)
            auto = bool(self.auto_samples) if self.auto_samples is not None else False
            if k < 2 * n_freq + 1:
                raise ArgumentError(
                    f"`n_samples` must be >= 2*n_harmonics*subharmonic + 1 = {2 * n_freq + 1} "
                    f"to represent {n_freq} harmonics, got {k}."
                )
        object.__setattr__(self, "n_harmonics", nh)
        object.__setattr__(self, "subharmonic", nu)
        object.__setattr__(self, "n_samples", k)
        object.__setattr__(self, "auto_samples", auto)
        H = n_freq
        # ~20 table entries per harmonic (index + value), and what one element's AFT holds per
        # sample while a Newton step runs: states, phases, forces and partials, their spectra,
        # the line search's copies (measured 350-370 bytes per sample, one element, K = 1e6-4e6)
        _memory.require(16.0 * 24 * H + AFT_BYTES_PER_SAMPLE * k,
                        f"`n_harmonics` = {nh}, `n_samples` = {k} (subharmonic {nu}): the Fourier basis "
                        f"tables and one element's AFT samples ({AFT_BYTES_PER_SAMPLE} bytes per sample)",
                        "use fewer harmonics or samples (the default n_samples is enough for smooth laws).")
        n = np.arange(1, H + 1)
        object.__setattr__(self, "_k", n)
        object.__setattr__(self, "_orders", n / nu)
        object.__setattr__(self, "_neg_orders", -self._orders)  # (−o)·a of differentiate, negated once
        # Gather tables of the AFT and of the product matrix, all O(H) (never (H, H)): the
        # Toeplitz (k - j) and Hankel (k + j) parts of a product matrix are strided views of
        # two short vectors of 2x2 blocks (see :meth:`product_matrix_from_rfft`).
        _set_tables(self, H, k)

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
        spec = np.zeros(a.shape[:-1] + (self.n_samples // 2 + 1,), dtype=complex)
        # fill real and imaginary parts through a float view: no complex temporaries
        view = spec.view(float)
        np.multiply(a.take(self._syn_idx, axis=-1), self._syn_scale * (scale / self.n_samples),
                    out=view[..., : 2 * self.n_freq + 2])
        return spec

    def to_time(self, a):
        """Inverse AFT half: coefficients (..., n_coef) -> samples (..., K)."""
        a = np.asarray(a, dtype=float)
        if a.shape[-1] != self.n_coef:
            raise ValueError(
                f"`a` must have last dimension n_coef = {self.n_coef}, got shape {a.shape}."
            )
        return self.synthesise(a)

    def synthesise(self, a):
        """:meth:`to_time` without the checks, for the assembly's hot path: ``a`` a float array (..., n_coef)."""
        if self._dense:
            return a @ self._syn_mat
        spec = np.zeros(a.shape[:-1] + (self.n_samples // 2 + 1,), dtype=complex)
        # the factor K of the normalised inverse is folded into the (float view of the) spectrum
        np.multiply(a.take(self._syn_idx, axis=-1), self._syn_scale, out=spec.view(float)[..., : 2 * self.n_freq + 2])
        return _IRFFT(spec, self.n_samples)

    @property
    def dense_synthesis(self):
        """The dense real DFT matrix ``E`` (n_coef, K) of :meth:`synthesise`, ``a @ E``, or ``None``.

        Set for ``K <= DENSE_DFT_MAX_SAMPLES``, where the synthesis is that one product; larger
        bases synthesise by an inverse FFT.  Never modify it.
        """
        return self._syn_mat if self._dense else None

    def analysis_matrix(self):
        """:meth:`coefficients_from_rfft` as a matrix ``T`` (2·(K//2 + 1), n_coef): ``spectrum @ T``.

        Column ``j`` holds the one scale of the half-spectrum entry coefficient ``j`` gathers, so
        the product computes the same products as the gather-and-scale (for finite spectra).
        Built once per basis; never modify it.
        """
        T = self.__dict__.get("_ana_matrix")
        if T is None:
            T = np.zeros((2 * (self.n_samples // 2 + 1), self.n_coef))
            T[self._ana_idx, np.arange(self.n_coef)] = self._ana_scale
            object.__setattr__(self, "_ana_matrix", T)
        return T

    @property
    def dense_analysis(self):
        """The dense real DFT matrix ``T`` (K, n_coef) of :meth:`to_frequency`, ``x @ T``, or ``None``.

        Set where :attr:`dense_synthesis` is (``K <= DENSE_DFT_MAX_SAMPLES``): the mean ``1/K``,
        ``(2/K)·sin`` and ``(2/K)·cos`` of each harmonic at the sample phases, correctly rounded
        (as the synthesis).  Its products are as accurate as the FFT's (measured, random forces
        at K = 32-128: 7e-17 to 1.3e-16 of max|x| against 4e-17 to 7e-17), but constant samples
        give harmonics of rounding size instead of exact zeros: the product matrices of the
        Jacobian stay on the FFT.  Built once per basis; never modify it.
        """
        if not self._dense:
            return None
        T = self.__dict__.get("_ana_dense")
        if T is None:
            T = _shared_matrix(self.n_freq, self.n_samples, True)
            object.__setattr__(self, "_ana_dense", T)
        return T

    def to_frequency(self, x):
        """Forward AFT half: samples (..., K) -> coefficients (..., n_coef) of the first H harmonics."""
        x = np.asarray(x, dtype=float)
        if x.shape[-1] != self.n_samples:
            raise ValueError(
                f"`x` must have last dimension n_samples = {self.n_samples}, got shape {x.shape}."
            )
        return self.coefficients_from_rfft(self.half_spectrum(x))

    def half_spectrum(self, x):
        """``rfft(x).view(float)``: the interleaved (re, im) half-spectrum of float samples (..., K).

        The hot-path form (no checks), accepted by :meth:`coefficients_from_rfft` and
        :meth:`product_matrix_from_rfft`; a real FFT at every K (see ``DENSE_DFT_MAX_SAMPLES``).
        """
        if type(x) is not np.ndarray or x.dtype != _FLOAT or x.ndim == 0 or not x.flags.aligned:
            # the kernel takes aligned native float64 arrays only; scipy.fft converts the rest
            return scipy.fft.rfft(x, axis=-1).view(float)
        return _RFFT(x).view(float)

    def coefficients_from_rfft(self, spectrum):
        """Coefficients (..., n_coef) from ``rfft(x)`` of samples, viewed as interleaved floats.

        ``spectrum`` is ``scipy.fft.rfft(x, axis=-1).view(float)`` (:meth:`half_spectrum`), shape
        (..., 2·(K//2 + 1)): lets a caller transform forces and partial derivatives in one call.
        """
        out = spectrum.take(self._ana_idx, axis=-1)
        out *= self._ana_scale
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
        o, neg = self._orders, self._neg_orders
        for _ in range(order):
            prev = out
            out = np.empty_like(prev)
            out[..., 0] = 0.0
            # into the output's strided halves: no temporaries (the products of −o·a and o·a)
            np.multiply(neg, prev[..., 2::2], out=out[..., 1::2])
            np.multiply(o, prev[..., 1::2], out=out[..., 2::2])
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
        if g.shape[-1] != self.n_samples:
            raise ValueError(
                f"`g` must have last dimension n_samples = {self.n_samples}, got shape {g.shape}."
            )
        return self.product_matrix_from_rfft(self.half_spectrum(g))

    def product_matrix_from_rfft(self, spectrum, out=None, *, swap=False):
        """:meth:`product_matrix` from ``rfft(g).view(float)`` (see :meth:`coefficients_from_rfft`).

        Parameters
        ----------
        spectrum : ndarray, shape (..., 2·(K//2 + 1))
            ``rfft(g).view(float)``, e.g. from :meth:`half_spectrum`.
        out : ndarray, shape (..., n_coef, n_coef), optional
            C-contiguous float array to write into.
        swap : bool
            Return ``P·Π`` instead, ``Π`` the permutation that swaps the sine and cosine
            columns of every harmonic (the mean column stays): with a column scaling it gives
            ``P·D`` and the other per-harmonic rotations of the Jacobian without a second pass.

        Returns
        -------
        ndarray, shape (..., n_coef, n_coef)

        Notes
        -----
        The entries of the Toeplitz part depend on ``i - j`` only and those of the Hankel part
        on ``i + j`` only: both are gathered into short vectors (``8(2H - 1)`` entries) that
        strided views read row by row, so the memory is O(H) besides the result.
        """
        lead = spectrum.shape[:-1]
        spec = spectrum.reshape(-1, spectrum.shape[-1])
        p = spec.shape[0]
        H, nc = self.n_freq, self.n_coef
        if out is None:
            out = np.empty(lead + (nc, nc))
        o = out.reshape(p, nc, nc)
        full = self._pm_full
        if full is not None:  # small n_coef: one gather of both parts (see PM_TABLE_MAX_COEF)
            idx, sgn = full[bool(swap)]
            for i in range(p):
                g = spec[i].take(idx)
                g *= sgn
                np.add(g[0], g[1], out=o[i])
            return out
        idx, sgn = (self._pm_idx_swap, self._pm_sgn_swap) if swap else (self._pm_idx, self._pm_sgn)
        g = spec.take(idx, axis=1)  # take, not fancy indexing: ~6x faster on 2-D
        g *= sgn
        m = 8 * (2 * H - 1)  # entries of v_0, v_1, w_0, w_1; then the first row, then the first column
        o[:, 0, :] = g[:, m:m + nc]
        o[:, 1:, 0] = g[:, m + nc:]
        # C order matters: the block views address the buffers by strides
        toeplitz, hankel = _strided_parts(g, H, nc)
        np.add(toeplitz, hankel, out=_block_view(o, H, nc))
        return out

    def product_tables(self, swap=False):
        """The full gather tables ``(idx, sgn)`` of :meth:`product_matrix_from_rfft`, or ``None``.

        Each (2, n_coef, n_coef): ``P = sgn[0]·spectrum[idx[0]] + sgn[1]·spectrum[idx[1]]`` (the
        Toeplitz and the Hankel part; ``P·Π`` with ``swap``).  Held for ``n_coef <=
        PM_TABLE_MAX_COEF`` only (``None`` beyond); never modify them.
        """
        full = self._pm_full
        return None if full is None else full[bool(swap)]

    def product_matrix_sum(self, spectra, swap, factors):
        """``Σ_t P_t(g_t)·diag(c_t)``: a sum of product matrices with column factors, in one call.

        This is the Jacobian block of an element: its partials enter as ``P(∂f/∂x)``,
        ``P(∂f/∂x')·ΩD`` (that is ``P·Π`` times a column factor), and so on.

        Parameters
        ----------
        spectra : ndarray, shape (T, 2·(K//2 + 1))
            Half-spectra of the sampled ``g_t`` (:meth:`half_spectrum`), C-contiguous.
        swap : tuple of T bool
            Per term: ``P·Π`` instead of ``P`` (see :meth:`product_matrix_from_rfft`).
        factors : sequence of T ndarray (n_coef,) or None
            Column factors ``c_t``; ``None`` for none.  An array (n_coef, n_coef) holding ``c_t``
            in every row gives the same products by numpy's contiguous loop (faster than the
            broadcast row).

        Returns
        -------
        ndarray, shape (n_coef, n_coef)
            A new array (C-contiguous; it may be a view of a larger fresh buffer).
        """
        if type(swap) is not tuple:  # the hot path passes a tuple: the cache key as it is
            swap = tuple(bool(sw) for sw in swap)
        L = spectra.shape[-1]
        tables = self._pm_sum_cache.get((swap, L))
        if tables is None:
            # one gather for all terms: term t reads its own row of the flattened spectra
            if self._pm_full is not None:
                parts = [self._pm_full[bool(sw)] for sw in swap]
            else:
                parts = [(self._pm_idx_swap, self._pm_sgn_swap) if sw else (self._pm_idx, self._pm_sgn)
                         for sw in swap]
            idx = np.stack([ix + t * L for t, (ix, _) in enumerate(parts)])
            sgn = np.stack([sg for _, sg in parts])
            tables = self._pm_sum_cache[(swap, L)] = (idx, sgn)
        idx, sgn = tables
        g = spectra.take(idx)
        g *= sgn
        T = len(swap)
        if self._pm_full is not None:
            # (T, 2, n_coef, n_coef): the Toeplitz and Hankel part of every term, added
            P = np.add(g[:, 0], g[:, 1], out=g[:, 0])
        else:
            # the O(H) strided assembly of all T terms at once (see product_matrix_from_rfft)
            H, nc = self.n_freq, self.n_coef
            m = 8 * (2 * H - 1)
            P = np.empty((T, nc, nc))
            P[:, 0, :] = g[:, m:m + nc]
            P[:, 1:, 0] = g[:, m + nc:]
            toeplitz, hankel = _strided_parts(g, H, nc)
            np.add(toeplitz, hankel, out=_block_view(P, H, nc))
        # the same operations in the same order as product matrices summed one by one (in place:
        # the terms are summed in order as add.reduce over the leading axis does)
        for t, c in enumerate(factors):
            if c is not None:
                P[t] *= c
        out = P[0]
        for t in range(1, T):
            out += P[t]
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
