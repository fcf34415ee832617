"""Benchmarks: each measures ours and its baseline in the same run (medians, ratios).

``run_benchmark(name)`` runs one and returns a :class:`BenchResult`; the CLI
``sma-opt bench NAME [--json FILE]`` prints its table and writes its JSON
(at least ``name``, ``ours_s``, ``baseline``, ``baseline_s``, ``speedup`` and an
agreement figure). Committed copies live in ``reports/bench/NAME.json``.
"""

from __future__ import annotations

import importlib
import math
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any

from sma_opt.atomic import write_json_atomic

#: Where benchmarks write their reports (relative to the working folder; closed-loop and mpc write here).
BENCH_REPORTS = "reports"
#: name -> "module:function" returning a BenchResult; imported only when run.
BENCHMARKS: dict[str, str] = {
    "model": "sma_opt.bench.model_bench:run",
    "simulate": "sma_opt.bench.simulate_bench:run",
    "design": "sma_opt.bench.design_bench:run",
    "fit": "sma_opt.bench.fit_bench:run",
    "thermal": "sma_opt.bench.thermal_bench:run",
    "campaign": "sma_opt.bench.campaign_bench:run",
    # the closed-loop harness lives in the mpc package (loaded by name, only when run)
    "closed-loop": "mpc.bench:run",
    "mpc": "mpc.bench_mpc:run",
    "observer": "mpc.observer_bench:run",
}

#: Rough wall time of each benchmark with its default options on the project's 2-core machine, and where the figure
#: comes from (shown by ``sma-opt bench --help``; a test keeps the help text in step with this table). "measured":
#: run_benchmark(NAME) timed on 2026-12-16 while the machine was shared (load 3-4 on 2 cores), so on the slow side.
BENCH_DURATIONS: dict[str, tuple[str, str]] = {
    "model": ("15 s", "measured 2026-12-16"),
    "simulate": ("45 s", "measured 2026-12-16"),
    "design": ("15 s", "measured 2026-12-16"),
    "fit": ("15 min", "measured 21 min under load; the scipy baseline's step search alone took 509 s in "
                      "reports/bench/fit.json"),
    "thermal": ("1 min", "measured 2026-12-16"),
    "campaign": ("13 min", "reports/bench/campaign.json of 2026-12-17 07:27: 3 pairs of 150-167 s serial + 89-91 s "
                           "on 2 workers, the warm-up and the ceiling probe"),
    "closed-loop": ("8 min", "measured 2026-12-16 per --scenario: single_spring 25 s, opposing 126 s, nozzle 255 s, "
                             "sensor 89 s"),
    "observer": ("1 min", "measured 2026-12-17 (the CLI default of 7 repeats of 4 s, two laws)"),
    "mpc": ("3.5 h", "an estimate for the FULL plan of 2026-12-17 (the converged NMPC on more set points, the RTI's "
                     "settings tuned): its last parts ran about 1.8 h (single SMA-spring, 1 worker) and 1.9 h (opposing "
                     "pair, 2 workers) side by side, the known plant 1873 s and the quiet timing 275 s before, the "
                     "nozzle 2081 s; --quick 2 min, mpc_quick.json of 2026-12-17: 115 s beside the CI"),
}


