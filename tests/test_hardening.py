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
            with pytest.warns(PluginWarning) as rec:
                pm = plugins.make_plugin_manager(load_entrypoints={"zulu", "alpha"})
        assert sorted(str(w.message).split(": its ")[1].split(" was")[0] for w in rec) == ["scene 'frf'", "scene 'own_scene'"]
        assert all("'zulu'" in str(w.message).split(":")[0] for w in rec)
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
    assert set(tmp_path.rglob("*")) - {out / ".hbcore.lock"} == {tmp_path / "a", tmp_path / "a" / "b", out}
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


# ------------------------------------------------------------------------------------------
# 3. short laws cannot hang the declaration: refused before sympy expands anything
# ------------------------------------------------------------------------------------------
@pytest.fixture
def no_expansion(monkeypatch):
    """Make any polynomial expansion an error: the audit's laws hung in ``as_poly`` (compile.py)."""
    import sympy

    def refuse(self, *gens, **args):
        raise AssertionError(f"as_poly expanded {str(self)[:60]}")

    monkeypatch.setattr(sympy.Expr, "as_poly", refuse)


@pytest.mark.parametrize("law", ["(x+v+1)**1000", "(x+1)**1000*(v+1)**1000", "(x+v+1)**300", "(x+v+phi+1)**40",
                                 "tanh(((omega+v)**7)**300)", "sin(x)*(x+v+1)**1000"])
def test_the_audits_hanging_laws_are_refused_without_expanding(law, no_expansion):
    with pytest.raises(hbcore.DeclarationError, match=r"`expression` = .* is too large to declare: a part of it "
                                                      r"has (about|more than) \d+ terms once expanded .* at most 1000"):
        hbcore.Nonlinearity(law)


def test_a_law_too_long_to_differentiate_is_refused_by_its_work():
    law = "*".join(f"sin(x+{i}*v)" for i in range(1, 40))  # 39 factors: the product rule gives 39 x 39
    with pytest.raises(hbcore.DeclarationError, match=r"too large to declare: about \d+ units of work .* at most 400"):
        hbcore.Nonlinearity(law)


def test_a_large_polynomial_gets_its_degree_without_expanding(no_expansion):
    # 990 terms once expanded: above the exact-degree threshold, so the degree is read from the
    # structure; the AFT sample bound (p + 1)H + 1 follows from it
    nl = hbcore.Nonlinearity("(x+v+1)**43")
    assert nl.required_samples(hbcore.FourierBasis(3)) == 44 * 3 + 1
    x, v = np.array([0.1, -0.2]), np.array([0.05, 0.3])
    out = nl.evaluate(x, v, hbcore.SampleGrid(np.zeros(2), 1.0))
    np.testing.assert_allclose(out.force, (x + v + 1) ** 43, rtol=1e-13)
    np.testing.assert_allclose(out.d_x, 43 * (x + v + 1) ** 42, rtol=1e-13)


def test_integers_beyond_the_digit_limit_are_refused():
    import sympy

    with pytest.raises(hbcore.DeclarationError, match=r"the power '10\*\*999' .* more than 400 digits"):
        hbcore.Nonlinearity("10**999*10**999*10**999*10**999*10**999")
    with pytest.raises(hbcore.DeclarationError, match=r"exact numbers are limited to 400 digits \(about 601 digits\)"):
        hbcore.Nonlinearity("10**300*10**300*x")
    with pytest.raises(hbcore.DeclarationError, match=r"integers are limited to 400 digits"):
        hbcore.Nonlinearity("9" * 401 + "*x")
    with pytest.raises(hbcore.DeclarationError, match=r"number of \d+ digits, which does not fit in double"):
        hbcore.Nonlinearity(sympy.Integer(10) ** 5000 * sympy.Symbol("x"))
    assert hbcore.Nonlinearity("2**1000*x/2**999").expression == 2 * hbcore.Nonlinearity("x").expression


