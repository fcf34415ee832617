"""A first-order toy rig with the harness's plant interface (fast: no wire model)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np


class ToyPlant:
    """``tau dy/dt = -gain u - y`` (m; more power moves it down, as a contracting wire), read as a resistance
    ``r0 + y / slope_m_per_ohm`` (ohm), exact per interval (zero-order hold)."""

    def __init__(self, gain_m_per_W: float = 2e-3, tau_s: float = 0.2, rate_hz: float = 400.0, r0_ohm: float = 20.0,
                 slope_m_per_ohm: float = 1e-3) -> None:
        self.gain, self.tau, self.rate_hz = gain_m_per_W, tau_s, rate_hz
        self.r0, self.slope = r0_ohm, slope_m_per_ohm
        self.system = SimpleNamespace(n_wires=1, params=None)
        self.state = np.zeros(1)
        self.time_s = 0.0
        self.origin_m = 0.0

    def truth(self) -> dict[str, float]:
        return {"displacement_m": float(self.state[0]), "resistance_ohm": self.r0 + float(self.state[0]) / self.slope}

    def measure(self) -> np.ndarray:
        return np.array([self.truth()["resistance_ohm"]])

    def step(self, powers, delay_s: float = 0.0) -> None:
        u = float(np.atleast_1d(powers)[0])
        decay = np.exp(-1.0 / (self.rate_hz * self.tau))
        self.state = decay * self.state + (1 - decay) * (-self.gain * u)
        self.time_s += 1.0 / self.rate_hz


class IntegratorPlant(ToyPlant):
    """``y_{k+1} = y_k - b (u_k - u0)`` per sample: with P control from the feedforward ``u0`` the error shrinks by
    ``1 - b kp`` per sample, so ``kp = 1/b`` (deadbeat) is the unique optimum of any sum of squared errors, with
    the integral off."""

    def __init__(self, b_m_per_W: float = 1e-4, u0_W: float = 5.0, rate_hz: float = 400.0) -> None:
        super().__init__(rate_hz=rate_hz)
        self.b, self.u0 = b_m_per_W, u0_W

    def step(self, powers, delay_s: float = 0.0) -> None:
        self.state = self.state - self.b * (float(np.atleast_1d(powers)[0]) - self.u0)
        self.time_s += 1.0 / self.rate_hz
