"""Reading and validating logged tests: every malformed log names file, column and line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sma_opt.identify.logs import LoggedTest, LogError, read_flexinol_constant_stress, read_log, write_log


def _find_data() -> Path:
    """The Flexinol cycles shipped in the package (a copy of shared/data/flexinol_constant_stress)."""
    from sma_opt.data import FLEXINOL_CONSTANT_STRESS

    return FLEXINOL_CONSTANT_STRESS


DATA = _find_data()


def _write(tmp_path, text: str, sidecar: dict | None = None, name: str = "run.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    if sidecar is not None:
        path.with_suffix(".json").write_text(json.dumps(sidecar))
    return path


GOOD = "time_s,power_W,resistance_ohm,force_N,displacement_m\n0,0,25,0.3,0.001\n0.1,0.1,24.9,0.31,0.0011\n0.2,0.2,24.7,0.32,0.0012\n"


def test_good_log_and_sidecar(tmp_path):
    path = _write(tmp_path, GOOD, {"system": "single_spring", "wire_diameter_m": 5e-5, "wire_length_m": 0.05, "notes": "rig 1"})
    log = read_log(path)
    assert log.time.tolist() == [0.0, 0.1, 0.2]
    assert log["resistance_ohm"][2] == 24.7
    assert log.metadata["wire_length_m"] == 0.05
    again = read_log(write_log(log, tmp_path / "copy.csv"))
    assert again.columns.keys() == log.columns.keys() and again.metadata == log.metadata


@pytest.mark.parametrize("text, message", [
    ("power_W,resistance_ohm\n0,1\n0,1\n0,1\n", "missing column 'time_s'"),
    ("time_s,power_mW\n0,1\n1,1\n2,1\n", "column 'power_mW' has unit 'mW'.*power_W"),
    ("time_s,temperature_C\n0,1\n1,1\n2,1\n", "temperature_C.*temperature_K"),
    ("time_s,resistence_ohm\n0,1\n1,1\n2,1\n", "unknown column 'resistence_ohm'.*resistance_ohm"),
    ("time_s,power_W\n0,1\n1,nan\n2,1\n", "column 'power_W', line 3"),
    ("time_s,power_W\n0,1\n1,abc\n2,1\n", "column 'power_W', line 3: 'abc' is not a number"),
    ("time_s,power_W\n0,1\n1,1\n1,1\n", "column 'time_s', line 4: time 1.0 does not increase"),
    ("time_s,power_W\n0,1\n1,1\n", "2 samples; a log needs at least 3"),
])
def test_malformed_logs_name_file_column_and_line(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(LogError, match=message) as info:
        read_log(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("sidecar, message", [
    ({"wire_length_m": 0.0}, "'wire_length_m' must be positive"),
    ({"wire_lenght_m": 0.05}, "unknown metadata field 'wire_lenght_m'.*wire_length_m"),
    ({"stress_Pa": "high"}, "'stress_Pa' must be a number"),
])
def test_malformed_sidecars_name_the_field(tmp_path, sidecar, message):
    path = _write(tmp_path, GOOD, sidecar)
    with pytest.raises(LogError, match=message) as info:
        read_log(path)
    assert "run.json" in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(LogError, match="does not exist"):
        read_log(tmp_path / "absent.csv")


@pytest.mark.skipif(DATA is None, reason="shared/data/flexinol_constant_stress is not beside the repository")
def test_flexinol_files_convert():
    for stress in (50, 100, 150):
        log = read_flexinol_constant_stress(DATA / f"filtered_data_{stress}MPa.txt")
        assert log.metadata["stress_Pa"] == stress * 1e6
        assert log.time.size == 499 and np.all(np.diff(log.time) > 0)
        temperature = log["temperature_K"]
        assert 300 < temperature.min() < 306 and 410 < temperature.max() < 416  # 30 to 140 C
        assert log["strain"].max() > 0.03 and log["strain"].min() == pytest.approx(0.0, abs=1e-9)
        assert abs(np.median(log["stress_Pa"]) / 1e6 - stress) < 0.1 * stress


def test_every_keeps_ends():
    log = LoggedTest("x.csv", {"time_s": np.arange(10.0), "power_W": np.zeros(10)})
    short = log.every(4)
    assert short.time.tolist() == [0.0, 4.0, 8.0, 9.0]
    with pytest.raises(LogError, match="positive"):
        log.every(0)
