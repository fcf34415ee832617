"""The converged NMPC and the NLP's poor local minima (docs/mpc.md, "The converged NMPC").

On the opposing pair's peers rig (warmed up at 0.14 / 0.10 W, the junction 0.97 mm below a set
point that rises from 0), Ipopt started from the constant plan converges to a stationary point that
leaves both wires inside their hysteresis loops (objective about 1600, powers near the warm-up
ones: the junction never moves), while from the real-time iteration's plan of the same problem it
reaches about 330 with the second wire at its ceiling. The controller must not stay at the poor
point: with its default escapes (the RTI alongside, the stall search) its first powers heat the
second wire.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpc.converged import ConvergedMPC, system_settings
from mpc.nmpc import NonlinearMPC, default_settings
from mpc.peers import nominal_rig


@pytest.fixture(scope="module")
def rig():
    plant, meta, limits, warm, reference = nominal_rig("opposing")
    for _ in range(int(2.0 * plant.rate_hz)):  # as the peers: 2 s at the warm-up powers
        plant.step(warm)
    return plant, meta, limits, warm, reference


def _first(rig, settings, **solver):
    plant, meta, limits, warm, reference = rig
    controller = ConvergedMPC(plant.system.params, "opposing", meta, limits, settings=settings,
                              solver=system_settings("opposing", compile=False, **solver))
    controller.reset(plant.state, warm)
    controller.set_preview(lambda ahead: reference(ahead))
    return controller, controller.control(plant.state.copy(), reference(0.0))


def test_the_converged_nmpc_leaves_the_poor_local_minimum_of_the_opposing_pairs_first_sample(rig):
    settings = replace(default_settings("opposing"), compile=False)
    controller, u = _first(rig, settings)
    assert controller.failures == 0
    assert u[1] > 0.34 and u[0] < 0.06  # heat the second wire to pull the junction up
    assert controller.reseeds + controller.rti_restarts >= 1
    plain, u_plain = _first(rig, replace(settings, recover_stalls=False), rti_start=False)
    # without the escapes, the poor stationary point: powers near the warm-up ones
    assert plain.failures == 0 and abs(u_plain[1] - 0.10) < 0.01 and abs(u_plain[0] - 0.12) < 0.01
    plan = controller.plan()["U"]
    assert plan[1].mean() > plain.plan()["U"][1].mean() + 0.05


def test_the_rtis_plan_of_the_same_problem_is_a_better_start_for_ipopt(rig):
    """The two objectives are of one NLP: Ipopt from the RTI's iterate (the same problem, iterated
    to a fixed point) ends far below its solution from the constant plan."""
    plant, meta, limits, warm, reference = rig
    settings = replace(default_settings("opposing"), compile=False)
    plain, _ = _first(rig, replace(settings, recover_stalls=False), rti_start=False)
    p = np.concatenate([plant.state, np.array([reference((k + 1) * settings.interval_s)
                                               for k in range(settings.horizon)]), warm])
    bounds = {"p": p, "lbx": plain._lbw, "ubx": plain._ubw, "lbg": plain._lbg, "ubg": plain._ubg}
    plain.reset(plant.state, warm)
    cold = plain._solver(x0=plain._w, **bounds)
    rti = NonlinearMPC(plant.system.params, "opposing", meta, limits, settings=settings)
    rti.reset(plant.state, warm)
    rti.u_prev = warm.copy()
    rti.set_preview(lambda ahead: reference(ahead))
    for _ in range(10):
        rti.iterate(plant.state.copy(), reference(0.0))
    start = np.concatenate([rti.X.ravel("F"), rti.Z.ravel("F"), rti.U.ravel("F"), np.zeros(2)])
    warm_started = plain._solver(x0=start, **bounds)
    assert float(cold["f"]) > 1500 and float(warm_started["f"]) < 0.3 * float(cold["f"])
