r"""Example hbcore model plugin: an FE substructure loaded from matrices in a ``.npz`` file.

The whole-model extension point in practice: one :class:`hbcore.Model` subclass and one hook
implementation; no core edits.  Install with ``pip install -e examples/fe_substructure_plugin``
(entry point ``hbcore: fe_substructure``), or register the module on a plugin manager::

    pm = hbcore.make_plugin_manager(plugins=[hbcore_fe_substructure])
    system = hbcore.load_model("fe_substructure", pm=pm, k3=2.0)

The shipped ``beam.npz`` is a clamped Euler-Bernoulli beam (10 Hermite elements, 20 DOFs:
transverse displacement and rotation per node; ``make_beam.py`` regenerates it)::

     ///|
     ///|==o=====o=====o= ... =====o  <- tip: cubic spring k3·u³ to ground, force F cos Ωτ
     ///|                           |
                                  /\/\  (grounded nonlinear spring)
                                  ////

File format (all arrays; CSR triplets keep large models sparse):

* ``M_data, M_indices, M_indptr, M_shape`` and the same for ``K`` (required), ``C`` (optional;
  default Rayleigh damping ``alpha·M + beta·K``), or dense arrays ``M``, ``K``, ``C``;
* ``tip_dof`` (optional): default DOF for the contact and the force.
"""

import os

import numpy as np
import scipy.linalg
import scipy.sparse

import hbcore

__all__ = ["FESubstructure", "read_matrices"]

DEFAULT_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "beam.npz")


def read_matrices(path):
    """``(M, C or None, K, meta)`` from a ``.npz`` file in the format of the module docstring."""
    with np.load(path) as data:
        files = set(data.files)
        out = {}
        for name in ("M", "C", "K"):
            if f"{name}_data" in files:
                out[name] = scipy.sparse.csr_matrix(
                    (data[f"{name}_data"], data[f"{name}_indices"], data[f"{name}_indptr"]),
                    shape=tuple(data[f"{name}_shape"]))
            elif name in files:
                out[name] = np.asarray(data[name], dtype=float)
        meta = {k: data[k].item() for k in files if k == "tip_dof"}
    missing = [k for k in ("M", "K") if k not in out]
    if missing:
        raise hbcore.DeclarationError(f"{path!r} lacks matrix/matrices {missing} (keys M_data/M_indices/... or M).")
    return out["M"], out.get("C"), out["K"], meta


class FESubstructure(hbcore.Model):
    """A linear FE substructure from a file, with a grounded cubic spring at one DOF.

    Parameters (keywords of :meth:`build`): ``path`` (default the shipped beam), ``contact_dof``
    and ``force_dof`` (default the file's ``tip_dof``), ``k3`` (cubic stiffness), ``force``
    (amplitude of ``F cos Ωτ``), ``alpha``/``beta`` (Rayleigh damping if the file has no ``C``).
    """

    name = "fe_substructure"
    parameters = {
        "path": DEFAULT_FILE,
        "contact_dof": None,
        "force_dof": None,
        "k3": hbcore.Parameter(5.0, "cubic stiffness of the grounded spring"),
        "force": hbcore.Parameter(0.02, "force amplitude F (cos Ωτ)"),
        "alpha": hbcore.Parameter(0.0, "Rayleigh mass coefficient", minimum=0.0),
        "beta": hbcore.Parameter(2e-4, "Rayleigh stiffness coefficient", minimum=0.0),
    }

    def _build(self, *, path, contact_dof, force_dof, k3, force, alpha, beta):
        M, C, K, meta = read_matrices(path)
        n = M.shape[0]
        tip = int(meta.get("tip_dof", n - 1))
        contact = tip if contact_dof is None else int(contact_dof)
        fdof = tip if force_dof is None else int(force_dof)
        for label, d in (("contact_dof", contact), ("force_dof", fdof)):
            if not 0 <= d < n:
                raise hbcore.DeclarationError(f"`{label}` must be in [0, {n - 1}], got {d}.")
        if C is None:
            C = alpha * M + beta * K
        w = np.zeros(n)
        w[contact] = 1.0
        F = np.zeros(n)
        F[fdof] = force
        spring = hbcore.Nonlinearity("k3*x**3", params={"k3": k3}, direction=w, name="tip_spring")
        return hbcore.System(M, C, K, forcing={"cos": {1: F}}, nonlinearities=[spring],
                             name=f"fe_substructure({os.path.basename(path)})")

    def info(self, path=DEFAULT_FILE):
        """``{'n_dof': ..., 'tip_dof': ...}`` of a file."""
        M, _, _, meta = read_matrices(path)
        return {"n_dof": M.shape[0], **meta}

    def first_frequency(self, path=DEFAULT_FILE):
        """Lowest undamped natural frequency of the linear substructure."""
        M, _, K, _ = read_matrices(path)
        Md = M.toarray() if scipy.sparse.issparse(M) else M
        Kd = K.toarray() if scipy.sparse.issparse(K) else K
        return float(np.sqrt(scipy.linalg.eigh(Kd, Md, eigvals_only=True, subset_by_index=[0, 0])[0]))


@hbcore.hookimpl
def hbcore_register_models():
    return {FESubstructure.name: FESubstructure()}
