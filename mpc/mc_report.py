"""The Monte-Carlo tables written from a ``sma-opt bench mpc`` JSON: reports/mpc, reports/closed_loop, docs/mpc.md.

``python -m mpc.mc_report [reports/bench/mpc.json]`` regenerates, from the benchmark's JSON alone
(no run):

- reports/mpc/mpc.md (the benchmark's own report, :func:`mpc.bench_mpc.write_report`);
- reports/closed_loop/monte_carlo.md: per system, the set points against the four configurations
  (true tracking error and measurement error, median / 90th percentile over the test wires), and
  the time per sample;
- the block between ``<!-- monte-carlo:begin -->`` and ``<!-- monte-carlo:end -->`` in docs/mpc.md
  (the same tables);
- a banner on the older reports/closed_loop tables (single_spring, opposing, nozzle, sensor: runs on
  the nominal rig, the controller's twin), marking them superseded as headline figures.

Every figure in these files comes from the JSON; a partial JSON (``details.partial``) says so.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from mpc.montecarlo import CONFIGS, SCENARIOS

LABELS = {("mapping", "pid"): "tuned PI/PID, mapping", ("observer", "pid"): "tuned PI/PID, observer",
          ("adaptive", "pid"): "tuned PI/PID, self-calibrated observer", ("observer", "rti"): "RTI NMPC, observer",
          ("adaptive", "rti"): "RTI NMPC, self-calibrated observer",
          ("observer", "converged"): "converged NMPC, observer"}
SYSTEM_NAMES = {"single_spring": "single SMA-spring", "opposing": "opposing pair, pre-strained",
                "nozzle": "nozzle (three wires)"}
BEGIN, END = "<!-- monte-carlo:begin -->", "<!-- monte-carlo:end -->"
SUPERSEDED = ("> **Superseded as headline figures** by the Monte-Carlo tables in "
              "[monte_carlo.md](monte_carlo.md) (issue 16): the runs below are on the nominal rig, the "
              "controller's own constants (a twin of its model) with sensor noise only, and the PI/PID gains "
              "are the dissertation's, untuned. Kept for the comparison with the dissertation's hardware.")
OLD_TABLES = ("single_spring.md", "opposing.md", "nozzle.md", "sensor.md")


def _cell(row: dict) -> str:
    if "skipped" in row or not row.get("wires"):
        return "not run"
    t, m = row["true_tracking_rms_mm"], row["measurement_rms_mm"]
    return f"{t['median']:.3f} / {t['p90']:.3f}; {m['median']:.4f} / {m['p90']:.4f}"


def _plants(plan: dict, systems) -> str:
    """The plants' wire law in words (the plan's ``polycrystal``: one flag or one per system)."""
    flag = plan.get("polycrystal")
    if not isinstance(flag, dict):
        return f"{'polycrystalline' if flag else 'single-crystal'} wires"
    return ", ".join(f"{SYSTEM_NAMES[s]}: {'polycrystalline' if flag.get(s) else 'single-crystal'} wires"
                     for s in systems)


def tables(data: dict) -> str:
    """The markdown tables of a benchmark JSON (see the module docstring)."""
    from mpc.bench_mpc import row_key

    rows, details = data["rows"], data.get("details", {})
    by_key = {row_key(r): r for r in rows}
    systems = [s for s in SCENARIOS if any(r["system"] == s for r in rows)]
    plan = details.get("plan", {})
    lines = []
    if details.get("partial"):
        lines += ["**Partial run**: the benchmark was stopped before its end; rows not reached are missing.", ""]
    lines += [f"From `{details.get('source', 'reports/bench/mpc.json')}` (`sma-opt bench mpc`), written by "
              "`python -m mpc.mc_report`. Each cell: true tracking error (set point - plant) median / 90th "
              "percentile; measurement error (plant - estimate) median / 90th percentile; mm RMS over the last three "
              f"quarters of each run, over the test wires (seed {details.get('test_seed')}, none used for tuning). "
              f"Plants: {_plants(plan, systems)} of mpc/population.py; each set point "
              f"{plan.get('duration_s')} s (the nozzle's three times), {plan.get('calibration_cycles')} calibration "
              "cycles per wire.", ""]
    for system in systems:
        wires = max((r.get("wires", 0) for r in rows if r["system"] == system), default=0)
        lines += [f"#### {SYSTEM_NAMES[system]} ({wires} test wires)", "",
                  "| set point | " + " | ".join(LABELS[c] for c in CONFIGS) + " |", "|---" * (len(CONFIGS) + 1) + "|"]
        for scenario in SCENARIOS[system]:
            cells = [_cell(by_key.get((system, scenario, *c), {})) for c in CONFIGS]
            if all(c == "not run" for c in cells):
                continue
            lines.append(f"| {scenario} | " + " | ".join(cells) + " |")
        lines += ["", "Estimator plus controller time per sample (ms, median / p99 / max, pooled over the wires and "
                  "the set points run) and the share of samples over the 2.5 ms period:", "",
                  "| configuration | set points | time per sample (ms) | over 2.5 ms | NMPC failures (samples) |",
                  "|---|---|---|---|---|"]
        for config in CONFIGS:
            run = [r for r in rows if r["system"] == system and (r["estimator"], r["controller"]) == config
                   and r.get("wires")]
            if not run:
                lines.append(f"| {LABELS[config]} | none | not run | | |")
                continue
            worst = max(run, key=lambda r: r["step_ms"]["p99"])
            median = sorted(r["step_ms"]["median"] for r in run)[len(run) // 2]
            share = max(r["over_period_share"] for r in run)
            failures = sum(r.get("failures", 0) for r in run) if config[1] != "pid" else "-"
            lines.append(f"| {LABELS[config]} | {len(run)} | {median:.2f} / {worst['step_ms']['p99']:.2f} / "
                         f"{max(r['step_ms']['max'] for r in run):.2f} | up to {100 * share:.1f} % | {failures} |")
        lines.append("")
    from mpc.bench_mpc import (gain_lines, known_plant_rerun_lines, nmpc_tuning_lines, rerun_lines, retimed_lines,
                               target_lines)

    lines += [line.replace("## ", "#### ", 1) if line.startswith("## ") else line
              for line in target_lines(data.get("targets_measured", []), data.get("known_plant", {}),
                                       data.get("quiet_timing", {}))] + retimed_lines(details)
    lines += known_plant_rerun_lines(details, data.get("known_plant", {}))
    lines += rerun_lines(details, data["rows"]) + [""]
    reductions = details.get("reductions") or []
    if reductions:
        lines += ["Reductions against the benchmark the issue specifies (`SPECIFIED` in mpc/bench_mpc.py):", ""]
        lines += [f"- {why}" for why in reductions] + [""]
    tuning = details.get("tuning", {})
    if tuning:
        lines += ["Tuned gains (kp W/m, ki W/(m s), kd W s/m; mean true tracking error on the training wires):", ""]
        lines += gain_lines(tuning, SYSTEM_NAMES)
        lines += nmpc_tuning_lines(tuning)
        lines.append("")
    return "\n".join(lines)


def _replace_block(text: str, block: str) -> str:
    if BEGIN not in text or END not in text:
        raise ValueError(f"docs/mpc.md has no {BEGIN} ... {END} block")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{block}\n{END}{tail}"


def mark_superseded(folder: Path) -> None:
    """Put :data:`SUPERSEDED` under the title of each old closed-loop table (once)."""
    from sma_opt.atomic import write_text_atomic

    for name in OLD_TABLES:
        path = folder / name
        if not path.exists():
            continue
        text = path.read_text()
        if SUPERSEDED in text:
            continue
        title, _, body = text.partition("\n")
        write_text_atomic(f"{title}\n\n{SUPERSEDED}\n{body}", path)


def write_all(json_path: str | Path = "reports/bench/mpc.json", root: str | Path = ".") -> None:
    """Regenerate every file of the module docstring from ``json_path`` under ``root``."""
    from mpc.bench_mpc import write_report
    from sma_opt.atomic import write_text_atomic

    root = Path(root)
    data = json.loads(Path(json_path).read_text())
    data.setdefault("details", {})["source"] = str(json_path)
    write_report(root / "reports" / "mpc", data["rows"], data.get("peers", {}), data["details"].get("tuning", {}),
                 data["details"], data.get("known_plant", {}), data.get("targets_measured", []),
                 data.get("quiet_timing", {}))
    body = tables(data)
    write_text_atomic("# Closed-loop Monte-Carlo tables (issue 16)\n\n" + body.replace("#### ", "## "),
                      root / "reports" / "closed_loop" / "monte_carlo.md")
    docs = root / "docs" / "mpc.md"
    write_text_atomic(_replace_block(docs.read_text(), body), docs)
    mark_superseded(root / "reports" / "closed_loop")


if __name__ == "__main__":
    write_all(*(sys.argv[1:2] or ["reports/bench/mpc.json"]))
