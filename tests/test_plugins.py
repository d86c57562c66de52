"""The plugin manager: built-ins, entry points, registries, environment switches."""

import ast
import os
import pathlib
import subprocess
import sys
import types
import warnings

import pytest

import hbcore
from hbcore import plugins
from hbcore.errors import PluginError, PluginWarning

from _fakedist import TINY_SCENE_PLUGIN, fake_distribution, subprocess_env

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


def test_duplicate_name_drops_only_that_entry_and_names_both():
    a = _plugin("plug_a", hbcore_register_models={"twin": object, "only_a": object})
    b = _plugin("plug_b", hbcore_register_models={"twin": dict, "only_b": object})
    with pytest.warns(PluginWarning, match=r"'plug_b'.*no entry point.*model 'twin' was dropped.*plug_a") as rec:
        pm = plugins.make_plugin_manager(load_entrypoints=False, plugins=[a, b])
    assert len(rec) == 1
    models = plugins.get_registry("models", pm)
    assert {"twin", "only_a", "only_b", "duffing"} <= set(models)  # b keeps everything but the clash
    assert models["twin"] is object and plugins.registry_origins("models", pm)["twin"] == "plug_a"
    [failure] = plugins.plugin_failures(pm)
    assert (failure.plugin, failure.stage, failure.entry_point, failure.item) == ("plug_b", "duplicate", None, "model 'twin'")
    assert pm.get_plugin("plug_b") is b and pm.get_plugin("plug_a") is a


def test_a_builtin_name_cannot_be_taken_over():
    thief = _plugin("thief", hbcore_register_scenes={"duffing": hbcore.Scene})
    with pytest.warns(PluginWarning, match=r"'thief'.*scene 'duffing' was dropped.*hbcore.builtin"):
        pm = plugins.make_plugin_manager(load_entrypoints=False, plugins=[thief])
    assert plugins.registry_origins("scenes", pm)["duffing"] == "hbcore.builtin"


def test_misspelled_hook_skips_the_plugin():
    bad = _plugin("plug_typo", hbcore_register_modles={"x": object})
    with pytest.warns(PluginWarning, match=r"plug_typo.*hbcore_register_modles.*known hooks"):
        pm = plugins.make_plugin_manager(load_entrypoints=False, plugins=[bad])
    assert pm.get_plugin("plug_typo") is None
    assert [f.stage for f in plugins.plugin_failures(pm)] == ["register"]
    assert "duffing" in plugins.get_registry("scenes", pm)


def test_list_answers_use_name_attribute():
    class Thing:
        name = "thing"

    pm = plugins.make_plugin_manager(load_entrypoints=False, plugins=[_plugin("p_list", hbcore_register_loads=[Thing])])
    assert plugins.get_registry("loads", pm)["thing"] is Thing
    assert plugins.plugin_failures(pm) == []
    with pytest.raises(PluginError, match="must be one of"):
        plugins.get_registry("nonsense", pm)


