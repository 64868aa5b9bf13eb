r"""Online estimation inside a shift: the oncoming clutch's friction gain and the engine-torque estimate's error.

A TCU measures the turbine (input) speed and the gearbox output speed, knows the capacities it
commands and is told an engine torque :math:`\hat T_e` by the engine controller; it has no torque
sensor.  Two numbers decide how well a planned shift is executed and are not measured:

* :math:`\beta`, the true engine torque per unit of the told one, :math:`T_e = \beta\,\hat T_e`
  (the engine map's error, 10-20 % on a real car);
* :math:`\mu`, the oncoming clutch's friction gain, :math:`T_1 = \mu\,c_1` for the commanded
  (nominal-coefficient) capacity :math:`c_1` of a slipping clutch (pack spread, temperature,
  wear: +-20 %).

:class:`FrictionTorqueEstimator` estimates :math:`\theta = (\beta, \mu)` with a Kalman filter on
random-walk parameters (recursive least squares with a process noise instead of a forgetting
factor) from the speed-phase and old-gear models of the shift, written in integral form over
windows of :math:`n` samples so that no speed is differentiated.  :math:`\mu` is the friction
gain of the **acting** clutch, the one whose capacity sets the speed phase
(:func:`~shift_control.phases.manipulated_clutch`: the oncoming clutch in a TSS shift, POUS and
PFDS; the offgoing one in an STS shift, PODS and PFUS); the other clutch's gain :math:`\mu_o` is
taken as known (what adaptation learnt).  Everything below is derived from the shift's plan
(:meth:`EstimatorModel.of_plan`), for any single-swap shift and type:

.. math::

    \text{old gear (before the torque phase):}\quad
      J_r\,[\bar\omega]_a^b + T_{road}\,(t_b - t_a)
      = \beta \int_a^b \hat T_e\,dt
      - \mu_{on}\,\Big|1 - \frac{i_{new}}{i_{old}}\Big| \int_a^b \frac{c_{on}}{|k_{on}|}\,dt,

    \text{speed phase:}\quad
      J_s\,[\omega_{in}]_a^b = \beta \int_a^b \hat T_e\,dt
      - \mu \int_a^b \sigma_a \frac{c_a}{|k_a|}\,dt - \mu_o \int_a^b \sigma_o \frac{c_o}{|k_o|}\,dt,

with :math:`\mu_{on} = \mu` when the acting clutch is the oncoming one and :math:`\mu_o` else
(the oncoming clutch's fill drags the rigid old gear: its slip
:math:`\omega_{on} = g_{on}\,(i_{old} - i_{new})\,\omega_{out}` dissipates
:math:`c_{on}\,|\omega_{on}|`, at the input :math:`|1 - i_{new}/i_{old}|\,c_{on}/|k_{on}|` with
:math:`|g_{on}| = 1/|k_{on}|` by virtual work); in the speed phase each slipping clutch
:math:`e` (the acting :math:`a`, the other :math:`o`) acts on the input with
:math:`-\sigma_e\,c_e/|k_e|`: friction opposes the slip, :math:`\sigma_e = \operatorname{sign}(\omega_{in}
- i_e\,\omega_{out})` with :math:`i_e` the ratio the clutch locks (:math:`i_{new}` for the oncoming,
:math:`i_{old}` for the offgoing), taken from the measured speeds at every sample and integrated
with the capacity.  Mostly it is fixed by where the input moves, from :math:`i_{old}\,\omega_{out}`
to :math:`i_{new}\,\omega_{out}` (the oncoming clutch pulls the input towards the new gear, the offgoing
one holds it back towards the old); a downshift's engine blip can carry the input past the new
gear's speed, where the oncoming clutch's sign turns (5 -> 4 PFDS: mu 0.85 instead of 0.76 for a
true 0.8 with a fixed sign).  Here :math:`\bar\omega = (\omega_{in} + i_{old}\,\omega_{out})/2`
(both sensors while the gear is rigid; the old-gear segment is one row at its end, with
:math:`[\bar\omega]_a^b` from the least-squares slope over all its samples, whose error is
:math:`\sqrt{12/N}\,\sigma_\omega/T` against :math:`\sqrt 2\,\sigma_\omega/T` from the two end points),
:math:`J_r` the inertia of the whole car at the input shaft in the old gear,
:math:`T_{road}` the road load there, :math:`J_s` the speed-phase input inertia
(:attr:`~shift_control.strategy.ShiftPlan.input_inertia`) and :math:`k_e` the clutch's static
torque factor (oncoming: new gear; offgoing: old gear).  Every integral is trapezoidal over each
sample; the engine torque's start value is the signal read there plus the step of the intervention
commanded at that instant (the signal was read with the previous command:
:meth:`FrictionTorqueEstimator.input_step`; without it the friction gain under a PFDS blip was up to 20 %
off instead of at most 10 %).  The known terms move to :math:`y`; each window gives a row
:math:`y = \varphi^T \theta + v`:

.. math::

    K = \frac{P\varphi}{\varphi^T P \varphi + R},\qquad
    \theta \leftarrow \theta + K\,(y - \varphi^T\theta),\qquad
    P \leftarrow (I - K\varphi^T) P + Q,

with :math:`R = 2 J^2 \sigma_\omega^2 + (\epsilon\,\lVert\varphi\rVert_1)^2` (sensor noise at both
ends of the window, and the models' relative error :math:`\epsilon`).  The old-gear rows fix
:math:`\beta` before the torque phase begins (in a power-off shift the engine's drag is small
against the road load: :math:`\beta` stays near its prior, with its uncertainty); the
speed-phase rows then fix :math:`\mu`.  The torque phase and the reinstatement are not used:
the shuffle of the half shafts they excite is not in the rigid model.

:class:`EstimatingController` puts the estimates to use around a shift controller, as a TCU's
torque-to-pressure layer does: the controller (and so the MPC's measured disturbance
:math:`\tau_{in}`, its feedforward and the prediction model's inputs) sees the corrected engine
torque :math:`\hat\beta \hat T_e` and the clutch capacities in true torque, :math:`\hat\mu c`, and
its capacity requests are divided by the gains before they go to the actuators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ShiftControlError
from .phases import Phase, manipulated_clutch

__all__ = [
    "EstimatingController",
    "EstimatorError",
    "EstimatorModel",
    "EstimatorSettings",
    "FrictionTorqueEstimator",
    "ShiftObservation",
]


class EstimatorError(ShiftControlError):
    """An estimator or estimating controller set up with a bad value (the message names it)."""


def _number(name: str, v: object, *, positive: bool = False, nonnegative: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
        raise EstimatorError(f"{name} must be a finite number, found {v!r}")
    if positive and not v > 0:
        raise EstimatorError(f"{name} must be positive, found {v!r}")
    if nonnegative and not v >= 0:
        raise EstimatorError(f"{name} must be >= 0, found {v!r}")
    return float(v)


@dataclass(frozen=True)
class EstimatorModel:
    r"""The numbers of the shift the estimator's two models need (see the module docstring).

    Attributes
    ----------
    rigid_inertia
        :math:`J_r`, the car's inertia at the input shaft in the old gear [kg m^2] (engine, turbine,
        gearbox, and the vehicle and wheels reflected through :math:`i_{old} i_{fd}`).
    road_torque
        :math:`T_{road}`, the road load at the input shaft in the old gear [N m].
    speed_inertia
        :math:`J_s`, the input inertia of the speed phase [kg m^2].
    oncoming_gain, offgoing_gain
        :math:`|k_{on}|`, :math:`|k_{off}|`: the oncoming (new gear) and offgoing (old gear) clutch's
        torque per unit input torque [-].
    from_ratio, to_ratio
        :math:`i_{old}`, :math:`i_{new}` [-].
    acting_oncoming
        True when the speed phase's acting clutch (:math:`\mu`) is the oncoming one (a TSS shift),
        False for the offgoing one (STS).
    power_on
        True when the engine drives (the sign of the input torque the shift was planned for): the
        direction a torque-phase flare takes.
    """

    rigid_inertia: float
    road_torque: float
    speed_inertia: float
    oncoming_gain: float
    offgoing_gain: float
    from_ratio: float
    to_ratio: float
    acting_oncoming: bool
    power_on: bool

    def __post_init__(self):
        for name in ("rigid_inertia", "speed_inertia", "oncoming_gain", "offgoing_gain", "from_ratio", "to_ratio"):
            _number(f"estimator model {name}", getattr(self, name), positive=True)
        _number("estimator model road_torque", self.road_torque)
        for name in ("acting_oncoming", "power_on"):
            if not isinstance(getattr(self, name), bool):
                raise EstimatorError(f"estimator model {name} must be a bool, found {getattr(self, name)!r}")
        if self.from_ratio == self.to_ratio:
            raise EstimatorError(f"estimator model from_ratio and to_ratio are both {self.from_ratio!r}: not a shift")

    @classmethod
    def of_plan(cls, plan, *, vehicle_inertia: float, road_torque: float) -> EstimatorModel:
        """From a :class:`~shift_control.strategy.ShiftPlan` and the vehicle's inertia and road load at the input.

        ``vehicle_inertia`` [kg m^2] and ``road_torque`` [N m] are reflected to the input shaft
        in the old gear; the gearbox's own (``plan.from_inertia``) and the engine side's
        (``plan.external_input_inertia``) inertias are added here.  The acting clutch is
        :func:`~shift_control.phases.manipulated_clutch` of the plan's type.
        """
        acting = manipulated_clutch(plan.shift_type, plan.oncoming, plan.offgoing)
        return cls(rigid_inertia=plan.external_input_inertia + plan.from_inertia + float(vehicle_inertia),
                   road_torque=float(road_torque), speed_inertia=plan.input_inertia,
                   oncoming_gain=abs(plan.oncoming_static), offgoing_gain=abs(plan.offgoing_static),
                   from_ratio=plan.from_ratio, to_ratio=plan.to_ratio, acting_oncoming=acting == plan.oncoming,
                   power_on=bool(plan.shift_type.power_on))

    @property
    def torque_first(self) -> bool:
        """A TSS shift (the torque phase before the speed phase): the acting clutch is the oncoming one."""
        return self.acting_oncoming

    @property
    def drag_factor(self) -> float:
        """:math:`|1 - i_{new}/i_{old}|`: the oncoming clutch's fill drag at the input per :math:`c_{on}/|k_{on}|`."""
        return abs(1.0 - self.to_ratio / self.from_ratio)

    @property
    def holding_ratio(self) -> float:
        """The ratio the input is held at in the torque phase [-]: :math:`i_{old}` (TSS) or :math:`i_{new}` (STS)."""
        return self.from_ratio if self.acting_oncoming else self.to_ratio


