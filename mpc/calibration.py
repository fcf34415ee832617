"""The dissertation's calibration cycling of each system's rig (2.2.1.1, 2.2.2.2): the wire's linear mapping.

One dispatch for the Monte-Carlo benchmark (:mod:`mpc.montecarlo`) and the observer's self-calibration
(:mod:`mpc.self_calibration`), which both start from it.
"""

from __future__ import annotations

from mpc.plant import Plant
from mpc.population import NOMINAL_SETS
from sma_opt.parameters import load_parameters


def calibrate_wire(system: str, plant: Plant, observer, cycles: int):
    """The system's calibration cycling on ``plant`` (``cycles`` triangles), ``observer`` (or a recorder, or None)
    updated at every sample; returns the wire's mapping (the dissertation's procedure per system)."""
    from mpc.nozzle_scenarios import calibrate_nozzle
    from mpc.scenarios import calibrate_on_plant, calibrate_opposing
    from sma_opt.protocols import per_length

    if system == "single_spring":
        peak = per_length(0.008, load_parameters(NOMINAL_SETS[system])["wire_length"])
        return calibrate_on_plant(plant, peak, cycles=cycles, observer=observer)
    if system == "opposing":
        return calibrate_opposing(plant, observer, cycles=cycles)
    return calibrate_nozzle(plant, cycles=cycles, observer=observer)
