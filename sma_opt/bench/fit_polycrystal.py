"""The polycrystal Flexinol case of ``sma-opt bench fit``: ours (grains) against scipy least_squares + solve_ivp.

Problem: the three measured Flexinol constant-stress thermal cycles (50, 100, 150 MPa) at the
pipeline's subsampling, the pipeline's constants (transformation line, slope, width, eps_T,
the sub-populations' spread, skew and tail; the activation volume held as there), its bounds and its T_L,
everything read from ``problems/flexinol_fit.py`` so the case cannot drift from the pipeline.
The model has :data:`GRAIN_COUNT` sub-populations (not the committed 32): 16 is the count at
which the constants were interior and determined when the case was set up (at 8 the tail ran to its
bound and correlated with the spread at 1.000), and it keeps the baseline's single fit to minutes.

Start: the committed fitted set (reports/identify/flexinol/flexinol_polycrystal.json, a 32
sub-population optimum) at 16 sub-populations, each fitted constant then moved by
:data:`PERTURBATION` (alternately up and down). The same start, bounds, scaling (scaled
constants ``q = theta / start``, ``x_scale="jac"``) and stopping tolerances on both sides.

Ours: :func:`sma_opt.identify.fit.fit` (method "auto" -> "grains": a log's sub-populations stepped
together by Radau IIA between the samples in a compiled batch kernel, exact Jacobian by forward
sensitivities through the converged steps, scipy's trust-region least squares). Its kernels are
compiled C, cached on disk: the first fit in a fresh cache (``details.ours_first_fit_cold_cache_s``,
timed with an empty :data:`sma_opt.codegen.CACHE_ENV` folder) pays the compile, the timed fits
(as a user's second run) do not; the baseline's compiled right-hand side is built before its
timing too.

Baseline, what a competent scipy user writes: ``least_squares`` (trf, same bounds, 2-point
finite differences, the step chosen from :data:`BASELINE_DIFF_STEPS` by a search recorded in
``details.baseline_diff_step_search``: the lowest final cost, then the fastest) whose residual function integrates, for every
test and every sub-population on its own (they decouple at a prescribed temperature, as ours
exploits), the sub-population's two-state ODE with ``solve_ivp`` (:data:`BASELINE_METHOD`, the
compiled exact state Jacobian, rtol :data:`BASELINE_RTOL`, atol :data:`BASELINE_ATOL`, the
temperature linear between samples as in ours, ``max_step`` the log's shortest sample interval) through the same
compiled CasADi right-hand side
and strain output (:class:`~sma_opt.identify.grains.SubPopulationModel`, compiled by
:mod:`sma_opt.codegen`), and returns the same weighted residuals ``(strain - measured) / noise``.
Why ``max_step``: without it the adaptive integrators step over a narrow sub-population's front
in a long quiet stretch and miss its transformation; at a fitted point LSODA then put the 150 MPa
cycle's cost at 1.9 times what Radau at rtol 1e-10 and our steps give, BDF the 50 MPa cycle's, and
the least-squares run followed those jumps. One sample interval per step at most also keeps every
step within one linear piece of the temperature. LSODA (ODEPACK's stiff BDF in Fortran) is chosen
because it is the fastest of solve_ivp's stiff methods on this problem: with ``survey=True`` the run times one residual evaluation with each of
BDF, Radau and LSODA and records it (``details.integrator_survey``), and also with scipy's older
``odeint`` (the same LSODA, stepping in Fortran rather than in solve_ivp's Python loop), which is
not solve_ivp but shows what that loop costs.

Agreement: the optima differ by the two discretisations of the same ODE (Radau IIA at the
samples against adaptive LSODA), so the figure is the largest difference in units of our
standard errors, with each optimum's cost in both models.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import casadi as ca
import numpy as np
from scipy.integrate import odeint, solve_ivp
from scipy.optimize import least_squares

from sma_opt.codegen import CACHE_ENV, BufferedFunction, compile_functions
from sma_opt.identify.fit import FitSettings, fit
from sma_opt.identify.grains import STEP_TOLERANCE, GrainProblem, SubPopulationModel, start_state_function
from sma_opt.identify.logs import LoggedTest
from sma_opt.identify.result import scaled_bounds
from sma_opt.model.polycrystal import DISTRIBUTION_KEYS, polycrystal_value, quadrature_nodes, stress_offsets
from sma_opt.parameters import ParameterSet, ParameterView, load_parameters
from sma_opt.progress import progress

PIPELINE = Path(__file__).resolve().parents[2] / "problems" / "flexinol_fit.py"
#: Sub-populations of the bench's model (see the module docstring for why 16).
GRAIN_COUNT = 16
#: Relative move of every fitted constant from the committed set, alternately up and down.
PERTURBATION = 0.05
BASELINE_METHOD, BASELINE_RTOL, BASELINE_ATOL = "LSODA", 1e-8, 1e-10
#: The baseline's finite-difference steps searched (relative, scipy's ``diff_step``): with residuals good to about
#: rtol 1e-8 the best 2-point step would be near its square root; measured, the lowest costs came at 1e-6, so the
#: search runs a decade past it.
BASELINE_DIFF_STEPS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)
#: Final costs within this relative margin count as equal in the search (then the fastest step is taken).
SEARCH_COST_TIE = 1e-7
#: Stopping tolerances of both least-squares runs (those of :func:`sma_opt.identify.grains.fit_grains`).
FTOL, XTOL = 1e-8, 1e-8
#: Integrators timed by the survey: solve_ivp's stiff methods, and odeint (the same LSODA, its loop in Fortran).
SURVEY_METHODS = ("BDF", "Radau", "LSODA", "odeint")


def load_pipeline() -> ModuleType:
    """``problems/flexinol_fit.py`` as a module (its data path, subsampling, constants and bounds)."""
    if not PIPELINE.is_file():
        raise FileNotFoundError(f"the polycrystal fit bench needs the Flexinol pipeline at {PIPELINE}")
    spec = importlib.util.spec_from_file_location("flexinol_fit", PIPELINE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not Path(module.DATA).is_dir():
        raise FileNotFoundError(f"the polycrystal fit bench needs the Flexinol data at {module.DATA}")
    return module


def perturbed_start(fitted: ParameterSet, names: list[str], count: int, perturbation: float) -> ParameterSet:
    """``fitted`` at ``count`` sub-populations, constant ``i`` of ``names`` times ``1 +- perturbation`` (+ for even i)."""
    if not 0 <= perturbation < 1:
        raise ValueError(f"perturbation must lie in [0, 1), got {perturbation}")
    moved = {n: fitted[n] * (1 + perturbation if i % 2 == 0 else 1 - perturbation) for i, n in enumerate(names)}
    return fitted.with_values(source=f"committed set, {count} sub-populations, {perturbation:g} off", grain_count=count,
                              **moved)


@contextlib.contextmanager
def _environment(name: str, value: str):
    """The environment variable ``name`` set to ``value`` inside the block, restored after."""
    before = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if before is None:
            del os.environ[name]
        else:
            os.environ[name] = before


def temperature_at(t: float, times: np.ndarray, temperature: np.ndarray) -> float:
    """The prescribed temperature (K) at time ``t`` (s): linear between the samples, as the fit's Radau steps take it."""
    return float(np.interp(t, times, temperature))


