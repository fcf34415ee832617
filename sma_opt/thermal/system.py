"""The clamped 1-D wire as a wire system: the same protocols, simulate() and result format as the lumped wire."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from sma_opt.systems.base import slack
from sma_opt.systems.single import SingleWire
from sma_opt.thermal.clamped import ClampedWire
from sma_opt.thermal.grid import HalfWireGrid


@dataclass(frozen=True, eq=False)
class ClampedSingleWire(SingleWire):
    """One wire between heat-sinking clamps (Appendix B), by cells along its half length.

    Mechanically the lumped :class:`~sma_opt.systems.SingleWire`: stress control, strain
    control (mean strain of the wire) and the coupled mode (ends held at the strain of locking),
    a held wire going slack rather than carry compression; displacement ``L0 eps``. The protocol's power (W) is the whole wire's, spread uniformly
    along it. States: ``[x+, x-, T]`` of every cell from the clamp to the centre, named
    ``x_plus_cell01`` ... Outputs: those of the lumped wire (``strain``, ``stress_Pa``, ``force_N``,
    ``resistance_ohm``, ``displacement_m``, and ``x_plus``, ``x_minus``, ``temperature_K`` as
    length-weighted means), plus ``temperature_centre_K``, ``temperature_clamp_K`` (the cell at
    the clamp) and ``austenite_fraction``.

    Parameters
    ----------
    end : str or float
        ``"isothermal"`` (default), ``"adiabatic"`` or a contact conductance (W/K).
    grid : HalfWireGrid, optional
        Default: :meth:`HalfWireGrid.stretched` for the parameter set's ``wire_length`` (the
        grid the convergence study in reports/thermal chose).
    """

    end: str | float = "isothermal"
    grid: HalfWireGrid | None = None

    name = "clamped_wire"
    structure_keys = ("thermal_conductivity",)

    @cached_property
    def model(self) -> ClampedWire:
        grid = self.grid or HalfWireGrid.stretched(self.params["wire_length"])
        return ClampedWire(self.params, grid, self.end, self.smoothing)

    @property
    def wire(self):  # the per-cell wire model, with the grid's length
        return self.model.wire

    @property
    def n_states(self) -> int:
        return self.model.n_states

    def state_names(self) -> list[str]:
        return [f"{name}_cell{k + 1:02d}" for k in range(self.model.cells) for name in self.model.wire.state_names]

    def stresses(self, state, mode: str, level, lock) -> list:
        if mode == "stress":
            return [level]
        if mode == "strain":
            return [slack(self.model.stress_at_strain(state, level))]
        if mode == "coupled":
            return [slack(self.model.stress_at_strain(state, lock[0]))]
        raise ValueError(f"mode must be one of stress, strain, coupled, got {mode!r}")

    def strains(self, state, stresses) -> list:
        return [self.model.mean_strain(state, stresses[0])]

    def rhs(self, state, stresses, powers):
        return self.model.rhs(state, stresses[0], powers[0] / self.params["wire_length"])

    def outputs(self, state, stresses, mode: str = "coupled", lock=()) -> dict[str, object]:
        model, sigma = self.model, stresses[0]
        strain = model.mean_strain(state, sigma)
        weights = [float(w) for w in model.grid.weights]
        cells = model.split(state)
        return {
            "strain": strain,
            "stress_Pa": sigma,
            "force_N": self.strands * sigma * self.cross_section,
            "resistance_ohm": model.resistance(state, sigma),
            "displacement_m": self.displacement([strain], [sigma]),
            "x_plus": sum(w * c[0] for w, c in zip(weights, cells)),
            "x_minus": sum(w * c[1] for w, c in zip(weights, cells)),
            "temperature_K": sum(w * c[2] for w, c in zip(weights, cells)),
            "temperature_centre_K": cells[-1][2],
            "temperature_clamp_K": cells[0][2],
            "austenite_fraction": model.austenite_fraction(state),
        }

    def initial_state(self, x_plus: float = 0.0, x_minus: float = 0.0, temperature: float | None = None) -> list[float]:
        one = super().initial_state(x_plus, x_minus, temperature)  # validates, one wire's [x+, x-, T]
        return one * self.model.cells
