"""A rig restarts its plant and its sensor: every configuration of a wire runs on the same sensor noise.

Before, ``Rig.restart`` put back the state and time only; the sensor's noise generator, its delay line and
the last powers went on from the previous run, so a run depended on what ran before it (the helper's
study found one opposing Step run at 0.140 or 0.036 mm by run order) and per-wire ratios between
configurations compared different noise.
"""

from __future__ import annotations

import numpy as np

from mpc import montecarlo as mc
from mpc.population import build_plant
from mpc.plant import SensorOptions


def _rig():
    plant = build_plant("single_spring", sensor=SensorOptions(noise_ohm=0.01, quantisation_ohm=5e-3, delay_steps=1,
                                                              seed=3))
    for _ in range(40):  # leave the lock: the delay line and the last powers hold something
        plant.step(np.array([0.2]))
    mapping = lambda ohm: -1e-3 * (ohm - 12.0)  # noqa: E731  (a linear mapping: the noise reaches the PI)
    return mc.Rig("single_spring", plant, mapping, None, (plant.state.copy(), plant.time_s))


def _run(rig, task, kp):
    return mc.run_one(rig, task, "mapping", mc.make_pid(task, (kp, 3e4, 0.0), 400.0), "1.0 Hz", 1.0,
                      compute_delay=False)


def test_runs_from_one_rig_see_the_same_plant_and_noise_whatever_ran_before():
    task = mc.Task("single_spring", ((0.0, 0.43),), -0.4e-3, 0.2e-3)
    rig = _rig()
    first = _run(rig, task, 3e3)
    _run(rig, task, 3e4)  # another configuration in between moves the plant and draws noise
    again = _run(rig, task, 3e3)
    assert np.array_equal(first.resistance_ohm, again.resistance_ohm)
    assert np.array_equal(first.true_m, again.true_m) and np.array_equal(first.power_W, again.power_W)


def test_without_the_snapshot_the_noise_goes_on():
    """The control experiment: restarting the state alone (the old behaviour) gives other readings."""
    task = mc.Task("single_spring", ((0.0, 0.43),), -0.4e-3, 0.2e-3)
    rig = _rig()
    rig.snapshot = None
    first = _run(rig, task, 3e3)
    again = _run(rig, task, 3e3)
    assert not np.array_equal(first.resistance_ohm, again.resistance_ohm)
