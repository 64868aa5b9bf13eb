"""A planned output-torque path for power-off upshifts (coast upshifts, PFUS), shared by the phases of a MIMO shift.

A coast upshift runs the STS sequence like a kick-down: in ``SPEED`` the offgoing clutch slips
and the engine's drag :math:`T_{in} < 0` pulls the input down to the new gear's synchronous
speed, then ``TORQUE`` hands the torque over to the oncoming clutch.  The output torque goes
from the old gear's drag level :math:`i_{old} T_{in}` to the new gear's :math:`i_{new} T_{in}`
(both negative, the car is braked).  The shared phases let the offgoing clutch break loose from
a 30 % hold margin (a stick-slip spike) and hand over on ramps in which the oncoming clutch's
torque reverses as it locks.

The path is :class:`~shift_control.kickdown.KickDownPath`'s plan in the torque *magnitudes*
(:math:`T' = -T`, every torque of the shift is a braking one): with
:math:`T'_{in} = |T_{in}|`, the old and new gear's levels :math:`i_{old} T'_{in}` and
:math:`P'_{new} = i_{new} T'_{in}`, the engine's "cut" :math:`T'_{in} - E'` is a *raise* of the
engine above its drag, and the same static relations hold,

.. math::

    T'_{out} = i_{old} X' + i_{new} Y', \\qquad J\\,\\dot\\omega_{in} = -(E' - X' - Y'),

so the input falls while the engine's drag exceeds what the slipping offgoing clutch returns to it.
The phases (no gear or element names; ratios, static factors, inertia and friction from the plan
and the packs):

* ``PREP``: the offgoing clutch is lowered to :data:`COAST_RELEASE_MARGIN` above its break-loose
  point :math:`(1 + m)|k_{off}| T'_{in}/r_s`;
* **release** (``SPEED``, open loop): the engine is raised a fraction ``pre_cut`` of the way
  towards :math:`r_s D'` (unloading the locked clutch, the output following it smoothly), the
  clutch asked for its measured torque over :math:`r_s` down to just below break-loose;
* **flare** (:class:`CoastFlareProfile`: the kick-down's profile in magnitudes with the car's
  deceleration, tracked by the MIMO MPC): the clutch holds the level :math:`D'` that brings the
  input down by the slip left in the time left while the engine returns to its drag; the engine
  may be raised only a little above the plan (:meth:`CoastUpshiftPath.speed_engine_bounds`), so
  that the clutch, the only one of the two that brakes the car, carries the plan;
* **landing**: the output starts towards :math:`P'_{new}` along one smoothstep, the engine is
  raised to the clutch's torque so that the input lands with zero slip rate;
* **handover** (``TORQUE``, begun when the oncoming clutch locks:
  :meth:`CoastUpshiftPath.phase_settings`) and **reinstatement** (``REINST``): the oncoming clutch
  built at once, the offgoing one released as it builds, the engine (raised above the drag, at most
  to full load) holding the output on the smoothstep to the new gear's drag level.  Before it
  locks the kiss-filled oncoming clutch slips the other way and pushes the car, so the offgoing
  clutch must hold until the lock: with the lock the output is continuous,
  :math:`i_{old} X' + i_{new} Y' = i_{new} E' + (i_{old} - i_{new}) X'` for :math:`E' = X' + Y'`.

The engine may go from its drag (:math:`E' = T'_{in}`) up to full load (:math:`E' = -T_{full}`),
so :meth:`CoastUpshiftPath.engine_bounds` replaces the kick-down's cut limit; the requests'
engine intervention is returned with the real sign (negative: the engine is raised).  Nothing of
:mod:`shift_control.kickdown` is changed: this module subclasses its path (and its profile, whose
``__init__`` has no output acceleration), so the hooks that run a kick-down's path in
:class:`~shift_control.closed_loop.ShiftController` and the MIMO
:class:`~shift_control.speed_laws.MPCSpeedLaw` run this one too (the law's engine range is narrowed
through ``speed_engine_bounds``).  :func:`~shift_control.registry.build` plans it for ``mimo_mpc`` in
a PFUS with a full-load torque and the converter locked (``ShiftContext.lockup_open``: through an
open converter the engine torque does not reach the input as planned, as for the kick-down).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .kickdown import (
    REINSTATEMENT_TIME,
    RELEASE_MARGIN,
    FlareProfile,
    KickDownError,
    KickDownPath,
    _pack,
    _smooth,
    _State,
    actuator_lead,
    reinstatement_time,
)
from .kickdown import _number as _kickdown_number
from .strategy import ShiftPlan

__all__ = ["CoastFlareProfile", "CoastUpshiftError", "CoastUpshiftPath", "coast_upshift_path"]


class CoastUpshiftError(KickDownError):
    """A coast-upshift path set up with a bad parameter, or for a shift that is not a power-off upshift."""


_number = functools.partial(_kickdown_number, error=CoastUpshiftError, path="coast-upshift")


LOCK_BAND = 0.02
"""Slip [rad/s] below which a coast upshift's speed phase ends (:meth:`CoastUpshiftPath.phase_settings`; the phase
machine also ends it when the oncoming clutch locks or its slip changes sign): the shared 10 rpm (1.05 rad/s) band
ended it with the oncoming clutch still slipping."""

COAST_RELEASE_MARGIN = 0.5
"""``PREP``: the offgoing clutch held 50 % above its break-loose point (the kick-down's 15 % is too little while
coasting: the oncoming clutch's fill transient loads the offgoing clutch by up to 45 % of its coasting torque,
5 -> 6 at 2500 rpm: 20.0 -> 28.5 N m, and broke it loose at once; peak jerk 1.75 -> 1.17 m/s^3 with 50 %, measured
with a provisional tuning before the per-pair searches)."""

COAST_RELEASE_TIME = 0.3
"""The release's duration [s] (the kick-down's 0.08 s): the offgoing clutch lowered from its margin to just below
break-loose past the oncoming clutch's fill transient (5 -> 6 at 2500 rpm with the 50 % margin: 1.17 -> 1.04 m/s^3,
the same provisional tuning)."""

ENGINE_ALLOWANCE = 0.1
"""How far above its planned torque the MIMO MPC may raise the engine in the speed phase, as a fraction of the
drag [-] (:meth:`CoastUpshiftPath.speed_engine_bounds`)."""

HANDOVER_END_FRACTION = 0.05
"""The handover ends when the offgoing clutch carries less than this fraction of its old-gear torque [-]."""


class CoastFlareProfile(FlareProfile):
    r""":class:`~shift_control.kickdown.FlareProfile` in torque magnitudes, with the car's deceleration.

    The kick-down's profile leaves out the output's acceleration; a coast upshift's drag is small
    (20-30 N m) and the car's deceleration, which the clutch's braking torque sets, moves the new
    gear's synchronous speed about as much as the torques move the input.  With the car's inertia
    at the output :math:`J_v` and the plan's output acceleration :math:`a_{new}` at the new gear's
    drag level :math:`P'_{new}`, the car decelerates at
    :math:`a(t) = a_{new} - (P'(t) - P'_{new})/J_v`, :math:`P' = i_{old} X'` in the flare, and the
    slip rate is (:math:`m = -1`, an upshift; :math:`E', X'` magnitudes)

    .. math:: \dot s = -\frac{E' - X'}{J\,G} - \frac{i_{new}\,a(t)}{G}.

    So that the input lands with zero slip rate, the engine lands at
    :math:`E'(t_4) = X'(t_4) - J\,i_{new}\,a(t_4)` instead of the kick-down's :math:`X'(t_4)`.
    ``car`` is :math:`(a_{new}, i_{new}, J_v, G)` [rad/s^2, -, kg m^2, -]; everything else is the
    kick-down's profile (its ``__init__`` and ``engine`` are replaced: they have no output acceleration).
    """

    def __init__(self, *args, car: tuple[float, float, float, float] = (0.0, 1.0, math.inf, 1.0), **kw):
        self.a_new, self.i_new, self.J_v, self.G = (float(v) for v in car)
        super().__init__(*args, **kw)
        self._rate = self._rate + self.drift(self._t)
        self._s = self.w_start + np.concatenate(([0.0], np.cumsum(0.5 * (self._rate[1:] + self._rate[:-1])
                                                                  * np.diff(self._t))))

    def acceleration(self, t):
        """The car's output acceleration :math:`a(t)` [rad/s^2] along the plan."""
        return self.a_new - (self.i_old * self.clutch(t) - self.P_new) / self.J_v

    def drift(self, t):
        """The slip rate the car's deceleration adds, :math:`-i_{new} a(t)/G` [rad/s^2]."""
        return -self.i_new * self.acceleration(t) / self.G

    def engine(self, t):
        """:math:`E'(t)` [N m]: the kick-down's, landing at :math:`X'(t_4) - J i_{new} a(t_4)` (zero slip rate)."""
        t = np.asarray(t, dtype=float)
        t1, t2, t3, t4 = self._knots
        e4 = float(self.clutch(t4)) - self.J * self.i_new * float(self.acceleration(t4))
        rise = self.E1 + (self.T_in - self.E1) * _smooth((t - t1) / (t2 - t1))
        land = self.T_in + (e4 - self.T_in) * _smooth((t - t3) / (t4 - t3))
        return np.where(t < t2, rise, np.where(t < t3, self.T_in, land))


class CoastUpshiftPath(KickDownPath):
    r"""The planned output torque of one power-off upshift, and the requests that follow it.

    The same interface and phase plan as :class:`~shift_control.kickdown.KickDownPath` (its
    docstring and the module's), run on torque magnitudes: internally ``T_in`` is
    :math:`|T_{in}|` [N m], an engine torque :math:`E'` is :math:`-T_e`, and the cut the
    kick-down computes, :math:`T'_{in} - E'`, is returned as the real intervention
    :math:`-(T'_{in} - E') = T_{in} - T_e` [N m] (negative: the engine raised above its drag).

    Parameters
    ----------
    plan
        The shift (a power-off upshift: STS, input torque :math:`T_{in} < 0`, :math:`i_{old} > i_{new} > 0`).
    max_engine_torque
        Full-load torque [N m] the engine may be raised to (>= 0).
    vehicle_inertia
        The car's inertia at the gearbox output [kg m^2] (:func:`~shift_control.prediction.vehicle_output_inertia`):
        the flare's car deceleration follows the clutch's braking torque (:class:`CoastFlareProfile`); inf: the
        plan's output acceleration throughout.
    handover_time, reinst_time, lead, release_margin, oncoming_margin, handover_factor
        As :class:`~shift_control.kickdown.KickDownPath`'s.
    static_ratio, release_time, pre_cut, fractions, dt
        As :class:`~shift_control.kickdown.KickDownPath`'s.

    Raises
    ------
    CoastUpshiftError
        For a shift that is not a power-off upshift or a bad number.
    """

    car_on_output = True
    """The MIMO law predicts with the car lumped on the output (:class:`~shift_control.speed_laws.MPCSpeedLaw`'s
    ``J_vehicle``): with the gearbox alone the offgoing clutch moved the light output member and its effect on the
    input had the wrong sign, so the MPC dropped the clutch and raised the engine (the shaft torque pushing the car)."""

    def __init__(self, plan: ShiftPlan, *, max_engine_torque: float, vehicle_inertia: float = math.inf,
                 handover_time: float = 0.06,
                 reinst_time: float = REINSTATEMENT_TIME, lead: float = 0.045, release_margin: float = RELEASE_MARGIN,
                 oncoming_margin: float = 1.2, handover_factor: float = 0.9, static_ratio: float = 1.0,
                 release_time: float = 0.08, pre_cut: float = 0.3, fractions: tuple[float, float] = (0.4, 0.3),
                 dt: float = 0.01):
        if not isinstance(plan, ShiftPlan):
            raise CoastUpshiftError(f"plan must be a ShiftPlan, found {type(plan).__name__}")
        if plan.shift_type.value != "PFUS":
            raise CoastUpshiftError(f"the coast-upshift path is for power-off upshifts; {plan.from_gear}->"
                                    f"{plan.to_gear} at {plan.input_torque} N m is a {plan.shift_type.value}")
        T_in = float(plan.input_torque)
        if not T_in < 0.0:
            raise CoastUpshiftError(f"a coast upshift needs a drag torque T_in < 0; the {plan.from_gear}->"
                                    f"{plan.to_gear} has {T_in:g} N m")
        self.plan = plan
        self.T_in = -T_in
        self.i_old, self.i_new = float(plan.from_ratio), float(plan.to_ratio)
        if not self.i_old > self.i_new > 0:
            raise CoastUpshiftError(f"an upshift needs i_old > i_new > 0; the {plan.from_gear}->{plan.to_gear} "
                                    f"has i_old {self.i_old:g}, i_new {self.i_new:g}")
        self.k_on, self.k_off = abs(plan.oncoming_static), abs(plan.offgoing_static)
        self.full_load = _number("max_engine_torque", max_engine_torque, strict=False)
        self.J_v = math.inf if vehicle_inertia == math.inf else _number("vehicle_inertia", vehicle_inertia)
        self.cmax = 1.0 + self.full_load / self.T_in  # the raise to full load as a "cut" of the magnitude
        self._set_phases(handover_time=handover_time, reinst_time=reinst_time, lead=lead, release_margin=release_margin,
                         oncoming_margin=oncoming_margin, handover_factor=handover_factor, static_ratio=static_ratio,
                         release_time=release_time, pre_cut=pre_cut, fractions=fractions, dt=dt)

    _error = CoastUpshiftError
    _path = "coast-upshift"
    _profile = CoastFlareProfile

    # --- bounds and signs -------------------------------------------------------------------
    def engine_bounds(self) -> tuple[float, float]:
        """``(lowest, highest)`` engine torque *magnitude* :math:`E' = -T_e` [N m]: full load raised, the drag."""
        return -self.full_load, self.T_in

    def _flare_settings(self, pid) -> dict:
        r"""The kick-down's flare settings in magnitudes, with the car (:class:`CoastFlareProfile`) and
        :math:`D' \ge 0`: the flare is lengthened until its clutch level is not negative (the kick-down's bound is
        its cut limit; a slipping clutch cannot push the input down, and a too short flare solved :math:`D' < 0`).
        Then also :math:`E_1 \ge (1 - p) T'_{in} > 0`; the landing may raise the engine further, within the law's
        bounds.  :meth:`KickDownPath.start_speed_phase <shift_control.kickdown.KickDownPath.start_speed_phase>`
        raises a :class:`~shift_control.kickdown.KickDownError` when no flare keeps the clutch level and the
        engine within the bounds."""
        car = (float(self.plan.output_acceleration), self.i_new, self.J_v, pid.G)
        return {"T_in": self.T_in, "J": self.J, "mG": pid.G, "car": car, "i_old": self.i_old, "P_new": self.P_new,
                "L": self.rise_time, "static_ratio": self.static_ratio, "lowest": 0.0,
                "pre_cut": self.pre_cut, "fractions": self.fractions,
                "what": f"{self.plan.from_gear}->{self.plan.to_gear} at {-self.T_in:g} N m"}

    def start_torque_phase(self, t: float, dt: float, offgoing_capacity: float, oncoming_capacity: float) -> None:
        """The torque phase begins at ``t`` [s] with the clutches' measured capacities [N m].

        The path continues from the output torque magnitude the two slipping clutches give,
        :math:`P'_{land} = i_{old} C_{off}/|k_{off}| - i_{new} C_{on}/|k_{on}|`: before it locks, the filled
        oncoming clutch slips the other way (the input is above the new gear's speed) and pushes the car
        (the kick-down's adds it and clips at the new gear's level; here the path may also fall to it).
        """
        self._dt = _number("dt", dt)
        x_off = _number("offgoing_capacity", offgoing_capacity, strict=False) / self.k_off
        x_on = _number("oncoming_capacity", oncoming_capacity, strict=False) / self.k_on
        self._s = _State(t_torque=float(t), t_last=float(t), P_land=self.i_old * x_off - self.i_new * x_on)

    def phase_settings(self, base=None):
        """The phase machine's settings of the path (``base``, default :class:`~shift_control.strategy.PhaseSettings`).

        Besides the path's ``reinst_time``: the speed phase runs until the oncoming clutch locks
        (or its slip changes sign; ``slip_band`` :data:`LOCK_BAND`), and the handover until the
        offgoing clutch's torque is below :data:`HANDOVER_END_FRACTION` of its old-gear torque
        (``torque_threshold`` 0).  With the shared 10 rpm band and 5 N m the speed phase ended
        with the oncoming clutch still slipping at its kiss level, pushing the car, and the handover
        at once (a coasting offgoing clutch carries 5-15 N m): the offgoing clutch was dropped before
        the oncoming one could brake the car (4 -> 5 at 2500 rpm: shaft torque -27 -> +12 -> -50 N m).
        """
        from dataclasses import replace

        from .strategy import PhaseSettings

        return replace(PhaseSettings() if base is None else base, reinst_time=self.t_r, slip_band=LOCK_BAND,
                       torque_threshold=0.0, torque_threshold_fraction=HANDOVER_END_FRACTION)

    def speed_engine_bounds(self, t: float, lo: float, hi: float) -> tuple[float, float]:
        """The speed phase's engine range at ``t`` [N m], within the law's ``(lo, hi)``: raised at most
        :data:`ENGINE_ALLOWANCE` of the drag above the planned engine torque.

        The engine and the offgoing clutch both move the input, but only the clutch brakes the car: left free
        the MIMO MPC raised the engine to the drag's level above it and let the clutch go (5 -> 6 at 2500 rpm:
        the offgoing clutch at 0.1 instead of the planned 8.3 N m, the shaft torque pushing the car at
        +9 N m instead of braking it at -26 N m, peak jerk 3.0 x the PID's); bounded, the clutch carries the plan.
        """
        planned = float(self.speed_engine(float(t)))
        return lo, min(hi, max(lo, planned + ENGINE_ALLOWANCE * self.T_in))

    def speed_engine(self, t):
        """The flare's engine torque :math:`T_e = -E'(t)` [N m] (real sign; numbers or arrays)."""
        return -np.asarray(super().speed_engine(t), dtype=float)

    def release_request(self, t: float, carried: float) -> tuple[float, float]:
        """``(offgoing request, intervention)`` [N m] of the release (the kick-down's, the intervention signed)."""
        off, cut = super().release_request(t, carried)
        return off, -cut

    def torque_phase(self, t: float, on_start: float, oncoming_capacity: float, offgoing_capacity: float,
                     fill: float = 0.0) -> tuple[float, float, float]:
        """Requests ``(oncoming, offgoing, intervention)`` [N m] of the handover (the kick-down's, signed)."""
        on, off, cut = super().torque_phase(t, on_start, oncoming_capacity, offgoing_capacity, fill)
        return on, off, -cut

    def reinstatement_cut(self, cut_at_start: float, r: float) -> float:
        """The intervention [N m] in ``REINST`` at its fraction ``r``: the rest of the path, ending at zero."""
        return -super().reinstatement_cut(-cut_at_start, r)


def coast_upshift_path(plan: ShiftPlan, settings, trajectory, *, max_engine_torque: float, params=None,
                       dt: float = 0.01, reinst_time: float | None = None) -> CoastUpshiftPath:
    """The :class:`CoastUpshiftPath` of a shift from the controller's settings groups.

    Parameters
    ----------
    plan
        The power-off upshift.
    settings
        :class:`~shift_control.pid_shift.PIDShiftSettings` (``handover_factor``).
    trajectory
        :class:`~shift_control.trajectory.TrajectorySettings` (its ``handover_time`` is the handover's).
    max_engine_torque
        Full-load torque [N m] the engine may be raised to.
    params
        Powertrain parameters (the clutches' actuator and packs); None: the thesis'.
    dt
        Sample time [s].
    reinst_time
        ``REINST`` duration [s]; default the trajectory's ``reinstatement_time``, else
        :data:`~shift_control.kickdown.REINSTATEMENT_TIME`.
    """
    t_r = reinstatement_time(trajectory, reinst_time)
    off = _pack(plan.offgoing, params)
    from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN

    from .prediction import vehicle_output_inertia

    return CoastUpshiftPath(plan, max_engine_torque=max_engine_torque,
                            vehicle_inertia=vehicle_output_inertia(params or DEFAULT_POWERTRAIN),
                            handover_time=trajectory.handover_time,
                            reinst_time=t_r, lead=actuator_lead(plan, params, dt), release_time=COAST_RELEASE_TIME,
                            handover_factor=settings.handover_factor, release_margin=COAST_RELEASE_MARGIN,
                            static_ratio=off.mu_static / off.mu_dynamic, dt=dt)
