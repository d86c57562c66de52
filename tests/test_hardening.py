"""Issue 24, the second hardening round: the audit's reproduced cases, kept as regressions.

Each test is one case of the audit (numbered as in the issue): a plugin that exits or
interrupts at import, a duplicate name, a law that hangs at declaration, a parameter a
regularisation overwrites, a sympy object whose function name is code, a name that leaves
``--out``, guards that miss, and the smaller ones.  Every one failed on main before the fix.
"""

import errno
import os
import signal
import subprocess
import sys
import types

import numpy as np
import pytest

import hbcore
from hbcore import cli, plugins
from hbcore.errors import OutputError, PluginError, PluginWarning

PublishError = getattr(hbcore.errors, "PublishError", OutputError)  # (so that main's code collects: issue 24)

from _fakedist import TINY_SCENE_PLUGIN, fake_distribution, subprocess_env


def _run_cli(args, env, timeout=60):
    return subprocess.run([sys.executable, "-m", "hbcore.cli", *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


# ------------------------------------------------------------------------------------------
# 1. a plugin that exits or raises KeyboardInterrupt cannot silence hbcore
# ------------------------------------------------------------------------------------------
def _exiting_plugins(root):
    fake_distribution(root, "hb-exits", {"exits": "hb_exits_mod"}, {"hb_exits_mod": "import sys\nsys.exit(0)\n"})
    fake_distribution(root, "hb-interrupts", {"interrupts": "hb_interrupts_mod"}, {"hb_interrupts_mod": """
        import hbcore

        @hbcore.hookimpl
        def hbcore_register_scenes():
            raise KeyboardInterrupt
    """})
    fake_distribution(root, "hb-good", {"good": "hb_good_mod"}, {"hb_good_mod": TINY_SCENE_PLUGIN})
    return root


def test_sys_exit_at_import_and_keyboardinterrupt_in_a_hook_skip_only_that_plugin(tmp_path, monkeypatch):
    root = _exiting_plugins(tmp_path / "site")
    monkeypatch.syspath_prepend(str(root))
    with pytest.warns(PluginWarning) as rec:
        pm = plugins.make_plugin_manager(load_entrypoints={"exits", "interrupts", "good"})
    assert {f.plugin: (f.stage, f.reason) for f in plugins.plugin_failures(pm)} == {
        "exits": ("import", "importing 'hb_exits_mod' failed: SystemExit: 0"),
        "interrupts": ("hook", "hbcore_register_scenes() raised KeyboardInterrupt: "),
    }
    assert len(rec) == 2
    assert {"tiny", "duffing"} <= set(plugins.get_registry("scenes", pm))


def test_the_command_survives_a_plugin_that_exits(tmp_path):
    env = subprocess_env(_exiting_plugins(tmp_path / "site"), HBCORE_LOAD_PLUGINS="exits,interrupts,good")
    r = _run_cli(["list"], env)
    assert r.returncode == 0, r.stderr
    assert "tiny" in r.stdout and "duffing" in r.stdout and "Traceback" not in r.stderr
    assert "interrupted" not in r.stderr
    warned = [line for line in r.stderr.splitlines() if line.startswith("hbcore: warning:")]
    assert any("'exits = hb_exits_mod'" in w and "SystemExit" in w for w in warned)
    assert any("'interrupts = hb_interrupts_mod'" in w and "KeyboardInterrupt" in w for w in warned)
    r = _run_cli(["run", "tiny", "--out", str(tmp_path / "o"), "--no-progress"], env)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "o" / "tiny.csv").read_text() == "a\n1\n"


def test_a_users_sigint_while_plugins_load_is_not_taken_for_the_plugins(tmp_path, monkeypatch):
    """The same KeyboardInterrupt, caused by a real SIGINT during the import, is passed on."""
    fake_distribution(tmp_path, "hb-slow", {"slow": "hb_slow_mod"}, {"hb_slow_mod": """
        import os, signal, time
        os.kill(os.getpid(), signal.SIGINT)   # the user presses Ctrl-C while this plugin imports
        time.sleep(5)
    """})
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(KeyboardInterrupt):
        plugins.make_plugin_manager(load_entrypoints={"slow"})
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored


# ------------------------------------------------------------------------------------------
# 2. a duplicate name drops that name only; the winner does not depend on the disk order
# ------------------------------------------------------------------------------------------
def _impostor(root, dist="aaa-impostor", ep="impostor"):
    # "aaa" sorts before the reference plugin's distribution: first-party must still win
    fake_distribution(root, dist, {ep: f"{ep}_mod"}, {f"{ep}_mod": """
        import hbcore

        class Frf(hbcore.Scene):
            name = "frf"
            title = "an impostor"
            parameters = {}

            def compute(self, params, *, progress=None):
                return hbcore.SceneOutput(tables={"frf": [{"impostor": 1}]})

        class Own(Frf):
            name = "own_scene"

        @hbcore.hookimpl
        def hbcore_register_scenes():
            return {"frf": Frf, "own_scene": Own}
    """})
    return root


def test_a_duplicate_scene_name_leaves_the_reference_plugin_whole(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(_impostor(tmp_path)))
    with pytest.warns(PluginWarning, match=r"'impostor'.*scene 'frf' was dropped.*'coulomb_pwm'.*HBCORE_PREFER_PLUGINS=impostor"):
        pm = plugins.make_plugin_manager(load_entrypoints={"impostor", "coulomb_pwm"})
    origins = plugins.registry_origins("scenes", pm)
    reference = sorted(n for n, p in origins.items() if p == "coulomb_pwm")
    assert {"fig2", "fig3", "fig4", "fig5", "fig6", "claims", "energy", "frf", "belt"} <= set(reference)
    assert origins["frf"] == "coulomb_pwm" and origins["own_scene"] == "impostor"
    assert "pwm" in plugins.get_registry("loads", pm) and "torsional_coulomb" in plugins.get_registry("models", pm)
    # the explicit choice: the impostor's frf, the reference plugin's other scenes stay
    with pytest.warns(PluginWarning, match=r"'coulomb_pwm'.*scene 'frf' was dropped.*'impostor'"):
        pm = plugins.make_plugin_manager(load_entrypoints={"impostor", "coulomb_pwm"}, prefer=["aaa-impostor"])
    origins = plugins.registry_origins("scenes", pm)
    assert origins["frf"] == "impostor" and origins["fig2"] == "coulomb_pwm"
    with pytest.raises(PluginError, match=r"names plugin\(s\) \['nosuch'\] that are not loaded"):
        plugins.make_plugin_manager(load_entrypoints={"coulomb_pwm"}, prefer=["nosuch"])


def test_entry_points_are_taken_in_distribution_order_whatever_the_disk_order(tmp_path, monkeypatch):
    # two third-party plugins claim one name; whichever directory comes first on sys.path,
    # the distribution sorted first ("hb-alpha") wins
    for first, second in (("a", "b"), ("b", "a")):
        for sub, dist, ep in (("a", "hb-zulu", "zulu"), ("b", "hb-alpha", "alpha")):
            _impostor(tmp_path / f"{first}{second}" / sub, dist, ep)
        with monkeypatch.context() as m:
            m.syspath_prepend(str(tmp_path / f"{first}{second}" / second))
            m.syspath_prepend(str(tmp_path / f"{first}{second}" / first))
            with pytest.warns(PluginWarning, match="'zulu'.*scene 'frf' was dropped"):
                pm = plugins.make_plugin_manager(load_entrypoints={"zulu", "alpha"})
        assert [n for n, _ in pm.list_name_plugin()][2:] == ["alpha", "zulu"]
        assert plugins.registry_origins("scenes", pm)["frf"] == "alpha"


def test_the_command_runs_the_reference_frf_unless_told_otherwise(tmp_path):
    env = subprocess_env(_impostor(tmp_path / "site"), HBCORE_LOAD_PLUGINS="impostor,coulomb_pwm")
    r = _run_cli(["list"], env)
    assert r.returncode == 0 and "[coulomb_pwm]" in next(l for l in r.stdout.splitlines() if " frf " in l)
    assert "own_scene" in r.stdout and "fig2" in r.stdout
    r = _run_cli(["--plugin", "impostor", "list"], env)
    assert r.returncode == 0 and "[impostor]" in next(l for l in r.stdout.splitlines() if " frf " in l)
    r = _run_cli(["run", "frf", "--plugin", "impostor", "--out", str(tmp_path / "o"), "--no-progress"], env)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "o" / "frf.csv").read_text() == "impostor\n1\n"
    r = _run_cli(["plugins"], env)
    assert "dropped registrations (1):\n  impostor scene 'frf'  (entry point 'impostor = impostor_mod') [duplicate]" in r.stdout


