"""Layer: application.  The plugin manager: built-ins and entry-point plugins, merged into named registries.

* ``BUILTIN_PLUGINS`` are modules of hbcore registered exactly like third-party plugins.
* Third-party plugins are found through the entry-point group ``hbcore``
  (``[project.entry-points.hbcore] my_name = "my_package"``).
* Environment switches (read when a manager is built):

  ``HBCORE_LOAD_PLUGINS``
      unset: load every entry point; ``0`` or empty: load none; ``a,b``: load only the entry
      points (or distributions) with these names.  A name that is neither is an error
      (:class:`~hbcore.PluginError` naming the unknown and the installed names).
  ``HBCORE_PREFER_PLUGINS``
      ``a,b``: these plugins (entry-point, distribution or plugin names) are taken first, in
      this order, so a name they register wins over the same name of any other plugin, the
      built-ins included (``hbcore --plugin a`` says the same for one command).
  ``HBCORE_TRACE_PLUGINS``
      ``1``: pluggy's hook-call tracing, written to the ``hbcore.plugins`` logger (level INFO;
      the ``hbcore`` command sends it to stderr).

Order and duplicates
--------------------
Plugins are taken in a fixed order that does not depend on how entry points lie on disk:
the preferred plugins (above), then the built-ins (``BUILTIN_PLUGINS``), then the first-party
distributions (``FIRST_PARTY``, shipped with hbcore), then every other entry point sorted by
distribution name (then entry-point name), then ``plugins=`` in the order given.  Of two
registrations of one name the earlier plugin's wins; the later *entry* is dropped (reported
with both plugins named), never the rest of the later plugin.

Isolation
---------
A plugin that cannot be used is *skipped*, never allowed to break the others: an entry point
that fails to import (any ``BaseException``: a ``sys.exit()`` or a ``KeyboardInterrupt`` the
plugin raises itself), a plugin pluggy refuses (a hook name without a hookspec, a name already
taken), a registration hook that raises (again any ``BaseException``) or answers something else
than a dict or a list.  A user's SIGINT/SIGTERM during loading is not the plugin's fault: it is
passed on.  One malformed *entry* of an answer (a value of the wrong type, a name with a path
separator, scene metadata of the wrong type) or a name taken by an earlier plugin drops that
entry only.  Each such plugin or entry is reported once, with a :class:`~hbcore.PluginWarning`
naming the plugin and its entry point, and listed by :func:`plugin_failures` (and ``hbcore
plugins``); a skipped plugin is unregistered from the manager.

Registries (:func:`get_registry`) map a name to a class or callable and remember which plugin
provided it.  Every registration hook is called once per manager, one plugin at a time through
pluggy's hook caller (``pm.subset_hook_caller``), so that tracing applies and every name keeps
the plugin that gave it.

Tests build their own manager with :func:`make_plugin_manager` instead of touching the global
one returned by :func:`get_plugin_manager`.
"""

import contextlib
import importlib
import importlib.metadata
import logging
import os
import signal
import threading
import warnings
from dataclasses import dataclass

import pluggy

from . import hookspecs
from .errors import PluginError, PluginWarning

__all__ = [
    "BUILTIN_PLUGINS",
    "ENTRY_POINT_GROUP",
    "FIRST_PARTY",
    "PluginFailure",
    "make_plugin_manager",
    "get_plugin_manager",
    "get_registry",
    "registry_origins",
    "plugin_info",
    "plugin_failures",
]

logger = logging.getLogger(__name__)

ENTRY_POINT_GROUP = hookspecs.PROJECT_NAME
#: hbcore's own plugin modules, registered like any other plugin.
BUILTIN_PLUGINS = ("hbcore.builtin", "hbcore.models")
#: Distributions shipped with hbcore (``plugins/``): after the built-ins, before other entry points.
FIRST_PARTY = ("hbcore-coulomb-pwm", "hbcore-contact")

_LOCK = threading.Lock()
_STATE_LOCK = threading.RLock()
_GLOBAL = None


