"""Layer: foundation.  The real FFT kernels of the AFT: scipy's pocketfft without its dispatch.

Used by :mod:`hbcore.fourier`; the results are bit-identical to ``scipy.fft.rfft``/``irfft``.
"""

import numpy as np
import scipy.fft

__all__ = ["bare_pocketfft"]


def bare_pocketfft():
    """``(rfft, irfft)`` on the last axis by scipy's pocketfft kernels, without ``scipy.fft``'s dispatch.

    ``scipy.fft.rfft`` spends ~10 µs a call in its backend dispatch and argument handling before
    the kernel runs (2-4 µs at the K = 64-256 of a harmonic-balance residual); the kernels
    themselves are the same, so the results are bit-identical.  ``pypocketfft`` is a private
    module of scipy: it is used only if it is there and reproduces ``scipy.fft`` exactly on a
    probe (checked once at import), else the public functions are used.  One thread, as
    ``scipy.fft`` uses by default.
    """
    def public_rfft(x):
        return scipy.fft.rfft(x, axis=-1)

    def public_irfft(spec, n):
        return scipy.fft.irfft(spec, n=n, axis=-1)

    try:
        from scipy.fft._pocketfft import pypocketfft as kernels

        r2c, c2r = kernels.r2c, kernels.c2r
        axes = (-1,)

        def rfft(x):
            return r2c(x, axes, True, 0, None, 1)

        def irfft(spec, n):
            # spec: complex, last axis n // 2 + 1 long (no padding here); inorm 2: divide by n,
            # the "backward" normalisation of scipy.fft.irfft
            return c2r(spec, axes, n, False, 2, None, 1)

        probe = np.random.default_rng(0).standard_normal((3, 20))
        spec = public_rfft(probe)
        if not (np.array_equal(rfft(probe), spec) and np.array_equal(irfft(spec, 20), public_irfft(spec, 20))):
            return public_rfft, public_irfft
    except Exception:  # pragma: no cover - another scipy layout: the public functions
        return public_rfft, public_irfft
    return rfft, irfft
