"""One SMA wire: phase kinetics, heat balance, stress-strain and resistance.

Everything here returns CasADi expressions (SX or MX, whichever goes in), so
the systems, the design problems, the fitting and the MPC differentiate the
same code. Equation numbers refer to the dissertation; where the model departs
from the print the comment says so and docs/corrections.md explains why.

State of one wire: ``x_plus``, ``x_minus`` (phase fractions of M+ and M-,
dimensionless) and ``temperature`` (K). ``x_A = 1 - x_plus - x_minus``.
Inputs: ``stress`` (Pa) or ``strain`` (dimensionless), and the electrical
``power`` dissipated in the wire (W).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import casadi as ca

from sma_opt.model.rates import RateConstants, RateSmoothing, transformation_stresses, transition_rates
from sma_opt.parameters import WIRE_KEYS, ParameterSet, ParameterView

#: Names of the state components, in order.
STATE_NAMES = ("x_plus", "x_minus", "temperature")


@dataclass(frozen=True, eq=False)
class WireModel:
    """Symbolic model of one wire built on a parameter set.

    Parameters
    ----------
    params : ParameterSet or ParameterView
        Must contain :data:`sma_opt.parameters.WIRE_KEYS` (a view may hold CasADi symbols
        for the constants being fitted).
    smoothing : RateSmoothing or None
        ``None`` (default): the exact rates. A :class:`RateSmoothing` puts a
        smooth ceiling on the transition rates (for optimisation and MPC).
    """

    params: ParameterSet
    smoothing: RateSmoothing | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.params, (ParameterSet, ParameterView)):
            raise TypeError(f"WireModel.params must be a ParameterSet or ParameterView, got {type(self.params).__name__}")
        self.params.require(*WIRE_KEYS)
        if self.smoothing is not None and not isinstance(self.smoothing, RateSmoothing):
            raise TypeError("WireModel.smoothing must be a RateSmoothing or None")

    # Derived constants ------------------------------------------------------------
    @cached_property
    def rate_constants(self) -> RateConstants:
        return RateConstants.from_parameters(self.params)

    @property
    def cross_section(self) -> float:
        """Reference cross-sectional area ``pi R^2``, m^2."""
        return math.pi * self.params["wire_radius"] ** 2

    @property
    def volume(self) -> float:
        """Reference wire volume, m^3."""
        return self.cross_section * self.params["wire_length"]

    @property
    def thermal_time_constant(self) -> float:
        """Convective time constant ``rho c R / (2 h)``, s."""
        p = self.params
        return p["density"] * p["specific_heat"] * p["wire_radius"] / (2.0 * p["convection_coefficient"])

    def steady_temperature(self, power: float) -> float:
        """Steady temperature (K) of a wire without transformation at constant ``power`` (W)."""
        p = self.params
        surface = 2.0 * math.pi * p["wire_radius"] * p["wire_length"]
        return p["ambient_temperature"] + power / (p["convection_coefficient"] * surface)

    def steady_power(self, temperature: float) -> float:
        """Constant power (W) that holds a wire without transformation at ``temperature`` (K); inverse of
        :meth:`steady_temperature`."""
        p = self.params
        surface = 2.0 * math.pi * p["wire_radius"] * p["wire_length"]
        return (temperature - p["ambient_temperature"]) * p["convection_coefficient"] * surface

    # Kinetics ----------------------------------------------------------------------
    def transformation_stresses(self, temperature):
        """``(sigma_A, sigma_M)`` at ``temperature`` (K), Pa (eqs. 2.5, 2.6)."""
        return transformation_stresses(temperature, self.rate_constants)

    def transition_rates(self, stress, temperature):
        """``(p+A, p-A, pA+, pA-)`` in 1/s (eqs. 2.3, corrected 2.4)."""
        return transition_rates(stress, temperature, self.rate_constants, self.smoothing)

    def phase_rates(self, x_plus, x_minus, stress, temperature):
        """``(dx+/dt, dx-/dt)`` in 1/s (eqs. 2.1, 2.2)."""
        p_plus_a, p_minus_a, p_a_plus, p_a_minus = self.transition_rates(stress, temperature)
        x_a = 1.0 - x_plus - x_minus
        dx_plus = -x_plus * p_plus_a + x_a * p_a_plus  # (2.1)
        dx_minus = -x_minus * p_minus_a + x_a * p_a_minus  # (2.2)
        return dx_plus, dx_minus

    def temperature_rate(self, temperature, power, dx_plus, dx_minus):
        """``dT/dt`` in K/s from the heat balance (corrected eq. 2.7; Appendix B eq. 5).

        ``rho c dT/dt = -2 h (T - T_0) / R + P / V + rho H (dx+/dt + dx-/dt)``:
        convection cools a wire hotter than ambient, and the forward (A -> M)
        transformation is exothermic. The printed 2.7 has both signs reversed.
        """
        p = self.params
        convection = -2.0 * p["convection_coefficient"] * (temperature - p["ambient_temperature"]) / p["wire_radius"]
        joule = power / self.volume
        latent = p["density"] * p["latent_heat"] * (dx_plus + dx_minus)
        return (convection + joule + latent) / (p["density"] * p["specific_heat"])

    # Mechanics -----------------------------------------------------------------------
    def compliance(self, x_plus, x_minus):
        """Phase-averaged compliance ``x_A/E_A + (x+ + x-)/E_M``, 1/Pa (eq. 2.22)."""
        p = self.params
        x_a = 1.0 - x_plus - x_minus
        return x_a / p["modulus_austenite"] + (x_plus + x_minus) / p["modulus_martensite"]

    def transformation_strain(self, x_plus, x_minus):
        """Strain carried by the martensite variants, ``eps_T (x+ - x-)`` (eq. 2.21)."""
        return self.params["transformation_strain"] * (x_plus - x_minus)

    def strain(self, stress, x_plus, x_minus):
        """Total strain at ``stress`` (Pa), eq. 2.8."""
        return stress * self.compliance(x_plus, x_minus) + self.transformation_strain(x_plus, x_minus)

    def stress(self, strain, x_plus, x_minus):
        """Stress (Pa) at total ``strain``, eq. 2.9."""
        return (strain - self.transformation_strain(x_plus, x_minus)) / self.compliance(x_plus, x_minus)

    def elastic_strain(self, stress, x_plus, x_minus):
        """Elastic strain ``sigma (x_A/E_A + (x+ + x-)/E_M)``.

        Eq. 2.35 prints ``(x+ - x-)/E_M``; the elastic strain of eq. 2.8 without
        its transformation term has ``(x+ + x-)``, as Appendix B eq. 13 prints it.
        """
        return stress * self.compliance(x_plus, x_minus)

    # Resistance ------------------------------------------------------------------------
    def resistivity(self, temperature, x_plus, x_minus):
        """Phase- and temperature-weighted resistivity, ohm m (eqs. 2.31-2.34)."""
        p = self.params
        delta_t = temperature - p["resistivity_reference_temperature"]
        rho_a = p["resistivity_austenite"] * (1.0 + p["resistivity_tempco_austenite"] * delta_t)
        rho_m = p["resistivity_martensite"] * (1.0 + p["resistivity_tempco_martensite"] * delta_t)
        x_a = 1.0 - x_plus - x_minus
        return x_a * rho_a + (x_plus + x_minus) * rho_m

    def resistance(self, temperature, x_plus, x_minus, stress):
        """Wire resistance, ohm (eqs. 2.36-2.38): ``rho L0 (1 + eps_e) / (pi R0^2 (1 - nu eps_e)^2)``."""
        p = self.params
        eps_e = self.elastic_strain(stress, x_plus, x_minus)
        length = p["wire_length"] * (1.0 + eps_e)  # (2.36)
        area = self.cross_section * (1.0 - p["poisson_ratio"] * eps_e) ** 2  # (2.37)
        return self.resistivity(temperature, x_plus, x_minus) * length / area  # (2.38)

    # Right-hand sides ------------------------------------------------------------------------
    def rhs_at_stress(self, state, stress, power):
        """``d(state)/dt`` for a wire at prescribed ``stress`` (Pa) and ``power`` (W).

        ``state = [x_plus, x_minus, temperature]``; returns a 3-vector.
        """
        x_plus, x_minus, temperature = state[0], state[1], state[2]
        dx_plus, dx_minus = self.phase_rates(x_plus, x_minus, stress, temperature)
        dtemp = self.temperature_rate(temperature, power, dx_plus, dx_minus)
        return ca.vertcat(dx_plus, dx_minus, dtemp)

    def rhs_at_strain(self, state, strain, power):
        """``d(state)/dt`` for a wire held at total ``strain`` and ``power`` (W)."""
        stress = self.stress(strain, state[0], state[1])
        return self.rhs_at_stress(state, stress, power)

    # State-vector interface (shared with the polycrystal, see sma_opt.model.law) ---------------
    #: Names of the wire's state components.
    state_names = STATE_NAMES
    #: Number of state components.
    n_states = len(STATE_NAMES)

    def temperature_of(self, state):
        """Temperature (K) in the wire state ``[x+, x-, T]``."""
        return state[2]

    def mean_fractions(self, state) -> tuple:
        """``(x+, x-)`` of the wire state."""
        return state[0], state[1]

    def transformation_strain_of(self, state):
        return self.transformation_strain(state[0], state[1])

    def compliance_of(self, state):
        return self.compliance(state[0], state[1])

    def strain_of(self, state, stress):
        """Wire strain at ``stress`` (Pa), eq. 2.8."""
        return self.strain(stress, state[0], state[1])

    def resistance_of(self, state, stress):
        """Wire resistance (ohm) at ``stress`` (Pa), eqs. 2.36-2.38."""
        return self.resistance(state[2], state[0], state[1], stress)

    def rhs(self, state, stress, power):
        """``d state / dt`` at ``stress`` (Pa) and ``power`` (W) (same as :meth:`rhs_at_stress`)."""
        return self.rhs_at_stress(state, stress, power)

    def phase_rates_of(self, state, stress, temperature) -> list:
        """``[dx+/dt, dx-/dt]`` (1/s) at a prescribed ``temperature`` (K)."""
        return list(self.phase_rates(state[0], state[1], stress, temperature))

    def expand_state(self, x_plus: float, x_minus: float, temperature: float) -> list[float]:
        """The wire state ``[x+, x-, T]``."""
        return [x_plus, x_minus, temperature]


    # Compiled-once CasADi Functions --------------------------------------------------------
    @cached_property
    def rates_function(self) -> ca.Function:
        """``rates(stress [Pa], temperature [K]) -> [p+A, p-A, pA+, pA-]`` (1/s)."""
        stress, temperature = ca.SX.sym("stress"), ca.SX.sym("temperature")
        return ca.Function(
            "wire_rates",
            [stress, temperature],
            [ca.vertcat(*self.transition_rates(stress, temperature))],
            ["stress", "temperature"],
            ["rates"],
        )

    @cached_property
    def rhs_stress_function(self) -> ca.Function:
        """``rhs(state [x+, x-, T], inputs [stress Pa, power W]) -> d state/dt``."""
        state, inputs = ca.SX.sym("state", 3), ca.SX.sym("inputs", 2)
        return ca.Function(
            "wire_rhs_stress",
            [state, inputs],
            [self.rhs_at_stress(state, inputs[0], inputs[1])],
            ["state", "inputs"],
            ["state_dot"],
        )

    @cached_property
    def rhs_strain_function(self) -> ca.Function:
        """``rhs(state [x+, x-, T], inputs [strain, power W]) -> d state/dt``."""
        state, inputs = ca.SX.sym("state", 3), ca.SX.sym("inputs", 2)
        return ca.Function(
            "wire_rhs_strain",
            [state, inputs],
            [self.rhs_at_strain(state, inputs[0], inputs[1])],
            ["state", "inputs"],
            ["state_dot"],
        )

    @cached_property
    def outputs_function(self) -> ca.Function:
        """``outputs(state, stress [Pa]) -> [strain, resistance ohm]``."""
        state, stress = ca.SX.sym("state", 3), ca.SX.sym("stress")
        x_plus, x_minus, temperature = state[0], state[1], state[2]
        return ca.Function(
            "wire_outputs",
            [state, stress],
            [ca.vertcat(self.strain(stress, x_plus, x_minus), self.resistance(temperature, x_plus, x_minus, stress))],
            ["state", "stress"],
            ["outputs"],
        )
