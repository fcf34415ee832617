"""The dissertation's feedback controllers, as baselines (2.2.1.2; the opposing pair's PID and the nozzle's PI follow)."""

from __future__ import annotations

from dataclasses import dataclass, field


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
