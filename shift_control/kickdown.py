"""A planned output-torque path for power-on downshifts (kick-downs), shared by the phases of a MIMO shift.

A kick-down runs the STS sequence: in ``SPEED`` the offgoing clutch slips and lets the input
flare up to the new gear's synchronous speed, then ``TORQUE`` hands the torque over to the
oncoming clutch.  The gearbox output torque goes from the old gear's level :math:`i_{old} T_{in}`
through a dip (the input's inertia torque is taken from it while the clutch slips) to the new
gear's :math:`P_{new} = i_{new} T_{in}`.  The shared phases (the PID, and the MIMO MPC without
this path) hold the offgoing clutch 30 % above its torque until the speed phase, so it breaks
loose late and at once (the peak jerk of most kick-downs), and hand over on ramps while the
offgoing clutch slips at the full speed difference of the ratio step (about half the heat).

The path plans, from the plan's ratios, static torque factors, input inertia and the clutch's
friction (no gear or element names), what the MIMO MPC then tracks; the engine may only be cut,
to at most :math:`c_{max} T_{in}` below the driver's torque:

* ``PREP``: the offgoing clutch is lowered to ``release_margin`` above its break-loose point,
  :math:`(1 + m)|k_{off}| T_{in}/r_s` (a locked clutch holds :math:`r_s = \\mu_s/\\mu_d` times its
  capacity);
* **release** (``SPEED``, open loop, until the slip moves): the engine is cut a fraction
  ``pre_cut`` of the way to :math:`r_s D` (the output follows it smoothly while the clutch is
  locked), the clutch is asked for its *measured* torque over :math:`r_s`, from ``release_margin``
  above to :data:`RELEASE_UNDERSHOOT` below the break-loose point in ``release_time``;
* **flare** (``SPEED``, the MIMO MPC on :class:`FlareProfile`): from break-loose the clutch
  falls to the level :math:`D` and holds it while the engine returns to :math:`T_{in}`, so the
  output stays flat at :math:`i_{old} D`; :math:`D` is what flares the input by the slip left in
  the time left (the landing at the PID's profile's end, so both phases last alike);
* **landing**: the output's rise begins (the clutch follows it), and the engine falls to the
  clutch's torque so that the input lands with zero slip rate, absorbing the inertia torque;
* **handover** (``TORQUE``): the oncoming clutch is asked for ``oncoming_margin`` times its final
  torque in ``handover_time``; the offgoing clutch for what it still has to carry beside the
  oncoming clutch's measured capacity (times ``handover_factor``), and the engine is set from the
  offgoing clutch's measured capacity so that the output stays on the path;
* **reinstatement** (``REINST``, ``reinst_time``, longer than the shared 0.15 s: no clutch slips
  now, so a slow rise costs no heat): the engine torque, :math:`T_e = P/i_{new}`, carries the rest
  of the rise; the cut ends at zero with ``REINST``.

Static torque relations used (rigid gearbox, inertia-free; :math:`X = T_{off}/|k_{off}|`,
:math:`Y = T_{on}/|k_{on}|` the clutches' torques at the input):

.. math::

    T_{out} = i_{old} X + i_{new} Y, \\qquad J\\,\\dot\\omega_{in} = T_e - X - Y,

so in the flare (:math:`Y \\approx 0`) the output is the offgoing clutch's and the engine only
moves the input; in the handover with the input synchronous the offgoing clutch may let go to
:math:`X = (P - i_{new} Y)/i_{old}` and the engine that keeps :math:`T_{out} = P` is
:math:`T_e = (P + (i_{new} - i_{old}) X)/i_{new}`.  The rise is one smoothstep
:math:`S(\\tau) = 3\\tau^2 - 2\\tau^3` from the dip :math:`i_{old} D` to :math:`P_{new}`, begun in
the landing and continued from the measured output at the handover
(:math:`P_{land} = i_{old} X + i_{new} Y`), remapped so that it ends with ``REINST``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .strategy import ShiftPlan

__all__ = ["KickDownError", "KickDownPath", "actuator_lead", "kickdown_path", "reinstatement_time", "smoothstep"]


class KickDownError(ValueError):
    """A kick-down path set up with a bad parameter, or for a shift that is not a kick-down (named)."""


def _number(name: str, v: object, *, lo: float = 0.0, strict: bool = True, error: type[ValueError] = KickDownError,
            path: str = "kick-down") -> float:
    """``v`` as a float when it is a finite number above ``lo`` (at least, with ``strict`` False), else ``error``."""
    ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
    if not ok or not (v > lo if strict else v >= lo):
        rel = ">" if strict else ">="
        raise error(f"{path} setting {name} must be a finite number {rel} {lo:g}, found {v!r}")
    return float(v)


def smoothstep(tau: float) -> float:
    """:math:`S(\\tau) = 3\\tau^2 - 2\\tau^3` on :math:`\\tau` clipped to [0, 1] (zero slope at both ends)."""
    x = min(max(float(tau), 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass
class _Release:
    t0: float
    duration: float
    slip0: float
    E_bl: float = 0.0
    flare: FlareProfile | None = None


RELEASE_UNDERSHOOT = 0.05
"""At the release's end the offgoing clutch is asked for 5 % less than its break-loose point (it has broken loose)."""

