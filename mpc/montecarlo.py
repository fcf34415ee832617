"""Monte-Carlo closed-loop runs on a wire population: tuned PI/PID, RTI NMPC and converged NMPC, true errors.

Per system (``single_spring``, ``opposing`` pre-strained, ``nozzle``):

1. the nominal rig (the controller's constants) is calibrated once: its power limits and set points
   are the task every wire is given (the same limits for the PI/PID and both NMPCs: the opposing
   pair's ceiling is the NMPC's 0.35 W for the PID too, burst and ceiling alike);
2. each wire of :mod:`mpc.population` is built, its observer (nominal constants) started at the
   nominal lock and zeroed there, and the wire calibrated by the dissertation's procedure (its
   own linear mapping) with the observer running along; on every system (:data:`SELF_CALIBRATING`; the
   nozzle's since session 17) the cycling is recorded and followed by the observer's
   self-calibration (:func:`mpc.self_calibration.self_calibrate`: a hot hold, the fit of the wire's
   constants to powers and resistances alone, no laser), which gives the ``adaptive`` estimator
   and the per-wire RTI NMPC on the calibrated constants;
3. from the state after calibration each set point is run with every configuration of
   :data:`CONFIGS` (estimator, controller), the measured estimator plus controller time delaying
   the powers (``compute_delay``).

The PI/PID gains are searched (:mod:`mpc.tuning`) on training wires (another seed) for each
estimator separately, and reported on the test wires. Rows give the median and 90th percentile over
the test wires of the true tracking error and the measurement error, and the time per sample
pooled over the wires' samples.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from mpc.backoff import BACKOFF_SETTINGS, settings_changes
from mpc.calibration import calibrate_wire  # noqa: F401  (part of this module's interface)
from mpc.harness import ClosedLoopResult, run_closed_loop
from mpc.plant import Plant
from mpc.population import NOMINAL_SETS, Wire, build_plant, nominal_lock, wire_plant
from mpc.tuning import GainGrid, search_gains
from sma_opt.parameters import load_parameters

SCENARIOS = {"single_spring": ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"),
             "opposing": ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"),
             "nozzle": ("Mercedes star", "circle")}
#: (estimator, controller) of every row: the tuned PI/PID on the linear mapping, on the observer (nominal
#: constants) and on the self-calibrated observer (``adaptive``); the real-time-iteration NMPC on the observer
#: (nominal constants) and on the self-calibrated observer (the wire's calibrated constants); the converged NMPC on
#: the observer.
CONFIGS = (("mapping", "pid"), ("observer", "pid"), ("adaptive", "pid"), ("observer", "rti"), ("adaptive", "rti"),
           ("observer", "converged"))
ESTIMATORS = ("mapping", "observer", "adaptive")
#: Systems with the observer's self-calibration (the ``adaptive`` estimator): every system.
SELF_CALIBRATING = ("single_spring", "opposing", "nozzle")
#: Sinusoids run at least long enough that the RMS window (the last three quarters) holds one whole period.
WINDOW_PERIODS = 1.0
#: The opposing pair's power ceiling (W), the NMPC's and the tuned PID's.
OPPOSING_CEILING_W = 0.35
#: The documented gain grids (W/m, W/(m s), W s/m) of the full benchmark and of ``--quick``.
GRIDS = {"single_spring": GainGrid(kp=(1e3, 3e3, 1e4, 3e4), ki=(1e4, 3e4, 1e5, 3e5)),
         "opposing": GainGrid(kp=(600.0, 2000.0, 6000.0, 20000.0), ki=(2000.0, 6000.0, 20000.0), kd=(0.0, 10.0)),
         "nozzle": GainGrid(kp=(10.0, 30.0, 100.0, 300.0), ki=(100.0, 300.0, 1000.0))}
QUICK_GRIDS = {"single_spring": GainGrid(kp=(3e3, 1e4), ki=(3e4, 1e5)),
               "opposing": GainGrid(kp=(2000.0, 6000.0), ki=(6000.0,), kd=(0.0, 10.0)),
               "nozzle": GainGrid(kp=(30.0, 100.0), ki=(300.0,))}


@dataclass(frozen=True)
class MonteCarloSettings:
    """What to run (SI). ``calibration_cycles``: 0.1 Hz triangles per wire (the text: 5); ``duration_s`` per set
    point (the nozzle's three times as long); ``refine_evaluations``: the gain search's Nelder-Mead budget."""

    duration_s: float = 10.0
    calibration_cycles: int = 5
    tuning_scenarios: tuple[str, ...] | None = None  # default: all of the system's
    refine_evaluations: int = 20
    compute_delay: bool = True
    quick: bool = False

    def __post_init__(self) -> None:
        if not 1.0 <= self.duration_s <= 600.0:
            raise ValueError(f"MonteCarloSettings.duration_s must lie in [1, 600] s, got {self.duration_s}")
        if not (isinstance(self.calibration_cycles, int) and 2 <= self.calibration_cycles <= 10):
            raise ValueError(f"MonteCarloSettings.calibration_cycles must be an integer in [2, 10], got "
                             f"{self.calibration_cycles!r}")


@dataclass
class Rig:
    """One calibrated wire: the plant at its post-calibration state, its mapping, the observer that ran along."""

    system: str
    plant: Plant
    mapping: object
    observer: object
    start: tuple[np.ndarray, float]
    wire: Wire | None = None
    #: The self-calibrated observer and its :class:`~sma_opt.sensing.adaptive.ObserverCalibration` (None on a
    #: system without self-calibration).
    adaptive: object = None
    calibration: object = None
    _adaptive_rti: dict = field(default_factory=dict, repr=False)
    #: The plant's :meth:`~mpc.plant.Plant.snapshot` at ``start`` (None: only the state and time are restarted).
    snapshot: dict | None = None
    #: The self-calibration's :class:`~sma_opt.sensing.adaptive.CalibrationRecorder` (the cycling and the hot hold
    #: as the observer was given them), kept only when asked (:func:`prepare_rig`'s ``keep_recording``: a study
    #: that replays or refits it); None otherwise.
    recording: object = None

    def __post_init__(self) -> None:
        if self.snapshot is None and hasattr(self.plant, "snapshot"):
            self.snapshot = self.plant.snapshot()

    def restart(self) -> None:
        """Back to the start for the next run: the plant's state and time, and with :attr:`snapshot` its last powers
        and its sensor's noise generator and delay line too, so every configuration of a wire is run on the same
        sensor noise (paired comparisons) and a run does not depend on the runs before it."""
        if self.snapshot is not None:
            self.plant.restore(self.snapshot)
        self.plant.state, self.plant.time_s = self.start[0].copy(), self.start[1]

    def adaptive_rti(self, task: Task, changes: dict | None = None):
        """The RTI NMPC on this wire's calibrated constants (the fit's single crystal; it reads a polycrystalline
        observer's state collapsed to the crystal's, :meth:`mpc.nmpc.NonlinearMPC.attach`), its settings the system's defaults with ``changes``
        (:func:`nmpc_settings`); built (about 4 s of compile) on first use, once per ``changes``."""
        if self.calibration is None:
            raise ValueError(f"the {self.system} rig has no self-calibration (systems with one: "
                             f"{', '.join(SELF_CALIBRATING)})")
        key = settings_key(changes)
        if key not in self._adaptive_rti:
            from mpc.nmpc import NonlinearMPC

            self._adaptive_rti[key] = NonlinearMPC(self.calibration.params, self.system, nominal_lock(self.system),
                                                   list(task.limits), settings=nmpc_settings(self.system, changes))
        return self._adaptive_rti[key]


#: Where a run's set points come from (:attr:`Task.set_points`): ``"nominal"``, the nominal wire's calibration for
#: every wire; ``"wire"``, each test wire's own calibrated stroke (:func:`wire_task`; the single spring only: the
#: opposing pair's and the nozzle's set points are fixed positions, not shares of a stroke).
SET_POINT_RULES = ("nominal", "wire")
#: The single spring's sinusoid amplitude as a share of the calibrated full scale (about mid-stroke): the set points
#: span 15 % to 85 % of the stroke.
STROKE_AMPLITUDE_SHARE = 0.35


@dataclass(frozen=True)
class Task:
    """A system's task, from the nominal rig: power limits per wire (W) and set-point constants (m).

    ``set_points`` (:data:`SET_POINT_RULES`): ``"nominal"``, every wire is given these set points; ``"wire"``, each
    wire takes them from its own calibration as a user of the dissertation's per-wire calibration (2.2.1.1) would
    (:func:`wire_task`): with the nominal wire's, 11 of the single spring's 30 test wires were asked for more
    stroke than they have (reports/mpc/stroke_coverage.md)."""

    system: str
    limits: tuple[tuple[float, float], ...]
    centre_m: float = 0.0
    amplitude_m: float = 0.4e-3
    extras: dict = field(default_factory=dict)
    set_points: str = "nominal"

    def __post_init__(self) -> None:
        if self.set_points not in SET_POINT_RULES:
            raise ValueError(f"Task.set_points must be one of {', '.join(SET_POINT_RULES)}, got {self.set_points!r}")


def stroke_set_points(mapping) -> tuple[float, float]:
    """``(centre, amplitude)`` (m) of the single spring's set points on a wire calibrated to ``mapping`` (a
    :class:`~sma_opt.sensing.LinearMapping`): mid-stroke and :data:`STROKE_AMPLITUDE_SHARE` of its full scale."""
    return (0.5 * (mapping.displacement_min_m + mapping.displacement_max_m),
            STROKE_AMPLITUDE_SHARE * mapping.full_scale_m)


def wire_task(task: Task, rig: "Rig") -> Task:
    """The task a run on ``rig`` follows: with ``task.set_points == "wire"`` on a single-spring test wire, its set
    points from the wire's calibrated mapping (:func:`stroke_set_points`), the power limits the task's; otherwise
    (the nominal rule, another system, the nominal rig) ``task`` itself."""
    if task.set_points == "nominal" or task.system != "single_spring" or rig.wire is None:
        return task
    centre, amplitude = stroke_set_points(rig.mapping)
    return replace(task, centre_m=centre, amplitude_m=amplitude)


@lru_cache(maxsize=8)
def _fresh_observer(system: str, rate_hz: float):
    """The observer on the nominal constants at the nominal lock, before any reading: built (its Radau step generated,
    hashed and loaded from the compiled kernels' disk cache, about 0.08 s) once per process and rate; every rig
    takes a clone (the same start state, the compiled model shared)."""
    from sma_opt.sensing.observer import ResistanceObserver

    return ResistanceObserver(load_parameters(NOMINAL_SETS[system]), system, nominal_lock(system, rate_hz), rate_hz)


def _observer(system: str, plant: Plant):
    observer = _fresh_observer(system, plant.rate_hz).clone()
    observer.zero(plant.measure())  # the rig is at its lock: zero the offsets there
    return observer


@lru_cache(maxsize=8)
def nominal_task(system: str, cycles: int = 5) -> Task:
    """The task of ``system`` from its nominal rig's calibration (cached)."""
    plant = build_plant(system)
    mapping = calibrate_wire(system, plant, None, cycles)
    if system == "single_spring":
        return Task(system, ((mapping.power_min_W, mapping.power_max_W),), *stroke_set_points(mapping))
    if system == "opposing":
        return Task(system, tuple((lo, OPPOSING_CEILING_W) for lo in mapping.power_min_W))
    return Task(system, tuple((c.power_min_W, c.power_max_W) for c in mapping.channels), 0.0, 4e-3)


def prepare_rig(system: str, wire: Wire | None, cycles: int = 5, compiled: bool = True,
                self_calibrate: bool = False, keep_recording: bool = False) -> Rig:
    """Build the wire's plant (``None``: the nominal rig), start its observer at the nominal lock, calibrate.

    With ``self_calibrate`` (the benchmark's rigs), on a system of :data:`SELF_CALIBRATING`, the cycling is recorded and followed by the
    observer's self-calibration (:func:`mpc.self_calibration.self_calibrate`: the hot hold and rest, the fit, the
    replay), with the nominal observer running along; every run then starts after it.
    ``compiled``: the population's plants share one compiled integrator (:class:`mpc.plant.Plant`), 3x (single
    crystal) to 10x (polycrystal) faster per step after a compile once per process. ``keep_recording``: the rig keeps
    the self-calibration's recording (:attr:`Rig.recording`; off by default: a population's rigs need not carry it)."""
    plant = wire_plant(wire, compiled=compiled) if wire is not None else build_plant(system)
    observer = _observer(system, plant)
    if not (self_calibrate and system in SELF_CALIBRATING):
        mapping = calibrate_wire(system, plant, observer, cycles)
        return Rig(system, plant, mapping, observer, (plant.state.copy(), plant.time_s), wire)
    from mpc import self_calibration
    from sma_opt.sensing.adaptive import CalibrationRecorder

    recorder = CalibrationRecorder(plant.rate_hz, forward=observer)
    mapping = calibrate_wire(system, plant, recorder, cycles)
    calibration, adaptive = self_calibration.self_calibrate(system, plant, recorder,
                                                            load_parameters(NOMINAL_SETS[system]),
                                                            nominal_lock(system))
    return Rig(system, plant, mapping, observer, (plant.state.copy(), plant.time_s), wire, adaptive, calibration,
               recording=recorder if keep_recording else None)


def reference(task: Task, scenario: str, start_s: float) -> Callable[[float], object]:
    """The set point of ``scenario`` (Table 11 / 12 / Fig. 148 layouts; see :mod:`mpc.scenarios`)."""
    from mpc.nozzle_scenarios import circle, mercedes_star
    from mpc.scenarios import sinusoid, steps

    if scenario not in SCENARIOS[task.system]:
        raise ValueError(f"scenario of {task.system} must be one of {', '.join(SCENARIOS[task.system])}, got "
                         f"'{scenario}'")
    if task.system == "nozzle":
        return (mercedes_star(task.amplitude_m, 2.5, start_s) if scenario == "Mercedes star"
                else circle(task.amplitude_m, 10.0, start_s))
    c, a = task.centre_m, task.amplitude_m
    if scenario == "Step":
        return steps([c - a, c + 0.5 * a if task.system == "opposing" else c + 0.3 * a, c + a,
                      c - 0.5 * a if task.system == "opposing" else c - 0.3 * a], 1.25, start_s)
    return sinusoid(c, a, float(scenario.split()[0]), start_s)


def make_pid(task: Task, gains: tuple[float, float, float], rate_hz: float):
    """The system's PI/PID with ``gains`` (kp, ki, kd) within the task's limits (the NMPC's)."""
    from mpc.controllers import NozzlePI, OpposingPID, PIController

    kp, ki, kd = gains
    if task.system == "single_spring":
        (lo, hi), = task.limits
        return PIController(kp, ki, lo, hi, rate_hz)
    if task.system == "opposing":
        return OpposingPID(kp, ki, kd, tuple(lo for lo, _ in task.limits), rate_hz, ceiling_W=OPPOSING_CEILING_W,
                           burst_W=OPPOSING_CEILING_W)
    return NozzlePI(kp, ki, task.limits, rate_hz)


def make_estimator(rig: Rig, estimator: str):
    """A fresh estimator for one run: the wire's own linear mapping, or a copy of the observer after calibration."""
    from sma_opt.sensing import NozzleMapping, OpposingMapping

    if estimator == "observer":
        return rig.observer.clone()
    if estimator == "adaptive":
        if rig.adaptive is None:
            raise ValueError(f"the {rig.system} rig has no self-calibrated observer (systems with one: "
                             f"{', '.join(SELF_CALIBRATING)})")
        return rig.adaptive.clone()
    if estimator != "mapping":
        raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}, got '{estimator}'")
    if rig.system == "single_spring":
        mapping = rig.mapping
        return lambda readings, powers: float(mapping(readings[0]))
    if rig.system == "opposing":
        return OpposingMapping(*rig.mapping.wires)
    return NozzleMapping(rig.mapping.channels)


