"""The periodic play (stop) operator: the exact settled state of elastic dry friction.

A Jenkins element is a spring ``kt`` in series with a slider of limit ``F``; with ``y`` the slider
position its force is ``f = kt·(x − y)`` and ``|f| <= F``.  Sampled in time order, the slider
obeys the return map (exact for an input monotone between samples, which a Fourier series
sampled finely is)::

    y_k = clip(y_{k−1}, l_k, u_k),      l_k = x_k − r_k,  u_k = x_k + r_k,  r_k = F_k / kt.

The map over one period, ``P = clip_{K−1} ∘ … ∘ clip_0``, is again a clip ``clip(·, A, B)``:
compositions of clips are clips, ``clip(clip(y, a1, b1), a2, b2) = clip(y, clip(a1, a2, b2),
clip(b1, a2, b2))``.  So the periodic state is found **exactly, without marching periods**:

* ``A < B``: the slider never slips (the intervals ``[l_k, u_k]`` share ``[A, B]``) and every
  ``y0`` in ``[A, B]`` is periodic; the choice here is the midpoint ``(A + B)/2``, the state a
  slowly decaying excitation leaves behind, which is also continuous with the slipping branch;
* ``A = B``: ``P`` is the constant ``A``: the unique periodic state is ``y0 = A``.

For a batch of inputs the prefix compositions ``(A_k, B_k)`` come from a Hillis-Steele scan
(``log2 K`` vectorised steps, no Python loop over samples) and ``y_k = clip(y0, A_k, B_k)``.  A
single input (one Jenkins slider, the common case) takes a shorter road to the same numbers: the
intervals share a point exactly when ``L = max_k l_k < U = min_k u_k`` (then ``[A, B] = [L, U]``);
otherwise the periodic state at the sample ``k*`` of ``L`` is ``L`` itself (looking back from
``k*``, the slider was at most ``U <= L`` at the sample of ``U`` and since then could only be
pushed up, to some ``l_j <= L``), so one march from ``k*`` gives the period, a running minimum of
``u`` while the slider slips down and a running maximum of ``l`` while it slips up, one vectorised
``accumulate`` per reversal (:func:`_march`).  Max and min do no arithmetic, so both roads give
bit-identical states.  ``y`` only takes bound
values, so the samples where it equals its own bound are the slip samples; the last of them at
or before ``k`` is the **anchor** ``s(k)`` and ``y_k`` equals its bound, so the consistent
tangent is exact and sparse::

    f_k = kt·x_k − kt·x_{s(k)} ± F_{s(k)}       (+ for a lower bound, − for an upper one)

(two half-weighted anchors in the never-slipping case).
"""

import numpy as np

__all__ = ["periodic_play", "PlayState", "loop_work"]


class PlayState:
    """Result of :func:`periodic_play` for inputs of shape (..., K).

    Attributes
    ----------
    y : ndarray, shape (..., K)
        Slider positions of the periodic state.
    anchor : ndarray of int, shape (2, ..., K)
        Sample ``j`` whose bound each ``y_k`` equals (the last slip at or before ``k``, cyclically),
        weighted by ``weight``; ``sign`` says which bound.
    sign : ndarray, shape (2, ..., K)
        ``+1`` for the lower bound ``l_j = x_j − r_j`` (force ``+F``), ``−1`` for the upper one.
    weight : ndarray, shape (2, ..., K)
        ``(1, 0)`` when slipping occurs in the period, ``(½, ½)`` when it never does.
    slips : ndarray of bool, shape (...,)
        Whether the slider slips anywhere in the period.
    slipping : ndarray of bool, shape (..., K)
        Samples at which the slider is at a bound (the instantaneous tangent is zero there).
    """

    def __init__(self, y, anchor, sign, weight, slips, slipping):
        self.y = y
        self.anchor = anchor
        self.sign = sign
        self.weight = weight
        self.slips = slips
        self.slipping = slipping

    def sticking(self):
        """Samples where the slider sticks, bool (..., K)."""
        return ~self.slipping