@dataclass(frozen=True)
class PluginFailure:
    """A plugin that was skipped, or one entry of a plugin that was dropped, and why.

    Attributes
    ----------
    plugin : str
        Plugin (entry-point or object) name.
    entry_point : str or None
        ``"name = value"`` of its entry point; ``None`` for a plugin registered directly.
    stage : {'import', 'register', 'hook', 'result', 'duplicate'}
        Where it failed: importing the entry point, registering with pluggy (unknown hook,
        name taken), calling a registration hook, the hook's answer (or one entry of it), or a
        name already registered by another plugin.
    reason : str
    item : str or None
        ``"scene 'frf'"`` when only that entry was dropped (the plugin's other registrations
        stand); ``None`` when the whole plugin was skipped.
    """

    plugin: str
    entry_point: str
    stage: str
    reason: str
    item: str = None

    def __str__(self):
        where = f"entry point {self.entry_point!r} of group {ENTRY_POINT_GROUP!r}" if self.entry_point \
            else "registered directly, no entry point"
        if self.item is not None:
            return f"hbcore plugin {self.plugin!r} ({where}): its {self.item} was dropped: {self.reason}"
        return f"hbcore plugin {self.plugin!r} ({where}) was skipped: {self.reason}"


def _entry_points():
    return list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))


def _dist_name(ep):
    dist = getattr(ep, "dist", None)
    return dist.metadata["Name"] if dist is not None else None


def _selected_entry_points(selection, source):
    eps = _entry_points()
    if selection is not None:
        known = {ep.name for ep in eps} | {d for d in map(_dist_name, eps) if d}
        unknown = sorted(selection - known)
        if unknown:
            raise PluginError(
                f"{source} names unknown plugin(s) {unknown}; installed entry points of group "
                f"{ENTRY_POINT_GROUP!r}: {sorted(ep.name for ep in eps)}, their distributions: "
                f"{sorted(d for d in map(_dist_name, eps) if d)} (use 0 or empty to load none)."
            )
    return [ep for ep in eps if selection is None or ep.name in selection or _dist_name(ep) in selection]


def _parse_selection(value):
    if value is None:
        return None
    value = value.strip()
    if value in ("", "0"):
        return set()
    return {part.strip() for part in value.split(",") if part.strip()}


def _sort_key(ep):
    """Entry-point order: first-party distributions first, then by distribution and entry-point name."""
    dist = _dist_name(ep) or ""
    first = FIRST_PARTY.index(dist) if dist in FIRST_PARTY else len(FIRST_PARTY)
    return (first, dist.lower(), dist, ep.name)


@contextlib.contextmanager
def _user_signals():
    """Note a SIGINT/SIGTERM arriving while plugins load, so that it is told from a plugin's own.

    A plugin that raises ``KeyboardInterrupt`` (or ``SystemExit``) is skipped; the same exception
    caused by the user's signal is passed on.  The handler in force (Python's, or the
    ``hbcore`` command's) still runs: it is wrapped, not replaced.
    """
    state = {"received": False}
    old = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            prev = signal.getsignal(sig)
            if callable(prev):
                def handler(signum, frame, prev=prev):
                    state["received"] = True
                    return prev(signum, frame)

                old[sig] = prev
                signal.signal(sig, handler)
    try:
        yield state
    finally:
        for sig, prev in old.items():
            signal.signal(sig, prev)


def _plugin_fault(exc, signals):
    """Is ``exc`` a plugin's own failure (to be reported), not the user's signal or a real exit?"""
    return not signals["received"] and not isinstance(exc, GeneratorExit)