def _position(system: str):
    if system != "nozzle":
        return None
    return lambda p: np.array([p.truth()["tip_x_m"], p.truth()["tip_y_m"]])


def run_duration(system: str, scenario: str, duration_s: float, whole_period: bool = False) -> float:
    """Seconds a run of ``scenario`` lasts: ``duration_s`` (the nozzle's three times as long); with ``whole_period``
    (the benchmark's runs) a sinusoid at least long enough that the last three quarters (the RMS window) hold
    :data:`WINDOW_PERIODS` of its periods."""
    if system == "nozzle":
        return 3.0 * duration_s
    if whole_period and scenario.endswith(" Hz"):
        return max(duration_s, WINDOW_PERIODS / float(scenario.split()[0]) / 0.75)
    return duration_s


def run_one(rig: Rig, task: Task, estimator: str, controller, scenario: str, duration_s: float,
            compute_delay: bool = True, whole_period: bool = False) -> ClosedLoopResult:
    """One closed-loop run of ``controller`` (a PI/PID or an MPC to attach) on the rig from its start, for
    :func:`run_duration` of ``duration_s`` (``whole_period``: a sinusoid's window holds a whole period)."""
    rig.restart()
    return _run_from_start(rig, task, make_estimator(rig, estimator), controller, scenario,
                           run_duration(rig.system, scenario, duration_s, whole_period), compute_delay)


