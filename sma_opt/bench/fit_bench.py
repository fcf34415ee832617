"""``sma-opt bench fit``: two fits, ours against scipy single shooting (least_squares + solve_ivp).

Cases (both in the JSON's ``cases``; the headline at the top level is the single-spring case, kept
there so that the committed figures stay comparable with earlier runs):

1. ``fit_single_spring`` (below);
2. ``fit_polycrystal_flexinol``: the measured Flexinol constant-stress cycles fitted with a
   polycrystal of 16 sub-populations, ours (grains) against scipy least_squares driving solve_ivp
   per sub-population (:mod:`sma_opt.bench.fit_polycrystal`, whose docstring has the set-up). Its
   timings are medians of ``polycrystal_repeats`` fits of ours and ``polycrystal_baseline_repeats``
   of the baseline (3 and 1 by default: one baseline fit takes minutes).

Single spring. Problem: the 2.1.2.6 single SMA-spring log (150 MPa pre-stress, two 0.1 Hz triangles of
0-0.43 W, 10 Hz, :func:`sma_opt.identify.synthetic.single_spring_log`) with the issue's noise
(resistance 0.05 ohm, displacement 1 um, force 1 mN; fixed seed), five constants (h, eps_T,
rho_A, rho_M, hysteresis width) started 30 % off, initial state held, residuals weighted by the
noise levels.

Ours: :func:`sma_opt.identify.fit.fit` with ``method="shooting"`` (compiled Radau IIA steps,
exact sensitivities, scipy's trust-region least squares); its first call, which builds and
compiles the kernels, is reported separately. Also timed once for reference: the collocation
method (Ipopt). Baseline: scipy ``least_squares`` (same trust-region method and bounds, 2-point
finite differences) driving ``solve_ivp`` (BDF with the compiled exact state Jacobian, rtol
1e-8) through the same compiled right-hand side and outputs: classic single shooting.

Agreement: the two optima differ by the two discretisations of the same ODE (Radau IIA at the
samples against adaptive BDF), so the figure is the largest difference in units of our
standard errors, and the final cost of each.
"""

from __future__ import annotations

import os
import time

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from sma_opt.bench import BenchResult, machine_info, median_time
from sma_opt.bench.fit_polycrystal import run_case as polycrystal_case
from sma_opt.codegen import BufferedFunction, compile_function
from sma_opt.identify.fit import FitSettings, fit
from sma_opt.identify.result import scaled_bounds
from sma_opt.identify.synthetic import single_spring_log
from sma_opt.parameters import ParameterView, load_parameters
from sma_opt.statespace.locked import SingleSpringModel

PARAMETER_SET = "furst2012_single_spring"
NAMES = ["convection_coefficient", "transformation_strain", "resistivity_austenite", "resistivity_martensite",
         "hysteresis_width"]
NOISE = {"resistance_ohm": 0.05, "displacement_m": 1e-6, "force_N": 1e-3}
SEED = 4
BASELINE_RTOL, BASELINE_ATOL, BASELINE_DIFF_STEP = 1e-8, 1e-10, 1e-5