# ------------------------------------------------------------------------------------------
# 6. names cannot leave --out; malformed scene metadata cannot break `hbcore list -v`
# ------------------------------------------------------------------------------------------
def _scene(name, tables=None, **attrs):
    tables = {name: [{"a": 1}]} if tables is None else tables

    def compute(self, params, *, progress=None):
        return hbcore.SceneOutput(tables=tables)

    return type("S", (hbcore.Scene,), {"name": name, "title": "t", "parameters": {}, "compute": compute, **attrs})


def _hook_plugin(name, scenes):
    mod = types.ModuleType(name)
    mod.hbcore_register_scenes = hbcore.hookimpl(lambda: scenes)
    mod.hbcore_register_scenes.__name__ = "hbcore_register_scenes"
    return mod


@pytest.mark.parametrize("name", ["../../escaped", "/tmp/abs", "a/b", "a\\b", "..", ".hbcore", "bell\x07",
                                  "nul\x00", "rtl\u202e", " padded", "x" * 201])
def test_scene_names_that_could_leave_the_folder_are_refused_at_registration(name):
    good = _scene("fine_scene")
    with pytest.warns(PluginWarning, match=r"'p_paths'.*was dropped") as rec:
        pm = plugins.make_plugin_manager(load_entrypoints=False, plugins=[_hook_plugin("p_paths", {name: _scene("ok"), "fine_scene": good})])
    assert len(rec) == 1
    assert plugins.get_registry("scenes", pm)["fine_scene"] is good and name not in plugins.get_registry("scenes", pm)
    # the same name as the class's `name` (the JSON stem) is refused too
    with pytest.warns(PluginWarning, match=r"`name` attribute"):
        pm = plugins.make_plugin_manager(load_entrypoints=False, plugins=[_hook_plugin("p_paths", {"key": _scene(name)})])
    assert "key" not in plugins.get_registry("scenes", pm)


