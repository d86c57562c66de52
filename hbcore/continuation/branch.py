"""Layer: solvers.  Results of the generic continuation: :class:`Branch` (struct of arrays) and :class:`SpecialPoint`."""

import logging
import types
from dataclasses import dataclass, field

import numpy as np

from ..curves import ContinuationCurve, alias, point_index
from ..status import Status
from .options import ContinuationStatus

__all__ = ["Branch", "BranchPoint", "SpecialPoint", "confirm_folds", "join_halves"]

logger = logging.getLogger("hbcore.continuation")


@dataclass(frozen=True, eq=False)
class SpecialPoint:
    """A located zero of a test function on a branch.

    Attributes
    ----------
    kind : str
        ``'fold'``, ``'corner'`` (a kink of a non-smooth branch the step crossed; ``data['turn']``:
        the branch turns back in λ there) or the name of a user test function.
    index : int
        Index of the branch point just before the special point; the special point lies between
        points ``index`` and ``index + 1`` (also ``data['bracket']``).
    lam : float
    x : ndarray, shape (n,)
    data : mapping
        ``bracket`` (the two indices), ``located`` (False when the location solve failed: then
        ``x`` and ``lam`` are a linear interpolation, not a solution), ``tangent`` (shape
        ``(n + 1,)``), ``value`` (the test function at the located point), ``values`` (the
        test function at the two bracketing points).
    """

    kind: str
    index: int
    lam: float
    x: np.ndarray
    data: object = field(default_factory=dict)

    @property
    def located(self):
        return bool(self.data.get("located", False))

    def __repr__(self):
        return (
            f"SpecialPoint(kind={self.kind!r}, index={self.index}, lam={self.lam:.12g}, "
            f"located={self.located})"
        )


@dataclass(frozen=True)
class BranchPoint:
    """One point of a generic continuation (:meth:`Branch.solution`): converged by construction.

    Attributes
    ----------
    x : ndarray, shape (n,)
    lam : float
    tangent : ndarray, shape (n + 1,)
    n_iter, n_fev, n_jev : int
    """

    x: np.ndarray
    lam: float
    tangent: np.ndarray = field(repr=False)
    n_iter: int = 0
    n_fev: int = 0
    n_jev: int = 0
    success = True
    status = Status.CONVERGED


