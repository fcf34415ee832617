"""Closed-loop runs: plant, sensor, position estimate (mapping or observer), controller and reference at a fixed rate.

Every control step: the sensor reads the resistances, the estimator turns them into a
displacement, the controller picks the powers, the plant advances one interval. The result holds
every signal and the metrics, RMS over the last three quarters of the run:

- true tracking error (the headline): set point minus the plant's true position;
- measurement error (eq. 2.46): the plant's true position minus the estimate;
- estimate-based tracking error (eqs. 2.45 / 2.48, the dissertation's): set point minus the signal fed
  back; named ``estimate_tracking_rms_mm``, never a headline (a wrong estimate hides its error there);

plus peak power, time spent at or beyond the power limits, and the computation time per sample
(estimator plus controller: median, 99th percentile, maximum and the share of samples over the
control period). With ``compute_delay=True`` that measured time is also a delay of the plant: the
previous powers stay on for it before the new ones apply.

Displacements here are the dissertation's ``delta = L0 (eps - eps_pre)`` (eq. 2.43): zero at
the locked pre-strain, negative as the wire contracts.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mpc.plant import Plant


def rms_window(samples: int) -> slice:
    """The samples every closed-loop RMS is taken over, of a run of ``samples``: the last three quarters (the first
    quarter is the start-up transient)."""
    return slice(samples // 4, None)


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
    controller_s: np.ndarray | None = None  # the controller's share of compute_s
    #: The plant's hottest wire (K) and highest wire stress (Pa) at each sample (NaN where not recorded).
    peak_temperature_K: np.ndarray | None = None
    peak_stress_Pa: np.ndarray | None = None

    def _tail(self) -> slice:
        return rms_window(self.time_s.size)

    def _rms(self, a: np.ndarray, b: np.ndarray) -> float:
        """RMS over the last three quarters of ``a - b`` (its Euclidean norm for vector positions)."""
        e = (a - b)[self._tail()]
        squared = e ** 2 if e.ndim == 1 else np.sum(e ** 2, axis=1)
        return float(np.sqrt(np.mean(squared)))

    @property
    def true_tracking_rms_m(self) -> float:
        """The headline tracking error: set point minus the plant's true position (what a laser sees)."""
        return self._rms(self.reference_m, self.true_m)

    @property
    def measurement_rms_m(self) -> float:
        """Eq. 2.46: the plant's true position minus the resistance-based estimate."""
        return self._rms(self.true_m, self.measured_m)

    @property
    def estimate_tracking_rms_m(self) -> float:
        """Eq. 2.45 (resistance feedback) or 2.48 (laser feedback): set point minus the fed-back signal.

        Estimate-based: what the controller believes its error is. Not a headline figure (an estimator
        that is wrong hides its error here); :attr:`true_tracking_rms_m` is.
        """
        return self._rms(self.reference_m, self.measured_m if self.feedback_m is None else self.feedback_m)

    @property
    def period_s(self) -> float:
        """The control period (s): the median interval of the time stamps."""
        return float(np.median(np.diff(self.time_s))) if self.time_s.size > 1 else float("nan")

    def step_timing(self) -> dict[str, float]:
        """Estimator plus controller time per sample against the control period.

        Returns
        -------
        dict
            ``median_ms``, ``p99_ms``, ``max_ms`` (ms) and ``over_period_share`` (the fraction of
            samples whose estimator plus controller time exceeded the period).
        """
        c = self.compute_s
        return {"median_ms": 1e3 * float(np.median(c)), "p99_ms": 1e3 * float(np.percentile(c, 99)),
                "max_ms": 1e3 * float(np.max(c)), "over_period_share": float(np.mean(c > self.period_s))}

    def metrics(self) -> dict[str, float]:
        """True tracking error, measurement error (mm RMS), estimate-based tracking error (named so), power use and
        the time per sample (estimator plus controller)."""
        powers = np.atleast_2d(self.power_W.T).T if self.power_W.ndim == 1 else self.power_W
        lo, hi = self.power_limits_W
        at_limit = np.any((powers >= hi - 1e-12) | (powers <= lo + 1e-12), axis=1)
        beyond = np.any((powers > hi + 1e-12) | (powers < lo - 1e-12), axis=1)
        dt = self.period_s if self.time_s.size > 1 else 0.0
        timing = self.step_timing()
        return {
            "true_tracking_rms_mm": 1e3 * self.true_tracking_rms_m,
            "measurement_rms_mm": 1e3 * self.measurement_rms_m,
            "estimate_tracking_rms_mm": 1e3 * self.estimate_tracking_rms_m,
            "peak_power_W": float(np.max(powers)),
            "time_at_power_limit_s": float(np.count_nonzero(at_limit) * dt),
            "time_beyond_power_limit_s": float(np.count_nonzero(beyond) * dt),
            "compute_median_us": 1e6 * float(np.median(self.compute_s)),
            "compute_p99_us": 1e6 * float(np.percentile(self.compute_s, 99)),
            "step_max_ms": timing["max_ms"],
            "over_period_share": timing["over_period_share"],
            **({} if self.peak_temperature_K is None else {
                "peak_temperature_K": float(np.max(self.peak_temperature_K)),
                "peak_stress_MPa": 1e-6 * float(np.max(self.peak_stress_Pa))}),
            **({} if self.controller_s is None else {
                "controller_median_us": 1e6 * float(np.median(self.controller_s)),
                "controller_p99_us": 1e6 * float(np.percentile(self.controller_s, 99))}),
        }


