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

__all__ = ["Pencil", "centroids", "good_copies", "refined_copies", "low_harmonics", "to_harmonics", "from_harmonics", "centroid",
           "remember", "warm_starts", "collide", "near_pair", "state_weights", "cholesky_diagonal_above"]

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
#: below this (the factor is then at rounding, and ``s`` is taken from it).  1e-15 rather than
#: 1e-16 spares the step that only confirms it: along bench_core --hill's Duffing branch at Nh 15
#: 344 triangular solves instead of 363, on the 2-DOF chain 784 instead of 835, the multipliers
#: within 1.7e-14 of those at 1e-16 and as close to the dense solver's (3.6e-14, 7.2e-14).
PREDICTED = 1e-15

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
        self._cstack = None
        self._norms = None

    @property
    def complex_stack(self):
        """The stacked products' matrix as complex (``ndarray.dot`` of a complex vector is then one
        BLAS call, where the real matrix on the vector's real view takes a (n, 2) product and views)."""
        if self._cstack is None:
            self._cstack = self._stack.astype(complex)
        return self._cstack

    @property
    def norms(self):
        """``(‖J₂‖₁, ‖J₁‖₁, ‖J‖₁)``, floats (computed when first read)."""
        if self._norms is None:
            n = self.n
            nrm = np.abs(self._stack).reshape(-1, n, n).sum(axis=1).max(axis=1).tolist()
            self._norms = tuple([1.0] + nrm if self.unit_mass else nrm)
        return self._norms

    def matrix(self, s):
        """``Z(s)``, (n, n): real for a real ``s`` (a Python or numpy float), else complex (from
        the complex stack's views: no real-to-complex casts)."""
        n = self.n
        if isinstance(s, complex) or np.iscomplexobj(s):
            cs = self.complex_stack
            J1, J = (cs[:n], cs[n:]) if self.unit_mass else (cs[n:2 * n], cs[2 * n:])
            J2 = None if self.unit_mass else cs[:n]
        else:
            J1, J, J2 = self.J1, self.J, self.J2
        Z = J1 * s
        Z += J
        if self.unit_mass:
            d = Z.ravel()[::n + 1]
            d += s * s
        else:
            Z += J2 * (s * s)
        return Z

    def products(self, p):
        """``[J₂p; J₁p; Jp]`` (3n,) or (3n, k) of ``p`` (n,) or (n, k), real or complex."""
        q = (self.complex_stack if np.iscomplexobj(p) else self._stack).dot(p)
        return np.concatenate([p, q]) if self.unit_mass else q

    def backward_error(self, s, p):
        """``‖Z(s) p‖₁ / ((|s|²‖J₂‖₁ + |s|‖J₁‖₁ + ‖J‖₁) ‖p‖₁)``: of ``s`` (k,) and ``p`` (n, k),
        or of one pair (a float)."""
        one = np.ndim(p) == 1
        out = self.backward_errors(np.ravel(np.asarray(s, dtype=complex)).tolist(),
                                   np.asarray(p, dtype=complex).reshape(self.n, -1))
        return out[0] if one else np.array(out)

    def backward_errors(self, s, p):
        """:meth:`backward_error` of the pairs ``s`` (a list of k complex) and ``p`` (n, k) complex,
        a list of k floats: ``Z(s) p`` as ``(s J₂p + J₁p) s + Jp``, the norms' sums as lists."""
        n = self.n
        q = self.complex_stack.dot(p)
        sv = np.array(s, dtype=complex)
        rp = np.empty((2,) + p.shape, dtype=complex)  # Z(s)p and p: their 1-norms by one abs and sum
        r = rp[0]
        if self.unit_mass:
            np.multiply(p, sv, out=r)
            r += q[:n]
            r *= sv
            r += q[n:]
        else:
            np.multiply(q[:n], sv, out=r)
            r += q[n:2 * n]
            r *= sv
            r += q[2 * n:]
        rp[1] = p
        num, den = np.abs(rp).sum(axis=1).tolist()
        n2, n1, n0 = self.norms
        out = []
        for sj, rj, pj in zip(s, num, den):
            a = abs(sj)
            scale = (a * a * n2 + a * n1 + n0) * pj
            out.append(rj / scale if scale > 0 else math.inf)
        return out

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
        unit = self.unit_mass
        if real:
            s = float(s.real if hasattr(s, "real") else s)
            p = np.array(p.real if np.iscomplexobj(p) else p, dtype=float)
            getrf, getrs, stack = _DGETRF, _DGETRS, self._stack
        else:
            s = complex(s)
            p = np.array(p, dtype=complex)
            getrf, getrs, stack = _ZGETRF, _ZGETRS, self.complex_stack
        p /= math.sqrt(np.vdot(p, p).real)
        pp = 1.0  # |p|²: p is kept at pᴴ(y − p) = 0, so |y|² = |p|² + |y − p|² (no norm computed)
        lu = None
        last = None
        factored = 0
        # the products [J₂p;] J₁p; Jp of each step into one buffer, read through fixed views
        k = 2 if unit else 3
        qbuf = np.empty(k * n, dtype=stack.dtype)
        q2 = qbuf.reshape(k, n)
        q1 = qbuf[:n] if unit else qbuf[n:2 * n]  # J₁p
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
            stack.dot(p, out=qbuf)
            if unit:  # J₂ = I: pᴴJ₂p = |p|², J₂p = p
                b, c = q2.dot(pc).tolist()
                s_new = _nearest_root(pp, b, c, s)
                rhs = p * (sigma + s_new) if s_new is not None else None
            else:
                a2, b, c = q2.dot(pc).tolist()
                s_new = _nearest_root(a2, b, c, s)
                rhs = qbuf[:n] * (sigma + s_new) if s_new is not None else None
            if s_new is None:
                return None
            if real and isinstance(s_new, complex):  # the exponent is not real: on in complex arithmetic
                return self.refine(s_new, p.astype(complex), omega_nu, max_steps)
            rhs += q1  # ((σ + s) J₂ + J₁) p
            y, info = getrs(lu, piv, rhs, overwrite_b=True)
            py = pc.dot(y)
            py = float(py) if real else complex(py)
            if info != 0 or py == 0 or not cmath.isfinite(py):
                return None
            y *= pp / py  # pᴴ(y − p) = 0: y is p plus its correction
            r = y - p
            rr = float(np.vdot(r, r).real)
            change = math.sqrt(rr / pp)
            step = abs(s_new - s) / omega_nu
            p, s, pp = y, s_new, pp + rr
            if change <= CONVERGED and step <= CONVERGED:
                return s, p / math.sqrt(pp)
            if last is not None and change * change <= PREDICTED * last:
                # the error left, change²/last at this rate, is at rounding: s from the last p
                p = p / math.sqrt(pp)
                pc = p if real else p.conj()
                stack.dot(p, out=qbuf)
                coef = q2.dot(pc).tolist()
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
    ``safe`` (k,), centroids ``cent`` and RMS harmonic indices ``spread`` (k,); ``lists``: ``s``,
    ``safe``, ``cent`` and ``spread`` as Python lists (the selection's few scalars)."""

    __slots__ = ("s", "P", "safe", "cent", "spread", "half_s", "half_P", "lists")


def refined_copies(pencil, starts, n_dof, H, omega_nu):
    """:func:`good_copies` with the copies' centroids and spreads (a :class:`Copies`), or ``None``."""
    nc = 2 * H + 1
    s, p_list = [], []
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
        s.append(s1)
        p_list.append(p1)
    if not s:
        return None
    P = np.array(p_list, dtype=complex)
    lay = _layout(H)
    cent, spread = _weights(P, n_dof, lay)
    for j, c in enumerate(cent):
        if abs(c) > 0.5:  # off the best resolved copy: moved there
            C = to_harmonics(P[j].reshape(n_dof, nc), H)
            moved = _to_good_copy(pencil, s[j], C, n_dof, H, omega_nu, c)
            if moved is None:
                return None
            s[j], P[j] = moved
            cj, sj = _weights(P[j:j + 1], n_dof, lay)
            cent[j], spread[j] = cj[0], sj[0]
    keep = _distinct(s, omega_nu)
    if keep is not None:
        s, P = [s[j] for j in keep], P[keep]
        cent, spread = [cent[j] for j in keep], [spread[j] for j in keep]
    safe = _resolved(pencil, s, P.reshape(-1, n_dof, nc), cent, H, omega_nu, lay)
    out = Copies()
    out.half_s, out.half_P = np.array(s, dtype=complex), P
    cx = [j for j, x in enumerate(s) if x.imag != 0]
    if cx:
        s = s + [s[j].conjugate() for j in cx]
        safe = safe + [safe[j] for j in cx]
        cent = cent + [-cent[j] for j in cx]
        spread = spread + [spread[j] for j in cx]
        out.s = np.array(s, dtype=complex)
        out.P = np.concatenate([P, P[cx].conj()])
    else:
        out.s, out.P = out.half_s, P
    out.safe, out.cent, out.spread = np.array(safe), np.array(cent), np.array(spread)
    out.lists = (s, safe, cent, spread)
    return out


_LAYOUTS = {}


def _layout(H):
    """Per ``H``: the weights of ``Σ|P_n|²`` and ``Σ n²|P_n|²`` on the squares of the
    interleaved real and imaginary parts of one dof's coefficients (2·nc, 2), the harmonic numbers
    ``1..H`` and the maps of coefficients to those of the copies one harmonic up and down, side by
    side (nc, 2·nc) (``p @ M``: the linear map of :func:`to_harmonics`, :func:`_shift` and
    :func:`from_harmonics`)."""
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
        out = _LAYOUTS[H] = (np.repeat(w, 2, axis=0), np.arange(1.0, H + 1), M)
    return out


def _weights(P, n_dof, lay):
    """Centroids and RMS harmonic indices (lists of h floats) of factors ``P`` (h, n_dof·nc), from
    the coefficients directly: ``|P_n|² + |P_{−n}|² = (|a_n|² + |b_n|²)/2`` and ``|P_n|² −
    |P_{−n}|² = Im(conj(a_n) b_n)`` (``a_n``, ``b_n`` the cosine and sine coefficients)."""
    w, n, _ = lay
    h = P.shape[0]
    nc = w.shape[0] // 2
    v = P.view(np.float64)
    A = (v * v).reshape(h * n_dof, 2 * nc).dot(w).tolist()  # per (copy, dof): Σ|P_n|², Σ n²|P_n|²
    P3 = P.reshape(h * n_dof, nc)
    X = (P3[:, 2::2].conj() * P3[:, 1::2]).dot(n).imag.tolist()
    cent, spread = [], []
    for j in range(h):
        rows = range(j * n_dof, (j + 1) * n_dof)
        a0 = sum(A[i][0] for i in rows) if n_dof > 1 else A[j][0]
        a1 = sum(A[i][1] for i in rows) if n_dof > 1 else A[j][1]
        x = sum(X[i] for i in rows) if n_dof > 1 else X[j]
        total = max(a0, 1e-300)
        cent.append(x / total)
        spread.append(math.sqrt(a1 / total))
    return cent, spread


def centroids(P, H):
    """Spectral centroids ``Σ n |P_n|² / Σ |P_n|²`` and RMS harmonic indices ``sqrt(Σ n² |P_n|² /
    Σ |P_n|²)`` (two arrays (k,)) of factors ``P`` (k, n_dof, 2H + 1), from the coefficients as
    :func:`_weights` (many factors: no per-factor Python)."""
    w, n, _ = _layout(H)
    k, n_dof, nc = P.shape
    v = np.ascontiguousarray(P, dtype=complex).view(np.float64)
    A = (v * v).reshape(k * n_dof, 2 * nc).dot(w)  # per (factor, dof): Σ|P_n|², Σ n²|P_n|²
    P3 = v.view(complex).reshape(k * n_dof, nc)
    X = (P3[:, 2::2].conj() * P3[:, 1::2]).dot(n).imag
    if n_dof > 1:
        A = A.reshape(k, n_dof, 2).sum(axis=1)
        X = X.reshape(k, n_dof).sum(axis=1)
    total = np.maximum(A[:, 0], 1e-300)
    return X / total, np.sqrt(A[:, 1] / total)


def _distinct(s, omega_nu):
    """Indices of the copies ``s`` (a list of h) to keep (``None``: all): a copy within
    ``1e-8·Ω/ν`` of an earlier one or of its conjugate is the same exponent."""
    if len(s) < 2:
        return None
    tol = 1e-8 * omega_nu
    keep = [i for i, x in enumerate(s)
            if not any(min(abs(x - y), abs(x - y.conjugate())) <= tol for y in s[:i])]
    return None if len(keep) == len(s) else keep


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
    """Is each refined copy ``s`` (a list of h) with factor ``P`` (h, n_dof, 2H + 1) and centroid
    ``cent`` (a list) resolved?  A list of h bools.

    Resolved: the copies one harmonic over are eigenpairs too, nearly (a poorly resolved
    spectrum, e.g. a stiff friction law's, has eigenvalues that are copies of nothing and may
    rank before the exponents found here).  The copy on the other side of ``|c| = 1/2`` has the
    RMS index² of this one plus ``1 − 2|c|``; its eigenvector differs from the shifted one by
    about its backward error (times a conditioning, taken as 1e3), weighted by up to ``H²`` at
    the edge, which must not close that gap (an exact tie, ``c = ±1/2``, needs it to rounding)."""
    h, n_dof, nc = P.shape
    M = (lay or _layout(H))[2]
    V = P.reshape(h * n_dof, nc).dot(M).reshape(h, n_dof, 2, nc)
    vec = V.transpose(1, 3, 2, 0).reshape(n_dof * nc, 2 * h)  # (n, 2h): the copies up, then down
    shift = 1j * omega_nu
    err = pencil.backward_errors([x + shift for x in s] + [x - shift for x in s], vec)
    safe = []
    for j in range(h):
        up, down = err[j], err[h + j]
        other = up if cent[j] >= 0 else down
        safe.append(min(up, down) <= RESOLVED and (other <= EXACT or 1e3 * H * H * other < 1.0 - 2.0 * abs(cent[j])))
    return safe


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
        order = _match(s1.tolist(), s.tolist(), omega_nu) if s1.size == s.size else None
        if order is None:
            hist = []
        else:
            if order != list(range(s.size)):
                s, P = s[order], P[order]
            # each factor in the phase of the previous point's: P₁ᴴP per copy (a few rows: one
            # vdot each), the unit phase of its conjugate applied row by row
            for x, y in zip(P1, P):
                c = complex(np.vdot(x, y))
                if c != 0:
                    y *= c.conjugate() / abs(c)
    hist = list(hist or ())
    if hist and np.array_equal(hist[-1][0], z):
        hist.pop()  # the same point again
    hist = (hist + [(z, s, P)])[-3:]
    _WARM[problem] = hist


def _match(s1, s, omega_nu):
    """The order of ``s`` (a list) pairing each with the nearest of ``s1`` (a list of as many):
    a list, ``None`` when not one to one or a pair is more than :data:`JUMP`·Ω/ν apart."""
    idx = range(len(s))
    order = [min(idx, key=lambda j: abs(x - s[j])) for x in s1]  # (the first of equals, as np.argmin)
    if len(set(order)) != len(s) or max(abs(x - s[j]) for x, j in zip(s1, order)) > JUMP * omega_nu:
        return None
    return order


def warm_starts(problem, z, n):
    """Starts ``[(s, p (n,)), ...]`` for the refinement from the last points decided on
    ``problem`` (``None``: none kept): their copies extrapolated to ``z = (a, Ω)`` along the chord of
    the last two (quadratically when three are kept), or the last point's copies where the point
    is not near that chord's line or beyond twice its length.

    The geometry is read from the Gram matrix of the kept points' offsets from ``z`` (one
    product: they are all of the size of a step, so their differences lose nothing to
    cancellation), and the copies are extrapolated by one product with the weights."""
    hist = _WARM.get(problem)
    if not hist or hist[-1][2].shape[1] != n:
        return None
    z2, s2, P2 = hist[-1]
    if len(hist) < 2:
        return list(zip(s2.tolist(), P2))
    k = len(hist)
    Dz = np.array([h[0] for h in hist])
    Dz -= z  # rows z_j − z, oldest first
    G = Dz.dot(Dz.T).tolist()
    g22, g21, g11 = G[-1][-1], G[-1][-2], G[-2][-2]
    ee = g22 - 2.0 * g21 + g11  # |z2 − z1|²
    t = (g21 - g22) / ee if ee > 0 else 0.0  # (z − z2)·(z2 − z1) / |z2 − z1|²
    if not (0.0 < t <= 2.0) or g22 - t * t * ee > 0.25 * t * t * ee:
        return list(zip(s2.tolist(), P2))
    r0 = math.sqrt(max(G[0][0] - 2.0 * G[0][1] + g11, 0.0) / ee) if k == 3 else 0.0  # |z0 − z1| / |z2 − z1|
    if r0 > 1e-3:
        t0 = -1.0 - r0  # the nodes at t0 < -1 < 0
        lw = [t * (t + 1.0) / (t0 * (t0 + 1.0)), t * (t - t0) / (1.0 + t0), (t + 1.0) * (t - t0) / -t0]
        rows = hist
    else:
        lw = [-t, 1.0 + t]
        rows = hist[-2:]
    lw = np.array(lw)
    s = lw.dot(np.array([h[1] for h in rows])).tolist()
    P = lw.dot(np.array([h[2] for h in rows]).reshape(len(rows), -1)).reshape(P2.shape)
    return list(zip(s, P))


def near_pair(s, omega_nu):
    """Are two exponents of ``s`` (a list of k) within ``COLLIDE·Ω/ν`` of each other, up to a
    shift ``ikΩ/ν``?  (The first test of :func:`collide`, on a few scalars.)"""
    lim = COLLIDE * omega_nu
    for i, x in enumerate(s):
        for y in s[:i]:
            d = x - y
            k = d.imag / omega_nu
            if math.isfinite(k) and abs(d - 1j * omega_nu * round(k)) < lim:
                return True
    return False


def state_weights(basis):
    """(n_coef, 2), read-only, one per basis: the coefficients' weights in ``p(0)`` (1 on the mean
    and the cosines) and in ``(D p)(0)``, ``Ω (D p)(0)`` over ``Ω`` (the order on the sines)."""
    w = _STATE_WEIGHTS.get(basis)
    if w is None:
        w = np.zeros((basis.n_coef, 2))
        w[0, 0] = 1.0
        w[2::2, 0] = 1.0
        w[1::2, 1] = basis.orders
        w.setflags(write=False)
        _STATE_WEIGHTS[basis] = w
    return w


_STATE_WEIGHTS = weakref.WeakKeyDictionary()


def cholesky_diagonal_above(G, tol):
    """Is every diagonal entry of the Cholesky factor of the Hermitian ``G`` (a list of k rows,
    positive definite or not) above ``tol`` in modulus?  (k is ``2·n_dof``: in Python.)"""
    k = len(G)
    L = [[0j] * k for _ in range(k)]
    for j in range(k):
        d = G[j][j].real - sum((L[j][m] * L[j][m].conjugate()).real for m in range(j))
        if not d > tol * tol:
            return False
        L[j][j] = ljj = math.sqrt(d)
        for i in range(j + 1, k):
            L[i][j] = (G[i][j] - sum(L[i][m] * L[j][m].conjugate() for m in range(j))) / ljj
    return True


def collide(s, omega_nu, states=None):
    """Are two exponents ``s`` (k,) within ``COLLIDE·Ω/ν`` of each other, up to a shift ``ikΩ/ν``
    (two multipliers about to collide: a conjugate pair on the real axis, two real ones), with
    Floquet states ``states`` (k, k) (rows, unit norm; ``None``: not known) that are not
    orthogonal enough for it not to matter (condition number above :data:`COLLIDE_KAPPA`)?"""
    if not near_pair(np.asarray(s).tolist(), omega_nu):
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