def make_plugin_manager(*, load_entrypoints=None, builtins=True, plugins=(), prefer=None):
    """Build a new plugin manager; plugins that cannot be used are skipped and reported.

    Parameters
    ----------
    load_entrypoints : bool, set of str or None
        ``None``: follow ``HBCORE_LOAD_PLUGINS``; ``True``: all entry points; ``False``: none;
        a set of names: only those entry points (or distributions).
    builtins : bool
        Register ``BUILTIN_PLUGINS``.
    plugins : iterable of (module or object)
        Extra plugin objects to register (tests); named after ``__name__`` or their type.
    prefer : sequence of str or None
        Plugins (entry-point, distribution or plugin names) taken first, in this order: the
        names they register win over every other plugin's.  ``None``: follow
        ``HBCORE_PREFER_PLUGINS``.

    Returns
    -------
    pluggy.PluginManager
        With extra attributes ``hbcore_dist_info`` (plugin name -> (distribution, version)) and
        ``hbcore_failures`` (list of :class:`PluginFailure`, see :func:`plugin_failures`).

    Raises
    ------
    PluginError
        When ``load_entrypoints`` (or ``HBCORE_LOAD_PLUGINS``) names a plugin that is not
        installed, or ``prefer`` (``HBCORE_PREFER_PLUGINS``) one that is not loaded.  A plugin
        that is installed but broken is skipped with a :class:`~hbcore.PluginWarning` instead.
    """
    if load_entrypoints is None:
        selection = _parse_selection(os.environ.get("HBCORE_LOAD_PLUGINS"))
        source = f"HBCORE_LOAD_PLUGINS={os.environ.get('HBCORE_LOAD_PLUGINS')!r}"
    elif load_entrypoints is True:
        selection, source = None, "load_entrypoints"
    elif load_entrypoints is False:
        selection, source = set(), "load_entrypoints"
    elif isinstance(load_entrypoints, str):
        raise PluginError(f"`load_entrypoints` must be None, a bool or a set of names, got {load_entrypoints!r}.")
    else:
        selection, source = set(load_entrypoints), f"`load_entrypoints`={sorted(load_entrypoints)!r}"
    if prefer is None:
        env = os.environ.get("HBCORE_PREFER_PLUGINS", "")
        prefer, prefer_source = [p.strip() for p in env.split(",") if p.strip()], f"HBCORE_PREFER_PLUGINS={env!r}"
    elif isinstance(prefer, str):
        raise PluginError(f"`prefer` must be a sequence of plugin names, got {prefer!r}.")
    else:
        prefer, prefer_source = [str(p) for p in prefer], f"`prefer`={list(prefer)!r}"
    selected = sorted(_selected_entry_points(selection, source) if selection != set() else [], key=_sort_key)

    pm = pluggy.PluginManager(hookspecs.PROJECT_NAME)
    pm.add_hookspecs(hookspecs)
    pm.hbcore_dist_info = {}
    pm.hbcore_failures = []
    pm.hbcore_entry_points = {}
    if os.environ.get("HBCORE_TRACE_PLUGINS", "").strip() not in ("", "0"):
        pm.trace.root.setwriter(lambda *msg: logger.info("%s", " ".join(map(str, msg)).strip()))
        pm.enable_tracing()
    version = _hbcore_version()
    # (name, object or entry point, entry-point label, distribution info): in the documented order
    candidates = []
    if builtins:
        candidates += [(m, importlib.import_module(m), None, ("hbcore", version)) for m in BUILTIN_PLUGINS]
    for ep in selected:
        dist = getattr(ep, "dist", None)
        info = (dist.metadata["Name"], dist.version) if dist is not None else (ep.value, "unknown")
        candidates.append((ep.name, ep, f"{ep.name} = {ep.value}", info))
    for obj in plugins:
        name = getattr(obj, "__name__", None) or type(obj).__name__
        candidates.append((name, obj, None, (name, getattr(obj, "__version__", "unknown"))))
    if prefer:
        known = {c[0] for c in candidates} | {c[3][0] for c in candidates if c[2] is not None}
        unknown = [p for p in prefer if p not in known]
        if unknown:
            raise PluginError(f"{prefer_source} (`hbcore --plugin`) names plugin(s) {unknown} that are not loaded; loaded plugins: "
                              f"{sorted(c[0] for c in candidates)} (HBCORE_LOAD_PLUGINS may leave them out).")
        rank = lambda c: next((i for i, p in enumerate(prefer) if p in (c[0], c[3][0])), len(prefer))  # noqa: E731
        candidates.sort(key=rank)  # stable: the rest keep the documented order
    with _user_signals() as signals:
        for name, obj, label, info in candidates:
            if label is not None:
                if pm.get_plugin(name) is not None or pm.is_blocked(name):
                    continue
                try:
                    obj = obj.load()
                except BaseException as exc:  # SystemExit, a plugin's own KeyboardInterrupt: its failure
                    if not _plugin_fault(exc, signals):
                        raise
                    _fail(pm, name, label, "import", f"importing {obj.value!r} failed: {type(exc).__name__}: {exc}")
                    continue
            if _register(pm, obj, name, label):
                pm.hbcore_dist_info.setdefault(name, info)
        _state(pm)  # call the registration hooks now: every broken plugin is reported up front
    return pm