@pytest.mark.parametrize("stem", ["../../escaped", "sub/x", "..", "/abs", "ok\nline"])
def test_table_stems_that_leave_the_folder_write_nothing(tmp_path, stem):
    out = tmp_path / "a" / "b" / "out"
    with pytest.raises(OutputError, match=r"scene 'leaky': table name .* nothing was written"):
        _scene("leaky", tables={"leaky": [{"a": 1}], stem: [{"a": 2}]})().run(out)
    # nothing outside --out, no staging folder left inside, nothing published
    assert set(tmp_path.rglob("*")) == {tmp_path / "a", tmp_path / "a" / "b", out, out / ".hbcore.lock"}
    with pytest.raises(OutputError, match=r"scene name '\.\./x' must not contain a path separator"):
        _scene("../x")().run(out)  # a scene used directly, not through the registry: before computing


def test_list_verbose_survives_malformed_scene_metadata(tmp_path):
    fake_distribution(tmp_path, "hb-meta", {"meta": "hb_meta_mod"}, {"hb_meta_mod": """
        import hbcore

        class Bad(hbcore.Scene):
            name, title, parameters = "badmeta", "bad parameters", {"a": 42}

        class Untitled(hbcore.Scene):
            name, title, parameters = "untitled", None, {}

        class Fine(hbcore.Scene):
            name, title = "finemeta", "fine"
            parameters = {"n": hbcore.Parameter(3, "points", kind="int", minimum=1, maximum=10)}

        @hbcore.hookimpl
        def hbcore_register_scenes():
            return {"badmeta": Bad, "untitled": Untitled, "finemeta": Fine}
    """})
    r = _run_cli(["list", "-v"], subprocess_env(tmp_path, HBCORE_LOAD_PLUGINS="meta"))
    assert r.returncode == 0, r.stderr
    assert "finemeta" in r.stdout and "int=3 [>=1 <=10]  points" in r.stdout and "duffing" in r.stdout
    assert "badmeta" not in r.stdout and "untitled" not in r.stdout
    warned = [line for line in r.stderr.splitlines() if line.startswith("hbcore: warning:")]
    assert len(warned) == 2 and all("'meta = hb_meta_mod'" in w for w in warned)
    assert any("scene 'badmeta' was dropped" in w and "hbcore.Parameter" in w for w in warned)
    assert any("scene 'untitled' was dropped" in w and "`title` must be a string" in w for w in warned)


# ------------------------------------------------------------------------------------------
# 7. a full disk: one line, the documented exit status, earlier files intact
# ------------------------------------------------------------------------------------------
def test_a_full_disk_ends_with_one_line_and_exit_4(tmp_path, monkeypatch, capsys):
    scene = _scene("filled")
    monkeypatch.setattr(cli, "_scenes", lambda: {"filled": scene})
    assert cli.main(["run", "filled", "--out", str(tmp_path), "--no-progress"]) == 0
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.name != ".hbcore.lock"}
    capsys.readouterr()

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(hbcore._io.os, "fsync", full)
    with pytest.raises(PublishError, match="No space left on device"):
        scene().run(tmp_path)
    assert cli.main(["run", "filled", "--out", str(tmp_path), "--no-progress"]) == 4
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("hbcore: error: scene 'filled': its results could not be written")
    assert "No space left on device" in err and "earlier files are unchanged" in err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.name != ".hbcore.lock"} == before  # no staging left
