"""Offset-free tracking of the RTI NMPC (``MpcSettings.tracking_integral_per_s``): a constant model-plant mismatch.

The plant is the 2.2.1 single spring on the controller's own constants, but it receives 85 % of the commanded power (a
power calibration error); the controller reads the plant's exact state. Asked to contract 0.05 mm further from a
mid-transformation state, the plain RTI stops 0.050 mm short (seen: the wire then sits still inside its hysteresis
loop); with the integrated tracking error shifting the reference it ends 0.006 mm from the set point. Not by a
smooth correction: the shift first grows negative on the approach (more power, across the transformation front),
the wire overshoots and the shift integrates back to +0.037 mm while the wire sits still inside the loop.

Not every mismatch is this benign (seen while writing this test): with the model's convection coefficient 30 % too
high the plain RTI settles 0.068 mm past the set point and the shift, started by the approach's own error, runs to
its clamp and leaves 0.024 mm on the other side: inside the hysteresis loop the position does not follow the
reference monotonically, which an integrator cannot fix.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpc.nmpc import MpcError, MpcSettings, NonlinearMPC, default_settings
from mpc.plant import single_spring_plant

LIMITS = [(0.06, 0.43)]
POWER_GAIN = 0.85  # the plant receives this share of the commanded power


@pytest.fixture(scope="module")
def mismatched():
    plant = single_spring_plant()
    meta = {"stress_Pa": float(plant.truth()["stress_Pa"]), "initial_state": list(plant.state)}
    for _ in range(1200):  # 3 s at 0.3 W: mid-transformation
        plant.step([0.3])
    controller = NonlinearMPC(plant.system.params, "single_spring", meta, LIMITS)
    return plant, (plant.state.copy(), plant.time_s), controller


def _hold(plant, start, controller, rate: float, target: float, samples: int = 1000):
    """Hold ``target`` (m, the model's frame) from ``start`` for 2.5 s; the position (m) over the last 0.5 s."""
    plant.state, plant.time_s = start[0].copy(), start[1]
    controller.settings = replace(default_settings("single_spring"), tracking_integral_per_s=rate)
    controller.reset(plant.state)
    controller.set_preview(None)
    positions = []
    for _ in range(samples):
        plant.step(POWER_GAIN * controller.control(plant.state, target))
        positions.append(float(np.array(controller.data.state_outputs(plant.state)[0]).ravel()[0]))
    return np.array(positions[-200:])


def test_the_integrated_error_removes_the_offset_plain_rti_leaves(mismatched):
    plant, start, controller = mismatched
    here = float(np.array(controller.data.state_outputs(start[0])[0]).ravel()[0])
    target = here - 0.05e-3  # 0.05 mm further contracted: still inside the transformation
    plain = _hold(plant, start, controller, 0.0, target)
    offset_plain = abs(float(np.mean(plain)) - target)
    assert offset_plain > 30e-6  # the mismatch leaves a steady offset (seen: 50 um)
    fixed = _hold(plant, start, controller, 10.0, target)
    offset_fixed = abs(float(np.mean(fixed)) - target)
    assert offset_fixed < 0.25 * offset_plain, (offset_plain, offset_fixed)  # seen: 6 um
    assert np.ptp(fixed) < 5e-6  # settled, not oscillating
    assert abs(controller.reference_shift[0]) > 10e-6  # it is the shift that did it (seen: +37 um, see above)
    controller.reset(start[0])
    np.testing.assert_array_equal(controller.reference_shift, 0.0)  # reset forgets the integral


def test_settings_are_checked():
    with pytest.raises(MpcError, match=r"tracking_integral_per_s must lie in \[0, 1000\]"):
        MpcSettings(tracking_integral_per_s=-1.0)
    with pytest.raises(MpcError, match=r"tracking_integral_max_m must lie in"):
        MpcSettings(tracking_integral_max_m=1.0)
    with pytest.raises(MpcError, match=r"sample_period_s must lie in"):
        MpcSettings(sample_period_s=0.0)
