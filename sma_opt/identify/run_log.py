"""The log and sidecar of a simulated run that ``sma-opt fit`` and ``predict`` read back (``simulate --log``).

A run of :func:`sma_opt.simulate.simulate` covers the whole protocol: pre-treatment, loading, then the
part a fit model describes. :func:`locked_log` cuts it where that part begins and writes down, in the
sidecar (docs/log_format.md), what the simulator knew there: the system, the wire's geometry (m), the
stress (Pa) and the state ``[x+, x-, T]`` at that moment. Nothing in the sidecar is typed by hand.

Where the fit model's part begins (:func:`lock_segment`):

``single_spring``, ``opposing`` (locked systems)
    At the first coupled segment (a :class:`~sma_opt.protocols.TrianglePower`, ``ConstantPower``,
    ``PowerSeries``, ... step): the simulator locks the structure there. Every later segment must
    stay locked.
``constant_stress`` (a ``single_wire`` run)
    After the last stress-controlled segment (a :class:`~sma_opt.protocols.PreStress`), when every
    later segment holds that stress (``Rest`` steps, with or without power).
"""

from __future__ import annotations

import numpy as np

from sma_opt.identify.logs import SIMULATED_SYSTEMS, LoggedTest, LogError, log_from_simulation, validate_metadata
from sma_opt.parameters import ParameterSet
from sma_opt.protocols.protocol import Protocol
from sma_opt.systems import system_class

#: The fit model that reads each simulated system's log (the inverse of :data:`SIMULATED_SYSTEMS`).
FIT_MODELS: dict[str, str] = {system: model for model, system in SIMULATED_SYSTEMS.items()}


def fit_model_of(system: str) -> str:
    """The fit model (``constant_stress``, ``single_spring``, ``opposing``) of the simulated ``system``.

    Raises
    ------
    LogError
        For a system no fit model reads (``nozzle``, ``clamped_wire``), naming those that have one.
    """
    if system not in FIT_MODELS:
        known = ", ".join(f"{s} ({m})" for s, m in FIT_MODELS.items())
        raise LogError(f"--log: fit and predict have no model for '{system}' runs; systems with one: {known}")
    return FIT_MODELS[system]


def lock_segment(protocol: Protocol, system: str) -> int:
    """Index (0-based) of the protocol segment at which the fit model of ``system`` takes over.

    See the module docstring for the rule per model. Checked on the protocol alone, so a run that
    could not be fitted is refused before it starts.

    Raises
    ------
    LogError
        A system without a fit model, a protocol that never locks (or never holds a stress), or one
        that unlocks again (a loading step after the lock), naming the step.
    """
    model = fit_model_of(system)
    segments = protocol.segments(system_class(system).n_wires)
    if model == "constant_stress":
        loads = [i for i, segment in enumerate(segments) if segment.mode is not None]
        if not loads or segments[loads[-1]].mode != "stress" or loads[-1] + 1 >= len(segments):
            raise LogError(f"--log: protocol '{protocol.name}' does not end by holding a stress (a PreStress step "
                           "followed by Rest steps); the constant_stress model needs one held stress")
        return _checked_start(protocol, segments, loads[-1] + 1, system)
    coupled = [i for i, segment in enumerate(segments) if segment.mode == "coupled"]
    if not coupled:
        raise LogError(f"--log: protocol '{protocol.name}' never locks the {system} system: add a coupled step "
                       "(TrianglePower, ConstantPower, AlternatingActuation, PowerSeries, ...) after the loading")
    return _checked_start(protocol, segments, coupled[0], system)


def _checked_start(protocol: Protocol, segments: list, start: int, system: str) -> int:
    """``start``, unless the segment before it ends with a state change or a later one unlocks (LogError)."""
    if start > 0 and segments[start - 1].end_transform is not None:
        raise LogError(f"--log: segment {start} ('{segments[start - 1].label}') of protocol '{protocol.name}' ends with a "
                       f"state change (pre-treatment twinning) right where the {system} system is locked, so no sample "
                       "holds the state at the lock: put a Rest (or PreStress) step before the step that locks")
    for index in range(start, len(segments)):
        if segments[index].mode not in (None, "coupled"):
            raise LogError(f"--log: segment {index + 1} ('{segments[index].label}') of protocol '{protocol.name}' "
                           f"unlocks the {system} system after the lock at segment {start + 1}; a log for fit/predict "
                           "is one locked run: end the protocol with its locked steps")
    return start


def locked_log(result, params: ParameterSet, path: str | None = None) -> LoggedTest:
    """The part of a run that the fit model of its system describes, with the sidecar fit/predict read.

    Parameters
    ----------
    result : SimulationResult
        A run of :func:`sma_opt.simulate.simulate` (``single_wire``, ``single_spring`` or ``opposing``).
    params : ParameterSet
        The set it ran on: the sidecar's ``wire_diameter_m`` and ``wire_length_m`` (m) come from its
        ``wire_radius`` and ``wire_length``, a constant-stress log's strain reference from its
        ``modulus_austenite`` (Pa).
    path : str, optional
        The log's file name (for messages).

    Returns
    -------
    LoggedTest
        Starting at the last sample before the fit model's first segment (time reset to 0 s); its
        metadata: ``system`` (the fit model), ``stress_Pa`` and ``initial_state`` at that sample,
        the geometry, the parameter set's name, and where the run was cut.
    """
    start = lock_segment(result.protocol, result.system)
    model = FIT_MODELS[result.system]
    log = log_from_simulation(result, model, start, modulus_austenite=params["modulus_austenite"], path=path)
    lock = max(int(np.argmax(np.asarray(result["segment"]) == start)) - 1, 0)  # as log_from_simulation cuts
    metadata = {**log.metadata, "wire_diameter_m": 2.0 * params["wire_radius"], "wire_length_m": params["wire_length"],
                "notes": f"cut from the simulated run at t = {result.time[lock]:g} s, where its segment {start} "
                         f"(0-based: '{result.segment_labels[start]}') begins"}
    return LoggedTest(log.path, log.columns, validate_metadata(metadata, log.path))
