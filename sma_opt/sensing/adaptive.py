"""Self-calibration of the resistance observer: the wire's constants from one power cycling, no laser.

Real wires differ from the datasheet and from each other; the observer reads the phase from the
resistance level, so 2 % in one resistivity costs it about 0.1 mm on the single SMA-spring (see
:mod:`sma_opt.sensing.observer`). The dissertation calibrates its linear mapping per wire from a
power cycling with a laser (2.2.1.1); this module calibrates the observer's model from the same
cycling with the powers and resistances alone:

1. :class:`CalibrationRecorder` logs what the observer was given during the cycling (the resistance
   readings and the powers applied over each interval), as the rig runs;
2. :func:`calibrate_observer` fits the constants that vary from wire to wire (:data:`DEFAULT_PRIOR`:
   both resistivities, their temperature coefficients and the convection coefficient; the
   transformation's constants are not fitted, see there) and one contact-resistance offset per wire, by
   single shooting on the model (:class:`sma_opt.identify.shooting.ShootingProblem`, the fit's own
   discretisation and sensitivities) from the known locked state. The cost is the measurement
   misfit plus a Gaussian prior on every factor (their spread between wires): a maximum a
   posteriori estimate. The prior matters: at room temperature the martensite resistivity and the
   offset explain the same reading, and only the prior and the weak temperature dependence part
   them; the position the observer reads depends on the two resistance levels, which the data fix;
3. :func:`calibrated_observer` replays the recorded cycling through a fresh observer on the
   calibrated constants (it ends where the rig is, with a state consistent with the data) and
   optionally keeps estimating the resistivities online (``estimated``), starting from the
   calibration's uncertainty.

Units: SI throughout (s, W, ohm); factors are dimensionless multipliers of the nominal constants.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from sma_opt.errors import SmaOptError
from sma_opt.identify.fit import FitSettings
from sma_opt.identify.logs import LoggedTest
from sma_opt.parameters import ParameterSet
from sma_opt.sensing.observer import ObserverNoise, ResistanceObserver
from sma_opt.statespace.locked import model_class
from sma_opt.statespace.step import StepFailure

#: Prior relative standard deviation of each constant calibrated by default (its spread between wires): the
#: constants the resistance levels of the pure phases depend on (the transformation's constants are not
#: calibrated: the misfit leaves out the samples near a transformation, see ``pure_margin_s``).
DEFAULT_PRIOR = {"resistivity_austenite": 0.02, "resistivity_martensite": 0.02,
                 "resistivity_tempco_austenite": 0.10, "resistivity_tempco_martensite": 0.10,
                 "convection_coefficient": 0.20}
#: A sample is in a pure phase when every wire's model austenite fraction is within this of 0 or 1.
PURE_PHASE_TOLERANCE = 1e-3
#: Margin (s) around the model's transformations left out of the fit. Measured on 4 polycrystalline opposing and 4
#: single-spring training wires (seed 1), one recording each refitted: at 0.3 s the opposing offsets came out 0.25 to
#: 0.32 ohm high, both resistivities 1.1 to 1.5 % low and the martensite temperature coefficient 29 to 53 % high (the
#: sub-populations that transform early read as a steeper martensite resistance); at 1.0 s every offset within
#: 0.03 ohm, every resistivity within 0.3 %, the coefficient within 8 %, and the misfit lower on every wire (two
#: single-spring wires 0.034 and 0.038 ohm at 0.3 s, 0.010 at 1.0 s). At 2.0 s the single spring's austenite samples
#: thin out (its austenite resistivity's posterior equals its prior); at 3.0 s the opposing pair has too few samples.
PURE_MARGIN_S = 1.0
#: Prior standard deviations of the contact-resistance offset per wire (ohm) and of its drift (ohm/s).
DEFAULT_OFFSET_PRIOR_OHM = 0.1
DEFAULT_DRIFT_PRIOR_OHM_PER_S = 1e-3
#: Rate (Hz) the recorded cycling is thinned to for the fit: the triangles are slow, the fronts smoothed.
FIT_RATE_HZ = 20.0
#: Weighted residual (in noise standard deviations) beyond which the Cauchy loss of the fit discounts a sample: a
#: sample the models call pure while the wire already transforms (a hotter wire than the model) misfits by
#: tens to hundreds of noise levels and must not drag the constants. The loss is the data's only; the prior stays
#: Gaussian (see :func:`cauchy_residuals`).
ROBUST_SCALE = 3.0
#: Fit passes, each on the samples that every earlier pass's model and the nominal one have in pure phases.
PASSES = 2
#: Bounds of a calibrated factor (a factor at a bound is reported as a warning).
FACTOR_BOUNDS = (0.5, 1.5)
#: Posterior over prior standard deviation at or above which a constant counts as not identified by the recording
#: (:attr:`ObserverCalibration.unidentified`): the data hardly moved it from the prior (e.g. no pure austenite
#: sample, so the austenite resistivity is the datasheet's).
UNIDENTIFIED_SHARE = 0.9


class CalibrationError(SmaOptError, ValueError):
    """A calibration that cannot be run or did not converge."""


@dataclass
class CalibrationRecorder:
    """An estimator stand-in that records every ``(readings, powers)`` it is given, and forwards them.

    Give it to a calibration routine in place of the observer (``observer.update(readings, powers)``
    each sample, the powers those applied over the interval that just ended); ``forward`` (optional)
    is an observer that runs along.
    """

    rate_hz: float
    forward: object = None
    readings: list = field(default_factory=list)
    powers: list = field(default_factory=list)

    def update(self, readings, powers) -> None:
        self.readings.append(np.atleast_1d(np.asarray(readings, dtype=float)).copy())
        self.powers.append(np.atleast_1d(np.asarray(powers, dtype=float)).copy())
        if self.forward is not None:
            self.forward.update(readings, powers)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``time_s`` (n,), ``powers_W`` (n, wires) and ``resistances_ohm`` (n, wires) of the recording."""
        if len(self.readings) < 2:
            raise CalibrationError("the calibration recorded fewer than 2 samples")
        readings, powers = np.vstack(self.readings), np.vstack(self.powers)
        return np.arange(len(readings)) / self.rate_hz, powers, readings


