"""Layer: analysis.  The best resolved copy of each Floquet exponent, refined on the Hill pencil.

Hill's method needs ``2·n_dof`` of the ``2n`` eigenvalues of the pencil
``Z(s) = s² J₂ + s J₁ + J`` (:mod:`hbcore.stability.hill`): the best resolved copy of each
Floquet exponent (the copy whose periodic factor has its centroid in ``|c| <= 1/2``), where the
dense eigensolver computes all ``2n`` at ``O((2n)³)`` (3.4 ms for the ``62 × 62`` companion form
of a Duffing point at ``Nh = 15``, 19 ms at ``Nh = 50``).  Here each one is refined from an
approximation by Newton's method on ``Z(s) p = 0`` (:meth:`Pencil.refine`: two or three complex
LUs of ``Z(s)``, ``n × n``), moved to the best resolved copy ``s + ikΩ/ν`` (``P_n → P_{n+k}``)
where its centroid says so (:func:`good_copies`), and checked: the copies one harmonic over must
be eigenpairs too, nearly (:data:`RESOLVED`), else the spectrum may hold eigenvalues that are
copies of nothing and the subset cannot decide the selection.  The caller
(:meth:`hbcore.stability.Hill.analyse`) applies its selection rule to the refined copies and
falls back to the dense solver whenever the rule cannot be decided on them.
"""

import math

import numpy as np
import scipy.linalg

__all__ = ["Pencil", "good_copies", "low_harmonics", "to_harmonics", "from_harmonics", "centroid"]

_ZGETRF, _ZGETRS = scipy.linalg.lapack.get_lapack_funcs(("getrf", "getrs"), dtype=np.complex128)

#: Newton on ``Z(s) p = 0`` stops at the latest after a step that moved ``s`` by at most
#: ``STEP·Ω/ν``: it converges quadratically, so that step left ``s`` at the rounding of the solve
#: (measured: the steps go 1e-5, 1e-9, 1e-17 on a Duffing point).
STEP = 1e-12

#: Newton's step (over ``Ω/ν``) below which its last LU serves the remaining steps (a chord:
#: from a start that near, each triangular solve gains about five digits).
CHORD = 1e-4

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
    """``Z(s) = s² J₂ + s J₁ + J`` and Newton's method on its eigenpairs (:func:`good_copies`)."""

    def __init__(self, J, J1, J2):
        self.J, self.J1, self.J2 = J, J1, J2
        n = J.shape[0]
        self._stack = np.concatenate([J2, J1, J])  # (3n, n): J₂p, J₁p, Jp in one real product
        self.norms = np.abs(self._stack).reshape(3, n, n).sum(axis=1).max(axis=1)  # ‖J₂‖₁, ‖J₁‖₁, ‖J‖₁

    def matrix(self, s):
        return (s * s) * self.J2 + s * self.J1 + self.J

    def _products(self, p):
        """``(J₂p, J₁p, Jp)`` of complex ``p`` (n,) or (n, k)."""
        n = p.shape[0]
        q = self._stack @ np.stack([p.real, p.imag], axis=-1).reshape(n, -1)
        q = q[:, 0::2] + 1j * q[:, 1::2]
        if p.ndim == 1:
            q = q[:, 0]
        return q[:n], q[n:2 * n], q[2 * n:]

    def backward_error(self, s, p):
        """``‖Z(s) p‖₁ / ((|s|²‖J₂‖₁ + |s|‖J₁‖₁ + ‖J‖₁) ‖p‖₁)``: of ``s`` (k,) and ``p`` (n, k),
        or of one pair (a float)."""
        q2, q1, q0 = self._products(p)
        s = np.asarray(s)
        a = np.abs(s)
        scale = (a * a * self.norms[0] + a * self.norms[1] + self.norms[2]) * np.sum(np.abs(p), axis=0)
        r = (s * s) * q2 + s * q1 + q0
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(scale > 0, np.sum(np.abs(r), axis=0) / scale, np.inf)
        return float(out) if out.ndim == 0 else out

    def refine(self, s, p, omega_nu, max_steps=8):
        """Newton's method (nonlinear inverse iteration, Ruhe 1973) from ``(s, p)``:
        ``Z(s) y = Z'(s) p``, ``s ← s − 1/(pᴴ y)``, ``p ← y/‖y‖``; ``(s, p)`` converged, or ``None``.

        It stops once the error left, predicted from the quadratic convergence as
        ``|δ_k|³/|δ_{k−1}|²`` (the steps ``δ`` over ``Ω/ν``), is below 1e-16, or after a step
        below :data:`STEP`.  Once a step is below :data:`CHORD` the last LU is kept for the rest:
        residual inverse iteration (Neumaier 1985), ``s`` the root of the Rayleigh functional
        ``pᴴ Z(s) p = 0`` nearest the last and ``p ∝ Z(σ)⁻¹ ((σ + s) J₂ + J₁) p`` (``p − Z(σ)⁻¹
        Z(s) p`` without its cancellation: ``Z(σ) − Z(s) = (σ − s)((σ + s) J₂ + J₁)``), linear at
        the rate ``|s − σ|``/separation, a triangular solve a step instead of an LU, until the
        correction of ``p`` and the step of ``s`` are below :data:`CONVERGED`."""
        p = p / math.sqrt(np.vdot(p, p).real)
        last = None
        for _ in range(max_steps):
            lu, piv, info = _ZGETRF(self.matrix(s))
            if info != 0:
                return None
            q2, q1, _ = self._products(p)
            y, info = _ZGETRS(lu, piv, (2.0 * s) * q2 + q1)
            py = np.vdot(p, y)
            if info != 0 or py == 0 or not np.isfinite(py):
                return None
            step = 1.0 / py
            sigma, s = s, s - step
            p = y / math.sqrt(np.vdot(y, y).real)
            d = abs(step) / omega_nu
            if d <= STEP or (last is not None and d < last and d ** 3 <= 1e-16 * last * last):
                return s, p
            last = d
            if d <= CHORD:
                break
        else:
            return None
        change_last = None
        for _ in range(max_steps):
            q2, q1, q0 = self._products(p)
            s_new = _nearest_root(np.vdot(p, q2), np.vdot(p, q1), np.vdot(p, q0), s)
            if s_new is None:
                return None
            y, info = _ZGETRS(lu, piv, (sigma + s_new) * q2 + q1)
            py = np.vdot(p, y)
            if info != 0 or py == 0 or not np.isfinite(py):
                return None
            y /= py
            r = y - p
            change = math.sqrt(np.vdot(r, r).real)
            p = y / math.sqrt(np.vdot(y, y).real)
            step = abs(s_new - s) / omega_nu
            s = s_new
            if change <= CONVERGED and step <= CONVERGED:
                return s, p
            if change_last is not None and change > 0.1 * change_last:
                return None  # not the fast contraction a start this near should give
            change_last = change
        return None


