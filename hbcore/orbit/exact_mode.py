"""Layer: orbit.  The exact EPMC orbit of a harmonic-balance mode point (``refine`` of a mode).

A nonlinear-mode point of harmonic balance (:class:`hbcore.results.ModeSolution`: ω, ξ, the
modal amplitude ``a`` and the free system) seeds the shooting problem of
:mod:`hbcore.orbit.mode_shooting`; :func:`refine_mode` solves it by :func:`hbcore.newton` at the
same ``a`` (measured on the exact orbit, all harmonics or the first, as the seed's definition)
and returns a ``ModeSolution`` whose ω, ξ and every measure are the exact orbit's.

The time origin: a free orbit has none of its own.  The seed's orbit is integrated once; the
section ``nᵀ(y0 − y*) = 0`` passes through its state ``y*`` midway between the two switching
events furthest apart (so that no switch sits at τ = 0, where the period map has a kink), ``n``
the flow's direction there.  The refined orbit starts on that section: its coefficients are
those of its own time origin, not of the seed's.
"""

import time
from dataclasses import replace

import numpy as np

from .. import _validate
from ..fourier import FourierBasis
from ..newton import Newton, newton as _newton
from .exact import checked_budget, register_refiner, seed_state
from .flow import BudgetError, ZenoError
from .harmonic import HBProblem
from .mode_shooting import ModeShooting, mode_shooting_problem
from .shooting import orbit_multipliers

__all__ = ["refine_curve", "refine_mode", "section_start"]


def section_start(flow, y0):
    """``(τ*, y*, n)``: the seed's state midway in the longest interval without a switch, and the
    section normal there (``(ω q', q'')``, the flow's direction in units of ``q'``).

    Parameters
    ----------
    flow : PeriodFlow
        At the seed's ω and ξ.
    y0 : ndarray, shape (dim,)
        The seed's state at τ = 0.
    """
    rec = flow.run(y0, variational=False, record=True)
    T = flow.h.period
    times = sorted(float(e["time"]) % T for e in rec["events"])
    if times:
        gaps = np.diff(np.concatenate([times, [times[0] + T]]))
        k = int(np.argmax(gaps))
        tau = (times[k] + 0.5 * gaps[k]) % T
    else:
        tau = 0.0
    y = flow.sample(rec["segments"], np.array([tau]))[:, 0]
    seg = [s for s in rec["segments"] if s.t0 <= tau <= s.t1]
    F = flow.h.field(tau, y, seg[0].modes if seg else rec["modes0"])
    n = flow.h.n
    normal = np.concatenate([flow.h.omega * F[:n], F[n:2 * n]])
    return tau, y, normal / max(float(np.max(np.abs(normal))), 1e-300)


