"""Layer: orbit.  "This matrix is singular" as one or two equations: the minimally augmented test.

A bifurcation is a point where a matrix ``M(y, λ)`` built from the orbit problem becomes singular:
the Jacobian ``∂R/∂a`` at a fold, its block on the odd harmonics of the doubled basis at a
period doubling, a Hill matrix at an exponent ``iκ`` at a Neimark–Sacker point, ``A − iωI`` of
an equilibrium at a Hopf point.  Following the point in a second parameter adds one scalar
equation (two, real and imaginary parts, for a complex ``M``) to the orbit problem.  The
minimally augmented system of MATCONT and BifurcationKit gives it without doubling the unknowns:
with border vectors ``b, c`` (fixed while a point is corrected) solve

    [ M   b ] [ v ]   [ 0 ]              [ Mᴴ  c ] [ w ]   [ 0 ]
    [ cᴴ  0 ] [ σ ] = [ 1 ],             [ bᴴ  0 ] [ ω ] = [ 1 ],

then ``σ(y, λ) = 0`` exactly where ``M`` is singular (the bordered matrix stays regular at a
simple zero eigenvalue when ``b, c`` are not orthogonal to the null vectors), and

    ∂σ/∂y_k = −wᴴ (∂M/∂y_k) v,       ∂σ/∂λ = −wᴴ (∂M/∂λ) v.

The derivative needs ``∂M/∂y`` contracted with ``w`` and ``v`` only: :class:`Singular` asks its
matrix for it (:meth:`MatrixFunction.bilinear`; the default is a central difference of
``wᴴ M v`` per coordinate, fine for small ``y``).  :class:`JacobianBlock` is the case of every
periodic-orbit condition: ``M`` is a block of the Jacobian of a problem ``G`` at ``u = E y``;
then by the symmetry of second derivatives

    wᴴ (∂M/∂u_j) v = ∂/∂u_j (w̃ᴴ J_G(u) ṽ) = [w̃ᴴ (J_G(u + h ṽ) − J_G(u − h ṽ)) / 2h]_j,

one directional difference of the Jacobian (two Jacobian evaluations, whatever the size; the
orbit layer has no second derivatives of the element laws, so this is where the analytic chain
stops), with ``w̃ = S_rᵀ w``, ``ṽ = S_cᵀ v`` the null vectors lifted to ``G``'s unknowns.

After each accepted point the borders are set to the latest null vectors (:meth:`Singular.update`),
as BifurcationKit does, which keeps the bordered matrix well conditioned along the curve; the set
``σ = 0`` does not depend on them.  Nothing here is specific to harmonic balance.
"""

import numpy as np
import scipy.linalg
import scipy.sparse

from .constraints import difference

__all__ = ["JacobianBlock", "MatrixFunction", "Singular", "null_vectors"]


def _dense(J):
    return J.toarray() if scipy.sparse.issparse(J) else np.asarray(J)


def null_vectors(M):
    """Right and left singular vectors of the smallest singular value of ``M``: ``(v, w)``, unit norm."""
    U, _, Vh = scipy.linalg.svd(_dense(M))
    return Vh[-1].conj(), U[:, -1]


class MatrixFunction:
    """A square matrix ``M(y, λ)`` over the unknowns ``y`` (n,) of a continuation problem.

    Subclasses implement :meth:`matrix`; :meth:`bilinear` (the derivative of ``wᴴ M v``) has a
    default by central differences, one pair of matrix evaluations per coordinate of ``y``.
    """

    #: whether ``M`` is complex (then the condition has two equations, Re σ and Im σ)
    complex = False

    def matrix(self, y, lam):
        """``M(y, λ)``, shape (k, k)."""
        raise NotImplementedError

    def bilinear(self, y, lam, w, v):
        """``(∂(wᴴ M v)/∂y (n,), ∂(wᴴ M v)/∂λ)`` at ``(y, λ)``."""
        def form(yy, ll):
            return np.vdot(w, _dense(self.matrix(yy, ll)) @ v)

        grad = np.zeros(y.size, dtype=complex)
        for k in range(y.size):
            e = np.zeros(y.size)
            e[k] = 1.0
            grad[k] = difference(lambda t: form(y + t * e, lam), 1e-6 * max(1.0, abs(y[k])))
        return grad, difference(lambda t: form(y, lam + t), 1e-6 * max(1.0, abs(lam)))