@dataclass(frozen=True, eq=False)
class Branch(ContinuationCurve):
    """A computed solution branch as a struct of arrays (``m`` points, ``n`` unknowns).

    A :class:`~hbcore.Curve` of the generic kind (no ``omega``/``rms``: the measure is ``norm``
    and the ``record``): ``parameter`` ``'lam'``, ``values`` = ``lam``, every point converged,
    ``n_iter`` = ``newton_iterations``, ``stable`` from ``record['stable']`` when recorded.

    Attributes
    ----------
    lam : ndarray, shape (m,)
    x : ndarray, shape (m, n)
    tangent : ndarray, shape (m, n + 1)
        Unit tangents (in the scaled norm) oriented along the branch.
    norm : ndarray, shape (m,)
        ``‖x‖₂`` per point.
    newton_iterations : ndarray of int, shape (m,)
        Newton iterations that produced each point.
    ds : ndarray, shape (m,)
        Arclength-parameter distance ``⟨t, z_k − z_{k−1}⟩_W`` to the previous point (0 for
        the first); for regular steps this is the step length used.
    on_grid : ndarray of bool, shape (m,)
        Points that lie exactly on a requested λ value (``lam_grid`` or the ``lams`` of
        :func:`sweep_or_continue`).
    step_kind : ndarray of str, shape (m,)
        How each point was obtained: ``'start'``, ``'arclength'`` (predictor–corrector step),
        ``'natural'`` (fixed-λ sweep step) or ``'located'`` (inserted at a grid value or bound).
    special_points : tuple of SpecialPoint
        Ordered along the branch.
    status : Status
        ``RUNNING``, ``FINISHED`` or ``FAILED`` (:class:`~hbcore.ContinuationStatus` is
        :class:`~hbcore.Status`).
    message : str
    n_steps, n_failed_steps : int
        Accepted steps and rejected attempts.
    n_fev, n_jev : ndarray of int, shape (m,)
        Calls of ``problem.residual`` and ``problem.jacobian`` per point: those made since the
        previous point (rejected steps, halvings, located events included; the evaluations after
        the last point on it), so they sum to the run's (``total_fev``, ``total_jev``).
    record : mapping of str to ndarray, shape (m, ...)
        Per-point values returned by the ``record(x, lam)`` callable.
    test_values : mapping of str to ndarray, shape (m,)
        User test functions evaluated at every point.
    """

    lam: np.ndarray
    x: np.ndarray
    tangent: np.ndarray
    norm: np.ndarray
    newton_iterations: np.ndarray
    n_fev: np.ndarray
    n_jev: np.ndarray
    ds: np.ndarray
    on_grid: np.ndarray
    step_kind: np.ndarray
    special_points: tuple
    status: ContinuationStatus
    message: str
    n_steps: int = 0
    n_failed_steps: int = 0
    record: object = field(default_factory=lambda: types.MappingProxyType({}))
    test_values: object = field(default_factory=lambda: types.MappingProxyType({}))

    @property
    def success(self):
        """``True`` only when the continuation finished normally (not ``'failed'``)."""
        return self.status == ContinuationStatus.FINISHED

    # ------------------------------------------------------------ the Curve interface
    parameter = "lam"

    values = alias("lam")

    @property
    def stable(self):
        """``record['stable']`` when the caller recorded it, else ``None``."""
        st = self.record.get("stable") if hasattr(self.record, "get") else None
        return None if st is None else np.asarray(st, dtype=bool)

    def table(self):
        """One dict per point: ``lam``, ``norm``, ``step_kind``, ``on_grid``, ``converged``,
        ``status``, ``n_iter``, ``stable`` (empty when not recorded) and every scalar ``record``."""
        stable = self.stable
        scalars = {k: np.asarray(v) for k, v in self.record.items()
                   if k != "stable" and np.asarray(v).shape == (self.n_points,)}
        status = self.point_status
        rows = []
        for i in range(self.n_points):
            row = {"lam": float(self.lam[i]), "norm": float(self.norm[i]), "step_kind": str(self.step_kind[i]),
                   "on_grid": bool(self.on_grid[i]), "converged": True, "status": status[i],
                   "n_iter": int(self.newton_iterations[i]), "stable": "" if stable is None else bool(stable[i])}
            row.update({k: v[i].item() for k, v in scalars.items()})
            rows.append(row)
        return rows

    @property
    def folds(self):
        """The special points of kind ``'fold'``."""
        return tuple(p for p in self.special_points if p.kind == "fold")

    @property
    def n_points(self):
        return int(self.lam.shape[0])

    def __len__(self):
        return self.n_points

    def solution(self, i):
        """Point ``i`` as a :class:`BranchPoint` (the generic continuation knows no harmonic
        balance: its solution is the unknowns ``x`` at ``λ``, with the tangent and the work)."""
        i = point_index(i, self.n_points)
        return BranchPoint(x=self.x[i].copy(), lam=float(self.lam[i]), tangent=self.tangent[i].copy(),
                           n_iter=int(self.newton_iterations[i]), n_fev=int(self.n_fev[i]), n_jev=int(self.n_jev[i]))

    def plot(self, ax=None, *, measure="norm", **options):
        """Plot ``measure`` (``'norm'``, a ``record`` key or ``f(branch)``) against λ, special points marked."""
        from ..plot import plot_response

        return plot_response(self, ax, measure=measure, **options)

    @property
    def arclength(self):
        """Cumulative Euclidean chord length of ``(x, λ)`` along the branch, shape ``(m,)``."""
        z = np.column_stack([self.x, self.lam])
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(z, axis=0), axis=1))])

    def __repr__(self):
        m = self.n_points
        n = self.x.shape[1] if self.x.ndim == 2 else 0
        span = f"[{self.lam.min():.6g}, {self.lam.max():.6g}]" if m else "[]"
        kinds = {}
        for p in self.special_points:
            kinds.setdefault(p.kind, []).append(f"{p.lam:.6g}")
        sp = "; ".join(f"{k} ×{len(v)} at λ = {', '.join(v)}" for k, v in kinds.items()) or "none"
        return (
            f"Branch(n_points={m}, n={n}, lam in {span}, status={self.status.value.lower()!r}, "
            f"success={self.success})\n"
            f"  special points: {sp}\n"
            f"  work: {self.n_steps} steps ({self.n_failed_steps} rejected), "
            f"{self.total_fev} residual / {self.total_jev} Jacobian evaluations\n"
            f"  {self.message}"
        )



def _reversed_specials(back):
    """Special points of the ``direction=-1`` half, re-indexed for the reversed order."""
    m = back.n_points
    out = []
    for p in reversed(back.special_points):
        i = m - 2 - p.index
        data = dict(p.data, bracket=(i, i + 1))
        if data.get("tangent") is not None:
            data["tangent"] = -data["tangent"]
        out.append(SpecialPoint(p.kind, i, p.lam, p.x, types.MappingProxyType(data)))
    return out


