"""Layer: results.  The curve of a nonlinear mode, :class:`NonlinearMode` (its points:
:class:`~hbcore.results.ModeSolution`), and the forced response synthesised from it, :class:`ModalResponse`.

:func:`hbcore.nonlinear_mode` computes them (the extended periodic motion concept, EPMC:
:mod:`hbcore.orbit.modal`); the equations, the amplitude definition and the synthesis of forced
responses are in ``docs/modes.md``.  Like every result here they hold data and draw it; the
problem of a point is built by the analysis layer (``problem_of``), never imported from it.
"""

from dataclasses import dataclass, field

import numpy as np

from .curves import Curve, SweepCurve, SweepPoints, per_dof, point_index
from .results import ModeSolution
from .status import SweepStatus

__all__ = ["NonlinearMode", "ModalResponse"]


@dataclass(frozen=True)
class NonlinearMode(SweepPoints, SweepCurve):
    """A nonlinear mode over a list of modal amplitudes (:func:`hbcore.nonlinear_mode`).

    A :class:`~hbcore.Curve` whose parameter is the modal amplitude ``a`` (``values`` =
    ``amplitude``); ``omega`` is the modal frequency, ``rms``/``rms_ac`` the orbit's (mean
    included / removed).  Points that did not converge are NaN in every measure (their last
    iterate is ``raw_coefficients``).

    Attributes
    ----------
    amplitude : ndarray, shape (m,)
        The modal amplitudes asked for.
    omega : ndarray, shape (m,)
        Modal frequency ω per point.
    damping_ratio : ndarray, shape (m,)
        Modal damping ratio ξ per point (exactly 0 for a conservative system: its computed value,
        zero to rounding, is ``unfolding``).
    coefficients : ndarray, shape (m, n_dof, n_coef)
        Harmonic-balance coefficients of each orbit (``A = aΨ``).
    basis : FourierBasis
    converged : ndarray of bool, shape (m,)
    iterations : ndarray of int, shape (m,)
        Newton steps per point, sub-steps included.
    n_fev, n_jev : ndarray of int, shape (m,)
        Residual and Jacobian evaluations of the point's Newton solves, sub-steps included.
    residual : ndarray, shape (m,)
        Final scaled residual norm per point.
    times : ndarray, shape (m,)
    status : SweepStatus
        How the curve ended (``CONVERGED``/``PARTIAL``/``FAILED``) and, indexed, per point.
    message : str
    definition : {'all', 'first'}
        The modal-amplitude definition.
    mode : int
        The linear mode the curve started from (by increasing frequency).
    system : System
        The unforced system as given.
    special_points : tuple of ResponseSpecialPoint
        ``'fold'``: ω(a) has an extremum (located: ``value`` is ``a``); ``'internal_resonance'``:
        a higher harmonic's share of ``a²`` jumps between two points, or the amplitude turns
        (the curve cannot be followed in ``a`` there).
    unfolding : ndarray, shape (m,)
        ξ as solved (the unfolding parameter of a conservative system, zero to rounding).
    shares : ndarray, shape (m, H)
        Each harmonic's share of ``a²`` (definition ``'all'``).
    linear : tuple (float, float)
        The linear modal frequency and damping ratio the curve started from.
    raw_coefficients : ndarray, shape (m, n_dof, n_coef)
        Last iterate of every point, converged or not.
    problem_of : callable ``(damping_ratio, omega) -> OrbitProblem``
        The problem of a point (the damped system ``C − 2ξωM``), set by the analysis layer.
    exact : tuple of (ModeSolution or None), or None
        The exact EPMC orbit of each point (``nonlinear_mode(..., refine=True)`` or
        ``hbcore.refine(curve)``: event-driven shooting at the point's modal amplitude; ``None``
        where the HB point did not converge), or ``None`` when not refined.  From it:
        ``omega_exact``, ``damping_ratio_exact``, ``rms_exact`` and harmonic balance's error per
        point, ``omega_error``, ``damping_ratio_error``, ``rms_error`` (``docs/modes.md``).
    """

    amplitude: np.ndarray
    omega: np.ndarray
    damping_ratio: np.ndarray
    # coefficients, basis, converged, iterations, residual, times, status, message,
    # raw_coefficients, n_fev, n_jev: SweepPoints
    definition: str = "all"
    mode: int = 0
    system: object = field(default=None, repr=False, compare=False)
    special_points: tuple = ()
    unfolding: np.ndarray = field(default=None, repr=False)
    shares: np.ndarray = field(default=None, repr=False)
    linear: tuple = (float("nan"), float("nan"))
    problem_of: object = field(default=None, repr=False, compare=False)
    exact: tuple = field(default=None, repr=False, compare=False)

    parameter = "amplitude"


    # ------------------------------------------------------------------ the Curve interface
    @property
    def values(self):
        """``amplitude`` (a sweep over the modal amplitude: ``n_iter`` is ``iterations``,
        ``point_status`` the per-point ``status``)."""
        return self.amplitude


    @property
    def rms(self):
        """RMS of the orbit per point (mean included): (m,) or (m, n_dof)."""
        return per_dof(self.basis.rms(self.coefficients, include_mean=True))

    @property
    def rms_ac(self):
        """RMS with the mean removed, per point."""
        return per_dof(self.basis.rms(self.coefficients, include_mean=False))

    @property
    def amplitudes(self):
        """Harmonic amplitudes per point, (m, H+1) or (m, n_dof, H+1)."""
        return per_dof(self.basis.amplitudes(self.coefficients))

    @property
    def folds(self):
        """The special points of kind ``'fold'`` (extrema of ω(a))."""
        return tuple(p for p in self.special_points if p.kind == "fold")

    # ------------------------------------------------------------------ the exact orbits (refined)
    def _exact_measure(self, get, width=None):
        """``get(exact point)`` per point, NaN where not refined or not converged."""
        if self.exact is None:
            raise AttributeError("the curve is not refined: nonlinear_mode(..., refine=True) or hbcore.refine(curve)")
        shape = (self.n_points,) if width is None else (self.n_points, width)
        out = np.full(shape, np.nan)
        for i, e in enumerate(self.exact):
            if e is not None and e.success:
                out[i] = get(e)
        return out

    @property
    def exact_converged(self):
        """Per point: the exact orbit was found (refined curves)."""
        return np.array([e is not None and bool(e.success) for e in self.exact]) if self.exact is not None else None

    @property
    def omega_exact(self):
        """Modal frequency of the exact orbit per point (refined curves; NaN where not found)."""
        return self._exact_measure(lambda e: e.omega)

    @property
    def damping_ratio_exact(self):
        """Modal damping ratio of the exact orbit per point (refined curves)."""
        return self._exact_measure(lambda e: e.damping_ratio)

    @property
    def rms_exact(self):
        """RMS of the exact orbit per point, mean included: (m,) or (m, n_dof) (refined curves)."""
        n = self.coefficients.shape[1]
        return per_dof(self._exact_measure(lambda e: np.atleast_1d(e.rms), n))

    @property
    def omega_error(self):
        """Harmonic balance's error in ω per point, ``|ω_HB − ω| / ω`` against the exact orbit.

        A point reported as ``(−ω, −ξ)`` is the same orbit (only ``ξω`` enters the equations, and
        the coefficients of ``−ω`` describe the same ``q(τ)``): it is compared as ``(ω, ξ)``."""
        return np.abs(np.abs(self.omega) - self.omega_exact) / np.abs(self.omega_exact)

    @property
    def damping_ratio_error(self):
        """Harmonic balance's error in ξ per point, ``|ξ_HB − ξ| / |ξ|`` (``|ξ_HB − ξ|`` where ξ = 0)."""
        ref = self.damping_ratio_exact
        diff = np.abs(self.damping_ratio * np.where(self.omega < 0, -1.0, 1.0) - ref)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(ref != 0, diff / np.abs(ref), diff)

    @property
    def rms_error(self):
        """Harmonic balance's error in the rms per point: the largest ``|rms_HB − rms| / rms`` over the DOFs."""
        hb, ex = np.atleast_1d(self.rms), np.atleast_1d(self.rms_exact)
        rel = np.abs(hb - ex) / np.abs(ex)
        return rel if rel.ndim == 1 else np.max(rel, axis=1)

    COLUMNS = {
        **Curve.COLUMNS,
        "amplitude": ("modal amplitude a (docs/modes.md: definition 'all' or 'first')", "displacement·√mass"),
        "omega": ("modal frequency ω", "rad per unit time"),
        "damping_ratio": ("modal damping ratio ξ", "dimensionless"),
        "omega_exact": ("modal frequency of the exact orbit (refined curves: event-driven EPMC shooting)",
                        "rad per unit time"),
        "damping_ratio_exact": ("modal damping ratio of the exact orbit (refined curves)", "dimensionless"),
        "rms_exact": ("rms of the exact orbit, mean included (refined curves)", "displacement"),
        "omega_error": ("harmonic balance's error |ω − ω_exact| / ω_exact (refined curves)", "dimensionless"),
        "damping_ratio_error": ("harmonic balance's error |ξ − ξ_exact| / |ξ_exact| (refined curves)",
                                "dimensionless"),
        "rms_error": ("harmonic balance's largest relative rms error over the DOFs (refined curves)", "dimensionless"),
        "exact_status": ("status of the refinement (hbcore.refine of the point; refined curves)", "text"),
    }

    def table(self):
        """One dict per point: ``amplitude``, ``omega``, ``damping_ratio``, ``rms``, ``rms_ac``,
        ``converged``, ``status``, ``n_iter``, ``stable`` (empty); a refined curve adds
        ``omega_exact``, ``damping_ratio_exact``, ``rms_exact``, the three errors and ``exact_status``."""
        rows = super().table()
        for row, xi in zip(rows, self.damping_ratio):
            row["damping_ratio"] = float(xi)
        if self.exact is not None:
            rms = self.rms_exact
            for i, row in enumerate(rows):
                row.update(omega_exact=float(self.omega_exact[i]), damping_ratio_exact=float(self.damping_ratio_exact[i]))
                row.update(self._measure_columns("rms_exact", rms, i))
                row.update(omega_error=float(self.omega_error[i]), damping_ratio_error=float(self.damping_ratio_error[i]),
                           rms_error=float(self.rms_error[i]),
                           exact_status=str(self.exact[i].status) if self.exact[i] is not None else "NOT_RUN")
        return rows

    # ------------------------------------------------------------------ points
    def solution(self, i):
        """The :class:`ModeSolution` of point ``i`` (its ``problem`` the damped system at its ξ)."""
        ok = bool(self.status[i].ok)
        xi, om = float(self.damping_ratio[i]), float(self.omega[i])
        problem = self.problem_of(xi, om) if (ok and self.problem_of is not None) else None
        msg = "converged" if self.converged[i] else f"point {i} did not converge ({self.status[i]})"
        return ModeSolution(
            omega=om, coefficients=self.coefficients[i], basis=self.basis, success=bool(self.converged[i]),
            status=self.status[i], message=msg, n_iter=int(self.iterations[i]),
            residual_norms=np.array([self.residual[i]]), time=float(self.times[i]), problem=problem,
            last_iterate=None if ok or self.raw_coefficients is None else self.raw_coefficients[i],
            damping_ratio=xi, modal_amplitude=float(self.amplitude[i]), amplitude_definition=self.definition,
            mode=int(self.mode), free_system=self.system)

    # ------------------------------------------------------------------ modal synthesis
    def forced_response(self, force, omegas=None):
        """The forced response near resonance synthesised from the mode (single nonlinear mode theory).

        Under ``Re(f̂ e^{iΩτ})`` the response is taken to be the mode's orbit at the amplitude
        ``a`` (shifted in time) for which

            a² [(ω(a)² − Ω²)² + (2ξ(a)ω(a)Ω)²] = |φ₁(a)ᴴ f̂|²,      φ₁ = ψ₁/a,

        ``ψ₁ = c₁ − i s₁`` the first harmonic of the mode's orbit (``φ₁`` is the mass-normalised
        linear mode shape at small amplitude).  Solved for ``Ω²`` at each converged point of the
        mode (``omegas=None``: exact at the mode's amplitudes, both sides of the resonance), or
        for ``a`` at each Ω of ``omegas`` (cubic splines of ω, ξ, the modal force and the rms in
        ``log a`` between the mode's points: every root inside the mode's amplitude range, so
        both branches where the synthesised curve folds).

        Parameters
        ----------
        force : array_like, shape (n_dof,)
            ``f̂``, real or complex: ``f cos Ωτ`` is ``f̂ = f``, ``f sin Ωτ`` is ``f̂ = −1j·f``.
        omegas : array_like, shape (k,), optional
            Excitation frequencies.

        Returns
        -------
        ModalResponse
            Points ordered along the resonance curve: below the modal frequency (``Ω < ω(a)``,
            ``branch`` −1) by increasing ``a``, then above it (``branch`` +1) by decreasing ``a``.
        """
        from . import _validate
        from .errors import ArgumentError

        f = np.asarray(force, dtype=complex).ravel()
        n_dof = self.coefficients.shape[1]
        if f.shape != (n_dof,) or not np.all(np.isfinite(f)):
            raise ArgumentError(f"`force` must be {n_dof} finite numbers (one per DOF), got {force!r}.")
        ok = np.asarray(self.converged, dtype=bool)
        if ok.sum() < 2:
            raise ArgumentError(f"the mode has {int(ok.sum())} converged points; the synthesis needs two.")
        a, w, xi = self.amplitude[ok], self.omega[ok], self.damping_ratio[ok]
        A = self.coefficients[ok]
        psi1 = A[:, :, 2] - 1j * A[:, :, 1]
        F = np.abs(psi1.conj() @ f) / a
        rms = np.asarray(self.rms, dtype=float)[ok], np.asarray(self.rms_ac, dtype=float)[ok]
        if omegas is None:
            with np.errstate(invalid="ignore"):
                c = 1.0 - 2.0 * xi**2
                root = np.sqrt(w**4 * c * c - w**4 + (F / a) ** 2)
                low, high = w * w * c - root, w * w * c + root
            parts = []
            for side, u, order in ((-1, low, slice(None)), (1, high, slice(None, None, -1))):
                idx = np.arange(a.size)[order]
                keep = idx[np.isfinite(u[idx]) & (u[idx] > 0)]
                parts.append((side, keep, np.sqrt(u[keep])))
            om = np.concatenate([p[2] for p in parts])
            sel = np.concatenate([p[1] for p in parts])
            side = np.concatenate([np.full(p[1].size, p[0]) for p in parts])
            return _modal_response(self, f, om, a[sel], side, F[sel], w[sel], xi[sel], [r[sel] for r in rms],
                                   exact=True)
        return self._synthesis_on(f, _validate.frequencies("omegas", omegas), a, w, xi, F, rms)

    def _synthesis_on(self, f, omegas, a, w, xi, F, rms):
        """:meth:`forced_response` at given Ω: every root ``a`` of the synthesis equation."""
        import scipy.interpolate
        import scipy.optimize

        s = np.log(a)
        spl = [scipy.interpolate.CubicSpline(s, y) for y in (w, xi, F)]
        spl_rms = [scipy.interpolate.CubicSpline(s, r, axis=0) for r in rms]
        fine = np.concatenate([np.linspace(s[i], s[i + 1], 9)[:-1] for i in range(s.size - 1)] + [s[-1:]])

        def g(x, Om):
            ww, zz, ff = (p(x) for p in spl)
            return np.exp(2 * x) * ((ww * ww - Om * Om) ** 2 + (2 * zz * ww * Om) ** 2) - ff * ff

        pts = []
        for Om in omegas:
            gv = g(fine, Om)
            for k in np.nonzero(np.sign(gv[:-1]) * np.sign(gv[1:]) < 0)[0]:
                x = scipy.optimize.brentq(g, fine[k], fine[k + 1], args=(Om,), xtol=1e-14, rtol=1e-14)
                pts.append((Om, x, -1 if Om < spl[0](x) else 1))
        pts.sort(key=lambda p: (p[2], -p[2] * p[1]))  # below by increasing a, then above by decreasing a
        om = np.array([p[0] for p in pts])
        x = np.array([p[1] for p in pts])
        side = np.array([p[2] for p in pts], dtype=int)
        vals = [p(x) for p in spl]
        return _modal_response(self, f, om, np.exp(x), side, vals[2], vals[0], vals[1], [p(x) for p in spl_rms],
                               exact=False)

    # ------------------------------------------------------------------ drawing
    def plot(self, ax=None, *, color=None, label=None, mark_special=True):
        """ω(a) and ξ(a) on a logarithmic amplitude axis, one above the other.

        Parameters
        ----------
        ax : pair of Axes, optional
            Where to draw ω and ξ (default a new figure with two rows sharing the amplitude).

        Returns
        -------
        (Axes, Axes)
            The ω axes and the ξ axes.  Failed points are gaps; folds of ω(a) are marked.
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, (ax_w, ax_x) = plt.subplots(2, 1, sharex=True)
        else:
            ax_w, ax_x = ax
        a = self.amplitude
        ax_w.semilogx(a, self.omega, color=color, label=label)
        ax_x.semilogx(a, self.damping_ratio, color=color, label=label)
        if mark_special:
            for p in self.special_points:
                marker = "o" if p.kind == "fold" else "s"
                ax_w.plot([p.value], [p.omega], marker, color="k", mfc="none", label=p.kind)
        ax_w.set_ylabel("modal frequency ω")
        ax_x.set_ylabel("modal damping ratio ξ")
        ax_x.set_xlabel(f"modal amplitude a ({self.definition})")
        return ax_w, ax_x

    def __repr__(self):
        n_ok = int(np.sum(self.converged))
        span = f"a=[{self.amplitude.min():.4g}, {self.amplitude.max():.4g}]" if self.n_points else "no points"
        return (f"<NonlinearMode mode {self.mode}: {self.n_points} points in {span}, {n_ok} converged, "
                f"{len(self.special_points)} special points, Nh={self.basis.n_harmonics}>")


def _modal_response(mode, force, omega, amplitude, side, modal_force, w, xi, measures, *, exact):
    """The :class:`ModalResponse` of :meth:`NonlinearMode.forced_response`'s points."""
    phase = np.arctan2(2.0 * xi * w * omega, w * w - omega * omega)
    p = omega.size
    rms, rms_ac = measures
    for arr in (omega, amplitude, side, modal_force, phase, rms, rms_ac):
        arr.setflags(write=False)
    how = "at the mode's amplitudes" if exact else f"at {p} roots over the given Ω (splines in log a)"
    return ModalResponse(
        omega=omega, amplitude=amplitude, branch=side, modal_force=modal_force, phase=phase,
        modal_frequency=w, damping_ratio=xi, rms=rms, rms_ac=rms_ac, force=force, converged=np.ones(p, dtype=bool),
        iterations=np.zeros(p, dtype=int), status=["CONVERGED"] * p, mode=mode,
        message=f"single nonlinear mode synthesis of mode {mode.mode}: {p} points {how}")


