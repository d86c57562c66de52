"""Progress that does not lie: the bar counts the work that takes the time, names the sub-task,
shows an ETA, and off a terminal writes one line per sub-task (with elapsed time) as it goes."""

import re
import subprocess
import sys

import pytest

import hbcore
from hbcore import _progress, plugins

from _fakedist import subprocess_env

LINE = re.compile(r"^(?P<label>\w+): (?P<text>.*) \[(?P<done>\d+)/(?P<total>\d+)(?:, (?P<elapsed>[0-9.]+) s)?"
                  r"(?:, ETA (?P<eta>[0-9.]+) s)?\]$")
DONE = re.compile(r"^(?P<label>\w+): done \[(?P<done>\d+)/(?P<total>\d+)\] in (?P<elapsed>[0-9.]+) s$")


@pytest.fixture(autouse=True)
def reference_plugin_only(monkeypatch):
    monkeypatch.setenv("HBCORE_LOAD_PLUGINS", "coulomb_pwm")
    monkeypatch.setattr(plugins, "_GLOBAL", None)


def _parse(err, label):
    """``(sub-task lines, done line)`` of one bar in a stderr text; fails on any other line of it."""
    tasks, done = [], None
    for line in err.splitlines():
        if not line.startswith(f"{label}: "):
            continue
        m = DONE.match(line)
        if m:
            done = m
            continue
        m = LINE.match(line)
        assert m, f"not a progress line: {line!r}"
        tasks.append(m)
    assert done is not None, err
    return tasks, done


def test_log_mode_writes_one_line_per_sub_task_with_elapsed_time_and_eta(capsys, monkeypatch):
    clock = iter(range(100))
    monkeypatch.setattr(_progress.time, "perf_counter", lambda: float(next(clock)))
    with hbcore.ProgressBar(4, "log", label="demo") as bar:
        bar.task("first")
        bar.update(1)
        bar.task("second")
        bar.update(3)
    tasks, done = _parse(capsys.readouterr().err, "demo")
    assert [m["text"] for m in tasks] == ["first", "second"]
    assert [(int(m["done"]), int(m["total"])) for m in tasks] == [(0, 4), (1, 4)]
    assert tasks[0]["eta"] is None  # nothing done yet: no estimate
    # the fake clock ticks once a call: 'second' comes after 1 of 4 units, ETA = elapsed · 3 / 1
    t1, t2 = float(tasks[0]["elapsed"]), float(tasks[1]["elapsed"])
    assert 0 < t1 < t2 and float(tasks[1]["eta"]) == 3 * t2
    assert (int(done["done"]), int(done["total"])) == (4, 4)


def test_log_mode_heartbeat_while_one_sub_task_runs_long(capsys, monkeypatch):
    monkeypatch.setattr(_progress, "LOG_EVERY", 0.0)
    with hbcore.ProgressBar(3, "log", label="demo") as bar:
        bar.task("long")
        bar.update()
        bar.update()
        bar.update()  # the last unit: the closing line says it
    tasks, _ = _parse(capsys.readouterr().err, "demo")
    assert [(m["text"], int(m["done"])) for m in tasks] == [("long", 0), ("long", 1), ("long", 2)]


def test_terminal_bar_shows_eta_and_the_sub_task(capsys, monkeypatch):
    clock = iter(range(100))
    monkeypatch.setattr(_progress.time, "perf_counter", lambda: float(next(clock)))
    with hbcore.ProgressBar(2, True, label="demo") as bar:
        bar.task("sweep α = 0.4")
        bar.update()
    err = capsys.readouterr().err
    assert "\r" in err and "sweep α = 0.4" in err and "ETA" in err and "1/2" in err


def test_off_and_callback_modes(capsys):
    seen = []
    with hbcore.ProgressBar(2, lambda d, t: seen.append((d, t)), label="demo") as bar:
        bar.task("x")
        bar.update(2)
    with hbcore.ProgressBar(2, False, label="demo") as bar:
        bar.task("x")
        bar.update(2)
    assert seen == [(2, 2)] and capsys.readouterr().err == ""
    with pytest.raises(hbcore.ArgumentTypeError, match="'log'"):
        hbcore.frequency_response(hbcore.System(1.0, 0.1, 1.0, forcing={"sin": {1: 1.0}}), [1.0], progress="bar")


