"""Fit model constants to logged tests: direct collocation (Radau IIA) with Ipopt, Gauss-Newton uncertainty.

For every log, the states at its samples and at the collocation points of each sample interval
are decision variables; the collocation equations of the locked model
(:mod:`sma_opt.statespace.locked`, :class:`~sma_opt.statespace.radau.RadauProblem`) with the log's
inputs (linear between samples) are equality constraints; the objective is half the sum of squared
output residuals, each divided by the channel's noise level
(:attr:`FitSettings.noise`). The constants to fit enter as scaled variables ``z = theta /
theta_start`` (order one); the initial states are fitted too unless fixed. Exact first and second
derivatives come from CasADi; Ipopt solves.

The same discretisation, stepped interval by interval by the shared step kernel
(:mod:`sma_opt.statespace.step`, see :func:`forward`), initialises the fit, predicts logs and makes
synthetic data, so a noise-free synthetic log is reproduced exactly at the true constants.

``FitSettings(method="shooting")`` minimises the same cost by single shooting instead
(:mod:`sma_opt.identify.shooting`).

Uncertainty: at the optimum the states are eliminated through the constraints (implicit
function theorem on the sparse collocation Jacobian), giving the sensitivity ``J`` of the
weighted residuals to the constants (and initial states); the covariance is ``(J^T J)^-1``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import casadi as ca
import numpy as np

from sma_opt.identify.grains import fit_grains, predict_grains, separable
from sma_opt.identify.logs import LogError, LoggedTest
from sma_opt.identify.result import FitError, FitResult, assemble_result, default_bounds, scaled_bounds, standard_errors
from sma_opt.identify.verdict import attach_verdict
from sma_opt.model.rates import RateSmoothing
from sma_opt.parameters import ParameterSet, ParameterView
from sma_opt.statespace.locked import ModelError, model_class
from sma_opt.statespace.radau import RadauProblem
from sma_opt.statespace.step import StepFailure, StepKernel, integrate

#: Default noise levels (standard deviations) of the channels, SI (issue: resistance 0.05 ohm,
#: displacement 1 um, force 1 mN; strain of an extensometer 1e-4).
DEFAULT_NOISE = {"strain": 1e-4, "resistance_ohm": 0.05, "displacement_m": 1e-6, "force_N": 1e-3}


#: Newton tolerance of :func:`forward` (relative to the state scales; the step kernel's default is
#: 1e-10): a start trajectory then meets the collocation constraints to about 1e-12, as CasADi's newton
#: rootfinder left it before. Ipopt's path on a hard fit depends on its start at rounding level (the
#: five-constant noisy single-spring fit of tests/identify/test_fit.py: 114 to 241 iterations for
#: starts 1e-14 to 1e-12 apart, over 1000 for some), so this value was also checked on that test.
FORWARD_TOLERANCE = 1e-12


#: Fit methods of :class:`FitSettings`.
FIT_METHODS = ("collocation", "shooting", "grains", "auto")


@dataclass(frozen=True)
class FitSettings:
    """Settings of the fit.

    Attributes
    ----------
    degree : int
        Radau collocation points per sample interval (3: order 5).
    smoothing : RateSmoothing or None
        Rate ceiling used while fitting (default on: the collocation equations of the exact
        model are needlessly stiff; the smoothed model differs by under 0.01 % strain, see
        docs/model.md).
    noise : dict
        Standard deviation per output channel, SI.
    fit_initial_state : bool
        Fit each log's initial state (within bounds) or hold it at the model's guess.
    max_iter, tol : Ipopt settings.
    progress : bool
        Show a progress bar of Ipopt's iterations.
    broadening : tuple of float
        Continuation factors on the front width (see :func:`fit`); empty: none.
    estimate_start : bool
        Constant-stress logs at two or more stresses: start the transformation-stress line, its
        slope, the hysteresis width and eps_T from the logs' mid-stroke temperatures
        (:mod:`sma_opt.identify.initial`) instead of the given start values.
    method : str
        ``"auto"`` (default): ``"grains"`` where the model splits into independent
        sub-populations (a polycrystal under constant stress, :mod:`sma_opt.identify.grains`),
        else ``"collocation"``. ``"collocation"``: states at every sample and collocation point are variables,
        Ipopt with exact second derivatives. ``"shooting"``: the same discretisation stepped by a
        Newton solve per interval, exact sensitivities, scipy's trust-region least squares
        (:mod:`sma_opt.identify.shooting`); much faster for a few constants on a stable system.
        Both minimise the same cost.
    compile : bool
        Shooting only: compile the residual and its Jacobian to C (gcc, cached on disk by code
        hash; the first fit of a model structure pays the compile, seconds).
    expand : bool
        Expand the NLP to CasADi's scalar graph (faster per iteration for small models; large
        models may build faster without).
    global_samples, global_starts, seed : int
        With ``global_samples > 0``: evaluate the cost at that many Sobol points inside the
        bounds (forward simulations only) and run the local fit from the ``global_starts`` best;
        the best converged fit wins. The sharp transformation fronts of the single-crystal model
        make the cost landscape rough far from the optimum; this finds its basin.
    """

    degree: int = 3
    smoothing: RateSmoothing | None = field(default_factory=RateSmoothing)
    noise: dict = field(default_factory=lambda: dict(DEFAULT_NOISE))
    fit_initial_state: bool = True
    max_iter: int = 1000
    tol: float = 1e-9
    progress: bool = False
    broadening: tuple[float, ...] = ()
    global_samples: int = 0
    global_starts: int = 3
    seed: int = 0
    estimate_start: bool = False
    expand: bool = True
    method: str = "auto"
    compile: bool = True

    def __post_init__(self) -> None:
        if self.method not in FIT_METHODS:
            raise FitError(f"FitSettings.method must be one of {', '.join(FIT_METHODS)}, got '{self.method}'")
        if self.degree < 1 or self.degree > 9:
            raise FitError(f"FitSettings.degree must lie in [1, 9], got {self.degree}")
        if self.max_iter < 1:
            raise FitError(f"FitSettings.max_iter must be at least 1, got {self.max_iter}")


def forward(problem: RadauProblem, log: LoggedTest, theta_values: np.ndarray, x0: np.ndarray,
            with_interior: bool = False, progress: bool = False):
    """States at the log's samples from the Radau IIA discretisation, interval by interval.

    With ``with_interior=True`` also returns the states at the interior collocation points,
    ``(ns * (degree - 1), n - 1)``, the layout of the fit's variables.

    Each interval is one step of the shared kernel (:func:`sma_opt.statespace.step.integrate`,
    evaluated by CasADi's virtual machine: nothing to compile for a prediction); a failure raises
    FitError naming the log and the interval. ``progress``: a progress bar over the intervals.
    """
    kernel = StepKernel(problem, compile=False, tolerance=FORWARD_TOLERANCE)
    try:
        states, stages, _ = integrate(kernel, problem.model.input_matrix(log), log.time, np.asarray(theta_values, float),
                                      np.asarray(x0, dtype=float), progress=f"{log.name}: Radau steps" if progress else None)
    except StepFailure as exc:
        raise FitError(f"{log.path}: {exc}") from None
    return (states, stages[: problem.ns * (problem.degree - 1)]) if with_interior else states


def fit(logs: list[LoggedTest], system: str, start: ParameterSet, names: list[str],
        bounds: dict[str, tuple[float, float]] | None = None, settings: FitSettings | None = None) -> FitResult:
    """Fit the constants ``names`` (keys of ``start``) to ``logs`` with the ``system`` model.

    With ``settings.broadening`` (e.g. ``(16, 4)``) the fit first runs on models whose transformation
    fronts are broadened (the activation volume divided by each factor, widening the fronts by its
    square root), each stage starting from the previous result: a continuation that keeps the
    gradients informative when the model's sharp fronts fall between samples. The last stage
    always uses the model as given.
    """
    settings = settings or FitSettings()
    check_fit_request(logs, system, start, names, bounds)
    if settings.estimate_start:
        if system != "constant_stress":
            raise FitError("estimate_start works for constant_stress logs only")
        from sma_opt.identify.initial import estimated_start

        start, notes = estimated_start(logs, start, names, bounds)
        result = fit(logs, system, start, names, bounds, replace(settings, estimate_start=False))
        return replace(result, warnings=notes + list(result.warnings))
    if settings.global_samples > 0:
        return _fit_global(logs, system, start, names, bounds, settings)
    current = start
    for factor in settings.broadening:
        if "activation_volume" in names:
            break  # the fit moves the front width itself
        broadened = current.with_values(source="broadened for continuation",
                                        activation_volume=current["activation_volume"] / factor)
        staged = _fit_once(logs, system, broadened, names, bounds, settings)
        current = start.with_values(source="continuation", **staged.values)
    return _fit_once(logs, system, current, names, bounds, settings, original_start=start)


def sidecar_path(log: LoggedTest) -> str:
    """Where a log's metadata come from, for messages: its JSON sidecar, or the log itself (Flexinol .txt)."""
    sidecar = Path(log.path).with_suffix(".json")
    return str(sidecar) if sidecar.is_file() else log.path


def check_logs(logs: list[LoggedTest], system: str, params: ParameterSet) -> None:
    """Check that every log's metadata fit the model ``system``, before anything is built.

    The sidecar's ``system`` (if given) must be ``system``; its ``wire_diameter_m`` and ``wire_length_m``
    (if given, m) must be the set's wire (``2 wire_radius``, ``wire_length``) to within
    :data:`GEOMETRY_TOLERANCE`; its ``initial_state`` (if given) must have the length the model takes:
    ``[x+, x-]`` (2) or every sub-population's for ``constant_stress``, ``[x+, x-, T]`` per wire or the
    full state for the locked systems.

    Raises
    ------
    LogError
        Naming the sidecar (or log) and the field.
    """
    from sma_opt.systems import system_class

    cls = model_class(system)
    for log in logs:
        origin = sidecar_path(log)
        given = log.metadata.get("system")
        if given is not None and given != system:
            raise LogError(f"{origin}: metadata field 'system' is '{given}', but the {system} model was asked for "
                           f"(--system); fit or predict the log with its own system, or correct the sidecar")
        check_geometry(log.metadata, params, origin)
        model = cls(params, None, dict(log.metadata))
        if "initial_state" not in log.metadata:
            _check_model_metadata(model, log, origin)
            continue
        n_states = len(model.state_names)
        if system == "constant_stress":
            allowed = sorted({2, n_states})
            what = "[x+, x-]" + ("" if n_states == 2 else " or every sub-population's [x+, x-]")
        else:
            n_wires = system_class(cls.system_name).n_wires
            allowed = sorted({3 * n_wires, n_states})
            what = f"[x+, x-, T] per wire ({n_wires})" + ("" if n_states == 3 * n_wires else " or the full state")
        length = len(log.metadata["initial_state"])
        if length not in allowed:
            raise LogError(f"{origin}: metadata field 'initial_state' has {length} values; the {system} model takes "
                           f"{' or '.join(map(str, allowed))}: {what}")
        _check_model_metadata(model, log, origin)


def _check_model_metadata(model, log: LoggedTest, origin: str) -> None:
    """The model's own metadata check (:meth:`LockedModel.check_metadata`) as a LogError naming the sidecar, or the
    log and the sidecar it lacks."""
    try:
        model.check_metadata()
    except ModelError as exc:
        where = origin if origin != log.path else f"{log.path} (no sidecar {Path(log.path).with_suffix('.json').name})"
        raise LogError(f"{where}: {exc}") from None


#: Relative difference allowed between a sidecar's wire geometry and the parameter set's (a datasheet's rounding).
GEOMETRY_TOLERANCE = 0.01


def check_geometry(metadata: dict, params: ParameterSet, origin: str) -> None:
    """Raise LogError if the sidecar's ``wire_diameter_m`` or ``wire_length_m`` (m) is not the set's wire.

    A log of one wire fitted or predicted with another's set (a 150 um log with a 50 um template) would
    give wrong constants without a word; the geometry fields are optional, and checked only where given.
    """
    from sma_opt.identify.logs import LogError

    for name, key, factor in (("wire_diameter_m", "wire_radius", 2.0), ("wire_length_m", "wire_length", 1.0)):
        if name not in metadata or key not in params:
            continue
        expected = factor * params[key]
        if abs(metadata[name] - expected) > GEOMETRY_TOLERANCE * expected:
            raise LogError(f"{origin}: metadata field '{name}' = {metadata[name]:g} m, but the parameter set "
                           f"'{params.name}' has a wire of {expected:g} m ({key} = {params[key]:g} m): fit or predict "
                           "the log with its own wire's set, or correct the sidecar")


def check_fit_request(logs: list[LoggedTest], system: str, start: ParameterSet, names: list[str],
                      bounds: dict[str, tuple[float, float]] | None) -> None:
    """Check a fit's names, bounds and logs before anything is built (FitError or LogError naming the field)."""
    repeated = sorted({n for n in names if list(names).count(n) > 1})
    if repeated:
        raise FitError(f"fit names {', '.join(repeated)} more than once; name each constant once")
    for name in names:
        start.entry(name)  # UnknownParameterError with suggestions
    unfitted = sorted(set(bounds or {}) - set(names))
    if unfitted:
        raise FitError(f"bounds given for {', '.join(unfitted)}, which is not fitted ({', '.join(names) or 'nothing'} "
                       "is); bounds apply to fitted constants only")
    check_logs(logs, system, start)


def _fit_global(logs, system, start, names, bounds, settings) -> FitResult:
    """Sobol screening of the bounds by forward simulation, then local fits from the best points."""
    from dataclasses import replace

    from scipy.stats import qmc

    bounds = dict(bounds or {})
    spans = [bounds.get(n, default_bounds(n, start[n])) for n in names]
    sampler = qmc.Sobol(len(names), seed=settings.seed)
    points = qmc.scale(sampler.random(settings.global_samples), [lo for lo, _ in spans], [hi for _, hi in spans])
    scored = []
    for point in points:
        trial = start.with_values(source="global screening", **dict(zip(names, map(float, point))))
        try:
            cost = 0.0
            for log in logs:
                result = predict(log, system, trial, settings)
                for channel, rms in result["rms"][log.name].items():
                    cost += log.time.size * (rms / settings.noise.get(channel, 1.0)) ** 2
            scored.append((cost, trial))
        except FitError:
            continue
    if not scored:
        raise FitError("no screening point could be simulated; check the bounds")
    scored.sort(key=lambda item: item[0])
    local = replace(settings, global_samples=0)
    best, failures = None, []
    for _, trial in scored[: settings.global_starts]:
        try:
            result = _fit_once(logs, system, trial, names, bounds, local, original_start=start)
        except FitError as exc:
            failures.append(str(exc))
            continue
        if best is None or result.cost < best.cost:
            best = result
    if best is None:
        raise FitError("no local fit from the screened starts converged: " + "; ".join(failures))
    return best


def _fit_once(logs: list[LoggedTest], system: str, start: ParameterSet, names: list[str],
              bounds: dict[str, tuple[float, float]] | None, settings: FitSettings,
              original_start: ParameterSet | None = None) -> FitResult:
    if settings.method == "grains" or (settings.method == "auto" and separable(system, start)):
        if not separable(system, start):
            raise FitError("method 'grains' needs the constant_stress model and a polycrystal (transformation_stress_spread)")
        return fit_grains(logs, start, names, bounds, settings, original_start)
    if settings.method == "shooting":
        from sma_opt.identify.shooting import fit_shooting

        return fit_shooting(logs, system, start, names, bounds, settings, original_start)
    if not logs:
        raise FitError("fit needs at least one log")
    if not names:
        raise FitError("name at least one constant to fit")
    scales, lower, upper = scaled_bounds(start, names, bounds)
    lower, upper = list(lower), list(upper)
    theta = ca.SX.sym("theta", len(names))
    view = ParameterView(start, {n: theta[i] for i, n in enumerate(names)})
    cls = model_class(system)
    z_param = ca.MX.sym("z_param", len(names))
    theta_mx = z_param * scales
    variables, lbw, ubw, guess = [z_param], list(lower), list(upper), [1.0] * len(names)
    constraints, lbg, ubg = [], [], []
    residual_blocks, per_log = [], []
    for log in logs:
        model = cls(view, settings.smoothing, dict(log.metadata))
        problem = RadauProblem(model, theta, settings.degree)
        ns, d, n = problem.ns, settings.degree, log.time.size
        inputs = model.input_matrix(log)
        missing = [c for c in problem.channels if not log.has(c)]
        channels = [c for c in problem.channels if log.has(c)]
        if not channels:
            raise FitError(f"{log.path}: none of the {model.name} outputs ({', '.join(problem.channels)}) is in the log")
        x0 = model.initial_guess(log)
        start_values = np.array([start[nm] for nm in names])
        try:
            trajectory, interior = forward(problem, log, start_values, x0, with_interior=True)
        except FitError as exc:
            raise FitError(f"simulating with the start values failed: {exc}") from None
        scale = model.state_scale()
        lo_x, hi_x = model.state_bounds()
        x_samples = ca.MX.sym(f"x_{len(per_log)}", ns, n)
        x_inner = ca.MX.sym(f"xi_{len(per_log)}", ns * (d - 1), n - 1)
        variables += [ca.vec(x_samples), ca.vec(x_inner)]
        sample_lo = np.tile((lo_x / scale)[:, None], n)
        sample_hi = np.tile((hi_x / scale)[:, None], n)
        if not settings.fit_initial_state:
            sample_lo[:, 0] = sample_hi[:, 0] = x0 / scale
        lbw += list(sample_lo.ravel(order="F"))
        ubw += list(sample_hi.ravel(order="F"))
        guess += list((trajectory / scale[:, None]).ravel(order="F"))
        inner_guess = interior / np.tile(scale, d - 1)[:, None]
        # Interior Radau stages of a stiff step may overshoot [0, 1] (only the step's end value is
        # L-stable), so they are left unbounded.
        lbw += [-ca.inf] * (ns * (d - 1) * (n - 1))
        ubw += [ca.inf] * (ns * (d - 1) * (n - 1))
        guess += list(inner_guess.ravel(order="F"))
        xs = x_samples * np.tile(scale[:, None], (1, n))
        xi = x_inner * np.tile(np.tile(scale, d - 1)[:, None], (1, n - 1))
        steps = np.diff(log.time)
        mapped = problem.interval.map(n - 1)
        inner_blocks = ca.reshape(xi, ns, (d - 1) * (n - 1))
        res = mapped(xs[:, :-1], inner_blocks, xs[:, 1:], inputs[:, :-1], inputs[:, 1:], steps[None, :], ca.repmat(theta_mx, 1, n - 1))
        constraints.append(ca.vec(res))
        lbg += [0.0] * (ns * d * (n - 1))
        ubg += [0.0] * (ns * d * (n - 1))
        if ns >= 2:  # phase fractions at the start: x+ + x- <= 1
            constraints.append(xs[0, 0] + xs[1, 0])
            lbg.append(-ca.inf)
            ubg.append(1.0)
        outputs = problem.output.map(n)(xs, inputs, ca.repmat(theta_mx, 1, n))
        rows = [problem.channels.index(c) for c in channels]
        measured = np.vstack([log[c] for c in channels])
        sigma = np.array([settings.noise.get(c, 1.0) for c in channels])[:, None]
        weighted = (outputs[rows, :] - measured) / sigma
        residual_blocks.append(ca.vec(weighted))
        per_log.append({"log": log, "channels": channels, "missing": missing, "problem": problem, "n": n, "rows": rows,
                        "measured": measured, "sigma": sigma, "x_samples": x_samples, "scale": scale, "model": model})
    w = ca.vertcat(*variables)
    residual = ca.vertcat(*residual_blocks)
    g = ca.vertcat(*constraints)
    objective = 0.5 * ca.sumsqr(residual)
    # The start is a consistent trajectory: keep Ipopt from pushing it off (bound_push).
    options = {"ipopt": {"print_level": 0, "sb": "yes", "tol": settings.tol, "max_iter": settings.max_iter,
                         "constr_viol_tol": 1e-10, "bound_push": 1e-8, "bound_frac": 1e-8}, "print_time": False,
               "expand": settings.expand}
    bar = None
    if settings.progress:
        from tqdm import tqdm

        bar = tqdm(total=settings.max_iter, desc="fit (Ipopt iterations)", unit="it")
        options["iteration_callback"] = _ProgressCallback("fit_progress", w.numel(), g.numel(), bar)
    _check_finite(w, objective, g, np.array(guess))
    solver = ca.nlpsol("fit", "ipopt", {"x": w, "f": objective, "g": g}, options)
    begin = time.perf_counter()
    solution = solver(x0=guess, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    elapsed = time.perf_counter() - begin
    if bar is not None:
        bar.close()
    stats = solver.stats()
    if not stats["success"]:
        raise FitError(f"Ipopt did not converge: {stats['return_status']} after {stats['iter_count']} iterations "
                       "(try other start values, bounds, or fewer constants)")
    w_opt = np.array(solution["x"]).ravel()
    z_opt = w_opt[: len(names)]
    values = {n: float(z_opt[i] * scales[i]) for i, n in enumerate(names)}
    stderr, correlation, warnings = _uncertainty(w, residual, g, z_param, per_log, w_opt, names, scales, settings,
                                                 np.array(lower), np.array(upper), z_opt)
    residual_value = np.array(ca.Function("residual", [w], [residual])(w_opt)).ravel()
    result = assemble_result(per_log, residual_value, logs, names, values, stderr, correlation, warnings,
                             original_start or start, stats["return_status"], int(stats["iter_count"]),
                             float(solution["f"]), elapsed)
    return attach_verdict(result, settings.noise, np.array(lower) * scales, np.array(upper) * scales)


def _check_finite(w, objective, g, guess: np.ndarray) -> None:
    """Raise FitError if the NLP's values or first derivatives are not finite at the start."""
    lam = ca.MX.sym("lam", g.numel())
    lagrangian = objective + ca.dot(lam, g)
    checks = {"objective": objective, "constraints": g, "objective gradient": ca.gradient(objective, w),
              "constraint Jacobian": ca.jacobian(g, w)}
    for label, expression in checks.items():
        value = ca.Function("check", [w], [expression])(guess)
        values = value.nonzeros() if hasattr(value, "nonzeros") else np.array(value).ravel()
        if not np.all(np.isfinite(values)):
            raise FitError(f"the fit's {label} is not finite at the start point (a start value or log value out of range?)")
    hessian = ca.Function("check_hessian", [w, lam], [ca.hessian(lagrangian, w)[0]])(guess, np.ones(g.numel()))
    if not np.all(np.isfinite(hessian.nonzeros())):
        raise FitError("the fit's Hessian is not finite at the start point")


def _uncertainty(w, residual, g, z_param, per_log, w_opt, names, scales, settings, lower, upper, z_opt):
    """Gauss-Newton standard errors of the constants, states eliminated through the constraints."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    n_param = len(names)
    # Free "parameters" of the uncertainty: the constants and, if fitted, the initial states.
    q_index, fixed_index = list(range(n_param)), []
    offset = n_param
    for block in per_log:
        ns, n, d = block["problem"].ns, block["n"], block["problem"].degree
        (q_index if settings.fit_initial_state else fixed_index).extend(range(offset, offset + ns))
        offset += ns * n + ns * (d - 1) * (n - 1)
    q_index = np.array(q_index)
    all_index = np.arange(w.numel())
    s_index = np.setdiff1d(all_index, np.concatenate([q_index, np.array(fixed_index, dtype=int)]))
    jac_g = ca.Function("jac_g", [w], [ca.jacobian(g, w)])
    jac_r = ca.Function("jac_r", [w], [ca.jacobian(residual, w)])
    G = sp.csc_matrix(jac_g(w_opt).sparse())
    R = sp.csc_matrix(jac_r(w_opt).sparse())
    equality_rows = []
    row = 0
    for block in per_log:
        ns, n, d = block["problem"].ns, block["n"], block["problem"].degree
        count = ns * d * (n - 1)
        equality_rows += list(range(row, row + count))
        row += count + (1 if ns >= 2 else 0)
    G = G[equality_rows, :]
    G_s, G_q = G[:, s_index], G[:, q_index]
    try:
        ds_dq = -spla.spsolve(G_s.tocsc(), G_q.toarray())
    except RuntimeError as exc:  # pragma: no cover - singular collocation Jacobian
        raise FitError(f"the collocation Jacobian is singular at the optimum ({exc})") from None
    ds_dq = np.atleast_2d(ds_dq).reshape(len(s_index), len(q_index))
    J = R[:, q_index].toarray() + R[:, s_index] @ ds_dq
    return standard_errors(J, names, scales, z_opt, lower, upper)


class _ProgressCallback(ca.Callback):
    """Ipopt iteration callback that advances a tqdm bar and shows the objective."""

    def __init__(self, name, nx, ng, bar):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.bar = nx, ng, bar
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name in ("f",):
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.bar.update(1)
        self.bar.set_postfix(cost=f"{float(arg[1]):.4g}")
        return [0]


def predict(log: LoggedTest, system: str, params: ParameterSet, settings: FitSettings | None = None) -> dict:
    """Run ``params`` on the log's inputs (from its initial-state guess); RMS residual per channel."""
    settings = settings or FitSettings()
    check_logs([log], system, params)
    if separable(system, params) and settings.method in ("auto", "grains"):
        return predict_grains(log, params, settings)
    model = model_class(system)(params, settings.smoothing, dict(log.metadata))
    theta = ca.SX.sym("theta", 0)
    problem = RadauProblem(model, theta, settings.degree)
    states = forward(problem, log, np.zeros(0), model.initial_guess(log), progress=settings.progress)
    inputs = model.input_matrix(log)
    outputs = np.array(problem.output.map(log.time.size)(states, inputs, np.zeros((0, log.time.size))))
    channels = [c for c in problem.channels if log.has(c)]
    rms, signals = {}, {"time_s": log.time}
    for c in channels:
        model_values = outputs[problem.channels.index(c)]
        rms[c] = float(np.sqrt(np.mean((model_values - log[c]) ** 2)))
        signals[f"measured_{c}"] = log[c]
        signals[f"predicted_{c}"] = model_values
    return {"rms": {log.name: rms}, "signals": signals, "states": states}