class JacobianBlock(MatrixFunction):
    """``M(y, λ) = J_G(E y, λ)[rows][:, cols]``: a block of the Jacobian of a problem ``G``.

    Parameters
    ----------
    problem : object
        ``jacobian(u, lam)`` of shape (m, p) (dense or sparse).
    rows, cols : array_like of int
        The block (``len(rows) == len(cols)``).
    embed : ndarray, shape (p, n), optional
        ``u = E y`` (default: ``y`` itself).
    """

    def __init__(self, problem, rows, cols, embed=None):
        self.problem = problem
        self.rows = np.asarray(rows, dtype=int)
        self.cols = np.asarray(cols, dtype=int)
        if self.rows.size != self.cols.size:
            raise ValueError(f"`rows` and `cols` must have the same length, got {self.rows.size} and {self.cols.size}.")
        self.embed = None if embed is None else np.asarray(embed, dtype=float)

    def _u(self, y):
        return y if self.embed is None else self.embed @ y

    def _jac(self, u, lam):
        return _dense(self.problem.jacobian(u, lam))

    def matrix(self, y, lam):
        u = self._u(y)
        J = self._jac(u, lam)
        self._last = (u.tobytes(), float(lam), J)  # bilinear at the same point reuses it
        return J[np.ix_(self.rows, self.cols)]

    def bilinear(self, y, lam, w, v):
        """The directional difference of the module docstring for ``∂/∂y`` (two Jacobians), a
        difference in λ for ``∂/∂λ`` (two more, at the λ ± h a family's ``dlam`` builds anyway)."""
        u = self._u(y)
        last = getattr(self, "_last", None)
        J0 = last[2] if last is not None and last[0] == u.tobytes() and last[1] == float(lam) else self._jac(u, lam)
        m, p = J0.shape
        wt = np.zeros(m, dtype=complex)
        wt[self.rows] = w
        vt = np.zeros(p, dtype=complex)
        vt[self.cols] = v
        grad = np.zeros(p, dtype=complex)
        for part, unit in ((vt.real, 1.0), (vt.imag, 1j)):
            nrm = float(np.linalg.norm(part))
            if nrm == 0.0:
                continue
            h = 1e-6 * max(1.0, float(np.linalg.norm(u))) / nrm
            grad += unit * (wt.conj() @ difference(lambda t: self._jac(u + t * part, lam), h))
        if getattr(self.problem, "directional_dlam", False):
            # ∂²G/∂λ∂u is symmetric too: a directional difference of ∂G/∂λ (the problem says it
            # is analytic, or cheaper than Jacobians at λ ± h and accurate enough)
            dlam = 0.0
            for part, unit in ((vt.real, 1.0), (vt.imag, 1j)):
                nrm = float(np.linalg.norm(part))
                if nrm:
                    h = 1e-6 * max(1.0, float(np.linalg.norm(u))) / nrm
                    dG = difference(lambda t: np.asarray(self.problem.dlam(u + t * part, lam)), h)
                    dlam += unit * np.vdot(wt, dG)
        else:
            # a difference of the Jacobian in λ (a directional one of a ∂G/∂λ that is itself a
            # difference would cost the cusp's location its accuracy)
            dlam = np.vdot(wt, difference(lambda t: self._jac(u, lam + t) @ vt, 1e-6 * max(1.0, abs(lam))))
        if self.embed is not None:
            grad = grad @ self.embed
        return grad, dlam


class Singular:
    """The constraint ``σ(y, λ) = 0`` (real ``M``) or ``Re σ = Im σ = 0`` (complex ``M``).

    The constraints protocol of :mod:`hbcore.orbit.constraints` (``residual``, ``jacobian``,
    ``dlam`` over ``y``), composed onto the orbit problem with
    :func:`~hbcore.orbit.constraints.extend`.

    Parameters
    ----------
    matrix : MatrixFunction
    y0 : ndarray, shape (n,)
    lam0 : float
        A point near the singularity: the borders start as its null vectors.
    name : str
    """

    def __init__(self, matrix, y0, lam0, name="singular"):
        self.matrix = matrix
        self.name = name
        self.n_equations = 2 if matrix.complex else 1
        self._value = self._dvalue = None
        self.update(y0, lam0)

    def update(self, y, lam):
        """Set the borders to the null vectors of ``M(y, λ)`` (after an accepted point)."""
        v, w = null_vectors(self.matrix.matrix(np.asarray(y, dtype=float), float(lam)))
        self.b, self.c = w, v
        self._key = self._dkey = None

    def solve(self, y, lam):
        """``(σ, v, w)`` at ``(y, λ)`` (cached on the point)."""
        key = (np.asarray(y, dtype=float).tobytes(), float(lam))
        if key != self._key:
            M = _dense(self.matrix.matrix(y, lam))
            k = M.shape[0]
            dtype = complex if np.iscomplexobj(M) or np.iscomplexobj(self.b) else float
            A = np.zeros((k + 1, k + 1), dtype=dtype)
            A[:k, :k] = M
            A[:k, k] = self.b
            A[k, :k] = np.conj(self.c)
            rhs = np.zeros(k + 1, dtype=dtype)
            rhs[k] = 1.0
            lu = scipy.linalg.lu_factor(A)
            sv = scipy.linalg.lu_solve(lu, rhs)
            wo = scipy.linalg.lu_solve(lu, rhs, trans=2 if dtype is complex else 1)
            self._value = (sv[k], sv[:k], wo[:k])
            self._key = key
        return self._value

    def _split(self, z):
        z = np.atleast_1d(z)
        return np.concatenate([z.real, z.imag]) if self.n_equations == 2 else z.real

    def residual(self, y, lam):
        return self._split(self.solve(y, lam)[0])

    def _derivatives(self, y, lam):
        """``(∂σ/∂y, ∂σ/∂λ)`` (cached on the point: jacobian and dlam come in pairs)."""
        key = (np.asarray(y, dtype=float).tobytes(), float(lam))
        if self._dkey != key:
            _, v, w = self.solve(y, lam)
            grad, d = self.matrix.bilinear(np.asarray(y, dtype=float), float(lam), w, v)
            self._dvalue = (-grad, -d)
            self._dkey = key
        return self._dvalue

    def jacobian(self, y, lam):
        g = self._derivatives(y, lam)[0]
        return np.vstack([g.real, g.imag]) if self.n_equations == 2 else g.real[None, :]

    def dlam(self, y, lam):
        return self._split(self._derivatives(y, lam)[1])

    def __repr__(self):
        return f"<Singular {self.name}>"
