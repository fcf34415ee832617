"""``sma-opt bench campaign``: a campaign of closed-loop runs, serially against 2 local dask workers, same run.

The campaign (:func:`bench_campaign`): 40 single SMA-spring wires of the :mod:`mpc.population` draw
(seed 2, single-crystal plants), each calibrated by the dissertation's procedure (2 cycles, the
observer running along) and run 1 s on the 1.0 Hz sinusoid with a fixed PI on its linear mapping,
the computation delay off (so the runs are deterministic). Each task is about 5 s of CPU.

- Baseline: the campaign serially, ``sma-opt campaign FILE --workers 0`` in a fresh Python
  process (wall time from process start to exit: imports and every cold cache included).
- Ours: :func:`~sma_opt.campaign.run.run_campaign` with ``workers=2`` (an in-process LocalCluster
  of two worker processes), from this process (wall time: cluster start, the workers' imports and
  cold caches, and the cluster's shutdown included).
- Repeats: up to :data:`MAX_PAIRS` (3) pairs of the two, the order alternating from pair to pair; the
  headline times are the medians over the pairs (the machine is shared: a single pair once measured 1.68x
  with the first half of its distributed phase slow on both workers, 1.25x their serial task time, and
  the second half at 1.03x). Every store is checked against the first serial one.

The compiled kernels' disk cache is warmed first by one untimed task (wire 40, not in the
campaign), so neither side pays gcc. Then :func:`parallel_ceiling` runs four tasks (wires 41-44, the
first cold) in a fresh process alone and in two at once: the speedup two workers could reach on the
machine as it is at that moment, over the warm tasks (``details.parallel_ceiling``; the cold first
task's own figure beside it). Agreement: the share of tasks whose results (timing removed)
are identical to the first serial store's, and the largest difference of the true tracking error.

Overhead: in the distributed run, each worker's idle time between the end of one task and the
start of its next (scheduling, sending the task, returning and storing the result) over the summed
task time (``per_task_overhead_share``, the median over the pairs; target at most 5 %). Per pair
(``details.pairs``): both wall times and their ratio, the start-up (cluster start to the first task's
start), the idle tail (the last worker's end to the end of the run), the mean task time in each mode
(their ratio shows how much two busy workers slow each other on a shared machine), the load averages
after each phase, the CPU other processes took from the machine during each phase (``cpu_during``: the
machine's busy time minus ours), and ``task_times``, each task's wall and CPU time (``elapsed_s``,
``cpu_s`` of its record) compared between the two modes, warm tasks only, and in the two halves of
the distributed run (:func:`task_time_comparison`): wall above CPU means waiting for a core, CPU above
serial means the same work cost more on a worker. Agreement: every other store against the first
serial one (``tasks_compared`` tasks in each of ``stores_compared`` stores).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from sma_opt.bench import BenchResult, machine_info

#: The campaign's closed-loop task (fields of :class:`sma_opt.campaign.tasks.ClosedLoopTask`) without its wire.
TASK = {"type": "closed_loop", "system": "single_spring", "seed": 2, "scenarios": ["1.0 Hz"], "estimator": "mapping",
        "controller": "pid", "gains": [1e4, 1e5, 0.0], "duration_s": 1.0, "calibration_cycles": 2,
        "polycrystal": False, "compute_delay": False}
TARGETS = {"speedup_at_least": 1.7, "per_task_overhead_share_at_most": 0.05}
#: Tasks per process of the parallel-ceiling probe (:func:`parallel_ceiling`): one cold, the others warm.
CEILING_TASKS = 4


def bench_campaign(wires: int = 40) -> dict[str, Any]:
    """The benchmark's campaign file (as a dict): :data:`TASK` over wires ``0 .. wires-1``."""
    return {"name": "bench-campaign", "description": "sma-opt bench campaign: closed-loop runs on a wire population",
            "tasks": [{**TASK, "sweep": {"wire": {"range": [0, wires]}}}]}


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def _cpu_marks() -> tuple[float, float]:
    """(busy CPU seconds of the whole machine, CPU seconds of this process and its reaped children)."""
    import resource

    import psutil  # a dependency of dask.distributed

    times = psutil.cpu_times()
    busy = sum(getattr(times, name, 0.0) for name in ("user", "nice", "system", "irq", "softirq", "steal"))
    ours = sum(resource.getrusage(who).ru_utime + resource.getrusage(who).ru_stime
               for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return busy, ours


def busy_processes(threshold: float = 30.0, sample_s: float = 1.0) -> list[str]:
    """Other processes using more than ``threshold`` % of a core over ``sample_s`` (pid, %, command line)."""
    import psutil

    mine = {os.getpid(), *(c.pid for c in psutil.Process().children(recursive=True))}
    candidates = [p for p in psutil.process_iter(["pid", "cmdline"]) if p.pid not in mine]
    for p in candidates:
        try:
            p.cpu_percent(None)
        except psutil.Error:
            pass
    time.sleep(sample_s)
    busy = []
    for p in candidates:
        try:
            share = p.cpu_percent(None)
        except psutil.Error:
            continue
        if share > threshold:
            busy.append(f"pid {p.pid} {share:.0f} %: {' '.join(p.info['cmdline'] or [])[:120]}")
    return busy


def _others_share(start: tuple[float, float], end: tuple[float, float], wall_s: float) -> dict[str, float]:
    """CPU used by other processes of the machine during a phase, as a share of all its cores' time."""
    cores = os.cpu_count() or 1
    busy, ours = end[0] - start[0], end[1] - start[1]
    return {"machine_busy_share": busy / (cores * wall_s), "ours_cpu_s": ours,
            "other_processes_cpu_s": max(0.0, busy - ours),
            "other_processes_share": max(0.0, busy - ours) / (cores * wall_s)}


def parallel_ceiling(tasks: list[dict[str, Any]]) -> dict[str, Any]:
    """How well the machine runs two CPU-bound processes at once: ``tasks`` in one process alone, then twice at once.

    Each run is a fresh Python process executing the tasks one after another (:func:`sma_opt.campaign.execute`;
    their in-task wall and CPU times). The first task of a process is cold (imports, the nominal rig's calibration,
    loading the compiled kernels), the others warm, like a campaign worker's. ``ceiling_speedup`` = 2 x alone / mean
    of the pair over the warm tasks: the most two workers can gain on this machine at this moment, whatever the
    scheduler does (2.0 on two free, independent cores); ``cold_ceiling_speedup`` the same for the first task.
    """
    code = ("import json, sys\nfrom sma_opt.campaign import execute\n"
            "for task in json.loads(sys.argv[1]):\n"
            "    record = execute(task)\n"
            "    print(json.dumps([record['elapsed_s'], record['cpu_s']] if record['status'] == 'ok' else None))")

    def launch() -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-c", code, json.dumps(tasks)], stdout=subprocess.PIPE, text=True)

    def times(process: subprocess.Popen) -> list[list[float]]:
        out, _ = process.communicate()
        values = [json.loads(line) for line in out.strip().splitlines()[-len(tasks):]]
        if process.returncode != 0 or any(v is None for v in values):
            raise RuntimeError("the parallel-ceiling probe tasks failed")
        return values

    alone = times(launch())
    pair = [launch(), launch()]
    together = [times(p) for p in pair]

    def warm(values: list[list[float]], column: int) -> float:
        return sum(v[column] for v in values[1:])

    alone_warm = warm(alone, 0)
    pair_warm = [warm(t, 0) for t in together]
    return {"tasks": len(tasks), "alone_s": [v[0] for v in alone], "alone_cpu_s": [v[1] for v in alone],
            "concurrent_s": [[v[0] for v in t] for t in together], "concurrent_cpu_s": [[v[1] for v in t] for t in together],
            "ceiling_speedup": 2 * alone_warm / (sum(pair_warm) / 2) if len(tasks) > 1 else float("nan"),
            "warm_cpu_ratio_concurrent_over_alone": (sum(warm(t, 1) for t in together) / 2) / warm(alone, 1)
            if len(tasks) > 1 else float("nan"),
            "cold_ceiling_speedup": 2 * alone[0][0] / ((together[0][0][0] + together[1][0][0]) / 2)}


def worker_overhead(records: list[dict[str, Any]], submitted: float, end: float) -> dict[str, float]:
    """Idle time of the workers around their tasks, from the records' start and finish times (Unix s).

    Returns
    -------
    dict
        ``task_s`` (summed time in the tasks), ``between_tasks_s`` (each worker's gaps between the end of a
        task and the start of its next), ``per_task_overhead_share`` (their ratio), ``startup_s`` (submission
        to each worker's first task, summed), ``tail_s`` (each worker's last task end to ``end``, summed).
    """
    by_worker: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for record in records:
        by_worker[record["worker"]].append(record)
    task_s = between = startup = tail = 0.0
    for runs in by_worker.values():
        runs.sort(key=lambda r: r["started"])
        task_s += sum(r["finished"] - r["started"] for r in runs)
        between += sum(max(0.0, b["started"] - a["finished"]) for a, b in zip(runs, runs[1:]))
        startup += max(0.0, runs[0]["started"] - submitted)
        tail += max(0.0, end - runs[-1]["finished"])
    return {"task_s": task_s, "between_tasks_s": between, "per_task_overhead_share": between / task_s if task_s else 0.0,
            "startup_s": startup, "tail_s": tail, "workers_used": len(by_worker)}


def _first_per_worker(records: list[dict[str, Any]]) -> set[str]:
    """Keys of each worker's first task (its cold one: imports, the nominal rig, loading kernels)."""
    first: dict[str, dict[str, Any]] = {}
    for record in records:
        if record["worker"] not in first or record["started"] < first[record["worker"]]["started"]:
            first[record["worker"]] = record
    return {r["key"] for r in first.values()}


def task_time_comparison(serial: dict[str, dict[str, Any]], distributed: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Per-task wall (``elapsed_s``) and CPU (``cpu_s``) times, distributed over serial, task by task.

    ``warm`` leaves out each process's first (cold) task; ``by_half`` splits the distributed run's warm tasks at
    its middle (by start time): a slowdown that fades within the run shows there. Ratios are of sums over the same
    tasks in both modes (every task runs in both). Records without ``cpu_s`` (older stores) give None for CPU.
    """
    serial_cold, dist_cold = _first_per_worker(list(serial.values())), _first_per_worker(list(distributed.values()))
    cold = serial_cold | dist_cold
    warm = sorted((k for k in serial.keys() & distributed.keys() if k not in cold),
                  key=lambda k: distributed[k]["started"])

    def ratio(keys: list[str], field: str) -> float | None:
        if not keys or any(serial[k].get(field) is None or distributed[k].get(field) is None for k in keys):
            return None
        return sum(distributed[k][field] for k in keys) / sum(serial[k][field] for k in keys)

    def mean(records: dict[str, dict[str, Any]], keys: list[str], field: str) -> float | None:
        values = [records[k].get(field) for k in keys]
        return None if not values or None in values else sum(values) / len(values)

    half = len(warm) // 2
    return {"warm_tasks": len(warm),
            "serial_warm_mean_s": mean(serial, warm, "elapsed_s"), "serial_warm_mean_cpu_s": mean(serial, warm, "cpu_s"),
            "distributed_warm_mean_s": mean(distributed, warm, "elapsed_s"),
            "distributed_warm_mean_cpu_s": mean(distributed, warm, "cpu_s"),
            "warm_wall_ratio": ratio(warm, "elapsed_s"), "warm_cpu_ratio": ratio(warm, "cpu_s"),
            "by_half": {"first": {"wall_ratio": ratio(warm[:half], "elapsed_s"), "cpu_ratio": ratio(warm[:half], "cpu_s")},
                        "second": {"wall_ratio": ratio(warm[half:], "elapsed_s"),
                                   "cpu_ratio": ratio(warm[half:], "cpu_s")}},
            "cold_s": {"serial": [serial[k]["elapsed_s"] for k in sorted(serial_cold)],
                       "distributed": [distributed[k]["elapsed_s"] for k in sorted(dist_cold)]},
            "note": "wall ratio above the CPU ratio: the tasks waited for a core (other processes, the client); CPU "
                    "ratio above 1: the same task cost more CPU on a worker (two busy cores slowing each other, or "
                    "the worker's own threads)"}


def _max_tracking_difference(a: dict[str, Any], b: dict[str, Any]) -> float:
    worst = 0.0
    for key in a.keys() & b.keys():
        for scenario, run in a[key]["runs"].items():
            worst = max(worst, abs(run["true_tracking_rms_mm"] - b[key]["runs"][scenario]["true_tracking_rms_mm"]))
    return worst


#: Serial/distributed pairs the benchmark runs at most (each pair about 4 minutes), whatever ``repeats`` asks.
MAX_PAIRS = 3


def _serial_phase(run_file: Path, store: Path) -> dict[str, Any]:
    """The campaign serially in a fresh process (``sma-opt campaign --workers 0``): wall s, others' CPU, records."""
    from sma_opt.campaign import ResultStore

    marks = _cpu_marks()
    begin = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "sma_opt.cli", "campaign", str(run_file), "--workers", "0", "--store",
                           str(store), "--no-progress"], capture_output=True, text=True)
    wall = time.perf_counter() - begin
    if done.returncode != 0:
        raise RuntimeError(f"serial campaign failed (exit {done.returncode}): {done.stderr.strip()[-2000:]}")
    return {"wall_s": wall, "cpu": _others_share(marks, _cpu_marks(), wall), "load_after": _load(),
            "records": ResultStore(store).results()}


