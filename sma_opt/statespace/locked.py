"""The locked wire systems as state-space models: states, inputs from a log's columns, outputs.

Each model evaluates the wire physics of :mod:`sma_opt.model` with a
:class:`~sma_opt.parameters.ParameterView` (or a plain set), so constants being fitted may be
CasADi symbols. The fit (:mod:`sma_opt.identify`), the observer (:mod:`sma_opt.sensing.observer`)
and the MPCs (:mod:`mpc.nmpc`, :mod:`mpc.linear_mpc`) all discretise these same models with
:mod:`sma_opt.statespace.radau`.

``constant_stress``
    A wire in an oven or on a heated stage under a constant stress (the sidecar's
    ``stress_Pa``), its temperature the input (column ``temperature_K``): states ``x+, x-``,
    output ``strain`` referred to the hot austenite at the same stress,
    ``eps_T (x+ - x-) + sigma (B - 1/E_A)`` (0 when hot, as the Flexinol data are).
``single_spring``
    The locked single SMA-spring of :class:`sma_opt.systems.SingleSpring`: input ``power_W``,
    states ``x+, x-, T``, outputs ``resistance_ohm``, ``force_N``, ``displacement_m``. The
    lock (pre-strain, pre-stress) comes from the sidecar (``initial_state`` and ``stress_Pa``).
``opposing``, ``nozzle``
    The locked opposing pair and nozzle joint (two and three wires), likewise.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import casadi as ca
import numpy as np

from sma_opt.errors import SmaOptError
from sma_opt.model.rates import RateSmoothing
from sma_opt.model.law import WireLaw, wire_law


class ModelError(SmaOptError, ValueError):
    """A log that does not fit the chosen model (missing input, metadata)."""


@dataclass
class LockedModel:
    """Base: names, scaling and the symbolic right-hand side and outputs.

    Attributes
    ----------
    params : ParameterSet or ParameterView
        The constants (SI); a view may hold CasADi symbols for the constants being fitted.
    smoothing : RateSmoothing or None
        Rate ceiling of the wire model (None: exact rates).
    metadata : dict
        The lock, from a log's sidecar (``stress_Pa``, ``initial_state``, ``lock``).
    """

    params: object  # ParameterSet or ParameterView
    smoothing: RateSmoothing | None
    metadata: dict

    name: ClassVar[str] = "model"
    input_columns: ClassVar[tuple[str, ...]] = ()
    output_columns: ClassVar[tuple[str, ...]] = ()
    position_columns: ClassVar[tuple[str, ...]] = ("displacement_m",)

    def wire(self) -> WireLaw:
        """The wire law the parameters choose (single crystal or polycrystal, :mod:`sma_opt.model.law`)."""
        return wire_law(self.params, self.smoothing)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the state components (the law's, per wire)."""
        raise NotImplementedError

    def _fractions(self) -> np.ndarray:
        return np.array([n.startswith("x_") for n in self.state_names])

    def state_scale(self) -> np.ndarray:
        """Typical magnitude of each state: fractions 1, temperatures 100 K."""
        return np.where(self._fractions(), 1.0, 100.0)

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Loose bounds of the states: fractions in [-0.05, 1.05], temperatures in [150, 1500] K.

        The dynamics keep the fractions in [0, 1]; bounds at 0 and 1 would sit on the solution
        (x- = 0 under tension) and Ipopt's bound push would start it infeasible.
        """
        fractions = self._fractions()
        return np.where(fractions, -0.05, 150.0), np.where(fractions, 1.05, 1500.0)

    def physical_state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of a physical state (a fitted initial state): phase fractions in [0, 1], else as state_bounds."""
        lo, hi = self.state_bounds()
        fractions = self._fractions()
        return np.where(fractions, 0.0, lo), np.where(fractions, 1.0, hi)

    def austenite_fractions(self, x: np.ndarray) -> list[float]:
        """``1 - x+ - x-`` of each wire in the state ``x`` (states come in x+, x-, ... order per wire)."""
        names = list(self.state_names)
        return [1.0 - x[i] - x[i + 1] for i, n in enumerate(names) if n.startswith("x_plus")]

    def rhs(self, x, u):
        raise NotImplementedError

    def wire_stresses(self, x) -> list:
        """Each wire's stress (Pa) at the state ``x`` (the locked system's equilibrium)."""
        raise NotImplementedError

    def outputs(self, x, u) -> dict:
        raise NotImplementedError

    def initial_guess(self, log) -> np.ndarray:
        raise NotImplementedError

    def check_metadata(self) -> None:
        """Raise ModelError if the metadata lack what this model needs (the stress, the lock); nothing is built."""

    def input_matrix(self, log) -> np.ndarray:
        """The log's input columns as rows ``(len(input_columns), samples)``, SI; ModelError names missing ones."""
        missing = [c for c in self.input_columns if not log.has(c)]
        if missing:
            raise ModelError(f"{log.path}: the {self.name} model needs input column(s) {', '.join(missing)}")
        return np.vstack([log[c] for c in self.input_columns])