#: Radau IIA degree of ours between the samples: at the fit's default 3 the sharper fronts of the Flexinol set put
#: our optimum about 4 standard errors from the ODE's, at 5 one, at 7 within one (the tiny case of
#: tests/bench/test_fit_polycrystal_bench.py), so the bench compares converged with converged at 7.
OURS_DEGREE = 7


class ScipyPolycrystal:
    """Weighted strain residuals of constant-stress logs of a polycrystal by solve_ivp (the baseline).

    ``residuals(q)`` takes the scaled constants ``q = theta / scales`` of ``names`` (as
    :class:`~sma_opt.identify.grains.GrainProblem` does) and integrates every sub-population of
    every log on its own through compiled CasADi functions of the sub-population model.
    """

    def __init__(self, logs: list[LoggedTest], start: ParameterSet, names: list[str], scales: np.ndarray,
                 settings: FitSettings, method: str = BASELINE_METHOD) -> None:
        if method not in SURVEY_METHODS:
            raise ValueError(f"the baseline integrates with one of {', '.join(SURVEY_METHODS)}, not '{method}'")
        self.logs, self.names, self.scales, self.method = list(logs), list(names), np.asarray(scales, float), method
        self.crystal = [n for n in names if n not in DISTRIBUTION_KEYS and n != "transformation_stress_low"]
        own = ca.SX.sym("own", 1 + len(self.crystal))
        view = ParameterView(start, {"transformation_stress_low": own[0],
                                     **{n: own[1 + i] for i, n in enumerate(self.crystal)}})
        x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
        functions, self.x0 = [], []
        for i, log in enumerate(self.logs):
            model = SubPopulationModel(view, settings.smoothing, dict(log.metadata))
            rhs = model.rhs(x, u)
            functions += [ca.Function(f"bench_poly_rhs_{i}", [x, u, own], [rhs]),
                          ca.Function(f"bench_poly_jac_{i}", [x, u, own], [ca.densify(ca.jacobian(rhs, x))]),
                          ca.Function(f"bench_poly_strain_{i}", [x, u, own], [model.outputs(x, u)["strain"]])]
            self.x0.append(start_state_function(model, log, own))  # follows eps_T and the moduli, as in ours
        compiled = compile_functions(functions)
        self._rhs = [BufferedFunction(f) for f in compiled[0::3]]
        self._jac = [BufferedFunction(f) for f in compiled[1::3]]
        self._strain = [f.map(log.time.size) for f, log in zip(compiled[2::3], self.logs)]
        # the distribution and sigma_AL where not fitted: the start's (as GrainProblem takes them)
        self.fixed = {k: float(polycrystal_value(start, k)) for k in DISTRIBUTION_KEYS}
        self.fixed["transformation_stress_low"] = float(start["transformation_stress_low"])
        self.nodes, self.weights = quadrature_nodes(int(polycrystal_value(start, "grain_count")))
        self.noise = float(settings.noise.get("strain", 1.0))
        self.solves = 0

    def sub_population_constants(self, q: np.ndarray) -> np.ndarray:
        """Each sub-population's own constants ``[sigma_AL + d_k, crystal constants...]`` (a column per sub-population)."""
        theta = {**self.fixed, **dict(zip(self.names, np.asarray(q, float) * self.scales))}
        offsets = stress_offsets(self.nodes, *(theta[k] for k in DISTRIBUTION_KEYS))
        shared = [theta[n] for n in self.crystal]
        return np.array([[theta["transformation_stress_low"] + d, *shared] for d in offsets]).T

    def _start(self, i: int, c: np.ndarray) -> np.ndarray:
        return np.array(self.x0[i](c)).ravel()

    def integrate(self, i: int, c: np.ndarray) -> np.ndarray | None:
        """States ``(2, n)`` of one sub-population (constants ``c``) at the samples of log ``i``; None if it fails."""
        log = self.logs[i]
        times, path = log.time, log["temperature_K"]
        rhs, jac = self._rhs[i], self._jac[i]

        def f(t, y):
            return rhs(y, temperature_at(t, times, path), c)[0].ravel().copy()

        def dfdy(t, y):
            return jac(y, temperature_at(t, times, path), c)[0].copy()

        longest = float(np.min(np.diff(times)))  # see the module docstring: no step over a front
        if self.method == "odeint":  # for the survey only: LSODA without solve_ivp's per-step Python loop
            y, info = odeint(f, self._start(i, c), times, Dfun=dfdy, tfirst=True, rtol=BASELINE_RTOL, atol=BASELINE_ATOL,
                             mxstep=100000, hmax=longest, full_output=True)
            return y.T if info["message"] == "Integration successful." else None
        solution = solve_ivp(f, (times[0], times[-1]), self._start(i, c), method=self.method, t_eval=times, jac=dfdy,
                             rtol=BASELINE_RTOL, atol=BASELINE_ATOL, max_step=longest)
        return solution.y if solution.status == 0 else None

    def log_strain(self, i: int, constants: np.ndarray) -> np.ndarray | None:
        """Model strain at the samples of log ``i`` (weighted over the sub-populations); None if a solve fails."""
        log = self.logs[i]
        strain = np.zeros(log.time.size)
        for weight, c in zip(self.weights, constants.T):
            states = self.integrate(i, c)
            if states is None:
                return None
            strain += weight * np.array(self._strain[i](states, log["temperature_K"][None, :],
                                                        np.tile(c[:, None], log.time.size))).ravel()
        return strain

    def residuals(self, q: np.ndarray) -> np.ndarray:
        """``(strain - measured) / noise``, log by log, sample by sample; NaN where an integration fails."""
        self.solves += 1
        constants = self.sub_population_constants(q)
        blocks = []
        for i, log in enumerate(self.logs):
            strain = self.log_strain(i, constants)
            if strain is None:
                return np.full(sum(log.time.size for log in self.logs), np.nan)
            blocks.append((strain - log["strain"]) / self.noise)
        return np.concatenate(blocks)