def _fail(pm, name, entry_point, stage, reason, item=None):
    failure = PluginFailure(name, entry_point, stage, reason, item)
    if failure in pm.hbcore_failures:  # registries recomputed (a plugin added later): said once
        return failure
    pm.hbcore_failures.append(failure)
    warnings.warn(str(failure), PluginWarning, stacklevel=3)
    logger.debug("%s", failure)
    return failure


def _register(pm, obj, name, entry_point):
    """Register one plugin; on any refusal record the failure and leave the manager clean."""
    if entry_point is not None:
        pm.hbcore_entry_points[name] = entry_point
    try:
        plugin_name = pm.register(obj, name=name)
    except pluggy.PluginValidationError as exc:
        _fail(pm, name, entry_point, "register", f"pluggy refused it: {exc}")
        return False
    except ValueError as exc:  # duplicate plugin name or object
        _fail(pm, name, entry_point, "register", f"it could not be registered: {exc}")
        return False
    except Exception as exc:  # a module __getattr__ that raises while pluggy looks for hooks, ...
        _fail(pm, name, entry_point, "register", f"pluggy could not read it: {type(exc).__name__}: {exc}")
        return False
    if plugin_name is None:  # blocked
        return False
    unknown = sorted(
        hc.name for hc in pm.get_hookcallers(obj) or []
        if not hc.has_spec() and not any(i.plugin is obj and i.opts.get("optionalhook") for i in hc.get_hookimpls())
    )
    if unknown:
        pm.unregister(obj)
        _fail(pm, name, entry_point, "register",
              f"it implements unknown hook(s) {unknown} (misspelled?); known hooks: {sorted(hookspecs.REGISTRY_HOOKS.values())}")
        return False
    return True


def _hbcore_version():
    from . import __version__

    return __version__


def get_plugin_manager():
    """The process-wide plugin manager (built on first use, honouring the environment switches)."""
    global _GLOBAL
    with _LOCK:
        if _GLOBAL is None:
            _GLOBAL = make_plugin_manager()
        return _GLOBAL


def plugin_failures(pm=None):
    """The plugins skipped by ``pm`` (default: the global manager), as :class:`PluginFailure` s."""
    pm = pm if pm is not None else get_plugin_manager()
    _state(pm)
    return list(getattr(pm, "hbcore_failures", []))


class _Malformed(Exception):
    pass


_EXPECTED = {
    "elements": "an Element subclass or a factory",
    "loads": "a load-model factory (callable)",
    "models": "a model factory (callable returning a System)",
    "scenes": "an hbcore.Scene subclass",
    "stability_methods": "an hbcore.StabilityMethod subclass",
}


