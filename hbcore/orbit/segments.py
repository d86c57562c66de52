"""Layer: orbit.  The recorded pieces of one period of the event-driven flow (:mod:`hbcore.orbit.flow`).

A period is recorded as segments in one mode each (:class:`Segment`: its dense output and the
monodromy at its start); :func:`segment_groups` finds the segment of each time.  A closed-form
segment's dense output is :class:`Closed` (an empty one's :class:`Still`); its forcing terms,
the system's and those of the limits given as series, are merged by :func:`merged_terms`.
"""

import numpy as np

__all__ = ["Closed", "Segment", "Still", "event_kind", "merged_terms", "segment_groups"]


class Segment:
    """A recorded piece ``[t0, t1]`` in one mode: its dense output ``sol`` and ``phi0``, the
    monodromy matrix at ``t0`` after the saltation there (``None`` without the variational
    equations), from which :meth:`PeriodFlow.sample_monodromy` continues ``Φ(τ)`` inside it."""

    __slots__ = ("t0", "t1", "modes", "sol", "phi0")

    def __init__(self, t0, t1, modes, sol, phi0=None):
        self.t0, self.t1, self.modes, self.sol, self.phi0 = t0, t1, modes, sol, phi0


def merged_terms(freqs, series, n):
    """The forcing's terms ``(ω, sin amplitude (n,) or None, cos amplitude or None)`` with the
    limits' series ``(freqs, sin (k, n), cos (k, n))`` added: one term a frequency (one (cos, sin)
    state pair each), harmonics whose amplitudes are all zero left out."""
    w = [np.array([float(wk) for wk, _, _ in freqs])]
    a = [np.array([np.zeros(n) if s is None else np.broadcast_to(s, (n,)) for _, s, _ in freqs]).reshape(-1, n)]
    b = [np.array([np.zeros(n) if c is None else np.broadcast_to(c, (n,)) for _, _, c in freqs]).reshape(-1, n)]
    for fk, A, B in series:
        live = np.any(A != 0, axis=1) | np.any(B != 0, axis=1)
        w.append(np.asarray(fk, dtype=float)[live])
        a.append(A[live])
        b.append(B[live])
    w, a, b = np.concatenate(w), np.concatenate(a), np.concatenate(b)
    key, first, inv = np.unique(np.round(w, 12), return_index=True, return_inverse=True)
    sa, sb = np.zeros((key.size, n)), np.zeros((key.size, n))
    np.add.at(sa, inv, a)
    np.add.at(sb, inv, b)
    return [(float(w[i]), sa[k], sb[k]) for k, i in enumerate(first)]


def segment_groups(segments, tau):
    """``(segment, mask)`` for each recorded segment some of the times ``tau`` fall in (a time on
    an edge belongs to the segment that starts there; past the last edge, to the last)."""
    edges = np.array([s.t1 for s in segments])
    idx = np.minimum(np.searchsorted(edges, tau, side="right"), len(segments) - 1)
    for k in np.unique(idx):
        yield segments[k], idx == k


class Closed:
    """Dense output of a closed-form segment (callable like solve_ivp's ``sol``, with ``ts``)."""

    def __init__(self, states, t0, t1, m, A=None, steps=32):
        self._states, self._m = states, m
        self.A = A  # the segment's matrix when it is not the mode's A_lin (affine sliders)
        self.ts = np.linspace(t0, t1, max(3, 1 + int(np.ceil(steps * (t1 - t0) / max(t1 - t0, 1e-300)))))
        self.sol = self

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return self._states(t)[:, : self._m].T


class Still:
    """Stand-in for an empty segment's solve_ivp result."""

    def __init__(self, y, m):
        self.sol = lambda t, y=y: np.repeat(np.asarray(y)[:, None], np.size(t), axis=1)
        self.sol.ts = None


def event_kind(before, after):
    if after == 0:
        return "stick"
    if before == 0:
        return "stick_exit"
    return "reversal"
