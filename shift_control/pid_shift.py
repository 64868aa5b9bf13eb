"""PID shift control: the speed-phase controller and a full shift controller.

The closed-loop baseline against which the MPC is judged.  Pieces:

:class:`SpeedPhasePID`
    The speed (inertia) phase: the clutch that acts (oncoming in a TSS shift, offgoing in
    an STS shift) gets feedforward plus PID on the oncoming element's slip, which follows
    a minimum-jerk :class:`~controllers.profiles.SpeedProfile` from its value at the start
    of the phase to zero.  Power-on upshifts also cut the engine torque by the inertia
    torque.
:class:`PIDShiftController`
    Every phase of every shift type, sequenced by :class:`~shift_control.strategy.PhaseMachine`:
    a callable ``controller(meas) -> simulator.Command`` like
    :class:`~shift_control.ramps.RampShiftController`.

Speed-phase model
-----------------
With the staying element locked and the output speed held (see
:class:`~shift_control.strategy.SpeedPhaseMotion`), the input shaft obeys

.. math:: J\\,\\dot\\omega_{in} = T_{in} - c + d\\,T_a/|k_a| \\;[ + m\\,T_{drag}/|k_{on}| ]

with :math:`J` the total input inertia (gearbox in the speed-phase motion plus
turbine, pump and engine), :math:`T_{in}` the input torque, :math:`c` the engine-torque
cut, :math:`T_a \\ge 0` the capacity of the acting clutch and :math:`k_a` its static torque
per unit input torque.  The acting clutch pulls the input speed down when the power is on
(:math:`d = -1`) and up when it is off (:math:`d = +1`); in an STS shift the filled
oncoming clutch drags the input towards the new gear (:math:`m = -1` upshift, :math:`+1`
downshift).  The oncoming slip is :math:`\\omega_{on} = g_{on}(\\omega_{in} - i_{new}\\omega_{out})`,
so with :math:`G = 1/|g_{on}|` (:attr:`ShiftPlan.input_speed_per_slip`) a reference slip
magnitude :math:`s_r(t)` (minimum jerk from :math:`|s(t_0)|` to :math:`-s_l` in :math:`T`)
asks for the input acceleration

.. math:: \\dot\\omega_r = m\\,G\\,(-\\dot s_r) + i_{new}\\,\\dot\\omega_{out}

(:attr:`ShiftPlan.output_acceleration` for the second term), and the **feedforward** is

.. math:: T_{ff} = |k_a|\\,\\max\\big(0,\\; -d\\,(T_{in} - c - J\\,\\dot\\omega_r)
          \\;[+\\, T_{drag}/|k_{on}|]\\big):

the static torque the clutch carries plus (or minus) the inertia torque of the profile,
taken ``preview`` seconds ahead to make up for the actuator's delay.  For a power-on
upshift the **intervention** :math:`c = \\min(\\eta J G |\\dot s_r|, c_{max} T_{in})` takes the
inertia torque out of the engine, so the output torque stays at the new gear's level
(:math:`\\eta = 1`: full compensation) and the oncoming clutch carries its static torque.

The **PID** acts in the units of slip rate (rad/s^2): its output is scaled by
:math:`S = |k_a|\\,J\\,G` [N m per rad/s^2] before it is added to the feedforward, so the
gains mean the same for every shift and operating point: the loop is
:math:`(1 + k_d)\\,\\ddot e \\approx -(k_p \\dot e + k_i e)` for the slip error
:math:`e = s - s_r`, a second-order loop with :math:`\\omega_n = \\sqrt{k_i/(1+k_d)}`,
:math:`2\\zeta\\omega_n = k_p/(1+k_d)` (before the actuator's dead time and lag).  The sign
is chosen per sequence: in a TSS shift more acting capacity brings the slip down faster,
in an STS shift the acting (offgoing) clutch holds the slip back.  The request is clipped
to :math:`[0, T_{max}]`; anti-windup sees the clipped value.  The measured slip is
rebuilt from the input speed and a filtered output speed when the input speed is
measured (the drivetrain's ringing is in the output speed), else low-pass filtered.

Default gains and how they were found
-------------------------------------
The tuned gains are data: ``shift_control/tunings/pid.toml`` (every shift type) and
``pid-3-4.toml`` (the thesis' 3 -> 4), read by :mod:`shift_control.tunings`
(:data:`shift_control.tunings.DEFAULT_GAINS` is the default of the classes here).
"""


from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

