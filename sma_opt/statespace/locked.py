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
from typing import ClassVar

import casadi as ca
import numpy as np

from sma_opt.errors import SmaOptError
from sma_opt.model.rates import RateSmoothing
from sma_opt.model.wire import WireModel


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
    state_names: ClassVar[tuple[str, ...]] = ()
    input_columns: ClassVar[tuple[str, ...]] = ()
    output_columns: ClassVar[tuple[str, ...]] = ()
    position_columns: ClassVar[tuple[str, ...]] = ("displacement_m",)

    def wire(self) -> WireModel:
        return WireModel(self.params, self.smoothing)

    def state_scale(self) -> np.ndarray:
        return np.ones(len(self.state_names))

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def physical_state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of a physical state (a fitted initial state): phase fractions in [0, 1], else as state_bounds."""
        lo, hi = self.state_bounds()
        fractions = np.array([n.startswith("x_") for n in self.state_names])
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

    def input_matrix(self, log) -> np.ndarray:
        """The log's input columns as rows ``(len(input_columns), samples)``, SI; ModelError names missing ones."""
        missing = [c for c in self.input_columns if not log.has(c)]
        if missing:
            raise ModelError(f"{log.path}: the {self.name} model needs input column(s) {', '.join(missing)}")
        return np.vstack([log[c] for c in self.input_columns])


class ConstantStressModel(LockedModel):
    name = "constant_stress"
    state_names = ("x_plus", "x_minus")
    input_columns = ("temperature_K",)
    output_columns = ("strain",)

    def _stress(self):
        if "stress_Pa" not in self.metadata:
            raise ModelError("the constant_stress model needs 'stress_Pa' in the log's metadata (sidecar)")
        return float(self.metadata["stress_Pa"])

    def state_bounds(self):
        # Loose: the dynamics keep the fractions in [0, 1]; bounds at 0 and 1 would sit on the
        # solution (x- = 0 under tension) and Ipopt's bound push would start it infeasible.
        return np.full(2, -0.05), np.full(2, 1.05)

    def rhs(self, x, u):
        wire = self.wire()
        return ca.vertcat(*wire.phase_rates(x[0], x[1], self._stress(), u[0]))

    def outputs(self, x, u):
        wire, sigma = self.wire(), self._stress()
        strain = wire.strain(sigma, x[0], x[1]) - sigma / self.params["modulus_austenite"]
        return {"strain": strain}

    def initial_guess(self, log) -> np.ndarray:
        if "initial_state" in self.metadata:
            return np.asarray(self.metadata["initial_state"], dtype=float)
        p = getattr(self.params, "base", self.params)  # numeric start values, also when fitting
        eps0 = float(log["strain"][0])
        sigma = self._stress()
        x_plus = (eps0 - sigma * (1 / float(p["modulus_martensite"]) - 1 / float(p["modulus_austenite"]))) / float(p["transformation_strain"])
        return np.array([min(max(x_plus, 0.0), 1.0), 0.0])


class SingleSpringModel(LockedModel):
    name = "single_spring"
    state_names = ("x_plus", "x_minus", "temperature")
    input_columns = ("power_W",)
    output_columns = ("resistance_ohm", "force_N", "displacement_m")

    def state_scale(self):
        return np.array([1.0, 1.0, 100.0])

    def state_bounds(self):
        return np.array([-0.05, -0.05, 150.0]), np.array([1.05, 1.05, 1500.0])

    def _lock(self) -> tuple[float, list[float]]:
        """Pre-stress (Pa) and the state at locking, from the sidecar."""
        if "stress_Pa" not in self.metadata or "initial_state" not in self.metadata:
            raise ModelError("the single_spring model needs the lock in the metadata: 'stress_Pa' (pre-stress) and "
                             "'initial_state' [x+, x-, T] at locking")
        return float(self.metadata["stress_Pa"]), [float(v) for v in self.metadata["initial_state"]]

    def _system(self):
        from sma_opt.systems import SingleSpring

        return SingleSpring(self.params, self.smoothing)

    def _stress(self, x):
        """Wire stress and strain of the locked spring system (the closed form of SingleSpring)."""
        system = self._system()
        sigma_p, x0 = self._lock()
        lock = [system.wire.strain(sigma_p, x0[0], x0[1]), sigma_p]
        (sigma,) = system.stresses(x, "coupled", 0.0, lock)
        (eps,) = system.strains(x, [sigma])
        return sigma, eps

    def rhs(self, x, u):
        sigma, _ = self._stress(x)
        return self.wire().rhs_at_stress(x, sigma, u[0])

    def wire_stresses(self, x) -> list:
        return [self._stress(x)[0]]

    def outputs(self, x, u):
        sigma, eps = self._stress(x)
        system = self._system()
        return {"resistance_ohm": system.wire.resistance(x[2], x[0], x[1], sigma),
                "force_N": sigma * system.cross_section,
                "displacement_m": system.displacement([eps], [sigma])}

    def initial_guess(self, log) -> np.ndarray:
        return np.asarray(self._lock()[1], dtype=float)


