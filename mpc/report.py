"""Closed-loop reports in the layout of Tables 11 and 12: mapping and observer beside the dissertation's numbers.

:func:`single_spring_report`, :func:`opposing_report` and :func:`nozzle_report` run the scenarios of
:mod:`mpc.scenarios` with both estimators, write a markdown table, JSON numbers and figures
(tracking, measurement error, sensor diagram) into a report folder, and return the runs.
Used by ``problems/closed_loop_study.py`` and ``sma-opt bench closed-loop``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mpc.plant import SensorOptions

from mpc.nozzle_scenarios import nozzle_scenarios
from mpc.scenarios import TABLE_11, TABLE_12, TABLE_12_LASER, opposing_scenarios, single_spring_scenarios
from sma_opt.atomic import write_json_atomic, write_text_atomic
from sma_opt.plotting.save import save_figure

#: The sensor of the reported runs: resistance noise 0.01 ohm, fixed seed.
SENSOR = SensorOptions(noise_ohm=0.01, seed=0)
INTRO_SINGLE = ("The simulated 2.2.1 rig (150 MPa pre-stress, 400 Hz loop, resistance noise 0.01 ohm), calibrated by "
                "the automated procedure, PI with the calibrated power limits, fed (a) by the linear mapping of eq. "
                "2.44, the dissertation's scheme, and (b) by the EKF observer (sma_opt.sensing.observer). Each cell: "
                "the dissertation's hardware / ours with the mapping / ours with the observer.")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _tracking_figure(plt, panels, ylabel: str):
    """Set point and true displacement (top) and measurement error (bottom) of mapping and observer loops."""
    fig, axes = plt.subplots(2, len(panels), figsize=(4 * len(panels), 6), sharex="col", squeeze=False)
    for column, (title, m, o) in enumerate(panels):
        t = m.time_s - m.time_s[0]
        axes[0, column].plot(t, 1e3 * m.reference_m, "k--", lw=1, label="set point")
        axes[0, column].plot(t, 1e3 * m.true_m, label="true (mapping loop)")
        axes[0, column].plot(t, 1e3 * o.true_m, label="true (observer loop)")
        axes[0, column].set_title(title)
        axes[1, column].plot(t, 1e3 * (m.true_m - m.measured_m), label="mapping")
        axes[1, column].plot(t, 1e3 * (o.true_m - o.measured_m), label="observer")
        axes[1, column].set_xlabel("time (s)")
    axes[0, 0].set_ylabel(ylabel)
    axes[1, 0].set_ylabel("measurement error (mm)")
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=7)
    return fig


def single_spring_report(report_dir: Path, duration_s: float = 10.0, sensor: SensorOptions = SENSOR) -> dict:
    """Table 11's scenarios with both estimators; writes single_spring.{md,json} and figures; returns the runs."""
    plt = _pyplot()
    report_dir = Path(report_dir)
    runs = {kind: {s.name: s for s in single_spring_scenarios(duration_s, sensor, estimator=kind)}
            for kind in ("mapping", "observer")}
    lines = ["# Closed-loop control of the single SMA-spring (Table 11)", "", INTRO_SINGLE, "",
             "| set point | tracking error (mm RMS; text: eq. 2.45 against its own estimate; ours: true, set point - plant): text / mapping / observer | measurement error (mm RMS): text / "
             "mapping / observer | observer / mapping | compute per step, observer (us, median / p99) |",
             "|---|---|---|---|---|"]
    numbers = {}
    for name, (text_track, text_meas) in TABLE_11.items():
        m, o = runs["mapping"][name].result.metrics(), runs["observer"][name].result.metrics()
        numbers[name] = {"mapping": m, "observer": o, "text": {"estimate_tracking_rms_mm": text_track, "measurement_rms_mm": text_meas}}
        lines.append(f"| {name} | {text_track:.3f} / {m['true_tracking_rms_mm']:.3f} / {o['true_tracking_rms_mm']:.3f} "
                     f"| {text_meas:.3f} / {m['measurement_rms_mm']:.3f} / {o['measurement_rms_mm']:.4f} "
                     f"| {o['measurement_rms_mm'] / m['measurement_rms_mm']:.2f} "
                     f"| {o['compute_median_us']:.0f} / {o['compute_p99_us']:.0f} |")
    mapping = runs["mapping"]["0.2 Hz"].mapping
    lines += ["", f"Calibrated mapping: slope {mapping.slope_m_per_ohm * 1e3:.4f} mm/ohm, offset {mapping.offset_m * 1e3:.3f} mm, "
              f"power limits {mapping.power_min_W:.3f}-{mapping.power_max_W:.3f} W (text: 0.03-0.23 W), full scale "
              f"{mapping.full_scale_m * 1e3:.2f} mm (text: about 0.6 mm).", "",
              "Findings against the text: the tracking error grows with the set-point frequency and the mapping's "
              "measurement error stays nearly constant (tens of um, from the hysteresis of the resistance-strain "
              "curve), as in Table 11. The observer, on the plant's own constants, cuts the measurement error by an "
              "order of magnitude; the tracking error it leaves is the PI's lag.", "",
              "![tracking](single_spring_tracking.png)", "", "![sensor](single_spring_sensor.png)", ""]
    write_text_atomic("\n".join(lines), report_dir / "single_spring.md")
    write_json_atomic(numbers, report_dir / "single_spring.json")

    fig = _tracking_figure(plt, [(name, runs["mapping"][name].result, runs["observer"][name].result) for name in TABLE_11],
                           "displacement (mm)")
    save_figure(fig, report_dir / "single_spring_tracking.png")
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    m = runs["mapping"]["0.2 Hz"].result
    ax.plot(m.resistance_ohm, 1e3 * m.true_m, ".", ms=2, label="true (laser)")
    ax.plot(m.resistance_ohm, 1e3 * m.measured_m, "-", label="R-delta mapping")
    ax.set_xlabel("measured resistance (ohm)")
    ax.set_ylabel("displacement (mm)")
    ax.set_title("sensor diagram, 0.2 Hz (Fig. 115, right)")
    ax.legend()
    ax.grid(alpha=0.3)
    save_figure(fig, report_dir / "single_spring_sensor.png")
    return runs


