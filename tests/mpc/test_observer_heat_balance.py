"""The opposing pair's self-calibrated observer trusts its calibrated heat balance where the hot wire transforms under
load (mpc.self_calibration.OBSERVER_TEMPERATURE_NOISE_K): with the nominal observer's looser temperature process
noise it read the population's extreme corner about 10 K cold there, and the RTI's back-off had to cover it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mpc import montecarlo as mc
from mpc.self_calibration import OBSERVER_GRAINS, OBSERVER_TEMPERATURE_NOISE_K, observer_noise
from sma_opt.sensing.observer import ObserverNoise

ROOT = Path(__file__).resolve().parents[2]


def test_observer_noise_is_the_default_but_where_a_system_names_its_temperature_noise():
    assert observer_noise("single_spring") == ObserverNoise()
    assert observer_noise("nozzle") == ObserverNoise()
    tight = observer_noise("opposing")
    assert tight.temperature_K_per_step == OBSERVER_TEMPERATURE_NOISE_K["opposing"] == 0.05
    assert tight == ObserverNoise(temperature_K_per_step=0.05)  # nothing else changed


def test_the_corner_wires_hot_sample_is_read_within_a_few_kelvins_where_the_loose_noise_reads_it_ten_cold(
        problem_script):
    """The extreme corner, self-calibrated (2 cycles, the hot hold), under the RTI at 1 Hz with the benchmark's
    settings and no back-off (the first round of the back-off measurement, where the plant runs past the limit).
    Beside the rig's observer a shadow replays the same calibration with the default 0.2 K per step, fed the same
    readings. At the plant's hottest sample (about 600 MPa, the hot wire still transforming) the rig's observer is
    within 6 K (measured 3.9 K in session 19's probe), the shadow more than 7 K cold (measured 8.6-10.3 K in the
    probes and the committed study); and the rig's observer reads the run's hot samples (above 400 K) no more than
    3 K cold on average."""
    from mpc.population import extreme_wire, nominal_lock
    from sma_opt.sensing.adaptive import calibrated_observer

    study = problem_script("backoff_cause_study")
    bench = json.loads((ROOT / "reports" / "bench" / "mpc.json").read_text())
    rig = mc.prepare_rig("opposing", extreme_wire("opposing"), 2, self_calibrate=True, keep_recording=True)
    assert rig.adaptive.noise.temperature_K_per_step == 0.05
    loose = calibrated_observer(rig.calibration, "opposing", nominal_lock("opposing"), rig.recording,
                                grain_count=OBSERVER_GRAINS["opposing"])
    assert loose.noise.temperature_K_per_step == 0.2
    task = mc.nominal_task("opposing", 2)
    controller = rig.adaptive_rti(task, study.rti_settings("opposing", bench))
    rig.restart()
    log = study.TemperatureLog(mc.make_estimator(rig, "adaptive"), rig.plant, loose)
    mc._run_from_start(rig, task, log, controller, "1.0 Hz", mc.run_duration("opposing", "1.0 Hz", 2.0, True), True)
    figures = study.temperature_error(log)
    assert figures["peak_true_K"] > 418.0  # the run reached the hot, loaded state this is about
    assert abs(figures["error_at_peak_K"]) < 6.0, figures
    assert figures["shadow_error_at_peak_K"] > 7.0, figures
    true, estimate = np.array(log.true_K), np.array(log.estimate_K)
    hot = true > 400.0
    assert hot.sum() > 50 and np.mean(true[hot] - estimate[hot]) < 3.0
