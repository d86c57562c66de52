"""Write ``hbcore_fe_substructure/beam.npz``: a cantilever Euler-Bernoulli beam (Hermite elements).

Run from this directory: ``python make_beam.py [n_elements]``.  The file holds CSR triplets of the
mass and stiffness matrices (clamped DOFs removed) and the index of the tip displacement DOF, the
format :class:`hbcore_fe_substructure.FESubstructure` reads (see its docstring).
"""
import os
import sys

import numpy as np
import scipy.sparse


def beam(n_el, length=1.0, EI=1.0, rho_a=1.0):
    h = length / n_el
    ke = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                               [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    me = rho_a * h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                     [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    n = 2 * (n_el + 1)
    K = np.zeros((n, n))
    M = np.zeros((n, n))
    for e in range(n_el):
        idx = slice(2 * e, 2 * e + 4)
        K[idx, idx] += ke
        M[idx, idx] += me
    free = slice(2, n)  # clamp node 0 (displacement and rotation)
    return scipy.sparse.csr_matrix(M[free, free]), scipy.sparse.csr_matrix(K[free, free])


def save(path, M, K, tip_dof):
    tmp = path + ".tmp.npz"
    out = {"tip_dof": np.array(tip_dof)}
    for name, A in (("M", M), ("K", K)):
        out.update({f"{name}_data": A.data, f"{name}_indices": A.indices, f"{name}_indptr": A.indptr,
                    f"{name}_shape": np.array(A.shape)})
    np.savez(tmp, **out)
    os.replace(tmp, path)


if __name__ == "__main__":
    n_el = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    M, K = beam(n_el)
    here = os.path.dirname(os.path.abspath(__file__))
    save(os.path.join(here, "hbcore_fe_substructure", "beam.npz"), M, K, tip_dof=M.shape[0] - 2)
