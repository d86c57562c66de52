"""Sweeps and continuation across corners of non-smooth branches (issue 23).

The reference case is a Jeffcott rotor with a radial clearance (contact plugin ``RadialRub``,
frictionless: kn = 10, gap 1, unbalance 0.1, damping c = 0.05, isotropic unit stiffness).  Its
steady states are circular whirls of radius ``r`` (exact on any Fourier basis: ``r(τ)`` is
constant, so the AFT samples no kink), with the closed form

    F(r, Ω) = r²((a(r) − Ω²)² + c²Ω²) − u² = 0,   a(r) = 1 + kn·(1 − g/r)₊.

Contact starts at ``r = g``: the branch has a corner there.  On the upper side of resonance the
no-contact branch, followed down in Ω, reaches ``r = g`` at Ω_c = 1.0418 and turns back up in Ω
as the middle (contact) branch, a corner that is a turn; the contact branch's smooth fold is at
Ω_f = 1.6534.  A quasi-static sweep up follows the contact branch to Ω_f and jumps down; a sweep
down follows the no-contact branch to Ω_c and jumps up.
"""

import importlib

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

import hbcore

hbcore_contact = pytest.importorskip("hbcore_contact")

KN, GAP, U, C = 10.0, 1.0, 0.1, 0.05
OMEGAS = np.linspace(0.5, 2.5, 201)


def rotor():
    rub = hbcore_contact.RadialRub(np.eye(2), kn=KN, gap=GAP)
    forcing = {"cos": {1: np.array([U, 0.0])}, "sin": {1: np.array([0.0, U])}}
    return hbcore.System(mass=np.eye(2), damping=C * np.eye(2), stiffness=np.eye(2), forcing=forcing,
                         nonlinearities=[rub]), rub


def F(r, om):
    a = 1.0 + KN * max(1.0 - GAP / r, 0.0)
    return r * r * ((a - om * om) ** 2 + (C * om) ** 2) - U * U


def radii(om):
    """Every whirl radius at ``om`` (closed form), ascending."""
    grid = np.concatenate([np.linspace(1e-3, GAP, 400, endpoint=False), np.geomspace(GAP, 50.0, 4000)])
    f = np.array([F(r, om) for r in grid])
    return [scipy.optimize.brentq(F, grid[k], grid[k + 1], args=(om,), xtol=1e-15, rtol=1e-15)
            for k in np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0]]


def corner_omega():
    """Ω > 1 where the no-contact radius is the gap: (1 − Ω²)² + c²Ω² = (u/g)²."""
    return float(np.sqrt(scipy.optimize.brentq(lambda w: (1 - w) ** 2 + C * C * w - (U / GAP) ** 2, 1.0, 2.0,
                                               xtol=1e-15)))


def fold_omega():
    """The contact branch's fold: the largest Ω of the branch ``Ω(r)``, g < r <= r_max, where
    ``w = Ω²`` solves ``(a − w)² + c²w = (u/r)²`` (its two roots meet at the peak radius r_max)."""
    def disc(r):
        a = 1.0 + KN * (1.0 - GAP / r)
        return (2 * a - C * C) ** 2 - 4 * (a * a - (U / r) ** 2)

    def minus_omega(r):
        a = 1.0 + KN * (1.0 - GAP / r)
        return -np.sqrt(0.5 * (2 * a - C * C + np.sqrt(max(disc(r), 0.0))))

    r_max = scipy.optimize.brentq(disc, GAP * 1.0001, 100.0, xtol=1e-15)
    res = scipy.optimize.minimize_scalar(minus_omega, bounds=(GAP * 1.0001, r_max), method="bounded",
                                         options=dict(xatol=1e-12))
    return float(-res.fun)


@pytest.fixture(scope="module")
def sweeps():
    system, rub = rotor()
    basis = hbcore.FourierBasis(5)
    up = hbcore.frequency_response(system, OMEGAS, basis)
    down = hbcore.frequency_response(system, OMEGAS[::-1], basis)
    return system, rub, up, down


def radius(sol):
    """The whirl radius of a solution (the first harmonic of x)."""
    c = sol.coefficients
    return float(np.hypot(c[0, 1], c[0, 2]))


