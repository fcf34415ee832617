"""``sma-opt bench simulate``: 100 s of the opposing pair, alternating 0.5 Hz, sampled at 1 kHz.

Ours: :func:`sma_opt.simulate.simulate` (CVODES, JIT-compiled right-hand side,
integrator built once and reused: the first call's build time is reported
separately). Baseline: scipy's ``solve_ivp`` on the same right-hand side and
exact Jacobian (compiled CasADi Functions called through buffers, the fastest
way to feed scipy), same tolerances, ``t_eval`` on the same 1 kHz grid; both
BDF (CVODES' own method) and Radau are timed, and the faster is the baseline.
The agreement figure is the largest difference in wire-1 strain.

The details also say where our time goes: CVODES' step and evaluation counts, and
what those rhs and Jacobian evaluations alone cost (each compiled Function timed in
a compiled loop); the rest is CVODES itself, CasADi's callbacks into it, and the
1 kHz output map.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from sma_opt.bench import BenchResult, machine_info, median_time
from sma_opt.codegen import BufferedFunction, compile_function
from sma_opt.parameters import load_parameters
from sma_opt.protocols import AlternatingActuation, PreStrain, PreTreatment, Protocol
from sma_opt.simulate import SimulationSettings, power_expressions, simulate
from sma_opt.systems import OpposingPair

PARAMETER_SET = "furst2012_opposing"
DURATION_S = 100.0
FREQUENCY_HZ = 0.5
AMPLITUDE_W = 0.35  # Table 10: 0.35 W at 0.5 Hz
SAMPLE_RATE_HZ = 1000.0
RTOL, ATOL = 1e-6, 1e-8
#: The result columns holding the pair's state, in the system's state order.
STATE_COLUMNS = ("x_plus_1", "x_minus_1", "temperature_K_1", "x_plus_2", "x_minus_2", "temperature_K_2")


def _prepared_state(system: OpposingPair) -> np.ndarray:
    """Both wires pre-treated and pre-strained to 3.33 % (2.1.3.4), released to zero force."""
    prep = simulate(system, None, Protocol((PreTreatment(0.3), PreStrain(0.0333))))
    return np.array([prep[n][-1] for n in STATE_COLUMNS])


def _scipy_problem(system: OpposingPair, start: np.ndarray):
    """The locked opposing pair under alternating power: (t, x) -> rhs and Jacobian (compiled, buffered),
    x -> wire-1 strain, and the symbolic (t, x) -> [rhs, Jacobian] Functions."""
    x, t = ca.SX.sym("x", 6), ca.SX.sym("t")
    stresses0 = system.stresses(ca.DM(start), "stress", 0.0, [])
    strains0 = system.strains(ca.DM(start), stresses0)
    lock = system.lock_values([float(e) for e in strains0], [float(s) for s in stresses0])
    stresses = system.stresses(x, "coupled", 0.0, lock)
    # the same waveform expression simulate() integrates
    (segment,) = AlternatingActuation(AMPLITUDE_W, FREQUENCY_HZ).segments(2)
    profile = segment.power
    powers = power_expressions(t, [*profile.constant_W, *profile.amplitude_W, profile.frequency_hz, profile.delay_s],
                                profile, 2)
    ode = system.rhs(x, stresses, powers)
    symbolic = (ca.Function("bench_rhs", [t, x], [ode]),
                ca.Function("bench_rhs_jacobian", [t, x], [ca.densify(ca.jacobian(ode, x))]))
    rhs, jac = (BufferedFunction(compile_function(f)) for f in symbolic)
    strain = ca.Function("bench_strain_1", [x], [system.strains(x, stresses)[0]])
    return rhs, jac, strain, symbolic


def _evaluation_floor(symbolic, times: np.ndarray, states: np.ndarray, counts: dict[str, int]) -> dict[str, float]:
    """What CVODES' rhs and Jacobian evaluations alone cost: each compiled Function timed in a compiled
    loop over ``states`` (no Python per call), times the counts the run made."""
    per_call = {}
    for name, function in zip(("rhs", "jacobian"), symbolic):
        looped = BufferedFunction(compile_function(function.map(f"{function.name()}_loop", "serial", times.size, [], [])))
        per_call[name] = median_time(lambda: looped(times, states), 7) / times.size
    floor = counts["rhs_evaluations"] * per_call["rhs"] + counts["jacobian_evaluations"] * per_call["jacobian"]
    return {"rhs_call_s": per_call["rhs"], "jacobian_call_s": per_call["jacobian"], "evaluations_s": floor}


def run(repeats: int = 5, baseline_repeats: int = 3, duration_s: float = DURATION_S) -> BenchResult:
    system = OpposingPair(load_parameters(PARAMETER_SET))
    start = _prepared_state(system)
    rounds = max(1, int(round(duration_s * FREQUENCY_HZ / 2)))
    duration_s = rounds * 2 / FREQUENCY_HZ
    protocol = Protocol((AlternatingActuation(AMPLITUDE_W, FREQUENCY_HZ, rounds),), "bench")
    settings = SimulationSettings(sample_rate_hz=SAMPLE_RATE_HZ, rtol=RTOL, atol=ATOL, jit=True)

    def ours():
        return simulate(system, None, protocol, initial_state=start, settings=settings)

    build_start = time.perf_counter()
    result = ours()  # builds and JIT-compiles the integrator once
    first_call_s = time.perf_counter() - build_start
    ours_s = median_time(ours, repeats, warmup=0)

    rhs, jac, strain, symbolic = _scipy_problem(system, start)
    grid = result.time
    work = result.solver_totals
    every = slice(None, None, 10)  # 10 001 states along the trajectory, so every branch of the model is visited
    floor = _evaluation_floor(symbolic, grid[every], np.array([result[n][every] for n in STATE_COLUMNS]), work)

    def scipy_run(method: str):
        return solve_ivp(lambda t, y: rhs(t, y)[0].ravel().copy(), (0.0, duration_s), start, method=method,
                         jac=lambda t, y: jac(t, y)[0].copy(), t_eval=grid, rtol=RTOL, atol=ATOL)

    baseline_times, differences, steps = {}, {}, {}
    for method in ("BDF", "Radau"):
        solution = scipy_run(method)
        if not solution.success:
            raise RuntimeError(f"scipy {method} failed: {solution.message}")
        strain_ref = np.array(strain.map(grid.size)(solution.y)).ravel()
        differences[method] = float(np.max(np.abs(result["strain_1"] - strain_ref)))
        steps[method] = int(solution.nfev)
        baseline_times[method] = median_time(lambda: scipy_run(method), baseline_repeats, warmup=0)
    best = min(baseline_times, key=baseline_times.get)
    stroke = float(result["strain_1"].max() - result["strain_1"].min())
    rows = [{"implementation": "sma-opt simulate (CVODES, JIT)", "median_s": ours_s, "max_strain_diff_vs_ours": 0.0}]
    rows += [{"implementation": f"scipy solve_ivp {m}", "median_s": baseline_times[m], "max_strain_diff_vs_ours": differences[m]}
             for m in baseline_times]
    return BenchResult(
        name="simulate",
        ours_s=ours_s,
        baseline=f"scipy solve_ivp {best}, same rhs and Jacobian (compiled), same tolerances",
        baseline_s=baseline_times[best],
        agreement={"max_strain_diff": differences[best], "max_strain_diff_bdf": differences["BDF"],
                   "max_strain_diff_radau": differences["Radau"]},
        rows=rows,
        details={
            "parameter_set": PARAMETER_SET,
            "protocol": str(protocol),
            "duration_s": duration_s,
            "sample_rate_hz": SAMPLE_RATE_HZ,
            "samples": int(grid.size),
            "rtol": RTOL,
            "atol": ATOL,
            "first_call_with_build_s": first_call_s,
            "stroke_strain_1": stroke,
            # where our time goes: CVODES' work, and what its rhs and Jacobian calls alone cost (the rest is
            # CVODES, CasADi's callbacks into it, and the 1 kHz output map)
            "cvodes": work,
            "evaluation_floor": floor,
            "ours_beyond_evaluations_s": ours_s - floor["evaluations_s"],
            "scipy_rhs_evaluations": steps,
            "targets": {"speedup_at_least": 20.0, "ours_s_at_most": 0.05},
            "machine": machine_info(),
        },
    )
