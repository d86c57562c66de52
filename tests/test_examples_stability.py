"""The stability/continuation examples run (fast mode, into tmp_path); their numbers are checked.

Bounds come from what is being checked: closed forms and round-off for exact agreements
(Liouville, fold multipliers, Mathieu characteristic values, Meissner's exact monodromy),
first-order theory for the parametric Duffing tongue, and for the friction oscillator the
time-domain monodromy of the true orbit and the truncation errors measured in docs/stability.md.
"""

import importlib.util
import os
import pathlib

import numpy as np
import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def _run(name, tmp_path):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.main(out_dir=str(tmp_path), fast=True)
    png = pathlib.Path(out["png"])
    assert png.parent == tmp_path and png.is_file() and os.path.getsize(png) > 1000
    return out


def test_duffing_continuation(tmp_path):
    out = _run("duffing_continuation", tmp_path)
    folds = out["folds"]
    # docs/continuation.md prints 1.26960 and 1.11570 (Nh = 5; Nh = 20 moves them by < 2e-9)
    assert len(folds) == 2 and abs(folds[0] - 1.26960) < 5e-6 and abs(folds[1] - 1.11570) < 5e-6
    # measured (fast=True): |μ − 1| ≤ 3.8e-14 at the folds, Liouville 3.9e-15, Hill vs monodromy 2.4e-6
    assert all(abs(m - 1.0) < 5e-13 for m in out["fold_multipliers"])  # a multiplier at +1 at a fold
    assert out["liouville_error"] < 2e-14  # Π μ = exp(−cT)
    assert out["hill_vs_monodromy"] < 5e-6  # Nh = 5 at the peak


def test_mathieu_stability(tmp_path):
    out = _run("mathieu_stability", tmp_path)
    # measured (fast=True): 3.2e-9 vs scipy, 5.4e-12 between Hill and monodromy
    assert out["max_error_vs_scipy"] < 1e-8  # transition curves vs scipy.special.mathieu_a/b
    assert out["hill_vs_monodromy"] < 3e-11


def test_meissner(tmp_path):
    out = _run("meissner", tmp_path)
    err = out["hill_errors"]
    assert list(err) == [8, 16, 32] and err[8] > err[16] > err[32]
    assert 1.5 < out["order"] < 3.0  # algebraic convergence for a jump coefficient (~2 expected)
    assert out["monodromy_error"] < 3e-13  # Magnus is exact on a piecewise-constant coefficient


def test_parametric_duffing(tmp_path):
    out = _run("parametric_duffing", tmp_path)
    lo, hi = sorted(out["pd_points"])
    e_lo, e_hi = out["first_order_edges"]
    # First-order tongue edges 2 ∓ ε/2; the O(ε²) correction for ε = 0.2 is a few 1e-3.
    assert abs(lo - e_lo) < 1e-2 and abs(hi - e_hi) < 1e-2
    assert out["max_rel_dev_backbone"] < 3e-2  # Nh = 3 vs the first-order backbone
    assert out["doubled_stable"]


def test_friction_stability(tmp_path):
    out = _run("friction_stability", tmp_path)
    assert set(out["curves"]) == {0.4, 0.8, 1.0}
    for alpha, c in out["curves"].items():
        assert c["all_stable"] and c["max_modulus"] < 1.0, alpha
        assert 0.9 < c["peak_omega"] < 1.05  # friction shifts the resonance slightly below Ω = 1
        assert not c["special_points"]  # no bifurcation on these curves
        assert c["hill_vs_monodromy"] < 0.1  # Nh = 10: stick-slip truncation errors (docs/stability.md)
    # Lighter average load, larger peak: the α ordering of Fig. 4.
    peaks = [out["curves"][a]["peak_rms_ac"] for a in (0.4, 0.8, 1.0)]
    assert peaks[0] > peaks[1] > peaks[2]
    td = out["peak_time_domain"]
    assert td["periodic"] and 0.0 < td["true_max_modulus"] < 1.0
    # At the α = 1 peak both agree with the true orbit's monodromy within the Nh = 10 truncation.
    assert td["hill_error"] < 2e-3 and td["monodromy_error"] < 2e-3
