"""Stage 10 of the data flow: matplotlib helpers that take an Axes (or make one) and return it.

matplotlib is imported lazily inside the functions, so ``import hbcore`` never needs it.
"""

import numpy as np

__all__ = ["plot_response", "plot_multipliers"]

_MARKERS = {"fold": ("o", "k"), "branch_point": ("s", "tab:purple"), "period_doubling": ("D", "tab:red"),
            "neimark_sacker": ("^", "tab:green")}


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots()
    return ax


def plot_response(branch, ax=None, *, measure="rms_ac", dof=0, label=None, color=None, mark_special=True):
    """Plot a :class:`~hbcore.ResponseBranch`: stable parts solid, unstable dashed, special points marked.

    Parameters
    ----------
    branch : ResponseBranch
    ax : matplotlib Axes, optional
    measure : {'rms_ac', 'rms'} or callable ``f(branch) -> ndarray, shape (m,)``
    dof : int
        Degree of freedom for multi-DOF measures.
    label, color : optional
    mark_special : bool

    Returns
    -------
    matplotlib Axes
    """
    ax = _axes(ax)
    y = measure(branch) if callable(measure) else getattr(branch, measure)
    y = np.asarray(y)
    if y.ndim == 2:
        y = y[:, dof]
    x = branch.values
    stable = branch.stable if branch.stable is not None else np.ones(x.size, dtype=bool)
    line = None
    # Split into runs of equal stability; neighbouring runs share their end point.
    edges = np.nonzero(stable[1:] != stable[:-1])[0] + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [x.size - 1]])
    for k, (a, b) in enumerate(zip(starts, ends)):
        style = "-" if stable[a] else "--"
        kw = {"color": color if line is None else line.get_color()}
        line, = ax.plot(x[a:b + 1], y[a:b + 1], style, label=label if k == 0 else None, **kw)
    if mark_special:
        seen = set()
        for p in branch.special_points:
            marker, c = _MARKERS.get(p.kind, ("x", "gray"))
            if callable(measure):  # a user measure is known only at the points: bracket midpoint
                value = 0.5 * (y[p.index] + y[min(p.index + 1, y.size - 1)])
            else:
                value = float(_measure_at(p, branch, measure, dof)[0])
            ax.plot([p.value], [value], marker, color=c, mfc="none", ms=7,
                    label=p.kind.replace("_", " ") if p.kind not in seen else None)
            seen.add(p.kind)
    ax.set_xlabel(branch.parameter)
    ax.set_ylabel(measure if isinstance(measure, str) else "response")
    return ax


def _measure_at(p, branch, measure, dof):
    inc = measure == "rms"
    return branch.basis.rms(p.coefficients, include_mean=inc)[dof:dof + 1]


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
    ax.set_xlabel("Re μ")
    ax.set_ylabel("Im μ")
    return ax
