"""Layer: declaration.  Set-valued time-domain laws of switching elements (the element side of the periodic-orbit layer).

An element whose force jumps when its direction velocity ``v = wᵀq'`` changes sign declares a
:class:`SwitchingLaw` through :meth:`hbcore.Element.events`.  The law is given by its two smooth
branches and, on the switching surface ``v = 0``, by the Filippov set between them::

    f(x, v, τ) = f₊(x, v, τ)   (v > 0)
               = f₋(x, v, τ)   (v < 0)
               ∈ [min(f₋, f₊), max(f₋, f₊)] at (x, 0, τ)   (v = 0: stick / sliding)

Coulomb friction ``F(τ)·sgn(v)`` is ``f± = ±F(τ)``; ``k x + μ sgn(v)`` is ``f± = k x ± μ``; a law
continuous at ``v = 0`` (``v·|v|``) has ``f₊ = f₋`` there and only changes its derivative.
The event-driven integrator (:mod:`hbcore.hybrid`) uses these branches: it detects ``v = 0``,
decides between crossing and stick from the force the stick would need, and computes the
saltation matrices (:meth:`SwitchingLaw.saltation`).

Elements with **internal state** (a Jenkins slider's position: its stick/slip switches depend
on that state, not on ``v = 0`` alone) declare a :class:`StatefulLaw` instead: the hybrid state
of the integrator gains the element's state ``s``, each of its components is in a mode, and
guard functions ``h(x, v, s, τ)`` with reset maps define the switches (see its contract).

Two implementations of the Filippov contract ship: :class:`CoulombSwitching` (a friction limit ``F(τ)`` plus an optional
smooth part, used by exact Coulomb elements) and :class:`SymbolicSwitching`, derived
by :meth:`hbcore.Nonlinearity.events` from a declared law with ``sign``/``Abs``/``Heaviside`` of
``v`` (the exact expression, before regularisation).
"""

import abc

import numpy as np
import sympy

from .errors import DeclarationError

__all__ = ["SwitchingLaw", "CoulombSwitching", "SymbolicSwitching", "StatefulLaw", "filippov_saltation",
           "hybrid_saltation"]


def filippov_saltation(f_before, f_after, normal, dh_dt=0.0):
    """Saltation matrix ``S = I + (F⁺ − F⁻) ∇hᵀ / (∇hᵀF⁻ + ∂h/∂t)`` of a switch on ``h(τ, y) = 0``.

    Parameters
    ----------
    f_before, f_after : ndarray, shape (m,)
        Vector fields just before and after the event.
    normal : ndarray, shape (m,)
        ``∇_y h``.
    dh_dt : float
        ``∂h/∂τ``.

    Returns
    -------
    ndarray, shape (m, m)
        Maps a perturbation just before the event to the one just after it; equal to ``I`` when
        the field is continuous (tangential stick exit) or the surface is a fixed time.
    """
    f_before = np.asarray(f_before, dtype=float)
    f_after = np.asarray(f_after, dtype=float)
    normal = np.asarray(normal, dtype=float)
    m = f_before.size
    denom = float(normal @ f_before) + float(dh_dt)
    jump = f_after - f_before
    if not np.any(normal) or not np.any(jump):
        return np.eye(m)
    if denom == 0.0 or not np.isfinite(denom):
        raise FloatingPointError("grazing switch: the trajectory is tangent to the switching surface")
    return np.eye(m) + np.outer(jump, normal) / denom


