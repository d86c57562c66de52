r"""Elements with several inputs: 2-D friction contact with a varying normal load, radial rub.

2-D friction contact (:class:`FrictionContact2D`), inputs ``(x_t, x_n)`` = tangential and
normal relative displacements (``directions`` (n_dof, 2))::

                 N = kn·(x_n − g)₊            normal: a unilateral penalty spring (lift-off
          ┌─────────┐                                 when x_n < g: N = 0)
          │  body   │──/\/\/──[▒▒▒]── x_t      tangential: a Jenkins slider, spring kt, whose
          └────┬────┘   kt   μ·N(τ)                        limit μ·N(τ) follows the normal load
        ///////┴/////// kn
               x_n

    f_t = kt·(x_t − y),  |f_t| <= μ·N(τ),       f_n = N(τ).

The slider's periodic state with the time-varying limit is exact (the play-operator scan of
:mod:`hbcore_contact.play` handles any radius ``r(τ) = μN(τ)/kt``), and the consistent tangent
has the blocks ``∂f_t/∂x_t`` (spring plus anchors), ``∂f_t/∂x_n`` (through the limit at the
anchor, ``±μ·kn``) and ``∂f_n/∂x_n = kn·[x_n > g]``.

Radial rub (:class:`RadialRub`), inputs ``(dx, dy)`` = relative displacement of two rotor /
stator nodes in a plane, ``r = |(dx, dy)|``::

          stator ring, clearance g
        .-~~~~~~~-.         N = kn·(r − g)₊ along n = (dx, dy)/r
      /   .---.    \        F_t = μ·N·tanh(u/ε) along t = (−dy, dx)/r,
     |   ( o  )->   |             u = t·(dx', dy') + c  (c: rotor surface speed)
      \   '---'    /
        '-~~~~~~~-'

The normal law is exact (a kink at ``r = g``, continuous force); Coulomb friction on the
sliding velocity is regularised by ``tanh(u/ε)``, as a memoryless law must be.
"""

import numpy as np

import hbcore

from .jenkins import AnchorTangent, _positive
from .play import periodic_play

__all__ = ["FrictionContact2D", "ContactSliderLaw", "RadialRub", "BlockTangent"]


class BlockTangent:
    """An (m·K, m·K) tangent made of (K, K) blocks (``None`` = zero), applied block by block."""

    def __init__(self, blocks, K):
        self.blocks = blocks
        m = len(blocks)
        self.K = K
        self.shape = (m * K, m * K)

    def __matmul__(self, M):
        M = np.asarray(M, dtype=float)
        K = self.K
        m = len(self.blocks)
        parts = [M[j * K:(j + 1) * K] for j in range(m)]
        out = np.zeros(M.shape)
        for i, row in enumerate(self.blocks):
            for j, G in enumerate(row):
                if G is not None:
                    out[i * K:(i + 1) * K] += G @ parts[j]
        return out

    def toarray(self):
        K = self.K
        m = len(self.blocks)
        out = np.zeros(self.shape)
        for i, row in enumerate(self.blocks):
            for j, G in enumerate(row):
                if G is not None:
                    out[i * K:(i + 1) * K, j * K:(j + 1) * K] = G.toarray() if hasattr(G, "toarray") else G
        return out


class FrictionContact2D(hbcore.MultiInputElement):
    """2-D friction contact: a normal penalty spring with lift-off and a Jenkins slider ``μ·N(τ)``.

    Parameters
    ----------
    directions : array_like, shape (n_dof, 2)
        Columns: the tangential and the normal relative coordinate (``x = Wᵀq``).
    kt : float
        Tangential contact stiffness ``> 0``.
    kn : float
        Normal contact stiffness ``> 0``.
    mu : float
        Friction coefficient ``>= 0``.
    gap : float
        Normal gap ``g``: contact while ``x_n > g`` (``g < 0``: an initial interference).
    """

    has_state = True

    def __init__(self, directions, *, kt, kn, mu, gap=0.0, name=None):
        self.directions = self.check_directions(directions, 2)
        self.kt = _positive("kt", kt)
        self.kn = _positive("kn", kn)
        self.mu = _positive("mu", mu, strict=False)
        try:
            self.gap = float(gap)
        except (TypeError, ValueError):
            raise hbcore.DeclarationError(f"`gap` must be a finite number, got {gap!r}.") from None
        if not np.isfinite(self.gap):
            raise hbcore.DeclarationError(f"`gap` must be a finite number, got {gap!r}.")
        self.name = name or "friction_contact_2d"

    def events(self):
        """The hybrid law (stick / slip / open, the slider in the state) for refine and simulate."""
        return ContactSliderLaw(self.kt, self.kn, self.mu, self.gap)

    def normal_load(self, xn):
        """``N = kn·(x_n − g)₊`` at the samples."""
        return self.kn * np.maximum(np.asarray(xn, dtype=float) - self.gap, 0.0)

    def evaluate_inputs(self, X, V, grid):
        xt, xn = np.asarray(X[0], dtype=float), np.asarray(X[1], dtype=float)
        K = xt.size
        contact = xn > self.gap
        N = self.normal_load(xn)
        st = periodic_play(xt, self.mu * N / self.kt)
        ft = self.kt * (xt - st.y)
        force = np.stack([ft, N])
        stick = st.sticking()
        dx = np.zeros((2, 2, K))
        dx[0, 0] = self.kt * stick
        # slipping: f_t = ±μN, so it follows the normal coordinate at that sample
        slip_sign = np.where(stick, 0.0, np.sign(ft))
        dx[0, 1] = slip_sign * self.mu * self.kn * contact
        dx[1, 1] = self.kn * contact
        # consistent tangent: the anchors carry the memory (∂f_t/∂x_t) and the limit (∂f_t/∂x_n)
        kt = self.kt
        cols = st.anchor
        w = st.weight
        G_tt = AnchorTangent(np.full(K, kt), cols, -kt * w)
        dF_dxn = self.mu * self.kn * contact  # ∂(μN_j)/∂x_n,j
        G_tn = AnchorTangent(None, cols, st.sign * w * dF_dxn[cols])
        G_nn = AnchorTangent(self.kn * contact, cols[:1], np.zeros((1, K)))
        tangent = BlockTangent([[G_tt, G_tn], [None, G_nn]], K)
        return hbcore.MultiInputForces(force=force, d_x=dx, tangent_x=tangent)

    def __repr__(self):
        return f"<FrictionContact2D kt={self.kt} kn={self.kn} mu={self.mu} gap={self.gap}>"