def periodic_play(x, r):
    """Exact periodic state of the play operator of radius ``r`` for the input samples ``x``.

    Parameters
    ----------
    x : ndarray, shape (..., K)
        Input samples over one period, in time order (the period wraps round).
    r : float or ndarray broadcastable to x
        Play radius ``F/kt >= 0`` (may vary in time: a varying normal load).

    Returns
    -------
    PlayState
    """
    x = np.asarray(x, dtype=float)
    r = np.broadcast_to(np.asarray(r, dtype=float), x.shape)
    lower = x - r
    upper = x + r
    state = _single_play(lower, upper) if x.ndim == 1 else None
    if state is None:
        state = _anchored(x.shape, lower, upper, *_scan_play(lower, upper))
    return state


#: Reversals of one slider a period beyond which :func:`_single_play` leaves the input to the scan
#: (each costs one pass over the rest of the period: a chattering input is cheaper scanned).
MAX_REVERSALS = 64


def _march(lower, upper, y):
    """``y_k = clip(y_{k−1}, l_k, u_k)`` for every ``k`` from ``y_{−1} = y``, the slider just pushed up
    (so it can next only be pushed down), one ``accumulate`` per reversal; ``None`` after more
    than :data:`MAX_REVERSALS` of them."""
    K = lower.size
    out = np.empty(K)
    k, down = 0, True
    for _ in range(MAX_REVERSALS + 1):
        if down:  # slipping down or sticking: y is the running minimum of u while it stays above l
            c = np.minimum.accumulate(upper[k:])
            np.minimum(c, y, out=c)
            bad = c < lower[k:]
        else:
            c = np.maximum.accumulate(lower[k:])
            np.maximum(c, y, out=c)
            bad = c > upper[k:]
        i = int(bad.argmax())
        if not bad[i]:
            out[k:] = c
            return out
        out[k:k + i] = c[:i]
        if i:
            y = c[i - 1]
        k += i
        down = not down
    return None


def _single_play(lower, upper):
    """The :class:`PlayState` of one input (shape (K,)) without the scan, or ``None`` (a chattering input)."""
    K = lower.size
    ks = int(lower.argmax())
    L, U = lower[ks], upper.min()
    if L < U:  # the intervals share [L, U]: every state there is periodic; the midpoint
        # y = (max_j l_j + min_j u_j)/2: two half-weighted anchors
        anchor = np.empty((2, K), dtype=np.intp)
        anchor[0], anchor[1] = ks, int(upper.argmin())
        sign = np.empty((2, K))
        sign[0], sign[1] = 1.0, -1.0
        return PlayState(np.full(K, 0.5 * (L + U)), anchor, sign, np.full((2, K), 0.5), np.asarray(False),
                         np.zeros(K, dtype=bool))
    # the periodic state at the sample of max l is that l: march the period from there
    rest = _march(np.concatenate((lower[ks + 1:], lower[:ks])), np.concatenate((upper[ks + 1:], upper[:ks])), L)
    if rest is None:
        return None
    y = np.empty(K)
    y[ks] = L
    y[ks + 1:] = rest[:K - ks - 1]
    y[:ks] = rest[K - ks - 1:]
    return _anchored_single(lower, upper, y)


def _scan_play(lower, upper):
    """``(y, slips)`` of a batch of inputs by the Hillis-Steele scan of the prefix compositions."""
    K = lower.shape[-1]
    # prefix compositions clip(., A_k, B_k) of the per-sample clips (Hillis-Steele scan);
    # A_k <= B_k always, so each composition is a max then a min (A and B stacked: 3 calls a level)
    AB = np.stack([lower, upper])
    d = 1
    while d < K:
        t = np.maximum(AB[..., :-d], AB[0, ..., d:])
        np.minimum(t, AB[1, ..., d:], out=t)
        AB[..., d:] = t
        d *= 2
    A, B = AB[0], AB[1]
    AK, BK = A[..., -1:], B[..., -1:]
    slips = (AK >= BK)[..., 0]
    # slipping somewhere: the period map is the constant A_K, the unique periodic state
    y = np.minimum(np.maximum(AK, A), B)
    if not np.all(slips):
        # never slipping: every state in [A_K, B_K] is periodic; take the midpoint
        y = np.where(slips[..., None], y, 0.5 * (AK + BK))
    return y, slips


