"""Layer: application.  Studies ("scenes"): named, parameterised computations that write tidy result files.

A :class:`Scene` declares its parameters (:class:`Parameter`: default, type, bounds, choices),
computes a :class:`SceneOutput` (tables = lists of row dicts, matplotlib figures, metadata) and
:meth:`Scene.run` writes them: ``<out>/<table>.csv`` (one row per solved point), ``<out>/<scene>.json``
(versions, parameters, method, timings, file list), ``<out>/<figure>.png`` and
``<out>/<scene>.manifest.json``.  Scenes are registered through the ``hbcore_register_scenes``
hook and run by ``hbcore run SCENE --set name=value``.

How a run publishes (so that the files of one scene always come from one run)
-------------------------------------------------------------------------------
1. The output directory is checked before any work (:func:`_prepare_out`): it must be a
   directory, or creatable, and writable; else :class:`~hbcore.OutputError`.
2. The run takes an exclusive lock on ``<out>/.hbcore.lock`` (``fcntl.flock``; released by the
   kernel when the process ends, however it ends) and removes the file when it ends (a killed
   run leaves it; the next run takes it over).  A second writer into the same directory is
   refused at once with :class:`~hbcore.OutputError` naming the holder, before it computes.
3. Files are written into a staging directory ``<out>/.staging-<run id>/``, then the manifest
   (run id, scene, parameters, versions, start/end time, every file with its sha256), then
   each file is renamed into ``<out>`` with ``os.replace`` (atomic per file), the manifest
   last, with SIGINT/SIGTERM held back during the renames.  An interrupted run publishes
   nothing and removes its staging directory; a staging directory left by a killed process
   is removed by the next run that holds the lock.
4. Files get the mode ``0666 & ~umask`` (0644 under the usual umask 022), like any file the
   user creates.

A reader checks that a set of files belongs together by the manifest: ``run_id`` equals the
JSON's ``run_id`` and every listed sha256 matches.

:func:`response_map` is kept as a spelling of the one :func:`hbcore.response_map` (rows of a
parameter, each a warm-started :func:`~hbcore.frequency_response` sweep, optionally spread over
a ``concurrent.futures`` executor), returning the same :class:`~hbcore.ResponseMap`.
"""

import abc
import contextlib
import datetime
import hashlib
import io
import json
import math
import os
import platform
import shutil
import signal
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass, field

import numpy as np

# the atomic writers live one layer down (the results' to_csv uses them too); their public home is here
from ._io import atomic_write, confined_path, write_csv
from .errors import OutputError, PublishError

try:  # POSIX; elsewhere runs are not locked (staging and the manifest still apply)
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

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
#: Default most items of a list parameter (``floats``/``ints``), like the ``maximum=`` of the
#: scalar size parameters: ``--set omegas=...`` cannot bypass an ``n_omega`` cap.
MAX_LIST_ITEMS = 10_000
LOCK_NAME = ".hbcore.lock"
STAGING_PREFIX = ".staging-"


# --------------------------------------------------------------------------------------------
# output directories: validation, lock, staged publication
# --------------------------------------------------------------------------------------------
def _prepare_out(out_dir, argname="out_dir"):
    """Check (and create) an output directory before any work; returns its absolute path.

    Raises
    ------
    OutputError
        Naming ``argname``, the value and the reason (empty, a file, not creatable, not
        writable).
    """
    try:
        text = os.fspath(out_dir)
    except TypeError:
        raise OutputError(f"`{argname}` must be a directory path, got {out_dir!r}.") from None
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if not text.strip():
        raise OutputError(f"`{argname}` must be a directory path, got {out_dir!r} (empty).")
    path = os.path.abspath(text)
    if os.path.exists(path) and not os.path.isdir(path):
        raise OutputError(f"`{argname}` must be a directory, got {text!r}: it exists and is not a directory.")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"`{argname}` {text!r} cannot be created: {exc.strerror or exc}.") from None
    try:  # the real test of writability (os.access says yes to root on read-only mounts)
        fd, probe = tempfile.mkstemp(prefix=".hbcore-probe-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"`{argname}` {text!r} is not writable: {exc.strerror or exc}.") from None
    return path


_HELD = {}  # abs out dir -> [fd, depth]: locks this process holds (re-entrant per process)
_HELD_LOCK = threading.Lock()


@contextlib.contextmanager
def output_lock(out_dir, argname="out_dir"):
    """Hold the exclusive run lock of ``out_dir`` (re-entrant within one process).

    Raises
    ------
    OutputError
        When another process holds it (its pid and start time are named).
    """
    path = _prepare_out(out_dir, argname)
    with _HELD_LOCK:
        held = _HELD.get(path)
        if held is not None:
            held[1] += 1
    if held is not None:
        try:
            yield path
        finally:
            with _HELD_LOCK:
                held[1] -= 1
        return
    lock_path = os.path.join(path, LOCK_NAME)
    while True:
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise OutputError(f"`{argname}` {out_dir!r}: cannot create the lock file {lock_path}: {exc.strerror or exc}.") from None
        if fcntl is None:
            break
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "unknown process"
            os.close(fd)
            raise OutputError(
                f"`{argname}` {out_dir!r} is in use by another hbcore run ({holder}); wait for it to "
                "finish or choose another output directory (two runs never write into one directory)."
            ) from None
        # The holder removes the file when it ends: a lock taken on a file already unlinked (opened
        # just before that) guards nothing, so take it again on the file now at the path.
        try:
            if os.stat(lock_path).st_ino == os.fstat(fd).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    try:
        if fcntl is not None:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()}, since {_utc_now()}\n".encode(), 0)
            for name in os.listdir(path):  # left by a killed run: we hold the lock, nobody else writes
                if name.startswith(STAGING_PREFIX):
                    shutil.rmtree(os.path.join(path, name), ignore_errors=True)
        with _HELD_LOCK:
            _HELD[path] = [fd, 1]
        try:
            yield path
        finally:
            with _HELD_LOCK:
                del _HELD[path]
            if fcntl is not None:  # removed while still held (see above): no lock file is left behind
                with contextlib.suppress(OSError):
                    os.unlink(lock_path)
    finally:
        os.close(fd)  # releases the flock