@dataclass(frozen=True)
class ObserverCalibration:
    """The result of :func:`calibrate_observer`.

    Attributes
    ----------
    params : ParameterSet
        The nominal set with the calibrated constants.
    factors, factor_std : dict
        Each calibrated constant's factor on its nominal value and its posterior standard deviation.
    offsets_ohm, offset_std_ohm : ndarray
        The contact-resistance offset per wire at the recording's start (ohm) and its posterior standard deviation.
    drifts_ohm_per_s : ndarray
        Each offset's drift over the recording (ohm/s, linear).
    covariance : ndarray
        Posterior covariance of (factors, offsets, drifts), in that order.
    residual_rms_ohm : float
        RMS of the resistance misfit at the optimum (ohm).
    elapsed_s : float
        Wall time of the fit (s).
    evaluations : int
        Residual evaluations of the solver.
    warnings : list of str
    unidentified : tuple of str
        The calibrated constants the recording did not identify (posterior standard deviation at least
        :data:`UNIDENTIFIED_SHARE` of the prior's; each also a warning): their values are the prior's.
    """

    params: ParameterSet
    factors: dict[str, float]
    factor_std: dict[str, float]
    offsets_ohm: np.ndarray
    offset_std_ohm: np.ndarray
    drifts_ohm_per_s: np.ndarray
    covariance: np.ndarray
    residual_rms_ohm: float
    elapsed_s: float
    evaluations: int
    warnings: list[str] = field(default_factory=list)
    unidentified: tuple[str, ...] = ()

    @property
    def drift_std_ohm_per_s(self) -> np.ndarray:
        """The posterior standard deviation of each offset's drift (ohm/s), from :attr:`covariance`."""
        first = len(self.factors) + self.offsets_ohm.size
        return np.sqrt(np.maximum(np.diag(self.covariance)[first:first + self.drifts_ohm_per_s.size], 0.0))


