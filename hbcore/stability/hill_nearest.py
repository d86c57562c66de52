"""Layer: analysis.  The best resolved copy of each Floquet exponent, refined on the Hill pencil.

Hill's method needs ``2·n_dof`` of the ``2n`` eigenvalues of the pencil
``Z(s) = s² J₂ + s J₁ + J`` (:mod:`hbcore.stability.hill`): the best resolved copy of each
Floquet exponent (the copy whose periodic factor has its centroid in ``|c| <= 1/2``), where the
dense eigensolver computes all ``2n`` at ``O((2n)³)`` (3.4 ms for the ``62 × 62`` companion form
of a Duffing point at ``Nh = 15``, 19 ms at ``Nh = 50``).  Here each one is refined from an
approximation by residual inverse iteration on ``Z(s) p = 0`` (:meth:`Pencil.refine`: one LU
of ``Z(σ)``, ``n × n``, real for a real exponent, and a triangular solve a step), moved to the
best resolved copy ``s + ikΩ/ν`` (``P_n → P_{n+k}``) where its centroid says so
(:func:`refined_copies`), and checked: the copies one harmonic over must be eigenpairs too,
nearly (:data:`RESOLVED`), else the spectrum may hold eigenvalues that are copies of nothing and
the subset cannot decide the selection.  Along a branch the starts are the last points'
copies extrapolated along it (:func:`warm_starts`).  The caller
(:meth:`hbcore.stability.Hill.analyse`) applies its selection rule to the refined copies and
falls back to the dense solver whenever the rule cannot be decided on them (:func:`collide`:
also where two of them are a nearly defective pair).
"""

import cmath
import math
import weakref

import numpy as np
import scipy.linalg

__all__ = ["Pencil", "good_copies", "refined_copies", "low_harmonics", "to_harmonics", "from_harmonics", "centroid",
           "remember", "warm_starts", "collide"]

_ZGETRF, _ZGETRS = scipy.linalg.lapack.get_lapack_funcs(("getrf", "getrs"), dtype=np.complex128)
_DGETRF, _DGETRS = scipy.linalg.lapack.get_lapack_funcs(("getrf", "getrs"), dtype=np.float64)

#: A correction of the factor above this (relative) moves the LU's shift ``σ`` to the current
#: ``s``: from a start that far the contraction ``|s − σ|``/separation is too slow to pay.
CHORD = 1e-2

#: A step that contracts the correction by less than this moves ``σ`` to the current ``s`` too.
RATE = 1e-2

#: A start whose exponent is within this (over Ω/ν) of the real axis is refined in real
#: arithmetic: a real exponent (a complex exponent's real iteration turns complex by itself).
REAL = 1e-12

#: The iteration stops once the correction left, ``change²/last`` at the measured rate, is
#: below this (the factor is then at rounding, and ``s`` is taken from it).
PREDICTED = 1e-16

#: Residual inverse iteration stops when its correction of the unit eigenvector and its step in
#: ``s`` (over ``Ω/ν``) are both below this (the eigenvalue then agrees with the dense solver's
#: to ~1e-14 relative, measured).
CONVERGED = 1e-13

#: Largest backward error of the copies one harmonic over of a refined copy: beyond it the
#: spectrum is not resolved well enough for the subset to decide the selection (measured on
#: the test cases: 1e-16 on Duffing at Nh 15-50, 1e-7-1e-5 at Nh 5-9 and on a 2-DOF chain at
#: Nh 7, 6e-5-1e-3 on friction tanh(v/1e-2) at Nh 20, where a low-index eigenvalue that is a
#: copy of nothing outranks one of the exponents).
RESOLVED = 1e-6

#: Backward error ``‖Z(s) p‖ / ((|s|²‖J₂‖ + |s|‖J₁‖ + ‖J‖) ‖p‖)`` of an eigenpair to rounding.
EXACT = 1e-14


def to_harmonics(p, H):
    """Complex harmonics ``P_n``, ``n = −H..H``, of coefficients ``p`` (..., 2H + 1) in the layout
    of :mod:`hbcore.fourier` (real or complex entries); harmonic ``n`` at index ``H + n``."""
    out = np.empty(p.shape[:-1] + (2 * H + 1,), dtype=complex)
    ps, pc = p[..., 1::2], p[..., 2::2]
    out[..., H] = p[..., 0]
    out[..., H + 1:] = 0.5 * (pc - 1j * ps)
    out[..., :H] = (0.5 * (pc + 1j * ps))[..., ::-1]
    return out