def _run_from_start(rig: Rig, task: Task, estimate, controller, scenario: str, duration_s: float,
                    compute_delay: bool) -> ClosedLoopResult:
    """The closed loop of ``estimate`` and ``controller`` (attached to it if it is an MPC) on the restarted rig, within
    the task's limits, for ``duration_s``, towards the set points of :func:`wire_task`."""
    if hasattr(controller, "attach"):
        controller.attach(estimate)
    lo = min(lo for lo, _ in task.limits)
    hi = max(hi for _, hi in task.limits)
    set_point = reference(wire_task(task, rig), scenario, rig.start[1])
    return run_closed_loop(rig.plant, estimate, controller, set_point, duration_s, (lo, hi),
                           position=_position(rig.system), compute_delay=compute_delay)


def skip_reason(system: str, estimator: str, self_calibrate: bool = True) -> str | None:
    """Why (estimator) does not run on ``system`` (``self_calibrate`` false: a plan without the self-calibration),
    or None when it does."""
    if estimator == "adaptive" and system not in SELF_CALIBRATING:
        return f"no self-calibration of the observer on the {system} (built for {', '.join(SELF_CALIBRATING)})"
    if estimator == "adaptive" and not self_calibrate:
        return f"not in this plan (no self-calibration on the {system})"
    return None