def _calibration_log(system: str, metadata: dict, time_s: np.ndarray, powers: np.ndarray,
                     resistances: np.ndarray) -> LoggedTest:
    """The recording as a log of the fit model's columns (powers held over each interval, as applied)."""
    cls = model_class(system)
    inputs = cls.input_columns
    channels = [c for c in cls.output_columns if c.startswith("resistance")]
    if powers.shape[1] != len(inputs) or resistances.shape[1] != len(channels):
        raise CalibrationError(f"calibration of {system}: need {len(inputs)} power and {len(channels)} resistance "
                               f"column(s), got {powers.shape[1]} and {resistances.shape[1]}")
    # reading k ends the interval over which powers[k] was applied: the model's input over (t_k-1, t_k]
    columns = {"time_s": time_s}
    columns.update({c: powers[:, i] for i, c in enumerate(inputs)})
    columns.update({c: resistances[:, i] for i, c in enumerate(channels)})
    return LoggedTest("<calibration>", columns, dict(metadata))


def _thinned(time_s: np.ndarray, powers: np.ndarray, resistances: np.ndarray, rate_hz: float):
    """Every m-th sample (m from the recording's rate and ``rate_hz``): the readings there, and the power *at* each
    kept sample for the model's inputs (linear between samples).

    ``powers[k]`` was held over the interval ending at sample ``k``; the power at sample ``k`` is the mean of the
    intervals on both sides. On the cycling's ramps that is exact; assigning a held power to an interval's end
    instead lags the inputs by half an interval, and on the nominal rig, noise-free, that lag alone pulled the
    convection coefficient and both temperature coefficients 11 % off (the thermal lag it adds is read as
    constants).
    """
    dt = float(np.median(np.diff(time_s)))
    m = max(1, int(round(1.0 / (rate_hz * dt))))
    kept = np.arange(0, time_s.size - 1, m)
    if kept.size < 10:
        raise CalibrationError(f"calibration: {time_s.size} samples thin to fewer than 10 at {rate_hz:g} Hz")
    at_sample = 0.5 * (powers[kept] + powers[kept + 1])
    at_sample[0] = powers[1]
    return time_s[kept], at_sample, resistances[kept]


def _pure_phase_samples(problem, log: LoggedTest, margin_s: float, q: np.ndarray) -> np.ndarray:
    """Samples at which the model at the scaled constants ``q`` has every wire in a pure phase, ``margin_s`` away from
    any that is not."""
    from scipy.ndimage import binary_dilation

    from sma_opt.statespace.step import integrate

    block, model = problem.blocks[0], problem.models[0]
    states, _, _ = integrate(block.kernel, block.inputs, log.time, q * problem.scales, block.x0)
    austenite = np.array([model.austenite_fractions(states[:, k]) for k in range(log.time.size)])
    mixed = ((austenite > PURE_PHASE_TOLERANCE) & (austenite < 1.0 - PURE_PHASE_TOLERANCE)).any(axis=1)
    dt = float(np.median(np.diff(log.time)))
    width = int(np.ceil(margin_s / dt))
    if width > 0:
        mixed = binary_dilation(mixed, iterations=width)
    return ~mixed