def from_harmonics(C, H):
    """The inverse of :func:`to_harmonics`: coefficients (..., 2H + 1), complex."""
    out = np.empty(C.shape, dtype=complex)
    pos, neg = C[..., H + 1:], C[..., :H][..., ::-1]
    out[..., 0] = C[..., H]
    out[..., 1::2] = 1j * (pos - neg)
    out[..., 2::2] = pos + neg
    return out


def centroid(C):
    """Spectral centroid ``Σ n |P_n|² / Σ |P_n|²`` of harmonics ``C`` (n_dof, 2H + 1)."""
    w = np.sum(C.real ** 2 + C.imag ** 2, axis=0)
    H = (w.size - 1) // 2
    return float(w @ np.arange(-H, H + 1)) / max(float(w.sum()), 1e-300)


class Pencil:
    """``Z(s) = s² J₂ + s J₁ + J`` and the refinement of its eigenpairs (:func:`good_copies`).

    ``unit_mass``: ``J₂`` is the identity (then ``Z(s)`` is ``J + s J₁`` plus ``s²`` on the diagonal)."""

    def __init__(self, J, J1, J2, unit_mass=False):
        self.J, self.J1, self.J2 = J, J1, J2
        self.n = n = J.shape[0]
        self.unit_mass = bool(unit_mass)
        # J₂p, J₁p, Jp in one real product ((3n, n); (2n, n) without J₂ = I)
        self._stack = np.concatenate([J1, J] if self.unit_mass else [J2, J1, J])
        self._norms = None

    @property
    def norms(self):
        """``(‖J₂‖₁, ‖J₁‖₁, ‖J‖₁)`` (computed when first read)."""
        if self._norms is None:
            n = self.n
            nrm = np.abs(self._stack).reshape(-1, n, n).sum(axis=1).max(axis=1)
            self._norms = np.concatenate([[1.0], nrm]) if self.unit_mass else nrm
        return self._norms

    def matrix(self, s):
        """``Z(s)``, (n, n): real for a real ``s`` (a Python or numpy float), else complex."""
        if self.unit_mass:
            Z = s * self.J1
            Z += self.J
            Z.ravel()[::self.n + 1] += s * s
            return Z
        return (s * s) * self.J2 + s * self.J1 + self.J

    def products(self, p):
        """``[J₂p; J₁p; Jp]`` (3n,) or (3n, k) of ``p`` (n,) or (n, k), real or complex (one real
        product: a complex ``p`` enters as its real and imaginary parts side by side)."""
        if not np.iscomplexobj(p):
            q = self._stack @ p
        else:
            p = np.ascontiguousarray(p)
            q = (self._stack @ p.view(np.float64).reshape(self.n, -1)).view(np.complex128)
            if p.ndim == 1:
                q = q[:, 0]
        return np.concatenate([p, q]) if self.unit_mass else q

    def _products(self, p):
        """``(J₂p, J₁p, Jp)`` of ``p`` (n,) or (n, k)."""
        q = self.products(p)
        n = self.n
        return q[:n], q[n:2 * n], q[2 * n:]

    def backward_error(self, s, p):
        """``‖Z(s) p‖₁ / ((|s|²‖J₂‖₁ + |s|‖J₁‖₁ + ‖J‖₁) ‖p‖₁)``: of ``s`` (k,) and ``p`` (n, k),
        or of one pair (a float)."""
        q2, q1, q0 = self._products(p)
        s = np.asarray(s)
        a = np.abs(s)
        nrm = self.norms
        scale = (a * a * nrm[0] + a * nrm[1] + nrm[2]) * np.sum(np.abs(p), axis=0)
        r = (s * s) * q2 + s * q1 + q0
        num = np.sum(np.abs(r), axis=0)
        if np.all(scale > 0):  # (np.errstate costs more than the division)
            out = num / scale
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                out = np.where(scale > 0, num / scale, np.inf)
        return float(out) if out.ndim == 0 else out

    def refine(self, s, p, omega_nu, max_steps=12):
        """Residual inverse iteration (Neumaier 1985) from ``(s, p)``: ``(s, p)`` converged, or ``None``.

        One LU of ``Z(σ)``, ``σ`` the start, serves every step: ``s`` the root of the Rayleigh
        functional ``pᴴ Z(s) p = 0`` nearest the last and ``p ∝ Z(σ)⁻¹ ((σ + s) J₂ + J₁) p``
        (``p − Z(σ)⁻¹ Z(s) p`` without its cancellation: ``Z(σ) − Z(s) = (σ − s)((σ + s) J₂ +
        J₁)``), linear at the rate ``|s − σ|``/separation, a triangular solve a step, until the
        correction of ``p`` and the step of ``s`` (over ``Ω/ν``) are both below
        :data:`CONVERGED`.  Where a correction is above :data:`CHORD` or the contraction is
        slower than :data:`RATE` a step, ``σ`` moves to the current ``s`` (a new LU: Newton's
        method, Ruhe 1973, when every step does so).  A real ``s`` with a real ``p`` (a real
        exponent) stays in real arithmetic, an LU a quarter of the complex one's cost."""
        n = self.n
        real = isinstance(s, float) or (getattr(s, "imag", 0.0) == 0 and (not np.iscomplexobj(p) or not p.imag.any()))
        if not real and abs(s.imag) <= REAL * omega_nu:
            # a start on the real axis up to rounding (a real exponent carried as complex): its
            # factor turned real (by the phase of its largest entry), the iteration real
            k = int(np.argmax(np.abs(p)))
            p, s, real = (p * (abs(p[k]) / p[k])).real, s.real, True
        stack, unit = self._stack, self.unit_mass
        if real:
            s = float(s.real if hasattr(s, "real") else s)
            p = np.array(p.real if np.iscomplexobj(p) else p, dtype=float)
            getrf, getrs = _DGETRF, _DGETRS
        else:
            s = complex(s)
            p = np.array(p, dtype=complex)
            getrf, getrs = _ZGETRF, _ZGETRS
        p /= math.sqrt(np.vdot(p, p).real)
        pp = 1.0  # |p|²: p is kept at pᴴ(y − p) = 0, so |y|² = |p|² + |y − p|² (no norm computed)
        lu = None
        last = None
        factored = 0
        for _ in range(max_steps):
            if lu is None:
                if factored == 4:
                    return None
                sigma = s
                lu, piv, info = getrf(self.matrix(sigma), overwrite_a=True)
                factored += 1
                if info != 0:
                    return None
            pc = p if real else p.conj()
            q = (stack @ p) if real else (stack @ p.view(np.float64).reshape(n, 2)).view(np.complex128)
            if unit:  # J₂ = I: pᴴJ₂p = |p|², J₂p = p
                q = q.reshape(2, n)
                s_new = _nearest_root(pp, *(q @ pc).tolist(), s)
                q2, q1 = p, q[0]
            else:
                q = q.reshape(3, n)  # J₂p, J₁p, Jp
                s_new = _nearest_root(*(q @ pc).tolist(), s)
                q2, q1 = q[0], q[1]
            if s_new is None:
                return None
            if real and isinstance(s_new, complex):  # the exponent is not real: on in complex arithmetic
                return self.refine(s_new, p.astype(complex), omega_nu, max_steps)
            y, info = getrs(lu, piv, (sigma + s_new) * q2 + q1, overwrite_b=True)
            py = pc @ y
            py = float(py) if real else complex(py)
            if info != 0 or py == 0 or not cmath.isfinite(py):
                return None
            y *= pp / py  # pᴴ(y − p) = 0: y is p plus its correction
            r = y - p
            rr = float((r @ r) if real else (r.conj() @ r).real)
            change = math.sqrt(rr / pp)
            step = abs(s_new - s) / omega_nu
            p, s, pp = y, s_new, pp + rr
            if change <= CONVERGED and step <= CONVERGED:
                return s, p / math.sqrt(pp)
            if last is not None and change * change <= PREDICTED * last:
                # the error left, change²/last at this rate, is at rounding: s from the last p
                p = p / math.sqrt(pp)
                pc = p if real else p.conj()
                q = (stack @ p) if real else (stack @ p.view(np.float64).reshape(n, 2)).view(np.complex128)
                coef = (q.reshape(-1, n) @ pc).tolist()
                s = _nearest_root(*([1.0] + coef if unit else coef), s)
                if s is None or (real and isinstance(s, complex)):
                    return None
                return s, p
            if change > CHORD or (last is not None and change > RATE * last):
                lu, last = None, None  # too slow from this σ: a new LU at the current s
            else:
                last = change
        return None


