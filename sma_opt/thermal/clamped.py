"""The 1-D wire of Appendix B: conduction into the clamps, uniform stress, local phase and temperature.

Physics (B.2, eqs. 3, 5-9, 17-18), discretised by finite volumes on a
:class:`~sma_opt.thermal.grid.HalfWireGrid` (method of lines):

* Quasi-static momentum balance (eq. 3): one stress ``sigma(t)`` along the whole wire. In
  strain control the mean strain ``sum_i w_i (sigma B_i + A_i)`` is prescribed (``A_i`` the
  transformation strain, ``B_i`` the compliance of cell ``i``, ``w_i`` its length fraction), so
  ``sigma = (eps - sum w_i A_i) / sum w_i B_i``: closed form, as for the lumped systems.
* Heat balance per cell (eq. 5 with the corrected signs of eq. 2.7, see docs/corrections.md):
  the lumped wire's convection, Joule heating and latent heat, plus conduction
  ``kappa d2T/dx2``; the Joule heating ``j`` is uniform per unit length (the text's W/mm, a
  power-controlled supply). Phase fractions per cell follow eqs. 6-7.
* The wire is symmetric about its centre: half of it is modelled, with zero flux at the centre.
  At the clamp (ambient temperature) the end condition is ``isothermal`` (the text's choice),
  ``adiabatic``, or a finite contact conductance ``G`` (W/K) between the wire's end and the
  clamp: the heat flow through the end face is ``(T_clamp - T_0) / (w_0 / (2 kappa A) + 1 / G)``.
* Resistance (eq. 18): the lumped resistance of each cell's state, weighted by its length.

With adiabatic ends and a uniform start the conduction terms vanish and every cell follows the
lumped wire exactly (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from sma_opt.model.rates import RateSmoothing
from sma_opt.model.law import WireLaw, wire_law
from sma_opt.parameters import ParameterSet
from sma_opt.thermal.grid import GridError, HalfWireGrid

END_CONDITIONS = ("isothermal", "adiabatic")


@dataclass(frozen=True, eq=False)
class ClampedWire:
    """A wire between two heat-sinking clamps.

    Parameters
    ----------
    params : ParameterSet
        Wire parameters (SI), with ``thermal_conductivity`` (W/(m K)); ``wire_length`` is
        replaced by the grid's length.
    grid : HalfWireGrid
        Cells from the clamp to the centre.
    end : str or float
        ``"isothermal"``, ``"adiabatic"``, or a contact conductance in W/K (> 0).
    smoothing : RateSmoothing or None
        Passed to the wire model.
    """

    params: ParameterSet
    grid: HalfWireGrid
    end: str | float = "isothermal"
    smoothing: RateSmoothing | None = None

    def __post_init__(self) -> None:
        if isinstance(self.end, str):
            if self.end not in END_CONDITIONS:
                raise GridError(f"end must be one of {', '.join(END_CONDITIONS)} or a conductance in W/K, got '{self.end}'")
        elif not (math.isfinite(self.end) and self.end > 0):
            raise GridError(f"end conductance must be positive and finite (W/K), got {self.end}")
        if "thermal_conductivity" not in self.params:
            raise GridError(f"parameter set '{self.params.name}' has no thermal_conductivity (W/(m K))")

    @cached_property
    def wire(self) -> WireLaw:
        """The wire law of every cell (single crystal or polycrystal, as the parameter set says)."""
        return wire_law(self.params.with_values(source="clamped-wire grid length", wire_length=self.grid.length_m),
                        self.smoothing)

    @property
    def cells(self) -> int:
        return self.grid.cells

    @property
    def n_states(self) -> int:
        return self.wire.n_states * self.cells

    def split(self, state) -> list:
        """Per-cell wire states (``[x+, x-, T]`` for the single crystal), clamp first."""
        m = self.wire.n_states
        return [state[m * i: m * i + m] for i in range(self.cells)]

    def uniform_state(self, x_plus: float, x_minus: float, temperature: float) -> np.ndarray:
        return np.tile(self.wire.expand_state(x_plus, x_minus, temperature), self.cells)

    # Mechanics ---------------------------------------------------------------------------
    def stress_at_strain(self, state, mean_strain):
        """Uniform stress (Pa) that gives the mean strain ``mean_strain``."""
        w = self.grid.weights
        cells = self.split(state)
        offset = sum(float(wi) * self.wire.transformation_strain_of(c) for wi, c in zip(w, cells))
        compliance = sum(float(wi) * self.wire.compliance_of(c) for wi, c in zip(w, cells))
        return (mean_strain - offset) / compliance

    def mean_strain(self, state, stress):
        """Strain of the whole wire, the length-weighted mean of the cells' strains."""
        return sum(float(wi) * self.wire.strain_of(c, stress) for wi, c in zip(self.grid.weights, self.split(state)))

    def resistance(self, state, stress):
        """Resistance of the whole wire (ohm), eq. 18 by the cells."""
        return sum(float(wi) * self.wire.resistance_of(c, stress) for wi, c in zip(self.grid.weights, self.split(state)))

    def austenite_fraction(self, state):
        """Length-weighted austenite fraction of the whole wire."""
        return sum(float(wi) * (1.0 - sum(self.wire.mean_fractions(c))) for wi, c in zip(self.grid.weights, self.split(state)))

    # Heat ----------------------------------------------------------------------------------
    def rhs(self, state, stress, power_per_length):
        """``d state / dt`` at uniform ``stress`` (Pa) and Joule heating ``power_per_length`` (W/m)."""
        p, widths = self.params, self.grid.widths
        kappa = p["thermal_conductivity"]
        area = math.pi * p["wire_radius"] ** 2
        heat_capacity = p["density"] * p["specific_heat"]  # J/(m^3 K)
        cells = self.split(state)
        temperatures = [self.wire.temperature_of(c) for c in cells]
        # heat flow (W) through each face, in +x direction: the clamp face, interior faces, the centre
        if self.end == "adiabatic":
            clamp_flow = 0.0
        else:
            resistance = 0.5 * widths[0] / (kappa * area)
            if self.end != "isothermal":
                resistance += 1.0 / float(self.end)
            clamp_flow = (p["ambient_temperature"] - temperatures[0]) / resistance
        flows = [clamp_flow]
        for i in range(self.cells - 1):
            distance = 0.5 * (widths[i] + widths[i + 1])
            flows.append(kappa * area * (temperatures[i] - temperatures[i + 1]) / distance)
        flows.append(0.0)  # symmetry at the centre
        rates = []
        whole_wire_power = power_per_length * self.grid.length_m  # the lumped rate takes the whole wire's power
        for i, cell in enumerate(cells):
            local = self.wire.rhs(cell, stress, whole_wire_power)  # the temperature is the cell's last state
            conduction = (flows[i] - flows[i + 1]) / (heat_capacity * area * widths[i])
            rates.append(ca.vertcat(local[:-1], local[-1] + conduction))
        return ca.vertcat(*rates)

    def ode(self, mode: str = "stress") -> ca.Function:
        """``f(state, level, power_per_length) -> d state/dt`` with ``level`` the stress (Pa) or mean strain."""
        x, level, power = ca.SX.sym("x", self.n_states), ca.SX.sym("level"), ca.SX.sym("power_per_length")
        stress = level if mode == "stress" else self.stress_at_strain(x, level)
        return ca.Function(f"clamped_{mode}", [x, level, power], [self.rhs(x, stress, power)])

    def steady_state(self, stress: float, power_per_length: float, start: np.ndarray | None = None,
                     duration_s: float = 60.0) -> np.ndarray:
        """The state after heating at constant stress and power for ``duration_s`` (a steady profile when long enough).

        Integrated with CVODES (BDF, exact Jacobian, dense LAPACK LU).
        """
        f = self.ode("stress")
        x = ca.SX.sym("x", self.n_states)
        dae = {"x": x, "ode": f(x, stress, power_per_length)}
        integrator = ca.integrator("clamped_heat", "cvodes", dae, 0.0, duration_s,
                                   {"abstol": 1e-9, "reltol": 1e-8, "linear_solver": "csparse", "max_num_steps": 100000})
        x0 = self.uniform_state(1.0, 0.0, self.params["ambient_temperature"]) if start is None else start
        return np.array(integrator(x0=x0)["xf"]).ravel()