def cauchy_residuals(r: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Residuals whose sum of squares is the Cauchy loss of ``r``, and their derivative in ``r`` (elementwise).

    ``sign(r) * scale * sqrt(log(1 + (r/scale)**2))``: half its square is scipy's ``loss="cauchy"`` term, but applied
    to chosen residuals only. scipy's ``loss`` applies to every residual, the prior's too; under it a prior term
    that is 26 standard deviations off costs 39 instead of 338, and on polycrystalline opposing wires the fit put
    1.4 to 2.6 ohm into the contact offsets (prior 0.1 ohm) and took 6 to 12 % off both resistivities (prior 2 %)
    to trade them against a 10 % smaller misfit near the transformations.
    """
    z = np.square(r / scale)
    ratio = np.where(z > 1e-12, np.log1p(z) / np.maximum(z, 1e-300), 1.0 - 0.5 * z)  # log(1+z)/z, stable at 0
    root = np.sqrt(ratio)
    return r * root, 1.0 / ((1.0 + z) * root)


def calibrate_observer(params: ParameterSet, system: str, metadata: dict, time_s, powers_W, resistances_ohm, *,
                       prior: dict[str, float] | None = None, offset_prior_ohm: float = DEFAULT_OFFSET_PRIOR_OHM,
                       noise_ohm: float = 0.01, skip_s: float = 0.0, fit_rate_hz: float = FIT_RATE_HZ,
                       pure_margin_s: float | None = PURE_MARGIN_S,
                       drift_prior_ohm_per_s: float = DEFAULT_DRIFT_PRIOR_OHM_PER_S,
                       max_evaluations: int = 60) -> ObserverCalibration:
    """Fit the wire's constants and contact offsets to a power cycling's resistances (MAP; see the module docstring).

    Parameters
    ----------
    params : ParameterSet
        The nominal constants (the prior's centre).
    system : str
        ``single_spring``, ``opposing`` or ``nozzle``.
    metadata : dict
        The lock the cycling started from (``stress_Pa`` or ``lock``, ``initial_state``).
    time_s, powers_W, resistances_ohm : arrays
        The recording: times (s, increasing, uniform), the powers applied over the interval ending at each
        sample (W, one column per wire) and the readings (ohm, one column per wire).
    prior : dict, optional
        Constant name -> prior relative standard deviation (default :data:`DEFAULT_PRIOR`, the
        constants present in ``params``).
    offset_prior_ohm, drift_prior_ohm_per_s : float
        Prior standard deviations of each wire's offset (ohm) and of its linear drift (ohm/s).
    noise_ohm : float
        Standard deviation of a reading (ohm): weighs the data against the prior.
    skip_s : float
        Leading time (s) left out of the misfit (the model still runs through it).
    pure_margin_s : float or None
        Fit only the samples at which the nominal model has every wire in a pure phase (austenite
        fraction within :data:`PURE_PHASE_TOLERANCE` of 0 or 1), at least this long (s) before and
        after any transformation. A real wire transforms over a spread of temperatures that the
        single-crystal model does not have; near its fronts the misfit is the model's structure, not
        the constants, and fitting it biases the levels (measured: every constant of seven pushed to
        the same wrong side on polycrystalline plants). ``None``: every sample. Default
        :data:`PURE_MARGIN_S`.
    """
    from scipy.optimize import least_squares

    from sma_opt.identify.shooting import ShootingProblem

    prior = {k: v for k, v in (prior or DEFAULT_PRIOR).items() if k in params.entries}
    for name, spread in prior.items():
        if not (isinstance(spread, (int, float)) and 0.0 < spread < 1.0):
            raise CalibrationError(f"calibration prior for '{name}' must be a relative standard deviation in (0, 1), "
                                   f"got {spread!r}")
    if not 0.0 < offset_prior_ohm <= 10.0:
        raise CalibrationError(f"offset_prior_ohm must lie in (0, 10] ohm, got {offset_prior_ohm}")
    if not 0.0 < drift_prior_ohm_per_s <= 1.0:
        raise CalibrationError(f"drift_prior_ohm_per_s must lie in (0, 1] ohm/s, got {drift_prior_ohm_per_s}")
    if not 0.0 < noise_ohm <= 1.0:
        raise CalibrationError(f"noise_ohm must lie in (0, 1] ohm, got {noise_ohm}")
    arrays = [np.asarray(time_s, dtype=float)] + [np.atleast_2d(np.asarray(a, dtype=float).T).T
                                                  for a in (powers_W, resistances_ohm)]
    for name, a in zip(("time_s", "powers_W", "resistances_ohm"), arrays):
        if a.shape[0] != arrays[0].size or not np.all(np.isfinite(a)):
            raise CalibrationError(f"calibration: {name} must be finite with one row per sample ({arrays[0].size})")
    t, p, r = _thinned(*arrays, fit_rate_hz)
    log = _calibration_log(system, metadata, t - t[0], p, r)
    channels = [c for c in model_class(system).output_columns if c.startswith("resistance")]
    names = list(prior)
    bounds = {k: (FACTOR_BOUNDS[0] * params[k], FACTOR_BOUNDS[1] * params[k]) for k in names}
    settings = FitSettings(degree=2, noise={c: noise_ohm for c in channels}, fit_initial_state=False, method="shooting")
    problem = ShootingProblem([log], system, params, names, bounds, settings)
    wires = len(channels)
    sigma = np.array([prior[k] for k in names])
    n_q = len(names)
    lower = np.concatenate([np.full(n_q, FACTOR_BOUNDS[0]), np.full(wires, -10.0), np.full(wires, -1.0)])
    upper = np.concatenate([np.full(n_q, FACTOR_BOUNDS[1]), np.full(wires, 10.0), np.full(wires, 1.0)])
    # each wire's reading carries an offset and a linear drift: r_k += (c + d t_k) / noise
    contact = np.hstack([np.tile(np.eye(wires), (log.time.size, 1)),
                         np.kron(log.time[:, None], np.eye(wires))]) / noise_ohm
    contact_prior = np.concatenate([np.full(wires, offset_prior_ohm), np.full(wires, drift_prior_ohm_per_s)])

    def split(v):
        return v[:n_q], v[n_q:]  # factors; offsets (ohm) then drifts (ohm/s)

    def mask(q):
        keep = log.time >= skip_s
        if pure_margin_s is not None:
            keep = keep & _pure_phase_samples(problem, log, pure_margin_s, q)
        if np.count_nonzero(keep) < 10:
            raise CalibrationError(f"calibration of {system}: fewer than 10 samples in pure phases; cycle the power "
                                   "further (to full transformation and back) or lower pure_margin_s")
        return np.repeat(keep, wires)  # residuals are sample by sample, channels fastest

    def misfit(q, c):  # the fitted samples' residuals in noise standard deviations, before the robust loss
        return (problem.residuals(q) + contact @ c)[used]

    def residuals(v):
        q, c = split(v)
        try:
            robust, _ = cauchy_residuals(misfit(q, c), ROBUST_SCALE)
        except StepFailure:
            return np.full(used.sum() + n_q + 2 * wires, np.nan)
        return np.concatenate([robust, (q - 1.0) / sigma, c / contact_prior])

    def jacobian(v):
        q, c = split(v)
        J_data = np.hstack([problem.jacobian(q), contact])[used]
        _, slope = cauchy_residuals(misfit(q, c), ROBUST_SCALE)
        J_prior = np.diag(np.concatenate([1.0 / sigma, 1.0 / contact_prior]))
        return np.vstack([slope[:, None] * J_data, J_prior])

    x = np.concatenate([np.ones(n_q), np.zeros(2 * wires)])
    begin, evaluations = time.perf_counter(), 0
    # pass 1 on the samples the nominal model has in pure phases, pass 2 on those both it and the calibrated model
    # have (a wire with less convection than nominal transforms at lower power, where the nominal model still says
    # pure; a sample only one model calls pure is not trusted)
    used = np.ones(log.time.size * wires, bool)
    for _ in range(PASSES):
        used = used & mask(split(x)[0])
        if not np.all(np.isfinite(residuals(x))):  # residuals() answers NaN where a step fails
            raise CalibrationError(f"calibration of {system}: the model cannot be run through the cycling")
        solution = least_squares(residuals, x, jac=jacobian, bounds=(lower, upper), method="trf",
                                 x_scale="jac", max_nfev=max_evaluations)
        evaluations += int(solution.nfev)
        if solution.status < 0 or not np.all(np.isfinite(solution.fun)):
            raise CalibrationError(f"calibration of {system} did not converge: {solution.message}")
        x = solution.x
    elapsed = time.perf_counter() - begin
    J = jacobian(solution.x)
    covariance = np.linalg.pinv(J.T @ J)
    std = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    q, c = split(solution.x)
    offsets, drifts = c[:wires], c[wires:]
    warnings = []
    if solution.status == 0:
        warnings.append(f"calibration stopped after {solution.nfev} evaluations (max_evaluations)")
    for k, f in zip(names, q):
        if not FACTOR_BOUNDS[0] + 1e-6 < f < FACTOR_BOUNDS[1] - 1e-6:
            warnings.append(f"calibrated factor of {k} at its bound ({f:.3f})")
    unidentified = tuple(k for k, s, p in zip(names, std[:n_q], sigma) if s >= UNIDENTIFIED_SHARE * p)
    warnings += [f"{k} not identified by the recording (posterior standard deviation {s:.3f}, prior {p:.3f}): the "
                 "prior's value" for k, s, p in zip(names, std[:n_q], sigma) if k in unidentified]
    data = misfit(q, c)
    calibrated = params.with_values(source=f"{params.name}, calibrated on a power cycling",
                                    **{k: params[k] * f for k, f in zip(names, q)})
    return ObserverCalibration(calibrated, dict(zip(names, map(float, q))), dict(zip(names, map(float, std[:n_q]))),
                               offsets.copy(), std[n_q:n_q + wires].copy(), drifts.copy(), covariance,
                               float(np.sqrt(np.mean(np.square(data))) * noise_ohm), elapsed, evaluations,
                               warnings, unidentified)


def calibrated_observer(calibration: ObserverCalibration, system: str, metadata: dict, recorder: CalibrationRecorder,
                        estimated: tuple[str, ...] = (), noise: ObserverNoise | None = None,
                        grain_count: int | None = None, carry_drift: bool = False,
                        estimated_from_prior: dict[str, float] | None = None,
                        considered_from_prior: dict[str, float] | None = None) -> ResistanceObserver:
    """A fresh observer on the calibrated constants, started at the lock and run through the recorded cycling.

    ``estimated``: constants (calibrated ones) the observer keeps estimating online, starting from the
    calibration's posterior standard deviation. ``estimated_from_prior``: constants the calibration did not fit
    (name -> prior relative standard deviation, in (0, 1)) the observer estimates too, from their value in the
    calibrated set (e.g. the transformation stress, which the pure-phase fit cannot see; see
    problems/backoff_cause_study.py for what that gave on the opposing pair). ``considered_from_prior``: the same, but
    considered, not estimated (:attr:`ResistanceObserver.considered`: their spread carried in the covariance, their
    values kept). ``grain_count``: the observer's wire law is a polycrystal of this
    many sub-populations on the calibrated constants, their offsets spread as a Flexinol wire's
    (:func:`sma_opt.model.polycrystal.as_polycrystal`); None: the calibration's own law (the fit's, a single crystal
    unless ``params`` was a polycrystal). The fit is the same either way (it reads the pure phases' levels, where the
    laws agree); where a wire rests partly transformed they do not, and the replay ends in another state (measured
    per system in ``mpc.self_calibration.OBSERVER_GRAINS``). ``carry_drift``: the observer estimates each contact's
    drift as a state (:attr:`ResistanceObserver.drift_states`), started at the calibration's drift and its posterior
    standard deviation; otherwise its offsets follow a drift by their random walk alone.
    """
    from sma_opt.model.polycrystal import as_polycrystal, is_polycrystal

    noise = noise or ObserverNoise()
    params = calibration.params
    if grain_count is not None:
        if is_polycrystal(params):
            raise CalibrationError(f"calibrated_observer: the calibration's constants are already a polycrystal "
                                   f"({params.name}); grain_count must be None")
        params = as_polycrystal(params, grain_count)
    considered = dict(considered_from_prior or {})
    both = sorted(set(estimated_from_prior or {}) & set(considered))
    if both:
        raise CalibrationError(f"calibrated_observer: {both} both estimated and considered")
    extra = {**(estimated_from_prior or {}), **considered}
    names = list(calibration.factors)
    for k in estimated:
        if k not in calibration.factors:
            raise CalibrationError(f"estimated constant '{k}' was not calibrated (calibrated: {', '.join(names)})")
    for k, spread in extra.items():
        if k in calibration.factors or k in estimated:
            raise CalibrationError(f"estimated_from_prior / considered_from_prior: '{k}' was calibrated; name it in "
                                   "estimated instead")
        if not (isinstance(spread, (int, float)) and 0.0 < spread < 1.0):
            raise CalibrationError(f"estimated_from_prior / considered_from_prior: the prior of '{k}' must be a "
                                   f"relative standard deviation in (0, 1), got {spread!r}")
    observer = ResistanceObserver(params, system, dict(metadata), recorder.rate_hz, noise=noise,
                                  estimated=tuple(estimated) + tuple(extra), drift_states=carry_drift,
                                  considered=tuple(considered))
    observer.start_factors({**{k: calibration.factor_std[k] for k in estimated}, **extra})
    # the fitted drift's standard deviation floored at the observer's own random walk over a second: the fit assumes
    # a drift constant over the recording, which a real contact's is only roughly
    drift_std = np.maximum(calibration.drift_std_ohm_per_s, noise.drift_ohm_per_s_per_step * np.sqrt(recorder.rate_hz))
    observer.start_contacts(calibration.offsets_ohm, calibration.offset_std_ohm,
                            calibration.drifts_ohm_per_s if carry_drift else None, drift_std if carry_drift else None)
    for readings, powers in zip(recorder.readings, recorder.powers):
        observer.update(readings, powers)
    return observer
