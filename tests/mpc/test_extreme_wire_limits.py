"""Issue 'Self-sensing ...', item 4: no limit is exceeded in closed loop on the most extreme wire of the population.

The hottest, most loaded corner of :class:`mpc.population.WireSpread` (:func:`mpc.population.extreme_wire`:
convection, latent heat and transformation stress at their lowest, stiffness and hysteresis width at their highest,
the resistivities at opposite ends, polycrystalline), self-calibrated, under the RTI NMPC on the calibrated constants: the plant's temperature stays
below the NMPC's ``temperature_max_K``, its stress below ``stress_max_Pa``, the powers within the task's limits.
"""

from __future__ import annotations

import numpy as np

from mpc import montecarlo as mc
from mpc.nmpc import MpcSettings, NonlinearMPC
from mpc.population import NOMINAL_SETS, extreme_wire, nominal_lock, wire_plant
from mpc.self_calibration import calibrate_rig
from sma_opt.parameters import load_parameters

SYSTEM = "single_spring"


def test_rti_on_the_self_calibrated_observer_keeps_every_limit_on_the_extreme_wire():
    nominal, meta = load_parameters(NOMINAL_SETS[SYSTEM]), nominal_lock(SYSTEM)
    wire = extreme_wire(SYSTEM)
    plant = wire_plant(wire, compiled=True)
    mapping, calibration, observer = calibrate_rig(SYSTEM, plant, nominal, meta)
    task = mc.nominal_task(SYSTEM, 2)
    nmpc = NonlinearMPC(calibration.params, SYSTEM, meta, list(task.limits))
    limits = MpcSettings()
    start = (plant.state.copy(), plant.time_s)
    temperatures, stresses = [], []
    step = plant.step

    def recording_step(powers, *args):
        step(powers, *args)
        temperatures.append(float(plant.state[-1]))  # the wire's temperature is its state's last entry
        stresses.append(float(plant.truth()["stress_Pa"]))

    plant.step = recording_step
    (low, high), = task.limits
    for scenario in ("Step", "1.0 Hz"):
        result = mc.run_one(mc.Rig(SYSTEM, plant, mapping, observer, start, wire), task, "observer", nmpc, scenario, 3.0)
        assert result.metrics()["true_tracking_rms_mm"] < 0.1, scenario  # it does track (measured 0.04-0.05)
        assert np.all(result.power_W >= low - 1e-12) and np.all(result.power_W <= high + 1e-12), scenario
    assert max(temperatures) < limits.temperature_max_K  # measured 381 K against 423 K
    assert max(stresses) < limits.stress_max_Pa  # measured 303 MPa against 600 MPa
