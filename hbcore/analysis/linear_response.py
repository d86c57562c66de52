"""Layer: analysis.  The linear response of a periodic steady state to a small harmonic probe.

A periodic solution ``x*(τ)`` (period ``T``, fundamental ``ω = 2π/T = Ω/ν``) of a forced,
time-varying or autonomous system is probed by a small force ``ε Re(e^{iΩ_p τ})`` on DOF
``input``.  To first order in ``ε`` the response obeys the ``T``-periodic linearisation, whose
solution is ``δq(τ) = ε Re(e^{iΩ_p τ} p(τ))`` with ``p`` ``T``-periodic (Floquet–Bloch), i.e.

    δq(τ) = ε Re Σ_k H_k(Ω_p) e^{i(Ω_p + kω)τ},

``H_k`` the *harmonic transfer function*: sideband ``k`` of the response at ``Ω_p + kω``, in the
solution's own time origin.  ``H_0`` is the direct response; ``H_{±1}, H_{±2}, ...`` are the
sidebands the time variation of the linearisation (the orbit itself, a periodic load) mixes in.

Two methods (``docs/linear_response.md``):

``'hill'``
    ``p`` in the solution's Fourier basis (complex coefficients in the layout of
    :mod:`hbcore.fourier`): the Hill pencil that stability builds
    (:meth:`hbcore.stability.Hill.pencil`) at ``s = iΩ_p``,
    ``(J − Ω_p² J₂ + iΩ_p J₁) p̂ = f̂``, ``f̂`` the unit mean of DOF ``input`` — the Jacobian of the
    harmonic-balance residual with the frequency shift ``Ω_p``; one dense solve per probe.
``'saltation'``
    For a refined solution (:func:`hbcore.refine`: the exact, possibly non-smooth orbit): the
    variational equation of the exact orbit with its saltation matrices, forced by the probe,
    integrated over one period and closed by ``δy(T) = e^{iΩ_p T} δy(0)``
    (:func:`hbcore.orbit.bloch.bloch_response`).

:func:`linear_response` returns a :class:`LinearResponse`.
"""

import time
from dataclasses import dataclass, field

import numpy as np

from .. import _validate
from .._io import write_csv
from ..errors import ArgumentError, ArgumentTypeError
from ..orbit.assembly import needs_balance
from ..status import Outcome, Status

__all__ = ["LinearResponse", "linear_response", "LINEAR_RESPONSE_METHODS"]

#: The methods of :func:`linear_response` (``method=None`` picks one: see there).
LINEAR_RESPONSE_METHODS = ("hill", "saltation")

#: A probe within this relative distance of a harmonic ``mω`` is refused (the sidebands coincide
#: with the harmonics and each other; for a limit cycle the pencil is singular there).
HARMONIC_TOL = 1e-9

#: Complex entries of the dense Hill pencils solved at once (probes × N²).
_BATCH_ENTRIES = 4_000_000


