"""Events of the event-driven integrator (hbcore.hybrid) against closed forms and independent runs.

Each case pins one kind of event that the refine/oracle comparisons pass through rarely or never:
the slip direction chosen on the switching surface (``HybridSystem.decide``), a release at a
time break of the friction limit (a load step: the exit is at the break itself, not at the next
root search), a grazing contact (the stick force touches the limit and turns back), and the
saltation matrix on a planar flow where it differs from its transpose.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hbcore
from hbcore.hybrid import HybridSystem, PeriodFlow
from hbcore.switching import filippov_saltation, hybrid_saltation


class Switch(hbcore.Element):
    """A Coulomb contact known only by its set-valued law ``f = F(τ)·sgn(wᵀq')`` (time domain only)."""

    def __init__(self, limit, *, breaks=None, direction=None):
        self.direction = None if direction is None else np.asarray(direction, dtype=float)
        self._law = hbcore.CoulombSwitching(limit, direction=direction, breaks=breaks, piecewise_constant=True)

    def evaluate(self, x, v, grid, balance=None):  # pragma: no cover - these systems are never balanced
        raise NotImplementedError

    def time_domain(self):
        return None

    def events(self):
        return self._law


def _flow(system, period):
    return PeriodFlow(HybridSystem(system, 2 * np.pi / period), rtol=1e-12, atol=1e-13)


# ------------------------------------------------------------------ the slip direction on the surface
def test_decide_picks_the_direction_the_net_force_drives():
    """At v = 0 with the stick force λ = p − kx outside [−F, F] the contact slips along λ − F·sgn:
    decide returns +1 for λ > F (the acceleration λ − F is positive), −1 for λ < −F, 0 inside."""
    F, T = 0.5, 2 * np.pi
    h = HybridSystem(hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[Switch(lambda t, o: F)]),
                     2 * np.pi / T)
    for x, t, expect in [(0.0, np.pi / 2, 1), (0.0, 3 * np.pi / 2, -1), (0.0, 0.0, 0), (-2.0, 0.0, 1),
                         (2.0, 0.0, -1), (0.3, np.pi / 2, 1), (0.7, np.pi / 2, 0)]:
        y = np.array([x, 0.0])
        mode = h.decide(t, y, (0,), 0)
        assert mode == expect, (x, t, mode)
        assert h.initial_modes(t, y, 1e-12) == (expect,)
        if mode:  # the decided branch accelerates the way it slides
            assert np.sign(h.field(t, y, (mode,))[1]) == mode


def test_a_start_on_the_surface_slides_the_right_way_closed_form():
    """x'' + c x' + x = −F·sgn(x') from x = 2, x' = 0 (λ = −2 < −F): slips backwards at once; the
    velocity first returns to zero at t = π/ω_d where x = F − (2 − F) e^{−ζπ/ω_d} (closed form)."""
    c, F, T = 0.1, 0.5, 10.0
    flow = _flow(hbcore.System(1.0, c, 1.0, forcing=None, nonlinearities=[Switch(lambda t, o: F)]), T)
    out = flow.run(np.array([2.0, 0.0]), variational=False, record=True)
    z = c / 2
    wd = np.sqrt(1 - z**2)
    assert out["modes0"] == (-1,)
    first = out["events"][0]
    assert first["kind"] == "reversal" and (first["from"], first["to"]) == (-1, 1)
    assert first["time"] == pytest.approx(np.pi / wd, abs=5e-15)  # measured 4.4e-16 (closed-form segments)
    x1 = F - (2.0 - F) * np.exp(-z * np.pi / wd)
    assert float(flow.sample(out["segments"], [first["time"]])[0, 0]) == pytest.approx(x1, abs=3e-15)  # measured 1.1e-15 (the segment's eigendecomposition; 1.1e-16 by Padé)


# ------------------------------------------------------------------ release at a step of the limit
def _two_level(b, T, before=2.0, after=0.5):
    return (lambda t, o: before if (t % T) < b else after), (lambda o, P: np.array([b]))