#: The RTI NMPC's settings the benchmark may tune per estimator (:func:`tune_nmpc`): the tracking weight against
#: the power changes' (``power_change_scale_W``), the offset-free tracking (``tracking_integral_*``) and the
#: prediction grid's fine first intervals (``fine_interval*``; the number of intervals, the QP's size, and the
#: horizon's length stay) and the Gauss-Newton steps per sample (``iterations_per_sample``).
TUNABLE_NMPC_SETTINGS = ("power_change_scale_W", "power_weight", "position_scale_m", "tracking_integral_per_s",
                         "tracking_integral_max_m", "tracking_integral_band_m", "fine_intervals", "fine_interval_s",
                         "iterations_per_sample")


#: Every NMPC setting (the tuned ones, and the constraint back-offs of :mod:`mpc.backoff`, measured after the tuning) a benchmark run may change from the system's defaults.
NMPC_SETTING_CHANGES = TUNABLE_NMPC_SETTINGS + BACKOFF_SETTINGS


def nmpc_settings(system: str, changes: dict | None = None):
    """The system's default NMPC settings (:func:`mpc.nmpc.default_settings`) with ``changes`` (names of
    :data:`NMPC_SETTING_CHANGES` -> values, SI); a name outside them or a value out of range is a ValueError."""
    from dataclasses import replace

    from mpc.nmpc import default_settings

    changes = dict(changes or {})
    unknown = sorted(set(changes) - set(NMPC_SETTING_CHANGES))
    if unknown:
        raise ValueError(f"NMPC settings {unknown} cannot be changed; allowed: {', '.join(NMPC_SETTING_CHANGES)}")
    base = default_settings(system)
    cast = {}
    for name, value in changes.items():
        kind = type(getattr(base, name))
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                (kind is int and not float(value).is_integer()):
            raise ValueError(f"NMPC setting {name} must be {'a whole number' if kind is int else 'a number'}, "
                             f"got {value!r}")
        cast[name] = kind(value)
    return replace(base, **cast)