def _entry_problem(kind, name, obj):
    """Why the entry ``name -> obj`` of registry ``kind`` cannot be registered, or ``None``."""
    from ._io import file_stem_problem

    problem = file_stem_problem(name)
    if problem is not None:
        return f"the name {name!r} {problem}"
    if kind == "scenes":
        from .scenes import Parameter, Scene

        if not (isinstance(obj, type) and issubclass(obj, Scene)):
            return f"{obj!r} must be {_EXPECTED[kind]}"
        stem = getattr(obj, "name", None)
        problem = file_stem_problem(stem)
        if problem is not None:  # Scene.name is the stem of its JSON and manifest files
            return f"its `name` attribute {stem!r} {problem}"
        title = getattr(obj, "title", None)
        if not isinstance(title, str):
            return f"its `title` must be a string, got {title!r}"
        params = getattr(obj, "parameters", None)
        if not isinstance(params, dict):
            return f"its `parameters` must be a dict name -> hbcore.Parameter, got {type(params).__name__}"
        bad = {k: v for k, v in params.items() if not (isinstance(k, str) and k.isidentifier()) or not isinstance(v, Parameter)}
        if bad:
            return f"its `parameters` must map identifiers to hbcore.Parameter, got {str(bad)[:120]}"
        return None
    if kind == "stability_methods":
        from .stability.method import StabilityMethod

        ok = isinstance(obj, type) and issubclass(obj, StabilityMethod)
    else:
        ok = callable(obj)  # elements, loads, models (and kinds added later): classes or factories
    return None if ok else f"{obj!r} must be {_EXPECTED.get(kind, 'a class or a callable')}"


def _items(answer, kind, hook_name):
    """``[(name, obj, problem)]`` of one hook answer (``problem``: why that entry is dropped, or None).

    An answer that is not a dict or a list raises :class:`_Malformed` (the plugin is skipped).
    """
    if answer is None:
        return []
    if isinstance(answer, dict):
        items = list(answer.items())
    elif isinstance(answer, (list, tuple)):
        items = [(getattr(obj, "name", None) or getattr(obj, "__name__", None), obj) for obj in answer]
    else:
        raise _Malformed(f"{hook_name} must return a dict name -> object or a list, got {type(answer).__name__}.")
    out = []
    for name, obj in items:
        try:
            problem = _entry_problem(kind, name, obj)
        except Exception as exc:  # a class whose attributes raise when read
            problem = f"reading it raised {type(exc).__name__}: {exc}"
        if problem is not None:
            what = "an object without a `name` attribute in its list" if name is None else f"{name!r}: {obj!r}"
            problem = f"{hook_name} returned {what}; {problem}."
        out.append((name, obj, problem))
    return out


def _state(pm):
    """Registries of ``pm``, computed once per set of registered plugins (and cached on it)."""
    with _STATE_LOCK:
        key = tuple(name for name, _ in pm.list_name_plugin())
        cached = getattr(pm, "_hbcore_state", None)
        if cached is not None and cached[0] == key:
            return cached[1], cached[2]
        if not hasattr(pm, "hbcore_failures"):  # a manager not built by make_plugin_manager
            pm.hbcore_failures, pm.hbcore_dist_info, pm.hbcore_entry_points = [], {}, {}
        found = {kind: {} for kind in hookspecs.REGISTRY_HOOKS}
        origin = {kind: {} for kind in hookspecs.REGISTRY_HOOKS}
        with _user_signals() as signals:
            for plugin_name, plugin in list(pm.list_name_plugin()):
                entry_point = pm.hbcore_entry_points.get(plugin_name)
                answers, failure = _answers(pm, plugin_name, plugin, signals)
                if failure is not None:
                    pm.unregister(plugin)
                    _fail(pm, plugin_name, entry_point, *failure)
                    continue
                for kind, items in answers.items():
                    for name, obj, problem in items:
                        item = f"{kind[:-1].replace('_', ' ')} {name!r}"
                        if isinstance(name, str) and name in found[kind]:
                            first = origin[kind][name]
                            _fail(pm, plugin_name, entry_point, "duplicate",
                                  f"the name {name!r} is already registered by plugin {first!r}, which comes "
                                  f"first (preferred plugins, built-ins, first-party, then by distribution name); to take "
                                  f"{plugin_name!r}'s instead, set HBCORE_PREFER_PLUGINS={plugin_name} or run "
                                  f"`hbcore --plugin {plugin_name} ...`.", item)
                        elif problem is not None:
                            _fail(pm, plugin_name, entry_point, "result", problem, item)
                        else:
                            found[kind][name] = obj
                            origin[kind][name] = plugin_name
        registries = {kind: dict(sorted(found[kind].items())) for kind in found}
        key = tuple(name for name, _ in pm.list_name_plugin())
        pm._hbcore_state = (key, registries, origin)
        return registries, origin


