"""Fit reports: summary JSON, a markdown table of fitted values, figures of measured against fitted."""

from __future__ import annotations

import os
from pathlib import Path

from sma_opt.atomic import write_json_atomic, write_text_atomic
from sma_opt.parameters import SPECS


def plot_signals(signals: dict[str, dict], path: str | os.PathLike[str], label: str = "fitted") -> Path:
    """One panel per log and channel: measured and model against time (or temperature for strain)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sma_opt.plotting.save import save_figure

    panels = [(log, key[len("measured_"):]) for log, data in signals.items() for key in data if key.startswith("measured_")]
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.8 * len(panels)), squeeze=False)
    for ax, (log, channel) in zip(axes[:, 0], panels):
        data = signals[log]
        ax.plot(data["time_s"], data[f"measured_{channel}"], ".", ms=3, label="measured")
        ax.plot(data["time_s"], data[f"{label}_{channel}"], "-", label=label)
        ax.set(title=f"{log}: {channel}", xlabel="time (s)", ylabel=channel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def fit_report(result, directory: str | os.PathLike[str]) -> Path:
    """Write ``fit.json``, ``fitted_set.json``, ``fit.png`` and ``README.md`` into ``directory``."""
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    write_json_atomic(result.summary(), folder / "fit.json")
    result.parameters.save(folder / "fitted_set.json")
    plot_signals(result.signals, folder / "fit.png")
    start = result.parameters
    lines = [f"# Fit: {start.source}", "", f"Status {result.status}, {result.iterations} Ipopt iterations, "
             f"{result.solve_time_s:.1f} s, cost {result.cost:.4g}.", "",
             f"Verdict: {result.verdict.describe() if result.verdict else 'not judged'}.", "",
             "| constant | fitted | standard error | unit | start |", "|---|---|---|---|---|"]
    for name in result.names:
        entry = start.entry(name)
        lines.append(f"| {name} | {result.values[name]:.6g} | {result.stderr[name]:.3g} | {SPECS[name].unit} | {entry.note} |")
    lines += ["", "RMS residuals per log and channel:", ""]
    lines += [f"- {log}: " + ", ".join(f"{c} {v:.4g}" for c, v in channels.items()) for log, channels in result.rms.items()]
    if result.warnings:
        lines += ["", "Warnings:", ""] + [f"- {w}" for w in result.warnings]
    lines += ["", "![measured against fitted](fit.png)", ""]
    path = folder / "README.md"
    write_text_atomic("\n".join(lines), path)
    return path
