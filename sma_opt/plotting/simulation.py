"""Overview figure of a simulated run: power, strain, stress, resistance against time."""

from __future__ import annotations

import os

from sma_opt.plotting.save import save_figure


def plot_simulation(result, path: str | os.PathLike[str] | None = None, axes=None):
    """Four stacked panels against time (s): power (W), strain (%), stress (MPa), resistance (ohm).

    Parameters
    ----------
    result : SimulationResult
    path : path, optional
        Save the figure there (PNG; written to a temporary name, then renamed).
    axes : sequence of 4 matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if axes is None and path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    else:
        fig = axes[0].figure
    time = result.time
    suffixes = sorted({name[len("strain"):] for name in result.columns if name.startswith("strain")})
    for suffix in suffixes:
        label = f"wire {suffix[1:]}" if suffix else "wire"
        axes[0].plot(time, result[f"power_W{suffix}"], label=label)
        axes[1].plot(time, 100 * result[f"strain{suffix}"], label=label)
        axes[2].plot(time, result[f"stress_Pa{suffix}"] / 1e6, label=label)
        axes[3].plot(time, result[f"resistance_ohm{suffix}"], label=label)
    for ax, ylabel in zip(axes, ("power (W)", "strain (%)", "stress (MPa)", "resistance (ohm)")):
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"{result.system}, {result.parameters}: {result.protocol.name}")
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path, close=False)
    return fig