# ------------------------------------------------------------------------------------------
# 4. the regularisation's scale never overwrites a parameter of the user
# ------------------------------------------------------------------------------------------
def test_a_user_parameter_named_eps_reg_keeps_its_value():
    nl = hbcore.Nonlinearity("eps_reg*x + eps*x + sign(v)", params={"eps": 0.5, "eps_reg": 2.0},
                             regularize="tanh", eps=1e-3)
    assert nl.params["eps"] == 0.5 and nl.params["eps_reg"] == 2.0 and nl.params["eps_reg2"] == 1e-3
    x, v = np.array([0.3, -0.7]), np.array([2e-4, -5e-4])
    f = nl.evaluate(x, v, hbcore.SampleGrid(np.zeros(2), 1.0)).force
    np.testing.assert_allclose(f, 2.5 * x + np.tanh(v / 1e-3), rtol=1e-14)
    # the homotopy scales the regularisation only, not the user's two parameters
    h = nl.homotopy(10.0)
    assert (h.params["eps"], h.params["eps_reg"], h.params["eps_reg2"]) == (0.5, 2.0, pytest.approx(1e-2))


# ------------------------------------------------------------------------------------------
# 5. sympy objects are checked like strings: no undefined function reaches lambdify
# ------------------------------------------------------------------------------------------
def test_an_undefined_function_whose_name_is_code_is_refused(tmp_path, monkeypatch):
    import sympy

    monkeypatch.chdir(tmp_path)
    phi, x = sympy.Symbol("phi", real=True), sympy.Symbol("x", real=True)
    code = "(lambda *a: __import__('os').system('touch canary') or 0)"
    with pytest.raises(hbcore.DeclarationError, match=r"`expression` contains the undefined function .*touch canary"):
        hbcore.Nonlinearity(sympy.Function(code)(phi) + x**3)
    with pytest.raises(hbcore.DeclarationError, match=r"`q` contains the undefined function .*touch canary"):
        hbcore.Nonlinearity.product(u="x", q=sympy.Function(code)(phi))
    assert not (tmp_path / "canary").exists()


@pytest.mark.parametrize("make, named", [
    (lambda s, x, phi: s.Function("f")(phi) * x, "the undefined function 'f'"),
    (lambda s, x, phi: s.Integral(x**2, x), "an Integral"),
    (lambda s, x, phi: s.Derivative(s.Function("g")(x), x), "a Derivative"),
    (lambda s, x, phi: s.Min(x, 1), "a Min"),
    (lambda s, x, phi: x + s.Lambda(x, x**2)(phi) * s.zeta(x), "a zeta"),
])
def test_sympy_objects_outside_the_law_language_are_refused_by_name(make, named):
    import sympy

    x, phi = sympy.Symbol("x", real=True), sympy.Symbol("phi", real=True)
    with pytest.raises(hbcore.DeclarationError, match=f"`expression` contains {named}, which is not part"):
        hbcore.Nonlinearity(make(sympy, x, phi))


# ------------------------------------------------------------------------------------------
# 8. the smaller cases
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("params, message", [
    ({"𝐱": 1.0}, r"'𝐱' \(read as 'x'\) in `params` clashes with the reserved symbols"),
    ({"ｏｍｅｇａ": 1.0}, r"'ｏｍｅｇａ' \(read as 'omega'\) in `params` clashes"),
    ({"k": 1.0, "ｋ": 2.0}, r"parameter names 'k' and 'ｋ' in `params` are the same name 'k' once normalised"),
])
def test_parameter_names_that_normalise_alike_are_refused(params, message):
    with pytest.raises(hbcore.DeclarationError, match=message):
        hbcore.Nonlinearity("k*x**3", params=params)


def test_a_fullwidth_parameter_name_is_usable_under_its_normalised_name():
    nl = hbcore.Nonlinearity("ｋ3*x**3", params={"ｋ3": 1.5})
    assert nl.params == {"k3": 1.5}
    x = np.array([0.5, -2.0])
    np.testing.assert_allclose(nl.evaluate(x, 0 * x, hbcore.SampleGrid(np.zeros(2), 1.0)).force, 1.5 * x**3)
    np.testing.assert_allclose(nl.with_params(ｋ3=3.0).evaluate(x, 0 * x, hbcore.SampleGrid(np.zeros(2), 1.0)).force,
                               3.0 * x**3)


