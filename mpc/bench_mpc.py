"""``sma-opt bench mpc``: NMPC time per step against do-mpc on the same problem, and the closed-loop tables.

Timing (same plant, same run): each system (single SMA-spring, opposing pair, nozzle) is warmed
up at constant mid-range powers, then controlled with state feedback on a sinusoidal set point,
first by our NMPC (real-time iteration, compiled QP data, daqp) for ``steps`` control steps, then
by the same optimal control problem in do-mpc (Ipopt to convergence, warm-started) for
``dompc_steps`` steps from the same start. Headline: the opposing pair's median time per control
step, ours against do-mpc's. Targets: ours at most 0.3 / 1 / 3 ms (single / opposing / nozzle),
do-mpc at least 10 times slower. Agreement: the RMS difference of the two controllers' tracking
errors over the common steps.

Closed loop (:mod:`mpc.scenarios`, resistance noise 0.01 ohm): the opposing pair's Table 12
set points (pre-strained, and pre-stressed to 100 MPa, where the model pair barely moves) and the
single SMA-spring's Table 11 set points with the dissertation's PID (PI) on its mapping and on the
observer, the linear MPC and the NMPC each on the mapping-fed EKF (the model corrected by the mapped
displacement: the dissertation's sensor alone) and on the observer, and on the pre-strained pair the
NMPC and the PID on a plant whose constants differ by 10 % (convection +10 %, specific heat -10 %,
spring stiffness +10 %) from the observer's and controller's; the nozzle's circle and Mercedes star
with the three-channel PI, the linear MPC and the NMPC, each on the uncoupled mapping (the MPCs
through the mapping-fed EKF) and on the observer. Target: NMPC tracking error at most a third
of the PID's at 1.0 and 2.0 Hz on the opposing pair, no power limit exceeded.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

from sma_opt.bench import BenchResult, machine_info

REPORT_DIR = Path("reports") / "mpc"
PERTURBATION = {"convection_coefficient": 1.1, "specific_heat": 0.9, "spring_stiffness": 1.1}


def _rig(system: str):
    """Plant, lock metadata, power limits, a warm-up power and a set point for the timing runs."""
    from mpc.plant import nozzle_plant, opposing_plant, single_spring_plant

    if system == "single_spring":
        plant = single_spring_plant()
        meta = {"stress_Pa": float(plant.truth()["stress_Pa"]), "initial_state": list(plant.state)}
        return plant, meta, [(0.06, 0.43)], np.array([0.3]), lambda t: -0.5e-3 + 0.3e-3 * np.sin(2 * np.pi * t)
    if system == "opposing":
        plant = opposing_plant()
        meta = {"stress_Pa": float(plant.truth()["stress_Pa_1"]), "initial_state": list(plant.state)}
        return plant, meta, [(0.05, 0.35)] * 2, np.array([0.14, 0.10]), lambda t: 0.4e-3 * np.sin(2 * np.pi * t)
    plant = nozzle_plant()
    meta = {"lock": list(plant.lock), "initial_state": list(plant.state)}
    return (plant, meta, [(0.0, 0.113)] * 3, np.array([0.06, 0.04, 0.04]),
            lambda t: 3e-3 * np.array([np.sin(2 * np.pi * 0.1 * t), np.cos(2 * np.pi * 0.1 * t)]))


def _state_feedback_run(plant, controller, reference, steps: int, start) -> tuple[np.ndarray, np.ndarray]:
    """Run ``controller(state, refs, t) -> powers`` on the plant from ``start``; per-step times and errors."""
    plant.state, plant.time_s = start[0].copy(), start[1]
    times, errors = np.empty(steps), np.empty(steps)
    t0 = plant.time_s
    for k in range(steps):
        t = plant.time_s - t0
        state = plant.state.copy()
        begin = time.perf_counter()
        powers = controller(state, t)
        times[k] = time.perf_counter() - begin
        truth = plant.truth()
        position = (np.array([truth["tip_x_m"], truth["tip_y_m"]]) if "tip_x_m" in truth
                    else truth["displacement_m"] - plant.origin_m)
        errors[k] = float(np.linalg.norm(np.atleast_1d(position - reference(t))))
        plant.step(powers)
    return times, errors


def timing_rows(steps: int = 400, dompc_steps: int = 60) -> list[dict]:
    from mpc.dompc_baseline import DoMpcController
    from mpc.nmpc import NonlinearMPC

    rows = []
    for system in ("single_spring", "opposing", "nozzle"):
        plant, meta, limits, warm, reference = _rig(system)
        for _ in range(int(2.0 * plant.rate_hz)):
            plant.step(warm)
        start = (plant.state.copy(), plant.time_s)
        ours = NonlinearMPC(plant.system.params, system, meta, limits)
        ours.reset(start[0], warm)
        ours.u_prev = warm.copy()

        def ours_step(state, t):
            ours.set_preview(lambda ahead: reference(t + ahead))
            return ours.control(state, reference(t))

        ours_times, ours_errors = _state_feedback_run(plant, ours_step, reference, steps, start)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            peer = DoMpcController(ours.data)
        from mpc.nmpc import _preview_references

        last = {"u": warm.copy()}

        def peer_step(state, t):
            refs = _preview_references(lambda ahead: reference(t + ahead), reference(t), ours.settings)
            last["u"] = peer.control(state, refs, last["u"])
            return np.clip(last["u"], ours.data.power_min, ours.data.power_max)

        peer_times, peer_errors = _state_feedback_run(plant, peer_step, reference, dompc_steps, start)
        n = min(steps, dompc_steps)
        rows.append({"system": system, "horizon": ours.settings.horizon, "interval_s": ours.settings.interval_s,
                     "qp_variables": ours.data.nu * ours.settings.horizon + 2,
                     "ours_median_ms": 1e3 * float(np.median(ours_times)),
                     "ours_p99_ms": 1e3 * float(np.percentile(ours_times, 99)),
                     "dompc_median_ms": 1e3 * float(np.median(peer_times[1:])),
                     "slower": float(np.median(peer_times[1:]) / np.median(ours_times)),
                     "ours_tracking_rms_mm": 1e3 * float(np.sqrt(np.mean(ours_errors[:n] ** 2))),
                     "dompc_tracking_rms_mm": 1e3 * float(np.sqrt(np.mean(peer_errors[:n] ** 2))),
                     "qp_failures": ours.failures,
                     "target_ms": {"single_spring": 0.3, "opposing": 1.0, "nozzle": 3.0}[system]})
    return rows


def closed_loop_tables(duration_s: float = 10.0, keep: dict | None = None) -> dict:
    """The closed-loop runs of the module docstring: ``{table: {row: metrics}}``.

    ``keep``, if given, receives the runs the figures need: ``{(table, set point, row): ClosedLoopResult}``.
    """
    keep = {} if keep is None else keep
    from mpc.nmpc import MpcError
    from mpc.nozzle_scenarios import nozzle_scenarios
    from mpc.plant import SensorOptions
    from mpc.scenarios import TABLE_11, TABLE_12, opposing_scenarios, single_spring_scenarios
    from sma_opt.parameters import load_parameters

    sensor = SensorOptions(noise_ohm=0.01, seed=0)
    nominal = load_parameters("furst2012_opposing")
    perturbed = nominal.with_values(**{k: nominal[k] * f for k, f in PERTURBATION.items()})
    opposing = {}
    runs = {"PID, mapping (the dissertation's scheme)": dict(estimator="mapping"),
            "PID, observer": dict(estimator="observer"),
            "linear MPC, mapping-fed EKF": dict(estimator="mapping", controller="lmpc"),
            "linear MPC, observer": dict(estimator="observer", controller="lmpc"),
            "NMPC, mapping-fed EKF": dict(estimator="mapping", controller="nmpc"),
            "NMPC, observer": dict(estimator="observer", controller="nmpc"),
            "NMPC, observer, plant constants 10 % off": dict(estimator="observer", controller="nmpc",
                                                            plant_params=perturbed, observer_params=nominal),
            "PID, mapping, plant constants 10 % off": dict(estimator="mapping", plant_params=perturbed)}
    for label, options in runs.items():
        options = {"scenarios": ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"), **options}
        for r in opposing_scenarios("pre-strain", duration_s, sensor, **options):
            opposing.setdefault(r.name, {})[label] = r.result.metrics()
            keep[("opposing", r.name, label)] = r.result
    for name in opposing:
        text = TABLE_12.get(tuple(name.split(", ")))
        opposing[name]["text (hardware PID)"] = {"estimate_tracking_rms_mm": text[0], "measurement_rms_mm": text[1]}
    # Pre-stressed to 100 MPa the model pair stays twinned (below its 155 MPa detwinning stress) and
    # barely moves (reports/opposing/README.md): the rows show what each controller makes of that.
    pre_stressed = {}
    for label, options in {"PID, mapping (the dissertation's scheme)": dict(estimator="mapping"),
                           "PID, observer": dict(estimator="observer"),
                           "linear MPC, observer": dict(estimator="observer", controller="lmpc"),
                           "NMPC, mapping-fed EKF": dict(estimator="mapping", controller="nmpc"),
                           "NMPC, observer": dict(estimator="observer", controller="nmpc")}.items():
        try:
            results = opposing_scenarios("pre-stress", duration_s, sensor, **options)
        except MpcError as error:  # the linear MPC finds no operating point where the pair transforms
            for point in ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"):
                pre_stressed.setdefault(f"pre-stress, {point}", {})[label] = {"error": str(error)}
            continue
        for r in results:
            pre_stressed.setdefault(r.name, {})[label] = r.result.metrics()
    for name in pre_stressed:
        text = TABLE_12.get(tuple(name.split(", ")))
        pre_stressed[name]["text (hardware PID)"] = {"estimate_tracking_rms_mm": text[0], "measurement_rms_mm": text[1]}
    single = {}
    for label, options in {"PI, mapping (the dissertation's scheme)": dict(estimator="mapping"),
                           "PI, observer": dict(estimator="observer"),
                           "linear MPC, mapping-fed EKF": dict(estimator="mapping", controller="lmpc"),
                           "linear MPC, observer": dict(estimator="observer", controller="lmpc"),
                           "NMPC, mapping-fed EKF": dict(estimator="mapping", controller="nmpc"),
                           "NMPC, observer": dict(estimator="observer", controller="nmpc")}.items():
        options = {"scenarios": ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"), **options}
        for r in single_spring_scenarios(duration_s, sensor, **options):
            single.setdefault(r.name, {})[label] = r.result.metrics()
    for name in single:
        single[name]["text (hardware PI)"] = dict(zip(("estimate_tracking_rms_mm", "measurement_rms_mm"), TABLE_11[name]))
    nozzle = {}
    both = ("mapping", "observer")
    for controller, kind, estimators, shapes in (("pid", "PI", both, ("Mercedes star", "circle")),
                                                 ("lmpc", "linear MPC", both, ("Mercedes star", "circle")),
                                                 ("nmpc", "NMPC", both, ("Mercedes star", "circle"))):
        result = nozzle_scenarios(3 * duration_s, sensor, shapes, estimators=estimators, controller=controller,
                                  calibration_cycles=3)
        for estimator, by_shape in result.items():
            feed = {"observer": "observer", "mapping": "mapping-fed EKF" if controller != "pid" else
                    "uncoupled mapping (the dissertation's scheme)"}[estimator]
            label = f"{kind}, {feed}"
            for name, r in by_shape.items():
                nozzle.setdefault(name, {})[label] = r.result.metrics()
                keep[("nozzle", name, label)] = r.result
    return {"opposing pair, pre-strained (Table 12)": opposing,
            "opposing pair, pre-stressed to 100 MPa (Table 12; the model pair barely moves)": pre_stressed,
            "single SMA-spring (Table 11)": single, "nozzle (Fig. 148)": nozzle}


def _figures(report_dir: Path, kept: dict) -> list[str]:
    """Tracking of the opposing pair (PID on its mapping against the NMPC) and the nozzle's x-y paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sma_opt.plotting.save import save_figure

    names = []
    shown = ["PID, mapping (the dissertation's scheme)", "linear MPC, observer", "NMPC, observer"]
    points = ["pre-strain, 1.0 Hz", "pre-strain, 2.0 Hz"]
    if all(("opposing", p, label) in kept for p in points for label in shown):
        fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex="col")
        for column, point in enumerate(points):
            first = kept[("opposing", point, shown[0])]
            t = first.time_s - first.time_s[0]
            axes[0, column].plot(t, 1e3 * first.reference_m, "k--", lw=1, label="set point")
            for label in shown:
                r = kept[("opposing", point, label)]
                axes[0, column].plot(t, 1e3 * r.true_m, lw=1, label=label)
                axes[1, column].plot(t, 1e3 * (r.reference_m - r.true_m), lw=0.8, label=label)
            axes[0, column].set_title(point)
            axes[1, column].set_xlabel("time (s)")
        axes[0, 0].set_ylabel("junction displacement (mm)")
        axes[1, 0].set_ylabel("set point - true (mm)")
        axes[0, 0].legend(fontsize=7)
        save_figure(fig, Path(report_dir) / "opposing_tracking.png")
        names.append("opposing_tracking.png")
    shapes = sorted({key[1] for key in kept if key[0] == "nozzle"})
    if shapes:
        fig, axes = plt.subplots(1, len(shapes), figsize=(5.5 * len(shapes), 5), squeeze=False)
        for ax, shape in zip(axes[0], shapes):
            for label in ("PI, observer", "NMPC, observer"):
                r = kept.get(("nozzle", shape, label))
                if r is not None:
                    ax.plot(1e3 * r.true_m[:, 0], 1e3 * r.true_m[:, 1], lw=1, label=label)
            ax.plot(1e3 * r.reference_m[:, 0], 1e3 * r.reference_m[:, 1], "k--", lw=1, label="command")
            ax.set_aspect("equal")
            ax.set_title(shape)
            ax.set_xlabel("x (mm)")
            ax.set_ylabel("y (mm)")
            ax.grid(alpha=0.3)
        axes[0, 0].legend(fontsize=8)
        save_figure(fig, Path(report_dir) / "nozzle_paths.png")
        names.append("nozzle_paths.png")
    return names