def integrator_survey(baseline: ScipyPolycrystal, q: np.ndarray) -> dict[str, dict[str, float]]:
    """Wall time (s) of one residual evaluation at ``q`` with each of :data:`SURVEY_METHODS`, and its cost."""
    survey, chosen = {}, baseline.method
    try:
        for method in SURVEY_METHODS:
            baseline.method = method
            begin = time.perf_counter()
            r = baseline.residuals(q)
            survey[method] = {"residual_evaluation_s": time.perf_counter() - begin, "cost": 0.5 * float(r @ r)}
    finally:
        baseline.method = chosen
    return survey


def evaluation_costs(ours: GrainProblem, baseline: ScipyPolycrystal, q: np.ndarray) -> dict[str, float]:
    """Wall time (s) at ``q`` of ours' residuals, ours' exact Jacobian there (reusing the residuals' steps, as in a
    fit) and the baseline's residuals (one call each).

    Where the time goes: the baseline's finite differences cost ``1 + len(q)`` residual
    evaluations per Jacobian, ours one Jacobian evaluation.
    """
    timings = {}
    for label, function in (("ours_residuals", ours.residuals), ("ours_jacobian", ours.jacobian),
                            ("baseline_residuals", baseline.residuals)):
        begin = time.perf_counter()
        function(q)
        timings[label] = time.perf_counter() - begin
    return timings


