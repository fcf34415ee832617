"""Inputs that cannot hurt (issue 19): outputs never overwrite inputs, bad input is a named error, exit 2.

Every test that refuses an output also checks that the input files are byte-for-byte untouched
and that nothing was written.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sma_opt.cli import main
from sma_opt.parameters import load_parameters

REST = {"name": "rest", "steps": [{"step": "Rest", "duration_s": 1.0}]}


def run(*args: str):
    return CliRunner().invoke(main, [str(a) for a in args])


def snapshot(*paths: Path) -> dict[Path, bytes]:
    return {path: path.read_bytes() for path in paths}


def assert_untouched(before: dict[Path, bytes]) -> None:
    for path, data in before.items():
        assert path.read_bytes() == data, f"{path} was modified"


def assert_named_error(result, *fragments: str) -> None:
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    assert "Traceback" not in result.output
    for fragment in fragments:
        assert fragment in result.output, result.output


@pytest.fixture
def protocol_file(tmp_path) -> Path:
    path = tmp_path / "my_protocol.json"
    path.write_text(json.dumps(REST))
    return path


@pytest.fixture
def params_file(tmp_path) -> Path:
    return load_parameters("furst2012_single_spring").save(tmp_path / "params.json")


def simulate_args(protocol: Path | str, params: Path | str = "furst2012_single_spring", *extra):
    return ["simulate", "single_spring", "--params", params, "--protocol", protocol, *extra]


# Outputs equal to inputs ------------------------------------------------------------------------


def test_simulate_out_equal_to_the_protocol_file_is_refused(protocol_file):
    before = snapshot(protocol_file)
    result = run(*simulate_args(protocol_file, "furst2012_single_spring", "--out", protocol_file))
    assert_named_error(result, "--out", "is the input file", "my_protocol.json")
    assert_untouched(before)


def test_simulate_out_equal_to_the_parameter_file_is_refused(protocol_file, params_file):
    before = snapshot(protocol_file, params_file)
    result = run(*simulate_args(protocol_file, params_file, "--out", params_file))
    assert_named_error(result, "--out", "is the input file", "params.json")
    assert_untouched(before)


def test_an_output_reached_through_a_symlink_or_a_relative_path_is_refused(protocol_file, tmp_path, monkeypatch):
    link = tmp_path / "link.json"
    link.symlink_to(protocol_file)
    before = snapshot(protocol_file)
    monkeypatch.chdir(tmp_path)
    result = run(*simulate_args(link, "furst2012_single_spring", "--out", "sub/../my_protocol.json"))
    assert_named_error(result, "--out", "is the input file")
    result = run(*simulate_args("my_protocol.json", "furst2012_single_spring", "--out", "x.csv", "--plot", "link.json"))
    assert_named_error(result, "--plot", "is the input file")
    assert_untouched(before)
    assert not (tmp_path / "x.csv").exists()


def test_plot_path_equal_to_the_csv_is_refused_before_the_csv_is_written(protocol_file, tmp_path):
    out = tmp_path / "out.csv"
    result = run(*simulate_args(protocol_file, "furst2012_single_spring", "--out", out, "--plot", out))
    assert_named_error(result, "--plot", "same file as --out")
    assert not out.exists()


def test_output_under_a_file_or_in_an_unwritable_folder_is_a_named_error(protocol_file, tmp_path, monkeypatch):
    result = run(*simulate_args(protocol_file, "furst2012_single_spring", "--out", protocol_file / "run.csv"))
    assert_named_error(result, "--out", "is a file, not a folder")
    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda path, mode: False if Path(path) == locked else real_access(path, mode))
    result = run(*simulate_args(protocol_file, "furst2012_single_spring", "--out", locked / "run.csv"))
    assert_named_error(result, "--out", "is not writable")
    result = run(*simulate_args(protocol_file, "furst2012_single_spring", "--out", tmp_path))
    assert_named_error(result, "--out", "is a directory")  # click's own check
    assert list(locked.iterdir()) == []


def test_simulate_still_writes_csv_and_plot_beside_its_inputs(protocol_file, tmp_path):
    out = tmp_path / "run.csv"
    result = run(*simulate_args(protocol_file, "furst2012_single_spring", "--out", out, "--rate", "10", "--plot"))
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 0 and (tmp_path / "run.png").stat().st_size > 0
    assert f"wrote {tmp_path / 'run.png'}" in result.output


@pytest.fixture
def constant_stress_log(tmp_path) -> tuple[Path, Path]:
    t = np.linspace(0.0, 100.0, 21)
    log = tmp_path / "cs.csv"
    log.write_text("time_s,temperature_K,strain\n" + "".join(f"{a},{300 + a},{0.04 - 4e-4 * a}\n" for a in t))
    sidecar = tmp_path / "cs.json"
    sidecar.write_text(json.dumps({"system": "constant_stress", "stress_Pa": 150e6}))
    return log, sidecar


FIT = ["--system", "constant_stress", "--params", "furst2012_tensile_100um"]


def test_fit_out_equal_to_the_log_or_json_equal_to_its_sidecar_is_refused(constant_stress_log, tmp_path):
    log, sidecar = constant_stress_log
    before = snapshot(log, sidecar)
    result = run("fit", log, *FIT, "--fit", "hysteresis_width", "--out", log)
    assert_named_error(result, "--out", "is the input file", "cs.csv")
    result = run("fit", log, *FIT, "--fit", "hysteresis_width", "--out", tmp_path / "f.json", "--json", sidecar)
    assert_named_error(result, "--json", "is the input file", "cs.json")
    assert_untouched(before)
    assert not (tmp_path / "f.json").exists()


def test_a_missing_sidecar_is_protected_but_a_built_in_set_name_is_no_file(constant_stress_log, tmp_path, monkeypatch):
    log, sidecar = constant_stress_log
    sidecar.unlink()
    result = run("fit", log, *FIT, "--fit", "hysteresis_width", "--out", sidecar)
    assert_named_error(result, "--out", "is the input file", "cs.json")
    assert not sidecar.exists()  # the log would have been given the fitted set as its metadata
    monkeypatch.chdir(tmp_path)
    result = run("simulate", "single_spring", "--params", "furst2012_single_spring", "--protocol", "single_spring_triangle",
                 "--out", "furst2012_single_spring", "--rate", "1")
    assert result.exit_code == 0, result.output


def test_predict_outputs_equal_to_the_log_or_sidecar_are_refused(constant_stress_log):
    log, sidecar = constant_stress_log
    before = snapshot(log, sidecar)
    assert_named_error(run("predict", log, *FIT, "--json", sidecar), "--json", "is the input file")
    assert_named_error(run("predict", log, *FIT, "--plot", log), "--plot", "is the input file")
    assert_untouched(before)


def test_predict_names_what_it_wrote(constant_stress_log, tmp_path):
    log, _ = constant_stress_log
    result = run("predict", log, *FIT, "--json", tmp_path / "p.json")
    assert result.exit_code == 0, result.output
    assert f"wrote {tmp_path / 'p.json'}" in result.output


def test_design_and_bench_json_under_a_file_are_named_errors(protocol_file):
    result = run("design", "bat", "--json", protocol_file / "bat.json")
    assert_named_error(result, "--json", "is a file, not a folder")
    result = run("design", "bat", "--report-dir", protocol_file / "reports")
    assert_named_error(result, "--report-dir", "is a file, not a folder")
    result = run("bench", "thermal", "--json", protocol_file / "b.json")
    assert_named_error(result, "--json", "is a file, not a folder")


# Bad values, named ----------------------------------------------------------------------------------


def test_a_string_in_a_protocol_file_is_a_named_error_before_printing(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"name": "p", "steps": [{"step": "Rest", "duration_s": "5"}]}))
    result = run(*simulate_args(path, "furst2012_single_spring", "--out", tmp_path / "o.csv"))
    assert_named_error(result, "p.json", "Rest.duration_s", "must be a number")


def test_huge_cycle_counts_and_durations_are_refused_before_running(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"name": "p", "steps": [{"step": "ConstantOpposingPower", "opposing_W": 0.1,
                                                        "cycles": 1000000}]}))
    result = run("simulate", "opposing", "--params", "furst2012_opposing", "--protocol", path, "--out", tmp_path / "o.csv")
    assert_named_error(result, "ConstantOpposingPower.cycles", "[1, 100000]")
    path.write_text(json.dumps({"name": "p", "steps": [{"step": "Rest", "duration_s": 2e6}] * 2}))
    result = run("simulate", "opposing", "--params", "furst2012_opposing", "--protocol", path, "--out", tmp_path / "o.csv")
    assert_named_error(result, "lasts 4e+06 s", "at most 2.592e+06 s")
    assert not (tmp_path / "o.csv").exists()


def test_a_preset_for_another_system_is_a_named_error(tmp_path):
    result = run(*simulate_args("opposing_alternating", "furst2012_single_spring", "--out", tmp_path / "o.csv"))
    assert_named_error(result, "opposing_alternating", "made for opposing", "single_spring_triangle")


@pytest.mark.parametrize("value", ["25um", "2.5e-5", True])
def test_a_string_value_in_a_parameter_file_names_file_and_key(tmp_path, protocol_file, value):
    data = load_parameters("furst2012_single_spring").to_dict()
    data["parameters"]["wire_radius"]["value"] = value
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    before = snapshot(path)
    result = run(*simulate_args(protocol_file, path, "--out", tmp_path / "o.csv"))
    assert_named_error(result, "bad.json", "wire_radius", "must be a number in m", "allowed range")
    assert_untouched(before)


def test_a_missing_key_is_reported_before_any_segment_runs(tmp_path):
    data = load_parameters("furst2012_single_spring").to_dict()
    del data["parameters"]["spring_stiffness"]  # read only once the spring is locked (the last step)
    path = tmp_path / "nokey.json"
    path.write_text(json.dumps(data))
    result = run(*simulate_args("single_spring_triangle", path, "--out", tmp_path / "o.csv"))
    assert_named_error(result, "lacks 1 key(s) the single_spring system needs: 'spring_stiffness'")
    assert "pre-treatment" not in result.output  # refused before the protocol was printed or run
    assert not (tmp_path / "o.csv").exists()


def test_fit_names_a_constant_twice_or_bounds_one_not_fitted(constant_stress_log, tmp_path):
    log, _ = constant_stress_log
    result = run("fit", log, *FIT, "--fit", "hysteresis_width,hysteresis_width", "--out", tmp_path / "f.json")
    assert result.exit_code == 2 and "--fit" in result.output and "more than once" in result.output
    result = run("fit", log, *FIT, "--fit", "hysteresis_width", "--bounds", "transformation_strain=0.01:0.1",
                 "--out", tmp_path / "f.json")
    assert result.exit_code == 2 and "--bounds" in result.output and "'transformation_strain' is not fitted" in result.output
    assert not (tmp_path / "f.json").exists()


@pytest.mark.parametrize("metadata, fragments", [
    ({"system": "single_spring", "stress_Pa": 150e6}, ("cs.json", "'system' is 'single_spring'", "constant_stress")),
    ({"stress_Pa": True}, ("cs.json", "'stress_Pa' must be a number", "True")),
    ({"stress_Pa": "150e6"}, ("cs.json", "'stress_Pa' must be a number")),
    ({"stress_Pa": 1e30}, ("cs.json", "'stress_Pa'", "outside the allowed range", "1.5e+09")),
    ({"stress_Pa": 150e6, "initial_state": [float("nan"), 0.0]}, ("cs.json", "'initial_state'[0]", "finite")),
    ({"stress_Pa": 150e6, "initial_state": [1, 0, 0, 0, 0]}, ("cs.json", "'initial_state' has 5 values", "takes 2")),
])
def test_bad_sidecars_are_named_errors(constant_stress_log, metadata, fragments):
    log, sidecar = constant_stress_log
    sidecar.write_text(json.dumps(metadata))
    before = snapshot(log, sidecar)
    assert_named_error(run("predict", log, *FIT), *fragments)
    assert_untouched(before)


@pytest.mark.parametrize("column, value, fragment", [
    ("temperature_K", -370.0, "(0, 1583]"),
    ("temperature_K", 0.0, "(0, 1583]"),
    ("temperature_K", 5000.0, "melting point"),
    ("strain", 4.0, "not %"),
])
def test_physically_impossible_logs_are_named_errors(constant_stress_log, column, value, fragment):
    log, sidecar = constant_stress_log
    lines = log.read_text().splitlines()
    index = lines[0].split(",").index(column)
    row = lines[3].split(",")
    row[index] = repr(value)
    lines[3] = ",".join(row)
    log.write_text("\n".join(lines) + "\n")
    before = snapshot(log, sidecar)
    assert_named_error(run("predict", log, *FIT), "cs.csv", f"column '{column}', line 4", fragment)
    assert_untouched(before)


# Which exceptions the command line turns into named errors -----------------------------------------


def test_os_and_type_errors_of_input_reading_are_named_errors(monkeypatch, tmp_path):
    import sma_opt.parameters

    def unreadable(name):
        raise PermissionError(13, "Permission denied", str(name))

    monkeypatch.setattr(sma_opt.parameters, "load_parameters", unreadable)
    result = run(*simulate_args("single_spring_triangle", "p.json", "--out", tmp_path / "o.csv"))
    assert_named_error(result, "p.json", "Permission denied")


def test_a_genuine_bug_inside_a_run_still_shows_its_traceback(monkeypatch, tmp_path, protocol_file):
    import sma_opt.simulate

    def broken(*args, **kwargs):
        raise TypeError("internal bug")

    monkeypatch.setattr(sma_opt.simulate, "simulate", broken)
    result = run(*simulate_args(protocol_file, "furst2012_single_spring", "--out", tmp_path / "o.csv"))
    assert isinstance(result.exception, TypeError) and str(result.exception) == "internal bug"


def test_simulate_warns_by_name_about_a_power_above_773_K_and_refuses_one_that_melts(tmp_path):
    path = tmp_path / "warm.json"
    path.write_text(json.dumps({"name": "warm", "steps": [{"step": "Rest", "duration_s": 2, "power_W": 1.0}]}))
    result = run("simulate", "opposing", "--params", "furst2012_opposing", "--protocol", path, "--out",
                 tmp_path / "w.csv", "--rate", "2")
    assert result.exit_code == 0, result.output
    assert "warning: segment 1 ('rest'): 1 W per wire" in result.output and "above 773 K" in result.output
    path.write_text(json.dumps({"name": "hot", "steps": [{"step": "Rest", "duration_s": 100, "power_W": 5.0}]}))
    result = run("simulate", "opposing", "--params", "furst2012_opposing", "--protocol", path, "--out", tmp_path / "h.csv")
    assert_named_error(result, "5 W per wire", "melting point (1583 K)")
    assert not (tmp_path / "h.csv").exists()


def test_help_lists_every_preset_system_and_benchmark():
    from sma_opt.bench import BENCHMARKS
    from sma_opt.protocols.presets import PRESET_SYSTEMS, PRESETS
    from sma_opt.systems import system_names

    simulate_help = " ".join(run("simulate", "--help").output.split())
    assert set(PRESET_SYSTEMS) == set(PRESETS)
    for name, systems in PRESET_SYSTEMS.items():
        assert name in simulate_help
        assert all(system in simulate_help for system in systems)
    assert all(name in simulate_help for name in system_names())
    bench_help = " ".join(run("bench", "--help").output.split())
    assert all(f"{name} (" in bench_help for name in BENCHMARKS)
