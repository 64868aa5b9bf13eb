"""A planned output-torque trajectory for power-on upshifts, shared by the phases of a MIMO shift.

In a power-on upshift the gearbox output torque must fall from the old gear's level
:math:`i_{old} T_{in}` to the new one's :math:`i_{new} T_{in}`.  With the classic phase
structure (the thesis', and the PID and ramp baselines here) the whole fall happens in the
torque phase, while the oncoming clutch takes the torque over (0.2 s), and the speed phase
then runs at the new level with the engine cut absorbing the inertia torque.  The peak
vehicle jerk is set by that fall.

With the engine torque as a second actuator over *both* phases, the fall can be spread:

* **torque phase** (``handover_time``): the oncoming clutch takes over in a shorter time
  while the engine is raised (within its full-load torque) so that the output torque
  follows a straight line instead of falling with the handover;
* **speed phase**: the output torque of a slipping clutch is the clutch's own torque (the
  engine only changes the slip), so the oncoming clutch follows the rest of the line down
  to the new gear's level while the engine torque, freed from the output, pulls the input
  speed down along a front-loaded slip profile (:func:`controllers.profiles.front_loaded`);
* **reinstatement**: what is left of the engine's deviation is ramped out.

Static torque relations used (rigid gearbox, from the derived static torque factors of the
plan; :math:`k_{on}`, :math:`k_{off}` per unit input torque, :math:`T_1` the oncoming
clutch's torque, :math:`T_e` the engine torque):

.. math::

    \\text{torque phase:}\\quad T_{out} = i_{old}\\,T_e - (i_{old} - i_{new})\\,T_1/|k_{on}|,
    \\qquad T_{off} = |k_{off}|\\,(T_e - T_1/|k_{on}|),

    \\text{speed phase:}\\quad T_{out} = i_{new}\\,T_1/|k_{on}|, \\qquad
    J\\,\\dot\\omega_{in} = T_e - T_1/|k_{on}|.

The path is written as the *drive level* :math:`D(t) = T_{out}(t)/i_{new}` [N m at the
input]: :math:`D = \\rho T_{in}` before the shift (:math:`\\rho = i_{old}/i_{new}`) and
:math:`D = T_{in}` after it.  It falls linearly over the planned torque and speed phases,
the torque phase ending at :math:`D_h` (at most the full-load torque), and the speed phase
reaching :math:`T_{in}` when the slip profile crosses zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from controllers.profiles import front_loaded

from .strategy import ShiftPlan

__all__ = ["OutputTorquePath", "StaticInversion", "TorqueInversion", "TrajectoryError", "TrajectorySettings"]


class TrajectoryError(ValueError):
    """A trajectory set up with a bad parameter, or for a shift it cannot do (named in the message)."""


def _positive(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v) \
            or not v > 0:
        raise TrajectoryError(f"trajectory setting {name} must be a positive number, found {v!r}")
    return float(v)


@dataclass(frozen=True)
class TrajectorySettings:
    """Shape of the planned shift (times [s]).

    Attributes
    ----------
    handover_time
        Duration of the oncoming clutch's ramp in the torque phase (the baselines take 0.2 s).
    exponent
        :math:`p` of the front-loaded slip profile of the speed phase (>= 2; 4 dissipates a
        third less than the quintic at the same torque and duration).
    boost
        Raise the engine above the driver's torque in the torque phase (within the full-load
        torque) to hold the output torque up during the handover; False: the engine stays at
        the driver's torque and only the speed phase shapes the output torque.
    path_exponent
        Shape of the output torque's fall in the speed phase: None for a straight line, a
        number :math:`q \\ge 2` for :func:`~controllers.profiles.front_loaded` with it (2: the
        smoothstep, zero slope at both ends; larger: more of the fall early, where the slip and
        so the heat per newton metre are largest).
    reinstatement_time
        ``REINST`` of a kick-down's or coast upshift's path [s] (:mod:`shift_control.kickdown`,
        :mod:`shift_control.coast_upshift`): how long the engine's reinstatement carries the output
        torque's last rise to the new gear's level after the oncoming clutch locked; None: the paths'
        default :data:`~shift_control.kickdown.REINSTATEMENT_TIME`.  A shorter one delivers the new
        gear's torque sooner (a kick-down's response) with a steeper rise.  Not used in a POUS.
    """

    handover_time: float = 0.12
    exponent: float = 4.0
    boost: bool = True
    path_exponent: float | None = None
    reinstatement_time: float | None = None

    def __post_init__(self):
        _positive("handover_time", self.handover_time)
        if isinstance(self.exponent, bool) or not isinstance(self.exponent, (int, float)) or not self.exponent >= 2:
            raise TrajectoryError(f"trajectory setting exponent must be a number >= 2, found {self.exponent!r}")
        if self.path_exponent is not None and (isinstance(self.path_exponent, bool) or not isinstance(
                self.path_exponent, (int, float)) or not self.path_exponent >= 2):
            raise TrajectoryError(f"trajectory setting path_exponent must be None or a number >= 2, found "
                                  f"{self.path_exponent!r}")
        if self.reinstatement_time is not None:
            _positive("reinstatement_time", self.reinstatement_time)
        if not isinstance(self.boost, bool):
            raise TrajectoryError(f"trajectory setting boost must be True or False, found {self.boost!r}")


def _root(f, x0: float) -> float:
    """Root of the affine function ``f`` (two evaluations: the secant through ``x0`` and ``1.1 x0``)."""
    x1 = 1.1 * x0 if x0 else 1.0
    f0, f1 = f(x0), f(x1)
    if f1 == f0:
        raise TrajectoryError("the torque inversion does not depend on the output torque")
    return x0 - f0 * (x1 - x0) / (f1 - f0)


class TorqueInversion(Protocol):
    """Actuator torques that give a planned gearbox output torque (see :class:`StaticInversion`)."""

    def torque_phase_engine(self, output_torque: float, oncoming: float, output_acceleration: float) -> float:
        """Engine torque [N m] for ``output_torque`` [N m] with the oncoming clutch at ``oncoming`` [N m]."""

    def speed_phase(self, output_torque, input_acceleration, output_acceleration):
        """``(oncoming clutch torque, engine torque)`` [N m] for the output torque and both accelerations."""


class StaticInversion:
    """The rigid, inertia-free relations of the module docstring (a reference and a fallback).

    Parameters
    ----------
    plan
        The shift: ratios and static torque factors.
    input_inertia
        :math:`J` at the input in the speed phase [kg m^2] (:math:`J\\dot\\omega_{in}` is added
        to the engine torque).
    """

    def __init__(self, plan: ShiftPlan, input_inertia: float | None = None):
        self.i_old, self.i_new = plan.from_ratio, plan.to_ratio
        self.k_on = abs(plan.oncoming_static)
        self.J = plan.input_inertia if input_inertia is None else float(input_inertia)

    def torque_phase_engine(self, output_torque: float, oncoming: float, output_acceleration: float = 0.0) -> float:
        """:math:`T_e = (T_{out} + (i_{old} - i_{new}) T_1/|k_{on}|)/i_{old}`."""
        return (output_torque + (self.i_old - self.i_new) * oncoming / self.k_on) / self.i_old

    def speed_phase(self, output_torque, input_acceleration, output_acceleration=0.0):
        """:math:`T_1 = |k_{on}| T_{out}/i_{new}`, :math:`T_e = T_{out}/i_{new} + J\\dot\\omega_{in}`."""
        drive = np.asarray(output_torque, dtype=float) / self.i_new
        return self.k_on * drive, drive + self.J * np.asarray(input_acceleration, dtype=float)


class OutputTorquePath:
    """The planned drive level :math:`D(t)` of one power-on upshift, and the requests that follow it.

    One instance serves one shift: :class:`~shift_control.closed_loop.ShiftController` calls
    :meth:`start_torque_phase` and :meth:`torque_phase`, the speed-phase law
    :meth:`start_speed_phase`, :meth:`drive` and :meth:`engine_bounds`, the reinstatement
    :meth:`reinstatement_cut`.

    Parameters
    ----------
    plan
        The shift (a power-on upshift).
    settings
        :class:`TrajectorySettings`.
    max_engine_torque
        Largest engine torque over the shift's speed range (full load) [N m].
    max_cut_fraction
        The engine torque stays at or above :math:`(1 - c_{max}) T_{in}` [-].
    hold_margin, hold_offset
        The offgoing clutch is asked for ``hold_margin`` times the torque it must carry plus
        nothing (torque phase) [-]; ``hold_offset`` [N m] is not added while it releases.
    speed_time
        Planned speed-phase duration :math:`T` [s] (the slip profile's).
    lead
        Delay of the clutch actuators (dead time plus time constant) [s]: the offgoing
        request looks this far ahead.
    inversion
        Turns the planned output torque into actuator torques (:class:`TorqueInversion`;
        default :class:`StaticInversion`; the MIMO MPC passes the inversion of the derived
        gearbox modes, :class:`shift_control.prediction.ModelInversion`).

    Raises
    ------
    TrajectoryError
        For a shift that is not a power-on upshift or bad numbers.
    """

    def __init__(self, plan: ShiftPlan, settings: TrajectorySettings = TrajectorySettings(), *,
                 max_engine_torque: float, max_cut_fraction: float = 0.8, hold_margin: float = 1.3,
                 speed_time: float = 0.4, inversion: TorqueInversion | None = None, lead: float = 0.02):
        if not isinstance(plan, ShiftPlan):
            raise TrajectoryError(f"plan must be a ShiftPlan, found {type(plan).__name__}")
        if plan.shift_type.value != "POUS":
            raise TrajectoryError(f"the output-torque trajectory is for power-on upshifts; "
                                  f"{plan.from_gear}->{plan.to_gear} is a {plan.shift_type.value}")
        if not isinstance(settings, TrajectorySettings):
            raise TrajectoryError(f"settings must be TrajectorySettings, found {type(settings).__name__}")
        self.plan, self.settings = plan, settings
        self.T_in = abs(plan.input_torque)
        self.T_max = _positive("max_engine_torque", max_engine_torque)
        if self.T_max < self.T_in:
            raise TrajectoryError(f"max_engine_torque {self.T_max} N m is below the input torque {self.T_in} N m")
        self.cmax = float(max_cut_fraction)
        self.hold_margin = float(hold_margin)
        self.speed_time = _positive("speed_time", speed_time)
        self.lead = _positive("lead", lead)
        self.i_old, self.i_new = plan.from_ratio, plan.to_ratio
        self.k_on, self.k_off = abs(plan.oncoming_static), abs(plan.offgoing_static)
        self.inversion = StaticInversion(plan) if inversion is None else inversion
        self.a_out = plan.output_acceleration
        self.P0 = self.i_old * self.T_in
        # the output torque before and after the shift at the driver's engine torque, as the
        # inversion sees it (with the inertia torque of the accelerating drivetrain)
        self.P_old = _root(lambda P: self.inversion.torque_phase_engine(P, 0.0, float(self.output_acceleration(P)))
                           - self.T_in, self.P0)
        self.P_new = _root(lambda P: float(self.inversion.speed_phase(
            P, self.i_new * self.output_acceleration(P), self.output_acceleration(P))[1]) - self.T_in,
            self.i_new * self.T_in)
        self.D_end = self.P_new / self.i_new
        h = settings.handover_time
        P_h = self.P_old - (self.P_old - self.P_new) * h / (h + self.speed_time)
        self.D_h = min(self.T_max, P_h / self.i_new) if settings.boost else self.D_end
        self.on_h = float(self.inversion.speed_phase(self.i_new * self.D_h, self.i_new * self.output_acceleration(
            self.i_new * self.D_h), self.output_acceleration(self.i_new * self.D_h))[0])
        self.t_torque: float | None = None
        self.t_speed: float | None = None
        self.t_land: float | None = None
        self.D_speed = self.D_h
        self._threshold: float | None = None  # the phase machine's end of the torque phase [N m]
        self._offgoing_last: float | None = None  # the last torque-phase sample's |offgoing torque| [N m]

    def output_acceleration(self, output_torque):
        """Output-shaft acceleration expected at ``output_torque`` [rad/s^2]: the plan's, scaled with the torque.

        With no input torque before the shift (a drive cycle's upshift at zero torque, planned
        as a power-on upshift) there is nothing to scale by: the plan's acceleration.
        """
        if self.P0 == 0.0:
            return self.a_out + 0.0 * np.asarray(output_torque, dtype=float)
        return self.a_out * np.asarray(output_torque, dtype=float) / self.P0

    # --- torque phase -----------------------------------------------------------------------
    def start_torque_phase(self, t: float, dt: float = 0.01, end_threshold: float | None = None) -> None:
        """The torque phase begins at ``t`` [s]; requests are held for ``dt`` [s].

        ``end_threshold`` [N m]: the offgoing torque below which the phase machine ends the
        phase (``PhaseMachine.torque_threshold``, :class:`~shift_control.strategy.PhaseMachine`), for
        :meth:`speed_phase_origin`; None: the speed phase starts when the phase machine says.
        """
        self.t_torque = float(t)
        self._dt = _positive("dt", dt)
        self._last_capacity = None
        self._threshold = None if end_threshold is None else _positive("end_threshold", end_threshold)
        self._offgoing_last = None

    def torque_phase_output(self, t: float) -> float:
        """Planned gearbox output torque over the handover [N m]: from the old gear's level to :math:`i_{new}D_h`."""
        r = min(1.0, max(0.0, (t - self.t_torque) / self.settings.handover_time))
        return self.P_old + r * (self.i_new * self.D_h - self.P_old)

    def torque_phase(self, t: float, on_start: float, oncoming_capacity: float, fill: float,
                     offgoing_torque: float | None = None):
        """Requests ``(oncoming, offgoing, cut)`` [N m] in the torque phase at ``t``.

        ``offgoing_torque`` [N m], the measured one, is kept for :meth:`speed_phase_origin`.

        The oncoming clutch ramps from its request at the phase's start to
        :math:`|k_{on}| D_h` in ``handover_time``; the engine is set from the *measured*
        oncoming capacity so that the output torque follows :meth:`torque_phase_output`
        (module docstring); the offgoing clutch is asked for ``hold_margin`` times what it
        must carry beside the oncoming clutch.  The cut is negative when the engine is raised.
        """
        if offgoing_torque is not None:
            self._offgoing_last = abs(float(offgoing_torque))
        r = min(1.0, max(0.0, (t - self.t_torque) / self.settings.handover_time))
        on = on_start + r * (max(self.on_h, fill) - on_start)
        # the engine torque is held over the coming sample while the oncoming capacity goes on
        # rising: set it for the capacity expected in the middle of the sample (extrapolated)
        T1 = max(0.0, oncoming_capacity)
        T1_mid = T1 + 0.5 * max(0.0, T1 - self._last_capacity) if self._last_capacity is not None else T1
        self._last_capacity = T1
        out = self.torque_phase_output(t + 0.5 * self._dt)
        engine = self._engine_limits(self.inversion.torque_phase_engine(out, T1_mid,
                                                                        float(self.output_acceleration(out))))
        # the offgoing clutch is asked for what it will have to carry ``lead`` ahead, with the
        # oncoming clutch at its request of then: the release lags its request by more than the
        # apply (dead time, lag, the pressure falling through the kiss point), and so its capacity
        # is gone when the handover completes (no tie-up when the engine starts the speed change)
        r_ahead = min(1.0, max(0.0, (t + self.lead - self.t_torque) / self.settings.handover_time))
        on_ahead = on_start + r_ahead * (max(self.on_h, fill) - on_start)
        ahead = self.torque_phase_output(t + self.lead)
        engine_ahead = self._engine_limits(self.inversion.torque_phase_engine(
            ahead, on_ahead, float(self.output_acceleration(ahead))))
        off = self.hold_margin * self.k_off * max(0.0, engine_ahead - on_ahead / self.k_on)
        return on, off, self.T_in - engine

    def _engine_limits(self, engine: float) -> float:
        return min(max(engine, (1.0 - self.cmax) * self.T_in), self.T_max)

    # --- speed phase ------------------------------------------------------------------------
    def handover_drive(self, oncoming_capacity: float, offgoing_torque: float) -> float:
        """The drive level [N m] the gearbox carries when the torque phase ends, the offgoing clutch's share included.

        The torque phase ends on a threshold of the offgoing torque, i.e. in whichever sample it
        falls below it; the offgoing clutch may still carry a few newton metres then.  With both
        clutches holding (rigid gearbox, static torque factors of the plan)

        .. math::

            T_{out} = i_{new}\\,T_1/|k_{on}| + i_{old}\\,T_{off}/|k_{off}|, \\qquad
            D_0 = T_{out}/i_{new} = T_1/|k_{on}| + \\rho\\,T_{off}/|k_{off}|,

        (:math:`\\rho = i_{old}/i_{new}`, :math:`T_{off}` signed as the planned offgoing torque).
        Starting the speed phase's path there asks the oncoming clutch to take the offgoing
        clutch's remaining share over, and makes the start continuous in that share: a sample
        earlier the capacity is lower by about what the offgoing share is higher, and
        :math:`D_0` (the output torque being delivered) is the same.  Starting it at
        :math:`T_1/|k_{on}|` alone would drop the output by :math:`i_{old} T_{off}/|k_{off}|`
        at the handover, by an amount set by the sample the threshold falls in.

        Parameters
        ----------
        oncoming_capacity
            Measured capacity of the oncoming clutch :math:`T_1` [N m].
        offgoing_torque
            Measured torque of the offgoing clutch [N m].
        """
        sign = math.copysign(1.0, self.plan.offgoing_torque) if self.plan.offgoing_torque else 1.0
        return max(0.0, float(oncoming_capacity)) / self.k_on + self.i_old / self.i_new * sign * float(
            offgoing_torque) / self.k_off

    def speed_phase_origin(self, t: float, offgoing_torque: float) -> float:
        """Time origin [s] of the speed phase's slip profile and drive path when the phase machine starts it at ``t``.

        The phase machine ends the torque phase in the first sample whose offgoing torque is
        below the threshold :math:`T_{th}`, so the start moves by a whole sample :math:`h` when
        a small change of the plant moves the crossing over a sample instant.  The crossing
        itself moves continuously: interpolated between the last torque-phase sample
        (:math:`|T_{off}| = T_{-1} \\ge T_{th}`, at :math:`t - h`) and this one
        (:math:`T_0 < T_{th}`),

        .. math::

            t_c = t - h\\,\\frac{T_{th} - T_0}{T_{-1} - T_0} \\in (t - h,\\ t],
            \\qquad t_0 = t_c + h \\in (t,\\ t + h],

        and the profile and path start one sample after it, i.e. never before ``t``: until
        :math:`t_0` the slip reference holds and the engine stays at the handover level, so the
        engine cut comes in continuously with the plant instead of as a step in the sample the
        threshold happens to fall in.  ``t`` itself when no threshold was given, when the last
        torque-phase offgoing torque is unknown, or when the phase ended on its timeout
        (:math:`T_0 \\ge T_{th}`).

        Parameters
        ----------
        t
            Time the phase machine started the speed phase [s].
        offgoing_torque
            Measured offgoing torque at ``t`` [N m].
        """
        threshold, last = self._threshold, self._offgoing_last
        now = abs(float(offgoing_torque))
        if threshold is None or last is None or not now < threshold or last <= now:
            return float(t)
        crossed = t - self._dt * min(1.0, max(0.0, (threshold - now) / (last - now)))
        return crossed + self._dt

    def start_speed_phase(self, t: float, drive: float, duration: float, landing: float) -> None:
        """The speed phase begins at ``t`` [s] at the drive level ``drive`` [N m].

        The level then falls linearly to :math:`T_{in}` at ``t + landing * duration``, when the
        slip profile (of ``duration`` [s]) crosses zero.
        """
        self.t_speed = float(t)
        self.D_speed = min(max(float(drive), self.D_end), self.T_max)
        self.t_land = self.t_speed + max(landing, 1e-3) * float(duration)

    def drive(self, t) -> np.ndarray:
        """Planned drive level :math:`D(t)` in and after the speed phase [N m] (numbers or arrays)."""
        t = np.asarray(t, dtype=float)
        r = np.clip((t - self.t_speed) / (self.t_land - self.t_speed), 0.0, 1.0)
        if self.settings.path_exponent is not None:
            r = front_loaded(r, self.settings.path_exponent)
        return self.D_speed + r * (self.D_end - self.D_speed)

    def engine_bounds(self, input_torque: float | None = None) -> tuple[float, float]:
        r"""``(lowest, highest)`` engine torque the speed phase may ask for [N m].

        The floor is :math:`(1 - c_{max})\,T_{in}` of the torque the path was planned on and, given
        ``input_torque`` (the torque the engine gives now [N m]), of that too: an engine giving more than the plan
        (a TCU that planned on a torque it believed low) was otherwise cut by more than :math:`c_{max}` of its
        torque (session 13: 80.4 % on a learning drive's 4 -> 5 at 70 N m, 11 violation samples).
        """
        lo = (1.0 - self.cmax) * self.T_in
        if input_torque is not None:
            lo = max(lo, (1.0 - self.cmax) * max(float(input_torque), 0.0))
        return lo, self.T_max

    # --- reinstatement ----------------------------------------------------------------------
    def reinstatement_cut(self, cut_at_lock: float, r: float, input_torque: float | None = None) -> float:
        """The cut [N m] in ``REINST``: the cut at lock-up faded out smoothly as ``r`` goes 0 -> 1.

        :math:`c = c_0 (1 + \\cos \\pi r)/2`: the clutch is locked, so the engine torque goes
        straight to the output and the fade has zero slope at both ends (no step in jerk).  Given
        ``input_torque`` (the torque the engine gives now, before the cut [N m]) the engine stays at or above
        :meth:`engine_bounds`' floor of it: the fade starts flat, and an engine whose torque falls with its speed
        after the lock was otherwise cut by more than :math:`c_{max}` of it (80.7 % in a 3 -> 4 at 70 N m planned
        10 % low, session 14).
        """
        r = min(max(r, 0.0), 1.0)
        cut = cut_at_lock * 0.5 * (1.0 + math.cos(math.pi * r))
        if input_torque is None:
            return cut
        return min(cut, max(0.0, float(input_torque) - self.engine_bounds(input_torque)[0]))
