"""Layer: application.  Canonical multi-DOF systems and the whole-model extension point.

Stage 1 helpers: each model builds a :class:`~hbcore.System` (the declaration) from a few named
parameters.  Plugins that bring whole models (an FE substructure read from a file, a drivetrain)
subclass :class:`Model` and return instances from the ``hbcore_register_models`` hook; users get
them by name with :func:`load_model`.

Built-in models (registered through this module, a built-in plugin):

* ``linear_chain`` — :func:`linear_chain`, the linear reference (closed-form FRF);
* ``duffing_chain`` — :func:`duffing_chain`, springs in a chain with cubic stiffness on some;
* ``driveline_2dof`` — :func:`driveline_2dof`, two inertias coupled by a dry-friction clutch under
  a harmonically varying normal load.
"""

import abc

import numpy as np
import scipy.sparse

from .elements import Element, Nonlinearity
from .errors import DeclarationError
from .hookspecs import hookimpl
from .scenes import Parameter
from .system import System

__all__ = ["Model", "LinearChain", "DuffingChain", "Driveline2DOF", "linear_chain", "duffing_chain",
           "driveline_2dof", "load_model", "chain_matrices"]


class Model(abc.ABC):
    """Base class of a whole model: named parameters in, a :class:`~hbcore.System` out.

    Contract for implementers:

    1. Set the class attribute ``name`` (an identifier; the registry name).
    2. Set ``parameters``: ``dict`` name -> :class:`~hbcore.Parameter` (validated, with help text)
       or a plain default value (passed through unchecked, e.g. an element factory).  These are
       the only keywords :meth:`build` accepts.
    3. Implement :meth:`_build` ``(**params) -> System``; it receives every parameter, defaults
       filled in and validated, and does the physics only.  Put an ASCII diagram of the model
       and the meaning of its DOFs in the class docstring.
    4. Return instances (or the class) from the ``hbcore_register_models`` hook, e.g.
       ``return {"my_model": MyModel()}``; instances are callables ``model(**params) -> System``.
    5. Optionally override :meth:`nonlinear_coordinates` (labels of the elements' local
       coordinates) and :meth:`dof_labels`, used in tables and plots.
    """

    name = None
    parameters = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if not isinstance(cls.parameters, dict):
            raise TypeError(f"{cls.__name__}.parameters must be a dict name -> Parameter or default.")

    def defaults(self):
        """``{name: default}`` of all parameters."""
        return {k: (p.default if isinstance(p, Parameter) else p) for k, p in self.parameters.items()}

    def build(self, **params):
        """Validate ``params`` against :attr:`parameters`, fill in defaults, build the system.

        Raises
        ------
        DeclarationError
            For an unknown parameter (the allowed names are listed) or an invalid value.
        """
        unknown = sorted(set(params) - set(self.parameters))
        if unknown:
            raise DeclarationError(
                f"model {self.name!r}: unknown parameter(s) {unknown}; allowed are {sorted(self.parameters)}."
            )
        values = self.defaults()
        for key, value in params.items():
            spec = self.parameters[key]
            if isinstance(spec, Parameter):
                try:
                    value = spec.convert(key, value)
                except ValueError as exc:
                    raise DeclarationError(f"model {self.name!r}: {exc}") from None
            values[key] = value
        system = self._build(**values)
        if not isinstance(system, System):
            raise TypeError(f"{type(self).__name__}._build must return an hbcore.System, got {type(system).__name__}.")
        return system

    __call__ = build

    @abc.abstractmethod
    def _build(self, **params):
        """Build the system from validated parameters (see the class contract)."""

    def dof_labels(self, system):
        """Labels of the DOFs (default ``q0, q1, ...``)."""
        return [f"q{i}" for i in range(system.n_dof)]

    def nonlinear_coordinates(self, system):
        """Labels of the elements' local coordinates (default their names)."""
        return [e.name or f"w{i}ᵀq" for i, e in enumerate(system.nonlinearities)]

    def __repr__(self):
        return f"<{type(self).__name__} {self.name!r}: parameters {sorted(self.parameters)}>"


def load_model(name, *, pm=None, **params):
    """Build a registered model by name: ``load_model("driveline_2dof", beta=0.5)``.

    Parameters
    ----------
    name : str
        A name of the ``models`` registry (:func:`hbcore.get_registry`).
    pm : pluggy.PluginManager, optional
    **params
        Model parameters.

    Returns
    -------
    System
    """
    from .plugins import get_registry

    registry = get_registry("models", pm)
    if name not in registry:
        raise DeclarationError(f"`name` must be one of the registered models {sorted(registry)}, got {name!r}.")
    factory = registry[name]
    if isinstance(factory, type) and issubclass(factory, Model):
        factory = factory()
    return factory(**params)


# --------------------------------------------------------------------------------------------
# chains
# --------------------------------------------------------------------------------------------


