"""A seeded population of simulated wires that differ from the controller's nominal set as real wires do.

The controllers and observers of the closed-loop benchmarks keep the nominal constants of their
system (``furst2012_single_spring``, ``furst2012_opposing``, ``furst2012_nozzle``); each plant of
the population is built from a perturbed copy and read through a degraded sensor. Every factor is
drawn independently from a uniform distribution ``1 + U(-w, +w)`` with the half-width ``w`` of
:class:`WireSpread` (defaults in brackets):

- each resistivity, austenite and martensite (+-2 %), and each of their temperature coefficients (+-10 %);
- the transformation stress ``transformation_stress_low`` (+-5 %), the hysteresis width (+-10 %),
  the latent heat (+-10 %), the convection coefficient (+-20 %);
- the spring or joint stiffness (+-10 %: ``spring_stiffness``; the nozzle's ``joint_bending_stiffness``
  and ``joint_axial_stiffness`` each);

and per wire of the rig, in ohm: a constant contact and lead resistance ``U(-0.1, +0.1)`` and its
drift ``U(-0.5, +0.5)`` mohm/s. The sensor adds white noise (0.01 ohm), ADC quantisation (5 mohm)
and a one-sample delay; the harness adds the controller's own measured computation time as a
delay of the powers (``compute_delay``). A system's wires share one parameter draw (the wire
systems take one parameter set for all their wires); the contact resistances are per wire.

Observers of a population run start from the nominal locked state (:func:`nominal_lock`), not
the plant's, and are zeroed there on the plant's first reading, as on a rig.

The draws are reproducible: wire ``i`` of ``draw(system, n, seed)`` depends only on ``seed``
and ``i`` (numpy's SeedSequence with spawn key ``i``), so a training set (one seed) and a test set
(another) never share a wire, and a larger draw extends a smaller one.

Polycrystalline plants: with :attr:`WireSpread.polycrystal_stress_spread` set (default
:data:`POLYCRYSTAL_STRESS_SPREAD`), every plant is a polycrystal of :mod:`sma_opt.model.polycrystal`:
``polycrystal_grain_count`` sub-populations (default 8) whose transformation stresses are offset by a
normal distribution (no skew, normal tails) of scale ``transformation_stress_spread = spread x`` the
wire's (drawn) hysteresis width. The default is matched to the interquartile range of the offsets of the
committed Flexinol fit (reports/identify/flexinol/flexinol_polycrystal.json; a normal distribution's
interquartile range is 1.349 times its scale; :func:`flexinol_interquartile_width` and its test keep the two
within 15 %); the fit's heavy tails (its tail constant below 1) are not carried over: 8 nodes cannot
represent them and they would put single grains far from the rest. The controller
and observer keep the nominal single crystal. ``None``: single-crystal plants (the controller's law).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from mpc.plant import Plant, SensorOptions
from sma_opt.model.polycrystal import FLEXINOL_STRESS_SPREAD, as_polycrystal
from sma_opt.parameters import ParameterSet, load_parameters

#: The controller's (and the observer's) nominal parameter set per system.
NOMINAL_SETS = {"single_spring": "furst2012_single_spring", "opposing": "furst2012_opposing",
                "nozzle": "furst2012_nozzle"}
#: The default relative spread of the grains' transformation stress (times the hysteresis width; see above).
POLYCRYSTAL_STRESS_SPREAD = FLEXINOL_STRESS_SPREAD
#: The default number of sub-populations of a polycrystalline plant (speed: 2 states per grain and wire).
POLYCRYSTAL_GRAIN_COUNT = 8

#: The parameters each relative spread of :class:`WireSpread` perturbs (those present in the set).
SPREAD_PARAMETERS = {
    "resistivity": ("resistivity_austenite", "resistivity_martensite"),
    "resistivity_tempco": ("resistivity_tempco_austenite", "resistivity_tempco_martensite"),
    "transformation_stress": ("transformation_stress_low",),
    "hysteresis_width": ("hysteresis_width",),
    "latent_heat": ("latent_heat",),
    "convection": ("convection_coefficient",),
    "stiffness": ("spring_stiffness", "joint_bending_stiffness", "joint_axial_stiffness"),
}


@dataclass(frozen=True)
class WireSpread:
    """Half-widths of the uniform distributions of a wire population (see the module docstring).

    Relative spreads (``resistivity`` ... ``stiffness``, 1 = 100 %) scale the nominal values by
    ``1 + U(-w, w)``; ``contact_offset_ohm`` and ``drift_ohm_per_s`` are absolute half-widths per
    wire (ohm, ohm/s); ``noise_ohm`` (standard deviation), ``quantisation_ohm`` and ``delay_steps``
    are the sensor's, the same for every wire; ``compute_delay`` asks the harness to delay the powers
    by the measured computation time. ``polycrystal_stress_spread``: the polycrystalline plant's
    ``transformation_stress_spread`` as a fraction of its hysteresis width (None: a single-crystal plant),
    over ``polycrystal_grain_count`` sub-populations.
    """

    resistivity: float = 0.02
    resistivity_tempco: float = 0.10
    transformation_stress: float = 0.05
    hysteresis_width: float = 0.10
    latent_heat: float = 0.10
    convection: float = 0.20
    stiffness: float = 0.10
    contact_offset_ohm: float = 0.1
    drift_ohm_per_s: float = 5e-4
    noise_ohm: float = 0.01
    quantisation_ohm: float = 5e-3
    delay_steps: int = 1
    compute_delay: bool = True
    polycrystal_stress_spread: float | None = POLYCRYSTAL_STRESS_SPREAD
    polycrystal_grain_count: int = POLYCRYSTAL_GRAIN_COUNT

    def __post_init__(self) -> None:
        for name in SPREAD_PARAMETERS:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value < 1.0):
                raise ValueError(f"WireSpread.{name} must lie in [0, 1) (a relative half-width), got {value!r}")
        for name, hi in (("contact_offset_ohm", 10.0), ("drift_ohm_per_s", 1.0), ("noise_ohm", 1.0),
                         ("quantisation_ohm", 1.0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value <= hi):
                raise ValueError(f"WireSpread.{name} must lie in [0, {hi:g}], got {value!r}")
        if not (isinstance(self.delay_steps, int) and 0 <= self.delay_steps <= 100):
            raise ValueError(f"WireSpread.delay_steps must be an integer in [0, 100], got {self.delay_steps!r}")
        spread = self.polycrystal_stress_spread
        if spread is not None and not (isinstance(spread, (int, float)) and 0.0 < spread <= 2.0):
            raise ValueError(f"WireSpread.polycrystal_stress_spread must be None (single crystal) or in (0, 2] "
                             f"(hysteresis widths), got {spread!r}")
        if not (isinstance(self.polycrystal_grain_count, int) and 1 <= self.polycrystal_grain_count <= 128):
            raise ValueError(f"WireSpread.polycrystal_grain_count must be an integer in [1, 128], got "
                             f"{self.polycrystal_grain_count!r}")

    def draw(self, system: str, n: int, seed: int, nominal: ParameterSet | None = None) -> list[Wire]:
        """``n`` wires of ``system`` around ``nominal`` (default :data:`NOMINAL_SETS`); see :func:`draw`."""
        return draw(system, n, seed, self, nominal)


@dataclass(frozen=True)
class Wire:
    """One drawn plant: its constants, its sensor and the factors drawn (parameter name -> factor)."""

    system: str
    index: int
    seed: int
    params: ParameterSet
    sensor: SensorOptions
    factors: dict[str, float] = field(default_factory=dict)
    compute_delay: bool = True

    @property
    def label(self) -> str:
        return f"{self.system} wire {self.index} (seed {self.seed})"


def flexinol_interquartile_width(path: str = "reports/identify/flexinol/flexinol_polycrystal.json") -> float:
    """The interquartile range of the committed Flexinol fit's transformation-stress offsets, in hysteresis widths.

    The offsets' distribution of :mod:`sma_opt.model.polycrystal` (sinh-arcsinh of a standard normal) with the
    fit's spread, skew and tail, at its quartiles, over the fit's hysteresis width: what
    :data:`POLYCRYSTAL_STRESS_SPREAD` is matched to (a normal distribution's interquartile range is 1.349 times
    its scale).
    """
    import json
    from pathlib import Path
    from statistics import NormalDist

    values = {k: v["value"] for k, v in json.loads(Path(path).read_text())["parameters"].items()}
    eta, eps, tau = (values["transformation_stress_spread"], values["transformation_stress_skew"],
                     values["transformation_stress_tail"])

    def offset(p):
        z = NormalDist().inv_cdf(p)
        return eta * (np.sinh((np.arcsinh(z) + eps) / tau) - np.sinh(eps / tau))

    return float((offset(0.75) - offset(0.25)) / values["hysteresis_width"])


def _wires_of(system: str) -> int:
    return {"single_spring": 1, "opposing": 2, "nozzle": 3}[system]


def draw(system: str, n: int, seed: int, spread: WireSpread | None = None,
         nominal: ParameterSet | None = None) -> list[Wire]:
    """Draw ``n`` wires (plants' constants and sensors) of ``system`` from ``seed``.

    Parameters
    ----------
    system : str
        ``single_spring``, ``opposing`` or ``nozzle``.
    n : int
        Number of wires, 1 to 10000.
    seed : int
        Non-negative; wire ``i`` depends on ``(seed, i)`` only.
    spread : WireSpread, optional
        The distributions (default :class:`WireSpread`'s).
    nominal : ParameterSet, optional
        The set the factors scale (default the system's nominal set).

    Returns
    -------
    list of Wire
    """
    if system not in NOMINAL_SETS:
        raise ValueError(f"system must be one of {', '.join(NOMINAL_SETS)}, got '{system}'")
    if not (isinstance(n, int) and 1 <= n <= 10000):
        raise ValueError(f"n must be an integer in [1, 10000], got {n!r}")
    if not (isinstance(seed, int) and seed >= 0):
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    spread = spread or WireSpread()
    nominal = nominal or load_parameters(NOMINAL_SETS[system])
    names = {spread_name: _present(spread_name, nominal) for spread_name in SPREAD_PARAMETERS}
    for spread_name, present in names.items():
        if not present:
            raise ValueError(f"parameter set '{nominal.name}' has none of {', '.join(SPREAD_PARAMETERS[spread_name])} "
                             f"for WireSpread.{spread_name}")
    channels = _wires_of(system)
    wires = []
    for i in range(n):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
        factors = {}
        for spread_name, present in names.items():
            width = getattr(spread, spread_name)
            for parameter in present:
                factors[parameter] = float(1.0 + rng.uniform(-width, width))
        offsets = rng.uniform(-spread.contact_offset_ohm, spread.contact_offset_ohm, channels)
        drifts = rng.uniform(-spread.drift_ohm_per_s, spread.drift_ohm_per_s, channels)
        sensor = SensorOptions(noise_ohm=spread.noise_ohm, quantisation_ohm=spread.quantisation_ohm,
                               drift_ohm_per_s=tuple(map(float, drifts)), delay_steps=spread.delay_steps,
                               seed=int(rng.integers(2 ** 31)), offset_ohm=tuple(map(float, offsets)))
        wires.append(_wire(system, i, seed, factors, sensor, spread, nominal, f"wire population, seed {seed}, wire {i}"))
    return wires


def _present(spread_name: str, nominal: ParameterSet) -> list[str]:
    return [p for p in SPREAD_PARAMETERS[spread_name] if p in nominal.entries]


def _wire(system: str, index: int, seed: int, factors: dict[str, float], sensor: SensorOptions, spread: WireSpread,
          nominal: ParameterSet, source: str) -> Wire:
    """The wire of ``factors`` on ``nominal`` (a polycrystal with the spread's grains, if it has them)."""
    params = nominal.with_values(source=source, **{k: nominal[k] * f for k, f in factors.items()})
    if spread.polycrystal_stress_spread is not None:
        params = as_polycrystal(params, spread.polycrystal_grain_count, spread.polycrystal_stress_spread, source)
    return Wire(system, index, seed, params, sensor, factors, spread.compute_delay)


#: The population's hottest, most loaded corner (:func:`extreme_wire`): each spread's sign, -1 its lowest value,
#: +1 its highest. Less convection and latent heat heat a wire further for a power; a lower transformation stress
#: and a wider hysteresis leave more to transform against a stiffer spring or joint; the resistivities at opposite
#: ends make the resistance's change over the transformation the smallest the observer sees; the temperature
#: coefficients are nominal.
EXTREME_CORNER = {"convection": -1, "latent_heat": -1, "transformation_stress": -1, "stiffness": +1,
                  "hysteresis_width": +1, "resistivity_tempco": 0}


def extreme_wire(system: str, spread: WireSpread | None = None, nominal: ParameterSet | None = None) -> Wire:
    """The wire of ``system`` at the population's :data:`EXTREME_CORNER` (austenite resistivity at its highest,
    martensite's at its lowest), its sensor the spread's with every contact offset and drift at its highest: the
    wire a limit check is run on (index 0, seed -1: not a draw)."""
    if system not in NOMINAL_SETS:
        raise ValueError(f"system must be one of {', '.join(NOMINAL_SETS)}, got '{system}'")
    spread = spread or WireSpread()
    nominal = nominal or load_parameters(NOMINAL_SETS[system])
    factors = {}
    for spread_name, sign in EXTREME_CORNER.items():
        for parameter in _present(spread_name, nominal):
            factors[parameter] = 1.0 + sign * getattr(spread, spread_name)
    for parameter in _present("resistivity", nominal):
        factors[parameter] = 1.0 + (spread.resistivity if parameter.endswith("austenite") else -spread.resistivity)
    channels = _wires_of(system)
    sensor = SensorOptions(noise_ohm=spread.noise_ohm, quantisation_ohm=spread.quantisation_ohm,
                           delay_steps=spread.delay_steps, offset_ohm=(spread.contact_offset_ohm,) * channels,
                           drift_ohm_per_s=(spread.drift_ohm_per_s,) * channels)
    return _wire(system, 0, -1, factors, sensor, spread, nominal, "the wire population's extreme corner")


def build_plant(system: str, params: ParameterSet | str | None = None, sensor: SensorOptions | None = None,
                rate_hz: float = 400.0, **options) -> Plant:
    """The system's rig (prepared and locked as in :mod:`mpc.plant`; the opposing pair pre-strained 3.47 %;
    ``options``: :class:`~mpc.plant.Plant`'s ``compiled`` and ``shared_keys``)."""
    from mpc.plant import nozzle_plant, opposing_plant, single_spring_plant

    if system not in NOMINAL_SETS:
        raise ValueError(f"system must be one of {', '.join(NOMINAL_SETS)}, got '{system}'")
    params = params or NOMINAL_SETS[system]
    builder = {"single_spring": single_spring_plant, "opposing": opposing_plant, "nozzle": nozzle_plant}[system]
    return builder(params, rate_hz=rate_hz, sensor=sensor, **options)


#: The polycrystal keys a population's plants may differ in (with a spread set).
POLYCRYSTAL_SHARED_KEYS = ("transformation_stress_spread",)


def wire_plant(wire: Wire, rate_hz: float = 400.0, compiled: bool = False) -> Plant:
    """The plant of a drawn wire: its constants, its sensor. Its integrators take the drawn constants as inputs, so
    the plants of one population share them (built, with ``compiled`` also compiled, once per process)."""
    shared = tuple(wire.factors) + tuple(k for k in POLYCRYSTAL_SHARED_KEYS if k in wire.params.entries)
    return build_plant(wire.system, wire.params, wire.sensor, rate_hz, compiled=compiled, shared_keys=shared)


@lru_cache(maxsize=8)
def _nominal_lock(system: str, rate_hz: float) -> tuple[tuple[float, ...], tuple[float, ...], float]:
    plant = build_plant(system, rate_hz=rate_hz)
    stress = float(plant.truth().get("stress_Pa" + plant.system.suffix(0), np.nan))
    return tuple(map(float, plant.state)), tuple(map(float, plant.lock)), stress


def nominal_lock(system: str, rate_hz: float = 400.0) -> dict:
    """The observer's and controller's lock metadata from the nominal rig: ``initial_state`` (the nominal
    locked state), and ``stress_Pa`` (single spring, opposing pair) or ``lock`` (nozzle)."""
    state, lock, stress = _nominal_lock(system, float(rate_hz))
    if system == "nozzle":
        return {"lock": list(lock), "initial_state": list(state)}
    return {"stress_Pa": stress, "initial_state": list(state)}