@pytest.mark.parametrize("hook, answer, message, whole", [
    ("hbcore_register_loads", 42, "must return a dict name -> object or a list, got int", True),
    ("hbcore_register_scenes", {"junk": 42}, r"'junk': 42.*hbcore.Scene subclass", False),
    ("hbcore_register_models", {"junk": 42}, r"'junk': 42.*callable", False),
    ("hbcore_register_stability_methods", {"junk": dict}, r"'junk'.*StabilityMethod subclass", False),
    ("hbcore_register_elements", {"": len}, "non-empty string", False),
    ("hbcore_register_loads", [42], "without a `name`", False),
])
def test_malformed_hook_answer_is_dropped_and_named(hook, answer, message, whole):
    """An answer that is not a dict/list skips the plugin; one malformed entry drops that entry only."""
    class Fine(hbcore.Scene):
        name, title = "p_bad_ok", "a well-formed scene"

    good = _plugin("p_good", hbcore_register_models={"fine": len})
    other = "hbcore_register_scenes" if hook != "hbcore_register_scenes" else "hbcore_register_models"
    bad = _plugin("p_bad", **{hook: answer, other: {"p_bad_ok": Fine if hook != "hbcore_register_scenes" else len}})
    with pytest.warns(PluginWarning, match=r"'p_bad'") as rec:
        pm = plugins.make_plugin_manager(load_entrypoints=False, plugins=[good, bad])
    [failure] = plugins.plugin_failures(pm)
    assert failure.plugin == "p_bad" and failure.stage == "result" and (failure.item is None) is whole
    assert __import__("re").search(message, failure.reason), failure.reason
    assert len(rec) == 1
    # everything else works, and repeated queries neither re-warn nor change the answer
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(2):
            assert plugins.get_registry("models", pm)["fine"] is len
            assert "duffing" in plugins.get_registry("scenes", pm)
            kept = [] if whole else ["p_bad"]
            assert [i["name"] for i in plugins.plugin_info(pm)] == list(plugins.BUILTIN_PLUGINS) + ["p_good"] + kept
            ok = {**plugins.get_registry("scenes", pm), **plugins.get_registry("models", pm)}
            assert ("p_bad_ok" in ok) is not whole


def test_raising_hook_is_reported_with_the_plugin_name():
    mod = types.ModuleType("p_raises")

    @hbcore.hookimpl
    def hbcore_register_scenes():
        raise RuntimeError("database unreachable")

    mod.hbcore_register_scenes = hbcore_register_scenes
    with pytest.warns(PluginWarning, match=r"'p_raises'.*hbcore_register_scenes\(\) raised RuntimeError: database unreachable"):
        pm = plugins.make_plugin_manager(load_entrypoints=False, plugins=[mod])
    assert "duffing" in plugins.get_registry("scenes", pm)
    assert plugins.plugin_failures(pm)[0].stage == "hook"


def _entry_point_plugins(root):
    """Three distributions: one fails to import, one returns junk, one is fine."""
    fake_distribution(root, "hb-broken", {"broken": "hb_broken_mod"},
                      {"hb_broken_mod": "import no_such_module_anywhere\n"})
    fake_distribution(root, "hb-junk", {"junk": "hb_junk_mod"}, {"hb_junk_mod": """
        import hbcore

        @hbcore.hookimpl
        def hbcore_register_scenes():
            return {"junk": 42}
    """})
    fake_distribution(root, "hb-good", {"good": "hb_good_mod"}, {"hb_good_mod": TINY_SCENE_PLUGIN})
    return root


def test_entry_point_failures_are_isolated(tmp_path, monkeypatch):
    root = _entry_point_plugins(tmp_path / "site")
    monkeypatch.syspath_prepend(str(root))
    with pytest.warns(PluginWarning) as rec:
        pm = plugins.make_plugin_manager(load_entrypoints={"broken", "junk", "good"})
    messages = sorted(str(w.message) for w in rec)
    assert len(messages) == 2
    assert "'broken' (entry point 'broken = hb_broken_mod'" in messages[0] and "no_such_module_anywhere" in messages[0]
    assert "'junk' (entry point 'junk = hb_junk_mod'" in messages[1] and "'junk': 42" in messages[1]
    assert {f.plugin: f.stage for f in plugins.plugin_failures(pm)} == {"broken": "import", "junk": "result"}
    scenes = plugins.get_registry("scenes", pm)
    assert "tiny" in scenes and "duffing" in scenes and "junk" not in scenes
    assert pm.hbcore_dist_info["good"] == ("hb-good", "0.1")


