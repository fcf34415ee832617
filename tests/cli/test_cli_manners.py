"""CLI manners (issue 19, item 3): progress with a time estimate, help with durations, written files named, units."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from sma_opt.cli import main


def run(*args) -> object:
    return CliRunner().invoke(main, [str(a) for a in args])


def named_files(output: str) -> set[Path]:
    return {Path(p) for p in re.findall(r"^wrote (.+)$", output, re.MULTILINE)}


def test_the_design_table_carries_a_unit_on_every_row():
    from sma_opt.design.report import variable_table

    lines = variable_table({"c": 7.5, "E": 30000.0, "eps_pre": 0.04, "B_J": None, "a": 1e-12})
    assert lines[0].split() == ["variable", "value", "unit"]
    assert lines[1].split() == ["c", "7.5", "mm"]
    assert lines[2].split() == ["E", "30000", "MPa"]
    assert lines[3].split() == ["eps_pre", "0.04", "1", "(fraction)"]
    assert lines[4].split() == ["B_J", "-"]  # does not apply: no unit
    assert lines[5].split() == ["a", "0", "mm"]


def test_design_shows_progress_names_every_file_it_wrote_and_prints_units(tmp_path):
    folder = tmp_path / "design"
    result = run("design", "nozzle", "--starts", "2", "--report-dir", folder, "--json", tmp_path / "n.json")
    assert result.exit_code == 0, result.output
    assert "design nozzle: Ipopt starts" in result.output  # the tqdm bar (stderr is mixed into the output)
    written = {p for p in folder.rglob("*") if p.is_file()} | {tmp_path / "n.json"}
    assert named_files(result.output) == written and len(written) == 4
    rows = re.findall(r"^  (L0A|c|eps_pre|d_SMA) +\S+ +(.+)$", result.output, re.MULTILINE)
    assert dict(rows) == {"L0A": "mm", "c": "mm", "eps_pre": "1 (fraction)", "d_SMA": "mm"}


def test_fit_names_every_report_file(tmp_path):
    t = np.linspace(0.0, 100.0, 21)
    log = tmp_path / "cs.csv"
    log.write_text("time_s,temperature_K,strain\n" + "".join(f"{a},{300 + a},{0.04 - 4e-4 * a}\n" for a in t))
    (tmp_path / "cs.json").write_text(json.dumps({"system": "constant_stress", "stress_Pa": 150e6}))
    report = tmp_path / "report"
    result = run("fit", log, "--system", "constant_stress", "--params", "furst2012_tensile_100um", "--fit",
                 "hysteresis_width", "--method", "shooting", "--out", tmp_path / "f.json", "--report", report)
    assert result.exit_code == 0, result.output
    written = {p for p in report.rglob("*") if p.is_file()} | {tmp_path / "f.json"}
    assert named_files(result.output) == written and len(written) == 5
    assert "fit (shooting evaluations)" in result.output  # progress


def test_bench_names_the_report_files_a_benchmark_writes(monkeypatch, tmp_path):
    import sma_opt.bench
    from sma_opt.bench import BenchResult

    def fake(name, repeats, json_path=None, **options):
        folder = Path("reports") / "closed_loop"
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "single_spring.md").write_text("table")
        return BenchResult(name, 1.0, "baseline", 2.0, {"error_ratio": None})

    monkeypatch.chdir(tmp_path)
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports" / "old.json").write_text("{}")  # not written by this run: not named
    monkeypatch.setattr(sma_opt.bench, "run_benchmark", fake)
    result = run("bench", "closed-loop", "--json", "cl.json")
    assert result.exit_code == 0, result.output
    assert named_files(result.output) == {Path("cl.json"), Path("reports/closed_loop/single_spring.md")}
    assert "error_ratio = -" in result.output and "nan" not in result.output.lower()


def test_bench_help_gives_each_benchmark_a_rough_duration_and_its_source():
    from sma_opt.bench import BENCH_DURATIONS, BENCHMARKS

    text = " ".join(run("bench", "--help").output.split())
    assert set(BENCH_DURATIONS) == set(BENCHMARKS)
    for name, (duration, _source) in BENCH_DURATIONS.items():
        assert f"{name} (~{duration}" in text, name
    assert "measured" in text


def test_simulate_help_gives_each_preset_its_simulated_duration_and_run_time():
    from sma_opt.parameters import load_parameters
    from sma_opt.protocols.presets import PRESET_DURATIONS, PRESET_SYSTEMS, PRESETS, preset
    from sma_opt.systems import system_class

    default_sets = {"single_spring": "furst2012_single_spring", "opposing": "furst2012_opposing",
                    "single_wire": "furst2012_tensile_100um", "nozzle": "furst2012_nozzle"}
    text = " ".join(run("simulate", "--help").output.split())
    assert set(PRESET_DURATIONS) == set(PRESETS)
    for name, (seconds, wall) in PRESET_DURATIONS.items():
        system = PRESET_SYSTEMS[name][0]
        protocol = preset(name, load_parameters(default_sets[system]), system=system)
        assert protocol.duration(system_class(system).n_wires) == seconds, name
        assert f"{name} ({seconds:g} s simulated, ~{wall} to run;" in text, name