def controller_for(rig: Rig, task: Task, estimator: str, controller: str, gains: dict,
                   shared: Callable[..., object], nmpc_changes: dict | None = None):
    """The controller of one run: the PI/PID with the gains tuned for ``estimator``; the RTI NMPC on the nominal
    constants (``shared("rti", changes)``, one per system and settings) for the observer, on the wire's calibrated
    constants (:meth:`Rig.adaptive_rti`) for the self-calibrated observer, each with the settings tuned for its
    estimator (``nmpc_changes``: estimator -> settings changes, :func:`nmpc_settings`; none: the defaults); the
    converged NMPC (``shared("converged")``, default settings). ``shared(kind[, changes])`` is called only for the
    system's shared NMPCs (it may build them)."""
    if controller == "pid":
        return make_pid(task, tuple(gains[estimator]), rig.plant.rate_hz)
    changes = (nmpc_changes or {}).get(estimator) if controller == "rti" else None
    if controller == "rti" and estimator == "adaptive":
        return rig.adaptive_rti(task, changes)
    return shared(controller, changes) if changes else shared(controller)


def settings_key(changes: dict | None) -> tuple:
    """A hashable key of NMPC settings ``changes`` (the same for ``None`` and ``{}``: the defaults)."""
    return tuple(sorted((changes or {}).items()))


