"""Layer: results.  Matplotlib helpers that take an Axes (or make one) and return it.

One convention for every curve (HarmonicBalance.jl's plot recipes are the model): stable parts
solid, unstable parts dashed (only where stability was computed), folds and bifurcations
marked, a legend that names the line styles and the markers, mathtext axis labels.  The default
measure is ``rms`` *with* the mean, as the paper plots θ_rms.

matplotlib is imported lazily inside the functions, so ``import hbcore`` never needs it.
"""

import numpy as np

__all__ = ["plot_response", "plot_curve", "plot_multipliers", "plot_bifurcation_curve"]

_MARKERS = {"fold": ("o", "k"), "corner": ("v", "tab:orange"), "branch_point": ("s", "tab:purple"),
            "period_doubling": ("D", "tab:red"), "neimark_sacker": ("^", "tab:green"),
            "cusp": ("^", "k"), "turning_point": ("<", "tab:blue"), "bogdanov_takens": ("*", "tab:red"),
            "fold_hopf": ("P", "tab:purple")}
#: Axis labels of the built-in measures (mathtext) of a 1-DOF curve; several DOFs name the DOF
#: (:func:`measure_label`).
MEASURE_LABELS = {"rms": r"$x_\mathrm{rms}$", "rms_ac": r"$x_\mathrm{rms}$ (mean removed)",
                  "mean": r"$\bar{x}$", "norm": r"$\Vert x \Vert_2$"}
#: Legend entry of a curve drawn without a stability verdict at its points.
NOT_JUDGED = "stability not computed"
PARAMETER_LABELS = {"omega": r"$\Omega$", "forcing_scale": r"forcing scale $\lambda$",
                    "damping_scale": r"damping scale $\lambda$", "lam": r"$\lambda$",
                    "omega1": r"$\omega_1$", "omega2": r"$\omega_2$", "family": r"$\lambda$"}


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots()
    return ax


def _values(curve, measure, dof):
    y = measure(curve) if callable(measure) else getattr(curve, measure)
    y = np.asarray(y, dtype=float)
    if y.ndim == 2:
        y = y[:, dof]
    return y


def _runs(stable):
    """(start, end) index pairs of runs of equal stability; neighbouring runs share an end point."""
    edges = np.nonzero(stable[1:] != stable[:-1])[0] + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [stable.size - 1]])
    return list(zip(starts, ends))


def _draw_curve(ax, x, y, stable, *, color, label, style_legend):
    """Solid where stable, dashed where not; ``style_legend`` adds the 'stable'/'unstable' entries."""
    line = None
    have = stable is not None
    stable = stable if have else np.ones(x.size, dtype=bool)
    for k, (a, b) in enumerate(_runs(stable)):
        style = "-" if stable[a] else "--"
        kw = {"color": color if line is None else line.get_color()}
        line, = ax.plot(x[a:b + 1], y[a:b + 1], style, label=label if k == 0 else None, **kw)
    if have and style_legend:
        for flag, style, name in ((True, "-", "stable"), (False, "--", "unstable")):
            if np.any(stable == flag) and name not in _legend_names(ax):
                ax.plot([], [], style, color="0.3", label=name)
    return line


def _legend_names(ax):
    return {h.get_label() for h in ax.get_lines()}


def _mark(ax, points, y_of):
    names = _legend_names(ax)
    for p in points:
        marker, c = _MARKERS.get(p.kind, ("x", "gray"))
        name = p.kind.replace("_", " ")
        x = p.value if hasattr(p, "value") else p.lam  # ResponseSpecialPoint or the generic SpecialPoint
        ax.plot([x], [y_of(p)], marker, color=c, mfc="none", ms=7, mew=1.5,
                label=name if name not in names else None)
        names.add(name)


def _special_measure(curve, measure, dof, y):
    """Measure of a special point: from its coefficients for the built-in measures."""
    def y_of(p):
        if not callable(measure) and measure in ("rms", "rms_ac", "mean") and hasattr(p, "coefficients"):
            c = np.asarray(p.coefficients)
            if measure == "mean":
                return float(c[dof, 0])
            return float(curve.basis.rms(c, include_mean=measure == "rms")[dof])
        i = min(max(p.index, 0), y.size - 1)  # a user measure is known only at the points
        return float(np.nanmean(y[i:i + 2]))
    return y_of