class ContactSliderLaw(hbcore.StatefulLaw):
    """Hybrid law of :class:`FrictionContact2D`: inputs ``(x_t, x_n)``, state the slider ``y``.

    With ``N = kn·(x_n − g)`` while in contact and ``L = μ·N``::

        stick (0):   f = (kt(x_t − y), N),   y' = 0;      L ∓ kt(x_t − y) falls to 0 -> slip ±1
        slip (±1):   f = (±L, N),  y' = x_t' ∓ μ·kn·x_n'/kt  (keeps kt(x_t − y) = ±L);
                     ±kt·x_t' − μ·kn·x_n' falls to 0 -> stick, y = x_t ∓ L/kt
        open (2):    f = (0, 0),   y' = x_t';               x_n − g rises to 0 -> stick, y = x_t
        (stick, slip) -> open when x_n − g falls to 0 (lift-off), y = x_t.

    The slip-to-stick guard is the rate condition: the stuck spring force would move inside the
    moving limit.
    """

    n_states = 1

    def __init__(self, kt, kn, mu, gap):
        self.kt, self.kn, self.mu, self.gap = float(kt), float(kn), float(mu), float(gap)

    def initial_modes(self, x, v, s, tau, omega):
        if x[1] <= self.gap:
            return (2,)
        f = self.kt * (x[0] - s[0])
        L = self.mu * self.kn * (x[1] - self.gap)
        side = 1 if f >= 0 else -1
        if abs(f) >= L * (1.0 - 1e-10) and side * self.kt * v[0] - self.mu * self.kn * v[1] > 0:
            return (side,)
        return (0,)

    def force(self, mode, x, v, s, tau, omega):
        m = mode[0]
        kt, kn, mu = self.kt, self.kn, self.mu
        fx = np.zeros((2, 2))
        fs = np.zeros((2, 1))
        if m == 2:
            return np.zeros(2), fx, np.zeros((2, 2)), fs
        N = kn * (x[1] - self.gap)
        fx[1, 1] = kn
        if m == 0:
            fx[0, 0] = kt
            fs[0, 0] = -kt
            return np.array([kt * (x[0] - s[0]), N]), fx, np.zeros((2, 2)), fs
        fx[0, 1] = m * mu * kn
        return np.array([m * mu * N, N]), fx, np.zeros((2, 2)), fs

    def rate(self, mode, x, v, s, tau, omega):
        m = mode[0]
        rv = np.zeros((1, 2))
        if m == 2:
            rv[0, 0] = 1.0
        elif m != 0:
            rv[0] = (1.0, -m * self.mu * self.kn / self.kt)
        return rv @ np.asarray(v, dtype=float), np.zeros((1, 2)), rv, np.zeros((1, 1))

    def guards(self, mode):
        m = mode[0]
        if m == 2:
            return [(("close",), 1)]
        if m == 0:
            return [(("exit", 1), -1), (("exit", -1), -1), (("open",), -1)]
        return [(("stick", m), -1), (("open",), -1)]

    def guard(self, mode, key, x, v, s, tau, omega):
        kt, kn, mu = self.kt, self.kn, self.mu
        if key[0] in ("open", "close"):
            return x[1] - self.gap, np.array([0.0, 1.0]), np.zeros(2), np.zeros(1), 0.0
        side = key[1]
        if key[0] == "exit":
            h = mu * kn * (x[1] - self.gap) - side * kt * (x[0] - s[0])
            return h, np.array([-side * kt, mu * kn]), np.zeros(2), np.array([side * kt]), 0.0
        return side * kt * v[0] - mu * kn * v[1], np.zeros(2), np.array([side * kt, -mu * kn]), np.zeros(1), 0.0

    def transition(self, mode, key, x, v, s, tau, omega):
        kt, kn, mu = self.kt, self.kn, self.mu
        zero = np.zeros((1, 2))
        if key[0] == "exit":
            return (key[1],), np.array(s, dtype=float), zero, zero, np.eye(1)
        if key[0] == "stick":
            side = key[1]
            y = x[0] - side * mu * kn * (x[1] - self.gap) / kt
            return (0,), np.array([y]), np.array([[1.0, -side * mu * kn / kt]]), zero, np.zeros((1, 1))
        # open (lift-off) or close (touch-down): the slider sits at zero spring force
        return ((2,) if key[0] == "open" else (0,)), np.array([x[0]]), np.array([[1.0, 0.0]]), zero, np.zeros((1, 1))

    def seed(self, x, v, grid):
        xt, xn = np.asarray(x[0], dtype=float), np.asarray(x[1], dtype=float)
        N = self.kn * np.maximum(xn - self.gap, 0.0)
        return np.array([periodic_play(xt, self.mu * N / self.kt).y[0]])


