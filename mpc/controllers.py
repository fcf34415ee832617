"""The dissertation's feedback controllers, as baselines (2.2.1.2; the opposing pair's PID and the nozzle's PI follow)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PIController:
    """PI on the displacement error with the mapping's power limits (2.2.1.2, Fig. 114).

    ``power = clip(P_ff + Kp e + Ki integral(e), P_min, P_max)`` with ``e = sign (reference -
    measured)``; ``sign = -1`` where more power moves the displacement down (a contracting wire
    with ``delta = L0 (eps - eps_pre)``, eq. 2.43). The integral stops while the output is at a
    limit and the error would push it further (no wind-up).

    Attributes (SI): ``kp`` (W/m), ``ki`` (W/(m s)), ``power_min_W``, ``power_max_W``, ``rate_hz``.
    """

    kp: float
    ki: float
    power_min_W: float
    power_max_W: float
    rate_hz: float
    sign: float = -1.0
    feedforward_W: float | None = None
    integral: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        if not 0.0 <= self.power_min_W < self.power_max_W:
            raise ValueError(f"need 0 <= power_min_W < power_max_W, got {self.power_min_W}, {self.power_max_W}")
        if self.kp < 0 or self.ki < 0:
            raise ValueError(f"PI gains must be >= 0, got kp={self.kp}, ki={self.ki}")
        if self.feedforward_W is None:
            self.feedforward_W = 0.5 * (self.power_min_W + self.power_max_W)

    def __call__(self, reference_m: float, measured_m: float) -> float:
        """The power (W) for the next control interval."""
        error = self.sign * (reference_m - measured_m)
        candidate = self.integral + error / self.rate_hz
        raw = self.feedforward_W + self.kp * error + self.ki * candidate
        if self.power_min_W <= raw <= self.power_max_W or (raw > self.power_max_W and error < 0) or \
                (raw < self.power_min_W and error > 0):
            self.integral = candidate
        power = self.feedforward_W + self.kp * error + self.ki * self.integral
        return min(max(power, self.power_min_W), self.power_max_W)


@dataclass
class OpposingPID:
    """The opposing pair's PID with the "choose" rule (2.2.2.1).

    ``u = -(Kp e + Ki integral(e) + Kd de/dt)`` with ``e = reference - measured``: a negative
    tracking error (the junction must move towards wire 1, which contracts when heated) gives
    ``u > 0``, applied to wire 1; a positive one is negated and applied to wire 2. Each wire
    always gets at least its minimum power; the powered one gets ``|u|`` up to the 0.32 W ceiling,
    or the 0.35 W burst while ``|e|`` exceeds 0.2 mm. The integral stops while the output is
    clipped and the error would push it further.

    Attributes (SI): ``kp`` (W/m), ``ki`` (W/(m s)), ``kd`` (W s/m), ``power_min_W`` (per wire).
    """

    kp: float
    ki: float
    kd: float
    power_min_W: tuple[float, float]
    rate_hz: float
    ceiling_W: float = 0.32
    burst_W: float = 0.35
    burst_error_m: float = 0.2e-3
    integral: float = field(default=0.0, init=False)
    _last_error: float | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        if any(p < 0 or p >= self.ceiling_W for p in self.power_min_W):
            raise ValueError(f"minimum powers must lie in [0, {self.ceiling_W}) W, got {self.power_min_W}")
        if not self.ceiling_W <= self.burst_W:
            raise ValueError(f"burst_W ({self.burst_W}) must be at least ceiling_W ({self.ceiling_W})")

    def limit(self, error: float) -> float:
        return self.burst_W if abs(error) > self.burst_error_m else self.ceiling_W

    def __call__(self, reference_m: float, measured_m: float) -> list[float]:
        error = reference_m - measured_m
        derivative = 0.0 if self._last_error is None else (error - self._last_error) * self.rate_hz
        self._last_error = error
        candidate = self.integral + error / self.rate_hz
        u = -(self.kp * error + self.ki * candidate + self.kd * derivative)
        if abs(u) <= self.limit(error) or (u > 0) != (error < 0):
            self.integral = candidate
        u = -(self.kp * error + self.ki * self.integral + self.kd * derivative)
        wire = 0 if u > 0 else 1
        powers = list(self.power_min_W)
        powers[wire] = min(max(abs(u), self.power_min_W[wire]), self.limit(error))
        return powers


@dataclass
class NozzlePI:
    """The nozzle's three-channel PI (2.2.3.2): the single SMA-spring's PI on each actuator's deflection.

    The commanded and measured tip positions [x, y] are turned into deflections along the two
    actuators whose axes bound each point (eq. 2.53-2.55, corrected); each channel's PI drives its
    deflection, within its own power limits, from a feedforward at its lower limit (a channel not
    needed stays cool).
    """

    kp: float
    ki: float
    power_limits_W: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    rate_hz: float
    channels: list = field(init=False)

    def __post_init__(self) -> None:
        self.channels = [PIController(self.kp, self.ki, lo, hi, self.rate_hz, sign=1.0, feedforward_W=lo)
                         for lo, hi in self.power_limits_W]

    def __call__(self, reference_xy, measured_xy) -> list[float]:
        from sma_opt.sensing.nozzle_frame import xy_to_deltas

        wanted = xy_to_deltas(*np.asarray(reference_xy, dtype=float))
        seen = xy_to_deltas(*np.asarray(measured_xy, dtype=float))
        return [pi(float(w), float(m)) for pi, w, m in zip(self.channels, wanted, seen)]