class ScipyShooting:
    """Weighted residuals of a log by solve_ivp, as a function of the scaled constants (the baseline)."""

    def __init__(self, log, start, names, settings: FitSettings) -> None:
        theta = ca.SX.sym("theta", len(names))
        view = ParameterView(start, {n: theta[i] for i, n in enumerate(names)})
        model = SingleSpringModel(view, settings.smoothing, dict(log.metadata))
        x, u = ca.SX.sym("x", 3), ca.SX.sym("u", 1)
        rhs = model.rhs(x, u)
        outputs = model.outputs(x, u)
        self.channels = list(model.output_columns)
        self._rhs = BufferedFunction(compile_function(ca.Function("bench_fit_rhs", [x, u, theta], [rhs])))
        self._jac = BufferedFunction(compile_function(
            ca.Function("bench_fit_jac", [x, u, theta], [ca.densify(ca.jacobian(rhs, x))])))
        self._out = ca.Function("bench_fit_out", [x, u, theta], [ca.vertcat(*[outputs[c] for c in self.channels])])
        self.time, self.power = log.time, log["power_W"]
        self.measured = np.vstack([log[c] for c in self.channels])
        self.sigma = np.array([settings.noise[c] for c in self.channels])[:, None]
        self.x0 = model.initial_guess(log)
        self.scales = np.array([start[n] for n in names])
        self.solves = 0

    def residuals(self, z: np.ndarray) -> np.ndarray:
        theta = z * self.scales
        self.solves += 1

        def f(t, y):
            return self._rhs(y, np.interp(t, self.time, self.power), theta)[0].ravel().copy()

        def jac(t, y):
            return self._jac(y, np.interp(t, self.time, self.power), theta)[0].copy()

        solution = solve_ivp(f, (self.time[0], self.time[-1]), self.x0, method="BDF", jac=jac, t_eval=self.time,
                             rtol=BASELINE_RTOL, atol=BASELINE_ATOL)
        if not solution.success:
            return np.full(self.measured.size, np.nan)
        y = np.array(self._out.map(self.time.size)(solution.y, self.power[None, :], np.tile(theta[:, None], self.time.size)))
        return ((y - self.measured) / self.sigma).T.ravel()


def run(repeats: int = 5, baseline_repeats: int = 3, collocation: bool = True, polycrystal: bool = True,
        polycrystal_repeats: int = 3, polycrystal_baseline_repeats: int = 1,
        polycrystal_options: dict | None = None) -> BenchResult:
    """Both cases; the single-spring case is the headline (``repeats``/``baseline_repeats`` are its timing repeats).

    ``polycrystal=False`` skips the polycrystal case; ``polycrystal_options`` go to
    :func:`sma_opt.bench.fit_polycrystal.run_case` (``every``, ``count``, ``names``, ``perturbation``,
    ``survey``: a smaller case for tests).
    """
    load_before = os.getloadavg()
    single = single_spring_case(repeats, baseline_repeats, collocation)
    cases = [_case_dict(single)]
    rows = [{"case": "single_spring", **row} for row in single.rows]
    if polycrystal:
        poly = polycrystal_case(polycrystal_repeats, polycrystal_baseline_repeats, **(polycrystal_options or {}))
        cases.append(poly)
        rows += poly["rows"]
    return BenchResult(name="fit", ours_s=single.ours_s, baseline=single.baseline, baseline_s=single.baseline_s,
                       agreement=single.agreement, rows=rows,
                       details={**single.details, "headline_case": cases[0]["name"],
                                # the machine is shared: 1, 5 and 15 min load averages before and after the run
                                "load_average_before": list(load_before), "load_average_after": list(os.getloadavg())},
                       cases=cases)


def _case_dict(result: BenchResult) -> dict:
    """One case's entry of ``cases`` (its rows stay in the benchmark's table)."""
    return {"name": result.name, "ours_s": result.ours_s, "baseline": result.baseline, "baseline_s": result.baseline_s,
            "speedup": result.speedup, "agreement": result.agreement, "details": result.details}