def run_closed_loop(plant: Plant, estimate: Callable, controller: Callable, reference: Callable,
                    duration_s: float, power_limits_W: tuple[float, float], feedback: str = "resistance",
                    position: Callable[[Plant], object] | None = None,
                    compute_delay: bool = False) -> ClosedLoopResult:
    """Run the loop for ``duration_s`` at the plant's rate.

    ``estimate(resistances, last_powers) -> position`` is the mapping or the observer;
    ``controller(reference, measured) -> powers`` (W); ``reference(t)``; a controller with a
    ``set_preview`` method is given ``ahead -> reference(t + ahead)`` before each call (MPC preview). Positions are the eq.
    2.43 displacement (m, a number) by default, or whatever ``position(plant)`` returns as the true
    one (the nozzle's tip [x, y] in m); errors of vector positions are their Euclidean norms.
    ``feedback="laser"`` feeds the controller the true position instead (Table 12's laser runs);
    the resistance-based estimate still runs and is what the measurement error judges.
    ``compute_delay=True``: the estimator plus controller time measured for each sample delays the new
    powers by as much within the interval (the previous powers stay on meanwhile; at most one period).
    """
    if feedback not in ("resistance", "laser"):
        raise ValueError(f"feedback must be 'resistance' or 'laser', got '{feedback}'")
    steps = int(round(duration_s * plant.rate_hz))
    if steps < 4:
        raise ValueError(f"duration_s = {duration_s} gives fewer than 4 control steps at {plant.rate_hz} Hz")
    origin = plant.origin_m
    if position is None:
        def position(p: Plant) -> float:
            return p.truth()["displacement_m"] - origin
    n = plant.system.n_wires
    # the plant's limits as a test rig would log them, where its model has them (a wire system's temperatures and
    # stresses; a toy plant has neither)
    names = plant.system.state_names() if hasattr(plant.system, "state_names") else []
    hot = [i for i, name in enumerate(names) if name.startswith("temperature")]
    peak_temperature, peak_stress = np.full(steps, np.nan), np.full(steps, np.nan)
    times, compute, controller_time = np.empty(steps), np.empty(steps), np.empty(steps)
    signals: dict[str, list] = {"reference": [], "measured": [], "true": [], "fed_back": []}
    powers = np.empty((steps, n))
    resistances = np.empty((steps, n))
    last = np.zeros(n)
    for k in range(steps):
        t = plant.time_s
        reading = plant.measure()
        true = np.asarray(position(plant), dtype=float)  # the laser or camera: not the controller's time
        if hot:
            peak_temperature[k] = float(np.max(plant.state[hot]))
            peak_stress[k] = max(v for name, v in plant.truth().items() if name.startswith("stress_Pa"))
        target = np.asarray(reference(t), dtype=float)
        begin = time.perf_counter()
        measured = np.asarray(estimate(reading, last), dtype=float)
        if hasattr(controller, "set_preview"):  # a predictive controller sees the set point ahead
            controller.set_preview(lambda ahead, now=t: reference(now + ahead))
        fed_back = measured if feedback == "resistance" else true
        control_begin = time.perf_counter()
        power = controller(target if target.ndim else float(target), fed_back if fed_back.ndim else float(fed_back))
        done = time.perf_counter()
        compute[k], controller_time[k] = done - begin, done - control_begin
        last = np.atleast_1d(np.asarray(power, dtype=float))
        times[k] = t
        for name, value in (("reference", target), ("measured", measured), ("true", true), ("fed_back", fed_back)):
            signals[name].append(value)
        powers[k] = last
        resistances[k] = reading
        plant.step(last, compute[k] if compute_delay else 0.0)
    arrays = {name: np.array(values) for name, values in signals.items()}
    return ClosedLoopResult(times, arrays["reference"], arrays["measured"], arrays["true"],
                            powers[:, 0] if n == 1 else powers,
                            resistances[:, 0] if n == 1 else resistances, compute, power_limits_W,
                            None if feedback == "resistance" else arrays["fed_back"], controller_time,
                            peak_temperature if hot else None, peak_stress if hot else None)