def hybrid_saltation(f_before, f_after, gradient, dh_dt=0.0, reset=None):
    """Saltation matrix of a switch on ``h(τ, y) = 0`` followed by a reset ``y⁺ = R(y⁻)``.

    ``S = R_y + (F⁺ − R_y F⁻) ∇hᵀ / (∇hᵀF⁻ + ∂h/∂τ)``, ``R_y = ∂R/∂y`` (``None``: the identity,
    when :func:`filippov_saltation` is the same formula), ``F⁺`` the new field at ``R(y⁻)``.

    Parameters
    ----------
    f_before, f_after : ndarray, shape (m,)
    gradient : ndarray, shape (m,)
        ``∇_y h``.
    dh_dt : float
    reset : ndarray, shape (m, m), optional

    Returns
    -------
    ndarray, shape (m, m)

    Raises
    ------
    FloatingPointError
        A grazing switch (``∇hᵀF⁻ + ∂h/∂τ = 0``): the saltation matrix is not defined.
    """
    f_before = np.asarray(f_before, dtype=float)
    f_after = np.asarray(f_after, dtype=float)
    g = np.asarray(gradient, dtype=float)
    m = f_before.size
    R = np.eye(m) if reset is None else np.asarray(reset, dtype=float)
    denom = float(g @ f_before) + float(dh_dt)
    jump = f_after - R @ f_before
    if not np.any(g) or not np.any(jump):
        return R.copy()
    if denom == 0.0 or not np.isfinite(denom):
        raise FloatingPointError("grazing switch: the trajectory is tangent to the switching surface")
    return R + np.outer(jump, g) / denom


class SwitchingLaw(abc.ABC):
    """Contract of a switching element's set-valued law (see the module docstring).

    Contract for implementers:

    1. Set ``direction`` (shape (n_dof,), or ``None`` for one degree of freedom): the switching
       function is ``v = directionᵀq'``.
    2. Implement :meth:`branch` ``(side, x, v, tau, omega) -> (f, f_x, f_v)``, the smooth branch
       ``f_side`` (``side`` = +1 or −1) and its partials at one instant (floats).  It is also
       called at ``v = 0`` for the ends of the stick interval, and off its own side (the smooth
       extension), so it must be defined for every ``v``.
    3. Optionally :meth:`time_breaks` (times in one period where the law jumps or kinks in time,
       e.g. pulse edges) and :meth:`bandwidth` (highest angular frequency of its time
       dependence; it bounds the step while the element sticks, so that stick exits are found).
    4. Optionally override :meth:`saltation`, e.g. for a law with a state jump (an impact); the
       default is the Filippov formula :func:`filippov_saltation`.
    """

    direction = None
    #: True when the branches depend on τ only (``∂f/∂x = ∂f/∂v = 0``, e.g. Coulomb ``±F(τ)``).
    state_independent = False

    @abc.abstractmethod
    def branch(self, side, x, v, tau, omega):
        """``(f, ∂f/∂x, ∂f/∂v)`` of the smooth branch ``side`` ∈ {+1, −1} (floats)."""

    def stick_interval(self, x, tau, omega):
        """``(lo, hi)``: the set of forces at ``v = 0`` (Filippov convex hull of the branches)."""
        fp = self.branch(1, x, 0.0, tau, omega)[0]
        fm = self.branch(-1, x, 0.0, tau, omega)[0]
        return (fm, fp) if fm <= fp else (fp, fm)

    def stick_intervals(self, x, tau, omega):
        """``(lo, hi)`` at many instants ``tau`` (shape (k,)) for a fixed ``x`` (default: a loop)."""
        pairs = [self.stick_interval(x, float(t), omega) for t in np.asarray(tau, dtype=float)]
        return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])

    def time_breaks(self, omega, period):
        """Times in ``[0, period)`` where the law is not smooth in time, shape (k,)."""
        return np.zeros(0)

    def bandwidth(self, omega):
        """Highest angular frequency of the law's explicit time dependence (0: none)."""
        return 0.0

    def saltation(self, f_before, f_after, normal, dh_dt=0.0):
        """Saltation matrix of a switch of this element (default :func:`filippov_saltation`)."""
        return filippov_saltation(f_before, f_after, normal, dh_dt)