#: Largest start fraction x+ read from a first strain: a start at exactly x+ = 1 (no austenite, no M-) makes scipy's
#: adaptive Radau crawl (measured: minutes instead of 2 s on a Flexinol cycle); 1e-6 below it changes the strain by
#: 1e-6 eps_T.
FULL_MARTENSITE_START = 1.0 - 1e-6


class ConstantStressModel(LockedModel):
    name = "constant_stress"
    input_columns = ("temperature_K",)
    output_columns = ("strain",)

    def check_metadata(self) -> None:
        self._stress()

    def _stress(self):
        if "stress_Pa" not in self.metadata:
            raise ModelError("the constant_stress model needs 'stress_Pa' in the log's metadata (sidecar)")
        return float(self.metadata["stress_Pa"])

    @cached_property  # the names depend on the law's structure only; building the law takes about 0.7 ms
    def state_names(self) -> tuple[str, ...]:
        return tuple(self.wire().state_names[:-1])  # the fractions: the temperature is the input

    def rhs(self, x, u):
        return ca.vertcat(*self.wire().phase_rates_of(x, self._stress(), u[0]))

    def outputs(self, x, u):
        wire, sigma = self.wire(), self._stress()
        strain = wire.strain_of(x, sigma) - sigma / self.params["modulus_austenite"]
        return {"strain": strain}

    def initial_guess(self, log) -> np.ndarray:
        """The sidecar's ``initial_state`` [x+, x-] (every sub-population alike), else all M+ as the first strain says."""
        copies = (len(self.state_names)) // 2
        if "initial_state" in self.metadata:
            x0 = np.asarray(self.metadata["initial_state"], dtype=float)
            return x0 if x0.size == 2 * copies else np.tile(x0, copies)
        p = getattr(self.params, "base", self.params)  # numeric start values, also when fitting
        return np.tile([float(self.martensite_fraction_at_start(log, p)), 0.0], copies)

    def martensite_fraction_at_start(self, log, params=None):
        """x+ that the log's first strain means with all martensite in M+, clipped to [0, FULL_MARTENSITE_START]: a number for numeric
        ``params`` (default: this model's), a CasADi expression where the constants are symbols (a fit in which the
        start state follows the fitted eps_T and moduli, as the reference integration's does)."""
        p = self.params if params is None else params
        sigma = self._stress()
        x_plus = (float(log["strain"][0]) - sigma * (1 / p["modulus_martensite"] - 1 / p["modulus_austenite"])) \
            / p["transformation_strain"]
        if isinstance(x_plus, (ca.SX, ca.MX)):
            return ca.fmin(ca.fmax(x_plus, 0.0), FULL_MARTENSITE_START)
        return min(max(float(x_plus), 0.0), FULL_MARTENSITE_START)


class _LockedSystemModel(LockedModel):
    """A wire system of :mod:`sma_opt.systems` locked at the sidecar's configuration; states per its wire law."""

    system_name: ClassVar[str] = ""

    def _system(self):
        from sma_opt.systems import system_class

        return system_class(self.system_name)(self.params, self.smoothing)

    @cached_property  # the names depend on the system's structure only; building the system takes about 0.7 ms
    def state_names(self) -> tuple[str, ...]:
        return tuple(self._system().state_names())

    def _lock_state(self, system, what: str) -> list[float]:
        """The sidecar's ``initial_state`` at locking as a full state (``[x+, x-, T]`` per wire is expanded)."""
        x0 = self.metadata.get("initial_state", [])
        if len(x0) not in (3 * system.n_wires, system.n_states):
            raise ModelError(f"the {self.name} model needs the lock in the metadata: {what} and 'initial_state' "
                             f"[x+, x-, T] of {'the wire' if system.n_wires == 1 else f'each of the {system.n_wires} wires'} "
                             "at locking")
        return system.expand_state([float(v) for v in x0])

    def check_metadata(self) -> None:
        self._locked()

    def initial_guess(self, log) -> np.ndarray:
        system, _ = self._locked()
        return np.asarray(self._lock_state(system, ""), dtype=float)

    def _locked(self):
        """The system and its lock values (see :meth:`sma_opt.systems.WireSystem.lock_values`)."""
        raise NotImplementedError

    def wire_stresses(self, x) -> list:
        system, lock = self._locked()
        return list(system.stresses(x, "coupled", 0.0, lock))

    def rhs(self, x, u):
        system, lock = self._locked()
        return system.rhs(x, system.stresses(x, "coupled", 0.0, lock), [u[i] for i in range(len(self.input_columns))])

    def outputs(self, x, u):
        system, lock = self._locked()
        out = system.outputs(x, system.stresses(x, "coupled", 0.0, lock), "coupled", lock)
        return {name: out[name] for name in self.output_columns}


