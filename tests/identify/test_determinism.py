"""A seeded multi-start fit gives the same constants every time: twice in a process and across processes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: A small seeded multi-start fit (Sobol screening with seed 7, two local fits), printing its constants as JSON.
SCRIPT = """
import json
import numpy as np
from sma_opt.identify.fit import FitSettings, fit
from sma_opt.identify.synthetic import synthetic_log
from sma_opt.parameters import load_parameters

truth = load_parameters("furst2012_tensile_100um")
temperature = np.concatenate([np.linspace(300, 420, 13), np.linspace(420, 300, 13)[1:]])
time = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(temperature)) / 0.1)])
log = synthetic_log("constant_stress", truth, {"time_s": time, "temperature_K": temperature},
                    {"system": "constant_stress", "stress_Pa": 150e6, "initial_state": [1.0, 0.0]},
                    noise={"strain": 1e-4}, seed=3)
start = truth.with_values(transformation_strain=0.03, hysteresis_width=180e6)
settings = FitSettings(fit_initial_state=False, global_samples=6, global_starts=2, seed=7)
names = ["transformation_strain", "hysteresis_width"]
bounds = {"transformation_strain": (0.02, 0.06), "hysteresis_width": (150e6, 300e6)}
runs = [fit([log], "constant_stress", start, names, bounds, settings).values for _ in range(2)]
print(json.dumps(runs))
"""


def run_in_subprocess() -> list[dict[str, float]]:
    done = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_seeded_multistart_fit_is_deterministic_within_and_across_processes():
    first, second = run_in_subprocess(), run_in_subprocess()
    reference = first[0]
    assert reference["transformation_strain"] == pytest.approx(0.042, rel=0.01)  # it did fit
    for values in (first[1], second[0], second[1]):
        for name, value in reference.items():
            assert values[name] == pytest.approx(value, rel=1e-12, abs=0.0), name
