"""Layer: orbit.  Response measures and the peak condition: the measure stationary along the branch.

A resonance peak of a branch ``R(a, μ) = 0`` (μ its own parameter, Ω for a frequency response)
is where a measure ``m(a)`` of the response is extreme *along the branch*: ``dm/ds = ∇m · t_a = 0``
with ``t = (t_a, t_μ)`` the branch's tangent.  Unlike ``dm/dμ = 0`` this is regular at folds,
which a hardening resonance peak sits right next to.  Every measure here is a quadratic form
of the coefficients (layout: :mod:`hbcore.fourier`), ``m(a) = Σ d_i a_i²`` with a diagonal
weight ``d`` (:class:`Measure`): the squared rms of a DOF (``a₀² + ½Σ(a_s² + a_c²)``), of its
oscillating part, or the squared amplitude ``a_s² + a_c²`` of one harmonic; a square has the
same extrema as the measure itself and an exact gradient ``2 d∘a`` and Hessian ``2 diag(d)``.

:class:`PeakCondition` is the one scalar equation ``g(y, λ) = ∇m(a) · t_a(y, λ) = 0`` over the
unknowns ``y = (a, μ)`` of a problem ``G`` whose Jacobian is ``B = [∂R/∂a, ∂R/∂μ]`` (shape
``(n, n + 1)``, e.g. :class:`~hbcore.orbit.constraints.UnknownFrequency`), in the constraints
protocol (compose it with :func:`~hbcore.orbit.constraints.extend`).  The tangent ``t`` solves
the bordered system ``A t = e_{n+1}``, ``A = [B; cᵀ]`` (border ``c``: the latest unit tangent,
:meth:`PeakCondition.update`; ``t`` is not normalised, ``cᵀt = 1``, and the zero set does not
depend on ``c``).  Its gradient, with ``ĝ = (∇m, 0)`` and ``Aᵀ w = ĝ``::

    ∂g/∂y = (∇²m t_a, 0) − w_{1..n}ᵀ D_t B,     D_t B = (B(y + h t) − B(y − h t)) / 2h,
    ∂g/∂λ = − w_{1..n}ᵀ (B(y, λ + h) − B(y, λ − h)) t / 2h,

using ``(∂B/∂y_k) t = D²R[e_k, t] = D²R[t, e_k] = (D_t B) e_k`` (symmetry of second derivatives):
one directional difference of the Jacobian for all of ``y``, as in :mod:`hbcore.orbit.singular`.
"""

import numpy as np
import scipy.linalg
import scipy.sparse

from .. import _validate
from ..errors import ArgumentError
from .constraints import difference

__all__ = ["MEASURES", "Measure", "PeakCondition"]

#: The measures a peak can be of.
MEASURES = ("rms", "rms_ac", "amplitude")


class Measure:
    """A quadratic measure ``m(a) = Σ d_i a_i²`` of the flat coefficients of one DOF.

    Parameters
    ----------
    basis : FourierBasis
    n_dof : int
    kind : {'rms', 'rms_ac', 'amplitude'}
        The rms of the DOF (with its mean), without the mean, or the amplitude of one harmonic.
    dof : int, optional
        Required when ``n_dof > 1``.
    harmonic : int, optional
        For ``'amplitude'``: the harmonic index ``k`` (frequency ``kΩ/ν``; ``0`` the mean), default 1.

    ``value(a)`` is the measure itself (the rms or amplitude, not its square).
    """

    def __init__(self, basis, n_dof, kind="rms", *, dof=None, harmonic=None):
        _validate.one_of("measure", kind, set(MEASURES))
        if dof is None:
            if n_dof > 1:
                raise ArgumentError(f"`dof` is required for a measure of a {n_dof}-DOF response (0 .. {n_dof - 1}).")
            dof = 0
        dof = _validate.positive_int("dof", dof, minimum=0)
        if dof >= n_dof:
            raise ArgumentError(f"`dof` must be < n_dof = {n_dof}, got {dof}.")
        if harmonic is not None and kind != "amplitude":
            raise ArgumentError(f"`harmonic` applies to measure='amplitude' only, got harmonic={harmonic!r} "
                                f"with measure={kind!r}.")
        nc = basis.n_coef
        d = np.zeros((n_dof, nc))
        if kind == "amplitude":
            harmonic = 1 if harmonic is None else _validate.positive_int("harmonic", harmonic, minimum=0)
            if harmonic > basis.n_harmonics:
                raise ArgumentError(f"`harmonic` must be <= n_harmonics = {basis.n_harmonics}, got {harmonic}.")
            d[dof, [0] if harmonic == 0 else [2 * harmonic - 1, 2 * harmonic]] = 1.0
        else:
            d[dof, 1:] = 0.5
            d[dof, 0] = 1.0 if kind == "rms" else 0.0
        self.kind, self.dof, self.harmonic = kind, dof, harmonic
        self.weights = d.ravel()

    def square(self, a):
        """``m(a)²`` (the quadratic form)."""
        a = np.asarray(a, dtype=float)[..., : self.weights.size]
        return np.sum(self.weights * a * a, axis=-1)

    def value(self, a):
        """The measure (rms or amplitude) of the flat coefficients ``a``, shape (..., n) -> (...)."""
        return np.sqrt(self.square(a))

    def gradient(self, a):
        """``∇(m²)`` at the flat coefficients ``a``, shape (n,)."""
        return 2.0 * self.weights * np.asarray(a, dtype=float)[: self.weights.size]

    def describe(self):
        what = {"rms": "rms", "rms_ac": "rms without the mean"}.get(self.kind, f"amplitude of harmonic {self.harmonic}")
        return f"{what} of DOF {self.dof}"

    def __repr__(self):
        return f"<Measure {self.describe()}>"