def test_closed_form_corner_and_fold():
    # the reference values of issue 23
    assert corner_omega() == pytest.approx(1.0418, abs=5e-5)
    assert fold_omega() == pytest.approx(1.6534, abs=5e-5)


def test_rotor_sweeps_converge_everywhere_and_jump_where_the_branches_end(sweeps):
    _, _, up, down = sweeps
    assert up.success and down.success  # 116 of 201 converged up before the corner was crossed
    wc, wf = corner_omega(), fold_omega()
    # up: the fold jump; the corner passed by the crossing on the way is reported as a corner
    folds_up = [p.value for p in up.special_points if p.kind == "fold"]
    corners_up = [p.value for p in up.special_points if p.kind == "corner"]
    assert folds_up == [pytest.approx(wf, abs=1e-12)]  # measured 7.8e-14
    assert corners_up == [pytest.approx(wc, abs=3e-14)]  # measured 1.3e-15
    jumps_up = OMEGAS[up.jumped]
    assert jumps_up.tolist() == [OMEGAS[OMEGAS > wf][0]]
    # down: the jump at the corner, never a fold there
    corners_down = [p.value for p in down.special_points if p.kind == "corner"]
    assert corners_down == [pytest.approx(wc, abs=3e-14)]  # measured 2.7e-15
    assert 'corners at Ω = 1.04181' in down.message
    assert all(abs(p.value - wc) > 1e-3 for p in down.special_points if p.kind == "fold")
    jumps_down = OMEGAS[::-1][down.jumped]
    assert jumps_down.tolist() == [OMEGAS[OMEGAS < wc][-1]]


def test_rotor_sweep_points_are_the_closed_form_states(sweeps):
    _, _, up, down = sweeps
    wc, wf = corner_omega(), fold_omega()
    err = 0.0
    for fr, omegas, upper in ((up, OMEGAS, lambda w: w < wf), (down, OMEGAS[::-1], lambda w: w < wc)):
        for i, w in enumerate(omegas):
            rs = radii(w)
            expected = rs[-1] if upper(w) else rs[0]
            err = max(err, abs(radius(fr.solution(i)) - expected) / expected)
    assert err < 1e-11  # measured 2.3e-12


def _time_rms(system, rub, sol, periods=5):
    """rms of x over the last period of a ``solve_ivp`` run started on the HB state."""
    w = sol.omega
    q0 = sol.basis.to_time(sol.coefficients)[:, 0]
    v0 = w * sol.basis.to_time(sol.basis.differentiate(sol.coefficients))[:, 0]
    u = U

    def rhs(t, y):
        q, v = y[:2], y[2:]
        f = np.array([u * np.cos(w * t), u * np.sin(w * t)])
        return np.concatenate([v, f - C * v - q - rub.force_on_dofs(q, v)])

    T = 2 * np.pi / w
    t_eval = np.linspace((periods - 1) * T, periods * T, 513)[:-1]
    out = scipy.integrate.solve_ivp(rhs, (0.0, periods * T), np.concatenate([q0, v0]), method="DOP853",
                                    rtol=1e-11, atol=1e-13, t_eval=t_eval)
    return float(np.sqrt(np.mean(out.y[0] ** 2)))


def _check_time_domain(sweeps, which):
    system, rub, up, down = sweeps
    err = 0.0
    for fr, idx in ((up, which), (down, which)):
        for i in idx:
            sol = fr.solution(i)
            err = max(err, abs(_time_rms(system, rub, sol) - sol.rms[0]) / sol.rms[0])
    return err


def test_rotor_sweep_points_agree_with_time_integration(sweeps):
    # a handful of points on both sides of the corner and of the fold, both directions
    idx = [np.searchsorted(OMEGAS, w) for w in (0.9, 1.04, 1.05, 1.6, 1.66, 2.0)]
    assert _check_time_domain(sweeps, idx) < 1e-10  # measured 1.3e-11 (DOP853 at rtol 1e-11, 5 periods)


@pytest.mark.slow
def test_rotor_sweep_every_point_agrees_with_time_integration(sweeps):
    assert _check_time_domain(sweeps, range(OMEGAS.size)) < 1e-10


