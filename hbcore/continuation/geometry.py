"""Layer: solvers.  Linear algebra and geometry of the stepper: bordered systems, the scaled metric, a point record."""

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from ..newton import linear_solve

__all__ = ["KnownValues", "LocateError", "Point", "TestValues", "bordered", "settling_step", "solve"]


def bordered(J, column, row):
    """``[[J, column], [row]]`` as a dense array or (if ``J`` is sparse) a CSC matrix."""
    if scipy.sparse.issparse(J):
        col = scipy.sparse.csc_matrix(column.reshape(-1, 1))
        last = scipy.sparse.csc_matrix(row.reshape(1, -1))
        return scipy.sparse.vstack([scipy.sparse.hstack([J, col]), last], format="csc")
    J = np.asarray(J, dtype=float)
    n = J.shape[0]
    out = np.empty((n + 1, n + 1))
    out[:n, :n] = J
    out[:n, n] = column
    out[n] = row
    return out


def solve(A, b):
    """Solve the (dense or sparse) bordered system ``A x = b``."""
    if scipy.sparse.issparse(A):
        return scipy.sparse.linalg.spsolve(A.tocsc(), b)
    # LAPACK getrf/getrs as Newton's steps (scipy.linalg.solve's own LU, without its condition
    # estimate and warning filters: ~10 µs a call at HB sizes); near-singular bordered systems
    # are handled by the caller (SVD fall-back, guards), an exactly singular one raises
    return linear_solve(np.asarray(A, dtype=float), np.asarray(b, dtype=float))


def settling_step(fun, jac, z, r):
    """One more Newton step from ``z``, whose residual is ``r``: ``(z1, fun(z1))``, or ``None``.

    Newton stops at the first iterate below ``ftol``, which from a close prediction may be one
    quadratic step short of the round-off level; the step is kept only when it does not raise
    ``‖r‖∞`` (next to a branch point a nearly singular matrix may step far along its null
    vector).  ``None`` when the solve fails or gives a non-finite step (``fun`` is then not
    called) or the residual grows.
    """
    try:
        dx = solve(jac(z), r)
    except (np.linalg.LinAlgError, ValueError, RuntimeError):
        return None
    if not np.isfinite(dx).all():
        return None
    z1 = z - dx
    r1 = fun(z1)
    if float(np.max(np.abs(r1))) <= float(np.max(np.abs(r))):
        return z1, r1
    return None


class LocateError(Exception):
    """A correction inside the location of a special point failed."""


class TestValues(Mapping):
    """The test-function values of a point, each computed the first time it is read.

    A trial point the step control rejects, or a corrected point inside the location of a fold
    or of a grid value, never needs the values of the other test functions; when those are
    Floquet multipliers (an eigenproblem a point) they are most of a step's cost.  Every value
    is the one the eager evaluation gave (same function, same arguments).

    Parameters
    ----------
    known : dict
        Values given now (``'fold'``).
    tests : dict of str to callable ``f(x, lam, tangent, J)``
    args : tuple
        ``(x, lam, tangent, J)`` of the point; released once every value is known.
    """

    def __init__(self, known, tests, args):
        self._known = dict(known)
        self._tests = tests
        self._args = args if tests else None
        self._names = (*self._known, *(k for k in tests if k not in self._known))

    def __getitem__(self, name):
        if name not in self._known:
            if name not in self._tests:
                raise KeyError(name)
            self._known[name] = float(self._tests[name](*self._args))
            if len(self._known) == len(self._names):
                self._args = None  # every value known: the Jacobian is no longer held
        return self._known[name]

    def __iter__(self):
        return iter(self._names)

    def __len__(self):
        return len(self._names)

    def compute(self):
        """Compute every value now (returns ``self``; raises what a test function raises)."""
        for name in self._names:
            self[name]
        return self


class KnownValues(dict):
    """The test-function values of a point when all are known at once (the fold's alone): a
    dict with :meth:`TestValues.compute`."""

    __slots__ = ()

    def compute(self):
        return self


@dataclass(slots=True)
class Point:
    """An accepted or trial point: ``z = (x, λ)``, unit tangent, test-function values, Newton steps."""

    z: np.ndarray
    t: np.ndarray
    values: dict
    n_iter: int

    @property
    def lam(self):
        return float(self.z[-1])