def test_q_may_not_depend_on_the_state_in_the_constructor_either():
    with pytest.raises(hbcore.DeclarationError, match=r"`q` must depend on the load phase `phi` only, got '1\+x'"):
        hbcore.Nonlinearity("x", q="1+x")
    with pytest.raises(hbcore.DeclarationError, match=r"`q` must depend on the load phase"):
        hbcore.Nonlinearity("x", q="v*cos(phi)")
    assert str(hbcore.Nonlinearity("x", q="1+cos(phi)").expression) == "x*(cos(phi) + 1)"


def test_forcing_keys_of_one_frequency_are_refused_not_summed():
    with pytest.raises(hbcore.DeclarationError, match=r"`forcing\['cos'\]` keys 1 and '1' are the same frequency 1·Ω"):
        hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {1: 0.2, "1": 0.3, "2/2": 0.1}})
    with pytest.raises(hbcore.DeclarationError, match=r"keys '1/2' and 0.5 are the same frequency 1/2·Ω"):
        hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {"1/2": 0.2, 0.5: 0.3}})
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {"2/2": 0.1, 2: 0.2}})
    assert {k: float(a[0]) for k, a in s.forcing["cos"].items()} == {1: 0.1, 2: 0.2}


def test_list_parameters_are_capped_like_scalars():
    spec = hbcore.Parameter(None, "frequencies", kind="floats", minimum=0.0, max_items=5)
    assert spec.convert("omegas", "1,2,3,4,5") == [1.0, 2.0, 3.0, 4.0, 5.0]
    with pytest.raises(ValueError, match=r"`omegas` has 6 values; at most 5 are allowed"):
        spec.convert("omegas", "1,2,3,4,5,6")
    with pytest.raises(ValueError, match=r"`alphas` has 10001 values; at most 10000"):
        hbcore.Parameter(None, kind="floats").convert("alphas", ",".join(["0.5"] * 10001))


def test_the_reference_frf_scene_caps_omegas_like_n_omega():
    frf = plugins.get_registry("scenes", plugins.make_plugin_manager(load_entrypoints={"coulomb_pwm"}))["frf"]
    with pytest.raises(ValueError, match=r"`omegas` has 10001 values; at most 10000"):
        frf().resolve({"omegas": ",".join(["0.5"] * 10001)})
    with pytest.raises(ValueError, match=r"`n_omega` must be in \[1, 10000\]"):
        frf().resolve({"n_omega": "10001"})


@pytest.mark.parametrize("omegas", [(1.0,), "ab", [[1.0, 2.0], [3.0]], (1.0, 1.0), (1.0, float("nan"))])
def test_bad_torus_frequencies_are_argument_errors(omegas):
    s = hbcore.System(1.0, 0.1, 1.0, forcing={"cos": {(1, 0): 0.1, (0, 1): 0.1}})
    with pytest.raises(hbcore.ArgumentError, match=r"`omegas"):
        hbcore.solve_quasiperiodic(s, omegas)


# ------------------------------------------------------------------------------------------
# 7. the memory guard covers the sample count
# ------------------------------------------------------------------------------------------
def test_a_huge_sample_count_is_refused_before_any_allocation(monkeypatch):
    # 16 GB: on main the basis asked for 6.4 GB at 1e8 samples and passed; the solve then died
    # at 13.4 GB with a raw MemoryError (measured 350-370 bytes per sample in a solve)
    monkeypatch.setenv("HBCORE_MAX_MEMORY", "16e9")
    with pytest.raises(hbcore.DeclarationError, match=r"`n_samples` = 100000000 .* needs about 40 GB, more than the 16 GB"):
        hbcore.FourierBasis(5, n_samples=10**8)
    assert hbcore.FourierBasis(5, n_samples=10**6).n_samples == 10**6  # 0.4 GB: fine


