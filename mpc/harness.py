"""Closed-loop runs: plant, sensor, position estimate (mapping or observer), controller and reference at a fixed rate.

Every control step: the sensor reads the resistances, the estimator turns them into a
displacement, the controller picks the powers, the plant advances one interval. The result holds
every signal and the dissertation's metrics (2.45-2.48): RMS tracking error ``E_T = delta_C -
delta_M,res`` and RMS measurement error ``E_M = delta_laser - delta_M,res``, both over the last
three quarters of the run, plus peak power, time spent at or beyond the power limits, and the
computation time per step (estimator plus controller; median and 99th percentile).

Displacements here are the dissertation's ``delta = L0 (eps - eps_pre)`` (eq. 2.43): zero at
the locked pre-strain, negative as the wire contracts.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mpc.plant import Plant


@dataclass(frozen=True)
class ClosedLoopResult:
    """Signals (arrays over the control steps, SI) and metrics of one run."""

    time_s: np.ndarray
    reference_m: np.ndarray
    measured_m: np.ndarray
    true_m: np.ndarray
    power_W: np.ndarray
    resistance_ohm: np.ndarray
    compute_s: np.ndarray
    power_limits_W: tuple[float, float]
    feedback_m: np.ndarray | None = None  # what the controller saw, if not measured_m (laser feedback)

    def _tail(self) -> slice:
        return slice(self.time_s.size // 4, None)  # the last three quarters

    @property
    def tracking_rms_m(self) -> float:
        """Eq. 2.45 (resistance feedback) or 2.48 (laser feedback): set point minus the fed-back measurement."""
        fed_back = self.measured_m if self.feedback_m is None else self.feedback_m
        e = (self.reference_m - fed_back)[self._tail()]
        return float(np.sqrt(np.mean(e ** 2)))

    @property
    def measurement_rms_m(self) -> float:
        e = (self.true_m - self.measured_m)[self._tail()]
        return float(np.sqrt(np.mean(e ** 2)))

    @property
    def true_tracking_rms_m(self) -> float:
        """Against the true displacement (what a laser would call the tracking error)."""
        e = (self.reference_m - self.true_m)[self._tail()]
        return float(np.sqrt(np.mean(e ** 2)))

    def metrics(self) -> dict[str, float]:
        powers = np.atleast_2d(self.power_W.T).T if self.power_W.ndim == 1 else self.power_W
        lo, hi = self.power_limits_W
        at_limit = np.any((powers >= hi - 1e-12) | (powers <= lo + 1e-12), axis=1)
        beyond = np.any((powers > hi + 1e-12) | (powers < lo - 1e-12), axis=1)
        dt = float(np.median(np.diff(self.time_s))) if self.time_s.size > 1 else 0.0
        return {
            "tracking_rms_mm": 1e3 * self.tracking_rms_m,
            "measurement_rms_mm": 1e3 * self.measurement_rms_m,
            "true_tracking_rms_mm": 1e3 * self.true_tracking_rms_m,
            "peak_power_W": float(np.max(powers)),
            "time_at_power_limit_s": float(np.count_nonzero(at_limit) * dt),
            "time_beyond_power_limit_s": float(np.count_nonzero(beyond) * dt),
            "compute_median_us": 1e6 * float(np.median(self.compute_s)),
            "compute_p99_us": 1e6 * float(np.percentile(self.compute_s, 99)),
        }


def run_closed_loop(plant: Plant, estimate: Callable[[np.ndarray, np.ndarray], float],
                    controller: Callable[[float, float], float], reference: Callable[[float], float],
                    duration_s: float, power_limits_W: tuple[float, float], feedback: str = "resistance") -> ClosedLoopResult:
    """Run the loop for ``duration_s`` at the plant's rate.

    ``estimate(resistances, last_powers) -> displacement`` (m, the eq. 2.43 frame) is the mapping
    or the observer; ``controller(reference, measured) -> power`` (W); ``reference(t)`` in m.
    ``feedback="laser"`` feeds the controller the true displacement instead (Table 12's laser
    runs); the resistance-based estimate still runs and is what the measurement error judges.
    """
    if feedback not in ("resistance", "laser"):
        raise ValueError(f"feedback must be 'resistance' or 'laser', got '{feedback}'")
    steps = int(round(duration_s * plant.rate_hz))
    if steps < 4:
        raise ValueError(f"duration_s = {duration_s} gives fewer than 4 control steps at {plant.rate_hz} Hz")
    origin = plant.origin_m
    n = plant.system.n_wires
    out = {k: np.empty(steps) for k in ("time", "reference", "measured", "true", "compute", "fed_back")}
    powers = np.empty((steps, n))
    resistances = np.empty((steps, n))
    last = np.zeros(n)
    for k in range(steps):
        t = plant.time_s
        reading = plant.measure()
        begin = time.perf_counter()
        measured = float(estimate(reading, last))
        target = float(reference(t))
        true = plant.truth()["displacement_m"] - origin
        fed_back = measured if feedback == "resistance" else true
        power = controller(target, fed_back)
        out["compute"][k] = time.perf_counter() - begin
        last = np.atleast_1d(np.asarray(power, dtype=float))
        out["time"][k], out["reference"][k], out["measured"][k] = t, target, measured
        out["true"][k], out["fed_back"][k] = true, fed_back
        powers[k] = last
        resistances[k] = reading
        plant.step(last)
    return ClosedLoopResult(out["time"], out["reference"], out["measured"], out["true"],
                            powers[:, 0] if n == 1 else powers,
                            resistances[:, 0] if n == 1 else resistances, out["compute"], power_limits_W,
                            None if feedback == "resistance" else out["fed_back"])
