"""The converged NMPC's poor local minimum on the opposing pair's peers rig (docs/mpc.md, "The converged NMPC's
local minima"): ``python problems/nmpc_local_minima.py`` writes reports/mpc/local_minima.md and .json.

The peers' first sample (the nominal opposing pair warmed up 2 s at 0.14 / 0.10 W, state feedback, the 1 Hz
sinusoid's preview): one NLP (:class:`mpc.converged.ConvergedMPC`'s, Ipopt, nothing compiled) solved from
several starts, the RTI's QP data compared with the NLP's derivatives at Ipopt's point, and the RTI iterated
from there.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np

from mpc.converged import ConvergedMPC, system_settings
from mpc.nmpc import NonlinearMPC, default_settings, preview_references
from mpc.peers import nominal_rig
from sma_opt.statespace.step import held_rollout


def study() -> dict:
    system = "opposing"
    plant, meta, limits, warm, reference = nominal_rig(system)
    for _ in range(int(2.0 * plant.rate_hz)):
        plant.step(warm)
    x0 = plant.state.copy()
    settings = replace(default_settings(system), compile=False)
    conv = ConvergedMPC(plant.system.params, system, meta, limits, settings=replace(settings, recover_stalls=False),
                        solver=system_settings(system, compile=False, rti_start=False, tolerance=1e-9, max_iter=500))
    s, N = settings, settings.horizon
    rti = NonlinearMPC(plant.system.params, system, meta, limits, settings=settings)
    ns, nu, nv = rti.data.ns, rti.data.nu, rti.data.nu * N
    refs = preview_references(lambda a: reference(a), reference(0.0), s)
    p = np.concatenate([x0, refs.ravel("F"), warm])
    bounds = {"p": p, "lbx": conv._lbw, "ubx": conv._ubw, "lbg": conv._lbg, "ubg": conv._ubg}
    first = conv._n_x + conv._n_z

    def solve(w0):
        sol = conv._solver(x0=w0, **bounds)
        w = np.array(sol["x"]).ravel()
        U = w[first:first + nu * N].reshape(N, nu).T
        return {"objective": float(sol["f"]), "status": conv._solver.stats()["return_status"],
                "iterations": int(conv._solver.stats()["iter_count"]), "first_powers_W": U[:, 0].tolist(),
                "mean_powers_W": U.mean(axis=1).tolist()}, w

    def rollout(U):
        X, Z, c = rti._rollout(x0, U, refs, warm)
        return np.array(X), np.array(Z), float(np.ravel(c)[0])

    out: dict = {"starts": {}}
    conv.reset(x0, warm)
    out["starts"]["constant plan (the peers' start)"], w_poor = solve(conv._w.copy())
    rti.reset(x0, warm)
    rti.u_prev = warm.copy()
    rti.set_preview(lambda a: reference(a))
    for it in range(1, 31):
        rti.iterate(x0, reference(0.0))
        if it in (1, 5, 30):
            start = np.concatenate([rti.X.ravel("F"), rti.Z.ravel("F"), rti.U.ravel("F"), np.zeros(2)])
            result, _ = solve(start)
            result["rti_plan_rollout_objective"] = rollout(rti.U)[2]
            out["starts"][f"RTI plan after {it} iterations"] = result
    for U in rti._candidates:
        X, Z, c = rollout(U)
        start = np.concatenate([X.ravel("F"), Z.ravel("F"), U.ravel("F"), np.zeros(2)])
        result, _ = solve(start)
        result["start_rollout_objective"] = c
        out["starts"][f"constant powers {np.round(U[:, 0], 3).tolist()} W, rolled out"] = result
    # at Ipopt's poor point: the RTI's QP data against the NLP's derivatives
    X = w_poor[:conv._n_x].reshape(N + 1, ns).T
    Z = w_poor[conv._n_x:first].reshape(N, -1).T
    U = w_poor[first:first + nv].reshape(N, nu).T
    H, g = (np.array(v) for v in rti._qp_data(x0, X, Z, U, refs, warm)[:2])
    g, H = g.ravel()[:nv], H[:nv, :nv]

    def J(u):
        return rollout(u.reshape(N, nu).T)[2]

    u, eps = U.ravel("F"), 1e-6
    fd = np.array([(J(u + eps * e) - J(u - eps * e)) / (2 * eps) for e in np.eye(nv)])
    Us = ca.MX.sym("U", nu, N)
    Xs, _ = held_rollout(rti.data.problem, N, s.interval_lengths_s, 12)(x0, Us, ca.DM.zeros(0))
    exact = np.array(ca.Function("H", [Us], [ca.hessian(rti.data.cost(Xs, Us, ca.DM(refs), ca.DM(warm)),
                                                        ca.vec(Us))[0]])(U))
    _, wdu, wu = rti.data.weights()
    D = np.eye(nv) - np.eye(nv, k=-nu)
    power_only = wdu * D.T @ D + wu * np.eye(nv)
    ratio = np.linalg.eigvals(np.linalg.solve(H, 0.5 * (exact + exact.T))).real
    still = NonlinearMPC(plant.system.params, system, meta, limits, settings=replace(settings, recover_stalls=False))
    still.X, still.Z, still.U, still.u_prev = X.copy(), Z.copy(), U.copy(), warm.copy()
    still.set_preview(lambda a: reference(a))
    for _ in range(30):
        still.iterate(x0, reference(0.0))
    out["at_ipopt_point"] = {
        "objective": out["starts"]["constant plan (the peers' start)"]["objective"],
        "qp_gradient_max_abs": float(np.abs(g).max()), "fd_gradient_max_abs": float(np.abs(fd).max()),
        "qp_minus_fd_gradient_max_abs": float(np.abs(g - fd).max()),
        "gn_hessian_tracking_share_of_trace": float((np.trace(H) - np.trace(power_only)) / np.trace(H)),
        "exact_over_gn_hessian_eig_max": float(ratio.max()), "exact_over_gn_hessian_eig_min": float(ratio.min()),
        "gn_iteration_growth_factor": float(np.abs(1 - ratio).max()),
        "rti_30_iterations_from_there_max_power_change_W": float(np.abs(still.U - U).max()),
        "rti_30_iterations_from_there_rollout_objective": J(still.U.ravel("F"))}
    return out


def markdown(out: dict) -> str:
    lines = ["# The converged NMPC's poor local minimum (opposing pair, the peers' first sample)", "",
             ("Written by `python problems/nmpc_local_minima.py` (see docs/mpc.md, \"The converged NMPC's local "
              "minima\"). One NLP (the converged NMPC's: Ipopt to 1e-9, no escapes), solved from several starts."), "",
             "| start | objective of the start | Ipopt: objective | status | iterations | first powers (W) | mean powers (W) |",
             "|---|---|---|---|---|---|---|"]
    for name, r in out["starts"].items():
        start = r.get("rti_plan_rollout_objective", r.get("start_rollout_objective"))
        lines.append(f"| {name} | {'-' if start is None else f'{start:.1f}'} | {r['objective']:.1f} | {r['status']} | "
                     f"{r['iterations']} | {', '.join(f'{v:.3f}' for v in r['first_powers_W'])} | "
                     f"{', '.join(f'{v:.3f}' for v in r['mean_powers_W'])} |")
    a = out["at_ipopt_point"]
    lines += ["", "At Ipopt's solution from the constant plan:", ""]
    lines.append("- RTI's condensed QP gradient against the central-difference gradient of the NLP's reduced "
                 f"objective: largest entries {a['qp_gradient_max_abs']:.2e} and {a['fd_gradient_max_abs']:.2e}, "
                 f"largest difference {a['qp_minus_fd_gradient_max_abs']:.2e} (a stationary point of both);")
    lines.append(f"- the tracking part of the Gauss-Newton Hessian: {a['gn_hessian_tracking_share_of_trace']:.1e} "
                 "of its trace (the position does not respond to the powers);")
    lines.append("- eigenvalues of (Gauss-Newton Hessian)^-1 (exact reduced Hessian): "
                 f"{a['exact_over_gn_hessian_eig_min']:.2f} to {a['exact_over_gn_hessian_eig_max']:.2f}; the "
                 f"Gauss-Newton iteration's error grows by up to {a['gn_iteration_growth_factor']:.2f} per step "
                 "there (repelled when above 1);")
    lines.append("- 30 RTI iterations from that point (stall search off): powers moved by up to "
                 f"{a['rti_30_iterations_from_there_max_power_change_W']:.3f} W, rollout objective "
                 f"{a['rti_30_iterations_from_there_rollout_objective']:.1f} against {a['objective']:.1f}.")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "reports/mpc")
    result = study()
    (folder / "local_minima.json").write_text(json.dumps(result, indent=1) + "\n")
    (folder / "local_minima.md").write_text(markdown(result))
    print(markdown(result))
