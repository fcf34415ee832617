"""problems/step_reseed_study.py: its response delay metric, on synthetic runs."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "problems"))
import step_reseed_study as study  # noqa: E402


def test_the_delay_is_from_the_step_to_the_first_tenth_of_the_way_and_a_sinusoid_has_none():
    t = np.arange(800) / 400.0
    reference = np.where(t < 1.25, -0.4e-3, 0.2e-3)
    true = np.where(t < 1.40, -0.4e-3, -0.4e-3 + 0.6e-3 * np.minimum(1.0, (t - 1.40) / 0.2))
    delays = study.response_delays(SimpleNamespace(time_s=t, reference_m=reference, true_m=true))
    assert len(delays) == 1 and abs(delays[0] - (0.15 + 0.02)) < 1.5 / 400  # 0.15 s still, then 0.02 s to a tenth
    never = study.response_delays(SimpleNamespace(time_s=t, reference_m=reference, true_m=np.full_like(t, -0.4e-3)))
    assert len(never) == 1 and np.isnan(never[0])
    away = study.response_delays(SimpleNamespace(time_s=t, reference_m=reference, true_m=np.where(t < 1.3, -0.4e-3, -0.5e-3)))
    assert len(away) == 1 and np.isnan(away[0])  # moving the wrong way is no answer
    sinusoid = 0.4e-3 * np.sin(2 * np.pi * 2.0 * t)
    assert study.response_delays(SimpleNamespace(time_s=t, reference_m=sinusoid, true_m=sinusoid)) == []


def test_a_merged_report_names_every_run_and_its_note_and_keeps_each_systems_rows():
    rows = [{"system": s, "scenario": "Step", "wire": w, "margin": m, "true_tracking_rms_mm": 0.1 * (w + 1) + m,
             "estimate_tracking_rms_mm": 0.1, "measurement_rms_mm": 0.01, "delays_s": [0.01 + m], "reseeds": 1,
             "peak_temperature_K": 400.0, "peak_stress_MPa": 500.0}
            for s, margins in (("opposing", (0.1, 0.0)), ("single_spring", (0.0,))) for w in range(2) for m in margins]
    runs = study.runs_of({"argv": ["--wires", "2"], "elapsed_s": 120.0, "note": "an old metric"}) + \
        study.runs_of({"runs": [{"argv": ["--system", "single_spring"], "elapsed_s": 60.0}]})
    text = study.report(rows, [0.1, 0.0], runs)
    assert "`python problems/step_reseed_study.py --wires 2` (2 min); `python problems/step_reseed_study.py " \
           "--system single_spring` (1 min)" in text
    assert "- `--wires 2`: an old metric" in text
    assert "| single_spring | Step | 0 | 2 | 0.1500 (0.1900) |" in text
    assert not any(line.startswith("| single_spring | Step | 0.1 |") for line in text.splitlines())
    assert "| single_spring | 1 | - | 0.2000 |" in text


def test_the_committed_report_is_what_its_code_writes_from_its_json_and_pins_the_margins_effect():
    """reports/mpc/step_reseed.* (sessions 15-16: 10 opposing, 10 single-spring and 5 nozzle test wires): the report
    is the markdown of the JSON; as measured, margin 0 answers the opposing step better than 0.1 (median 0.054 against
    0.174 mm) and moves no single-spring run by more than a micrometre (wire 8's step: 0.0456 against 0.0458 mm; the
    rest identical); the nozzle's star is no worse at 0 on any wire."""
    import json

    root = Path(__file__).resolve().parents[2] / "reports" / "mpc"
    saved = json.loads((root / "step_reseed.json").read_text())
    margins = sorted(dict.fromkeys(r["margin"] for r in saved["rows"]), reverse=True)
    assert (root / "step_reseed.md").read_text() == study.report(saved["rows"], margins, study.runs_of(saved))

    def runs(system, scenario, margin):
        return {r["wire"]: r["true_tracking_rms_mm"] for r in saved["rows"] if r["system"] == system
                and r["scenario"] == scenario and r["margin"] == margin}

    assert np.median(list(runs("opposing", "Step", 0.0).values())) < 0.5 * np.median(
        list(runs("opposing", "Step", 0.1).values()))
    for scenario in ("Step", "1.0 Hz", "2.0 Hz"):
        zero, tenth = runs("single_spring", scenario, 0.0), runs("single_spring", scenario, 0.1)
        assert zero.keys() == tenth.keys() and all(abs(zero[w] - tenth[w]) < 1e-3 for w in zero), scenario
    star0, star1 = runs("nozzle", "Mercedes star", 0.0), runs("nozzle", "Mercedes star", 0.1)
    assert len(star0) == 5 and all(star0[w] <= star1[w] for w in star0)
