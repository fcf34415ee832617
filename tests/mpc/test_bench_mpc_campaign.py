"""``sma-opt bench mpc --workers N``: the test wires as campaign tasks give the serial rows.

A tiny plan (single SMA-spring, 1.0 Hz, 2 test wires, 1 training wire, no converged NMPC, the
computation delay off so that runs are reproducible) runs serially and with its test wires on a
LocalCluster of 2 workers (about 80 s together). The tuning and every row are identical to the bit:
the serial benchmark shares one RTI NMPC across the wires, and its ``reset`` forgets the previous
run (QP warm start, stall-check counter, slack); before it did not, and the second wire's RTI row
depended on the first at the 1e-10 level.
"""

from __future__ import annotations

import pytest

from mpc import bench_mpc as b
from mpc.mc_campaign import run_order

TINY = {**b.QUICK, "systems": ("single_spring",), "test_wires": 2, "train_wires": 1, "scenarios": ("1.0 Hz",),
        "compute_delay": False, "converged_scenarios": {"single_spring": ()}, "peer_systems": ()}
TIMING = ("wall_s", "step_ms", "over_period_share")


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    serial = b.closed_loop_rows(plan=TINY, progress=False)
    campaign = b.closed_loop_rows(plan=TINY, progress=False, workers=2, store=tmp_path_factory.mktemp("store"))
    return serial, campaign


def _untimed(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in TIMING}


def test_campaign_rows_equal_the_serial_rows(both):
    (serial_rows, serial_tuning), (rows, tuning) = both
    assert tuning == serial_tuning
    assert [(r["scenario"], r["estimator"], r["controller"]) for r in rows] == \
        [(r["scenario"], r["estimator"], r["controller"]) for r in serial_rows]
    for serial, row in zip(serial_rows, rows):
        assert _untimed(row) == _untimed(serial)  # exact, the RTI's rows too
    measured = [r for r in rows if "skipped" not in r]
    assert measured and all(r["wires"] == 2 for r in measured)
    assert all(0.0 < r["true_tracking_rms_mm"]["median"] < 1.0 for r in measured)
    # the self-calibrated observer's rows are there, and it reads the wire better than the nominal observer does
    # (TINY's plants are single crystals with the population's constant spread)
    by = {(r["estimator"], r["controller"]): r for r in measured}
    assert {("adaptive", "pid"), ("adaptive", "rti")} <= set(by)
    for controller in ("pid", "rti"):
        assert by[("adaptive", controller)]["measurement_rms_mm"]["median"] < \
            0.5 * by[("observer", controller)]["measurement_rms_mm"]["median"]


def test_a_wire_runs_the_serial_order():
    order = run_order("single_spring", ("0.2 Hz", "Step"), ("Step",), True)
    per_set_point = [("mapping", "pid"), ("observer", "pid"), ("adaptive", "pid"), ("observer", "rti"),
                     ("adaptive", "rti")]
    assert order == [("0.2 Hz", *c) for c in per_set_point] + [("Step", *c) for c in per_set_point] + \
        [("Step", "observer", "converged")]
    assert run_order("single_spring", ("0.2 Hz", "Step"), ("Step",), False) == order[:-1]
    # the nozzle self-calibrates too (session 17); a plan without its self-calibration runs nothing on it
    assert run_order("nozzle", ("circle",), (), False) == [("circle", *c) for c in per_set_point]
    nozzle = run_order("nozzle", ("circle",), (), False, self_calibrate=False)
    assert nozzle == [("circle", "mapping", "pid"), ("circle", "observer", "pid"), ("circle", "observer", "rti")]


def test_rejected_wires_shift_the_converged_nmpc_to_the_next(monkeypatch):
    """Wire 1 finds no stroke: wires 0, 2, 3 are the test wires, and wire 2 (now second) reruns with the converged
    NMPC; rounds of campaigns (run_campaign faked: each task answers with its wire and runs)."""
    import sma_opt.campaign as campaign_package
    from mpc.mc_campaign import runs_of_test_wires

    rounds = []

    class Report:
        errors = {}

        def __init__(self, results):
            self.results = results

    def fake_run_campaign(campaign, store, workers, scheduler, progress):
        rounds.append([(t.wire, len(t.runs)) for t in campaign.tasks])
        results = {}
        for t in campaign.tasks:
            runs = [{"scenario": s, "estimator": e, "controller": c, "wire": t.wire} for s, e, c in t.runs]
            results[t.key] = {"result": {"rejected": "no stroke" if t.wire == 1 else None,
                                         "runs": [] if t.wire == 1 else runs,
                                         "timing": {"runs": [{} for _ in ([] if t.wire == 1 else runs)]}}}
        return Report(results)

    monkeypatch.setattr(campaign_package, "run_campaign", fake_run_campaign)
    settings = {"system": "single_spring", "seed": 2, "polycrystal": False, "calibration_cycles": 2, "duration_s": 1.0,
                "compute_delay": False, "gains": {e: [1.0, 2.0, 0.0] for e in ("mapping", "observer", "adaptive")},
                "converged_compile": False, "scenarios": ("1.0 Hz",), "converged_scenarios": ("1.0 Hz",),
                "converged_wires": 2, "wires": 3, "draws": 9}
    by_run, rejected = runs_of_test_wires("single_spring", settings, workers=2, progress=False)
    n = 6  # runs per wire at 1.0 Hz: five configurations and the converged NMPC (on the first two accepted wires)
    assert rounds == [[(0, n), (1, n), (2, n - 1)], [(2, n), (3, n - 1)]]
    assert [r["wire"] for r in by_run[("1.0 Hz", "mapping", "pid")]] == [0, 2, 3]
    assert [r["wire"] for r in by_run[("1.0 Hz", "observer", "converged")]] == [0, 2]
    assert rejected == [{"seed": 2, "index": 1, "why": "no stroke"}]


def test_bench_workers_and_scheduler_apply_to_mpc_only():
    from click.testing import CliRunner

    from sma_opt.cli import main

    done = CliRunner().invoke(main, ["bench", "model", "--workers", "2"])
    assert done.exit_code == 2 and "--workers and --scheduler apply to the mpc benchmark only" in done.output
    done = CliRunner().invoke(main, ["bench", "mpc", "--workers", "2", "--scheduler", "tcp://localhost:8786"])
    assert done.exit_code == 2 and "not both" in done.output
