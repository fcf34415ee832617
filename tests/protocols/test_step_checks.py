"""Protocol steps check every field at construction (issue 19): type, sign, stated upper bounds."""

from __future__ import annotations

import json

import pytest

from sma_opt.errors import SmaOptError
from sma_opt.protocols import (
    AlternatingActuation,
    ConstantOpposingPower,
    ConstantPower,
    PowerSeries,
    PreStrain,
    PreStress,
    PreTreatment,
    Protocol,
    ProtocolError,
    Rest,
    TensileCycles,
    TrianglePower,
)
from sma_opt.protocols.steps import MAX_CYCLES, MAX_POWER_W, MAX_STEP_DURATION_S, ProtocolValueError


@pytest.mark.parametrize("build, field", [
    (lambda: ConstantPower(10.0, -0.1), "ConstantPower.power_W"),
    (lambda: ConstantPower(10.0, (0.1, -0.1)), "ConstantPower.power_W[1]"),
    (lambda: ConstantPower(10.0, 1e30), "ConstantPower.power_W"),
    (lambda: ConstantPower(-1.0, 0.1), "ConstantPower.duration_s"),
    (lambda: ConstantPower(10.0, "0.1"), "ConstantPower.power_W"),
    (lambda: Rest(1.0, -0.2), "Rest.power_W"),
    (lambda: Rest("5"), "Rest.duration_s"),
    (lambda: Rest(1e9), "Rest.duration_s"),
    (lambda: PreTreatment(-0.3), "PreTreatment.heat_power_W"),
    (lambda: PreTreatment(0.3, heat_s=float("nan")), "PreTreatment.heat_s"),
    (lambda: PreStrain("0.02"), "PreStrain.strain"),
    (lambda: PreStress(True), "PreStress.stress_Pa"),
    (lambda: TrianglePower(0.1, 0.1, cycles=0), "TrianglePower.cycles"),
    (lambda: TrianglePower(0.1, 0.1, cycles=True), "TrianglePower.cycles"),
    (lambda: TrianglePower(0.1, 0.1, wire=0), "TrianglePower.wire"),
    (lambda: ConstantOpposingPower(0.1, cycles=0.25), "ConstantOpposingPower.cycles"),
    (lambda: ConstantOpposingPower(0.1, cycles=-5), "ConstantOpposingPower.cycles"),
    (lambda: ConstantOpposingPower(0.1, cycles=MAX_CYCLES + 1), "ConstantOpposingPower.cycles"),
    (lambda: ConstantOpposingPower(-0.1), "ConstantOpposingPower.opposing_W"),
    (lambda: AlternatingActuation(0.25, 0.1, cycles=10**6), "AlternatingActuation.cycles"),
    (lambda: TensileCycles(power_W=-1.0), "TensileCycles.power_W"),
    (lambda: PowerSeries((0.0, 1.0), ((0.0, 2 * MAX_POWER_W),)), "PowerSeries.powers_W[0]"),
    (lambda: PowerSeries((0.0, 2 * MAX_STEP_DURATION_S), ((0.0, 0.1),)), "PowerSeries.times_s"),
])
def test_bad_fields_are_named_errors_at_construction(build, field):
    with pytest.raises(ProtocolValueError) as info:
        build()
    assert field in str(info.value)
    assert isinstance(info.value, SmaOptError) and isinstance(info.value, ValueError)


def test_bounds_are_stated_and_checked_values_stored_as_numbers():
    assert MAX_CYCLES == 100_000 and MAX_POWER_W == 1000.0 and MAX_STEP_DURATION_S == 30 * 86400.0
    with pytest.raises(ProtocolValueError, match=r"\[1, 100000\]"):
        ConstantOpposingPower(0.1, cycles=10**6)
    with pytest.raises(ProtocolValueError, match="<= 1000 W"):
        ConstantPower(1.0, 2000.0)
    step = ConstantPower(3, 1)
    assert type(step.duration_s) is float and type(step.power_W) is float
    assert Rest(2, [0.1, 0]).power_W == (0.1, 0.0)
    assert ConstantOpposingPower(0.1, cycles=MAX_CYCLES).cycles == MAX_CYCLES


def test_a_protocol_file_with_a_string_names_file_step_and_field(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"steps": [{"step": "Rest", "duration_s": 1}, {"step": "Rest", "duration_s": "5"}]}))
    with pytest.raises(ProtocolError, match=r"p.json: step 2 \(Rest\): Rest.duration_s must be a number, got '5'"):
        Protocol.from_file(path)
    path.write_text(json.dumps({"steps": {"step": "Rest"}}))
    with pytest.raises(ProtocolError, match="'steps' must be a non-empty list"):
        Protocol.from_file(path)
    path.write_bytes(b'{"name": "caf\xe9", "steps": []}')
    with pytest.raises(ProtocolError, match="p.json: not UTF-8"):
        Protocol.from_file(path)