def _nearest_root(a, b, c, s):
    """The root of ``a x² + b x + c`` nearest ``s`` (``None`` if there is none); Python scalars.
    Real coefficients with complex roots give a complex root."""
    if a == 0:
        return -c / b if b != 0 else None
    d = b * b - 4.0 * a * c
    disc = cmath.sqrt(d) if (isinstance(d, complex) or d < 0) else math.sqrt(d)
    if (b.conjugate() * disc).real < 0:
        disc = -disc
    q = -0.5 * (b + disc)
    if q == 0:
        return 0.0 * s
    r1, r2 = q / a, c / q
    return r1 if abs(r1 - s) <= abs(r2 - s) else r2


def low_harmonics(n_dof, H, H_low):
    """Indices (n_dof·(2H_low + 1),) of the harmonics ``0..H_low`` of every dof in the layout of ``H`` pairs."""
    return (np.arange(n_dof)[:, None] * (2 * H + 1) + np.arange(2 * H_low + 1)[None, :]).ravel()


def good_copies(pencil, starts, n_dof, H, omega_nu):
    """The best resolved copy of each Floquet exponent, refined on the pencil from approximations.

    Each start ``(s, p)`` with ``Im s >= 0`` (the conjugate of a refined copy is one too) goes
    through :meth:`Pencil.refine`; a copy whose centroid ``c`` is then beyond ``1/2`` is moved to
    ``s + ikΩ/ν``, ``P_n → P_{n+k}``, ``k`` its rounded centroid, and refined once more.

    Parameters
    ----------
    pencil : Pencil
    starts : iterable of (complex, ndarray (n,))
        Approximate eigenpairs (e.g. of the pencil truncated to fewer harmonics, padded).
    n_dof, H : int
        Layout of ``p``: n_dof blocks of ``2H + 1`` coefficients.
    omega_nu : float
        ``Ω/ν``, the spacing of the copies.

    Returns
    -------
    (s, P, safe) or None
        The distinct refined copies and their conjugates ``s`` (k,), periodic factors ``P`` (k, n)
        (unit norm) and, for each, whether it is resolved (:data:`RESOLVED`; near ``|c| = 1/2``
        also its neighbour copy to rounding); ``None`` when the refinement fails on one.
    """
    out = refined_copies(pencil, starts, n_dof, H, omega_nu)
    return None if out is None else (out.s, out.P, out.safe)