def test_a_release_at_a_load_step_is_at_the_step_one_dof_closed_form():
    """Stuck at x0 = 0.51 (λ = −0.51) under F = 2; at τ = b the limit steps to 0.5 < 0.51: the slip
    starts at b exactly, and x'' + c x' + x = 0.5 takes x to 0.5 − 0.01 e^{−ζπ/ω_d} at b + π/ω_d, where it sticks."""
    b, c, T = 2.0, 0.1, 10.0
    limit, breaks = _two_level(b, T)
    out = _flow(hbcore.System(1.0, c, 1.0, forcing=None, nonlinearities=[Switch(limit, breaks=breaks)]), T).run(
        np.array([0.51, 0.0]), variational=True, record=True)
    z = c / 2
    wd = np.sqrt(1 - z**2)
    kinds = [(e["kind"], e["from"], e["to"]) for e in out["events"]]
    assert kinds == [("stick_exit", 0, -1), ("stick", -1, 0)]
    assert out["events"][0]["time"] == b
    assert out["events"][1]["time"] == pytest.approx(b + np.pi / wd, abs=5e-14)  # measured 5.3e-15
    assert out["y"][0] == pytest.approx(0.5 - 0.01 * np.exp(-z * np.pi / wd), abs=3e-15)  # measured 3.3e-16
    assert out["stick_time"][0] == pytest.approx(T - np.pi / wd, abs=5e-14)  # measured 5.3e-15


def test_a_release_at_a_load_step_in_two_dof_against_solve_ivp():
    """Two coupled masses (M = [[1, 0.2], [0.2, 0.5]]: M⁻¹w is not along w = e1, so the stick
    projector is not symmetric), the contact on the first; stuck at rest at q = (0.51, 0.51)
    (λ = −0.51, the second mass in equilibrium) until the limit steps from 2 to 0.5 at τ = b.  The
    slip must start at b itself (a closed-form segment, not a root search from the next grid
    point), and the whole period equals a solve_ivp run of the same two phases; the monodromy
    (with the stick-entry saltation) equals finite differences."""
    b, T = 2.0, 10.0
    limit, breaks = _two_level(b, T)
    M, K = np.array([[1.0, 0.2], [0.2, 0.5]]), np.array([[2.0, -1.0], [-1.0, 1.0]])
    C = 0.05 * K
    system = hbcore.System(M, C, K, forcing=None,
                           nonlinearities=[Switch(limit, breaks=breaks, direction=[1.0, 0.0])])
    flow = _flow(system, T)
    y0 = np.array([0.51, 0.51, 0.0, 0.0])
    out = flow.run(y0, variational=True, record=True)
    kinds = [(e["kind"], e["from"], e["to"]) for e in out["events"]]
    assert kinds == [("stick_exit", 0, -1), ("stick", -1, 0)]
    assert out["events"][0]["time"] == b

    # independent: slip (f = −0.5 on q1) from b until q1' = 0, then q1 fixed and q2 free, to T
    Minv = np.linalg.inv(M)

    def slip(t, y):
        return np.concatenate([y[2:], Minv @ (np.array([0.5, 0.0]) - C @ y[2:] - K @ y[:2])])

    back = lambda t, y: y[2] if t > b + 1e-9 else -1.0  # noqa: E731
    back.terminal, back.direction = True, 1
    s1 = solve_ivp(slip, (b, T), y0, method="DOP853", rtol=1e-13, atol=1e-14, events=back)
    t_stick, y_stick = s1.t_events[0][0], s1.y_events[0][0]
    q1 = y_stick[0]

    def stuck(t, y):  # y = (q2, q2'); q1 = const, q1' = 0
        return [y[1], (0.0 - C[1, 1] * y[1] - K[1, 0] * q1 - K[1, 1] * y[0]) / M[1, 1]]

    s2 = solve_ivp(stuck, (t_stick, T), y_stick[[1, 3]], method="DOP853", rtol=1e-13, atol=1e-14)
    ref = np.array([q1, s2.y[0, -1], 0.0, s2.y[1, -1]])
    assert out["events"][1]["time"] == pytest.approx(t_stick, abs=1e-11)  # measured 1.1e-12
    np.testing.assert_allclose(out["y"], ref, rtol=0, atol=1e-13)  # measured 1.6e-14

    def period_map(y):
        return flow.run(y, variational=False)["y"]

    # perturbations along the surface q1' = 0 (one off it starts a slip: the period map is not
    # differentiable there, Φ projects it onto the surface)
    eps, along = 1e-6, [0, 1, 3]
    J = np.column_stack([(period_map(y0 + eps * e) - period_map(y0 - eps * e)) / (2 * eps) for e in np.eye(4)[along]])
    assert np.max(np.abs(out["Phi"][:, along] - J)) < 1e-8  # measured 8e-10 (central differences)