def measure_label(measure, *, dof=None, symbol=None, unit=None):
    r"""The axis label of a built-in measure: ``$x_\mathrm{rms}$`` for one DOF, ``$q_{1,\mathrm{rms}}$``
    for DOF 1 of several (``dof``), ``symbol`` (mathtext without ``$``, e.g. ``r'\theta'``)
    instead of x/q, and `` (unit)`` when ``unit`` is given."""
    if measure not in ("rms", "rms_ac", "mean"):
        text = MEASURE_LABELS.get(measure, measure)
    else:
        base = symbol if symbol is not None else ("x" if dof is None else "q")
        sub = "" if dof is None else f"{dof}"
        if measure == "mean":
            text = rf"$\bar{{{base}}}_{{{sub}}}$" if sub else rf"$\bar{{{base}}}$"
        else:
            text = rf"${base}_{{{sub},\mathrm{{rms}}}}$" if sub else rf"${base}_\mathrm{{rms}}$"
            if measure == "rms_ac":
                text += " (mean removed)"
    return f"{text} ({unit})" if unit else text


def _labels(ax, parameter, measure, *, dof=None, symbol=None, unit=None):
    ax.set_xlabel(PARAMETER_LABELS.get(parameter, parameter))
    if isinstance(measure, str):
        ax.set_ylabel(measure_label(measure, dof=dof, symbol=symbol, unit=unit))


def _dof_of(curve, measure, dof):
    """``dof`` when the curve's measure has several DOFs (the label names it), else ``None``."""
    if callable(measure) or not isinstance(measure, str) or measure not in ("rms", "rms_ac", "mean"):
        return None
    try:
        y = np.asarray(getattr(curve, measure))
    except AttributeError:
        return None
    return dof if y.ndim == 2 and y.shape[1] > 1 else None


def plot_response(curve, ax=None, *, measure="rms", dof=0, label=None, color=None, mark_special=True,
                  legend=True, symbol=None, unit=None):
    """Plot a response curve: stable parts solid, unstable dashed, folds and bifurcations marked.

    Parameters
    ----------
    curve : Curve or SteadyStates
        Any :class:`~hbcore.Curve`: a :class:`~hbcore.ResponseBranch` (stability drawn where it
        was computed; also a branch of limit cycles); a :class:`~hbcore.FrequencyResponse` (one state per Ω; unconverged points
        are gaps and the jumps of the sweep thin dotted lines; also an adaptive sweep); a
        :class:`~hbcore.ResponseMap` (every row's sweep); a :class:`~hbcore.TorusResponse`
        (against ``values``, gaps at failed points); a
        :class:`~hbcore.SteadyStates` (every branch); a generic :class:`~hbcore.Branch`
        (``measure`` defaults to ``'norm'``).
    ax : matplotlib Axes, optional
    measure : {'rms', 'rms_ac', 'mean'} or callable ``f(curve) -> ndarray, shape (m,)``
        ``'rms'`` includes the mean (the paper's θ_rms).
    dof : int
        Degree of freedom for multi-DOF measures.
    label, color : optional
        Label and colour of the curve.
    mark_special : bool
        Mark folds, corners and bifurcations.
    legend : bool
        Draw the legend (line styles, markers and ``label``; the branches of a
        :class:`~hbcore.SteadyStates` by number).
    symbol, unit : str, optional
        The measured quantity's mathtext symbol (default ``x``, or ``q_d`` naming the DOF of a
        multi-DOF curve) and unit of the y label (:func:`measure_label`).

    Returns
    -------
    matplotlib Axes
    """
    ax = _axes(ax)
    names = dict(symbol=symbol, unit=unit)
    # Dispatch on what the curve has (duck typing keeps this module free of imports).
    if hasattr(curve, "branches") and hasattr(curve, "states_at"):  # SteadyStates
        many = len(curve.branches) > 1
        for k, br in enumerate(curve.branches):
            name = f"{label + ', ' if label else ''}branch {k}" if many else label
            plot_response(br, ax, measure=measure, dof=dof, color=color or f"C{k % 10}",
                          label=name, mark_special=mark_special, legend=False, **names)
    elif hasattr(curve, "lam") and hasattr(curve, "tangent"):  # generic Branch
        _plot_branch(curve, ax, measure="norm" if measure == "rms" else measure, label=label, color=color,
                     mark_special=mark_special)
    elif hasattr(curve, "responses") and hasattr(curve, "rows"):  # ResponseMap: every row's sweep
        for k, (fr, value) in enumerate(zip(curve.responses, curve.rows)):
            plot_response(fr, ax, measure=measure, dof=dof, color=f"C{k % 10}", label=f"{label or 'row'} {value}",
                          mark_special=mark_special, legend=False, **names)
    elif hasattr(curve, "jumped"):  # FrequencyResponse: one state per Ω
        _plot_sweep(curve, ax, measure=measure, dof=dof, label=label, color=color, mark_special=mark_special)
        _labels(ax, "omega", measure, dof=_dof_of(curve, measure, dof), **names)
    else:
        y = _values(curve, measure, dof)
        _draw_curve(ax, np.asarray(curve.values, dtype=float), y, curve.stable, color=color, label=label,
                    style_legend=True)
        if mark_special:
            _mark(ax, curve.special_points, _special_measure(curve, measure, dof, y))
        _labels(ax, curve.parameter, measure, dof=_dof_of(curve, measure, dof), **names)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")
    return ax


