"""A new element kind with an event-driven law, written as a plugin would (in this file), goes
through ``hbcore.refine`` without a change to ``hbcore/orbit/hybrid.py``: its kind's adapter
(``hbcore.orbit.assembly.ElementKind.events``) builds the law from the element's data, the one
element assembly turns it into the field's term, and the exact orbit equals an independent
``solve_ivp``-with-events integration of the same equations written here from scratch.

Two kinds: a switching law (dry friction whose limit grows with the displacement,
``f = F₀(1 + βx²) sgn x'``: branches with partials in ``x``) and a stateful law (a Jenkins slider
``f = kt(x − s)``, ``|f| <= Fs``, the slider position ``s`` in the state).  The elements' own
``events()`` raise: the event-driven field reaches them only through their kind.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hbcore
from hbcore.orbit import assembly
from hbcore.switching import StatefulLaw, SwitchingLaw
from hbcore_contact.jenkins import Jenkins

M, C, K, A = 1.0, 0.1, 1.0, 1.0  # x'' + C x' + K x + f = A cos Ωτ
F0, BETA, EPS = 0.3, 0.5, 1e-2   # the loaded friction; EPS: its regularisation for harmonic balance
KT, FS = 1.0, 0.3                # the slider


# ------------------------------------------------------------------ the plugin: elements, laws, kinds
class LoadedFriction(hbcore.Element):
    """Dry friction with the limit ``F₀(1 + βx²)``; harmonic balance sees ``tanh(x'/ε)`` for ``sgn``."""

    time_varying = False

    def __init__(self, f0, beta, eps):
        self.f0, self.beta, self.eps = f0, beta, eps

    def evaluate(self, x, v, grid, balance=None):
        limit, t = self.f0 * (1 + self.beta * x**2), np.tanh(v / self.eps)
        return hbcore.ElementForces(limit * t, d_x=2 * self.f0 * self.beta * x * t, d_v=limit * (1 - t**2) / self.eps)

    def events(self):
        raise AssertionError("the event-driven field called the element instead of its kind")

    def required_samples(self, basis):
        return basis.required_samples(3)


class LoadedSwitching(SwitchingLaw):
    def __init__(self, f0, beta):
        self.f0, self.beta = f0, beta

    def branch(self, side, x, v, tau, omega):
        return side * self.f0 * (1 + self.beta * x**2), side * 2 * self.f0 * self.beta * x, 0.0


class LoadedFrictionKind(assembly.ElementKind):
    name = "loaded friction"

    @staticmethod
    def matches(element):
        return isinstance(element, LoadedFriction)

    def events(self, element):
        return LoadedSwitching(element.f0, element.beta)


class Slider(Jenkins):
    """The contact plugin's Jenkins element for harmonic balance; its hybrid law comes from the kind."""

    def events(self):
        raise AssertionError("the event-driven field called the element instead of its kind")


class SliderLaw(StatefulLaw):
    """Stick (mode 0): ``f = kt(x − s)``, ``s' = 0``; slip ``±1``: ``f = ±Fs``, ``s' = x'``."""

    n_states = 1

    def __init__(self, kt, fs):
        self.kt, self.fs = kt, fs

    def initial_modes(self, x, v, s, tau, omega):
        f = self.kt * (x - s[0])
        return (int(np.sign(f)),) if abs(f) >= self.fs * (1 - 1e-10) and f * v > 0 else (0,)

    def force(self, mode, x, v, s, tau, omega):
        if mode[0] == 0:
            return self.kt * (x - s[0]), self.kt, 0.0, [-self.kt]
        return mode[0] * self.fs, 0.0, 0.0, [0.0]

    def rate(self, mode, x, v, s, tau, omega):
        return ([0.0], [0.0], [0.0], [[0.0]]) if mode[0] == 0 else ([v], [0.0], [1.0], [[0.0]])

    def guards(self, mode):
        return [("+", -1), ("-", -1)] if mode[0] == 0 else [("reverse", -1)]

    def guard(self, mode, key, x, v, s, tau, omega):
        if mode[0] == 0:  # the spring force reaches the limit on one side: Fs ∓ kt(x − s) falls to 0
            sign = 1.0 if key == "+" else -1.0
            return self.fs - sign * self.kt * (x - s[0]), -sign * self.kt, 0.0, [sign * self.kt], 0.0
        return mode[0] * v, 0.0, float(mode[0]), [0.0], 0.0  # the velocity reverses

    def transition(self, mode, key, x, v, s, tau, omega):
        new = ((1,) if key == "+" else (-1,)) if mode[0] == 0 else (0,)
        return new, np.array(s, dtype=float), [0.0], [0.0], [[1.0]]

    def seed(self, x, v, grid):
        s = float(x[0])
        for xk in np.concatenate([x, x[:1]]):  # the play operator twice round: the settled state at τ = 0
            s = min(max(s, xk - self.fs / self.kt), xk + self.fs / self.kt)
        return np.array([s])


class SliderKind(assembly.ElementKind):
    name, stateful = "slider", True  # harmonic balance: the settled state's full tangent, as for Jenkins

    @staticmethod
    def matches(element):
        return isinstance(element, Slider)

    def events(self, element):
        return SliderLaw(element.stiffness, element.slip_force)


@pytest.fixture
def kinds(monkeypatch):
    monkeypatch.setattr(assembly, "_KINDS", list(assembly._KINDS))  # the registrations end with the test
    assembly.register_kind(LoadedFrictionKind())
    assembly.register_kind(SliderKind())


# ------------------------------------------------------------------ the independent reference
def _integrate(y0, periods, omega, rhs, mode0, events, switch):
    """``solve_ivp`` (DOP853, rtol 1e-12) event to event over ``periods`` periods from ``y0``;
    ``events(mode)`` the terminal event functions of a mode, ``switch(mode, i, t, y)`` the next
    mode (and state) after event ``i``.  Returns the dense pieces ``[(t0, t1, sol)]``."""
    T = 2 * np.pi / omega
    t, y, mode, pieces = 0.0, np.asarray(y0, dtype=float), mode0, []
    while t < periods * T * (1 - 1e-15):
        evs = events(mode)
        sol = solve_ivp(lambda tt, z: rhs(mode, tt, z), (t, periods * T), y, method="DOP853", rtol=1e-12,
                        atol=1e-14, events=evs, dense_output=True, max_step=T / 64)
        pieces.append((t, sol.t[-1], sol.sol))
        t, y = sol.t[-1], sol.y[:, -1]
        if sol.status == 1:
            i = next(k for k, te in enumerate(sol.t_events) if te.size)
            mode, y = switch(mode, i, t, y)
    return pieces


def _at(pieces, tau):
    out = np.full((pieces[0][2](pieces[0][0]).size, tau.size), np.nan)
    for t0, t1, sol in pieces:
        sel = (tau >= t0) & (tau <= t1)
        if sel.any() and t1 > t0:
            out[:, sel] = sol(tau[sel])
    return out


def _friction_reference(y0, periods, omega):
    def p(t):
        return A * np.cos(omega * t)

    def limit(x):
        return F0 * (1 + BETA * x**2)

    def rhs(mode, t, z):
        if mode == 0:
            return [0.0, 0.0]
        return [z[1], (p(t) - C * z[1] - K * z[0] - mode * limit(z[0])) / M]

    def events(mode):
        if mode == 0:  # the stick force p − Kx leaves [−F, F]
            hi = lambda t, z: limit(z[0]) - (p(t) - K * z[0])  # noqa: E731
            lo = lambda t, z: limit(z[0]) + (p(t) - K * z[0])  # noqa: E731
            hi.terminal = lo.terminal = True
            hi.direction = lo.direction = -1
            return [hi, lo]
        ev = lambda t, z: z[1]  # noqa: E731
        ev.terminal, ev.direction = True, -mode
        return [ev]

    def switch(mode, i, t, y):
        y = np.array([y[0], 0.0])
        if mode == 0:
            return (1 if i == 0 else -1), y
        net = p(t) - K * y[0]
        return (0 if abs(net) <= limit(y[0]) else int(np.sign(net))), y

    mode0 = int(np.sign(y0[1])) if y0[1] != 0 else 0
    return _integrate(y0, periods, omega, rhs, mode0, events, switch)


def _slider_reference(y0, periods, omega):
    def rhs(mode, t, z):
        f = KT * (z[0] - z[2]) if mode == 0 else mode * FS
        return [z[1], (A * np.cos(omega * t) - C * z[1] - K * z[0] - f) / M, 0.0 if mode == 0 else z[1]]

    def events(mode):
        if mode == 0:
            hi = lambda t, z: FS - KT * (z[0] - z[2])  # noqa: E731
            lo = lambda t, z: FS + KT * (z[0] - z[2])  # noqa: E731
            hi.terminal = lo.terminal = True
            hi.direction = lo.direction = -1
            return [hi, lo]
        ev = lambda t, z: mode * z[1]  # noqa: E731
        ev.terminal, ev.direction = True, -1
        return [ev]

    def switch(mode, i, t, y):
        return ((1 if i == 0 else -1) if mode == 0 else 0), y

    f = KT * (y0[0] - y0[2])
    mode0 = int(np.sign(f)) if abs(f) >= FS * (1 - 1e-10) and f * y0[1] > 0 else 0
    return _integrate(y0, periods, omega, rhs, mode0, events, switch)


def _periods_to_settle(multipliers, tol=1e-12):
    """Periods after which a start perturbed by O(1) from the orbit is within ``tol`` of it."""
    mu = float(np.max(np.abs(multipliers)))
    return 1 if mu < tol else int(np.ceil(np.log(tol) / np.log(mu)))


def _perturbed(y0):
    """A start 1 % off the orbit's (every component), so that the reference has to find the orbit."""
    return np.asarray(y0, dtype=float) + 0.01 * (1.0 + np.abs(y0))


def _gap_to_reference(exact, reference, omega):
    """Largest ``|exact − reference|`` over a period relative to ``max|reference|``: the reference
    is started 1 % off the exact orbit's start and settles onto the orbit in the periods the exact
    multipliers need (at most 60)."""
    T = 2 * np.pi / omega
    n = min(_periods_to_settle(exact.multipliers), 60)
    tau = T * (n + np.linspace(0.0, 1.0, 201))
    ref = _at(reference(_perturbed(exact.orbit.state0), n + 1, omega), tau)
    return float(np.max(np.abs(exact.orbit.states(tau - n * T) - ref)) / np.max(np.abs(ref)))


# ------------------------------------------------------------------ the tests
@pytest.mark.parametrize("omega", [0.4, 1.2])  # stick-slip (35 % of the period stuck), pure slip
def test_a_switching_kind_refines_to_the_independent_event_driven_orbit(kinds, omega):
    system = hbcore.System(M, C, K, forcing={"cos": {1: A}}, nonlinearities=[LoadedFriction(F0, BETA, EPS)])
    assert assembly.kind_of(system.nonlinearities[0]).name == "loaded friction"
    sol = hbcore.solve(system, omega, hbcore.FourierBasis(15, n_samples=512))
    exact = hbcore.refine(sol)
    assert sol.success and exact.success
    assert (exact.orbit.stick_fraction[0] > 0.3) == (omega < 1)  # the case is the one named
    # measured 8.6e-11 (Ω = 0.4), 8.4e-11 (Ω = 1.2) on 201 points of a period (x, x'): refine's and
    # the reference's tolerances
    assert _gap_to_reference(exact, _friction_reference, omega) < 1e-9


def test_a_stateful_kind_refines_to_the_independent_event_driven_orbit(kinds):
    omega = 0.5
    system = hbcore.System(M, C, K, forcing={"cos": {1: A}}, nonlinearities=[Slider(KT, FS)])
    assert assembly.kind_of(system.nonlinearities[0]).name == "slider"
    sol = hbcore.solve(system, omega, hbcore.FourierBasis(15, n_samples=1024))
    exact = hbcore.refine(sol)
    assert sol.success and exact.success
    # two stick-slip cycles a period (30 % stuck): every guard and reset of the law is used
    assert [e["kind"] for e in exact.events] == ["stick", "stick_exit"] * 2 and exact.orbit.stick_fraction[0] > 0.25
    assert _gap_to_reference(exact, _slider_reference, omega) < 1e-9  # measured 1.3e-10 (x, x', s)
