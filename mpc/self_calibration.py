"""The observer's self-calibration on a rig: the mapping's power cycling, a hot hold, then a fit (no laser).

The dissertation's calibration cycling (2.2.1.1, 2.2.2.2) does not take the single SMA-spring to full
austenite (the nominal model's austenite fraction peaks at 0.80 at its 0.43 W: the spring's load rises
as the wire contracts), and without a pure austenite level the austenite resistivity cannot be told
from the transformation's progress by resistance alone. So after the cycling each wire is held at the
powers that keep the nominal wire at :data:`HOLD_TEMPERATURES_K` for :data:`HOLD_S` each (fully austenite
with a margin for the spread of a real wire's transformation), the others off, then rested;
:func:`sma_opt.sensing.adaptive.calibrate_observer` fits the recording of both, and
:func:`~sma_opt.sensing.adaptive.calibrated_observer` replays it through the observer on the
calibrated constants, which ends at the rig's state.

The hold's powers can be capped (``temperature_max_K``) so that a wire with :data:`LOW_CONVECTION_FACTOR` of
the nominal convection (the population's hottest, :class:`mpc.population.WireSpread`) stays below the NMPC's
423 K ceiling (:class:`mpc.nmpc.MpcSettings`); :data:`HOLD_TEMPERATURE_MAX_K` says on which systems by default.
Uncapped, the 420 K hold takes such a wire to about 450 K (measured on single-crystal plants with 0.8 of the
nominal convection: single spring 451 K; nozzle 450 K and 336 MPa, its joint 10 % stiffer). The nozzle's hold is
capped: the first level becomes 395 K on the nominal wire and, in steady state, 420 K on the hottest. Its
dissertation cycling heats every wire higher anyway (the 0.25 W erase of all three: 493 K on the nominal rig,
540 K with 0.8 of the convection), so the cap keeps only the step this module adds within the ceiling. The single
spring and the opposing pair keep the uncapped hold they were validated with (at 395 K one sub-population of a
polycrystalline single-spring wire stayed martensite, docs/mpc.md); capping them is not re-measured.
"""

from __future__ import annotations

import numpy as np

from mpc.plant import Plant
from sma_opt.model.wire import WireModel
from sma_opt.parameters import ParameterSet
from sma_opt.sensing.adaptive import CalibrationRecorder, ObserverCalibration, calibrate_observer, calibrated_observer
from sma_opt.sensing.observer import ObserverNoise