class CoulombSwitching(SwitchingLaw):
    """``f = F(τ)·sgn(v)`` (+ a smooth part ``g(x, v, τ)``), ``F >= 0`` a friction limit.

    Parameters
    ----------
    limit : callable ``limit(tau, omega) -> float``
        The friction limit ``F(τ)``.
    direction : array_like or None
    breaks : callable ``breaks(omega, period) -> ndarray``, optional
        Non-smooth times of ``F``.
    bandwidth : callable ``bandwidth(omega) -> float``, optional
    smooth : callable ``smooth(x, v, tau, omega) -> (g, g_x, g_v)``, optional
    vectorized : bool
        ``limit`` also accepts an array of times (then returns an array): the exits of a locked
        state are then bracketed on a grid in one call.
    piecewise_constant : bool
        ``F`` is constant between the ``breaks``: slip and stick segments of a linear system are
        then integrated in closed form (matrix exponential) instead of by ``solve_ivp``.
    harmonics : callable ``harmonics(tau, omega) -> (c0, freqs, a_sin, b_cos)``, optional
        ``F`` between the ``breaks`` as a trigonometric polynomial: on the piece that contains
        ``tau``, ``F(σ) = c0 + Σ a_sin[k]·sin(freqs[k]·σ) + b_cos[k]·cos(freqs[k]·σ)`` (floats and
        three arrays of one length; e.g. a Fourier-series load, or 0 where a clipped series is
        cut off).  Slip segments of a linear system then have a closed form too (the series
        enters as harmonic forcing), as with ``piecewise_constant``.
    """

    def __init__(self, limit, *, direction=None, breaks=None, bandwidth=None, smooth=None, vectorized=False,
                 piecewise_constant=False, harmonics=None):
        if not callable(limit):
            raise TypeError(f"`limit` must be callable limit(tau, omega), got {type(limit).__name__}.")
        self.limit = limit
        self.direction = None if direction is None else np.asarray(direction, dtype=float)
        self._breaks = breaks
        self._bandwidth = bandwidth
        self._smooth = smooth
        self._vectorized = bool(vectorized)
        self.state_independent = smooth is None
        #: the limit is constant between time breaks (constant load, exact pulse): the linear
        #: dynamics of a mode then have a closed form (hbcore.hybrid's exponential integrator)
        self.piecewise_constant = bool(piecewise_constant) and smooth is None
        if harmonics is not None and not callable(harmonics):
            raise TypeError(f"`harmonics` must be callable harmonics(tau, omega), got {type(harmonics).__name__}.")
        self._harmonics = harmonics if smooth is None else None
        #: the limit is a trigonometric polynomial between time breaks (:meth:`limit_harmonics`)
        self.piecewise_harmonic = self._harmonics is not None

    def stick_intervals(self, x, tau, omega):
        if not self._vectorized or self._smooth is not None:
            return super().stick_intervals(x, tau, omega)
        F = np.asarray(self.limit(np.asarray(tau, dtype=float), omega), dtype=float)
        return -F, F

    def branch(self, side, x, v, tau, omega):
        F = float(self.limit(tau, omega))
        if self._smooth is None:
            return side * F, 0.0, 0.0
        g, gx, gv = self._smooth(x, v, tau, omega)
        return g + side * F, gx, gv

    def time_breaks(self, omega, period):
        return np.zeros(0) if self._breaks is None else np.asarray(self._breaks(omega, period), dtype=float)

    def bandwidth(self, omega):
        return 0.0 if self._bandwidth is None else float(self._bandwidth(omega))

    def branches_at(self, side, tau, omega):
        """The branch ``side·F`` at the times ``tau`` (k,) in one call (a ``vectorized`` limit
        without a smooth part), else ``None``."""
        if not self._vectorized or self._smooth is not None:
            return None
        return side * np.asarray(self.limit(np.asarray(tau, dtype=float), omega), dtype=float)

    def limit_harmonics(self, tau, omega):
        """``F`` on the piece containing ``tau`` as ``(c0, freqs (k,), a_sin (k,), b_cos (k,))``
        (``harmonics=``; ``None`` without it).  The branch ``side`` is ``side·F``."""
        if self._harmonics is None:
            return None
        c0, freqs, a, b = self._harmonics(tau, omega)
        freqs, a, b = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (freqs, a, b))
        if not freqs.shape == a.shape == b.shape or freqs.ndim != 1:
            raise ValueError(f"`harmonics` must return (c0, freqs, a_sin, b_cos) with three 1-D arrays of one length, "
                             f"got shapes {freqs.shape}, {a.shape}, {b.shape}.")
        return float(c0), freqs, a, b


_SIDE_RULES = {
    sympy.sign: lambda s: (lambda z: sympy.Integer(s)),
    sympy.Abs: lambda s: (lambda z: s * z),
    sympy.Heaviside: lambda s: (lambda z, *rest: sympy.Integer(1 if s > 0 else 0)),
}