def shared_nmpcs(task: Task, built: dict | None = None) -> Callable[..., object]:
    """``shared(kind, changes=None)`` for :func:`controller_for`: the system's shared NMPCs from ``built`` (kind ->
    NMPC), an RTI on the nominal constants with settings ``changes`` built on first use and kept there, once per
    changes."""
    built = {} if built is None else built

    def shared(kind: str, changes: dict | None = None):
        if not changes and kind in built:
            return built[kind]
        key = (kind, settings_key(changes))
        if key not in built:
            if kind != "rti":
                raise ValueError(f"the shared '{kind}' NMPC was not built (only the RTI is built on demand)")
            built[key] = model_controllers(task, ("rti",), rti_changes=changes)["rti"]
        return built[key]

    return shared


def tune_nmpc(task: Task, rigs: list[Rig], estimator: str, candidates: list[dict], scenarios: tuple[str, ...],
              duration_s: float, compute_delay: bool = True, whole_period: bool = True) -> dict:
    """The RTI NMPC's settings on ``estimator`` ("observer": the NMPC on the nominal constants; "adaptive": on each
    wire's calibrated constants) minimising the true tracking error on ``rigs`` (training wires) over ``candidates``
    (each a dict of :func:`nmpc_settings` changes; ``{}`` is the defaults), as the PI/PID's gains are searched.

    The cost: per set point the mean true tracking error (mm RMS) over the rigs, then the geometric mean of those over
    the set points (mm; with one set point its mean). The geometric mean weighs a 20 % gain at 1 Hz as a 20 % gain at
    2 Hz, where an arithmetic mean would let the sinusoid with the larger errors decide alone, and it does not depend
    on the candidates' order. Returns ``{"changes", "cost", "cost_rule", "evaluations": [{"changes", "cost",
    "by_scenario": {set point: mean mm}}, ...]}`` (a candidate whose error is not finite on some set point costs
    +inf)."""
    if estimator not in ("observer", "adaptive"):
        raise ValueError(f"tune_nmpc estimator must be 'observer' or 'adaptive', got '{estimator}'")
    if not candidates:
        raise ValueError("tune_nmpc needs at least one candidate")
    if not scenarios:
        raise ValueError("tune_nmpc needs at least one set point")
    for changes in candidates:
        nmpc_settings(task.system, changes)  # a bad candidate fails before any run
    shared = shared_nmpcs(task)
    evaluations = []
    for changes in candidates:
        by_scenario = {}
        for scenario in scenarios:
            values = []
            for rig in rigs:
                control = controller_for(rig, task, estimator, "rti", {}, shared, {estimator: changes})
                values.append(run_one(rig, task, estimator, control, scenario, duration_s, compute_delay, whole_period)
                              .metrics()["true_tracking_rms_mm"])
            mean = float(np.mean(values))
            by_scenario[scenario] = mean if np.isfinite(mean) else float("inf")
        means = np.array(list(by_scenario.values()))
        with np.errstate(divide="ignore"):  # a zero mean error is a perfect score (log 0 = -inf, cost 0)
            cost = float(np.exp(np.mean(np.log(means)))) if np.all(np.isfinite(means)) else float("inf")
        evaluations.append({"changes": dict(changes), "by_scenario": by_scenario, "cost": cost})
    best = min(evaluations, key=lambda e: e["cost"])
    return {"changes": best["changes"], "cost": best["cost"], "evaluations": evaluations,
            "cost_rule": "geometric mean over the set points of the mean error (mm)" if len(scenarios) > 1
            else "mean error (mm)"}


