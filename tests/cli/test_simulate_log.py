"""``simulate --log``: the run from the lock on, with the sidecar fit/predict read, round-tripped through the CLI.

The synthetic data come from ``simulate`` (CVODES: adaptive BDF steps, sma_opt/simulate.py), the fit
steps the same equations by its own Radau IIA collocation per sample interval
(sma_opt/statespace/radau.py, step.py): two integrators, one model, so a fit at the true constants
reproduces the log only to the Radau discretisation error at the log's sample interval.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from sma_opt import atomic
from sma_opt.cli import main
from sma_opt.identify.logs import read_log
from sma_opt.parameters import load_parameters
from sma_opt.protocols import PreStress, PreTreatment, Protocol, Rest, TrianglePower

SPRING = load_parameters("furst2012_single_spring")
FITTED = ["convection_coefficient", "transformation_strain", "resistivity_austenite", "resistivity_martensite",
          "hysteresis_width"]


def run(*args) -> object:
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def spring_log(tmp_path_factory):
    """simulate single_spring (2.1.2.5's preparation, then 2 triangles of 0.43 W at 0.1 Hz) at 10 Hz, smoothed rates."""
    folder = tmp_path_factory.mktemp("spring")
    protocol = Protocol((PreTreatment(0.64), PreStress(150e6, 10.0), Rest(2.0), TrianglePower(0.43, 0.1, 2)), "spring")
    protocol_path = folder / "protocol.json"
    protocol_path.write_text(json.dumps(protocol.to_dict()))
    params_path = SPRING.save(folder / "wire.json")
    written = []
    original = atomic.write_json_atomic
    mp = pytest.MonkeyPatch()
    mp.setattr(atomic, "write_json_atomic", lambda data, path: written.append(str(path)) or original(data, path))
    result = run("simulate", "single_spring", "--params", params_path, "--protocol", protocol_path, "--out",
                 folder / "run.csv", "--rate", 10, "--smooth", "--log", folder / "locked.csv")
    mp.undo()
    assert result.exit_code == 0, result.output
    return folder, result.output, written


def test_the_log_starts_at_the_lock_and_its_sidecar_is_the_tools(spring_log):
    folder, output, written = spring_log
    sidecar = folder / "locked.json"
    assert f"wrote {folder / 'locked.csv'} (201 samples from the lock at 150 MPa) and its sidecar {sidecar}" in output
    assert written == [str(sidecar)]  # through the atomic writer
    log = read_log(folder / "locked.csv")
    full = read_log(folder / "run.csv")
    lock = int(np.argmax(full["segment"] == 4)) - 1  # the rest's last sample: where the triangles lock the spring
    meta = log.metadata
    assert meta["system"] == "single_spring" and meta["stress_Pa"] == pytest.approx(150e6, rel=1e-9)
    assert meta["wire_diameter_m"] == pytest.approx(50e-6, rel=1e-12) and meta["wire_length_m"] == SPRING["wire_length"]
    assert meta["initial_state"] == pytest.approx([full[c][lock] for c in ("x_plus", "x_minus", "temperature_K")],
                                                  rel=1e-9, abs=1e-12)
    assert np.allclose(log["displacement_m"], full["displacement_m"][lock:], rtol=1e-9, atol=1e-15)
    assert log.time[0] == 0.0 and log.time[-1] == pytest.approx(20.0)


def test_fit_recovers_perturbed_constants_and_predict_runs(spring_log, monkeypatch):
    from sma_opt.identify import fit as fit_module

    folder, _, _ = spring_log
    start = SPRING.with_values(**{n: SPRING[n] * (1.1 if i % 2 == 0 else 0.9) for i, n in enumerate(FITTED)})
    start_path = start.save(folder / "start.json")
    settings = []
    original = fit_module.fit
    monkeypatch.setattr(fit_module, "fit", lambda *args: settings.append(args[-1]) or original(*args))
    result = run("fit", folder / "locked.csv", "--system", "single_spring", "--params", start_path, "--fit",
                 ",".join(FITTED), "--method", "shooting", "--hold-initial-state", "--out", folder / "fitted.json", "--json",
                 folder / "fit.json")
    assert result.exit_code == 0 and "warning" not in result.output, result.output
    assert [s.fit_initial_state for s in settings] == [False]  # --hold-initial-state: the sidecar's state, held
    summary = json.loads((folder / "fit.json").read_text())
    errors = {n: summary["parameters"][n]["value"] / SPRING[n] - 1.0 for n in FITTED}
    # measured: h +1.9e-5, eps_T -6.9e-6, rho_A +8.6e-7, rho_M -1.3e-6, width -6.0e-6 (from 10 % off: the bias of the
    # fit's Radau steps at 10 Hz against CVODES; the tolerances are twice that)
    for name, tolerance in zip(FITTED, (4e-5, 1.4e-5, 2e-6, 2.6e-6, 1.2e-5)):
        assert abs(errors[name]) < tolerance, (name, errors)
    assert summary["verdict"]["grade"] == "good"
    for params, most in ((folder / "fitted.json", 2e-4), (start_path, None)):
        result = run("predict", folder / "locked.csv", "--system", "single_spring", "--params", params, "--json",
                     folder / "predict.json")
        assert result.exit_code == 0, result.output
        rms = json.loads((folder / "predict.json").read_text())["rms"]["locked"]["resistance_ohm"]
        if most is not None:
            assert rms < most, rms  # ohm, of a 2.3 ohm swing; measured 8.4e-5
        else:
            assert rms > 1.0, rms  # the start is visibly off: measured 2.0 ohm


def test_an_opposing_log_predicts_at_its_own_constants(tmp_path):
    result = run("simulate", "opposing", "--params", "furst2012_opposing", "--protocol", "opposing_alternating",
                 "--out", tmp_path / "run.csv", "--rate", 20, "--smooth", "--log", tmp_path / "locked.csv")
    assert result.exit_code == 0, result.output
    meta = read_log(tmp_path / "locked.csv").metadata
    assert meta["system"] == "opposing" and len(meta["initial_state"]) == 6
    result = run("predict", tmp_path / "locked.csv", "--system", "opposing", "--params", "furst2012_opposing",
                 "--json", tmp_path / "p.json")
    assert result.exit_code == 0, result.output
    rms = json.loads((tmp_path / "p.json").read_text())["rms"]["locked"]
    # the 20 Hz discretisation error, measured 3.3e-7 m and 4.2e-4 ohm (at 10 Hz a Radau step of the fit model fails)
    assert rms["displacement_m"] < 5e-7 and max(rms["resistance_ohm_1"], rms["resistance_ohm_2"]) < 7e-4, rms


@pytest.mark.parametrize("system, params, steps, fragment", [
    ("nozzle", "furst2012_nozzle", [{"step": "PreStress", "stress_Pa": 1e8}, {"step": "TrianglePower", "amplitude_W": 0.1,
                                    "frequency_hz": 1.0, "cycles": 1}], "no model for 'nozzle' runs"),
    ("single_spring", "furst2012_single_spring", [{"step": "PreStress", "stress_Pa": 1e8}], "never locks"),
    ("single_spring", "furst2012_single_spring", [{"step": "TrianglePower", "amplitude_W": 0.1, "frequency_hz": 1.0,
                                                   "cycles": 1}, {"step": "PreStress", "stress_Pa": 1e8}],
     "segment 2 ('pre-stress') of protocol 'p' unlocks"),
    ("single_spring", "furst2012_single_spring", [{"step": "PreTreatment", "heat_power_W": 0.6}, {
        "step": "TrianglePower", "amplitude_W": 0.1, "frequency_hz": 1.0, "cycles": 1}],
     "segment 2 ('pre-treatment: cool') of protocol 'p' ends with a state change"),
])
def test_a_run_that_cannot_be_fitted_is_refused_before_it_runs(tmp_path, system, params, steps, fragment):
    protocol = tmp_path / "p.json"
    protocol.write_text(json.dumps({"name": "p", "steps": steps}))
    result = run("simulate", system, "--params", params, "--protocol", protocol, "--out", tmp_path / "run.csv",
                 "--log", tmp_path / "locked.csv")
    assert result.exit_code == 2 and fragment in result.output and "Traceback" not in result.output, result.output
    assert not (tmp_path / "run.csv").exists() and not (tmp_path / "locked.csv").exists()


def test_the_log_and_its_sidecar_are_outputs_checked_against_the_inputs(tmp_path):
    params_path = SPRING.save(tmp_path / "locked.json")  # the log's sidecar would overwrite the parameter file
    result = run("simulate", "single_spring", "--params", params_path, "--protocol", "single_spring_triangle",
                 "--out", tmp_path / "run.csv", "--log", tmp_path / "locked.csv")
    assert result.exit_code == 2 and "--log's sidecar" in result.output and "is the input file" in result.output
    assert load_parameters(params_path) == SPRING


def test_a_single_wire_run_at_a_held_stress_is_a_constant_stress_log(tmp_path):
    protocol = tmp_path / "held.json"
    protocol.write_text(json.dumps({"name": "held", "steps": [
        {"step": "PreStress", "stress_Pa": 150e6, "ramp_s": 1.0}, {"step": "Rest", "duration_s": 60, "power_W": 0.2},
        {"step": "Rest", "duration_s": 60}]}))
    result = run("simulate", "single_wire", "--params", "furst2012_tensile_100um", "--protocol", protocol,
                 "--out", tmp_path / "run.csv", "--rate", 20, "--smooth", "--log", tmp_path / "held_log.csv")
    assert result.exit_code == 0 and "--system constant_stress" in result.output, result.output
    log = read_log(tmp_path / "held_log.csv")
    assert log.metadata["system"] == "constant_stress" and log.metadata["stress_Pa"] == pytest.approx(150e6, rel=1e-9)
    assert len(log.metadata["initial_state"]) == 2 and log.time.size == 2401  # from the end of the pre-stress on
    assert np.ptp(log["strain"]) > 0.04  # it transforms: 0 to 4.5 % referred to hot austenite
    result = run("predict", tmp_path / "held_log.csv", "--system", "constant_stress", "--params",
                 "furst2012_tensile_100um", "--json", tmp_path / "p.json")
    assert result.exit_code == 0, result.output
    rms = json.loads((tmp_path / "p.json").read_text())["rms"]["held_log"]["strain"]
    assert rms < 5e-5, rms  # measured 2.3e-5 at 20 Hz (1.1e-3 at 2 Hz: the temperature input is sampled)


def test_a_log_of_one_wire_is_refused_with_another_wires_set(spring_log):
    folder, _, _ = spring_log
    thicker = SPRING.with_values(wire_radius=75e-6).save(folder / "thicker.json")
    result = run("predict", folder / "locked.csv", "--system", "single_spring", "--params", thicker)
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "metadata field 'wire_diameter_m' = 5e-05 m, but the parameter set 'furst2012_single_spring' has a wire " \
           "of 0.00015 m (wire_radius = 7.5e-05 m)" in result.output, result.output
    longer = SPRING.with_values(wire_length=0.06).save(folder / "longer.json")
    result = run("fit", folder / "locked.csv", "--system", "single_spring", "--params", longer, "--fit",
                 "hysteresis_width", "--out", folder / "never.json")
    assert result.exit_code == 2 and "metadata field 'wire_length_m'" in result.output, result.output
    assert not (folder / "never.json").exists()
