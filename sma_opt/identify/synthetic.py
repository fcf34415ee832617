"""Synthetic logged tests: a fit model run on given inputs, optionally with Gaussian sensor noise.

The outputs come from the fit's own discretisation (:func:`sma_opt.identify.fit.forward`), so a
noise-free synthetic log is reproduced exactly at the constants that made it: the oracle of the
recovery tests and of ``sma-opt bench fit``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from sma_opt.identify.logs import LoggedTest
from sma_opt.parameters import ParameterSet
from sma_opt.statespace.locked import model_class
from sma_opt.statespace.radau import RadauProblem


def synthetic_log(system: str, params: ParameterSet, inputs: dict[str, np.ndarray], metadata: dict,
                  noise: dict[str, float] | None = None, seed: int = 0, path: str = "synthetic.csv",
                  settings=None) -> LoggedTest:
    """A log of the ``system`` fit model with ``params`` driven by ``inputs``.

    Parameters
    ----------
    system : str
        Fit model name (``constant_stress``, ``single_spring``, ``opposing``).
    params : ParameterSet
        The true constants.
    inputs : dict
        ``time_s`` (s) and the model's input columns (e.g. ``power_W``), SI.
    metadata : dict
        The sidecar fields the model needs (``stress_Pa``, ``initial_state``, ...).
    noise : dict, optional
        Standard deviation per output channel (SI); omitted channels stay exact.
    seed : int
        Seed of the noise generator.
    """
    from sma_opt.identify.fit import FitSettings, forward

    settings = settings or FitSettings()
    log = LoggedTest(path, dict(inputs), dict(metadata))
    model = model_class(system)(params, settings.smoothing, dict(metadata))
    problem = RadauProblem(model, ca.SX.sym("theta", 0), settings.degree)
    states = forward(problem, log, np.zeros(0), model.initial_guess(log))
    n = log.time.size
    outputs = np.array(problem.output.map(n)(states, model.input_matrix(log), np.zeros((0, n))))
    rng = np.random.default_rng(seed)
    columns = dict(log.columns)
    for i, channel in enumerate(problem.channels):
        sigma = (noise or {}).get(channel, 0.0)
        columns[channel] = outputs[i] + (rng.normal(0.0, sigma, n) if sigma > 0 else 0.0)
    return LoggedTest(path, columns, dict(metadata))


def triangle_power(time_s: np.ndarray, peak_W: float, frequency_hz: float) -> np.ndarray:
    """Triangle wave from 0 to ``peak_W`` and back in each period (W)."""
    phase = (frequency_hz * np.asarray(time_s)) % 1.0
    return peak_W * np.where(phase < 0.5, 2 * phase, 2 - 2 * phase)


def single_spring_log(params: ParameterSet, noise: dict[str, float] | None = None, seed: int = 0,
                      duration_s: float = 20.0, sample_rate_hz: float = 10.0) -> LoggedTest:
    """2.1.2.6: a 150 MPa pre-stressed single SMA-spring, 0.1 Hz triangles of 0-0.43 W (Fig. 71-74)."""
    time = np.arange(0.0, duration_s + 1e-9, 1.0 / sample_rate_hz)
    metadata = {"system": "single_spring", "stress_Pa": 150e6, "initial_state": [1.0, 0.0, 295.0]}
    return synthetic_log("single_spring", params, {"time_s": time, "power_W": triangle_power(time, 0.43, 0.1)},
                         metadata, noise, seed, "single_spring_synthetic.csv")


def opposing_log(params: ParameterSet, noise: dict[str, float] | None = None, seed: int = 0,
                 duration_s: float = 20.0, sample_rate_hz: float = 10.0) -> LoggedTest:
    """2.1.3.4-like: both wires pre-stressed to 150 MPa (fully M+), locked, alternating 0.25 W triangles at 0.2 Hz."""
    time = np.arange(0.0, duration_s + 1e-9, 1.0 / sample_rate_hz)
    period = np.floor(0.2 * time + 1e-9)
    wave = triangle_power(time, 0.25, 0.2)
    powers = {"power_W_1": np.where(period % 2 == 0, wave, 0.0), "power_W_2": np.where(period % 2 == 1, wave, 0.0)}
    metadata = {"system": "opposing", "stress_Pa": 150e6, "initial_state": [1.0, 0.0, 295.0] * 2}
    return synthetic_log("opposing", params, {"time_s": time, **powers}, metadata, noise, seed,
                         "opposing_synthetic.csv")
