"""Speed-phase laws of the shared-phase shift controller: PID, PID on a planned trajectory, MPC.

A :class:`SpeedPhaseLaw` decides the acting clutch request (and, MIMO, the engine torque) in
the speed phase of a :class:`~shift_control.closed_loop.ShiftController`; the other phases
are the controller's.  :class:`~shift_control.mpc_tuning.MPCTuning` holds an MPC law's settings.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

from controllers.mpc import DisturbanceObserver, LinearMPC, OffsetFreeMPC
from controllers.pid import PIDGains
from shift_control.pid_shift import PIDShiftSettings, SpeedPhasePID

from .errors import ShiftControlError
from .errors import check_finite as _check
from .kickdown import KickDownPath
from .landing import band_landing
from .mpc_tuning import MPCTuning
from .prediction import SpeedPhaseShift, slows_input, speed_phase_model, vehicle_output_inertia
from .strategy import PhaseSettings, ShiftPlan
from .trajectory import OutputTorquePath
from .tunings import MIMO_MPC_TUNING, MPC_TUNING, PID_GAINS, SHIFT_SETTINGS

__all__ = [
    "MPCSpeedLaw",
    "PIDSpeedLaw",
    "ShiftSignals",
    "SignalNames",
    "SpeedPhaseLaw",
    "SpeedRequest",
    "TrajectoryPIDLaw",
    "start_trajectory",
    "step_time_stats",
    "trajectory_feedforward",
]


def step_time_stats(times_s: Sequence[float]) -> tuple[float, float]:
    """``(median, p99)`` of step times given in seconds, in microseconds (NaN for none)."""
    a = np.asarray(times_s, dtype=float)
    if a.size == 0:
        return math.nan, math.nan
    return float(np.median(a) * 1e6), float(np.percentile(a, 99) * 1e6)


LANDING_HORIZON = 0.1
"""How far ahead [s] a power-on upshift's measured slip, at its present rate, must reach zero once the reference
has crossed it; if it does not, the landing is overdue and :class:`MPCSpeedLaw` re-plans its output-speed estimate
(:meth:`MPCSpeedLaw._pous_output`).  Longer than the clutch actuator's dead time plus lag (20-50 ms), so that a
landing about to happen is left alone: 0.05 s re-planned one seven-speed landing that was on its way
(the 5 -> 6, its tuning's cost +2.4 %), 0.1 s none of the seven-speed's."""


def _alpha_beta(w: float, a: float, measured: float, alpha: float, dt: float) -> tuple[float, float]:
    """One step of a critically damped alpha-beta filter: ``(speed, acceleration)`` [rad/s, rad/s^2].

    :math:`\\hat\\omega^- = \\hat\\omega + h\\hat a`, :math:`r = \\omega - \\hat\\omega^-`,
    :math:`\\hat\\omega = \\hat\\omega^- + \\alpha r`, :math:`\\hat a \\mathrel{+}= \\beta r/h`,
    :math:`\\beta = \\alpha^2/(2 - \\alpha)`.
    """
    predicted = w + dt * a
    r = measured - predicted
    return predicted + alpha * r, a + alpha * alpha / (2.0 - alpha) * r / dt




# ============================================================================== signals
def _default_output_speed() -> str:
    from gearbox_models.powertrain import output_speed_signal

    return output_speed_signal(None)


@dataclass(frozen=True)
class SignalNames:
    """Measurement names the controllers read (defaults: the full powertrain of :mod:`bondshift.scenarios`).

    Attributes
    ----------
    input_speed
        Input-shaft (R3) speed [rad/s].
    output_speed
        Gearbox output (R2) speed [rad/s].
    engine_torque
        Engine torque after the intervention [N m].
    output_torque
        Signals summed to the driveline torque after the gearbox [N m] ...
    output_torque_scale
        ... and the factor turning it into the gearbox output torque (``1 / final drive``).
    """

    input_speed: str = "f(turbine)"
    output_speed: str = field(default_factory=_default_output_speed)
    engine_torque: str = "e(engine_torque)"
    output_torque: tuple[str, ...] = ("e(halfshaft_spring)", "e(halfshaft_damper)")
    output_torque_scale: float = 1.0 / 3.2


class ShiftSignals(NamedTuple):
    """What the speed-phase laws get each sample (besides the measurement itself).

    Attributes
    ----------
    slip
        Oncoming slip [rad/s].
    input_torque
        Input torque before the controller's cut [N m].
    input_speed, output_speed
        [rad/s].
    offgoing_torque, output_torque
        Offgoing clutch torque and gearbox output torque [N m].
    oncoming_capacity
        Measured capacity of the oncoming clutch [N m].
    oncoming_request
        The oncoming request of the previous sample [N m].
    acting_capacity, acting_request
        Measured capacity and previous request of the clutch the speed phase acts on (the oncoming
        one in a TSS shift, the offgoing one in an STS shift) [N m]; NaN: the oncoming clutch's.
    other_torque
        Measured torque of the other swapped element (a measured disturbance of the MPC) [N m];
        NaN: ``offgoing_torque``.
    """

    slip: float
    input_torque: float
    input_speed: float
    output_speed: float
    offgoing_torque: float
    output_torque: float
    oncoming_capacity: float
    oncoming_request: float
    acting_capacity: float = math.nan
    acting_request: float = math.nan
    other_torque: float = math.nan

    @property
    def acting(self) -> tuple[float, float]:
        """``(capacity, previous request)`` of the acting clutch [N m]."""
        if math.isnan(self.acting_capacity):
            return self.oncoming_capacity, self.oncoming_request
        return self.acting_capacity, self.acting_request

    @property
    def disturbance_torque(self) -> float:
        """The other swapped element's measured torque [N m]."""
        return self.offgoing_torque if math.isnan(self.other_torque) else self.other_torque


class SpeedRequest(NamedTuple):
    """A speed-phase law's output: oncoming request [N m] and engine cut [N m]."""

    oncoming: float
    cut: float


class SpeedPhaseLaw(Protocol):
    """What :class:`~shift_control.closed_loop.ShiftController` needs from a speed-phase law."""

    name: str

    def start(self, t: float, signals: ShiftSignals) -> float:
        """Begin the speed phase; return the reference profile's duration [s]."""

    def step(self, t: float, signals: ShiftSignals) -> SpeedRequest:
        """One sample of the speed phase."""

    def stats(self) -> dict[str, float]:
        """Step-time statistics and failure counts for the metrics."""


# ============================================================================== PID law
class PIDSpeedLaw:
    """The speed phase by :class:`~shift_control.pid_shift.SpeedPhasePID` (see the module docstring).

    Parameters
    ----------
    plan
        The shift.
    duration
        Target speed-phase duration (the profile's :math:`T`) [s].
    gains
        Speed-phase gains (default :data:`~shift_control.tunings.PID_GAINS`).
    dt
        Sample time [s].
    capacity
        Largest oncoming request [N m].
    settings
        Profile, filters and intervention (:class:`~shift_control.pid_shift.PIDShiftSettings`).
    """

    name = "PID"

    def __init__(self, plan: ShiftPlan, duration: float, gains: PIDGains = PID_GAINS, *, dt: float = 0.01,
                 capacity: float = math.inf, settings: PIDShiftSettings = SHIFT_SETTINGS):
        self.pid = _speed_pid(plan, gains, dt, duration, capacity, settings)
        self.step_times: list[float] = []

    def start(self, t: float, signals: ShiftSignals) -> float:
        """Start the profile at the measured slip (see :meth:`~shift_control.pid_shift.SpeedPhasePID.start`)."""
        return self.pid.start(t, signals.slip, signals.input_torque, signals.input_speed)

    def step(self, t: float, signals: ShiftSignals) -> SpeedRequest:
        """Feedforward plus PID (in an STS shift the oncoming clutch's capacity is the drag it holds back)."""
        t0 = time.perf_counter()
        drag = 0.0 if self.pid.plan.torque_first else signals.oncoming_capacity
        out = self.pid.step(t, signals.slip, signals.input_torque, signals.input_speed, drag)
        self.step_times.append(time.perf_counter() - t0)
        return SpeedRequest(out.capacity, out.cut)

    def stats(self) -> dict[str, float]:
        """``step_time_median_us``, ``step_time_p99_us``, ``solver_failures`` (always 0)."""
        med, p99 = step_time_stats(self.step_times)
        return {"step_time_median_us": med, "step_time_p99_us": p99, "solver_failures": 0,
                "speed_phase_samples": len(self.step_times)}


class TrajectoryPIDLaw:
    """The MIMO MPC's planned trajectory with PID feedback instead of the MPC (a check on the MPC's share).

    Same plan as the MIMO MPC (:mod:`shift_control.trajectory`: handover with the engine raised,
    front-loaded slip profile, the output torque falling along one line): the oncoming clutch
    follows the planned output torque open loop (:func:`trajectory_feedforward`), and the
    engine torque closes the loop on the slip, :math:`T_e = T_{e,ff} - \\Delta u/|k_{on}|`,
    where :math:`\\Delta u` is :class:`~shift_control.pid_shift.SpeedPhasePID`'s correction of the
    clutch request (the same plant gain: one newton metre less at the input through the
    clutch or the engine decelerates the input alike).

    Parameters
    ----------
    plan, duration, gains, dt, capacity, settings
        As :class:`PIDSpeedLaw`.
    trajectory
        The planned path (shared with :class:`~shift_control.closed_loop.ShiftController`).
    """

    name = "PID (trajectory)"

    def __init__(self, plan: ShiftPlan, duration: float, trajectory: OutputTorquePath, gains: PIDGains = PID_GAINS,
                 *, dt: float = 0.01, capacity: float = math.inf, settings: PIDShiftSettings = SHIFT_SETTINGS):
        if not isinstance(trajectory, OutputTorquePath):
            raise ShiftControlError(f"trajectory must be an OutputTorquePath, found {type(trajectory).__name__}")
        self.pid = _speed_pid(plan, gains, dt, duration, capacity, settings)
        self.trajectory, self.dt, self.capacity, self.preview = trajectory, float(dt), float(capacity), settings.preview
        self.k_on = abs(plan.oncoming_static)
        self.step_times: list[float] = []

    def start(self, t: float, signals: ShiftSignals) -> float:
        """Start the (front-loaded) profile and the drive level at the handover's (offgoing share included)."""
        duration = self.pid.start(t, signals.slip, signals.input_torque, signals.input_speed)
        return start_trajectory(self.pid, self.trajectory, t, self.trajectory.handover_drive(
            signals.oncoming_capacity, signals.offgoing_torque), duration,
            origin=self.trajectory.speed_phase_origin(t, signals.offgoing_torque))

    def step(self, t: float, signals: ShiftSignals) -> SpeedRequest:
        """Clutch on the path; engine = its feedforward less the PID's correction over :math:`|k_{on}|`."""
        t0 = time.perf_counter()
        out = self.pid.step(t, signals.slip, signals.input_torque, signals.input_speed)
        clutch, engine = trajectory_feedforward(self.trajectory, self.pid, np.array([t]), self.dt, self.preview,
                                                self.capacity, signals.input_torque)
        lo, hi = self.trajectory.engine_bounds(signals.input_torque)
        engine = min(max(float(engine[0]) - (out.capacity - out.feedforward) / self.k_on, lo), hi)
        self.step_times.append(time.perf_counter() - t0)
        return SpeedRequest(float(clutch[0]), signals.input_torque - engine)

    def stats(self) -> dict[str, float]:
        """``step_time_median_us``, ``step_time_p99_us``, ``solver_failures`` (always 0)."""
        med, p99 = step_time_stats(self.step_times)
        return {"step_time_median_us": med, "step_time_p99_us": p99, "solver_failures": 0,
                "speed_phase_samples": len(self.step_times)}


def _speed_pid(plan: ShiftPlan, gains: PIDGains, dt: float, duration: float, capacity: float,
               s: PIDShiftSettings) -> SpeedPhasePID:
    return SpeedPhasePID(plan, gains, dt, duration, capacity=capacity, intervention=s.intervention,
                         max_cut_fraction=s.max_cut_fraction, preview=s.preview, landing_slip=s.landing_slip,
                         slip_filter=s.slip_filter, output_filter=s.output_filter, torque_use=s.torque_use)


def start_trajectory(pid: SpeedPhasePID, trajectory: OutputTorquePath, t: float, drive: float,
                     duration: float, origin: float | None = None) -> float:
    """Front-load ``pid``'s slip profile (the shared reference), start the drive level at ``drive`` [N m].

    The front-loaded profile is stretched so that it crosses zero slip when the quintic of the
    same ``duration`` would (:math:`T_p = T\\,\\tau_{0,quintic}/\\tau_{0,p}`): the speed phase
    then lasts as long as the baselines', and only the shape differs.  The path reaches the
    input torque at that crossing.  ``origin`` [s] (default ``t``): when profile and path begin
    (:meth:`~shift_control.trajectory.OutputTorquePath.speed_phase_origin`).  Returns the stretched duration [s].
    """
    from dataclasses import replace

    quintic = pid.profile
    s0, s_l = quintic.w_start, -quintic.w_end
    level = s0 / (s0 + s_l) if s0 + s_l > 0 else 1.0
    front = replace(quintic, exponent=trajectory.settings.exponent)
    crossing = _crossing(front.shape, level)
    stretched = duration * _crossing(quintic.shape, level) / max(crossing, 1e-6)
    t0 = t if origin is None else float(origin)
    pid.profile = replace(front, duration=stretched, t_start=t0)
    trajectory.start_speed_phase(t0, drive, stretched, crossing)
    return stretched


def trajectory_feedforward(trajectory: OutputTorquePath, pid: SpeedPhasePID, tu: np.ndarray, dt: float,
                           preview: float, capacity: float,
                           input_torque: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Clutch request and engine torque [N m] at the times ``tu`` from the drive level and the profile.

    The planned output torque :math:`i_{new} D(t)` and the profile's input acceleration
    :math:`\\dot\\omega_r = G \\dot s_r + i_{new}\\dot\\omega_{out}` through the trajectory's
    inversion: the clutch at :math:`t + t_p` (actuator preview), the engine (which acts at once)
    at the middle of the sample, :math:`t + h/2`; clipped to ``[0, capacity]`` and the engine
    bounds (:meth:`~shift_control.trajectory.OutputTorquePath.engine_bounds` of ``input_torque``, the torque the
    engine gives now [N m], when given).
    """
    p, inv = pid.profile, trajectory.inversion
    i_new, G = pid.plan.to_ratio, pid.G
    tp, tm = tu + preview, tu + 0.5 * dt
    lo, hi = trajectory.engine_bounds(input_torque)
    out = [i_new * trajectory.drive(x) for x in (tp, tm)]
    acc = [trajectory.output_acceleration(P) for P in out]
    w_dot = [G * p.derivative(x) + i_new * a for x, a in zip((tp, tm), acc, strict=True)]
    clutch, _ = inv.speed_phase(out[0], w_dot[0], acc[0])
    _, engine = inv.speed_phase(out[1], w_dot[1], acc[1])
    return np.clip(clutch, 0.0, capacity), np.clip(engine, lo, hi)


def _crossing(shape, level: float) -> float:
    """The :math:`\\tau \\in [0, 1]` where the increasing ``shape(tau)`` reaches ``level`` (bisection)."""
    lo, hi = 0.0, 1.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if float(shape(mid)) < level:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


class MPCSpeedLaw:
    r"""The speed phase by an offset-free linear MPC around the feedforward, SISO or MIMO.

    Per sample (see the module docstring and :func:`~shift_control.prediction.speed_phase_model`):

    1. the shadow PID steps (its request is the fallback; its profile is the reference);
    2. the input-speed reference over the horizon from the profile and the filtered
       output speed; the feedforward over the horizon: the clutch request
       :math:`u_{ff}(t) = |k_{on}|\max(0, T_{in} - c(t_p) - J\dot\omega_r(t_p))`,
       :math:`t_p = t + t_{preview}`, and the engine torque :math:`T_{in} - c(t)` with the
       PID's cut :math:`c`;
    3. the feedforward's capacity over the horizon through the linear actuator
       (:meth:`~gearbox_models.actuator.HydraulicActuator.linear_model`), kept as a state
       from sample to sample, as the MD ``ff(tau_Cl1)``;
    4. :meth:`~controllers.mpc.OffsetFreeMPC.update` for the corrections, bounded so that
       the request stays in :math:`[0, T_{max}]` and (MIMO) the engine torque in
       :math:`[(1 - c_{max}) T_{in}, T_{in}]`;
    5. request = feedforward + correction.

    Parameters
    ----------
    plan
        The shift, any type: the model is its speed-phase mode (staying elements locked) with the
        acting clutch (oncoming in TSS, offgoing in STS, :attr:`~shift_control.strategy.ShiftPlan.acting`)
        as the MV.  A PFDS, PODS or PFUS has its own feedforward: the engine raised above the drag by
        the profile's inertia torque in a PFDS (a blip, up to ``max_engine_torque``), at the driver's
        torque (PODS) or the drag (PFUS) otherwise, and the acting clutch's request as the PID's
        feedforward with that engine torque; the MIMO engine bounds are :meth:`engine_bounds`.
    duration
        Target speed-phase duration (the profile's :math:`T`) [s].
    tuning
        Weights, horizons, observer noise (:class:`~shift_control.mpc_tuning.MPCTuning`); default
        :data:`~shift_control.tunings.MPC_TUNING` / :data:`~shift_control.tunings.MIMO_MPC_TUNING`.
    mimo
        Also correct the engine torque.
    dt
        Sample time [s]; the model is discretised at it.
    capacity
        Largest oncoming request [N m].
    settings
        Profile, filters and intervention limits, shared with the PID
        (:class:`~shift_control.pid_shift.PIDShiftSettings`).
    gains
        Gains of the shadow (fallback) PID.
    params
        Powertrain parameters of the prediction model.
    actuator
        The oncoming clutch's actuator as the model assumes it.
    solver, fallback_solver
        QP backends (:func:`controllers.qp.make_solver`): the fallback solver is tried when
        the primary fails; only when both fail does the PID act.

    Attributes
    ----------
    model
        The prediction model (built here, once, like the two below).
    mpc
        The :class:`~controllers.mpc.LinearMPC`.
    controller
        The :class:`~controllers.mpc.OffsetFreeMPC`.
    step_times
        :class:`~controllers.mpc.MPCInfo` ``step_time`` of every speed-phase sample [s]:
        observer correction, QP data, solve, observer prediction.
    law_times
        The whole law per sample [s] (also the reference, the feedforward, the shadow PID).

    max_engine_torque
        Highest engine torque the speed phase of a PFDS/PFUS may ask for (full load) [N m]; default the
        input torque (no blip).
    landing_exponent
        PFDS only: land on the phase's synchronisation band at ``duration`` with the front-loaded
        profile of this exponent (:func:`~shift_control.landing.band_landing`); None: the quintic
        to :math:`-s_l`, which enters the band at about 0.82 of ``duration``.
    slip_band
        The phase machine's synchronisation band [rad/s] the landing aims at (default
        :attr:`~shift_control.strategy.PhaseSettings.slip_band`).
    speed_phase_duration
        (Attribute, after :meth:`start`.) The speed-phase duration the law plans [s] when the landing
        stretches the profile past it (the feasible duration); None when the profile's own duration
        is the plan's.

    Raises
    ------
    ShiftControlError
        For a trajectory on a shift other than a power-on upshift, a ``max_engine_torque`` below the
        input torque, or bad parameters.
    """

    def __init__(self, plan: ShiftPlan, duration: float, tuning: MPCTuning | None = None, *, mimo: bool = False,
                 dt: float = 0.01, capacity: float = 740.0, settings: PIDShiftSettings = SHIFT_SETTINGS,
                 gains: PIDGains = PID_GAINS, params=None, actuator=None, solver: str = "auto",
                 fallback_solver: str | None = "numpy", trajectory: OutputTorquePath | None = None,
                 max_engine_torque: float | None = None, landing_exponent: float | None = None,
                 slip_band: float | None = None):
        if not isinstance(plan, ShiftPlan):
            raise ShiftControlError(f"plan must be a ShiftPlan, found {type(plan).__name__}")
        self.kickdown = trajectory if mimo and isinstance(trajectory, KickDownPath) else None  # shift_control.kickdown
        trajectory = None if self.kickdown is not None else trajectory
        if trajectory is not None and not (mimo and isinstance(trajectory, OutputTorquePath)):
            raise ShiftControlError("a trajectory (OutputTorquePath) needs the MIMO MPC (mimo=True): the engine "
                                    f"torque is what follows it; found mimo={mimo}, {type(trajectory).__name__}")
        self.kind = plan.shift_type.value
        if trajectory is not None and self.kind != "POUS":
            raise ShiftControlError(f"the planned output-torque trajectory is for power-on upshifts; the "
                                    f"{self.kind} {plan.from_gear}->{plan.to_gear} of {plan.gearbox} runs the MIMO MPC "
                                    "without one (trajectory=None)")
        self.e_max = plan.input_torque if max_engine_torque is None else _check(
            "max_engine_torque", max_engine_torque)
        if self.e_max < plan.input_torque:
            raise ShiftControlError(f"max_engine_torque {self.e_max} N m is below the input torque "
                                    f"{plan.input_torque} N m of the {self.kind} {plan.from_gear}->{plan.to_gear}")
        if landing_exponent is not None and self.kind != "PFDS":
            raise ShiftControlError(f"landing_exponent is for power-off downshifts (PFDS); the {self.kind} "
                                    f"{plan.from_gear}->{plan.to_gear} runs with landing_exponent=None")
        self.landing_exponent = landing_exponent
        self.slip_band = PhaseSettings().slip_band if slip_band is None else _check("slip_band", slip_band,
                                                                                     positive=True)
        self.speed_phase_duration: float | None = None
        if tuning is None:
            tuning = MIMO_MPC_TUNING if mimo else MPC_TUNING
        if not isinstance(tuning, MPCTuning):
            raise ShiftControlError(f"tuning must be MPCTuning, found {type(tuning).__name__}")
        self.name = "MIMO MPC" if mimo else "MPC"
        self.trajectory = trajectory
        self.plan, self.tuning, self.mimo, self.s = plan, tuning, bool(mimo), settings
        self.dt = _check("dt", dt, positive=True)
        self.capacity = _check("capacity", capacity, positive=True)
        self.pid = _speed_pid(plan, gains, self.dt, _check("duration", duration, positive=True), self.capacity,
                              settings)
        from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN

        if actuator is None:
            from gearbox_models.actuator import HydraulicActuator

            actuator = HydraulicActuator(clutch=(params or DEFAULT_POWERTRAIN).gearbox.pack(plan.acting))
        self.shift = SpeedPhaseShift.of(plan)
        # the SISO law outside a POUS predicts with the car lumped on the output (its only MV, the acting
        # element, then moves the input with the car's sign; prediction.speed_phase_model's output_inertia)
        # so does the MIMO law along a path that asks for it (shift_control.coast_upshift: its offgoing clutch
        # brakes the car); a POUS predicts with the gearbox alone, the shaft torque measured, unless the oncoming
        # clutch does not pull the input down in that model (prediction.slows_input: the 8HP's 2 -> 3)
        J_car = vehicle_output_inertia(params or DEFAULT_POWERTRAIN)
        if self.kind == "POUS":
            alone = speed_phase_model(params, self.dt, self.mimo, actuator, self.shift, 0.0)
            self.J_vehicle = 0.0 if slows_input(alone) else J_car
        else:
            lumped = not self.mimo or bool(getattr(self.kickdown, "car_on_output", False))
            self.J_vehicle = J_car if lumped else 0.0
        self.model = speed_phase_model(params, self.dt, self.mimo, actuator, self.shift, self.J_vehicle)
        self.mpc = LinearMPC(self.model, tuning.settings(self.mimo, self.model.mv_names[0]), solver=solver,
                             fallback_solver=fallback_solver)
        obs = DisturbanceObserver(self.model, process_noise=tuning.process_noise,
                                  disturbance_noise=tuning.disturbance_noise,
                                  measurement_noise=tuning.measurement_noise)
        self.controller = OffsetFreeMPC(self.mpc, obs, fallback=self._fallback)
        self._Cinv = np.linalg.inv(np.asarray(self.model.C, dtype=float))
        lin = actuator.linear_model(self.dt)
        self._a, self._b, self._delay = float(lin.a), float(lin.b), int(lin.delay_steps)
        # numbers of the reference and the feedforward (as SpeedPhasePID has them)
        self.k_on = abs(plan.oncoming_static)
        self.J, self.G = plan.input_inertia, plan.input_speed_per_slip
        self.g_on, self.i_new, self.a_out = plan.oncoming_slip_gain, plan.to_ratio, plan.output_acceleration
        self.eta = settings.intervention
        self.cmax = settings.max_cut_fraction
        self.preview = settings.preview
        # every type (the POUS keeps its own path below): the acting clutch's static torque, the
        # directions of the speed change (m) and of the power (d), as SpeedPhasePID has them
        self.k_act, self.k_on_abs = abs(plan.acting_static), abs(plan.oncoming_static)
        self.m, self.d = self.pid.m, self.pid.d
        self.sts = not plan.torque_first
        self._beta = 1.0 - math.exp(-self.dt / settings.output_filter) if settings.output_filter > 0 else 1.0
        Np = tuning.Np
        self._ty = self.dt * np.arange(1, Np + 1)  # output samples k+1 .. k+Np
        self._tu = self.dt * np.arange(Np)  # MV / MD samples k .. k+Np-1
        self._R = np.zeros((Np, 2))
        self._D = np.zeros((Np, self.model.n_md))
        self._pipe = np.zeros(Np + self._delay)
        self._y, self._u_min, self._u_max = np.zeros(2), np.zeros(self.model.n_mv), np.zeros(self.model.n_mv)
        self._history = np.zeros(self._delay)  # feedforward requests u_ff[k-d] .. u_ff[k-1]
        self._T_ff = 0.0
        self._u_ff = 0.0
        self._e_ff = 0.0
        self._pid_request = (0.0, 0.0)
        self._sign = 1.0
        self._w_out = 0.0
        self._a_hat = self.a_out
        self._ff_bias = 0.0
        self._tracked = (0.0, 0.0)  # POUS: the alpha-beta estimate of (output speed, acceleration) in parallel
        self._slip_prev, self._crossed = 0.0, False
        self.landing_replanned: float | None = None
        self.step_times: list[float] = []
        self.law_times: list[float] = []

    # --- reference and feedforward ----------------------------------------------------------
    def _cut(self, t: np.ndarray, input_torque: float) -> np.ndarray:
        """The PID's engine cut for the profile at times ``t`` (held over a sample: its middle) [N m]."""
        if self.eta <= 0 or input_torque <= 0:
            return np.zeros_like(t)
        rate = np.abs(self.pid.profile.derivative(t + 0.5 * self.dt))
        return np.minimum(self.eta * self.J * self.G * rate, self.cmax * input_torque)

    def _clutch_feedforward(self, t: np.ndarray, input_torque: float) -> np.ndarray:
        """Static torque plus inertia torque of the profile, less the cut, at ``t + preview`` [N m]."""
        tp = t + self.preview
        w_dot = self.G * self.pid.profile.derivative(tp) + self.i_new * self.a_out
        need = input_torque - self._cut(tp, input_torque) - self.J * w_dot
        return np.clip(self.k_on * need, 0.0, self.capacity)

    def _output_speed(self, w_in: float, slip: float) -> float:
        return (w_in - slip / self.g_on) / self.i_new

    def _track_output(self, signals: ShiftSignals) -> None:
        """PFDS, PODS, PFUS: the output speed and its acceleration by a critically damped alpha-beta filter.

        :math:`\\hat\\omega^- = \\hat\\omega + h\\hat a`, :math:`r = \\omega_{out} - \\hat\\omega^-`,
        :math:`\\hat\\omega = \\hat\\omega^- + \\alpha r`, :math:`\\hat a \\mathrel{+}= \\beta r/h`,
        :math:`\\beta = \\alpha^2/(2 - \\alpha)` with the output filter's :math:`\\alpha = 1 - e^{-h/T_o}`.
        The plan's output acceleration is the new gear's at the driver's torque, which the car only
        reaches after the shift (a kick-down's speed phase drives it with the offgoing clutch's
        share); predicted with it, the filtered speed would lag by :math:`(1-\\alpha)/\\alpha\\, h\\, a`
        (about 6 rad/s at the output, 270 rpm at the input, in a 2 -> 1 kick-down).
        """
        alpha = self._beta
        predicted = self._w_out + self.dt * self._a_hat
        r = self._output_speed(signals.input_speed, signals.slip) - predicted
        self._w_out = predicted + alpha * r
        self._a_hat += alpha * alpha / (2.0 - alpha) * r / self.dt

    def engine_bounds(self, input_torque: float) -> tuple[float, float]:
        """Engine torque range of a PFDS, PODS or PFUS speed phase [N m].

        Power off (PFDS, PFUS): from the drag :math:`T_{in} < 0` (the fuel is cut already, the
        engine cannot be cut further) up to ``max_engine_torque`` (a blip, full load at most).
        Power on (PODS, kick-down): the driver's torque, cut by at most :math:`c_{max}`.
        """
        if self.d > 0:
            return input_torque, max(self.e_max, input_torque)
        return (1.0 - self.cmax) * input_torque, input_torque

    def _path_engine_bounds(self, t: float, input_torque: float) -> tuple[float, float]:
        """:meth:`engine_bounds`, narrowed at ``t`` [s] by a path that bounds its engine (``speed_engine_bounds``:
        :class:`~shift_control.coast_upshift.CoastUpshiftPath`) [N m]."""
        lo, hi = self.engine_bounds(input_torque)
        narrow = getattr(self.kickdown, "speed_engine_bounds", None)
        return (lo, hi) if narrow is None else narrow(t, lo, hi)

    def _type_feedforward(self, t: np.ndarray, input_torque: float, drag: float) -> tuple[np.ndarray, np.ndarray]:
        """Acting clutch request and engine torque [N m] over the horizon ``t`` of a PFDS, PODS or PFUS.

        The engine: in a PFDS it is raised above the drag by the profile's inertia torque
        (a blip, :math:`T_e = T_{in} + \\eta J G |\\dot s_r|` within ``max_engine_torque``), so
        that the oncoming clutch only carries the drag instead of dragging the car to speed up
        the input; otherwise the driver's (PODS) or the drag (PFUS) torque.  The clutch: as
        :class:`~shift_control.pid_shift.SpeedPhasePID`'s feedforward with that engine torque,
        :math:`|k_a| \\max(0, -d\\,(T_e(t_p) - J\\dot\\omega_r(t_p)) [+ T_{drag}/|k_{on}|])`,
        :math:`t_p = t + t_{preview}`.  In an STS shift the clutch's feedforward is offset by what the
        offgoing clutch really carried when the phase began less the feedforward then (the input
        torque is not the engine's alone: a car that decelerates while coasting takes part of the drag
        through the inertias, so the offgoing clutch carries less than its static torque and, asked
        for that, would never break loose).
        """
        p = self.pid.profile
        tp = t + self.preview
        engine, engine_p = self._engine_ff(t + 0.5 * self.dt, input_torque), self._engine_ff(tp, input_torque)
        w_dot = self.m * self.G * (-p.derivative(tp)) + self.i_new * self._a_hat
        need = -self.d * (engine_p - self.J * w_dot)
        if self.sts:
            need = need + abs(drag) / self.k_on_abs
        return np.clip(self.k_act * need + self._ff_bias, 0.0, self.capacity), engine

    def _engine_ff(self, t: np.ndarray, input_torque: float) -> np.ndarray:
        """The feedforward engine torque at ``t`` [N m] (see :meth:`_type_feedforward`)."""
        if self.kickdown is not None:
            return self.kickdown.speed_engine(t)
        if self.kind != "PFDS" or self.eta <= 0:
            return np.full(np.shape(t), float(input_torque))
        rate = np.abs(self.pid.profile.derivative(t))
        return np.minimum(input_torque + self.eta * self.J * self.G * rate, max(self.e_max, input_torque))

    # --- the law -------------------------------------------------------------------------------
    def start(self, t: float, signals: ShiftSignals) -> float:
        """Start the profile (shared with the shadow PID), the feedforward's actuator state and the observer."""
        duration = self.pid.start(t, signals.slip, signals.input_torque, signals.input_speed)
        self.speed_phase_duration = None
        if self.trajectory is not None:
            duration = self._start_trajectory(t, signals, duration)
        elif self.kickdown is not None:  # the release first, then (from step, at break-loose) the flare
            duration = self.kickdown.start_speed_phase(t, signals.slip, self.pid)
            self.speed_phase_duration = self.kickdown.planned_duration  # from the phase's start, release included
        elif self.landing_exponent is not None and self.pid.profile.w_start > self.slip_band:
            # PFDS: enter the band at the feasible duration, slowly (shift_control.landing); a slip already in
            # the band ends the phase at once
            self.pid.profile = band_landing(self.pid.profile, self.slip_band, duration, self.landing_exponent)
            self.speed_phase_duration, duration = duration, self.pid.profile.duration
        self._sign = 1.0 if signals.slip >= 0 else -1.0
        self._w_out = self._output_speed(signals.input_speed, signals.slip)
        self._a_hat = self.a_out if self.kind == "POUS" else 0.0
        self._tracked, self._slip_prev, self._crossed = (self._w_out, self._a_hat), self._sign * signals.slip, False
        self.landing_replanned = None
        x = self._Cinv @ np.array([signals.input_speed, signals.output_speed])
        # the capacity now is the feedforward's (the correction starts from rest); the
        # requests still in the actuator's dead time are the last ones sent
        u0 = np.zeros(self.model.n_mv)
        capacity, request = signals.acting
        self._ff_bias = 0.0
        if self.sts:  # the offgoing clutch is still locked: the torque it carries is what the model sees
            carried = abs(signals.offgoing_torque)
            request = min(request, capacity, carried)
            self._ff_bias = carried - float(self._type_feedforward(np.array([t]), signals.input_torque,
                                                                   signals.oncoming_capacity)[0][0])
        if self.tuning.feedforward:
            self._T_ff = capacity
            self._history[:] = request
            self.controller.reset(x, u0)
        else:  # the MV is the whole request: its actuator state is the capacity
            self._T_ff = 0.0
            self._history[:] = 0.0
            u0[0] = capacity
            self.controller.reset(x, u0)
            self.mpc.u_prev[0] = request
        return duration

    def _start_trajectory(self, t: float, signals: ShiftSignals, duration: float) -> float:
        return start_trajectory(self.pid, self.trajectory, t, self.trajectory.handover_drive(
            signals.oncoming_capacity, signals.offgoing_torque), duration,
            origin=self.trajectory.speed_phase_origin(t, signals.offgoing_torque))

    def _trajectory_feedforward(self, tu: np.ndarray, input_torque: float) -> tuple[np.ndarray, np.ndarray]:
        return trajectory_feedforward(self.trajectory, self.pid, tu, self.dt, self.preview, self.capacity,
                                      input_torque)

    def _pous_output(self, t: float, signals: ShiftSignals) -> None:
        """POUS: the output speed of the reference, predicted with the plan's acceleration until a landing is overdue.

        The estimate is low-pass filtered, predicted with the plan's output acceleration
        :math:`a_0` (the old gear's, at the driver's torque).  In the speed phase the car
        accelerates at :math:`a \\ne a_0` (the output torque is on its way to the new gear's level),
        and the estimate is off by :math:`e = (1-\\alpha)/\\alpha\\; h\\,(a_0 - a)`, which
        reaches the slip reference as :math:`i_{new} g_{on} e` (the ZF 8HP's 3 -> 4 at 250 N m:
        :math:`a_0` 22.5, :math:`a` 20.6 rad/s^2, :math:`e` 0.18 rad/s, 0.75 rad/s of slip,
        more than the 0.5 rad/s landing slip): the law then holds the slip above zero, and the
        oncoming clutch never locks.  So an alpha-beta estimate (:func:`_alpha_beta`, which also
        tracks the acceleration) runs beside it, and when the reference has crossed zero slip while
        the measured slip, at its present rate, does not reach zero within
        :data:`LANDING_HORIZON`, the landing is overdue: from then on the reference is the tracked
        estimate's (:attr:`landing_replanned` is the time; it is in :meth:`stats`).
        """
        measured = self._output_speed(signals.input_speed, signals.slip)
        predicted = self._w_out + self.dt * self.a_out
        self._w_out = predicted + self._beta * (measured - predicted)
        self._tracked = _alpha_beta(*self._tracked, measured, self._beta, self.dt)
        if self.landing_replanned is None and self._landing_overdue(t, self._sign * float(signals.slip)):
            self.landing_replanned = float(t)
        if self.landing_replanned is not None:
            self._w_out, self._a_hat = self._tracked

    def _landing_overdue(self, t: float, slip: float) -> bool:
        """Whether the reference has crossed zero slip and the measured ``slip`` [rad/s] (signed as at the phase's
        start), at its rate since the last sample, does not reach zero within :data:`LANDING_HORIZON`."""
        self._crossed = self._crossed or float(self.pid.profile.value(t)) <= 0.0
        ahead = slip + (slip - self._slip_prev) / self.dt * LANDING_HORIZON
        self._slip_prev = slip
        return self._crossed and slip > 0.0 and ahead > 0.0

    def _fallback(self, y, reference, u_prev) -> np.ndarray:
        """The shadow PID's request as a correction of the feedforward."""
        on, engine = self._pid_request
        du = [on - self._u_ff] + ([engine - self._e_ff] if self.mimo else [])
        return np.array(du)

    def step(self, t: float, signals: ShiftSignals) -> SpeedRequest:
        """One sample (see the class docstring)."""
        t0 = time.perf_counter()
        if self.kickdown is not None and self.kickdown.releasing(t, signals.slip):
            return SpeedRequest(*self.kickdown.release_request(t, signals.offgoing_torque))
        if self.kickdown is not None and self.kickdown.flare is None:
            self.start(t, signals)
        T_in = signals.input_torque
        drag = signals.oncoming_capacity if self.sts else 0.0
        pid_out = self.pid.step(t, signals.slip, T_in, signals.input_speed, drag)
        self._pid_request = (pid_out.capacity, T_in - pid_out.cut)
        if self.kind == "POUS":
            self._pous_output(t, signals)
        else:
            self._track_output(signals)
        p = self.pid.profile
        R, D = self._R, self._D
        R[:, 0] = self.i_new * (self._w_out + self._a_hat * self._ty) + self._sign * p.value(t + self._ty) / self.g_on
        R[:, 1] = self._w_out + self._a_hat * self._ty
        tu = t + self._tu
        if self.kind != "POUS":
            u_ff, engine_ff = self._type_feedforward(tu, T_in, drag)
        elif self.trajectory is not None:
            u_ff, engine_ff = self._trajectory_feedforward(tu, T_in)
        else:
            engine_ff = T_in - self._cut(tu, T_in)
            u_ff = self._clutch_feedforward(tu, T_in) if self.tuning.feedforward else np.zeros(tu.size)
        if self.mimo and self.trajectory is None and self.tuning.clutch_target != 1.0:
            # move part of the clutch's torque to the engine: the speed profile stays the same
            shift = (1.0 - self.tuning.clutch_target) * u_ff
            engine_ff = np.maximum(engine_ff - shift / self.k_on, (1.0 - self.cmax) * T_in)
            u_ff = u_ff - self.k_on * (T_in - self._cut(tu, T_in) - engine_ff)
        # the feedforward's capacity over the horizon through the linear actuator
        d, a, b = self._delay, self._a, self._b
        pipe = self._pipe
        pipe[:d] = self._history
        pipe[d:] = u_ff
        T, T_ff = self._T_ff, D[:, 3]
        for i in range(T_ff.size):
            T_ff[i] = T
            T = a * T + b * pipe[i]
        # with the car lumped on the output (J_vehicle > 0) the output MD is the road load, the shaft torque less
        # the car's inertia torque J_v a_out
        D[:, 0], D[:, 1] = signals.disturbance_torque, engine_ff
        D[:, 2] = signals.output_torque - self.J_vehicle * self._a_hat
        self._u_ff, self._e_ff = float(u_ff[0]), float(engine_ff[0])
        if self.mimo:
            if self.kind != "POUS":
                e_lo, e_hi = self._path_engine_bounds(t, T_in)
            elif self.trajectory:
                e_lo, e_hi = self.trajectory.engine_bounds(T_in)
            else:
                e_lo, e_hi = (1.0 - self.cmax) * T_in, T_in
            u_min, u_max = self._u_min, self._u_max  # preallocated: no allocation in the sample
            u_min[0], u_min[1] = -self._u_ff, e_lo - self._e_ff
            u_max[0], u_max[1] = self.capacity - self._u_ff, e_hi - self._e_ff
        else:
            u_min, u_max = self._u_min, self._u_max
            u_min[0], u_max[0] = -self._u_ff, self.capacity - self._u_ff
        y = self._y
        y[0], y[1] = signals.input_speed, signals.output_speed
        du, info = self.controller.update(y, R, D, u_min=u_min, u_max=u_max)
        self.step_times.append(info.step_time)
        # advance the feedforward's actuator state and dead-time line by one sample
        self._T_ff = a * self._T_ff + b * pipe[0]
        if d:
            self._history[:-1] = self._history[1:]
            self._history[-1] = self._u_ff
        on = min(max(self._u_ff + float(du[0]), 0.0), self.capacity)
        if self.kind != "POUS":
            engine = self._e_ff + (float(du[1]) if self.mimo else 0.0)
            lo, hi = self._path_engine_bounds(t, T_in)
            cut = T_in - min(max(engine, lo), hi)  # negative: the engine is raised (a blip)
        elif self.mimo and self.trajectory is not None:
            lo, hi = self.trajectory.engine_bounds(T_in)
            cut = T_in - min(max(self._e_ff + float(du[1]), lo), hi)  # negative: the engine is raised
        elif self.mimo:
            engine = self._e_ff + float(du[1])
            cut = min(max(T_in - engine, 0.0), self.cmax * max(T_in, 0.0))
        else:
            cut = T_in - self._e_ff
        self.law_times.append(time.perf_counter() - t0)
        return SpeedRequest(on, cut)

    @property
    def solver_failures(self) -> int:
        """Speed-phase samples in which every QP solver failed and the PID acted."""
        return self.controller.fallback_samples

    def stats(self) -> dict[str, float]:
        """Step-time statistics [us] (MPC update and whole law), solver failures, samples."""
        med, p99 = step_time_stats(self.step_times)
        lmed, lp99 = step_time_stats(self.law_times)
        return {"step_time_median_us": med, "step_time_p99_us": p99, "law_time_median_us": lmed,
                "law_time_p99_us": lp99, "solver_failures": self.solver_failures,
                "primary_solver_failures": self.mpc.primary_failures, "speed_phase_samples": len(self.step_times),
                "landing_replans": int(self.landing_replanned is not None)}
