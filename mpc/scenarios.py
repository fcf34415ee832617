"""The dissertation's closed-loop scenarios, with the automated calibration run on the same plant.

Single SMA-spring (2.2.1, Table 11): 150 MPa pre-stress, calibrated by five 0.1 Hz power
triangles (the 2.1.2 characterisation, 0.008 W/mm peak), PI control on the linear mapping, and
set points: sinusoids at 0.2, 1.0 and 2.0 Hz and a sequence of steps. The text gives neither the
set-point amplitude nor the step levels; we use the middle 70 % of the calibrated full scale
(sinusoids: centre +- 35 %, steps: four levels across it, 1.25 s each).

Opposing pair (2.2.2, Table 12): pre-strained or pre-stressed, 2.2.2.2's calibration, the PID with
the choose rule. The nozzle's scenarios are in :mod:`mpc.nozzle_scenarios`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mpc.controllers import OpposingPID, PIController
from mpc.harness import ClosedLoopResult, run_closed_loop
from mpc.plant import Plant, SensorOptions, opposing_plant, single_spring_plant
from sma_opt.parameters import load_parameters
from sma_opt.protocols import per_length
from sma_opt.sensing import LinearMapping, OpposingMapping, calibrate_linear

#: Controllers of the scenarios: the dissertation's PI/PID, the NMPC and the linear MPC (:mod:`mpc.nmpc`,
#: :mod:`mpc.linear_mpc`).
CONTROLLERS = ("pid", "nmpc", "lmpc")
#: PI gains of the single SMA-spring baseline (W/m, W/(m s)): tuned by hand on the 0.2 Hz sinusoid
#: and kept for every scenario, as 2.2.1.2 did.
SPRING_PI_GAINS = (3000.0, 30000.0)
#: Table 11 (mm RMS): tracking and measurement error of the dissertation's hardware.
TABLE_11 = {"0.2 Hz": (0.008, 0.021), "1.0 Hz": (0.057, 0.022), "2.0 Hz": (0.176, 0.022), "Step": (0.142, 0.018)}


def calibrate_on_plant(plant: Plant, peak_W: float, frequency_hz: float = 0.1, cycles: int = 5,
                       rest_s: float = 5.0, wire: int = 0, observer=None, **options) -> LinearMapping:
    """Cycle one wire's power as a triangle wave (the others off), log, and calibrate its mapping.

    Logs the power, that wire's measured resistance and the true (laser) displacement in the
    eq. 2.43 frame (zero at the lock), then ``calibrate_linear(..., **options)``; ends with
    ``rest_s`` at zero power, as 2.2.2.2 does. An ``observer`` given here runs along (it is
    updated with every reading and the powers applied), as it would on a rig where it runs from
    the pretreatment on.
    """
    origin = plant.origin_m
    steps = int(round(cycles / frequency_hz * plant.rate_hz))
    rest = int(round(rest_s * plant.rate_hz))
    time, power, resistance, displacement = (np.empty(steps) for _ in range(4))
    powers = np.zeros(plant.system.n_wires)
    for k in range(steps + rest):
        reading = plant.measure()
        if observer is not None:
            observer.update(reading, powers)
        if k < steps:
            t = k / plant.rate_hz
            phase = (frequency_hz * t) % 1.0
            p = peak_W * (2 * phase if phase < 0.5 else 2 - 2 * phase)
            time[k], power[k] = t, p
            resistance[k] = reading[wire]
            displacement[k] = plant.truth()["displacement_m"] - origin
            powers = np.zeros(plant.system.n_wires)
            powers[wire] = p
        else:
            powers = np.zeros(plant.system.n_wires)
        plant.step(powers)
    return calibrate_linear(time, power, resistance, displacement, 1.0 / frequency_hz, **options)


def _observer_from_lock(plant: Plant, model: str, params=None, mapped: bool = False):
    """The EKF (on ``params``, default the plant's own constants), started at the known locked state.

    It then runs along through the calibration: at room temperature the resistance cannot tell
    M+ from M- (one resistivity for both), so an observer started later could not find the split.
    ``mapped=True``: the :class:`~sma_opt.sensing.observer.MappedPositionObserver`, which runs on the
    model alone until it is given the calibrated mapping as its sensor.
    """
    from sma_opt.sensing.observer import MappedPositionObserver, ResistanceObserver

    stress = float(plant.truth()["stress_Pa" + plant.system.suffix(0)])
    kind = MappedPositionObserver if mapped else ResistanceObserver
    observer = kind(params or plant.system.params, model, {"stress_Pa": stress, "initial_state": list(plant.state)},
                    plant.rate_hz)
    observer.zero(plant.measure())  # the state is known here: zero the offsets on it
    return observer


def mapped_observer(observer, sensor, noise_m: float | None = None):
    """A copy of the mapping-fed EKF from its state after calibration, reading ``sensor(resistances, powers)``
    trusted to ``noise_m`` (default the observer's)."""
    twin = observer.clone()
    twin.position_sensor = sensor
    if noise_m is not None:
        twin.position_noise_m = noise_m
    return twin


def sinusoid(centre_m: float, amplitude_m: float, frequency_hz: float, start_s: float) -> Callable[[float], float]:
    return lambda t: centre_m + amplitude_m * np.sin(2 * np.pi * frequency_hz * (t - start_s))


def steps(levels_m: list[float], hold_s: float, start_s: float) -> Callable[[float], float]:
    """Levels (m) held ``hold_s`` seconds each in turn from ``start_s``; takes a time (s) or an array of times (one
    call for a predictive controller's whole preview)."""
    levels = np.asarray(levels_m, dtype=float)

    def reference(t):
        index = np.floor_divide(np.asarray(t, dtype=float) - start_s, hold_s).astype(int) % levels.size
        return levels[index] if index.ndim else float(levels[index])
    return reference


@dataclass(frozen=True)
class ScenarioResult:
    name: str
    result: ClosedLoopResult
    mapping: LinearMapping

    def row(self) -> dict:
        metrics = self.result.metrics()
        text = TABLE_11.get(self.name) or TABLE_12.get(tuple(self.name.split(", ")))
        return {"scenario": self.name, **{k: round(v, 4) for k, v in metrics.items()},
                "text_tracking_rms_mm": text[0] if text else None, "text_measurement_rms_mm": text[1] if text else None}


def single_spring_scenarios(duration_s: float = 10.0, sensor: SensorOptions | None = None,
                            scenarios: tuple[str, ...] = ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"),
                            estimator: str = "mapping", observer_params=None, controller: str = "pid",
                            mpc_settings=None, plant_params=None, pre_stress_Pa: float = 150e6,
                            calibration_peak_W_per_mm: float = 0.008,
                            pi_gains: tuple[float, float] = SPRING_PI_GAINS) -> list[ScenarioResult]:
    """Table 11's scenarios: PI with the calibrated power limits, fed by the linear mapping or the observer.

    The rig, by default the dissertation's (``furst2012_single_spring``, 150 MPa, calibrated with
    0.008 W/mm triangles, PI gains :data:`SPRING_PI_GAINS`), can be your own: ``plant_params`` (a
    ParameterSet or a set name or file: the wire and spring the plant simulates), ``pre_stress_Pa`` (Pa,
    the stress at locking), ``calibration_peak_W_per_mm`` (W per mm of wire: the peak of the five 0.1 Hz
    calibration triangles) and ``pi_gains`` (``(kp, ki)`` in W/m and W/(m s)). docs/tutorial.md runs
    these on a 150 um wire and its fitted constants.

    ``estimator="mapping"`` is the dissertation's scheme (eq. 2.44); ``"observer"`` is the EKF
    (:class:`sma_opt.sensing.observer.ResistanceObserver`) on the plant's own constants, started
    at the locked pretreatment state and run through the calibration (see ``_observer_from_lock``);
    ``observer_params`` gives the observer (and an MPC) other constants than the plant's (a model error,
    or fitted constants; default the plant's own).
    ``controller``: ``"pid"`` (the PI), ``"nmpc"`` or ``"lmpc"`` (on the observer's state and
    constants, within the same calibrated power limits as the PI). An MPC needs the model state: with
    ``estimator="mapping"`` it reads it from the mapping-fed EKF (``MappedPositionObserver``: the model
    driven by the powers, corrected by the mapped displacement).
    """
    if estimator not in ("mapping", "observer"):
        raise ValueError(f"estimator must be 'mapping' or 'observer', got '{estimator}'")
    check_controller(controller, estimator)
    if not 0.0 < calibration_peak_W_per_mm <= 1.0:
        raise ValueError(f"calibration_peak_W_per_mm must lie in (0, 1] W/mm, got {calibration_peak_W_per_mm}")
    if len(pi_gains) != 2 or not all(np.isfinite(g) and g >= 0 for g in pi_gains):
        raise ValueError(f"pi_gains must be (kp W/m, ki W/(m s)), finite and >= 0, got {pi_gains!r}")
    plant = single_spring_plant(plant_params or "furst2012_single_spring", pre_stress_Pa, sensor=sensor)
    observer = None
    if estimator == "observer" or controller != "pid":
        observer = _observer_from_lock(plant, "single_spring", observer_params, mapped=estimator == "mapping")
    peak = per_length(calibration_peak_W_per_mm, plant.system.params["wire_length"])
    mapping = calibrate_on_plant(plant, peak, observer=observer)
    start_state, start_time = plant.state.copy(), plant.time_s
    centre = 0.5 * (mapping.displacement_min_m + mapping.displacement_max_m)
    amplitude = 0.35 * mapping.full_scale_m
    model_based = None
    if controller != "pid":
        model_based = model_based_controller(controller, observer, [(mapping.power_min_W, mapping.power_max_W)],
                                              mpc_settings)
    out = []
    for name in scenarios:
        plant.state, plant.time_s = start_state.copy(), start_time
        if name == "Step":
            reference = steps([centre - amplitude, centre + 0.3 * amplitude, centre + amplitude, centre - 0.3 * amplitude],
                              1.25, start_time)
        else:
            reference = sinusoid(centre, amplitude, float(name.split()[0]), start_time)
        def mapped(readings, powers):
            return float(mapping(readings[0]))

        if estimator == "mapping":
            estimate = mapped if controller == "pid" else mapped_observer(observer, mapped)
        else:
            estimate = observer.clone()  # each run from the observer's state after calibration
        if model_based is None:
            control = PIController(*pi_gains, mapping.power_min_W, mapping.power_max_W, plant.rate_hz)
        else:
            control = model_based
            control.attach(estimate)
        result = run_closed_loop(plant, estimate, control, reference, duration_s,
                                 (mapping.power_min_W, mapping.power_max_W))
        out.append(ScenarioResult(name, result, mapping))
    return out


#: PID gains of the opposing-pair baseline (W/m, W/(m s), W s/m): chosen so the loop is stable, then kept.
OPPOSING_PID_GAINS = (600.0, 6000.0, 0.0)
#: Table 12 (mm RMS), resistance-based feedback: tracking and measurement error.
TABLE_12 = {("pre-strain", "0.2 Hz"): (0.033, 0.070), ("pre-strain", "1.0 Hz"): (0.162, 0.093),
            ("pre-strain", "2.0 Hz"): (0.252, 0.079), ("pre-strain", "Step"): (0.077, 0.078),
            ("pre-stress", "0.2 Hz"): (0.042, 0.090), ("pre-stress", "1.0 Hz"): (0.148, 0.109),
            ("pre-stress", "2.0 Hz"): (0.217, 0.102), ("pre-stress", "Step"): (0.075, 0.066)}
#: Table 12 (mm RMS), laser feedback: tracking and measurement (of the resistance mapping) error.
TABLE_12_LASER = {("pre-strain", "0.2 Hz"): (0.024, 0.059), ("pre-strain", "1.0 Hz"): (0.102, 0.084),
                  ("pre-strain", "2.0 Hz"): (0.219, 0.076), ("pre-strain", "Step"): (0.064, 0.043),
                  ("pre-stress", "0.2 Hz"): (0.026, 0.087), ("pre-stress", "1.0 Hz"): (0.121, 0.104),
                  ("pre-stress", "2.0 Hz"): (0.218, 0.099), ("pre-stress", "Step"): (0.067, 0.094)}


def calibrate_opposing(plant: Plant, observer=None, cycles: int = 5) -> OpposingMapping:
    """2.2.2.2's calibration: each wire cycled five times (``cycles``) with 0.25 W triangles at 0.1 Hz, the other off.

    Lower power limit at the highest resistance after the first cycle; no upper limit from the data
    (the opposing wire prevents complete transformation), the controller's 0.32 W ceiling instead;
    the line fitted on the last four cycles.
    """
    wires = [calibrate_on_plant(plant, 0.25, cycles=cycles, wire=i, observer=observer, fit_within_limits=False,
                                lower_from="all",
                                power_ceiling_W=0.32, source=f"opposing calibration, wire {i + 1}") for i in range(2)]
    return OpposingMapping(*wires)


def opposing_scenarios(case: str = "pre-strain", duration_s: float = 10.0, sensor: SensorOptions | None = None,
                       scenarios: tuple[str, ...] = ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"),
                       estimator: str = "mapping", observer_params=None, feedback: str = "resistance",
                       controller: str = "pid", mpc_settings=None, plant_params=None) -> list[ScenarioResult]:
    """Table 12's scenarios: +-0.4 mm about the lock position.

    ``case``: ``"pre-strain"`` (3.47 %) or ``"pre-stress"`` (100 MPa). ``estimator``: the
    opposing mapping (convert rule, 4-point average) or the EKF observer on both wires (on
    ``observer_params``, default the plant's constants). ``feedback``: ``"resistance"`` (the estimate
    closes the loop) or ``"laser"`` (the true displacement does; the estimate is still judged).
    ``controller``: ``"pid"`` (2.2.2.1's PID with the choose rule), ``"nmpc"`` (:class:`mpc.nmpc.NonlinearMPC`
    on the observer's state, the same constants as the observer) or ``"lmpc"``
    (:class:`mpc.linear_mpc.LinearMPC`), on the observer's state, or with ``estimator="mapping"`` on the
    mapping-fed EKF's (the model corrected by the mapped displacement); both use the PID's power limits
    (the calibrated minimum, 0.35 W). ``plant_params``: the rig's constants (default the
    shipped opposing set); the observer and the MPCs keep ``observer_params`` (a model error).
    Steps: -0.4, +0.2, +0.4, -0.2 mm, 1.25 s each (the text's levels are not given).
    """
    if case not in ("pre-strain", "pre-stress"):
        raise ValueError(f"case must be 'pre-strain' or 'pre-stress', got '{case}'")
    if estimator not in ("mapping", "observer"):
        raise ValueError(f"estimator must be 'mapping' or 'observer', got '{estimator}'")
    check_controller(controller, estimator)
    plant = opposing_plant(plant_params or "furst2012_opposing", pre_strain=0.0347 if case == "pre-strain" else None,
                           pre_stress_Pa=100e6 if case == "pre-stress" else None, sensor=sensor)
    if plant_params is not None and observer_params is None:
        observer_params = load_parameters("furst2012_opposing")
    observer = None
    if estimator == "observer" or controller != "pid":
        observer = _observer_from_lock(plant, "opposing", observer_params, mapped=estimator == "mapping")
    mapping = calibrate_opposing(plant, observer)
    start_state, start_time = plant.state.copy(), plant.time_s
    limits = [(lo, 0.35) for lo in mapping.power_min_W]
    model_based = None
    if controller != "pid":
        model_based = model_based_controller(controller, observer, limits, mpc_settings)
    out = []
    for name in scenarios:
        plant.state, plant.time_s = start_state.copy(), start_time
        if name == "Step":
            reference = steps([-0.4e-3, 0.2e-3, 0.4e-3, -0.2e-3], 1.25, start_time)
        else:
            reference = sinusoid(0.0, 0.4e-3, float(name.split()[0]), start_time)
        if estimator == "mapping":
            estimate = OpposingMapping(*mapping.wires)  # a fresh running average per run
            if controller != "pid":
                estimate = mapped_observer(observer, estimate)
        else:
            estimate = observer.clone()  # each run from the observer's state after calibration
        if model_based is None:
            control = OpposingPID(*OPPOSING_PID_GAINS, mapping.power_min_W, plant.rate_hz)
        else:
            control = model_based
            control.attach(estimate)
        result = run_closed_loop(plant, estimate, control, reference, duration_s, (min(mapping.power_min_W), 0.35),
                                 feedback)
        out.append(ScenarioResult(f"{case}, {name}", result, mapping))
    return out


def check_controller(controller: str, estimator: str) -> None:
    """Raise ValueError unless ``controller`` is one of :data:`CONTROLLERS` (``estimator`` is not checked here)."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got '{controller}'")


def model_based_controller(kind: str, observer, limits, settings):
    """The NMPC or linear MPC on the observer's model (constants and lock), for the given power limits."""
    if kind == "nmpc":
        from mpc.nmpc import NonlinearMPC

        return NonlinearMPC(observer.params, observer.system, observer.metadata, limits, settings=settings)
    from mpc.linear_mpc import LinearMPC

    return LinearMPC(observer.params, observer.system, observer.metadata, limits, settings=settings)
