r"""Layer: orbit.  Harmonic balance on the torus for two base frequencies (hyper-time).

The solvers and the response march that use it are :mod:`hbcore.torus`.

Hyper-time
----------
A response with two incommensurate base frequencies ``ω = (ω1, ω2)`` is written as a function of
two phases, ``q(τ) = Q(ω1 τ, ω2 τ)`` with ``Q`` 2π-periodic in each argument ``θ1, θ2``.  Along the
line ``θ = ωτ`` the time derivative is the directional derivative ``d/dτ = ω1 ∂/∂θ1 + ω2 ∂/∂θ2``,
so the equation of motion becomes a PDE on the torus, solved by harmonic balance in the 2-D
Fourier basis

.. math::

    Q(θ) = a_0 + \sum_{k ∈ \mathcal{K}} \big(a^{s}_k \sin(k·θ) + a^{c}_k \cos(k·θ)\big),
    \qquad k = (k_1, k_2) ∈ ℤ²,

with the frequencies ``k·ω = k1 ω1 + k2 ω2``.

Coefficient layout
------------------
``𝒦`` is the box ``|k1| <= N1, 0 <= k2 <= N2`` restricted to one half-plane (``k2 > 0``, or
``k2 = 0`` and ``k1 > 0``): ``k`` and ``−k`` are the same pair.  The order of :attr:`TorusBasis.k`
is by ``k2``, then ``k1``; ``a = [a0, s_1, c_1, s_2, c_2, ...]`` exactly as the 1-D layout of
:mod:`hbcore.fourier`, with pair ``p`` at indices ``2p + 1`` (sine) and ``2p + 2`` (cosine).  So
``d/dτ`` is the 1-D differentiator with the signed orders ``ν_p = k_p·ω`` (a negative order is
fine: ``(sin, cos)`` rotate the other way), and the rms, amplitude and Jacobian formulas carry
over.  ``10 × 10`` harmonics means ``N1 = N2 = 10``: 220 pairs, 441 coefficients per DOF.

AFT
---
``Q`` is sampled on the ``K1 × K2`` grid ``θ_{ij} = (2πi/K1, 2πj/K2)`` (flattened row-major to
``K1·K2`` samples, the shape element laws see) by an inverse 2-D real FFT; the forward transform
is a 2-D real FFT.  A law of degree ``p`` is transformed exactly when ``K_i > (p + 1) N_i``; the
default ``K_i`` is the smallest power of two ``>= 4 N_i + 2`` (as in 1-D).  The Jacobian is built
as today's: the product matrix ``P(g)`` of a sampled partial ``g`` is the Toeplitz-plus-Hankel
matrix of its 2-D harmonics at ``k − j`` and ``k + j`` (modulo ``(K1, K2)``), from one FFT.

Forcing and laws
----------------
Forcing terms are declared on the :class:`~hbcore.System` with keys ``(k1, k2)``
(``{"cos": {(1, 0): F1, (0, 1): F2}}``; a plain integer order ``n`` means ``(n, 0)``).  In element
laws, ``phi`` is the phase ``θ2`` of the second frequency (the load's own frequency: a PWM carrier
at ω2), and ``omega`` is ω1.  Laws of both phases use :class:`TorusNonlinearity` with the symbols
``phi1`` and ``phi2``.  Elements see a :class:`TorusGrid` whose ``load_phase(kappa)`` returns θ2
whatever κ: on the torus the load's frequency is ω2 itself.

At a rational ratio ``ω2/ω1 = p/q`` the torus solution restricted to the line ``θ = ωτ`` is the
periodic solution of period ``2πq/ω1`` (the sub-harmonic basis ``ν = q`` at ``Ω = ω1``);
``tests/test_torus.py`` checks that they agree.
"""

import logging
from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.linalg
import sympy

from .. import _validate
from ..elements import Element, ElementForces, Nonlinearity, SampleGrid
from ..errors import DeclarationError
from ..fourier import FourierBasis, default_n_samples
from ..system import System
from .problem import OrbitProblem
from .assembly import direction, kind_of

