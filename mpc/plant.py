"""The simulated rig of a closed-loop benchmark: a wire system stepped at the control rate, and its sensor.

The plant integrates the system's coupled (locked) dynamics over one control interval with
CVODES, holding the powers constant (the power controller updates every millisecond, 2.2.1.2).
Its sensor reads the wires' resistances with optional Gaussian noise, quantisation, a slow
drift of the contact and lead resistance (eq. 1.31's parasitic term) and a delay of whole
control steps; the displacement a laser would see is the true one (for the measurement error,
eq. 2.46).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from sma_opt.codegen import BufferedFunction
from sma_opt.parameters import ParameterSet, ParameterView, load_parameters
from sma_opt.protocols import PreStress, PreTreatment, Protocol, Rest, per_length
from sma_opt.simulate import SimulationSettings, cvodes_options, equilibrium, simulate
from sma_opt.systems import WireSystem, system_class


@dataclass(frozen=True)
class SensorOptions:
    """Non-idealities of the resistance measurement (SI).

    ``offset_ohm`` (a constant contact and lead resistance) and ``drift_ohm_per_s`` (its slow drift)
    are one value for every wire or a tuple with one per wire.
    """

    noise_ohm: float = 0.0
    quantisation_ohm: float = 0.0
    drift_ohm_per_s: float | tuple[float, ...] = 0.0
    delay_steps: int = 0
    seed: int = 0
    offset_ohm: float | tuple[float, ...] = 0.0

    def __post_init__(self) -> None:
        for name in ("noise_ohm", "quantisation_ohm"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"SensorOptions.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("offset_ohm", "drift_ohm_per_s"):
            value = np.atleast_1d(np.asarray(getattr(self, name), dtype=float))
            if value.ndim != 1 or not np.all(np.isfinite(value)) or np.any(np.abs(value) > 1e3):
                raise ValueError(f"SensorOptions.{name} must be finite values within +-1000 (ohm or ohm/s), one or "
                                 f"one per wire, got {getattr(self, name)!r}")
        if self.delay_steps < 0:
            raise ValueError(f"SensorOptions.delay_steps must be >= 0, got {self.delay_steps}")


@dataclass
class Plant:
    """A locked wire system advanced one control interval at a time.

    Use :func:`single_spring_plant` (and friends) to build one in the dissertation's state.
    """

    system: WireSystem
    state: np.ndarray
    lock: list[float]
    rate_hz: float
    sensor: SensorOptions = field(default_factory=SensorOptions)
    time_s: float = 0.0
    #: Compile the integrators' right-hand sides (CasADi JIT, gcc): 3x (single crystal) to 10x (8 sub-populations)
    #: faster per step, a compile of seconds to a minute per structure and process.
    compiled: bool = False
    #: Parameter keys the integrators take as inputs instead of constants: plants that differ only in these share
    #: one built (and compiled) integrator in a process (a wire population's spread keys).
    shared_keys: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"Plant.rate_hz must be positive, got {self.rate_hz}")
        params = self.system.params
        unknown = [k for k in self.shared_keys if k not in params]
        if unknown:
            raise ValueError(f"Plant.shared_keys {unknown} are not keys of the parameter set '{params.name}'")
        self._shared = np.array([float(params[k]) for k in self.shared_keys])
        c = ca.SX.sym("c", len(self.shared_keys))
        system = replace(self.system, params=ParameterView(params, {k: c[i] for i, k in enumerate(self.shared_keys)})) \
            if self.shared_keys else self.system
        n, nl = self.system.n_wires, len(self.lock)
        x, p = ca.SX.sym("x", self.system.n_states), ca.SX.sym("p", n + nl)
        lock = [p[n + i] for i in range(nl)]
        stresses = system.stresses(x, "coupled", 0.0, lock)
        self._ode = (x, ca.vertcat(p, c), system.rhs(x, stresses, [p[i] for i in range(n)]))
        self._step = _integrator("plant_step", self._ode, 1.0 / self.rate_hz, self.compiled, False)
        outputs = system.outputs(x, stresses, "coupled", lock)
        self.output_names = list(outputs)
        self._outputs = BufferedFunction(ca.Function("plant_outputs", [x, ca.vertcat(p, c)],
                                                     [ca.vertcat(*outputs.values())]))
        self._rng = np.random.default_rng(self.sensor.seed)
        self._pending: deque = deque()
        self._powers = np.zeros(n)
        #: Displacement (m) at the lock: the origin of the dissertation's delta (eq. 2.43).
        self.origin_m = self.truth()["displacement_m"]

    def snapshot(self) -> dict:
        """Everything a run changes: the state and time, the last powers, and the sensor's memory (its noise
        generator and the readings in its delay line). :meth:`restore` puts it back, so runs from one snapshot see
        the same plant and the same sensor noise, whatever ran before (common random numbers)."""
        return {"state": self.state.copy(), "time_s": self.time_s, "powers": self._powers.copy(),
                "rng": self._rng.bit_generator.state, "pending": [r.copy() for r in self._pending]}

    def restore(self, snapshot: dict) -> None:
        """Return to a :meth:`snapshot`."""
        self.state, self.time_s = snapshot["state"].copy(), snapshot["time_s"]
        self._powers = snapshot["powers"].copy()
        self._rng.bit_generator.state = snapshot["rng"]
        self._pending = deque(r.copy() for r in snapshot["pending"])

    def _parameters(self, powers: np.ndarray) -> np.ndarray:
        return np.concatenate([powers, np.asarray(self.lock, dtype=float), self._shared])

    def truth(self) -> dict[str, float]:
        """Every output of the system at the current state (SI).

        Evaluated once per state: the sensor, the harness's position and its limit log all read it each sample;
        the cache is keyed by the values of the state, the powers, the lock and the time: any change refreshes it."""
        key = (self.time_s, self.state.tobytes(), self._powers.tobytes(), tuple(self.lock))
        cached = getattr(self, "_truth_cache", None)
        if cached is None or cached[0] != key:
            values = self._outputs(self.state, self._parameters(self._powers))[0].ravel()
            cached = self._truth_cache = (key, dict(zip(self.output_names, map(float, values))))
        return dict(cached[1])

    def measure(self) -> np.ndarray:
        """Resistances (ohm) as the sensor reports them now (noisy, quantised, drifting, delayed)."""
        truth = self.truth()
        n = self.system.n_wires
        names = [f"resistance_ohm{self.system.suffix(i)}" for i in range(n)]
        reading = (np.array([truth[k] for k in names]) + _per_wire(self.sensor.offset_ohm, n, "offset_ohm")
                   + _per_wire(self.sensor.drift_ohm_per_s, n, "drift_ohm_per_s") * self.time_s)
        if self.sensor.noise_ohm > 0:
            reading = reading + self._rng.normal(0.0, self.sensor.noise_ohm, n)
        if self.sensor.quantisation_ohm > 0:
            reading = np.round(reading / self.sensor.quantisation_ohm) * self.sensor.quantisation_ohm
        self._pending.append(reading)
        while len(self._pending) > self.sensor.delay_steps + 1:
            self._pending.popleft()
        return self._pending[0].copy()

    def step(self, powers, delay_s: float = 0.0) -> None:
        """Apply ``powers`` (W per wire) for one control interval.

        ``delay_s`` (s, clipped to one period): the previous powers stay on that long first (the
        controller's computation time), then ``powers`` for the rest of the interval.
        """
        powers = np.atleast_1d(np.asarray(powers, dtype=float))
        if powers.shape != (self.system.n_wires,) or not np.all(np.isfinite(powers)) or np.any(powers < 0):
            raise ValueError(f"powers must be {self.system.n_wires} finite values >= 0 W, got {powers}")
        if not (np.isfinite(delay_s) and delay_s >= 0):
            raise ValueError(f"delay_s must be a finite time >= 0 s, got {delay_s}")
        period = 1.0 / self.rate_hz
        delay_s = min(float(delay_s), period)
        if delay_s == 0.0:
            self.state = self._advance(self._step, self.state, self._parameters(powers))
        else:
            hold = self._hold_integrator()
            previous = self._parameters(self._powers)
            state = self._advance(hold, self.state, np.append(previous, delay_s))
            if delay_s < period:
                state = self._advance(hold, state, np.append(self._parameters(powers), period - delay_s))
            self.state = state
        self._powers = powers
        self.time_s += period

    def _advance(self, integrator: BufferedFunction, state: np.ndarray, parameters: np.ndarray) -> np.ndarray:
        function = integrator.function
        args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        args[function.index_in("x0")] = state
        args[function.index_in("p")] = parameters
        return integrator(*args)[function.index_out("xf")].ravel().copy()

    def _hold_integrator(self) -> BufferedFunction:
        """CVODES over a duration given as the last parameter (the time-scaled ODE on [0, 1]); built once."""
        if getattr(self, "_hold", None) is None:
            self._hold = _integrator("plant_hold", self._ode, 1.0, self.compiled, True)
        return self._hold


#: Integrators built in this process, by the text of their ODE, horizon, kind and compilation (see Plant.shared_keys).
_INTEGRATORS: dict[tuple, BufferedFunction] = {}


def _integrator(name: str, ode: tuple, horizon_s: float, compiled: bool, timed: bool) -> BufferedFunction:
    """CVODES over ``horizon_s`` of ``dx/dt = f(x, p)`` (``ode = (x, p, f)``), or with ``timed`` over a duration
    given as one more last parameter (the ODE scaled to [0, 1]); the same ODE text gives the same integrator."""
    x, p, f = ode
    if timed:
        duration = ca.SX.sym("duration")
        p, f = ca.vertcat(p, duration), duration * f
    key = (name, horizon_s, compiled, ca.Function("plant_ode", [x, p], [f]).serialize())
    if key not in _INTEGRATORS:
        options = cvodes_options(SimulationSettings(jit=compiled))
        if timed:  # the hold's own tolerances (a segment of a period, from the powers before the change)
            options.update({"abstol": 1e-9, "reltol": 1e-7, "max_num_steps": 100000})
        _INTEGRATORS[key] = BufferedFunction(ca.integrator(name, "cvodes", {"x": x, "p": p, "ode": f}, 0.0, horizon_s,
                                                           options))
    return _INTEGRATORS[key]


def _per_wire(value, n: int, name: str) -> np.ndarray:
    """``value`` (one number or one per wire) as ``n`` values."""
    values = np.atleast_1d(np.asarray(value, dtype=float))
    if values.size not in (1, n):
        raise ValueError(f"SensorOptions.{name} must give 1 or {n} values (one per wire), got {values.size}")
    return np.broadcast_to(values, (n,))


def prepared_state(system: WireSystem, protocol: Protocol) -> tuple[np.ndarray, list[float]]:
    """Run a preparation ``protocol`` (ending in stress mode) and lock the system where it ends."""
    result = simulate(system, None, protocol)
    state = np.array([result[name.replace("temperature", "temperature_K")][-1] for name in system.state_names()])
    strains, stresses = equilibrium(system, state, "stress", float(result["stress_Pa" + system.suffix(0)][-1]), [])
    return state, system.lock_values(strains, stresses)


def _locked_plant(system_name: str, params: ParameterSet | str, preparation, rate_hz: float,
                  sensor: SensorOptions | None, compiled: bool = False, shared_keys: tuple[str, ...] = ()) -> Plant:
    """The ``system_name`` rig on ``params`` (a set or its name), prepared by ``preparation(params)`` (protocol
    steps) and locked; ``compiled`` and ``shared_keys`` as :class:`Plant` takes them."""
    params = load_parameters(params) if isinstance(params, str) else params
    system = system_class(system_name)(params)
    state, lock = prepared_state(system, Protocol(tuple(preparation(params))))
    return Plant(system, state, lock, rate_hz, sensor or SensorOptions(), compiled=compiled,
                 shared_keys=tuple(shared_keys))


def single_spring_plant(params: ParameterSet | str = "furst2012_single_spring", pre_stress_Pa: float = 150e6,
                        rate_hz: float = 400.0, sensor: SensorOptions | None = None, **options) -> Plant:
    """The 2.2.1 rig: single SMA-spring pretreated (0.012 W/mm), pre-stressed (150 MPa) and locked (``options``:
    :class:`Plant`'s ``compiled`` and ``shared_keys``)."""
    def preparation(p):
        return PreTreatment(per_length(0.012, p["wire_length"]), 10.0, 10.0), PreStress(pre_stress_Pa, 10.0), Rest(2.0)

    return _locked_plant("single_spring", params, preparation, rate_hz, sensor, **options)


def opposing_plant(params: ParameterSet | str = "furst2012_opposing", pre_strain: float | None = 0.0347,
                   pre_stress_Pa: float | None = None, rate_hz: float = 400.0,
                   sensor: SensorOptions | None = None, **options) -> Plant:
    """The 2.2.2 rig: opposing pair pretreated (0.3 W stress-free), pre-strained (3.47 %) or pre-stressed, locked
    (``options``: :class:`Plant`'s ``compiled`` and ``shared_keys``)."""
    from sma_opt.protocols import PreStrain

    if (pre_strain is None) == (pre_stress_Pa is None):
        raise ValueError("give exactly one of pre_strain and pre_stress_Pa")
    prepare = PreStrain(pre_strain) if pre_strain is not None else PreStress(pre_stress_Pa, 10.0)
    return _locked_plant("opposing", params, lambda p: (PreTreatment(0.3, 10.0, 10.0), prepare, Rest(2.0)), rate_hz,
                         sensor, **options)


def nozzle_plant(params: ParameterSet | str = "furst2012_nozzle", pre_stress_Pa: float = 160e6, rate_hz: float = 400.0,
                 sensor: SensorOptions | None = None, **options) -> Plant:
    """The 2.2.3 rig: nozzle joint wires prepared (0.0015 W/mm stress-free, twinned), pre-stressed, locked
    (``options``: :class:`Plant`'s ``compiled`` and ``shared_keys``).

    The same preparation as the nozzle characterisation preset (160 MPa: see docs/corrections.md).
    """
    def preparation(p):
        return PreTreatment(per_length(0.0015, p["wire_length"]), 10.0, 10.0), PreStress(pre_stress_Pa, 10.0), Rest(2.0)

    return _locked_plant("nozzle", params, preparation, rate_hz, sensor, **options)
