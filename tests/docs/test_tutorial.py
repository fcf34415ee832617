"""docs/tutorial.md, run as written: every ``sma-opt`` line a command that must succeed, every Python block in order.

The page is the only copy of its code: this test reads the fenced blocks out of it (```bash lines
starting with ``sma-opt``, ```python blocks) and runs them in one namespace in an empty folder, so
the tutorial cannot drift from the code. The page's own ``assert`` lines are its claims; the checks
below hold the numbers this run gives to tolerances stated beside them.
"""

from __future__ import annotations

import re
import shlex
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from sma_opt.cli import main

TUTORIAL = Path(__file__).resolve().parents[2] / "docs" / "tutorial.md"
#: A fenced block: its language and body, with the line its body starts on.
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)


def blocks(text: str) -> list[tuple[str, str, int]]:
    """``(language, code, first line)`` of every fenced block of ``text``, in order."""
    return [(m.group(1), m.group(2), text[: m.start(2)].count("\n") + 1) for m in FENCE.finditer(text)]


def commands(code: str) -> list[list[str]]:
    """The ``sma-opt`` command lines of a bash block (continued lines joined), as argument lists without ``sma-opt``."""
    lines = [shlex.split(line) for line in code.replace("\\\n", " ").splitlines() if line.strip()]
    for words in lines:
        assert words[0] == "sma-opt", f"a bash line of the tutorial that the test cannot run: {' '.join(words)}"
    return [words[1:] for words in lines]


def test_the_tutorial_has_what_the_issue_asks_for():
    text = TUTORIAL.read_text()
    kinds = [language for language, _, _ in blocks(text)]
    assert set(kinds) <= {"bash", "python"}  # no block this test would skip
    ran = " ".join(code for _, code, _ in blocks(text))
    for step in ("params template single_spring", "simulate single_spring", "--log locked.csv", "fit locked.csv",
                 "predict check.csv", "calibrate_linear", "single_spring_scenarios", "run_closed_loop"):
        assert step in ran, step


@pytest.fixture(scope="module")
def tutorial(tmp_path_factory):
    """Run the tutorial in an empty folder; its namespace, the commands' outputs and the wall time (s)."""
    folder = tmp_path_factory.mktemp("tutorial")
    mp = pytest.MonkeyPatch()
    mp.chdir(folder)
    namespace: dict = {"__name__": "tutorial"}
    outputs = []
    begin = time.perf_counter()
    try:
        for language, code, line in blocks(TUTORIAL.read_text()):
            if language == "python":
                exec(compile("\n" * (line - 1) + code, str(TUTORIAL), "exec"), namespace)  # tracebacks: the page's lines
                continue
            for args in commands(code):
                result = CliRunner().invoke(main, args)
                assert result.exit_code == 0, f"docs/tutorial.md:{line}: sma-opt {' '.join(args)}\n{result.output}"
                outputs.append((args, result.output))
    finally:
        mp.undo()
    return namespace, outputs, time.perf_counter() - begin, folder


def test_the_simulated_log_and_its_sidecar_come_from_the_tool(tutorial):
    namespace, outputs, _, folder = tutorial
    simulated = next(out for args, out in outputs if args[0] == "simulate")
    assert "its sidecar locked.json: fit or predict it with --system single_spring" in simulated
    meta = namespace["log"].metadata
    assert meta["wire_diameter_m"] == pytest.approx(150e-6, rel=1e-12)  # the datasheet's, through the set
    assert meta["wire_length_m"] == pytest.approx(0.1, rel=1e-12)
    assert meta["stress_Pa"] == pytest.approx(2.5 / (3.141592653589793 * 75e-6**2), rel=1e-9)  # preload / area
    assert meta["initial_state"][0] > 0.99 and meta["initial_state"][2] == pytest.approx(295.0, abs=0.01)  # M+, cold
    assert (folder / "locked.json").is_file() and (folder / "run.csv").is_file()


def test_the_fit_recovers_the_wire(tutorial):
    namespace, _, _, _ = tutorial
    recovery = namespace["recovery"]
    # measured: h +8.1e-6, eps_T +2.1e-6, rho_A -3.8e-7, rho_M +6.7e-7, width -1.3e-5 (the 10 Hz Radau
    # bias against CVODES, from 10 % off, initial state held); tolerances about three times that
    for name, tolerance in zip(namespace["fitted_names"], (2.5e-5, 6e-6, 1.2e-6, 2e-6, 4e-5)):
        assert abs(recovery[name]) < tolerance, (name, recovery)
    # the unseen 0.2 Hz run, predicted: measured 8.6e-8 m of a 1.9 mm stroke
    assert namespace["predicted"]["displacement_m"] < 5e-7


def test_the_mapping_and_the_loops(tutorial):
    namespace, _, _, _ = tutorial
    mapping = namespace["mapping"]
    # 5 ohm wire, 1.9 mm stroke: measured 3.97 mm/ohm, limits 0.144 to 2.352 W (the last heating sample below the
    # 2.4 W peak at 10 Hz)
    assert mapping.slope_m_per_ohm == pytest.approx(3.97e-3, rel=0.02)
    assert 0.1 < mapping.power_min_W < 0.2 and 2.3 < mapping.power_max_W <= 2.4
    loops = {name: run.result.metrics()["true_tracking_rms_mm"] for name, run in namespace["loops"].items()}
    # measured on the 0.68 mm amplitude 0.2 Hz sinusoid: PI 0.042 mm, NMPC on the fitted constants 0.027 mm
    assert loops["pid"] < 0.06 and loops["nmpc"] < 0.035, loops
    assert namespace["own"].metrics()["true_tracking_rms_mm"] < 0.06  # the ramp by hand: measured 0.041 mm


def test_the_tutorial_runs_within_its_budget(tutorial):
    _, _, seconds, _ = tutorial
    assert seconds < 90.0, seconds  # measured 28-31 s on two shared cores (kernels cached), the NMPC loop most of it
