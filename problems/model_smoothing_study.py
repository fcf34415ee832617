"""Effect of the rate-ceiling smoothing on results and on stiffness: writes reports/model/.

Runs the same experiments with the exact rates and with ``RateSmoothing()``:

1. a wire under constant stress (hanging mass, 150 MPa) heated by a 0.1 Hz and a
   1 Hz triangle power wave (0 to 8 mW/mm, three cycles), the dissertation's
   standard input (2.1.2.6);
2. a slow isothermal strain-controlled load-unload cycle (superelastic).

and reports the largest differences in strain, temperature and resistance, the
largest Jacobian eigenvalue magnitude along the trajectory (the stiffness), and
the number of steps an explicit integrator (RK45) needs.

Run: ``python problems/model_smoothing_study.py`` (about a minute).
"""

from __future__ import annotations

import sys
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from sma_opt.atomic import write_json_atomic, write_text_atomic
from sma_opt.plotting.save import save_figure
from sma_opt.model.rates import RateSmoothing
from sma_opt.model.wire import WireModel
from sma_opt.parameters import load_parameters

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "model"
PARAMETER_SET = "furst2012_single_spring"
STRESS = 150e6  # Pa
PEAK_POWER_PER_LENGTH = 8.0  # W/m (0.008 W/mm)


def _functions(wire: WireModel):
    state, inputs = ca.SX.sym("state", 3), ca.SX.sym("inputs", 2)
    rhs = wire.rhs_stress_function
    jac = ca.Function("jac_state", [state, inputs], [ca.jacobian(rhs(state, inputs), state)])
    return rhs, jac


def triangle(t: float, frequency: float, peak: float) -> float:
    """Triangle wave from 0 to ``peak`` and back, period 1/frequency."""
    phase = (t * frequency) % 1.0
    return peak * (2 * phase if phase < 0.5 else 2 - 2 * phase)


def constant_stress_cycle(wire: WireModel, frequency: float, cycles: int = 3, method: str = "Radau"):
    rhs, jac = _functions(wire)
    p = wire.params
    peak = PEAK_POWER_PER_LENGTH * p["wire_length"]
    drive = lambda t: [STRESS, triangle(t, frequency, peak)]
    t_end = cycles / frequency
    options = dict(rtol=1e-7, atol=1e-9, max_step=0.01 / frequency)
    if method == "Radau":
        options["jac"] = lambda t, y: np.array(jac(y, drive(t)))
    sol = solve_ivp(lambda t, y: np.array(rhs(y, drive(t))).ravel(), (0, t_end), [1.0, 0.0, p["ambient_temperature"]],
                    method=method, dense_output=True, **options)
    if not sol.success:
        raise RuntimeError(sol.message)
    times = np.linspace(0, t_end, 3001)
    states = sol.sol(times)
    outputs = np.array(wire.outputs_function.map(times.size)(states, np.full(times.size, STRESS)))
    eig = max(np.max(np.abs(np.linalg.eigvals(np.array(jac(states[:, i], drive(t)))))) for i, t in enumerate(times[::10]))
    power = np.array([drive(t)[1] for t in times])
    return {"time": times, "power": power, "states": states, "strain": outputs[0], "resistance": outputs[1],
            "max_eigenvalue": float(eig), "nfev": int(sol.nfev), "steps": int(sol.t.size)}


def explicit_steps(wire: WireModel, frequency: float) -> int:
    """Steps RK45 takes for one cycle (max_step off): a direct measure of stiffness."""
    rhs, _ = _functions(wire)
    p = wire.params
    peak = PEAK_POWER_PER_LENGTH * p["wire_length"]
    sol = solve_ivp(lambda t, y: np.array(rhs(y, [STRESS, triangle(t, frequency, peak)])).ravel(), (0, 1 / frequency),
                    [1.0, 0.0, p["ambient_temperature"]], method="RK45", rtol=1e-6, atol=1e-9)
    return int(sol.t.size)


def isothermal_cycle(wire: WireModel, temperature: float):
    x, inputs = ca.SX.sym("x", 2), ca.SX.sym("u", 2)
    stress = wire.stress(inputs[0], x[0], x[1])
    rates = ca.vertcat(*wire.phase_rates(x[0], x[1], stress, inputs[1]))
    rhs = ca.Function("rhs", [x, inputs], [rates])
    jac = ca.Function("jac_x", [x, inputs], [ca.jacobian(rates, x)])
    stress_of = ca.Function("stress_of", [x, inputs], [stress])
    top, half = 1.5 * wire.params["transformation_strain"] + 0.01, 200.0
    drive = lambda t: [top * (t / half if t < half else 2 - t / half), temperature]
    sol = solve_ivp(lambda t, y: np.array(rhs(y, drive(t))).ravel(), (0, 2 * half), [0.0, 0.0], method="Radau",
                    jac=lambda t, y: np.array(jac(y, drive(t))), rtol=1e-8, atol=1e-10, dense_output=True, max_step=1.0)
    times = np.linspace(0, 2 * half, 2001)
    xs = sol.sol(times)
    strain = np.array([drive(t)[0] for t in times])
    stress_values = np.array([float(stress_of(xs[:, i], drive(t))) for i, t in enumerate(times)])
    return strain, stress_values