RELEASE_SLIP = 0.5
"""Slip change [rad/s] (at least 1 % of the slip at the start) that tells the offgoing clutch has broken loose."""


class FlareProfile:
    """The slip profile of a kick-down's flare, from the planned engine and offgoing-clutch torques.

    After break-loose at :math:`t_1` the offgoing clutch carries :math:`X = D` [N m at the input]
    and the engine goes :math:`E_1 \\to T_{in}` (smoothstep over :math:`t_b`) and holds
    :math:`T_{in}` (:math:`t_h`): the input accelerates at :math:`\\dot\\omega = (E - X)/J` while
    the output torque stays at :math:`i_{old} D`.  The landing (:math:`t_c`) starts the output's
    rise to the new gear's level, one smoothstep over the landing and the planned handover and
    reinstatement :math:`L`:

    .. math::

        P(t) = i_{old} D + (P_{new} - i_{old} D)\\,S\\big((t - t_3)/(t_c + L)\\big), \\qquad
        X = P/i_{old},

    while the engine falls smoothly from :math:`T_{in}` to :math:`X(t_4)`, so that the input lands
    with zero slip rate, the engine absorbing the rest of the inertia torque.  :math:`D` solves
    :math:`\\int_{t_1}^{t_4} (E - X)\\,dt = J\\,mG\\,\\Delta s` (linear in :math:`D`; :math:`E_1 = r_s D`
    when planned before break-loose).  The slip falls as :math:`\\dot s = -(E - X)/(J\\,mG)` from
    :math:`|s_1|` to :math:`s_{end}` (the ``SpeedProfile`` interface: :meth:`value`,
    :meth:`derivative`, numbers or arrays).
    """

    def __init__(self, s1: float, s_end: float, t1: float, duration: float, E1: float | None, D: float, *,
                 T_in: float, J: float, mG: float, i_old: float, P_new: float, L: float, static_ratio: float = 1.0,
                 pre_cut: float = 1.0, fractions: tuple[float, float] = (0.25, 0.25), n: int = 400):
        self.w_start, self.w_end, self.t_start, self.duration = float(s1), float(s_end), float(t1), float(duration)
        self.T_in, self.D, self.J, self.i_old, self.P_new, self.L = T_in, float(D), J, i_old, P_new, L
        self.fractions = fractions
        self.E1 = T_in + pre_cut * (min(static_ratio * self.D, T_in) - T_in) if E1 is None else float(E1)
        self.X1 = self.E1 / static_ratio
        tb, th, tc = self.split(self.duration)
        self._knots = (self.t_start, self.t_start + tb, self.t_start + tb + th, self.t_start + self.duration)
        # the rise starts in the landing; the engine (at most T_in) lands the input where the clutch is, so the
        # clutch may reach at most LANDING_SHARE of the way from D to T_in by then (a longer rise if needed)
        share = LANDING_SHARE * max(T_in - self.D, 0.0) / max(P_new / i_old - self.D, 1e-9)
        self.tau_land = min(tc / (tc + L), _inverse_smooth(min(share, 1.0)))
        self._span = tc / max(self.tau_land, 1e-9)
        self._t = np.linspace(self.t_start, self.t_end, n + 1)
        self._rate = -(self.engine(self._t) - self.clutch(self._t)) / (J * mG)
        self._s = self.w_start + np.concatenate(([0.0], np.cumsum(0.5 * (self._rate[1:] + self._rate[:-1])
                                                                  * np.diff(self._t))))

    @classmethod
    def planned(cls, s1: float, s_end: float, t1: float, duration: float, E1: float | None, *, lowest: float,
                what: str = "", **kw) -> FlareProfile:
        """The profile whose :math:`D` lands it at ``s_end``, the flare lengthened until :math:`D, E_1 \\ge` ``lowest``.

        Raises
        ------
        KickDownError
            When no flare within 60 lengthenings of 10 % keeps the engine and the clutch level
            above ``lowest`` [N m] (``what`` names the shift).
        """
        T = float(duration)
        for _ in range(60):
            out = cls._landing_on(s_end, lambda D, T=T: cls(s1, s_end, t1, T, E1, D, **kw), kw["T_in"])
            if min(out.D, out.E1) >= lowest and out.D < kw["T_in"]:
                return out
            T *= 1.1
        raise KickDownError(f"no kick-down flare of the {what} within the engine bounds: the clutch level "
                            f"{out.D:.1f} N m or the engine {out.E1:.1f} N m is below {lowest:.1f} N m (or the level "
                            f"not below the driver's torque) even in {T:.2f} s; allow a larger cut or a longer phase")

    @staticmethod
    def _landing_on(s_end: float, make, T_in: float) -> FlareProfile:
        """The profile ``make(D)`` that ends at ``s_end``: secant steps on :math:`D` (nearly linear; 1e-9 rad/s)."""
        D0, D1 = 0.0, T_in
        p0, p1 = make(D0), make(D1)
        for _ in range(30):
            e0, e1 = p0._s[-1] - s_end, p1._s[-1] - s_end
            if abs(e1) < 1e-9 or e1 == e0:
                break
            D0, D1 = D1, D1 - e1 * (D1 - D0) / (e1 - e0)
            p0, p1 = p1, make(D1)
        return p1

    def split(self, T: float) -> tuple[float, float, float]:
        """``(t_b, t_h, t_c)`` [s]: the flare's fall, hold and landing (``fractions`` of ``T``)."""
        fb, fc = self.fractions
        return fb * T, (1.0 - fb - fc) * T, fc * T

    @property
    def t_end(self) -> float:
        """End of the flare [s]."""
        return self.t_start + self.duration

    def output(self, t):
        """Planned gearbox output torque :math:`P(t)` [N m] (from :math:`t_1` on; the torque phase continues it)."""
        t3 = self._knots[2]
        return self.i_old * self.D + (self.P_new - self.i_old * self.D) * _smooth((np.asarray(t, dtype=float) - t3)
                                                                                  / self._span)

    def clutch(self, t):
        """The offgoing clutch's torque :math:`X(t)` [N m at the input].

        :math:`X_1 \\to D` over :math:`t_b`, :math:`D` held, then :math:`P(t)/i_{old}` up to :math:`t_4`.
        """
        t = np.asarray(t, dtype=float)
        t1, t2, t3, t4 = self._knots
        fall = self.X1 + (self.D - self.X1) * _smooth((t - t1) / (t2 - t1))
        return np.where(t < t2, fall, np.where(t < t3, self.D, self.output(np.minimum(t, t4)) / self.i_old))

    def engine(self, t):
        """:math:`E(t)` [N m] (numbers or arrays): :math:`E_1` before, :math:`X(t_4)` after the flare."""
        t = np.asarray(t, dtype=float)
        t1, t2, t3, t4 = self._knots
        x4 = float(self.clutch(t4))
        rise = self.E1 + (self.T_in - self.E1) * _smooth((t - t1) / (t2 - t1))
        land = self.T_in + (x4 - self.T_in) * _smooth((t - t3) / (t4 - t3))
        return np.where(t < t2, rise, np.where(t < t3, self.T_in, land))

    def value(self, t):
        """Slip [rad/s] at ``t``."""
        return np.interp(t, self._t, self._s)

    def derivative(self, t):
        """Slip rate [rad/s^2] at ``t`` (zero outside the flare)."""
        t = np.asarray(t, dtype=float)
        return np.where((t >= self.t_start) & (t <= self.t_end), np.interp(t, self._t, self._rate), 0.0)


