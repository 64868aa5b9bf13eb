"""A real drive: a speed trace (the WLTC class 3b, the NEDC, a CSV file) driven from standstill.

The transmission controller of a speed-trace drive, :class:`DriveSupervisor`, is the
per-sample controller of the :class:`simulator.hybrid.HybridSimulator` on the vehicle plant with the
wheel brake (:func:`bondshift.vehicle.build_vehicle_plant`).  Each sample it

1. checks the engine's **stall limit** (:func:`bondshift.vehicle.check_stall`: a stall fails
   the run);
2. steps the **clutch temperatures** (:class:`gearbox_models.clutch_thermal.ClutchThermalModel`)
   with every pack's measured friction power :math:`|\\tau\\,\\omega_{slip}|`;
3. asks the **driver** (:class:`bondshift.driver.TraceDriver`, or for a pedal profile with a brake column
   :class:`bondshift.driver.ProfileDriver`) for pedal and brake;
4. decides the **shift events** (below) and runs the active shift's controller;
5. schedules the **lock-up** (:class:`bondshift.vehicle.LockupSchedule`, frozen during a shift),
   adds the **idle control** (:class:`bondshift.vehicle.IdleSpeedController`) to the engine's
   pedal and applies the **brake** pedal as brake capacity.

Shift events of a real drive:

* **schedule** with hysteresis for every gear
  (:class:`shift_control.strategy.ShiftSchedule`) on the driver's pedal and the output speed;
  the wanted gear is followed step after step to where the schedule settles
  (:func:`target_gear`), so a fast deceleration or a kick-down asks for several gears at once;
* **skip-shifts**: the shift goes to the farthest gear towards the target that the shift table
  reaches by one swap of one element (7 -> 5, 4 -> 2, ...); beyond it the shifts follow as a
  **sequence** of single swaps, each starting right after the previous one ends
  (:func:`next_step`);
* **coast upshifts at little drag** (input torque within :data:`COAST_UPSHIFT_DRAG` below 0,
  the pedal just released) run as TSS shifts, the oncoming element pulling the input down;
* **a coast downshift the driver turns into a drive-off** (a power-off downshift with the lock-up
  open, the pedal pressed during it): the engine gets the driver's pedal at once, the converter
  passing its torque to the input the oncoming element is pulling up (the car does not sag);
* **kick-down**: a downshift wanted at a pedal of at least ``kickdown_pedal`` starts at once
  (no wait for a steady pedal, no minimum time in the gear);
* **power-off downshifts to a stop**: braking, the pedal is 0 and the schedule's coast lines
  take the gears down as the car slows; a shift into a gear the lock-up schedule keeps open
  (1st) waits until the lock-up clutch has opened, so the engine is not pulled through the
  speed phase; the car stops in the gear it reached, and at rest
  (the brake holding the car, the lock-up open, the turbine still) a lower gear is engaged
  by swapping the elements directly (no speed phase: no slip, no heat);
* **change of mind**: when the driver's pedal moves by more than ``change_of_mind_pedal``
  from the pedal the shift was planned for (or the brake is pressed during a power-on shift)
  and the schedule then wants another gear, a shift still in its ``PREP`` phase (the oncoming
  element filling, the offgoing one still locked), or in the torque phase of a torque-speed
  sequence while the offgoing element is still locked (the old gear has not slipped: braking
  in a coast upshift), is **aborted** and the old gear held; a
  shift past that point is **re-targeted**: its controller finishes it (never two elements left
  slipping without control), and the shift to the new target starts at once after it.

The TCU's **thermal protection**: before a shift starts, the acting pack's allowed slip
energy (:func:`gearbox_models.clutch_thermal.allowed_slip_energy`) shortens the PID's speed
phase (:func:`gearbox_models.clutch_thermal.protected_speed_time`); the friction coefficient's
temperature dependence (``mu_of_temperature``) scales each pack's capacity by
:math:`\\mu(T)/\\mu_0`.

The report (:func:`trace_error`): the driving error against GTR 15's tolerance, the band
:math:`[\\min_{|s-t|\\le 1} v(s) - 2,\\ \\max_{|s-t|\\le 1} v(s) + 2]` km/h around the trace;
the number of excursions out of it and their total time.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gearbox_models.clutch_thermal import DEFAULT_THERMAL, ClutchThermalModel, ThermalParameters, protected_speed_time
from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN, PowertrainParameters, rpm
from shift_control.phases import Phase
from shift_control.strategy import ShiftSchedule, default_schedule, output_speed_from_vehicle, plan_shift
from simulator import Command, Measurement

__all__ = [
    "COAST_UPSHIFT_DRAG",
    "GTR15_SPEED_TOLERANCE_KMH",
    "GTR15_TIME_TOLERANCE_S",
    "INPUT_TORQUE_SIGNAL",
    "DriveEvent",
    "DriveSettings",
    "DriveSupervisor",
    "next_step",
    "single_swap",
    "target_gear",
    "temperature_history",
    "tolerance_band",
    "trace_error",
]

GTR15_SPEED_TOLERANCE_KMH = 2.0
"""GTR 15's driving tolerance in speed [km/h]."""
GTR15_TIME_TOLERANCE_S = 1.0
"""GTR 15's driving tolerance in time [s]."""