# ------------------------------------------------------------------ grazing
@pytest.mark.parametrize("omega", [1.0, 0.7])
def test_a_grazing_contact_stays_stuck_and_a_near_graze_slips_as_the_closed_form_says(omega):
    """Stuck at rest under p = sin Ωτ: λ = p touches the limit F = 1 tangentially at Ωτ = π/2.

    At F = 1 the contact grazes: the orbit stays at rest the whole period (any event is a
    zero-length stick_exit/stick pair).  At F = 1 − δ it slips near each graze for 3·sqrt(2δ)/Ω
    (the slip ends where ∫(λ − F) dτ returns to zero: a bump δ − s²/2 over [−a, 2a], a = sqrt(2δ)),
    so the slip fraction per period is 3·sqrt(2δ)/π, up to O(δ) terms from the motion itself."""
    T = 2 * np.pi / omega

    def run(F):
        s = hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}}, nonlinearities=[Switch(lambda t, o: F)])
        return _flow(s, T).run(np.array([0.0, 0.0]), variational=True, record=True)

    graze = run(1.0)
    assert np.max(np.abs(graze["y"])) < 1e-15  # measured 0 and 4e-31
    assert graze["stick_time"][0] == pytest.approx(T, rel=5e-8)  # measured 5.8e-9, 8.1e-9 short (zero-length slips)
    ev = graze["events"]
    assert len(ev) % 2 == 0 and all(ev[i]["kind"] == "stick_exit" and ev[i + 1]["kind"] == "stick"
                                    and ev[i + 1]["time"] - ev[i]["time"] < 1e-6 * T for i in range(0, len(ev), 2))
    assert not run(1.0 + 1e-9)["events"]
    delta = 1e-6
    near = run(1.0 - delta)
    kinds = [e["kind"] for e in near["events"]]
    assert kinds == ["stick_exit", "stick"] * 2
    slip = 1.0 - near["stick_time"][0] / T
    assert slip == pytest.approx(3 * np.sqrt(2 * delta) / np.pi, rel=3e-4)  # measured rel 3.5e-5, 4.9e-5
    up = near["events"][0]["time"]
    assert omega * up == pytest.approx(np.pi / 2 - np.sqrt(2 * delta), abs=1e-9)  # measured 1.2e-10 (O(δ^1.5))


# ------------------------------------------------------------------ saltation on a planar flow
def _planar_map(y0, fm, fp, t1=1.0):
    """Flow of y' = fm for y1 < 0, fp for y1 > 0 (constant fields), from y0 (y1 < 0) for time t1."""
    t_cross = -y0[0] / fm[0]
    return y0 + fm * t_cross + fp * (t1 - t_cross)


def test_filippov_saltation_equals_the_jacobian_of_a_planar_switching_flow():
    """Constant fields F⁻ = (1, 0.5), F⁺ = (1, −2) switching on h = y1: the period map's Jacobian is
    the saltation matrix [[1, 0], [−2.5, 1]], which is not its own transpose."""
    fm, fp = np.array([1.0, 0.5]), np.array([1.0, -2.0])
    S = filippov_saltation(fm, fp, np.array([1.0, 0.0]))
    y0, eps = np.array([-0.5, 0.2]), 1e-6
    J = np.column_stack([(_planar_map(y0 + eps * e, fm, fp) - _planar_map(y0 - eps * e, fm, fp)) / (2 * eps)
                         for e in np.eye(2)])
    np.testing.assert_allclose(S, J, rtol=0, atol=1e-9)  # measured 2e-11 (a linear map)
    np.testing.assert_allclose(S, [[1.0, 0.0], [-2.5, 1.0]], rtol=0, atol=1e-15)
    assert np.max(np.abs(S - S.T)) == pytest.approx(2.5)
    # a moving surface h = y1 − τ·u: ∂h/∂τ = −u enters the denominator
    u = 0.3
    S_t = filippov_saltation(fm, fp, np.array([1.0, 0.0]), dh_dt=-u)

    def moving_map(y0, t1=1.0):
        tc = -y0[0] / (fm[0] - u)  # y1 + t = u t
        return y0 + fm * tc + fp * (t1 - tc)

    Jt = np.column_stack([(moving_map(y0 + eps * e) - moving_map(y0 - eps * e)) / (2 * eps) for e in np.eye(2)])
    np.testing.assert_allclose(S_t, Jt, rtol=0, atol=1e-9)