def _cost(residual: np.ndarray) -> float:
    """Half the sum of squared weighted residuals (dimensionless)."""
    return 0.5 * float(np.sum(residual ** 2))


def _timed(function: Callable[[], Any], repeats: int) -> tuple[Any, float, list[float]]:
    """``function()`` called ``repeats`` times: its first result, the median wall time (s) and every time (s)."""
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}")
    first, times = None, []
    for i in progress(range(repeats), "timing", "call"):
        begin = time.perf_counter()
        value = function()
        times.append(time.perf_counter() - begin)
        first = value if i == 0 else first
    return first, statistics.median(times), times


def case_problem(every: int | None, count: int, names: list[str] | None, perturbation: float) -> dict:
    """The case's logs, start, constants and bounds, from the pipeline and the committed fitted set."""
    pipeline = load_pipeline()
    every = pipeline.EVERY if every is None else every
    names = list(pipeline.NAMES if names is None else names)
    unknown = [n for n in names if n not in pipeline.NAMES]
    if unknown or not names:
        raise ValueError(f"constants {unknown or names} are not among the pipeline's ({', '.join(pipeline.NAMES)})")
    fitted = load_parameters(pipeline.REPORT_DIR / "flexinol_polycrystal.json")
    return {"pipeline": pipeline, "every": every, "names": names, "logs": pipeline.logs_for(pipeline.STRESSES, every),
            "start": perturbed_start(fitted, names, count, perturbation), "bounds": {n: pipeline.BOUNDS[n] for n in names}}


