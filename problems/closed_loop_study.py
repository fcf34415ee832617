"""Closed-loop control of the single SMA-spring and the opposing pair (2.2.1-2.2.2, Tables 11-12): reports/closed_loop/.

The simulated rigs, calibrated by the automated procedures, controlled by the dissertation's PI
(single SMA-spring) and PID with the convert and choose rules (opposing pair, pre-strained 3.47 %
and pre-stressed 100 MPa), fed by the linear mappings and by the EKF observer; tables in the layout
of Tables 11 and 12 beside the hardware numbers, and figures (``mpc.report``); the nozzle joint with
the uncoupled and the power-coupled mappings and the observer, three-channel PI, on the Mercedes star
and a circle (Fig. 148-149); the single SMA-spring with a quantised, delayed or drifting sensor. The
same reports come from ``sma-opt bench closed-loop``. Run: ``python problems/closed_loop_study.py``
(about 15 minutes).
"""

from __future__ import annotations

import sys
from pathlib import Path

from mpc.report import nozzle_report, opposing_report, sensor_report, single_spring_report

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "closed_loop"


def main() -> int:
    single_spring_report(REPORT_DIR)
    opposing_report(REPORT_DIR)
    nozzle_report(REPORT_DIR)
    sensor_report(REPORT_DIR)
    for name in ("single_spring.md", "opposing.md", "nozzle.md", "sensor.md"):
        print((REPORT_DIR / name).read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
