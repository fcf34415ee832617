"""``python problems/converged_mc_check.py [system] [wires] [set point]``: a few Monte-Carlo wires.

Default: the single SMA-spring, observer, 1 Hz, as the committed full run (2 s, 2 calibration cycles,
single-crystal plants, test seed 2, compute delay on): RTI, the converged NMPC without its escapes from poor
local minima (as the committed Monte-Carlo row ran) and with them. Prints; writes nothing."""
import sys
import time
from dataclasses import replace

import numpy as np

from mpc import montecarlo as mc
from mpc.converged import ConvergedMPC, system_settings
from mpc.nmpc import default_settings
from mpc.population import WireSpread, draw, nominal_lock
from sma_opt.parameters import load_parameters

system = sys.argv[1] if len(sys.argv) > 1 else "single_spring"
n = int(sys.argv[2]) if len(sys.argv) > 2 else 3
scenario = sys.argv[3] if len(sys.argv) > 3 else "1.0 Hz"
task = mc.nominal_task(system, 2)
rigs = [mc.prepare_rig(system, w, 2) for w in draw(system, n, 2, WireSpread(polycrystal_stress_spread=None))]
print("calibrated", flush=True)
params, meta = load_parameters(mc.NOMINAL_SETS[system]), nominal_lock(system)
ctrls = {"rti": mc.model_controllers(task, ("rti",))["rti"],
         "converged_old": ConvergedMPC(params, system, meta, list(task.limits),
                                       settings=replace(default_settings(system), recover_stalls=False),
                                       solver=system_settings(system, rti_start=False, compile_missing=False)),
         "converged_new": ConvergedMPC(params, system, meta, list(task.limits),
                                       solver=system_settings(system, compile_missing=False))}
print("compiled NLP:", {k: getattr(c, "compiled", None) for k, c in ctrls.items()}, flush=True)
for name, c in ctrls.items():
    errs, est = [], []
    began = time.perf_counter()
    for rig in rigs:
        m = mc.run_one(rig, task, "observer", c, scenario, 2.0, True).metrics()
        errs.append(m["true_tracking_rms_mm"]); est.append(m["estimate_tracking_rms_mm"])
    extra = {k: getattr(c, k) for k in ("failures", "reseeds", "rti_restarts") if hasattr(c, k)}
    print(f"{name:14s} true {np.round(errs, 4)} median {np.median(errs):.4f}; estimate-based {np.round(est, 4)} {extra} "
          f"{time.perf_counter() - began:.0f} s", flush=True)
