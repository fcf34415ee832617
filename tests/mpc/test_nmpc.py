"""NMPC (real-time iteration) and the linear MPC on the single SMA-spring."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from mpc.nmpc import MpcError, MpcSettings, NonlinearMPC
from mpc.plant import SensorOptions, single_spring_plant

LIMITS = [(0.06, 0.43)]


@pytest.fixture(scope="module")
def warm_spring():
    """The 2.2.1 rig after 3 s at 0.3 W (mid-transformation), and an NMPC on its own constants."""
    plant = single_spring_plant()
    meta = {"stress_Pa": float(plant.truth()["stress_Pa"]), "initial_state": list(plant.state)}
    for _ in range(1200):
        plant.step([0.3])
    controller = NonlinearMPC(plant.system.params, "single_spring", meta, LIMITS)
    return plant, meta, controller


def _reference(ahead: float) -> float:
    return -0.45e-3 - 0.1e-3 * np.sin(2 * np.pi * 0.5 * ahead)


def test_settings_and_inputs_are_checked():
    with pytest.raises(MpcError, match=r"MpcSettings.horizon must lie in \[1, 500\]"):
        MpcSettings(horizon=0)
    with pytest.raises(MpcError, match="qp_solver must be one of daqp, osqp, qrqp"):
        MpcSettings(qp_solver="quadprog")
    plant = single_spring_plant()
    meta = {"stress_Pa": 150e6, "initial_state": list(plant.state)}
    with pytest.raises(MpcError, match="power_limits_W must give 0 <= P_min < P_max"):
        NonlinearMPC(plant.system.params, "single_spring", meta, [(0.3, 0.1)], settings=MpcSettings(compile=False))


def test_several_gauss_newton_steps_per_sample_repeat_the_iteration_and_approach_the_converged_plan(warm_spring):
    """``iterations_per_sample`` k: one control call takes k Gauss-Newton steps from the same estimate, the plan of
    k single-step calls (to the last bit), each step closer to the plan the iteration converges to."""
    with pytest.raises(MpcError, match=r"iterations_per_sample must lie in \[1, 50\]"):
        MpcSettings(iterations_per_sample=0)
    with pytest.raises(MpcError, match="iterations_per_sample must be a whole number"):
        MpcSettings(iterations_per_sample=2.5)
    assert MpcSettings(iterations_per_sample=2.0).iterations_per_sample == 2  # from a JSON file
    plant, _, controller = warm_spring
    state = plant.state.copy()
    single = controller.settings

    def start():
        controller.reset(state, [0.3])
        controller.u_prev = np.array([0.3])
        controller.set_preview(_reference)

    try:
        controller.settings = replace(single, recover_stalls=False, iterations_per_sample=3)
        start()
        applied = controller.control(state, _reference(0.0))
        three = controller.U.copy()
        np.testing.assert_array_equal(applied, np.clip(three[:, 0], *LIMITS[0]))
        controller.settings = replace(single, recover_stalls=False)
        start()
        plans = []
        for _ in range(40):
            controller.iterate(state, _reference(0.0))
            plans.append(controller.U.copy())
        np.testing.assert_array_equal(three, plans[2])
        distances = [float(np.abs(plan - plans[-1]).max()) for plan in plans[:3]]
        assert distances[0] > distances[1] > distances[2] > 0.0, distances
    finally:
        controller.settings = single


def test_rti_converges_to_a_kkt_point_of_the_full_problem(warm_spring):
    """Iterated on a fixed problem, the Gauss-Newton steps contract and stop where Ipopt (exact Hessian,
    started there) finds nothing better: the same plan to 1e-6 W and the same cost."""
    plant, _, controller = warm_spring
    state = plant.state.copy()
    controller.reset(state, [0.3])
    controller.u_prev = np.array([0.3])
    controller.set_preview(_reference)
    changes = []
    for _ in range(40):
        before = controller.U.copy()
        controller.iterate(state, _reference(0.0))
        changes.append(np.abs(controller.U - before).max())
    assert changes[-1] < 1e-9 < changes[0]  # converged
    refs = controller._references(0.0)
    rti_cost = float(controller.data.cost(ca.DM(controller.X), ca.DM(controller.U), ca.DM(refs),
                                          ca.DM(controller.u_prev)))
    # the plan is dynamically consistent: Radau residuals and continuity at rounding level
    residual = max(np.abs(np.array(controller.data.interval(controller.Z[:, k], controller.X[:, k], controller.U[:, k],
                                                            controller.settings.interval_s)[0])).max()
                   for k in range(controller.settings.horizon))
    assert residual < 1e-9
    converged = controller.solve_converged(state, _reference(0.0))
    assert converged["status"] == "Solve_Succeeded"
    np.testing.assert_allclose(converged["U"], controller.U, atol=1e-6)
    np.testing.assert_allclose(converged["slack"], 0.0, atol=1e-7)  # no limit was in the way
    # Ipopt's own objective includes its slacks' (interior-point) values: compare the tracking cost itself
    ipopt_cost = float(controller.data.cost(ca.DM(converged["X"]), ca.DM(converged["U"]), ca.DM(refs),
                                            ca.DM(controller.u_prev)))
    assert ipopt_cost == pytest.approx(rti_cost, rel=1e-8)
    # and the plan moves the wire towards the set point (it contracts: the reference is below -0.35 mm)
    assert controller.predicted_positions()[0, -1] < -0.4e-3


def test_qp_backends_agree_and_a_failed_qp_holds_the_minimum_power(warm_spring):
    plant, meta, controller = warm_spring
    state = plant.state.copy()
    steps = {}
    for solver in ("daqp", "osqp", "qrqp"):
        other = controller if solver == "daqp" else NonlinearMPC(plant.system.params, "single_spring", meta, LIMITS,
                                                                   settings=MpcSettings(qp_solver=solver,
                                                                                        qp_tolerance=1e-9))
        other.reset(state, [0.3])
        other.u_prev = np.array([0.3])
        other.set_preview(_reference)
        steps[solver] = other.iterate(state, 0.0)
    assert steps["osqp"] == pytest.approx(steps["daqp"], abs=1e-4)
    assert steps["qrqp"] == pytest.approx(steps["daqp"], abs=1e-6)
    # daqp warm-started from its own active set: the same step as a cold start, in fewer iterations
    qp = controller._qp
    data = controller._qp_data(state, controller.X, controller.Z, controller.U, controller._references(0.0),
                               controller.u_prev)
    qp._sense = None
    cold = qp.solve(*data[:7])
    cold_iterations = qp.iterations
    warm = qp.solve(*data[:7])
    np.testing.assert_allclose(warm, cold, atol=1e-10)
    assert cold_iterations >= 1 and qp.iterations < cold_iterations, (cold_iterations, qp.iterations)
    failures = controller.failures
    controller._qp.solve = lambda *args: None  # the QP solver reports failure
    try:
        powers = controller.control(state, _reference(0.0))
    finally:
        del controller._qp.solve
    np.testing.assert_array_equal(powers, [LIMITS[0][0]])  # degrades gracefully: the minimum power
    assert controller.failures == failures + 1  # and reports it


def test_nmpc_on_the_observer_tracks_the_spring_within_its_limits():
    """Table 11's 1 Hz set point: the NMPC fed by the observer's state tracks better than the PI."""
    from mpc.scenarios import single_spring_scenarios

    sensor = SensorOptions(noise_ohm=0.01, seed=4)
    (pi,) = single_spring_scenarios(4.0, sensor, ("1.0 Hz",), estimator="observer")
    (nmpc,) = single_spring_scenarios(4.0, sensor, ("1.0 Hz",), estimator="observer", controller="nmpc")
    m = nmpc.result.metrics()
    limits = (nmpc.mapping.power_min_W, nmpc.mapping.power_max_W)
    assert m["time_beyond_power_limit_s"] == 0.0
    assert limits[0] - 1e-12 <= nmpc.result.power_W.min() and nmpc.result.power_W.max() <= limits[1] + 1e-12
    assert m["true_tracking_rms_mm"] < 0.8 * pi.result.metrics()["true_tracking_rms_mm"]  # seen: 0.022 against 0.034 mm
    with pytest.raises(ValueError, match="controller must be one of pid, nmpc, lmpc"):
        single_spring_scenarios(1.0, sensor, ("1.0 Hz",), controller="mpc")


def test_linear_mpc_linearisation_matches_finite_differences_of_the_radau_step(warm_spring):
    from mpc.linear_mpc import LinearMPC
    from sma_opt.statespace.radau import RadauProblem
    from sma_opt.statespace.step import StepKernel, integrate

    plant, meta, _ = warm_spring
    lmpc = LinearMPC(plant.system.params, "single_spring", meta, LIMITS, operating_powers_W=[0.3])
    problem = RadauProblem(lmpc.model, ca.SX.sym("theta", 0), 2)
    kernel = StepKernel(problem)
    h = lmpc.settings.interval_s

    def step(x, u):
        states, _, _ = integrate(kernel, np.full((1, 2), u), np.array([0.0, h]), np.zeros(0), x)
        return states[:, -1]

    x_op, u_op = lmpc.x_op, lmpc.u_op[0]
    np.testing.assert_allclose(step(x_op, u_op), x_op, rtol=1e-5, atol=1e-7)  # steady (20 s settle: 4e-6 K per step left)
    scale = np.array([1e-4, 1e-4, 1e-3])
    for j in range(3):
        e = np.zeros(3)
        e[j] = scale[j]
        column = (step(x_op + e, u_op) - step(x_op - e, u_op)) / (2 * scale[j])
        np.testing.assert_allclose(lmpc.A[:, j], column, rtol=1e-3, atol=1e-6 * np.abs(lmpc.A).max())
    column = (step(x_op, u_op + 1e-5) - step(x_op, u_op - 1e-5)) / 2e-5
    np.testing.assert_allclose(lmpc.B[:, 0], column, rtol=5e-3, atol=1e-9)  # seen 0.17 %: stages taken at x_op
    lmpc.set_preview(_reference)
    powers = lmpc.control(plant.state.copy(), _reference(0.0))
    assert LIMITS[0][0] - 1e-9 <= powers[0] <= LIMITS[0][1] + 1e-9


def test_linear_mpc_operating_point_is_where_the_wires_transform():
    """The nozzle's three wires equally heated at mid-range stay martensite: zero gain there, so the default
    operating point is the level with the largest gain over the horizon."""
    from mpc.linear_mpc import LinearMPC
    from mpc.plant import nozzle_plant

    plant = nozzle_plant()
    meta = {"lock": list(plant.lock), "initial_state": list(plant.state)}
    limits = [(0.001, 0.113)] * 3
    mid = LinearMPC(plant.system.params, "nozzle", meta, limits, operating_powers_W=[0.057] * 3)
    chosen = LinearMPC(plant.system.params, "nozzle", meta, limits)
    assert mid.gain_m_per_W < 1e-6  # no transformation, no gain: the tip would never move
    assert chosen.gain_m_per_W > 1e-2  # m/W over the 2 s horizon (seen 0.056)
    assert np.all(chosen.x_op[0::3] + chosen.x_op[1::3] < 1.0 - 1e-3)  # some austenite in every wire


def _cold_run(recover: bool, seconds: float = 1.5):
    """State feedback on the cold locked rig (room temperature, untransformed), plan started at the
    minimum power, set point 0.6 mm of contraction: positions (m) and the controller."""
    plant = single_spring_plant()
    meta = {"stress_Pa": float(plant.truth()["stress_Pa"]), "initial_state": list(plant.state)}
    controller = NonlinearMPC(plant.system.params, "single_spring", meta, LIMITS,
                              settings=MpcSettings(recover_stalls=recover))
    controller.reset(plant.state, [LIMITS[0][0]])
    controller.set_preview(lambda ahead: -0.6e-3)
    positions = []
    for _ in range(int(seconds * plant.rate_hz)):
        plant.step(controller.control(plant.state.copy(), -0.6e-3))
        positions.append(plant.truth()["displacement_m"] - plant.origin_m)
    return np.array(positions), controller


def test_a_stalled_iteration_restarts_from_a_better_plan():
    """Along a cold plan the position does not respond to the power (no transformation), so plain
    Gauss-Newton keeps the minimum power however far the set point is; the stall recovery rolls out
    constant-power candidates and restarts from a better one, and the wire then tracks."""
    stuck, plain = _cold_run(recover=False)
    assert np.max(np.abs(stuck)) < 0.02e-3  # never moved
    assert np.max(plain.U) < LIMITS[0][0] + 0.01
    moved, recovering = _cold_run(recover=True)
    assert recovering.reseeds >= 1
    assert abs(moved[-1] + 0.6e-3) < 0.05e-3  # at the set point to 50 um after 1.5 s
    assert recovering.failures == 0


@pytest.mark.parametrize("shape", ["sinusoid", "steps", "circle", "star"])
def test_preview_references_are_the_set_points_at_the_interval_ends(shape):
    from mpc.nmpc import preview_references
    from mpc.nozzle_scenarios import circle, mercedes_star
    from mpc.scenarios import sinusoid, steps

    reference = {"sinusoid": sinusoid(1e-3, 5e-4, 2.0, 0.1), "steps": steps([1e-3, 2e-3, 0.5e-3], 0.013, 0.0),
                 "circle": circle(4e-3, 10.0, 0.0), "star": mercedes_star(4e-3, 0.011, 0.0)}[shape]
    settings, now = MpcSettings(), 0.2
    refs = preview_references(lambda ahead: reference(now + ahead), reference(now), settings)
    expected = np.column_stack([np.atleast_1d(reference(now + (k + 1) * settings.interval_s))
                                for k in range(settings.horizon)])
    assert refs.shape == expected.shape and np.array_equal(refs, expected)
    assert np.unique(refs, axis=1).shape[1] > 1  # the horizon spans more than one set point
    # a grid with fine first intervals: 5 of 4 ms (ends 4..20 ms), then 15 sharing the rest of the horizon
    fine = replace(settings, fine_intervals=5, fine_interval_s=0.004)
    coarse = (fine.horizon * fine.interval_s - 0.02) / (fine.horizon - 5)
    times = [0.004 * (k + 1) for k in range(5)] + [0.02 + coarse * (k + 1) for k in range(fine.horizon - 5)]
    refs = preview_references(lambda ahead: reference(now + ahead), reference(now), fine)
    expected = np.column_stack([np.atleast_1d(reference(now + t)) for t in times])
    assert refs.shape == expected.shape and np.allclose(refs, expected, rtol=0.0, atol=1e-12)


def test_the_crystal_nmpc_reads_a_polycrystalline_observer_s_collapsed_state():
    # the self-calibrated opposing observer runs on 3 sub-populations, the RTI on the single crystal: attach and every
    # call read the observer's state collapsed to the crystal's (ResistanceObserver.state_for), not its first entries
    from mpc.population import nominal_lock
    from sma_opt.model.polycrystal import as_polycrystal
    from sma_opt.parameters import load_parameters
    from sma_opt.sensing.observer import ResistanceObserver

    params, meta = load_parameters("furst2012_opposing"), nominal_lock("opposing")
    poly = ResistanceObserver(as_polycrystal(params, 3), "opposing", dict(meta), 400.0)
    poly.x[:14] = [1, 0, 1, 0, 0.4, 0, 300.0, 1, 0, 0.5, 0, 0, 0, 296.0]
    nmpc = NonlinearMPC(params, "opposing", meta, [(0.0, 0.32), (0.0, 0.32)])
    nmpc.attach(poly)
    expected = poly.state_for(nmpc.model.state_names)
    np.testing.assert_allclose(expected, [0.8, 0, 300.0, 0.5, 0, 296.0], atol=1e-12)
    np.testing.assert_allclose(nmpc.X[:, 0], expected, atol=1e-12)
    powers = nmpc(0.1e-3, None)
    assert powers.shape == (2,) and np.all(np.isfinite(powers))


@pytest.mark.parametrize("improvement, replaced", [(0.1, False), (0.03, True), (0.0, True)])
def test_the_stall_search_replaces_the_plan_by_a_candidate_cheaper_by_the_margin(warm_spring, monkeypatch,
                                                                                improvement, replaced):
    """At the end of a stall search the cheapest candidate becomes the plan only when it is cheaper than the current
    plan by at least ``reseed_improvement`` (here 5 % cheaper: kept at 10 %, taken at 3 % and 0)."""
    from dataclasses import replace

    plant, _, controller = warm_spring
    controller.reset(plant.state)
    monkeypatch.setattr(controller, "settings", replace(controller.settings, reseed_improvement=improvement))
    candidate = (controller.X + 1.0, controller.Z + 1.0, controller.U + 0.01)
    monkeypatch.setattr(controller, "_rollout_cost", lambda state, U, refs: (candidate, 95.0))
    controller._search = {"current": 100.0, "pending": [controller.U], "best": None, "best_cost": 100.0}
    reseeds, U = controller.reseeds, controller.U.copy()
    controller._stall_search_step(plant.state, np.zeros((1, controller.settings.horizon)), True)
    assert controller._search is None
    assert (controller.reseeds == reseeds + 1) is replaced
    assert np.array_equal(controller.U, candidate[2] if replaced else U)
    with pytest.raises(MpcError, match=r"reseed_improvement must lie in \[0, 0.9\]"):
        MpcSettings(reseed_improvement=1.0)


def test_fine_first_intervals_are_the_plan_s_grid(warm_spring):
    """With ``fine_intervals`` the first intervals are ``fine_interval_s`` long: the converged plan's states at the
    interval ends are the model's ODE (scipy's Radau, tight tolerances) under the plan's held powers on that grid,
    Ipopt on the same grid finds the same plan, and the preview is read at those ends."""
    from scipy.integrate import solve_ivp

    plant, meta, _ = warm_spring
    settings = MpcSettings(horizon=8, interval_s=0.05, fine_intervals=4, fine_interval_s=0.01)
    # the horizon stays 8 x 50 ms: the other 4 intervals share the 0.36 s the fine ones leave
    np.testing.assert_allclose(settings.interval_lengths_s, [0.01] * 4 + [0.09] * 4, rtol=0, atol=1e-15)
    assert settings.interval_ends_s[-1] == pytest.approx(0.4, abs=1e-15) and settings.horizon_s == pytest.approx(0.4)
    np.testing.assert_allclose(settings.interval_ends_s, np.cumsum(settings.interval_lengths_s), rtol=0, atol=1e-15)
    assert not settings.uniform_grid and MpcSettings().uniform_grid
    controller = NonlinearMPC(plant.system.params, "single_spring", meta, LIMITS, settings=settings)
    state = plant.state.copy()
    controller.reset(state, [0.3])
    controller.u_prev = np.array([0.3])
    controller.set_preview(_reference)
    for _ in range(40):
        controller.iterate(state, _reference(0.0))
    np.testing.assert_allclose(controller._references(0.0)[0], _reference(settings.interval_ends_s), rtol=0, atol=1e-15)
    x, u = ca.SX.sym("x", controller.data.ns), ca.SX.sym("u", 1)
    rhs = ca.Function("rhs", [x, u], [controller.model.rhs(x, u)])
    t, ends, y = 0.0, [], state.copy()
    for k, h in enumerate(settings.interval_lengths_s):
        sol = solve_ivp(lambda _, s: np.array(rhs(s, controller.U[0, k])).ravel(), (t, t + h), y, method="Radau",
                        rtol=1e-10, atol=1e-12)
        y, t = sol.y[:, -1], t + h
        ends.append(y)
    position = lambda s: float(controller.data.state_outputs(s)[0])  # noqa: E731
    errors = [abs(position(e) - position(controller.X[:, k + 1])) for k, e in enumerate(ends)]
    # the collocation's error (seen: 0.8 um in the stiff first interval, below 0.2 um after); with the QP's
    # linearisation on the uniform grid instead (the mapped intervals all interval_s long) the plan is 60 um off
    assert max(errors) < 5e-6, errors
    converged = controller.solve_converged(state, _reference(0.0))
    assert converged["status"] == "Solve_Succeeded"
    np.testing.assert_allclose(converged["U"], controller.U, atol=1e-6)
    # the stall search's rollout of the plan's powers lands on the plan's states (a rollout on another grid: tens of um)
    rolled, _, _ = controller._rollout(state, controller.U, controller._references(0.0), controller.u_prev)
    rolled = np.array(rolled)
    assert max(abs(position(rolled[:, k + 1]) - position(controller.X[:, k + 1])) for k in range(8)) < 1e-7
    # and the converged NMPC's own NLP (mpc.converged, Ipopt from a constant start) finds the same first powers
    from mpc.converged import ConvergedMPC, system_settings
    own = ConvergedMPC(plant.system.params, "single_spring", meta, LIMITS, settings=replace(settings, recover_stalls=False),
                       solver=system_settings("single_spring", compile=False, rti_start=False))
    own.reset(state, [0.3])
    own.u_prev = np.array([0.3])
    own.set_preview(_reference)
    own.control(state, _reference(0.0))
    np.testing.assert_allclose(own.plan()["U"], controller.U, atol=1e-5)
    with pytest.raises(MpcError, match=r"MpcSettings.fine_intervals must lie in \[0, 7\]"):
        MpcSettings(horizon=8, fine_intervals=8)
    with pytest.raises(MpcError, match="fine_interval_s must be shorter than interval_s"):
        MpcSettings(interval_s=0.05, fine_intervals=4, fine_interval_s=0.05)
    with pytest.raises(MpcError, match="whole number"):
        MpcSettings(fine_intervals=2.5)
    from mpc.dompc_baseline import DoMpcController
    from mpc.linear_mpc import LinearMPC
    with pytest.raises(MpcError, match="uniform prediction grid"):
        LinearMPC(plant.system.params, "single_spring", meta, LIMITS, settings=settings)
    with pytest.raises(MpcError, match="one step length"):
        DoMpcController(controller.data)


def test_dompc_at_its_best_compiles_and_solves_as_uncompiled(warm_spring, tmp_path):
    """do-mpc's compile_nlp (which in do-mpc 5.1.2 calls nlpsol without importing it: the peers' best do-mpc ran
    uncompiled until session 22) builds and loads, and the compiled NLP gives the uncompiled one's first powers."""
    pytest.importorskip("do_mpc")
    from mpc.dompc_baseline import DoMpcController

    plant, meta, _ = warm_spring
    small = NonlinearMPC(plant.system.params, "single_spring", meta, LIMITS,
                         settings=MpcSettings(horizon=3, compile=False))
    state = plant.state.copy()
    refs = np.full((1, 3), -0.5e-3)
    powers = {}
    for compiled in (False, True):
        peer = DoMpcController(small.data, best=True, compile=compiled, workdir=str(tmp_path))
        assert peer.compiled is compiled
        powers[compiled] = peer.control(state, refs, np.array([0.3]))
    assert np.all(np.isfinite(powers[True]))
    np.testing.assert_allclose(powers[True], powers[False], atol=1e-6)
    # a second compiled NLP of another size in the same process is its own (not the first library again)
    longer = NonlinearMPC(plant.system.params, "single_spring", meta, LIMITS,
                          settings=MpcSettings(horizon=4, compile=False))
    other = DoMpcController(longer.data, best=True, compile=True)
    assert np.all(np.isfinite(other.control(state, np.full((1, 4), -0.5e-3), np.array([0.3]))))