from controllers.pid import PID, PIDError, PIDGains
from controllers.pid import check_number as _number
from controllers.profiles import SpeedProfile

from .phases import Phase, ShiftType
from .strategy import PhaseMachine, PhaseSettings, ShiftPlan

__all__ = [
    "PIDShiftController",
    "PIDShiftSettings",
    "SpeedPhaseOutput",
    "SpeedPhasePID",
    "shift_command",
]


def __getattr__(name: str):
    """``DEFAULT_GAINS``: the gains of the ``pid`` tuning file (:data:`shift_control.tunings.DEFAULT_GAINS`)."""
    if name == "DEFAULT_GAINS":
        from .tunings import DEFAULT_GAINS

        return DEFAULT_GAINS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _default_gains() -> PIDGains:
    from .tunings import DEFAULT_GAINS

    return DEFAULT_GAINS


# ============================================================================== speed phase
@dataclass(frozen=True)
class SpeedPhaseOutput:
    """One sample of the speed-phase controller.

    Attributes
    ----------
    capacity
        Request for the acting clutch [N m], in :math:`[0, T_{max}]`.
    cut
        Engine-torque cut [N m] (0 unless a power-on upshift).
    slip_reference, slip
        Reference and measured oncoming slip [rad/s], positive in the direction it had when the
        phase began.
    feedforward
        The feedforward part of ``capacity`` [N m] (before clipping).
    """

    capacity: float
    cut: float
    slip_reference: float
    slip: float
    feedforward: float


