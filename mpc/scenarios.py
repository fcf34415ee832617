"""The dissertation's closed-loop scenarios, with the automated calibration run on the same plant.

Single SMA-spring (2.2.1, Table 11): 150 MPa pre-stress, calibrated by five 0.1 Hz power
triangles (the 2.1.2 characterisation, 0.008 W/mm peak), PI control on the linear mapping, and
set points: sinusoids at 0.2, 1.0 and 2.0 Hz and a sequence of steps. The text gives neither the
set-point amplitude nor the step levels; we use the middle 70 % of the calibrated full scale
(sinusoids: centre +- 35 %, steps: four levels across it, 1.25 s each).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mpc.controllers import PIController
from mpc.harness import ClosedLoopResult, run_closed_loop
from mpc.plant import Plant, SensorOptions, single_spring_plant
from sma_opt.protocols import per_length
from sma_opt.sensing import LinearMapping, calibrate_linear

#: PI gains of the single SMA-spring baseline (W/m, W/(m s)): tuned by hand on the 0.2 Hz sinusoid
#: and kept for every scenario, as 2.2.1.2 did.
SPRING_PI_GAINS = (3000.0, 30000.0)
#: Table 11 (mm RMS): tracking and measurement error of the dissertation's hardware.
TABLE_11 = {"0.2 Hz": (0.008, 0.021), "1.0 Hz": (0.057, 0.022), "2.0 Hz": (0.176, 0.022), "Step": (0.142, 0.018)}


def calibrate_on_plant(plant: Plant, peak_W: float, frequency_hz: float = 0.1, cycles: int = 5,
                       rest_s: float = 5.0, **options) -> LinearMapping:
    """Cycle the power as a triangle wave, log (power, measured resistance, true displacement), calibrate.

    The displacement is the laser's (true, in the eq. 2.43 frame: zero at the lock);
    the resistance is the sensor's. Ends with ``rest_s`` at zero power, as 2.2.2.2 does.
    """
    origin = plant.origin_m
    steps = int(round(cycles / frequency_hz * plant.rate_hz))
    time, power, resistance, displacement = (np.empty(steps) for _ in range(4))
    for k in range(steps):
        t = k / plant.rate_hz
        phase = (frequency_hz * t) % 1.0
        p = peak_W * (2 * phase if phase < 0.5 else 2 - 2 * phase)
        time[k], power[k] = t, p
        resistance[k] = plant.measure()[0]
        displacement[k] = plant.truth()["displacement_m"] - origin
        plant.step([p])
    for _ in range(int(round(rest_s * plant.rate_hz))):
        plant.step([0.0])
    return calibrate_linear(time, power, resistance, displacement, 1.0 / frequency_hz, **options)


def sinusoid(centre_m: float, amplitude_m: float, frequency_hz: float, start_s: float) -> Callable[[float], float]:
    return lambda t: centre_m + amplitude_m * np.sin(2 * np.pi * frequency_hz * (t - start_s))


def steps(levels_m: list[float], hold_s: float, start_s: float) -> Callable[[float], float]:
    def reference(t: float) -> float:
        index = int((t - start_s) // hold_s) % len(levels_m)
        return levels_m[index]
    return reference


@dataclass(frozen=True)
class ScenarioResult:
    name: str
    result: ClosedLoopResult
    mapping: LinearMapping

    def row(self) -> dict:
        metrics = self.result.metrics()
        text = TABLE_11.get(self.name)
        return {"scenario": self.name, **{k: round(v, 4) for k, v in metrics.items()},
                "text_tracking_rms_mm": text[0] if text else None, "text_measurement_rms_mm": text[1] if text else None}


def single_spring_scenarios(duration_s: float = 10.0, sensor: SensorOptions | None = None,
                            scenarios: tuple[str, ...] = ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"),
                            estimator: str = "mapping") -> list[ScenarioResult]:
    """Table 11's scenarios: PI with the calibrated power limits, fed by the linear mapping or the observer.

    ``estimator="mapping"`` is the dissertation's scheme (eq. 2.44); ``"observer"`` is the EKF
    (:class:`sma_opt.sensing.observer.ResistanceObserver`) on the plant's own constants, started
    from the locked pretreatment state (it does not see the true state after calibration).
    """
    if estimator not in ("mapping", "observer"):
        raise ValueError(f"estimator must be 'mapping' or 'observer', got '{estimator}'")
    plant = single_spring_plant(sensor=sensor)
    lock_state = plant.state.copy()
    peak = per_length(0.008, plant.system.params["wire_length"])
    mapping = calibrate_on_plant(plant, peak)
    start_state, start_time = plant.state.copy(), plant.time_s
    centre = 0.5 * (mapping.displacement_min_m + mapping.displacement_max_m)
    amplitude = 0.35 * mapping.full_scale_m
    out = []
    for name in scenarios:
        plant.state, plant.time_s = start_state.copy(), start_time
        if name == "Step":
            reference = steps([centre - amplitude, centre + 0.3 * amplitude, centre + amplitude, centre - 0.3 * amplitude],
                              1.25, start_time)
        else:
            reference = sinusoid(centre, amplitude, float(name.split()[0]), start_time)
        controller = PIController(*SPRING_PI_GAINS, mapping.power_min_W, mapping.power_max_W, plant.rate_hz)
        if estimator == "mapping":
            def estimate(readings, powers):
                return float(mapping(readings[0]))
        else:
            from sma_opt.sensing.observer import ResistanceObserver

            estimate = ResistanceObserver(plant.system.params, "single_spring",
                                          {"stress_Pa": plant.lock[1], "initial_state": list(lock_state)}, plant.rate_hz)
        result = run_closed_loop(plant, estimate, controller, reference, duration_s,
                                 (mapping.power_min_W, mapping.power_max_W))
        out.append(ScenarioResult(name, result, mapping))
    return out