def _plot_sweep(fr, ax, *, measure, dof, label, color, mark_special):
    y = _values(fr, measure, dof)
    x = np.asarray(fr.omega, dtype=float)
    jumped = fr.jumped if fr.jumped is not None else np.zeros(x.size, dtype=bool)
    cut = np.nonzero(jumped)[0]
    pieces = np.split(np.arange(x.size), cut)
    line = None
    for k, idx in enumerate(pieces):
        kw = {"color": color if line is None else line.get_color()}
        line, = ax.plot(x[idx], y[idx], "-", label=label if k == 0 else None, **kw)
    for i in cut:  # the jump of the sweep: from the last state before it to the one after
        prev = i - 1
        ax.plot([x[prev], x[i]], [y[prev], y[i]], ":", color=line.get_color(), lw=0.8)
    if mark_special:
        _mark(ax, fr.special_points, _special_measure(fr, measure, dof, y))


def _plot_branch(br, ax, *, measure, label, color, mark_special):
    if callable(measure):
        y = np.asarray(measure(br), dtype=float)
    elif measure == "norm":
        y = br.norm
    else:
        y = np.asarray(br.record[measure], dtype=float)
    ax.plot(br.lam, y, "-", color=color, label=label)
    if mark_special:
        names = _legend_names(ax)
        for p in br.special_points:
            marker, c = _MARKERS.get(p.kind, ("x", "gray"))
            value = np.linalg.norm(p.x) if measure == "norm" else float(np.mean(y[p.index:p.index + 2]))
            ax.plot([p.lam], [value], marker, color=c, mfc="none", ms=7, mew=1.5,
                    label=p.kind if p.kind not in names else None)
            names.add(p.kind)
    ax.set_xlabel(r"$\lambda$")
    ax.set_ylabel(MEASURE_LABELS.get(measure, measure) if isinstance(measure, str) else "")


