"""The plugin manager: built-ins and entry-point plugins, merged into named registries.

* ``BUILTIN_PLUGINS`` are modules of hbcore registered exactly like third-party plugins.
* Third-party plugins are found through the entry-point group ``hbcore``
  (``[project.entry-points.hbcore] my_name = "my_package"``), then ``check_pending()`` rejects
  hook implementations that match no hookspec (a misspelled hook name).
* Environment switches (read when a manager is built):

  ``HBCORE_LOAD_PLUGINS``
      unset: load every entry point; ``0`` or empty: load none; ``a,b``: load only the entry
      points (or distributions) with these names.
  ``HBCORE_TRACE_PLUGINS``
      ``1``: log every hook call on the ``hbcore.plugins`` logger (level INFO).

* Registries (:func:`get_registry`) map a name to a class or callable and remember which plugin
  provided it; a name provided twice raises :class:`~hbcore.PluginError` naming both plugins.

Tests build their own manager with :func:`make_plugin_manager` instead of touching the global
one returned by :func:`get_plugin_manager`.
"""

import importlib
import importlib.metadata
import logging
import os
import threading

import pluggy

from . import hookspecs
from .errors import PluginError

__all__ = [
    "BUILTIN_PLUGINS",
    "ENTRY_POINT_GROUP",
    "make_plugin_manager",
    "get_plugin_manager",
    "get_registry",
    "registry_origins",
    "plugin_info",
]

logger = logging.getLogger(__name__)

ENTRY_POINT_GROUP = hookspecs.PROJECT_NAME
#: hbcore's own plugin modules, registered like any other plugin.
BUILTIN_PLUGINS = ("hbcore.builtin", "hbcore.models")

_LOCK = threading.Lock()
_GLOBAL = None


def _selected_entry_points(selection):
    eps = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    out = []
    for ep in eps:
        dist = getattr(ep, "dist", None)
        dist_name = dist.metadata["Name"] if dist is not None else None
        if selection is None or ep.name in selection or (dist_name and dist_name in selection):
            out.append(ep)
    return out


def _parse_selection(value):
    if value is None:
        return None
    value = value.strip()
    if value in ("", "0"):
        return set()
    return {part.strip() for part in value.split(",") if part.strip()}


def make_plugin_manager(*, load_entrypoints=None, builtins=True, plugins=()):
    """Build a new plugin manager.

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
        With an extra attribute ``hbcore_dist_info``: plugin name -> (distribution, version).

    Raises
    ------
    PluginError
        When an entry point cannot be imported or a plugin implements an unknown hook.
    """
    pm = pluggy.PluginManager(hookspecs.PROJECT_NAME)
    pm.add_hookspecs(hookspecs)
    pm.hbcore_dist_info = {}
    if os.environ.get("HBCORE_TRACE_PLUGINS", "").strip() not in ("", "0"):
        pm.trace.root.setwriter(lambda *msg: logger.info("%s", " ".join(map(str, msg)).rstrip()))
        pm.enable_tracing()
    version = _hbcore_version()
    if builtins:
        for modname in BUILTIN_PLUGINS:
            pm.register(importlib.import_module(modname), name=modname)
            pm.hbcore_dist_info[modname] = ("hbcore", version)
    if load_entrypoints is None:
        selection = _parse_selection(os.environ.get("HBCORE_LOAD_PLUGINS"))
    elif load_entrypoints is True:
        selection = None
    elif load_entrypoints is False:
        selection = set()
    else:
        selection = set(load_entrypoints)
    if selection != set():
        for ep in _selected_entry_points(selection):
            if pm.get_plugin(ep.name) is not None or pm.is_blocked(ep.name):
                continue
            try:
                obj = ep.load()
            except Exception as exc:  # any import failure of a third-party module
                raise PluginError(f"entry point {ep.name!r} ({ep.value}) of group {ENTRY_POINT_GROUP!r} failed to load: {exc!r}") from exc
            _register(pm, obj, ep.name)
            dist = getattr(ep, "dist", None)
            if dist is not None:
                pm.hbcore_dist_info[ep.name] = (dist.metadata["Name"], dist.version)
            else:
                pm.hbcore_dist_info[ep.name] = (ep.value, "unknown")
    for obj in plugins:
        name = getattr(obj, "__name__", None) or type(obj).__name__
        _register(pm, obj, name)
        pm.hbcore_dist_info.setdefault(name, (name, getattr(obj, "__version__", "unknown")))
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise PluginError(
            f"{exc} (known hooks: {sorted(hookspecs.REGISTRY_HOOKS.values())})"
        ) from exc
    return pm


