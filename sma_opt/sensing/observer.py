"""A model-based observer: extended Kalman filter on the wire model, fed with powers and resistances.

The state is the model's (``x+, x-, T`` per wire) plus one slowly drifting resistance offset per
wire (the contact and lead resistance of eq. 1.31). Prediction is one Radau IIA step of the
model over the control interval at the power just applied (the same compiled kernel and damped
Newton as the shooting fit, :class:`sma_opt.statespace.step.StepKernel`), its state Jacobian
from the implicit-function theorem; the update uses the measured resistances. The observer
reports its own uncertainty: the standard deviation of the displacement estimate from the
covariance.

Models: any locked model of :mod:`sma_opt.statespace.locked` with resistance outputs (``single_spring``,
``opposing``, ``nozzle``), locked as its metadata says (``stress_Pa`` or ``lock``, ``initial_state``).
The position estimated is the model's ``position_columns``: the displacement from the lock (m),
or for the nozzle the tip position ``[x, y]`` (m) in the nozzle frame.

How good the model must be (single SMA-spring at 1 Hz, measurement error RMS; the linear mapping
gives 27 um): with the plant's own constants 1.6 um; with h off by +-10 % or sigma_AL by +10 %,
3-9 um; with eps_T off by 10 %, 51 um; with the martensite resistivity off by only 2 %, 100 um.
The filter reads phase from the resistance level, so the resistivities must be identified
(``sma-opt fit``), not taken from a table; a constant contact resistance is taken up by the
offsets (and by :meth:`ResistanceObserver.zero` at a known state), a resistivity error is not.

Joint estimation (``estimated``): constants named there become states of the filter, as scale
factors on their nominal values (1 at the start, prior standard deviation
:attr:`ObserverNoise.parameter_relative`, a slow random walk of
:attr:`ObserverNoise.parameter_relative_per_step`). The prediction's Jacobian in them follows from
the same implicit-function theorem (the step's ``dg/dtheta``), the measurement's from the outputs'
``dy/dtheta``. With the resistivities estimated, a calibration run (:mod:`sma_opt.sensing.adaptive`)
that takes the wire through both phases pins the resistance span the position is read from.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.linalg.lapack import dgesv

from sma_opt.parameters import ParameterSet, ParameterView
from sma_opt.statespace.locked import model_class
from sma_opt.statespace.radau import RadauProblem, step_parameters
from sma_opt.statespace.step import StepFailure, StepKernel


#: The range an estimated constant's scale factor is held in (a wild innovation must not make the model infinite).
FACTOR_RANGE = (0.5, 2.0)
#: Exact repeats of a reading beyond which it counts as stuck (20 ms at 400 Hz).
STUCK_SAMPLES = 8
#: Measurement noise (ohm) of :meth:`ResistanceObserver.zero`'s reading at a known state with estimated constants.
ZERO_NOISE_OHM = 1e-4
#: Time constant (s) of the running mean of the normalised innovation squared (:attr:`ResistanceObserver.consistency`).
CONSISTENCY_WINDOW_S = 1.0
#: Running mean of the normalised innovation squared per channel above which the filter calls itself inconsistent
#: (a consistent filter averages 1; its assumed 0.02 ohm reading noise is loose against a rig's 0.01 ohm, so about
#: 0.3 to 0.7 on the benchmark's wires). Measured on the opposing pair's self-calibrated observer, test wires 0-5
#: and 8 of seed 2, over the last 10 s of the calibration's replay: 0.4 to 1.5 on the wires it reads within
#: 0.03 mm; 5.6 on wires 2 and 8, which it reads 0.17 mm off (their room-temperature state lost after the hot hold).
INCONSISTENT_NIS = 3.0


@dataclass
class ObserverNoise:
    """Standard deviations (SI): process noise per control step and measurement noise.

    The resistance offsets are kept tight (0.02 ohm at the start, 2e-5 ohm per step, about 1 mohm
    per second at 400 Hz): a change of phase and a change of offset look alike in one resistance,
    and with loose offsets the filter explains transformation by drift (measured on the opposing
    pair: 0.13 mm error with 0.2 ohm / 2e-4 ohm, 0.004 mm with these).

    ``initial_drift_ohm_per_s`` and ``drift_ohm_per_s_per_step`` (ohm/s) are the prior of each contact's drift rate
    and its random walk per step, used only with :attr:`ResistanceObserver.drift_states` (the walk: about 0.04
    mohm/s per second at 400 Hz).
    """

    fraction_per_step: float = 2e-3
    temperature_K_per_step: float = 0.2
    offset_ohm_per_step: float = 2e-5
    resistance_ohm: float = 0.02
    initial_fraction: float = 0.3
    initial_temperature_K: float = 20.0
    initial_offset_ohm: float = 0.02
    parameter_relative: float = 0.03
    parameter_relative_per_step: float = 1e-5
    initial_drift_ohm_per_s: float = 1e-3
    drift_ohm_per_s_per_step: float = 2e-6

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (isinstance(value, (int, float)) and 0.0 < value < 1e3):
                raise ValueError(f"ObserverNoise.{name} must be a positive number below 1000 (SI), got {value!r}")


@dataclass
class ResistanceObserver:
    """EKF on a locked fit model; call it with the measured resistances and the powers just applied.

    Parameters
    ----------
    params : ParameterSet
        The observer's model constants (may differ from the plant's).
    system : str
        Fit model name (``single_spring``, ``opposing`` or ``nozzle``).
    metadata : dict
        The lock (``stress_Pa`` or ``lock``, and ``initial_state``), as for fitting.
    rate_hz : float
        Control rate.
    initial_state : array, optional
        The guess to start from (default: the lock state); the offsets start at zero.
    estimated : tuple of str
        Constants estimated jointly with the state (keys of ``params``, e.g.
        ``("resistivity_austenite", "resistivity_martensite")``), as scale factors on their values
        in ``params``; empty (default): the constants are trusted as given.
    considered : tuple of str
        Names among ``estimated`` that are *considered*, not estimated (a Schmidt-Kalman filter): their factors stay
        at their start values (the gain's rows for them are zero, and they take no random walk), but their
        covariance with the state is carried, so the state's standard deviations include what their uncertainty
        (:meth:`start_factors`) does to it. For constants a recording cannot identify but that move the state the
        model predicts (the transformation stress, the latent heat).
    drift_states : bool
        Each wire's offset drifts at a rate that is itself a state (ohm/s, after the offsets; prior
        :attr:`ObserverNoise.initial_drift_ohm_per_s`, a random walk of
        :attr:`ObserverNoise.drift_ohm_per_s_per_step`): a contact whose resistance creeps one way is followed
        at its rate instead of lagging behind the offsets' random walk. Default False: offsets only.
    """

    params: ParameterSet
    system: str
    metadata: dict
    rate_hz: float
    initial_state: np.ndarray | None = None
    noise: ObserverNoise = field(default_factory=ObserverNoise)
    estimated: tuple[str, ...] = ()
    drift_states: bool = False
    considered: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"ResistanceObserver.rate_hz must be positive, got {self.rate_hz}")
        self.estimated = tuple(self.estimated)
        self.considered = tuple(self.considered)
        outside = [k for k in self.considered if k not in self.estimated]
        if outside:
            raise ValueError(f"ResistanceObserver.considered: {outside} are not among the estimated constants "
                             f"({', '.join(self.estimated) or 'none'})")
        for name in self.estimated:
            if name not in self.params.entries:
                raise ValueError(f"ResistanceObserver.estimated: '{name}' is not a constant of parameter set "
                                 f"'{self.params.name}'")
        if len(set(self.estimated)) != len(self.estimated):
            raise ValueError(f"ResistanceObserver.estimated names a constant twice: {self.estimated}")
        theta = ca.SX.sym("theta", len(self.estimated))
        constants = (ParameterView(self.params, {k: theta[i] * self.params[k] for i, k in enumerate(self.estimated)})
                     if self.estimated else self.params)
        model = model_class(self.system)(constants, None, dict(self.metadata))
        problem = RadauProblem(model, theta, 2)
        self._kernel = StepKernel(problem)
        self._ns, self._nu, self._nq = problem.ns, problem.nu, len(self.estimated)
        self._state_names = tuple(model.state_names)
        hot = np.array([name.startswith("temperature") for name in self._state_names])
        self._state_range = (np.where(hot, 150.0, 0.0), np.where(hot, 1500.0, 1.0))  # K or fraction, per state
        self._resistance_rows = [i for i, c in enumerate(problem.channels) if c.startswith("resistance")]
        self._position_rows = [problem.channels.index(c) for c in model.position_columns]
        self._wires = w = len(self._resistance_rows)
        nd = w if self.drift_states else 0
        first = self._ns + self._nq
        self._offsets, self._drifts = slice(first, first + w), slice(first + w, first + w + nd)
        x0 = np.asarray(self.initial_state if self.initial_state is not None else model.initial_guess(None), dtype=float)
        self.x = np.concatenate([x0, np.ones(self._nq), np.zeros(w + nd)])
        self._origin = self._outputs(model.initial_guess(None), np.zeros(self._nu))[0][self._position_rows]
        n = first + w + nd
        spread = np.where(hot, self.noise.initial_temperature_K, self.noise.initial_fraction)
        self.P = np.diag(np.concatenate([np.square(spread), np.full(self._nq, self.noise.parameter_relative ** 2),
                                         np.full(w, self.noise.initial_offset_ohm ** 2),
                                         np.full(nd, self.noise.initial_drift_ohm_per_s ** 2)]))
        step_noise = np.where(hot, self.noise.temperature_K_per_step, self.noise.fraction_per_step)
        walk = np.array([0.0 if k in self.considered else self.noise.parameter_relative_per_step ** 2
                         for k in self.estimated])
        self._considered_rows = np.array([self._ns + i for i, k in enumerate(self.estimated) if k in self.considered],
                                         dtype=int)
        self.Q = np.diag(np.concatenate([np.square(step_noise), walk,
                                         np.full(w, self.noise.offset_ohm_per_step ** 2),
                                         np.full(nd, self.noise.drift_ohm_per_s_per_step ** 2)]))
        # the contacts' part of every prediction's Jacobian: each offset moves by its drift over a step
        self._contacts_F = np.eye(n)
        self._contacts_F[self._offsets, self._drifts] = np.eye(w, nd) / self.rate_hz
        self.R = np.eye(self._wires) * self.noise.resistance_ohm ** 2
        self._n = n
        self._z = np.tile(x0, problem.degree)
        self._last_step = None  # (stages, parameters, their sensitivities) of the last step: the next step's guess
        self.dropouts, self.status = 0, "ok"
        self._previous_readings, self._repeats = None, 0  # the stuck-reading check's memory
        self.consistency = 1.0  # running mean of the normalised innovation squared per channel (see update)

    @property
    def factors(self) -> dict[str, float]:
        """The estimated constants' current scale factors on their values in :attr:`params` (1: as given)."""
        return {k: float(v) for k, v in zip(self.estimated, self.x[self._ns:self._ns + self._nq])}

    @property
    def factor_std(self) -> dict[str, float]:
        """Standard deviation of each scale factor, from the covariance."""
        sl = slice(self._ns, self._ns + self._nq)
        return {k: float(np.sqrt(max(v, 0.0))) for k, v in zip(self.estimated, np.diag(self.P)[sl])}

    @property
    def offsets_ohm(self) -> np.ndarray:
        """The current contact-resistance offset estimate per wire (ohm)."""
        return self.x[self._offsets].copy()

    @property
    def drifts_ohm_per_s(self) -> np.ndarray:
        """The current drift estimate of each wire's offset (ohm/s); empty without :attr:`drift_states`."""
        return self.x[self._drifts].copy()

    def adapted_parameters(self) -> ParameterSet:
        """:attr:`params` with the estimated constants at their current estimates (for a controller's model)."""
        if not self.estimated:
            return self.params
        return self.params.with_values(source=f"{self.params.name}, adapted by the observer",
                                       **{k: self.params[k] * f for k, f in self.factors.items()})

    def _theta(self) -> np.ndarray:
        return self.x[self._ns:self._ns + self._nq]

    def _outputs(self, state: np.ndarray, powers: np.ndarray):
        y, dy_dx, dy_dq = self._kernel.buffered_outputs(state, powers, self._theta())  # buffers: copied here
        return y.ravel().copy(), np.hstack([dy_dx, dy_dq.reshape(y.size, self._nq)])

    def _jacobian(self, rows: list[int], dy_dxq: np.ndarray, offsets: bool) -> np.ndarray:
        """Measurement Jacobian of the output ``rows`` in the whole filter state (offsets added to resistances)."""
        H = np.zeros((len(rows), self._n))
        H[:, : self._ns + self._nq] = dy_dxq[rows]
        if offsets:
            H[:, self._offsets] = np.eye(self._wires)
        return H

    def _predict(self, powers: np.ndarray) -> None:
        ns, nq = self._ns, self._nq
        state = self.x[:ns]
        p = step_parameters(state, powers, powers, 1.0 / self.rate_hz, self._theta())
        shifted = self._z + np.tile(state - self._z[-ns:], self._kernel.degree)
        guesses = [shifted, np.tile(state, self._kernel.degree)]
        if self._last_step is not None:  # first order in the change of start state, powers and constants
            z_last, p_last, dz_dp_last = self._last_step
            guesses.insert(0, z_last + dz_dp_last @ (p - p_last))
        try:
            z, J = self._kernel.solve(guesses, p)
            # LAPACK directly: numpy.linalg.solve's checks cost several times these small solves (the per-sample
            # budget)
            _, _, dz_dp, info = dgesv(J, -self._kernel.sensitivity(z, p))
            if info != 0:
                raise StepFailure("singular collocation Jacobian")
        except StepFailure:  # keep the model's state, widen the uncertainty
            self._last_step = None
            self._advance_contacts(self._contacts_F)
            return
        self._last_step = (z, p, dz_dp)
        F = self._contacts_F.copy()
        F[:ns, :ns] = dz_dp[-ns:, :ns]  # p = (start state, powers at both ends, step, constants)
        F[:ns, ns:ns + nq] = dz_dp[-ns:, p.size - nq:]
        self._z = z
        self.x = np.concatenate([z[-ns:], self.x[ns:]])
        self._advance_contacts(F)
        self.transition = F  # the last prediction's Jacobian in the filter state (kept for inspection)

    def start_factors(self, std: dict[str, float]) -> None:
        """Set the standard deviation of estimated constants' scale factors (name -> deviation; names of
        :attr:`estimated`) in the covariance, each factor's variance on the diagonal."""
        unknown = sorted(set(std) - set(self.estimated))
        if unknown:
            raise ValueError(f"ResistanceObserver.start_factors: {unknown} are not estimated (estimated: "
                             f"{', '.join(self.estimated) or 'none'})")
        for name, value in std.items():
            i = self._ns + self.estimated.index(name)
            self.P[i, i] = value ** 2

    def start_contacts(self, offsets_ohm, offset_std_ohm, drifts_ohm_per_s=None, drift_std_ohm_per_s=None) -> None:
        """Start each wire's contact offset (ohm) and, with :attr:`drift_states`, its drift (ohm/s) at the given
        values with the given standard deviations (their correlations with the rest of the state dropped)."""
        blocks = [(self._offsets, offsets_ohm, offset_std_ohm, "offsets")]
        if self.drift_states:
            if drifts_ohm_per_s is None or drift_std_ohm_per_s is None:
                raise ValueError("ResistanceObserver.start_contacts: drift_states needs drifts_ohm_per_s and "
                                 "drift_std_ohm_per_s")
            blocks.append((self._drifts, drifts_ohm_per_s, drift_std_ohm_per_s, "drifts"))
        for where, values, std, name in blocks:
            values, std = np.asarray(values, dtype=float).ravel(), np.asarray(std, dtype=float).ravel()
            if values.shape != (self._wires,) or std.shape != (self._wires,) or not (
                    np.all(np.isfinite(values)) and np.all(np.isfinite(std)) and np.all(std > 0)):
                raise ValueError(f"ResistanceObserver.start_contacts: {name} and their standard deviations must be "
                                 f"{self._wires} finite value(s) each, the deviations positive; got {values}, {std}")
            self.x[where] = values
            self.P[where, :] = 0.0
            self.P[:, where] = 0.0
            self.P[where, where] = np.diag(std ** 2)

    def _advance_contacts(self, F: np.ndarray) -> None:
        """The offsets moved by their drifts over a step (with :attr:`drift_states`), and the covariance through the
        prediction's Jacobian ``F``."""
        if self.drift_states:
            self.x[self._offsets] += self.x[self._drifts] / self.rate_hz
        self.P = F @ self.P @ F.T + self.Q

    def update(self, resistances, powers) -> None:
        """One control step: predict over the interval at ``powers`` (W), correct with ``resistances`` (ohm).

        A reading that is not finite, or that repeats exactly for more than :data:`STUCK_SAMPLES` samples (a stuck
        ADC; noise makes exact repeats rare), is a dropout: the step predicts only (the uncertainty grows), and
        :attr:`dropouts` counts it and :attr:`status` says so.

        Each corrected reading updates :attr:`consistency`, the running mean (time constant
        :data:`CONSISTENCY_WINDOW_S`) of the normalised innovation squared per channel; while it is above
        :data:`INCONSISTENT_NIS` the filter is not :attr:`consistent` and :attr:`status` says so: the readings are
        no longer what its model and covariance expect (a lost state, a contact jump).
        """
        powers = np.atleast_1d(np.asarray(powers, dtype=float))
        self._predict(powers)
        readings = np.atleast_1d(np.asarray(resistances, dtype=float))
        if self._dropout(readings):
            self._last_powers = powers
            return
        y, dy_dxq = self._outputs(self.x[: self._ns], powers)
        predicted = y[self._resistance_rows] + self.offsets_ohm
        H = self._jacobian(self._resistance_rows, dy_dxq, offsets=True)
        nis = self._correct(readings - predicted, H, self.R)
        self._last_powers = powers
        weight = min(1.0, 1.0 / (CONSISTENCY_WINDOW_S * self.rate_hz))
        self.consistency += weight * (nis - self.consistency)
        if self.consistency > INCONSISTENT_NIS:
            self.status = (f"inconsistent: the readings' normalised innovation averages {self.consistency:.1f} over "
                           f"{CONSISTENCY_WINDOW_S:g} s (a consistent filter: about 1, at most {INCONSISTENT_NIS:g}); "
                           "the estimate may have lost the wire's state")

    @property
    def consistent(self) -> bool:
        """Whether the running mean of the normalised innovation squared (:attr:`consistency`, per channel, over
        about :data:`CONSISTENCY_WINDOW_S`) is at most :data:`INCONSISTENT_NIS`."""
        return self.consistency <= INCONSISTENT_NIS

    def _dropout(self, readings: np.ndarray) -> bool:
        """Whether ``readings`` are a dropout (see :meth:`update`); keeps :attr:`dropouts` and :attr:`status`."""
        previous = self._previous_readings
        repeats = self._repeats + 1 if previous is not None and np.array_equal(readings, previous) else 0
        self._previous_readings, self._repeats = readings.copy(), repeats
        if readings.shape != (self._wires,) or not np.all(np.isfinite(readings)):
            why = f"reading {readings.tolist()} is not {self._wires} finite resistance(s)"
        elif repeats > STUCK_SAMPLES:
            why = f"reading stuck at {readings.tolist()} for {repeats + 1} samples"
        else:
            self.status = "ok"
            return False
        self.dropouts += 1
        self.status = f"dropout: {why}; predicting on the model alone"
        return True

    def predict(self, powers) -> None:
        """A step of the model alone at ``powers`` (W): no measurement (the uncertainty grows)."""
        powers = np.atleast_1d(np.asarray(powers, dtype=float))
        self._predict(powers)
        self._last_powers = powers

    def _correct(self, innovation: np.ndarray, H: np.ndarray, R: np.ndarray) -> float:
        """The Kalman update with measurement Jacobian ``H`` and noise covariance ``R`` (Joseph form); returns the
        normalised innovation squared per channel, ``innovation' S^-1 innovation / m``."""
        HP = H @ self.P
        S = HP @ H.T + R
        _, _, solved, info = dgesv(S, np.column_stack([HP, innovation]))  # one factorisation for both
        if info != 0:  # a singular innovation covariance (R is positive: not on finite inputs)
            raise FloatingPointError("ResistanceObserver: singular innovation covariance")
        K = solved[:, : HP.shape[1]].T
        if self._considered_rows.size:
            K[self._considered_rows] = 0.0  # considered constants: carried in P, never updated (Joseph form holds)
        self.x = self.x + K @ innovation
        # keep fractions in [0, 1] (the estimate, not the model, may overshoot) and temperature physical
        lo, hi = self._state_range
        np.clip(self.x[: self._ns], lo, hi, out=self.x[: self._ns])
        q = self.x[self._ns:self._ns + self._nq]
        np.clip(q, FACTOR_RANGE[0], FACTOR_RANGE[1], out=q)  # keeps the model finite on a wild innovation
        I_KH = np.eye(self._n) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T  # stays symmetric positive
        return float(innovation @ solved[:, -1]) / innovation.size

    def _position(self, values: np.ndarray):
        return float(values[0]) if values.size == 1 else values

    def displacement(self):
        """Estimated position (m) from the lock: the displacement in the eq. 2.43 frame, or the nozzle's tip [x, y]."""
        y, _ = self._outputs(self.x[: self._ns], getattr(self, "_last_powers", np.zeros(self._nu)))
        return self._position(y[self._position_rows] - self._origin)

    def displacement_std(self):
        """Standard deviation (m) of each position estimate, from the covariance."""
        _, dy_dxq = self._outputs(self.x[: self._ns], getattr(self, "_last_powers", np.zeros(self._nu)))
        H = self._jacobian(self._position_rows, dy_dxq, offsets=False)
        return self._position(np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", H, self.P, H), 0.0)))

    def zero(self, resistances) -> None:
        """Set the resistance offsets so the model reads ``resistances`` (ohm) at the current state.

        For a known state (the locked pretreatment state): it takes up the contact and lead
        resistance and, to first order, an error of the model's resistivities. With estimated
        constants the reading is one equation in the offsets and the constants together: it is
        applied as a Kalman update at the known state (state uncertainty set aside, measurement
        noise :data:`ZERO_NOISE_OHM`), which keeps the two correlated instead of charging the
        whole difference to the offsets.
        """
        readings = np.atleast_1d(np.asarray(resistances, dtype=float))
        y, dy_dxq = self._outputs(self.x[: self._ns], np.zeros(self._nu))
        if not self._nq:
            self.x[self._offsets] = readings - y[self._resistance_rows]
            return
        ns = self._ns
        state_block = self.P[:ns, :ns].copy()
        self.P[:ns, :] = 0.0
        self.P[:, :ns] = 0.0
        H = self._jacobian(self._resistance_rows, dy_dxq, offsets=True)
        self._correct(readings - y[self._resistance_rows] - self.offsets_ohm, H, np.eye(self._wires) * ZERO_NOISE_OHM ** 2)
        self.P[:ns, :ns] = state_block

    def state_for(self, state_names: tuple[str, ...]) -> np.ndarray:
        """The state estimate in the layout of a model whose states are ``state_names``: the estimate itself when they
        are the observer's, else a polycrystal's collapsed to the single crystal's (each wire's ``x+`` and ``x-`` the
        mean over its sub-populations, whose weights are equal; the temperature its own). For a controller on the
        single crystal fed by a polycrystalline observer: the collapsed state has the same phase content, so the same
        transformation strain and resistance to first order; what it loses is which sub-populations hold it."""
        names = tuple(state_names)
        if names == self._state_names:
            return self.x[: self._ns]
        cached = getattr(self, "_collapse", None)
        if cached is None or cached[0] != names:
            import re

            plain = [re.sub(r"_g\d+(?=_|$)", "", n) for n in self._state_names]
            A = np.zeros((len(names), self._ns))
            for i, name in enumerate(names):
                rows = [j for j, n in enumerate(plain) if n == name]
                if not rows:
                    raise ValueError(f"ResistanceObserver.state_for: state '{name}' is not the observer's "
                                     f"({', '.join(self._state_names)}) nor a mean of its sub-populations")
                A[i, rows] = 1.0 / len(rows)
            self._collapse = cached = (names, A)
        return cached[1] @ self.x[: self._ns]

    def clone(self) -> "ResistanceObserver":
        """An independent copy of the filter's state (estimate, covariance) sharing the compiled model."""
        import copy

        twin = copy.copy(self)
        twin.x, twin.P, twin._z = self.x.copy(), self.P.copy(), self._z.copy()
        return twin

    def __call__(self, resistances, powers):
        """The harness's estimator: update, then the position (m)."""
        self.update(resistances, powers)
        return self.displacement()


@dataclass
class MappedPositionObserver(ResistanceObserver):
    """The same EKF with a resistance mapping's position as its only measurement.

    For model-based control on the dissertation's sensor alone: the model state the MPC needs is
    predicted from the powers and corrected by the mapped position (``position_sensor(resistances,
    powers) -> position``, e.g. a :class:`~sma_opt.sensing.mapping.LinearMapping` wrapped for the
    harness), trusted to ``position_noise_m`` (its hysteresis error, tens of um). Until a sensor is
    given (during the calibration that makes the mapping), it runs on the model alone.
    """

    position_sensor: object = None
    position_noise_m: float = 3e-5

    def update(self, resistances, powers) -> None:
        powers = np.atleast_1d(np.asarray(powers, dtype=float))
        self._predict(powers)
        self._last_powers = powers
        if self.position_sensor is None:
            return
        measured = np.atleast_1d(np.asarray(self.position_sensor(resistances, powers), dtype=float))
        y, dy_dxq = self._outputs(self.x[: self._ns], powers)
        H = self._jacobian(self._position_rows, dy_dxq, offsets=False)
        R = np.eye(len(self._position_rows)) * self.position_noise_m ** 2
        self._correct(measured - (y[self._position_rows] - self._origin), H, R)
