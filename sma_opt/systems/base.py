"""What every wire system shares: states, boundary-condition modes, outputs.

A system is ``n`` identical wires (one :class:`~sma_opt.model.wire.WireModel`)
with a mechanical coupling. Its differential state is the wires' states side
by side, ``[x+_1, x-_1, T_1, x+_2, ...]``. Mechanical equilibrium is algebraic
and linear in the wire strains for every system here, so it is solved in
closed form (no Newton iteration anywhere).

Three boundary-condition modes cover every protocol step:

``stress``
    All wires carry a prescribed stress ``level`` (Pa): stress-free heating and
    cooling, pre-stressing by load control. (Wires in series with a free
    junction carry the same force.)
``strain``
    The wires are in series with their junctions free and the total length is
    prescribed: the mean wire strain is ``level``. Equal stresses,
    ``sigma = (n level - sum A_i) / sum B_i`` with ``A_i = eps_T (x+_i - x-_i)``
    and ``B_i`` the compliance (eqs. 2.21, 2.22): pre-straining and
    displacement-controlled tensile tests.
``coupled``
    The system's own structure (spring, locked junction, joint) with its ends
    fixed, referred to the configuration at the moment of locking (``lock``,
    see :meth:`WireSystem.lock_values`).

A wire cannot push: where the ends are held by a displacement (strain mode, and
the single wire's coupled mode) a closed-form stress below zero means the wire
has gone slack, and the stress is the smooth :func:`slack` of it (zero, to within
``SLACK_WIDTH_PA`` e^(-sigma/width), instead of a compression the wire could not
carry). Its strain is then its own free strain, not the gap's. The spring, the
opposing pair and the nozzle keep their wires in tension by construction and use
the linear closed forms as they are.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import casadi as ca

from sma_opt.errors import MissingParameterError
from sma_opt.model.rates import RateSmoothing
from sma_opt.model.special import soft_floor
from sma_opt.model.law import WireLaw, wire_law
from sma_opt.parameters import SPECS, WIRE_KEYS, ParameterSet

MODES = ("stress", "strain", "coupled")

#: Width (Pa) of the smooth floor at zero stress for a wire held by a displacement: a tension of
#: 0.5 MPa or more is unchanged to 1e-20 relative.
SLACK_WIDTH_PA = 1e4


def slack(stress):
    """Smooth ``max(stress, 0)`` for a wire that goes slack instead of carrying compression (Pa)."""
    return soft_floor(stress, 0.0, 1.0 / SLACK_WIDTH_PA)


@dataclass(frozen=True, eq=False)
class WireSystem(ABC):
    """Base class: ``n_wires`` identical wires and a coupling.

    Parameters
    ----------
    params : ParameterSet
        Wire (and structure) parameters, SI.
    smoothing : RateSmoothing or None
        Passed to the wire model (``None``: exact rates).
    """

    params: ParameterSet
    smoothing: RateSmoothing | None = None

    #: Name used on the command line and in logs.
    name = "system"
    #: Number of wires.
    n_wires = 1
    #: Number of values that describe the locked configuration (see lock_values).
    n_lock = 0
    #: Whether the wires are in series (strain mode: equal stress, mean strain prescribed);
    #: otherwise each wire is held at the prescribed strain.
    series_wires = True
    #: Whether the coupled mode holds the wires by a displacement alone (then they go slack, see slack()).
    slack_in_coupled = False
    #: Parameter keys the structure needs beside the wire model's (checked by :meth:`check_parameters`).
    structure_keys: ClassVar[tuple[str, ...]] = ()
    #: Keys read when the set has them (defaults otherwise); a template of the system includes them.
    optional_keys: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def required_keys(cls) -> tuple[str, ...]:
        """Every parameter key the system needs: the wire model's (:data:`WIRE_KEYS`), then the structure's."""
        return (*WIRE_KEYS, *cls.structure_keys)

    def check_parameters(self) -> None:
        """Raise MissingParameterError naming every key the run will need that the set lacks (unit and meaning).

        Called before a run (:func:`sma_opt.simulate.check_run`), so a missing key is reported
        before any segment runs, not when the segment that first reads it starts.
        """
        missing = [key for key in self.required_keys() if key not in self.params]
        if missing:
            listed = "; ".join(f"'{key}' ({SPECS[key].unit}: {SPECS[key].description})" for key in missing)
            raise MissingParameterError(
                f"{getattr(self.params, 'where', f'parameter set {self.params.name!r}')} lacks {len(missing)} key(s) the {self.name} system needs: {listed}. "
                f"`sma-opt params template {self.name}` writes a set with every key it needs", missing)
        self.wire  # the wire law checks its own keys (a polycrystal's) when it is built

    @cached_property
    def wire(self) -> WireLaw:
        """The wire law of every wire (single crystal or polycrystal, as the parameter set says)."""
        return wire_law(self.params, self.smoothing)

    @property
    def wire_states(self) -> int:
        """State components per wire (3 for the single crystal, ``2 n + 1`` for ``n`` sub-populations)."""
        return self.wire.n_states

    @property
    def n_states(self) -> int:
        return self.wire_states * self.n_wires

    @property
    def cross_section(self) -> float:
        """Wire cross-section, m^2."""
        return math.pi * self.params["wire_radius"] ** 2

    @property
    def strands(self) -> int:
        """Parallel strands per actuator (force = strands x stress x cross-section)."""
        return int(round(self.params["wire_strands"])) if "wire_strands" in self.params else 1

    @property
    def spring_modulus(self) -> float:
        """``K = k L0 / A_c``: the bias spring's stiffness as stress per unit wire strain, Pa."""
        return self.params["spring_stiffness"] * self.params["wire_length"] / self.cross_section

    def state_names(self) -> list[str]:
        """Names of the state components, with per-wire suffixes when ``n_wires > 1``."""
        return [f"{name}{self.suffix(i)}" for i in range(self.n_wires) for name in self.wire.state_names]

    def suffix(self, wire: int) -> str:
        """Column suffix of wire ``wire`` (0-based): ``''`` for one wire, else ``_1``, ``_2``, ..."""
        return "" if self.n_wires == 1 else f"_{wire + 1}"

    def split(self, state) -> list:
        """The per-wire state vectors of a system state."""
        m = self.wire_states
        return [state[m * i : m * i + m] for i in range(self.n_wires)]

    # Equilibrium -----------------------------------------------------------------------
    def _offsets_and_compliances(self, state):
        wires = self.split(state)
        offsets = [self.wire.transformation_strain_of(w) for w in wires]
        compliances = [self.wire.compliance_of(w) for w in wires]
        return offsets, compliances

    def stresses(self, state, mode: str, level, lock) -> list:
        """Wire stresses (Pa) in ``mode`` at boundary value ``level`` and lock values ``lock``."""
        offsets, compliances = self._offsets_and_compliances(state)
        if mode == "stress":
            return [level] * self.n_wires
        if mode == "strain":
            if not self.series_wires:
                return [slack((level - a) / b) for a, b in zip(offsets, compliances)]
            common = slack((self.n_wires * level - sum(offsets)) / sum(compliances))
            return [common] * self.n_wires
        if mode == "coupled":
            strains = self.coupled_strains(offsets, compliances, lock)
            stresses = [(e - a) / b for e, a, b in zip(strains, offsets, compliances)]
            return [slack(s) for s in stresses] if self.slack_in_coupled else stresses
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")

    def strains(self, state, stresses) -> list:
        """Wire strains from the stresses, eq. 2.8."""
        return [self.wire.strain_of(w, s) for s, w in zip(stresses, self.split(state))]

    @abstractmethod
    def coupled_strains(self, offsets, compliances, lock) -> list:
        """Wire strains in the coupled mode, closed form (each system derives its own)."""

    @abstractmethod
    def lock_values(self, strains: list[float], stresses: list[float]) -> list[float]:
        """The ``n_lock`` numbers that fix the coupled configuration, from the strains and stresses at locking."""

    @abstractmethod
    def displacement(self, strains, stresses):
        """The system's displacement output, m (see docs/log_format.md)."""

    # Dynamics ----------------------------------------------------------------------------
    def rhs(self, state, stresses, powers):
        """``d state / dt`` given the wire stresses (Pa) and powers (W)."""
        return ca.vertcat(*[self.wire.rhs(w, s, p) for w, s, p in zip(self.split(state), stresses, powers)])

    def outputs(self, state, stresses, mode: str = "coupled", lock=()) -> dict[str, object]:
        """Named outputs (SI) as CasADi expressions: per wire strain, stress, force, resistance; displacement.

        Systems add their own (see :meth:`extra_outputs`).
        """
        strains = self.strains(state, stresses)
        out: dict[str, object] = {}
        for i, (w, sigma, eps) in enumerate(zip(self.split(state), stresses, strains)):
            s = self.suffix(i)
            out[f"strain{s}"] = eps
            out[f"stress_Pa{s}"] = sigma
            out[f"force_N{s}"] = self.strands * sigma * self.cross_section
            out[f"resistance_ohm{s}"] = self.wire.resistance_of(w, sigma)
            if "x_plus" not in self.wire.state_names:  # polycrystal: the mean fractions beside the grains' states
                out[f"x_plus{s}"], out[f"x_minus{s}"] = self.wire.mean_fractions(w)
        out["displacement_m"] = self.displacement(strains, stresses)
        out.update(self.extra_outputs(state, mode, lock))
        return out

    def extra_outputs(self, state, mode: str, lock) -> dict[str, object]:
        """System-specific output columns (none by default)."""
        return {}

    def initial_state(self, x_plus: float = 0.0, x_minus: float = 0.0, temperature: float | None = None) -> list[float]:
        """Every wire in the same state; temperature defaults to ambient (K)."""
        temp = self.params["ambient_temperature"] if temperature is None else temperature
        for name, value in (("x_plus", x_plus), ("x_minus", x_minus)):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"initial {name} must lie in [0, 1], got {value}")
        if x_plus + x_minus > 1.0:
            raise ValueError(f"initial x_plus + x_minus must be at most 1, got {x_plus + x_minus}")
        if not temp > 0:
            raise ValueError(f"initial temperature must be positive (K), got {temp}")
        return self.wire.expand_state(x_plus, x_minus, temp) * self.n_wires

    def expand_state(self, compact) -> list[float]:
        """A full system state from ``[x+, x-, T]`` per wire (every sub-population of a wire alike).

        A state that already has :attr:`n_states` values is returned as it is.
        """
        values = [float(v) for v in compact]
        if len(values) == self.n_states:
            return values
        if len(values) != 3 * self.n_wires:
            raise ValueError(f"initial_state needs {self.n_states} values (the full {self.name} state) or [x+, x-, T] "
                             f"per wire ({3 * self.n_wires}), got {len(values)}")
        return [v for i in range(self.n_wires) for v in self.wire.expand_state(*values[3 * i: 3 * i + 3])]