@dataclass(frozen=True)
class EstimatorSettings:
    """Tuning of :class:`FrictionTorqueEstimator`.

    Attributes
    ----------
    window
        Samples per regression row :math:`n` (>= 1).
    speed_noise
        :math:`\\sigma_\\omega`, the speed sensors' noise the filter assumes [rad/s] (>= 0).
    model_error
        :math:`\\epsilon`, relative error of the two models [-] (> 0): the speed-phase model
        leaves out the reaction of the output side (2-4 % on the 3 -> 4 shift).
    parameter_drift
        Standard deviation of the random walk of each parameter per row [-] (>= 0).
    min_slip
        Speed-phase rows only while the acting clutch's slip is above this [rad/s] (> 0).
    rigid_slip
        Old-gear rows only while the old gear's speeds agree, :math:`|\\omega_{in} - i_{old}\\,\\omega_{out}|`
        at most this [rad/s] (> 0): in an STS shift's ``PREP`` the offgoing clutch is lowered to its
        holding limit, and a weaker pack slips before the speed phase.
    bounds
        The estimates are kept within ``(low, high)`` (an estimate, not an input: a row that
        would leave them is a model failure, not information).
    """

    window: int = 4
    speed_noise: float = 0.2
    model_error: float = 0.03
    parameter_drift: float = 1e-3
    min_slip: float = 5.0
    rigid_slip: float = 2.0
    bounds: tuple[float, float] = (0.5, 1.5)

    def __post_init__(self):
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 1:
            raise EstimatorError(f"estimator setting window must be an integer >= 1, found {self.window!r}")
        _number("estimator setting speed_noise", self.speed_noise, nonnegative=True)
        _number("estimator setting model_error", self.model_error, positive=True)
        _number("estimator setting parameter_drift", self.parameter_drift, nonnegative=True)
        _number("estimator setting min_slip", self.min_slip, positive=True)
        _number("estimator setting rigid_slip", self.rigid_slip, positive=True)
        lo, hi = self.bounds
        if not (_number("estimator setting bounds[0]", lo, positive=True) < _number("estimator setting bounds[1]",
                                                                                    hi, positive=True)):
            raise EstimatorError(f"estimator setting bounds must be (low, high) with 0 < low < high, found "
                                 f"{self.bounds!r}")


