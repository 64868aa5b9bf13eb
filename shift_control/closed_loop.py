"""Closed-loop shift control of every shift type: one phase structure, three speed-phase laws.

Every type runs its sequence (:data:`~shift_control.phases.SEQUENCES`): TSS for POUS and PFDS
(table below), STS for PODS and PFUS, where ``SPEED`` comes first and acts on the *offgoing*
clutch (the law's request; the oncoming clutch is kept filled at ``kiss_request`` and its
capacity is the drag the law holds back), then ``TORQUE`` hands over after synchronisation (the
oncoming clutch ramps to its static torque in ``handover_time``, the offgoing one carries the rest
times ``handover_factor``, the speed phase's engine request fades out).  The acting element, the
sign of its slip and the speed-phase mode come from the plan
(:meth:`~shift_control.prediction.SpeedPhaseShift.of`); the MPC's engine torque is raised above the
drag in a PFDS (a blip), held at the driver's torque in a PODS (kick-down) and at the drag in a
PFUS (:meth:`~shift_control.speed_laws.MPCSpeedLaw.engine_bounds`).

:class:`ShiftController` runs the phases of a TSS shift exactly like the ramp baseline
(:class:`~shift_control.ramps.RampShiftController`) names them -- ``PREP`` (fill),
``TORQUE`` (handover ramps), ``SPEED``, ``REINST`` -- with the exit conditions of
:class:`~shift_control.strategy.PhaseMachine` and the non-speed requests of
:class:`~shift_control.pid_shift.PIDShiftController` (TSS branch):

=========== ===========================================================================
phase       requests
=========== ===========================================================================
before      offgoing clamped (``clamp``), oncoming empty
PREP        oncoming ``fill_request`` (``kiss_request`` in a PFUS: ``PIDShiftSettings.prep_request``);
            offgoing lowered to ``hold_margin`` x its torque
TORQUE      oncoming ramps to its static torque in ``torque_time``; offgoing carries the
            rest of the *measured* input torque beside the oncoming clutch's measured
            capacity, times ``hold_margin``
SPEED       the speed-phase law (below); offgoing 0
REINST      oncoming ramps to its clamp level, the engine cut ramps out
DONE        oncoming clamped
=========== ===========================================================================

Only the speed phase differs between the controllers (a :class:`~shift_control.speed_laws.SpeedPhaseLaw`):

:class:`~shift_control.speed_laws.PIDSpeedLaw`
    :class:`~shift_control.pid_shift.SpeedPhasePID`: feedforward (the oncoming clutch's static
    torque for the input torque plus the reflected inertia times the profile's input
    acceleration, previewed by the actuator delay) plus PID on the slip rebuilt from the
    *measured input speed* and a filtered output speed -- i.e. on
    :math:`g_{on}(\\omega_{in,ref} - \\omega_{in})` up to the slowly varying output-speed
    estimate -- and the engine cut :math:`c = \\eta J G |\\dot s_r|` (full compensation).
:class:`~shift_control.speed_laws.MPCSpeedLaw`
    :class:`~controllers.mpc.OffsetFreeMPC` on the oncoming clutch request (SISO), or on
    the clutch request *and* the engine torque (``mimo=True``).  The prediction model is
    the gearbox alone (:func:`~shift_control.prediction.speed_phase_model`), built once.  The MPC tracks the input
    speed :math:`\\omega_{R3}` along the same :class:`~controllers.profiles.SpeedProfile`
    the PID follows, sampled over the horizon:

    .. math:: r_{k+i} = i_{new}\\,(\\hat\\omega_{out} + \\dot\\omega_{out}\\, i\\,h)
              + \\operatorname{sgn}(s_0)\\, s_r(t_{k+i}) / g_{on}, \\qquad i = 1..N_p,

    with the same filtered output speed :math:`\\hat\\omega_{out}` and planned output
    acceleration as the PID.  Like the PID it acts *around the feedforward*: its MVs are
    corrections of the PID's clutch feedforward (and, MIMO, of the feedforward engine torque
    :math:`T_{in} - c`, within :math:`[(1 - c_{max}) T_{in}, T_{in}]`); the feedforward
    enters the prediction as measured disturbances, previewed over the horizon.  The SISO
    MPC applies the PID's engine cut unchanged.  When every QP solver fails in a sample, the
    PID (run alongside as a shadow so that its filters and integrator are current) acts for
    that sample and the sample is counted (:attr:`MPCSpeedLaw.solver_failures`).

Tuned values (:data:`~shift_control.tunings.SHIFT_SETTINGS`, :data:`~shift_control.tunings.PID_GAINS`,
:data:`~shift_control.tunings.MPC_TUNING`,
:data:`~shift_control.tunings.MIMO_MPC_TUNING`) come from :func:`bondshift.experiments.tune_all`; the measured
head to head is in ``docs/experiments.md``.

Measurements used (names as in :class:`~simulator.Measurement`; defaults are those of the
full powertrain of :mod:`bondshift.scenarios`): the oncoming and offgoing elements'
slip ``f(..)``, torque ``e(..)`` and capacity ``cap(..)``; the input-shaft speed
``f(turbine)``; the gearbox output speed (its output member's inertia, e.g. ``f(gearbox.rav.I_R2)``); the engine torque
``e(engine_torque)`` (after the cut: the controller adds its own last cut back to get the
input torque before the cut); the half-shaft torque
``e(halfshaft_spring) + e(halfshaft_damper)`` divided by the final-drive ratio as the
gearbox output torque ``tau_out``.

Why ``tau_out`` is a measured disturbance and not left to the observer: the gearbox-only
model has the small output-ring inertia where the real gearbox sees the half shafts and
the vehicle; with the measured shaft torque on it the model is exact for the gearbox
(checked against the hybrid plant to 1 % in the speed phase), while an observer
disturbance would have to learn the 5-7 Hz shuffle torque, which it cannot at 10 ms.  The
observer's integrating disturbance states (``"state"``: one per model state) then only
absorb what is really unknown (friction and actuator errors, the inertia of the output
side over a sample).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from shift_control.pid_shift import PIDShiftSettings, shift_command

from .errors import ShiftControlError
from .errors import check_finite as _check
from .kickdown import KickDownPath
from .phases import Phase
from .speed_laws import ShiftSignals, SignalNames, SpeedPhaseLaw
from .strategy import PhaseMachine, PhaseSettings, ShiftPlan
from .trajectory import OutputTorquePath
from .tunings import SHIFT_SETTINGS

__all__ = [
    "ShiftController",
]

_PHASES = PhaseSettings()
_SIGNALS = SignalNames()


# ============================================================================== the controller
class ShiftController:
    """A closed-loop shift of any type: the shared phases around a :class:`~shift_control.speed_laws.SpeedPhaseLaw`.

    A callable ``controller(meas) -> simulator.Command`` for
    :func:`bondshift.scenarios.run_shift`; :attr:`log` gives the phases
    (``intervals(t_end)`` as :class:`~shift_control.ramps.PhaseLog`).

    Parameters
    ----------
    plan
        The shift, any type (TSS or STS sequence).
    law
        The speed-phase law.
    dt
        Sample time [s].
    settings
        Levels and timing of the non-speed phases (:class:`~shift_control.pid_shift.PIDShiftSettings`:
        ``t_start``, ``torque_time``, ``fill_request``, ``hold_margin``, ``hold_offset``,
        ``clamp``, ``timeout_margin``).
    phases
        Exit conditions and timeouts (:class:`~shift_control.strategy.PhaseSettings`).
    element_prefix
        Prefix of the gearbox element names in the plant (``"gearbox."``).
    inputs
        External inputs held during the shift (``{"pedal": .., "grade": ..}``).
    intervention_input
        Name of the engine-cut input.
    capacity_limit
        Element (full name) -> largest request [N m].
    held
        Further elements requested at a fixed capacity (``{"LU": 1500.0}``).
    signals
        Measurement names (:class:`~shift_control.speed_laws.SignalNames`).

    Raises
    ------
    ShiftControlError
        For a trajectory on a shift that is not a power-on upshift, or a bad parameter.
    """

    def __init__(self, plan: ShiftPlan, law: SpeedPhaseLaw, *, dt: float = 0.01,
                 settings: PIDShiftSettings = SHIFT_SETTINGS, phases: PhaseSettings = _PHASES,
                 element_prefix: str = "", inputs: Mapping[str, float] | None = None,
                 intervention_input: str = "tau_int", capacity_limit: Mapping[str, float] | None = None,
                 held: Mapping[str, float] | None = None, signals: SignalNames = _SIGNALS,
                 trajectory: OutputTorquePath | KickDownPath | None = None):
        if not isinstance(plan, ShiftPlan):
            raise ShiftControlError(f"plan must be a ShiftPlan, found {type(plan).__name__}")
        self.kickdown = trajectory if isinstance(trajectory, KickDownPath) else None
        if self.kickdown is not None:  # a kick-down's path (shift_control.kickdown) checks its own shift type
            trajectory = None
        if trajectory is not None and not isinstance(trajectory, OutputTorquePath):
            raise ShiftControlError(f"trajectory must be an OutputTorquePath, found {type(trajectory).__name__}")
        self.trajectory = trajectory
        if trajectory is not None and plan.shift_type.value != "POUS":
            raise ShiftControlError(f"the planned output-torque trajectory is for power-on upshifts; "
                                    f"{plan.from_gear}->{plan.to_gear} at {plan.input_torque} N m is a "
                                    f"{plan.shift_type.value} (trajectory=None)")
        for name in ("start", "step", "stats"):
            if not callable(getattr(law, name, None)):
                raise ShiftControlError(f"law must have start(), step() and stats(); {type(law).__name__} has no "
                                        f"{name}()")
        self.plan, self.law, self.s, self.sig = plan, law, settings, signals
        self.dt = _check("dt", dt, positive=True)
        pre = element_prefix
        self.on, self.off = pre + plan.oncoming, pre + plan.offgoing
        self.staying = tuple(pre + e for e in sorted(plan.staying))
        self.limit = {k: _check(f"capacity_limit[{k}]", v, positive=True) for k, v in (capacity_limit or {}).items()}
        self.held = dict(held or {})
        self.inputs = dict(inputs or {})
        self.intervention_input = intervention_input
        self.machine = PhaseMachine(plan, phases, t_start=settings.t_start, element_prefix=pre)
        self.k_on, self.k_off = abs(plan.oncoming_static), abs(plan.offgoing_static)
        t_in = abs(plan.input_torque)
        self.on_clamp = settings.clamp * self.k_on * t_in + settings.hold_offset
        self.off_clamp = settings.clamp * self.k_off * t_in + settings.hold_offset
        self.off_hold = settings.hold_margin * self.k_off * t_in + settings.hold_offset
        self.tss = plan.torque_first
        self.acting = self.on if self.tss else self.off
        # the clamp's floor once the oncoming element is locked (PIDShiftController's): not in a POUS, whose
        # clamp carries the engine's torque; a power-off or STS shift's small torque would let the shuffle
        # after the lock break it loose
        floor = settings.clamp_floor * self.limit[self.on] if self.on in self.limit else 0.0
        self.on_clamp_locked = self.on_clamp if plan.shift_type.value == "POUS" else max(self.on_clamp, floor)
        self._phase: Phase | None = None
        self._entry = (0.0, 0.0, 0.0)  # time, oncoming request, cut at the phase's entry
        self._req = (0.0, self._cap(self.off, self.off_clamp), 0.0)
        self.trace: list[tuple[float, float, float, float]] = []

    @property
    def log(self) -> PhaseMachine:
        """The phase machine (``intervals(t_end)`` as :class:`~shift_control.ramps.PhaseLog`)."""
        return self.machine

    def stats(self) -> dict[str, float]:
        """The law's statistics (step times [us], solver failures) plus the phase timeouts."""
        out = dict(self.law.stats())
        out["phase_timeouts"] = self.machine.timeouts
        return out

    @property
    def step_time_median_us(self) -> float:
        """Median speed-phase step time of the law [us] (NaN before the speed phase)."""
        return float(self.law.stats()["step_time_median_us"])

    @property
    def step_time_p99_us(self) -> float:
        """99th percentile of the speed-phase step time [us]."""
        return float(self.law.stats()["step_time_p99_us"])

    @property
    def solver_failures(self) -> int:
        """Speed-phase samples in which the MPC's solvers failed and the PID acted (0 for the PID)."""
        return int(self.law.stats()["solver_failures"])

    def _cap(self, name: str, value: float) -> float:
        return max(0.0, min(float(value), self.limit.get(name, math.inf)))

    def _signals(self, meas) -> ShiftSignals:
        s, n = meas.signals, self.sig
        engine = float(s[n.engine_torque])
        sig = ShiftSignals(
            slip=float(s[f"f({self.on})"]),
            input_torque=engine + self._req[2],  # the engine torque before the cut applied over the last sample
            input_speed=float(s[n.input_speed]),
            output_speed=float(s[n.output_speed]),
            offgoing_torque=float(s[f"e({self.off})"]),
            output_torque=n.output_torque_scale * sum(float(s[k]) for k in n.output_torque),
            oncoming_capacity=float(s[f"cap({self.on})"]),
            oncoming_request=self._req[0],
        )
        if self.tss:
            return sig
        # STS: the speed phase acts on the offgoing clutch; the filled oncoming one is the disturbance
        return sig._replace(acting_capacity=float(s[f"cap({self.off})"]), acting_request=self._req[1],
                            other_torque=float(s[f"e({self.on})"]))

    def __call__(self, meas):
        """One sample: a :class:`simulator.Command` for the measurement ``meas``."""
        t = float(meas.time)
        phase = self.machine.update(meas)
        sig = self._signals(meas) if phase is not None else None
        if phase is not self._phase:
            self._phase = phase
            self._entry = (t, self._req[0], self._req[2])
            if phase is Phase.TORQUE and self.trajectory is not None:
                self.trajectory.start_torque_phase(t, self.dt, self.machine.torque_threshold)
            if phase is Phase.TORQUE and self.kickdown is not None:
                self.kickdown.start_torque_phase(t, self.dt, sig.acting_capacity, sig.oncoming_capacity)
            if phase is Phase.SPEED:
                duration = self.law.start(t, sig)
                self.machine.speed_timeout = max(self.machine.speed_timeout, duration + self.s.timeout_margin)
        on, off, cut = self._requests(phase, t, meas, sig)
        on, off = self._cap(self.on, on), self._cap(self.off, off)
        self._req = (on, off, cut)
        return shift_command(self, on, off, cut)

    def _requests(self, phase: Phase | None, t: float, meas, sig: ShiftSignals | None) -> tuple[float, float, float]:
        s = self.s
        t0, on0, cut0 = self._entry
        if phase is None:
            return 0.0, self.off_clamp, 0.0
        if phase is Phase.PREP:
            off = self.off_hold if self.kickdown is None else self.kickdown.prep_offgoing()
            return s.prep_request(self.plan.shift_type), off, 0.0
        if phase is Phase.TORQUE and self.kickdown is not None:
            return self.kickdown.torque_phase(t, on0, sig.oncoming_capacity, sig.acting_capacity, s.fill_request)
        if phase is Phase.TORQUE and self.trajectory is not None:
            return self.trajectory.torque_phase(t, on0, sig.oncoming_capacity, s.fill_request, sig.offgoing_torque)
        if phase is Phase.TORQUE and not self.tss:
            # STS, after synchronisation: the oncoming clutch takes the torque over quickly; the
            # offgoing one carries what is left times handover_factor < 1 (the input drifts just past
            # synchronism, so the oncoming clutch locks); the speed phase's engine request fades out
            r = min(1.0, (t - t0) / s.handover_time)
            on = on0 + r * (max(self.k_on * abs(sig.input_torque), s.fill_request) - on0)
            rest = self.k_off * max(0.0, abs(sig.input_torque) - sig.oncoming_capacity / self.k_on)
            return on, s.handover_factor * rest, (1.0 - r) * cut0
        if phase is Phase.TORQUE:
            r = min(1.0, (t - t0) / s.torque_time)
            on = on0 + r * (max(self.k_on * abs(sig.input_torque), s.fill_request) - on0)
            rest = self.k_off * max(0.0, abs(sig.input_torque) - sig.oncoming_capacity / self.k_on)
            return on, s.hold_margin * rest, 0.0
        if phase is Phase.SPEED:
            req = self.law.step(t, sig)
            self.trace.append((t, sig.slip, req.oncoming, req.cut))
            if not self.tss:  # the law's request is the offgoing clutch's; the oncoming one stays filled
                return s.kiss_request, req.oncoming, req.cut
            return req.oncoming, 0.0, req.cut
        if phase is Phase.REINST:
            r = min(1.0, (t - t0) / self.machine.settings.reinst_time)
            if self.trajectory is not None:
                cut = self.trajectory.reinstatement_cut(cut0, r, sig.input_torque)
            elif self.kickdown is not None:
                cut = self.kickdown.reinstatement_cut(cut0, r)
            else:
                cut = (1.0 - r) * cut0
            return on0 + r * (self._clamp(meas) - on0), 0.0, cut
        return self._clamp(meas), 0.0, 0.0

    def _clamp(self, meas) -> float:
        """The oncoming clamp level (with the floor once the oncoming element is locked, except in a POUS)."""
        return self.on_clamp_locked if self.on in meas.locked else self.on_clamp
