"""Layer: analysis.  The coarse level of the sweep's multilevel predictor, and the ranking of its starts.

The sweep (:mod:`hbcore.analysis.sweep`, module docstring "Multilevel predictor") solves the
point first on a basis of fewer harmonics and prolongs the result; :class:`CoarseLevel` keeps
those coarse solutions along the sweep, :func:`rank_starts` orders the fine starts by residual.
"""

import numpy as np

from .._krylov import RecycledLU
from ..continuation.march import Work

__all__ = ["CoarseLevel", "rank_starts"]


class CoarseLevel:
    """The coarse level of the multilevel predictor (module docstring, "Multilevel predictor").

    It keeps the coarse solutions at the frequencies of the sweep's last converged points, each
    one checked to be the coarse image of the fine solution there (same branch).
    """

    def __init__(self, problem, coarse, options, solve):
        self.solve = solve  # solve(problem, omega, x0, options, workspace) -> NewtonResult (sweep.newton_at)
        self.coarse = coarse
        self.options = options
        self.nf, self.nc = problem.n_coef, coarse.n_coef
        self.history = []  # (omega, coarse x) at the omegas of the sweep's history
        self.pending = None  # (omega, coarse x) solved for the point being solved
        self.work = Work()  # the coarse solves' work so far
        self.workspace = RecycledLU()

    @property
    def steps(self):
        """Coarse Newton steps so far."""
        return self.work.n_iter

    def restrict(self, x):
        return x.reshape(-1, self.nf)[:, :self.nc].ravel()

    def prolong(self, xc):
        xc = xc.reshape(-1, self.nc)
        out = np.zeros((xc.shape[0], self.nf))
        out[:, :self.nc] = xc
        return out.ravel()

    def predict(self, history, omega):
        """Fine starts ``x_f(Ω₁) + P(x_c(Ω) − x_c(Ω₁))`` and ``P x_c(Ω)``, or ``()`` (coarse level
        not aligned, or its solve failed)."""
        self.pending = None
        if not history or not self.history or self.history[-1][0] != history[-1][0]:
            return ()
        w1, c1 = self.history[-1]
        guess = c1
        if len(self.history) >= 2 and self.history[-2][0] != w1:
            w0, c0 = self.history[-2]
            guess = c1 + (c1 - c0) * (omega - w1) / (w1 - w0)
        res = self.work.add(self.solve(self.coarse, omega, guess, self.options, self.workspace))
        if not res.success:
            return ()
        self.pending = (omega, res.x)
        return history[-1][1] + self.prolong(res.x - c1), self.prolong(res.x)

    def accept(self, omega, x, restart):
        """The fine point at ``omega`` converged to ``x``; ``restart``: the sweep's history restarted."""
        if restart:
            self.history = []
        xc = self.pending[1] if self.pending is not None and self.pending[0] == omega else None
        if xc is None or not self._same_branch(xc, x):
            xc = self._reanchor(omega, x)
        if xc is None:
            self.history = []
            return
        self.history = (self.history + [(omega, xc)])[-2:]

    def anchor(self, history):
        """The coarse solutions at the frequencies of ``history`` (fine ``(Ω, x)`` pairs), or ``[]``.

        The level's own history where it is aligned, else a coarse Newton from the fine
        solution's truncation, checked to be its image (what a fold crossing on this level
        starts from: :meth:`hbcore.analysis.sweep.SweepPolicy._cross_here`)."""
        known = dict(self.history)
        out = []
        for omega, x in history:
            xc = known.get(omega)
            xc = self._reanchor(omega, x) if xc is None else xc
            if xc is None:
                return []
            out.append((omega, xc))
        return out

    def _reanchor(self, omega, x):
        """The coarse solution at ``omega`` by a coarse Newton from the fine solution ``x``'s
        truncation, or ``None`` when it fails or lands on another branch."""
        res = self.work.add(self.solve(self.coarse, omega, self.restrict(x), self.options, self.workspace))
        return res.x if res.success and self._same_branch(res.x, x) else None

    def _same_branch(self, xc, x):
        """The coarse solution is the image of ``x``: within 25 % of its truncation (truncation
        changes friction solutions by a few percent from Nh/4 to Nh; another branch by O(1))."""
        r = self.restrict(x)
        return float(np.linalg.norm(xc - r)) <= 0.25 * max(float(np.linalg.norm(r)), 1e-300)


def rank_starts(problem, omega, starts, last_win):
    """The fine starts sorted by ``‖R(g, Ω)‖₂``, smallest first, with their scaled residuals.

    Several predictions: the one with the smallest residual is tried first (an AFT costs little
    beside the O(n³) steps it may save: on smooth slip pieces the secant wins, at stick-slip
    points the coarse-corrected or the padded coarse start).  Their residuals become Newton's
    ``r0`` (:func:`hbcore.analysis.sweep.newton_at`), and the start that won last time (``last_win``: its position
    counted from the end of ``starts``, where the coarse starts are) is evaluated last: the problem caches its last evaluation, which Newton's first
    Jacobian then reuses when that start wins again.  The order of the evaluations changes
    nothing else (the ranking is stable on the positions, as ``sorted`` on the starts was).

    Returns
    -------
    (list of ndarray, list of ndarray, int)
        The starts and their residuals ``R/scale`` in rank order, and the winner's position
        from the end (-1 the last start).
    """
    n = len(starts)
    last = n + last_win
    order = [j for j in range(n) if j != last] + ([last] if 0 <= last < n else [])
    keys = [0.0] * n
    resid = [None] * n
    scale = problem.residual_scale
    for j in order:
        r = problem.residual(starts[j], omega)
        keys[j] = float(np.linalg.norm(r))
        resid[j] = r / scale  # bit for bit sweep.newton_at's fun(g)
    rank = sorted(range(n), key=keys.__getitem__)
    return [starts[j] for j in rank], [resid[j] for j in rank], rank[0] - n
