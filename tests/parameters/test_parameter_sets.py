"""Built-in parameter sets: immutability, errors that help, round trips, and plausibility."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from sma_opt.errors import ParameterFileError, ParameterRangeError, ParameterTypeError, UnknownParameterError
from sma_opt.model.rates import RateConstants
from sma_opt.parameters import SPECS, WIRE_KEYS, ParameterSet, available_sets, load_parameters


def test_three_dissertation_sets_ship():
    assert set(available_sets()) >= {"furst2012_single_spring", "furst2012_opposing", "furst2012_tensile_100um"}


def test_every_value_has_si_unit_and_source(shipped_params):
    shipped_params.require(*WIRE_KEYS)
    for key, entry in shipped_params.entries.items():
        assert entry.unit == SPECS[key].unit
        assert entry.source.strip()
        assert SPECS[key].minimum <= entry.value <= SPECS[key].maximum


def test_sets_are_immutable(shipped_params):
    with pytest.raises(TypeError):
        shipped_params.entries["density"] = 1.0  # type: ignore[index]
    with pytest.raises(dataclasses.FrozenInstanceError):
        shipped_params.name = "other"  # type: ignore[misc]
    with pytest.raises(TypeError):
        shipped_params["density"] = 1.0  # type: ignore[index]


def test_unknown_key_names_it_and_suggests(shipped_params):
    with pytest.raises(UnknownParameterError) as info:
        shipped_params["modulus_austenit"]
    message = str(info.value)
    assert "modulus_austenit" in message and "modulus_austenite" in message
    assert isinstance(info.value, KeyError)


def test_unknown_set_name_suggests():
    with pytest.raises(UnknownParameterError, match="furst2012_opposing"):
        load_parameters("furst2012_oposing")


@pytest.mark.parametrize("key, bad", [("modulus_austenite", -1.0), ("wire_radius", 25.0), ("poisson_ratio", 0.7), ("density", float("nan"))])
def test_out_of_range_value_names_key_and_range(shipped_params, key, bad):
    with pytest.raises(ParameterRangeError) as info:
        shipped_params.with_values(**{key: bad})
    assert key in str(info.value) and "allowed range" in str(info.value)


def test_with_values_returns_changed_copy(shipped_params):
    changed = shipped_params.with_values(convection_coefficient=200.0)
    assert changed["convection_coefficient"] == 200.0
    assert shipped_params["convection_coefficient"] != 200.0 or shipped_params is not changed
    assert changed.entry("convection_coefficient").source == "user"
    with pytest.raises(UnknownParameterError, match="convection_coefficient"):
        shipped_params.with_values(convection_coeficient=200.0)


def test_round_trip_through_file(shipped_params, tmp_path):
    path = shipped_params.save(tmp_path / "set.json")
    again = load_parameters(path)
    assert dict(again) == dict(shipped_params)
    assert again.to_dict() == shipped_params.to_dict()
    assert not list(tmp_path.glob(".*.tmp"))  # nothing half-written left behind


def test_malformed_files_are_rejected(tmp_path):
    bad_unit = {"name": "x", "source": "s", "parameters": {"density": {"value": 6.4, "unit": "g/cm^3", "source": "s"}}}
    (tmp_path / "unit.json").write_text(json.dumps(bad_unit))
    with pytest.raises(ParameterFileError, match="density.*g/cm\\^3"):
        load_parameters(tmp_path / "unit.json")
    (tmp_path / "broken.json").write_text("{ not json")
    with pytest.raises(ParameterFileError, match="not valid JSON"):
        load_parameters(tmp_path / "broken.json")
    (tmp_path / "missing.json").write_text(json.dumps({"name": "x", "parameters": {}}))
    with pytest.raises(ParameterFileError, match="source"):
        load_parameters(tmp_path / "missing.json")
    with pytest.raises(ParameterFileError, match="does not exist"):
        load_parameters(tmp_path / "absent.json")


# Plausibility against the text and the Flexinol data it cites ------------------------------------


def test_resistance_per_length_is_flexinol_like(shipped_params):
    """Flexinol: about 0.47-0.51 ohm/mm at 50 um and 0.12-0.15 ohm/mm at 100 um (i.e. rho ~ 0.9-1.0e-6 ohm m)."""
    area = math.pi * shipped_params["wire_radius"] ** 2
    for key in ("resistivity_austenite", "resistivity_martensite"):
        per_metre = shipped_params[key] / area
        if shipped_params["wire_radius"] == pytest.approx(25e-6):
            assert 400.0 < per_metre < 600.0
        else:
            assert 100.0 < per_metre < 160.0
    assert shipped_params["resistivity_martensite"] > shipped_params["resistivity_austenite"]


def test_latent_heat_is_per_mass_and_plausible(shipped_params):
    """Adiabatic temperature change of a full transformation H/c: 10-60 K for NiTi."""
    assert 10.0 < shipped_params["latent_heat"] / shipped_params["specific_heat"] < 60.0


def test_attempt_time_is_a_time(shipped_params):
    # 1/tau sets how fast an unstable phase empties: 10-1000 1/s is what the model's dynamics need.
    assert 1e-3 <= shipped_params["attempt_time"] <= 0.1


def test_tensile_set_sigma_m_vanishes_at_austenite_start():
    """Table 18 lists T_As = 343 K; sigma_M(T) = 0 at 342.25 K with the same table's numbers (B.2.2)."""
    params = load_parameters("furst2012_tensile_100um")
    _, t_zero_m = RateConstants.from_parameters(params).zero_stress_temperatures()
    assert t_zero_m == pytest.approx(params["austenite_start_temperature"], abs=1.0)