def join_halves(back, fwd):
    """One branch from the ``direction=-1`` and ``+1`` halves that share their first point.

    The ``-1`` half is reversed (its tangents negated), so the result is ordered along the
    arclength; special points are re-indexed, records and test values joined the same way.
    """
    m = back.n_points
    rev = slice(None, None, -1)

    def cat(a, b):
        return np.concatenate([a[rev], b[1:]])

    joined = {name: cat(getattr(back, name), getattr(fwd, name))
              for name in ("lam", "x", "norm", "newton_iterations", "on_grid", "step_kind")}
    for name in ("n_fev", "n_jev"):  # the shared first point: both halves' work on it
        joined[name] = cat(getattr(back, name), getattr(fwd, name))
        if fwd.n_points:
            joined[name][m - 1] += getattr(fwd, name)[0]
    joined["tangent"] = np.concatenate([-back.tangent[rev], fwd.tangent[1:]])
    # reversed: the distance to the new predecessor
    joined["ds"] = np.concatenate([[0.0], back.ds[1:][::-1], fwd.ds[1:]])
    specials = _reversed_specials(back)
    for p in fwd.special_points:
        i = p.index + m - 1
        specials.append(SpecialPoint(p.kind, i, p.lam, p.x, types.MappingProxyType(dict(p.data, bracket=(i, i + 1)))))
    record = {k: cat(back.record[k], fwd.record[k]) for k in back.record}
    values = {k: cat(back.test_values[k], fwd.test_values[k]) for k in back.test_values}
    for arr in [*joined.values(), *record.values(), *values.values()]:
        arr.setflags(write=False)
    failed = ContinuationStatus.FAILED in (back.status, fwd.status)
    return Branch(
        **joined,
        special_points=tuple(specials),
        status=ContinuationStatus.FAILED if failed else ContinuationStatus.FINISHED,
        message=f"direction -1: {back.message} direction +1: {fwd.message}",
        n_steps=back.n_steps + fwd.n_steps,
        n_failed_steps=back.n_failed_steps + fwd.n_failed_steps,
        record=types.MappingProxyType(record),
        test_values=types.MappingProxyType(values),
    )


def confirm_folds(lam, x, specials, start_direction=0):
    """Keep the folds where the branch really turns back in λ (non-smooth laws), one per turn.

    The fold test function ``t_λ`` comes from the tangent, i.e. from ``J`` at one point.  For a
    piecewise-smooth residual (an exact gap ``k·max(x − g, 0)``, friction) ``J`` jumps whenever
    an AFT sample crosses a kink, and near a fold, where ``t_λ`` is small, such a jump flips its
    sign without the curve turning: sign changes come in close pairs (the exact gap reported ~30
    folds where the curve has one).  The robust evidence of a fold is the branch itself: λ has
    a local extremum at point ``i`` when the secants ``λ_i − λ_{i−1}`` and ``λ_{i+1} − λ_i``
    have opposite signs.  Each such turn keeps the located ``t_λ`` zero of the steps next to
    it that lies furthest in the turning direction; a turn with none is reported at the branch
    point itself (``data['located_by'] = 'branch extremum'``).  ``t_λ`` zeros not next to a turn
    are dropped.  For smooth laws every genuine fold is next to its turn, so nothing changes.
    Other test functions pass through.

    ``start_direction`` (the sign of the start tangent's λ component, 0 if unknown) stands for the
    secant before point 0: a fold in the first step turns the branch before any secant can show it
    (a sweep's fold crossing starts next to the fold it is called for).  Such a turn keeps only a
    located ``t_λ`` zero of the first step; none is made up at the start.
    """
    lam = np.asarray(lam, dtype=float)
    folds = [p for p in specials if p.kind == "fold"]
    if not folds or lam.size < 3:
        return tuple(specials)
    d = np.diff(lam)
    tol = 1e-13 * (1.0 + np.abs(lam[:-1]))
    # (a list of ints: the loops below read it entry by entry, without numpy scalars)
    sign = np.where(d > tol, 1, np.where(d < -tol, -1, 0)).tolist()
    # carry the last non-zero secant direction over flat steps (repeated grid values)
    last = 0
    for k in range(len(sign)):
        if sign[k] == 0:
            sign[k] = last
        else:
            last = sign[k]
    turns = [i for i in range(1, len(sign)) if sign[i - 1] and sign[i] and sign[i - 1] != sign[i]]
    first = [p for p in folds if p.index == 0]
    if start_direction and sign[0] and np.sign(start_direction) != sign[0] and first:
        turns.insert(0, 0)
    # a turn at a corner is the corner's (reported as 'corner', never as a fold)
    at_corner = {j for p in specials if p.kind == "corner" for j in (p.index, p.index + 1)}
    turns = [i for i in turns if i not in at_corner]
    kept = []
    used = set()
    maxima = {}  # id of a kept turn -> it is a maximum of λ (the turns' kinds, for the kink merge)
    for i in turns:
        up = (sign[i - 1] if i else start_direction) > 0  # a maximum of λ at point i
        near = [p for p in (first if i == 0 else folds) if p.index in (i - 1, i) and id(p) not in used]
        if near:
            best = max(near, key=lambda p: p.lam if up else -p.lam)
            used.add(id(best))
            kept.append(best)
            maxima[id(best)] = up
        else:
            kept.append(SpecialPoint("fold", i, float(lam[i]), np.array(x[i], dtype=float), types.MappingProxyType(
                {"bracket": (i, i + 1), "located": True, "tangent": None, "value": None, "values": None,
                 "located_by": "branch extremum"})))
            maxima[id(kept[-1])] = up
    # the last step: a turn there cannot be seen yet (no point after it); keep its fold
    kept += [p for p in folds if p.index >= lam.size - 2 and id(p) not in used and p not in kept]
    dropped = len(folds) - sum(1 for p in kept if p.data.get("located_by") != "branch extremum")
    if dropped:
        logger.info("folds: %d sign change(s) of t_λ without a turn of the branch in λ dropped", dropped)
    kept = _merge_kink_turns(sorted(kept, key=lambda p: p.index), maxima, lam)
    others = [p for p in specials if p.kind != "fold"]
    return tuple(sorted(others + kept, key=lambda p: p.index))


