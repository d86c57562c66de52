"""Elastic dry friction: the Jenkins element and the Iwan model (a parallel set of Jenkins).

Jenkins element (a spring ``kt`` in series with a Coulomb slider of limit ``Fs``)::

              kt          Fs
     x ──/\\/\\/\\/──[▒▒▒]── ground        f = kt·(x − y),  |f| <= Fs,
                   slider                  y moves only while |f| = Fs

Iwan model (``n`` Jenkins elements in parallel, stiffness ``kt/n`` each, slip forces
``φ_i`` drawn from a distribution)::

         ┌──/\\/\\──[▒]──┐
     x ──┼──/\\/\\──[▒]──┼── ground       f = Σ_i (kt/n)·(x − y_i),  |(kt/n)(x − y_i)| <= φ_i
         └──/\\/\\──[▒]──┘

The periodic state is found exactly by :func:`hbcore_contact.play.periodic_play` (no period
marching) and the tangent returned is the consistent one, so Newton converges as for a
memoryless law.  See ``docs/contact.md``.
"""

import numpy as np
import scipy.sparse

import hbcore

from .play import loop_work, periodic_play

__all__ = ["Jenkins", "Iwan", "uniform_slip_forces", "AnchorTangent"]


def _positive(name, value, *, strict=True):
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise hbcore.DeclarationError(f"`{name}` must be a number, got {value!r}.") from None
    if not np.isfinite(out) or out < 0 or (strict and out == 0):
        bound = "> 0" if strict else ">= 0"
        raise hbcore.DeclarationError(f"`{name}` must be a finite number {bound}, got {value!r}.")
    return out


def _direction(direction):
    if direction is None:
        return None
    w = np.asarray(direction, dtype=float)
    if w.ndim != 1 or not np.all(np.isfinite(w)) or not np.any(w):
        raise hbcore.DeclarationError(
            f"`direction` must be a finite, non-zero vector of shape (n_dof,), got {direction!r}.")
    return w


class AnchorTangent:
    """A (K, K) tangent ``diag(d) + Σ_m vals[m, k]·e_k e_{cols[m, k]}ᵀ``, applied without forming it.

    The consistent tangent of sliders is the diagonal spring plus, on each row, a few entries at
    the anchors (the samples of the last slip).  ``G @ M`` gathers rows of ``M`` instead of
    building a sparse matrix: the harmonic-balance core only needs ``shape`` and ``@``.
    """

    def __init__(self, diag, cols, vals):
        self.diag = None if diag is None else np.asarray(diag, dtype=float)
        self.cols = np.asarray(cols).reshape(-1, np.shape(cols)[-1])
        self.vals = np.asarray(vals, dtype=float).reshape(self.cols.shape)
        K = self.cols.shape[-1]
        self.shape = (K, K)
        self._csr = None

    def __matmul__(self, M):
        M = np.asarray(M, dtype=float)
        if self.cols.shape[0] > 8:  # many sliders (Iwan): one sparse product
            return self.tosparse() @ M
        out = np.zeros(M.shape) if self.diag is None else (self.diag[:, None] * M if M.ndim == 2 else self.diag * M)
        for c, w in zip(self.cols, self.vals):
            if not w.any():  # the second anchor is unused unless the slider never slips
                continue
            out += (w[:, None] * M[c]) if M.ndim == 2 else w * M[c]
        return out

    def tosparse(self):
        """The tangent as a CSR matrix."""
        if self._csr is None:
            K = self.shape[0]
            rows = np.broadcast_to(np.arange(K), self.cols.shape).ravel()
            r, c, d = [rows], [self.cols.ravel()], [self.vals.ravel()]
            if self.diag is not None:
                r.append(np.arange(K))
                c.append(np.arange(K))
                d.append(self.diag)
            self._csr = scipy.sparse.csr_matrix((np.concatenate(d), (np.concatenate(r), np.concatenate(c))),
                                                shape=self.shape)
        return self._csr

    def toarray(self):
        """The tangent as a dense (K, K) array."""
        return self.tosparse().toarray()


def _tangent(kt, state, K):
    """``∂f_k/∂x_j = kt·δ_kj − kt·Σ w·δ_{j, anchor}`` summed over parallel sliders."""
    kt = np.broadcast_to(np.asarray(kt, dtype=float).reshape(-1, 1), state.y.reshape(-1, K).shape)
    cols = state.anchor.reshape(2, -1, K)
    w = state.weight.reshape(2, -1, K)
    vals = -(kt[None] * w)
    return AnchorTangent(kt.sum(axis=0), cols, vals)


