"""The ``hbcore`` command line (small scenes via --set; the full paper run is not a default test)."""

import csv
import hashlib
import json
import os
import signal
import stat
import subprocess
import sys
import time

import numpy as np
import pytest

import hbcore
from hbcore import cli, plugins, scenes

from _fakedist import fake_distribution, subprocess_env


@pytest.fixture(autouse=True)
def reference_plugin_only(monkeypatch):
    # tests/conftest.py disables entry points; the CLI tests need the reference plugin.
    monkeypatch.setenv("HBCORE_LOAD_PLUGINS", "coulomb_pwm")
    monkeypatch.setattr(plugins, "_GLOBAL", None)


def run(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_list_and_plugins(capsys):
    code, out, _ = run(["list"], capsys)
    assert code == 0 and "fig4" in out and "duffing" in out
    code, out, _ = run(["plugins"], capsys)
    assert code == 0 and "coulomb_pwm  (hbcore-coulomb-pwm 0.1.0)" in out and "hbcore.builtin  (hbcore" in out


def test_run_frf_small(tmp_path, capsys):
    code, out, err = run(["run", "frf", "--set", "omegas=0.3,0.45", "--set", "n_harmonics=8", "--set", "validate=2",
                          "--out", str(tmp_path), "--no-progress"], capsys)
    assert code == 0, err
    rows = list(csv.DictReader(open(tmp_path / "frf.csv")))
    assert {"omega", "theta_rms", "theta_rms_ac", "converged", "iterations"} <= set(rows[0])
    hbm = [r for r in rows if r["method"] == "hbm"]
    ref = [r for r in rows if r["method"] == "time_domain"]
    assert [float(r["omega"]) for r in hbm] == [0.3, 0.45] and len(ref) == 2
    assert all(r["converged"] == "True" for r in rows)
    for h, t in zip(hbm, ref):  # Nh = 8: a few per cent (truncation ~ 1/Nh)
        assert abs(float(h["theta_rms"]) - float(t["theta_rms"])) < 0.05 * float(t["theta_rms"])
    assert float(hbm[0]["theta_rms"]) >= float(hbm[0]["theta_rms_ac"])
    assert {"frf.csv", "frf.json", "frf.png"} <= set(os.listdir(tmp_path))


@pytest.mark.parametrize("argv, message", [
    (["run", "nope"], "valid scenes"),
    (["run", "frf", "--set", "alfa=0.3"], "valid parameters"),
    (["run", "frf", "--set", "alpha=1.5"], "`alpha` must be in [0.0, 1.0], got '1.5'"),
    (["run", "frf", "--set", "load=-1"], "`load` must be >= 0.0, got '-1'"),
    (["run", "frf", "--set", "n_harmonics=0"], "`n_harmonics` must be in [1, 1000], got '0'"),
    (["run", "frf", "--set", "n_harmonics=1e9"], "`n_harmonics` must be in [1, 1000], got '1e9'"),
    (["run", "frf", "--set", "omegas=0.3,-1"], "`omegas` must be > 0.0, got '-1'"),
    (["run", "fig3", "--set", "n_points=1e9"], "`n_points` must be in [16, 1000000], got '1e9'"),
    (["run", "fig5", "--set", "n_alpha=1e6"], "`n_alpha` must be in [1, 1000], got '1e6'"),
    (["run", "fig5", "--set", "workers=4096"], "`workers` must be in [1, 64], got '4096'"),
    (["run", "duffing", "--set", "n_harmonics=1e9"], "`n_harmonics` must be in [1, 1000], got '1e9'"),
    (["run", "frf", "--set", "friction=magic"], "one of ['exact', 'regularized']"),
    (["run", "frf", "--set", "alpha"], "name=value"),
    (["run", "frf", "--set", "tau_g=100"], "`tau_g` must be in [0, P)"),
])
def test_bad_input_is_refused(tmp_path, capsys, argv, message):
    code, out, err = run(argv + ["--out", str(tmp_path)], capsys)
    assert code == 2 and message in err, err
    assert "Traceback" not in err
    assert not os.listdir(tmp_path)


def test_every_size_parameter_of_every_scene_is_bounded():
    """Counts of harmonics, points, frequencies, rows, workers: none is unbounded."""
    pm = plugins.make_plugin_manager(load_entrypoints=True)  # every installed plugin's scenes
    sizes = 0
    for name, cls in plugins.get_registry("scenes", pm).items():
        for pname, spec in cls.parameters.items():
            if spec.kind in ("int", "ints"):
                sizes += 1
                assert spec.maximum is not None, f"scene {name!r}: size parameter {pname!r} has no maximum"
                assert spec.default is None or max(np.atleast_1d(spec.default)) <= spec.maximum
    assert sizes >= 15


def test_interrupted_write_leaves_no_file(tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(scenes.os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        scenes.write_csv(tmp_path / "x.csv", [{"a": 1}])
    assert os.listdir(tmp_path) == []


def test_atomic_write_replaces_existing(tmp_path):
    p = tmp_path / "t.json"
    scenes.write_json(p, {"a": float("nan")})
    scenes.write_json(p, {"a": 1})
    assert p.read_text().strip().endswith("}") and '"a": 1' in p.read_text()
    assert os.listdir(tmp_path) == ["t.json"]


# --------------------------------------------------------------------------------------------
# --out: checked before any work
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("make_out, message", [
    (lambda tmp: str(tmp / "a_file"), "it exists and is not a directory"),
    (lambda tmp: "/proc/x", "'/proc/x' cannot be created"),
    (lambda tmp: "", "must be a directory path, got '' (empty)"),
    (lambda tmp: "   ", "(empty)"),
    (lambda tmp: str(tmp / "a_file" / "sub"), "cannot be created"),
])
def test_bad_out_is_refused_before_any_work(tmp_path, capsys, monkeypatch, make_out, message):
    (tmp_path / "a_file").write_text("keep me")
    computed = []
    monkeypatch.setattr(scenes.Scene, "compute", lambda self, *a, **k: computed.append(1))
    code, out, err = run(["run", "frf", "--set", "omegas=0.3", "--out", make_out(tmp_path), "--no-progress"], capsys)
    assert code == 2 and message in err and "`--out`" in err, err
    assert "Traceback" not in err and not computed
    assert (tmp_path / "a_file").read_text() == "keep me"


def test_read_only_out_is_refused(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        if os.access(ro, os.W_OK) and os.geteuid() == 0:  # root ignores modes: use a read-only mount
            out = "/proc/self"
        else:
            out = str(ro)
        code, _, err = run(["run", "frf", "--set", "omegas=0.3", "--out", out, "--no-progress"], capsys)
    finally:
        os.chmod(ro, 0o755)
    assert code == 2 and "`--out`" in err and ("not writable" in err or "cannot be created" in err), err


# --------------------------------------------------------------------------------------------
# publication: staging, manifest, lock, umask
# --------------------------------------------------------------------------------------------
def _check_published(out_dir, scene):
    """The scene's files on disk belong to one run: manifest hashes and run id agree."""
    manifest = json.loads((out_dir / f"{scene}.manifest.json").read_text())
    meta = json.loads((out_dir / f"{scene}.json").read_text())
    assert manifest["run_id"] == meta["run_id"] and manifest["scene"] == scene
    for entry in manifest["files"]:
        assert hashlib.sha256((out_dir / entry["name"]).read_bytes()).hexdigest() == entry["sha256"], entry["name"]
    assert not [n for n in os.listdir(out_dir) if n.startswith(scenes.STAGING_PREFIX) or n.endswith(".tmp")]
    return manifest, meta


def test_run_publishes_files_with_a_manifest_and_umask_modes(tmp_path, capsys):
    old = os.umask(0o022)
    try:
        code, out, err = run(["run", "frf", "--set", "omegas=0.3", "--set", "n_harmonics=4", "--out", str(tmp_path),
                              "--no-progress"], capsys)
    finally:
        os.umask(old)
    assert code == 0, err
    manifest, meta = _check_published(tmp_path, "frf")
    assert [f["name"] for f in manifest["files"]] == ["frf.csv", "frf.png", "frf.json"]
    assert manifest["parameters"]["omegas"] == [0.3] and manifest["hbcore_version"] == hbcore.__version__
    assert manifest["started_utc"] <= manifest["finished_utc"]
    for name in ("frf.csv", "frf.png", "frf.json", "frf.manifest.json"):
        assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == 0o644, name


def test_atomic_write_honours_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        scenes.write_csv(tmp_path / "a.csv", [{"a": 1}])
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "a.csv").st_mode) == 0o640


def test_failed_compute_publishes_nothing_and_keeps_earlier_files(tmp_path, capsys, monkeypatch):
    code, _, err = run(["run", "frf", "--set", "omegas=0.3", "--set", "n_harmonics=4", "--out", str(tmp_path),
                        "--no-progress"], capsys)
    assert code == 0, err
    before = {n: (tmp_path / n).read_bytes() for n in os.listdir(tmp_path) if not n.startswith(".")}

    def fail_while_writing(path, figure, dpi=130):
        raise KeyboardInterrupt  # the worst moment: some files are already staged

    monkeypatch.setattr(scenes, "write_figure", fail_while_writing)
    code, _, err = run(["run", "frf", "--set", "omegas=0.4", "--set", "n_harmonics=4", "--out", str(tmp_path),
                        "--no-progress"], capsys)
    assert code == 130 and "published nothing" in err
    assert {n: (tmp_path / n).read_bytes() for n in os.listdir(tmp_path) if not n.startswith(".")} == before
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".")]  # no staging and no lock file left


