"""Layer: declaration.  The low-rank form of the product matrices of :class:`~hbcore.FourierBasis` (issue 11).

For partials non-zero at a few samples (high ``Nh``: ``hbcore.orbit.harmonic_lowrank``) a
Jacobian block is ``ana @ (values · syn)``, of rank the number of samples, without the
``(n_coef, n_coef)`` assembly.  A base of :class:`~hbcore.FourierBasis`: these are its methods.
"""

import numpy as np

__all__ = ["LowRankProducts"]


class LowRankProducts:
    """:meth:`sample_vectors` and :meth:`product_rows_sum` of :class:`~hbcore.FourierBasis`."""

    __slots__ = ()

    def sample_vectors(self, idx):
        """Synthesis rows and analysis columns of the samples ``idx``: ``P(g)`` in factored form.

        ``P(g) = Σ_j ana[:, j] g_j syn[j]`` over all samples (``K > 2H``: the AFT of the first
        ``H`` harmonics is exact), so a ``g`` that is non-zero only at ``idx`` gives
        ``P(g) = ana @ (g[idx, None] * syn)``: rank ``len(idx)``.

        Parameters
        ----------
        idx : array_like of int, shape (m,)

        Returns
        -------
        ana : ndarray, shape (n_coef, m)
        syn : ndarray, shape (m, n_coef)
            ``to_time(a)[idx] = syn @ a``.
        """
        idx = np.asarray(idx, dtype=np.intp)
        K = self.n_samples
        trig = self.__dict__.get("_sample_trig")
        if trig is None:  # sin and cos of the K sample phases: a gather instead of m·H sin/cos
            phase = (2.0 * np.pi / K) * np.arange(K)
            trig = (np.sin(phase), np.cos(phase))
            object.__setattr__(self, "_sample_trig", trig)
        # the phase index k·j reduced exactly in integers, as _synthesis_matrix does
        m = np.outer(idx, self._k)
        np.remainder(m, K, out=m)
        syn = np.empty((idx.size, self.n_coef))
        syn[:, 0] = 1.0
        syn[:, 1::2] = trig[0].take(m)
        syn[:, 2::2] = trig[1].take(m)
        ana = syn.T * (2.0 / K)
        ana[0] *= 0.5
        return ana, syn

    def product_rows_sum(self, syn, values, swap, factors):
        """The right factor of :meth:`product_matrix_sum` for partials non-zero at a few samples.

        With ``ana, syn = sample_vectors(idx)`` and ``values[t]`` the values of ``g_t`` at
        ``idx``, ``Σ_t P_t(g_t)·diag(c_t) = ana @ product_rows_sum(syn, values, swap, factors)``.

        Parameters
        ----------
        syn : ndarray, shape (m, n_coef)
        values : ndarray, shape (T, m)
        swap, factors
            As in :meth:`product_matrix_sum` (an (n_coef, n_coef) factor holds ``c_t`` in
            every row; its first row is used).

        Returns
        -------
        ndarray, shape (m, n_coef)
        """
        swapped = None
        out = np.zeros(syn.shape)
        for t, (sw, c) in enumerate(zip(swap, factors)):
            if sw and swapped is None:
                swapped = np.empty_like(syn)  # syn·Π: the sin and cos columns of each harmonic swapped
                swapped[:, 0] = syn[:, 0]
                swapped[:, 1::2] = syn[:, 2::2]
                swapped[:, 2::2] = syn[:, 1::2]
            term = (swapped if sw else syn) * values[t][:, None]
            if c is not None:
                term *= c[0] if np.ndim(c) == 2 else c
            out += term
        return out