class Kinked:
    """``R(x, λ) = λ − g(x)``, ``g`` piecewise linear with a kink at ``x = 0``: slopes ``-1`` then
    ``s``.  ``s > 0``: the branch turns back in λ at the kink (a corner that is a turn; tangents
    (1, −1) and (1, s)); ``s < 0``: it goes on in λ."""

    def __init__(self, s):
        self.s = s

    def g(self, x):
        return np.where(x < 0, -x, self.s * x)

    def residual(self, x, lam):
        return lam - self.g(x)

    def jacobian(self, x, lam):
        return np.array([[1.0 if x[0] < 0 else -self.s]])

    def dlam(self, x, lam):
        return np.ones(1)


@pytest.mark.parametrize("s, turn, angle", [(0.5, True, 71.6), (-0.2, False, 33.7)])
def test_continuation_crosses_a_corner_and_reports_it(s, turn, angle):
    # the turning angle of the kink (degrees) is above max_angle (28.6°) at every step size
    t_in, t_out = np.array([1.0, -1.0]), np.array([1.0, s])
    cos = t_in @ t_out / np.linalg.norm(t_in) / np.linalg.norm(t_out)
    assert np.degrees(np.arccos(cos)) == pytest.approx(angle, abs=0.05)
    br = hbcore.continuation(Kinked(s), np.array([-1.0]), 1.0, direction=-1, lam_bounds=(-5.0, 5.0),
                             arclength=hbcore.solvers.PseudoArclength(ds=0.1, ds_max=0.2), max_points=200)
    assert br.success, br.message  # before: 'turning angle 71.6° > max_angle' down to ds_min
    assert br.x[-1, 0] > 0.5  # past the kink
    corners = [p for p in br.special_points if p.kind == "corner"]
    assert len(corners) == 1 and not br.folds
    assert corners[0].lam == pytest.approx(0.0, abs=1e-12) and corners[0].x[0] == pytest.approx(0.0, abs=1e-12)
    assert corners[0].data["turn"] is turn


def test_a_failed_crossing_leaves_later_points_to_a_cold_start(monkeypatch):
    # without the corner test the fold crossing stops at the corner (as before: 116 of 201
    # converged, NaN past the fold); the points it leaves are cold-started onto the no-contact
    # branch, the only state there
    stepper = importlib.import_module("hbcore.continuation.stepper")  # hbcore.continuation is the function
    monkeypatch.setattr(stepper, "CORNER_MAX_ANGLE", 0.0)
    system, _ = rotor()
    om = OMEGAS[:141]  # 0.5 .. 1.9, the fold at 1.6534 inside
    fr = hbcore.frequency_response(system, om, hbcore.FourierBasis(5), x0=None)
    wf = fold_omega()
    assert fr.success
    assert not fr.special_points  # the crossing failed: no fold located
    assert om[fr.jumped].tolist() == [om[om > wf][0]]
    err = max(abs(radius(fr.solution(i)) - (radii(w)[-1] if w < wf else radii(w)[0])) / radii(w)[0]
              for i, w in enumerate(om))
    assert err < 2e-10  # measured 4.3e-11


def test_exact_gap_reports_the_same_folds_at_three_step_sizes():
    # the exact gap of docs/contact.md (the contact_gap scene): its HB branch is a chain of
    # smooth pieces joined where an AFT sample crosses the gap, which turns it back and forth in
    # Ω by 2e-4 .. 2.2e-3 near the upper fold; before, 2 folds at the default step, 16 at
    # ds = 0.01 and 33 at ds = 0.005
    gap = hbcore_contact.UnilateralGap(1000.0, 10.0)
    system = hbcore.System(mass=1.0, damping=0.5, stiffness=50.0, forcing={"cos": {1: 60.0}}, nonlinearities=[gap])
    basis = hbcore.FourierBasis(15, n_samples=512)
    folds = []
    for ds in (None, 0.02, 0.01):
        kw = {} if ds is None else dict(arclength=hbcore.solvers.PseudoArclength(ds=ds, ds_max=10 * ds))
        br = hbcore.continue_response(system, (5.0, 11.0), basis, **kw)
        assert br.success
        folds.append(sorted(p.value for p in br.folds))
    assert [len(f) for f in folds] == [2, 2, 2]
    lower, upper = np.array(folds).T
    assert np.ptp(lower) < 1e-6  # measured 7.39757 at each step (a smooth fold)
    assert np.ptp(upper) < 3e-3  # measured 8.63191, 8.63285, 8.63285: the largest Ω the step resolves
