"""Joint moment balance, stresses, adhesive helpers and the bat and nozzle design problems."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sma_opt.design import (bond_force, bond_length, gravity_moment, joint_moment, joint_peak_stress, max_wire_force,
                            preload_force, second_moment_of_area, wire_force, wire_moment_arm, wire_stress)
from sma_opt.design.bat import (EQ_1_25_FIXED, TABLE_2_BOUNDS, BatDesignNLP, BatDesignProblem, DesignError,
                                predict_bending, solve_bat)
from sma_opt.design.nozzle import NozzleDesignProblem, solve_nozzle, table1_bending_deg


def test_joint_moment_and_stress_hand_calculation():
    # Table 3 joint: B_J = 3 mm, H_J = 0.075 mm, E = 30 GPa, c = 7.5 mm, theta = 2 rad
    inertia = 3e-3 * (0.075e-3) ** 3 / 12
    assert second_moment_of_area(3e-3, 0.075e-3) == pytest.approx(inertia, rel=1e-15)
    assert float(joint_moment(2.0, 30e9, 3e-3, 0.075e-3, 7.5e-3)) == pytest.approx(30e9 * inertia * 2 / 7.5e-3, rel=1e-14)
    assert float(joint_peak_stress(2.0, 30e9, 0.075e-3, 7.5e-3)) == pytest.approx(300e6, rel=1e-14)  # 1.22
    assert float(wire_stress(1.0, 0.075e-3)) == pytest.approx(4 / (math.pi * 0.075e-3**2), rel=1e-14)  # 1.21


def test_wire_force_small_angle_lever_and_gravity():
    # a = b = 0, r_B = r_H = r: at theta -> 0 the arm is r and F = M_J / r
    r, c = 1.2e-3, 8.5e-3
    theta = 1e-6
    assert float(wire_moment_arm(theta, 0.0, r, 0.0, r, c)) == pytest.approx(r, rel=1e-6)
    moment = float(joint_moment(theta, 30e9, 3e-3, 0.075e-3, c))
    assert float(wire_force(theta, 0.0, r, 0.0, r, c, 30e9, 3e-3, 0.075e-3)) == pytest.approx(moment / r, rel=1e-5)
    # gravity adds m g x_cg cos(theta) (eq. 1.16, the lever arm the printed 1.20 drops)
    with_mass = float(wire_force(theta, 0.0, r, 0.0, r, c, 30e9, 3e-3, 0.075e-3, mass=0.002, lever_arm=0.05))
    assert with_mass == pytest.approx((moment + 0.002 * 9.80665 * 0.05) / r, rel=1e-5)
    assert float(gravity_moment(math.pi / 3, 0.002, 0.05)) == pytest.approx(0.002 * 9.80665 * 0.05 * 0.5, rel=1e-12)


def test_wire_through_joint_end_has_no_arm():
    """Table 3's optimum (a = r_B = b = r_H = 0): the wire passes through P0, so eq. 1.20's bracket is 0."""
    assert abs(float(wire_moment_arm(1.0, 0.0, 0.0, 0.0, 0.0, 7.5e-3))) < 1e-18


def test_adhesive_and_preload_numbers_from_the_text():
    # 1.3.2.3: 50 um wire, 560 MPa, 6 MPa shear -> sigma d / (4 tau) = 1.17 mm (the text rounds to 1.10 mm)
    length = bond_length(560e6, 50e-6, 6e6)
    assert length == pytest.approx(1.1667e-3, rel=1e-4)
    assert bond_force(6e6, 50e-6, length) == pytest.approx(max_wire_force(560e6, 50e-6), rel=1e-12)  # 1.27 = 1.28
    assert preload_force(160e6, 25e-6) == pytest.approx(6 * 160e6 * math.pi * 25e-6**2, rel=1e-14)  # 1.30
    with pytest.raises(ValueError, match="diameter"):
        bond_length(560e6, -1.0, 6e6)


@pytest.fixture(scope="module")
def bat_result():
    return solve_bat(starts=12, seed=7)


def test_bat_optimum_is_a_kkt_point_with_the_limits_active(bat_result):
    assert bat_result.status == "Solve_Succeeded"
    assert bat_result.kkt_residual < 1e-6
    names = [c["constraint"] for c in bat_result.active_constraints]
    assert any(n.startswith("joint stress") for n in names)
    assert any(n.startswith("SMA stress") for n in names)
    assert bat_result.R_mm == pytest.approx(0.075 * 30000 / (2 * 300), rel=1e-6)  # R = H E / (2 sigma_J) when g2 is active
    for name, value in EQ_1_25_FIXED.items():
        assert bat_result.variables[name] == pytest.approx(value, rel=1e-12)


def test_no_start_finds_a_better_feasible_point(bat_result):
    nlp = BatDesignNLP(BatDesignProblem())
    best = bat_result.theta_deg
    for start in nlp.starts(20, seed=99):
        run = nlp.solve_one(start)
        if run["success"] and run["violation"] < 1e-6:
            assert math.degrees(run["z"][-1]) <= best + 1e-5
    # and random feasible-looking perturbations of the optimum are not better and feasible
    rng = np.random.default_rng(0)
    z0 = np.array([bat_result.variables[n] * (1e-3 if n == "E" else 1.0) for n in
                   ("a", "r_B", "b", "r_H", "c", "L0A", "d_SMA", "eps_SMA", "eps_pre", "E", "B_J", "H_J")] +
                  [math.radians(bat_result.theta_deg)])
    for _ in range(200):
        z = np.clip(z0 + rng.normal(0, 1e-3, z0.size) * (nlp.ubx - nlp.lbx), nlp.lbx, nlp.ubx)
        f, g = (np.array(v).ravel() for v in nlp.functions(z))
        if np.all(g <= nlp.ubg + 1e-9) and np.all(g >= nlp.lbg - 1e-9):
            assert -f[0] <= math.radians(bat_result.theta_deg) + 1e-9


def test_path_constraint_holds_between_the_discretisation_points(bat_result):
    """Semi-infinite constraint: check the SMA stress on a 10x finer path than the NLP used."""
    v = bat_result.variables
    theta = math.radians(bat_result.theta_deg)
    geometry = tuple(v[k] * 1e-3 for k in ("a", "r_B", "b", "r_H", "c"))
    for t in np.linspace(theta / 240, theta, 240):
        force = float(wire_force(t, *geometry, v["E"] * 1e6, v["B_J"] * 1e-3, v["H_J"] * 1e-3))
        assert float(wire_stress(force, v["d_SMA"] * 1e-3)) <= 150e6 * (1 + 1e-6)


def test_as_built_prediction_and_table3_kinematics():
    from sma_opt.design.bat import TABLE_3_AS_BUILT, TABLE_3_OPTIMUM

    assert predict_bending(dict(TABLE_3_AS_BUILT, eps_SMA=0.02)) == pytest.approx(64.55, abs=0.05)
    assert predict_bending(TABLE_3_OPTIMUM) == pytest.approx(104.66, abs=0.05)  # not Table 3's 114.9


def test_table3_is_the_joint_stress_only_optimum_with_l0a_at_its_bound():
    """Issue 19: dropping the SMA stress limit (g1) reproduces Table 3: 114.9 deg, c = 7.5 mm, R = 3.8 mm (rounded)."""
    variant = solve_bat(BatDesignProblem(enforce_sma_stress=False), starts=8, seed=3)
    assert variant.status == "Solve_Succeeded" and variant.kkt_residual < 1e-6
    assert variant.theta_deg == pytest.approx(114.9, abs=0.1)  # Table 3, printed to 0.1 deg
    assert variant.theta_deg == pytest.approx(114.957, abs=1e-3)  # the optimum itself
    assert variant.variables["c"] == pytest.approx(7.524, abs=1e-3)  # Table 3: 7.5
    assert variant.R_mm == pytest.approx(3.750, abs=1e-3)  # Table 3: 3.8
    assert variant.variables["L0A"] == pytest.approx(60.0, abs=1e-6)  # at its bound: Table 3's "50" is a misprint
    for name in ("a", "r_B", "b", "r_H"):
        assert variant.variables[name] == pytest.approx(0.0, abs=1e-6)  # the wire runs through P0, as in Table 3
    names = [c["constraint"] for c in variant.active_constraints]
    assert "joint stress <= 300 MPa" in names and not any(n.startswith("SMA stress") for n in names)


def test_table3_c_is_not_the_joint_limit_of_7p5_mm():
    from sma_opt.design.bat import TABLE_3_OPTIMUM

    limit = math.degrees(2 * 7.5e-3 * 300e6 / (0.075e-3 * 30e9))
    assert limit == pytest.approx(114.59, abs=0.01)  # not 114.9
    theta = predict_bending(dict(TABLE_3_OPTIMUM, L0A=60.0))  # c = 7.5 mm at L0A = 60 mm bends past that limit
    assert theta == pytest.approx(115.15, abs=0.01)
    assert float(joint_peak_stress(math.radians(theta), 30e9, 0.075e-3, 7.5e-3)) / 1e6 == pytest.approx(301.5, abs=0.1)


def test_bat_report_writes_the_table3_reproduction(bat_result, tmp_path):
    import json

    from sma_opt.design.report import bat_report

    bat_report(bat_result.to_dict(), tmp_path)
    reproduction = json.loads((tmp_path / "bat.json").read_text())["table3"]["table3_reproduction"]
    assert reproduction["theta_deg"] == pytest.approx(114.957, abs=1e-3)
    assert reproduction["c"] == pytest.approx(7.524, abs=1e-3) and reproduction["L0A"] == pytest.approx(60.0, abs=1e-6)
    assert reproduction["R_mm"] == pytest.approx(3.750, abs=1e-3)
    text = (tmp_path / "bat.md").read_text()
    assert "joint stress limit only" in text and "114.957" in text and "114.59 deg" in text
    assert "is the joint-stress limit 2 c sigma_Y,joint" not in text  # the old misreading is gone


@pytest.mark.parametrize("change, message", [
    ({"bounds": dict(TABLE_2_BOUNDS, c=(10.0, 0.5))}, "bounds of 'c' are empty"),
    ({"bounds": dict(TABLE_2_BOUNDS, a=(-1.0, 5.0))}, "'a' cannot be negative"),
    ({"fixed": dict(EQ_1_25_FIXED, H_J=2.0)}, "fixed value H_J"),
    ({"bounds": dict(TABLE_2_BOUNDS, eps_SMA=(0.045, 0.05))}, "cannot contract below eps_pre"),
])
def test_bad_design_input_names_the_problem(change, message):
    with pytest.raises(DesignError, match=message):
        BatDesignProblem(**change)


def test_limits_that_allow_no_bending_are_an_error():
    # a 1 kPa wire stress limit cannot bend a 30 GPa ribbon: only theta = 0 (eps_SMA = eps_pre) is feasible
    with pytest.raises(DesignError, match="no bending worth the name.*SMA stress"):
        solve_bat(BatDesignProblem(sma_stress_limit=1e3), starts=3)


def test_unreachable_strain_range_names_the_kinematics():
    # a 0.5 mm joint cannot take up 60 mm x 2 % = 1.2 mm of wire contraction at any angle
    bounds = dict(TABLE_2_BOUNDS, c=(0.5, 0.5), L0A=(60.0, 60.0), eps_SMA=(0.02, 0.02))
    with pytest.raises(DesignError, match="kinematics"):
        solve_bat(BatDesignProblem(bounds=bounds), starts=3)


def test_nozzle_prediction_and_design():
    assert table1_bending_deg() == pytest.approx(22.16, abs=0.01)
    result = solve_nozzle(starts=6)
    assert result["status"] == "Solve_Succeeded"
    assert result["theta_deg"] == 15.0
    assert result["variables"]["eps_SMA"] >= 0.02 - 1e-9
    assert result["peak_sma_stress_MPa"] <= 150.0 + 1e-6
    assert result["variables"]["L0A"] < 26.0  # shorter than the Table 1 wire
    assert result["table1_theta_deg"] == pytest.approx(22.16, abs=0.01)
    with pytest.raises(DesignError, match="min_strain"):
        NozzleDesignProblem(min_strain=0.05)