def opposing_report(report_dir: Path, duration_s: float = 10.0, sensor: SensorOptions = SENSOR,
                    cases: tuple[str, ...] = ("pre-strain", "pre-stress")) -> dict:
    """Table 12's scenarios with both estimators; writes opposing.{md,json} and a figure; returns the runs."""
    plt = _pyplot()
    report_dir = Path(report_dir)
    runs = {(case, kind): {s.name: s for s in opposing_scenarios(case, duration_s, sensor, estimator=kind)}
            for case in cases for kind in ("mapping", "observer")}
    laser = {case: {s.name: s for s in opposing_scenarios(case, duration_s, sensor, feedback="laser")} for case in cases}
    lines = ["# Closed-loop control of the opposing pair (Table 12)", "",
             "Resistance-based feedback: each cell the dissertation's hardware / ours with the linear mapping / ours "
             "with the EKF observer. Laser feedback (the true displacement closes the loop, the mapping is judged): "
             "the hardware / ours. mm RMS over the last three quarters.", "",
             "| experiment | tracking error (text: eq. 2.45, against its estimate; ours: true) | measurement error | laser feedback: tracking | laser feedback: "
             "measurement | observer / mapping | compute per step, observer (us, median / p99) |",
             "|---|---|---|---|---|---|---|"]
    numbers = {}
    for (case, name), (text_track, text_meas) in TABLE_12.items():
        if case not in cases:
            continue
        m = runs[(case, "mapping")][f"{case}, {name}"].result.metrics()
        o = runs[(case, "observer")][f"{case}, {name}"].result.metrics()
        numbers[f"{case}, {name}"] = {"mapping": m, "observer": o,
                                     "text": {"estimate_tracking_rms_mm": text_track, "measurement_rms_mm": text_meas}}
        lz = laser[case][f"{case}, {name}"].result.metrics()
        laser_track, laser_meas = TABLE_12_LASER[(case, name)]
        numbers[f"{case}, {name}"]["laser"] = lz
        lines.append(f"| {case}, {name} | {text_track:.3f} / {m['true_tracking_rms_mm']:.3f} / {o['true_tracking_rms_mm']:.3f} "
                     f"| {text_meas:.3f} / {m['measurement_rms_mm']:.3f} / {o['measurement_rms_mm']:.4f} "
                     f"| {laser_track:.3f} / {lz['true_tracking_rms_mm']:.3f} | {laser_meas:.3f} / {lz['measurement_rms_mm']:.3f} "
                     f"| {o['measurement_rms_mm'] / m['measurement_rms_mm']:.2f} "
                     f"| {o['compute_median_us']:.0f} / {o['compute_p99_us']:.0f} |")
    lines += ["", "Findings against the text: the tracking error grows with frequency; with the laser closing the loop the "
              "sinusoids are tracked better than with the mapping (no switching bumps in the fed-back signal), as in "
              "Table 12, but our steps are tracked worse (the PID, tuned on the mapping's loop, overshoots on the "
              "clean signal), where the text's improve; the mapping's measurement error "
              "is larger than the single wire's (the opposing wire's varying force shifts each resistance-displacement "
              "line, 2.2.2.4) and roughly constant across set points. The observer follows both wires' states from the "
              "lock, through the calibration (at room temperature M+ and M- have one resistivity, so the split between "
              "them is only known by following it).", "",
              "Where ours differ: pre-stressed to 100 MPa, our model pair barely moves under the 0.25 W calibration "
              "cycles (the calibrated displacement ranges are "
              + ", ".join(f"{1e3 * (w.displacement_max_m - w.displacement_min_m):.3f} mm" for w in
                          runs[("pre-stress", "mapping")]["pre-stress, 0.2 Hz"].mapping.wires)
              if ("pre-stress", "mapping") in runs else "not run"
              + " for wires 1 and 2), so neither loop can follow +-0.4 mm and the tracking error is about the set "
              "point's RMS (0.28 mm) whatever the frequency; the observer's tiny error there only says it knows the "
              "junction is not moving. The text's wires did move (its characterisation found the pre-stressed pair "
              "weaker, not stuck): the model's opposing set is too stiff against itself at 100 MPa "
              "(reports/opposing/ shows the same small strokes).", "",
              "![tracking](opposing_tracking.png)", ""]
    write_text_atomic("\n".join(lines), report_dir / "opposing.md")
    write_json_atomic(numbers, report_dir / "opposing.json")
    shown = cases[0]
    fig = _tracking_figure(plt, [(f"{shown}, {name}", runs[(shown, "mapping")][f"{shown}, {name}"].result,
                                  runs[(shown, "observer")][f"{shown}, {name}"].result)
                                 for name in ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step")], "junction displacement (mm)")
    save_figure(fig, report_dir / "opposing_tracking.png")
    return runs


def nozzle_report(report_dir: Path, duration_s: float = 30.0, sensor: SensorOptions = SENSOR,
                  estimators: tuple[str, ...] = ("mapping", "coupled", "observer")) -> dict:
    """Fig. 148-149's runs (three-channel PI on the uncoupled mapping, the power-coupled mapping and the observer):
    writes nozzle.{md,json} and the x-y traces; returns the runs ``{estimator: {name: run}}``."""
    plt = _pyplot()
    report_dir = Path(report_dir)
    runs = nozzle_scenarios(duration_s, sensor, estimators=estimators)
    labels = {"mapping": "uncoupled mapping (Fig. 148)", "coupled": "power-coupled mapping (Fig. 149)",
              "observer": "EKF observer"}
    text = {"mapping": "measurement error up to 4 mm, small tracking error",
            "coupled": "measurement error below 2 mm, slightly larger tracking error", "observer": "-"}
    lines = ["# Closed-loop control of the nozzle joint (Fig. 148-149)", "",
             "The simulated 2.2.3 rig (pre-stressed 160 MPa, 400 Hz loop, resistance noise 0.01 ohm), calibrated by "
             "2.2.3.1's sensor mapping procedure (the camera is the true tip position) and its power-coupled procedure "
             "(eqs. 2.57-2.58: each other channel held at 0.25 and 0.5 of its upper limit), the frames of eqs. "
             "2.49-2.55 (corrected), and the three-channel PI (2.2.3.2), fed by the uncoupled mapping, the "
             "power-coupled mapping or the EKF observer on the nozzle model (run from the lock through the "
             "calibration). Errors are Euclidean distances of the tip, RMS over the last three quarters.", "",
             "| trajectory | estimator | true tracking error (mm RMS) | measurement error (mm RMS) | largest measurement "
             "error (mm) | compute per step (us, median / p99) | text |",
             "|---|---|---|---|---|---|---|"]
    numbers: dict = {}
    shapes = list(next(iter(runs.values())))
    for shape in shapes:
        for kind in runs:
            r = runs[kind][shape].result
            m = r.metrics()
            worst = float(np.max(np.linalg.norm(r.true_m - r.measured_m, axis=1))) * 1e3
            numbers.setdefault(shape, {})[kind] = {**m, "largest_measurement_error_mm": worst}
            lines.append(f"| {shape} | {labels[kind]} | {m['true_tracking_rms_mm']:.2f} | {m['measurement_rms_mm']:.3f} | "
                         f"{worst:.2f} | {m['compute_median_us']:.0f} / {m['compute_p99_us']:.0f} | {text[kind]} |")
    mapping = next(iter(next(iter(runs.values())).values())).mapping
    lines += ["", "Calibrated channels (slope mm/ohm, offset mm, power limits W; Table 13: slopes -2.0 to -2.3 mm/ohm): "
              + "; ".join(f"{c.slope_m_per_ohm * 1e3:.2f}, {c.offset_m * 1e3:.1f}, {c.power_min_W:.3f}-{c.power_max_W:.3f}"
                          for c in mapping.channels) + "."]
    if mapping.coupled:
        fmt = lambda a: "[" + "; ".join(" ".join(f"{v:6.2f}" for v in row) for row in a) + "]"  # noqa: E731
        lines += ["", f"Sensitivities (eq. 2.59-2.60 layout): S_k = {fmt(mapping.slope_sensitivity * 1e3)} mm/(ohm W) "
                  "(text: 0.28 to 1.04), S_delta = " + fmt(mapping.offset_sensitivity * 1e3) + " mm/W (text: 6.6 to 11.2)."]
    findings = ["Findings against the text: the uncoupled mapping's measurement error grows at the direction "
                "reversals (the resistance-deflection hysteresis), as in Fig. 148, but stays within about 2 mm where "
                "the text saw up to 4 mm."]
    if mapping.coupled:
        findings.append("The power-coupled mapping does not halve it here, unlike Fig. 149: our S_k comes out of the "
                        "opposite sign to the text's and S_delta about three times larger; at the wires' resistance "
                        "(about 27 ohm) the two terms nearly cancel, so the coupling moves each line little, and the "
                        "error left is the hysteresis, which the powers of the other channels do not describe.")
    if "observer" in runs:
        ratios = [numbers[shape]["observer"]["measurement_rms_mm"] / numbers[shape][kind]["measurement_rms_mm"]
                  for shape in shapes for kind in runs if kind != "observer"]
        findings.append(f"The observer follows the wires' phases through the hysteresis: its measurement error is "
                        f"{min(ratios):.3f}-{max(ratios):.3f} of the mappings' (target at most 0.5), at about "
                        f"{np.median([numbers[s]['observer']['compute_median_us'] for s in shapes]) / 1e3:.1f} ms per "
                        "step (the 400 Hz loop has 2.5 ms).")
    lines += ["", " ".join(findings), "",
              "![traces](nozzle_traces.png)", ""]
    write_text_atomic("\n".join(lines), report_dir / "nozzle.md")
    write_json_atomic(numbers, report_dir / "nozzle.json")
    fig, axes = plt.subplots(len(runs), len(shapes), figsize=(5.0 * len(shapes), 4.8 * len(runs)), squeeze=False)
    for row, kind in enumerate(runs):
        for column, shape in enumerate(shapes):
            ax, r = axes[row, column], runs[kind][shape].result
            ax.plot(1e3 * r.reference_m[:, 0], 1e3 * r.reference_m[:, 1], "k--", lw=1, label="command")
            ax.plot(1e3 * r.true_m[:, 0], 1e3 * r.true_m[:, 1], label="true (camera)")
            ax.plot(1e3 * r.measured_m[:, 0], 1e3 * r.measured_m[:, 1], lw=0.8, label="estimate")
            ax.set_aspect("equal")
            ax.set_title(f"{shape.split(', ')[-1]}: {labels[kind]}", fontsize=9)
            ax.set_xlabel("x (mm)")
            ax.set_ylabel("y (mm)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    save_figure(fig, report_dir / "nozzle_traces.png")
    return runs


#: Sensor non-idealities of the robustness runs (single SMA-spring, 1.0 Hz), each on top of SENSOR's noise.
SENSOR_CASES = {
    "noise 0.01 ohm": SENSOR,
    "quantised to 0.02 ohm": SensorOptions(noise_ohm=0.01, quantisation_ohm=0.02, seed=0),
    "2-step loop delay (5 ms)": SensorOptions(noise_ohm=0.01, delay_steps=2, seed=0),
    "contact resistance drifting 1 mohm/s": SensorOptions(noise_ohm=0.01, drift_ohm_per_s=1e-3, seed=0),
    "all of these": SensorOptions(noise_ohm=0.01, quantisation_ohm=0.02, delay_steps=2, drift_ohm_per_s=1e-3, seed=0),
}


def sensor_report(report_dir: Path, duration_s: float = 10.0, set_point: str = "1.0 Hz") -> dict:
    """The single SMA-spring at one set point with each of :data:`SENSOR_CASES`, mapping against observer.

    Writes sensor.{md,json}; returns ``{case: {"mapping": run, "observer": run}}``. The observer's
    noise model is left at its defaults (it is not told about the quantisation, the delay or the drift).
    """
    report_dir = Path(report_dir)
    runs = {case: {kind: single_spring_scenarios(duration_s, sensor, (set_point,), estimator=kind)[0]
                   for kind in ("mapping", "observer")} for case, sensor in SENSOR_CASES.items()}
    lines = [f"# Sensor non-idealities: single SMA-spring, {set_point} sinusoid", "",
             "The Table 11 rig and PI with the resistance reading degraded as named (the plant's sensor, "
             "mpc.plant.SensorOptions); the calibration runs on the degraded sensor too. The observer keeps its "
             "default noise model. mm RMS over the last three quarters.", "",
             "| sensor | true tracking: mapping / observer | measurement: mapping / observer | observer / mapping |",
             "|---|---|---|---|"]
    numbers = {}
    for case, pair in runs.items():
        m, o = pair["mapping"].result.metrics(), pair["observer"].result.metrics()
        numbers[case] = {"mapping": m, "observer": o}
        lines.append(f"| {case} | {m['true_tracking_rms_mm']:.3f} / {o['true_tracking_rms_mm']:.3f} | "
                     f"{m['measurement_rms_mm']:.4f} / {o['measurement_rms_mm']:.4f} | "
                     f"{o['measurement_rms_mm'] / m['measurement_rms_mm']:.2f} |")
    write_text_atomic("\n".join(lines) + "\n", report_dir / "sensor.md")
    write_json_atomic(numbers, report_dir / "sensor.json")
    return runs