@dataclass(frozen=True)
class LinearResponse(Outcome):
    """The harmonic transfer function of a periodic steady state (:func:`linear_response`).

    Attributes
    ----------
    probe_omegas : ndarray, shape (P,)
        Probe frequencies ``Ω_p``.
    omega : float
        The solution's excitation (or cycle) frequency ``Ω``.
    fundamental : float
        ``ω = 2π/T = Ω/ν``, the spacing of the sidebands.
    spectra : ndarray of complex, shape (P, n_dof, 2H + 1)
        ``H_k`` of every DOF for ``k = −H..H`` (index ``H + k``): the response of each DOF to a
        unit probe on ``input``.
    input, output : int
        The probed DOF and the DOF :meth:`transfer` reads by default.
    sidebands : tuple of int
        The sidebands :meth:`plot` and :meth:`table` show.
    method : str
        ``'hill'`` or ``'saltation'``.
    status : Status
        ``OK``, or ``PARTIAL`` when some probes hit a Floquet exponent (singular: NaN there).
    message : str
    n_solves : int
        Linear solves (one per probe).
    n_steps : int
        Integrator steps (``'saltation'``; 0 for ``'hill'``).
    n_fev : int
        Evaluations of the variational matrix and of the orbit's field (``'saltation'``).
    time : float
        Wall time (s).
    """

    probe_omegas: np.ndarray
    omega: float
    fundamental: float
    spectra: np.ndarray = field(repr=False)
    input: int = 0
    output: int = 0
    sidebands: tuple = (0,)
    method: str = "hill"
    # status, message, time: Outcome
    n_solves: int = 0
    n_steps: int = 0
    n_fev: int = 0

    @property
    def success(self):
        """``True`` when every probe has an answer."""
        return self.status.ok

    @property
    def n_harmonics(self):
        """``H``: the sidebands ``k = −H..H`` held."""
        return (self.spectra.shape[-1] - 1) // 2

    def _k(self, k):
        H = self.n_harmonics
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or abs(int(k)) > H:
            raise ArgumentError(f"`k` must be an integer sideband in [-{H}, {H}] (the solution's harmonics), got {k!r}.")
        return int(k)

    def transfer(self, k=0, output=None):
        """``H_k(Ω_p)``: amplitude of DOF ``output`` (default :attr:`output`) at ``Ω_p + kω`` per
        unit probe amplitude, complex, shape (P,); ``δq(τ) = Re Σ_k H_k e^{i(Ω_p + kω)τ}``."""
        k = self._k(k)
        d = self.output if output is None else _dof("output", output, self.spectra.shape[1])
        return self.spectra[:, d, self.n_harmonics + k].copy()

    def frequencies(self, k=0):
        """``Ω_p + kω``, shape (P,): where sideband ``k`` sits."""
        return self.probe_omegas + self._k(k) * self.fundamental

    #: Meaning and unit of the columns of :meth:`table` (``k`` a sideband).
    COLUMNS = {
        "probe_omega": ("probe frequency Ω_p", "rad per unit time"),
        "abs_k": ("|H_k|: amplitude of the output DOF at Ω_p + kω per unit probe", "output per unit force"),
        "re_k": ("real part of H_k (the solution's time origin)", "output per unit force"),
        "im_k": ("imaginary part of H_k", "output per unit force"),
    }

    def table(self):
        """One row per probe: ``probe_omega`` and, per sideband ``k`` of :attr:`sidebands`,
        ``abs_k{k:+d}``, ``re_k{k:+d}``, ``im_k{k:+d}`` (e.g. ``abs_k-1``, ``abs_k+0``)."""
        rows = []
        cols = {k: self.transfer(k) for k in self.sidebands}
        for i, w in enumerate(self.probe_omegas):
            row = {"probe_omega": float(w)}
            for k, h in cols.items():
                row.update({f"abs_k{k:+d}": float(abs(h[i])), f"re_k{k:+d}": float(h[i].real),
                            f"im_k{k:+d}": float(h[i].imag)})
            rows.append(row)
        return rows

    def to_csv(self, path):
        """Write :meth:`table` to ``path`` atomically (:func:`hbcore.write_csv`); returns the path."""
        rows = self.table()
        write_csv(path, rows, columns=list(rows[0]))
        return path

    def plot(self, ax=None, *, sidebands=None, output=None):
        """``|H_k|`` against ``Ω_p`` on a log scale, one line per sideband (default :attr:`sidebands`)."""
        if ax is None:
            import matplotlib.pyplot as plt

            _, ax = plt.subplots()
        ks = self.sidebands if sidebands is None else tuple(sidebands)
        d = self.output if output is None else output
        for k in ks:
            ax.semilogy(self.probe_omegas, np.abs(self.transfer(k, d)), label=f"$k = {k:+d}$" if k else "$k = 0$")
        ax.set_xlabel(r"probe frequency $\Omega_p$")
        ax.set_ylabel(rf"$|H_k|$ (DOF {d} at $\Omega_p + k\omega$, probe on DOF {self.input})")
        ax.legend()
        return ax

    def __repr__(self):
        w = self.probe_omegas
        return (f"<LinearResponse ({self.method}) {self.status.name}: {w.size} probes in [{w.min():.4g}, {w.max():.4g}], "
                f"input {self.input} -> output {self.output}, sidebands {list(self.sidebands)}, ω = {self.fundamental:.6g}>")


