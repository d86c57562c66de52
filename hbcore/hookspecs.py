"""Layer: foundation.  Plugin hook specifications of hbcore (pluggy project name ``"hbcore"``).

Every hook is ``hbcore_``-prefixed and has one line of purpose.  Registration hooks take no
arguments and return what a plugin provides, either as a ``dict`` name -> object (canonical) or
as a list of objects that carry a ``name`` attribute.  The plugin manager
(:mod:`hbcore.plugins`) merges the answers into registries and refuses a name registered twice.

Extending this file: add a new ``@hookspec`` function below, with a one-line docstring plus
``:return:``/``:param:`` lines, and document it in ``docs/plugins.md`` with its exact signature
(``tests/test_docs_hooks.py`` checks both).  Never rename or remove an argument of an existing
hook; only add arguments (implementations may accept any subset).
"""

import pluggy

__all__ = ["hookspec", "hookimpl", "PROJECT_NAME", "REGISTRY_HOOKS"]

#: pluggy project name and entry-point group.
PROJECT_NAME = "hbcore"

hookspec = pluggy.HookspecMarker(PROJECT_NAME)
hookimpl = pluggy.HookimplMarker(PROJECT_NAME)


# --- registration hooks: what a plugin provides ------------------------------------------------


@hookspec
def hbcore_register_elements():
    """Register nonlinear element laws: name -> ``Element`` subclass or factory returning an ``Element``.

    :return: ``dict[str, type[hbcore.Element] | Callable[..., hbcore.Element]]``
    """


@hookspec
def hbcore_register_loads():
    """Register normal-load (excitation) models: name -> factory returning a periodic load model.

    :return: ``dict[str, Callable[..., object]]``
    """


@hookspec
def hbcore_register_models():
    """Register ready-made systems: name -> factory returning an ``hbcore.System``.

    :return: ``dict[str, Callable[..., hbcore.System]]``
    """


@hookspec
def hbcore_register_scenes():
    """Register studies ("scenes"): name -> ``hbcore.Scene`` subclass (a named, parameterised computation).

    :return: ``dict[str, type[hbcore.Scene]]``
    """


@hookspec
def hbcore_register_stability_methods():
    """Register Floquet-stability methods: name -> ``hbcore.StabilityMethod`` subclass.

    :return: ``dict[str, type[hbcore.StabilityMethod]]``
    """


#: Registry kind -> the hook that fills it (the plugin manager iterates this table).
REGISTRY_HOOKS = {
    "elements": "hbcore_register_elements",
    "loads": "hbcore_register_loads",
    "models": "hbcore_register_models",
    "scenes": "hbcore_register_scenes",
    "stability_methods": "hbcore_register_stability_methods",
}