class SpeedPhasePID:
    """Feedforward plus PID for the acting clutch in the speed phase (module docstring).

    Parameters
    ----------
    plan
        The shift (gives the acting clutch, its static torque, the inertia, the slip gain).
    gains
        :class:`PIDGains` in slip-acceleration units.
    dt
        Sample time [s].
    duration
        Requested speed-phase duration :math:`T` of the slip profile [s]; lengthened when
        it is not feasible (see :meth:`feasible_duration`).
    capacity
        Largest request for the acting clutch [N m].
    intervention
        :math:`\\eta \\in [0, 1]`, fraction of the inertia torque cut from the engine
        (power-on upshifts only; ignored otherwise).
    max_cut_fraction
        :math:`c_{max} \\in [0, 1)`: the cut never exceeds this fraction of the input torque.
    preview
        :math:`t_p` [s]: the clutch feedforward is taken from the profile at :math:`t + t_p`,
        which makes up for the actuator's delay (the default actuator's dead time plus
        time constant is 0.04 s; the zero-order hold of the request adds half a sample); the
        engine cut, which acts at once, from the profile at :math:`t + h/2` (the middle of
        the sample it is held over).
    landing_slip
        :math:`s_l \\ge 0` [rad/s]: the profile ends at :math:`-s_l` rather than 0, so the slip
        crosses zero with a small rate and the clutch locks instead of creeping towards
        synchronism (a profile that ends tangentially at zero never quite gets there).
    slip_filter
        Without an input-speed measurement: time constant :math:`T_m` [s] of a first-order
        low-pass on the measured slip (discretised exactly,
        :math:`y_f^+ = y_f + (1 - e^{-h/T_m})(y - y_f)`), 0 for none.
    output_filter
        With an input-speed measurement :math:`\\omega_{in}` (see :meth:`step`): time constant
        :math:`T_o` [s] of the output-speed estimate.  The released drivetrain rings at
        10-20 Hz in the low gears, and the ringing is in the output speed, not in the input
        speed (which carries the engine's inertia).  So the controlled slip is
        :math:`s_c = g_{on}(\\omega_{in} - i_{new}\\hat\\omega_{out})` with the output speed
        :math:`\\omega_{out} = (\\omega_{in} - s/g_{on})/i_{new}` filtered (predicted with the
        planned output acceleration, corrected with gain :math:`1 - e^{-h/T_o}`): the
        controlled part carries no lag, the ringing is filtered out.
    torque_use
        :math:`u \\in (0, 1]`: a profile may ask for at most this fraction of the torque that
        can drive the speed change (see :meth:`feasible_duration`).
    """

    def __init__(self, plan: ShiftPlan, gains: PIDGains | None = None, dt: float = 0.01, duration: float = 0.4,
                 *, capacity: float = math.inf, intervention: float = 1.0, max_cut_fraction: float = 0.8,
                 preview: float = 0.04, landing_slip: float = 2.0, slip_filter: float = 0.025,
                 output_filter: float = 0.1, torque_use: float = 0.7):
        if not isinstance(plan, ShiftPlan):
            raise PIDError(f"plan must be a ShiftPlan, found {type(plan).__name__}")
        gains = _default_gains() if gains is None else gains
        if not isinstance(gains, PIDGains):
            raise PIDError(f"gains must be PIDGains, found {type(gains).__name__}")
        self.plan, self.gains = plan, gains
        self.dt = _number("dt", dt, positive=True)
        self.duration = _number("duration", duration, positive=True)
        self.capacity = _number("capacity", capacity, positive=True, allow_inf=True)
        eta = _number("intervention", intervention)
        if not 0 <= eta <= 1:
            raise PIDError(f"intervention must be in [0, 1], found {intervention!r}")
        cmax = _number("max_cut_fraction", max_cut_fraction)
        if not 0 <= cmax < 1:
            raise PIDError(f"max_cut_fraction must be in [0, 1), found {max_cut_fraction!r}")
        use = _number("torque_use", torque_use)
        if not 0 < use <= 1:
            raise PIDError(f"torque_use must be in (0, 1], found {torque_use!r}")
        self.intervention = eta if plan.shift_type.value == "POUS" else 0.0
        self.max_cut_fraction = cmax
        self.torque_use = use
        self.preview = _number("preview", preview, non_negative=True)
        self.landing_slip = _number("landing_slip", landing_slip, non_negative=True)
        self.slip_filter = _number("slip_filter", slip_filter, non_negative=True)
        self._alpha = 1.0 - math.exp(-self.dt / self.slip_filter) if self.slip_filter > 0 else 1.0
        self.output_filter = _number("output_filter", output_filter, non_negative=True)
        self._beta = 1.0 - math.exp(-self.dt / self.output_filter) if self.output_filter > 0 else 1.0
        self._w_out: float | None = None
        self._sign = 1.0
        self._y = 0.0
        self.k_act = abs(plan.acting_static)
        self.J = plan.input_inertia
        self.G = plan.input_speed_per_slip
        if not (self.k_act > 0 and self.J > 0 and self.G > 0):
            raise PIDError(f"the shift {plan.from_gear}->{plan.to_gear} gives a degenerate speed-phase model "
                           f"(|k| = {self.k_act}, J = {self.J}, G = {self.G})")
        self.m = -1.0 if plan.is_upshift else 1.0
        self.d = -1.0 if plan.shift_type.power_on else 1.0
        self.sigma = -1.0 if plan.torque_first else 1.0
        self.scale = self.k_act * self.J * self.G
        self.pid = PID(gains.kp, gains.ki, gains.kd, self.dt, tf=gains.tf, u_min=0.0, u_max=self.capacity / self.scale)
        self.profile: SpeedProfile | None = None

    def feasible_duration(self, slip: float, input_torque: float | None = None) -> float:
        """The profile duration for a speed phase starting at slip ``slip`` [rad/s]: at least ``duration``.

        The profile's peak input acceleration is
        :math:`\\tfrac{15}{8} G (|s_0| + s_l) / T`.  In an STS shift only the input torque
        drives the speed change (the acting clutch can only hold back), so
        :math:`J\\,\\dot\\omega_{max} \\le u\\,|T_{in}|`; in a TSS shift the acting clutch drives
        it and must stay within its capacity,
        :math:`J\\,\\dot\\omega_{max} \\le u\\,T_{max}/|k_a| - |T_{in}| + c_{max}`.  The shortest
        feasible :math:`T` follows; it is used when it is longer than ``duration``.
        """
        torque = abs(self.plan.input_torque if input_torque is None else float(input_torque))
        change = self.G * (abs(float(slip)) + self.landing_slip)
        if self.plan.torque_first:
            cut = self.max_cut_fraction * torque if self.intervention > 0 else 0.0
            available = self.torque_use * self.capacity / self.k_act - torque + cut
        else:
            available = self.torque_use * torque
        if not available > 0:
            return self.duration if math.isinf(available) else math.inf
        return max(self.duration, 1.875 * self.J * change / available)

    def _cut(self, t: float, input_torque: float) -> float:
        """Engine-torque cut [N m] for the profile at ``t``."""
        if self.intervention <= 0 or input_torque <= 0:
            return 0.0
        w_dot_slip = self.G * abs(float(self.profile.derivative(t)))
        return min(self.intervention * self.J * w_dot_slip, self.max_cut_fraction * input_torque)

    def _reference(self, t: float, input_torque: float, drag: float = 0.0) -> tuple[float, float, float]:
        """``(slip reference at t, cut at t, feedforward)`` (see ``preview`` and :meth:`step`)."""
        p = self.profile
        s_ref = float(p.value(t))
        tp = t + self.preview
        w_dot = self.m * self.G * (-float(p.derivative(tp))) + self.plan.to_ratio * self.plan.output_acceleration
        need = -self.d * (input_torque - self._cut(tp, input_torque) - self.J * w_dot)
        if not self.plan.torque_first:
            need += abs(drag) / abs(self.plan.oncoming_static)
        return s_ref, self._cut(t + 0.5 * self.dt, input_torque), self.k_act * max(0.0, need)

    def start(self, t: float, slip: float, input_torque: float | None = None,
              input_speed: float | None = None) -> float:
        """Begin the speed phase at ``t`` with the measured oncoming slip ``slip`` [rad/s]; the profile duration.

        The profile runs from :math:`|s|` to :math:`-s_l` (``landing_slip``) in
        :meth:`feasible_duration`; the slip is measured with the sign it has now, so an
        overshoot through zero is seen as negative.  The PID restarts with an empty
        integrator (the request starts at the feedforward: the hold margin of the preceding
        phase is dropped).  Give ``input_speed`` [rad/s] here and in every :meth:`step` to
        control the slip built from the input speed and a filtered output speed
        (``output_filter``).

        Raises
        ------
        PIDError
            When no duration is feasible (the acting clutch's capacity cannot even carry
            the input torque).
        """
        slip = float(slip)
        duration = self.feasible_duration(slip, input_torque)
        if not math.isfinite(duration):
            raise PIDError(f"no feasible speed phase for {self.plan.from_gear}->{self.plan.to_gear}: the acting "
                           f"clutch's capacity {self.capacity} N m cannot carry the input torque")
        self._sign = 1.0 if slip >= 0 else -1.0
        self._y = abs(slip)
        self._w_out = None if input_speed is None else self._output_speed(float(input_speed), slip)
        self.profile = SpeedProfile(abs(slip), -self.landing_slip, duration, float(t))
        torque = self.plan.input_torque if input_torque is None else float(input_torque)
        s_ref, _, ff = self._reference(t, torque)
        self.pid.reset(ff / self.scale, setpoint=self.sigma * s_ref, measurement=self.sigma * self._y,
                       feedforward=ff / self.scale)
        return duration

    def _output_speed(self, w_in: float, slip: float) -> float:
        return (w_in - slip / self.plan.oncoming_slip_gain) / self.plan.to_ratio

    def _measured(self, slip: float, input_speed: float | None) -> float:
        """The controlled slip [rad/s], positive in the phase's initial direction."""
        if input_speed is None or self._w_out is None:
            self._y += self._alpha * (self._sign * slip - self._y)
            return self._y
        w_in = float(input_speed)
        predicted = self._w_out + self.dt * self.plan.output_acceleration
        self._w_out = predicted + self._beta * (self._output_speed(w_in, slip) - predicted)
        self._y = self._sign * self.plan.oncoming_slip_gain * (w_in - self.plan.to_ratio * self._w_out)
        return self._y

    def step(self, t: float, slip: float, input_torque: float | None = None,
             input_speed: float | None = None, drag: float = 0.0) -> SpeedPhaseOutput:
        """One sample at ``t`` with the measured oncoming slip ``slip`` [rad/s].

        ``input_torque`` [N m] before the cut (default: the planned one); ``input_speed``
        [rad/s] if measured (see :meth:`start`); ``drag`` [N m], in an STS shift, the
        capacity of the (filled, slipping) oncoming clutch: it pulls the input towards the
        new gear with :math:`T_{drag}/|k_{on}|`, which the offgoing clutch's feedforward
        holds back.
        """
        if self.profile is None:
            raise PIDError("SpeedPhasePID.step before start(): the slip profile starts with the phase")
        torque = self.plan.input_torque if input_torque is None else float(input_torque)
        s_ref, cut, ff = self._reference(t, torque, float(drag))
        y = self._measured(float(slip), input_speed)
        v = self.pid.step(self.sigma * s_ref, self.sigma * y, ff / self.scale)
        return SpeedPhaseOutput(self.scale * v, cut, s_ref, self._sign * float(slip), ff)