@dataclass(frozen=True)
class ModalResponse(SweepCurve):
    """A forced response synthesised from a nonlinear mode (:meth:`NonlinearMode.forced_response`).

    A :class:`~hbcore.Curve` over the excitation frequency, its points ordered along the resonance
    curve (an Ω appears twice or three times where the curve folds).

    Attributes
    ----------
    omega : ndarray, shape (p,)
        Excitation frequency Ω per point.
    amplitude : ndarray, shape (p,)
        Modal amplitude ``a`` of the response.
    branch : ndarray of int, shape (p,)
        −1 below the modal frequency (``Ω < ω(a)``), +1 above.
    modal_force : ndarray, shape (p,)
        ``|φ₁(a)ᴴ f̂|``.
    phase : ndarray, shape (p,)
        Phase lag θ of the response behind the force, in ``[0, π]``:
        ``tan θ = 2ξωΩ/(ω² − Ω²)``.
    modal_frequency, damping_ratio : ndarray, shape (p,)
        ω(a) and ξ(a) of the mode at the point.
    rms, rms_ac : ndarray, shape (p,) or (p, n_dof)
        RMS of the mode's orbit at ``a`` (the synthesised response's), mean included / removed.
    force : ndarray of complex, shape (n_dof,)
    mode : NonlinearMode
    """

    omega: np.ndarray
    amplitude: np.ndarray
    branch: np.ndarray
    modal_force: np.ndarray
    phase: np.ndarray
    modal_frequency: np.ndarray
    damping_ratio: np.ndarray
    rms: np.ndarray
    rms_ac: np.ndarray
    force: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    status: SweepStatus
    message: str
    mode: object = field(default=None, repr=False, compare=False)
    special_points: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "status", SweepStatus(self.status))

    @property
    def n_fev(self):
        """Residual evaluations per point: none (a synthesis from the mode; its own work is the mode's)."""
        return np.zeros_like(self.iterations)

    @property
    def n_jev(self):
        """Jacobian evaluations per point: none."""
        return np.zeros_like(self.iterations)

    def solution(self, i):
        """The mode's :class:`~hbcore.results.ModeSolution` at point ``i``'s amplitude: the orbit the
        synthesis takes as the response (up to its phase lag ``phase[i]`` behind the force).

        Raises ``ValueError`` for a point between the mode's amplitudes (``omegas`` given to
        :meth:`NonlinearMode.forced_response`: its orbit would be an interpolation)."""
        i = point_index(i, self.n_points)
        hit = np.flatnonzero(self.mode.amplitude == self.amplitude[i])
        if hit.size == 0:
            raise ValueError(f"point {i} (a = {self.amplitude[i]:.6g}) lies between the mode's amplitudes; "
                             "forced_response(force) without `omegas` gives points on them.")
        return self.mode.solution(int(hit[0]))

    def table(self):
        """:meth:`hbcore.Curve.table` with ``amplitude``, ``branch`` and ``phase``."""
        rows = super().table()
        for row, a, b, th in zip(rows, self.amplitude, self.branch, self.phase):
            row.update(amplitude=float(a), branch=int(b), phase=float(th))
        return rows

    def plot(self, ax=None, *, measure="amplitude", color=None, label=None):
        """The synthesised resonance curve, ``amplitude`` (or ``rms``) against Ω, in the curve's order."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        y = self.amplitude if measure == "amplitude" else np.asarray(self.rms)
        ax.plot(self.omega, y, color=color, label=label or "modal synthesis")
        ax.set_xlabel("excitation frequency Ω")
        ax.set_ylabel("modal amplitude a" if measure == "amplitude" else "rms")
        return ax

    def __repr__(self):
        return f"<ModalResponse: {self.n_points} points, {self.message}>"
