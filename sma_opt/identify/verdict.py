"""A quality verdict on a fit: "good", "questionable" or "poor", with the reasons and their numbers.

An optimiser that reports success only says that it stopped at a stationary point of the cost;
a flat curve through data that transform is one (Ipopt's ``Solve_Succeeded`` on the README's
Flexinol example before issue 15). The verdict looks at what a user needs from a fit:

1. **Does the model reproduce the transformation seen in the data?** Per log and channel, the
   *stroke ratio* is the fitted output's range over the measured range (1 for a fit that moves as
   much as the data, about 0 for a flat fit).
2. **How large is the residual?** The residual RMS relative to the measured range per channel.
3. **Are the constants set by the data?** A constant at (or within
   :data:`BOUND_TOLERANCE` of) one of its bounds is set by the bound; strongly correlated pairs,
   large relative standard errors and an ill-conditioned correlation matrix mean that the data
   determine a combination of constants rather than each one.

Each test compares one number with one of the named thresholds below; the verdict is the worst
grade of any reason ("good" when there is none). Everything here is plain numpy on the arrays a
:class:`~sma_opt.identify.fit.FitResult` carries, so it is unit-testable without a fit.

Channels whose measured range is below :data:`NOISE_FLOOR_RANGES` noise levels carry no visible
transformation (a force channel of a stiff rig, say); they are not judged on stroke or RMS.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Grades, best first.
GRADES = ("good", "questionable", "poor")

#: Stroke ratio (fitted range / measured range) below which a channel's fit is *poor*: the model
#: reproduces less than half of the stroke the data show (a flat fit measures about 0; the README's
#: flat Flexinol fit before issue 15 measured 0.00-0.20). Above ``1 / STROKE_RATIO_POOR`` (twice the
#: measured stroke) is poor too.
STROKE_RATIO_POOR = 0.5
#: Stroke ratio below which (or above whose inverse, 1.25) a fit is *questionable*: a fifth of the
#: stroke missing is visible on any plot and biases the transformation strain by as much.
STROKE_RATIO_QUESTIONABLE = 0.8
#: Residual RMS over the measured range above which a channel's fit is *poor*. For step-like
#: transformation signals, RMS / range is sqrt(fraction of samples on the wrong side of a front):
#: a flat line through a log that is transformed half of the time gives 0.5 (the Flexinol logs'
#: flat fit: 0.42-0.43), a sharp front 10 K off on a 110 K sweep about 0.3. Above this the model
#: misses the transformation temperatures.
RELATIVE_RMS_POOR = 0.30
#: Residual RMS over the measured range above which a fit is *questionable*: about a sharp front
#: 2.5 K off on a 110 K sweep, or a front shape clearly unlike the data's. (The single-crystal
#: model's sharp fronts on the Flexinol polycrystal, whose fronts are tens of kelvin wide,
#: measure 0.09-0.10 with the transformation temperatures, stroke and hysteresis right.)
RELATIVE_RMS_QUESTIONABLE = 0.15
#: A channel whose measured range is below this many noise levels (FitSettings.noise) shows no
#: transformation above the noise and is not judged on stroke or RMS (10: a range of 10 sigma is
#: unmistakable in a few hundred samples; noise alone spans about 6 sigma there).
NOISE_FLOOR_RANGES = 10.0
#: Positive bounds further apart than this ratio are judged on a log scale (:func:`bound_distance`).
LOG_SPAN = 100.0
#: A constant within this fraction of its bound interval from a bound "ended at a bound": its
#: value is set by the bound, not by the data (questionable). Interior-point and trust-region
#: solvers stop within about 1e-8 of an active bound; 1e-4 leaves room for loose tolerances.
BOUND_TOLERANCE = 1e-4
#: |correlation| of a pair of constants above which the pair is questionable: the data determine
#: (nearly) one combination of the two (0.99: the marginal standard error is 7x the conditional).
CORRELATION_QUESTIONABLE = 0.99
#: Relative standard error (stderr / |value|, scaled by the residual, see :func:`judge_fit`)
#: above which a constant is questionable (a quarter of its value: the constant is known to no
#: better than +-50 % at two standard errors).
RELATIVE_STDERR_QUESTIONABLE = 0.25
#: Relative standard error above which a constant is *poor*: its one-sigma interval contains zero,
#: the data do not determine it at all.
RELATIVE_STDERR_POOR = 1.0
#: Condition number of the constants' correlation matrix above which the fit is questionable:
#: some combination of the (standardised) constants is determined 100x better than the
#: constants separately (a single pair at the 0.99 correlation limit gives 199; 1e4 flags
#: combinations of three or more constants that no single pair shows).
CONDITION_QUESTIONABLE = 1e4


@dataclass(frozen=True)
class Reason:
    """One finding of the verdict.

    Attributes
    ----------
    criterion : str
        ``stroke_ratio``, ``relative_rms``, ``at_bound``, ``correlation``, ``relative_stderr`` or
        ``condition``.
    subject : str
        What it is about: ``"<log>: <channel>"``, a constant's name, or ``"<a>, <b>"``.
    value : float
        The measured number (stroke ratio, relative RMS, |correlation|, ...).
    threshold : float
        The threshold it crossed.
    grade : str
        ``"questionable"`` or ``"poor"``.
    message : str
        The finding in words, with its number and threshold.
    """

    criterion: str
    subject: str
    value: float
    threshold: float
    grade: str
    message: str

    def to_dict(self) -> dict:
        return {"criterion": self.criterion, "subject": self.subject, "value": self.value,
                "threshold": self.threshold, "grade": self.grade, "message": self.message}


@dataclass(frozen=True)
class Verdict:
    """The quality of a fit: ``grade`` and the reasons for it.

    Attributes
    ----------
    grade : str
        ``"good"``, ``"questionable"`` or ``"poor"`` (the worst grade of the reasons).
    reasons : tuple of Reason
        Every threshold crossed, worst first.
    stroke_ratio, relative_rms : dict
        Per log and judged channel: fitted range / measured range, and residual RMS / measured
        range (channels below the noise floor are left out).
    residual_scale : float
        ``sqrt(chi^2 / dof)`` of the weighted residuals, at least 1: the factor by which the
        standard errors are scaled for the relative-stderr test (residuals above the stated noise
        mean model error, which the Gauss-Newton standard errors do not include).
    """

    grade: str
    reasons: tuple[Reason, ...] = ()
    stroke_ratio: dict[str, dict[str, float]] = field(default_factory=dict)
    relative_rms: dict[str, dict[str, float]] = field(default_factory=dict)
    residual_scale: float = 1.0

    def describe(self) -> str:
        """One line: ``"good fit"`` or ``"<grade> fit: <reasons>"``."""
        if not self.reasons:
            return "good fit"
        return f"{self.grade} fit: " + "; ".join(r.message for r in self.reasons)

    def to_dict(self) -> dict:
        return {"grade": self.grade, "reasons": [r.to_dict() for r in self.reasons],
                "stroke_ratio": self.stroke_ratio, "relative_rms": self.relative_rms,
                "residual_scale": self.residual_scale,
                "thresholds": {name: value for name, value in THRESHOLDS.items()}}


#: The thresholds by name (written into every verdict's JSON).
THRESHOLDS = {"stroke_ratio_poor": STROKE_RATIO_POOR, "stroke_ratio_questionable": STROKE_RATIO_QUESTIONABLE,
              "relative_rms_poor": RELATIVE_RMS_POOR, "relative_rms_questionable": RELATIVE_RMS_QUESTIONABLE,
              "noise_floor_ranges": NOISE_FLOOR_RANGES, "bound_tolerance": BOUND_TOLERANCE,
              "correlation_questionable": CORRELATION_QUESTIONABLE,
              "relative_stderr_questionable": RELATIVE_STDERR_QUESTIONABLE,
              "relative_stderr_poor": RELATIVE_STDERR_POOR, "condition_questionable": CONDITION_QUESTIONABLE}


def _channel_reasons(subject: str, channel: str, ratio: float, relative: float) -> list[Reason]:
    reasons = []
    low, high = min(ratio, 1.0), max(ratio, 1.0)
    if low < STROKE_RATIO_POOR or high > 1.0 / STROKE_RATIO_POOR:
        grade, threshold = "poor", STROKE_RATIO_POOR if low < STROKE_RATIO_POOR else 1.0 / STROKE_RATIO_POOR
    elif low < STROKE_RATIO_QUESTIONABLE or high > 1.0 / STROKE_RATIO_QUESTIONABLE:
        grade = "questionable"
        threshold = STROKE_RATIO_QUESTIONABLE if low < STROKE_RATIO_QUESTIONABLE else 1.0 / STROKE_RATIO_QUESTIONABLE
    else:
        grade = ""
    if grade:
        side = "below" if ratio < 1.0 else "above"
        reasons.append(Reason("stroke_ratio", subject, ratio, threshold, grade,
                              f"{subject}: the model reproduces {100 * ratio:.0f} % of the measured {channel} range "
                              f"(stroke ratio {ratio:.3g}, {grade} {side} {threshold:.3g})"))
    for limit, grade in ((RELATIVE_RMS_POOR, "poor"), (RELATIVE_RMS_QUESTIONABLE, "questionable")):
        if relative > limit:
            reasons.append(Reason("relative_rms", subject, relative, limit, grade,
                                  f"{subject}: the residual RMS is {100 * relative:.1f} % of the measured {channel} "
                                  f"range ({grade} above {100 * limit:.0f} %)"))
            break
    return reasons


def judge_fit(signals: dict[str, dict[str, np.ndarray]], noise: dict[str, float], names: list[str],
              values: dict[str, float], stderr: dict[str, float], correlation: np.ndarray,
              lower: np.ndarray, upper: np.ndarray) -> Verdict:
    """The verdict on a fit from its signals, constants, standard errors and bounds.

    Parameters
    ----------
    signals : dict
        Per log, ``measured_<channel>`` and ``fitted_<channel>`` arrays (SI), as in
        :attr:`FitResult.signals`.
    noise : dict
        Noise level (standard deviation, SI) per channel; a channel not named counts as 1.
    names : list of str
        The fitted constants, in the order of ``correlation``, ``lower`` and ``upper``.
    values, stderr : dict
        Fitted value and Gauss-Newton standard error per constant (SI).
    correlation : ndarray
        ``(n, n)`` correlation matrix of the constants.
    lower, upper : ndarray
        Each constant's bounds in the fit (SI).

    Returns
    -------
    Verdict
        The relative-stderr test scales each standard error by ``residual_scale``
        (``sqrt(chi^2 / (samples - constants))`` of the residuals weighted by ``noise``, at least
        1), so a fit whose residuals are model error, not noise, is not credited with the
        precision the stated noise alone would give.
    """
    reasons: list[Reason] = []
    strokes: dict[str, dict[str, float]] = {}
    relatives: dict[str, dict[str, float]] = {}
    chi2, count = 0.0, 0
    for log, data in signals.items():
        for key in data:
            if not key.startswith("measured_"):
                continue
            channel = key[len("measured_"):]
            measured = np.asarray(data[key], dtype=float)
            fitted = np.asarray(data[f"fitted_{channel}"], dtype=float)
            sigma = float(noise.get(channel, 1.0))
            residual = fitted - measured
            chi2 += float(np.sum((residual / sigma) ** 2))
            count += residual.size
            span = float(np.ptp(measured)) if measured.size else 0.0
            if not span > NOISE_FLOOR_RANGES * sigma:
                continue
            ratio = float(np.ptp(fitted)) / span
            relative = float(np.sqrt(np.mean(residual ** 2))) / span
            strokes.setdefault(log, {})[channel] = ratio
            relatives.setdefault(log, {})[channel] = relative
            reasons += _channel_reasons(f"{log}: {channel}", channel, ratio, relative)
    dof = max(count - len(names), 1)
    scale = float(np.sqrt(max(chi2 / dof, 1.0))) if count else 1.0
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    for i, name in enumerate(names):
        value, lo, hi = values[name], lower[i], upper[i]
        for bound, side in ((lo, "lower"), (hi, "upper")):
            distance = bound_distance(value, bound, lo, hi)
            if distance <= BOUND_TOLERANCE:
                reasons.append(Reason("at_bound", name, distance, BOUND_TOLERANCE, "questionable",
                                      f"'{name}' ended at its {side} bound {bound:.4g} (within {distance:.1e} of the "
                                      f"bound interval, questionable below {BOUND_TOLERANCE:g}): the bound sets it, "
                                      "not the data"))
        error = stderr[name] * scale
        relative = error / abs(value) if value != 0 else np.inf
        if not np.isfinite(relative):
            relative = np.inf
        for limit, grade in ((RELATIVE_STDERR_POOR, "poor"), (RELATIVE_STDERR_QUESTIONABLE, "questionable")):
            if relative > limit:
                scaled = f", stderr scaled x{scale:.3g} by the residual" if scale > 1.0 else ""
                reasons.append(Reason("relative_stderr", name, float(relative), limit, grade,
                                      f"'{name}' has a relative standard error of {relative:.3g}{scaled} ({grade} above "
                                      f"{limit:g})"))
                break
    correlation = np.asarray(correlation, dtype=float)
    n = len(names)
    for i in range(n):
        for j in range(i + 1, n):
            r = correlation[i, j]
            if not np.isfinite(r) or abs(r) > CORRELATION_QUESTIONABLE:
                reasons.append(Reason("correlation", f"{names[i]}, {names[j]}", float(abs(r)), CORRELATION_QUESTIONABLE,
                                      "questionable", f"'{names[i]}' and '{names[j]}' are correlated {r:+.4f} "
                                      f"(questionable above {CORRELATION_QUESTIONABLE:g}): the data determine a "
                                      "combination of the two"))
    if n >= 2:
        condition = _condition(correlation)
        if condition > CONDITION_QUESTIONABLE:
            reasons.append(Reason("condition", ", ".join(names), condition, CONDITION_QUESTIONABLE, "questionable",
                                  f"the constants' correlation matrix has condition number {condition:.3g} "
                                  f"(questionable above {CONDITION_QUESTIONABLE:g}): some combination of them is "
                                  "poorly determined"))
    reasons.sort(key=lambda r: -GRADES.index(r.grade))
    grade = max((r.grade for r in reasons), key=GRADES.index, default="good")
    return Verdict(grade, tuple(reasons), strokes, relatives, scale)


def _condition(correlation: np.ndarray) -> float:
    """Condition number of a symmetric correlation matrix (inf if singular or not finite)."""
    if not np.all(np.isfinite(correlation)):
        return float("inf")
    eigenvalues = np.linalg.eigvalsh(0.5 * (correlation + correlation.T))
    smallest, largest = float(eigenvalues[0]), float(eigenvalues[-1])
    return largest / smallest if smallest > 0 else float("inf")


def bound_distance(value: float, bound: float, lower: float, upper: float) -> float:
    """How far ``value`` is from ``bound`` as a fraction of the bound interval ``[lower, upper]``.

    Linear, except for a positive interval spanning more than :data:`LOG_SPAN` (an activation volume
    bounded by 1e-26 and 1e-20 m^3, say), where the fraction is of the logarithms: there 4.7e-25 is a
    fifth of the way up, not 4.6e-5 of the interval. ``inf`` when the interval is empty or unbounded.
    """
    if lower > 0 and upper / lower > LOG_SPAN and value > 0:
        return abs(np.log(value / bound)) / np.log(upper / lower)
    span = upper - lower
    return abs(value - bound) / span if 0 < span < np.inf else np.inf


def attach_verdict(result, noise: dict[str, float], lower: np.ndarray, upper: np.ndarray):
    """``result`` (a FitResult) with its :class:`Verdict` (``lower``/``upper``: the constants' bounds, SI)."""
    from dataclasses import replace

    verdict = judge_fit(result.signals, noise, result.names, result.values, result.stderr, result.correlation,
                        lower, upper)
    return replace(result, verdict=verdict)