# ================================================================================ the shift
@dataclass(frozen=True)
class PIDShiftSettings:
    """Levels and timing of :class:`PIDShiftController` (times [s], torques [N m]).

    Attributes
    ----------
    t_start
        Time the shift begins.
    speed_time
        Speed-phase duration :math:`T` of the slip profile (as the ramp baseline's ``t_speed``).
    torque_time
        Duration of the oncoming ramp in the torque phase of a TSS shift.
    handover_time
        Duration of the oncoming ramp in the torque phase of an STS shift (after
        synchronisation, so it can be quicker).
    handover_factor
        In both torque phases the offgoing clutch is asked for the torque it must carry
        beside the oncoming one's *measured* capacity ``cap(<oncoming>)``,
        :math:`|k_{off}|\\,\\max(0, |T_{in}| - T_{on}/|k_{on}|)`, times ``hold_margin`` (TSS:
        it stays locked until the oncoming clutch has the torque, no flare, no tie-up) or
        times ``handover_factor`` < 1 (STS: the input drifts just past synchronism so that the
        oncoming clutch locks).
    preview, landing_slip, slip_filter, output_filter, torque_use
        Actuator preview of the speed-phase feedforward [s], end slip of its profile
        [rad/s], slip and output-speed filter time constants [s], usable torque fraction [-]
        (:class:`SpeedPhasePID`).
    timeout_margin
        When the speed phase has to be longer than asked (infeasible otherwise), the phase
        machine's speed timeout is raised to the profile duration plus this margin [s].
    fill_request
        Request that fills the oncoming clutch in ``PREP`` (:meth:`prep_request`: not in a PFUS).
    kiss_request
        Request that keeps the oncoming clutch filled with (almost) no torque during the
        speed phase of an STS shift; its measured capacity ``cap(<oncoming>)`` enters the
        offgoing clutch's feedforward as a drag.
    hold_margin, hold_offset
        The offgoing clutch is held at ``hold_margin * |static torque| + hold_offset`` in
        ``PREP`` (just enough to stay locked, so that its release is quick).
    clamp, clamp_floor
        After the shift the oncoming clutch is clamped at
        ``max(clamp * |static torque| + hold_offset, clamp_floor * T_max)`` with ``T_max`` its
        capacity limit (``clamp_floor`` in [0, 1]; without a limit the floor is 0), the floor
        only once the clutch is locked (a slipping one would be pulled in hard).  The floor
        matters when the input torque is small (a power-off shift): the driveline's shuffle
        after the lock then loads the clutch far above its static torque (up to 700 N m on
        the brake of 1st gear after a 2 -> 1 coast-down at 16 N m), and a clamp at
        ``1.5 x static`` would let it slip again.
    intervention, max_cut_fraction
        Engine-torque intervention of power-on upshifts (:class:`SpeedPhasePID`).
    measured_torque
        :class:`PIDShiftController` with an ``engine_torque_signal``: the input torque of its
        levels and feedforward is the measured engine torque plus its own cut (True, as
        :class:`~shift_control.closed_loop.ShiftController`), or the planned one (False).
    """

    t_start: float = 0.1
    speed_time: float = 0.4
    torque_time: float = 0.2
    handover_time: float = 0.1
    handover_factor: float = 0.9
    preview: float = 0.04
    landing_slip: float = 2.0
    slip_filter: float = 0.025
    output_filter: float = 0.1
    torque_use: float = 0.7
    timeout_margin: float = 0.5
    fill_request: float = 20.0
    kiss_request: float = 2.0
    hold_margin: float = 1.3
    hold_offset: float = 20.0
    clamp: float = 1.5
    clamp_floor: float = 0.5
    intervention: float = 1.0
    max_cut_fraction: float = 0.8
    measured_torque: bool = False

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "measured_torque":
                if not isinstance(v, bool):
                    raise PIDError(f"setting measured_torque must be true or false, found {v!r}")
            elif f.name in ("speed_time", "torque_time", "handover_time"):
                _number(f"setting {f.name}", v, positive=True)
            elif f.name in ("hold_margin", "clamp"):
                if _number(f"setting {f.name}", v) < 1:
                    raise PIDError(f"setting {f.name} must be at least 1, found {v!r}")
            elif f.name == "t_start":
                _number("setting t_start", v)
            elif f.name == "clamp_floor":
                if not 0 <= _number(f"setting {f.name}", v) <= 1:
                    raise PIDError(f"setting {f.name} must be in [0, 1], found {v!r}")
            elif f.name in ("handover_factor", "torque_use"):
                if not 0 < _number(f"setting {f.name}", v) <= 1:
                    raise PIDError(f"setting {f.name} must be in (0, 1], found {v!r}")
            else:
                _number(f"setting {f.name}", v, non_negative=True)


    def prep_request(self, shift_type: ShiftType) -> float:
        """The oncoming clutch's request in ``PREP`` [N m]: ``kiss_request`` in a PFUS, else ``fill_request``.

        The chamber fills in the same time whatever the request (:mod:`gearbox_models.actuator`);
        what the level changes is the pressure the chamber is driven towards once it is full.  In a
        power-off upshift the oncoming clutch carries nothing but ``kiss_request`` for the seconds its
        speed phase lasts, and a fill level above it, which the pressure was still rising towards when
        the phase began, started that phase against a 6-8 N m drag decaying with the valve's lag (the
        5 -> 6 at 2500 rpm: the offgoing clutch, held just above its break-loose torque, slipped with
        the step; the MIMO MPC's peak jerk 0.90 -> 0.53 m/s^3 without it, the PID's 0.54 -> 0.46).

        Elsewhere the fill level is the one the torque phase starts from.  In a PFDS the torque handed
        over is the engine's drag, 5-50 N m at the oncoming clutch, of the order of the fill level
        itself, and what suits a pair differs (from the kiss level the MIMO MPC's 5 -> 4 at 1500 rpm
        went from 2.38 to 0.95 m/s^3, its 7 -> 6 from 0.7 to 1.7): ``fill_request`` is searched per
        PFDS pair (:data:`bondshift.results.FILL_BOX`).  In a kick-down (PODS), re-searched from the
        kiss level, the MIMO MPC's 4 -> 3 tuning cost 2.31 against 1.88 from the fill level.
        """
        return self.kiss_request if ShiftType(shift_type) is ShiftType.PFUS else self.fill_request


