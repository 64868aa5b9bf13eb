"""Experiment 4, second half: a drive cycle -- a pedal profile driven through the whole powertrain.

One long simulation of the full powertrain (:func:`bondshift.scenarios.build_plant`: engine
with drag, lock-up clutch **closed throughout**, 7-speed gearbox, half shafts, vehicle, road
load) under a :class:`CycleSupervisor`:

* the **driver** is a :class:`PedalProfile` (pedal [0..1] and road grade [rad] over time):
  built-in named profiles (:data:`PROFILES`, :func:`profile`) or a CSV file
  (:func:`load_profile_csv`);
* the **shift strategy** is :class:`shift_control.strategy.ShiftSchedule` (default
  :func:`~shift_control.strategy.default_schedule`): every sample, ``select_gear`` on the pedal
  and the measured vehicle speed (as gearbox output speed) gives the wanted gear, with the
  schedule's hysteresis;
* a shift starts when the wanted gear differs from the engaged one, at least
  ``min_gear_time`` after the previous shift ended, and only while the pedal is steady
  (it moved less than ``pedal_tolerance`` over the last ``pedal_steady_time``): a TCU does
  not start a shift in the middle of a tip-in or tip-out, whose power flow it cannot plan;
* the shift is planned at its start from the **measured** engine torque and vehicle speed
  (:func:`shift_control.strategy.plan_shift`: the type POUS/PODS/PFUS/PFDS follows from the
  sign of the torque and the direction) and run by a shift controller for that plan
  (a registry id, ``"pid"`` or ``"ramp"``, built by :func:`shift_control.registry.build`)
  until its phase sequence is done (a pedal change during a shift is not
  re-planned: during a shift the engine keeps the pedal of the shift's start, and the
  driver's pedal is blended in over ``pedal_blend_time`` after it);
* between shifts the gear is held: its elements at their pack maximum, the others open.

The run starts **rolling** (not from rest: with the lock-up clutch closed throughout the
engine cannot launch the car, and a launch through the open converter is not part of this
experiment): in ``start_gear`` at ``start_engine_speed_rpm`` in quasi-static balance.

Public API (used by the ``bondshift cycle`` command and the notebook)::

    from bondshift.cycle import run_cycle, load_profile_csv, profile
    result = run_cycle("thesis", controller="pid")      # or a PedalProfile, or a CSV path
    result.results          # simulator.results.Results: pedal, gear, v_kmh, ... with every shift's phases
    result.shifts           # one dict per shift (see ShiftRecord.row)
    print(result.table())   # the per-shift metrics table
    fig = bondshift.plots.cycle_overview(result.results)

Every error is a :class:`CycleError` (a ``ValueError``) naming the field and what is allowed.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import itertools
import math
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gearbox_models.shift_table import shift_elements_of_shift
from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN, PowertrainParameters, rpm
from shift_control.phases import Phase
from shift_control.strategy import ShiftSchedule, default_schedule, output_speed_from_vehicle, plan_shift
from simulator import Command, HybridSimulator, Measurement, SimulationOutput
from simulator.hybrid import IdealActuator
from simulator.metrics import compute_metrics
from simulator.results import Results

from .scenarios import (
    GEARBOX_PREFIX,
    LOCKUP,
    LOCKUP_CAPACITY,
    _locked_elements,
    _pack,
    build_plant,
    controller_limits,
    energy_report,
    gear_capacities,
    gear_numbers,
    steady_state,
    tidy_signals,
)
from .text_table import text_table

__all__ = [
    "CONTROLLER_KINDS",
    "PROFILES",
    "PROFILE_COLUMNS",
    "CycleError",
    "CycleResult",
    "CycleSettings",
    "CycleSupervisor",
    "PedalProfile",
    "ProfileError",
    "ShiftRecord",
    "converter_side_params",
    "format_shift_table",
    "get_profile",
    "load_profile_csv",
    "main",
    "profile",
    "run_cycle",
    "run_drive",
    "shift_controller",
    "shift_full_load_limit",
]

CONTROLLER_KINDS = ("pid", "ramp", "mimo_mpc")
"""Shift controllers a cycle can use: the registry ids that run every shift type (:mod:`shift_control.registry`)."""

CYCLE_ATOL = 1e-6
"""Absolute tolerance of the cycle's plant integrator per step [rad/s, rad, J].