class SymbolicSwitching(SwitchingLaw):
    """The branches of a declared law with ``sign``/``Abs``/``Heaviside`` of ``c·v`` (``c > 0``).

    Built by :meth:`hbcore.Nonlinearity.events`; each branch is compiled once like the law itself.

    Parameters
    ----------
    element : Nonlinearity
        Its parameters, load phase ratio ``kappa`` and direction.
    exact : sympy.Expr
        Its exact (unregularised) expression.
    param_symbols : tuple of sympy.Symbol
        The symbols of ``element.param_names``, in that order.
    load_at : callable ``load_at(tau, omega) -> ndarray``, optional
        The element's numeric load factor ``q`` at times ``tau`` (None: no numeric load).
    bandwidth : callable ``bandwidth() -> int or None``, optional
        Harmonics of the load phase in the law (None: the law does not depend on the phase).
    """

    def __init__(self, element, exact, param_symbols, *, load_at=None, bandwidth=None):
        from ._parse import V
        from .compile import compile_law

        for atom in exact.atoms(sympy.sign, sympy.Abs, sympy.Heaviside):
            arg = atom.args[0]
            c = sympy.simplify(arg / V)
            if not (c.is_number and c.is_positive):
                raise DeclarationError(
                    f"{element!r}: the switching term {atom} is not a function of the direction velocity "
                    "`v` alone (arguments c·v with c > 0 are supported); event-driven integration "
                    "switches on v = wᵀq' only."
                )
        self._element = element
        self.direction = element.direction
        self._branches = {}
        for side in (1, -1):
            expr = exact
            for func, rule in _SIDE_RULES.items():
                expr = expr.replace(func, rule(side))
            self._branches[side] = compile_law(expr, tuple(param_symbols))
        self._load_at = load_at
        self._bandwidth = bandwidth

    def branch(self, side, x, v, tau, omega):
        e = self._element
        law = self._branches[side]
        phi = np.mod(omega * tau / e.kappa, 2.0 * np.pi)
        f, fx, fv, _ = law(np.array([x]), np.array([v]), np.array([phi]), omega,
                           [e.params[k] for k in e.param_names])
        out = [float(np.broadcast_to(a, (1,))[0]) for a in (f, fx, fv)]
        if self._load_at is not None:
            q = float(self._load_at(tau, omega)[0])
            out = [a * q for a in out]
        return tuple(out)

    def time_breaks(self, omega, period):
        return np.zeros(0)

    def bandwidth(self, omega):
        if self._bandwidth is None:
            return 0.0
        return (self._bandwidth() or 64) * omega / self._element.kappa