#: Steady temperatures (K) of the nominal wire during the hot hold: the first fully transforms it, the second (on
#: the cooling branch, above the reverse transformation) gives the austenite resistance a second level, so its
#: slope in power is known too.
HOLD_TEMPERATURES_K = (420.0, 380.0)
#: Duration (s) of each wire's hot hold (about 20 thermal time constants of the 50 um wires) and the rest after it.
HOLD_S = 2.0
REST_S = 4.0
#: The lowest convection factor of the population (:class:`mpc.population.WireSpread`'s default -20 %): a capped
#: hold keeps a wire with this share of the nominal convection below its ``temperature_max_K``.
LOW_CONVECTION_FACTOR = 0.8
#: Default cap of the hold (K) per system (absent: uncapped): the NMPC's 423 K ceiling less a 3 K margin.
HOLD_TEMPERATURE_MAX_K = {"nozzle": 420.0}
#: Sub-populations of the calibrated observer's wire law per system (absent: the fit's single crystal; see
#: :func:`sma_opt.sensing.adaptive.calibrated_observer`). On the opposing pair the last wire held hot rests at room
#: temperature partly transformed, some of its sub-populations austenite, the others M+, and at rest the resistance
#: cannot tell that from a single crystal's mix (the phase's resistivity and the strain's length trade off): on test
#: wires 2, 8 and 16 of the benchmark's seed the crystal's replay ended 0.095, 0.098 and 0.048 mm off, and every run
#: kept the error. Three sub-populations, spread as a Flexinol wire's, end within 0.007 mm on them; measurement
#: error at 1 Hz under the tuned PID (session 14 probe, crystal -> 3 sub-populations): wires 8, 2, 16: 0.171 -> 0.015,
#: 0.175 -> 0.014, 0.037 -> 0.012 mm; wires 0, 5, 24 (which the crystal follows): 0.013 -> 0.017, 0.026 -> 0.021,
#: 0.025 -> 0.032 mm. The RTI NMPC stays on the single crystal and reads the collapsed state (an NMPC on the
#: 3-sub-population law took 1.8 ms per sample and tracked wire 8 at 0.30 mm). On the single spring (one wire against
#: a spring, no such rest state) three sub-populations read no better than the crystal (1 and 2 Hz on test wires 0,
#: 1, 3: 0.006-0.038 against 0.005-0.031 mm): it keeps the crystal.
OBSERVER_GRAINS = {"opposing": 3}
#: Temperature process noise (K per control step) of the calibrated observer per system (absent: the
#: :class:`~sma_opt.sensing.observer.ObserverNoise` default, 0.2 K, which is sized for the nominal observer's
#: uncalibrated convection). Once the fit has the convection within about 1 %, the heat balance's error per step is
#: about (T - T0) x 1 % x dt / tau: 130 K x 0.01 x 2.5 ms / 0.1 s = 0.03 K on the hot opposing wire. With the looser
#: default the filter follows the resistance instead wherever the wire transforms under load: there its
#: sub-populations' phase-temperature relation is not the plant's (3 against the plant's 8 grains), a small error in
#: phase reads as kelvins, and the hot wire was read up to 12 K cold at about 600 MPa (reports/mpc/backoff_cause.md
#: of session 18). Session 19's probe (the RTI without back-off, 1 Hz; error true minus estimate at the plant's
#: hottest sample, and the tip's measurement RMS): extreme corner 10.3 K, 0.023 mm at 0.2 K -> 3.9 K, 0.012 mm at
#: 0.05 K (3.4 K at 0.02 K); training wire 0 8.7 K -> 3.9 K. The single spring and the nozzle keep the default (not
#: re-measured).
OBSERVER_TEMPERATURE_NOISE_K = {"opposing": 0.05}
#: Constants whose non-identification by the fit (:attr:`ObserverCalibration.unidentified`) repeats the hot hold at
#: the powers that hold a wire of the *calibrated* constants at :data:`HOLD_TEMPERATURES_K`, and refits on the whole
#: recording. A wire with much more convection than nominal stays below the nominal wire's temperatures at its
#: powers and, against a stiff spring, short of pure austenite for the margin the fit keeps around transformations:
#: on single-spring test wire 3 of the benchmark's seed (convection 1.13, spring 1.07, hysteresis 1.07) the austenite
#: resistivity kept its prior (1.000 +- 2 % against the drawn 0.989) and the observer read every set point about
#: 0.03 mm off, five times the median wire.
RETRY_IF_UNIDENTIFIED = ("resistivity_austenite",)