def isotherm_distance(grid: HalfWireGrid, temperatures: np.ndarray, temperature_K: float,
                      clamp_temperature_K: float | None = None) -> float:
    """Distance (m) from the clamp to where the cell temperatures (K, clamp to centre) first reach ``temperature_K``.

    Linear between cell centres; ``clamp_temperature_K`` (an isothermal clamp's temperature) adds the clamp face at
    x = 0 as a first point. Half the wire's length when the wire never gets that hot. Appendix B's boundary layer
    is the region below T_As (B.4.1: "the region that is above T_As extends closer to the boundary").
    """
    x = np.asarray(grid.centres, dtype=float)
    t = np.asarray(temperatures, dtype=float)
    if clamp_temperature_K is not None:
        x, t = np.concatenate([[0.0], x]), np.concatenate([[clamp_temperature_K], t])
    above = np.nonzero(t >= temperature_K)[0]
    if above.size == 0:
        return 0.5 * grid.length_m
    k = int(above[0])
    if k == 0:
        return float(x[0])
    return float(x[k - 1] + (temperature_K - t[k - 1]) / (t[k] - t[k - 1]) * (x[k] - x[k - 1]))


def boundary_layer_length(grid: HalfWireGrid, state: np.ndarray, threshold: float = 0.5,
                          wire: WireLaw | None = None) -> float:
    """Distance (m) from the clamp to where the austenite fraction first reaches ``threshold`` (linear between cells).

    ``wire``: the cells' wire law (default: the single crystal, three states per cell).
    """
    m = 3 if wire is None else wire.n_states
    cells = np.asarray(state, dtype=float).reshape(-1, m)
    austenite = np.array([1.0 - sum(wire.mean_fractions(c)) if wire is not None else 1.0 - c[0] - c[1] for c in cells])
    centres = grid.centres
    above = np.nonzero(austenite >= threshold)[0]
    if above.size == 0:
        return 0.5 * grid.length_m
    k = int(above[0])
    if k == 0:
        return 0.0
    a0, a1 = austenite[k - 1], austenite[k]
    return float(centres[k - 1] + (threshold - a0) / (a1 - a0) * (centres[k] - centres[k - 1]))



