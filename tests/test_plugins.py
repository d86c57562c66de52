"""The plugin manager: built-ins, entry points, registries, environment switches."""

import ast
import os
import pathlib
import subprocess
import sys
import types

import pytest

import hbcore
from hbcore import plugins
from hbcore.errors import PluginError

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _plugin(name, **hooks):
    mod = types.ModuleType(name)
    for hook, value in hooks.items():
        def impl(value=value):
            return value
        impl.__name__ = hook
        setattr(mod, hook, hbcore.hookimpl(impl))
    return mod


def test_builtins_are_registered_like_plugins():
    pm = plugins.make_plugin_manager(load_entrypoints=False)
    assert [n for n, _ in pm.list_name_plugin()] == list(plugins.BUILTIN_PLUGINS)
    scenes = plugins.get_registry("scenes", pm)
    assert "duffing" in scenes and issubclass(scenes["duffing"], hbcore.Scene)
    assert plugins.registry_origins("models", pm)["duffing"] == "hbcore.builtin"
    assert isinstance(plugins.get_registry("models", pm)["duffing"](), hbcore.System)


def test_duplicate_name_names_both_plugins():
    a = _plugin("plug_a", hbcore_register_models={"twin": object})
    b = _plugin("plug_b", hbcore_register_models={"twin": object})
    pm = plugins.make_plugin_manager(load_entrypoints=False, plugins=[a, b])
    with pytest.raises(PluginError, match=r"twin.*plug_a.*plug_b"):
        plugins.get_registry("models", pm)


def test_misspelled_hook_is_rejected_by_check_pending():
    bad = _plugin("plug_typo", hbcore_register_modles={"x": object})
    with pytest.raises(PluginError, match="hbcore_register_modles"):
        plugins.make_plugin_manager(load_entrypoints=False, plugins=[bad])


def test_list_answers_use_name_attribute_and_bad_answers_fail():
    class Thing:
        name = "thing"

    pm = plugins.make_plugin_manager(load_entrypoints=False, plugins=[_plugin("p_list", hbcore_register_loads=[Thing])])
    assert plugins.get_registry("loads", pm)["thing"] is Thing
    pm = plugins.make_plugin_manager(load_entrypoints=False, plugins=[_plugin("p_bad", hbcore_register_loads=42)])
    with pytest.raises(PluginError, match="p_bad"):
        plugins.get_registry("loads", pm)
    with pytest.raises(PluginError, match="must be one of"):
        plugins.get_registry("nonsense", pm)


@pytest.mark.parametrize("value, loaded", [("0", False), ("", False), ("coulomb_pwm", True),
                                           ("hbcore-coulomb-pwm", True), ("other", False)])
def test_environment_switch(monkeypatch, value, loaded):
    monkeypatch.setenv("HBCORE_LOAD_PLUGINS", value)
    pm = plugins.make_plugin_manager()
    assert (pm.get_plugin("coulomb_pwm") is not None) is loaded


def test_trace_switch_logs_hook_calls(monkeypatch, caplog):
    monkeypatch.setenv("HBCORE_TRACE_PLUGINS", "1")
    pm = plugins.make_plugin_manager(load_entrypoints=False)
    with caplog.at_level("INFO", logger="hbcore.plugins"):
        pm.hook.hbcore_register_models()
    assert "hbcore_register_models" in caplog.text


def test_reference_plugin_loads_through_its_entry_point():
    pm = plugins.make_plugin_manager(load_entrypoints={"coulomb_pwm"})
    info = {i["name"]: i for i in plugins.plugin_info(pm)}
    assert info["coulomb_pwm"]["distribution"] == "hbcore-coulomb-pwm"
    assert {"fig2", "fig3", "fig4", "fig5", "fig6", "claims", "energy", "frf"} <= set(info["coulomb_pwm"]["provides"]["scenes"])


def _can_build_wheels():
    import importlib.util

    return importlib.util.find_spec("wheel") is not None or importlib.util.find_spec("setuptools.command.bdist_wheel") is not None


@pytest.mark.skipif(not _can_build_wheels(), reason="--no-build-isolation needs `wheel` (or setuptools >= 70.1)")
def test_minimal_example_installs_and_loads(tmp_path, monkeypatch):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--quiet",
                    "--target", str(target), str(ROOT / "examples" / "minimal_plugin")], check=True,
                   capture_output=True)
    monkeypatch.syspath_prepend(str(target))
    import importlib

    importlib.invalidate_caches()
    pm = plugins.make_plugin_manager(load_entrypoints={"minimal"})
    assert pm.get_plugin("minimal") is not None
    assert pm.hbcore_dist_info["minimal"] == ("hbcore-minimal-plugin", "0.0.1")
    scene = plugins.get_registry("scenes", pm)["minimal_peak"]()
    res = scene.run(tmp_path / "out", {"n_omega": "5"}, progress=False)
    assert (tmp_path / "out" / "minimal_peak.csv").read_text().count("\n") == 6
    assert res.parameters["n_omega"] == 5


def _hbcore_names_used(path):
    tree = ast.parse(pathlib.Path(path).read_text())
    used = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "hbcore":
            assert node.module == "hbcore", f"{path}: imports private module {node.module}"
            used |= {a.name for a in node.names}
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "hbcore":
                    assert a.name == "hbcore", f"{path}: imports private module {a.name}"
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "hbcore":
            used.add(node.attr)
    return used


@pytest.mark.parametrize("path", sorted((ROOT / "plugins" / "coulomb_pwm" / "hbcore_coulomb_pwm").glob("*.py"))
                         + sorted((ROOT / "plugins" / "contact" / "hbcore_contact").glob("*.py"))
                         + [ROOT / "examples" / "minimal_plugin" / "hbcore_minimal_plugin.py"], ids=lambda p: p.name)
def test_plugins_use_only_public_hbcore_names(path):
    used = _hbcore_names_used(path)
    private = sorted(used - set(hbcore.__all__))
    assert not private, f"{path.name} uses non-public hbcore names {private}"
