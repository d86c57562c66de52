"""examples/contact_friction.py runs (fast mode) and its numbers hold."""

import importlib.util
import pathlib

import numpy as np
import pytest

EXAMPLE = pathlib.Path(__file__).resolve().parents[3] / "examples" / "contact_friction.py"


def test_contact_friction_example(tmp_path):
    spec = importlib.util.spec_from_file_location("example_contact_friction", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.main(out_dir=tmp_path, fast=True)
    assert (tmp_path / "contact_friction.png").stat().st_size > 10_000
    assert res["energy_vs_closed_form"] < 1e-14  # measured 8.9e-16
    assert res["all_converged"] and res["newton_steps_max"] <= 15
    e7, e31 = res["reference_errors"][24.5]
    assert e7 < 1e-2 and e31 < e7 / 20          # measured 4.5e-3 and 1.1e-5
    assert res["refine_errors"][24.5] < 8e-10      # the exact orbit: measured 7.6e-11
    assert res["refine_largest_multiplier"][24.5] < 1                # stable (0.769)


def test_contact_elements_example(tmp_path):
    path = EXAMPLE.parent / "contact_elements.py"
    spec = importlib.util.spec_from_file_location("example_contact_elements", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.main(out_dir=tmp_path, fast=True)
    assert (tmp_path / "contact_elements.png").stat().st_size > 10_000
    assert abs(res["iwan_slope"] - 3.0) < 0.02
    # the smooth fold and the grazing (amplitude = gap: (50 − Ω²)² + 0.25Ω² = 36), a corner that
    # turns at Nh = 9 (a fold at Nh = 15), located at 7.397573 (HB truncation 1.4e-5 off)
    assert len(res["gap_turns"]) == 2 and len(res["gap_folds"]) >= 1
    assert res["gap_turns"][0] == pytest.approx(np.sqrt((99.75 + np.sqrt(99.75**2 - 4 * 2464)) / 2), abs=1e-4)
    assert res["contact_vs_prescribed_load"] < 2e-14  # measured 1.6e-15
    assert res["rub_vs_time_domain"] < 3e-5  # measured 3.1e-6
    assert res["maxwell_amplitude_vs_closed_form"] < 1e-14
    assert res["maxwell_hill_vs_augmented_monodromy"] < 3e-14  # measured 3e-15
