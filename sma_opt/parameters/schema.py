"""The parameters sma-opt knows: name, symbol, SI unit, meaning and allowed range.

One place for every parameter's unit and range. The data files in ``data/``
must use these names and units; :mod:`sma_opt.parameters.parameter_set`
checks every loaded or changed value against the ranges below.

Ranges are deliberately wide (they catch unit slips of orders of magnitude and
non-physical signs, not unusual alloys).
"""

from __future__ import annotations

from dataclasses import dataclass

from sma_opt.errors import ParameterRangeError, ParameterTypeError


@dataclass(frozen=True)
class ParameterSpec:
    """Metadata of one model parameter.

    Attributes
    ----------
    name : str
        Stable snake_case key.
    symbol : str
        Symbol used in the dissertation.
    unit : str
        SI unit of the stored value.
    description : str
        What the parameter means.
    minimum, maximum : float
        Allowed closed range, in the SI unit.
    display_unit : str
        Unit customary in the field, for printing (e.g. ``MPa``).
    display_scale : float
        Factor from SI to the display unit (value_display = value_SI * scale).
    """

    name: str
    symbol: str
    unit: str
    description: str
    minimum: float
    maximum: float
    display_unit: str = ""
    display_scale: float = 1.0

    def __post_init__(self) -> None:
        if not self.minimum <= self.maximum:
            raise ValueError(f"spec {self.name}: minimum {self.minimum} > maximum {self.maximum}")
        if not self.display_unit:
            object.__setattr__(self, "display_unit", self.unit)

    def check(self, value: float) -> float:
        """Return ``value`` as float if it lies in range, else raise ParameterRangeError.

        A value that is not a real number (a string, even a numeric one such as ``"25"``, a
        bool, None) raises ParameterTypeError: nothing is parsed or converted.
        """
        number = None
        if not isinstance(value, (bool, str, bytes)) and value is not None:
            try:
                number = float(value)  # any real number (numpy scalars, one-element arrays); never a string
            except (TypeError, ValueError):
                number = None
        if number is None:
            raise ParameterTypeError(
                f"parameter '{self.name}' must be a number in {self.unit} (allowed range [{self.minimum:g}, "
                f"{self.maximum:g}] {self.unit}), got {value!r} ({type(value).__name__}); units are not part of the value"
            )
        if not (self.minimum <= number <= self.maximum):
            raise ParameterRangeError(
                f"parameter '{self.name}' = {number:g} {self.unit} is outside the allowed range "
                f"[{self.minimum:g}, {self.maximum:g}] {self.unit}"
            )
        return number


