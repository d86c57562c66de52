"""Layer: solvers.  Linear algebra and geometry of the stepper: bordered systems, the scaled metric, a point record."""

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

__all__ = ["LocateError", "Point", "bordered", "solve"]


def bordered(J, column, row):
    """``[[J, column], [row]]`` as a dense array or (if ``J`` is sparse) a CSC matrix."""
    if scipy.sparse.issparse(J):
        col = scipy.sparse.csc_matrix(column.reshape(-1, 1))
        last = scipy.sparse.csc_matrix(row.reshape(1, -1))
        return scipy.sparse.vstack([scipy.sparse.hstack([J, col]), last], format="csc")
    J = np.asarray(J, dtype=float)
    return np.vstack([np.column_stack([J, column]), row])


def solve(A, b):
    """Solve the (dense or sparse) bordered system ``A x = b``."""
    if scipy.sparse.issparse(A):
        return scipy.sparse.linalg.spsolve(A.tocsc(), b)
    with warnings.catch_warnings():
        # near-singular bordered systems are handled by the caller (SVD fall-back, guards)
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        return scipy.linalg.solve(A, b, check_finite=False)


class LocateError(Exception):
    """A correction inside the location of a special point failed."""


@dataclass
class Point:
    """An accepted or trial point: ``z = (x, λ)``, unit tangent, test-function values, Newton steps."""

    z: np.ndarray
    t: np.ndarray
    values: dict
    n_iter: int

    @property
    def lam(self):
        return float(self.z[-1])