_PHASES = PhaseSettings()


def shift_command(ctl, on: float, off: float, cut: float):
    """The :class:`simulator.Command` of a shift controller for one sample.

    ``ctl`` has the attributes of :class:`PIDShiftController` (and
    :class:`~shift_control.closed_loop.ShiftController`): ``on``/``off`` (element names),
    ``staying``, ``limit``, ``held``, ``inputs``, ``intervention_input``.  The oncoming and
    offgoing elements get the requests ``on``/``off`` [N m] (already within their limits),
    the staying ones their limit (1e4 N m without one), ``held`` its fixed capacities; the
    external inputs are held, with the engine-torque intervention ``cut`` [N m].
    """
    from simulator import Command

    cap = {ctl.on: on, ctl.off: off}
    for e in ctl.staying:
        cap[e] = ctl.limit.get(e, 1e4)
    cap.update(ctl.held)
    inputs = dict(ctl.inputs)
    inputs[ctl.intervention_input] = cut
    return Command(inputs, cap)


class PIDShiftController:
    """Closed-loop shift controller for every shift type: a callable ``controller(meas) -> Command``.

    =========== =================================================================
    phase       requests
    =========== =================================================================
    before      offgoing held (``clamp``), oncoming empty
    PREP        oncoming ``fill_request`` (``kiss_request`` in a PFUS,
                :meth:`PIDShiftSettings.prep_request`); offgoing lowered to the hold level
    TORQUE, TSS oncoming ramps to its static torque, offgoing carries the rest
    SPEED, TSS  oncoming :class:`SpeedPhasePID`; offgoing 0; engine cut (POUS)
    SPEED, STS  offgoing :class:`SpeedPhasePID`; oncoming kept filled (``kiss_request``)
    TORQUE, STS oncoming ramps to its static torque (faster), offgoing carries the rest
    REINST      oncoming ramps to its clamp level, engine cut ramps out
    DONE        oncoming clamped
    =========== =================================================================

    Phase changes come from :class:`~shift_control.strategy.PhaseMachine` on the measured
    offgoing torque and oncoming slip.  Staying elements are requested at their limit.

    Parameters
    ----------
    plan
        The shift.
    dt
        Controller sample time [s].
    gains, settings, phases
        Speed-phase gains, levels and timing, exit conditions.
    element_prefix
        Prefix of the gearbox element names in the plant (``"gearbox."`` in the full powertrain).
    inputs
        External inputs held during the shift (e.g. ``{"pedal": 0.7, "grade": 0.0}``).
    intervention_input
        Name of the engine-torque cut input.
    capacity_limit
        Element (full name) -> largest request [N m]; default unlimited.
    held
        Further elements requested at a fixed capacity (e.g. ``{"LU": 1500.0}``).
    input_torque_signal
        Measured/estimated input torque before the cut, if the plant gives one; default
        the planned input torque.
    engine_torque_signal
        Measured engine torque *after* the intervention (``"e(engine_torque)"``), if any: with
        the setting ``measured_torque`` the input torque is that plus the cut the controller
        applied over the last sample (as :class:`~shift_control.closed_loop.ShiftController`
        does), and wins over ``input_torque_signal``.
    input_speed_signal
        Measured input-shaft speed (``"f(turbine)"`` in the full powertrain), if any: the
        speed-phase PID then controls a slip built from it and a filtered output speed
        (:class:`SpeedPhasePID`, ``output_filter``); without it, the low-pass filtered slip.
    """

    def __init__(self, plan: ShiftPlan, *, dt: float = 0.01, gains: PIDGains | None = None,
                 settings: PIDShiftSettings = PIDShiftSettings(), phases: PhaseSettings = _PHASES,
                 element_prefix: str = "", inputs: Mapping[str, float] | None = None,
                 intervention_input: str = "tau_int", capacity_limit: Mapping[str, float] | None = None,
                 held: Mapping[str, float] | None = None, input_torque_signal: str | None = None,
                 input_speed_signal: str | None = None, engine_torque_signal: str | None = None):
        if not isinstance(plan, ShiftPlan):
            raise PIDError(f"plan must be a ShiftPlan, found {type(plan).__name__}")
        if not isinstance(settings, PIDShiftSettings):
            raise PIDError(f"settings must be PIDShiftSettings, found {type(settings).__name__}")
        self.plan, self.s = plan, settings
        pre = element_prefix
        self.on, self.off = pre + plan.oncoming, pre + plan.offgoing
        self.staying = tuple(pre + e for e in sorted(plan.staying))
        self.limit = {k: _number(f"capacity_limit[{k}]", v, positive=True) for k, v in (capacity_limit or {}).items()}
        self.held = dict(held or {})
        self.timeout_margin = settings.timeout_margin
        self.inputs = dict(inputs or {})
        self.intervention_input = intervention_input
        self.input_torque_signal = input_torque_signal
        self.engine_torque_signal = engine_torque_signal
        self.input_speed_signal = input_speed_signal
        self.slip_signal = f"f({self.on})"
        self.machine = PhaseMachine(plan, phases, t_start=settings.t_start, element_prefix=pre)
        self.speed = SpeedPhasePID(plan, gains, dt, settings.speed_time, capacity=self.limit.get(self.on if
                                   plan.torque_first else self.off, math.inf), intervention=settings.intervention,
                                   max_cut_fraction=settings.max_cut_fraction, preview=settings.preview,
                                   landing_slip=settings.landing_slip, slip_filter=settings.slip_filter,
                                   output_filter=settings.output_filter,
                                   torque_use=settings.torque_use)
        estimate = abs(plan.input_speed_change) / plan.input_speed_per_slip
        if not math.isfinite(self.speed.feasible_duration(estimate)):
            drive = ("the acting clutch's capacity cannot carry the input torque" if plan.torque_first
                     else "only the input torque can drive the speed change, and it is zero")
            raise PIDError(f"no feasible speed phase for the {plan.shift_type.value} {plan.from_gear}->"
                           f"{plan.to_gear} at {plan.input_torque} N m: {drive}")
        t_in = abs(plan.input_torque)
        self.off_static = abs(plan.offgoing_static) * t_in
        self.on_static = abs(plan.oncoming_static) * t_in
        self.off_hold = settings.hold_margin * self.off_static + settings.hold_offset
        self.on_clamp_static = settings.clamp * self.on_static + settings.hold_offset
        floor = settings.clamp_floor * self.limit[self.on] if self.on in self.limit else 0.0
        self.on_clamp = max(self.on_clamp_static, floor)
        self._phase: Phase | None = None
        self._entry = (0.0, 0.0, 0.0, 0.0)  # time, on, off, cut at the phase's entry
        self._req = (0.0, self._cap(self.off, settings.clamp * self.off_static + settings.hold_offset), 0.0)
        self.trace: list[tuple[float, float, float, float, float]] = []
        self.step_times: list[float] = []

    @property
    def log(self) -> PhaseMachine:
        """The phase machine (``intervals(t_end)`` as :class:`~shift_control.ramps.PhaseLog`)."""
        return self.machine

    def stats(self) -> dict[str, float]:
        """Speed-phase step times [us] (median, 99th percentile), ``solver_failures`` (0) and the phase timeouts."""
        a = np.asarray(self.step_times, dtype=float)
        med, p99 = (float(np.median(a) * 1e6), float(np.percentile(a, 99) * 1e6)) if a.size else (math.nan, math.nan)
        return {"step_time_median_us": med, "step_time_p99_us": p99, "solver_failures": 0,
                "speed_phase_samples": int(a.size), "phase_timeouts": self.machine.timeouts}

    @property
    def step_time_median_us(self) -> float:
        """Median speed-phase step time [us] (NaN before the speed phase)."""
        return float(self.stats()["step_time_median_us"])

    @property
    def step_time_p99_us(self) -> float:
        """99th percentile of the speed-phase step time [us]."""
        return float(self.stats()["step_time_p99_us"])

    @property
    def solver_failures(self) -> int:
        """Always 0 (no solver); as :attr:`shift_control.closed_loop.ShiftController.solver_failures`."""
        return 0

    def _cap(self, name: str, value: float) -> float:
        return max(0.0, min(float(value), self.limit.get(name, math.inf)))

    def _input_torque(self, meas) -> float:
        if self.engine_torque_signal is not None and self.s.measured_torque:  # after the cut: add its own cut
            return float(meas.signals[self.engine_torque_signal]) + self._req[2]
        if self.input_torque_signal is None:
            return self.plan.input_torque
        return float(meas.signals[self.input_torque_signal])

    def _input_speed(self, meas) -> float | None:
        return None if self.input_speed_signal is None else float(meas.signals[self.input_speed_signal])

    def __call__(self, meas):
        """One sample: a :class:`simulator.Command` for the measurement ``meas``."""
        t = float(meas.time)
        phase = self.machine.update(meas)
        if phase is not self._phase:
            self._phase = phase
            self._entry = (t, *self._req)
            if phase is Phase.SPEED:
                duration = self.speed.start(t, meas.signals[self.slip_signal], self._input_torque(meas),
                                            self._input_speed(meas))
                self.machine.speed_timeout = max(self.machine.speed_timeout, duration + self.timeout_margin)
        on, off, cut = self._requests(phase, t, meas)
        self._req = (on, off, cut)
        return shift_command(self, self._cap(self.on, on), self._cap(self.off, off), cut)

    def _requests(self, phase: Phase | None, t: float, meas) -> tuple[float, float, float]:
        s = self.s
        t0, on0, _, cut0 = self._entry
        tss = self.plan.torque_first
        if phase is None:
            return 0.0, s.clamp * self.off_static + s.hold_offset, 0.0
        if phase is Phase.PREP:
            return s.prep_request(self.plan.shift_type), self.off_hold, 0.0
        if phase is Phase.TORQUE:
            r = min(1.0, (t - t0) / (s.torque_time if tss else s.handover_time))
            on = on0 + r * (max(self.on_static, s.fill_request) - on0)
            cap_on = float(meas.signals.get(f"cap({self.on})", self._req[0]))
            rest = abs(self.plan.offgoing_static) * max(0.0, abs(self._input_torque(meas))
                                                          - cap_on / abs(self.plan.oncoming_static))
            return on, (s.hold_margin if tss else s.handover_factor) * rest, 0.0
        if phase is Phase.SPEED:
            drag = 0.0 if tss else float(meas.signals.get(f"cap({self.on})", self._req[0]))
            t_step = time.perf_counter()
            out = self.speed.step(t, meas.signals[self.slip_signal], self._input_torque(meas),
                                  self._input_speed(meas), drag)
            self.step_times.append(time.perf_counter() - t_step)
            self.trace.append((t, out.slip_reference, out.slip, out.capacity, out.cut))
            if tss:
                return out.capacity, 0.0, out.cut
            return s.kiss_request, out.capacity, 0.0
        if phase is Phase.REINST:
            r = min(1.0, (t - t0) / self.machine.settings.reinst_time)
            return on0 + r * (self._clamp(meas) - on0), 0.0, (1.0 - r) * cut0
        return self._clamp(meas), 0.0, 0.0

    def _clamp(self, meas) -> float:
        """The oncoming clamp level: with the floor once the oncoming element is locked."""
        return self.on_clamp if self.on in meas.locked else self.on_clamp_static

    def speed_phase_trace(self) -> dict[str, np.ndarray]:
        """Speed-phase samples: ``time``, ``slip_reference``, ``slip`` [rad/s], ``capacity`` [N m], ``cut`` [N m]."""
        a = np.array(self.trace, dtype=float).reshape(-1, 5)
        return {k: a[:, i] for i, k in enumerate(("time", "slip_reference", "slip", "capacity", "cut"))}
