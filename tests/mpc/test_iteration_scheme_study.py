"""problems/iteration_scheme_study.py: its summaries on rows whose answers are known, and the committed report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

REPORT = Path(__file__).resolve().parents[2] / "reports" / "mpc" / "iteration_scheme.json"
GRID = {"fine_intervals": 10, "fine_interval_s": 0.01}


def _known(controller, k, mm, settings=GRID, scenario="2.0 Hz"):
    return {"part": "known", "system": "opposing", "scenario": scenario, "controller": controller, "iterations": k,
            "true_tracking_rms_mm": mm, "measurement_rms_mm": 0.0, "step_median_ms": 0.5 * (k or 100),
            "step_p99_ms": 0.8 * (k or 100), "peak_temperature_K": 400.0, "peak_stress_MPa": 500.0, "failures": 0,
            "settings": settings}


def test_known_summary_ratio_and_gap_closed(problem_script):
    """RTI 0.09 at one step, 0.08 at three, converged 0.07: ratios 9/7 and 8/7, half the excess closed; runs on
    other settings or set points are not mixed in."""
    study = problem_script("iteration_scheme_study")
    rows = [_known("converged", None, 0.07), _known("rti", 1, 0.09), _known("rti", 3, 0.08),
            _known("converged", None, 1.0, settings={}), _known("rti", 1, 5.0, settings={}),
            _known("rti", 3, 0.5, scenario="Step")]
    s = study.known_summary(rows, "opposing", "2.0 Hz", GRID)
    assert s["converged_mm"] == 0.07 and sorted(s["by_iterations"]) == [1, 3]
    assert s["by_iterations"][1]["ratio_to_converged"] == pytest.approx(0.09 / 0.07, rel=1e-12)
    assert s["by_iterations"][3]["ratio_to_converged"] == pytest.approx(0.08 / 0.07, rel=1e-12)
    assert s["by_iterations"][3]["gap_closed"] == pytest.approx(0.5, rel=1e-12)
    assert s["by_iterations"][1]["gap_closed"] == pytest.approx(0.0, abs=1e-15)
    # a single iteration already at or below the converged error: no gap to close (NaN, shown as "-")
    tied = study.known_summary([_known("converged", None, 0.07), _known("rti", 1, 0.06), _known("rti", 2, 0.065)],
                               "opposing", "2.0 Hz", GRID)
    assert tied["by_iterations"][2]["gap_closed"] != tied["by_iterations"][2]["gap_closed"]
    with pytest.raises(ValueError, match="no single-iteration run"):
        study.known_summary([_known("converged", None, 0.07), _known("rti", 2, 0.08)], "opposing", "2.0 Hz", GRID)


def _population(wire, controller, k, mm, scenario="1.0 Hz"):
    return {"part": "population", "system": "opposing", "wire": wire, "scenario": scenario, "controller": controller,
            "iterations": k, "true_tracking_rms_mm": mm, "measurement_rms_mm": 0.01, "step_median_ms": 1.0,
            "step_p99_ms": 1.5, "peak_temperature_K": 410.0 + wire, "peak_stress_MPa": 560.0 + wire, "failures": 0}


def test_population_summary_takes_each_wires_ratio_to_its_own_pid(problem_script):
    """Per wire (PI/PID, RTI): (0.2, 0.1), (0.1, 0.3), (0.05, 0.1): ratios 0.5, 3.0 and 2.0, median 2.0, where the
    ratio of the medians would be 1.0."""
    study = problem_script("iteration_scheme_study")
    rows = []
    for wire, (pid, rti) in enumerate([(0.2, 0.1), (0.1, 0.3), (0.05, 0.1)]):
        rows += [_population(wire, "pid", None, pid), _population(wire, "rti", 1, rti)]
    rows.append(_population(0, "rti", 1, 9.9, scenario="Step"))  # another set point: not mixed in
    s = study.population_summary(rows, "opposing", "1.0 Hz")
    assert s["wires"] == 3 and s["pid_mm"]["median"] == pytest.approx(0.1)
    b = s["by_iterations"][1]
    assert b["ratio_to_pid"]["median"] == pytest.approx(2.0, rel=1e-12)
    assert b["rms_mm"]["median"] == pytest.approx(0.1, rel=1e-12)
    assert b["hottest_K"] == 412.0 and b["most_loaded_MPa"] == 562.0
    with pytest.raises(ValueError, match="needs finite values"):
        study.population_summary([_population(0, "pid", None, 0.1), _population(0, "rti", 1, float("nan"))],
                                 "opposing", "1.0 Hz")


def test_bad_requests_are_refused_before_any_run(problem_script):
    study = problem_script("iteration_scheme_study")
    with pytest.raises(SystemExit):
        study.main(["--iterations", "2", "3"])  # no single iteration to compare with
    with pytest.raises(SystemExit):
        study.main(["--wires", "31"])


@pytest.mark.skipif(not REPORT.exists(), reason="the study's committed JSON")
def test_the_committed_report_is_written_from_its_json(problem_script, tmp_path):
    study = problem_script("iteration_scheme_study")
    data = json.loads(REPORT.read_text())
    assert REPORT.with_suffix(".md").read_text() == study.report(data["rows"], data["meta"], data["argvs"],
                                                                 data["elapsed_s"])
    out = tmp_path / "iteration_scheme.md"
    study.main(["--from-json", str(REPORT), "--out", str(out)])
    assert out.read_text() == REPORT.with_suffix(".md").read_text()


@pytest.mark.skipif(not REPORT.exists(), reason="the study's committed JSON")
def test_the_single_iteration_gives_up_little_on_a_known_plant_and_more_steps_change_little_on_the_wires(
        problem_script):
    """The committed study's key numbers (session 22). On the known plant the RTI is within 10 % of the converged
    NMPC on the single spring at every target set point and grid, and on the opposing pair's reference grid at 1 Hz
    and the step; at 2 Hz it is 1.33x, and five steps per sample close about half of that. On the test wires more
    steps leave the single spring's ratios to the PI as they are and move the opposing pair's sinusoids by a few
    hundredths. Its single-step runs are the benchmark's rows again: on the sinusoids within 15 um per wire (the
    computation delay is measured live), on the opposing step a wire may differ by a fifth of a millimetre."""
    study = problem_script("iteration_scheme_study")
    data = json.loads(REPORT.read_text())
    rows = data["rows"]
    for scenario in ("1.0 Hz", "2.0 Hz", "Step"):
        for settings in (GRID, {}):
            one = study.known_summary(rows, "single_spring", scenario, settings)["by_iterations"][1]
            assert one["ratio_to_converged"] < 1.1, (scenario, settings, one)
    opposing = {sc: study.known_summary(rows, "opposing", sc, GRID) for sc in ("1.0 Hz", "2.0 Hz", "Step")}
    assert opposing["1.0 Hz"]["by_iterations"][1]["ratio_to_converged"] < 1.0
    assert opposing["Step"]["by_iterations"][1]["ratio_to_converged"] < 1.1
    two_hz = opposing["2.0 Hz"]["by_iterations"]
    assert two_hz[1]["ratio_to_converged"] == pytest.approx(1.33, abs=0.02)
    assert two_hz[5]["gap_closed"] == pytest.approx(0.47, abs=0.05)
    # the reference the benchmark's targets use is the one this study ran against
    bench = json.loads((REPORT.parents[2] / "reports" / "bench" / "mpc.json").read_text())
    for scenario, summary in opposing.items():
        assert summary["converged_mm"] == pytest.approx(
            bench["known_plant"]["opposing"][scenario]["true_tracking_rms_mm"], rel=1e-6)
    # session 23: the single spring's wires rerun with their own set points (the benchmark's rows then): more steps
    # move its 2 Hz median ratio by 0.03 (0.36 -> 0.33 at five), 1 Hz and the step by less
    for scenario, within in (("1.0 Hz", 0.02), ("2.0 Hz", 0.04), ("Step", 0.02)):
        by = study.population_summary(rows, "single_spring", scenario)["by_iterations"]
        assert max(abs(b["ratio_to_pid"]["median"] - by[1]["ratio_to_pid"]["median"]) for b in by.values()) < within
    for scenario in ("1.0 Hz", "2.0 Hz"):
        by = study.population_summary(rows, "opposing", scenario)["by_iterations"]
        assert max(abs(b["ratio_to_pid"]["median"] - by[1]["ratio_to_pid"]["median"]) for b in by.values()) < 0.05
    per_wire = {(r["system"], r["scenario"], r["estimator"], r["controller"]): r["per_wire"]["true_tracking_rms_mm"]
                for r in bench["rows"] if "per_wire" in r}
    for r in rows:
        if r["part"] == "population" and r["iterations"] in (None, 1):
            config = ("adaptive", "rti") if r["controller"] == "rti" else ("mapping", "pid")
            again = abs(r["true_tracking_rms_mm"] - per_wire[(r["system"], r["scenario"], *config)][r["wire"]])
            assert again < (0.2 if (r["system"], r["scenario"]) == ("opposing", "Step") else 0.04), (r, again)
            if r["scenario"] != "Step" and r["controller"] == "rti":
                assert again < 0.015, (r, again)
