"""A free-running PWM carrier: the normal load at its own angular frequency ``load_omega``.

With ``load_omega`` set, the load no longer follows the forcing (``Ω/κ``): the steady state of
the oscillator is quasi-periodic with the base frequencies ``(Ω, load_omega)`` and is computed
on the torus by :func:`hbcore.quasiperiodic_response` (docs/quasiperiodic.md).  The friction
laws are unchanged: on the torus their load phase ``φ`` is the carrier's phase θ2, so the same
:class:`~.friction.ExactCoulomb` / regularised element serves both cases.

Only public hbcore names are used.
"""

import numpy as np

import hbcore

__all__ = ["torus_sweep", "DEFAULT_TORUS_HARMONICS"]

#: (N1, N2) of the torus basis: harmonics of Ω and of the carrier (a 563-coefficient basis).
DEFAULT_TORUS_HARMONICS = (10, 5)


def torus_sweep(system, omegas, load_omega, *, harmonics=DEFAULT_TORUS_HARMONICS, n_samples=64):
    """Quasi-periodic sweep over the forcing frequencies ``omegas`` with the carrier at ``load_omega``.

    Parameters
    ----------
    system : hbcore.System
        The oscillator (its load element evaluated at the carrier phase).
    omegas : array_like, shape (m,)
    load_omega : float
    harmonics : (int, int)
        ``(N1, N2)`` of :class:`hbcore.TorusBasis`.
    n_samples : int
        AFT samples per phase (``K1 = K2``); the carrier's pulse is sampled on this grid.

    Returns
    -------
    list of dict
        Per point: omega, load_omega, theta_rms, theta_rms_ac, theta_mean, converged, status,
        iterations, time_s.  A point with ``Ω = load_omega`` is not a torus: recorded unconverged
        with status ``EQUAL_FREQUENCIES``.
    """
    n1, n2 = harmonics
    K = max(int(n_samples), 4 * max(n1, n2) + 2)
    basis = hbcore.TorusBasis((n1, n2), n_samples=(K, K))
    fr = hbcore.quasiperiodic_response(system, np.asarray(omegas, dtype=float), float(load_omega), basis,
                                       newton=hbcore.Newton(max_iter=80))
    rms, rms_ac = np.atleast_1d(fr.rms), np.atleast_1d(fr.rms_ac)
    rows = []
    for i in range(len(fr)):
        rows.append(dict(omega=float(fr.omega1[i]), load_omega=float(load_omega), theta_rms=float(rms[i]),
                         theta_rms_ac=float(rms_ac[i]), theta_mean=float(fr.coefficients[i, 0, 0]),
                         converged=bool(fr.converged[i]), status=fr.status[i], iterations=int(fr.iterations[i]),
                         time_s=float(fr.times[i]), energy=float("nan")))
    return rows