COAST_UPSHIFT_DRAG = 25.0
"""[D] An upshift whose input torque is negative but above ``-COAST_UPSHIFT_DRAG`` [N m] is planned as
power-on (TSS, the oncoming element changes the speed): the drag alone would take the input down
to the new gear's speed in seconds (two of the WLTC's three such PFUS timed out at 3.9 s)."""

GEARBOX_PREFIX = "gearbox."
LOCKUP = "LU"
INPUT_TORQUE_SIGNAL = "input_torque"
"""Measurement name of the gearbox input torque with the lock-up clutch open [N m]: the turbine's torque
(converter fluid less stator reaction) plus what a slipping lock-up clutch passes
(:meth:`bondshift.cycle_trace.DriveSupervisor.input_torque`), less the engine intervention of the last
sample (as ``e(engine_torque)``, after the intervention: a controller adds its last cut back)."""


@dataclass(frozen=True)
class DriveSettings:
    """How a speed-trace drive starts and when it may shift (times [s]).

    Attributes
    ----------
    start_gear : str
        The gear the car stands in at t = 0 (held by the brake, engine at idle).
    dt : float
        Controller sample time [s].
    min_gear_time : float
        Shortest time in a gear after a shift before the schedule may start the next one
        (kick-downs and the steps of a sequence do not wait).
    pedal_steady_time, pedal_tolerance : float
        A scheduled shift starts only when the driver's pedal moved less than
        ``pedal_tolerance`` [-] over the last ``pedal_steady_time`` [s].
    max_shift_time : float
        A shift still running after this long is ended (counted as not completed).
    pedal_blend_time : float
        During a shift the engine keeps the pedal of the shift's start; after it the driver's
        pedal is blended in over this time.
    kickdown_pedal : float
        A downshift wanted at or above this pedal [-] starts at once.
    change_of_mind_pedal : float
        A pedal change [-] during a shift beyond which the strategy re-plans (abort or re-target).
    hydraulic : bool
        Hydraulic actuators on the gearbox elements (else ideal ones).
    friction : str
        Friction law of the gearbox elements.
    mu_of_temperature : bool
        Whether the packs' friction coefficient follows their temperature.
    protection : bool
        Whether the TCU limits a shift's slip energy on a hot pack.
    """

    start_gear: str = "1"
    dt: float = 0.01
    min_gear_time: float = 1.0
    pedal_steady_time: float = 0.3
    pedal_tolerance: float = 0.1
    max_shift_time: float = 4.0
    pedal_blend_time: float = 0.3
    kickdown_pedal: float = 0.7
    change_of_mind_pedal: float = 0.2
    hydraulic: bool = True
    friction: str = "coulomb"
    mu_of_temperature: bool = False
    protection: bool = True

    def __post_init__(self):
        if not isinstance(self.start_gear, str) or not self.start_gear:
            raise ValueError(f"start_gear must be a gear name, found {self.start_gear!r}")
        for name in ("dt", "min_gear_time", "pedal_steady_time", "pedal_tolerance", "max_shift_time",
                     "pedal_blend_time", "kickdown_pedal", "change_of_mind_pedal"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, found {v!r}")


# ================================================================================ gear choice
def single_swap(a: str, b: str, table: Mapping[str, frozenset[str]]) -> bool:
    """Whether ``a -> b`` releases one element and applies one (a shift the controllers run)."""
    return a != b and len(table[a] - table[b]) == 1 and len(table[b] - table[a]) == 1


def target_gear(schedule: ShiftSchedule, gear: str, pedal: float, output_speed: float) -> str:
    """Where the schedule settles from ``gear``: :meth:`~shift_control.strategy.ShiftSchedule.select_gear` repeated.

    Parameters
    ----------
    schedule : shift_control.strategy.ShiftSchedule
        The lines.
    gear : str
        The present gear.
    pedal : float
        Driver's pedal [-].
    output_speed : float
        Gearbox output speed [rad/s].
    """
    g = gear
    for _ in range(len(schedule.gears)):
        nxt = schedule.select_gear(g, pedal, output_speed)
        if nxt == g:
            break
        g = nxt
    return g


def next_step(gear: str, target: str, gears: Sequence[str], table: Mapping[str, frozenset[str]]) -> str:
    """The next shift from ``gear`` towards ``target``: the farthest gear on the way one swap away.

    A neighbouring gear is always one swap away in the gearboxes of the library; a skip that
    the table does not allow becomes a sequence of shifts.
    """
    i, j = gears.index(gear), gears.index(target)
    step = 1 if j > i else -1
    for k in range(j, i, -step):
        if single_swap(gear, gears[k], table):
            return gears[k]
    return gears[i + step]


# ================================================================================ records
@dataclass
class DriveEvent:
    """A strategy event that is not a shift of its own: an abort, a re-target, a standstill swap.

    Attributes
    ----------
    time : float
        [s].
    kind : str
        ``"abort"``, ``"retarget"`` or ``"standstill"``.
    shift : int or None
        Index of the shift concerned.
    detail : str
        What happened.
    """

    time: float
    kind: str
    shift: int | None
    detail: str


class DriveSupervisor:
    """The transmission controller of a speed-trace drive: ``supervisor(meas) -> Command`` (module docstring).

    Parameters
    ----------
    plant : simulator.plant.HybridPlant
        From :func:`bondshift.vehicle.build_vehicle_plant`.
    driver : callable
        :data:`bondshift.vehicle.Driver` (``state -> (pedal, brake)``).
    grade : callable
        Road grade [rad] over time [s].
    controller : str
        Shift controller kind (:func:`bondshift.cycle.shift_controller`).
    settings : DriveSettings
        Start and shift conditions.
    schedule : shift_control.strategy.ShiftSchedule or None
        Default :func:`shift_control.strategy.default_schedule`.
    params : gearbox_models.vehicle_parameters.PowertrainParameters
        The vehicle.
    thermal : gearbox_models.clutch_thermal.ThermalParameters
        The packs' thermal parameters.
    lockup : bondshift.vehicle.LockupSchedule or None
        Lock-up schedule (default :class:`bondshift.vehicle.LockupSchedule`).
    record_factory : callable
        ``record_factory(index, from, to, type, start, pedal, torque, rpm, kmh, controller)``
        -> a shift record (:class:`bondshift.cycle.ShiftRecord`).
    controller_factory : callable
        ``controller_factory(kind, plan, inputs, dt, t_start, speed_time)`` -> shift controller.

    Attributes
    ----------
    gear : str
        Engaged gear (the old one during a shift).
    records : list
        The shift records.
    events : list of DriveEvent
        Aborts, re-targets and standstill swaps.
    gear_trace : list of tuple
        ``(time, gear)`` per call.
    log : dict of list
        Per call: ``driver_pedal``, ``brake_pedal``, ``engine_pedal`` [-], ``lockup_capacity``
        [N m] and per pack ``T_<element>`` [C].
    refused : list of tuple
        ``(time, from, to, reason)`` of shifts that could not be planned.
    thermal : gearbox_models.clutch_thermal.ClutchThermalModel
        The pack temperatures.
    """

    def __init__(self, plant, driver, grade, controller: str, settings: DriveSettings,
                 schedule: ShiftSchedule | None, params: PowertrainParameters, thermal: ThermalParameters,
                 lockup, record_factory, controller_factory):
        from .vehicle import BRAKE, LockupSchedule, _idle_at_stall

        self.plant, self.driver, self.grade, self.kind, self.s = plant, driver, grade, controller, settings
        self.params = params
        gb = params.gearbox
        self.gb = gb
        self.schedule = schedule or default_schedule(gb)
        self.gears = tuple(self.schedule.gears)
        self.table = {g: frozenset(gb.table[g]) for g in gb.table}
        self.lockup = lockup or LockupSchedule()
        self.idle = _idle_at_stall(params)
        self.brake_name = BRAKE
        self.elements = tuple(plant.elements)
        self.packs = tuple(e for e in self.elements if e.startswith(GEARBOX_PREFIX))
        self.thermal = ClutchThermalModel({e.removeprefix(GEARBOX_PREFIX): gb.pack(e.removeprefix(GEARBOX_PREFIX))
                                           for e in self.packs}, thermal, settings.mu_of_temperature)
        self.make_record, self.make_controller = record_factory, controller_factory
        self.gear = settings.start_gear
        self.records: list = []
        self.events: list[DriveEvent] = []
        self.refused: list[tuple[float, str, str, str]] = []
        self.gear_trace: list[tuple[float, str]] = []
        self.log: dict[str, list[float]] = {k: [] for k in ("driver_pedal", "brake_pedal", "engine_pedal",
                                                            "lockup_capacity")}
        for e in self.packs:
            self.log[f"T_{e.removeprefix(GEARBOX_PREFIX)}"] = []
        self.active = None
        self.pending: str | None = None
        self.free_from = settings.min_gear_time
        self.lockup_capacity = 0.0
        self.lockup_wanted = False
        self._tau_int = 0.0  # the intervention of the last sample
        self.last_end: float | None = None
        self.last_pedal = 0.0
        self._pedals: deque[tuple[float, float]] = deque()
        self._ratio = {g: _ratio(g, params) for g in self.gears}
        # per-sample names and values computed once: (pack, short name, effort key, flow key, log key)
        self._pack_keys = tuple((e, e.removeprefix(GEARBOX_PREFIX), f"e({e})", f"f({e})",
                                 f"T_{e.removeprefix(GEARBOX_PREFIX)}") for e in self.packs)
        self._holding: dict[str, dict[str, float]] = {}
        output_speed_from_vehicle(0.0, params.final_drive_ratio, params.wheel_radius)  # checks the driveline
        self._fd, self._rw = float(params.final_drive_ratio), float(params.wheel_radius)

    # ---------------------------------------------------------------------------- each sample
    def __call__(self, meas: Measurement) -> Command:
        """One sample (module docstring); raises :class:`bondshift.vehicle.EngineStallError` on a stall."""
        from .vehicle import LOCKUP_CAPACITY, VehicleState, check_stall, engine_pedal

        t, dt, p = float(meas.time), self.s.dt, self.params
        sig = meas.signals
        w_e, v = sig["f(engine)"], sig["f(vehicle)"]
        lu_locked = LOCKUP in meas.locked
        check_stall(t, w_e, p, f"gear {self.gear}, lock-up {'locked' if lu_locked else 'open'}")
        temps = self.thermal.step({short: sig[ek] * sig[fk] for _, short, ek, fk, _ in self._pack_keys}, dt)
        tr = 1.0
        t_p = sig["e(converter_fluid)"]
        if not lu_locked and t_p > 2.0:
            tr = min(2.0, max(1.0, (t_p - sig["e(converter_stator)"]) / t_p))
        held = self.brake_name in meas.locked
        state = VehicleState(t, v, w_e, sig["f(turbine)"], self.gear, self._ratio[self.gear] * p.final_drive_ratio,
                             lu_locked, tr, held, dt)
        pedal, brake = self.driver(state)
        pedal, brake = min(1.0, max(0.0, float(pedal))), min(1.0, max(0.0, float(brake)))
        self._remember(t, pedal)
        w_out = v * self._fd / self._rw  # output_speed_from_vehicle(v, p.final_drive_ratio, p.wheel_radius)
        if self.active is None:
            self._lockup(pedal, v, w_e)
            self._maybe_start(t, pedal, brake, w_out, meas, held)
        else:
            self._change_of_mind(t, pedal, brake, w_out, meas.locked)
            if self.lockup_wanted and not self.lockup.engine_allows(w_e / rpm(1.0), True):
                self.lockup_wanted = False  # the engine floor holds during a shift too (LockupSchedule)
        if self.active is not None:
            rec = self.active
            if getattr(rec, "lockup_open", False):  # the controller reads the input torque through the converter
                meas = Measurement(meas.time, {**sig, INPUT_TORQUE_SIGNAL: self.input_torque(sig) - self._tau_int},
                                   meas.locked)
            cmd = rec.controller(meas)
            caps = {e: float(c) for e, c in cmd.capacity.items() if e != LOCKUP}
            tau_int = float(cmd.inputs.get("tau_int", 0.0))
            driver_pedal_engine = rec.pedal
            if rec.shift_type == "PFDS" and not lu_locked and pedal > rec.pedal:
                driver_pedal_engine = pedal  # a coast-down the driver turns into a drive-off: the converter
                # passes the engine's torque on to the input the oncoming element is pulling up
            if self._finished(t):
                self._end(t, meas.locked)
        else:
            caps = self._hold_capacities()
            tau_int = 0.0
            driver_pedal_engine = self._blended(t, pedal)
        # the lock-up ramps towards its schedule (frozen during a shift)
        if self.lockup_wanted:
            self.lockup_capacity = min(LOCKUP_CAPACITY, self.lockup_capacity + self.lockup.close_rate * dt)
        else:
            self.lockup_capacity = max(0.0, self.lockup_capacity - self.lockup.open_rate * dt)
        if self.s.mu_of_temperature:
            for e in self.packs:
                if e in caps:
                    caps[e] *= self.thermal.mu_factor(e.removeprefix(GEARBOX_PREFIX))
        caps[LOCKUP] = self.lockup_capacity
        caps[self.brake_name] = brake * p.brake_max_torque
        idle = self.idle.torque(w_e, dt)
        p_engine = engine_pedal(driver_pedal_engine, idle, w_e, p)
        log = self.log
        log["driver_pedal"].append(pedal)
        log["brake_pedal"].append(brake)
        log["engine_pedal"].append(p_engine)
        log["lockup_capacity"].append(self.lockup_capacity)
        for _, short, _, _, key in self._pack_keys:
            log[key].append(temps[short])
        self.gear_trace.append((t, self.gear))
        self._tau_int = tau_int
        return Command({"pedal": p_engine, "tau_int": tau_int, "grade": float(self.grade(t))}, caps)

    # ---------------------------------------------------------------------------- pieces
    def _lockup(self, pedal: float, v: float, w_e: float) -> None:
        self.lockup_wanted = (self.lockup.closed(self.gear, 3.6 * v, pedal, self.lockup_wanted)
                              and self.lockup.engine_allows(w_e / rpm(1.0), self.lockup_wanted))

    def _hold_capacities(self) -> dict[str, float]:
        caps = self._holding.get(self.gear)
        if caps is None:
            engaged = self.table[self.gear]
            caps = self._holding[self.gear] = {
                e: (self.gb.pack(e.removeprefix(GEARBOX_PREFIX)).max_dynamic_torque
                    if e.removeprefix(GEARBOX_PREFIX) in engaged else 0.0) for e in self.packs}
        return dict(caps)

    def _blended(self, t: float, pedal: float) -> float:
        if self.last_end is None:
            return pedal
        r = (t - self.last_end) / self.s.pedal_blend_time
        return pedal if r >= 1.0 else self.last_pedal + max(r, 0.0) * (pedal - self.last_pedal)

    def _remember(self, t: float, pedal: float) -> None:
        self._pedals.append((t, pedal))
        while self._pedals and self._pedals[0][0] < t - self.s.pedal_steady_time - 1e-9:
            self._pedals.popleft()

    def _pedal_steady(self) -> bool:
        values = [q for _, q in self._pedals]
        return max(values) - min(values) < self.s.pedal_tolerance

    def _maybe_start(self, t: float, pedal: float, brake: float, w_out: float, meas: Measurement, held: bool) -> None:
        target = target_gear(self.schedule, self.gear, pedal, w_out)
        if target == self.gear:
            self.pending = None
            return
        down = self.gears.index(target) < self.gears.index(self.gear)
        if held and down and abs(meas.signals["f(turbine)"]) < 1.0:
            self._standstill_swap(t, target)
            return
        if self.pending is not None:
            ok = True
        elif down and pedal >= self.s.kickdown_pedal:
            ok = True
        else:
            ok = t >= self.free_from - 1e-9 and self._pedal_steady()
        if not ok:
            return
        step = next_step(self.gear, target, self.gears, self.table)
        v_kmh = 3.6 * float(meas.signals["f(vehicle)"])
        if (self.lockup_capacity > 0.0 or LOCKUP in meas.locked) and not self.lockup.closed(step, v_kmh, pedal, True):
            self.lockup_wanted = False  # the new gear runs with the lock-up open: open it first, then shift
            return
        self._start(t, step, pedal, meas)

    def _standstill_swap(self, t: float, target: str) -> None:
        self.events.append(DriveEvent(t, "standstill", None, f"{self.gear}->{target} at rest: the elements swapped"))
        self.gear = target
        self.pending = None
        self.free_from = t + self.s.min_gear_time

    @staticmethod
    def input_torque(signals: Mapping[str, float]) -> float:
        """Gearbox input torque with the lock-up clutch not locked [N m]: the turbine's and the slipping lock-up's.

        The converter's fluid torque less the stator reaction (:math:`T_t = TR \\cdot T_p`) plus the
        torque a slipping lock-up clutch passes from the engine (zero when it is open).
        """
        return float(signals["e(converter_fluid)"] - signals["e(converter_stator)"] + signals.get(f"e({LOCKUP})", 0.0))

    def _input(self, meas: Measurement) -> tuple[float, float]:
        """Gearbox input torque [N m] and the inertia rigid with the input outside the gearbox [kg m^2]."""
        sig, p = meas.signals, self.params
        if LOCKUP in meas.locked:
            return float(sig["e(engine_torque)"]), p.engine_pump_inertia + p.turbine_inertia
        return float(sig["e(converter_fluid)"] - sig["e(converter_stator)"]), p.turbine_inertia

    def _start(self, t: float, to_gear: str, pedal: float, meas: Measurement) -> None:
        from .cycle import expected_output_acceleration

        p = self.params
        sig = meas.signals
        torque, inertia = self._input(meas)
        v = float(sig["f(vehicle)"])
        grade = float(self.grade(t))
        up = self.gears.index(to_gear) > self.gears.index(self.gear)
        if up and -COAST_UPSHIFT_DRAG < torque < 0.0:
            torque = 0.0  # a coast upshift at little drag: the oncoming element pulls the input down (TSS)
        try:
            w_out = output_speed_from_vehicle(v, p.final_drive_ratio, p.wheel_radius)
            plan = plan_shift(self.gear, to_gear, torque, w_out, params=self.gb, external_input_inertia=inertia,
                              output_acceleration=expected_output_acceleration(torque, self._ratio[to_gear], v,
                                                                               grade, p))
            speed_time = self._protected_speed_time(plan)
            lockup_open = LOCKUP not in meas.locked and self.lockup_capacity <= 0.0  # open, not closing
            ctl = self.make_controller(self.kind, plan, {"pedal": pedal, "grade": grade}, self.s.dt, t, speed_time,
                                       lockup_open)
        except ValueError as exc:
            if not self.refused or self.refused[-1][1:3] != (self.gear, to_gear):
                self.refused.append((t, self.gear, to_gear, str(exc)))
            self.free_from = t + self.s.min_gear_time
            self.pending = None
            return
        rec = self.make_record(len(self.records) + 1, self.gear, to_gear, plan.shift_type.value, t, pedal,
                               float(sig["e(engine_torque)"]), float(sig["f(engine)"]) / rpm(1.0), 3.6 * v, ctl)
        rec.outcome = "completed"
        rec.protected = speed_time is not None
        rec.lockup_open = lockup_open
        self.records.append(rec)
        self.active = rec
        self.pending = None

    def _protected_speed_time(self, plan) -> float | None:
        """The speed phase the thermal protection allows (None: the controller's default, no limit)."""
        if not self.s.protection:
            return None
        from shift_control.pid_shift import PIDShiftSettings

        acting = plan.acting
        allowed = self.thermal.allowed_energy(acting)
        if not math.isfinite(allowed):
            return None
        default = PIDShiftSettings().speed_time
        t = protected_speed_time(default, allowed, plan.input_torque, plan.input_speed_change, plan.input_inertia)
        return t if t < default else None

    def _phase(self):
        ctl = self.active.controller
        return ctl.machine.phase if hasattr(ctl, "machine") else ctl.phase

    def _abortable(self, locked: frozenset[str]) -> bool:
        """Whether the active shift can still give the old gear back: in ``PREP``, or in a torque phase (TSS)
        while its offgoing element is still locked (the oncoming one is released, the old gear never slipped)."""
        phase = self._phase()
        if phase in (Phase.PREP, None):
            return True
        plan = getattr(self.active.controller, "plan", None)
        return (phase is Phase.TORQUE and plan is not None and plan.torque_first
                and GEARBOX_PREFIX + plan.offgoing in locked)

    def _change_of_mind(self, t: float, pedal: float, brake: float, w_out: float,
                        locked: frozenset[str] = frozenset()) -> None:
        rec = self.active
        braking_on_power = brake > 0.0 and rec.shift_type in ("POUS", "PODS")
        if abs(pedal - rec.pedal) <= self.s.change_of_mind_pedal and not braking_on_power:
            return
        if getattr(rec, "changed_mind", False):
            return
        wanted = target_gear(self.schedule, rec.from_gear, pedal, w_out)
        if wanted == rec.to_gear:
            return
        rec.changed_mind = True
        if self._abortable(locked):
            rec.end = t
            rec.outcome = "aborted"
            self.events.append(DriveEvent(t, "abort", rec.index, f"{rec.from_gear}->{rec.to_gear} aborted in "
                                          f"{self._phase() or Phase.PREP} "
                                          f"(pedal {rec.pedal:.2f} -> {pedal:.2f}); gear {rec.from_gear} held"))
            self._close(t, keep_gear=True)
            self.pending = wanted if wanted != self.gear else None
            return
        self.events.append(DriveEvent(t, "retarget", rec.index, f"{rec.from_gear}->{rec.to_gear} re-targeted to "
                                      f"{wanted} in {self._phase()} (pedal {rec.pedal:.2f} -> {pedal:.2f})"))
        rec.outcome = "retargeted"
        self.pending = wanted

    def _finished(self, t: float) -> bool:
        ctl = self.active.controller
        done = ctl.machine.done if hasattr(ctl, "machine") else ctl.phase is Phase.DONE
        return done or t - self.active.start > self.s.max_shift_time

    def _end(self, t: float, locked: frozenset[str]) -> None:
        self.active.end = t
        self._close(t, keep_gear=False)

    def _close(self, t: float, keep_gear: bool) -> None:
        rec = self.active
        ctl = rec.controller
        rec.timeouts = int(ctl.machine.timeouts if hasattr(ctl, "machine") else ctl.timeouts)
        if not keep_gear:
            self.gear = rec.to_gear
        self.last_end, self.last_pedal = t, rec.pedal
        self.active = None
        self.free_from = t + self.s.min_gear_time

    def finish(self, t_end: float) -> None:
        """End a shift still running when the drive ends."""
        if self.active is not None:
            self.active.end = t_end
            self.active.outcome = "unfinished"
            self._close(t_end, keep_gear=False)


def _ratio(gear: str, params: PowertrainParameters) -> float:
    from .scenarios import gear_numbers

    return gear_numbers(gear, params)[0]


# ================================================================================ the report
def tolerance_band(time, speed_kmh, *, speed_tol: float = GTR15_SPEED_TOLERANCE_KMH,
                   time_tol: float = GTR15_TIME_TOLERANCE_S, at=None) -> tuple[np.ndarray, np.ndarray]:
    """GTR 15's tolerance band around a trace at the instants ``at`` [s] (default the trace's).

    The lower limit is the lowest trace speed within :math:`\\pm` ``time_tol`` minus
    ``speed_tol``, the upper the highest plus ``speed_tol`` [km/h]; the trace is linear between
    its rows, so the extremes over a window are at its ends or at rows inside it.

    Returns
    -------
    lower, upper : numpy.ndarray
        [km/h].
    """
    t = np.asarray(time, float)
    v = np.asarray(speed_kmh, float)
    at = t if at is None else np.asarray(at, float)
    lo_edge = np.interp(at - time_tol, t, v)
    hi_edge = np.interp(at + time_tol, t, v)
    lower = np.minimum(lo_edge, hi_edge)
    upper = np.maximum(lo_edge, hi_edge)
    i0 = np.searchsorted(t, at - time_tol, side="left")
    i1 = np.searchsorted(t, at + time_tol, side="right")
    for k in range(len(at)):
        if i1[k] > i0[k]:
            seg = v[i0[k]:i1[k]]
            lower[k] = min(lower[k], seg.min())
            upper[k] = max(upper[k], seg.max())
    return lower - speed_tol, upper + speed_tol


def trace_error(time, speed_kmh, trace_time, trace_speed_kmh) -> dict:
    """The drive's error against the trace and GTR 15's tolerance.

    Parameters
    ----------
    time, speed_kmh : array_like
        The drive's samples [s], [km/h].
    trace_time, trace_speed_kmh : array_like
        The trace [s], [km/h].

    Returns
    -------
    dict
        ``violations`` (excursions out of the band: runs of consecutive samples outside it),
        ``violation_time_s`` (their total time [s]), ``max_excess_kmh`` (largest distance outside
        the band [km/h], 0 inside), ``rms_error_kmh`` and ``max_error_kmh`` (against the trace at
        the same instant [km/h]), ``speed_tolerance_kmh``, ``time_tolerance_s`` and the
        ``intervals`` ``[start, end]`` [s] of the violations (at most 50).
    """
    t = np.asarray(time, float)
    v = np.asarray(speed_kmh, float)
    t_end = float(np.asarray(trace_time)[-1])
    keep = t <= t_end + 1e-9
    t, v = t[keep], v[keep]
    lower, upper = tolerance_band(trace_time, trace_speed_kmh, at=t)
    excess = np.maximum(lower - v, v - upper)
    out = excess > 0
    intervals = []
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    k = 0
    while k < len(t):
        if out[k]:
            j = k
            while j + 1 < len(t) and out[j + 1]:
                j += 1
            intervals.append([float(t[k]), float(t[j]) + dt])
            k = j + 1
        else:
            k += 1
    ref = np.interp(t, trace_time, trace_speed_kmh)
    err = v - ref
    return {"violations": len(intervals), "violation_time_s": float(sum(b - a for a, b in intervals)),
            "max_excess_kmh": float(max(0.0, excess.max())) if len(t) else 0.0,
            "rms_error_kmh": float(np.sqrt(np.mean(err**2))) if len(t) else 0.0,
            "max_error_kmh": float(np.abs(err).max()) if len(t) else 0.0,
            "speed_tolerance_kmh": GTR15_SPEED_TOLERANCE_KMH, "time_tolerance_s": GTR15_TIME_TOLERANCE_S,
            "intervals": intervals[:50]}


def temperature_history(time, power: Mapping[str, np.ndarray], energy: Mapping[str, float] | None = None,
                        params: ThermalParameters = DEFAULT_THERMAL, packs=None) -> dict[str, np.ndarray]:
    """Pack temperatures [C] over a recorded run, from the sampled friction power [W] of each pack.

    The power of each sample interval is the mean of its two ends; with ``energy`` (the
    simulator's accumulated friction energy per pack [J]) each pack's power is scaled so that
    its integral equals that energy (the sampled power misses what happens between samples:
    lock-ups located inside a sample).

    Parameters
    ----------
    time : array_like
        Sample instants [s].
    power : mapping of str to array
        Friction power per pack [W] (absolute value taken).
    energy : mapping of str to float, optional
        Accumulated friction energy per pack [J].
    params : gearbox_models.clutch_thermal.ThermalParameters
        Thermal parameters.
    packs : mapping of str to gearbox_models.parameters.ClutchPack
        The packs by name (default: the default gearbox's).
    """
    if packs is None:
        packs = DEFAULT_POWERTRAIN.gearbox.packs
    t = np.asarray(time, float)
    model = ClutchThermalModel({n: packs[n] for n in power}, params)
    out = {n: np.empty(len(t)) for n in power}
    mean = {}
    for n, pw in power.items():
        pw = np.abs(np.asarray(pw, float))
        m = 0.5 * (pw[1:] + pw[:-1])
        if energy is not None and n in energy:
            total = float(np.sum(m * np.diff(t)))
            if total > 0:
                m = m * (abs(float(energy[n])) / total)
        mean[n] = m
        out[n][0] = params.oil_temperature
    for k in range(1, len(t)):
        temps = model.step({n: mean[n][k - 1] for n in power}, float(t[k] - t[k - 1]))
        for n in power:
            out[n][k] = temps[n]
    return out