def chain_matrices(n_dof, *, mass=1.0, stiffness=1.0, damping=0.02, grounded="left", sparse=True):
    """``M, C, K`` of a spring-mass chain (springs ``j = 0..n-1``; spring 0 to the ground).

    ``grounded='left'``: fixed-free; ``'both'`` adds a spring from the last mass to the ground.
    Returns CSR matrices when ``sparse`` (tridiagonal), else ndarrays.
    """
    n = int(n_dof)
    if n < 1:
        raise DeclarationError(f"`n_dof` must be >= 1, got {n_dof!r}.")
    if grounded not in ("left", "both"):
        raise DeclarationError(f"`grounded` must be one of ['both', 'left'], got {grounded!r}.")
    k = np.full(n + 1, float(stiffness))
    if grounded == "left":
        k[n] = 0.0
    main = k[:n] + k[1:]
    off = -k[1:n]
    K = scipy.sparse.diags([off, main, off], [-1, 0, 1], shape=(n, n), format="csr")
    M = scipy.sparse.identity(n, format="csr") * float(mass)
    C = K * (float(damping) / float(stiffness)) if stiffness else K * 0.0  # stiffness-proportional
    if not sparse:
        return M.toarray(), C.toarray(), K.toarray()
    return M, C, K


def _spring_direction(n, j):
    w = np.zeros(n)
    w[j] = 1.0
    if j > 0:
        w[j - 1] = -1.0
    return w


def _chain_parameters(*, n_dof, force, stiffness, **laws):
    """The parameters of a chain model in the order ``--help`` lists them: the chain's, the
    nonlinear laws' (``laws``, name -> Parameter), then the forcing's."""
    return {
        "n_dof": Parameter(n_dof, "number of masses", kind="int", minimum=1, maximum=100_000),
        "mass": Parameter(1.0, "mass of each DOF", minimum=0.0, strict_minimum=True),
        "stiffness": Parameter(1.0, stiffness, minimum=0.0, strict_minimum=True),
        "damping": Parameter(0.02, "damper parallel to each spring", minimum=0.0),
        **laws,
        "force": Parameter(force, "forcing amplitude (cos Ωτ)"),
        "forcing_dof": Parameter(0, "forced DOF", kind="int", minimum=0),
        "sparse": Parameter(True, "store M, C, K as CSR", kind="bool"),
    }


def _chain_forcing(n_dof, forcing_dof, force):
    """``forcing=`` of a chain forced by ``force·cos Ωτ`` at DOF ``forcing_dof``."""
    if forcing_dof >= n_dof:
        raise DeclarationError(f"`forcing_dof` must be < n_dof = {n_dof}, got {forcing_dof}.")
    F = np.zeros(n_dof)
    F[forcing_dof] = force
    return {"cos": {1: F}}


class LinearChain(Model):
    """Linear chain of ``n_dof`` equal masses, fixed at the left, forced at one DOF.

    ::

        ground |--k--[m]--k--[m]--k-- ... --k--[m]   (stiffness-proportional damping C = (c/k) K)
                     q0       q1               q_{n-1}
                     ^ F cos(Ωτ) on `forcing_dof`
    """

    name = "linear_chain"
    parameters = _chain_parameters(n_dof=5, force=1.0, stiffness="stiffness of each spring")

    def _build(self, *, n_dof, mass, stiffness, damping, force, forcing_dof, sparse):
        M, C, K = chain_matrices(n_dof, mass=mass, stiffness=stiffness, damping=damping, sparse=sparse)
        forcing = _chain_forcing(n_dof, forcing_dof, force)
        return System(M, C, K, forcing=forcing, name=f"linear_chain_{n_dof}")


class DuffingChain(Model):
    """Chain of Duffing oscillators: springs ``j`` in ``cubic_springs`` add ``k3·x_j³``.

    ::

        ground |--s0--[m]--s1--[m]--s2-- ... --[m]
                      q0        q1              q_{n-1}

    Spring ``s_j`` stretches by ``x_j = q_j − q_{j−1}`` (``x_0 = q_0``): its cubic element has
    direction ``w = e_j − e_{j−1}``, so the nonlinear coordinates are relative displacements.
    ``cubic_springs=None`` makes every spring a Duffing spring; a few indices give a large linear
    chain with few nonlinear coordinates (the case :class:`hbcore.CondensedProblem` is for).
    """

    name = "duffing_chain"
    parameters = _chain_parameters(
        n_dof=3, force=0.1, stiffness="linear stiffness of each spring",
        k3=Parameter(0.1, "cubic stiffness of the Duffing springs"),
        cubic_springs=Parameter(None, "indices of the Duffing springs (default all)", kind="ints", minimum=0),
    )

    def _build(self, *, n_dof, mass, stiffness, damping, k3, cubic_springs, force, forcing_dof, sparse):
        M, C, K = chain_matrices(n_dof, mass=mass, stiffness=stiffness, damping=damping, sparse=sparse)
        springs = range(n_dof) if cubic_springs is None else cubic_springs
        els = []
        for j in springs:
            if not 0 <= j < n_dof:
                raise DeclarationError(f"`cubic_springs` entries must be in [0, {n_dof - 1}], got {j}.")
            els.append(Nonlinearity("k3*x**3", params={"k3": k3}, direction=_spring_direction(n_dof, j),
                                    name=f"cubic_spring_{j}"))
        forcing = _chain_forcing(n_dof, forcing_dof, force)
        return System(M, C, K, forcing=forcing, nonlinearities=els, name=f"duffing_chain_{n_dof}")