def refine_mode(solution, *, tol=1e-10, rtol=1e-10, atol=1e-12, n_harmonics=None, max_iter=20, max_events=2000,
                stability_tol=1e-6, max_periods=500, max_time=None):
    """The exact EPMC orbit of a harmonic-balance mode point, at the point's modal amplitude.

    Parameters
    ----------
    solution : ModeSolution
        A converged point of :func:`hbcore.nonlinear_mode` (its ``free_system``, ``omega``,
        ``damping_ratio``, ``modal_amplitude``, ``amplitude_definition``).
    tol, rtol, atol, n_harmonics, max_iter, max_events, stability_tol, max_periods, max_time
        As :func:`hbcore.refine`; ``tol`` bounds every equation (closure, phase, amplitude)
        over ``1 + ‖y0‖∞``.

    Returns
    -------
    ModeSolution
        ``omega``, ``damping_ratio``, ``modal_amplitude`` (measured on the exact orbit),
        ``coefficients`` (the exact orbit's harmonics by quadrature, its own time origin),
        ``orbit``, ``multipliers`` (of the orbit of ``C − 2ξωM``: one is 1, the phase),
        ``events``, ``stick_fraction``; ``rms``, ``rms_ac``, ``time_series`` ... the exact
        orbit's; ``problem`` the HB problem of the system at the exact ``C − 2ξωM``.  Status
        ``'CONVERGED'``, ``'ZENO'``, ``'BUDGET'`` or Newton's failure status.
    """
    if not solution.success:
        raise ValueError(
            f"`solution` did not converge (status {solution.status}: {solution.message}); refine needs a "
            "converged harmonic-balance mode point."
        )
    tol, max_iter, max_periods, max_time = checked_budget(tol, max_iter, max_periods, max_time)
    t_start = time.perf_counter()
    free = solution.free_system
    basis = solution.basis
    H = basis.n_harmonics if n_harmonics is None else _validate.positive_int("n_harmonics", n_harmonics)
    out_basis = basis if H == basis.n_harmonics else FourierBasis(H, basis.subharmonic)
    # (ω, ξ) and (−ω, −ξ) are the same orbit (time reversed: only ξω enters the equations); the
    # exact orbit is returned with ω > 0
    omega0 = abs(float(solution.omega))
    xi0 = float(solution.damping_ratio) * (1.0 if solution.omega > 0 else -1.0)
    budget = (max_periods, None if max_time is None else time.monotonic() + max_time)
    sh = ModeShooting(free, subharmonic=basis.subharmonic, rtol=rtol, atol=atol, max_events=max_events,
                      budget=budget)
    n_iter, norms = 0, []
    try:
        seed_flow = sh.flow(omega0, 2.0 * xi0 * omega0)
        seed_flow.budget = budget
        _, ystar, normal = section_start(seed_flow, seed_state(solution, seed_flow.h))
        problem = mode_shooting_problem(sh, ystar, normal, float(solution.modal_amplitude),
                                        definition=solution.amplitude_definition)
        scale = 1.0 + float(np.max(np.abs(ystar)))
        x0 = np.concatenate([ystar, [omega0, xi0]])
        res = _newton(lambda x: problem.residual(x, None) / scale, x0,
                      jac=lambda x: problem.jacobian(x, None) / scale,
                      options=Newton(ftol=tol, max_iter=max_iter, xtol=1e-15))
    except ZenoError as exc:
        return replace(solution, success=False, status="ZENO", message=str(exc), time=time.perf_counter() - t_start)
    except BudgetError as exc:
        return replace(solution, success=False, status="BUDGET",
                       message=f"not refined: {exc} ({sh.n_fev} right-hand-side evaluations); raise the budget or "
                               "start from a closer harmonic-balance point", time=time.perf_counter() - t_start)
    n_iter, norms = res.n_iter, list(res.residual_norms)
    x = res.x
    d = sh.dim
    omega, xi = float(x[d]), float(x[d + 1])
    orbit = sh.orbit(x)
    amp = problem.constraints[1].measure(x)
    if res.success:
        status, message = "CONVERGED", (f"exact EPMC orbit found (event-driven shooting, ω and ξ unknown) at "
                                        f"modal amplitude {amp:.6g}")
    else:
        status = res.status.name
        message = f"mode shooting did not converge: {res.message} (|R| = {res.residual_norm:.3e})"
    converged = bool(res.success)
    mu = orbit_multipliers(orbit.monodromy)
    coef = orbit.coefficients(out_basis, omega)
    eff = sh.effective_system(omega, xi)
    return replace(
        solution, omega=omega, damping_ratio=xi, modal_amplitude=amp, coefficients=coef, basis=out_basis,
        success=converged, status=status, message=message, n_iter=int(n_iter), n_fev=int(sh.n_fev),
        n_jev=int(n_iter), residual_norms=np.asarray(norms, dtype=float), time=time.perf_counter() - t_start,
        problem=HBProblem(eff, out_basis), multipliers=mu if converged else None,
        stable=bool(np.all(np.abs(mu) <= 1.0 + stability_tol)) if converged else None,
        events=orbit.events if converged else None, stick_fraction=orbit.stick_fraction if converged else None,
        orbit=orbit, last_iterate=None,
    )


def refine_curve(curve, **options):
    """Every converged point of a :class:`~hbcore.modal.NonlinearMode` refined (:func:`refine_mode`).

    Returns
    -------
    NonlinearMode
        The same curve with ``exact`` set: a tuple with the refined ``ModeSolution`` of each
        converged point (``None`` for the others), from which ``omega_exact``,
        ``damping_ratio_exact``, ``rms_exact`` and harmonic balance's errors per point follow.
    """
    exact = tuple(refine_mode(curve.solution(i), **options) if curve.converged[i] else None
                  for i in range(curve.n_points))
    return replace(curve, exact=exact)


register_refiner("mode", refine_mode)
register_refiner("mode_curve", refine_curve)