def test_hbcore_run_off_a_terminal_logs_sub_tasks_to_a_file_as_they_go(tmp_path):
    """`hbcore run energy` with stderr redirected to a file (a log, CI): a line per sub-task with
    the elapsed time, the time-domain references counted point by point (they take ~all the time:
    the bar used to reach 10/10 after the HB sweeps and then stay silent)."""
    err_path = tmp_path / "stderr.log"
    with open(err_path, "w") as err:
        r = subprocess.run([sys.executable, "-m", "hbcore.cli", "run", "energy", "--set", "n_alpha=2",
                            "--set", "omegas=0.45,1.2", "--set", "workers=1", "--set", "load_model=pwm_exact",
                            "--set", "n_harmonics=10", "--out", str(tmp_path / "out")],
                           env=subprocess_env(HBCORE_LOAD_PLUGINS="coulomb_pwm"), stdout=subprocess.PIPE,
                           stderr=err, text=True, timeout=300)
    text = err_path.read_text()
    assert r.returncode == 0, text
    tasks, done = _parse(text, "energy")
    assert [m["text"] for m in tasks] == ["HBM sweeps: 2 α × 2 Ω", "time domain [exact] 2 α: 4 points, 2 oracle checks"]
    # units: 2 HB sweeps, then one batch of 4 time-domain points and the oracle at 2 of them (n_oracle 2)
    assert [(int(m["done"]), int(m["total"])) for m in tasks] == [(0, 8), (2, 8)]
    assert (int(done["done"]), int(done["total"])) == (8, 8)
    elapsed = [float(m["elapsed"]) for m in tasks] + [float(done["elapsed"])]
    assert elapsed == sorted(elapsed) and tasks[1]["eta"] is not None
    assert "\r" not in text  # no redrawn bar in a log


def test_fig4_and_claims_count_the_time_domain_points(tmp_path, capsys):
    from hbcore_coulomb_pwm import scenes as S

    S.Fig4().run(tmp_path / "f4", {"n_omega": "3", "alphas": "0.4,0.8", "n_validate": "2", "n_stability": "1",
                                   "workers": "2", "load_model": "pwm_exact", "n_harmonics": "10"}, progress="log")
    tasks, done = _parse(capsys.readouterr().err, "fig4")
    # one batch on the scene's pool: 2 HB sweeps, 2 time-domain points, the oracle at 2 of them;
    # every unit counted, none twice
    assert [(m["text"], int(m["done"])) for m in tasks] == [
        ("2 HBM sweeps (3 Ω, exact-orbit stability at 1 Ω), time domain [exact] α = 0.8: 2 points, 2 oracle checks", 0)]
    assert int(done["done"]) == int(done["total"]) == 8
    S.Claims().run(tmp_path / "cl", {"loads": "0.6", "band_n_omega": "3", "opt_n_omega": "3", "opt_n_alpha": "3",
                                     "opt_n_alpha_ref": "3", "references": "exact", "load_model": "pwm_exact",
                                     "n_harmonics": "10", "workers": "1"}, progress="log")
    tasks, done = _parse(capsys.readouterr().err, "claims")
    # batch 1: 3 HB band sweeps + 3 time-domain band sweeps (15 points) + 3 optimal-α HB sweeps + the
    # oracle at the 4 quoted points (25 units); batch 2: the 3 time-domain points at the optimal α
    assert [(m["text"], int(m["done"])) for m in tasks] == [
        ("6 band sweeps (5 Ω), optimal-α HBM grids at 1 load (3 α × 3 Ω), 4 oracle checks", 0),
        ("time-domain optimal α: 3 points", 25)]
    assert int(done["done"]) == int(done["total"]) == 28


def test_every_registered_scene_draws_a_bar_that_ends_full(tmp_path, capsys):
    """Each scene of both plugins and hbcore's own, at tiny sizes, with progress='log': its bar
    names at least one sub-task and closes with done == total (no unit counted twice or missed).
    The time-domain parts are counted point by point in the tests above (energy, fig4, claims)."""
    from hbcore_contact import scenes as C
    from hbcore_coulomb_pwm import scenes as S
    from hbcore_coulomb_pwm.belt_scene import Belt

    from hbcore.builtin import DuffingScene

    tiny = [
        (C.JenkinsFRF, {"n_omega": "2", "validate": "0", "refine": "1"}),
        (C.IwanMicroslip, {"amplitudes": "0.1,0.5", "n_sliders": "20"}),
        (C.GapFRF, {"n_harmonics": "5"}),
        (C.Contact2DFRF, {"n_omega": "3", "n_harmonics": "5"}),
        (C.RubFRF, {"n_omega": "3", "validate": "1", "n_harmonics": "7"}),
        (S.Fig2, {"n_omega": "3", "n_validate": "0", "workers": "1", "n_harmonics": "6"}),
        (S.FRF, {"omegas": "0.5,1.2", "validate": "1", "n_harmonics": "6", "load_model": "pwm_exact"}),
        (Belt, {"n_v": "3", "validate": "0"}),
        (DuffingScene, {"n_omega": "7"}),
    ]
    for cls, params in tiny:
        cls().run(tmp_path / cls.name, params, progress="log")
        tasks, done = _parse(capsys.readouterr().err, cls.name)
        assert tasks and int(done["done"]) == int(done["total"]), (cls.name, tasks, done)