class FrictionTorqueEstimator:
    r"""Kalman filter on :math:`\theta = (\beta, \mu)` from the measured speeds (see the module docstring).

    Parameters
    ----------
    model
        The shift's numbers (:class:`EstimatorModel`).
    prior
        :math:`(\beta_0, \mu_0)`, e.g. what shift-to-shift adaptation learnt for the cell.
    prior_std
        Standard deviations of the prior [-] (> 0).
    settings
        :class:`EstimatorSettings`.
    other_gain
        :math:`\mu_o`, the friction gain taken for the clutch that is not the acting one [-] (> 0;
        default the prior :math:`\mu_0`: the packs alike unless told otherwise).

    Attributes
    ----------
    theta : numpy.ndarray
        The estimate :math:`(\beta, \mu)`.
    P : numpy.ndarray
        Its covariance (2 x 2).
    history
        Rows of ``(t, beta, mu, std_beta, std_mu, kind)`` after each update (``kind`` 0 old gear, 1 speed phase).
    """

    def __init__(self, model: EstimatorModel, prior: tuple[float, float] = (1.0, 1.0),
                 prior_std: tuple[float, float] = (0.2, 0.2), settings: EstimatorSettings = EstimatorSettings(),
                 other_gain: float | None = None):
        if not isinstance(model, EstimatorModel):
            raise EstimatorError(f"model must be an EstimatorModel, found {type(model).__name__}")
        if not isinstance(settings, EstimatorSettings):
            raise EstimatorError(f"settings must be EstimatorSettings, found {type(settings).__name__}")
        self.model, self.settings = model, settings
        self.theta = np.array([_number("prior beta", prior[0], positive=True),
                               _number("prior mu", prior[1], positive=True)])
        sb, sm = (_number("prior_std beta", prior_std[0], positive=True),
                  _number("prior_std mu", prior_std[1], positive=True))
        self.P = np.diag([sb * sb, sm * sm])
        self.prior, self.prior_std = self.theta.copy(), (sb, sm)
        self.other_gain = self.prior[1] if other_gain is None else _number("other_gain", other_gain, positive=True)
        self.history: list[tuple[float, float, float, float, float, int]] = []
        self._window: list[tuple] = []
        self._kind: int | None = None
        self.rows = [0, 0]

    @property
    def beta(self) -> float:
        """Estimated true engine torque per unit of the told one [-]."""
        return float(self.theta[0])

    @property
    def mu(self) -> float:
        """Estimated friction gain of the acting clutch (oncoming in TSS, offgoing in STS) [-]."""
        return float(self.theta[1])

    @property
    def std(self) -> tuple[float, float]:
        """Standard deviations of :attr:`beta` and :attr:`mu` [-]."""
        return float(math.sqrt(self.P[0, 0])), float(math.sqrt(self.P[1, 1]))

    def sample(self, t: float, kind: int | None, w_in: float, w_out: float, engine_torque: float,
               oncoming_capacity: float, slip: float = math.inf, offgoing_capacity: float = 0.0) -> None:
        """One sample: ``kind`` 0 (old gear), 1 (speed phase) or None (not used; ends a window).

        ``engine_torque`` is the told :math:`\\hat T_e` [N m], ``oncoming_capacity`` and
        ``offgoing_capacity`` the commanded-unit capacities :math:`c_{on}`, :math:`c_{off}` [N m]
        at the sample, ``slip`` the acting clutch's slip [rad/s]; speeds [rad/s].
        """
        if kind == 1 and abs(slip) < self.settings.min_slip:
            kind = None
        if kind == 0 and abs(w_in - self.model.from_ratio * w_out) > self.settings.rigid_slip:
            kind = None
        if kind != self._kind:
            if self._kind == 0 and len(self._window) >= 3:
                self._row(self._window)  # the old-gear segment: one row over all its samples
            self._window = []
            self._kind = kind
        if kind is None:
            return
        self._window.append((t, w_in, w_out, engine_torque, oncoming_capacity, offgoing_capacity, engine_torque))
        if kind == 1 and len(self._window) > self.settings.window:
            self._row(self._window)
            self._window = [self._window[-1]]

    def input_step(self, step: float) -> None:
        """The told engine torque steps by ``step`` [N m] at the last sample (a new intervention command).

        The sample's signal was read with the previous command; the torque held over the sample
        that begins there is that signal plus ``step`` (the start value of the trapezoid).
        """
        if self._window:
            *head, start = self._window[-1]
            self._window[-1] = (*head, start + float(step))

    def flush(self) -> None:
        """End the running old-gear segment now: its row is used at once, a new segment begins."""
        if self._kind == 0 and len(self._window) >= 3:
            self._row(self._window)
            self._window = [self._window[-1]]

    def _row(self, win: list[tuple]) -> None:
        m, s = self.model, self.settings
        a = np.array(win)
        t, w_in, w_out, te, c_on, c_off, te_start = a.T
        dt = np.diff(t)

        def integral(x):
            return float(np.sum(0.5 * (x[1:] + x[:-1]) * dt))

        int_te = float(np.sum(0.5 * (te_start[:-1] + te[1:]) * dt))  # each sample from its start to its end
        int_on = integral(c_on) / m.oncoming_gain
        if self._kind == 0:  # rigid old gear: only the oncoming clutch's fill drags
            w = 0.5 * (w_in + m.from_ratio * w_out)
            J = m.rigid_inertia
            span = t[-1] - t[0]
            slope = float(np.polyfit(t - t[0], w, 1)[0])
            y = J * slope * span + m.road_torque * span
            drag = m.drag_factor * int_on
            if m.acting_oncoming:
                phi = np.array([int_te, -drag])
            else:
                phi, y = np.array([int_te, 0.0]), y + self.other_gain * drag
            # the slope's error times the span, over the sqrt(2) of the end-point form used below
            noise = 0.5 * math.sqrt(1.0 + m.from_ratio**2) * s.speed_noise * math.sqrt(6.0 / len(t))
        else:  # speed phase: both clutches slip, each acting with -sigma_e c_e / |k_e| on the input
            J = m.speed_inertia
            y = J * (w_in[-1] - w_in[0])
            # friction opposes each clutch's slip: sigma_e from the speeds at every sample (the input may
            # overshoot a synchronous speed, e.g. under a downshift's engine blip)
            on_sign = np.sign(w_in - m.to_ratio * w_out)
            off_sign = np.sign(w_in - m.from_ratio * w_out)
            s_on, s_off = integral(on_sign * c_on) / m.oncoming_gain, integral(off_sign * c_off) / m.offgoing_gain
            acting, other = (s_on, s_off) if m.acting_oncoming else (s_off, s_on)
            phi = np.array([int_te, -acting])
            y += self.other_gain * other
            noise = s.speed_noise
        R = 2.0 * (J * noise) ** 2 + (s.model_error * float(np.sum(np.abs(phi)))) ** 2
        P = self.P
        Pphi = P @ phi
        K = Pphi / (float(phi @ Pphi) + R)
        self.theta = np.clip(self.theta + K * (y - float(phi @ self.theta)), *s.bounds)
        self.P = P - np.outer(K, Pphi) + np.eye(2) * s.parameter_drift**2
        self.rows[self._kind] += 1
        sb, sm = self.std
        self.history.append((float(t[-1]), self.beta, self.mu, sb, sm, int(self._kind)))

    def trace(self) -> dict[str, np.ndarray]:
        """The history as arrays ``time``, ``beta``, ``mu``, ``std_beta``, ``std_mu``, ``kind``."""
        h = np.array(self.history, dtype=float).reshape(-1, 6)
        return {k: h[:, i] for i, k in enumerate(("time", "beta", "mu", "std_beta", "std_mu", "kind"))}