class StatefulLaw(abc.ABC):
    """Contract of the hybrid time-domain law of an element with internal state.

    Returned by :meth:`hbcore.Element.events` of an element with memory (a slider); used by
    :func:`hbcore.refine` (exact orbit, multipliers with saltation) and :func:`hbcore.simulate`.
    The element acts on ``x = wᵀq`` (``direction`` ``w``, ``None`` for one DOF) and carries a state
    ``s`` (shape ``(n_states,)``) whose ``n_states`` components are each in a discrete *mode* (an
    int; a Jenkins slider: 0 stick, +1 / −1 slip).  In a mode the law is smooth::

        f = force(mode, x, v, s, τ),       s' = rate(mode, x, v, s, τ),

    and it leaves the mode when a guard ``h(x, v, s, τ)`` crosses zero in its declared direction;
    the switch then maps ``s`` by the reset of :meth:`transition`.  The integrator adds ``s`` to
    the state ``y = (q, q', s)``, locates the guards as terminal events, and multiplies the
    monodromy matrix by :func:`hybrid_saltation` at every switch.

    Contract for implementers (floats in, floats / 1-D arrays out; ``mode`` is the tuple of the
    element's component modes):

    1. ``direction`` and ``n_states``.
    2. :meth:`initial_modes` ``(x, v, s, tau, omega) -> tuple``: the modes at a state (used at
       τ = 0 and after a reset of the state).
    3. :meth:`force` ``-> (f, f_x, f_v, f_s)`` with ``f_s`` shape (n_states,).
    4. :meth:`rate` ``-> (s', s'_x, s'_v, s'_s)``, shapes (n,), (n,), (n,), (n, n).
    5. :meth:`guards` ``(mode) -> list of (key, direction)``: the guards active in ``mode``;
       ``direction`` −1 fires when ``h`` falls through zero, +1 when it rises, 0 both.
       :meth:`guard` ``(mode, key, x, v, s, tau, omega) -> (h, h_x, h_v, h_s, h_t)``.
    6. :meth:`transition` ``(mode, key, x, v, s, tau, omega) -> (new_mode, s⁺, R_x, R_v, R_s)``:
       the new modes and state after guard ``key`` fired, with ``∂s⁺/∂x``, ``∂s⁺/∂v`` (n,) and
       ``∂s⁺/∂s`` (n, n).
    7. :meth:`seed` ``(x, v, grid) -> s``: the state at ``τ = 0`` of the settled periodic state
       for one period of samples (a harmonic-balance solution), and :meth:`rest_state` (the state
       at rest, the start of :func:`hbcore.simulate`).
    8. Optionally :meth:`orbit` (the state and modes along a period of HB samples): Hill's
       method then linearises a law without guards with its state (exact Floquet multipliers).
    9. A state that is free along the orbit (a slider that sticks the whole period: every
       position in an interval is periodic) makes the shooting Jacobian singular; the layer then
       keeps the seed's state (harmonic balance's member of the continuum) and says so.
    """

    direction = None
    n_states = 1
    #: The law has guards (modes that switch, a slider): Floquet multipliers of its orbits need
    #: the saltation matrices (``hbcore.floquet`` routes such systems to ``'saltation'``); a
    #: smooth law with memory (one mode, no guards, e.g. a Maxwell element) sets ``False``.
    switching = True
    #: In every mode the force, the rate and the guards are affine in ``(x, v, s)`` with constant
    #: partials, do not depend on ``τ``, and every guard fires falling through zero (a Jenkins
    #: slider).  With linear ``M, C, K``, harmonic forcing and no other nonlinear element each
    #: segment between events is then linear time-invariant: :func:`hbcore.refine` and
    #: :func:`hbcore.simulate` propagate it by its matrix exponential instead of a Runge-Kutta
    #: integration (``hbcore.orbit.flow``).  ``False`` unless the law declares it.
    affine = False

    @abc.abstractmethod
    def initial_modes(self, x, v, s, tau, omega):
        """Modes of the components at a state (tuple of ints)."""

    @abc.abstractmethod
    def force(self, mode, x, v, s, tau, omega):
        """``(f, ∂f/∂x, ∂f/∂v, ∂f/∂s)`` in ``mode``."""

    @abc.abstractmethod
    def rate(self, mode, x, v, s, tau, omega):
        """``(s', ∂s'/∂x, ∂s'/∂v, ∂s'/∂s)`` in ``mode``."""

    @abc.abstractmethod
    def guards(self, mode):
        """Active guards in ``mode``: list of ``(key, direction)``."""

    @abc.abstractmethod
    def guard(self, mode, key, x, v, s, tau, omega):
        """``(h, ∂h/∂x, ∂h/∂v, ∂h/∂s, ∂h/∂τ)`` of guard ``key``."""

    @abc.abstractmethod
    def transition(self, mode, key, x, v, s, tau, omega):
        """``(new_mode, s⁺, ∂s⁺/∂x, ∂s⁺/∂v, ∂s⁺/∂s)`` after guard ``key`` fired."""

    @abc.abstractmethod
    def seed(self, x, v, grid):
        """The settled periodic state at the first sample of one period of samples (n_states,)."""

    def rest_state(self):
        """State at rest (default zeros)."""
        return np.zeros(self.n_states)

    def orbit(self, x, v, grid):
        """Optional: the settled state and modes along one period of samples, ``(s, modes)`` of
        shape (n_states, K) each, or ``None`` (default).  With it, a law without guards (a
        smooth law with memory, e.g. a Maxwell element) is linearised with its state by Hill's
        method, which is then exact for it (:class:`hbcore.Hill`)."""
        return None
