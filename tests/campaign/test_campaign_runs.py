"""Campaign runs: serial equals distributed, seeded draws independent of the worker count, one kernel per worker.

One mixed campaign (probes, simulations, design solves, a fit, a closed-loop wire) runs once serially in this
process and once on a LocalCluster of 2 worker processes (module fixture, about 20 s); the tests
compare the two. Every comparison is exact: the tasks are deterministic (the closed loop's
computation delay is off), and the timing is kept apart from the results.
"""

from __future__ import annotations

import pytest

from sma_opt.campaign import campaign_from_dict, run_campaign
from sma_opt.campaign import cache
from sma_opt.parameters import load_parameters

CLOSED_LOOP = {"type": "closed_loop", "system": "single_spring", "seed": 7, "scenarios": ["1.0 Hz"],
               "estimator": "mapping", "controller": "pid", "gains": [1e4, 1e5, 0.0], "duration_s": 0.25,
               "calibration_cycles": 2}
MIXED = {"name": "mixed", "tasks": [
    {"type": "probe", "work": 20000, "sweep": {"value": [0.5, 1.5, 2.5, 3.5]}},
    {"type": "simulate", "system": "single_spring", "params": "furst2012_single_spring",
     "protocol": "single_spring_triangle", "overrides": {"ambient_temperature": 300.0},
     "sweep": {"sample_rate_hz": [5.0, 10.0, 20.0]}},
    {"type": "design", "problem": "bat", "starts": 2, "seed": 4, "sweep": {"settings.sma_stress_limit": [120e6, 150e6]}},
    {**CLOSED_LOOP, "wire": 1},  # wire 1 alone: its draw must not need wire 0's
]}


NOISE = {"resistance_ohm": 0.05, "displacement_m": 1e-6, "force_N": 1e-3}
FITTED = ["convection_coefficient", "transformation_strain"]


def _fit_inputs(folder):
    """A synthetic single SMA-spring log and a start set 30 % off in the two fitted constants (files)."""
    from sma_opt.identify.logs import write_log
    from sma_opt.identify.synthetic import single_spring_log
    from sma_opt.parameters import load_parameters

    truth = load_parameters("furst2012_single_spring")
    write_log(single_spring_log(truth, NOISE, seed=4), folder / "spring.csv")
    start = truth.with_values(source="30 % off", **{n: 1.3 * truth[n] for n in FITTED})
    start.save(folder / "start.json")
    return {"type": "fit", "logs": [str(folder / "spring.csv")], "system": "single_spring",
            "params": str(folder / "start.json"), "fit": FITTED, "method": "shooting", "fit_initial_state": False,
            "noise": NOISE}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    fit_task = _fit_inputs(tmp_path_factory.mktemp("fit"))
    campaign = campaign_from_dict({**MIXED, "tasks": MIXED["tasks"] + [fit_task]})
    cache.clear()  # the serial run starts as cold as a fresh worker
    serial = run_campaign(campaign, tmp_path_factory.mktemp("serial"), workers=0, progress=False)
    distributed = run_campaign(campaign, tmp_path_factory.mktemp("distributed"), workers=2, progress=False)
    return campaign, serial, distributed


def test_serial_and_distributed_runs_give_identical_results(runs):
    campaign, serial, distributed = runs
    assert serial.errors == {} and distributed.errors == {}
    assert serial.complete and distributed.complete
    assert len(serial.keys) == 11
    assert serial.deterministic_results() == distributed.deterministic_results()  # exact, every task
    # the work really ran on two worker processes, not in this one
    workers = {distributed.results[k]["worker"] for k in distributed.keys}
    assert len(workers) == 2
    assert all(serial.results[k]["worker"] != distributed.results[k]["worker"] for k in serial.keys)


def test_results_are_the_tasks_not_placeholders(runs):
    campaign, serial, _ = runs
    by_type = {}
    for task in campaign.tasks:
        by_type.setdefault(task.type, []).append(serial.results[task.key]["result"])
    assert [r["square"] for r in by_type["probe"]] == [0.25, 2.25, 6.25, 12.25]
    samples = [r["samples"] for r in by_type["simulate"]]
    assert samples[1] - 1 == 2 * (samples[0] - 1) and samples[2] - 1 == 2 * (samples[1] - 1)
    peaks = [r["columns"]["temperature_K"]["max"] for r in by_type["simulate"]]
    assert peaks[0] > 300.0 + 10.0  # the triangles heat the wire well above the 300 K room
    finals = [r["columns"]["temperature_K"]["final"] for r in by_type["simulate"]]
    assert max(finals) - min(finals) < 1e-3  # the output rate does not change the solution (K)
    assert by_type["design"][0]["theta_deg"] < by_type["design"][1]["theta_deg"]  # a higher stress limit bends more
    (fitted,) = by_type["fit"]
    truth = load_parameters("furst2012_single_spring")
    for name in FITTED:  # recovered from 30 % off within 3 standard errors
        entry = fitted["parameters"][name]
        assert abs(entry["value"] - truth[name]) < 3 * entry["stderr"], name
    assert fitted["fitted_set"]["parameters"]["convection_coefficient"]["value"] == fitted["parameters"][
        "convection_coefficient"]["value"]
    (wire,) = by_type["closed_loop"]
    run = wire["runs"]["1.0 Hz"]
    assert run["samples"] == 100  # 0.25 s at 400 Hz
    assert 0.0 < run["true_tracking_rms_mm"] < 1.0 and 0.0 < run["measurement_rms_mm"] < 1.0
    assert run["time_beyond_power_limit_s"] == 0.0


def test_seeded_wires_do_not_depend_on_worker_count_or_order(runs):
    from mpc.population import WireSpread, draw

    campaign, serial, distributed = runs
    expected = draw("single_spring", 2, 7, WireSpread(polycrystal_stress_spread=None, compute_delay=False))
    for task in campaign.tasks:
        if task.type != "closed_loop":
            continue
        wire = expected[task.wire]
        for report in (serial, distributed):
            result = report.results[task.key]["result"]
            assert result["factors"] == wire.factors
            assert result["sensor_seed"] == wire.sensor.seed
    assert expected[0].factors != expected[1].factors


def test_each_worker_builds_a_kernel_once(runs):
    campaign, serial, distributed = runs
    for report in (serial, distributed):
        per_worker = {}
        for task in campaign.tasks:
            record = report.results[task.key]
            if task.type == "simulate":  # one parameter set, so one system (its CVODES integrators) per worker
                per_worker.setdefault(record["worker"], []).append(record["worker_builds"]["wire_system"])
            if task.type == "closed_loop":  # the nominal rig's calibration, once per worker
                assert record["worker_builds"]["nominal_task"] == 1
        assert sum(len(v) for v in per_worker.values()) == 3
        assert all(counts == [1] * len(counts) for counts in per_worker.values())
    assert len({serial.results[k]["worker"] for k in serial.keys}) == 1  # serial: one process built it once for all 3
