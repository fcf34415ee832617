"""``sma-opt bench thermal``: one B.3.3 tensile test of a 50 mm clamped wire against the lumped wire.

Ours: :func:`sma_opt.simulate.simulate` of :class:`~sma_opt.thermal.system.ClampedSingleWire`
(isothermal clamps, the default grid the convergence study chose, reports/thermal/grid.md) on the
``tensile_test`` preset (0.004 W/mm, two cycles, twinning after cooling), 20 Hz output. Baseline:
the lumped :class:`~sma_opt.systems.SingleWire` on the same protocol, same run: the price of the
spatial model. Agreement: the clamped wire with adiabatic ends against the lumped wire (the limit
that must coincide), and, as the physics, how far the isothermal clamps move the peak stress.
Also timed: the design chart's sweep (:func:`sma_opt.thermal.design.design_chart`, 36 cases), whose
target is under a minute.
"""

from __future__ import annotations

import time

import numpy as np

from sma_opt.bench import BenchResult, machine_info, median_time
from sma_opt.parameters import load_parameters
from sma_opt.protocols.presets import tensile_test
from sma_opt.simulate import SimulationSettings, simulate
from sma_opt.systems import SingleWire
from sma_opt.thermal.design import design_chart
from sma_opt.thermal.system import ClampedSingleWire

LENGTH_M = 0.05
POWER_W_PER_MM = 0.004
CHART_LENGTHS_M = np.array([5, 10, 15, 20, 30, 50, 75, 100, 150]) * 1e-3
CHART_POWERS_W_PER_M = np.array([3.0, 4.0, 5.0, 6.0])


def run(repeats: int = 3, baseline_repeats: int = 5, chart: bool = True) -> BenchResult:
    params = load_parameters("furst2012_tensile_100um").with_values(wire_length=LENGTH_M)
    protocol = tensile_test(params, POWER_W_PER_MM, cycles=2, twin=True)
    settings = SimulationSettings(sample_rate_hz=20.0)
    clamped = ClampedSingleWire(params)
    adiabatic = ClampedSingleWire(params, end="adiabatic")
    lumped = SingleWire(params)

    def run_on(system):
        return simulate(system, None, protocol, initial_state=system.initial_state(1.0, 0.0), settings=settings)

    begin = time.perf_counter()
    ours_result = run_on(clamped)  # builds the integrators (cached on the system afterwards)
    first_call_s = time.perf_counter() - begin
    ours_s = median_time(lambda: run_on(clamped), repeats, warmup=0)
    lumped_result = run_on(lumped)
    baseline_s = median_time(lambda: run_on(lumped), baseline_repeats, warmup=0)
    adiabatic_result = run_on(adiabatic)
    limit_diff = float(np.max(np.abs(adiabatic_result["stress_Pa"] - lumped_result["stress_Pa"])))
    peak_shift = float(ours_result["stress_Pa"].max() - lumped_result["stress_Pa"].max())
    rows = [
        {"model": f"clamped 1-D wire, isothermal ({clamped.model.cells} cells)", "median_s": ours_s,
         "peak_stress_MPa": float(ours_result["stress_Pa"].max() / 1e6)},
        {"model": "clamped 1-D wire, adiabatic", "median_s": None,  # run once for the limit check, not timed
         "peak_stress_MPa": float(adiabatic_result["stress_Pa"].max() / 1e6)},
        {"model": "lumped wire", "median_s": baseline_s, "peak_stress_MPa": float(lumped_result["stress_Pa"].max() / 1e6)},
    ]
    details = {"length_m": LENGTH_M, "power_W_per_mm": POWER_W_PER_MM, "cells": clamped.model.cells,
               "protocol": str(protocol), "samples": int(ours_result.time.size), "first_call_with_build_s": first_call_s,
               "note": "speedup < 1: the spatial model takes 1/speedup times the lumped one's time",
               "targets": {"design_chart_sweep_s_at_most": 60.0}, "machine": machine_info()}
    if chart:
        params_chart = load_parameters("furst2012_tensile_100um")
        begin = time.perf_counter()
        points = design_chart(params_chart, CHART_LENGTHS_M, CHART_POWERS_W_PER_M, 150e6)
        details["design_chart_cases"] = len(points)
        details["design_chart_sweep_s"] = time.perf_counter() - begin
    return BenchResult(
        name="thermal",
        ours_s=ours_s,
        baseline="lumped SingleWire, same tensile_test protocol, same run",
        baseline_s=baseline_s,
        agreement={"adiabatic_vs_lumped_max_stress_diff_Pa": limit_diff,
                   "isothermal_peak_stress_shift_MPa": peak_shift / 1e6},
        rows=rows,
        details=details,
    )