The shift scenarios use 1e-9.  Over a cycle the energy accumulators of the inertias swing
through zero while the engine's reaches 1e6 J; with 1e-9 J the step-error estimate rejects
every step count when the engine speed crosses a corner of the full-load curve (1500 rpm)
at full acceleration, and the run stops.  1e-6 still closes the cycle's energy balance to
about 1e-10 of the engine work."""


class CycleError(ValueError):
    """A drive cycle that cannot be set up (bad setting, unknown controller, ...); the message names it."""


class ProfileError(CycleError):
    """A pedal profile that is invalid (bad file, column, value or time axis); the message names it."""


PROFILE_COLUMNS = "time_s,pedal[,brake][,grade_rad]"
"""The columns of a pedal-profile CSV file (:func:`load_profile_csv`)."""


# ================================================================================ profiles
@dataclass(frozen=True)
class PedalProfile:
    """The driver: pedal and road grade over time, linear between breakpoints, held after the last.

    Attributes
    ----------
    name
        Label (the built-in name or the file name).
    time
        Breakpoints [s], starting at 0, strictly increasing, at least two.
    pedal
        Pedal at each breakpoint [-], in [0, 1].
    grade
        Road grade at each breakpoint [rad], uphill positive, within +-0.3 (about 30 %);
        default level road.
    brake
        Brake pedal at each breakpoint [-], in [0, 1], or None (no brake column: the profile
        is driven rolling by :func:`run_cycle` on the plant without a wheel brake).  With it the
        profile is driven from standstill on the vehicle plant with the wheel brake
        (:func:`run_drive`, :class:`bondshift.driver.ProfileDriver`).  No breakpoint may press
        both pedal and brake, and no interval may go from one to the other without a
        breakpoint with both released between them (linear in between, both would be pressed).

    Raises
    ------
    ProfileError
        For lengths that differ, a time axis that does not start at 0 or does not increase,
        a pedal or brake outside [0, 1], pedal and brake pressed together, a grade outside
        +-0.3 rad or a non-finite value.
    """

    name: str
    time: tuple[float, ...]
    pedal: tuple[float, ...]
    grade: tuple[float, ...] | None = None
    brake: tuple[float, ...] | None = None

    def __post_init__(self):
        t = _floats(self.time, "time_s", self.name)
        p = _floats(self.pedal, "pedal", self.name)
        g = tuple(0.0 for _ in t) if self.grade is None else _floats(self.grade, "grade_rad", self.name)
        b = None if self.brake is None else _floats(self.brake, "brake", self.name)
        if not (len(t) == len(p) == len(g)) or len(t) < 2:
            raise ProfileError(f"profile {self.name!r}: time_s, pedal and grade_rad need the same length (at least "
                               f"2), found {len(t)}, {len(p)}, {len(g)}")
        if b is not None and len(b) != len(t):
            raise ProfileError(f"profile {self.name!r}: brake needs the length of time_s ({len(t)}), found {len(b)}")
        if t[0] != 0.0 or any(b <= a for a, b in itertools.pairwise(t)):
            raise ProfileError(f"profile {self.name!r}: time_s must start at 0 and increase strictly, found "
                               f"{t[:4]}{' ...' if len(t) > 4 else ''}")
        bad = [x for x in p if not 0.0 <= x <= 1.0]
        if bad:
            raise ProfileError(f"profile {self.name!r}: pedal must be in [0, 1], found {bad[0]}")
        bad = [x for x in g if abs(x) > 0.3]
        if bad:
            raise ProfileError(f"profile {self.name!r}: grade_rad must be within +-0.3 rad, found {bad[0]}")
        if b is not None:
            bad = [x for x in b if not 0.0 <= x <= 1.0]
            if bad:
                raise ProfileError(f"profile {self.name!r}: brake must be in [0, 1], found {bad[0]}")
            k, why = _pedal_and_brake(p, b)
            if k is not None:
                raise ProfileError(f"profile {self.name!r}, breakpoint {k + 1} (t = {t[k]:g} s): {why}")
        object.__setattr__(self, "time", t)
        object.__setattr__(self, "pedal", p)
        object.__setattr__(self, "grade", g)
        object.__setattr__(self, "brake", b)

    @property
    def duration(self) -> float:
        """The last breakpoint [s]."""
        return self.time[-1]

    def pedal_at(self, t: float) -> float:
        """Pedal [-] at time ``t`` [s]."""
        return float(np.interp(t, self.time, self.pedal))

    def grade_at(self, t: float) -> float:
        """Grade [rad] at time ``t`` [s]."""
        return float(np.interp(t, self.time, self.grade))

    def brake_at(self, t: float) -> float:
        """Brake pedal [-] at time ``t`` [s] (0 without a brake column)."""
        return 0.0 if self.brake is None else float(np.interp(t, self.time, self.brake))


def _pedal_and_brake(pedal: Sequence[float], brake: Sequence[float]) -> tuple[int | None, str]:
    """The first breakpoint (index) at which pedal and brake are pressed together, and what to fix.

    Both pressed at a breakpoint, or pressed on either side of an interval (pedal at one end,
    brake at the other: linear in between, both are pressed inside it; the breakpoint named
    is the interval's end).  ``(None, "")`` when there is none.
    """
    for k, (p, b) in enumerate(zip(pedal, brake, strict=True)):
        if p > 0.0 and b > 0.0:
            return k, f"pedal {p:g} and brake {b:g} are both pressed; set one of them to 0"
        if k and ((pedal[k - 1] > 0.0 and b > 0.0) or (brake[k - 1] > 0.0 and p > 0.0)):
            return k, ("goes from pedal to brake (or back) in one interval, so both are pressed in between; insert "
                       "a row with pedal 0 and brake 0 before it")
    return None, ""


def _floats(values, column: str, name: str) -> tuple[float, ...]:
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
            raise ProfileError(f"profile {name!r}: {column} values must be finite numbers, found {v!r}")
        out.append(float(v))
    return tuple(out)


_THESIS = (
    # time [s], pedal [-], grade [rad]: rolling in 1st at 1500 rpm (12 km/h), a light pedal
    (0.0, 0.15, 0.0),
    (0.5, 0.15, 0.0),
    (1.0, 0.45, 0.0),  # tip-in: power-on upshifts 1->2, 2->3
    (7.0, 0.45, 0.0),
    (7.5, 0.0, 0.0),  # release: a power-off upshift; coasting, the road rises (a brake's worth of
    (9.0, 0.0, 0.10),  # deceleration): power-off downshifts
    (16.0, 0.0, 0.10),
    (16.5, 0.60, 0.10),  # tip-in up the hill: a power-on (kick-)downshift, then an upshift
    (23.0, 0.60, 0.10),
)
_SHORT = (
    # rolling in 3rd at 1400 rpm (31 km/h) up a 10 % hill with the pedal released: a power-off
    # downshift 3->2; a tip-in: a power-on downshift 2->1, then a power-on upshift 1->2
    (0.0, 0.0, 0.10),
    (3.5, 0.0, 0.10),
    (4.0, 0.70, 0.10),
    (8.0, 0.70, 0.10),
)

PROFILES: Mapping[str, tuple[PedalProfile, dict]] = {
    "thesis": (PedalProfile("thesis", *zip(*_THESIS, strict=True)),
               {"start_gear": "1", "start_engine_speed_rpm": 1500.0}),
    "short": (PedalProfile("short", *zip(*_SHORT, strict=True)),
              {"start_gear": "3", "start_engine_speed_rpm": 1400.0}),
}
"""Built-in profiles: name -> (profile, the start it is meant for: ``CycleSettings`` fields).

``"thesis"`` (23 s): as the thesis' test, a tip-in to a high pedal (0.45), held: power-on
upshifts; released: coasting (on a 10 % rise from 7.5 s, which stands in for the brake the
model does not have): a power-off upshift and power-off downshifts; a tip-in up the hill:
a power-on downshift (kick-down), then a power-on upshift.  Starts rolling in 1st.
``"short"`` (8 s, for tests): coasting up the hill in 3rd, then a tip-in.
"""


def profile(name: str) -> PedalProfile:
    """The built-in profile ``name`` (see :data:`PROFILES`).

    Raises
    ------
    ProfileError
        For an unknown name (the message lists the built-in ones).
    """
    if name not in PROFILES:
        raise ProfileError(f"unknown profile {name!r}; built-in profiles are {sorted(PROFILES)} (or give a CSV "
                           "file with columns time_s,pedal[,grade_rad])")
    return PROFILES[name][0]


def load_profile_csv(path: str | Path) -> PedalProfile:
    """A profile from a CSV file with a header and the columns ``time_s,pedal[,brake][,grade_rad]``.

    ``time_s`` [s] starts at 0 and increases strictly; ``pedal`` [-] in [0, 1]; the optional
    ``brake`` [-] in [0, 1] (a profile driven from standstill with the wheel brake, see
    :class:`PedalProfile`), never pressed together with the pedal; the optional
    ``grade_rad`` [rad] within +-0.3 (level road without it).  Other columns are not allowed
    (a typo must not be ignored).  Blank lines are skipped.

    Raises
    ------
    ProfileError
        For a missing file, a missing or unknown column, a value that is not a number or a
        row that presses pedal and brake together (with its line number) or an invalid
        profile (see :class:`PedalProfile`).
    """
    path = Path(path)
    if not path.is_file():
        raise ProfileError(f"profile file {str(path)!r} does not exist")
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            raise ProfileError(f"profile file {path.name!r} is empty; expected the header "
                               f"{PROFILE_COLUMNS}")
        header = [h.strip() for h in header]
        allowed = ["time_s", "pedal", "brake", "grade_rad"]
        unknown = [h for h in header if h not in allowed]
        missing = [h for h in allowed[:2] if h not in header]
        if unknown or missing or len(set(header)) != len(header):
            raise ProfileError(f"profile file {path.name!r}: columns must be {PROFILE_COLUMNS}, found "
                               f"{','.join(header)}" + (f" (unknown: {unknown})" if unknown else "")
                               + (f" (missing: {missing})" if missing else ""))
        columns: dict[str, list[float]] = {h: [] for h in header}
        lines: list[int] = []
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise ProfileError(f"profile file {path.name!r}, line {lineno}: {len(row)} values for "
                                   f"{len(header)} columns")
            for h, cell in zip(header, row, strict=True):
                try:
                    columns[h].append(float(cell))
                except ValueError:
                    raise ProfileError(f"profile file {path.name!r}, line {lineno}: {h} {cell.strip()!r} is not a "
                                       "number") from None
            lines.append(lineno)
    if "brake" in columns:
        k, why = _pedal_and_brake(columns["pedal"], columns["brake"])
        if k is not None:
            raise ProfileError(f"profile file {path.name!r}, line {lines[k]}: {why}")
    return PedalProfile(path.name, tuple(columns["time_s"]), tuple(columns["pedal"]),
                        tuple(columns["grade_rad"]) if "grade_rad" in columns else None,
                        tuple(columns["brake"]) if "brake" in columns else None)


def get_profile(spec: str | Path | PedalProfile) -> PedalProfile:
    """A :class:`PedalProfile` from itself, a built-in name, or a path to a ``.csv`` file."""
    if isinstance(spec, PedalProfile):
        return spec
    if isinstance(spec, Path) or str(spec).lower().endswith(".csv"):
        return load_profile_csv(spec)
    if isinstance(spec, str):
        return profile(spec)
    raise ProfileError(f"a profile is a PedalProfile, a built-in name or a CSV path, found {type(spec).__name__}")


# ================================================================================ settings
@dataclass(frozen=True)
class CycleSettings:
    """How a cycle starts and when it may shift.

    Attributes
    ----------
    start_gear
        Forward gear at t = 0.
    start_engine_speed_rpm
        Engine speed at t = 0 [rpm] (the vehicle speed follows from the gear), 1000-6000.
    dt
        Controller sample time [s] (must divide the profile's duration).
    min_gear_time
        Shortest time in a gear, from the start or the end of the previous shift [s].
    pedal_steady_time, pedal_tolerance
        A shift may start only when the pedal moved less than ``pedal_tolerance`` [-] over
        the last ``pedal_steady_time`` [s].
    max_shift_time
        A shift still running after this long [s] is ended (counted as not completed).
    pedal_blend_time
        During a shift the engine gets the pedal of the shift's start (the TCU holds the
        driver's demand: the shift was planned for it); after the shift the driver's pedal
        is blended in linearly over this time [s].
    hydraulic
        Hydraulic actuators on every gearbox clutch (else ideal ones).
    friction
        Friction law of the clutches (:func:`bondshift.scenarios.build_plant`).
    """

    start_gear: str = "2"
    start_engine_speed_rpm: float = 2000.0
    dt: float = 0.01
    min_gear_time: float = 1.0
    pedal_steady_time: float = 0.3
    pedal_tolerance: float = 0.02
    max_shift_time: float = 8.0
    pedal_blend_time: float = 0.3
    hydraulic: bool = True
    friction: str = "coulomb"

    def __post_init__(self):
        if not isinstance(self.start_gear, str) or not self.start_gear:
            raise CycleError(f"start_gear must be a gear name, found {self.start_gear!r}")
        if not (_number(self.start_engine_speed_rpm) and 1000.0 <= self.start_engine_speed_rpm <= 6000.0):
            raise CycleError(f"start_engine_speed_rpm must be in 1000..6000 rpm, found {self.start_engine_speed_rpm!r}")
        for name in ("dt", "min_gear_time", "pedal_steady_time", "pedal_tolerance", "max_shift_time",
                     "pedal_blend_time"):
            v = getattr(self, name)
            if not (_number(v) and v > 0):
                raise CycleError(f"{name} must be a positive number, found {v!r}")


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


# ================================================================================ supervisor
@dataclass
class ShiftRecord:
    """One shift of a cycle.

    Attributes
    ----------
    index
        Order in the cycle (from 1).
    from_gear, to_gear, shift_type
        The shift and its type (planned at its start).
    start, end
        Times [s]: when the shift controller took over and when its sequence was done
        (or it was ended).
    pedal, engine_torque, engine_speed_rpm, vehicle_speed_kmh
        At the start: pedal [-], measured engine torque [N m], engine speed [rpm], vehicle
        speed [km/h].
    controller
        The shift controller (its ``log`` gives the phases).
    completed
        Oncoming element locked and offgoing released :data:`SETTLE_TIME` after the shift
        ended (or at the next shift's start, or the end of the run, if earlier), and every
        phase run.
    timeouts
        Phases the controller ended on their timeout.
    metrics
        :func:`simulator.metrics.compute_metrics` over the shift's window (filled by :func:`run_cycle`).
    calibrated
        The controller ran with a calibration's settings for this gear pair (``run_cycle(calibration=...)``).
    outcome
        ``"completed"``, ``"failed"`` (ran to its end without the oncoming element locked and
        the offgoing one released), ``"aborted"`` (a change of mind in ``PREP``: the old gear
        kept), ``"retargeted"`` (a change of mind later: completed, the next shift followed at
        once) or ``"unfinished"`` (still running when the drive ended).
    protected
        The thermal protection shortened its speed phase (a speed-trace drive).
    changed_mind
        The driver's pedal changed enough during it to re-plan (a speed-trace drive).
    """

    index: int
    from_gear: str
    to_gear: str
    shift_type: str
    start: float
    pedal: float
    engine_torque: float
    engine_speed_rpm: float
    vehicle_speed_kmh: float
    controller: object = field(repr=False)
    end: float | None = None
    completed: bool = False
    timeouts: int = 0
    metrics: dict = field(default_factory=dict, repr=False)
    calibrated: bool = False
    outcome: str = ""
    protected: bool = False
    changed_mind: bool = False

    def phases(self, t_end: float) -> list[tuple[str, float, float]]:
        """``(phase, start, end)`` of the shift (DONE left out)."""
        end = self.end if self.end is not None else t_end
        return [(n, a, min(b, end)) for n, a, b in self.controller.log.intervals(end) if n != "DONE"]

    def row(self) -> dict:
        """The shift as a table row: identity, start conditions, the metrics and completion.

        Keys: ``index``, ``shift`` ("3->4"), ``type``, ``start_s``, ``end_s``, ``pedal``,
        ``engine_torque``, ``engine_speed_rpm``, ``vehicle_speed_kmh``, ``speed_phase_s``,
        ``torque_phase_s``, ``peak_jerk_mps3``, ``rms_jerk_mps3``, ``clutch_energy_J``,
        ``output_torque_dip_pct``, ``output_torque_dip_Nm``, ``completed``, ``timeouts``.
        """
        m = self.metrics
        return {"index": self.index, "shift": f"{self.from_gear}->{self.to_gear}", "type": self.shift_type,
                "start_s": self.start, "end_s": self.end, "pedal": self.pedal, "engine_torque": self.engine_torque,
                "engine_speed_rpm": self.engine_speed_rpm, "vehicle_speed_kmh": self.vehicle_speed_kmh,
                **{k: m.get(k, math.nan) for k in _SHIFT_METRICS}, "completed": self.completed,
                "timeouts": self.timeouts, "outcome": self.outcome or ("completed" if self.completed else "failed")}


_SHIFT_METRICS = ("speed_phase_s", "torque_phase_s", "peak_jerk_mps3", "rms_jerk_mps3", "clutch_energy_J",
                  "output_torque_dip_pct", "output_torque_dip_Nm")


def shift_controller(kind: str, plan, inputs: Mapping[str, float], dt: float, t_start: float, *,
                     speed_time: float | None = None, calibrated: Mapping | None = None,
                     params: PowertrainParameters | None = None, lockup_open: bool = False):
    """The shift controller ``kind`` for a planned shift: the one place a cycle looks controllers up.

    Parameters
    ----------
    kind : str
        A registry id a cycle runs (:data:`CONTROLLER_KINDS`: ``"pid"``, ``"ramp"``, ``"mimo_mpc"``), built by
        :func:`shift_control.registry.build`: the same controller as ``bondshift simulate -c``.
    plan : shift_control.strategy.ShiftPlan
        The shift.
    inputs : mapping
        Inputs the controller holds (``pedal``, ``grade``).
    dt : float
        Sample time [s].
    t_start : float
        When the shift begins [s].
    speed_time : float, optional
        Speed-phase duration [s] (the thermal protection's), default the controller's.
    calibrated : mapping, optional
        ``{"values": settings}`` of a calibration (:meth:`CycleSupervisor._calibrated`).
    params : gearbox_models.vehicle_parameters.PowertrainParameters, optional
        The vehicle: the context's measurement names, prediction models and the full-load
        limit over the shift (:func:`shift_full_load_limit`), as ``bondshift simulate`` gives
        them (:func:`bondshift.compare.shift_context`); None leaves them to the controller's
        defaults (the thesis' powertrain, no planned trajectory).
    lockup_open : bool
        The shift starts with the lock-up clutch open, neither locked nor closing (with ``params``): the engine is
        coupled to the gearbox input through the converter only.  The engine may then not be
        raised above the plan's input torque (a blip reaches the input only through the
        converter's slip, late: the MPC's engine move oscillated in the coast downshifts), and a
        power-on upshift's controller reads the input torque from :data:`bondshift.cycle_trace.INPUT_TORQUE_SIGNAL`
        (the turbine's, which the caller adds to the measurement) with the MPCs' prediction
        models and inversions lumping only the turbine with the input member
        (:func:`converter_side_params`).

    Raises
    ------
    CycleError
        For an unknown kind.
    ValueError
        When the controller cannot run the plan.
    """
    from shift_control.registry import ShiftContext, build

    if kind not in CONTROLLER_KINDS:
        raise CycleError(f"unknown shift controller {kind!r}; controllers are {list(CONTROLLER_KINDS)}")
    values = dict((calibrated or {}).get("values", {}))  # the registry id's settings over its tuning for the shift
    if speed_time is not None:
        values["t_speed" if kind == "ramp" else "speed_time"] = float(speed_time)
    limits = controller_limits(plan)
    held = {LOCKUP: limits.pop(LOCKUP)}
    plant_side = {}
    if params is not None:
        from shift_control.speed_laws import SignalNames

        from .cycle_trace import INPUT_TORQUE_SIGNAL
        from .scenarios import output_speed_signal

        names = dict(output_speed=output_speed_signal(params.gearbox),
                     output_torque_scale=1.0 / params.final_drive_ratio)
        if lockup_open and plan.shift_type.value == "POUS":
            plant_side = dict(signals=SignalNames(engine_torque=INPUT_TORQUE_SIGNAL, **names),
                              params=converter_side_params(params), max_engine_torque=max(plan.input_torque, 1.0))
        else:
            e_max = plan.input_torque if lockup_open else shift_full_load_limit(plan, params)
            plant_side = dict(signals=SignalNames(**names), params=params, max_engine_torque=e_max)
    context = ShiftContext(plan, dt=dt, inputs=dict(inputs), capacity_limit=limits, held=held,
                           element_prefix=GEARBOX_PREFIX, t_start=t_start, lockup_open=lockup_open, **plant_side)
    return build(kind, context, values)


@functools.cache
def converter_side_params(params: PowertrainParameters) -> PowertrainParameters:
    """``params`` as the MPCs' prediction models see a shift with the lock-up clutch open.

    The prediction models and model inversions (:mod:`shift_control.prediction`) lump the
    engine, pump and turbine inertia with the gearbox input member, which holds with the
    lock-up clutch locked.  With it open only the turbine is rigid with the input; the engine
    and pump act on it through the converter, whose torque is measured
    (:data:`bondshift.cycle_trace.INPUT_TORQUE_SIGNAL`).  The engine and pump inertias are set to a negligible
    1e-6 kg m^2 each (the parameters must stay positive).
    """
    return dataclasses.replace(params, engine_inertia=1e-6, pump_inertia=1e-6)


def shift_full_load_limit(plan, params: PowertrainParameters) -> float:
    """The smallest full-load engine torque over a planned shift's input speeds [N m].

    As :func:`bondshift.scenarios.full_load_limit` for a shift scenario: from the old gear's
    input speed (and 5 % above, a flare) to the new gear's synchronous speed, both from the
    plan's output speed (the engine runs at the input speed with the lock-up closed; with it
    open the converter's slip only adds to the engine speed).
    """
    w_old = abs(float(plan.output_speed) * float(plan.from_ratio)) / rpm(1.0)
    w_new = abs(float(plan.output_speed) * float(plan.to_ratio)) / rpm(1.0)
    lo, hi = sorted((w_new, 1.05 * w_old))
    speeds = np.linspace(lo, hi, 64)
    return float(np.min(np.interp(speeds, params.full_load_speeds_rpm, params.full_load_torques)))


class CycleSupervisor:
    """The transmission controller of a drive cycle: a callable ``supervisor(meas) -> Command``.

    See the module docstring for what it does each sample.

    Parameters
    ----------
    profile
        The driver.
    controller
        ``"pid"`` or ``"ramp"``.
    settings
        Start and shift conditions.
    schedule
        Shift schedule (default :func:`shift_control.strategy.default_schedule`).
    params
        Powertrain parameters (ratios, inertias, driveline).
    elements
        The plant's switched elements (capacity commands are given for all of them).

    Attributes
    ----------
    gear
        The engaged (or, during a shift, the old) gear.
    records
        Every :class:`ShiftRecord`, in order.
    gear_trace
        ``(time, gear)`` of every call.
    refused
        ``(time, from, to, reason)`` of shifts the schedule wanted but no controller could
        be built for (e.g. a power-on downshift at zero torque).
    """

    def __init__(self, profile: PedalProfile, controller: str, settings: CycleSettings,
                 schedule: ShiftSchedule | None = None, params: PowertrainParameters = DEFAULT_POWERTRAIN,
                 elements: Sequence[str] = (), calibration=None):
        if controller not in CONTROLLER_KINDS:
            raise CycleError(f"unknown shift controller {controller!r}; controllers are {list(CONTROLLER_KINDS)}")
        self.profile, self.kind, self.s = profile, controller, settings
        self.calibration = calibration
        self.schedule = schedule or default_schedule(params.gearbox)
        self.params = params
        self.elements = tuple(elements)
        self.gear = settings.start_gear
        self.records: list[ShiftRecord] = []
        self.gear_trace: list[tuple[float, str]] = []
        self.refused: list[tuple[float, str, str, str]] = []
        self._active: ShiftRecord | None = None
        self._free_from = settings.min_gear_time
        self._pedals: deque[tuple[float, float]] = deque()

    # --- each sample ----------------------------------------------------------------------------
    def __call__(self, meas: Measurement) -> Command:
        """One sample: the active shift controller's command, or the held gear's."""
        t = float(meas.time)
        pedal, grade = self.profile.pedal_at(t), self.profile.grade_at(t)
        self._remember(t, pedal)
        if self._active is None and t >= self._free_from - 1e-9 and self._pedal_steady(t):
            wanted = self.schedule.select_gear(self.gear, pedal, self._output_speed(meas))
            if wanted != self.gear:
                self._start(t, wanted, pedal, grade, meas)
        if self._active is not None:
            held = self._active.pedal
            cmd = self._active.controller(meas)
            if self._finished(t):
                self._end(t, meas)
            self.gear_trace.append((t, self.gear))
            return Command({**cmd.inputs, "pedal": held, "grade": grade}, cmd.capacity)
        self.gear_trace.append((t, self.gear))
        return self.hold(self._engine_pedal(t, pedal), grade)

    def _engine_pedal(self, t: float, pedal: float) -> float:
        """The pedal the engine gets outside a shift: the driver's, blended in after a shift."""
        if not self.records or self.records[-1].end is None:
            return pedal
        r = (t - self.records[-1].end) / self.s.pedal_blend_time
        return pedal if r >= 1.0 else self.records[-1].pedal + max(r, 0.0) * (pedal - self.records[-1].pedal)

    def hold(self, pedal: float, grade: float) -> Command:
        """Hold the engaged gear: its elements at their maximum, the others open, no intervention."""
        gb = self.params.gearbox
        locked = _locked_elements(self.gear, gb)
        cap = {e: (_pack(e, gb).max_dynamic_torque if e in locked and e != LOCKUP else 0.0) for e in self.elements}
        cap[LOCKUP] = LOCKUP_CAPACITY
        return Command({"pedal": pedal, "tau_int": 0.0, "grade": grade}, cap)

    def finish(self, t_end: float, locked: frozenset[str]) -> None:
        """End a shift still running when the cycle ends (called by :func:`run_cycle`)."""
        if self._active is not None:
            self._close(t_end, locked)

    # --- helpers --------------------------------------------------------------------------------
    def _remember(self, t: float, pedal: float) -> None:
        self._pedals.append((t, pedal))
        while self._pedals and self._pedals[0][0] < t - self.s.pedal_steady_time - 1e-9:
            self._pedals.popleft()

    def _pedal_steady(self, t: float) -> bool:
        if t < self.s.pedal_steady_time - 1e-9:
            return False
        values = [p for _, p in self._pedals]
        return max(values) - min(values) < self.s.pedal_tolerance

    def _output_speed(self, meas: Measurement) -> float:
        p = self.params
        return output_speed_from_vehicle(float(meas.signals["f(vehicle)"]), p.final_drive_ratio, p.wheel_radius)

    def _start(self, t: float, to_gear: str, pedal: float, grade: float, meas: Measurement) -> None:
        torque = float(meas.signals["e(engine_torque)"])
        v = float(meas.signals["f(vehicle)"])
        try:
            plan = self._plan(to_gear, torque, v, grade)
            inputs = {"pedal": pedal, "grade": grade}
            calibrated = self._calibrated(to_gear, plan.shift_type)
            ctl = shift_controller(self.kind, plan, inputs, self.s.dt, t, calibrated=calibrated, params=self.params)
        except ValueError as exc:
            if not self.refused or self.refused[-1][1:3] != (self.gear, to_gear):
                self.refused.append((t, self.gear, to_gear, str(exc)))
            return
        self._active = ShiftRecord(len(self.records) + 1, self.gear, to_gear, plan.shift_type.value, t, pedal,
                                   torque, float(meas.signals["f(engine)"]) / rpm(1.0), 3.6 * v, ctl,
                                   calibrated=bool(calibrated))
        self.records.append(self._active)

    def _calibrated(self, to_gear: str, shift_type) -> dict:
        """This controller's calibrated settings for the shift from the present gear (:func:`calibrated_values`)."""
        return calibrated_values(self.calibration, self.gear, to_gear, self.kind, shift_type)

    def _plan(self, to_gear: str, torque: float, v: float, grade: float):
        p = self.params
        w_out = output_speed_from_vehicle(v, p.final_drive_ratio, p.wheel_radius)
        ratio_new = gear_numbers(to_gear, p)[0]
        return plan_shift(self.gear, to_gear, torque, w_out, params=p.gearbox,
                          external_input_inertia=p.engine_pump_inertia + p.turbine_inertia,
                          output_acceleration=expected_output_acceleration(torque, ratio_new, v, grade, p))

    def _finished(self, t: float) -> bool:
        ctl = self._active.controller
        done = ctl.machine.done if hasattr(ctl, "machine") else ctl.phase is Phase.DONE
        return done or t - self._active.start > self.s.max_shift_time

    def _end(self, t: float, meas: Measurement) -> None:
        self._close(t, meas.locked)
        self._free_from = t + self.s.min_gear_time

    def _close(self, t: float, locked: frozenset[str]) -> None:
        rec = self._active
        rec.end = t
        ctl = rec.controller
        rec.timeouts = int(ctl.machine.timeouts if hasattr(ctl, "machine") else ctl.timeouts)
        rec.completed = _completed(rec, locked, self.params.gearbox)
        self.gear = rec.to_gear
        self._active = None


def expected_output_acceleration(torque: float, ratio: float, v: float, grade: float,
                                 params: PowertrainParameters = DEFAULT_POWERTRAIN) -> float:
    """Gearbox output-shaft acceleration [rad/s^2] expected in a gear of ``ratio`` at engine torque ``torque`` [N m].

    The static drive force against the road load at vehicle speed ``v`` [m/s] and ``grade``
    [rad], over the vehicle's mass and the wheels' inertia (as
    :func:`bondshift.experiments.output_acceleration` for a scenario).
    """
    p = params
    drive = torque * ratio * p.final_drive_ratio / p.wheel_radius
    road = (p.vehicle_mass * p.gravity * (p.rolling_resistance * math.tanh(v / p.rolling_speed_epsilon)
                                          + math.sin(grade)) + 0.5 * p.air_density * p.drag_area * v * abs(v))
    a = (drive - road) / (p.vehicle_mass + p.wheel_inertia / p.wheel_radius**2)
    return a * p.final_drive_ratio / p.wheel_radius


# ================================================================================ the run
@dataclass(frozen=True)
class CycleResult:
    """A simulated drive cycle.

    Attributes
    ----------
    profile
        The driver's profile.
    controller
        The shift controller kind.
    settings
        The start and shift conditions.
    results
        Time series (:class:`simulator.results.Results`): the signals of
        :func:`bondshift.scenarios.tidy_signals` (``w_engine_rpm``, ``v_kmh``,
        ``a_vehicle``, ``tau_engine``, ``tau_shaft``, ``pedal``, ``tau_int``, per clutch
        ``tau_/w_/cap_/P_heat_<e>``; ``pedal`` is the engine's, held during a shift) plus
        ``driver_pedal`` [-] (the profile's), ``gear`` [-] (the engaged gear, the old one
        until a shift ends) and ``grade`` [rad]; the phases of every shift; every mode switch;
        metadata ``scenario`` ("cycle <profile>"), ``controller``, ``shifts`` (their rows).
        Ready for :func:`bondshift.plots.cycle_overview`.
    shifts
        :meth:`ShiftRecord.row` of every shift, in order.
    records
        The :class:`ShiftRecord` objects (with the controllers).
    refused
        ``(time, from, to, reason)`` of shifts the schedule wanted but no controller could run.
    energy
        :func:`bondshift.scenarios.energy_report` of the whole cycle [J].
    raw
        The simulator's output.
    wall_time_s
        Wall time of the simulation alone [s].
    trace_report
        A speed-trace drive's error against the trace (:func:`bondshift.cycle_trace.trace_error`);
        None for a pedal profile (with or without a brake column).
    peak_temperature
        Highest temperature of each gearbox pack [C] (a drive,
        :attr:`bondshift.cycle.CycleResult.is_drive`; empty otherwise).
    events
        Aborts, re-targets and standstill swaps (:class:`bondshift.cycle_trace.DriveEvent`).
    """

    profile: PedalProfile
    controller: str
    settings: CycleSettings
    results: Results
    shifts: list[dict]
    records: list[ShiftRecord]
    refused: list[tuple[float, str, str, str]]
    energy: dict
    raw: SimulationOutput = field(repr=False)
    wall_time_s: float = 0.0
    trace_report: dict | None = None
    peak_temperature: dict = field(default_factory=dict)
    events: list = field(default_factory=list)

    @property
    def is_drive(self) -> bool:
        """Whether this is a drive from standstill (:func:`run_drive`: a speed trace, or a profile with a brake)."""
        from .cycle_trace import DriveSettings

        return isinstance(self.settings, DriveSettings)

    def table(self, *, markdown: bool = False) -> str:
        """The per-shift metrics table (:func:`format_shift_table`)."""
        return format_shift_table(self.shifts, markdown=markdown)


def _reporting(controller, progress, duration: float, dt: float):
    """``controller`` that also calls ``progress(t, duration)`` every 0.1 s of simulated time."""
    if progress is None:
        return controller
    every = max(1, round(0.1 / dt))
    count = [0]

    def step(meas):
        if count[0] % every == 0:
            progress(float(meas.time), duration)
        count[0] += 1
        return controller(meas)

    return step


def calibrated_values(calibration, from_gear: str, to_gear: str, controller: str, shift_type) -> dict:
    """The calibration's settings of ``controller`` for a shift (``{}``: run at the defaults).

    ``calibration`` is a :class:`bondshift.calibration.Calibration`, a
    :class:`~bondshift.calibration.CalibrationSet` or None.  :meth:`~bondshift.calibration.Calibration.entry`
    (keyed by the gear pair): ``{"values": ...}``, the settings :func:`shift_control.registry.build` applies
    over the controller's tuning for the shift; a shift the calibration does not name, names for another
    controller only, or names for another shift type (a tuning file's record), runs at the defaults.
    """
    if calibration is None:
        return {}
    entry = calibration.entry(from_gear, to_gear, controller, shift_type)
    if entry is None:
        return {}
    entry.to_kwargs()  # the values are checked (names, types, ranges)
    return {"values": dict(entry.values)}


def run_cycle(profile: str | Path | PedalProfile = "thesis", controller: str = "pid", *,
              settings: CycleSettings | None = None, schedule: ShiftSchedule | None = None,
              params: PowertrainParameters = DEFAULT_POWERTRAIN, duration: float | None = None,
              calibration=None, progress=None) -> CycleResult:
    """Simulate a drive cycle: ``profile`` driven through the full powertrain, shifts by ``controller``.

    Parameters
    ----------
    profile
        A :class:`PedalProfile`, a built-in name (:data:`PROFILES`) or a CSV path
        (:func:`load_profile_csv`); a :class:`bondshift.speed_trace.SpeedTrace` or a built-in
        trace name (``"wltc3b"``, ``"nedc"``), and a profile with a brake column, are driven
        from standstill by :func:`run_drive` (``settings`` then a
        :class:`bondshift.cycle_trace.DriveSettings`).
    controller
        ``"pid"`` (:class:`shift_control.pid_shift.PIDShiftController`) or ``"ramp"``
        (:class:`shift_control.ramps.RampShiftController`), for every shift type.
    settings
        Start and shift conditions; default the built-in profile's start
        (:data:`PROFILES`), else :class:`CycleSettings`.
    schedule
        Shift schedule (default :func:`shift_control.strategy.default_schedule`).
    params
        Powertrain parameters.
    duration
        Simulated time [s]; default the profile's.
    calibration
        A :class:`bondshift.calibration.Calibration` (``bondshift sweep``'s or ``bondshift tune``'s output) or a
        :class:`~bondshift.calibration.CalibrationSet` (a folder of them): each shift runs with the settings
        named for ``controller`` on its gear pair and type; shifts none names run at the defaults.  A tuning file
        of another gearbox is a :class:`~bondshift.calibration.CalibrationError` (a folder's are left out).
    progress
        ``progress(t, duration)`` [s], called every 0.1 s of simulated time (a progress bar).

    Returns
    -------
    CycleResult

    Raises
    ------
    CycleError
        For an unknown controller, a bad setting, a profile the pedal cannot start
        (its torque at t = 0), or a ``dt`` that does not divide the duration.
    ProfileError
        For a bad profile.
    """
    if _is_trace(profile):
        return run_drive(profile, controller, settings=settings, schedule=schedule, params=params, duration=duration,
                         progress=progress, calibration=calibration)
    prof = get_profile(profile)
    if prof.brake is not None:  # pedal and brake: from standstill on the vehicle plant with the wheel brake
        return run_drive(prof, controller, settings=settings, schedule=schedule, params=params, duration=duration,
                         progress=progress, calibration=calibration)
    if settings is None:
        start = PROFILES[prof.name][1] if isinstance(profile, str) and prof.name in PROFILES else {}
        settings = CycleSettings(**start)
    if not isinstance(settings, CycleSettings):
        raise CycleError(f"settings must be CycleSettings, found {type(settings).__name__}")
    duration = prof.duration if duration is None else float(duration)
    n = duration / settings.dt
    if not (duration > 0 and abs(n - round(n)) < 1e-9):
        raise CycleError(f"duration {duration} s must be positive and a whole number of dt = {settings.dt} s")
    gb = params.gearbox
    if settings.start_gear not in gb.forward_gears:
        raise CycleError(f"start_gear must be a forward gear of {gb.name} {list(gb.forward_gears)}, found "
                         f"{settings.start_gear!r}")
    if calibration is not None:  # a tuning file of another gearbox refused (a folder's: left out) before the run
        calibration = calibration.for_gearbox(gb)
    plant = build_plant(settings.friction, params, 1.0, CYCLE_ATOL)
    supervisor = CycleSupervisor(prof, controller, settings, schedule, params, plant.elements, calibration)
    p0, g0 = prof.pedal_at(0.0), prof.grade_at(0.0)
    storage = steady_state(plant, settings.start_gear, settings.start_engine_speed_rpm, p0, g0, params)
    capacity = gear_capacities(plant, settings.start_gear, gb)
    actuators = {e: _actuator(e, capacity[e], settings.hydraulic, gb) for e in plant.elements}
    sim = HybridSimulator(plant, dt=settings.dt, actuators=actuators)
    t0 = time.perf_counter()
    try:
        raw = sim.run(duration, storage, _locked_elements(settings.start_gear, gb),
                      _reporting(supervisor, progress, duration, settings.dt),
                      initial_capacity=capacity, initial_inputs={"pedal": p0, "grade": g0})
    except RuntimeError as exc:
        t, _ = supervisor.gear_trace[-1] if supervisor.gear_trace else (0.0, "")
        shift = supervisor.records[-1] if supervisor.records and supervisor.records[-1].end is None else None
        where = f"during the {shift.from_gear}->{shift.to_gear} {shift.shift_type}" if shift else \
            f"holding gear {supervisor.gear}"
        raise CycleError(f"the plant integration failed at t = {t:.2f} s {where}: {exc}") from exc
    wall = time.perf_counter() - t0
    t_end = float(raw.time[-1])
    supervisor.finish(t_end, _locked_at(raw, settings.start_gear, t_end, gb))
    results = _cycle_results(raw, plant, supervisor, prof, controller, params)
    for k, rec in enumerate(supervisor.records):
        rec.metrics = _shift_metrics(results, rec, plant)
        nxt = supervisor.records[k + 1].start if k + 1 < len(supervisor.records) else t_end
        rec.completed = _completed(rec, _locked_at(raw, settings.start_gear, min(rec.end + SETTLE_TIME, nxt, t_end),
                                                   gb), gb)
    shifts = [rec.row() for rec in supervisor.records]
    results = Results(results.time, results.signals, units=results.units, mode_switches=results.mode_switches,
                      phases=results.phases, metadata={**results.metadata, "shifts": _jsonable_rows(shifts)})
    return CycleResult(prof, controller, settings, results, shifts, supervisor.records, supervisor.refused,
                       energy_report(raw, plant), raw, wall)


# ================================================================================ speed-trace drives
def _is_trace(spec) -> bool:
    from .speed_trace import BUILTIN_TRACES, SpeedTrace

    return isinstance(spec, SpeedTrace) or (isinstance(spec, str) and spec in BUILTIN_TRACES)


def run_drive(trace, controller: str = "pid", *, settings=None, schedule: ShiftSchedule | None = None,
              params: PowertrainParameters = DEFAULT_POWERTRAIN, duration: float | None = None, thermal=None,
              driver_gains=None, lockup=None, progress=None, calibration=None) -> CycleResult:
    """Drive a speed trace from standstill: driver, brake, converter, shifts by ``controller``, clutch temperatures.

    The car stands in ``settings.start_gear`` held by the brake with the engine at idle
    (:func:`bondshift.vehicle.standstill_state`); the supervisor is
    :class:`bondshift.cycle_trace.DriveSupervisor` (what it does each sample: there).  Before
    the drive starts the trace is checked against what the car can do
    (:func:`bondshift.speed_trace.check_reachable`).

    A :class:`PedalProfile` with a brake column is driven the same way, from the same
    standstill (the car held with the driver's hold brake at t = 0, the profile's brake from the
    first sample on), by a :class:`bondshift.driver.ProfileDriver` that replays its pedal and
    brake (linear between breakpoints) instead of a :class:`bondshift.driver.TraceDriver`:
    there is no trace, so no reachability check, no ``trace_kmh`` signal and no
    ``trace_report`` (None).

    Parameters
    ----------
    trace : bondshift.speed_trace.SpeedTrace or str or PedalProfile
        A :class:`bondshift.speed_trace.SpeedTrace`, a built-in name (``"wltc3b"``, ``"nedc"``) or
        a :class:`PedalProfile` with a brake column.
    controller : str
        Shift controller of every shift (:func:`shift_controller`).
    settings : bondshift.cycle_trace.DriveSettings, optional
        Start and shift conditions.
    schedule : shift_control.strategy.ShiftSchedule, optional
        Default :func:`shift_control.strategy.default_schedule`.
    params : gearbox_models.vehicle_parameters.PowertrainParameters
        The vehicle.
    duration : float, optional
        Simulated time [s]; default the trace's last time (a shorter one drives its beginning).
    thermal : gearbox_models.clutch_thermal.ThermalParameters, optional
        The packs' thermal parameters.
    driver_gains : bondshift.driver.DriverGains, optional
        The driver's gains (of a pedal profile: its ``hold_brake`` at t = 0 only).
    lockup : bondshift.vehicle.LockupSchedule, optional
        The lock-up schedule.
    progress : callable, optional
        ``progress(t, duration)``, every 0.1 s simulated.
    calibration : bondshift.calibration.Calibration or CalibrationSet, optional
        Each shift runs with the settings named for ``controller`` on its gear pair and type
        (:func:`calibrated_values`), the others at the defaults; a tuning file of another gearbox is a
        :class:`~bondshift.calibration.CalibrationError` (a folder's are left out).

    Returns
    -------
    CycleResult
        With ``trace_report`` (None for a pedal profile), ``peak_temperature`` and ``events``;
        its results carry ``trace_kmh`` (a speed trace's), ``brake_pedal``, ``driver_pedal``,
        ``gear`` and ``T_<pack>`` [C].

    Raises
    ------
    bondshift.speed_trace.SpeedTraceError
        For a trace the car cannot follow (before the drive).
    CycleError
        For a bad setting, a pedal profile without a brake column, or a run that fails (an
        engine stall included).
    """
    from gearbox_models.clutch_thermal import DEFAULT_THERMAL

    from .cycle_trace import DriveSettings, DriveSupervisor, temperature_history, trace_error
    from .driver import DriverGains, ProfileDriver, TraceDriver
    from .speed_trace import SpeedTrace, builtin_trace, check_reachable
    from .vehicle import BRAKE, build_vehicle_plant, standstill_state

    pedals = isinstance(trace, PedalProfile)
    if pedals and trace.brake is None:
        raise CycleError(f"profile {trace.name!r} has no brake column: it is driven rolling by run_cycle")
    tr = trace if pedals or isinstance(trace, SpeedTrace) else builtin_trace(trace)
    settings = DriveSettings() if settings is None else settings
    if not isinstance(settings, DriveSettings):
        raise CycleError(f"a drive from standstill (a speed trace, or a pedal profile with a brake column) takes "
                         f"DriveSettings, found {type(settings).__name__}")
    thermal = DEFAULT_THERMAL if thermal is None else thermal
    gb = params.gearbox
    if settings.start_gear not in gb.forward_gears:
        raise CycleError(f"start_gear must be a forward gear of {gb.name} {list(gb.forward_gears)}, found "
                         f"{settings.start_gear!r}")
    if not pedals:
        check_reachable(tr, params)
    t_last = float(tr.time[-1])
    duration = t_last if duration is None else float(duration)
    n = duration / settings.dt
    if not (0 < duration <= t_last + 1e-9 and abs(n - round(n)) < 1e-9):
        raise CycleError(f"duration {duration} s must be positive, at most the {'profile' if pedals else 'trace'}'s "
                         f"{t_last:g} s and a whole number of dt = {settings.dt} s")
    plant = build_vehicle_plant(settings.friction, params, CYCLE_ATOL)
    driver = ProfileDriver(tr) if pedals else TraceDriver.from_trace(tr, params, driver_gains)
    hold = (driver_gains or DriverGains()).hold_brake * params.brake_max_torque
    g0 = driver.grade_at(0.0)
    try:
        storage, locked = standstill_state(plant, settings.start_gear, params, hold, g0)
    except ValueError as exc:
        raise CycleError(f"the car cannot stand in gear {settings.start_gear}: {exc}") from None

    if calibration is not None:
        calibration = calibration.for_gearbox(gb)
    calibrated_ids: set[int] = set()

    def record(index, a, b, kind, t, pedal, torque, n_rpm, kmh, ctl):
        return ShiftRecord(index, a, b, kind, t, pedal, torque, n_rpm, kmh, ctl, calibrated=id(ctl) in calibrated_ids)

    def make_controller(kind, plan, inputs, dt, t, speed_time, lockup_open=False):
        calibrated = calibrated_values(calibration, plan.from_gear, plan.to_gear, kind, plan.shift_type)
        ctl = shift_controller(kind, plan, inputs, dt, t, speed_time=speed_time, params=params,
                               lockup_open=lockup_open, calibrated=calibrated)
        if calibrated:
            calibrated_ids.add(id(ctl))
        return ctl

    if controller not in CONTROLLER_KINDS:
        raise CycleError(f"unknown shift controller {controller!r}; controllers are {list(CONTROLLER_KINDS)}")
    sup = DriveSupervisor(plant, driver, driver.grade_at, controller, settings, schedule, params, thermal, lockup,
                          record, make_controller)
    caps = {e: 0.0 for e in plant.elements}
    caps.update(sup._hold_capacities())
    caps[BRAKE] = hold
    actuators = {e: _actuator(e, caps[e], settings.hydraulic, gb) for e in plant.elements}
    sim = HybridSimulator(plant, dt=settings.dt, actuators=actuators)
    t0 = time.perf_counter()
    try:
        raw = sim.run(duration, storage, locked, _reporting(sup, progress, duration, settings.dt),
                      initial_capacity=caps, initial_inputs={"pedal": 0.0, "tau_int": 0.0, "grade": g0})
    except RuntimeError as exc:
        t = sup.gear_trace[-1][0] if sup.gear_trace else 0.0
        shift = sup.active
        where = f"during the {shift.from_gear}->{shift.to_gear} {shift.shift_type}" if shift else \
            f"holding gear {sup.gear}"
        raise CycleError(f"the drive failed at t = {t:.2f} s {where}: {exc}") from exc
    wall = time.perf_counter() - t0
    t_end = float(raw.time[-1])
    sup.finish(t_end)
    signals, units = tidy_signals(raw, plant, params)
    gears = [int(g) for _, g in sup.gear_trace] + [int(sup.gear)]
    signals["gear"] = np.array(gears[: raw.time.size], dtype=float)
    signals["grade"] = raw.signals["grade"]
    for k in ("driver_pedal", "brake_pedal", "lockup_capacity"):
        values = sup.log[k]
        signals[k] = np.array([*values, values[-1]][: raw.time.size], dtype=float)
    units.update(gear="-", grade="rad", driver_pedal="-", brake_pedal="-", lockup_capacity="N m")
    if not pedals:
        signals["trace_kmh"] = np.interp(raw.time, tr.time, tr.speed)
        units["trace_kmh"] = "km/h"
    energy = energy_report(raw, plant)
    packs = [e.removeprefix(GEARBOX_PREFIX) for e in plant.elements if e.startswith(GEARBOX_PREFIX)]
    temps = temperature_history(raw.time, {e: signals[f"P_heat_{e}"] for e in packs},
                                {e: energy["clutch_heat_J"][e] for e in packs}, thermal, gb.packs)
    for e, arr in temps.items():
        signals[f"T_{e}"] = arr
        units[f"T_{e}"] = "C"
    peak = {e: float(np.max(arr)) for e, arr in temps.items()}
    phases = [ph for rec in sup.records for ph in rec.phases(t_end)]
    switches = [dict(time=m.time, element=m.element.removeprefix(GEARBOX_PREFIX), old=m.old, new=m.new,
                     reason=m.reason) for m in raw.mode_switches]
    results = Results(time=raw.time, signals=signals, units=units, mode_switches=switches, phases=phases,
                      metadata={"scenario": f"{'pedal drive' if pedals else 'drive'} {tr.name}",
                                "controller": controller})
    for k, rec in enumerate(sup.records):
        rec.metrics = _shift_metrics(results, rec, plant)
        if rec.outcome == "aborted":
            rec.completed = False
            continue
        nxt = sup.records[k + 1].start if k + 1 < len(sup.records) else t_end
        rec.completed = _completed(rec, _locked_at(raw, frozenset(locked), min(rec.end + SETTLE_TIME, nxt, t_end),
                                                   gb), gb)
        if not rec.completed and rec.outcome in ("completed", "retargeted"):
            rec.outcome = "failed"
    shifts = [rec.row() for rec in sup.records]
    report = None if pedals else trace_error(raw.time, signals["v_kmh"], tr.time, tr.speed)
    results = Results(results.time, results.signals, units=results.units, mode_switches=results.mode_switches,
                      phases=results.phases, metadata={**results.metadata, "shifts": _jsonable_rows(shifts)})
    return CycleResult(tr, controller, settings, results, shifts, sup.records, sup.refused, energy, raw, wall,
                       trace_report=report, peak_temperature=peak, events=list(sup.events))


def _actuator(element: str, capacity: float, hydraulic: bool, gearbox):
    if hydraulic and element.startswith(GEARBOX_PREFIX):
        from gearbox_models.actuator import HydraulicActuator

        act = HydraulicActuator(clutch=_pack(element, gearbox))
        act.reset(capacity)
        return act
    return IdealActuator(capacity)


SETTLE_TIME = 0.5
"""A shift counts as completed when its elements are right within this long after its end [s]."""


def _locked_at(raw: SimulationOutput, start_gear: str | frozenset[str], t: float, gearbox) -> frozenset[str]:
    """The locked elements at time ``t`` [s]: the start gear's (or the set given) plus the switches up to ``t``."""
    locked = set(start_gear if isinstance(start_gear, frozenset) else _locked_elements(start_gear, gearbox))
    for sw in raw.mode_switches:
        if sw.time > t:
            break
        if sw.new == "locked":
            locked.add(sw.element)
        elif sw.old == "locked":
            locked.discard(sw.element)
    return frozenset(locked)


def _completed(rec: ShiftRecord, locked: frozenset[str], gearbox) -> bool:
    """Oncoming locked, offgoing released (in ``locked``) and every phase of the sequence run."""
    off, on, _ = shift_elements_of_shift(rec.from_gear, rec.to_gear, gearbox)
    names = {n for n, _, _ in rec.phases(rec.end)}
    return (GEARBOX_PREFIX + on in locked and GEARBOX_PREFIX + off not in locked
            and {"PREP", "TORQUE", "SPEED", "REINST"} <= names)


def _cycle_results(raw: SimulationOutput, plant, supervisor: CycleSupervisor, prof: PedalProfile, controller: str,
                   params: PowertrainParameters) -> Results:
    signals, units = tidy_signals(raw, plant, params)
    gears = [int(g) for _, g in supervisor.gear_trace]
    gears.append(int(supervisor.gear))  # the simulator's final sample after the last call
    signals["gear"] = np.array(gears[: raw.time.size], dtype=float)
    signals["grade"] = raw.signals["grade"]
    signals["driver_pedal"] = np.interp(raw.time, prof.time, prof.pedal)
    units.update(gear="-", grade="rad", driver_pedal="-")
    t_end = float(raw.time[-1])
    phases = [ph for rec in supervisor.records for ph in rec.phases(t_end)]
    switches = [dict(time=m.time, element=m.element.removeprefix(GEARBOX_PREFIX), old=m.old, new=m.new,
                     reason=m.reason) for m in raw.mode_switches]
    return Results(time=raw.time, signals=signals, units=units, mode_switches=switches, phases=phases,
                   metadata={"scenario": f"cycle {prof.name}", "controller": controller})


def _shift_metrics(results: Results, rec: ShiftRecord, plant) -> dict:
    """Metrics of one shift: the results from 0.3 s before it to 0.3 s after it, with its phases only."""
    end = rec.end if rec.end is not None else float(results.time[-1])
    part = results.slice(rec.start - 0.3, end + 0.3)
    part = Results(part.time, part.signals, units=part.units, mode_switches=part.mode_switches,
                   phases=rec.phases(end), metadata=part.metadata)
    clutches = tuple(e.removeprefix(GEARBOX_PREFIX) for e in plant.elements if e.startswith(GEARBOX_PREFIX))
    return compute_metrics(part, vehicle_acceleration="a_vehicle", output_torque="tau_shaft",
                           clutch_elements=clutches).as_dict()


def _jsonable_rows(rows: Sequence[Mapping]) -> list[dict]:
    out = []
    for r in rows:
        out.append({k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()})
    return out


def format_shift_table(rows: Sequence[Mapping], *, markdown: bool = False) -> str:
    """Per-shift rows (:meth:`ShiftRecord.row`) as a plain or Markdown table.

    The torque dip is given in N m for every shift and in per cent of the pre-shift torque for
    power-on shifts only ("-" for power-off: a percentage of a small coast torque means nothing).
    """
    head = ["#", "shift", "type", "t [s]", "pedal", "T_e [N m]", "n [rpm]", "v [km/h]", "speed [s]", "torque [s]",
            "jerk pk", "jerk rms", "E_cl [J]", "dip [N m]", "dip %", "done", "timeouts"]
    body = [[str(r["index"]), r["shift"], r["type"], f"{r['start_s']:.2f}", f"{r['pedal']:.2f}",
             f"{r['engine_torque']:.1f}", f"{r['engine_speed_rpm']:.0f}", f"{r['vehicle_speed_kmh']:.1f}",
             _num(r["speed_phase_s"]), _num(r["torque_phase_s"]), _num(r["peak_jerk_mps3"]), _num(r["rms_jerk_mps3"]),
             _num(r["clutch_energy_J"], 0), _num(r.get("output_torque_dip_Nm", math.nan), 0),
             _num(r["output_torque_dip_pct"], 1) if r["engine_torque"] > 0 else "-", "yes" if r["completed"] else "no",
             str(r["timeouts"])] for r in rows]
    return text_table(head, body, markdown=markdown, align="right")


def _num(x, digits: int = 2) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m bondshift.cycle [PROFILE] [--controller pid|ramp] [--markdown]``: run a cycle, print its shifts."""
    import argparse
    import datetime

    from .experiments import machine_note

    ap = argparse.ArgumentParser(prog="python -m bondshift.cycle", description=main.__doc__)
    ap.add_argument("profile", nargs="?", default="thesis", help=f"built-in name or CSV file ({PROFILE_COLUMNS})")
    ap.add_argument("--controller", default="pid", choices=CONTROLLER_KINDS)
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args(argv)
    print(f"{datetime.date.today().isoformat()}, {machine_note()}")
    t0 = time.perf_counter()
    res = run_cycle(args.profile, args.controller)
    total = time.perf_counter() - t0
    print(res.table(markdown=args.markdown))
    for t, a, b, why in res.refused:
        print(f"refused at {t:.2f} s: {a}->{b}: {why}")
    e = res.energy
    print(f"{len(res.shifts)} shifts, {sum(r['completed'] for r in res.shifts)} completed; simulated "
          f"{res.results.time[-1]:.1f} s in {res.wall_time_s:.1f} s ({total:.1f} s with set-up); energy residual "
          f"{e['residual_J']:.2e} J of {e['engine_work_J']:.0f} J engine work")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