class Jenkins(hbcore.HystereticElement):
    """A spring ``kt`` in series with a Coulomb slider of limit ``Fs`` (elastic dry friction).

    Parameters
    ----------
    stiffness : float
        Tangential spring ``kt > 0``.
    slip_force : float
        Slider limit ``Fs = μN >= 0`` (with ``load``: the friction coefficient ``μ``).
    load : callable, optional
        A prescribed normal load ``N(φ)``, ``φ = Ωτ`` (vectorised, >= 0): the limit becomes
        ``μ·N(φ)``.  Without it the limit is constant.
    direction : array_like, shape (n_dof,), optional
        Relative coordinate ``x = wᵀq`` the element acts on (grounded: a unit vector).
    name : str, optional

    Notes
    -----
    Rate-independent: ``d_v`` and ``tangent_v`` are zero; ``d_x`` is ``kt`` where the slider
    sticks and 0 where it slips (the instantaneous tangent).  Under ``x = X cos τ`` the work per
    cycle is ``4·Fs·(X − Fs/kt)`` for ``X > Fs/kt``, zero below (:meth:`dissipated_energy`).
    """

    def __init__(self, stiffness, slip_force, *, load=None, direction=None, name=None):
        self.stiffness = _positive("stiffness", stiffness)
        self.slip_force = _positive("slip_force", slip_force, strict=False)
        if load is not None and not callable(load):
            raise hbcore.DeclarationError(f"`load` must be a vectorised callable N(phi) >= 0 or None, got {load!r}.")
        self.load = load
        self.direction = _direction(direction)
        self.name = name or "jenkins"

    @property
    def time_varying(self):
        """``True`` only with a prescribed load ``N(φ)`` (limit cycles and nonlinear modes accept the rest)."""
        return self.load is not None

    def limit(self, grid, K):
        """Slip limit at the samples: ``Fs``, or ``Fs·N(φ)`` with a prescribed normal load ``N``."""
        if self.load is None:
            return self.slip_force
        N = np.broadcast_to(np.asarray(self.load(grid.load_phase(1)), dtype=float), (K,))
        if not np.all(np.isfinite(N)) or np.any(N < 0):
            raise hbcore.DeclarationError("the normal load `load(phi)` must be finite and >= 0.")
        return self.slip_force * N

    def state(self, x, grid=None):
        """The periodic slider state for displacement samples ``x`` (K,): a ``PlayState``."""
        F = self.slip_force if grid is None else self.limit(grid, np.size(x))
        return periodic_play(x, F / self.stiffness)

    def evaluate(self, x, v, grid, balance=None):
        x = np.asarray(x, dtype=float)
        st = self.state(x, grid)
        f = self.stiffness * (x - st.y)
        return hbcore.ElementForces(force=f, d_x=self.stiffness * st.sticking(),
                                    tangent_x=_tangent(self.stiffness, st, x.size))

    def events(self):
        """The slider's hybrid law for :func:`hbcore.refine` / :func:`hbcore.simulate` (constant limit
        only: ``None`` with a prescribed load)."""
        if self.load is not None:
            return None
        from .sliders import SliderLaw

        return SliderLaw([self.stiffness], [self.slip_force], self.direction)

    def dissipated_energy(self, x):
        """Exact work ``∮ f dx`` over the period sampled by ``x`` (monotone between samples)."""
        x = np.asarray(x, dtype=float)
        f = self.evaluate(x, None, None).force
        return float(loop_work(x, f, self.stiffness, self.slip_force))

    def __repr__(self):
        return f"<Jenkins kt={self.stiffness} Fs={self.slip_force}>"


def uniform_slip_forces(n):
    """Slip forces of ``n`` parallel sliders for a uniform density of slip displacements.

    The ``i``-th of ``n`` Jenkins elements (stiffness ``kt/n``) slips at the displacement
    ``δ_i = (i − ½)/n · δ_max`` with ``δ_max = 2·F_total/kt`` (midpoint rule of a uniform density
    on ``[0, δ_max]``), i.e. ``φ_i = (kt/n)·δ_i``; the macroslip force is ``Σ φ_i = F_total``.
    Returned as ``φ_i / F_total``, shape (n,) (multiply by ``F_total``).
    """
    n = int(n)
    if n < 1:
        raise hbcore.DeclarationError(f"`n` must be an integer >= 1, got {n!r}.")
    delta = (np.arange(1, n + 1) - 0.5) / n  # in units of δ_max
    return 2.0 * delta / n


