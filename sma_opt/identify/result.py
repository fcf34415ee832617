"""What a fit returns, and the pieces both fit methods share: bounds, standard errors, the result.

:func:`scaled_bounds` scales the constants to order one; :func:`standard_errors` turns the
sensitivity of the weighted residuals into Gauss-Newton standard errors and warnings;
:func:`assemble_result` makes the :class:`FitResult` (RMS per channel, signals, the fitted set
with its provenance) from the weighted residuals at the optimum.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone

import numpy as np

from sma_opt.errors import SmaOptError
from sma_opt.identify.logs import LoggedTest
from sma_opt.identify.verdict import Verdict
from sma_opt.parameters import SPECS, Parameter, ParameterSet


class FitError(SmaOptError, RuntimeError):
    """The fit or a forward simulation failed."""


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit`."""

    parameters: ParameterSet
    names: list[str]
    values: dict[str, float]
    stderr: dict[str, float]
    correlation: np.ndarray
    rms: dict[str, dict[str, float]]
    warnings: list[str]
    status: str
    iterations: int
    cost: float
    solve_time_s: float
    signals: dict[str, dict[str, np.ndarray]]
    #: Quality verdict (:mod:`sma_opt.identify.verdict`): good / questionable / poor, with reasons.
    verdict: Verdict | None = None

    def summary(self) -> dict:
        """JSON summary: ``parameters`` (name -> value, stderr), ``rms`` per log and channel, ``verdict``."""
        return {"parameters": {k: {"value": self.values[k], "stderr": self.stderr[k], "unit": SPECS[k].unit} for k in self.names},
                "rms": self.rms, "correlation": {"names": self.names, "matrix": self.correlation.tolist()},
                "warnings": self.warnings, "status": self.status, "iterations": self.iterations, "cost": self.cost,
                "solve_time_s": self.solve_time_s, "verdict": self.verdict.to_dict() if self.verdict else None}


def default_bounds(name: str, start: float) -> tuple[float, float]:
    """Bounds of a constant not given any: a factor 4 either side of a positive start, else its allowed range (SI)."""
    spec = SPECS[name]
    if start > 0:
        return max(spec.minimum, start / 4.0), min(spec.maximum, start * 4.0)
    return spec.minimum, spec.maximum


