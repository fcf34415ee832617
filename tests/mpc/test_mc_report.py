"""The Monte-Carlo tables are written from the benchmark's JSON: every row's figures, the reductions, the docs block."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mpc import mc_report
from mpc import montecarlo as mc
from mpc.harness import ClosedLoopResult


def _result(offset_m: float) -> ClosedLoopResult:
    t = np.arange(400) / 400.0
    true = np.full(400, offset_m)
    return ClosedLoopResult(t, np.zeros(400), true + 2e-5, true, np.full(400, 0.2), np.zeros(400),
                            np.full(400, 1e-3), (0.1, 0.3))


def _data() -> dict:
    rows = []
    for k, (estimator, controller) in enumerate(mc.CONFIGS):
        row = {"system": "opposing", "scenario": "1.0 Hz", "estimator": estimator, "controller": controller,
               **mc.summarise([_result((k + 1) * 1e-4), _result((k + 2) * 1e-4)])}
        rows.append(row)
    rows.append({"system": "opposing", "scenario": "Step", "estimator": "observer", "controller": "converged",
                 "wires": 0, "skipped": "not in this plan"})
    details = {"test_seed": 2, "plan": {"duration_s": 2.0, "calibration_cycles": 2, "polycrystal": False},
               "reductions": ["nozzle not run: too slow here"],
               "tuning": {"opposing": {"mapping": {"kp": 1.0, "ki": 2.0, "kd": 0.0, "cost": 0.1, "evaluations": 4}}}}
    return {"rows": rows, "peers": {}, "details": details}


def test_tables_hold_every_rows_median_and_p90_and_the_reductions():
    text = mc_report.tables(_data())
    # the tuned PID on the mapping: wires at 0.1 and 0.2 mm -> median 0.150, p90 0.190; measurement 0.02 mm
    assert "| 1.0 Hz | 0.150 / 0.190; 0.0200 / 0.0200 | 0.250 / 0.290; " in text
    assert "0.450 / 0.490; 0.0200 / 0.0200 |" in text  # the converged NMPC's cell
    assert "| Step |" not in text  # a set point with no row run is left out
    assert "- nozzle not run: too slow here" in text and "single-crystal" in text
    assert "| converged NMPC, observer | 1 | 1.00 / 1.00 / 1.00 |" in text


def test_write_all_fills_the_docs_block_and_marks_the_old_tables_once(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "mpc.md").write_text(f"# MPC\n\ntext\n{mc_report.BEGIN}\nold\n{mc_report.END}\nafter\n")
    old = tmp_path / "reports" / "closed_loop"
    old.mkdir(parents=True)
    (old / "opposing.md").write_text("# Table 12\n\n| a |\n")
    path = tmp_path / "mpc.json"
    path.write_text(json.dumps(_data()))
    for _ in range(2):
        mc_report.write_all(path, tmp_path)
    docs = (tmp_path / "docs" / "mpc.md").read_text()
    assert "old" not in docs and docs.endswith("after\n") and "0.150 / 0.190" in docs
    assert "0.150 / 0.190" in (old / "monte_carlo.md").read_text()
    assert "0.150 / 0.190" in (tmp_path / "reports" / "mpc" / "mpc.md").read_text()
    marked = (old / "opposing.md").read_text()
    assert marked.startswith("# Table 12\n\n> **Superseded") and marked.count("Superseded") == 1
    with pytest.raises(ValueError, match="no <!-- monte-carlo:begin -->"):
        mc_report._replace_block("no block", "x")
