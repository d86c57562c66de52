"""The plugin manager: built-ins and entry-point plugins, merged into named registries.

* ``BUILTIN_PLUGINS`` are modules of hbcore registered exactly like third-party plugins.
* Third-party plugins are found through the entry-point group ``hbcore``
  (``[project.entry-points.hbcore] my_name = "my_package"``).
* Environment switches (read when a manager is built):

  ``HBCORE_LOAD_PLUGINS``
      unset: load every entry point; ``0`` or empty: load none; ``a,b``: load only the entry
      points (or distributions) with these names.  A name that is neither is an error
      (:class:`~hbcore.PluginError` naming the unknown and the installed names).
  ``HBCORE_TRACE_PLUGINS``
      ``1``: pluggy's hook-call tracing, written to the ``hbcore.plugins`` logger (level INFO;
      the ``hbcore`` command sends it to stderr).

Isolation
---------
A plugin that cannot be used is *skipped*, never allowed to break the others: an entry point
that fails to import, a plugin pluggy refuses (a hook name without a hookspec, a name already
taken), a registration hook that raises or returns something else than the documented type,
or a name another plugin registered first.  Each such plugin is reported once, with a
:class:`~hbcore.PluginWarning` naming the plugin and its entry point, unregistered from the
manager, and listed by :func:`plugin_failures` (and ``hbcore plugins``).  Plugins are taken in
registration order (built-ins, entry points, then ``plugins=``), so of two plugins claiming a
name the later one is skipped.

Registries (:func:`get_registry`) map a name to a class or callable and remember which plugin
provided it.  Every registration hook is called once per manager, one plugin at a time through
pluggy's hook caller (``pm.subset_hook_caller``), so that tracing applies and every name keeps
the plugin that gave it.

Tests build their own manager with :func:`make_plugin_manager` instead of touching the global
one returned by :func:`get_plugin_manager`.
"""

import importlib
import importlib.metadata
import logging
import os
import threading
import warnings
from dataclasses import dataclass

import pluggy

from . import hookspecs
from .errors import PluginError, PluginWarning

