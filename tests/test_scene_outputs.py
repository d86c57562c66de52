"""Scene outputs of issue 12: the duffing scene, the failed-points exit status, CSV column metadata."""

import csv
import json
import os

import numpy as np

import hbcore
from hbcore import cli


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_duffing_scene_converges_at_its_defaults_and_marks_stability(tmp_path, capsys):
    code = cli.main(["run", "duffing", "--out", str(tmp_path), "--no-progress"])
    assert code == 0
    rows = _rows(tmp_path / "duffing.csv")
    assert len(rows) == 82 and all(r["converged"] == "True" for r in rows)
    states = _rows(tmp_path / "duffing_states.csv")
    assert {r["stable"] for r in states} == {"True", "False"}  # the unstable branch is there
    # every unstable state has exactly one multiplier outside the unit circle (a saddle-node branch)
    assert all(r["n_unstable"] == "1" for r in states if r["stable"] == "False")
    meta = json.loads((tmp_path / "duffing.json").read_text())
    assert len(meta["folds"]) == 2 and meta["unconverged_points"] == {"failed": 0, "total": 82}
    for table in ("duffing", "duffing_states"):  # every column explained, with a unit
        cols = meta["columns"][table]
        assert set(cols) == set(_rows(tmp_path / f"{table}.csv")[0])
        assert all(c["meaning"] != "undocumented" and c["unit"] for c in cols.values())
    png = tmp_path / "duffing.png"
    assert png.is_file() and os.path.getsize(png) > 10_000
    import matplotlib.image

    assert matplotlib.image.imread(png).shape[0] > 200


class _Failing(hbcore.Scene):
    name = "failing"
    title = "a scene whose points fail"
    parameters = {}

    def compute(self, params, *, progress=None):
        fr = hbcore.frequency_response(
            hbcore.System(mass=1.0, damping=0.02, stiffness=1.0, forcing={"cos": {1: 0.2}},
                          nonlinearities=[hbcore.Nonlinearity("0.1*x**3")]),
            np.linspace(0.5, 2.5, 41), hbcore.FourierBasis(5), folds="ignore")
        rows = [dict(omega=float(o), x_rms=float(r), converged=bool(c))
                for o, r, c in zip(fr.omega, fr.rms, fr.converged)]
        return hbcore.SceneOutput(tables={"failing": rows}, columns={"failing": {"omega": ("Ω", "rad/s")}})


def test_a_scene_with_failed_points_says_so_and_exits_3(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "_scenes", lambda: {"failing": _Failing})
    code = cli.main(["run", "failing", "--out", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    rows = _rows(tmp_path / "failing.csv")
    n_bad = sum(r["converged"] == "False" for r in rows)
    assert code == 3 and n_bad > 5
    assert err.strip().splitlines()[-1].startswith(f"hbcore: failing: {n_bad} of 41 points did not converge")
    assert all(r["x_rms"] == "nan" for r in rows if r["converged"] == "False")  # NaN, not an iterate
    meta = json.loads((tmp_path / "failing.json").read_text())
    assert meta["columns"]["failing"]["omega"] == {"meaning": "Ω", "unit": "rad/s"}
    assert meta["columns"]["failing"]["x_rms"]["meaning"] == "undocumented"
