"""Campaign task types: one independent unit of work each, with a stable key and a JSON-ready result.

Every task is a frozen dataclass of JSON values (its fields are the campaign file's fields,
:mod:`sma_opt.campaign.spec`), validated when built; :meth:`Task.check` also resolves what it
names (parameter sets, presets, log files) so that a campaign fails before anything runs.
:meth:`Task.run` does the work in the worker and returns a dict of JSON values. Anything in the
result that depends on timing, not on the inputs (solve times, the closed loop's measured
computation time), goes under the result's ``"timing"`` entry; the rest is a deterministic
function of the task's fields (:func:`deterministic` strips the timing).

The key (:attr:`Task.key`) is the type and a hash of the task's canonical JSON: the same task gets
the same key in every run, on every machine, whatever the order of the campaign file; it names the
task's file in the store.

Task types (:data:`TASK_TYPES`):

``closed_loop``
    One closed-loop run of one wire of the :mod:`mpc.population` draw (or the nominal rig) per set
    point, through :mod:`mpc.montecarlo`'s public functions (the ``mpc`` package is loaded when the
    task runs, never when ``sma_opt`` is imported).
``mc_wire``
    One test wire of ``sma-opt bench mpc``'s Monte-Carlo: calibrated, then every run of the plan on it, in the
    serial benchmark's order (:mod:`mpc.mc_campaign`).
``simulate``
    A protocol on a parameter set (:func:`sma_opt.simulate.simulate`), summarised per column.
``fit``
    One fit of constants to logs (:func:`sma_opt.identify.fit.fit`).
``leave_one_out``
    One fold of a leave-one-out fit: the ``fit`` on every log but one, which it then predicts.
``design``
    One design solve (:func:`sma_opt.design.bat.solve_bat` or :func:`sma_opt.design.nozzle.solve_nozzle`),
    e.g. one point of a Pareto front or a grid.
``joint_sweep``
    A joint parameter study: bending and radius over one swept geometry value (:mod:`sma_opt.design.studies`).
``call``
    A function of a module or study script called with keyword arguments (JSON values), its return value the
    result: the units of work of a study that are its own functions (the Flexinol fit's five fits).
``probe``
    A diagnostic: returns a function of its value, optionally after sleeping, raising, recording its
    execution or killing its own worker process once (how the tests exercise the machinery; also a
    quick check of a new cluster).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import json
import math
import os
import signal
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from sma_opt.campaign.cache import worker_cached
from sma_opt.errors import SmaOptError


class CampaignError(SmaOptError, ValueError):
    """A campaign file or task that cannot run: unknown type or field, a value out of range, a missing file."""


class ProbeFailure(SmaOptError, RuntimeError):
    """The error a ``probe`` task with ``fail`` raises on purpose."""


def canonical_json(data: Any) -> str:
    """``data`` as compact JSON with sorted keys: equal data, equal text (the basis of the keys)."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars and arrays, tuples and paths turned into plain JSON values."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return jsonable(value.tolist())
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value)
    raise TypeError(f"cannot store a {type(value).__name__} in a campaign result")


def deterministic(result: dict[str, Any]) -> dict[str, Any]:
    """A task's result without its ``"timing"`` entry (what serial and distributed runs must agree on)."""
    return {k: v for k, v in result.items() if k != "timing"}


def _check_int(name: str, value: Any, lo: int, hi: int | None = None) -> None:
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= lo and (hi is None or value <= hi)):
        span = f"[{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise CampaignError(f"{name} must be an integer {span}, got {value!r}")


def _check_number(name: str, value: Any, lo: float, hi: float) -> None:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            and lo <= value <= hi):
        raise CampaignError(f"{name} must be a number in [{lo:g}, {hi:g}], got {value!r}")


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise CampaignError(f"{name} must be one of {', '.join(choices)}, got {value!r}")


