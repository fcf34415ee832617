"""Peers like for like: our RTI and converged NMPC against CasADi's sqpmethod and do-mpc, state feedback.

Each system's nominal rig is warmed up at constant mid-range powers, then controlled from that
same state with the true state fed back (no estimator: this compares the optimisers) on a 1 Hz
sinusoid (the nozzle: a 0.1 Hz circle), by

- ``ours_rti``: :class:`mpc.nmpc.NonlinearMPC`, one Gauss-Newton iteration per sample (compiled QP data, daqp);
- ``ours_converged``: :class:`mpc.converged.ConvergedMPC`, Ipopt to 1e-6, the system's warm start
  (:func:`mpc.converged.system_settings`: with multipliers, or from the primal solution on the opposing
  pair), NLP expanded to SX and compiled (``compile_nlp``), with its escapes from poor local minima
  (a solve from the plan of an RTI run alongside when that is cheaper, and the stall search);
- ``casadi_sqp1``: the same NLP in CasADi's ``sqpmethod``, one iteration per sample, qrqp, compiled
  (exact Hessian, regularised: sqpmethod has no Gauss-Newton option), warm-started with multipliers,
  without our escapes (no RTI alongside, no stall search);
- ``dompc_default``: the same problem in do-mpc as it configures itself (:mod:`mpc.dompc_baseline`);
- ``dompc_best``: do-mpc with Ipopt's warm start from the multipliers, tolerance 1e-6 (matched to
  ours), compiled where it builds (``compile_dompc``).

Per peer: median, p99 and max of the time per sample (ms), and over the whole run the closed-loop
cost (the NMPC's stage cost of what happened: the weighted squared position error, power change and
power, per sample) and the true tracking error (mm RMS over the last three quarters).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from mpc.harness import rms_window

PEERS = ("ours_rti", "ours_converged", "casadi_sqp1", "dompc_default", "dompc_best")


def nominal_rig(system: str):
    """Plant, lock metadata, power limits, warm-up powers and set point of a peer run."""
    from mpc.population import build_plant

    plant = build_plant(system)
    if system == "single_spring":
        meta = {"stress_Pa": float(plant.truth()["stress_Pa"]), "initial_state": list(plant.state)}
        return plant, meta, [(0.06, 0.43)], np.array([0.3]), lambda t: -0.5e-3 + 0.3e-3 * np.sin(2 * np.pi * t)
    if system == "opposing":
        meta = {"stress_Pa": float(plant.truth()["stress_Pa_1"]), "initial_state": list(plant.state)}
        return plant, meta, [(0.05, 0.35)] * 2, np.array([0.14, 0.10]), lambda t: 0.4e-3 * np.sin(2 * np.pi * t)
    meta = {"lock": list(plant.lock), "initial_state": list(plant.state)}
    return (plant, meta, [(0.0, 0.113)] * 3, np.array([0.06, 0.04, 0.04]),
            lambda t: 3e-3 * np.array([np.sin(2 * np.pi * 0.1 * t), np.cos(2 * np.pi * 0.1 * t)]))


def _position(plant) -> np.ndarray:
    truth = plant.truth()
    if "tip_x_m" in truth:
        return np.array([truth["tip_x_m"], truth["tip_y_m"]])
    return np.array([truth["displacement_m"] - plant.origin_m])


def state_feedback_run(plant, controller: Callable, reference: Callable, steps: int, start, weights) -> dict:
    """Run ``controller(state, t) -> powers`` on ``plant`` from ``start`` (state, time) for ``steps`` samples.

    Returns the per-sample times (s) and the run's figures: ``cost`` (mean stage cost per sample,
    ``wy |e|^2 + wdu |du|^2 + wu |u|^2`` with the NMPC's ``weights``), ``true_tracking_rms_mm``.
    """
    plant.state, plant.time_s = start[0].copy(), start[1]
    wy, wdu, wu = weights
    times, errors, cost = np.empty(steps), np.empty(steps), 0.0
    last = None
    t0 = plant.time_s
    for k in range(steps):
        t = plant.time_s - t0
        state = plant.state.copy()
        begin = time.perf_counter()
        powers = np.atleast_1d(np.asarray(controller(state, t), dtype=float))
        times[k] = time.perf_counter() - begin
        e = _position(plant) - np.atleast_1d(reference(t))
        errors[k] = float(np.linalg.norm(e))
        du = np.zeros_like(powers) if last is None else powers - last
        cost += wy * float(e @ e) + wdu * float(du @ du) + wu * float(powers @ powers)
        last = powers
        plant.step(powers)
    tail = errors[rms_window(steps)]
    return {"times_s": times, "cost": cost / steps, "true_tracking_rms_mm": 1e3 * float(np.sqrt(np.mean(tail ** 2)))}


def peer_rows(systems: tuple[str, ...], steps: int = 400, dompc_steps: int | None = None, compile_dompc: bool = True,
              compile_nlp: bool = True, progress: Callable[[str], None] | None = None) -> dict:
    """``{system: {peer_ms, peer_p99_ms, peer_max_ms, peer_cost, peer_true_tracking_rms_mm, ...}}`` (see module).

    ``compile_nlp=False`` runs our converged NMPC and the sqpmethod peer in CasADi's virtual machine (the
    quick run: compiling a new exact-Hessian NLP takes minutes); ``*_compiled`` in the row says which.
    """
    from mpc.converged import ConvergedMPC, system_settings
    from mpc.dompc_baseline import DoMpcController
    from mpc.nmpc import NonlinearMPC, preview_references

    dompc_steps = steps if dompc_steps is None else dompc_steps
    out = {}
    for system in systems:
        plant, meta, limits, warm, reference = nominal_rig(system)
        for _ in range(int(2.0 * plant.rate_hz)):
            plant.step(warm)
        start = (plant.state.copy(), plant.time_s)
        ours = NonlinearMPC(plant.system.params, system, meta, limits)
        weights = ours.data.weights()
        settings = ours.settings

        def mpc_step(controller):
            def step(state, t):
                controller.set_preview(lambda ahead: reference(t + ahead))
                return controller.control(state, reference(t))
            return step

        def fresh(controller):
            controller.reset(start[0], warm)
            controller.u_prev = warm.copy()
            return controller

        row: dict = {"steps": steps, "dompc_steps": dompc_steps, "horizon": settings.horizon,
                     "interval_s": settings.interval_s}
        runs = {"ours_rti": (lambda: fresh(ours), steps)}
        built: dict = {}

        def converged(method):
            def build():
                begin = time.perf_counter()
                # the sqpmethod peer as it is: no RTI alongside, no stall search (those are ours)
                plain = method == "sqp1"
                controller = ConvergedMPC(plant.system.params, system, meta, limits,
                                          settings=replace(settings, recover_stalls=False) if plain else settings,
                                          solver=system_settings(system, method=method, compile=compile_nlp,
                                                                 rti_start=not plain))
                built[method] = {"build_s": time.perf_counter() - begin, "compiled": controller.compiled}
                return fresh(controller)
            return build

        runs["ours_converged"] = (converged("ipopt"), steps)
        runs["casadi_sqp1"] = (converged("sqp1"), steps)
        for name, (make, n) in runs.items():
            controller = make()
            if progress:
                progress(f"peers {system}: {name}")
            result = state_feedback_run(plant, mpc_step(controller), reference, n, start, weights)
            _record(row, name, result)
            if name == "ours_rti":
                row["ours_rti_qp_failures"] = controller.failures
            else:
                row[f"{name}_failures"] = controller.failures
                row[f"{name}_restarts_kept"] = controller.rti_restarts + controller.reseeds
                row[f"{name}_build_s"] = built["ipopt" if name == "ours_converged" else "sqp1"]["build_s"]
                row[f"{name}_compiled"] = built["ipopt" if name == "ours_converged" else "sqp1"]["compiled"]
        for name, best in (("dompc_default", False), ("dompc_best", True)):
            if progress:
                progress(f"peers {system}: {name}")
            begin = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    peer = DoMpcController(ours.data, best=best, compile=best and compile_dompc)
            except Exception as error:  # a compile that does not build: do-mpc uncompiled, said so
                if not best:
                    raise
                row["dompc_best_compile_error"] = str(error)[:300]
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    peer = DoMpcController(ours.data, best=True, compile=False)
            row[f"{name}_build_s"] = time.perf_counter() - begin
            row[f"{name}_compiled"] = peer.compiled
            last = {"u": warm.copy()}

            def peer_step(state, t, peer=peer, last=last):
                refs = preview_references(lambda ahead: reference(t + ahead), reference(t), settings)
                last["u"] = peer.control(state, refs, last["u"])
                return np.clip(last["u"], ours.data.power_min, ours.data.power_max)

            result = state_feedback_run(plant, peer_step, reference, dompc_steps, start, weights)
            result["times_s"] = result["times_s"][1:]  # the first call sets do-mpc up
            _record(row, name, result)
        out[system] = row
    return out


def _record(row: dict, name: str, result: dict) -> None:
    times = result["times_s"]
    row[f"{name}_ms"] = 1e3 * float(np.median(times))
    row[f"{name}_p99_ms"] = 1e3 * float(np.percentile(times, 99))
    row[f"{name}_max_ms"] = 1e3 * float(np.max(times))
    row[f"{name}_cost"] = result["cost"]
    row[f"{name}_true_tracking_rms_mm"] = result["true_tracking_rms_mm"]
