"""The benchmark machinery (not its speed: speed targets live in the benchmarks themselves)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sma_opt.bench import run_benchmark
from sma_opt.bench.model_bench import random_batch
from sma_opt.bench.numpy_reference import rhs_numpy
from sma_opt.model.wire import WireModel


def test_model_benchmark_writes_required_fields(tmp_path):
    path = tmp_path / "model.json"
    result = run_benchmark("model", repeats=1, json_path=path, batch=500, single=50)
    data = json.loads(path.read_text())
    for key in ("name", "ours_s", "baseline", "baseline_s", "speedup", "agreement"):
        assert key in data
    assert data["name"] == "model"
    assert data["speedup"] == data["baseline_s"] / data["ours_s"]
    assert data["agreement"]["rhs_max_rel_diff_compiled_vs_numpy"] < 1e-9
    assert data["agreement"]["jacobian_max_rel_diff_vs_central_differences"] < 1e-2
    assert "speedup" in result.table()


def test_numpy_baseline_agrees_with_casadi_model(shipped_params):
    """The baseline shares no rate code with the model: agreement cross-checks both."""
    states, inputs = random_batch(2000, seed=7)
    ours = np.array(WireModel(shipped_params).rhs_stress_function.map(2000)(states, inputs))
    base = rhs_numpy(states, inputs, shipped_params)
    np.testing.assert_allclose(ours, base, rtol=1e-9, atol=1e-12)


def test_simulate_benchmark_short_run_agrees_with_scipy(tmp_path):
    path = tmp_path / "simulate.json"
    run_benchmark("simulate", repeats=1, json_path=path, baseline_repeats=1, duration_s=4.0)
    data = json.loads(path.read_text())
    assert data["name"] == "simulate" and data["details"]["duration_s"] == 4.0
    assert data["agreement"]["max_strain_diff"] < 1e-4
    assert data["details"]["samples"] == 4001
    work, floor = data["details"]["cvodes"], data["details"]["evaluation_floor"]
    assert work["rhs_evaluations"] >= work["steps"] > 0
    # the rhs and Jacobian calls alone cost something, and less than the whole run that made them
    assert 0 < floor["evaluations_s"] < data["ours_s"]


def test_design_benchmark_same_optimum(tmp_path):
    path = tmp_path / "design.json"
    run_benchmark("design", repeats=2, json_path=path)
    data = json.loads(path.read_text())
    assert data["agreement"]["best_theta_diff_deg"] < 1e-3
    assert data["details"]["slsqp_feasible_starts"] >= 1


def test_fit_benchmark_reaches_the_baseline_optimum(tmp_path):
    path = tmp_path / "fit.json"
    # the polycrystal case at its tiny size: tests/bench/test_fit_polycrystal_bench.py
    run_benchmark("fit", repeats=1, json_path=path, baseline_repeats=1, collocation=False, polycrystal=False)
    data = json.loads(path.read_text())
    for key in ("name", "ours_s", "baseline", "baseline_s", "speedup"):
        assert key in data
    assert data["agreement"]["max_diff_in_stderr"] < 0.5  # the two discretisations, well inside the noise
    assert data["agreement"]["cost_ours"] == pytest.approx(data["agreement"]["cost_baseline"], rel=1e-2)
    assert data["details"]["truth_within_3_stderr"]


def test_thermal_benchmark_adiabatic_limit_agrees(tmp_path):
    path = tmp_path / "thermal.json"
    run_benchmark("thermal", repeats=1, json_path=path, baseline_repeats=1, chart=False)
    data = json.loads(path.read_text())
    assert data["name"] == "thermal" and data["ours_s"] > 0 and data["baseline_s"] > 0
    assert data["agreement"]["adiabatic_vs_lumped_max_stress_diff_Pa"] < 1e5  # of a ~600 MPa peak
    assert data["agreement"]["isothermal_peak_stress_shift_MPa"] != 0.0


def test_closed_loop_benchmark_single_spring(tmp_path):
    path = tmp_path / "closed-loop.json"
    run_benchmark("closed-loop", repeats=1, json_path=path, scenario="single_spring", duration_s=3.0,
                  report_dir=tmp_path / "reports")
    data = json.loads(path.read_text())
    for key in ("name", "ours_s", "baseline", "baseline_s", "speedup"):
        assert key in data
    assert data["agreement"]["max_measurement_error_ratio_observer_over_mapping"] < 0.5
    assert data["agreement"]["max_time_beyond_power_limit_s"] == 0.0
    assert (tmp_path / "reports" / "single_spring.md").exists()
    assert len(data["rows"]) == 4


def test_closed_loop_benchmark_rejects_an_unknown_scenario():
    with pytest.raises(ValueError, match="unknown closed-loop scenario 'bat'; available: single_spring, opposing, "
                                         "nozzle, sensor"):
        run_benchmark("closed-loop", repeats=1, scenario="bat")


def test_machine_info_names_the_processor(tmp_path, monkeypatch):
    """Timings compare only on the same processor: machine_info records its model (from /proc/cpuinfo on Linux),
    and says "unknown" rather than failing where nothing names it."""
    import builtins

    from sma_opt import bench

    info = bench.machine_info()
    assert set(info) >= {"python", "machine", "cpu", "cpus", "date"}
    assert isinstance(info["cpu"], str) and info["cpu"]
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nvendor_id\t: Acme\nmodel name\t: Acme Sprinter 9000 @ 3.0GHz\n")
    real_open = builtins.open
    monkeypatch.setattr(builtins, "open", lambda path, *a, **k: real_open(cpuinfo if path == "/proc/cpuinfo" else path,
                                                                         *a, **k))
    assert bench.cpu_model() == "Acme Sprinter 9000 @ 3.0GHz"

    def missing(path, *a, **k):
        raise FileNotFoundError(path)

    monkeypatch.setattr(builtins, "open", missing)
    monkeypatch.setattr(bench.platform, "processor", lambda: "")
    assert bench.cpu_model() == "unknown"