def _write_report(report_dir: Path, timing: list[dict], tables: dict, figures: list[str] = ()) -> None:
    from sma_opt.atomic import write_json_atomic, write_text_atomic

    lines = ["# Model predictive control of the wire systems", "",
             "Generated by `sma-opt bench mpc` (mpc/bench_mpc.py). mm RMS over the last three quarters; resistance "
             "noise 0.01 ohm; the observer is the EKF of sma_opt.sensing; the MPCs read its state, never the plant's.", "",
             "## Time per control step (state feedback, same plant, same run)", "",
             "| system | horizon x interval | QP variables | NMPC median / p99 (ms) | target (ms) | do-mpc median (ms) "
             "| do-mpc slower | tracking RMS, NMPC / do-mpc (mm) |", "|---|---|---|---|---|---|---|---|"]
    for r in timing:
        lines.append(f"| {r['system']} | {r['horizon']} x {1e3 * r['interval_s']:.0f} ms | {r['qp_variables']} | "
                     f"{r['ours_median_ms']:.3f} / {r['ours_p99_ms']:.3f} | {r['target_ms']} | {r['dompc_median_ms']:.1f} "
                     f"| {r['slower']:.0f}x | {r['ours_tracking_rms_mm']:.4f} / {r['dompc_tracking_rms_mm']:.4f} |")
    for title, table in tables.items():
        labels = []
        for row in table.values():
            labels += [k for k in row if k not in labels]
        lines += ["", f"## {title}", "", "Tracking error (mm RMS) / peak power (W) / time beyond a power limit (s); "
                  "controller time per step (us, median).", "",
                  "| set point | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
        for name, row in table.items():
            cells = []
            for label in labels:
                m = row.get(label)
                if m is None:
                    cells.append("-")
                elif "error" in m:
                    cells.append("no operating point")
                elif "peak_power_W" not in m:
                    cells.append(f"{m['estimate_tracking_rms_mm']:.3f} (eq. 2.45)")
                else:
                    cells.append(f"{m['true_tracking_rms_mm']:.3f} / {m['peak_power_W']:.3f} / "
                                 f"{m['time_beyond_power_limit_s']:.2f}; {m.get('controller_median_us', 0):.0f} us")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [""] + [f"![{name}]({name})" for name in figures]
    write_text_atomic("\n".join(lines) + "\n", Path(report_dir) / "mpc.md")
    write_json_atomic({"timing": timing, "closed_loop": tables}, Path(report_dir) / "mpc.json")


def run(repeats: int = 1, steps: int = 400, dompc_steps: int = 60, duration_s: float = 10.0,
        report_dir: str | Path = REPORT_DIR, closed_loop: bool = True) -> BenchResult:
    timing = timing_rows(steps, dompc_steps)
    kept: dict = {}
    tables = closed_loop_tables(duration_s, kept) if closed_loop else {}
    _write_report(Path(report_dir), timing, tables, _figures(Path(report_dir), kept))
    opposing = next(r for r in timing if r["system"] == "opposing")
    ratios, beyond = {}, 0.0
    if tables:
        table = tables["opposing pair, pre-strained (Table 12)"]
        for name in ("pre-strain, 1.0 Hz", "pre-strain, 2.0 Hz"):
            ratios[name] = (table[name]["NMPC, observer"]["true_tracking_rms_mm"]
                            / table[name]["PID, mapping (the dissertation's scheme)"]["true_tracking_rms_mm"])
            ratios[name + ", plant 10 % off"] = (table[name]["NMPC, observer, plant constants 10 % off"]["true_tracking_rms_mm"]
                                                 / table[name]["PID, mapping, plant constants 10 % off"]["true_tracking_rms_mm"])
        beyond = max(m.get("time_beyond_power_limit_s", 0.0) for t in tables.values() for row in t.values()
                     for m in row.values())
    return BenchResult(
        name="mpc",
        ours_s=opposing["ours_median_ms"] * 1e-3,
        baseline="do-mpc 5 (same OCP: Radau collocation degree 2, Ipopt to convergence, warm-started), opposing pair",
        baseline_s=opposing["dompc_median_ms"] * 1e-3,
        agreement={"opposing_tracking_rms_difference_mm": abs(opposing["ours_tracking_rms_mm"]
                                                              - opposing["dompc_tracking_rms_mm"]),
                   **{f"nmpc_over_pid_tracking, {k}": v for k, v in ratios.items()},
                   "max_time_beyond_power_limit_s": beyond},
        rows=timing,
        details={"targets": {"ms_per_step": {"single_spring": 0.3, "opposing": 1.0, "nozzle": 3.0},
                             "dompc_slower_at_least": 10, "nmpc_over_pid_tracking_at_most": 1 / 3},
                 "steps": steps, "dompc_steps": dompc_steps, "duration_s": duration_s,
                 "perturbation": PERTURBATION, "report": str(Path(report_dir) / "mpc.md"),
                 "machine": machine_info()},
    )
