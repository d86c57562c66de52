"""Studies ("scenes"): named, parameterised computations that write tidy result files.

A :class:`Scene` declares its parameters (:class:`Parameter`: default, type, bounds, choices),
computes a :class:`SceneOutput` (tables = lists of row dicts, matplotlib figures, metadata) and
:meth:`Scene.run` writes them: ``<out>/<table>.csv`` (one row per solved point), ``<out>/<scene>.json``
(versions, parameters, method, timings, file list) and ``<out>/<figure>.png``.  Every file is written
atomically (a temporary file in the same directory, then ``os.replace``), so an interrupted run
never leaves a half-written result.  Scenes are registered through the ``hbcore_register_scenes``
hook and run by ``hbcore run SCENE --set name=value``.

:func:`response_map` is the study helper behind contour maps: rows of a parameter, each a
warm-started :func:`~hbcore.frequency_response` sweep, optionally spread over a
``concurrent.futures`` executor.
"""

import abc
import csv
import io
import json
import math
import os
import platform
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Parameter",
    "Scene",
    "SceneOutput",
    "SceneResult",
    "response_map",
    "write_csv",
    "write_json",
    "write_figure",
    "atomic_write",
]

_KINDS = ("float", "int", "str", "bool", "floats", "ints")


# --------------------------------------------------------------------------------------------
# atomic writers
# --------------------------------------------------------------------------------------------
def atomic_write(path, data):
    """Write ``data`` (bytes or str) to ``path`` through a temporary file and ``os.replace``."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    if isinstance(data, str):
        data = data.encode("utf-8")
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:  # KeyboardInterrupt included: never leave the temporary behind
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def _cell(value):
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value)) if math.isfinite(value) else ("nan" if math.isnan(value) else str(float(value)))
    if isinstance(value, (list, tuple, np.ndarray)):
        return " ".join(_cell(v) for v in np.ravel(value))
    return str(value)


def write_csv(path, rows, columns=None):
    """Write a tidy CSV: one dict per row; columns default to the union of keys in first-seen order."""
    if columns is None:
        columns = []
        for row in rows:
            for key in row:
                if key not in columns:
                    columns.append(key)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([_cell(row.get(c, "")) for c in columns])
    return atomic_write(path, buf.getvalue())


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def write_json(path, obj):
    """Write ``obj`` as indented JSON (numpy values converted, non-finite floats as null)."""
    return atomic_write(path, json.dumps(_jsonable(obj), indent=2, sort_keys=False) + "\n")


def write_figure(path, figure, dpi=130):
    """Save a matplotlib ``figure`` as a PNG at ``path`` atomically (temp file, then rename)."""
    buf = io.BytesIO()
    figure.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return atomic_write(path, buf.getvalue())


# --------------------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Parameter:
    """Declaration of one scene parameter.

    Parameters
    ----------
    default : object
        Default value (``None`` allowed: "not set").
    help : str
    kind : {'float', 'int', 'str', 'bool', 'floats', 'ints'}
        ``floats``/``ints`` are lists, written comma-separated on the command line.
    choices : tuple, optional
        Allowed values (``str`` kinds).
    minimum, maximum : float, optional
        Bounds (each list element is checked too).
    strict_minimum : bool
        ``value > minimum`` instead of ``>=``.
    """

    default: object
    help: str = ""
    kind: str = "float"
    choices: tuple = None
    minimum: float = None
    maximum: float = None
    strict_minimum: bool = False

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"`kind` must be one of {list(_KINDS)}, got {self.kind!r}.")

    def _scalar(self, name, value, kind):
        if kind == "bool":
            if isinstance(value, str):
                low = value.strip().lower()
                if low in ("1", "true", "yes", "on"):
                    return True
                if low in ("0", "false", "no", "off"):
                    return False
                raise ValueError(f"`{name}` must be true/false, got {value!r}.")
            return bool(value)
        if kind == "str":
            value = str(value).strip()
            if self.choices is not None and value not in self.choices:
                raise ValueError(f"`{name}` must be one of {list(self.choices)}, got {value!r}.")
            return value
        try:
            num = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"`{name}` must be a number, got {value!r}.") from None
        if not math.isfinite(num):
            raise ValueError(f"`{name}` must be finite, got {value!r}.")
        if kind == "int":
            if num != int(num):
                raise ValueError(f"`{name}` must be an integer, got {value!r}.")
            num = int(num)
        lo, hi = self.minimum, self.maximum
        if lo is not None and (num <= lo if self.strict_minimum else num < lo):
            rel = ">" if self.strict_minimum else ">="
            raise ValueError(f"`{name}` must be {rel} {lo}" + (f" and <= {hi}" if hi is not None else "") + f", got {value!r}.")
        if hi is not None and num > hi:
            raise ValueError(f"`{name}` must be <= {hi}" + (f" and >= {lo}" if lo is not None else "") + f", got {value!r}.")
        return num

    def convert(self, name, value):
        """Parse (strings from the command line) and validate ``value``; returns the clean value."""
        if value is None:
            return None
        if self.kind in ("floats", "ints"):
            if isinstance(value, str):
                parts = [p for p in value.replace(";", ",").split(",") if p.strip()]
            else:
                parts = list(np.atleast_1d(value))
            if not parts:
                raise ValueError(f"`{name}` must be a comma-separated list of numbers, got {value!r}.")
            kind = self.kind[:-1]
            return [self._scalar(name, p, kind) for p in parts]
        return self._scalar(name, value, self.kind)

    def describe(self):
        """One-line summary for ``hbcore list``."""
        extra = []
        if self.choices:
            extra.append("one of " + "|".join(map(str, self.choices)))
        if self.minimum is not None or self.maximum is not None:
            lo = "" if self.minimum is None else f"{'>' if self.strict_minimum else '>='}{self.minimum}"
            hi = "" if self.maximum is None else f"<={self.maximum}"
            extra.append(" ".join(x for x in (lo, hi) if x))
        default = ",".join(map(str, self.default)) if isinstance(self.default, (list, tuple)) else self.default
        tail = f" [{'; '.join(extra)}]" if extra else ""
        return f"{self.kind}={default}{tail}  {self.help}"


# --------------------------------------------------------------------------------------------
# scenes
# --------------------------------------------------------------------------------------------
@dataclass
class SceneOutput:
    """What :meth:`Scene.compute` returns.

    Attributes
    ----------
    tables : dict
        File stem -> list of row dicts (one row per solved point: parameters + outputs).
    figures : dict
        File stem -> matplotlib ``Figure``.
    metadata : dict
        Extra metadata (method, per-part timings, numbers quoted in reports).
    """

    tables: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)


@dataclass(frozen=True)
class SceneResult:
    """Outcome of :meth:`Scene.run`: the files written, the resolved parameters, the timings."""

    scene: str
    out_dir: str
    files: tuple
    parameters: dict
    metadata: dict
    elapsed: float
    output: SceneOutput = field(repr=False, default=None)


class Scene(abc.ABC):
    """Base class of a study.

    Contract for implementers:

    1. Set ``name`` (the registry key, also the JSON file stem) and ``title`` (one line).
    2. Declare ``parameters``: a dict name -> :class:`Parameter`.  :meth:`resolve` rejects
       unknown names (naming the valid ones) and out-of-range values.
    3. Implement :meth:`compute` ``(params, *, progress) -> SceneOutput``; ``params`` is the
       resolved dict, ``progress`` is for :class:`hbcore._progress.ProgressBar` (``None``: on
       when stderr is a terminal; ``False``: off).  Put every parameter and output of a solved
       point in its table row, so that every reported number can be traced to a CSV row.
    4. Optionally override :meth:`check` for cross-parameter validation, and set
       ``default_run = True`` to be part of ``hbcore run`` without a scene name.
    """

    name = None
    title = ""
    parameters = {}
    #: Part of ``hbcore run`` without a scene name (the default job, e.g. a paper reproduction).
    default_run = False

    def resolve(self, overrides=None):
        """Defaults updated by ``overrides`` (strings or values), parsed and validated."""
        overrides = dict(overrides or {})
        unknown = sorted(set(overrides) - set(self.parameters))
        if unknown:
            raise ValueError(
                f"scene {self.name!r} has no parameter(s) {unknown}; valid parameters: {sorted(self.parameters)}."
            )
        params = {}
        for key, spec in self.parameters.items():
            value = overrides.get(key, spec.default)
            params[key] = spec.convert(key, value)
        self.check(params)
        return params

    def check(self, params):
        """Cross-parameter validation hook (raise ``ValueError``); default: nothing."""

    @abc.abstractmethod
    def compute(self, params, *, progress=None):
        """Run the study and return a :class:`SceneOutput`."""

    def versions(self):
        """Versions recorded in the metadata (override to add a plugin's version)."""
        import numpy, scipy

        from . import __version__

        return {"hbcore": __version__, "numpy": numpy.__version__, "scipy": scipy.__version__,
                "python": platform.python_version()}

    def run(self, out_dir, overrides=None, *, progress=None):
        """Resolve parameters, compute, and write CSV/JSON/PNG files atomically into ``out_dir``."""
        params = self.resolve(overrides)
        t0 = time.perf_counter()
        output = self.compute(params, progress=progress)
        elapsed_compute = time.perf_counter() - t0
        os.makedirs(out_dir, exist_ok=True)
        files = []
        for stem, rows in output.tables.items():
            files.append(write_csv(os.path.join(out_dir, f"{stem}.csv"), rows))
        for stem, fig in output.figures.items():
            files.append(write_figure(os.path.join(out_dir, f"{stem}.png"), fig))
        elapsed = time.perf_counter() - t0
        meta = {
            "scene": self.name,
            "title": self.title,
            "parameters": params,
            "versions": self.versions(),
            "timings": {"compute_s": elapsed_compute, "total_s": elapsed},
            "files": [os.path.basename(f) for f in files] + [f"{self.name}.json"],
        }
        meta.update(output.metadata)
        files.append(write_json(os.path.join(out_dir, f"{self.name}.json"), meta))
        return SceneResult(self.name, os.fspath(out_dir), tuple(files), params, meta, elapsed, output)

    def __repr__(self):
        return f"<Scene {self.name!r}: {self.title}>"


# --------------------------------------------------------------------------------------------
# maps
# --------------------------------------------------------------------------------------------
def response_map(build, rows, omegas, basis=None, *, newton=None, executor=None, progress=None):
    """Frequency responses for many parameter rows, as ``(FrequencyResponse, seconds)`` pairs.

    Kept for the scene helpers; it delegates to :func:`hbcore.maps.response_map` (the public
    ``hbcore.response_map``, which returns a :class:`~hbcore.ResponseMap`).  ``rows`` are dicts
    of ``build`` keyword arguments; ``executor`` an optional ``concurrent.futures.Executor``.

    Returns
    -------
    list of (FrequencyResponse, float)
        Per row, its sweep and wall time in seconds, in the order of ``rows``.
    """
    from .maps import response_map as _response_map

    return list(_response_map(build, list(rows), omegas, basis, executor=executor, newton=newton,
                              progress=progress))