def test_spring_stiffnesses_as_text():
    assert load_parameters("furst2012_single_spring")["spring_stiffness"] == pytest.approx(340.0)
    assert load_parameters("furst2012_opposing")["spring_stiffness"] == pytest.approx(98.0)


def test_parameter_set_requires_known_keys():
    with pytest.raises(UnknownParameterError, match="denisty"):
        ParameterSet("x", "s", {"denisty": load_parameters("furst2012_opposing").entry("density")})


@pytest.mark.parametrize("value", ["25um", "2.5e-5", "25", True, None, [2.5e-5]])
def test_a_value_that_is_not_a_number_names_file_and_key(tmp_path, value):
    data = load_parameters("furst2012_opposing").to_dict()
    data["parameters"]["wire_radius"]["value"] = value
    path = tmp_path / "strings.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ParameterTypeError) as info:
        load_parameters(path)
    message = str(info.value)
    assert str(path) in message and "'wire_radius'" in message and "must be a number in m" in message
    assert "[1e-06, 0.005] m" in message
    with pytest.raises(ParameterTypeError, match="'latent_heat' must be a number"):
        load_parameters("furst2012_opposing").with_values(latent_heat="5e3")


def test_values_are_stored_as_floats(tmp_path):
    data = load_parameters("furst2012_opposing").to_dict()
    data["parameters"]["wire_strands"] = {"value": 2, "unit": "1", "source": "test"}
    path = tmp_path / "ints.json"
    path.write_text(json.dumps(data))
    params = load_parameters(path)
    assert type(params["wire_strands"]) is float and params["wire_strands"] == 2.0
    assert type(params.with_values(density=6500)["density"]) is float


def test_a_file_that_is_not_utf8_or_not_an_object_names_the_file(tmp_path):
    (tmp_path / "latin.json").write_bytes(b'{"name": "caf\xe9"}')
    with pytest.raises(ParameterFileError, match="latin.json: not UTF-8"):
        load_parameters(tmp_path / "latin.json")
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(ParameterFileError, match="list.json: a parameter set is a JSON object"):
        load_parameters(tmp_path / "list.json")
    (tmp_path / "deep.json").write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(ParameterFileError, match="deep.json: JSON nested too deeply"):
        load_parameters(tmp_path / "deep.json")
