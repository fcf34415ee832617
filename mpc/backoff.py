"""Constraint back-off: the margin the RTI NMPC keeps from a wire's temperature and stress limits, measured.

The NMPC constrains the temperature and stress its model predicts from the observer's estimate; on a real wire
(another convection, a polycrystal where the model has a single crystal, a contact resistance that drifts) the
plant runs hotter or more loaded than predicted, and a plan at the limit takes the wire past it. The back-off
(:attr:`mpc.nmpc.MpcSettings.temperature_backoff_K`, :attr:`~mpc.nmpc.MpcSettings.stress_backoff_Pa`) lowers the
planned bounds by that much.

:func:`measure_backoff` finds it on a set of rigs (the benchmark's training wires and the population's extreme
corner, :func:`mpc.population.extreme_wire`): it runs the closed loop with the current back-offs, takes the highest
true temperature and stress any rig reached, and raises each back-off by how far that peak came beyond the limit
less a margin (:data:`MARGIN_K`, :data:`MARGIN_PA`), divided by how much the peak has fallen per unit of back-off
so far (the plant's peak follows the planned bound less than one to one: the estimate's error grows with the
heating), until every rig keeps both limits with the margin to spare, the rounds run out, or the back-off would
leave :class:`~mpc.nmpc.MpcSettings`' range (then the result says it did not hold). The back-off only grows, so
the result is the first back-off of the sequence that held: not the least one (that would need a search on each
side).

The margin is what the rigs measured cannot show: a population of test wires has a longer tail than a few training
wires and the corner. It is demanded of every round, not only added to an excess beyond the limit: a round that
came just inside a limit held before without it (session 16's opposing back-off: 598 MPa on the training wires, its
stress back-off not raised, and test wires up to 604 MPa under it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from mpc.nmpc import MpcSettings

#: How far inside each limit every rig's peak must stay for the back-off to hold (K, Pa).
MARGIN_K = 2.0
MARGIN_PA = 10e6
#: Rounds of :func:`measure_backoff` at most (each runs every rig and set point once).
MAX_ROUNDS = 4


#: The NMPC settings of the two back-offs (:class:`~mpc.nmpc.MpcSettings`).
BACKOFF_SETTINGS = ("temperature_backoff_K", "stress_backoff_Pa")


def settings_changes(backoffs: dict) -> dict[str, float]:
    """The NMPC settings changes of ``backoffs`` (any dict with the :data:`BACKOFF_SETTINGS` keys, e.g. a round or
    :meth:`BackoffResult.to_dict`): the back-offs above zero (a zero back-off is the default, left out so that it keys
    a controller as the defaults do)."""
    return {k: float(backoffs[k]) for k in BACKOFF_SETTINGS if backoffs[k] > 0.0}


@dataclass(frozen=True)
class BackoffResult:
    """The back-offs found (K, Pa), whether the last round kept every limit on every rig, and each round's
    ``{"temperature_backoff_K", "stress_backoff_Pa", "peak_temperature_K", "peak_stress_MPa", "tracking_rms_mm"}``
    (the peaks over every rig and set point, the mean true tracking error)."""

    temperature_backoff_K: float
    stress_backoff_Pa: float
    held: bool
    rounds: list[dict] = field(default_factory=list)
    #: The margins (K, Pa) every peak had to keep inside its limit (None: a result from before they were demanded).
    margin_K: float | None = None
    margin_Pa: float | None = None

    @property
    def changes(self) -> dict[str, float]:
        """The NMPC settings changes of the back-offs (:func:`mpc.montecarlo.nmpc_settings`), the zero ones left out."""
        return settings_changes({"temperature_backoff_K": self.temperature_backoff_K,
                                 "stress_backoff_Pa": self.stress_backoff_Pa})

    def to_dict(self) -> dict:
        margins = {} if self.margin_K is None else {"margin_K": self.margin_K, "margin_Pa": self.margin_Pa}
        return {"temperature_backoff_K": self.temperature_backoff_K, "stress_backoff_Pa": self.stress_backoff_Pa,
                "held": self.held, "rounds": list(self.rounds), **margins}


def _peaks(run_round, temperature_backoff_K: float, stress_backoff_Pa: float) -> dict:
    metrics = run_round({"temperature_backoff_K": temperature_backoff_K, "stress_backoff_Pa": stress_backoff_Pa})
    if not metrics:
        raise ValueError("measure_backoff: a round ran no closed loop (no rigs or no set points)")
    missing = [m for m in metrics if "peak_temperature_K" not in m]
    if missing:
        raise ValueError("measure_backoff: the plant recorded no temperatures or stresses (a toy plant?)")
    return {"temperature_backoff_K": temperature_backoff_K, "stress_backoff_Pa": stress_backoff_Pa,
            "peak_temperature_K": max(m["peak_temperature_K"] for m in metrics),
            "peak_stress_MPa": max(m["peak_stress_MPa"] for m in metrics),
            "tracking_rms_mm": sum(m["true_tracking_rms_mm"] for m in metrics) / len(metrics)}


#: The least response of the plant's peak to the back-off (K per K, Pa per Pa) a round extrapolates with: a
#: weaker measured response would send the back-off far beyond what the rounds have seen.
MIN_RESPONSE = 0.25


def next_backoff(current: float, excess: float, margin: float, upper: float, response: float = 1.0) -> float | None:
    """The back-off after a round whose peak was ``excess`` beyond the limit (negative: inside it): ``current``
    if the peak stayed at least ``margin`` inside the limit, else ``current + (excess + margin) / response``
    (``response``: how much the peak fell per unit of back-off over the rounds so far, within [:data:`MIN_RESPONSE`,
    1]; 1 before there are two rounds); None if that is beyond ``upper`` (the range's end)."""
    if excess + margin <= 0.0:
        return current
    proposed = current + (excess + margin) / min(1.0, max(MIN_RESPONSE, response))
    return proposed if proposed <= upper else None


def _response(history: list[dict], backoff_key: str, peak_key: str, scale: float) -> float:
    """The peak's fall per unit of back-off between the first round and the last (1 with fewer than two rounds or
    no change of back-off)."""
    first, last = history[0], history[-1]
    change = last[backoff_key] - first[backoff_key]
    if len(history) < 2 or change <= 0.0:
        return 1.0
    return scale * (first[peak_key] - last[peak_key]) / change


def measure_backoff(run_round, limits: MpcSettings | None = None, rounds: int = MAX_ROUNDS,
                    margin_K: float = MARGIN_K, margin_Pa: float = MARGIN_PA, say=None) -> BackoffResult:
    """The back-offs with which every closed loop of ``run_round`` keeps the plant within ``limits`` (default
    :class:`~mpc.nmpc.MpcSettings`' 423 K and 600 MPa) with the margins to spare; see the module docstring.

    ``run_round(changes) -> [metrics, ...]``: the closed loops of one round with the NMPC settings ``changes``
    (the two back-offs, K and Pa), each a :meth:`mpc.harness.ClosedLoopResult.metrics` dict with the plant's
    ``peak_temperature_K`` and ``peak_stress_MPa``. ``rounds`` (1 to 10): rounds at most; ``margin_K``,
    ``margin_Pa``: how far inside each limit every peak must stay. ``say(text)``: a line per round."""
    limits = limits or MpcSettings()
    if not (isinstance(rounds, int) and 1 <= rounds <= 10):
        raise ValueError(f"measure_backoff rounds must be an integer in [1, 10], got {rounds!r}")
    if not (0.0 <= margin_K <= 50.0 and 0.0 <= margin_Pa <= 200e6):
        raise ValueError(f"measure_backoff margins must lie in [0, 50] K and [0, 2e8] Pa, got {margin_K}, {margin_Pa}")
    upper_K, upper_Pa = limits.temperature_backoff_max_K, limits.stress_backoff_max_Pa
    backoff_K, backoff_Pa, history = 0.0, 0.0, []
    for number in range(rounds):
        peaks = _peaks(run_round, backoff_K, backoff_Pa)
        history.append(peaks)
        excess_K = peaks["peak_temperature_K"] - limits.temperature_max_K
        excess_Pa = 1e6 * peaks["peak_stress_MPa"] - limits.stress_max_Pa
        if say is not None:
            say(f"back-off round {number + 1}: {backoff_K:.1f} K, {1e-6 * backoff_Pa:.0f} MPa -> peaks "
                f"{peaks['peak_temperature_K']:.1f} K, {peaks['peak_stress_MPa']:.0f} MPa, tracking "
                f"{peaks['tracking_rms_mm']:.3f} mm")
        if excess_K + margin_K <= 0.0 and excess_Pa + margin_Pa <= 0.0:  # both limits kept, with the margins
            return BackoffResult(backoff_K, backoff_Pa, True, history, margin_K, margin_Pa)
        if number == rounds - 1:
            break
        next_K = next_backoff(backoff_K, excess_K, margin_K, upper_K,
                              _response(history, "temperature_backoff_K", "peak_temperature_K", 1.0))
        next_Pa = next_backoff(backoff_Pa, excess_Pa, margin_Pa, upper_Pa,
                               _response(history, "stress_backoff_Pa", "peak_stress_MPa", 1e6))
        if next_K is None or next_Pa is None:
            break
        backoff_K, backoff_Pa = next_K, next_Pa
    return BackoffResult(backoff_K, backoff_Pa, False, history, margin_K, margin_Pa)