def main() -> int:
    params = load_parameters(PARAMETER_SET)
    exact, smooth = WireModel(params), WireModel(params, RateSmoothing())
    rows, runs = [], {}
    for frequency in (0.1, 1.0):
        e, s = constant_stress_cycle(exact, frequency), constant_stress_cycle(smooth, frequency)
        runs[frequency] = (e, s)
        stroke_e = e["strain"].max() - e["strain"].min()
        stroke_s = s["strain"].max() - s["strain"].min()
        rows.append({
            "experiment": f"constant stress 150 MPa, triangle power 0-8 mW/mm at {frequency:g} Hz",
            "max_abs_strain_diff_percent": float(np.max(np.abs(e["strain"] - s["strain"])) * 100),
            "stroke_exact_percent": float(stroke_e * 100),
            "stroke_smoothed_percent": float(stroke_s * 100),
            "max_abs_temperature_diff_K": float(np.max(np.abs(e["states"][2] - s["states"][2]))),
            "max_abs_resistance_diff_ohm": float(np.max(np.abs(e["resistance"] - s["resistance"]))),
            "max_jacobian_eigenvalue_exact_per_s": e["max_eigenvalue"],
            "max_jacobian_eigenvalue_smoothed_per_s": s["max_eigenvalue"],
            "rk45_steps_per_cycle_exact": explicit_steps(exact, frequency),
            "rk45_steps_per_cycle_smoothed": explicit_steps(smooth, frequency),
        })
    _, t_zero_m = exact.rate_constants.zero_stress_temperatures()
    iso = {}
    for temperature in (t_zero_m + 20, t_zero_m + 50):
        strain_e, stress_e = isothermal_cycle(exact, temperature)
        strain_s, stress_s = isothermal_cycle(smooth, temperature)
        iso[temperature] = (strain_e, stress_e, stress_s)
        rows.append({
            "experiment": f"isothermal strain cycle at {temperature:.1f} K, strain rate ~2e-4 /s",
            "max_abs_stress_diff_MPa": float(np.max(np.abs(stress_e - stress_s)) / 1e6),
        })

    REPORT_DIR.mkdir(parents=True, exist_ok=True)
    write_json_atomic({"parameter_set": PARAMETER_SET, "smoothing": vars(RateSmoothing()), "rows": rows},
                      REPORT_DIR / "smoothing.json")
    lines = ["# Rate smoothing: effect on results and stiffness", "",
             f"Parameter set `{PARAMETER_SET}`; smoothing `RateSmoothing(max_rate=500 1/s, sharpness=2)`.",
             "Regenerate with `python problems/model_smoothing_study.py`.", ""]
    for row in rows:
        lines.append(f"## {row['experiment']}")
        lines.extend(f"- {k}: {v:.4g}" for k, v in row.items() if k != "experiment")
        lines.append("")
    write_text_atomic("\n".join(lines), REPORT_DIR / "smoothing.md")
    _plot(runs, iso, REPORT_DIR / "smoothing.png")
    print("\n".join(lines))
    return 0


def _plot(runs, iso, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for ax, frequency in zip(axes[:2], sorted(runs)):
        e, s = runs[frequency]
        ax.plot(e["power"] * 1e3, e["strain"] * 100, label="exact rates")
        ax.plot(s["power"] * 1e3, s["strain"] * 100, "--", label="smoothed rates")
        ax.set(xlabel="power (mW)", ylabel="strain (%)", title=f"150 MPa, {frequency:g} Hz triangle power")
        ax.legend()
    for temperature, (strain, stress_e, stress_s) in iso.items():
        line, = axes[2].plot(strain * 100, stress_e / 1e6, label=f"exact, {temperature:.0f} K")
        axes[2].plot(strain * 100, stress_s / 1e6, "--", color=line.get_color(), label=f"smoothed, {temperature:.0f} K")
    axes[2].set(xlabel="strain (%)", ylabel="stress (MPa)", title="isothermal strain cycles")
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
