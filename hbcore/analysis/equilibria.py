"""Layer: analysis.  Equilibria of autonomous systems, their linearisation and Hopf points.

A limit cycle is born where a complex pair of eigenvalues of the linearisation about an
equilibrium crosses the imaginary axis: :func:`find_hopf` follows the equilibria over a parameter
and locates the crossings (:class:`HopfPoint`); :func:`hbcore.hopf_cycle` starts the cycle there
(:mod:`hbcore.analysis.limitcycle`, which also starts a cycle from an unstable focus).
"""

from dataclasses import dataclass

import numpy as np

from .. import _validate
from ..errors import DeclarationError
from ..newton import Newton, newton as _newton
from ..system import System

__all__ = ["HopfPoint", "find_hopf", "check_autonomous", "parameter_family", "static_forces", "equilibrium",
           "linearisation", "critical_eigenvalue"]


def check_autonomous(system, caller="limit_cycle"):
    """Raise when ``system`` depends explicitly on time (it is then a forced system)."""
    if not isinstance(system, System):
        raise TypeError(f"`system` must be an hbcore.System, got {type(system).__name__}.")
    forced = [f"{kind} {k}·Ω" for kind in ("sin", "cos") for k, amp in system.forcing[kind].items() if np.any(amp)]
    if forced:
        raise DeclarationError(
            f"`system` has harmonic forcing ({', '.join(map(str, forced))}): a forced system has the frequency "
            f"of its forcing; solve it with hbcore.solve(system, omega). {caller} needs forcing=None "
            "(a constant load 'const' is allowed)."
        )
    for i, e in enumerate(system.nonlinearities):
        tv = getattr(e, "time_varying", None)
        if tv is None or tv:
            what = "depends on the load phase `phi`" if tv else "does not declare `time_varying = False`"
            raise DeclarationError(
                f"`nonlinearities[{i}]` ({e!r}) {what}: a time-varying coefficient makes the system forced "
                f"at the load's frequency (solve it with hbcore.solve); {caller} needs autonomous laws."
            )


def parameter_family(system, parameter):
    """``λ -> System`` for ``parameter`` (None, a Nonlinearity parameter name or a callable)."""
    if parameter is None:
        return None
    if callable(parameter) and not isinstance(parameter, str):
        return parameter
    owners = [i for i, e in enumerate(system.nonlinearities) if parameter in getattr(e, "params", {})]
    if not owners:
        names = sorted({k for e in system.nonlinearities for k in getattr(e, "params", {})})
        raise ValueError(
            f"`parameter` must be a parameter of the nonlinearities {names} or a callable λ -> System, "
            f"got {parameter!r}."
        )

    def family(lam):
        els = list(system.nonlinearities)
        for i in owners:
            els[i] = els[i].with_params(**{parameter: lam})
        return system.replace(nonlinearities=tuple(els))

    return family


def static_forces(system, q):
    """Static residual ``K q + Σ w f(wᵀq, 0) − p₀`` and the tangent matrices ``(K_t, C_t)`` (the
    element forces from the one element assembly, :func:`hbcore.orbit.assembly.sampled_forces`)."""
    from ..elements import SampleGrid
    from ..orbit.assembly import element_entries, sampled_forces

    s = system.dense()
    K = np.asarray(s.stiffness, dtype=float)
    C = np.asarray(s.damping, dtype=float)
    q = np.asarray(q, dtype=float)
    f, kx, kv = sampled_forces(element_entries(system.nonlinearities, q.size), q[:, None], np.zeros((q.size, 1)),
                               SampleGrid(np.zeros(1), 1.0))
    return K @ q - system.forcing["const"] + f[:, 0], K + kx[0], C + kv[0]


def equilibrium(system, q0, opts):
    """Newton (options ``opts``) on the static residual from ``q0``: a :class:`~hbcore.NewtonResult`."""
    def fun(q):
        return static_forces(system, q)[0]

    def jac(q):
        return static_forces(system, q)[1]

    return _newton(fun, q0, jac=jac, options=opts)


def linearisation(system, q):
    """The first-order system matrix ``[[0, I], [−M⁻¹K_t, −M⁻¹C_t]]`` about ``q``, shape (2n, 2n)."""
    _, Kt, Ct = static_forces(system, q)
    M = np.asarray(system.dense().mass, dtype=float)
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ Kt, -Minv @ Ct]])