def _distributed_phase(campaign, store: Path, workers: int) -> dict[str, Any]:
    """The campaign on a LocalCluster of ``workers`` processes from this process: wall s, overhead, records."""
    from sma_opt.campaign import ResultStore, run_campaign

    marks = _cpu_marks()
    begin = time.perf_counter()
    report = run_campaign(campaign, store, workers=workers, progress=True)
    wall = time.perf_counter() - begin
    cpu = _others_share(marks, _cpu_marks(), wall)  # the workers are reaped children once the cluster closed
    end = time.time()
    if report.errors:
        raise RuntimeError("distributed campaign failed: " + report.summary())
    records = ResultStore(store).results()
    return {"wall_s": wall, "cpu": cpu, "load_after": _load(), "records": records,
            "overhead": worker_overhead(list(records.values()), report.details["submitted"], end),
            "cluster_start_s": report.details["cluster_start_s"]}


def _median(values: list[float]) -> float:
    ordered = sorted(values)
    middle = len(ordered) // 2
    return ordered[middle] if len(ordered) % 2 else 0.5 * (ordered[middle - 1] + ordered[middle])


def run(repeats: int = 1, wires: int = 40, workers: int = 2, keep: str | os.PathLike[str] | None = None) -> BenchResult:
    """Run the benchmark: ``min(repeats, MAX_PAIRS)`` pairs of a serial and a distributed campaign, the order
    alternating from pair to pair (serial first in the first), so that a slow spell of the shared machine falls on
    both modes alike; the headline times are the medians over the pairs. ``keep``: folder for the stores."""
    from sma_opt.campaign import campaign_from_dict, deterministic, execute

    if not (isinstance(wires, int) and 2 <= wires <= 10000):
        raise ValueError(f"wires must be an integer in [2, 10000], got {wires!r}")
    if not (isinstance(repeats, int) and repeats >= 1):
        raise ValueError(f"repeats must be a positive integer, got {repeats!r}")
    pairs = min(repeats, MAX_PAIRS)
    folder = Path(keep) if keep is not None else Path(tempfile.mkdtemp(prefix="sma_opt_bench_campaign_"))
    folder.mkdir(parents=True, exist_ok=True)
    spec = bench_campaign(wires)
    campaign = campaign_from_dict(spec, "bench-campaign")
    load_before = _load()
    others_before = busy_processes()
    print(f"bench campaign: {wires} closed-loop tasks, {pairs} serial/distributed pairs; load averages {load_before}",
          file=sys.stderr, flush=True)

    warm = execute({**TASK, "wire": wires})  # fills the compiled kernels' disk cache; not timed, not compared
    if warm["status"] != "ok":
        raise RuntimeError(f"warm-up task failed: {warm['error']}")

    ceiling = parallel_ceiling([{**TASK, "wire": wires + 1 + i} for i in range(CEILING_TASKS)])
    print(f"bench campaign: two processes at once run at {ceiling['ceiling_speedup']:.2f}x one alone",
          file=sys.stderr, flush=True)

    run_file = folder / "campaign.json"
    run_file.write_text(json.dumps(spec, indent=2) + "\n", encoding="utf-8")
    stores = [(folder / f"serial_{i}", folder / f"distributed_{i}") for i in range(pairs)]
    for store in (s for pair in stores for s in pair):
        if store.exists():
            raise FileExistsError(f"{store} exists: the benchmark needs empty stores (remove it or choose another keep)")
    measured = []
    for i, (serial_store, dist_store) in enumerate(stores):
        phases = {}
        for mode in (("serial", "distributed") if i % 2 == 0 else ("distributed", "serial")):
            phases[mode] = (_serial_phase(run_file, serial_store) if mode == "serial"
                            else _distributed_phase(campaign, dist_store, workers))
        phases["order"] = "serial first" if i % 2 == 0 else "distributed first"
        print(f"bench campaign: pair {i + 1} of {pairs} ({phases['order']}): serial {phases['serial']['wall_s']:.1f} s, "
              f"{workers} workers {phases['distributed']['wall_s']:.1f} s", file=sys.stderr, flush=True)
        measured.append(phases)
    others_after = busy_processes()

    reference = {k: deterministic(r["result"]) for k, r in measured[0]["serial"]["records"].items()}
    compared = identical = stores = 0
    worst = 0.0
    for i, phases in enumerate(measured):
        for mode in ("serial", "distributed"):
            if i == 0 and mode == "serial":  # the reference itself
                continue
            other = {k: deterministic(r["result"]) for k, r in phases[mode]["records"].items()}
            stores += 1
            compared += len(reference)
            identical += sum(reference[k] == other.get(k) for k in reference)
            worst = max(worst, _max_tracking_difference(reference, other))

    def mean_task(records: dict[str, dict[str, Any]]) -> float:
        return sum(r["elapsed_s"] for r in records.values()) / len(records)

    pair_rows = []
    for i, phases in enumerate(measured):
        s, d = phases["serial"], phases["distributed"]
        pair_rows.append({"pair": i + 1, "order": phases["order"], "serial_s": s["wall_s"], "distributed_s": d["wall_s"],
                          "speedup": s["wall_s"] / d["wall_s"],
                          "per_task_overhead_share": d["overhead"]["per_task_overhead_share"],
                          "task_time_ratio_distributed_over_serial": mean_task(d["records"]) / mean_task(s["records"]),
                          "overhead": d["overhead"], "cluster_start_s": d["cluster_start_s"],
                          "task_times": task_time_comparison(s["records"], d["records"]),
                          "cpu_during": {"serial": s["cpu"], "distributed": d["cpu"]},
                          "load_after": {"serial": s["load_after"], "distributed": d["load_after"]}})
    serial_s = _median([p["serial_s"] for p in pair_rows])
    dist_s = _median([p["distributed_s"] for p in pair_rows])
    overhead_share = _median([p["per_task_overhead_share"] for p in pair_rows])
    speedup = serial_s / dist_s
    rows = [{"mode": "serial (one process, sma-opt campaign --workers 0)", "wall_s": serial_s, "tasks": wires,
             "mean_task_s": _median([mean_task(p["serial"]["records"]) for p in measured]),
             "wall_s_per_pair": [round(p["serial_s"], 1) for p in pair_rows]},
            {"mode": f"dask LocalCluster, {workers} worker processes", "wall_s": dist_s, "tasks": wires,
             "mean_task_s": _median([mean_task(p["distributed"]["records"]) for p in measured]),
             "wall_s_per_pair": [round(p["distributed_s"], 1) for p in pair_rows]}]
    return BenchResult(
        name="campaign",
        ours_s=dist_s,
        baseline="the same campaign serially in one process (sma-opt campaign --workers 0, fresh Python process)",
        baseline_s=serial_s,
        agreement={"identical_results_share": identical / compared, "tasks_compared": float(len(reference)),
                   "stores_compared": float(stores), "max_true_tracking_difference_mm": worst},
        rows=rows,
        details={"wires": wires, "workers": workers, "task": TASK, "pairs": pair_rows,
                 "pair_speedups": [p["speedup"] for p in pair_rows],
                 "per_task_overhead_share": overhead_share,
                 "parallel_ceiling": ceiling,
                 "targets": TARGETS,
                 "meets_targets": {"speedup": speedup >= TARGETS["speedup_at_least"],
                                   "per_task_overhead": overhead_share <= TARGETS["per_task_overhead_share_at_most"]},
                 "load_averages": {"before": load_before,
                                   "note": "1, 5 and 15 minute load averages of the machine (2 cores, shared); after "
                                           "each phase in pairs[].load_after"},
                 "other_busy_processes": {"before": others_before, "after": others_after,
                                          "note": "other users' processes above 30 % of a core (1 s sample)"},
                 "cpu_during_note": "pairs[].cpu_during: busy CPU of the whole machine (psutil) minus ours (getrusage "
                                    "of this process and its reaped children), over cores x wall time: what other "
                                    "users' processes took from the 2 cores during each phase",
                 "stores": str(folder),
                 "note": f"headline times: medians over {pairs} pairs (order alternating); agreement: every store "
                         "against the first serial one; wall times include process or cluster start, imports and "
                         "cold caches; the overhead share is the workers' idle time between consecutive tasks over "
                         "the summed task time",
                 "machine": machine_info()},
    )
