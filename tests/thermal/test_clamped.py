"""The 1-D clamped wire (Appendix B) against closed forms and the lumped wire."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sma_opt.model.wire import WireModel
from sma_opt.parameters import load_parameters
from sma_opt.thermal import ClampedWire, GridError, HalfWireGrid

PARAMS = load_parameters("furst2012_tensile_100um")


def fin_temperature(x: np.ndarray, length: float, power_per_length: float, params) -> np.ndarray:
    """Steady temperature of a uniformly heated fin with both ends at ambient (no transformation)."""
    radius, h, kappa = params["wire_radius"], params["convection_coefficient"], params["thermal_conductivity"]
    m = math.sqrt(2 * h / (kappa * radius))
    plateau = power_per_length / (2 * math.pi * radius * h)
    return params["ambient_temperature"] + plateau * (1 - np.cosh(m * (x - length / 2)) / math.cosh(m * length / 2))


def steady_austenite_temperatures(wire: ClampedWire, power_per_length: float) -> np.ndarray:
    """Steady cell temperatures with every cell held in austenite: the heat equation is affine in T, one solve."""
    T = ca.SX.sym("T", wire.cells)
    state = ca.vertcat(*[ca.vertcat(0.0, 0.0, T[i]) for i in range(wire.cells)])
    residual = wire.ode("stress")(state, 0.0, power_per_length)[2::3]
    f = ca.Function("heat", [T], [residual, ca.jacobian(residual, T)])
    value, jacobian = (np.array(a) for a in f(np.zeros(wire.cells)))
    return np.linalg.solve(jacobian, -value.ravel())


@pytest.mark.parametrize("length", [0.02, 0.06])
def test_steady_profile_without_transformation_is_the_fin_solution(length):
    """Austenite throughout (stays austenite when hot and stress-free): the heat equation alone, vs its closed form."""
    grid = HalfWireGrid.stretched(length, first_cell_m=2e-5, growth=1.1, max_cell_m=2.5e-4)
    wire = ClampedWire(PARAMS.with_values(latent_heat=0.0), grid)
    temperatures = steady_austenite_temperatures(wire, 3.0)
    exact = fin_temperature(grid.centres, length, 3.0, PARAMS)
    rise = exact.max() - PARAMS["ambient_temperature"]
    assert np.max(np.abs(temperatures - exact)) < 2e-3 * rise  # second-order finite volumes on this grid


def test_grid_convergence_of_the_centre_temperature():
    """Halving the cells shrinks the error against the fin solution about fourfold (second order)."""
    errors = []
    for cells in (10, 20, 40):
        grid = HalfWireGrid.uniform(0.02, cells)
        wire = ClampedWire(PARAMS.with_values(latent_heat=0.0), grid)
        temperatures = steady_austenite_temperatures(wire, 3.0)
        errors.append(np.max(np.abs(temperatures - fin_temperature(grid.centres, 0.02, 3.0, PARAMS))))
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.2)
    assert errors[1] / errors[2] == pytest.approx(4.0, rel=0.2)


def test_adiabatic_ends_reduce_to_the_lumped_wire():
    """Uniform start, adiabatic ends: every cell follows the lumped model (same heating per volume)."""
    grid = HalfWireGrid.stretched(0.05)
    wire = ClampedWire(PARAMS, grid, end="adiabatic")
    f = wire.ode("stress")
    lumped = WireModel(PARAMS.with_values(wire_length=0.05))
    x3 = ca.SX.sym("x", 3)
    g = ca.Function("lumped", [x3], [lumped.rhs_at_stress(x3, 50e6, 5.0 * 0.05)])
    start = [1.0, 0.0, 295.0]
    ref = solve_ivp(lambda t, y: np.array(g(y)).ravel(), (0, 5.0), start, method="Radau", rtol=1e-10, atol=1e-12)
    x = ca.SX.sym("x", wire.n_states)
    integrator = ca.integrator("i", "cvodes", {"x": x, "ode": f(x, 50e6, 5.0)}, 0.0, 5.0, {"abstol": 1e-12, "reltol": 1e-10})
    end = np.array(integrator(x0=wire.uniform_state(*start))["xf"]).ravel().reshape(-1, 3)
    assert np.max(np.abs(end - ref.y[:, -1])) < 1e-6 * 300
    assert ref.y[2, -1] > 350  # it did heat and transform
    assert ref.y[0, -1] < 0.5


def test_isothermal_clamps_leave_an_untransformed_layer_at_the_ends():
    grid = HalfWireGrid.stretched(0.02)
    wire = ClampedWire(PARAMS, grid)
    state = wire.steady_state(0.0, 6.0, duration_s=30.0).reshape(-1, 3)
    assert state[0, 0] > 0.99  # the clamp cell stays M+
    assert 1 - state[-1, 0] - state[-1, 1] > 0.99  # the centre is austenite
    assert state[0, 2] < state[-1, 2]


def test_bad_end_conditions_are_rejected():
    grid = HalfWireGrid.uniform(0.02, 4)
    with pytest.raises(GridError, match="end must be one of isothermal, adiabatic"):
        ClampedWire(PARAMS, grid, end="cold")
    with pytest.raises(GridError, match="conductance must be positive"):
        ClampedWire(PARAMS, grid, end=-1.0)
    with pytest.raises(GridError, match="growth must lie in"):
        HalfWireGrid.stretched(0.02, growth=3.0)


def test_contact_conductance_lies_between_adiabatic_and_isothermal():
    """A finite clamp conductance G: colder ends than adiabatic, warmer than isothermal; G -> infinity is isothermal."""
    grid = HalfWireGrid.stretched(0.02, first_cell_m=2e-5, growth=1.1, max_cell_m=2.5e-4)
    params = PARAMS.with_values(latent_heat=0.0)
    ends = {}
    for end in ("isothermal", 1e-4, 1e-3, 1.0, "adiabatic"):
        ends[end] = steady_austenite_temperatures(ClampedWire(params, grid, end), 3.0)[0]
    assert ends["isothermal"] < ends[1.0] < ends[1e-3] < ends[1e-4] < ends["adiabatic"]
    assert ends[1.0] - ends["isothermal"] < 0.01  # 1 W/K is far above the wire's own conductance kappa A / cell
    # steady energy balance of the half wire: Joule input = convection + flow into the clamp
    wire = ClampedWire(params, grid, 1e-4)
    temperatures = steady_austenite_temperatures(wire, 3.0)
    kappa, area, radius = params["thermal_conductivity"], math.pi * params["wire_radius"] ** 2, params["wire_radius"]
    ambient = params["ambient_temperature"]
    convection = np.sum(2 * math.pi * radius * params["convection_coefficient"] * (temperatures - ambient) * grid.widths)
    clamp = (temperatures[0] - ambient) / (0.5 * grid.widths[0] / (kappa * area) + 1 / 1e-4)
    assert convection + clamp == pytest.approx(3.0 * 0.01, rel=1e-9)
    assert ends["adiabatic"] == pytest.approx(PARAMS["ambient_temperature"] + 3.0 / (2 * math.pi * PARAMS["wire_radius"]
                                                                               * PARAMS["convection_coefficient"]), rel=1e-9)