class Driveline2DOF(Model):
    """Two-inertia torsional driveline with a dry-friction clutch under a varying normal load.

    ::

           T_p sin(Ωτ)               clutch: T_f = μ N(τ) sgn(θ1' − θ2')
               │                         ║
        ┌──────▼──────┐             ┌────╨────────┐
        │  J1  (θ1)   ├────║▌▐║─────┤  J2  (θ2)   ├──/\\/\\── ground   (k2, c2)
        └──────┬──────┘             └─────────────┘
             /\\/\\  (k1, c1)
             ground

        J1 θ1'' + c1 θ1' + k1 θ1 + T_f = T_p sin(Ωτ)
        J2 θ2'' + c2 θ2' + k2 θ2 − T_f = 0
        μ N(τ) = F0 (1 + β cos(Ωτ/κ))          (F0 = μ N0; β < 1 keeps N > 0)

    Dimensionless (time scaled by ``sqrt(k1/J1)``), in the spirit of the companion 2-DOF study
    of the paper's authors (a dry-friction path transmitting torque between two inertias, with a
    time-varying normal load).  The clutch acts on the *relative* coordinate
    ``θ1 − θ2`` (direction ``w = [1, −1]``): the same element as a grounded friction damper,
    only ``w`` differs.  The first inertia is grounded through ``k1`` (engine mount / flywheel
    stiffness) so that the static problem is well posed and condensation applies.

    ``friction`` selects the law: ``'tanh'`` (smooth, ``F(τ)·tanh(v/eps)``, usable by
    :func:`hbcore.simulate`) or a callable ``friction(limit, direction, kappa) -> Element`` for an
    exact (DLFT, ``uses_balance_force``) law, ``limit`` being the Fourier coefficients
    ``[F0, 0, F0 β]`` of ``μN`` in the layout of Eq. (3a) (load phase ``Ωτ/κ``).
    """

    name = "driveline_2dof"
    parameters = {
        "J1": Parameter(1.0, "first inertia", minimum=0.0, strict_minimum=True),
        "J2": Parameter(0.5, "second inertia", minimum=0.0, strict_minimum=True),
        "k1": Parameter(1.0, "grounding stiffness of J1", minimum=0.0),
        "k2": Parameter(2.0, "shaft stiffness of J2 to ground", minimum=0.0),
        "c1": Parameter(0.05, "viscous damping of J1", minimum=0.0),
        "c2": Parameter(0.05, "viscous damping of J2", minimum=0.0),
        "Tp": Parameter(1.0, "amplitude of the input torque T_p sin Ωτ"),
        "F0": Parameter(0.3, "mean friction limit μ N0", minimum=0.0),
        "beta": Parameter(0.5, "relative normal-load variation β", minimum=0.0),
        "kappa": Parameter(1, "load index κ (load period 2πκ/Ω)", kind="int", minimum=1, maximum=100),
        "eps": Parameter(1e-3, "tanh regularisation velocity (friction='tanh')", minimum=0.0, strict_minimum=True),
        "friction": "tanh",
    }

    def _build(self, *, J1, J2, k1, k2, c1, c2, Tp, F0, beta, kappa, eps, friction):
        w = np.array([1.0, -1.0])
        limit = np.array([F0, 0.0, F0 * beta])
        if isinstance(friction, str):
            if friction != "tanh":
                raise DeclarationError(f"`friction` must be 'tanh' or a callable(limit, direction, kappa), got {friction!r}.")
            law = Nonlinearity.product(v="tanh(v/eps)", q=limit, params={"eps": eps}, kappa=kappa,
                                       direction=w, name="clutch")
        elif callable(friction):
            law = friction(limit, w, kappa)
            if not isinstance(law, Element):
                raise DeclarationError(f"`friction` must return an hbcore.Element, got {type(law).__name__}.")
        else:
            raise DeclarationError(f"`friction` must be 'tanh' or a callable(limit, direction, kappa), got {friction!r}.")
        M = np.diag([J1, J2])
        C = np.diag([c1, c2])
        K = np.diag([k1, k2])
        return System(M, C, K, forcing={"sin": {1: np.array([Tp, 0.0])}}, nonlinearities=[law],
                      name="driveline_2dof")

    def dof_labels(self, system):
        return ["theta1", "theta2"]


#: Ready-made instances (callables ``(**params) -> System``).
linear_chain = LinearChain()
duffing_chain = DuffingChain()
driveline_2dof = Driveline2DOF()


@hookimpl
def hbcore_register_models():
    return {m.name: m for m in (linear_chain, duffing_chain, driveline_2dof)}
