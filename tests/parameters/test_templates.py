"""Template parameter sets per system: every key the system needs, loadable, checked, a missing key named."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from sma_opt.cli import main
from sma_opt.errors import MissingParameterError
from sma_opt.parameters import SPECS, WIRE_KEYS, load_parameters
from sma_opt.systems import system_class
from sma_opt.systems.templates import TEMPLATE_BASES, check_for_system, template, template_keys


@pytest.mark.parametrize("system", sorted(TEMPLATE_BASES))
def test_a_written_template_loads_checks_and_runs_its_system(system, tmp_path):
    path = tmp_path / f"{system}.json"
    result = CliRunner().invoke(main, ["params", "template", system, "--out", str(path)])
    assert result.exit_code == 0, result.output
    assert f"wrote {path}" in result.output
    pset = load_parameters(path)  # units and ranges checked on load
    cls = system_class(system)
    assert set(pset) == set(WIRE_KEYS) | set(cls.structure_keys) | set(cls.optional_keys)
    assert all(pset.entry(key).unit == SPECS[key].unit for key in pset)
    assert all("TEMPLATE, replace" in pset.entry(key).source for key in pset)
    base = load_parameters(TEMPLATE_BASES[system])
    assert all(pset[key] == base[key] for key in pset)  # the dissertation's values, so it runs as it is
    check_for_system(pset, system)
    result = CliRunner().invoke(main, ["params", "check", str(path), "--system", system])
    assert result.exit_code == 0 and "every key the" in result.output, result.output


@pytest.mark.parametrize("system, removed", [("single_spring", "spring_stiffness"), ("opposing", "wire_radius"),
                                             ("nozzle", "joint_axial_stiffness")])
def test_a_template_with_a_key_removed_names_the_key(system, removed, tmp_path):
    data = template(system).to_dict()
    del data["parameters"][removed]
    path = tmp_path / "lacking.json"
    path.write_text(json.dumps(data))
    with pytest.raises(MissingParameterError) as info:
        check_for_system(load_parameters(path), system)
    assert info.value.missing == (removed,)
    assert f"'{removed}' ({SPECS[removed].unit}: {SPECS[removed].description})" in str(info.value)
    result = CliRunner().invoke(main, ["params", "check", str(path), "--system", system])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert str(path) in result.output and f"lacks 1 key(s) the {system} system needs: '{removed}'" in result.output


def test_every_missing_key_is_named_at_once():
    data = template("single_spring").to_dict()
    for key in ("density", "spring_stiffness"):
        del data["parameters"][key]
    with pytest.raises(MissingParameterError, match="lacks 2 key") as info:
        check_for_system(load_parameters_from(data), "single_spring")
    assert info.value.missing == ("density", "spring_stiffness")


def load_parameters_from(data: dict):
    from sma_opt.parameters import ParameterSet

    return ParameterSet.from_dict(data, "test")


def test_template_keys_and_unknown_systems():
    assert template_keys("nozzle")[-1] == "wire_strands"  # read when given: the nozzle's strands per actuator
    result = CliRunner().invoke(main, ["params", "template", "single_wire"])
    assert result.exit_code == 2 and "templates: single_spring, opposing, nozzle" in result.output
    printed = CliRunner().invoke(main, ["params", "template", "opposing"])
    assert printed.exit_code == 0 and json.loads(printed.output)["name"] == "my_opposing"