def _anchored_single(lower, upper, y):
    """:func:`_anchored` of one slipping input (shape (K,)), without its batch broadcasting."""
    K = y.size
    at_lower = y == lower
    slipping = y == upper
    slipping |= at_lower
    last = np.maximum.accumulate(np.where(slipping, np.arange(K), -1))
    first = int(slipping.argmax())  # there is a slip: the sample of max l is one
    last[:first] = last[-1]  # the last slip of the period carries over the wrap
    anchor = np.empty((2, K), dtype=last.dtype)
    anchor[:] = last
    sign = np.empty((2, K))
    sign[0] = np.where(at_lower[last], 1.0, -1.0)
    sign[1] = -1.0
    weight = np.zeros((2, K))
    weight[0] = 1.0
    return PlayState(y, anchor, sign, weight, np.asarray(True), slipping)


def _anchored(shape, lower, upper, y, slips):
    """The :class:`PlayState` of the periodic positions ``y``: slip samples, anchors, signs, weights."""
    K = shape[-1]
    sl = slips[..., None]
    # y only ever takes bound values (max/min, no arithmetic): equality finds the slip samples
    at_lower = (y == lower) & sl
    at_upper = (y == upper) & sl & ~at_lower
    slipping = at_lower | at_upper
    k = np.arange(K)
    last = np.maximum.accumulate(np.where(slipping, k, -1), axis=-1)
    a0 = np.where(last < 0, last[..., -1:], last)  # the last slip of the period carries over the wrap
    np.maximum(a0, 0, out=a0)
    s0 = np.where(np.take_along_axis(at_lower, a0, axis=-1), 1.0, -1.0)
    if np.all(slips):
        anchor = np.stack([a0, a0])
        sign = np.stack([s0, -np.ones(shape)])
        w0 = np.ones(shape)
    else:
        # never slipping: y = (max_j l_j + min_j u_j)/2
        jl = np.broadcast_to(np.argmax(lower, axis=-1)[..., None], shape)
        ju = np.broadcast_to(np.argmin(upper, axis=-1)[..., None], shape)
        anchor = np.stack([np.where(sl, a0, jl), np.where(sl, a0, ju)])
        sign = np.stack([np.where(sl, s0, 1.0), np.broadcast_to(-1.0, shape)])
        w0 = np.where(sl, 1.0, 0.5) * np.ones(shape)
    return PlayState(y, anchor, sign, np.stack([w0, 1.0 - w0]), slips, slipping)


def loop_work(x, f, stiffness, limit):
    """Work ``∮ f dx`` of a Jenkins element over the sampled period, exact for piecewise-monotone x.

    Between samples the input moves monotonically from ``x_{k−1}`` to ``x_k``; along that
    segment the force rises with slope ``kt`` until it reaches ``±F`` and then stays there, so
    the work of each segment is a trapezoid plus a rectangle, integrated exactly.

    Parameters
    ----------
    x, f : ndarray, shape (..., K)
        Input and periodic force samples (from :func:`periodic_play`).
    stiffness, limit : float or ndarray broadcastable to (..., 1)
        ``kt`` and a constant slip force ``F``.

    Returns
    -------
    ndarray, shape (...,)
    """
    x = np.asarray(x, dtype=float)
    f = np.asarray(f, dtype=float)
    kt = np.asarray(stiffness, dtype=float)
    F = np.asarray(limit, dtype=float)
    dx = x - np.roll(x, 1, axis=-1)
    f0 = np.roll(f, 1, axis=-1)
    target = np.where(dx >= 0, F, -F)
    trial = f0 + kt * dx
    saturates = np.abs(trial) > F
    with np.errstate(divide="ignore", invalid="ignore"):
        dx1 = np.where(saturates, (target - f0) / kt, dx)
    work = np.where(saturates, 0.5 * (f0 + target) * dx1 + target * (dx - dx1), 0.5 * (f0 + f) * dx)
    return work.sum(axis=-1)
