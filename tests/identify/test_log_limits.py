"""Logs and sidecars: physical limits per quantity, and metadata that must fit the chosen model (issue 19)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sma_opt.identify.fit import FitError, check_fit_request, fit, predict
from sma_opt.identify.logs import COLUMN_LIMITS, MAX_STRESS_PA, MELTING_TEMPERATURE_K, LogError, read_log
from sma_opt.parameters import load_parameters


def write_log(path, columns: dict[str, list[float]], metadata: dict | None = None):
    names = ["time_s", *columns]
    rows = zip(range(len(next(iter(columns.values())))), *columns.values())
    path.write_text(",".join(names) + "\n" + "".join(",".join(repr(float(v)) for v in row) + "\n" for row in rows))
    if metadata is not None:
        path.with_suffix(".json").write_text(json.dumps(metadata))
    return path


def test_the_limits_are_stated():
    assert MELTING_TEMPERATURE_K == 1583.0 and MAX_STRESS_PA == 1.5e9
    assert COLUMN_LIMITS["power"][:2] == (0.0, 1000.0) and COLUMN_LIMITS["resistance"][0] == 0.0


@pytest.mark.parametrize("column, values, fragment", [
    ("temperature_K", [0.0, 0.0, 0.0], "column 'temperature_K', line 2: value 0"),
    ("temperature_K", [300.0, -370.0, 300.0], "column 'temperature_K', line 3: value -370"),
    ("resistance_ohm", [10.0, -1.0, 10.0], "column 'resistance_ohm', line 3: value -1"),
    ("power_W", [0.1, 1e300, 0.1], "column 'power_W', line 3: value 1e+300"),
    ("power_W_2", [0.1, -0.5, 0.1], "column 'power_W_2', line 3"),
    ("stress_Pa", [1e8, 2e9, 1e8], "column 'stress_Pa', line 3"),
    ("strain", [2.0, 3.0, 4.0], "not %"),
])
def test_physically_impossible_columns_name_file_column_line_and_range(tmp_path, column, values, fragment):
    path = write_log(tmp_path / "bad.csv", {column: values})
    before = path.read_bytes()
    with pytest.raises(LogError) as info:
        read_log(path)
    assert str(path) in str(info.value) and fragment in str(info.value) and "allowed range" in str(info.value)
    assert path.read_bytes() == before


def test_values_at_the_limits_are_accepted(tmp_path):
    path = write_log(tmp_path / "edge.csv", {"temperature_K": [1e-3, 300.0, MELTING_TEMPERATURE_K],
                                             "stress_Pa": [-MAX_STRESS_PA, 0.0, MAX_STRESS_PA], "resistance_ohm": [0.0, 1, 2]})
    assert read_log(path).columns["temperature_K"][-1] == MELTING_TEMPERATURE_K


@pytest.fixture
def cs_log(tmp_path):
    t = np.linspace(0.0, 100.0, 11)
    return tmp_path, {"temperature_K": list(300.0 + t), "strain": list(0.04 - 4e-4 * t)}


@pytest.mark.parametrize("metadata, fragment", [
    ({"stress_Pa": True}, "'stress_Pa' must be a number, got True"),
    ({"stress_Pa": -2e9}, "'stress_Pa' = -2e+09 Pa is outside the allowed range"),
    ({"stress_Pa": 1e8, "initial_state": [1.0, "0"]}, "'initial_state'[1] must be a finite number"),
    ({"stress_Pa": 1e8, "initial_state": [True, 0.0]}, "'initial_state'[0] must be a finite number"),
    ({"stress_Pa": 1e8, "initial_state": []}, "'initial_state' must be a non-empty list"),
    ({"stress_Pa": 1e8, "wire_diameter_m": 0.5}, "'wire_diameter_m' must be positive and at most 0.01 m"),
])
def test_bad_sidecar_fields_name_the_sidecar_and_field(cs_log, metadata, fragment):
    folder, columns = cs_log
    path = write_log(folder / "cs.csv", columns, metadata)
    with pytest.raises(LogError) as info:
        read_log(path)
    assert str(path.with_suffix(".json")) in str(info.value) and fragment in str(info.value)


def test_the_sidecars_system_and_initial_state_length_must_fit_the_model(cs_log):
    folder, columns = cs_log
    params = load_parameters("furst2012_tensile_100um")
    log = read_log(write_log(folder / "cs.csv", columns, {"system": "opposing", "stress_Pa": 1e8}))
    with pytest.raises(LogError, match=r"cs.json: metadata field 'system' is 'opposing', but the constant_stress model"):
        predict(log, "constant_stress", params)
    log = read_log(write_log(folder / "cs.csv", columns, {"stress_Pa": 1e8, "initial_state": [1, 0, 0, 0, 0]}))
    with pytest.raises(LogError, match=r"cs.json: metadata field 'initial_state' has 5 values; the constant_stress model takes 2"):
        predict(log, "constant_stress", params)
    spring = read_log(write_log(folder / "sp.csv", {"power_W": [0.1] * 3, "force_N": [1.0] * 3},
                                {"system": "single_spring", "stress_Pa": 1e8, "initial_state": [1.0, 0.0]}))
    with pytest.raises(LogError, match=r"sp.json: metadata field 'initial_state' has 2 values; the single_spring model takes 3"):
        predict(spring, "single_spring", load_parameters("furst2012_single_spring"))


def test_fit_refuses_a_constant_twice_and_bounds_for_constants_not_fitted(cs_log):
    folder, columns = cs_log
    params = load_parameters("furst2012_tensile_100um")
    log = read_log(write_log(folder / "cs.csv", columns, {"stress_Pa": 1e8}))
    with pytest.raises(FitError, match="fit names hysteresis_width more than once"):
        fit([log], "constant_stress", params, ["hysteresis_width", "hysteresis_width"])
    with pytest.raises(FitError, match="bounds given for transformation_strain, which is not fitted"):
        fit([log], "constant_stress", params, ["hysteresis_width"], {"transformation_strain": (0.01, 0.1)})
    check_fit_request([log], "constant_stress", params, ["hysteresis_width"], {"hysteresis_width": (1e6, 1e9)})
