"""The dissertation's experiment protocols as presets (2.1.2.5-2.1.2.6, 2.1.3.4, B.3.3)."""

from __future__ import annotations

from collections.abc import Callable

from sma_opt.errors import SmaOptError
from sma_opt.parameters import ParameterSet
from sma_opt.protocols.protocol import Protocol
from sma_opt.protocols.steps import (
    AlternatingActuation,
    ConstantOpposingPower,
    PreStrain,
    PreStress,
    PreTreatment,
    Rest,
    TensileCycles,
    TrianglePower,
    per_length,
)


def single_spring_triangle(params: ParameterSet, pre_stress_Pa: float = 150e6, frequency_hz: float = 0.1,
                           amplitude_W_per_mm: float = 0.008, cycles: int = 10) -> Protocol:
    """2.1.2.5 steps 2-7: heat 0.012 W/mm for 10 s, cool 10 s, pre-stress, then triangle power cycles."""
    length = params["wire_length"]
    return Protocol((
        PreTreatment(per_length(0.012, length), 10.0, 10.0),
        PreStress(pre_stress_Pa, 10.0),
        Rest(2.0),
        TrianglePower(per_length(amplitude_W_per_mm, length), frequency_hz, cycles),
    ), f"single SMA-spring, {pre_stress_Pa / 1e6:g} MPa, {frequency_hz:g} Hz")


def opposing_alternating(params: ParameterSet, pre_strain: float | None = 0.025, pre_stress_Pa: float | None = None,
                         frequency_hz: float = 0.1, amplitude_W: float = 0.25, cycles: int = 5) -> Protocol:
    """2.1.3.4: pre-treatment (0.3 W), pre-strain or pre-stress, then alternating actuation (Table 10)."""
    if (pre_strain is None) == (pre_stress_Pa is None):
        raise ValueError("give exactly one of pre_strain and pre_stress_Pa")
    prepare = PreStrain(pre_strain) if pre_strain is not None else PreStress(pre_stress_Pa)
    label = f"{pre_strain * 100:g} % pre-strain" if pre_strain is not None else f"{pre_stress_Pa / 1e6:g} MPa pre-stress"
    return Protocol((PreTreatment(0.3, 10.0, 10.0), prepare, Rest(2.0),
                     AlternatingActuation(amplitude_W, frequency_hz, cycles)),
                    f"opposing pair, {label}, alternating {frequency_hz:g} Hz")


def opposing_constant_power(params: ParameterSet, opposing_W: float = 0.15, pre_strain: float = 0.0333) -> Protocol:
    """2.1.3.4: pre-treatment, pre-strain, wire 2 at constant power, wire 1 cycled 5 x 0.25 W at 0.1 Hz."""
    return Protocol((PreTreatment(0.3, 10.0, 10.0), PreStrain(pre_strain), Rest(2.0),
                     ConstantOpposingPower(opposing_W, 0.25, 0.1, 5, 5.0)),
                    f"opposing pair, constant opposing power {opposing_W:g} W")


def tensile_test(params: ParameterSet, power_W_per_mm: float = 0.0045, cycles: int = 2, twin: bool = False) -> Protocol:
    """B.3.3 steps 1c-1i: pull to 300 MPa, heat 0.006 W/mm stress-free, cool, heat at P_set 10 s, 0-6 % cycles at 0.6 %/s.

    ``twin=True`` turns the austenite left after stress-free cooling into twinned martensite, as
    Table 19 and B.4.2 describe it (the model itself keeps it metastable; see the open doubts).
    """
    length = params["wire_length"]
    return Protocol((PreStress(300e6, 5.0), PreStress(0.0, 2.0),
                     PreTreatment(per_length(0.006, length), 10.0, 10.0, twin=twin),
                     Rest(10.0, per_length(power_W_per_mm, length)),
                     TensileCycles(0.06, 0.006, cycles, per_length(power_W_per_mm, length))),
                    f"tensile test at {power_W_per_mm:g} W/mm")


