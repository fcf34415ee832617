"""Issue 'Self-sensing ...', item 4: no limit is exceeded in closed loop on the most extreme wire of the population.

The hottest, most loaded corner of :class:`mpc.population.WireSpread` (:func:`mpc.population.extreme_wire`:
convection, latent heat and transformation stress at their lowest, stiffness and hysteresis width at their highest,
the resistivities at opposite ends, polycrystalline), self-calibrated, under the RTI NMPC on the calibrated constants: the plant's temperature stays
below the NMPC's ``temperature_max_K``, its stress below ``stress_max_Pa``, the powers within the task's limits.
"""

from __future__ import annotations

import numpy as np
import pytest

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


@pytest.mark.slow
def test_opposing_rti_on_the_self_calibrated_observer_keeps_every_limit_on_the_extreme_wire():
    # the benchmark's opposing RTI on the self-calibrated observer (3 sub-populations, the collapsed state), with the
    # settings and constraint back-off the committed run tuned and measured (reports/bench/mpc.json), on the corner
    # that the back-off measurement included: every sample of the plant below both limits, the powers within the task's
    import json
    from pathlib import Path

    from mpc.bench_mpc import rti_changes

    system = "opposing"
    tuning = json.loads((Path(__file__).parents[2] / "reports/bench/mpc.json").read_text())["details"]["tuning"][system]
    changes = rti_changes(tuning.get("nmpc", {}), tuning.get("backoff")).get("adaptive", {})
    rig = mc.prepare_rig(system, extreme_wire(system), 2, self_calibrate=True)
    assert rig.adaptive._ns == 14  # the observer's 3 sub-populations per wire
    task = mc.nominal_task(system, 2)
    limits = MpcSettings()
    lo, hi = min(lo for lo, _ in task.limits), max(hi for _, hi in task.limits)
    for scenario in mc.SCENARIOS[system]:
        result = mc.run_one(rig, task, "adaptive", rig.adaptive_rti(task, changes), scenario, 2.0, whole_period=True)
        metrics = result.metrics()  # the harness logs the plant's hottest wire and highest stress every sample
        assert metrics["true_tracking_rms_mm"] < 0.3, scenario  # it does move the joint
        assert np.all(result.power_W >= lo - 1e-12) and np.all(result.power_W <= hi + 1e-12), scenario
        assert metrics["peak_temperature_K"] < limits.temperature_max_K, (scenario, metrics["peak_temperature_K"])
        assert metrics["peak_stress_MPa"] < 1e-6 * limits.stress_max_Pa, (scenario, metrics["peak_stress_MPa"])