@dataclass(frozen=True)
class ShiftObservation:
    """What one shift measured, for shift-to-shift adaptation (:mod:`shift_control.adaptation`).

    Attributes
    ----------
    torque_bias, friction_gain
        The estimator's :math:`\\hat\\beta`, :math:`\\hat\\mu` (the acting clutch's) at the end of the shift [-] ...
    torque_bias_std, friction_gain_std
        ... and their standard deviations [-].
    fill_delay_s
        Kiss point (first sample with the oncoming capacity above the kiss threshold) after its
        expected time, the fill time plus dead time after ``PREP`` began [s]; NaN if not seen.
    torque_phase_s
        Measured duration of ``TORQUE`` [s] (NaN if it did not run).
    flare_rpm
        Largest departure of the input speed from the held gear's synchronous speed during
        ``TORQUE``, in the direction the input torque pushes it [rpm]: above
        :math:`i_{old}\\,\\omega_{out}` in a power-on TSS shift (the offgoing clutch let go before
        the oncoming one held), below it in a power-off one; from :math:`i_{new}\\,\\omega_{out}` in
        an STS shift (the oncoming clutch did not hold the handed-over torque).
    completed
        The phases ran to ``DONE`` without a timeout.
    disturbed
        The caller's flag that the shift was disturbed (a pedal change): never learnt from.
    separable
        Whether one shift tells the two estimates apart when they are weak: in a power-on shift
        (:attr:`EstimatorModel.power_on`) the engine drives the input and the acting clutch brakes
        it; in a power-off shift the engine's drag and the clutch act alike on the input, and a weak
        pair is kept (:meth:`shift_control.adaptation.AdaptationState.update`).
    """

    torque_bias: float
    friction_gain: float
    torque_bias_std: float
    friction_gain_std: float
    fill_delay_s: float
    torque_phase_s: float
    flare_rpm: float
    completed: bool
    disturbed: bool = False
    separable: bool = True