def _register(pm, obj, name):
    try:
        pm.register(obj, name=name)
    except pluggy.PluginValidationError as exc:
        raise PluginError(f"plugin {name!r} is invalid: {exc}") from exc
    except ValueError as exc:  # duplicate plugin name or object
        raise PluginError(f"plugin {name!r} could not be registered: {exc}") from exc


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


def _items(answer, plugin_name, hook_name):
    if answer is None:
        return []
    if isinstance(answer, dict):
        return list(answer.items())
    if isinstance(answer, (list, tuple)):
        out = []
        for obj in answer:
            name = getattr(obj, "name", None) or getattr(obj, "__name__", None)
            if not isinstance(name, str):
                raise PluginError(f"plugin {plugin_name!r}: {hook_name} returned {obj!r} without a `name`.")
            out.append((name, obj))
        return out
    raise PluginError(
        f"plugin {plugin_name!r}: {hook_name} must return a dict name -> object or a list, got {type(answer).__name__}."
    )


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
        provided each name.

    Raises
    ------
    PluginError
        For an unknown ``kind`` or a name registered by two plugins (both are named).
    """
    return dict(_collect(kind, pm)[0])


def registry_origins(kind, pm=None):
    """``{name: plugin name}`` for one registry kind (see :func:`get_registry`)."""
    return _collect(kind, pm)[1]


def _collect(kind, pm):
    if kind not in hookspecs.REGISTRY_HOOKS:
        raise PluginError(f"`kind` must be one of {sorted(hookspecs.REGISTRY_HOOKS)}, got {kind!r}.")
    pm = pm if pm is not None else get_plugin_manager()
    hook_name = hookspecs.REGISTRY_HOOKS[kind]
    caller = getattr(pm.hook, hook_name)
    found, origin = {}, {}
    # Call implementations one at a time so that every name keeps the plugin that gave it.
    for impl in caller.get_hookimpls():  # registration order
        plugin_name = impl.plugin_name
        answer = impl.function()
        for name, obj in _items(answer, plugin_name, hook_name):
            if name in found:
                raise PluginError(
                    f"{kind[:-1]} name {name!r} is registered twice: by plugin {origin[name]!r} and by "
                    f"plugin {plugin_name!r}; rename one (or disable a plugin with HBCORE_LOAD_PLUGINS)."
                )
            found[name] = obj
            origin[name] = plugin_name
    return dict(sorted(found.items())), origin


def plugin_info(pm=None):
    """One dict per registered plugin: ``name``, ``distribution``, ``version``, ``hooks`` and what it registers."""
    pm = pm if pm is not None else get_plugin_manager()
    info = getattr(pm, "hbcore_dist_info", {})
    out = []
    provides = {}
    for kind in hookspecs.REGISTRY_HOOKS:
        for name, plugin in _collect(kind, pm)[1].items():
            provides.setdefault(plugin, {}).setdefault(kind, []).append(name)
    for name, plugin in pm.list_name_plugin():
        dist, version = info.get(name, (name, "unknown"))
        hooks = sorted(h.name for h in pm.get_hookcallers(plugin) or [])
        out.append({"name": name, "distribution": dist, "version": version, "hooks": hooks,
                    "provides": provides.get(name, {})})
    return out