def test_cli_works_around_broken_plugins(tmp_path):
    root = _entry_point_plugins(tmp_path / "site")
    env = subprocess_env(root, HBCORE_LOAD_PLUGINS="broken,junk,good")
    r = subprocess.run([sys.executable, "-m", "hbcore.cli", "list"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "tiny" in r.stdout and "duffing" in r.stdout and "junk " not in r.stdout
    assert "Traceback" not in r.stderr
    warned = [line for line in r.stderr.splitlines() if line.startswith("hbcore: warning:")]
    assert len(warned) == 2 and any("'broken = hb_broken_mod'" in w for w in warned)
    r = subprocess.run([sys.executable, "-m", "hbcore.cli", "plugins"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "good  (hb-good 0.1)" in r.stdout and "skipped plugins (1):" in r.stdout
    assert "dropped registrations (1):" in r.stdout
    assert "junk scene 'junk'  (entry point 'junk = hb_junk_mod') [result]" in r.stdout
    assert "broken  (entry point 'broken = hb_broken_mod') [import]" in r.stdout
    r = subprocess.run([sys.executable, "-m", "hbcore.cli", "run", "tiny", "--out", str(tmp_path / "o")], env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "o" / "tiny.csv").read_text() == "a\n1\n"


@pytest.mark.parametrize("value, loaded", [("0", False), ("", False), ("coulomb_pwm", True),
                                           ("hbcore-coulomb-pwm", True)])
def test_environment_switch(monkeypatch, value, loaded):
    monkeypatch.setenv("HBCORE_LOAD_PLUGINS", value)
    pm = plugins.make_plugin_manager()
    assert (pm.get_plugin("coulomb_pwm") is not None) is loaded


def test_unknown_plugin_name_is_an_error(monkeypatch):
    monkeypatch.setenv("HBCORE_LOAD_PLUGINS", "coulomb_pwm,nosuch")
    with pytest.raises(PluginError, match=r"HBCORE_LOAD_PLUGINS.*unknown plugin\(s\) \['nosuch'\].*'coulomb_pwm'.*'hbcore-coulomb-pwm'"):
        plugins.make_plugin_manager()
    with pytest.raises(PluginError, match=r"`load_entrypoints`.*\['other'\]"):
        plugins.make_plugin_manager(load_entrypoints={"other"})
    env = subprocess_env(HBCORE_LOAD_PLUGINS="nosuch")
    r = subprocess.run([sys.executable, "-m", "hbcore.cli", "list"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "unknown plugin(s) ['nosuch']" in r.stderr and "Traceback" not in r.stderr


def test_trace_switch_traces_the_registry_calls(monkeypatch, caplog):
    monkeypatch.setenv("HBCORE_TRACE_PLUGINS", "1")
    with caplog.at_level("INFO", logger="hbcore.plugins"):
        pm = plugins.make_plugin_manager(load_entrypoints=False)
        plugins.get_registry("models", pm)
    calls = [r.getMessage().strip() for r in caplog.records if r.name == "hbcore.plugins"]
    # pluggy's tracer: one call and one "finish" per plugin implementing the hook, each announced
    assert sum(m == "hbcore_register_models [hook]" for m in calls) == 2
    assert "hbcore_register_models of plugin 'hbcore.models' [hbcore]" in calls
    assert any(m.startswith("finish hbcore_register_models -->") and "duffing" in m for m in calls)
    caplog.clear()
    monkeypatch.delenv("HBCORE_TRACE_PLUGINS")
    with caplog.at_level("INFO", logger="hbcore.plugins"):
        plugins.get_registry("models", plugins.make_plugin_manager(load_entrypoints=False))
    assert not [r for r in caplog.records if r.name == "hbcore.plugins"]


def test_trace_switch_reaches_stderr_of_the_command():
    env = subprocess_env(HBCORE_LOAD_PLUGINS="0", HBCORE_TRACE_PLUGINS="1")
    r = subprocess.run([sys.executable, "-m", "hbcore.cli", "list"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "duffing" in r.stdout
    assert "hbcore.plugins: hbcore_register_scenes [hook]" in r.stderr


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
    private = sorted(used - set(hbcore.__all__) - set(hbcore.ELSEWHERE))  # ELSEWHERE: public, in sub-namespaces
    assert not private, f"{path.name} uses non-public hbcore names {private}"
