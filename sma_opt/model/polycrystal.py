"""The polycrystalline wire: single-crystal sub-populations in series under one stress and temperature.

A drawn NiTi wire is not one crystal. Its grains transform at different stresses (texture,
precipitates, internal stresses), so a real wire's strain-temperature loop has gradual tails
where the single-crystal Mueller-Achenbach-Seelecke model has sharp fronts. The polycrystal
extension of the model (after Seelecke and Mueller) treats the wire as ``n`` sub-populations of
single crystals in series:

* every sub-population ``k`` is a single crystal of :mod:`sma_opt.model.wire` (phase fractions
  ``x+_k, x-_k``) whose transformation-stress line is shifted by ``d_k``:
  ``sigma_A,k(T) = sigma_AL + d_k + s (T - T_L)``, ``sigma_M,k = sigma_A,k - Delta_sigma``;
* they are in series, so they carry the same stress, and they share one temperature (the
  wire is thinner than any thermal length across its section);
* the strain, the compliance and the transformation strain are the weighted averages over
  the sub-populations (length fractions ``w_k``); the resistance is the sum of the
  sub-populations' resistances, each of length ``w_k L_0``; the latent heat comes from all of
  them: ``rho H sum_k w_k (dx+_k/dt + dx-_k/dt)``.

The offsets follow a sinh-arcsinh distribution (Jones and Pewsey 2009) of the latent
``z ~ N(0, 1)``::

    d(z) = eta [sinh((asinh z + eps) / tau) - sinh(eps / tau)]

with ``eta`` = ``transformation_stress_spread`` (Pa, 0: every sub-population is the single
crystal), ``eps`` = ``transformation_stress_skew`` (0: symmetric; > 0: a longer tail towards
higher transformation stress, i.e. lower transformation temperature) and ``tau`` =
``transformation_stress_tail`` (1: normal tails; < 1: heavier). ``d(0) = 0``, so ``sigma_AL``
stays the median sub-population's. The map ``z -> d`` is increasing, so the quadrature is that
of ``z``: the midpoint rule in probability, nodes ``z_k = Phi^-1((k - 1/2) / n)`` with equal
weights ``1/n`` (``n`` = ``grain_count``). Equal weights give every sub-population the same
share of the stroke, which keeps the staircase of ``n`` sharp fronts as even as the count
allows (Gauss-Hermite would spend its nodes' weight in the centre and leave the tails in big
steps); docs/model.md has the convergence study behind the default count.

State of one wire: ``[x+_1, x-_1, ..., x+_n, x-_n, T]`` (``2 n + 1`` values).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from statistics import NormalDist

import casadi as ca

from sma_opt.model.rates import RateConstants, RateSmoothing, transition_rates
from sma_opt.model.wire import WireModel
from sma_opt.parameters import ParameterSet, ParameterView

#: Parameter keys of the polycrystal (beside the single crystal's WIRE_KEYS). A set with
#: ``transformation_stress_spread`` is a polycrystal; the others default to :data:`DEFAULTS`.
POLYCRYSTAL_KEYS: tuple[str, ...] = ("grain_count", "transformation_stress_spread", "transformation_stress_skew",
                                     "transformation_stress_tail")

#: The constants of the offsets' distribution (every other constant is each sub-population's own).
DISTRIBUTION_KEYS: tuple[str, ...] = POLYCRYSTAL_KEYS[1:]

#: Sub-populations when the set does not say. What doubling it changes on the Flexinol cycles is in
#: reports/model/polycrystal_convergence.md (a few hundredths of a per cent of strain, RMS); coupled
#: systems pay two states per sub-population and wire, so the MPC may choose fewer.
DEFAULT_GRAIN_COUNT = 32

#: The transformation-stress spread of a Flexinol wire, in hysteresis widths: the scale of a normal distribution of the
#: sub-populations' offsets whose interquartile range (1.349 scales) matches that of the committed Flexinol fit's
#: offsets (reports/identify/flexinol/flexinol_polycrystal.json; ``mpc.population.flexinol_interquartile_width`` and
#: its test keep the two within 15 %). The fit's heavy tails are not carried over: a few nodes cannot represent them.
FLEXINOL_STRESS_SPREAD = 0.135

#: Values of the optional keys: a symmetric distribution with normal tails, DEFAULT_GRAIN_COUNT nodes.
DEFAULTS = {"grain_count": float(DEFAULT_GRAIN_COUNT), "transformation_stress_skew": 0.0, "transformation_stress_tail": 1.0}


def polycrystal_value(params, key: str):
    """``params[key]`` for a polycrystal key, or its default (:data:`DEFAULTS`)."""
    return params[key] if key in params else DEFAULTS[key]


def quadrature_nodes(count: int) -> tuple[list[float], list[float]]:
    """Nodes ``z_k = Phi^-1((k - 1/2) / n)`` of the standard normal and their weights ``1/n``."""
    if not (isinstance(count, int) and 1 <= count):
        raise ValueError(f"grain_count must be a whole number >= 1, got {count!r}")
    unit = NormalDist()
    return [unit.inv_cdf((k + 0.5) / count) for k in range(count)], [1.0 / count] * count


def _is_number(value) -> bool:
    return isinstance(value, (int, float))


def stress_offsets(nodes: list[float], spread, skew, tail) -> list:
    """Transformation-stress offsets ``d(z_k)`` (Pa) of the sub-populations (floats or CasADi expressions)."""
    numeric = all(_is_number(v) for v in (spread, skew, tail))
    sinh, asinh = (math.sinh, math.asinh) if numeric else (ca.sinh, ca.asinh)
    centre = sinh(skew / tail)
    return [spread * (sinh((asinh(z) + skew) / tail) - centre) for z in nodes]


@dataclass(frozen=True, eq=False)
class PolycrystalWire:
    """Symbolic model of a polycrystalline wire: ``grain_count`` single crystals in series.

    The state-vector interface of :mod:`sma_opt.model.law` (``rhs``, ``strain_of``,
    ``resistance_of``, ...), as :class:`~sma_opt.model.wire.WireModel` has it; the median
    sub-population as a single crystal is :attr:`crystal`.

    Parameters
    ----------
    params : ParameterSet or ParameterView
        The single crystal's keys and ``transformation_stress_spread``; the other
        :data:`POLYCRYSTAL_KEYS` default to :data:`DEFAULTS` (a view may hold symbols for the
        spread, skew and tail, not for ``grain_count``, which fixes the state size).
    smoothing : RateSmoothing or None
        Rate ceiling of every sub-population (``None``: exact rates).
    """

    params: ParameterSet
    smoothing: RateSmoothing | None = None

    def __post_init__(self) -> None:
        self.params.require("transformation_stress_spread")
        count = polycrystal_value(self.params, "grain_count")
        if not _is_number(count) or count != int(count):
            raise ValueError(f"grain_count must be a whole number (it fixes the state size), got {count!r}")
        tail = polycrystal_value(self.params, "transformation_stress_tail")
        if _is_number(tail) and not tail > 0:
            raise ValueError(f"transformation_stress_tail must be positive, got {tail!r}")

    # Structure ------------------------------------------------------------------------------
    @cached_property
    def crystal(self) -> WireModel:
        """The median sub-population as a single crystal (thermal, elastic and resistive constants)."""
        return WireModel(self.params, self.smoothing)

    @property
    def grain_count(self) -> int:
        return int(polycrystal_value(self.params, "grain_count"))

    @cached_property
    def weights(self) -> list[float]:
        """Length fractions ``w_k`` of the sub-populations (sum 1)."""
        return quadrature_nodes(self.grain_count)[1]

    @cached_property
    def stress_offsets(self) -> list:
        """Transformation-stress offsets ``d_k`` (Pa), increasing with ``k``."""
        nodes = quadrature_nodes(self.grain_count)[0]
        return stress_offsets(nodes, *(polycrystal_value(self.params, k) for k in DISTRIBUTION_KEYS))

    @cached_property
    def grain_rate_constants(self) -> list[RateConstants]:
        base = self.crystal.rate_constants
        return [replace(base, transformation_stress_low=base.transformation_stress_low + d) for d in self.stress_offsets]

    @property
    def n_states(self) -> int:
        return 2 * self.grain_count + 1

    @property
    def state_names(self) -> tuple[str, ...]:
        width = len(str(self.grain_count))
        names = [f"{n}_g{k + 1:0{width}d}" for k in range(self.grain_count) for n in ("x_plus", "x_minus")]
        return (*names, "temperature")

    # State-vector interface --------------------------------------------------------------------
    def _grains(self, state) -> list[tuple]:
        return [(state[2 * k], state[2 * k + 1]) for k in range(self.grain_count)]

    def temperature_of(self, state):
        return state[2 * self.grain_count]

    def mean_fractions(self, state) -> tuple:
        """Weighted mean ``(x+, x-)`` over the sub-populations."""
        grains = self._grains(state)
        return (sum(w * g[0] for w, g in zip(self.weights, grains)),
                sum(w * g[1] for w, g in zip(self.weights, grains)))

    def transformation_strain_of(self, state):
        """Mean transformation strain ``sum_k w_k eps_T (x+_k - x-_k)``."""
        x_plus, x_minus = self.mean_fractions(state)  # linear in the fractions
        return self.crystal.transformation_strain(x_plus, x_minus)

    def compliance_of(self, state):
        """Mean compliance ``sum_k w_k B_k`` (1/Pa): sub-populations in series."""
        x_plus, x_minus = self.mean_fractions(state)  # linear in the fractions
        return self.crystal.compliance(x_plus, x_minus)

    def strain_of(self, state, stress):
        """Wire strain at ``stress`` (Pa): the length-weighted mean of the sub-populations' strains."""
        return stress * self.compliance_of(state) + self.transformation_strain_of(state)

    def resistance_of(self, state, stress):
        """Wire resistance (ohm): the sum of the sub-populations' resistances, each ``w_k L_0`` long."""
        temperature = self.temperature_of(state)
        return sum(w * self.crystal.resistance(temperature, g[0], g[1], stress)
                   for w, g in zip(self.weights, self._grains(state)))

    def sub_population_rates(self, k: int, x_plus, x_minus, stress, temperature) -> tuple:
        """``(dx+_k/dt, dx-_k/dt)`` (1/s) of sub-population ``k`` (eqs. 2.1, 2.2 with its own transformation line)."""
        p_plus_a, p_minus_a, p_a_plus, p_a_minus = transition_rates(stress, temperature, self.grain_rate_constants[k],
                                                                    self.smoothing)
        x_a = 1.0 - x_plus - x_minus
        return -x_plus * p_plus_a + x_a * p_a_plus, -x_minus * p_minus_a + x_a * p_a_minus

    def phase_rates_of(self, state, stress, temperature) -> list:
        """``[dx+_1, dx-_1, ...]`` (1/s) at ``temperature`` (K): the constant-stress fit's dynamics."""
        return [rate for k, (x_plus, x_minus) in enumerate(self._grains(state))
                for rate in self.sub_population_rates(k, x_plus, x_minus, stress, temperature)]

    def rhs(self, state, stress, power):
        """``d state / dt`` at ``stress`` (Pa) and ``power`` (W); latent heat from every sub-population."""
        temperature = self.temperature_of(state)
        rates = self.phase_rates_of(state, stress, temperature)
        latent_sum = sum(w * (rates[2 * k] + rates[2 * k + 1]) for k, w in enumerate(self.weights))
        dtemp = self.crystal.temperature_rate(temperature, power, latent_sum, 0.0)
        return ca.vertcat(*rates, dtemp)

    def expand_state(self, x_plus: float, x_minus: float, temperature: float) -> list[float]:
        """The wire state with every sub-population at ``(x_plus, x_minus)`` and temperature ``temperature`` (K)."""
        return [x_plus, x_minus] * self.grain_count + [temperature]