def _inverse_smooth(y: float) -> float:
    """The :math:`\\tau \\in [0, 1]` with :math:`S(\\tau) = y` (bisection; ``y`` in [0, 1])."""
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if smoothstep(mid) < y else (lo, mid)
    return 0.5 * (lo + hi)


LANDING_SHARE = 0.5
"""How far the clutch may rise from the dip towards the driver's torque by the landing [-]: the engine then absorbs
the rest of the inertia torque within its cut (the landing's engine torque is the clutch's, below the driver's)."""


def _smooth(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass
class _State:
    t_torque: float | None = None
    t_last: float | None = None
    P_land: float = 0.0
    tau_reinst: float | None = None


REINSTATEMENT_TIME = 0.45
"""``REINST`` of a kick-down [s]: the engine's reinstatement, with the oncoming clutch locked, carries the rise of
the output torque to the new gear's level (no clutch slips, so a longer rise costs no heat).  Chosen by hand, with the
other structural defaults of :class:`KickDownPath` (``release_time``, ``pre_cut``, ``fractions``), on the MIMO MPC's
peak jerk of the 3 -> 2 and 5 -> 4 at both PODS points with ``mimo_mpc-pods``' weights: 0.6 s moved the 6 -> 5 at
2000 rpm from 2.57 to 3.70 m/s^3; in an earlier form of the path (release 0.1 s, full pre-cut) 0.3 s moved the
5 -> 4 at 2500 rpm from 2.61 to 2.83 and 0.15 s to 3.70.  What the longer rise costs is the driver's wait: the
new gear's torque arrives 0.24-0.37 s after the PID's (its reinstatement is the shared 0.15 s), so experiment 6
compares a kick-down at the PID's torque response with a shorter one (``TrajectorySettings.reinstatement_time``,
:func:`bondshift.results.equal_response_run`), where its jerk is 0.78-1.61 x the PID's."""

RELEASE_MARGIN = 0.15
"""``PREP``: the offgoing clutch held 15 % above its break-loose point (the kiss fill of the oncoming clutch
raises the torque it carries by up to 9 % on the 5 -> 4 at 200 N m; with less it broke loose in ``PREP``)."""


class KickDownPath:
    r"""The planned output torque of one power-on downshift, and the requests that follow it.

    One instance serves one shift: :class:`~shift_control.closed_loop.ShiftController` calls
    :meth:`prep_offgoing` in ``PREP``, :meth:`start_torque_phase` and :meth:`torque_phase` in
    ``TORQUE`` and :meth:`reinstatement_cut` in ``REINST``; the MIMO
    :class:`~shift_control.speed_laws.MPCSpeedLaw` calls :meth:`start_speed_phase`,
    :meth:`releasing`, :meth:`release_request` and :meth:`speed_engine` in ``SPEED`` (the module
    docstring has the plan; the defaults were chosen on the seven-speed's 3 -> 2 and 5 -> 4, see
    :data:`REINSTATEMENT_TIME`).

    Parameters
    ----------
    plan
        The shift (a power-on downshift: STS, positive input torque).
    max_cut_fraction
        The engine stays at or above :math:`(1 - c_{max}) T_{in}` [-].
    handover_time
        The oncoming clutch's request ramps to :math:`m_{on} |k_{on}| T_{in}` in this time [s].
    reinst_time
        Duration of ``REINST`` [s] (the phase machine's :attr:`~shift_control.strategy.PhaseSettings.reinst_time`).
    lead
        Delay of the clutch actuators (dead time plus time constant) [s]: the offgoing request
        looks this far ahead, and the planned rise lasts ``handover_time + lead + reinst_time``.
    release_margin
        ``PREP``: the offgoing clutch is held at :math:`(1 + m) |k_{off}| T_{in}/r_s` [-].
    static_ratio
        :math:`r_s = \mu_s/\mu_d` of the offgoing clutch's pack [-] (>= 1).
    oncoming_margin
        :math:`m_{on}`: the oncoming clutch's target in the handover, per unit of the torque it
        carries after the shift [-].
    handover_factor
        The offgoing clutch is asked for this fraction (< 1) of what it must carry, so that the
        input drifts onto the oncoming clutch's synchronism and it locks [-].
    release_time
        The release's length [s]: the engine's pre-cut and the clutch's way down to below its
        break-loose point.
    pre_cut
        How far the release cuts the engine towards :math:`r_s D` [-] (0: not at all, the clutch
        breaks loose at the driver's torque; 1: at the flare's level, the output falling with the
        engine while the clutch is locked).
    fractions
        The flare's fall (clutch to :math:`D`, engine back to :math:`T_{in}`) and landing, as
        fractions of the flare [-] (:meth:`FlareProfile.split`; the rest the clutch holds :math:`D`).
    dt
        Sample time [s].

    Raises
    ------
    KickDownError
        For a shift that is not a power-on downshift or a bad number.
    """

    def __init__(self, plan: ShiftPlan, *, max_cut_fraction: float = 0.8, handover_time: float = 0.06,
                 reinst_time: float = REINSTATEMENT_TIME, lead: float = 0.045, release_margin: float = RELEASE_MARGIN,
                 oncoming_margin: float = 1.2, handover_factor: float = 0.9, static_ratio: float = 1.0,
                 release_time: float = 0.08, pre_cut: float = 0.3, fractions: tuple[float, float] = (0.4, 0.3),
                 dt: float = 0.01):
        if not isinstance(plan, ShiftPlan):
            raise KickDownError(f"plan must be a ShiftPlan, found {type(plan).__name__}")
        if plan.shift_type.value != "PODS":
            raise KickDownError(f"the kick-down path is for power-on downshifts; {plan.from_gear}->{plan.to_gear} "
                                f"at {plan.input_torque} N m is a {plan.shift_type.value} (use no path)")
        self.plan = plan
        self.T_in = _number("input torque (plan.input_torque)", float(plan.input_torque))
        self.i_old, self.i_new = float(plan.from_ratio), float(plan.to_ratio)
        if not self.i_new > self.i_old > 0:
            raise KickDownError(f"a kick-down needs 0 < i_old < i_new; the {plan.from_gear}->{plan.to_gear} has "
                                f"i_old {self.i_old:g}, i_new {self.i_new:g}")
        self.k_on, self.k_off = abs(plan.oncoming_static), abs(plan.offgoing_static)
        self.cmax = _number("max_cut_fraction", max_cut_fraction)
        if self.cmax > 1.0:
            raise KickDownError(f"kick-down setting max_cut_fraction must be in (0, 1], found {max_cut_fraction!r}")
        self._set_phases(handover_time=handover_time, reinst_time=reinst_time, lead=lead, release_margin=release_margin,
                         oncoming_margin=oncoming_margin, handover_factor=handover_factor, static_ratio=static_ratio,
                         release_time=release_time, pre_cut=pre_cut, fractions=fractions, dt=dt)

    _error: type[ValueError] = KickDownError
    """The error of a bad setting (a subclass's own)."""
    _path = "kick-down"
    """The path's name in the messages."""
    _profile = FlareProfile
    """The flare's profile class (:meth:`start_speed_phase`)."""

    def _setting(self, name: str, v: object, **kw) -> float:
        return _number(name, v, error=self._error, path=self._path, **kw)

    def _set_phases(self, *, handover_time, reinst_time, lead, release_margin, oncoming_margin, handover_factor,
                    static_ratio, release_time, pre_cut, fractions, dt) -> None:
        """The phases' settings, checked, and the path's state (``plan``, ``T_in``, ``i_new`` already set)."""
        n = self._setting
        self.h = n("handover_time", handover_time, strict=False)
        self.t_r = n("reinst_time", reinst_time)
        self.lead = n("lead", lead, strict=False)
        self.release_margin = n("release_margin", release_margin, strict=False)
        self.on_margin = n("oncoming_margin", oncoming_margin, lo=1.0, strict=False)
        self.factor = n("handover_factor", handover_factor)
        if self.factor > 1.0:
            raise self._error(f"{self._path} setting handover_factor must be in (0, 1], found {handover_factor!r}")
        self.static_ratio = n("static_ratio", static_ratio, lo=1.0, strict=False)
        self.P_new = self.i_new * self.T_in
        self.rise_time = self.h + self.lead + self.t_r
        self._s = _State()
        self._r: _Release | None = None
        self.tau_land = 0.0
        self.J = float(self.plan.input_inertia)
        self.release_time = n("release_time", release_time)
        self.pre_cut = n("pre_cut", pre_cut, strict=False)
        self.fractions = (n("fall fraction", fractions[0]), n("landing fraction", fractions[1]))
        self._dt_speed = n("dt", dt)

    # --- the path ---------------------------------------------------------------------------
    def engine_bounds(self) -> tuple[float, float]:
        """``(lowest, highest)`` engine torque [N m]: the driver's torque, cut by at most :math:`c_{max}`."""
        return (1.0 - self.cmax) * self.T_in, self.T_in

    def _engine_limits(self, engine: float) -> float:
        lo, hi = self.engine_bounds()
        return min(max(engine, lo), hi)

    def output(self, t: float) -> float:
        """Planned gearbox output torque :math:`P(t)` [N m] from the torque phase on (the module docstring)."""
        s = self._started()
        return self._rise(s, (t - s.t_torque) / self.rise_time)

    def _rise(self, s: _State, u: float) -> float:
        """The rest of the flare's smoothstep from :math:`\\tau_{land}` as ``u`` goes 0 -> 1, from :math:`P_{land}`."""
        u = min(max(float(u), 0.0), 1.0)
        t0 = self.tau_land
        S0 = smoothstep(t0)
        return s.P_land + (self.P_new - s.P_land) * (smoothstep(t0 + (1.0 - t0) * u) - S0) / (1.0 - S0)

    def _started(self) -> _State:
        if self._s.t_torque is None:
            raise KickDownError("the kick-down path is asked for the torque phase before start_torque_phase()")
        return self._s


    # --- speed phase ------------------------------------------------------------------------
    def start_speed_phase(self, t: float, slip: float, pid) -> float:
        """Begin the release (first call, at the phase's start) or the flare (second call, at break-loose).

        ``pid`` is the law's :class:`~shift_control.pid_shift.SpeedPhasePID`, just started at
        ``t`` (its profile: the feasible duration :math:`T`, from :math:`|s|` to :math:`-s_l`).
        The release keeps the PID's profile and duration and plans the engine at break-loose,
        :math:`E_{bl} = r_s D`, for a flare of :math:`T - t_{release}`; the flare replaces the
        profile by :class:`FlareProfile` landing at :math:`t_0 + T`.  Returns the profile's duration [s].
        """
        q = pid.profile
        kw = self._flare_settings(pid)
        if self._r is None:
            self._r = _Release(t0=float(t), duration=float(q.duration), slip0=abs(float(slip)))
            T_rem = max(q.duration - self.release_time, 0.5 * q.duration)
            self._r.E_bl = self._profile.planned(abs(float(slip)), q.w_end, t + self.release_time, T_rem, None,
                                                 **kw).E1
            return q.duration
        r = self._r
        T_rem = max(r.t0 + r.duration - float(t), 0.5 * self.release_time, 2.0 * pid.dt)
        r.flare = self._profile.planned(abs(float(slip)), q.w_end, float(t), T_rem, self.release_engine(t), **kw)
        self.tau_land = r.flare.tau_land
        pid.profile = r.flare
        return r.flare.duration

    def _flare_settings(self, pid) -> dict:
        """The keywords of :meth:`FlareProfile.planned` besides the slips and times (``pid``: the speed-phase PID)."""
        return {"T_in": self.T_in, "J": self.J, "mG": pid.m * pid.G, "i_old": self.i_old, "P_new": self.P_new,
                "L": self.rise_time, "static_ratio": self.static_ratio, "lowest": (1.0 - self.cmax) * self.T_in,
                "pre_cut": self.pre_cut, "fractions": self.fractions,
                "what": f"{self.plan.from_gear}->{self.plan.to_gear} at {self.T_in:g} N m"}

    def releasing(self, t: float, slip: float) -> bool:
        """True while the offgoing clutch is still to break loose (the slip has not moved and it is not late)."""
        r = self._r
        if r is None or r.flare is not None:
            return False
        moved = abs(abs(float(slip)) - r.slip0) > max(RELEASE_SLIP, 0.01 * r.slip0)
        return not moved and t < r.t0 + self.release_time + 2.0 * self.lead

    def release_engine(self, t: float) -> float:
        """Engine torque of the release [N m]: :math:`T_{in} \to E_{bl}` along the smoothstep over ``release_time``."""
        r = self._r
        return self.T_in + (r.E_bl - self.T_in) * smoothstep((t - r.t0) / max(self.release_time, 1e-9))

    def release_request(self, t: float, carried: float) -> tuple[float, float]:
        """``(offgoing request, cut)`` [N m] of the release at ``t``, the offgoing clutch carrying ``carried`` [N m].

        The offgoing clutch (locked) holds :math:`r_s` times its capacity: it is asked for what it
        will carry ``lead`` ahead (the measured torque scaled with the planned engine torque) over
        :math:`r_s`, times :math:`1 + m(1 - S) - u S`: from ``release_margin`` above the
        break-loose point to :data:`RELEASE_UNDERSHOOT` below it at the release's end.
        """
        r = self._r
        S = smoothstep((t + self.lead - r.t0) / max(self.release_time, 1e-9))
        now = self.release_engine(t)
        ahead = abs(float(carried)) * self.release_engine(t + self.lead) / now if now > 0 else 0.0
        off = ahead / self.static_ratio * (1.0 + self.release_margin * (1.0 - S) - RELEASE_UNDERSHOOT * S)
        return off, self.T_in - self._engine_limits(self.release_engine(t + 0.5 * self._dt_speed))

    @property
    def planned_duration(self) -> float | None:
        """The speed phase the path plans [s], from its start (the release) to the landing; None before it."""
        return None if self._r is None else self._r.duration

    @property
    def flare(self) -> FlareProfile | None:
        """The flare's profile once the offgoing clutch has broken loose (None before)."""
        return None if self._r is None else self._r.flare

    def speed_engine(self, t):
        """The flare's engine torque [N m] at ``t`` (numbers or arrays; :meth:`FlareProfile.engine`)."""
        if self._r.flare is None:  # the release (the law's start asks before break-loose)
            return np.vectorize(self.release_engine, otypes=[float])(t)
        return self._r.flare.engine(t)

    def phase_settings(self, base=None):
        """The phase machine's settings (``base``, default :class:`~shift_control.strategy.PhaseSettings`) with
        this path's reinstatement time: ``REINST`` lasts as long as the planned rise needs."""
        from dataclasses import replace

        from .strategy import PhaseSettings

        return replace(PhaseSettings() if base is None else base, reinst_time=self.t_r)

    # --- phases -----------------------------------------------------------------------------
    def prep_offgoing(self) -> float:
        r"""``PREP``: the offgoing request, :math:`(1 + m)|k_{off}| T_{in}/r_s` [N m].

        :math:`r_s = \mu_s/\mu_d` (``static_ratio``): a locked clutch holds :math:`r_s` times its
        (dynamic) capacity, so this is ``release_margin`` above the break-loose point.
        """
        return (1.0 + self.release_margin) * self.k_off * self.T_in / self.static_ratio

    def start_torque_phase(self, t: float, dt: float, offgoing_capacity: float, oncoming_capacity: float) -> None:
        """The torque phase begins at ``t`` [s] with the clutches' measured capacities [N m].

        The path starts at the output torque the two slipping clutches give,
        :math:`P_{land} = i_{old} C_{off}/|k_{off}| + i_{new} C_{on}/|k_{on}|`; requests are held
        for ``dt`` [s].
        """
        self._dt = _number("dt", dt)
        x_off = _number("offgoing_capacity", offgoing_capacity, strict=False) / self.k_off
        x_on = _number("oncoming_capacity", oncoming_capacity, strict=False) / self.k_on
        self._s = _State(t_torque=float(t), t_last=float(t), P_land=min(self.i_old * x_off + self.i_new * x_on,
                                                                         self.P_new))

    def torque_phase(self, t: float, on_start: float, oncoming_capacity: float, offgoing_capacity: float,
                     fill: float = 0.0) -> tuple[float, float, float]:
        """Requests ``(oncoming, offgoing, cut)`` [N m] in the torque phase at ``t``.

        The oncoming request ramps from ``on_start`` to :math:`m_{on}|k_{on}| T_{in}` in
        ``handover_time``; the offgoing clutch is asked for ``handover_factor`` times the least
        it must carry ``lead`` ahead beside the measured oncoming capacity; the engine is set
        from the measured offgoing capacity (extrapolated to the middle of the sample) so that
        the output torque follows :meth:`output`.
        """
        s = self._started()
        s.t_last = float(t)
        r = 1.0 if self.h <= 0 else min(1.0, max(0.0, (t - s.t_torque) / self.h))
        target = max(self.on_margin * self.k_on * self.T_in, fill)
        on = on_start + r * (target - on_start)
        ahead = self.output(t + self.lead)
        c_on = max(0.0, float(oncoming_capacity)) / self.k_on
        carry = max(0.0, (ahead - self.i_new * c_on) / self.i_old)
        off = self.factor * self.k_off * min(carry, self.T_in)
        x_off = max(0.0, float(offgoing_capacity)) / self.k_off
        engine = (self.output(t + 0.5 * self._dt) + (self.i_new - self.i_old) * x_off) / self.i_new
        return on, off, self.T_in - self._engine_limits(engine)

    def reinstatement_cut(self, cut_at_start: float, r: float) -> float:
        """The cut [N m] in ``REINST`` at its fraction ``r`` (0 -> 1): the rest of the path, ending at zero.

        The offgoing clutch has let go, so :math:`T_e = P/i_{new}`; the smoothstep's argument
        runs from where the handover left it, :math:`\\tau_0`, to 1 as ``r`` goes 0 -> 1, so
        the cut is zero when ``REINST`` ends (``cut_at_start`` is not needed: the path knows it).
        """
        s = self._started()
        if s.tau_reinst is None:
            s.tau_reinst = min(1.0, max(0.0, (s.t_last + self._dt - s.t_torque) / self.rise_time))
        r = min(max(float(r), 0.0), 1.0)
        P = self._rise(s, s.tau_reinst + r * (1.0 - s.tau_reinst))
        return self.T_in - self._engine_limits(P / self.i_new)


def actuator_lead(plan: ShiftPlan, params=None, dt: float = 0.01) -> float:
    """Dead time plus time constant [s] of the oncoming clutch's actuator, from its linear model.

    :math:`t_{lead} = h\\,(d + 1/(1 - a))` for the model :math:`C_{k+1} = a C_k + b u_{k-d}`
    (:meth:`~gearbox_models.actuator.HydraulicActuator.linear_model` at the sample time ``dt`` = :math:`h`).
    """
    from gearbox_models.actuator import HydraulicActuator

    lin = HydraulicActuator(clutch=_pack(plan.oncoming, params)).linear_model(dt)
    return float(dt) * (int(lin.delay_steps) + 1.0 / (1.0 - float(lin.a)))


def reinstatement_time(trajectory, reinst_time: float | None = None) -> float:
    """``REINST`` of a path [s]: ``reinst_time`` when given, else the trajectory's ``reinstatement_time``, else
    :data:`REINSTATEMENT_TIME` (the kick-down's and the coast upshift's paths)."""
    if reinst_time is not None:
        return float(reinst_time)
    return float(trajectory.reinstatement_time or REINSTATEMENT_TIME)


def kickdown_path(plan: ShiftPlan, settings, trajectory, *, params=None, dt: float = 0.01,
                  reinst_time: float | None = None) -> KickDownPath:
    """The :class:`KickDownPath` of a shift from the controller's settings groups.

    Parameters
    ----------
    plan
        The power-on downshift.
    settings
        :class:`~shift_control.pid_shift.PIDShiftSettings` (``max_cut_fraction``, ``handover_factor``).
    trajectory
        :class:`~shift_control.trajectory.TrajectorySettings` (its ``handover_time`` is the handover's).
    params
        Powertrain parameters (the oncoming clutch's actuator); None: the thesis'.
    dt
        Sample time [s].
    reinst_time
        ``REINST`` duration [s]; default the trajectory's ``reinstatement_time``, else
        :data:`REINSTATEMENT_TIME`.
    """
    t_r = reinstatement_time(trajectory, reinst_time)
    off = _pack(plan.offgoing, params)
    return KickDownPath(plan, max_cut_fraction=settings.max_cut_fraction, handover_time=trajectory.handover_time,
                        reinst_time=t_r, lead=actuator_lead(plan, params, dt), handover_factor=settings.handover_factor,
                        release_margin=RELEASE_MARGIN, static_ratio=off.mu_static / off.mu_dynamic, dt=dt)


def _pack(element: str, params=None):
    from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN

    return (params or DEFAULT_POWERTRAIN).gearbox.pack(element)