def _utc_now():
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds")


def _sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT/SIGTERM back (main thread, POSIX) so a few renames happen all or none."""
    can = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
    if can:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        if can:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _publish(staging, out_dir, names):
    """Rename ``names`` (manifest last) from ``staging`` into ``out_dir``; returns the paths."""
    out = []
    with _signals_held():
        for name in names:
            target = os.path.join(out_dir, name)
            os.replace(os.path.join(staging, name), target)
            out.append(target)
        if hasattr(os, "O_DIRECTORY"):
            dfd = os.open(out_dir, os.O_RDONLY | os.O_DIRECTORY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
    return out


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
    max_items : int, optional
        Most elements of a list (``floats``/``ints``); default :data:`MAX_LIST_ITEMS`.
    """

    default: object
    help: str = ""
    kind: str = "float"
    choices: tuple = None
    minimum: float = None
    maximum: float = None
    strict_minimum: bool = False
    max_items: int = None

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
        if (lo is not None and (num <= lo if self.strict_minimum else num < lo)) or (hi is not None and num > hi):
            raise ValueError(f"`{name}` must be {self._range()}, got {value!r}.")
        return num

    def _range(self):
        lo, hi = self.minimum, self.maximum
        if lo is not None and hi is not None:
            return f"in {'(' if self.strict_minimum else '['}{lo}, {hi}]"
        if lo is not None:
            return f"{'>' if self.strict_minimum else '>='} {lo}"
        return f"<= {hi}"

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
            cap = MAX_LIST_ITEMS if self.max_items is None else self.max_items
            if len(parts) > cap:
                raise ValueError(f"`{name}` has {len(parts)} values; at most {cap} are allowed.")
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
    columns : dict
        File stem -> {column: (meaning, unit)} for the tables (unit ``'dimensionless'`` where
        there is none).  :meth:`Scene.run` writes it into the JSON sidecar (``"columns"``), so
        every CSV column is explained next to the file; columns left out are listed there as
        ``"undocumented"``.
    """

    tables: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
    columns: dict = field(default_factory=dict)


def column_metadata(output):
    """``{table: {column: {"meaning", "unit"}}}`` for every column of every table of ``output``."""
    out = {}
    for stem, rows in output.tables.items():
        names = []
        for row in rows:
            names.extend(k for k in row if k not in names)
        known = output.columns.get(stem, {})
        out[stem] = {c: ({"meaning": known[c][0], "unit": known[c][1]} if c in known
                         else {"meaning": "undocumented", "unit": "undocumented"}) for c in names}
    return out


def unconverged_points(output):
    """``(failed, total)`` over the table rows that carry a ``converged`` flag."""
    flags = [row["converged"] for rows in output.tables.values() for row in rows if "converged" in row]
    return sum(1 for f in flags if not f), len(flags)


@dataclass(frozen=True)
class SceneResult:
    """Outcome of :meth:`Scene.run`: the files published (manifest last), the resolved parameters, the timings, the run id."""

    scene: str
    out_dir: str
    files: tuple
    parameters: dict
    metadata: dict
    elapsed: float
    output: SceneOutput = field(repr=False, default=None)
    #: Identifier shared by the scene's JSON and manifest (``uuid4().hex``).
    run_id: str = ""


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

    #: ``pool=`` of :meth:`pool` (``'fixed'``: every scene's pool takes its ``max_workers`` whatever
    #: the load; a class attribute, so that a benchmark or test can set it on ``hbcore.Scene``)
    pool_policy = "auto"

    def pool(self, max_workers):
        """Processes for this study's independent tasks: a :class:`~hbcore.analysis.maps.TaskPool`
        of at most ``max_workers``, sized at its first ``map`` by the cores free to this process
        as a map's pool is (serial with one core free), one set of workers for every later
        ``map``.  Use it as a context manager and record its ``schedule`` in the metadata."""
        from .analysis.maps import TaskPool

        return TaskPool(max_workers, pool=self.pool_policy)

    def versions(self):
        """Versions recorded in the metadata (override to add a plugin's version)."""
        import numpy, scipy

        from . import __version__

        return {"hbcore": __version__, "numpy": numpy.__version__, "scipy": scipy.__version__,
                "python": platform.python_version()}

    def run(self, out_dir, overrides=None, *, progress=None):
        """Resolve parameters, compute, and publish the CSV/PNG/JSON files and the manifest into ``out_dir``.

        ``out_dir`` is checked and locked before computing (:class:`~hbcore.OutputError` if it is
        unusable or another run holds it); the files are staged and renamed into place together
        (see the module docstring).  An exception or interrupt publishes nothing.
        """
        params = self.resolve(overrides)
        with output_lock(out_dir) as out_path:
            confined_path(out_path, self.name, ".manifest.json", "scene name")  # before any work
            run_id = uuid.uuid4().hex
            started = _utc_now()
            t0 = time.perf_counter()
            output = self.compute(params, progress=progress)
            elapsed_compute = time.perf_counter() - t0
            for kind, stems in (("table", output.tables), ("figure", output.figures)):
                for stem in stems:  # every file stays inside the output folder: checked before writing
                    confined_path(out_path, stem, ".csv" if kind == "table" else ".png",
                                  f"scene {self.name!r}: {kind} name")
            try:
                files, meta, elapsed = self._publish_output(out_path, output, params, run_id, started, t0,
                                                            elapsed_compute)
            except OSError as exc:  # disk full, I/O error, quota: one line, nothing published
                raise PublishError(
                    f"scene {self.name!r}: its results could not be written into {os.fspath(out_dir)!r}: "
                    f"{exc.strerror or exc}{f' ({exc.filename})' if exc.filename else ''}; nothing of this run "
                    "was published and earlier files are unchanged."
                ) from exc
        return SceneResult(self.name, os.fspath(out_dir), tuple(files), params, meta, elapsed, output, run_id)

    def _publish_output(self, out_path, output, params, run_id, started, t0, elapsed_compute):
        """Stage the files, write the manifest, rename them into ``out_path``; ``(files, meta, elapsed)``."""
        staging = tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{run_id[:12]}-", dir=out_path)
        try:
            names = []
            for stem, rows in output.tables.items():
                names.append(os.path.basename(write_csv(os.path.join(staging, f"{stem}.csv"), rows)))
            for stem, fig in output.figures.items():
                names.append(os.path.basename(write_figure(os.path.join(staging, f"{stem}.png"), fig)))
            elapsed = time.perf_counter() - t0
            meta = {
                "scene": self.name,
                "title": self.title,
                "run_id": run_id,
                "parameters": params,
                "versions": self.versions(),
                "timings": {"compute_s": elapsed_compute, "total_s": elapsed},
                "files": names + [f"{self.name}.json"],
            }
            meta.update(output.metadata)
            meta["columns"] = column_metadata(output)
            failed, total = unconverged_points(output)
            meta["unconverged_points"] = {"failed": failed, "total": total}
            names.append(os.path.basename(write_json(os.path.join(staging, f"{self.name}.json"), meta)))
            manifest_name = f"{self.name}.manifest.json"
            manifest = {
                "run_id": run_id,
                "scene": self.name,
                "parameters": params,
                "hbcore_version": self.versions().get("hbcore"),
                "started_utc": started,
                "finished_utc": _utc_now(),
                "pid": os.getpid(),
                "files": [{"name": n, "sha256": _sha256(os.path.join(staging, n)),
                           "bytes": os.path.getsize(os.path.join(staging, n))} for n in names],
            }
            write_json(os.path.join(staging, manifest_name), manifest)
            files = _publish(staging, out_path, names + [manifest_name])
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return files, meta, elapsed

    def __repr__(self):
        return f"<Scene {self.name!r}: {self.title}>"


# --------------------------------------------------------------------------------------------
# maps
# --------------------------------------------------------------------------------------------
def response_map(build, rows, omegas, basis=None, **options):
    """The one :func:`hbcore.response_map` under its older scene-helper spelling (kept working).

    ``hbcore.scenes.response_map(build, rows, omegas, basis, newton=, executor=, progress=)``
    is :func:`hbcore.maps.response_map` with the same arguments (every keyword of it is
    accepted) and returns its :class:`~hbcore.ResponseMap`.  Code written for the former return
    value, a list of ``(FrequencyResponse, seconds)`` pairs, keeps working: a map iterates,
    indexes (``m[i]``) and has ``len`` like that list.
    """
    from .maps import response_map as _response_map  # lazy: maps run sweeps, scenes only publish files

    return _response_map(build, list(rows), omegas, basis, **options)