class Copies:
    """The refined copies of :func:`refined_copies`: the distinct ones with ``Im s >= 0``
    (``half``: ``s`` (h,), ``P`` (h, n)) and, with their conjugates, ``s`` (k,), ``P`` (k, n),
    ``safe`` (k,), centroids ``cent`` and RMS harmonic indices ``spread`` (k,)."""

    __slots__ = ("s", "P", "safe", "cent", "spread", "half_s", "half_P")


def refined_copies(pencil, starts, n_dof, H, omega_nu):
    """:func:`good_copies` with the copies' centroids and spreads (a :class:`Copies`), or ``None``."""
    nc = 2 * H + 1
    s_list, p_list = [], []
    for s0, p0 in starts:
        if s0.imag < -REAL * omega_nu:  # (a real exponent may carry an imaginary part of rounding)
            continue
        out = pencil.refine(s0, p0, omega_nu)
        if out is None:
            return None
        s1, p1 = out
        if isinstance(s1, complex) and abs(s1.imag) <= REAL * omega_nu:  # a real exponent, refined complex
            k = int(np.argmax(np.abs(p1)))
            s1, p1 = s1.real, (p1 * (abs(p1[k]) / p1[k])).real
        s_list.append(s1)
        p_list.append(p1)
    if not s_list:
        return None
    s = np.array(s_list, dtype=complex)
    P = np.array(p_list, dtype=complex)
    lay = _layout(H)
    cent, spread = _weights(P.reshape(-1, n_dof, nc), lay)
    for j in np.flatnonzero(np.abs(cent) > 0.5):  # off the best resolved copy: moved there
        C = to_harmonics(P[j].reshape(n_dof, nc), H)
        moved = _to_good_copy(pencil, s[j], C, n_dof, H, omega_nu, cent[j])
        if moved is None:
            return None
        s[j], P[j] = moved
        cj, sj = _weights(P[j].reshape(1, n_dof, nc), lay)
        cent[j], spread[j] = cj[0], sj[0]
    keep = _distinct(s, omega_nu)
    if keep is not None:
        s, P, cent, spread = s[keep], P[keep], cent[keep], spread[keep]
    safe = _resolved(pencil, s, P.reshape(-1, n_dof, nc), cent, H, omega_nu, lay)
    out = Copies()
    out.half_s, out.half_P = s, P
    cx = s.imag != 0
    if cx.any():
        out.s = np.concatenate([s, s[cx].conj()])
        out.P = np.concatenate([P, P[cx].conj()])
        out.safe = np.concatenate([safe, safe[cx]])
        out.cent = np.concatenate([cent, -cent[cx]])
        out.spread = np.concatenate([spread, spread[cx]])
    else:
        out.s, out.P, out.safe, out.cent, out.spread = s, P, safe, cent, spread
    return out