def _answers(pm, plugin_name, plugin, signals):
    """Call every registration hook of one plugin; ``(answers, None)`` or ``(None, (stage, reason))``."""
    others = [p for _, p in pm.list_name_plugin() if p is not plugin]
    answers = {}
    for kind, hook_name in hookspecs.REGISTRY_HOOKS.items():
        caller = getattr(pm.hook, hook_name)
        if not any(impl.plugin is plugin for impl in caller.get_hookimpls()):
            continue
        pm.trace.root.get("hbcore")(f"{hook_name} of plugin {plugin_name!r}")
        try:
            # Through pluggy's hook caller, restricted to this plugin: tracing applies, and an
            # exception is this plugin's alone.
            results = pm.subset_hook_caller(hook_name, remove_plugins=others)()
        except BaseException as exc:  # a plugin's bug, whatever it is (sys.exit, its own KeyboardInterrupt)
            if not _plugin_fault(exc, signals):
                raise
            return None, ("hook", f"{hook_name}() raised {type(exc).__name__}: {exc}")
        try:
            answers[kind] = [item for answer in results for item in _items(answer, kind, hook_name)]
        except _Malformed as exc:
            return None, ("result", str(exc))
    return answers, None


def get_registry(kind, pm=None):
    """Merge one kind of registration hook into ``{name: object}``.

    Parameters
    ----------
    kind : {'elements', 'loads', 'models', 'scenes'}
    pm : pluggy.PluginManager, optional
        Default :func:`get_plugin_manager`.

    Returns
    -------
    dict
        Name -> registered object, sorted by name; :func:`registry_origins` says which plugin
        provided each name.  Plugins that failed (see :func:`plugin_failures`) contribute
        nothing.

    Raises
    ------
    PluginError
        For an unknown ``kind``.
    """
    return dict(_collect(kind, pm)[0])


def registry_origins(kind, pm=None):
    """``{name: plugin name}`` for one registry kind (see :func:`get_registry`)."""
    return dict(_collect(kind, pm)[1])


def _collect(kind, pm):
    if kind not in hookspecs.REGISTRY_HOOKS:
        raise PluginError(f"`kind` must be one of {sorted(hookspecs.REGISTRY_HOOKS)}, got {kind!r}.")
    pm = pm if pm is not None else get_plugin_manager()
    registries, origin = _state(pm)
    return registries[kind], origin[kind]


def plugin_info(pm=None):
    """One dict per registered plugin: ``name``, ``distribution``, ``version``, ``entry_point``, ``hooks`` and what it registers."""
    pm = pm if pm is not None else get_plugin_manager()
    _, origin = _state(pm)
    info = getattr(pm, "hbcore_dist_info", {})
    provides = {}
    for kind, names in origin.items():
        for name, plugin in names.items():
            provides.setdefault(plugin, {}).setdefault(kind, []).append(name)
    out = []
    for name, plugin in pm.list_name_plugin():
        dist, version = info.get(name, (name, "unknown"))
        hooks = sorted(h.name for h in pm.get_hookcallers(plugin) or [])
        out.append({"name": name, "distribution": dist, "version": version,
                    "entry_point": pm.hbcore_entry_points.get(name), "hooks": hooks,
                    "provides": {k: sorted(v) for k, v in provides.get(name, {}).items()}})
    return out
