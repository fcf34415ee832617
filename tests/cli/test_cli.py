"""The sma-opt command line, run through click's test runner and as a real subprocess."""

from __future__ import annotations

import json
import subprocess
import sys

from click.testing import CliRunner

from sma_opt.cli import main
from sma_opt.parameters import available_sets, load_parameters


def test_params_list_names_every_set():
    result = CliRunner().invoke(main, ["params", "list"])
    assert result.exit_code == 0
    for name in available_sets():
        assert name in result.output


def test_params_show_json_has_name_source_and_parameters():
    result = CliRunner().invoke(main, ["params", "show", "furst2012_opposing", "--json"])
    assert result.exit_code == 0
    data = json.loads(result.output)
    assert data["name"] == "furst2012_opposing"
    assert "Tables 8 and 9" in data["source"]
    entry = data["parameters"]["modulus_austenite"]
    assert entry == {"value": 71.1e9, "unit": "Pa", "source": "Table 8, row E_A (71.1e9 Pa)"}
    assert set(data["parameters"]) == set(load_parameters("furst2012_opposing"))


def test_params_show_table_uses_field_units():
    result = CliRunner().invoke(main, ["params", "show", "furst2012_single_spring"])
    assert result.exit_code == 0
    assert "75 GPa" in result.output and "0.34 N/mm" in result.output and "[corrected]" in result.output


def test_unknown_set_is_a_clear_error():
    result = CliRunner().invoke(main, ["params", "show", "furst2012_oposing"])
    assert result.exit_code == 2
    assert "did you mean 'furst2012_opposing'" in result.output


def test_unknown_benchmark_is_a_clear_error():
    result = CliRunner().invoke(main, ["bench", "nope"])
    assert result.exit_code == 2
    assert "available: campaign, closed-loop, design, fit, model, mpc, observer, simulate, thermal" in result.output


def test_import_does_not_pull_in_matplotlib_or_casadi():
    code = "import sys, sma_opt, sma_opt.parameters, sma_opt.cli; print('matplotlib' in sys.modules, 'casadi' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_model_import_does_not_pull_in_matplotlib():
    code = "import sys, sma_opt.model.wire; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"


def test_simulate_writes_csv_and_plot(tmp_path):
    out = tmp_path / "run.csv"
    result = CliRunner().invoke(main, ["simulate", "opposing", "--params", "furst2012_opposing", "--protocol",
                                       "opposing_alternating", "--out", str(out), "--rate", "20", "--plot"])
    assert result.exit_code == 0, result.output
    assert "1. pre-treatment" in result.output
    import pandas as pd

    df = pd.read_csv(out)
    assert df.columns[0] == "time_s" and "resistance_ohm_2" in df.columns
    assert (tmp_path / "run.png").stat().st_size > 10_000


def test_simulate_unknown_preset_and_system():
    result = CliRunner().invoke(main, ["simulate", "opposing", "--params", "furst2012_opposing", "--protocol", "nope", "--out", "x.csv"])
    assert result.exit_code == 2 and "available" in result.output
    result = CliRunner().invoke(main, ["simulate", "nozle", "--params", "furst2012_opposing", "--protocol", "nope", "--out", "x.csv"])
    assert result.exit_code == 2 and "unknown system" in result.output


def test_simulate_protocol_file(tmp_path):
    from sma_opt.protocols import PreTreatment, Protocol, TrianglePower

    protocol = Protocol((PreTreatment(0.64), TrianglePower(0.3, 1.0, 2)), "file protocol")
    path = tmp_path / "protocol.json"
    path.write_text(json.dumps(protocol.to_dict()))
    out = tmp_path / "run.csv"
    result = CliRunner().invoke(main, ["simulate", "single_spring", "--params", "furst2012_single_spring", "--protocol", str(path),
                                       "--out", str(out), "--rate", "20"])
    assert result.exit_code == 0, result.output
    assert "file protocol" in result.output


def test_design_bat_writes_json_and_report(tmp_path):
    out = tmp_path / "bat.json"
    result = CliRunner().invoke(main, ["design", "bat", "--json", str(out), "--report-dir", str(tmp_path / "design"),
                                       "--starts", "4"])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    for key in ("theta_deg", "R_mm", "variables", "active_constraints", "status", "iterations", "solve_time_s"):
        assert key in data
    assert set(data["variables"]) == {"a", "r_B", "b", "r_H", "c", "L0A", "d_SMA", "eps_SMA", "eps_pre", "E", "B_J", "H_J"}
    assert data["variables"]["E"] == 30000.0  # MPa
    assert (tmp_path / "design" / "bat.md").exists() and (tmp_path / "design" / "bat_joint.png").exists()


def test_design_nozzle_has_table1_angle(tmp_path):
    out = tmp_path / "nozzle.json"
    result = CliRunner().invoke(main, ["design", "nozzle", "--json", str(out), "--report-dir", str(tmp_path / "d"), "--starts", "3"])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert abs(data["table1_theta_deg"] - 22.16) < 0.01


def test_scenario_option_only_for_the_closed_loop_benchmark():
    result = CliRunner().invoke(main, ["bench", "model", "--scenario", "opposing"])
    assert result.exit_code == 2
    assert "--scenario applies to the closed-loop benchmark only" in result.output