_LAYOUTS = {}


def _layout(H):
    """Per ``H``: the weights of ``Σ|P_n|²`` and ``Σ n²|P_n|²`` on the squared coefficients
    (nc, 2), the harmonic numbers ``1..H`` and the maps of coefficients to those of the copies
    one harmonic up and down, side by side (nc, 2·nc) (``p @ M``: the linear map of
    :func:`to_harmonics`, :func:`_shift` and :func:`from_harmonics`)."""
    out = _LAYOUTS.get(H)
    if out is None:
        nc = 2 * H + 1
        n2 = 0.5 * np.arange(1, H + 1) ** 2.0
        w = np.zeros((nc, 2))
        w[0, 0] = 1.0
        w[1:, 0] = 0.5
        w[1::2, 1] = n2
        w[2::2, 1] = n2
        C = to_harmonics(np.eye(nc), H)
        M = np.concatenate([from_harmonics(_shift(C, 1), H), from_harmonics(_shift(C, -1), H)], axis=1)
        out = _LAYOUTS[H] = (w, np.arange(1.0, H + 1), M)
    return out


def _weights(P, lay):
    """Centroids and RMS harmonic indices (h,) of factors ``P`` (h, n_dof, nc), from the
    coefficients directly: ``|P_n|² + |P_{−n}|² = (|a_n|² + |b_n|²)/2`` and ``|P_n|² − |P_{−n}|²
    = Re a_n Im b_n − Im a_n Re b_n`` (``a_n``, ``b_n`` the cosine and sine coefficients)."""
    w, n, _ = lay
    A = (P.real ** 2 + P.imag ** 2).sum(axis=1) @ w  # (h, 2): Σ|P_n|², Σ n²|P_n|²
    cos, sin = P[..., 2::2], P[..., 1::2]
    X = (cos.real * sin.imag - cos.imag * sin.real).sum(axis=1) @ n
    total = np.maximum(A[:, 0], 1e-300)
    return X / total, np.sqrt(A[:, 1] / total)


def _distinct(s, omega_nu):
    """Indices of the copies ``s`` (h,) to keep (``None``: all): a copy within ``1e-8·Ω/ν`` of an
    earlier one or of its conjugate is the same exponent."""
    if s.size < 2:
        return None
    d = np.minimum(np.abs(s[:, None] - s[None, :]), np.abs(s[:, None] - s[None, :].conj()))
    dup = np.tril(d <= 1e-8 * omega_nu, -1).any(axis=1)
    return None if not dup.any() else np.flatnonzero(~dup)


def _shift(C, k):
    """Harmonics ``C`` (..., n_dof, 2H + 1) of the copy ``s + ikΩ/ν``: ``P'_n = P_{n+k}``, zero beyond the edge."""
    out = np.zeros_like(C)
    if k >= 0:
        out[..., :C.shape[-1] - k] = C[..., k:]
    else:
        out[..., -k:] = C[..., :k]
    return out