def measure_backoff(task: Task, rigs: list[Rig], scenarios: tuple[str, ...], duration_s: float,
                    changes: dict | None = None, compute_delay: bool = True, whole_period: bool = True, say=None,
                    **options):
    """The constraint back-offs (:func:`mpc.backoff.measure_backoff`) with which the RTI NMPC on each rig's
    self-calibrated observer (:meth:`Rig.adaptive_rti`, settings ``changes`` besides the back-offs) keeps every rig's
    plant within the limits on ``scenarios``; a :class:`mpc.backoff.BackoffResult`. ``options``: that function's
    ``rounds``, ``margin_K``, ``margin_Pa``."""
    from mpc import backoff

    base = {k: v for k, v in (changes or {}).items() if k not in BACKOFF_SETTINGS}

    def run_round(backoffs: dict) -> list[dict]:
        merged = {**base, **settings_changes(backoffs)}
        return [run_one(rig, task, "adaptive", rig.adaptive_rti(task, merged), scenario, duration_s, compute_delay,
                        whole_period).metrics()
                for rig in rigs for scenario in scenarios]

    return backoff.measure_backoff(run_round, say=say, **options)


class PlantState:
    """Perfect state feedback for an NMPC on a plant that is its model: the plant's own state as the observer's
    ``x``, its true position as the estimate (the "perfectly known plant" of :func:`known_plant_run`)."""

    def __init__(self, plant: Plant, system: str) -> None:
        self.plant = plant
        self._position = _position(system) or (lambda p: p.truth()["displacement_m"] - p.origin_m)

    @property
    def x(self) -> np.ndarray:
        return self.plant.state

    def __call__(self, readings, powers):
        return self._position(self.plant)


def known_plant_run(system: str, scenario: str, duration_s: float, controller, cycles: int = 2,
                    rig: Rig | None = None) -> ClosedLoopResult:
    """``controller`` (an NMPC on the nominal constants) on the nominal rig, its own model, with the true state fed
    back and no computation delay: the reference of what an NMPC does on a perfectly known plant. The rig is
    prepared as every test wire (calibration cycling, self-calibration), so the run starts from the same protocol;
    ``rig``: one prepared so before (:func:`known_plant_rig`), for several runs."""
    rig = known_plant_rig(system, cycles) if rig is None else rig
    rig.restart()
    return _run_from_start(rig, nominal_task(system, cycles), PlantState(rig.plant, system), controller, scenario,
                           run_duration(system, scenario, duration_s, True), compute_delay=False)


def known_plant_rig(system: str, cycles: int = 2) -> Rig:
    """The nominal rig prepared as every test wire (:func:`known_plant_run`'s)."""
    return prepare_rig(system, None, cycles, self_calibrate=True)