def _nearest_root(a, b, c, s):
    """The root of ``a x² + b x + c`` nearest ``s`` (``None`` if there is none)."""
    if a == 0:
        return -c / b if b != 0 else None
    disc = np.sqrt(b * b - 4.0 * a * c)
    if (b.conjugate() * disc).real < 0:
        disc = -disc
    q = -0.5 * (b + disc)
    if q == 0:
        return 0j
    r1, r2 = q / a, c / q
    return r1 if abs(r1 - s) <= abs(r2 - s) else r2


def low_harmonics(n_dof, H, H_low):
    """Indices (n_dof·(2H_low + 1),) of the harmonics ``0..H_low`` of every dof in the layout of ``H`` pairs."""
    return (np.arange(n_dof)[:, None] * (2 * H + 1) + np.arange(2 * H_low + 1)[None, :]).ravel()


def good_copies(pencil, starts, n_dof, H, omega_nu):
    """The best resolved copy of each Floquet exponent, refined on the pencil from approximations.

    Each start ``(s, p)`` with ``Im s >= 0`` (the conjugate of a refined copy is one too) goes
    through Newton's method on the pencil (:meth:`Pencil.refine`); a copy whose centroid ``c``
    is then beyond ``1/2`` is moved to ``s + ikΩ/ν``, ``P_n → P_{n+k}``, ``k`` its rounded
    centroid, and refined once more.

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
        also its neighbour copy to rounding); ``None`` when Newton's method fails on one.
    """
    done = []
    for s0, p0 in starts:
        if s0.imag < 0:
            continue
        out = _refine_copy(pencil, s0, p0, n_dof, H, omega_nu)
        if out is None:
            return None
        s1 = out[0]
        if any(abs(s1 - t) <= 1e-8 * omega_nu or abs(s1 - np.conj(t)) <= 1e-8 * omega_nu for t, _, _ in done):
            continue
        done.append(out)
    s = [d[0] for d in done]
    P = [d[1] for d in done]
    safe = [d[2] for d in done]
    for d in done:
        if d[0].imag != 0:
            s.append(np.conj(d[0]))
            P.append(np.conj(d[1]))
            safe.append(d[2])
    return np.asarray(s), np.asarray(P), np.asarray(safe, dtype=bool)


def _shift(C, k):
    """Harmonics ``C`` (n_dof, 2H + 1) of the copy ``s + ikΩ/ν``: ``P'_n = P_{n+k}``, zero beyond the edge."""
    out = np.zeros_like(C)
    if k >= 0:
        out[:, :C.shape[1] - k] = C[:, k:]
    else:
        out[:, -k:] = C[:, :k]
    return out


def _refine_copy(pencil, s, p, n_dof, H, omega_nu):
    """One strip copy ``(s, p)`` to its best resolved copy: ``(s, p, tie-safe)`` or ``None``."""
    nc = 2 * H + 1
    for _ in range(2):
        C = to_harmonics(p.reshape(n_dof, nc), H)
        c = centroid(C)
        k = int(round(c))
        if k:
            p = from_harmonics(_shift(C, k), H).ravel()
            s = s + 1j * k * omega_nu
        out = pencil.refine(s, p, omega_nu)
        if out is None:
            return None
        s, p = out
        C = to_harmonics(p.reshape(n_dof, nc), H)
        c = centroid(C)
        if abs(c) <= 0.5:
            break
    else:
        return None
    # Resolved: the copies one harmonic over are eigenpairs too, nearly (a poorly resolved
    # spectrum, e.g. a stiff friction law's, has eigenvalues that are copies of nothing and
    # may rank before the exponents found here).  The copy on the other side of |c| = 1/2 has
    # the RMS index² of this one plus 1 − 2|c|; its eigenvector differs from the shifted one by
    # about its backward error (times a conditioning, taken as 1e3), weighted by up to H² at
    # the edge, which must not close that gap (an exact tie, c = ±1/2, needs it to rounding).
    up, down = pencil.backward_error(s + np.array([1j, -1j]) * omega_nu,
                                     np.stack([from_harmonics(_shift(C, 1), H).ravel(),
                                               from_harmonics(_shift(C, -1), H).ravel()], axis=1))
    other = up if c >= 0 else down
    safe = min(up, down) <= RESOLVED and (other <= EXACT or 1e3 * H * H * other < 1.0 - 2.0 * abs(c))
    return s, p, safe