def hot_hold(plant: Plant, recorder, params: ParameterSet, temperatures_K: tuple[float, ...] = HOLD_TEMPERATURES_K,
             hold_s: float = HOLD_S, rest_s: float = REST_S, temperature_max_K: float | None = None,
             convection_factor: float = LOW_CONVECTION_FACTOR) -> None:
    """Hold each wire in turn at the powers (W) that keep a wire of ``params`` at each of ``temperatures_K`` (K) for
    ``hold_s`` (s), the others off; rest ``rest_s`` (s) after each wire. ``recorder.update(readings, powers)`` sees
    every sample, as in the calibrations of :mod:`mpc.scenarios`.

    ``temperature_max_K`` (K, optional): every power is capped at the one that holds a wire with ``convection_factor``
    times the nominal convection at this temperature (steady state, no transformation)."""
    if not temperatures_K or not all(300.0 <= t <= 600.0 for t in temperatures_K):
        raise ValueError(f"hot_hold temperatures_K must lie in [300, 600] K, got {temperatures_K}")
    if not (0.1 <= hold_s <= 60.0 and 0.0 <= rest_s <= 60.0):
        raise ValueError(f"hot_hold needs hold_s in [0.1, 60] s and rest_s in [0, 60] s, got {hold_s}, {rest_s}")
    if temperature_max_K is not None and not 300.0 <= temperature_max_K <= 600.0:
        raise ValueError(f"hot_hold temperature_max_K must lie in [300, 600] K, got {temperature_max_K}")
    if not 0.1 <= convection_factor <= 1.0:
        raise ValueError(f"hot_hold convection_factor must lie in [0.1, 1], got {convection_factor}")
    model = WireModel(params)
    powers = [model.steady_power(t) for t in temperatures_K]
    if temperature_max_K is not None:  # steady power is proportional to the convection coefficient
        powers = [min(p, convection_factor * model.steady_power(temperature_max_K)) for p in powers]
    n = plant.system.n_wires
    hold, total = int(round(hold_s * plant.rate_hz)), int(round((len(powers) * hold_s + rest_s) * plant.rate_hz))
    applied = np.zeros(n)
    for wire in range(n):
        for k in range(total):
            recorder.update(plant.measure(), applied)
            applied = np.zeros(n)
            if k < hold * len(powers):
                applied[wire] = powers[k // hold]
            plant.step(applied)


def calibrate_rig(system: str, plant: Plant, params: ParameterSet, metadata: dict, cycles: int = 2, forward=None,
                  estimated: tuple[str, ...] = (), **options):
    """The mapping's calibration cycling (:func:`mpc.calibration.calibrate_wire`, ``cycles`` of them) recorded from the lock, with
    ``forward`` (an observer, optional) running along, then :func:`self_calibrate`.

    Returns ``(mapping, calibration, observer)``: the wire's linear mapping, the :class:`ObserverCalibration` and the
    calibrated observer at the rig's state.
    """
    from mpc.calibration import calibrate_wire

    recorder = CalibrationRecorder(plant.rate_hz, forward=forward)
    mapping = calibrate_wire(system, plant, recorder, cycles)
    calibration, observer = self_calibrate(system, plant, recorder, params, metadata, estimated, **options)
    return mapping, calibration, observer


def observer_noise(system: str) -> ObserverNoise:
    """The calibrated observer's noise on ``system``: the defaults with :data:`OBSERVER_TEMPERATURE_NOISE_K`."""
    if system in OBSERVER_TEMPERATURE_NOISE_K:
        return ObserverNoise(temperature_K_per_step=OBSERVER_TEMPERATURE_NOISE_K[system])
    return ObserverNoise()


def system_observer(calibration: ObserverCalibration, system: str, metadata: dict, recorder: CalibrationRecorder,
                    grain_count: int | None | str = "default", **options):
    """The calibrated observer (:func:`~sma_opt.sensing.adaptive.calibrated_observer`) with the system's defaults: its
    :func:`observer_noise` and, for ``grain_count="default"``, its :data:`OBSERVER_GRAINS` (None: the fit's single
    crystal). ``options`` go to ``calibrated_observer``."""
    grains = OBSERVER_GRAINS.get(system) if grain_count == "default" else grain_count
    return calibrated_observer(calibration, system, metadata, recorder, noise=observer_noise(system),
                               grain_count=grains, **options)


def self_calibrate(system: str, plant: Plant, recorder: CalibrationRecorder, params: ParameterSet, metadata: dict,
                   estimated: tuple[str, ...] = (), hold_temperature_max_K: float | None = None,
                   grain_count: int | None | str = "default", carry_drift: bool = False,
                   **options) -> tuple[ObserverCalibration, object]:
    """After a calibration cycling recorded by ``recorder`` (from the lock on): the hot hold, the fit (with the hold
    repeated for the calibrated wire and a refit if it left a constant of :data:`RETRY_IF_UNIDENTIFIED` at its prior),
    and the calibrated observer at the rig's state. ``hold_temperature_max_K`` (K): the hold's cap (default
    :data:`HOLD_TEMPERATURE_MAX_K` of the system; ``math.inf``: uncapped). ``grain_count``: the observer's
    sub-populations (``"default"``: :data:`OBSERVER_GRAINS` of the system; None: the fit's single crystal).
    ``carry_drift``: the observer estimates each contact's drift as a state, started at the fitted one
    (:func:`~sma_opt.sensing.adaptive.calibrated_observer`). ``options`` go to :func:`calibrate_observer`. A controller on the single crystal takes ``calibration.params``
    and reads a polycrystalline observer's state collapsed (:meth:`ResistanceObserver.state_for`)."""
    cap = HOLD_TEMPERATURE_MAX_K.get(system) if hold_temperature_max_K is None else hold_temperature_max_K
    cap = None if cap == float("inf") else cap
    hot_hold(plant, recorder, params, temperature_max_K=cap)
    calibration = calibrate_observer(params, system, metadata, *recorder.arrays(), **options)
    if set(calibration.unidentified) & set(RETRY_IF_UNIDENTIFIED):  # the hold again, as the calibrated wire needs it
        hot_hold(plant, recorder, calibration.params, temperature_max_K=cap)
        calibration = calibrate_observer(params, system, metadata, *recorder.arrays(), **options)
    return calibration, system_observer(calibration, system, metadata, recorder, grain_count, estimated=estimated,
                                        carry_drift=carry_drift)