class RadialRub(hbcore.MultiInputElement):
    """Radial clearance / rub on ``r = |(dx, dy)|``: penalty ``kn·(r − g)₊`` plus friction ``μN``.

    Parameters
    ----------
    directions : array_like, shape (n_dof, 2)
        Columns: the relative ``dx`` and ``dy`` coordinates.
    kn : float
        Contact stiffness ``> 0``.
    gap : float
        Radial clearance ``g > 0``.
    mu : float
        Friction coefficient ``>= 0`` (default 0: a frictionless clearance).
    eps : float
        Velocity scale of the ``tanh`` regularisation of friction ``> 0``.
    surface_speed : float
        Rotor surface speed ``c`` added to the tangential sliding velocity.
    """

    def __init__(self, directions, *, kn, gap, mu=0.0, eps=1e-3, surface_speed=0.0, name=None):
        self.directions = self.check_directions(directions, 2)
        self.kn = _positive("kn", kn)
        self.gap = _positive("gap", gap)
        self.mu = _positive("mu", mu, strict=False)
        self.eps = _positive("eps", eps)
        self.surface_speed = float(surface_speed)
        self.name = name or "radial_rub"

    def pointwise(self, p, v):
        """Force (2, K) and partials (2, 2, K) for positions ``p`` and velocities ``v`` (2, K)."""
        p = np.asarray(p, dtype=float)
        v = np.asarray(v, dtype=float)
        r = np.hypot(p[0], p[1])
        rs = np.maximum(r, 1e-300)
        n = p / rs
        t = np.stack([-n[1], n[0]])
        contact = r > self.gap
        N = self.kn * np.maximum(r - self.gap, 0.0)
        u = t[0] * v[0] + t[1] * v[1] + self.surface_speed
        th = np.tanh(u / self.eps)
        sech2 = 1.0 - th**2
        force = N * n + self.mu * N * th * t
        nn = np.einsum("ik,jk->ijk", n, n)
        tt = np.einsum("ik,jk->ijk", t, t)
        eye = np.eye(2)[:, :, None]
        # ∂(N n)/∂p = kn·H·n nᵀ + N (I − n nᵀ)/r
        d_x = self.kn * contact * nn + N / rs * (eye - nn)
        # friction: μ[th·(t ∂Nᵀ + N ∂t) + N sech²/ε · t ∂uᵀ],  ∂t/∂p = (J − t nᵀ)/r, ∂u/∂p = (∂t/∂p)ᵀ v
        J = np.array([[0.0, -1.0], [1.0, 0.0]])[:, :, None]
        dt = (J - np.einsum("ik,jk->ijk", t, n)) / rs
        du = np.einsum("ijk,ik->jk", dt, v)
        dN = self.kn * contact * n
        d_x = d_x + self.mu * (th * (np.einsum("ik,jk->ijk", t, dN) + N * dt)
                               + (N * sech2 / self.eps) * np.einsum("ik,jk->ijk", t, du))
        d_v = self.mu * N * sech2 / self.eps * tt
        return force, d_x, d_v

    def evaluate_inputs(self, X, V, grid):
        force, d_x, d_v = self.pointwise(X, V)
        return hbcore.MultiInputForces(force=force, d_x=d_x, d_v=d_v if self.mu > 0 else None)

    def force_on_dofs(self, q, v):
        """``W f(Wᵀq, Wᵀq')`` for one state (time-domain references), shape (n_dof,)."""
        W = self.directions
        f, _, _ = self.pointwise((W.T @ q)[:, None], (W.T @ v)[:, None])
        return W @ f[:, 0]

    def __repr__(self):
        return f"<RadialRub kn={self.kn} gap={self.gap} mu={self.mu}>"