def plot_curve(x, y, stable=None, ax=None, *, color=None, label=None, parameter="omega", measure="rms",
               legend=True, symbol=None, unit=None):
    """Draw one curve given as plain arrays by the conventions of :func:`plot_response`.

    For curves whose stability was computed elsewhere, e.g. by :func:`hbcore.refine` on the
    exact orbit of each point: solid where stable, dashed
    where unstable when every point has a verdict; when only some points have one, the curve is
    drawn dash-dot (legend: "stability not computed") and the judged points are marked (filled
    ``o`` stable, ``x`` unstable), so a verdict is never drawn where it was not computed.

    Parameters
    ----------
    x, y : array_like, shape (m,)
        Parameter and measure; NaN in ``y`` (an unconverged point) leaves a gap.
    stable : array_like of bool or None, shape (m,), optional
        Verdict per point; ``None`` (or NaN) where it was not computed.  ``None``: no stability.
    ax : matplotlib Axes, optional
    color, label : optional
    parameter, measure : str
        Axis labels (as in :func:`plot_response`).
    legend : bool
        Draw the legend (the curve's label, line styles and markers).
    symbol, unit : str, optional
        Of the y label, as in :func:`plot_response`.

    Returns
    -------
    matplotlib Axes
    """
    ax = _axes(ax)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if stable is None:
        verdict = np.full(x.size, None, dtype=object)
    else:
        verdict = np.array([None if (v is None or (isinstance(v, float) and np.isnan(v))) else bool(v)
                            for v in stable], dtype=object)
    known = np.array([v is not None for v in verdict], dtype=bool)
    finite = np.isfinite(y)
    if known[finite].all() and known.any():  # a verdict at every point drawn: solid / dashed runs
        _draw_curve(ax, x, y, np.array([bool(v) if v is not None else True for v in verdict]), color=color,
                    label=label, style_legend=True)
    else:  # no verdict, or some: the line says nothing (dash-dot), the judged points are marked
        line, = ax.plot(x, y, "-." if known.any() else "-", color=color, label=label)
        names = _legend_names(ax)
        if known.any() and NOT_JUDGED not in names:
            ax.plot([], [], "-.", color="0.3", label=NOT_JUDGED)
            names.add(NOT_JUDGED)
        for flag, marker, name in ((True, "o", "stable"), (False, "x", "unstable")):
            sel = known & finite & np.array([v is flag for v in verdict], dtype=bool)
            if sel.any():  # filled: open circles are the time-domain references in the house's figures
                ax.plot(x[sel], y[sel], marker, color=line.get_color(), ms=5, mew=1.5)
                if name not in names:  # a neutral legend entry, as for the line styles
                    ax.plot([], [], marker, color="0.3", ms=5, mew=1.5, label=name)
                    names.add(name)
    _labels(ax, parameter, measure, symbol=symbol, unit=unit)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")
    return ax


def plot_multipliers(multipliers, ax=None, *, color=None, label=None):
    """Floquet multipliers in the complex plane with the unit circle.

    Parameters
    ----------
    multipliers : array_like of complex, shape (m,) or (n_points, m)
        One set, or the sets of a branch (all plotted).
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes
    """
    ax = _axes(ax)
    mu = np.ravel(np.asarray(multipliers, dtype=complex))
    t = np.linspace(0, 2 * np.pi, 361)
    ax.plot(np.cos(t), np.sin(t), "-", color="0.6", lw=0.8)
    inside = np.abs(mu) <= 1 + 1e-6
    ax.plot(mu.real[inside], mu.imag[inside], ".", color=color or "tab:blue", label=label)
    ax.plot(mu.real[~inside], mu.imag[~inside], "x", color="tab:red",
            label="unstable" if np.any(~inside) else None)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(r"$\mathrm{Re}\,\mu$")
    ax.set_ylabel(r"$\mathrm{Im}\,\mu$")
    return ax


def plot_bifurcation_curve(curve, ax=None, *, label=None, color=None, mark_special=True, legend=True):
    """Draw a :class:`~hbcore.analysis.BifurcationCurve` in the (λ, Ω) plane, like a bifurcation diagram.

    The curve is one line (its kind the default label); cusps (``^``), turning points and the
    other codimension-2 points are marked and named in the legend.  Returns the Axes.
    """
    ax = _axes(ax)
    x = np.asarray(curve.values, dtype=float)
    y = np.asarray(curve.omega, dtype=float)
    name = label if label is not None else curve.kind.replace("_", " ")
    ax.plot(x, y, "-", color=color, label=name)
    if mark_special and curve.special_points:
        _mark(ax, curve.special_points, lambda p: p.omega)
    ax.set_xlabel(PARAMETER_LABELS.get(curve.parameter, curve.parameter))
    ax.set_ylabel(r"$\Omega$")
    if legend:
        ax.legend(loc="best", fontsize="small")
    return ax