def _check_bool(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise CampaignError(f"{name} must be true or false, got {value!r}")


def _check_file(name: str, path: str) -> None:
    if not Path(path).is_file():
        raise CampaignError(f"{name}: file '{path}' does not exist")


def _default(f: dataclasses.Field) -> Any:
    """A dataclass field's default value (from its factory if it has one)."""
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default


@dataclass(frozen=True)
class Task:
    """Base of the task types: fields are JSON values; subclasses set :attr:`type` and :meth:`run`."""

    type: ClassVar[str] = ""
    #: Fields holding file or folder paths (relative ones are taken from the campaign file's folder).
    path_fields: ClassVar[tuple[str, ...]] = ()
    #: Fields holding a built-in name or a file (taken from the campaign file's folder if they name a file there
    #: or end in ``.json``).
    name_or_path_fields: ClassVar[tuple[str, ...]] = ()
    #: Fields added to the type after its first release: left out of :meth:`to_dict` (and so of the key) while they
    #: hold their default, so that the tasks written before keep their keys (a store of them still resumes).
    omitted_at_default: ClassVar[tuple[str, ...]] = ()

    def to_dict(self) -> dict[str, Any]:
        """The task as the campaign file's JSON: ``type`` and every field (but :attr:`omitted_at_default` ones at
        their default)."""
        values = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in self.omitted_at_default and value == _default(f):
                continue
            values[f.name] = value
        return {"type": self.type, **jsonable(values)}

    @property
    def key(self) -> str:
        """``<type>-<16 hex digits>``: a hash of the canonical JSON of :meth:`to_dict`."""
        digest = hashlib.sha256(canonical_json(self.to_dict()).encode("utf-8")).hexdigest()[:16]
        return f"{self.type}-{digest}"

    @property
    def label(self) -> str:
        """A short human description (progress bars, error messages)."""
        return self.type

    def check(self) -> None:
        """Resolve what the task names (sets, presets, files): raise :class:`CampaignError` before any run."""

    def run(self) -> dict[str, Any]:  # pragma: no cover - abstract
        """Do the work; a dict of JSON values (timing-dependent ones under ``"timing"``)."""
        raise NotImplementedError


# ---------------------------------------------------------------------------------------------------------------
# closed_loop

#: Controllers of a closed-loop task: the PI/PID with given gains, the RTI NMPC, the converged NMPC.
CONTROLLERS = ("pid", "rti", "converged")
ESTIMATORS = ("mapping", "observer")
#: The Monte-Carlo benchmark's estimators (mpc.montecarlo.ESTIMATORS): also the self-calibrated observer.
MC_ESTIMATORS = ("mapping", "observer", "adaptive")
CLOSED_LOOP_SYSTEMS = ("single_spring", "opposing", "nozzle")
#: Metrics of a closed-loop run that depend on timing (kept under "timing").
CLOSED_LOOP_TIMING_METRICS = ("compute_median_us", "compute_p99_us", "step_max_ms", "over_period_share",
                              "controller_median_us", "controller_p99_us")


def _mpc(module: str) -> Any:
    """``mpc.<module>``, loaded by name when a closed-loop task runs (sma_opt never imports mpc statically)."""
    try:
        return importlib.import_module(f"mpc.{module}")
    except ImportError as exc:  # pragma: no cover - the mpc package ships with sma-opt
        raise CampaignError(f"closed_loop tasks need the mpc package of sma-opt ({exc})") from None


def _nominal_task(system: str, cycles: int) -> Any:
    """The system's task from its nominal rig's calibration (:func:`mpc.montecarlo.nominal_task`), once per worker."""
    return worker_cached("nominal_task", (system, cycles), lambda: _mpc("montecarlo").nominal_task(system, cycles))


@dataclass(frozen=True)
class ClosedLoopTask(Task):
    """One wire of a population, calibrated, then one closed-loop run per set point.

    Fields
    ------
    system : str
        ``single_spring``, ``opposing`` or ``nozzle``.
    seed : int
        The population's seed (:func:`mpc.population.draw`); wire ``wire`` depends on ``(seed, wire)`` only.
    wire : int or None
        Index of the wire in the draw (0 to 9999); ``None``: the nominal rig.
    scenarios : list of str
        Set points of :data:`mpc.montecarlo.SCENARIOS` (e.g. ``"1.0 Hz"``, ``"Step"``).
    estimator : str
        ``mapping`` (the wire's own linear mapping) or ``observer`` (the EKF on nominal constants).
    controller : str
        ``pid`` (needs ``gains``), ``rti`` or ``converged`` (the NMPCs, on the observer; built once per worker).
    gains : [kp, ki, kd] or None
        The PI/PID gains (W/m, W/(m s), W s/m).
    duration_s : float
        Seconds per set point (0.05 to 600; the nozzle's runs are three times as long).
    calibration_cycles : int
        0.1 Hz calibration triangles (2 to 10; the nominal task's too).
    polycrystal : bool
        Polycrystalline plants (the population's default spread) instead of single crystals.
    compute_delay : bool
        Delay the powers by the measured computation time (realistic, but then the results depend on
        the machine's speed and load and are not reproducible: off by default).
    """

    type: ClassVar[str] = "closed_loop"
    system: str = "single_spring"
    seed: int = 0
    wire: int | None = 0
    scenarios: tuple[str, ...] = ("1.0 Hz",)
    estimator: str = "mapping"
    controller: str = "pid"
    gains: tuple[float, float, float] | None = None
    duration_s: float = 2.0
    calibration_cycles: int = 2
    polycrystal: bool = False
    compute_delay: bool = False

    def __post_init__(self) -> None:
        _check_choice("closed_loop.system", self.system, CLOSED_LOOP_SYSTEMS)
        _check_int("closed_loop.seed", self.seed, 0)
        if self.wire is not None:
            _check_int("closed_loop.wire", self.wire, 0, 9999)
        if not (isinstance(self.scenarios, tuple) and self.scenarios and all(isinstance(s, str) for s in self.scenarios)):
            raise CampaignError(f"closed_loop.scenarios must be a non-empty list of set-point names, got {self.scenarios!r}")
        _check_choice("closed_loop.estimator", self.estimator, ESTIMATORS)
        _check_choice("closed_loop.controller", self.controller, CONTROLLERS)
        if self.controller == "pid":
            if not (isinstance(self.gains, tuple) and len(self.gains) == 3):
                raise CampaignError(f"closed_loop.gains must be [kp, ki, kd] for the pid controller, got {self.gains!r}")
            for name, value in zip(("kp", "ki", "kd"), self.gains):
                _check_number(f"closed_loop.gains {name}", value, 0.0, 1e9)
        elif self.gains is not None:
            raise CampaignError(f"closed_loop.gains apply to the pid controller only, not '{self.controller}'")
        elif self.estimator != "observer":
            raise CampaignError(f"closed_loop.controller '{self.controller}' runs on the observer: set estimator to "
                                f"'observer', got '{self.estimator}'")
        _check_number("closed_loop.duration_s", self.duration_s, 0.05, 600.0)
        _check_int("closed_loop.calibration_cycles", self.calibration_cycles, 2, 10)
        _check_bool("closed_loop.polycrystal", self.polycrystal)
        _check_bool("closed_loop.compute_delay", self.compute_delay)

    @property
    def label(self) -> str:
        wire = "nominal" if self.wire is None else f"wire {self.wire}"
        return f"closed_loop {self.system} seed {self.seed} {wire} {self.estimator}/{self.controller}"

    def check(self) -> None:
        known = _mpc("montecarlo").SCENARIOS[self.system]
        for scenario in self.scenarios:
            _check_choice(f"closed_loop.scenarios of {self.system}", scenario, known)

    def _wire(self) -> Any:
        if self.wire is None:
            return None
        population = _mpc("population")
        spread = population.WireSpread(compute_delay=self.compute_delay,
                                       **({} if self.polycrystal else {"polycrystal_stress_spread": None}))
        return population.draw(self.system, self.wire + 1, self.seed, spread)[self.wire]  # depends on (seed, wire)

    def _controller(self, mc: Any, task: Any, rate_hz: float) -> Any:
        if self.controller == "pid":
            return mc.make_pid(task, self.gains, rate_hz)  # cheap, and it carries state: one per run
        # the NMPCs compile their NLPs: one per worker, reset by run_one's attach at the start of every run
        return worker_cached("nmpc", (self.system, self.calibration_cycles, self.controller),
                             lambda: mc.model_controllers(task, (self.controller,))[self.controller])

    def run(self) -> dict[str, Any]:
        mc = _mpc("montecarlo")
        task = _nominal_task(self.system, self.calibration_cycles)
        wire = self._wire()
        begin = time.perf_counter()
        rig = mc.prepare_rig(self.system, wire, self.calibration_cycles)
        calibration_s = time.perf_counter() - begin
        runs, timing = {}, {"calibration_s": calibration_s, "runs": {}}
        for scenario in self.scenarios:
            controller = self._controller(mc, task, rig.plant.rate_hz)
            begin = time.perf_counter()
            result = mc.run_one(rig, task, self.estimator, controller, scenario, self.duration_s, self.compute_delay)
            metrics = result.metrics()
            runs[scenario] = {
                **{k: v for k, v in metrics.items() if k not in CLOSED_LOOP_TIMING_METRICS},
                "samples": int(result.time_s.size),
                "final_true_m": jsonable(result.true_m[-1]),
                # exact fingerprint of the whole run (plant truth, estimate, powers): equal runs, equal digest
                "digest": hashlib.sha256(b"".join(a.tobytes() for a in (result.true_m, result.measured_m,
                                                                        result.power_W))).hexdigest()[:16]}
            timing["runs"][scenario] = {"wall_s": time.perf_counter() - begin,
                                        **{k: metrics[k] for k in CLOSED_LOOP_TIMING_METRICS if k in metrics}}
        return jsonable({"system": self.system, "wire": self.wire, "seed": self.seed,
                         "factors": {} if wire is None else wire.factors,
                         "sensor_seed": None if wire is None else wire.sensor.seed,
                         "task_limits_W": task.limits, "runs": runs, "timing": timing})


# ---------------------------------------------------------------------------------------------------------------
# mc_wire

@dataclass(frozen=True)
class MonteCarloWireTask(Task):
    """One test wire of ``sma-opt bench mpc``: calibrated, then its runs in the serial benchmark's order (:mod:`mpc.mc_campaign`).

    Fields
    ------
    system : str
        ``single_spring``, ``opposing`` or ``nozzle``.
    seed : int
        The population's seed; the wire is index ``wire`` of :func:`mpc.population.draw` (0 to 9999).
    wire : int
        The wire's index in the draw.
    polycrystal : bool
        Polycrystalline plants (the population's default spread) or single crystals, as the plan says.
    calibration_cycles : int
        0.1 Hz calibration triangles (2 to 10).
    duration_s : float
        Seconds per set point (0.05 to 600; the nozzle's three times as long).
    compute_delay : bool
        Delay the powers by the measured computation time (the benchmark's default; off, the runs are exactly
        reproducible).
    gains : dict
        Estimator -> [kp, ki, kd] of the tuned PI/PID (needed for every estimator a ``pid`` run uses).
    converged_compile : bool
        The converged NMPC's NLP compiled (or in CasADi's virtual machine).
    runs : list of [set point, estimator, controller]
        The runs, in order, on the one calibrated rig (each from the rig's start, on the same sensor noise).
    self_calibrate : bool
        The observer's self-calibration after the cycling (the ``adaptive`` estimator's runs need it; default true).
    nmpc_settings : dict
        Estimator -> the RTI NMPC's settings changes on that estimator (names of
        ``mpc.montecarlo.NMPC_SETTING_CHANGES`` -> values, SI: tuned settings and constraint back-offs; default
        none: the defaults).
    set_points : str
        Where the runs' set points come from (``mpc.montecarlo.SET_POINT_RULES``): ``"nominal"`` (default), the
        nominal wire's; ``"wire"``, the wire's own calibrated stroke (``mpc.montecarlo.wire_task``).

    Result: ``rejected`` (None, or why the calibration found no stroke: then no runs), ``runs`` (per run its set
    point, configuration, metrics without timing, control period; an NMPC's failures and compilation), the wire's
    ``factors``; ``timing``: the calibration's and each run's wall time, time per sample and timing metrics.
    """

    type: ClassVar[str] = "mc_wire"
    system: str = "single_spring"
    seed: int = 2
    wire: int = 0
    polycrystal: bool = False
    calibration_cycles: int = 2
    duration_s: float = 2.0
    compute_delay: bool = True
    gains: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    converged_compile: bool = True
    runs: tuple[tuple[str, str, str], ...] = ()
    self_calibrate: bool = True
    nmpc_settings: dict[str, dict[str, float]] = field(default_factory=dict)
    set_points: str = "nominal"
    omitted_at_default: ClassVar[tuple[str, ...]] = ("self_calibrate", "nmpc_settings", "set_points")

    def __post_init__(self) -> None:
        _check_choice("mc_wire.system", self.system, CLOSED_LOOP_SYSTEMS)
        _check_int("mc_wire.seed", self.seed, 0)
        _check_int("mc_wire.wire", self.wire, 0, 9999)
        for name in ("polycrystal", "compute_delay", "converged_compile", "self_calibrate"):
            _check_bool(f"mc_wire.{name}", getattr(self, name))
        _check_int("mc_wire.calibration_cycles", self.calibration_cycles, 2, 10)
        _check_number("mc_wire.duration_s", self.duration_s, 0.05, 600.0)
        if not isinstance(self.gains, dict):
            raise CampaignError(f"mc_wire.gains must be an object of estimator -> [kp, ki, kd], got {self.gains!r}")
        for estimator, gains in self.gains.items():
            _check_choice("mc_wire.gains estimator", estimator, MC_ESTIMATORS)
            if not (isinstance(gains, (list, tuple)) and len(gains) == 3):
                raise CampaignError(f"mc_wire.gains.{estimator} must be [kp, ki, kd], got {gains!r}")
            for name, value in zip(("kp", "ki", "kd"), gains):
                _check_number(f"mc_wire.gains.{estimator} {name}", value, 0.0, 1e9)
        if self.set_points != "nominal":
            _check_choice("mc_wire.set_points", self.set_points, _mpc("montecarlo").SET_POINT_RULES)
        if not isinstance(self.nmpc_settings, dict):
            raise CampaignError(f"mc_wire.nmpc_settings must be an object of estimator -> settings, got "
                                f"{self.nmpc_settings!r}")
        tunable = _mpc("montecarlo").NMPC_SETTING_CHANGES if self.nmpc_settings else ()
        for estimator, changes in self.nmpc_settings.items():
            _check_choice("mc_wire.nmpc_settings estimator", estimator, MC_ESTIMATORS)
            if not isinstance(changes, dict):
                raise CampaignError(f"mc_wire.nmpc_settings.{estimator} must be an object of setting -> value, got "
                                    f"{changes!r}")
            for name, value in changes.items():
                _check_choice(f"mc_wire.nmpc_settings.{estimator} setting", name, tunable)
                _check_number(f"mc_wire.nmpc_settings.{estimator}.{name}", value, 0.0, 1e9)  # Pa; ranges: MpcSettings'
        # an estimator without changes means the defaults: dropped, so that it keys the task as the defaults do
        object.__setattr__(self, "nmpc_settings", {e: dict(c) for e, c in self.nmpc_settings.items() if c})
        if not (isinstance(self.runs, tuple) and self.runs):
            raise CampaignError(f"mc_wire.runs must be a non-empty list of [set point, estimator, controller], got "
                                f"{self.runs!r}")
        runs = []
        for run in self.runs:
            if not (isinstance(run, (list, tuple)) and len(run) == 3 and all(isinstance(v, str) for v in run)):
                raise CampaignError(f"mc_wire.runs: each run is [set point, estimator, controller], got {run!r}")
            _check_choice("mc_wire.runs estimator", run[1], MC_ESTIMATORS)
            _check_choice("mc_wire.runs controller", run[2], CONTROLLERS)
            if run[2] == "pid" and run[1] not in self.gains:
                raise CampaignError(f"mc_wire.runs: a pid run on the {run[1]} needs mc_wire.gains.{run[1]}")
            runs.append(tuple(run))
        object.__setattr__(self, "runs", tuple(runs))

    @property
    def label(self) -> str:
        return f"mc_wire {self.system} seed {self.seed} wire {self.wire} ({len(self.runs)} runs)"

    def check(self) -> None:
        mc = _mpc("montecarlo")
        known = mc.SCENARIOS[self.system]
        for scenario, _, _ in self.runs:
            _check_choice(f"mc_wire.runs set point of {self.system}", scenario, known)
        for estimator, changes in self.nmpc_settings.items():  # the settings' own ranges, before anything runs
            try:
                mc.nmpc_settings(self.system, changes)
            except (ValueError, TypeError) as exc:
                raise CampaignError(f"mc_wire.nmpc_settings.{estimator}: {exc}") from None

    def run(self) -> dict[str, Any]:
        mc, campaign = _mpc("montecarlo"), _mpc("mc_campaign")
        population = _mpc("population")
        task = dataclasses.replace(_nominal_task(self.system, self.calibration_cycles), set_points=self.set_points)
        spread = population.WireSpread() if self.polycrystal else population.WireSpread(polycrystal_stress_spread=None)
        wire = population.draw(self.system, self.wire + 1, self.seed, spread)[self.wire]  # depends on (seed, wire)
        begin = time.perf_counter()
        try:
            rig = mc.prepare_rig(self.system, wire, self.calibration_cycles, self_calibrate=self.self_calibrate)
        except ValueError as exc:  # no stroke found: rejected, as at incoming inspection
            return jsonable({"rejected": str(exc), "runs": [], "factors": wire.factors,
                             "timing": {"calibration_s": time.perf_counter() - begin, "runs": []}})
        calibration_s = time.perf_counter() - begin
        plan = {"duration_s": self.duration_s, "calibration_cycles": self.calibration_cycles,
                "compute_delay": self.compute_delay, "gains": self.gains, "converged_compile": self.converged_compile,
                "nmpc_settings": self.nmpc_settings}
        runs, timings = campaign.wire_runs(plan, list(self.runs), rig, task)
        return jsonable({"rejected": None, "runs": runs, "factors": wire.factors,
                         "timing": {"calibration_s": calibration_s, "runs": timings}})


# ---------------------------------------------------------------------------------------------------------------
# simulate

@dataclass(frozen=True)
class SimulateTask(Task):
    """A protocol on a parameter set, summarised per result column (min, max, mean, final).

    Fields
    ------
    system : str
        A system of :mod:`sma_opt.systems` (``single_wire``, ``single_spring``, ``opposing``, ``nozzle``,
        ``clamped_wire``).
    params : str
        A built-in set's name or a set file.
    overrides : dict
        Parameter name -> value (SI), checked against the allowed ranges.
    protocol : str or dict
        A preset's name, a protocol file, or a protocol object (``{"steps": [...]}``).
    sample_rate_hz : float
        Output samples per second (0.001 to 1e5).
    smooth : bool
        The smoothed (rate-ceiling) model instead of exact rates.
    """

    type: ClassVar[str] = "simulate"
    name_or_path_fields: ClassVar[tuple[str, ...]] = ("params", "protocol")
    system: str = "single_spring"
    params: str = "furst2012_single_spring"
    overrides: dict[str, float] = field(default_factory=dict)
    protocol: str | dict[str, Any] = "single_spring_triangle"
    sample_rate_hz: float = 100.0
    smooth: bool = False

    def __post_init__(self) -> None:
        for name in ("system", "params"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise CampaignError(f"simulate.{name} must be a non-empty string, got {getattr(self, name)!r}")
        if not isinstance(self.overrides, dict):
            raise CampaignError(f"simulate.overrides must be an object of parameter name -> value, got {self.overrides!r}")
        for name, value in self.overrides.items():
            _check_number(f"simulate.overrides.{name}", value, -1e30, 1e30)
        if not isinstance(self.protocol, (str, dict)):
            raise CampaignError(f"simulate.protocol must be a preset name, a file or a protocol object, got "
                                f"{self.protocol!r}")
        _check_number("simulate.sample_rate_hz", self.sample_rate_hz, 0.001, 1e5)
        _check_bool("simulate.smooth", self.smooth)

    @property
    def label(self) -> str:
        protocol = self.protocol if isinstance(self.protocol, str) else self.protocol.get("name", "protocol")
        return f"simulate {self.system} {Path(self.params).stem} {Path(str(protocol)).stem}"

    def _parameters(self) -> Any:
        from sma_opt.parameters import load_parameters

        base = worker_cached("parameters", self.params, lambda: load_parameters(self.params))
        return base.with_values(source="campaign overrides", **self.overrides) if self.overrides else base

    def _protocol(self, params: Any) -> Any:
        from sma_opt.protocols import Protocol, preset

        if isinstance(self.protocol, dict):
            return Protocol.from_dict(self.protocol, origin="simulate.protocol")
        if self.protocol.endswith(".json") or Path(self.protocol).is_file():
            return Protocol.from_file(self.protocol)
        return preset(self.protocol, params)

    def check(self) -> None:
        from sma_opt.systems import system_class

        try:
            system_class(self.system)
            self._protocol(self._parameters())
        except (SmaOptError, ValueError, KeyError) as exc:
            raise CampaignError(f"simulate: {exc}") from None

    def run(self) -> dict[str, Any]:
        from sma_opt.model.rates import RateSmoothing
        from sma_opt.simulate import SimulationSettings, simulate
        from sma_opt.systems import system_class

        params = self._parameters()
        # the system keeps its CVODES integrators: one per worker and (system, constants, smoothing)
        system = worker_cached("wire_system", (self.system, canonical_json(params.to_dict()), self.smooth),
                               lambda: system_class(self.system)(params, RateSmoothing() if self.smooth else None))
        begin = time.perf_counter()
        result = simulate(system, None, protocol=self._protocol(params),
                          settings=SimulationSettings(sample_rate_hz=self.sample_rate_hz))
        wall = time.perf_counter() - begin
        frame = result.to_dataframe()
        summary = {}
        for column in frame.columns:
            values = frame[column].to_numpy(dtype=float)
            summary[column] = {"min": float(values.min()), "max": float(values.max()), "mean": float(values.mean()),
                               "final": float(values[-1])}
        digest = hashlib.sha256(frame.to_numpy(dtype=float).tobytes()).hexdigest()[:16]
        return jsonable({"samples": len(frame), "columns": summary, "solver_totals": result.solver_totals,
                         "digest": digest, "timing": {"wall_s": wall}})


# ---------------------------------------------------------------------------------------------------------------
# fit

@dataclass(frozen=True)
class FitTask(Task):
    """One fit of constants to logs, as ``sma-opt fit`` does it (no progress bar, no files).

    Fields
    ------
    logs : list of str
        Log files (CSV in the log format, or the Flexinol ``.txt`` files).
    system : str
        Fit model (``constant_stress``, ``single_spring``, ``opposing``).
    params : str
        Start parameter set (name or file).
    fit : list of str
        The constants to fit.
    bounds : dict
        Name -> [lower, upper] (SI); default the fit's.
    every : int
        Use every N-th sample (1 to 1000).
    method : str
        ``auto``, ``collocation``, ``shooting`` or ``grains``.
    estimate_start : bool
        Constant-stress logs: start from the mid-stroke estimate.
    broadening : list of float
        Continuation factors on the front width (default none).
    fit_initial_state : bool
        Fit each log's initial state too (the fit's default) or hold it at the model's guess.
    noise : dict
        Standard deviation per output channel (SI) weighting the residuals; default the fit's.
    """

    type: ClassVar[str] = "fit"
    path_fields: ClassVar[tuple[str, ...]] = ("logs",)
    name_or_path_fields: ClassVar[tuple[str, ...]] = ("params",)
    logs: tuple[str, ...] = ()
    system: str = "constant_stress"
    params: str = "furst2012_tensile_100um"
    fit: tuple[str, ...] = ()
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    every: int = 1
    method: str = "auto"
    estimate_start: bool = False
    broadening: tuple[float, ...] = ()
    fit_initial_state: bool = True
    noise: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from sma_opt.identify.fit import FIT_METHODS  # light: no model is built

        if not (isinstance(self.logs, tuple) and self.logs and all(isinstance(p, str) for p in self.logs)):
            raise CampaignError(f"fit.logs must be a non-empty list of log files, got {self.logs!r}")
        if not (isinstance(self.fit, tuple) and self.fit and all(isinstance(n, str) for n in self.fit)):
            raise CampaignError(f"fit.fit must be a non-empty list of constant names, got {self.fit!r}")
        if not isinstance(self.bounds, dict):
            raise CampaignError(f"fit.bounds must be an object of name -> [lower, upper], got {self.bounds!r}")
        for name, span in self.bounds.items():
            if not (isinstance(span, (list, tuple)) and len(span) == 2 and all(isinstance(v, (int, float)) for v in span)
                    and span[0] < span[1]):
                raise CampaignError(f"fit.bounds.{name} must be [lower, upper] with lower < upper, got {span!r}")
        _check_int("fit.every", self.every, 1, 1000)
        _check_choice("fit.method", self.method, FIT_METHODS)
        _check_bool("fit.estimate_start", self.estimate_start)
        for factor in self.broadening:
            _check_number("fit.broadening", factor, 1.0, 1e6)
        _check_bool("fit.fit_initial_state", self.fit_initial_state)
        if not isinstance(self.noise, dict):
            raise CampaignError(f"fit.noise must be an object of channel -> standard deviation, got {self.noise!r}")
        for channel, sigma in self.noise.items():
            _check_number(f"fit.noise.{channel}", sigma, 1e-30, 1e30)

    @property
    def label(self) -> str:
        return f"fit {self.system} {', '.join(Path(p).stem for p in self.logs)}"

    def check(self) -> None:
        from sma_opt.parameters import load_parameters

        for path in self.logs:
            _check_file("fit.logs", path)
        try:
            start = load_parameters(self.params)
        except (SmaOptError, ValueError, KeyError) as exc:
            raise CampaignError(f"fit.params: {exc}") from None
        for name in self.fit:
            if name not in start.entries:
                raise CampaignError(f"fit.fit: '{name}' is not a constant of '{start.name}'")

    def read_logs(self) -> list[Any]:
        """The logs (every ``every``-th sample), in the task's order."""
        from sma_opt.identify.logs import read_flexinol_constant_stress, read_log

        logs = []
        for path in self.logs:
            log = (read_flexinol_constant_stress if path.endswith(".txt") else read_log)(path)
            logs.append(log.every(self.every) if self.every > 1 else log)
        return logs

    def settings(self) -> Any:
        """The :class:`~sma_opt.identify.fit.FitSettings` of the task's fields."""
        from sma_opt.identify.fit import FitSettings

        extra = {"noise": dict(self.noise)} if self.noise else {}
        return FitSettings(progress=False, broadening=tuple(self.broadening), estimate_start=self.estimate_start,
                           method=self.method, fit_initial_state=self.fit_initial_state, **extra)

    def fit_logs(self, logs: list[Any]) -> Any:
        """The fit of the task's constants to ``logs`` (a :class:`~sma_opt.identify.result.FitResult`)."""
        from sma_opt.identify.fit import fit
        from sma_opt.parameters import load_parameters

        bounds = {k: (float(v[0]), float(v[1])) for k, v in self.bounds.items()}
        return fit(logs, self.system, load_parameters(self.params), list(self.fit), bounds, self.settings())

    @staticmethod
    def fit_summary(result: Any) -> dict[str, Any]:
        """``result.summary()`` and the fitted set, the solve time and the fit's date under ``timing``."""
        summary = result.summary()
        timing = {"solve_s": summary.pop("solve_time_s")}
        fitted = result.parameters.to_dict()
        if isinstance(fitted.get("provenance"), dict) and "date" in fitted["provenance"]:
            timing["fitted_at"] = fitted["provenance"].pop("date")  # when, not what: kept out of the comparison
        return {**summary, "fitted_set": fitted, "timing": timing}

    def run(self) -> dict[str, Any]:
        return jsonable(self.fit_summary(self.fit_logs(self.read_logs())))


# ---------------------------------------------------------------------------------------------------------------
# leave_one_out

@dataclass(frozen=True)
class LeaveOneOutTask(FitTask):
    """One fold of a leave-one-out: the fit (as a ``fit`` task) on every log but ``held_out``, which it then predicts.

    Fields
    ------
    held_out : int
        Index in ``logs`` of the log left out of the fit and predicted from its constants (0 to len(logs) - 1);
        the other fields are the ``fit`` task's (``logs`` needs at least two).

    Result: the fit's (as ``fit``), plus ``held_out`` (the log's path and name) and ``held_out_rms`` (RMS residual
    per channel of :func:`~sma_opt.identify.fit.predict` of the held-out log at the fitted constants, SI).
    A campaign of one such task per index is the whole leave-one-out (``sweep`` of ``held_out``).
    """

    type: ClassVar[str] = "leave_one_out"
    held_out: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.logs) < 2:
            raise CampaignError(f"leave_one_out.logs must list at least two logs (one is held out), got {len(self.logs)}")
        _check_int("leave_one_out.held_out", self.held_out, 0, len(self.logs) - 1)

    @property
    def label(self) -> str:
        return f"leave_one_out {self.system} without {Path(self.logs[self.held_out]).stem}"

    def run(self) -> dict[str, Any]:
        from sma_opt.identify.fit import predict

        logs = self.read_logs()
        test = logs[self.held_out]
        result = self.fit_logs([log for i, log in enumerate(logs) if i != self.held_out])
        prediction = predict(test, self.system, result.parameters, self.settings())
        return jsonable({**self.fit_summary(result), "held_out": {"path": self.logs[self.held_out], "name": test.name},
                         "held_out_rms": prediction["rms"][test.name]})


# ---------------------------------------------------------------------------------------------------------------
# design

DESIGN_PROBLEMS = ("bat", "nozzle")


def _design_problem_class(problem: str) -> type:
    if problem == "bat":
        from sma_opt.design.bat import BatDesignProblem

        return BatDesignProblem
    from sma_opt.design.nozzle import NozzleDesignProblem

    return NozzleDesignProblem


@dataclass(frozen=True)
class DesignTask(Task):
    """One multi-started design solve: the bat joint (1.2.5) or the nozzle joint, with changed limits.

    Fields
    ------
    problem : str
        ``bat`` (maximise the bending) or ``nozzle`` (minimise the wire length).
    settings : dict
        Fields of :class:`~sma_opt.design.bat.BatDesignProblem` or
        :class:`~sma_opt.design.nozzle.NozzleDesignProblem` (SI; e.g. ``sma_stress_limit`` for a point of the
        Pareto front); unknown names are an error.
    starts : int
        Ipopt multi-starts (1 to 1000).
    seed : int
        Seed of the random starts.
    infeasible : str
        ``error`` (default): a problem without a feasible design is the task's error; ``record``: it is the task's
        result, ``{"feasible": false, "reason": ...}`` (a Pareto front's infeasible end is an answer, not a failure;
        feasible results then carry ``"feasible": true``).
    """

    type: ClassVar[str] = "design"
    omitted_at_default: ClassVar[tuple[str, ...]] = ("infeasible",)
    problem: str = "bat"
    settings: dict[str, Any] = field(default_factory=dict)
    starts: int = 16
    seed: int = 1
    infeasible: str = "error"

    def __post_init__(self) -> None:
        _check_choice("design.problem", self.problem, DESIGN_PROBLEMS)
        if not isinstance(self.settings, dict):
            raise CampaignError(f"design.settings must be an object of problem field -> value, got {self.settings!r}")
        known = [f.name for f in dataclasses.fields(_design_problem_class(self.problem))]
        for name in self.settings:
            if name not in known:
                raise CampaignError(f"design.settings: unknown field '{name}' of the {self.problem} problem; known: "
                                    f"{', '.join(known)}")
        _check_int("design.starts", self.starts, 1, 1000)
        _check_int("design.seed", self.seed, 0)
        _check_choice("design.infeasible", self.infeasible, ("error", "record"))

    @property
    def label(self) -> str:
        return f"design {self.problem} " + " ".join(f"{k}={v}" for k, v in sorted(self.settings.items())
                                                    if not isinstance(v, (dict, list)))

    def _problem(self) -> Any:
        values = {k: (tuple(tuple(b) if isinstance(b, list) else b for b in v) if k == "bounds_mm"
                      else {n: tuple(b) if isinstance(b, list) else b for n, b in v.items()} if isinstance(v, dict)
                      else v)
                  for k, v in self.settings.items()}
        try:
            return _design_problem_class(self.problem)(**values)
        except (SmaOptError, ValueError, TypeError) as exc:
            raise CampaignError(f"design.settings of the {self.problem} problem: {exc}") from None

    def check(self) -> None:
        self._problem()

    def run(self) -> dict[str, Any]:
        from sma_opt.design.bat import DesignError

        try:
            if self.problem == "bat":
                from sma_opt.design.bat import solve_bat

                result = solve_bat(self._problem(), self.starts, self.seed).to_dict()
            else:
                from sma_opt.design.nozzle import solve_nozzle

                result = solve_nozzle(self._problem(), self.starts, self.seed)
        except DesignError as exc:
            if self.infeasible == "error":
                raise
            return {"feasible": False, "reason": str(exc)}
        solve_time = result.pop("solve_time_s")
        extra = {"feasible": True} if self.infeasible == "record" else {}
        return jsonable({**result, **extra, "timing": {"solve_s": solve_time}})


# ---------------------------------------------------------------------------------------------------------------
# joint_sweep

@dataclass(frozen=True)
class JointSweepTask(Task):
    """A joint parameter study (1.2.3.1, Fig. 15-18): the bending and radius as one geometry value is swept.

    Fields
    ------
    base : dict
        The geometry, every one of :data:`sma_opt.design.studies.GEOMETRY_FIELDS` (mm; ``eps_pre`` and ``eps`` as
        strains); default the study's base.
    parameter : str
        The swept field (one of the geometry's).
    values : list of float
        Its values (1 to 100000).

    Result: ``rows``, ``[value, bending deg, radius mm]`` per value (:func:`sma_opt.design.studies.sweep_rows`;
    NaN where the strain is out of reach, infinite radius at zero bending).
    """

    type: ClassVar[str] = "joint_sweep"
    base: dict[str, float] = field(default_factory=dict)
    parameter: str = "eps"
    values: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        from sma_opt.design.studies import BASE, GEOMETRY_FIELDS

        if not isinstance(self.base, dict):
            raise CampaignError(f"joint_sweep.base must be an object of geometry field -> value, got {self.base!r}")
        for name, value in self.base.items():
            _check_choice("joint_sweep.base field", name, GEOMETRY_FIELDS)
            _check_number(f"joint_sweep.base.{name}", value, -1e6, 1e6)
        if not self.base:
            object.__setattr__(self, "base", dict(BASE))
        missing = [n for n in GEOMETRY_FIELDS if n not in self.base]
        if missing:
            raise CampaignError(f"joint_sweep.base misses {', '.join(missing)} (give all of {', '.join(GEOMETRY_FIELDS)})")
        _check_choice("joint_sweep.parameter", self.parameter, GEOMETRY_FIELDS)
        if not (isinstance(self.values, tuple) and 1 <= len(self.values) <= 100_000):
            raise CampaignError(f"joint_sweep.values must be a list of 1 to 100000 numbers, got {self.values!r}")
        for value in self.values:
            _check_number(f"joint_sweep.values ({self.parameter})", value, -1e6, 1e6)

    @property
    def label(self) -> str:
        return f"joint_sweep {self.parameter} ({len(self.values)} values)"

    def run(self) -> dict[str, Any]:
        from sma_opt.design.studies import sweep_rows

        return jsonable({"parameter": self.parameter, "rows": sweep_rows(self.base, self.parameter, self.values)})


# ---------------------------------------------------------------------------------------------------------------
# call

@dataclass(frozen=True)
class CallTask(Task):
    """A function called with keyword arguments; its return value (JSON values) is the result.

    Fields
    ------
    function : str
        ``module:name``, e.g. ``flexinol_fit:held_out_fold``: a function of an importable module. The worker
        imports it: a study script under ``problems/`` is importable when its folder is on the path (a local
        cluster's workers inherit this process's path; on a running cluster, start the workers with it on
        ``PYTHONPATH``).
    kwargs : dict
        Its keyword arguments (JSON values; the key hashes them).

    Result: ``value`` (the return value; numpy arrays become lists), ``timing``: the call's wall time (s).
    """

    type: ClassVar[str] = "call"
    function: str = ""
    kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        module, _, name = self.function.partition(":") if isinstance(self.function, str) else ("", "", "")
        if not (name and all(p.isidentifier() for p in module.split(".") + [name])):
            raise CampaignError(f"call.function must be 'module:name' (e.g. 'flexinol_fit:held_out_fold'), got "
                                f"{self.function!r}")
        if not (isinstance(self.kwargs, dict) and all(isinstance(k, str) and k.isidentifier() for k in self.kwargs)):
            raise CampaignError(f"call.kwargs must be an object of argument name -> JSON value, got {self.kwargs!r}")
        try:
            canonical_json(self.kwargs)
        except (TypeError, ValueError) as exc:
            raise CampaignError(f"call.kwargs must hold JSON values only: {exc}") from None

    @property
    def label(self) -> str:
        return f"call {self.function}({', '.join(f'{k}={v!r}' for k, v in self.kwargs.items())})"

    def resolve(self) -> Any:
        """The function named by :attr:`function` (a :class:`CampaignError` naming the field if it is not one)."""
        module, _, name = self.function.partition(":")
        try:
            target = getattr(importlib.import_module(module), name)
        except ImportError as exc:
            raise CampaignError(f"call.function '{self.function}': module '{module}' cannot be imported ({exc})") \
                from None
        except AttributeError:
            raise CampaignError(f"call.function '{self.function}': module '{module}' has no '{name}'") from None
        if not callable(target):
            raise CampaignError(f"call.function '{self.function}' is not a function")
        return target

    def check(self) -> None:
        self.resolve()

    def run(self) -> dict[str, Any]:
        target = self.resolve()
        begin = time.perf_counter()
        value = target(**self.kwargs)
        return {"value": jsonable(value), "timing": {"wall_s": time.perf_counter() - begin}}


# ---------------------------------------------------------------------------------------------------------------
# probe

@dataclass(frozen=True)
class ProbeTask(Task):
    """A diagnostic task: checks the machinery (and a new cluster) without any model.

    Fields
    ------
    value : float
        The input; the result holds it, its square and ``sum(sin(value * k))`` over ``work`` terms.
    work : int
        Terms of the sum (0 to 1e8): CPU work of a known size.
    sleep_s : float
        Sleep first (0 to 600 s).
    fail : str or None
        Raise :class:`ProbeFailure` with this message.
    crash_marker : str or None
        A file: if it does not exist, create it and kill this worker's process (SIGKILL) mid-task; a rerun
        (the marker now exists) completes. Never use it in a serial run: it kills the runner.
    record_dir : str or None
        A folder: every execution writes one file there (the tests count executions).
    """

    type: ClassVar[str] = "probe"
    path_fields: ClassVar[tuple[str, ...]] = ("crash_marker", "record_dir")
    value: float = 0.0
    work: int = 0
    sleep_s: float = 0.0
    fail: str | None = None
    crash_marker: str | None = None
    record_dir: str | None = None

    def __post_init__(self) -> None:
        _check_number("probe.value", self.value, -1e300, 1e300)
        _check_int("probe.work", self.work, 0, 100_000_000)
        _check_number("probe.sleep_s", self.sleep_s, 0.0, 600.0)
        for name in ("fail", "crash_marker", "record_dir"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, str) and value):
                raise CampaignError(f"probe.{name} must be a non-empty string or null, got {value!r}")

    @property
    def label(self) -> str:
        return f"probe {self.value:g}"

    def run(self) -> dict[str, Any]:
        if self.record_dir is not None:
            folder = Path(self.record_dir)
            folder.mkdir(parents=True, exist_ok=True)
            (folder / f"{self.key}.{os.getpid()}.{uuid.uuid4().hex}").write_text("ran\n", encoding="utf-8")
        if self.sleep_s:
            time.sleep(self.sleep_s)
        if self.crash_marker is not None and not Path(self.crash_marker).exists():
            Path(self.crash_marker).parent.mkdir(parents=True, exist_ok=True)
            Path(self.crash_marker).write_text(f"killed {os.getpid()}\n", encoding="utf-8")
            os.kill(os.getpid(), signal.SIGKILL)  # as if the machine lost the worker mid-task
        if self.fail is not None:
            raise ProbeFailure(self.fail)
        total = math.fsum(math.sin(self.value * k) for k in range(self.work))
        return {"value": self.value, "square": self.value * self.value, "sum_sin": total}