class OpposingModel(LockedModel):
    """The locked opposing pair of :class:`sma_opt.systems.OpposingPair` (both wires pre-stressed to ``stress_Pa``
    with the junction free, then locked; ``initial_state`` holds both wires' states at locking)."""

    name = "opposing"
    state_names = ("x_plus_1", "x_minus_1", "temperature_1", "x_plus_2", "x_minus_2", "temperature_2")
    input_columns = ("power_W_1", "power_W_2")
    output_columns = ("resistance_ohm_1", "resistance_ohm_2", "force_N_2", "displacement_m")

    def state_scale(self):
        return np.array([1.0, 1.0, 100.0] * 2)

    def state_bounds(self):
        return np.array([-0.05, -0.05, 150.0] * 2), np.array([1.05, 1.05, 1500.0] * 2)

    def _system(self):
        from sma_opt.systems import OpposingPair

        return OpposingPair(self.params, self.smoothing)

    def _lock(self):
        if "stress_Pa" not in self.metadata or len(self.metadata.get("initial_state", [])) != 6:
            raise ModelError("the opposing model needs the lock in the metadata: 'stress_Pa' (the common pre-stress) "
                             "and 'initial_state' [x+, x-, T] of both wires at locking")
        system = self._system()
        sigma_p, x0 = float(self.metadata["stress_Pa"]), [float(v) for v in self.metadata["initial_state"]]
        strains = [system.wire.strain(sigma_p, x0[3 * i], x0[3 * i + 1]) for i in range(2)]
        return system, [strains[0], strains[1], 0.0]

    def rhs(self, x, u):
        system, lock = self._lock()
        stresses = system.stresses(x, "coupled", 0.0, lock)
        return system.rhs(x, stresses, [u[0], u[1]])

    def wire_stresses(self, x) -> list:
        system, lock = self._lock()
        return list(system.stresses(x, "coupled", 0.0, lock))

    def outputs(self, x, u):
        system, lock = self._lock()
        stresses = system.stresses(x, "coupled", 0.0, lock)
        out = system.outputs(x, stresses, "coupled", lock)
        return {name: out[name] for name in self.output_columns}

    def initial_guess(self, log) -> np.ndarray:
        self._lock()
        return np.asarray(self.metadata["initial_state"], dtype=float)


class NozzleModel(LockedModel):
    """The locked nozzle joint (:class:`sma_opt.systems.NozzleJoint`), locked at the sidecar's ``lock`` values."""

    name = "nozzle"
    state_names = tuple(f"{n}_{i}" for i in (1, 2, 3) for n in ("x_plus", "x_minus", "temperature"))
    input_columns = ("power_W_1", "power_W_2", "power_W_3")
    output_columns = ("resistance_ohm_1", "resistance_ohm_2", "resistance_ohm_3", "tip_x_m", "tip_y_m")
    position_columns = ("tip_x_m", "tip_y_m")

    def state_scale(self):
        return np.array([1.0, 1.0, 100.0] * 3)

    def state_bounds(self):
        return np.array([-0.05, -0.05, 150.0] * 3), np.array([1.05, 1.05, 1500.0] * 3)

    def _lock(self):
        from sma_opt.systems import NozzleJoint

        lock, x0 = self.metadata.get("lock", []), self.metadata.get("initial_state", [])
        if len(lock) != NozzleJoint.n_lock or len(x0) != 9:
            raise ModelError("the nozzle model needs the lock in the metadata: 'lock' (the three wire strains and the "
                             "total wire force (N) at locking) and 'initial_state' [x+, x-, T] of the three wires")
        return NozzleJoint(self.params, self.smoothing), [float(v) for v in lock]

    def rhs(self, x, u):
        system, lock = self._lock()
        return system.rhs(x, system.stresses(x, "coupled", 0.0, lock), [u[0], u[1], u[2]])

    def wire_stresses(self, x) -> list:
        system, lock = self._lock()
        return list(system.stresses(x, "coupled", 0.0, lock))

    def outputs(self, x, u):
        system, lock = self._lock()
        out = system.outputs(x, system.stresses(x, "coupled", 0.0, lock), "coupled", lock)
        return {name: out[name] for name in self.output_columns}

    def initial_guess(self, log) -> np.ndarray:
        self._lock()
        return np.asarray(self.metadata["initial_state"], dtype=float)


MODELS: dict[str, type[LockedModel]] = {cls.name: cls for cls in (ConstantStressModel, SingleSpringModel, OpposingModel,
                                                                NozzleModel)}


def model_class(name: str) -> type[LockedModel]:
    """The locked model called ``name`` (a key of :data:`MODELS`); ModelError lists the known ones."""
    try:
        return MODELS[name]
    except KeyError:
        raise ModelError(f"unknown fit system '{name}'; available: {', '.join(MODELS)}") from None
