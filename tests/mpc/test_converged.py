"""The converged NMPC: its NLP expanded to SX or kept MX per system, the per-system warm start, the compile cache."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpc.converged import ConvergedMPC, ConvergedSettings, compiled_nlp, system_settings
from mpc.nmpc import default_settings
from mpc.peers import nominal_rig


def _warmed_rig(system: str):
    """The nominal rig after 200 samples at its warm-up powers: (plant, metadata, limits, powers, reference)."""
    plant, meta, limits, warm, reference = nominal_rig(system)
    for _ in range(200):
        plant.step(warm)
    return plant, meta, limits, warm, reference


@pytest.fixture(scope="module")
def spring():
    return _warmed_rig("single_spring")


def _first_powers(spring, **settings):
    plant, meta, limits, warm, reference = spring
    controller = ConvergedMPC(plant.system.params, "single_spring", meta, limits,
                              solver=ConvergedSettings(compile=False, **settings))
    controller.reset(plant.state, warm)
    controller.set_preview(lambda ahead: reference(ahead))
    return controller, controller.control(plant.state.copy(), reference(0.0))


def test_the_nlp_is_expanded_to_sx_by_default_and_solves_the_same_problem_as_the_mx_graph(spring):
    expanded, u_sx = _first_powers(spring)
    graph, u_mx = _first_powers(spring, expand=False)
    assert expanded._solver.get_function("nlp_hess_l").class_name() == "SXFunction"
    assert graph._solver.get_function("nlp_hess_l").class_name() == "MXFunction"
    assert expanded.failures == graph.failures == 0
    np.testing.assert_allclose(u_sx, u_mx, atol=1e-5)
    np.testing.assert_allclose(expanded.plan()["U"], graph.plan()["U"], atol=1e-4)


def test_each_system_has_its_measured_warm_start():
    assert system_settings("single_spring").warm_start and system_settings("nozzle").warm_start
    opposing = system_settings("opposing")
    assert not opposing.warm_start and opposing.mu_init == 1e-3
    # the opposing pair's NLP kept MX so that its C compiles (seconds, not tens of minutes); the spring's expanded
    assert not opposing.expand and system_settings("single_spring").expand
    assert not system_settings("nozzle").expand  # its expanded C did not compile in 15 min (session 23)
    assert system_settings("opposing", compile=False).compile is False


def test_without_the_multiplier_warm_start_no_multipliers_are_passed(spring, monkeypatch):
    controller, _ = _first_powers(spring, warm_start=False)
    seen = []
    solver = controller._solver
    monkeypatch.setattr(controller, "_solver", lambda **args: seen.append(set(args)) or solver(**args))
    controller._solver.stats = solver.stats
    plant, _, _, _, reference = spring
    controller.control(plant.state.copy(), reference(0.0))
    assert "lam_x0" not in seen[0] and "lam_g0" not in seen[0]


def test_a_missing_library_is_not_built_when_asked_not_to(spring, monkeypatch, tmp_path):
    monkeypatch.setattr("tempfile.gettempdir", lambda: str(tmp_path))
    controller, _ = _first_powers(spring)
    assert compiled_nlp(controller._solver, build=False) is None
    plant, meta, limits, _, _ = spring
    cached_only = ConvergedMPC(plant.system.params, "single_spring", meta, limits,
                               solver=ConvergedSettings(compile=True, compile_missing=False))
    # the NLP's library (the RTI alongside may have compiled its own QP data there: MpcSettings.compile)
    assert not cached_only.compiled and not list(tmp_path.glob("sma_opt_codegen/nlp_*.so"))


@pytest.fixture(scope="module")
def pair():
    return _warmed_rig("opposing")


def test_the_opposing_pairs_nlp_generates_code_small_enough_to_compile(pair, tmp_path, monkeypatch):
    plant, meta, limits, _, _ = pair
    controller = ConvergedMPC(plant.system.params, "opposing", meta, limits,
                              solver=system_settings("opposing", compile=False))
    assert controller.settings.horizon == 20
    monkeypatch.chdir(tmp_path)
    controller._solver.generate_dependencies("nlp.c")
    # 2.7 MB, gcc -O1 in 10 s; expanded to SX 30.6 MB (gcc -O1 over ten CPU minutes), the MX graph calling the
    # interval's function with its Jacobian outputs 23 MB (third derivatives of the model in the Hessian)
    assert (tmp_path / "nlp.c").stat().st_size < 5_000_000


def test_the_opposing_pairs_mx_nlp_solves_as_the_expanded_one(pair):
    plant, meta, limits, warm, reference = pair
    settings = replace(default_settings("opposing"), horizon=4, compile=False)
    out = []
    for expand in (False, True):
        controller = ConvergedMPC(plant.system.params, "opposing", meta, limits, settings=settings,
                                  solver=system_settings("opposing", compile=False, expand=expand, rti_start=False))
        controller.reset(plant.state, warm)
        controller.set_preview(lambda ahead: reference(ahead))
        out.append((controller, controller.control(plant.state.copy(), reference(0.0))))
    (graph, u_mx), (expanded, u_sx) = out
    assert graph._solver.get_function("nlp_hess_l").class_name() == "MXFunction"
    assert graph.failures == expanded.failures == 0 and graph.iterations == expanded.iterations
    np.testing.assert_allclose(u_mx, u_sx, atol=1e-7)
    np.testing.assert_allclose(graph.plan()["U"], expanded.plan()["U"], atol=1e-6)


def test_outputs_only_keeps_the_chosen_outputs_exactly():
    import casadi as ca

    from mpc.converged import _outputs_only

    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [x[0] * x[1], ca.jacobian(x[0] * x[1], x), ca.sin(x)], ["x"], ["y", "dy", "s"])
    kept = _outputs_only(f, (0, 2))
    point = [0.3, -1.7]
    assert kept.n_out() == 2 and kept.name_out() == ["y", "s"]
    assert float(kept(point)[0]) == float(f(point)[0])
    assert np.array_equal(np.array(kept(point)[1]), np.array(f(point)[2]))
