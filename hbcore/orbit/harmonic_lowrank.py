"""Layer: orbit.  Low-rank changes of the HB Jacobian between Newton steps.

:class:`LowRankChanges`, a mixin of :class:`hbcore.orbit.harmonic.HBProblem`.

The dense Jacobian is J_lin(Ω) plus element blocks that are linear in the sampled partials
(d_x, d_v, d_balance) at a given Ω.  A semi-smooth law (exact friction: piecewise-constant
partials) changes them only at the samples whose state changed between Newton steps, so
J(a) − J(a_ref) = U V of rank (changed samples) × (rows of the element's direction): the
same blocks built in factored form (FourierBasis.sample_vectors), no new assembly.
"""

import numpy as np

__all__ = ["LowRankChanges"]


class LowRankChanges:
    """``jacobian_change``: the change of the dense Jacobian in factored form (module docstring)."""

    _jac_ref = None  # (evaluation key, per-element partials) of the last dense Jacobian or change
    #: set by the first jacobian_change call: from then on jacobian() keeps its partials (a copy
    #: of K samples per partial, ~2 µs; a problem that never asks for changes does not pay it)
    _track_changes = False

    def _change_eligible(self):
        """Elements whose Jacobian blocks the factored mode of :meth:`_blocks` builds."""
        ok = self.__dict__.get("_change_ok")
        if ok is None:
            ok = not self.sparse and not self.multi_inputs and not any(
                p.balance and any(not q.balance and q.w @ p.w for q in self._plans) for p in self._plans)
            self._change_ok = ok
        return ok
    def _partials_now(self):
        """``(key, partials)`` of the cached evaluation, or None when no change can be formed."""
        if not self._change_eligible():
            return None
        per = self._cache[2]
        parts = []
        for p in self._plans:
            ev = per[p.index]
            if ev.tangent:
                return None
            f = ev.forces
            # copies: an element may hand out a buffer it reuses at the next call
            parts.append(tuple(None if g is None else np.array(g, dtype=float)
                               for g in (f.d_x, f.d_v, f.d_balance if p.balance else None)))
        return self._cache_key, parts
    def jacobian_change(self, a, omega, a_ref, *, max_rank=None):
        """``J(a) − J(a_ref)`` at one ``omega`` as a low-rank product ``U @ V``, or None.

        ``a_ref`` must be the point of the last :meth:`jacobian` or :meth:`jacobian_change`
        call at the same ``omega`` (the partials there are kept from the first call of this
        method on, which therefore returns None); then the change comes from the
        samples where the elements' partials differ (compared sample by sample), in factored
        form (:meth:`FourierBasis.sample_vectors`), without assembling ``J(a)``.  ``a`` becomes
        the reference of the next call.

        Parameters
        ----------
        a, a_ref : ndarray, shape (n,)
        omega : float
        max_rank : int, optional
            Return None rather than a change of more columns.

        Returns
        -------
        (U, V) with U (n, r), V (r, n), or None
            None when ``a_ref`` is not the kept reference, the problem is sparse, an element
            gives a full tangent, has several inputs or is coupled to a balance element, the
            set of partials an element returns changed, or the rank exceeds ``max_rank``.
        """
        omega = float(omega)
        self._track_changes = True
        ref = self._jac_ref
        if ref is None or ref[0] != (np.asarray(a_ref, dtype=float).tobytes(), omega):
            return None
        self._evaluate(a, omega)
        now = self._partials_now()
        if now is None:
            return None
        change = {}
        K = self.basis.n_samples
        rank = 0
        for p, old, new in zip(self._plans, ref[1], now[1]):
            if any((g is None) != (h is None) for g, h in zip(old, new)):
                return None
            pairs = [(np.broadcast_to(g, (K,)), np.broadcast_to(h, (K,))) for g, h in zip(old, new) if g is not None]
            if not pairs:
                continue
            mask = pairs[0][0] != pairs[0][1]
            for g, h in pairs[1:]:
                mask |= g != h
            idx = np.flatnonzero(mask)
            if not idx.size:
                continue
            rank += idx.size * p.support.size
            if max_rank is not None and rank > max_rank:
                return None
            values = np.stack([h[idx] - g[idx] for g, h in pairs])
            ana, syn = self.basis.sample_vectors(idx)
            change[p.index] = (values, syn, ana)
        self._jac_ref = now
        nc, n = self.n_coef, self.n_unknowns
        if not change:
            return np.zeros((n, 0)), np.zeros((0, n))
        blocks = self._blocks(a, omega, change={k: v[:2] for k, v in change.items()})
        groups = {}  # (element, row DOF) -> its column block of U and row block of V
        for e, i, j, rows in blocks:
            Vb = groups.get((e, i))
            if Vb is None:
                Vb = groups[(e, i)] = np.zeros((rows.shape[0], n))
            Vb[:, j * nc:(j + 1) * nc] += rows
        U = np.zeros((n, sum(v.shape[0] for v in groups.values())))
        c = 0
        for (e, i), Vb in groups.items():
            m = Vb.shape[0]
            U[i * nc:(i + 1) * nc, c:c + m] = change[e][2]
            c += m
        return U, np.concatenate(list(groups.values()))