__all__ = ["QuasiPeriodicProblem", "TorusBasis", "TorusGrid", "TorusNonlinearity"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TorusBasis:
    """Two-frequency Fourier basis (see the module docstring for the layout).

    Parameters
    ----------
    n_harmonics : int or (int, int)
        ``(N1, N2)``: the box ``|k1| <= N1``, ``|k2| <= N2``.
    n_samples : int or (int, int), optional
        ``(K1, K2)`` AFT samples per phase; default the smallest power of two ``>= 4N + 2``.

    Attributes
    ----------
    k : ndarray of int, shape (P, 2)
        The k-vectors of the pairs, in layout order.
    n_freq : int
        ``P``, the number of sine/cosine pairs.
    n_coef : int
        ``2P + 1``.

    Examples
    --------
    >>> import numpy as np, hbcore
    >>> b = hbcore.TorusBasis((2, 1))
    >>> b.k.tolist()
    [[1, 0], [2, 0], [-2, 1], [-1, 1], [0, 1], [1, 1], [2, 1]]
    >>> a = np.zeros(b.n_coef); a[2 * 3 + 2] = 1.0          # cos(−θ1 + θ2)
    >>> bool(np.allclose(b.to_frequency(b.to_time(a)), a))
    True
    """

    n_harmonics: tuple
    n_samples: tuple = None

    def __post_init__(self):
        nh = self.n_harmonics
        nh = (nh, nh) if np.ndim(nh) == 0 else tuple(nh)
        if len(nh) != 2:
            raise ValueError(f"`n_harmonics` must be an int or a pair (N1, N2), got {self.n_harmonics!r}.")
        n1 = _validate.positive_int("n_harmonics[0]", nh[0], minimum=0)
        n2 = _validate.positive_int("n_harmonics[1]", nh[1], minimum=0)
        if n1 + n2 == 0:
            raise ValueError("`n_harmonics` must keep at least one harmonic, got (0, 0).")
        ks = self.n_samples
        if ks is None:
            ks = (default_n_samples(max(n1, 1)), default_n_samples(max(n2, 1)))
        ks = (ks, ks) if np.ndim(ks) == 0 else tuple(ks)
        if len(ks) != 2:
            raise ValueError(f"`n_samples` must be an int or a pair (K1, K2), got {self.n_samples!r}.")
        K1 = _validate.positive_int("n_samples[0]", ks[0])
        K2 = _validate.positive_int("n_samples[1]", ks[1])
        for i, (K, N) in enumerate(((K1, n1), (K2, n2))):
            if K < 2 * N + 1:
                raise ValueError(f"`n_samples[{i}]` must be >= 2*N{i + 1} + 1 = {2 * N + 1}, got {K}.")
        object.__setattr__(self, "n_harmonics", (n1, n2))
        object.__setattr__(self, "n_samples", (K1, K2))
        k = [(k1, k2) for k2 in range(0, n2 + 1) for k1 in range(-n1, n1 + 1) if k2 > 0 or k1 > 0]
        k = np.array(k, dtype=int).reshape(-1, 2)
        object.__setattr__(self, "k", k)
        # positions in the (K1, K2//2 + 1) half spectrum of rfft2; the k2 = 0 row also needs -k
        rows, cols = np.mod(k[:, 0], K1), k[:, 1]
        object.__setattr__(self, "_rows", rows)
        object.__setattr__(self, "_cols", cols)
        zero = np.nonzero(k[:, 1] == 0)[0]
        object.__setattr__(self, "_mirror", (zero, np.mod(-k[zero, 0], K1)))
        # Linear indices into the full (K1, K2) spectrum of k - j and k + j, modulo the grid, so
        # that the Jacobian is the exact derivative of the discrete AFT (aliasing included).
        def lin(m):
            return np.mod(m[..., 0], K1) * K2 + np.mod(m[..., 1], K2)
        object.__setattr__(self, "_lin", lin(k))
        object.__setattr__(self, "_idx_minus", lin(k[:, None, :] - k[None, :, :]))
        object.__setattr__(self, "_idx_plus", lin(k[:, None, :] + k[None, :, :]))

    # ------------------------------------------------------------------ layout
    @property
    def n_freq(self):
        """``P``: the number of sine/cosine pairs."""
        return int(self.k.shape[0])

    @property
    def n_coef(self):
        """``2P + 1``: coefficients per degree of freedom."""
        return 2 * self.n_freq + 1

    @property
    def n_points(self):
        """``K1·K2``: AFT samples."""
        return self.n_samples[0] * self.n_samples[1]

    def index(self, k1, k2):
        """Index ``p`` of the pair ``(k1, k2)`` (or of ``(−k1, −k2)``) and the sign of its sine.

        Returns
        -------
        (int, int)
            ``p`` and ``+1`` (``k`` is in the layout) or ``−1`` (``−k`` is: ``sin(k·θ) = −sin(−k·θ)``).
        """
        for sign in (1, -1):
            hit = np.nonzero((self.k[:, 0] == sign * k1) & (self.k[:, 1] == sign * k2))[0]
            if hit.size:
                return int(hit[0]), sign
        raise ValueError(f"the pair ({k1}, {k2}) is outside the basis box |k1| <= {self.n_harmonics[0]}, "
                         f"|k2| <= {self.n_harmonics[1]}.")

    def orders(self, omegas):
        """Frequencies ``k·ω`` of the pairs (signed), shape (P,)."""
        w1, w2 = omegas
        return self.k[:, 0] * float(w1) + self.k[:, 1] * float(w2)

    def phases(self):
        """``(θ1, θ2)`` of the AFT samples, each flat of shape (K1·K2,)."""
        K1, K2 = self.n_samples
        t1, t2 = np.meshgrid(2 * np.pi * np.arange(K1) / K1, 2 * np.pi * np.arange(K2) / K2, indexing="ij")
        return t1.ravel(), t2.ravel()

    # ------------------------------------------------------------------ AFT
    def to_time(self, a):
        """Coefficients (..., n_coef) -> samples (..., K1·K2) by an inverse 2-D real FFT."""
        a = np.asarray(a, dtype=float)
        if a.shape[-1] != self.n_coef:
            raise ValueError(f"`a` must have last dimension n_coef = {self.n_coef}, got shape {a.shape}.")
        K1, K2 = self.n_samples
        n = K1 * K2
        X = np.zeros(a.shape[:-1] + (K1, K2 // 2 + 1), dtype=complex)
        vals = 0.5 * n * (a[..., 2::2] - 1j * a[..., 1::2])
        X[..., 0, 0] = n * a[..., 0]
        X[..., self._rows, self._cols] = vals
        zero, mirror = self._mirror
        X[..., mirror, 0] = np.conj(vals[..., zero])
        x = scipy.fft.irfftn(X, s=(K1, K2), axes=(-2, -1))
        return x.reshape(a.shape[:-1] + (n,))

    def to_frequency(self, x):
        """Samples (..., K1·K2) -> coefficients (..., n_coef) by a 2-D real FFT."""
        x = np.asarray(x, dtype=float)
        K1, K2 = self.n_samples
        if x.shape[-1] != K1 * K2:
            raise ValueError(f"`x` must have last dimension K1·K2 = {K1 * K2}, got shape {x.shape}.")
        Y = scipy.fft.rfftn(x.reshape(x.shape[:-1] + (K1, K2)), axes=(-2, -1)) / (K1 * K2)
        Xk = Y[..., self._rows, self._cols]
        out = np.empty(x.shape[:-1] + (self.n_coef,))
        out[..., 0] = Y[..., 0, 0].real
        out[..., 1::2] = -2.0 * Xk.imag
        out[..., 2::2] = 2.0 * Xk.real
        return out

    def evaluate(self, a, theta1, theta2):
        """``Q(θ1, θ2)`` at arbitrary phases (arrays of equal shape (m,)); returns (..., m)."""
        a = np.asarray(a, dtype=float)
        arg = np.outer(self.k[:, 0], np.atleast_1d(theta1)) + np.outer(self.k[:, 1], np.atleast_1d(theta2))
        return a[..., :1] + a[..., 1::2] @ np.sin(arg) + a[..., 2::2] @ np.cos(arg)

    # ------------------------------------------------------------------ operators
    def differentiate(self, a, orders):
        """Apply ``D_ω`` (``d/dτ`` along ``θ = ωτ``) with ``orders = k·ω``, shape (..., n_coef)."""
        a = np.asarray(a, dtype=float)
        out = np.empty_like(a)
        out[..., 0] = 0.0
        out[..., 1::2] = -orders * a[..., 2::2]
        out[..., 2::2] = orders * a[..., 1::2]
        return out

    def derivative_matrix(self, orders):
        """``D_ω`` as a matrix, (n_coef, n_coef)."""
        D = np.zeros((self.n_coef, self.n_coef))
        p = np.arange(self.n_freq)
        D[2 * p + 1, 2 * p + 2] = -orders
        D[2 * p + 2, 2 * p + 1] = orders
        return D

    def product_matrix(self, g, out=None):
        """Matrix of ``a -> to_frequency(g * to_time(a))`` for sampled ``g`` (..., K1·K2).

        ``out`` (shape (..., n_coef, n_coef)) is filled instead of a new array: the torus
        Jacobian reuses one buffer, since first-touching a fresh 441² array costs as much as
        filling it (page faults).
        """
        g = np.asarray(g, dtype=float)
        K1, K2 = self.n_samples
        G = scipy.fft.fftn(g.reshape(g.shape[:-1] + (K1, K2)), axes=(-2, -1)).reshape(g.shape) / (K1 * K2)
        Gr, Gi = np.ascontiguousarray(G.real), np.ascontiguousarray(G.imag)
        if out is None:
            out = np.empty(g.shape[:-1] + (self.n_coef, self.n_coef))
        for idx in np.ndindex(g.shape[:-1]):
            gr_, gi_, o = Gr[idx], Gi[idx], out[idx]
            Rm, Rp = gr_[self._idx_minus], gr_[self._idx_plus]
            Im, Ip = gi_[self._idx_minus], gi_[self._idx_plus]
            gr, gi = gr_[self._lin], gi_[self._lin]
            o[0, 0] = gr_[0]
            o[0, 2::2] = gr
            o[0, 1::2] = -gi
            o[2::2, 0] = 2.0 * gr
            o[1::2, 0] = -2.0 * gi
            np.add(Rm, Rp, out=o[2::2, 2::2])
            np.subtract(Im, Ip, out=o[2::2, 1::2])
            np.add(Im, Ip, out=o[1::2, 2::2])
            np.negative(o[1::2, 2::2], out=o[1::2, 2::2])
            np.subtract(Rm, Rp, out=o[1::2, 1::2])
        return out

    def rms(self, a, *, include_mean=True):
        """RMS over the torus (= the long-time rms of an incommensurate response), by Parseval.

        The layout is the 1-D one, so is the formula (:meth:`hbcore.FourierBasis.rms`)."""
        return FourierBasis.rms(self, a, include_mean=include_mean)

    def amplitudes(self, a):
        """``[|a0|, |a_k| for k in self.k]``, shape (..., P + 1) (:meth:`hbcore.FourierBasis.amplitudes`)."""
        return FourierBasis.amplitudes(self, a)


@dataclass(frozen=True)
class TorusGrid(SampleGrid):
    """The AFT grid of a :class:`TorusBasis`: ``omega`` is ω1, ``load_phase`` the phase θ2.

    Attributes
    ----------
    phase1, phase2 : ndarray, shape (K1·K2,)
    omega2 : float
    """

    phase1: np.ndarray = None
    phase2: np.ndarray = None
    omega2: float = None

    def load_phase(self, kappa=1):
        """θ2, whatever ``kappa``: on the torus the load's own frequency is ω2."""
        return self.phase2


class TorusNonlinearity(Element):
    """A declared law of both phases ``f(x, v, phi1, phi2; params)`` for quasi-periodic solves.

    Parameters
    ----------
    expression : str or sympy.Expr
        Symbols ``x``, ``v``, ``phi1`` (phase of ω1), ``phi2`` (phase of ω2) and ``params``.
    params : dict, optional
    direction : array_like, optional
    regularize, eps : optional
        As in :class:`~hbcore.Nonlinearity`.
    name : str, optional
    """

    time_varying = True

    def __init__(self, expression, *, params=None, direction=None, regularize=None, eps=None, name=None):
        params = dict(params or {})
        for reserved in ("phi1", "phi2"):
            if reserved in params:
                raise DeclarationError(f"parameter name {reserved!r} is reserved for the torus phases.")
        # phi1/phi2 are parameters of an inner Nonlinearity, given per sample at evaluation
        self.law = Nonlinearity(expression, params={**params, "phi1": 0.0, "phi2": 0.0},
                                direction=direction, regularize=regularize, eps=eps, name=name)
        if self.law.time_varying:
            raise DeclarationError("a TorusNonlinearity uses `phi1` and `phi2` for time, not `phi`.")
        self.direction = self.law.direction
        self.name = name
        names = self.law.param_names
        self._syms = tuple(sympy.Symbol(k, real=True) for k in names)
        X, V = sympy.symbols("x v", real=True)
        expr = self.law.expression
        self._fn = sympy.lambdify((X, V) + self._syms,
                                  (expr, sympy.diff(expr, X), sympy.diff(expr, V)), modules="numpy", cse=True)

    def evaluate(self, x, v, grid, balance=None):
        if not isinstance(grid, TorusGrid):
            raise DeclarationError(
                f"{self!r} depends on two phases; solve it with hbcore.solve_quasiperiodic, not on a 1-D grid."
            )
        values = [grid.phase1 if k == "phi1" else grid.phase2 if k == "phi2" else self.law.params[k]
                  for k in self.law.param_names]
        f, fx, fv = (np.broadcast_to(np.asarray(o, dtype=float), np.shape(x)) for o in self._fn(x, v, *values))
        return ElementForces(f, fx, fv)

    def __repr__(self):
        return f"<TorusNonlinearity {self.law.expression}>"


def _torus_forcing(system, basis):
    """The forcing coefficients, shape (n_dof, n_coef): torus keys, integer orders as (n, 0)."""
    P = np.zeros((system.n_dof, basis.n_coef))
    P[:, 0] = system.forcing["const"]
    for kind in ("sin", "cos"):
        for key, amp in system.forcing[kind].items():
            if not isinstance(key, tuple):
                if getattr(key, "denominator", 1) != 1:
                    raise DeclarationError(
                        f"forcing {kind} at {key}·Ω is not a harmonic of ω1; on the torus use integer keys (k1, k2)."
                    )
                key = (int(key), 0)
            p, sign = basis.index(*key)
            if kind == "sin":
                P[:, 2 * p + 1] += sign * amp
            else:
                P[:, 2 * p + 2] += amp
    return P


class QuasiPeriodicProblem(OrbitProblem):
    """Residual, Jacobian and ``∂R/∂ω_i`` of a system on a :class:`TorusBasis`.

    ``R(A, ω) = K A + C A D_ωᵀ + M A (D_ω²)ᵀ + Σ_e w_e ⊗ b_e − P``, the 1-D residual of
    :class:`~hbcore.HBProblem` with ``Ω D`` replaced by ``D_ω`` (module docstring).  DLFT elements
    (``uses_balance_force``) get the balance force as in 1-D.  Unknowns are flat, dof-major,
    shape ``(n_dof·n_coef,)``.
    """

    def __init__(self, system, basis):
        if not isinstance(system, System):
            raise TypeError(f"`system` must be an hbcore.System, got {type(system).__name__}.")
        if not isinstance(basis, TorusBasis):
            raise TypeError(f"`basis` must be an hbcore.TorusBasis, got {type(basis).__name__}.")
        self.system = system.dense()
        self.basis = basis
        self.n_dof = system.n_dof
        self.n_coef = basis.n_coef
        self.n_unknowns = self.n_dof * self.n_coef
        self.elements = tuple(system.nonlinearities)
        self.forcing = _torus_forcing(system, basis)
        self.residual_scale = float(np.max(np.abs(self.forcing))) or 1.0
        self._W = [direction(e) for e in self.elements]
        self._wtw = [float(w @ w) for w in self._W]
        kinds = [kind_of(e) for e in self.elements]
        self._balance = [k.balance for k in kinds]
        #: each element's sampled states -> its forces and partials (the one element assembly)
        self._evaluators = [k.evaluator(e) for k, e in zip(kinds, self.elements)]
        self._order = sorted(range(len(self.elements)), key=lambda i: self._balance[i])
        if sum(self._balance) > 1:
            raise DeclarationError("the torus residual supports at most one element with a balance force.")
        self._K = np.asarray(self.system.stiffness, dtype=float)
        self._C = np.asarray(self.system.damping, dtype=float)
        self._M = np.asarray(self.system.mass, dtype=float)
        self._cache_key = None
        self._grid = None
        self._lin = None
        self._buf = None

    def unpack(self, a):
        return np.asarray(a, dtype=float).reshape(self.n_dof, self.n_coef)

    def grid(self, omegas):
        """The :class:`TorusGrid` at ``omegas``."""
        w1, w2 = float(omegas[0]), float(omegas[1])
        if self._grid is None or self._grid.omega != w1 or self._grid.omega2 != w2:
            t1, t2 = self.basis.phases()
            self._grid = TorusGrid(tau=np.zeros(t1.size), omega=w1, subharmonic=1,
                                   key=("torus",) + self.basis.n_samples, phase1=t1, phase2=t2, omega2=w2)
        return self._grid

    def _linear(self, A, nu):
        b = self.basis
        dA = b.differentiate(A, nu)
        return self._K @ A + self._C @ dA + self._M @ b.differentiate(dA, nu)

    def _evaluate(self, a, omegas):
        a = np.asarray(a, dtype=float)
        key = (a.tobytes(), float(omegas[0]), float(omegas[1]))
        if self._cache_key == key:
            return self._cache
        A = self.unpack(a)
        b = self.basis
        nu = b.orders(omegas)
        grid = self.grid(omegas)
        R = self._linear(A, nu) - self.forcing
        per = [None] * len(self.elements)
        for i in self._order:
            e, w = self.elements[i], self._W[i]
            a_loc = w @ A if self.n_dof > 1 else A[0] * w[0]
            xv = b.to_time(np.stack([a_loc, b.differentiate(a_loc, nu)]))
            balance = None
            if self._balance[i]:
                balance = b.to_time(-(w @ R) / self._wtw[i])
                forces = self._evaluators[i](xv[0], xv[1], grid, balance=balance)
            else:
                forces = self._evaluators[i](xv[0], xv[1], grid)
            f = np.asarray(forces.force, dtype=float)
            if f.shape != xv[0].shape or not np.isfinite(f).all():
                raise FloatingPointError(f"element {e!r} returned a force of shape {f.shape} or non-finite values.")
            per[i] = (a_loc, xv, forces)
            R = R + np.outer(w, b.to_frequency(f))
        self._cache_key, self._cache = key, (A, R, per, nu)
        return self._cache

    def residual(self, a, omegas):
        """``R(a, ω)``, flat (n_dof·n_coef,)."""
        return self._evaluate(a, omegas)[1].ravel()

    def linear_jacobian(self, omegas):
        """``kron(K, I) + kron(C, D_ω) + kron(M, D_ω²)``, dense (n, n) (a fresh copy)."""
        key = (float(omegas[0]), float(omegas[1]))
        if self._lin is None or self._lin[0] != key:
            nu = self.basis.orders(omegas)
            d2 = np.zeros(self.n_coef)
            d2[1::2] = d2[2::2] = -nu**2  # D_ω² is diagonal: each pair rotates at its own k·ω
            if self.n_dof == 1:
                nc = self.n_coef
                J = np.zeros((nc, nc))
                J[np.arange(nc), np.arange(nc)] = self._K[0, 0] + self._M[0, 0] * d2
                p = np.arange(self.basis.n_freq)
                J[2 * p + 1, 2 * p + 2] = -self._C[0, 0] * nu
                J[2 * p + 2, 2 * p + 1] = self._C[0, 0] * nu
            else:
                D = self.basis.derivative_matrix(nu)
                J = np.kron(self._K, np.eye(self.n_coef)) + np.kron(self._C, D) + np.kron(self._M, np.diag(d2))
            self._lin = (key, J)
        return self._lin[1].copy()

    def _pbuf(self, m):
        if self._buf is None or self._buf.shape[0] < m:
            self._buf = np.empty((m, self.n_coef, self.n_coef))
        return self._buf[:m]

    def jacobian(self, a, omegas):
        """``∂R/∂a``, dense (n, n)."""
        A, R, per, nu = self._evaluate(a, omegas)
        b, nc = self.basis, self.n_coef
        J = self.linear_jacobian(omegas)
        for i in self._order:
            e, w = self.elements[i], self._W[i]
            forces = per[i][2]
            parts = [g for g in (forces.d_x, forces.d_v) if g is not None]
            Jl = None
            if parts:
                Ps = b.product_matrix(np.stack(parts), out=self._pbuf(len(parts)))
                Jl = Ps[0] if forces.d_x is not None else np.zeros((nc, nc))
                if forces.d_v is not None:
                    Pv = Ps[-1]
                    # Jl += Pv @ D_ω, by columns (D_ω couples the sin/cos pair of each k only)
                    Jl[:, 1::2] += Pv[:, 2::2] * nu
                    Jl[:, 2::2] -= Pv[:, 1::2] * nu
            sup = np.nonzero(w)[0]
            if not self._balance[i]:
                if Jl is not None:
                    for p in sup:
                        for q in sup:
                            J[p * nc:(p + 1) * nc, q * nc:(q + 1) * nc] += w[p] * w[q] * Jl
                continue
            # DLFT: B = −wᵀ(R_lin − P + Σ others)/wᵀw depends on every unknown through J so far
            rows = np.zeros((nc, self.n_unknowns))
            if forces.d_balance is not None:
                wJ = sum(w[d] * J[d * nc:(d + 1) * nc, :] for d in sup)
                rows -= b.product_matrix(forces.d_balance) @ wJ / self._wtw[i]
            if Jl is not None:
                for d in sup:
                    rows[:, d * nc:(d + 1) * nc] += w[d] * Jl
            for d in sup:
                J[d * nc:(d + 1) * nc, :] += w[d] * rows
        return J

    def domega(self, a, omegas, which=0):
        """``∂R/∂ω_which`` at fixed coefficients, flat (n,)."""
        A, R, per, nu = self._evaluate(a, omegas)
        b = self.basis
        ki = b.k[:, which].astype(float)
        dA = b.differentiate(A, nu)
        dR = self._C @ b.differentiate(A, ki) + 2.0 * self._M @ b.differentiate(dA, ki)
        for i in self._order:
            e, w = self.elements[i], self._W[i]
            a_loc, xv, forces = per[i]
            g = np.zeros(b.n_points)
            if forces.d_v is not None:
                g = g + forces.d_v * b.to_time(b.differentiate(a_loc, ki))
            if forces.d_omega is not None and which == 0:
                g = g + forces.d_omega
            if self._balance[i] and forces.d_balance is not None:
                g = g + forces.d_balance * b.to_time(-(w @ dR) / self._wtw[i])
            dR = dR + np.outer(w, b.to_frequency(g))
        return dR.ravel()

    # ------------------------------------------------------------------ OrbitProblem
    #: ``λ`` is the pair ``(ω1, ω2)``; :meth:`dlam` is the derivative in ``ω1``.
    parameter = "omegas"

    def dlam(self, a, omegas):
        """``∂R/∂ω1`` at fixed coefficients (:meth:`domega` with ``which=0``), flat (n,)."""
        return self.domega(a, omegas, 0)

    def frequencies(self, a, omegas):
        """``(ω1, ω2)``."""
        return (float(omegas[0]), float(omegas[1]))

    def states(self, a, omegas, tau):
        """``(q, q')``, each (n_dof, m), along the line ``θ = ωτ`` at the times ``tau`` (m,)."""
        A = self.unpack(a)
        b = self.basis
        tau = np.asarray(tau, dtype=float)
        t1, t2 = float(omegas[0]) * tau, float(omegas[1]) * tau
        return b.evaluate(A, t1, t2), b.evaluate(b.differentiate(A, b.orders(omegas)), t1, t2)

    def linear_solution(self, omegas):
        """Solution without the elements (a start for Newton), flat (n,).

        The linear operator is block-diagonal over the pairs: one ``2n_dof × 2n_dof`` solve each.
        """
        nu = self.basis.orders(omegas)
        n, nc = self.n_dof, self.n_coef
        P = self.forcing
        out = np.zeros((n, nc))
        out[:, 0] = np.linalg.lstsq(self._K, P[:, 0], rcond=None)[0]
        if n == 1:
            a = self._K[0, 0] - self._M[0, 0] * nu**2
            cw = self._C[0, 0] * nu
            det = a * a + cw * cw
            det = np.where(det == 0.0, np.inf, det)  # undamped resonance: leave the pair at zero
            ps, pc = P[0, 1::2], P[0, 2::2]
            out[0, 1::2] = (a * ps + cw * pc) / det
            out[0, 2::2] = (a * pc - cw * ps) / det
            return out.ravel()
        for p, w in enumerate(nu):
            Kd = self._K - w * w * self._M
            Z = np.block([[Kd, -w * self._C], [w * self._C, Kd]])  # (sin, cos) of pair p
            rhs = np.concatenate([P[:, 2 * p + 1], P[:, 2 * p + 2]])
            sol = np.linalg.lstsq(Z, rhs, rcond=None)[0] if np.linalg.cond(Z) > 1e14 else np.linalg.solve(Z, rhs)
            out[:, 2 * p + 1], out[:, 2 * p + 2] = sol[:n], sol[n:]
        return out.ravel()