def _to_good_copy(pencil, s, C, n_dof, H, omega_nu, c):
    """A refined copy ``s`` with harmonics ``C`` (n_dof, 2H + 1) and centroid ``|c| > 1/2`` moved
    to ``s + ikΩ/ν`` (``k`` its rounded centroid) and refined again: ``(s, p)`` or ``None``."""
    nc = 2 * H + 1
    for _ in range(2):
        k = int(round(c))
        p = from_harmonics(_shift(C, k), H).ravel()
        out = pencil.refine(s + 1j * k * omega_nu, p, omega_nu)
        if out is None:
            return None
        s, p = out
        C = to_harmonics(np.asarray(p, dtype=complex).reshape(n_dof, nc), H)
        c = centroid(C)
        if abs(c) <= 0.5:
            return complex(s), p
    return None


def _resolved(pencil, s, P, cent, H, omega_nu, lay=None):
    """Is each refined copy ``s`` (h,) with factor ``P`` (h, n_dof, 2H + 1) resolved?  (h,) bool.

    Resolved: the copies one harmonic over are eigenpairs too, nearly (a poorly resolved
    spectrum, e.g. a stiff friction law's, has eigenvalues that are copies of nothing and may
    rank before the exponents found here).  The copy on the other side of ``|c| = 1/2`` has the
    RMS index² of this one plus ``1 − 2|c|``; its eigenvector differs from the shifted one by
    about its backward error (times a conditioning, taken as 1e3), weighted by up to ``H²`` at
    the edge, which must not close that gap (an exact tie, ``c = ±1/2``, needs it to rounding)."""
    h, n_dof, nc = P.shape
    M = (lay or _layout(H))[2]
    V = (P.reshape(h * n_dof, nc) @ M).reshape(h, n_dof, 2, nc)
    vec = V.transpose(1, 3, 2, 0).reshape(n_dof * nc, 2 * h)  # (n, 2h): the copies up, then down
    err = pencil.backward_error(np.concatenate([s + 1j * omega_nu, s - 1j * omega_nu]), vec)
    up, down = err[:h], err[h:]
    other = np.where(cent >= 0, up, down)
    return (np.minimum(up, down) <= RESOLVED) & ((other <= EXACT) | (1e3 * H * H * other < 1.0 - 2.0 * np.abs(cent)))


# --------------------------------------------------------------------------------------------
# Along a branch: the last points' copies, extrapolated, start the next point's refinement
# --------------------------------------------------------------------------------------------

# Per problem: the refined copies (Im s >= 0) of the last three points decided on it, oldest
# first, as (z, s (h,), P (h, n)) with z = (a, Ω), the copies in the same order and each factor
# in the phase of the previous point's: the next point's starts are their quadratic
# extrapolation along the chord of the branch (a start off by O(Δ³) instead of O(Δ): the
# refinement's single LU then contracts each step by about that much).
_WARM = weakref.WeakKeyDictionary()

#: Copies of successive points further apart than this (over Ω/ν) are not the same copy.
JUMP = 0.25


def remember(problem, z, s, P, omega_nu):
    """Keep the refined copies ``s`` (h,), ``P`` (h, n) (``Im s >= 0``, distinct) of the point
    ``z = (a, Ω)`` of ``problem`` as the next point's starts (:func:`warm_starts`)."""
    hist = _WARM.get(problem)
    s = np.array(s, dtype=complex)
    P = np.array(P, dtype=complex)
    if hist:
        _, s1, P1 = hist[-1]
        order = _match(s1, s, omega_nu) if s1.size == s.size else None
        if order is None:
            hist = []
        else:
            s, P = s[order], P[order]
            c = np.sum(P1.conj() * P, axis=1)
            c = np.where(c != 0, c, 1.0)
            P *= (c.conj() / np.abs(c))[:, None]
    hist = list(hist or ())
    if hist and np.array_equal(hist[-1][0], z):
        hist.pop()  # the same point again
    hist = (hist + [(z, s, P)])[-3:]
    _WARM[problem] = hist