#: Turns of the branch at kinks closer in λ than this fraction of the branch's λ range are a
#: sampling artefact, dropped in pairs (:func:`_merge_kink_turns`).  Measured on the exact gap
#: (docs/contact.md; Nh = 15, 512 samples): the pairs span 2e-4 .. 2.2e-3 in Ω of a 6.0 range
#: (at most 4e-4 of it), its two folds 1.23 apart.
KINK_TURN_FRACTION = 1e-2


def _kink_turn(p):
    """A turn of the branch at a kink: ``t_λ`` jumps sign there instead of passing zero (the
    located value is not small beside the bracket's), or no ``t_λ`` zero is next to it."""
    if p.data.get("located_by") == "branch extremum" or not p.located:
        return True
    value, values = p.data.get("value"), p.data.get("values")
    if value is None or values is None or None in values:
        return False
    return abs(value) > 1e-6 * max(abs(values[0]), abs(values[1]))


def _merge_kink_turns(turns, maxima, lam):
    """Drop pairs of consecutive turns at kinks that are closer in λ than
    :data:`KINK_TURN_FRACTION` of the branch's λ range, smallest pair first.

    An exact non-smooth law sampled by the AFT (a gap, a slider) makes the branch a chain of
    smooth pieces joined at kinks, each where a sample crosses the switching surface; near a
    fold, where ``t_λ`` is small, the kinks turn the chain back and forth in λ by tiny amounts,
    more of them the shorter the step (the exact gap: 2 folds at the default step, 24 at ds =
    0.005).  Each pair (a maximum and the minimum next to it, or the reverse) removed keeps the
    outer turns, so a zig-zag up to a fold leaves the one turn at its largest λ.  Smooth folds
    (a located zero of ``t_λ``) are never dropped.  ``maxima``: ``id(turn) -> True`` for a
    maximum of λ, ``False`` for a minimum (turns not in it, at the branch's last step, stay).
    """
    if len(turns) < 2 or lam.size < 2:
        return turns
    delta = KINK_TURN_FRACTION * float(np.max(lam) - np.min(lam))
    turns = list(turns)
    while True:
        kinds = [maxima.get(id(p)) for p in turns]
        pairs = [(abs(turns[k].lam - turns[k + 1].lam), k) for k in range(len(turns) - 1)
                 if kinds[k] is not None and kinds[k + 1] is not None and kinds[k] != kinds[k + 1]
                 and _kink_turn(turns[k]) and _kink_turn(turns[k + 1])]
        pairs = [pk for pk in pairs if pk[0] < delta]
        if not pairs:
            break
        _, k = min(pairs)
        # the neighbours of the pair stand for it: each keeps the more extreme of itself and the
        # dropped turn of its type (a maximum beside a maximum), so the chain's extreme survives
        for j, dropped in ((k - 1, turns[k + 1]), (k + 2, turns[k])):
            if 0 <= j < len(turns) and kinds[j] is not None and kinds[j] == maxima[id(dropped)]:
                turns[j] = _extreme(turns[j], dropped, kinds[j])
                maxima[id(turns[j])] = kinds[j]
        del turns[k:k + 2]
    return turns


def _extreme(a, b, maximum):
    """The turn of ``a`` and ``b`` further in its direction (the larger λ for a maximum)."""
    return (b if b.lam > a.lam else a) if maximum else (b if b.lam < a.lam else a)
