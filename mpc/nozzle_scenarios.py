"""The nozzle joint's calibration and closed-loop scenarios (2.2.3): Fig. 148 (uncoupled) and Fig. 149 (power-coupled).

Calibration follows 2.2.3.1 on the simulated rig, the true tip position standing in for the
camera: per channel, erase the wires' memory, cycle the channel to find its power limits, cycle it
between them and fit the resistance-deflection line (eq. 2.56). The power-coupled procedure
repeats the line fit with a constant ``0.25 P_upper`` and ``0.5 P_upper`` on each other channel and
takes the sensitivities of eqs. 2.57-2.58 as the slopes of the coefficients against that power.
The scenarios run the three-channel PI (2.2.3.2) on the Mercedes star and a circle, fed by the
uncoupled mapping, the power-coupled mapping or the EKF observer on the nozzle model.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mpc.controllers import NozzlePI
from mpc.harness import run_closed_loop
from mpc.plant import Plant, SensorOptions, nozzle_plant
from mpc.scenarios import ScenarioResult
from sma_opt.sensing import LinearMapping, NozzleMapping, calibrate_linear

#: PI gains of the nozzle channels (W/m, W/(m s)): set once, kept (2.2.3.2 did not optimise them either).
NOZZLE_PI_GAINS = (30.0, 300.0)
#: The power levels held on a coupling channel, as fractions of its upper limit (2.2.3.1, coupled procedure).
COUPLING_LEVELS = (0.25, 0.5)
NOZZLE_ESTIMATORS = ("mapping", "coupled", "observer")
#: How far the mapping-fed EKF trusts the uncoupled mapping's tip position (m, as white noise per 400 Hz sample).
#: The mapping's error (about 1 mm RMS) is hysteresis, correlated over about a second, not white: read as
#: white 1 mm at 400 Hz the EKF would average it down to 0.05 mm within a second and follow the mapping's
#: bias (seen: 2.7 mm estimate error on the circle). The white-noise equivalent of sigma correlated over
#: tau at rate f is about sigma sqrt(2 tau f) = 28 mm; 20 mm measured better than 1 mm on both shapes
#: (star 1.12 -> 0.63 mm, circle 2.44 -> 1.83 mm true tracking error).
MAPPED_TIP_NOISE_M = 2e-2


def _run_powers(plant: Plant, powers_of_t: Callable[[float], np.ndarray], duration_s: float, channel: int,
                observer=None) -> np.ndarray:
    """Drive the plant with ``powers_of_t(t)``; log time, channel power, channel resistance and tip (x, y).

    An ``observer`` (or a list of them) given here is updated with every reading and the powers applied.
    """
    observers = observer if isinstance(observer, list) else ([] if observer is None else [observer])
    steps = int(round(duration_s * plant.rate_hz))
    log = np.empty((steps, 5))
    last = np.zeros(3)
    for k in range(steps):
        t = k / plant.rate_hz
        reading = plant.measure()
        for o in observers:
            o.update(reading, last)
        last = np.asarray(powers_of_t(t), dtype=float)
        truth = plant.truth()
        log[k] = (t, last[channel], reading[channel], truth["tip_x_m"], truth["tip_y_m"])
        plant.step(last)
    return log


def _triangle(t: float, low: float, high: float, frequency_hz: float) -> float:
    phase = (frequency_hz * t) % 1.0
    return low + (high - low) * (2 * phase if phase < 0.5 else 2 - 2 * phase)


def _deflections(log: np.ndarray, channel: int) -> np.ndarray:
    from sma_opt.sensing.nozzle_frame import xy_to_deltas

    return np.array([xy_to_deltas(x, y)[channel] for x, y in log[:, 3:5]])


def _channel_limits(plant: Plant, channel: int, erase_W: float, amplitude_W: float, frequency_hz: float, cycles: int,
                    deflection_needed_m: float, onset_fraction: float, observer=None) -> tuple[float, float]:
    """Steps 1-2: erase, cycle ``0..amplitude_W``, read the lower and upper power limits (W)."""
    period = 1.0 / frequency_hz
    _run_powers(plant, lambda t: np.full(3, erase_W if t < 5.0 else 0.0), 10.0, channel, observer)

    def powers(t):
        p = np.zeros(3)
        p[channel] = _triangle(t, 0.0, amplitude_W, frequency_hz)
        return p

    log = _run_powers(plant, powers, cycles * period, channel, observer)
    kept = log[log[:, 0] >= period]
    delta = _deflections(kept, channel)
    rising = np.gradient(kept[:, 1]) > 0
    reach = min(deflection_needed_m, float(delta[rising].max()))
    upper = float(kept[rising][np.argmax(delta[rising] >= reach - 1e-12), 1])
    # where the deflection is back at its start on each cooling half-cycle (the reverse transformation
    # done): with the wires' hysteresis the deflection starts on heating at a power from which the
    # wire could not cool back, as for the single SMA-spring (docs/corrections.md, assumptions)
    onsets = []
    span = np.ptp(delta)
    for c in range(1, cycles):
        start = (kept[:, 0] >= c * period) & (kept[:, 0] < c * period + 0.5 / plant.rate_hz + 1e-12)
        falling = ~rising & (kept[:, 0] >= (c + 0.5) * period) & (kept[:, 0] < (c + 1) * period)
        if not start.any() or np.count_nonzero(falling) < 2:
            continue
        back = delta[falling] <= delta[start][0] + onset_fraction * span
        if back.any():
            onsets.append(float(kept[falling][np.argmax(back), 1]))
    lower = float(np.median(onsets)) if onsets else 0.0
    if not upper > lower:
        raise ValueError(f"nozzle calibration, channel {channel + 1}: no deflection between 0 and {amplitude_W} W")
    return lower, upper


def _channel_line(plant: Plant, channel: int, lower: float, upper: float, frequency_hz: float, cycles: int,
                  held: dict[int, float] | None = None, observer=None) -> LinearMapping:
    """Step 3: erase at the upper limit, cycle between the limits (``held`` channels at constant powers, W), fit."""
    period = 1.0 / frequency_hz
    held = held or {}

    def rest(t):
        p = np.full(3, upper) if t < 5.0 else np.zeros(3)
        if t >= 5.0:  # the held powers settle during the rest
            for j, value in held.items():
                p[j] = value
        return p

    def cycling(t):
        p = np.zeros(3)
        for j, value in held.items():
            p[j] = value
        p[channel] = _triangle(t, lower, upper, frequency_hz)
        return p

    _run_powers(plant, rest, 10.0, channel, observer)
    log = _run_powers(plant, cycling, cycles * period, channel, observer)
    label = "" if not held else " with " + ", ".join(f"{v:.3f} W on channel {j + 1}" for j, v in held.items())
    fitted = calibrate_linear(log[:, 0], log[:, 1], log[:, 2], _deflections(log, channel), period,
                              power_ceiling_W=upper, fit_within_limits=False,
                              source=f"nozzle calibration, channel {channel + 1}{label}")
    return LinearMapping(fitted.slope_m_per_ohm, fitted.offset_m, lower, upper, fitted.displacement_min_m,
                         fitted.displacement_max_m, fitted.source)


def calibrate_nozzle(plant: Plant, erase_W: float = 0.25, amplitude_W: float = 0.27, frequency_hz: float = 0.1,
                     cycles: int = 5, deflection_needed_m: float = 6e-3, onset_fraction: float = 0.02,
                     coupled: bool = False, observer=None) -> NozzleMapping:
    """2.2.3.1's sensor mapping procedure, channel by channel, the camera being the true tip position.

    1. all three actuators at ``erase_W`` for 5 s, then 5 s off (erase the wires' memory);
    2. five 0.1 Hz triangles of ``amplitude_W`` on the channel; its deflection from the tip (x, y)
       by eq. 2.53-2.55 (corrected); after the first cycle, the upper power limit is the power where
       the deflection first reaches ``deflection_needed_m`` (6 mm in the text; the largest reached if
       less) and the lower limit the power at which, cooling, it is back within ``onset_fraction`` of
       its range of the cycle's start (the median over the kept cycles);
    3. all three at the channel's upper limit for 5 s, 5 s off; five triangles between the limits;
       the line through (R, delta) after the first cycle is the channel's mapping (eq. 2.56).

    ``coupled=True`` adds the power-coupled procedure: step 3 again for every channel ``i`` with
    each other channel ``j`` held at ``0.25`` and ``0.5`` of its upper limit; ``S_k[i, j]`` and
    ``S_delta[i, j]`` are the least-squares slopes of channel ``i``'s slope and offset against the
    held power, through the three points (0 W: the uncoupled line). The plant is returned to its
    state after the uncoupled procedure (on the rig the coupled runs would come first; the order does
    not change the coefficients, and the ``observer``, which runs along the uncoupled procedure only,
    stays valid).
    """
    limits = [_channel_limits(plant, c, erase_W, amplitude_W, frequency_hz, cycles, deflection_needed_m,
                              onset_fraction, observer) for c in range(3)]
    channels = []
    for c, (lower, upper) in enumerate(limits):
        channels.append(_channel_line(plant, c, lower, upper, frequency_hz, cycles, observer=observer))
    if not coupled:
        return NozzleMapping(tuple(channels))
    state, time_s = plant.state.copy(), plant.time_s
    s_k, s_delta = np.zeros((3, 3)), np.zeros((3, 3))
    for i, (lower, upper) in enumerate(limits):
        for j in range(3):
            if j == i:
                continue
            held = [0.0] + [level * limits[j][1] for level in COUPLING_LEVELS]
            lines = [channels[i]] + [_channel_line(plant, i, lower, upper, frequency_hz, cycles, {j: p})
                                     for p in held[1:]]
            s_k[i, j] = np.polyfit(held, [m.slope_m_per_ohm for m in lines], 1)[0]
            s_delta[i, j] = np.polyfit(held, [m.offset_m for m in lines], 1)[0]
    plant.state, plant.time_s = state, time_s
    return NozzleMapping(tuple(channels), s_k, s_delta)


def mercedes_star(radius_m: float, hold_s: float, start_s: float) -> Callable[[float], np.ndarray]:
    """Out to each actuator's axis in turn and back to the centre (Fig. 148, top), ``hold_s`` per point."""
    from sma_opt.sensing.nozzle_frame import AXES

    points = [radius_m * AXES[0], np.zeros(2), radius_m * AXES[1], np.zeros(2), radius_m * AXES[2], np.zeros(2)]
    return lambda t: points[int((t - start_s) // hold_s) % len(points)]


def circle(radius_m: float, period_s: float, start_s: float) -> Callable[[float], np.ndarray]:
    """A circle about the centre (Fig. 148, bottom), clockwise from actuator 1's axis."""
    return lambda t: radius_m * np.array([np.sin(2 * np.pi * (t - start_s) / period_s),
                                          np.cos(2 * np.pi * (t - start_s) / period_s)])


def nozzle_observer(plant: Plant, params=None, mapped: bool = False):
    """The EKF on the nozzle model (``params``, default the plant's constants), started at the known locked state;
    ``mapped=True``: the mapping-fed one (model alone until it is given a mapping as its sensor)."""
    from sma_opt.sensing.observer import MappedPositionObserver, ResistanceObserver

    kind = MappedPositionObserver if mapped else ResistanceObserver
    observer = kind(params or plant.system.params, "nozzle",
                    {"lock": list(plant.lock), "initial_state": list(plant.state)}, plant.rate_hz)
    observer.zero(plant.measure())
    return observer


def nozzle_scenarios(duration_s: float = 30.0, sensor: SensorOptions | None = None,
                     shapes: tuple[str, ...] = ("Mercedes star", "circle"), radius_m: float = 4e-3,
                     calibration_cycles: int = 5, estimators: tuple[str, ...] = ("mapping",),
                     observer_params=None, controller: str = "pid", mpc_settings=None
                     ) -> dict[str, dict[str, ScenarioResult]]:
    """Fig. 148-149: the three-channel PI on the Mercedes star (2.5 s per point) and a circle (10 s period).

    Radius 4 mm (the text's figures span about +-5 mm). ``estimators``: any of ``"mapping"`` (the
    uncoupled mapping, Fig. 148), ``"coupled"`` (the power-coupled mapping, Fig. 149) and
    ``"observer"`` (the EKF on the nozzle model, started at the lock and run through the
    calibration); all run on the same plant from the same state after one calibration. Returns
    ``{estimator: {"nozzle, SHAPE": result}}``; the true position is the tip's. ``controller``:
    ``"pid"`` (the three-channel PI) or ``"nmpc"``/``"lmpc"`` (tip x-y tracking within the calibrated
    channel limits) on the observer's state or, for ``"mapping"``, on the mapping-fed EKF's (the model
    corrected by the uncoupled mapping's tip position).
    """
    from mpc.scenarios import check_controller, mapped_observer, model_based_controller

    check_controller(controller, "observer")
    if controller != "pid" and "coupled" in estimators:
        raise ValueError(f"the nozzle's {controller} runs on the observer or the mapping-fed EKF: estimators "
                         "'observer' and 'mapping'")
    for shape in shapes:
        if shape not in ("Mercedes star", "circle"):
            raise ValueError(f"nozzle shape must be 'Mercedes star' or 'circle', got '{shape}'")
    for name in estimators:
        if name not in NOZZLE_ESTIMATORS:
            raise ValueError(f"nozzle estimator must be one of {', '.join(NOZZLE_ESTIMATORS)}, got '{name}'")
    plant = nozzle_plant(sensor=sensor)
    observer = nozzle_observer(plant, observer_params) if "observer" in estimators else None
    mapped = nozzle_observer(plant, observer_params, True) if controller != "pid" and "mapping" in estimators else None
    along = [o for o in (observer, mapped) if o is not None]
    mapping = calibrate_nozzle(plant, cycles=calibration_cycles, coupled="coupled" in estimators, observer=along)
    uncoupled = NozzleMapping(mapping.channels)
    start_state, start_time = plant.state.copy(), plant.time_s
    limits = tuple((c.power_min_W, c.power_max_W) for c in mapping.channels)
    model_based = None if controller == "pid" else model_based_controller(controller, along[0], limits, mpc_settings)
    out: dict[str, dict[str, ScenarioResult]] = {}
    for name in estimators:
        out[name] = {}
        for shape in shapes:
            plant.state, plant.time_s = start_state.copy(), start_time
            reference = (mercedes_star(radius_m, 2.5, start_time) if shape == "Mercedes star"
                         else circle(radius_m, 10.0, start_time))
            if name == "observer":
                estimate = observer.clone()  # each run from the observer's state after calibration
            else:
                estimate = uncoupled if name == "mapping" else mapping
                if mapped is not None:  # the tip mapping's errors are about a millimetre (Fig. 148): trusted so
                    estimate = mapped_observer(mapped, uncoupled, MAPPED_TIP_NOISE_M)
            if model_based is None:
                control = NozzlePI(*NOZZLE_PI_GAINS, limits, plant.rate_hz)
            else:
                control = model_based
                control.attach(estimate)
            result = run_closed_loop(plant, estimate, control, reference, duration_s,
                                     (min(lo for lo, _ in limits), max(hi for _, hi in limits)),
                                     position=lambda p: np.array([p.truth()["tip_x_m"], p.truth()["tip_y_m"]]))
            out[name][f"nozzle, {shape}"] = ScenarioResult(f"nozzle, {shape}", result, mapping)
    return out