#: Task type name -> class: the only place task types are named.
TASK_TYPES: dict[str, type[Task]] = {cls.type: cls for cls in (ClosedLoopTask, MonteCarloWireTask, SimulateTask, FitTask,
                                                              LeaveOneOutTask, DesignTask, JointSweepTask, CallTask,
                                                              ProbeTask)}


def task_fields(cls: type[Task]) -> tuple[str, ...]:
    """The campaign-file fields of a task type."""
    return tuple(f.name for f in dataclasses.fields(cls))


def task_from_dict(data: dict[str, Any], origin: str = "task") -> Task:
    """Build a task from its campaign-file object (``type`` and fields); unknown types or fields are an error.

    Lists become tuples for the tuple fields (``scenarios``, ``gains``, ``logs``...); ``origin`` names
    the task in error messages (e.g. ``"RUN.json: tasks[3]"``).
    """
    if not isinstance(data, dict):
        raise CampaignError(f"{origin}: a task is an object with a 'type', got {data!r}")
    kind = data.get("type")
    if kind not in TASK_TYPES:
        raise CampaignError(f"{origin}: unknown task type {kind!r}; known: {', '.join(TASK_TYPES)}")
    cls = TASK_TYPES[kind]
    known = task_fields(cls)
    values = {}
    for name, value in data.items():
        if name == "type":
            continue
        if name not in known:
            raise CampaignError(f"{origin}: unknown field '{name}' of a {kind} task; fields: {', '.join(known)}")
        hint = cls.__dataclass_fields__[name].type
        values[name] = tuple(value) if isinstance(value, list) and "tuple" in str(hint) else value
    try:
        return cls(**values)
    except CampaignError as exc:
        raise CampaignError(f"{origin}: {exc}") from None
    except (SmaOptError, ValueError, TypeError) as exc:
        raise CampaignError(f"{origin}: {kind}: {exc}") from None
