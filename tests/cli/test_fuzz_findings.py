"""One test per defect the fuzz test (tests/cli/test_fuzz_inputs.py) found: each input is a named error, exit 2.

Each was a traceback, an error that named neither the file nor the field, or a log read with its
columns shifted, before the fix.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from sma_opt.cli import main
from sma_opt.parameters import load_parameters

ROWS = [f"{t},{300 + t},{0.04 - 4e-4 * t}" for t in range(0, 101, 5)]
PREDICT = ["--system", "constant_stress", "--params", "furst2012_tensile_100um"]


def run(*args) -> object:
    return CliRunner().invoke(main, [str(a) for a in args])


def assert_named_error(result, *fragments: str) -> None:
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    for fragment in fragments:
        assert fragment in result.output, result.output


@pytest.fixture
def log(tmp_path) -> Path:
    (tmp_path / "cs.json").write_text(json.dumps({"system": "constant_stress", "stress_Pa": 150e6}))
    return tmp_path / "cs.csv"


def write_log(path: Path, header: str, rows: list[str]) -> Path:
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def test_a_first_row_with_an_extra_field_is_named_not_read_as_an_index_column(log):
    # pandas took the first column as the index and shifted every value one column left
    write_log(log, "time_s,temperature_K,strain", [ROWS[0] + ",1.0", *ROWS[1:]])
    assert_named_error(run("predict", log, *PREDICT), "cs.csv: line 2: 4 fields, but the header has 3 columns")
    write_log(log, "time_s,temperature_K,strain", [*ROWS[:5], ROWS[5].rsplit(",", 1)[0], *ROWS[6:]])
    assert_named_error(run("predict", log, *PREDICT), "cs.csv: line 7: 2 fields")


def test_a_repeated_or_unnamed_column_and_another_separator_are_named(log):
    write_log(log, "time_s,temperature_K,time_s", ROWS)  # pandas: "unknown column 'time_s.1'"
    assert_named_error(run("predict", log, *PREDICT), "cs.csv: line 1: column 'time_s' appears 2 times")
    write_log(log, "time_s,,strain", ROWS)
    assert_named_error(run("predict", log, *PREDICT), "cs.csv: line 1: column 2 has no name")
    write_log(log, "time_s;temperature_K;strain", [r.replace(",", ";") for r in ROWS])
    assert_named_error(run("predict", log, *PREDICT), "cs.csv: line 1: the columns are separated by semicolons")


def test_a_sidecar_without_the_stress_names_the_sidecar_or_the_missing_one(log):
    write_log(log, "time_s,temperature_K,strain", ROWS)
    sidecar = log.with_suffix(".json")
    sidecar.write_text("{}")
    assert_named_error(run("predict", log, *PREDICT), "cs.json: the constant_stress model needs 'stress_Pa'")
    sidecar.unlink()
    assert_named_error(run("predict", log, *PREDICT), "cs.csv (no sidecar cs.json): the constant_stress model needs")
    sidecar.write_text(json.dumps({"stress_Pa": 1e8}))
    result = run("predict", log, "--system", "single_spring", "--params", "furst2012_single_spring")
    assert_named_error(result, "cs.json: the single_spring model needs the lock", "initial_state")


def test_protocol_files_with_no_steps_or_power_rows_that_are_not_lists_name_file_and_field(tmp_path):
    path = tmp_path / "p.json"
    args = ["simulate", "opposing", "--params", "furst2012_opposing", "--protocol", path, "--out", tmp_path / "o.csv"]
    path.write_text(json.dumps({"name": "p", "steps": []}))
    assert_named_error(run(*args), "p.json: 'steps' must be a non-empty list")
    path.write_text(json.dumps({"steps": [{"step": "PowerSeries", "times_s": [0, 1], "powers_W": 5}]}))
    assert_named_error(run(*args), "p.json: step 1 (PowerSeries)", "PowerSeries.powers_W must be a list of power rows")
    path.write_text(json.dumps({"steps": [{"step": "PowerSeries", "times_s": [0, 1], "powers_W": [0.1, 0.2]}]}))
    assert_named_error(run(*args), "PowerSeries.powers_W[0] must be a list of numbers, got 0.1")
    path.write_text(json.dumps({"steps": [{"step": "DisplacementSeries", "times_s": "0,1", "strains": [0, 0]}]}))
    assert_named_error(run(*args), "DisplacementSeries.times_s must be a list of numbers")
    assert not (tmp_path / "o.csv").exists()


def test_empty_names_nan_rates_and_names_the_system_refuses_are_named(tmp_path):
    simulate = ["simulate", "single_spring", "--params", "furst2012_single_spring", "--protocol",
                "single_spring_triangle"]
    assert_named_error(run(*simulate, "--out", ""), "--out", "empty name")  # was a traceback (Path('').with_suffix)
    assert_named_error(run(*simulate, "--out", tmp_path / "o.csv", "--rate", "nan"), "--rate", "nan is not a number")
    long_name = tmp_path / ("x" * 300 + ".csv")
    assert_named_error(run(*simulate, "--out", long_name), "--out", "File name too long")
    assert_named_error(run("params", "show", ""), "the parameter set name is empty")  # was "file '.' does not exist"
    assert_named_error(run("design", "bat", "--report-dir", "x" * 300), "--report-dir", "File name too long")
    assert list(tmp_path.iterdir()) == []


def test_a_figure_in_a_format_matplotlib_does_not_write_is_refused_before_the_run(tmp_path):
    out = tmp_path / "o.csv"
    result = run("simulate", "single_spring", "--params", "furst2012_single_spring", "--protocol",
                 "single_spring_triangle", "--out", out, "--plot", tmp_path / "figure.json", "--rate", "1")
    assert_named_error(result, "--plot", "figure.json", "got .json")  # was matplotlib's error after the CSV was written
    assert not out.exists()


def test_a_parameter_file_missing_a_key_or_with_no_parameters_names_the_file(tmp_path):
    data = load_parameters("furst2012_single_spring").to_dict()
    del data["parameters"]["modulus_austenite"]
    path = tmp_path / "set.json"
    path.write_text(json.dumps(data))
    result = run("simulate", "single_spring", "--params", path, "--protocol", "single_spring_triangle", "--out",
                 tmp_path / "o.csv")
    assert_named_error(result, f"parameter set 'furst2012_single_spring' ({path}) lacks 1 key(s)", "'modulus_austenite'")
    path.write_text(json.dumps(dict(data, parameters={})))
    assert_named_error(run("params", "show", path), "set.json: 'parameters' must be a non-empty object")  # was a traceback