def scaled_bounds(start: ParameterSet, names: list[str], bounds: dict[str, tuple[float, float]] | None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scales (|start value|, or 1 for 0) and the scaled lower and upper bounds of the constants.

    Unknown names raise UnknownParameterError; a start value outside its bounds raises FitError.
    """
    if not names:
        raise FitError("name at least one constant to fit")
    bounds = dict(bounds or {})
    for name in list(bounds) + list(names):
        start.entry(name)
    scales = np.array([abs(start[n]) if start[n] != 0 else 1.0 for n in names])
    lower, upper = [], []
    for name, scale in zip(names, scales):
        lo, hi = bounds.get(name, default_bounds(name, start[name]))
        if not lo <= start[name] <= hi:
            raise FitError(f"start value {name} = {start[name]:g} lies outside its bounds [{lo:g}, {hi:g}] {SPECS[name].unit}")
        lower.append(lo / scale)
        upper.append(hi / scale)
    return scales, np.array(lower), np.array(upper)


def assemble_result(blocks: list[dict], residual_value: np.ndarray, logs: list[LoggedTest], names: list[str],
                    values: dict[str, float], stderr: dict[str, float], correlation: np.ndarray, warnings: list[str],
                    start: ParameterSet, status: str, iterations: int, cost: float, elapsed: float) -> FitResult:
    """RMS per log and channel, measured and fitted signals and the fitted set, from the weighted residuals.

    ``residual_value`` stacks, log by log, ``(model - measured) / noise`` sample by sample (channels
    fastest); each block gives the log, its ``channels``, ``missing`` channels, ``n``, ``measured``
    and ``sigma``.
    """
    rms, signals, offset = {}, {}, 0
    warnings = list(warnings)
    for block in blocks:
        count = len(block["channels"]) * block["n"]
        weighted = residual_value[offset: offset + count].reshape(block["n"], len(block["channels"])).T
        offset += count
        errors = weighted * block["sigma"]
        name = block["log"].name
        rms[name] = {c: float(np.sqrt(np.mean(errors[i] ** 2))) for i, c in enumerate(block["channels"])}
        signals[name] = {"time_s": block["log"].time, **{f"measured_{c}": block["measured"][i] for i, c in enumerate(block["channels"])},
                         **{f"fitted_{c}": block["measured"][i] + errors[i] for i, c in enumerate(block["channels"])}}
        for c in block["missing"]:
            warnings.append(f"{name}: channel '{c}' is not in the log and was not fitted")
    fitted = _fitted_set(start, values, stderr, logs, rms)
    return FitResult(fitted, list(names), values, stderr, correlation, rms, warnings, status, iterations, cost, elapsed,
                     signals)


def standard_errors(J: np.ndarray, names: list[str], scales: np.ndarray, z_opt: np.ndarray, lower: np.ndarray,
                    upper: np.ndarray) -> tuple[dict[str, float], np.ndarray, list[str]]:
    """Gauss-Newton standard errors, correlation and warnings from the weighted-residual sensitivity ``J``.

    ``J`` is d(residual / noise)/dq for q = the scaled constants ``z = theta / scales`` first (their
    ``len(names)`` columns), then any other free quantities (initial states); ``lower``/``upper`` are
    the scaled bounds of the constants.
    """
    n_param = len(names)
    warnings = []
    information = J.T @ J
    # Covariance from the SVD of J: directions the data do not see (an unexcited initial state,
    # say) are dropped instead of being inverted into noise.
    _, singular, vt = np.linalg.svd(J, full_matrices=False)
    keep = singular > singular[0] * 1e-10 if singular.size else singular.astype(bool)
    covariance_z = (vt[keep].T / singular[keep] ** 2) @ vt[keep]
    if not np.all(keep):
        warnings.append(f"{int(np.sum(~keep))} direction(s) of the constants and initial states are not determined by the data")
    cov = covariance_z[:n_param, :n_param] * np.outer(scales, scales)
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    correlation = cov / np.outer(np.where(std > 0, std, 1.0), np.where(std > 0, std, 1.0))
    values = z_opt * scales
    stderr = {n: float(std[i]) for i, n in enumerate(names)}
    condition = np.linalg.cond(information[:n_param, :n_param]) if n_param else 1.0
    for i, n in enumerate(names):
        if not np.isfinite(std[i]) or std[i] > 0.25 * abs(values[i]):
            warnings.append(f"'{n}' is poorly determined by these data: stderr {std[i]:.3g} against value {values[i]:.4g}")
        if abs(z_opt[i] - lower[i]) < 1e-6 * max(1, abs(lower[i])) or abs(z_opt[i] - upper[i]) < 1e-6 * max(1, abs(upper[i])):
            warnings.append(f"'{n}' ended at a bound ({values[i]:.4g}); its standard error is not meaningful")
        for j in range(i + 1, n_param):
            if abs(correlation[i, j]) > 0.99:
                warnings.append(f"'{n}' and '{names[j]}' are strongly correlated ({correlation[i, j]:+.3f})")
    if condition > 1e12:
        warnings.append(f"the information matrix is ill-conditioned (condition number {condition:.2e})")
    return stderr, correlation, warnings


def _fitted_set(start: ParameterSet, values: dict, stderr: dict, logs: list[LoggedTest], rms: dict) -> ParameterSet:
    entries = dict(start.entries)
    for name, value in values.items():
        spec = SPECS[name]
        entries[name] = Parameter(spec.check(value), spec.unit, f"fitted (stderr {stderr[name]:.3g} {spec.unit})",
                                  f"start {start[name]:g} from {start.name}")
    provenance = {"fitted_from": start.name, "logs": [log.path for log in logs],
                  "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "rms": rms,
                  "fitted": sorted(values)}
    return ParameterSet(f"{start.name}_fitted", f"sma-opt fit of {', '.join(sorted(values))} to {len(logs)} log(s)",
                        entries, start.description, provenance)