class SingleSpringModel(_LockedSystemModel):
    """The locked single SMA-spring (:class:`sma_opt.systems.SingleSpring`), pre-stressed to ``stress_Pa``."""

    name = "single_spring"
    system_name = "single_spring"
    input_columns = ("power_W",)
    output_columns = ("resistance_ohm", "force_N", "displacement_m")

    def _locked(self):
        if "stress_Pa" not in self.metadata:
            raise ModelError("the single_spring model needs the lock in the metadata: 'stress_Pa' (pre-stress) and "
                             "'initial_state' [x+, x-, T] at locking")
        system = self._system()
        sigma_p = float(self.metadata["stress_Pa"])
        x0 = self._lock_state(system, "'stress_Pa' (pre-stress)")
        (eps_p,) = system.strains(ca.DM(x0), [sigma_p])  # symbolic when the constants are fitted: no float()
        return system, [eps_p, sigma_p]


class OpposingModel(_LockedSystemModel):
    """The locked opposing pair of :class:`sma_opt.systems.OpposingPair` (both wires pre-stressed to ``stress_Pa``
    with the junction free, then locked; ``initial_state`` holds both wires' states at locking)."""

    name = "opposing"
    system_name = "opposing"
    input_columns = ("power_W_1", "power_W_2")
    output_columns = ("resistance_ohm_1", "resistance_ohm_2", "force_N_2", "displacement_m")

    def _locked(self):
        if "stress_Pa" not in self.metadata:
            raise ModelError("the opposing model needs the lock in the metadata: 'stress_Pa' (the common pre-stress) "
                             "and 'initial_state' [x+, x-, T] of both wires at locking")
        system = self._system()
        sigma_p = float(self.metadata["stress_Pa"])
        x0 = self._lock_state(system, "'stress_Pa' (the common pre-stress)")
        strains = system.strains(ca.DM(x0), [sigma_p, sigma_p])  # symbolic when the constants are fitted
        return system, [strains[0], strains[1], 0.0]


class NozzleModel(_LockedSystemModel):
    """The locked nozzle joint (:class:`sma_opt.systems.NozzleJoint`), locked at the sidecar's ``lock`` values."""

    name = "nozzle"
    system_name = "nozzle"
    input_columns = ("power_W_1", "power_W_2", "power_W_3")
    output_columns = ("resistance_ohm_1", "resistance_ohm_2", "resistance_ohm_3", "tip_x_m", "tip_y_m")
    position_columns = ("tip_x_m", "tip_y_m")

    def _locked(self):
        system = self._system()
        lock = self.metadata.get("lock", [])
        what = "'lock' (the three wire strains and the total wire force (N) at locking)"
        if len(lock) != system.n_lock:
            raise ModelError(f"the nozzle model needs the lock in the metadata: {what} and 'initial_state' "
                             "[x+, x-, T] of the three wires")
        self._lock_state(system, what)
        return system, [float(v) for v in lock]


MODELS: dict[str, type[LockedModel]] = {cls.name: cls for cls in (ConstantStressModel, SingleSpringModel, OpposingModel,
                                                                NozzleModel)}


def model_class(name: str) -> type[LockedModel]:
    """The locked model called ``name`` (a key of :data:`MODELS`); ModelError lists the known ones."""
    try:
        return MODELS[name]
    except KeyError:
        raise ModelError(f"unknown fit system '{name}'; available: {', '.join(MODELS)}") from None
