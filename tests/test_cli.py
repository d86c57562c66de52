"""The ``hbcore`` command line (small scenes via --set; the full paper run is not a default test)."""

import csv
import os

import pytest

from hbcore import cli, plugins, scenes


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
    (["run", "frf", "--set", "alpha=1.5"], "`alpha` must be <= 1.0"),
    (["run", "frf", "--set", "load=-1"], "`load` must be >= 0.0"),
    (["run", "frf", "--set", "n_harmonics=0"], "`n_harmonics` must be >= 1"),
    (["run", "frf", "--set", "friction=magic"], "one of ['exact', 'regularized']"),
    (["run", "frf", "--set", "alpha"], "name=value"),
    (["run", "frf", "--set", "tau_g=100"], "`tau_g` must be in [0, P)"),
])
def test_bad_input_is_refused(tmp_path, capsys, argv, message):
    code, out, err = run(argv + ["--out", str(tmp_path)], capsys)
    assert code == 2 and message in err
    assert not os.listdir(tmp_path)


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