def _match(s1, s, omega_nu):
    """The order of ``s`` pairing each with the nearest of ``s1`` (``None`` when not one to one or
    a pair is more than :data:`JUMP`·Ω/ν apart)."""
    d = np.abs(s1[:, None] - s[None, :])
    order = np.argmin(d, axis=1)
    if len(set(order.tolist())) != s.size or np.max(d[np.arange(s.size), order]) > JUMP * omega_nu:
        return None
    return order


def warm_starts(problem, z, n):
    """Starts ``[(s, p (n,)), ...]`` for the refinement from the last points decided on
    ``problem`` (``None``: none kept): their copies extrapolated to ``z = (a, Ω)`` along the chord of
    the last two (quadratically when three are kept), or the last point's copies where the point
    is not near that chord's line or beyond twice its length."""
    hist = _WARM.get(problem)
    if not hist or hist[-1][2].shape[1] != n:
        return None
    z2, s2, P2 = hist[-1]
    if len(hist) < 2:
        return list(zip(s2, P2))
    z1, s1, P1 = hist[-2]
    e = z2 - z1
    ee = float(e @ e)
    d = z - z2
    t = float(d @ e) / ee if ee > 0 else 0.0
    if not (0.0 < t <= 2.0) or float(d @ d) - t * t * ee > 0.25 * t * t * ee:
        return list(zip(s2, P2))
    r0 = math.sqrt(float((hist[0][0] - z1) @ (hist[0][0] - z1)) / ee) if len(hist) == 3 else 0.0
    if r0 > 1e-3:
        z0, s0, P0 = hist[0]
        t0 = -1.0 - r0  # the nodes at t0 < -1 < 0
        l0 = t * (t + 1.0) / (t0 * (t0 + 1.0))
        l1 = t * (t - t0) / (1.0 + t0)
        l2 = (t + 1.0) * (t - t0) / -t0
        s = l0 * s0 + l1 * s1 + l2 * s2
        P = l0 * P0 + l1 * P1 + l2 * P2
    else:
        s = s2 + t * (s2 - s1)
        P = P2 + t * (P2 - P1)
    return list(zip(s, P))


def collide(s, omega_nu, states=None):
    """Are two exponents ``s`` (k,) within ``COLLIDE·Ω/ν`` of each other, up to a shift ``ikΩ/ν``
    (two multipliers about to collide: a conjugate pair on the real axis, two real ones), with
    Floquet states ``states`` (k, k) (rows, unit norm; ``None``: not known) that are not
    orthogonal enough for it not to matter (condition number above :data:`COLLIDE_KAPPA`)?"""
    d = s[:, None] - s[None, :]
    d = np.abs(d - 1j * omega_nu * np.round(d.imag / omega_nu))
    d.ravel()[::s.size + 1] = np.inf
    if not d.min() < COLLIDE * omega_nu:
        return False
    if states is None or states.shape[0] != states.shape[1]:
        return True
    try:
        kappa = float(np.max(np.linalg.norm(np.linalg.inv(states), axis=0)))
    except np.linalg.LinAlgError:
        return True
    return not kappa <= COLLIDE_KAPPA


#: Two exponents nearer than this (over Ω/ν, up to a copy's shift) go to the dense solver when
#: their Floquet states are not nearly orthogonal (:data:`COLLIDE_KAPPA`): an ill-conditioned
#: pair, each of whose eigenvalues the dense solver and the refinement get to different last
#: digits (undamped Mathieu, q = 5, 1e-6 below a₀: exponents 0.0064·Ω apart, multipliers
#: 1.6e-11 apart, the dense product μ₁μ₂ = 1 exact, the refined pair's backward errors 100×
#: smaller); at 2e-2 the Duffing branches of the tests are still all decided.
COLLIDE = 2e-2

#: The largest condition number ``max_i ‖row i of X⁻¹‖`` of the unit Floquet states ``X`` (as
#: eigenvalues of the monodromy matrix ``X diag(μ) X⁻¹``) at which two exponents within
#: :data:`COLLIDE` are still decided: measured 1.2 on the 2-DOF chain's near pairs (fast and
#: dense 1.8e-14-4.9e-14 apart), 7.5-12.8 at Mathieu transitions (the undamped q = 5 pair
#: 1.6e-11 apart) and 8.8 on the chain at Ω = 1.163 (1.2e-13).
COLLIDE_KAPPA = 2.0