def _dense(J):
    return J.toarray() if scipy.sparse.issparse(J) else np.asarray(J, dtype=float)


class PeakCondition:
    """``g(y, λ) = ∇m(a) · t_a = 0``: the measure stationary along the branch (module docstring).

    Parameters
    ----------
    problem : object
        ``jacobian(y, lam)`` of shape (n, n + 1) over ``y = (a, μ)``.
    measure : Measure
    y0 : ndarray, shape (n + 1,)
    lam0 : float
        A point near the peak: the border starts as its tangent.
    """

    n_equations = 1

    def __init__(self, problem, measure, y0, lam0, name="peak: dm/ds = 0"):
        self.problem = problem
        self.measure = measure
        self.name = name
        self._key = None
        self.c = None
        self.update(y0, lam0)

    def _B(self, y, lam):
        return _dense(self.problem.jacobian(y, lam))

    def update(self, y, lam):
        """Set the border to the tangent at ``(y, λ)`` (after an accepted point)."""
        y = np.asarray(y, dtype=float)
        v = scipy.linalg.null_space(self._B(y, float(lam)))[:, -1]
        if self.c is not None and v @ self.c < 0:
            v = -v
        self.c = v
        self._key = None

    def solve(self, y, lam):
        """``(g, u, A)`` at ``(y, λ)``: the condition, the tangent ``u = A⁻¹e`` (not normalised:
        ``cᵀu = 1``, so ``g`` is smooth with an exact gradient) and the bordered matrix (cached)."""
        y = np.asarray(y, dtype=float)
        key = (y.tobytes(), float(lam))
        if key != self._key:
            B = self._B(y, lam)
            A = np.vstack([B, self.c])
            rhs = np.zeros(A.shape[0])
            rhs[-1] = 1.0
            lu = scipy.linalg.lu_factor(A)
            u = scipy.linalg.lu_solve(lu, rhs)
            n = B.shape[0]
            g = float(self.measure.gradient(y[:n]) @ u[:n])
            ghat = np.zeros(n + 1)
            ghat[:n] = self.measure.gradient(y[:n])
            w = scipy.linalg.lu_solve(lu, ghat, trans=1)
            self._value = (g, u, w[:n])
            self._key = key
        return self._value

    def tangent(self, y, lam):
        """The unit tangent of the branch at ``(y, λ)`` (oriented by the border)."""
        u = self.solve(y, lam)[1]
        return u / np.linalg.norm(u)

    def residual(self, y, lam):
        return np.array([self.solve(y, lam)[0]])

    def jacobian(self, y, lam):
        y = np.asarray(y, dtype=float)
        _, u, w = self.solve(y, lam)
        n = w.size
        h = 1e-6 * max(1.0, float(np.linalg.norm(y))) / max(float(np.linalg.norm(u)), 1e-300)
        DuB = (self._B(y + h * u, lam) - self._B(y - h * u, lam)) / (2 * h)
        grad = -(w @ DuB)
        grad[:n] += 2.0 * self.measure.weights * u[:n]
        return grad[None, :]

    def dlam(self, y, lam):
        y = np.asarray(y, dtype=float)
        _, u, w = self.solve(y, lam)
        dB = difference(lambda t: self._B(y, lam + t), 1e-6 * max(1.0, abs(float(lam))))
        return np.array([-(w @ dB @ u)])

    def __repr__(self):
        return f"<PeakCondition {self.measure.describe()}>"