class Iwan(hbcore.HystereticElement):
    """Iwan model: ``n`` Jenkins elements in parallel, uniform density of slip displacements.

    Each of the ``n`` elements has stiffness ``kt/n`` and slips once its elongation reaches
    ``δ_i = (i − ½)/n·δ_max``, ``δ_max = 2·Fs/kt`` (:func:`uniform_slip_forces`).  The continuous
    limit (``n → ∞``) is the classic microslip law: initial stiffness ``kt``, macroslip force
    ``Fs`` reached at ``x = δ_max``, backbone (monotone loading from rest)::

        f(x) = kt·x − kt·x²/(2δ_max)   for 0 <= x <= δ_max,      f = Fs beyond,

    and, under ``x = X cos τ`` with ``X <= δ_max``, the energy per cycle
    ``W = (2/3)·kt·X³/δ_max`` — cubic in the amplitude (microslip).  With ``n`` sliders the
    backbone is the piecewise-linear interpolation of that parabola at the ``δ_i``'s midpoint
    grid: at ``n = 50`` the backbone is within ``1e-4·Fs`` of the parabola and the periodic loop
    within ``2e-4·Fs`` of Masing's rule applied to it (about ``0.5·Fs/n²``), the energy per cycle
    within 2 % for ``X >= 0.1·δ_max`` (below, too few sliders slip: use more).

    Parameters
    ----------
    stiffness : float
        Total initial stiffness ``kt > 0``.
    slip_force : float
        Macroslip force ``Fs > 0``.
    n_sliders : int
        Number of parallel Jenkins elements (default 50).
    direction : array_like, optional
    """

    def __init__(self, stiffness, slip_force, *, n_sliders=50, direction=None, name=None):
        self.stiffness = _positive("stiffness", stiffness)
        self.slip_force = _positive("slip_force", slip_force)
        if isinstance(n_sliders, bool) or not isinstance(n_sliders, (int, np.integer)) or n_sliders < 1:
            raise hbcore.DeclarationError(f"`n_sliders` must be an integer >= 1, got {n_sliders!r}.")
        self.n_sliders = int(n_sliders)
        self.limits = self.slip_force * uniform_slip_forces(self.n_sliders)
        self.k_i = self.stiffness / self.n_sliders
        self.direction = _direction(direction)
        self.name = name or "iwan"

    #: A constant slip force: the law does not depend on time (limit cycles and modes accept it).
    time_varying = False

    @property
    def delta_max(self):
        """Macroslip displacement ``2·Fs/kt``."""
        return 2.0 * self.slip_force / self.stiffness

    def evaluate(self, x, v, grid, balance=None):
        x = np.asarray(x, dtype=float)
        r = (self.limits / self.k_i)[:, None]
        st = periodic_play(np.broadcast_to(x, (self.n_sliders, x.size)), r)
        f = (self.k_i * (x - st.y)).sum(axis=0)
        d_x = self.k_i * st.sticking().sum(axis=0)
        return hbcore.ElementForces(force=f, d_x=d_x, tangent_x=_tangent(np.full(self.n_sliders, self.k_i), st, x.size))

    def events(self):
        """The sliders' hybrid law (``n_sliders`` states) for :func:`hbcore.refine` / :func:`hbcore.simulate`."""
        from .sliders import SliderLaw

        return SliderLaw(np.full(self.n_sliders, self.k_i), self.limits, self.direction)

    def backbone(self, x):
        """Force under monotone loading from rest to ``x >= 0`` of this discrete model, shape like x."""
        x = np.asarray(x, dtype=float)
        return np.minimum(self.k_i * x[..., None], self.limits).sum(axis=-1)

    @staticmethod
    def backbone_closed_form(x, stiffness, slip_force):
        """Continuous (``n → ∞``) backbone ``kt·x − kt·x²/(2δ_max)``, ``Fs`` beyond ``δ_max``."""
        x = np.asarray(x, dtype=float)
        dm = 2.0 * slip_force / stiffness
        return np.where(x < dm, stiffness * x - stiffness * x**2 / (2 * dm), slip_force)

    def dissipated_energy(self, x):
        """Exact work per period of the sampled input ``x`` (sum over the sliders)."""
        x = np.asarray(x, dtype=float)
        r = (self.limits / self.k_i)[:, None]
        X = np.broadcast_to(x, (self.n_sliders, x.size))
        st = periodic_play(X, r)
        f = self.k_i * (X - st.y)
        return float(loop_work(X, f, self.k_i, self.limits[:, None]).sum())

    def __repr__(self):
        return f"<Iwan kt={self.stiffness} Fs={self.slip_force} n={self.n_sliders}>"