def single_spring_case(repeats: int = 5, baseline_repeats: int = 3, collocation: bool = True) -> BenchResult:
    """The synthetic single SMA-spring fit (see the module docstring), as its own BenchResult."""
    truth = load_parameters(PARAMETER_SET)
    log = single_spring_log(truth, NOISE, SEED)
    start = truth.with_values(**{n: truth[n] * (1.3 if i % 2 == 0 else 0.7) for i, n in enumerate(NAMES)})
    settings = FitSettings(fit_initial_state=False, method="shooting", noise=NOISE)

    def ours():
        return fit([log], "single_spring", start, NAMES, settings=settings)

    begin = time.perf_counter()
    result = ours()  # builds and compiles the kernels (cached on disk afterwards)
    first_call_s = time.perf_counter() - begin
    ours_s = median_time(ours, repeats, warmup=0)

    baseline = ScipyShooting(log, start, NAMES, settings)
    _, lower, upper = scaled_bounds(start, NAMES, None)

    def scipy_fit():
        return least_squares(baseline.residuals, np.ones(len(NAMES)), bounds=(lower, upper), method="trf",
                             x_scale="jac", diff_step=BASELINE_DIFF_STEP)

    reference = scipy_fit()
    solves = baseline.solves
    baseline_s = median_time(scipy_fit, baseline_repeats, warmup=0)
    if not reference.success:
        raise RuntimeError(f"the scipy baseline did not converge: {reference.message}")
    baseline_values = reference.x * baseline.scales
    ours_values = np.array([result.values[n] for n in NAMES])
    stderr = np.array([result.stderr[n] for n in NAMES])
    truth_values = np.array([truth[n] for n in NAMES])
    # each optimum in the other's model: both discretisations agree on where the minimum is
    ours_in_baseline_model = 0.5 * float(np.sum(baseline.residuals(ours_values / baseline.scales) ** 2))
    rows = [{"implementation": "sma-opt fit, shooting (compiled Radau IIA, exact sensitivities)", "median_s": ours_s,
             "cost": result.cost, "evaluations": result.iterations}]
    details = {}
    if collocation:
        begin = time.perf_counter()
        colloc = fit([log], "single_spring", start, NAMES, settings=FitSettings(fit_initial_state=False, noise=NOISE))
        colloc_s = time.perf_counter() - begin
        rows.append({"implementation": "sma-opt fit, collocation (Ipopt, one run)", "median_s": colloc_s,
                     "cost": colloc.cost, "evaluations": colloc.iterations})
        details["collocation_max_diff_in_stderr"] = float(np.max(np.abs(
            np.array([colloc.values[n] for n in NAMES]) - ours_values) / stderr))
    rows.append({"implementation": "scipy least_squares + solve_ivp BDF, finite differences", "median_s": baseline_s,
                 "cost": float(reference.cost), "evaluations": int(reference.nfev)})
    return BenchResult(
        name="fit_single_spring",
        ours_s=ours_s,
        baseline="scipy least_squares (trf, 2-point finite differences) driving solve_ivp (BDF, exact state "
                 "Jacobian, rtol 1e-8), same compiled right-hand side, same weighted residuals",
        baseline_s=baseline_s,
        agreement={
            "max_diff_in_stderr": float(np.max(np.abs(ours_values - baseline_values) / stderr)),
            "max_relative_diff": float(np.max(np.abs(ours_values - baseline_values) / np.abs(baseline_values))),
            "cost_ours": result.cost,
            "cost_baseline": float(reference.cost),
            "cost_of_ours_in_baseline_model": ours_in_baseline_model,
        },
        rows=rows,
        details={
            "parameter_set": PARAMETER_SET,
            "constants": NAMES,
            "start": "30 % off, alternately high and low",
            "noise": NOISE,
            "seed": SEED,
            "samples": int(log.time.size),
            "ours_values": dict(zip(NAMES, ours_values.tolist())),
            "ours_stderr": dict(zip(NAMES, stderr.tolist())),
            "baseline_values": dict(zip(NAMES, baseline_values.tolist())),
            "truth": dict(zip(NAMES, truth_values.tolist())),
            "truth_within_3_stderr": bool(np.all(np.abs(ours_values - truth_values) < 3 * stderr)),
            "first_call_with_build_s": first_call_s,
            "baseline_solves_per_fit": solves,
            "baseline_rtol": BASELINE_RTOL,
            "baseline_diff_step": BASELINE_DIFF_STEP,
            "targets": {"speedup_at_least": 10.0},
            "machine": machine_info(),
            **details,
        },
    )
