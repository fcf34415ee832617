"""Logged tests made by the independent integrator: CVODES runs (:func:`sma_opt.simulate.simulate`) as logs.

The recovery tests fit these rather than logs of the fit's own Radau IIA discretisation
(:mod:`sma_opt.identify.synthetic`), so that an error shared by the fit and its data generator
cannot pass unseen: the two sides share the model equations (the same smoothed rates,
:class:`~sma_opt.model.rates.RateSmoothing`, so the comparison measures the discretisation alone)
but not the time stepping. A fit at the true constants then reproduces these logs only to the
discretisation error of the log's sample interval, which each test states.

Each maker simulates at ``sample_rate_hz`` (tolerances ``rtol = 1e-10``, ``atol = 1e-12``), so the
log's samples are the integrator's output points (no interpolation), and starts the log at the
lock (:func:`sma_opt.identify.logs.log_from_simulation`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sma_opt.identify.logs import LoggedTest, log_from_simulation
from sma_opt.model.rates import RateSmoothing
from sma_opt.parameters import ParameterSet
from sma_opt.protocols import AlternatingActuation, PreStress, Protocol, TrianglePower
from sma_opt.protocols.steps import LevelProfile, PowerProfile, Segment, Step
from sma_opt.simulate import SimulationSettings, simulate

#: CVODES tolerances of the reference runs: far below the Radau discretisation error they measure.
REFERENCE_RTOL, REFERENCE_ATOL = 1e-10, 1e-12


@dataclass(frozen=True)
class HeldStressTriangle(Step):
    """Triangle waves of power (0 -> ``amplitude_W`` -> 0) with the previous boundary condition held.

    After a :class:`~sma_opt.protocols.PreStress` this is a constant-stress thermal cycle of a
    single wire: the electrical analogue of an oven test.
    """

    amplitude_W: float
    frequency_hz: float
    cycles: int = 1

    def segments(self, n_wires: int) -> list[Segment]:
        power = PowerProfile("triangle", (0.0,) * n_wires, (self.amplitude_W,) * n_wires, self.frequency_hz)
        return [Segment(self.cycles / self.frequency_hz, None, LevelProfile(), power, "held-stress triangle power")]

    def describe(self) -> str:
        return (f"held stress, {self.cycles} triangle cycle(s) of 0-{self.amplitude_W:g} W at {self.frequency_hz:g} Hz")


def _settings(sample_rate_hz: float) -> SimulationSettings:
    return SimulationSettings(sample_rate_hz=sample_rate_hz, rtol=REFERENCE_RTOL, atol=REFERENCE_ATOL)


def _with_noise(log: LoggedTest, noise: dict[str, float] | None, seed: int) -> LoggedTest:
    if not noise:
        return log
    rng = np.random.default_rng(seed)
    columns = dict(log.columns)
    for channel, sigma in noise.items():
        if sigma > 0:
            columns[channel] = columns[channel] + rng.normal(0.0, sigma, log.time.size)
    return LoggedTest(log.path, columns, dict(log.metadata))


def constant_stress_log(params: ParameterSet, stress_Pa: float, noise: dict[str, float] | None = None, seed: int = 0,
                        amplitude_W: float = 0.2, period_s: float = 120.0, sample_rate_hz: float = 0.5,
                        smoothing: RateSmoothing | None = None) -> LoggedTest:
    """One constant-stress thermal cycle of a single wire, heated by a triangle of power (CVODES).

    The wire starts in M+ at 295 K, is loaded to ``stress_Pa`` in 1 s and held there while one
    power triangle of ``amplitude_W`` (0.2 W: about 300 to 430 K for the 100 um tensile wire in
    still air) over ``period_s`` heats and cools it; the log (from the start of the triangle) has
    ``temperature_K`` as input and ``strain`` referred to hot austenite, sampled at
    ``sample_rate_hz``. ``noise`` adds Gaussian noise per channel (SI).
    """
    protocol = Protocol((PreStress(stress_Pa, 1.0), HeldStressTriangle(amplitude_W, 1.0 / period_s)),
                        f"constant stress {stress_Pa / 1e6:g} MPa thermal cycle")
    run = simulate("single_wire", params, protocol, initial_state=[1.0, 0.0, 295.0], settings=_settings(sample_rate_hz),
                   smoothing=smoothing or RateSmoothing())
    log = log_from_simulation(run, "constant_stress", 1, modulus_austenite=params["modulus_austenite"],
                              path=f"cvodes_{stress_Pa / 1e6:.0f}MPa.csv")
    return _with_noise(log, noise, seed)


def single_spring_log(params: ParameterSet, noise: dict[str, float] | None = None, seed: int = 0,
                      duration_s: float = 20.0, sample_rate_hz: float = 10.0,
                      smoothing: RateSmoothing | None = None) -> LoggedTest:
    """2.1.2.6 by CVODES: a 150 MPa pre-stressed single SMA-spring, locked, 0.1 Hz triangles of 0-0.43 W.

    The same experiment as :func:`sma_opt.identify.synthetic.single_spring_log`.
    """
    cycles = max(1, int(round(duration_s * 0.1)))
    protocol = Protocol((PreStress(150e6, 0.1), TrianglePower(0.43, 0.1, cycles)), "single spring 2.1.2.6")
    run = simulate("single_spring", params, protocol, initial_state=[1.0, 0.0, 295.0], settings=_settings(sample_rate_hz),
                   smoothing=smoothing or RateSmoothing())
    return _with_noise(log_from_simulation(run, "single_spring", 1, path="single_spring_cvodes.csv"), noise, seed)


def opposing_log(params: ParameterSet, noise: dict[str, float] | None = None, seed: int = 0,
                 duration_s: float = 20.0, sample_rate_hz: float = 10.0,
                 smoothing: RateSmoothing | None = None) -> LoggedTest:
    """2.1.3.4-like by CVODES: both wires pre-stressed to 150 MPa (M+), locked, alternating 0.25 W triangles at 0.2 Hz.

    The same experiment as :func:`sma_opt.identify.synthetic.opposing_log`.
    """
    rounds = max(1, int(round(duration_s * 0.2 / 2)))
    protocol = Protocol((PreStress(150e6, 0.1), AlternatingActuation(0.25, 0.2, rounds)), "opposing pair 2.1.3.4")
    run = simulate("opposing", params, protocol, initial_state=[1.0, 0.0, 295.0] * 2, settings=_settings(sample_rate_hz),
                   smoothing=smoothing or RateSmoothing())
    return _with_noise(log_from_simulation(run, "opposing", 1, path="opposing_cvodes.csv"), noise, seed)


def discretisation_error(log: LoggedTest, system: str, params: ParameterSet, settings=None) -> dict[str, float]:
    """RMS of the fit model's prediction at ``params`` against ``log``, per channel, relative to the channel's range.

    On a noise-free log of :mod:`sma_opt.identify.simulated` at the true constants this is the
    discretisation error of the fit's Radau IIA steps at the log's sample interval.
    """
    from sma_opt.identify.fit import predict

    predicted = predict(log, system, params, settings)
    return {channel: value / float(np.ptp(log[channel])) for channel, value in predicted["rms"][log.name].items()}