_SPECS = [
    # Material: mechanics and transformation (Tables 6, 8, 17, 18)
    ParameterSpec("modulus_austenite", "E_A", "Pa", "Young's modulus of austenite", 1e9, 500e9, "GPa", 1e-9),
    ParameterSpec("modulus_martensite", "E_M", "Pa", "Young's modulus of martensite", 1e9, 500e9, "GPa", 1e-9),
    ParameterSpec("transformation_strain", "eps_T", "1", "maximum recoverable (transformation) strain", 1e-4, 0.15),
    ParameterSpec("activation_volume", "V_LE", "m^3", "lattice element activation volume", 1e-27, 1e-18),
    ParameterSpec("attempt_time", "tau_x", "s", "inverse attempt frequency of the transition probabilities", 1e-6, 10.0),
    ParameterSpec("transformation_stress_low", "sigma_AL", "Pa", "sigma_A at the temperature T_L (eq. 2.6)", -2e9, 2e9, "MPa", 1e-6),
    ParameterSpec("stress_temperature_slope", "dsigma/dT", "Pa/K", "rise of the transformation stresses with temperature", 1e4, 5e7, "MPa/K", 1e-6),
    ParameterSpec("low_temperature", "T_L", "K", "reference temperature of sigma_AL (eq. 2.6)", 150.0, 600.0),
    ParameterSpec("hysteresis_width", "Delta_sigma", "Pa", "width of the stress-strain hysteresis, sigma_A - sigma_M (eq. 2.5)", 1e6, 2e9, "MPa", 1e-6),
    # Polycrystal (sma_opt.model.polycrystal): sub-populations with spread transformation stresses
    ParameterSpec("grain_count", "n_g", "1", "sub-populations of the polycrystalline wire (whole number)", 1.0, 512.0),
    ParameterSpec("transformation_stress_spread", "eta", "Pa", "scale of the sub-populations' transformation-stress offsets", 0.0, 1e9, "MPa", 1e-6),
    ParameterSpec("transformation_stress_skew", "eps_g", "1", "skew of the offsets' sinh-arcsinh distribution (0: symmetric)", -5.0, 5.0),
    ParameterSpec("transformation_stress_tail", "tau_g", "1", "tail weight of the offsets' distribution (1: normal; < 1 heavier tails)", 0.1, 10.0),
    ParameterSpec("austenite_start_temperature", "T_As", "K", "austenite start temperature (informational, Table 18)", 150.0, 600.0),
    # Thermal
    ParameterSpec("density", "rho", "kg/m^3", "density of the alloy", 1e3, 2e4),
    ParameterSpec("specific_heat", "c", "J/(kg K)", "specific heat", 50.0, 5e3),
    ParameterSpec("latent_heat", "H", "J/kg", "latent heat of transformation (per unit mass)", 0.0, 2e5, "kJ/kg", 1e-3),
    ParameterSpec("convection_coefficient", "h", "W/(m^2 K)", "convective heat transfer coefficient at the wire surface", 0.1, 1e5),
    ParameterSpec("thermal_conductivity", "kappa", "W/(m K)", "axial heat conduction coefficient of the wire", 0.1, 500.0),
    ParameterSpec("ambient_temperature", "T_0", "K", "ambient (and clamp) temperature", 150.0, 600.0),
    # Wire geometry and the structure it drives
    ParameterSpec("wire_radius", "R_SMA", "m", "wire radius", 1e-6, 5e-3, "um", 1e6),
    ParameterSpec("wire_length", "L_0", "m", "austenitic reference length of the wire", 1e-4, 10.0, "mm", 1e3),
    ParameterSpec("spring_stiffness", "k", "N/m", "linear bias spring stiffness", 0.0, 1e7, "N/mm", 1e-3),
    # Compliant joint of the nozzle (Table 1, 1.3.2.1, 2.1.4)
    ParameterSpec("wire_strands", "n_s", "1", "parallel strands per actuator (a wire looped out and back: 2)", 1.0, 10.0),
    ParameterSpec("attach_axial_body", "a", "m", "axial coordinate of the wire attachment on the fixed structure", 0.0, 0.5, "mm", 1e3),
    ParameterSpec("attach_radius_body", "r_B", "m", "radial coordinate of the wire attachment on the fixed structure", 0.0, 0.5, "mm", 1e3),
    ParameterSpec("attach_axial_moving", "b", "m", "axial coordinate of the wire attachment on the moving structure", 0.0, 0.5, "mm", 1e3),
    ParameterSpec("attach_radius_moving", "r_H", "m", "radial coordinate of the wire attachment on the moving structure", 0.0, 0.5, "mm", 1e3),
    ParameterSpec("joint_length", "c", "m", "arc length of the compliant joint", 1e-5, 1.0, "mm", 1e3),
    ParameterSpec("joint_bending_stiffness", "EI/c", "N m/rad", "bending moment per radian of the joint (eq. 1.15)", 1e-7, 1e3),
    ParameterSpec("joint_axial_stiffness", "k_a", "N/m", "axial stiffness of the joint (compression by the wire forces)", 1.0, 1e9, "N/mm", 1e-3),
    ParameterSpec("tip_length", "L_tip", "m", "distance from the joint's moving end to the tracked tip", 0.0, 1.0, "mm", 1e3),
    # Resistance model (Tables 7, 9, 16; eqs. 2.31-2.38)
    ParameterSpec("resistivity_austenite", "rho_0A", "ohm m", "resistivity of austenite at the reference temperature", 1e-8, 1e-5),
    ParameterSpec("resistivity_martensite", "rho_0M", "ohm m", "resistivity of martensite (M+ and M-) at the reference temperature", 1e-8, 1e-5),
    ParameterSpec("resistivity_tempco_austenite", "alpha_A", "1/K", "relative change of austenite resistivity per kelvin", -0.05, 0.05),
    ParameterSpec("resistivity_tempco_martensite", "alpha_M", "1/K", "relative change of martensite resistivity per kelvin", -0.05, 0.05),
    ParameterSpec("resistivity_reference_temperature", "T_ref", "K", "temperature at which the resistivities are rho_0A, rho_0M", 150.0, 600.0),
    ParameterSpec("poisson_ratio", "nu", "1", "Poisson's ratio (lateral contraction under elastic strain)", 0.0, 0.5),
]

SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in _SPECS}

#: Parameters every wire model needs (the others are system-specific).
WIRE_KEYS: tuple[str, ...] = (
    "modulus_austenite",
    "modulus_martensite",
    "transformation_strain",
    "activation_volume",
    "attempt_time",
    "transformation_stress_low",
    "stress_temperature_slope",
    "low_temperature",
    "hysteresis_width",
    "density",
    "specific_heat",
    "latent_heat",
    "convection_coefficient",
    "ambient_temperature",
    "wire_radius",
    "wire_length",
    "resistivity_austenite",
    "resistivity_martensite",
    "resistivity_tempco_austenite",
    "resistivity_tempco_martensite",
    "resistivity_reference_temperature",
    "poisson_ratio",
)