def test_hybrid_saltation_with_a_reset_equals_the_jacobian_of_the_map():
    """The same planar flow with a reset y⁺ = R y⁻ at the switch (R not symmetric): the map's
    Jacobian is S = R + (F⁺ − R F⁻) ∇hᵀ/(∇hᵀF⁻)."""
    fm, fp = np.array([1.0, 0.5]), np.array([0.8, -2.0])
    R = np.array([[1.0, 0.0], [0.7, 0.5]])

    def reset_map(y0, t1=1.0):
        tc = -y0[0] / fm[0]
        return R @ (y0 + fm * tc) + fp * (t1 - tc)

    S = hybrid_saltation(fm, fp, np.array([1.0, 0.0]), reset=R)
    y0, eps = np.array([-0.4, 0.1]), 1e-6
    J = np.column_stack([(reset_map(y0 + eps * e) - reset_map(y0 - eps * e)) / (2 * eps) for e in np.eye(2)])
    np.testing.assert_allclose(S, J, rtol=0, atol=1e-9)
    assert np.max(np.abs(S - S.T)) > 1.0


# ------------------------------------------------------------------ a limit given as a series
class SeriesSwitch(Switch):
    """``F(τ) = c0 + a·sin(3Ωτ) + b·cos(5Ωτ)`` (> 0), with or without its series (``harmonics=``)."""

    def __init__(self, omega, c0, a, b, series):
        self.direction = None
        w = np.array([3.0, 5.0]) * omega

        def limit(t, o):
            return c0 + a * np.sin(w[0] * t) + b * np.cos(w[1] * t)

        harm = (lambda t, o: (c0, w, np.array([a, 0.0]), np.array([0.0, b]))) if series else None
        self._law = hbcore.CoulombSwitching(limit, vectorized=True, bandwidth=lambda o: 5.0 * o, harmonics=harm)


def test_a_series_limit_in_closed_form_equals_the_integrated_period():
    """Slip segments under a limit that is a trigonometric polynomial have a closed form (its
    harmonics enter as forcing states of the segment exponential): one period from the same start
    equals the DOP853 integration of the same law given pointwise (events, end state, monodromy)."""
    om = 0.6
    runs = {}
    for series in (True, False):
        system = hbcore.System(1.0, 0.14, 1.0, forcing={"sin": {1: 1.0}},
                               nonlinearities=[SeriesSwitch(om, 0.4, 0.15, 0.1, series)])
        h = HybridSystem(system, om)
        assert h.closed_form is series
        flow = PeriodFlow(h, rtol=1e-12, atol=1e-13)
        runs[series] = flow.run(np.array([0.3, 0.0]), variational=True, record=True)
    closed, ivp = runs[True], runs[False]
    assert [(e["kind"], e["from"], e["to"]) for e in closed["events"]] == \
        [(e["kind"], e["from"], e["to"]) for e in ivp["events"]] and len(closed["events"]) >= 2  # stick-slip
    for a, b in zip(closed["events"], ivp["events"]):
        assert a["time"] == pytest.approx(b["time"], abs=3e-12)  # measured 3.0e-13
    np.testing.assert_allclose(closed["y"], ivp["y"], rtol=0, atol=8e-13)  # measured 7.8e-14
    np.testing.assert_allclose(closed["Phi"], ivp["Phi"], rtol=0, atol=6e-13)  # measured 6.4e-14