def model_controllers(task: Task, kinds=("rti", "converged"), compile_nlp: bool = True,
                      rti_changes: dict | None = None, converged_changes: dict | None = None) -> dict:
    """The NMPCs on the nominal constants and lock, within the task's limits (built once per system); ``compile_nlp``:
    the converged NMPC's NLP compiled (else in CasADi's virtual machine); ``rti_changes`` and ``converged_changes``:
    each one's settings changes (:func:`nmpc_settings`; absent: the system's defaults)."""
    from mpc.converged import ConvergedMPC, system_settings
    from mpc.nmpc import NonlinearMPC

    params, meta = load_parameters(NOMINAL_SETS[task.system]), nominal_lock(task.system)
    out = {}
    if "rti" in kinds:
        out["rti"] = NonlinearMPC(params, task.system, meta, list(task.limits),
                                  settings=nmpc_settings(task.system, rti_changes))
    if "converged" in kinds:
        out["converged"] = ConvergedMPC(params, task.system, meta, list(task.limits),
                                        settings=nmpc_settings(task.system, converged_changes),
                                        solver=system_settings(task.system, compile=compile_nlp))
    return out


def tune(task: Task, rigs: list[Rig], estimator: str, grid: GainGrid, scenarios: tuple[str, ...], duration_s: float,
         refine_evaluations: int, compute_delay: bool = True, whole_period: bool = True, edge_steps: int = 0):
    """The gains minimising the mean true tracking error (mm RMS) of the PI/PID on ``rigs`` (training wires): the
    grid, ``edge_steps`` steps beyond its edges, then ``refine_evaluations`` of Nelder-Mead (:mod:`mpc.tuning`)."""
    def cost(gains):
        values = []
        for rig in rigs:
            for scenario in scenarios:
                pid = make_pid(task, gains, rig.plant.rate_hz)
                values.append(run_one(rig, task, estimator, pid, scenario, duration_s, compute_delay, whole_period)
                              .metrics()["true_tracking_rms_mm"])
        return float(np.mean(values))

    return search_gains(cost, grid, refine_evaluations, edge_steps=edge_steps)


def summarise(results: list[ClosedLoopResult]) -> dict:
    """Median and 90th percentile over the wires of the true tracking and measurement errors (mm RMS); the time
    per sample (estimator plus controller, ms) pooled over the wires' samples, against the control period."""
    metrics = [r.metrics() for r in results]
    compute = np.concatenate([r.compute_s for r in results])
    period = results[0].period_s

    def spread(key):
        values = np.array([m[key] for m in metrics])
        return {"median": float(np.median(values)), "p90": float(np.percentile(values, 90))}

    return {"true_tracking_rms_mm": spread("true_tracking_rms_mm"), "measurement_rms_mm": spread("measurement_rms_mm"),
            "estimate_tracking_rms_mm": spread("estimate_tracking_rms_mm"), "wires": len(results),
            # each wire's errors, in the wires' order (the same in every row of a system): per-wire ratios
            "per_wire": {k: [float(m[k]) for m in metrics] for k in ("true_tracking_rms_mm", "measurement_rms_mm",
                                                                     "peak_temperature_K", "peak_stress_MPa")
                         if all(k in m for m in metrics)},
            "step_ms": {"median": 1e3 * float(np.median(compute)), "p99": 1e3 * float(np.percentile(compute, 99)),
                        "max": 1e3 * float(np.max(compute))},
            "over_period_share": float(np.mean(compute > period)), "period_ms": 1e3 * period,
            "peak_power_W": float(max(m["peak_power_W"] for m in metrics)),
            "time_beyond_power_limit_s": float(max(m["time_beyond_power_limit_s"] for m in metrics)),
            # the plant's hottest wire and highest stress over every wire and sample (None if not recorded)
            **{key: float(max(m[key] for m in metrics)) if all(key in m for m in metrics) else None
               for key in ("peak_temperature_K", "peak_stress_MPa")}}


def settings_for(quick: bool) -> MonteCarloSettings:
    if quick:
        return MonteCarloSettings(duration_s=2.0, calibration_cycles=2, tuning_scenarios=("1.0 Hz",),
                                  refine_evaluations=0, quick=True)
    return MonteCarloSettings()


def with_duration(settings: MonteCarloSettings, duration_s: float) -> MonteCarloSettings:
    return replace(settings, duration_s=duration_s)