__all__ = [
    "BUILTIN_PLUGINS",
    "ENTRY_POINT_GROUP",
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

_LOCK = threading.Lock()
_STATE_LOCK = threading.RLock()
_GLOBAL = None


@dataclass(frozen=True)
class PluginFailure:
    """A plugin that was skipped, and why.

    Attributes
    ----------
    plugin : str
        Plugin (entry-point or object) name.
    entry_point : str or None
        ``"name = value"`` of its entry point; ``None`` for a plugin registered directly.
    stage : {'import', 'register', 'hook', 'result', 'duplicate'}
        Where it failed: importing the entry point, registering with pluggy (unknown hook,
        name taken), calling a registration hook, the hook's answer, or a name already
        registered by another plugin.
    reason : str
    """

    plugin: str
    entry_point: str
    stage: str
    reason: str

    def __str__(self):
        where = f"entry point {self.entry_point!r} of group {ENTRY_POINT_GROUP!r}" if self.entry_point \
            else "registered directly, no entry point"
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


def make_plugin_manager(*, load_entrypoints=None, builtins=True, plugins=()):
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

    Returns
    -------
    pluggy.PluginManager
        With extra attributes ``hbcore_dist_info`` (plugin name -> (distribution, version)) and
        ``hbcore_failures`` (list of :class:`PluginFailure`, see :func:`plugin_failures`).

    Raises
    ------
    PluginError
        When ``load_entrypoints`` (or ``HBCORE_LOAD_PLUGINS``) names a plugin that is not
        installed.  A plugin that is installed but broken is skipped with a
        :class:`~hbcore.PluginWarning` instead.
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
    selected = _selected_entry_points(selection, source) if selection != set() else []

    pm = pluggy.PluginManager(hookspecs.PROJECT_NAME)
    pm.add_hookspecs(hookspecs)
    pm.hbcore_dist_info = {}
    pm.hbcore_failures = []
    pm.hbcore_entry_points = {}
    if os.environ.get("HBCORE_TRACE_PLUGINS", "").strip() not in ("", "0"):
        pm.trace.root.setwriter(lambda *msg: logger.info("%s", " ".join(map(str, msg)).strip()))
        pm.enable_tracing()
    version = _hbcore_version()
    if builtins:
        for modname in BUILTIN_PLUGINS:
            if _register(pm, importlib.import_module(modname), modname, None):
                pm.hbcore_dist_info[modname] = ("hbcore", version)
    for ep in selected:
        label = f"{ep.name} = {ep.value}"
        if pm.get_plugin(ep.name) is not None or pm.is_blocked(ep.name):
            continue
        try:
            obj = ep.load()
        except Exception as exc:  # any import failure of a third-party module
            _fail(pm, ep.name, label, "import", f"importing {ep.value!r} failed: {type(exc).__name__}: {exc}")
            continue
        if _register(pm, obj, ep.name, label):
            dist = getattr(ep, "dist", None)
            pm.hbcore_dist_info[ep.name] = (dist.metadata["Name"], dist.version) if dist is not None \
                else (ep.value, "unknown")
    for obj in plugins:
        name = getattr(obj, "__name__", None) or type(obj).__name__
        if _register(pm, obj, name, None):
            pm.hbcore_dist_info.setdefault(name, (name, getattr(obj, "__version__", "unknown")))
    _state(pm)  # call the registration hooks now: every broken plugin is reported up front
    return pm


def _fail(pm, name, entry_point, stage, reason):
    failure = PluginFailure(name, entry_point, stage, reason)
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


def _kind_ok(kind, obj):
    """Does ``obj`` have the type documented for registry ``kind`` (docs/plugins.md)?"""
    if kind == "scenes":
        from .scenes import Scene

        return isinstance(obj, type) and issubclass(obj, Scene)
    if kind == "stability_methods":
        from .stability.method import StabilityMethod

        return isinstance(obj, type) and issubclass(obj, StabilityMethod)
    return callable(obj)  # elements, loads, models (and kinds added later): classes or factories


_EXPECTED = {
    "elements": "an Element subclass or a factory",
    "loads": "a load-model factory (callable)",
    "models": "a model factory (callable returning a System)",
    "scenes": "an hbcore.Scene subclass",
    "stability_methods": "an hbcore.StabilityMethod subclass",
}


def _items(answer, kind, hook_name):
    """``[(name, obj)]`` of one hook answer, or :class:`_Malformed` saying what is wrong."""
    if answer is None:
        return []
    if isinstance(answer, dict):
        items = list(answer.items())
    elif isinstance(answer, (list, tuple)):
        items = []
        for obj in answer:
            name = getattr(obj, "name", None) or getattr(obj, "__name__", None)
            if not isinstance(name, str):
                raise _Malformed(f"{hook_name} returned {obj!r} without a `name` attribute in its list.")
            items.append((name, obj))
    else:
        raise _Malformed(f"{hook_name} must return a dict name -> object or a list, got {type(answer).__name__}.")
    for name, obj in items:
        if not isinstance(name, str) or not name.strip():
            raise _Malformed(f"{hook_name} returned the name {name!r}; names are non-empty strings.")
        if not _kind_ok(kind, obj):
            raise _Malformed(f"{hook_name} returned {name!r}: {obj!r}; each value must be {_EXPECTED.get(kind, 'a class or a callable')}.")
    return items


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
        for plugin_name, plugin in list(pm.list_name_plugin()):
            answers, failure = _answers(pm, plugin_name, plugin)
            if failure is None:
                for kind, items in answers.items():
                    clash = next((n for n, _ in items if n in found[kind]), None)
                    if clash is not None:
                        failure = ("duplicate", f"its {kind[:-1]} name {clash!r} is already registered by plugin "
                                                f"{origin[kind][clash]!r} (rename one, or leave one out with "
                                                f"HBCORE_LOAD_PLUGINS).")
                        break
            if failure is not None:
                pm.unregister(plugin)
                _fail(pm, plugin_name, pm.hbcore_entry_points.get(plugin_name), *failure)
                continue
            for kind, items in answers.items():
                for name, obj in items:
                    found[kind][name] = obj
                    origin[kind][name] = plugin_name
        registries = {kind: dict(sorted(found[kind].items())) for kind in found}
        key = tuple(name for name, _ in pm.list_name_plugin())
        pm._hbcore_state = (key, registries, origin)
        return registries, origin


def _answers(pm, plugin_name, plugin):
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
        except Exception as exc:  # a plugin's bug, whatever it is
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
