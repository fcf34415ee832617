"""Experiment protocols: composable steps, JSON files and the dissertation's presets."""

from sma_opt.protocols.presets import PRESETS, preset
from sma_opt.protocols.protocol import Protocol, ProtocolError, protocol
from sma_opt.protocols.steps import (
    STEP_TYPES,
    AlternatingActuation,
    ConstantOpposingPower,
    ConstantPower,
    DisplacementSeries,
    PowerSeries,
    PreStrain,
    PreStress,
    PreTreatment,
    Rest,
    Step,
    TensileCycles,
    TrianglePower,
    per_length,
)

__all__ = ["PRESETS", "STEP_TYPES", "AlternatingActuation", "ConstantOpposingPower", "ConstantPower", "DisplacementSeries",
           "PowerSeries", "PreStrain", "PreStress", "PreTreatment", "Protocol", "ProtocolError", "Rest", "Step",
           "TensileCycles", "TrianglePower", "per_length", "preset", "protocol"]