def is_polycrystal(params: ParameterSet | ParameterView) -> bool:
    """Whether the parameter set chooses the polycrystal (it has ``transformation_stress_spread``)."""
    return "transformation_stress_spread" in params


def as_polycrystal(params: ParameterSet, grain_count: int, spread: float = FLEXINOL_STRESS_SPREAD,
                   source: str | None = None) -> ParameterSet:
    """``params`` (a single crystal's constants) as a polycrystal of ``grain_count`` sub-populations whose offsets are
    normally distributed (no skew, normal tails) with scale ``spread`` times the set's ``hysteresis_width``
    (dimensionless; default :data:`FLEXINOL_STRESS_SPREAD`)."""
    if not (isinstance(grain_count, int) and 1 <= grain_count <= 128):
        raise ValueError(f"as_polycrystal: grain_count must be an integer in [1, 128], got {grain_count!r}")
    if not (isinstance(spread, (int, float)) and 0.0 < spread <= 2.0):
        raise ValueError(f"as_polycrystal: spread must lie in (0, 2] hysteresis widths, got {spread!r}")
    return params.with_values(source=source or f"{params.name}, {grain_count} sub-populations",
                              transformation_stress_spread=spread * params["hysteresis_width"],
                              grain_count=float(grain_count), transformation_stress_skew=0.0,
                              transformation_stress_tail=1.0)