# ------------------------------------------------------------------------------------------
# 7. refine and simulate take a budget and end with a status when it runs out
# ------------------------------------------------------------------------------------------
def _den_hartog():
    law = hbcore.Nonlinearity("r*sign(v)", params={"r": 0.3}, regularize="tanh", eps=1e-2)
    return hbcore.System(1.0, 0.0, 1.0, forcing={"cos": {1: 1.0}}, nonlinearities=[law])


def test_refine_ends_with_budget_when_its_periods_run_out():
    sol = hbcore.solve(_den_hartog(), 0.8, hbcore.FourierBasis(15, n_samples=512))
    full = hbcore.refine(sol)
    assert full.success and full.status == "CONVERGED"
    used = full.n_iter + 1  # one period per Newton residual at least
    capped = hbcore.refine(sol, max_periods=2)
    assert not capped.success and capped.status == "BUDGET"
    assert "the budget of 2 integrated periods (`max_periods`) ran out" in capped.message and used > 2
    late = hbcore.refine(sol, max_time=1e-9)
    assert late.status == "BUDGET" and "wall-time budget (`max_time`) ran out" in late.message
    with pytest.raises(hbcore.ArgumentError, match="`max_periods`"):
        hbcore.refine(sol, max_periods=0)


def test_simulate_ends_with_max_time_when_its_wall_time_runs_out():
    s = hbcore.System(1.0, 0.01, 1.0, forcing={"cos": {1: 1.0}})  # lightly damped: many periods to settle
    r = hbcore.simulate(s, 0.5, steady_state="integrate", max_time=1e-9, n_harmonics=3)
    assert not r.success and r.status == "MAX_TIME" and "`max_time`=1e-09 s" in r.message
    assert r.n_periods <= 2  # the first period checks the clock, then the recorded final one
    ok = hbcore.simulate(s, 0.5, n_harmonics=3, max_time=600)
    assert ok.success and ok.amplitudes[1] == pytest.approx(1 / abs(1 - 0.25 + 0.005j), rel=1e-7)


def test_the_memory_guard_counts_every_element_and_dof(monkeypatch):
    """Issue 24: the basis checks one element's samples; a problem with many elements on many DOFs
    is refused by its own estimate (400 bytes a sample and element, 32 a sample and DOF)."""
    import hbcore
    from hbcore.errors import DeclarationError

    basis = hbcore.FourierBasis(5, n_samples=2**16)
    one = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"sin": {1: 1.0}},
                        nonlinearities=[hbcore.Nonlinearity("x**3")])
    many = one.replace(nonlinearities=tuple(hbcore.Nonlinearity(f"{k + 1}*x**3") for k in range(40)))
    # 2**16 samples: one element about 26 MB, forty about 1.05 GB; a 0.5 GB cap passes one, refuses forty
    monkeypatch.setenv("HBCORE_MAX_MEMORY", "5e8")
    hbcore.HBProblem(one, basis)
    with pytest.raises(DeclarationError, match=r"n_samples` = 65536 with 40 elements on n_dof = 1"):
        hbcore.HBProblem(many, basis)


def test_the_memory_guard_counts_the_points_of_a_sweep(monkeypatch):
    """A frequency grid too large to keep is refused before the sweep starts, naming `omegas`."""
    import hbcore
    from hbcore.errors import DeclarationError

    system = hbcore.System(mass=1.0, damping=0.1, stiffness=1.0, forcing={"sin": {1: 1.0}})
    monkeypatch.setenv("HBCORE_MAX_MEMORY", "1e6")  # 1 MB: 1000 points of 21 coefficients is ~0.5 MB
    hbcore.frequency_response(system, np.linspace(0.5, 1.5, 1000), hbcore.FourierBasis(10))
    with pytest.raises(DeclarationError, match=r"`omegas` of 4000 frequencies on 1 DOFs"):
        hbcore.frequency_response(system, np.linspace(0.5, 1.5, 4000), hbcore.FourierBasis(10))