@dataclass(frozen=True)
class BenchResult:
    """Outcome of one benchmark.

    Attributes
    ----------
    name : str
        Benchmark name.
    ours_s, baseline_s : float
        Median wall time (s) of the headline measurement, ours and baseline.
    baseline : str
        What the baseline is.
    agreement : dict
        Figures showing both computed the same thing.
    rows : list of dict
        The full table (one dict per line; keys are the columns).
    details : dict
        Anything else worth recording (sizes, compile times, machine).
    cases : list of dict
        A benchmark of several cases: one dict per case with at least ``name``, ``ours_s``,
        ``baseline``, ``baseline_s``, ``speedup`` and ``agreement`` (the headline above is one of
        them; the benchmark's docstring says which). Empty for a single-case benchmark.
    """

    name: str
    ours_s: float
    baseline: str
    baseline_s: float
    agreement: dict[str, float]
    rows: list[dict[str, Any]] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)
    cases: list[dict[str, Any]] = field(default_factory=list)

    @property
    def speedup(self) -> float:
        return self.baseline_s / self.ours_s

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "ours_s": self.ours_s,
            "baseline": self.baseline,
            "baseline_s": self.baseline_s,
            "speedup": self.speedup,
            "agreement": self.agreement,
            "rows": self.rows,
            "details": self.details,
            **({"cases": self.cases} if self.cases else {}),
        }

    def table(self) -> str:
        """The rows as an aligned text table, then the headline and agreement."""
        lines = []
        if self.rows:
            columns = list(self.rows[0])
            cells = [[_fmt(row.get(c)) for c in columns] for row in self.rows]
            widths = [max(len(c), *(len(r[i]) for r in cells)) for i, c in enumerate(columns)]
            lines.append("  ".join(c.ljust(w) for c, w in zip(columns, widths)))
            lines.append("  ".join("-" * w for w in widths))
            lines.extend("  ".join(v.ljust(w) for v, w in zip(r, widths)) for r in cells)
            lines.append("")
        lines.append(f"{self.name}: ours {self.ours_s:.4g} s, baseline ({self.baseline}) {self.baseline_s:.4g} s, "
                     f"{speedup_text(self.speedup)}")
        lines.append("agreement: " + ", ".join(f"{k} = {_fmt(v, '.3g')}" for k, v in self.agreement.items()))
        for case in self.cases:
            lines.append(f"case {case['name']}: ours {case['ours_s']:.4g} s, baseline {case['baseline_s']:.4g} s, "
                         f"{speedup_text(case['speedup'])}")
            lines.append("  agreement: " + ", ".join(f"{k} = {_fmt(v, '.3g')}" for k, v in case["agreement"].items()))
        return "\n".join(lines)


def speedup_text(speedup: float) -> str:
    """``speedup`` (baseline time / ours) as words: "speedup 24x", or for a ratio below 1 how many times
    the baseline's time ours takes ("ours takes 149x the baseline's time"); "speedup not measured" if it is not finite."""
    if not (isinstance(speedup, (int, float)) and math.isfinite(speedup) and speedup > 0):
        return "speedup not measured"
    if speedup >= 1.0:
        return f"speedup {speedup:.3g}x"
    return f"ours takes {1.0 / speedup:.3g}x the baseline's time (slower)"


def _fmt(value: Any, spec: str = ".4g") -> str:
    """A table cell: floats to ``spec``, "-" for None or a non-finite number (never "nan")."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:{spec}}"
    return str(value)


def median_time(function: Callable[[], Any], repeats: int, warmup: int = 1) -> float:
    """Median wall time (s) of ``function()`` over ``repeats`` calls after ``warmup`` calls (a progress bar over the
    calls, with the estimate of the time left, on stderr)."""
    from sma_opt.progress import progress

    name = getattr(function, "__name__", "<lambda>")
    calls = progress(range(warmup + repeats), "timing" + ("" if name == "<lambda>" else f" {name}"), "call")
    for _ in range(warmup):
        next(calls)
        function()
    times = []
    for _ in calls:
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def cpu_model() -> str:
    """The processor's model name (Linux: ``/proc/cpuinfo``; elsewhere :func:`platform.processor`; "unknown" if
    neither says): timings of two runs compare only on the same processor."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict[str, Any]:
    """Where a benchmark ran: Python, architecture, processor model, CPU count and the date (UTC)."""
    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu": cpu_model(),
        "cpus": os.cpu_count(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }


def run_benchmark(name: str, repeats: int = 7, json_path: str | os.PathLike[str] | None = None, **options: Any) -> BenchResult:
    """Run benchmark ``name`` (``options`` go to its ``run``); write its JSON to ``json_path`` if given."""
    if name not in BENCHMARKS:
        raise KeyError(f"unknown benchmark '{name}'; available: {', '.join(sorted(BENCHMARKS))}")
    module_name, function_name = BENCHMARKS[name].split(":")
    result: BenchResult = getattr(importlib.import_module(module_name), function_name)(repeats=repeats, **options)
    if json_path is not None:
        write_json_atomic(result.to_dict(), json_path)
    return result