def test_the_lock_file_goes_when_the_run_ends(tmp_path, capsys):
    code, _, err = run(["run", "frf", "--set", "omegas=0.3", "--set", "n_harmonics=4", "--out", str(tmp_path),
                        "--no-progress"], capsys)
    assert code == 0, err
    assert not (tmp_path / scenes.LOCK_NAME).exists()
    with scenes.output_lock(tmp_path):  # held while the run lasts, re-entrant, removed at the end
        assert (tmp_path / scenes.LOCK_NAME).exists()
        with scenes.output_lock(tmp_path):
            pass
        assert (tmp_path / scenes.LOCK_NAME).exists()
    assert not (tmp_path / scenes.LOCK_NAME).exists()
    stale = tmp_path / scenes.LOCK_NAME  # a killed run's file (no holder) is taken over and removed
    stale.write_text("pid 1, since long ago\n")
    with scenes.output_lock(tmp_path):
        assert f"pid {os.getpid()}" in stale.read_text()
    assert not stale.exists()


def test_bare_hbcore_prints_help_and_exits_0(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run([], capsys)
    assert code == 0, err
    assert out.startswith("usage: hbcore") and "run" in out and "list" in out
    assert not os.listdir(tmp_path)  # nothing was run: no ./hbcore-results


def test_run_scene_help_lists_its_parameters(tmp_path, capsys, monkeypatch):
    from hbcore_coulomb_pwm.scenes import Fig4

    monkeypatch.chdir(tmp_path)
    code, out, err = run(["run", "fig4", "--help"], capsys)
    assert code == 0, err
    lines = out.splitlines()
    for name, spec in Fig4.parameters.items():  # every parameter, with its default and range
        assert any(line.split()[:1] == [name] and spec.describe() in line for line in lines), (name, out)
    assert Fig4.title in out and not os.listdir(tmp_path)
    code, out, _ = run(["run", "--help"], capsys)
    assert code == 0 and "usage: hbcore run" in out and "--set" in out
    code, out, err = run(["run", "nope", "--help"], capsys)
    assert code == 2 and "valid scenes" in err and "Traceback" not in err


def test_second_writer_is_refused_while_the_lock_is_held(tmp_path, capsys):
    with scenes.output_lock(tmp_path):
        r = subprocess.run([sys.executable, "-m", "hbcore.cli", "run", "frf", "--set", "omegas=0.3", "--out",
                            str(tmp_path), "--no-progress"], env=subprocess_env(HBCORE_LOAD_PLUGINS="coulomb_pwm"),
                           capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "is in use by another hbcore run (pid" in r.stderr, r.stderr
    assert f"pid {os.getpid()}" in r.stderr and "Traceback" not in r.stderr
    assert not [n for n in os.listdir(tmp_path) if not n.startswith(".")]


def test_a_dead_runs_staging_directory_is_cleaned_up(tmp_path, capsys):
    stale = tmp_path / f"{scenes.STAGING_PREFIX}deadbeef"
    stale.mkdir()
    (stale / "frf.csv").write_text("half")
    code, _, err = run(["run", "frf", "--set", "omegas=0.3", "--set", "n_harmonics=4", "--out", str(tmp_path),
                        "--no-progress"], capsys)
    assert code == 0, err
    assert not stale.exists()
    _check_published(tmp_path, "frf")


def test_two_concurrent_runs_never_mix(tmp_path):
    """Two `hbcore run frf` with different frequencies into one --out, started together.

    Whatever the interleaving, either one is refused by the lock (exit 2, clear message) or they
    ran one after the other; the CSV and JSON on disk always come from the same run.
    """
    env = subprocess_env(HBCORE_LOAD_PLUGINS="coulomb_pwm")
    for trial in range(1):  # one start of the pair (each costs two interpreter starts, ~9 s at load 6)
        out = tmp_path / f"out{trial}"
        omegas = (0.3, 0.45)
        procs = [subprocess.Popen([sys.executable, "-m", "hbcore.cli", "run", "frf", "--set", f"omegas={om}",
                                   "--set", "n_harmonics=4", "--out", str(out), "--no-progress"], env=env,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for om in omegas]
        results = [(p.wait(timeout=120), p.stderr.read()) for p in procs]
        for p in procs:
            p.stdout.close()
            p.stderr.close()
        codes = sorted(c for c, _ in results)
        assert codes in ([0, 0], [0, 2]), results
        for code, err in results:
            if code == 2:
                assert "is in use by another hbcore run" in err and "Traceback" not in err
        manifest, meta = _check_published(out, "frf")
        rows = list(csv.DictReader(open(out / "frf.csv")))
        assert [float(r["omega"]) for r in rows if r["method"] == "hbm"] == meta["parameters"]["omegas"]
        # the files on disk are those of a run that succeeded, never of the refused one
        succeeded = [[om] for om, (code, _) in zip(omegas, results) if code == 0]
        assert meta["parameters"]["omegas"] in succeeded, (meta["parameters"], results)
        assert not (out / scenes.LOCK_NAME).exists()


# --------------------------------------------------------------------------------------------
# SIGINT / SIGTERM: workers stopped at once, nothing partial published, exit 130 / 143
# --------------------------------------------------------------------------------------------
SLOW_PLUGIN = '''
import os, time
import numpy as np
import hbcore


def busy_build(c):
    # a row that runs "forever" in pure Python (bytecode, like a real solve), announcing itself
    open(os.path.join(os.environ["HB_MARKERS"], f"worker-{os.getpid()}"), "w").close()
    t_end = time.time() + 60
    while time.time() < t_end:
        sum(i * i for i in range(1000))
    return hbcore.System(1.0, c, 1.0, forcing={"sin": {1: 1.0}})


class Slow(hbcore.Scene):
    name = "slow"
    title = "a map whose rows never end (signal tests)"
    parameters = {"rows": hbcore.Parameter(6, "rows", kind="int", minimum=1, maximum=100)}

    def compute(self, params, *, progress=None):
        m = hbcore.response_map(busy_build, [0.1] * params["rows"], np.array([1.0]), hbcore.FourierBasis(1),
                                executor="process", max_workers=2, pool="fixed")
        return hbcore.SceneOutput(tables={"slow": [{"rms": float(m.rms[0, 0])}]})


@hbcore.hookimpl
def hbcore_register_scenes():
    return {"slow": Slow}
'''


def _alive(pid):
    """True if ``pid`` runs (a zombie, dead but not reaped by a container's init, counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (FileNotFoundError, ProcessLookupError):
        return False


def _descendants(pid):
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as fh:
                    kids = [int(k) for k in fh.read().split()]
                out += kids
                todo += kids
        except (FileNotFoundError, ProcessLookupError):
            pass
    return out


@pytest.mark.skipif(not os.path.exists("/proc/self/task"), reason="needs Linux /proc to find child processes")
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_stops_workers_and_publishes_nothing(tmp_path, sig, code):
    site = fake_distribution(tmp_path / "site", "hb-slow", {"slow": "hb_slow_mod"}, {"hb_slow_mod": SLOW_PLUGIN})
    markers = tmp_path / "markers"
    markers.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    earlier = out / "slow.csv"  # an earlier run's file of the same scene: the interrupted run leaves it alone
    earlier.write_text("rms\n0.5\n")
    before = os.stat(earlier)
    env = subprocess_env(site, HBCORE_LOAD_PLUGINS="slow", HB_MARKERS=str(markers))
    proc = subprocess.Popen([sys.executable, "-m", "hbcore.cli", "run", "slow", "--out", str(out), "--no-progress"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while len(os.listdir(markers)) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        workers = [int(n.split("-")[1]) for n in os.listdir(markers)]
        assert len(workers) == 2, proc.communicate(timeout=5)
        family = set(_descendants(proc.pid)) | set(workers)
        t0 = time.monotonic()
        proc.send_signal(sig)
        try:
            rc = proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            rc = None
        elapsed = time.monotonic() - t0
        orphans = [p for p in family if _alive(p)]
    finally:
        for pid in [proc.pid] + sorted(family):  # never leave anything behind, even when failing
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        err = proc.communicate(timeout=10)[1]
    assert rc == code, err
    assert f"interrupted by {sig.name}" in err and "Traceback" not in err
    # workers are stopped at once (1-1.5 s measured quiet, past 3 s at load 8+ on 2 cores), not
    # waited for: a waited-for worker runs its 60 s row, so the bound only has to sit well below that
    assert elapsed < 8.0, elapsed
    assert not orphans, f"orphaned processes {orphans}"
    assert sorted(os.listdir(out)) == ["slow.csv"]  # nothing published, no staging or lock file left
    after = os.stat(earlier)
    assert earlier.read_text() == "rms\n0.5\n" and (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)


class _InterruptingFinder:
    """A meta-path finder that raises KeyboardInterrupt for one module, as a Ctrl-C during its import."""

    def __init__(self, name):
        self.name = name

    def find_spec(self, fullname, path=None, target=None):
        if fullname == self.name:
            raise KeyboardInterrupt
        return None


def test_the_console_command_ends_an_interrupt_while_importing_with_one_line(monkeypatch, capsys):
    import hbcore_cli

    monkeypatch.delitem(sys.modules, "hbcore.cli")
    monkeypatch.setattr(sys, "meta_path", [_InterruptingFinder("hbcore.cli")] + sys.meta_path)
    assert hbcore_cli.main(["list"]) == 130
    err = capsys.readouterr().err
    assert err.splitlines() == ["hbcore: interrupted by SIGINT while starting: nothing was run or published"]


def test_the_console_command_runs_the_cli(capsys):
    import hbcore_cli

    assert hbcore_cli.main(["list"]) == 0
    assert "duffing" in capsys.readouterr().out