def agreement_figures(result, reference, names: list[str], scales: np.ndarray, baseline: ScipyPolycrystal,
                      ours_model: GrainProblem) -> dict[str, float]:
    """Both optima compared: the largest difference in our standard errors, the costs, each in the other's model."""
    ours_values = np.array([result.values[n] for n in names])
    stderr = np.array([result.stderr[n] for n in names])
    baseline_values = reference.x * scales
    return {
        "max_diff_in_stderr": float(np.max(np.abs(ours_values - baseline_values) / stderr)),
        "max_relative_diff": float(np.max(np.abs(ours_values - baseline_values) / np.abs(baseline_values))),
        "cost_ours": float(result.cost),
        "cost_baseline": float(reference.cost),
        "cost_of_ours_in_baseline_model": _cost(baseline.residuals(ours_values / scales)),
        "cost_of_baseline_in_ours_model": _cost(ours_model.residuals(reference.x)),
    }


def run_case(repeats: int = 3, baseline_repeats: int = 1, every: int | None = None, count: int = GRAIN_COUNT,
             names: list[str] | None = None, perturbation: float = PERTURBATION, survey: bool = True,
             diff_steps: tuple[float, ...] = BASELINE_DIFF_STEPS) -> dict:
    """The polycrystal case as a dict (name, ours_s, baseline, baseline_s, speedup, agreement, rows, details).

    ``every`` (default: the pipeline's), ``count`` and ``names`` (default: the pipeline's constants)
    shrink the case for tests; ``repeats`` / ``baseline_repeats``: fits timed (medians, s, of all of
    them: ours has nothing to compile and caches nothing between fits, the baseline compiles once
    before its first fit).
    """
    load_before = os.getloadavg()
    case = case_problem(every, count, names, perturbation)
    pipeline, logs, start, names, bounds = case["pipeline"], case["logs"], case["start"], case["names"], case["bounds"]
    settings = FitSettings(max_iter=400, degree=OURS_DEGREE)
    with tempfile.TemporaryDirectory() as cache, _environment(CACHE_ENV, cache):
        begin = time.perf_counter()
        fit(logs, "constant_stress", start, names, bounds, settings)  # an empty cache: the kernels compile
        cold_s = time.perf_counter() - begin
        result, ours_s, ours_times = _timed(lambda: fit(logs, "constant_stress", start, names, bounds, settings),
                                            repeats)
        scales, lower, upper = scaled_bounds(start, names, bounds)
        ours_model = GrainProblem(logs, start, names, scales, settings)  # the fits' kernels, from this cache
    baseline = ScipyPolycrystal(logs, start, names, scales, settings)
    q0 = np.ones(len(names))
    surveyed = integrator_survey(baseline, q0) if survey else {}
    baseline.solves = 0

    def scipy_fit(diff_step: float):
        return least_squares(baseline.residuals, q0, bounds=(lower, upper), method="trf", x_scale="jac",
                             diff_step=diff_step, ftol=FTOL, xtol=XTOL, gtol=settings.tol, max_nfev=settings.max_iter)

    search, fits = [], {}
    # the baseline at its best: the step whose fit ends lowest (then the fastest)
    for diff_step in progress(diff_steps, "scipy baseline, per finite-difference step", "fit"):
        baseline.solves = 0
        begin = time.perf_counter()
        candidate = scipy_fit(diff_step)
        elapsed = time.perf_counter() - begin
        usable = candidate.status > 0 and bool(np.all(np.isfinite(candidate.fun)))
        fits[diff_step] = (candidate, elapsed)
        search.append({"diff_step": diff_step, "s": elapsed, "cost": float(candidate.cost) if usable else None,
                       "residual_evaluations": baseline.solves, "status": int(candidate.status),
                       "message": str(candidate.message)})
    usable = [row for row in search if row["cost"] is not None]
    if not usable:
        raise RuntimeError(f"the scipy polycrystal baseline did not converge at any diff_step of {diff_steps}")
    lowest = min(row["cost"] for row in usable)
    chosen = min((row for row in usable if row["cost"] <= lowest * (1 + SEARCH_COST_TIE)), key=lambda row: row["s"])
    diff_step = chosen["diff_step"]
    reference, first_s = fits[diff_step]
    solves = chosen["residual_evaluations"]
    baseline_times = [first_s] + [_timed(lambda: scipy_fit(diff_step), 1)[1] for _ in range(baseline_repeats - 1)]
    baseline_s = statistics.median(baseline_times)
    agreement = agreement_figures(result, reference, names, scales, baseline, ours_model)
    stderr = np.array([result.stderr[n] for n in names])
    ours_values, baseline_values = np.array([result.values[n] for n in names]), reference.x * scales
    rows = [{"case": "polycrystal", "implementation": "sma-opt fit, grains (Radau IIA per sub-population, exact Jacobian)",
             "median_s": ours_s, "cost": float(result.cost), "evaluations": int(result.iterations)},
            {"case": "polycrystal", "implementation": f"scipy least_squares + solve_ivp {BASELINE_METHOD}, finite differences",
             "median_s": baseline_s, "cost": float(reference.cost), "evaluations": int(reference.nfev)}]
    return {
        "name": "fit_polycrystal_flexinol",
        "ours_s": ours_s,
        "baseline": f"scipy least_squares (trf, 2-point finite differences, diff_step {diff_step:g} of "
                    f"{', '.join(f'{d:g}' for d in diff_steps)}: the lowest final cost) driving "
                    f"solve_ivp ({BASELINE_METHOD}, exact state Jacobian, rtol {BASELINE_RTOL:g}, atol {BASELINE_ATOL:g}) "
                    "per sub-population, same compiled right-hand side and strain, same weighted residuals",
        "baseline_s": baseline_s,
        "speedup": baseline_s / ours_s,
        "agreement": agreement,
        "rows": rows,
        "details": {
            "data": str(pipeline.DATA), "stresses_MPa": list(pipeline.STRESSES), "every": case["every"],
            "samples": [int(log.time.size) for log in logs], "grain_count": count, "constants": names,
            "bounds": bounds, "start": f"committed flexinol_polycrystal.json at {count} sub-populations, constants "
                                      f"alternately {perturbation:g} up and down",
            "start_values": {n: start[n] for n in names},
            "ours_values": dict(zip(names, ours_values.tolist())), "ours_stderr": dict(zip(names, stderr.tolist())),
            "baseline_values": dict(zip(names, baseline_values.tolist())),
            "diff_in_stderr": dict(zip(names, (np.abs(ours_values - baseline_values) / stderr).tolist())),
            "ours_warnings": list(result.warnings), "ours_evaluations": int(result.iterations),
            "ours_first_fit_cold_cache_s": cold_s, "speedup_with_ours_compile": baseline_s / cold_s,
            "repeats": repeats, "baseline_repeats": baseline_repeats, "ours_times_s": ours_times,
            "baseline_times_s": baseline_times, "baseline_residual_evaluations_per_fit": solves,
            "baseline_method": BASELINE_METHOD, "baseline_rtol": BASELINE_RTOL, "baseline_atol": BASELINE_ATOL,
            "baseline_diff_step": diff_step, "baseline_diff_step_search": search, "ftol": FTOL, "xtol": XTOL, "gtol": settings.tol,
            "ours_step_tolerance": STEP_TOLERANCE, "integrator_survey": surveyed,
            "evaluation_costs_at_start_s": evaluation_costs(ours_model, baseline, q0),
            "targets": {"speedup_at_least": 10.0},
            # the machine is shared: 1, 5 and 15 min load averages before and after the case
            "load_average_before": list(load_before), "load_average_after": list(os.getloadavg()),
        },
    }
