"""The committed closed-loop benchmark (reports/bench/mpc.json) and what is written from it.

The targets are what :func:`mpc.bench_mpc.targets_measured` computes from the rows' per-wire errors, the
reports (reports/mpc/mpc.md, reports/closed_loop/monte_carlo.md and the generated block of docs/mpc.md)
are what :mod:`mpc.mc_report` writes from the JSON, and the key numbers are pinned as measured.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from mpc import bench_mpc, mc_report
from mpc import montecarlo as mc

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "reports" / "bench" / "mpc.json"


@pytest.fixture(scope="module")
def data():
    return json.loads(BENCH.read_text())


def test_targets_are_computed_from_the_rows(data):
    assert bench_mpc.targets_measured(data["rows"], data["known_plant"], data["quiet_timing"]) == \
        data["targets_measured"]


def test_the_reports_are_what_the_code_writes_from_the_json(data, tmp_path, monkeypatch):
    (tmp_path / "docs").mkdir()
    shutil.copy(ROOT / "docs" / "mpc.md", tmp_path / "docs" / "mpc.md")
    monkeypatch.chdir(ROOT)  # as `python -m mpc.mc_report` runs: the JSON named relative to the checkout
    mc_report.write_all("reports/bench/mpc.json", tmp_path)
    for relative in ("reports/mpc/mpc.md", "reports/closed_loop/monte_carlo.md", "docs/mpc.md"):
        assert (tmp_path / relative).read_text() == (ROOT / relative).read_text(), relative


def test_every_row_of_the_two_self_calibrating_systems_has_thirty_test_wires(data):
    for row in data["rows"]:
        if row["system"] in mc.SELF_CALIBRATING and "skipped" not in row and row["controller"] != "converged":
            assert row["wires"] == 30 and len(row["per_wire"]["true_tracking_rms_mm"]) == 30