def nozzle_single_actuator(params: ParameterSet, actuator: int = 1, frequency_hz: float = 0.1,
                           power_W_per_mm: float = 0.005, cycles: int = 5, pre_stress_Pa: float = 160e6) -> Protocol:
    """2.1.4.3: wires prepared (1.3.2.1: 0.0015 W/mm stress-free, cool, twinned), pre-stressed, one actuator cycled.

    The pre-stress is not reported; 160 MPa detwins the model wire fully (about 4.6 % strain; the text's
    wires sit near 4.1 %).
    """
    length = params["wire_length"]
    return Protocol((PreTreatment(per_length(0.0015, length), 10.0, 10.0), PreStress(pre_stress_Pa, 10.0), Rest(2.0),
                     TrianglePower(per_length(power_W_per_mm, length), frequency_hz, cycles, wire=actuator)),
                    f"nozzle, actuator {actuator} at {frequency_hz:g} Hz")


def nozzle_mercedes(params: ParameterSet, frequency_hz: float = 0.05, power_W_per_mm: float = 0.005, cycles: int = 2,
                    pre_stress_Pa: float = 160e6) -> Protocol:
    """2.1.4.3, Fig. 110-111: each actuator in turn heated and cooled (the "Mercedes star")."""
    length = params["wire_length"]
    return Protocol((PreTreatment(per_length(0.0015, length), 10.0, 10.0), PreStress(pre_stress_Pa, 10.0), Rest(2.0),
                     AlternatingActuation(per_length(power_W_per_mm, length), frequency_hz, cycles)),
                    f"nozzle, Mercedes star at {frequency_hz:g} Hz")


PRESETS: dict[str, Callable[[ParameterSet], Protocol]] = {
    "single_spring_triangle": single_spring_triangle,
    "opposing_alternating": opposing_alternating,
    "opposing_constant_power": opposing_constant_power,
    "tensile_test": tensile_test,
    "nozzle_single_actuator": nozzle_single_actuator,
    "nozzle_mercedes": nozzle_mercedes,
}


#: The systems each preset is written for (its steps' wire counts and loads are theirs).
PRESET_SYSTEMS: dict[str, tuple[str, ...]] = {
    "single_spring_triangle": ("single_spring",),
    "opposing_alternating": ("opposing",),
    "opposing_constant_power": ("opposing",),
    "tensile_test": ("single_wire", "clamped_wire"),
    "nozzle_single_actuator": ("nozzle",),
    "nozzle_mercedes": ("nozzle",),
}

#: Simulated duration (s) of each preset with its default arguments, and its rough wall time to simulate at the default
#: 100 Hz on the first of its systems (measured 2026-12-16 through ``sma-opt simulate`` on a shared 2-core machine;
#: shown by ``sma-opt simulate --help``, a test keeps both in step).
PRESET_DURATIONS: dict[str, tuple[float, str]] = {
    "single_spring_triangle": (132.0, "4 s"),
    "opposing_alternating": (137.0, "2 s"),
    "opposing_constant_power": (92.0, "1 s"),
    "tensile_test": (77.0, "1 s"),
    "nozzle_single_actuator": (82.0, "2 s"),
    "nozzle_mercedes": (152.0, "4 s"),
}


class UnknownPresetError(SmaOptError, KeyError):
    """An unknown preset name, or a preset asked for on a system it was not made for."""

    def __str__(self) -> str:
        return str(self.args[0])


def preset(name: str, params: ParameterSet, system: str | None = None) -> Protocol:
    """The preset protocol ``name`` for a parameter set; with ``system``, refused unless made for it."""
    if not isinstance(name, str) or name not in PRESETS:
        raise UnknownPresetError(f"unknown protocol preset {name!r}; available: {', '.join(PRESETS)}")
    if system is not None and system not in PRESET_SYSTEMS[name]:
        raise UnknownPresetError(f"protocol preset '{name}' is made for {' or '.join(PRESET_SYSTEMS[name])}, not "
                                 f"'{system}'; presets for '{system}': "
                                 f"{', '.join(n for n, s in PRESET_SYSTEMS.items() if system in s) or 'none'}")
    return PRESETS[name](params)
