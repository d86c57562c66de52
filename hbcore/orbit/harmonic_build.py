"""Layer: orbit.  How an :class:`~hbcore.orbit.harmonic.HBProblem` is built: its set-up checks and
the structure a problem of another system shares with it (:meth:`Construction.for_system`).

A mixin of ``HBProblem`` (the state it uses is the problem's): the forcing's columns in the
coefficients, the sparse/dense choice, the memory guards, and ``for_system``, the problem of
another system built on this one's structure (what the problems of a family ``λ -> System``
are built by, :class:`hbcore.orbit.family.SystemProblems`).
"""

import functools

import numpy as np
import scipy.sparse

from .. import _memory
from ..errors import DeclarationError
from ..fourier import AFT_BYTES_PER_SAMPLE
from .assembly import needs_balance

__all__ = ["Construction", "basis_operators"]


@functools.lru_cache(maxsize=32)
def basis_operators(basis):
    """``(D, phases·ν)`` of ``basis``, built once per process and shared read-only by every
    problem on an equal basis (a sweep or a continuation builds its problems per call).

    ``D`` is the derivative matrix as CSR (the dense (n_coef, n_coef) one costs 35 ms at
    Nh = 1000; scipy's CSR constructor ~55 µs at any size, a fifth of a problem's set-up at
    Nh = 10), ``phases·ν`` the response phases times ν (the AFT sample times are these over Ω,
    :meth:`FourierBasis.time_samples`).  Both depend on the basis's harmonics, sub-harmonic index
    and sample count, which its equality compares.
    """
    o = basis.orders
    D = scipy.sparse.csr_matrix(
        (np.concatenate([-o, o]), (np.concatenate([basis.sin_index, basis.cos_index]),
                                   np.concatenate([basis.cos_index, basis.sin_index]))),
        shape=(basis.n_coef, basis.n_coef))
    phases_nu = basis.phases() * basis.subharmonic
    phases_nu.setflags(write=False)
    return D, phases_nu


class Construction:
    """Set-up parts of :class:`~hbcore.orbit.harmonic.HBProblem` (module docstring)."""

    #: the class whose construction shares structure (HBProblem; a subclass builds its own)
    _structure_type = None

    def for_system(self, system, basis=None):
        """The problem of ``system`` on this problem's basis, built on this problem's structure.

        What depends only on the structure is taken from this problem where it is the same: the
        derivative matrix of the basis; the Kronecker pattern of the linear part and its index
        maps (the same non-zero patterns of ``M``, ``C``, ``K``; their values too, when the
        matrices are equal); the forcing's columns (the same harmonics); the element plans,
        sample count and checks (the same element objects, none with a balance force, whose
        columns follow the matrices).  Everything else is built as ``type(self)(system, basis)``
        builds it, and the result is that problem bit for bit; a system of another structure is
        built from scratch.  For a family of systems ``λ ->
        System`` (:class:`hbcore.orbit.family.SystemProblems`): the problems at neighbouring λ
        cost their values, not their structure.

        Parameters
        ----------
        system : System
        basis : FourierBasis or None
            Default: the basis this problem was given (before any enlargement for its laws).

        Returns
        -------
        HBProblem
            Of the same type and options as this one.
        """
        basis = self._given_basis if basis is None else basis
        if type(self) is not self._structure_type:  # (a subclass builds its own structure)
            return type(self)(system, basis, **self._init_options())
        new = object.__new__(type(self))
        new._template = self
        try:
            new.__init__(system, basis, **self._init_options())
        finally:
            del new._template  # no chain of templates kept alive
        return new

    @staticmethod
    def _forcing_columns(system, basis):
        """``[(kind, order, column)]`` of the forcing's harmonics in a DOF's coefficients (checked)."""
        nu = basis.subharmonic
        out = []
        for kind, offset in (("sin", -1), ("cos", 0)):
            for order in system.forcing[kind]:
                if isinstance(order, tuple):
                    raise DeclarationError(
                        f"forcing {kind} key {order} is a two-frequency (torus) key; solve such a system with "
                        "hbcore.solve_quasiperiodic(system, (omega1, omega2), basis)."
                    )
                n = order * nu
                if n.denominator != 1 or n > basis.n_freq:
                    raise DeclarationError(
                        f"forcing {kind} at {order}·Ω is not among the harmonics n/{nu}·Ω, n = 1..{basis.n_freq}, "
                        "of the basis; raise `subharmonic` or `n_harmonics`."
                    )
                out.append((kind, order, 2 * int(n) + offset))
        return tuple(out)

    def _choose_sparse(self, system, W):
        """Sparse assembly iff the assembled Jacobian is large and sparse enough (class docstring)."""
        n = self.n_unknowns
        if n < self.SPARSE_MIN_UNKNOWNS:
            return False
        nc = self.n_coef
        lin = None
        for m in (system.stiffness, system.damping, system.mass):
            pat = scipy.sparse.csr_matrix(m) != 0
            lin = pat if lin is None else (lin + pat)
        # per DOF pair of the linear part: at most 3 entries per row (I, D and D² patterns)
        nnz = 3.0 * nc * lin.nnz
        for e, w in zip(self.elements, W):
            s = np.count_nonzero(w)
            cols = s
            if needs_balance(e):
                coupled = np.asarray(abs(scipy.sparse.csr_matrix(w[None, :]) @ lin).todense()).ravel() != 0
                coupled[np.nonzero(w)[0]] = True
                cols = max(int(coupled.sum()), 1) if np.any(coupled) else system.n_dof
            nnz += float(s) * cols * nc * nc
        return nnz <= self.SPARSE_DENSITY * float(n) * n

    def _check_sample_memory(self):
        # the basis checked one element's samples; every element and every DOF's states count
        k, n_el = self.basis.n_samples, max(1, len(self.elements))
        _memory.require(
            (AFT_BYTES_PER_SAMPLE * n_el + 4 * 8.0 * self.n_dof) * k,
            f"`n_samples` = {k} with {len(self.elements)} elements on n_dof = {self.n_dof}: their AFT samples "
            f"({AFT_BYTES_PER_SAMPLE} bytes a sample and element, 32 a sample and DOF)",
            "use fewer samples (the default n_samples is enough for smooth laws) or fewer elements.",
        )

    def _check_dense_memory(self):
        n = self.n_unknowns
        # the Kronecker factors K, C, M, the cached linear Jacobian, the Jacobian and its LU
        _memory.require(
            6 * 8.0 * n * n,
            f"`basis` with n_harmonics = {self.basis.n_harmonics} (n_coef = {self.n_coef}) on a system of "
            f"n_dof = {self.n_dof} gives {n} unknowns; its dense Jacobian ({n}² doubles, 6 copies)",
            "use fewer harmonics, `sparse=True` for a sparse system, or hbcore.CondensedProblem "
            "(condense=True) when few DOFs are nonlinear.",
        )