def _dof(name, value, n_dof):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ArgumentTypeError(f"`{name}` must be a DOF index (an integer in [0, {n_dof - 1}]), got {value!r}.")
    if not 0 <= int(value) < n_dof:
        raise ArgumentError(f"`{name}` must be a DOF index in [0, {n_dof - 1}] (the system has {n_dof} DOFs), "
                            f"got {value}.")
    return int(value)


def _probes(values, fundamental):
    probes = _validate.frequencies("probe_omegas", np.atleast_1d(values) if np.ndim(values) == 0 else values)
    r = probes / fundamental
    m = np.rint(r)
    bad = np.nonzero(np.abs(r - m) <= HARMONIC_TOL * np.maximum(1.0, np.abs(r)))[0]
    if bad.size:
        i = int(bad[0])
        raise ArgumentError(
            f"`probe_omegas[{i}]` = {float(probes[i])!r} is harmonic {int(m[i])} of the orbit (m·ω, ω = 2π/T = "
            f"{float(fundamental)!r}): there the sidebands Ω_p + kω fall onto the orbit's harmonics and onto each "
            "other, so they cannot be told apart (and a limit cycle's linearisation is singular); probe "
            "between the harmonics.")
    return probes


def _sidebands(value, H):
    if value is None:
        return tuple(range(-min(2, H), min(2, H) + 1))
    try:
        ks = tuple(value)
    except TypeError:
        ks = (value,)
    for k in ks:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or abs(int(k)) > H:
            raise ArgumentError(f"`sidebands` must be integers in [-{H}, {H}] (the solution's {H} harmonics), "
                                f"got {value!r}.")
    if not ks:
        raise ArgumentError("`sidebands` must name at least one sideband, got an empty sequence.")
    return tuple(int(k) for k in ks)


def linear_response(solution, probe_omegas, *, input=0, output=0, sidebands=None, method=None, oversample=None,
                    n_steps=None):
    """The harmonic transfer function of a periodic steady state (module docstring).

    Parameters
    ----------
    solution : Solution
        A converged periodic solution: forced (:func:`hbcore.solve`, a curve's ``solution(i)``),
        a limit cycle (:func:`hbcore.limit_cycle`) or a refined exact orbit (:func:`hbcore.refine`).
    probe_omegas : array_like, shape (P,)
        Probe frequencies ``Ω_p > 0``, none a harmonic ``mω`` of the orbit (``ω = 2π/T``).
    input : int
        DOF the probe force ``Re(e^{iΩ_p τ})`` acts on.
    output : int
        DOF :meth:`LinearResponse.transfer` reads by default (every DOF is computed).
    sidebands : sequence of int, optional
        Sidebands ``k`` for :meth:`~LinearResponse.plot` and :meth:`~LinearResponse.table`
        (default ``−2..2``, within the basis' ``±H``); :meth:`~LinearResponse.transfer` takes any.
    method : {None, 'hill', 'saltation'}
        ``None``: ``'saltation'`` for a refined solution (its ``orbit`` is set), ``'hill'``
        otherwise.  ``'saltation'`` needs a refined solution.
    oversample : int, optional
        ``'hill'``: sample the element partials on a finer grid (:class:`hbcore.stability.Hill`).
    n_steps : int, optional
        ``'saltation'``: Magnus steps per period (:func:`hbcore.orbit.bloch.bloch_response`).

    Returns
    -------
    LinearResponse

    Raises
    ------
    ArgumentError
        An unconverged solution (not an answer), a probe that is not finite and positive or is a
        harmonic of the orbit, a DOF index out of range, sidebands outside ``±H``, an unknown
        method or ``'saltation'`` without a refined solution.
    """
    from ..results import Solution

    t0 = time.perf_counter()
    if not isinstance(solution, Solution):
        raise ArgumentTypeError(f"`solution` must be an hbcore.Solution (a periodic steady state), got "
                                f"{type(solution).__name__}.")
    if not solution.success:
        raise ArgumentError(f"`solution` did not converge (status {solution.status.name}: {solution.message}); the "
                            "linear response of a non-answer means nothing: solve it first.")
    if solution.problem is None:
        raise ArgumentError("`solution` carries no problem (system); solve it with hbcore.solve.")
    basis = solution.basis
    fundamental = 2.0 * np.pi / basis.period(solution.omega)
    probes = _probes(probe_omegas, fundamental)
    n_dof = solution.n_dof
    input = _dof("input", input, n_dof)
    output = _dof("output", output, n_dof)
    H = basis.n_freq
    ks = _sidebands(sidebands, H)
    refined = solution.orbit is not None
    if method is None:
        method = "saltation" if refined else "hill"
    _validate.one_of("method", method, set(LINEAR_RESPONSE_METHODS))
    if method == "saltation" and not refined:
        raise ArgumentError("`method`='saltation' needs a refined solution (hbcore.refine: the exact orbit and its "
                            "saltation matrices); this one is harmonic balance's: use method='hill' or refine it.")
    n_steps_taken, n_fev = 0, 0
    if method == "hill":
        spectra = _hill(solution, probes, input, oversample)
    else:
        from ..orbit.bloch import bloch_response

        if n_steps is not None:
            n_steps = _validate.positive_int("n_steps", n_steps)
        force = np.zeros(n_dof)
        force[input] = 1.0
        spectra, work = bloch_response(solution.orbit, force, probes, H, n_steps=n_steps)
        n_steps_taken, n_fev = work["n_steps"], work["n_fev"]
    bad = ~np.all(np.isfinite(spectra), axis=(1, 2))
    if bad.any():
        status = Status.PARTIAL
        message = (f"{int(bad.sum())} of {probes.size} probes hit a Floquet exponent (singular linearisation, NaN "
                   f"there), the first at Ω_p = {probes[bad][0]:.10g}")
    else:
        status = Status.OK
        message = f"harmonic transfer function at {probes.size} probes ({method})"
    return LinearResponse(probe_omegas=probes, omega=float(solution.omega), fundamental=float(fundamental),
                          spectra=spectra, input=input, output=output, sidebands=ks, method=method, status=status,
                          message=message, n_solves=int(probes.size), n_steps=int(n_steps_taken), n_fev=int(n_fev),
                          time=time.perf_counter() - t0)