class EstimatingController:
    """A shift controller with the estimates applied, and the estimator fed (see the module docstring).

    ``controller(meas)`` is called on the measurement with ``engine_signal`` times
    :math:`\\hat\\beta` and the capacities ``cap(..)`` of the two swapping elements times their
    gains: the acting clutch's (the oncoming one in a TSS shift, the offgoing one in an STS shift,
    :attr:`EstimatorModel.acting_oncoming`) times :math:`\\hat\\mu`, the other's times
    ``other_gain``; the command's capacities of those elements are divided by the gains (and kept
    within ``controller.limit``).  With ``online`` the estimator's current estimates are used
    from sample to sample; without, the priors (what shift-to-shift adaptation gave) throughout.
    Other attributes (``log``, ``stats``, ``trace``, ``machine`` ...) are the wrapped controller's.

    Parameters
    ----------
    controller
        A :class:`~shift_control.closed_loop.ShiftController` (it has ``machine``, ``on``, ``off``,
        ``limit``).
    estimator
        :class:`FrictionTorqueEstimator`.
    output_speed
        Name of the gearbox output speed signal (the gearbox's output member, e.g.
        :func:`bondshift.scenarios.output_speed_signal`).
    other_gain
        Friction gain the pressure of the clutch that is not the acting one is computed with [-]
        (> 0; learnt from shift to shift: lowered, i.e. more pressure, after a flare).
    online
        Apply the online estimates within the shift.
    engine_signal, input_speed
        Measurement names of the told engine torque and the turbine speed.
    kiss_threshold
        Capacity [N m] above which the oncoming clutch has reached its kiss point.
    expected_kiss_s
        Expected time from ``PREP``'s start to the kiss point [s] (fill plus dead time).
    factory, replan_time
        When given, ``factory(input_torque)`` builds the controller anew at the first sample at
        or after ``replan_time`` [s] (before the shift starts): for the corrected engine torque
        :math:`\\hat\\beta \\hat T_e` of the old-gear rows, so that the plan (levels, trajectory,
        feedforward) is the true operating point's.
    friction_rate
        Largest change per sample of the applied acting-clutch gain [-] (online: the estimate is
        followed at this rate, a step of the request would be a jerk).
    intervention_input
        The command's engine-torque intervention [N m], subtracted from the engine's torque: a new
        value steps the torque at the sample instant, before the signal shows it (the estimator is
        told, :meth:`FrictionTorqueEstimator.input_step`).
    pedal_signal, pedal_tolerance
        When the measurement has ``pedal_signal`` (the accelerator pedal the TCU reads [-]; None: not read), a
        shift in which it moved by more than ``pedal_tolerance`` between ``PREP``'s start and the
        end of the shift is observed as disturbed (:attr:`ShiftObservation.disturbed`).
    max_cut_fraction, cut_sigmas
        With ``max_cut_fraction`` :math:`c` (the share of the engine's torque the TCU may cut, in (0, 1); None:
        the controller's own limit only) the intervention is bounded by :math:`c` of the torque the estimate's
        lower bound gives, :meth:`cut_limit`: the controller plans on :math:`\\hat\\beta`, but a belief
        :math:`k\\,\\sigma_\\beta` high (``cut_sigmas`` :math:`k \\ge 0`) would cut the true engine beyond
        :math:`c`.  A bounded request is told to the controller: the engine signal it reads next is lowered by
        what it asked beyond the bound, so the torque it computes before its cut stays the engine's.

    Attributes
    ----------
    cut_bounded
        Samples in which the intervention was bounded by :meth:`cut_limit`.
    """

    def __init__(self, controller, estimator: FrictionTorqueEstimator, *, output_speed: str, other_gain: float = 1.0,
                 online: bool = True, engine_signal: str = "e(engine_torque)", input_speed: str = "f(turbine)",
                 kiss_threshold: float = 1.0, expected_kiss_s: float = 0.13, factory=None,
                 replan_time: float = math.inf, friction_rate: float = 0.003, pedal_signal: str | None = "pedal",
                 pedal_tolerance: float = 0.05, intervention_input: str = "tau_int",
                 max_cut_fraction: float | None = None, cut_sigmas: float = 2.0):
        if not isinstance(estimator, FrictionTorqueEstimator):
            raise EstimatorError(f"estimator must be a FrictionTorqueEstimator, found {type(estimator).__name__}")
        for name in ("machine", "on", "off"):
            if not hasattr(controller, name):
                raise EstimatorError(f"controller must be a ShiftController (with {name!r}), found "
                                     f"{type(controller).__name__}")
        self.inner, self.estimator = controller, estimator
        self.other_gain = _number("other_gain", other_gain, positive=True)
        self.online = bool(online)
        self.engine_signal, self.input_speed, self.output_speed = engine_signal, input_speed, str(output_speed)
        self.kiss_threshold = _number("kiss_threshold", kiss_threshold, positive=True)
        self.expected_kiss_s = _number("expected_kiss_s", expected_kiss_s, nonnegative=True)
        self.factory, self.replan_time = factory, float(replan_time)
        self.friction_rate = _number("friction_rate", friction_rate, nonnegative=True)
        self.pedal_signal = pedal_signal
        self.intervention_input = intervention_input
        self.pedal_tolerance = _number("pedal_tolerance", pedal_tolerance, nonnegative=True)
        if max_cut_fraction is not None and not 0.0 < _number("max_cut_fraction", max_cut_fraction) < 1.0:
            raise EstimatorError(f"max_cut_fraction must be in (0, 1) (a share of the engine's torque), found "
                                 f"{max_cut_fraction!r}")
        self.max_cut_fraction = None if max_cut_fraction is None else float(max_cut_fraction)
        self.cut_sigmas = _number("cut_sigmas", cut_sigmas, nonnegative=True)
        self.cut_bounded = 0
        self._gap = 0.0  # the controller's last intervention request less the one applied [N m]
        self.replanned_torque: float | None = None
        self._mu = float(estimator.prior[1])
        self.samples: list[tuple[float, float, float, float, float]] = []  # t, beta, mu applied, flare, cap
        self._prep_start: float | None = None
        self._kiss: float | None = None
        self._flare = 0.0
        self._pedal: tuple[float, float] | None = None  # (lowest, highest) in the shift
        self._tau: float | None = None  # the intervention commanded in the previous sample [N m]

    def gains(self) -> tuple[float, float]:
        """``(beta, mu)`` applied now."""
        if not self.online:
            return float(self.estimator.prior[0]), float(self.estimator.prior[1])
        return self.estimator.beta, self._mu

    def cut_limit(self, believed_torque: float) -> float:
        """The largest intervention [N m] for an engine the TCU believes gives ``believed_torque`` [N m] before the cut.

        .. math::

            \\tau_{max} = c\\,\\max(0, T_b)\\,\\max\\!\\Big(0,\\ 1 - \\frac{k\\,\\sigma_\\beta}{\\hat\\beta}\\Big),

        :math:`c` of the torque at the estimate's lower bound :math:`\\hat\\beta - k\\,\\sigma_\\beta` (the
        applied estimate :meth:`gains` and its :math:`\\sigma_\\beta`: the estimator's present one online, the
        prior's without); infinite without ``max_cut_fraction``.
        """
        if self.max_cut_fraction is None:
            return math.inf
        beta = self.gains()[0]
        sigma = self.estimator.std[0] if self.online else self.estimator.prior_std[0]
        share = max(0.0, 1.0 - self.cut_sigmas * sigma / beta) if beta > 0 else 0.0
        return self.max_cut_fraction * max(0.0, float(believed_torque)) * share

    def elements(self) -> tuple[str, str]:
        """``(acting, other)``: the wrapped controller's elements, the acting one first."""
        on, off = self.inner.on, self.inner.off
        return (on, off) if self.estimator.model.acting_oncoming else (off, on)

    def __call__(self, meas):
        """One sample: feed the estimator, correct the measurement, call the controller, convert its requests."""
        from simulator import Command, Measurement

        s = dict(meas.signals)
        t = float(meas.time)
        if self.factory is not None and self.replanned_torque is None and t >= self.replan_time - 1e-9 \
                and self.inner.machine.phase is None:
            self.estimator.flush()
            self.replanned_torque = self.gains()[0] * float(s[self.engine_signal])
            self.inner = self.factory(self.replanned_torque)
        inner = self.inner
        phase = inner.machine.phase  # the phase of the sample just ended
        on, off = inner.on, inner.off
        act, other = self.elements()
        w_in, w_out = float(s[self.input_speed]), float(s[self.output_speed])
        te, c_on, c_off = float(s[self.engine_signal]), float(s[f"cap({on})"]), float(s[f"cap({off})"])
        m = self.estimator.model
        kind = 0 if phase in (None, Phase.PREP) else (1 if phase is Phase.SPEED else None)
        self.estimator.sample(t, kind, w_in, w_out, te, c_on, slip=float(s.get(f"f({act})", math.inf)),
                              offgoing_capacity=c_off)
        if phase is Phase.PREP and self._prep_start is None:
            self._prep_start = inner.machine.phase_start
        if self._kiss is None and self._prep_start is not None and c_on > self.kiss_threshold:
            self._kiss = t
        if phase is Phase.TORQUE:  # the input leaving the held gear's speed in the direction the input torque pushes
            away = (w_in - m.holding_ratio * w_out) * (1.0 if m.power_on else -1.0)
            self._flare = max(self._flare, away * 60 / (2 * math.pi))
        in_shift = self._prep_start is not None and not inner.machine.done
        if in_shift and self.pedal_signal is not None and self.pedal_signal in s:
            p = float(s[self.pedal_signal])
            lo, hi = self._pedal or (p, p)
            self._pedal = (min(lo, p), max(hi, p))
        if self.online:
            self._mu += max(-self.friction_rate, min(self.friction_rate, self.estimator.mu - self._mu))
        beta, mu = self.gains()
        s[self.engine_signal] = beta * te - self._gap
        s[f"cap({act})"] = mu * float(s[f"cap({act})"])
        s[f"cap({other})"] = self.other_gain * float(s[f"cap({other})"])
        cmd = inner(Measurement(meas.time, s, meas.locked))
        asked = float(cmd.inputs.get(self.intervention_input, 0.0))
        tau = min(asked, self.cut_limit(beta * te + (self._tau or 0.0)))
        if tau < asked:
            self.cut_bounded += 1
            cmd = type(cmd)({**cmd.inputs, self.intervention_input: tau}, cmd.capacity)
        self._gap = asked - tau
        if self._tau is not None and tau != self._tau:  # the signal read now had the previous intervention
            self.estimator.input_step(-(tau - self._tau) / beta)  # told units: true step over beta
        self._tau = tau
        cap = dict(cmd.capacity)
        limit = getattr(inner, "limit", {})
        cap[act] = min(cap[act] / mu, limit.get(act, math.inf))
        cap[other] = min(cap[other] / self.other_gain, limit.get(other, math.inf))
        self.samples.append((t, beta, mu, self._flare, c_on))
        return Command(cmd.inputs, cap)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)

    @property
    def pedal_moved(self) -> float:
        """How far the pedal signal moved during the shift [-] (0 when the measurement has none)."""
        return 0.0 if self._pedal is None else self._pedal[1] - self._pedal[0]

    def observation(self, disturbed: bool = False) -> ShiftObservation:
        """What the shift measured (:class:`ShiftObservation`), after the run.

        ``disturbed`` is the caller's flag; the shift is also disturbed when the pedal moved by
        more than ``pedal_tolerance`` (:attr:`pedal_moved`).
        """
        est = self.estimator
        sb, sm = est.std
        fill = (self._kiss - self._prep_start - self.expected_kiss_s
                if self._kiss is not None and self._prep_start is not None else math.nan)
        torque = [(r.start, r.end) for r in self.inner.machine.records if r.phase is Phase.TORQUE]
        tp = (torque[0][1] - torque[0][0]) if torque and torque[0][1] is not None else math.nan
        done = self.inner.machine.done and self.inner.machine.timeouts == 0
        return ShiftObservation(torque_bias=est.beta, friction_gain=est.mu, torque_bias_std=sb, friction_gain_std=sm,
                                fill_delay_s=float(fill), torque_phase_s=float(tp), flare_rpm=float(self._flare),
                                completed=bool(done),
                                disturbed=bool(disturbed) or self.pedal_moved > self.pedal_tolerance,
                                separable=bool(est.model.power_on))