def critical_eigenvalue(system, q):
    """Largest real part among the complex eigenvalues of the linearisation, and the eigenpair."""
    lam, vec = np.linalg.eig(linearisation(system, q))
    cplx = np.nonzero(np.abs(lam.imag) > 1e-9 * max(1.0, np.max(np.abs(lam))))[0]
    if cplx.size == 0:
        return -np.inf, None, None
    k = cplx[np.argmax(lam[cplx].real)]
    return float(lam[k].real), lam[k], vec[:, k]


@dataclass(frozen=True)
class HopfPoint:
    """A Hopf point on a branch of equilibria.

    Attributes
    ----------
    lam : float
        Parameter value at which a complex pair of eigenvalues of the linearisation crosses the
        imaginary axis.
    omega : float
        ``|Im|`` of that pair: the frequency of the cycle born there.
    equilibrium : ndarray, shape (n_dof,)
    eigenvector : ndarray of complex, shape (n_dof,)
        Displacement part of the critical eigenvector, scaled so that its largest component is 1
        (real): the cycle starts as ``q* + ε Re(v e^{iωτ})``.
    direction : float
        ``d Re(s)/dλ`` at the crossing (its sign says on which side the equilibrium is unstable).
    """

    lam: float
    omega: float
    equilibrium: np.ndarray
    eigenvector: np.ndarray
    direction: float


def find_hopf(system, span, parameter, *, n_points=41, q0=None, newton=None):
    """Hopf points of the equilibria of ``system`` for λ in ``span``.

    The equilibrium ``K q + Σ w f(wᵀq, 0) = p₀`` is followed on ``n_points`` values of λ
    (Newton warm-started from the previous one); a sign change of the largest real part among the
    complex eigenvalues of the linearisation ``[[0, I], [−M⁻¹K_t, −M⁻¹C_t]]`` brackets a Hopf point,
    located by Brent's method.

    Parameters
    ----------
    system : System
        Autonomous (see :func:`limit_cycle`).
    span : (float, float)
    parameter : str or callable
        A parameter name of the nonlinearities or a callable ``λ -> System``.
    n_points : int
    q0 : array_like, shape (n_dof,), optional
        Guess of the equilibrium at ``span[0]`` (default zeros).
    newton : Newton, optional

    Returns
    -------
    tuple of HopfPoint
    """
    import scipy.optimize

    check_autonomous(system, "find_hopf")
    family = parameter_family(system, parameter)
    if family is None:
        raise ValueError("`parameter` is required (a parameter name or a callable λ -> System).")
    lo, hi = (_validate.finite_float("span[0]", span[0]), _validate.finite_float("span[1]", span[1]))
    n_points = _validate.positive_int("n_points", n_points, minimum=2)
    opts = Newton(ftol=1e-12) if newton is None else newton
    q = np.zeros(system.n_dof) if q0 is None else _validate.finite_array("q0", q0, shape=(system.n_dof,))
    lams = np.linspace(lo, hi, n_points)
    eqs, gs = [], []
    for lam in lams:
        res = equilibrium(family(lam), q, opts)
        if not res.success:
            raise RuntimeError(f"the equilibrium could not be followed at λ = {lam:.6g}: {res.message}")
        q = res.x
        eqs.append(q)
        gs.append(critical_eigenvalue(family(lam), q)[0])
    out = []
    for k in range(n_points - 1):
        if not (np.isfinite(gs[k]) and np.isfinite(gs[k + 1])) or gs[k] * gs[k + 1] > 0 or gs[k] == gs[k + 1]:
            continue
        if gs[k] == 0.0 and k > 0:  # a crossing exactly on a grid value: counted by interval k-1
            continue

        def g(lam, k=k):
            sysl = family(lam)
            return critical_eigenvalue(sysl, equilibrium(sysl, eqs[k], opts).x)[0]

        lam_h = scipy.optimize.brentq(g, lams[k], lams[k + 1], xtol=1e-13, rtol=1e-13)
        sysl = family(lam_h)
        qh = equilibrium(sysl, eqs[k], opts).x
        _, s, vec = critical_eigenvalue(sysl, qh)
        v = vec[: system.n_dof]
        v = v / v[np.argmax(np.abs(v))]
        h = 1e-6 * max(1.0, abs(lam_h))
        slope = (g(lam_h + h) - g(lam_h - h)) / (2 * h)
        out.append(HopfPoint(lam=float(lam_h), omega=float(abs(s.imag)), equilibrium=qh,
                             eigenvector=v if s.imag > 0 else np.conj(v), direction=float(slope)))
    return tuple(out)