def _hill(solution, probes, input, oversample):
    """Complex harmonics of ``p`` from the Hill pencil at ``s = iΩ_p``: (P, n_dof, 2H + 1)."""
    from ..stability.hill import Hill, complex_harmonics

    problem = solution.problem
    for i, e in enumerate(problem.elements):
        if needs_balance(e):
            raise ArgumentError(
                f"method 'hill' needs local element laws, but nonlinearities[{i}] ({e!r}) uses the harmonic-balance "
                "balance force (a DLFT law, set-valued: its linearisation needs the switches); refine the solution "
                "(hbcore.refine) and take the exact orbit's response (method 'saltation').")
    hill = Hill(oversample=oversample)
    pencil = hill.pencil(problem, np.asarray(solution.coefficients).ravel(), solution.omega)
    if pencil.periodic_tangent:
        i = pencil.periodic_tangent[0]
        raise ArgumentError(
            f"method 'hill': nonlinearities[{i}] ({problem.elements[i]!r}) is an element with memory whose "
            "harmonic-balance tangent holds for T-periodic perturbations only (what stability needs); the response "
            "to a probe at Ω_p is not T-periodic, so that tangent would give a wrong answer (a stuck slider's "
            "offset is free for a periodic perturbation, not for a probe); refine the solution (hbcore.refine) "
            "and take the exact orbit's response (method 'saltation').")
    N = pencil.J.shape[0]
    nc = solution.basis.n_coef
    rhs = np.zeros(N, dtype=complex)
    rhs[input * nc] = 1.0  # the unit mean of DOF `input`: the probe's periodic factor is 1
    out = np.empty((probes.size, N), dtype=complex)
    chunk = max(1, _BATCH_ENTRIES // (N * N))
    for lo in range(0, probes.size, chunk):
        Z = pencil.matrix(1j * probes[lo:lo + chunk])
        for i, Zi in enumerate(Z):
            try:
                out[lo + i] = np.linalg.solve(Zi, rhs)
            except np.linalg.LinAlgError:  # exactly at a Floquet exponent
                out[lo + i] = np.nan
    return complex_harmonics(out.reshape(probes.size, solution.n_dof, nc), solution.basis)
