r"""Experiment 5 and ``bondshift adapt``: sequences of shifts with online estimation and shift-to-shift adaptation.

A sequence is ``shifts`` consecutive 3 -> 4 power-on upshifts (the thesis' operating point,
:data:`bondshift.experiments.NOMINAL`) on a plant with the variations of :data:`VARIATIONS`
(:func:`parse_variations`), each run by the TCU stack:

1. the controller (:func:`controller_for`, a registry id) planned for the engine torque the
   TCU believes, with the cell's learnt fill time, handover and offgoing gain
   (:mod:`shift_control.adaptation`);
2. around it :class:`shift_control.estimation.EstimatingController`: the online estimator
   (:class:`~shift_control.estimation.FrictionTorqueEstimator`, prior = the cell's values)
   watches the old gear for :data:`T_START` s before the shift, the controller is planned anew
   for the corrected torque one sample before the shift starts, and in the speed phase the
   oncoming clutch's friction gain is estimated and followed;
3. after the shift, with adaptation on, the cell learns from the shift's observation
   (bounded steps, outliers rejected); with ``--no-adapt`` nothing carries over (every shift
   is a first shift, the online estimation still acts).

The reference ``nominal`` is the same stack on the nominal plant.  Speed-sensor noise: see
:data:`REAL_SENSOR_NOISE_RPM`.

Run ``python -m bondshift.adapt [--markdown] [--figure PATH]`` (the experiment of
``docs/experiments.md``, about 3 minutes) or ``bondshift adapt`` (one sequence).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace

from gearbox_models.actuator import DEFAULT_ACTUATOR, HydraulicActuator
from shift_control.actuator_adaptation import LagCompensatingController
from shift_control.adaptation import AdaptationRules, AdaptationState, cell_key, load_state
from shift_control.cell_prior import ShiftElements
from shift_control.estimation import EstimatingController, EstimatorModel, EstimatorSettings, FrictionTorqueEstimator
from shift_control.phases import manipulated_clutch

from .files import atomic_output
from .scenarios import (
    REAL_SENSOR_NOISE_RPM,
    ShiftScenario,
    final_swap,
    gear_numbers,
    output_speed_signal,
    run_shift,
)
from .text_table import text_table

__all__ = [
    "EXPERIMENT_VARIATIONS",
    "REAL_SENSOR_NOISE_RPM",
    "T_START",
    "VARIATIONS",
    "AdaptError",
    "controller_for",
    "estimator_model",
    "experiment",
    "main",
    "parse_variations",
    "run_sequence",
]

T_START = 0.3
"""Time before the shift starts [s] in which the estimator watches the old gear (the controllers' ``t_start``)."""

ADAPTING_CONTROLLERS = ("mimo_mpc", "mpc", "pid")
"""The controller ids a sequence runs: the closed loops the estimator and the learnt values were built and measured
with (experiment 5); the open-loop ramp has no feedback for them to act through."""


class AdaptError(ValueError):
    """A variation, a shift or a sequence setting out of its range (the message names the key)."""


VARIATIONS: Mapping[str, tuple[str, float, float, str]] = {
    "friction": ("friction_scale", 0.0, 3.0, "friction coefficient of every pack over the nominal (0.8 = -20 %)"),
    "friction_spread": ("friction_spread", 0.0, 0.5, "pack-to-pack spread of the friction coefficient, +- (0.2)"),
    "friction_drift": ("", -0.5, 0.5, "relative change of the friction coefficient over the sequence (-0.2)"),
    "actuator_lag": ("actuator_lag_scale", 0.0, 10.0, "hydraulic time constant over the nominal 30 ms (2)"),
    "fill_volume": ("fill_volume_scale", 0.0, 3.0, "fill volume over the nominal (1.2 = +20 %)"),
    "torque_estimate": ("torque_estimate_scale", 0.0, 3.0, "engine-torque signal over the true torque (1.2)"),
    "speed_noise": ("speed_noise_rpm", 0.0, 100.0, "speed-sensor noise [rpm, 1 sigma] (2)"),
    "clutch_torque_sensor": ("clutch_torque_sensor", 0.0, 1.0, "1: the TCU reads the clutch torques; 0: it "
                             "observes them from the derived modes and the output-shaft torque (experiment 6c)"),
    "seed": ("seed", 0.0, 2.0**31, "seed of the pack spread and the noise (integer)"),
}
"""``--vary KEY=VALUE`` keys: (scenario field, lowest, highest, meaning).  ``friction``, ``actuator_lag``,
``fill_volume`` and ``torque_estimate`` must be above their lowest value; the others may equal it."""

_STRICT_LOW = {"friction", "actuator_lag", "fill_volume", "torque_estimate"}


def parse_variations(items: Sequence[str] | Mapping[str, float]) -> dict[str, float]:
    """``["friction=0.8", "torque_estimate=1.2"]`` (or a mapping) -> ``{key: value}``, checked.

    Raises
    ------
    AdaptError
        For an unknown key, a key given twice, a value that is not a number, or one outside the
        key's physical range (never clipped).
    """
    pairs = list(items.items()) if isinstance(items, Mapping) else []
    if not isinstance(items, Mapping):
        for item in items:
            key, sep, value = str(item).partition("=")
            if not sep:
                raise AdaptError(f"--vary {item!r}: expected KEY=VALUE, e.g. friction=0.8")
            try:
                number = float(value)
            except ValueError:
                raise AdaptError(f"--vary {key.strip()}: {value!r} is not a number") from None
            pairs.append((key.strip(), number))
    out: dict[str, float] = {}
    for key, v in pairs:
        if key not in VARIATIONS:
            raise AdaptError(f"--vary {key}: unknown variation; known: {', '.join(VARIATIONS)}")
        if key in out:
            raise AdaptError(f"--vary {key}: given twice")
        _, lo, hi, meaning = VARIATIONS[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise AdaptError(f"--vary {key}: must be a finite number, found {v!r}")
        low_ok = v > lo if key in _STRICT_LOW else v >= lo
        if not (low_ok and v <= hi):
            raise AdaptError(f"--vary {key}={v:g} is outside its physical range "
                             f"{'(' if key in _STRICT_LOW else '['}{lo:g}, {hi:g}] ({meaning})")
        if key == "seed" and v != int(v):
            raise AdaptError(f"--vary seed={v:g}: must be an integer")
        if key == "clutch_torque_sensor" and v not in (0.0, 1.0):
            raise AdaptError(f"--vary clutch_torque_sensor={v:g}: must be 0 (observed) or 1 (read)")
        out[key] = float(v)
    return out


def shift_scenario(shift: str = "3-4", shift_type: str | None = None, *, speed: float | None = None,
                   torque: float | None = None, pedal: float | None = None, gearbox: str = "") -> ShiftScenario:
    """The scenario of a sequence: the shift ``FROM-TO`` of ``gearbox`` at its operating point.

    The operating point is ``speed`` [rpm] with ``torque`` [N m] or ``pedal`` [-] (0: coasting,
    a power-off shift) when given; else that of the shift type's first point in experiment 6
    (:data:`bondshift.results.POINTS`: POUS 2500 rpm / 250 N m, the thesis' point; PODS
    2000 rpm / 200 N m; PFUS 2500 rpm and PFDS 1500 rpm coasting), the type being ``shift_type``
    or, without it, the power-on type of the direction.  The type is then inferred from the
    operating point as ``bondshift compare`` does (:attr:`ShiftScenario.shift_type`); a
    ``shift_type`` that the operating point does not give is refused.  The simulated time is
    :func:`bondshift.shift_types.simulated_duration` plus the :data:`T_START` s watched before the shift.

    Raises
    ------
    AdaptError
        For a malformed shift, an unknown type, ``torque`` with ``pedal``, a pedal outside 0..1,
        or a type the operating point contradicts; the scenario's own errors (unknown gear, not a
        single swap, a torque the engine cannot have) as they are.
    """
    from gearbox_models.powertrain import engine_torque_at
    from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN, rpm
    from shift_control.phases import ShiftType

    from .results import POINTS
    from .shift_types import simulated_duration

    a, sep, b = str(shift).partition("-")
    if not sep or not a or not b:
        raise AdaptError(f"--shift {shift!r}: expected FROM-TO, e.g. 3-4 or 5-4")
    kind = None
    if shift_type is not None:
        try:
            kind = ShiftType(str(shift_type).upper())
        except ValueError:
            raise AdaptError(f"--type {shift_type!r}: expected one of "
                             f"{', '.join(t.value for t in ShiftType)}") from None
    if torque is not None and pedal is not None:
        raise AdaptError("--pedal and --torque both set the engine torque: give one of them")
    if pedal is not None and not (isinstance(pedal, (int, float)) and math.isfinite(pedal) and 0.0 <= pedal <= 1.0):
        raise AdaptError(f"--pedal must be in 0..1 (0: pedal released, a power-off shift), found {pedal!r}")
    up = ShiftScenario(a, b, gearbox=gearbox).upshift
    if kind is not None and kind.is_upshift != up:
        word = {True: "an upshift", False: "a downshift"}
        raise AdaptError(f"--type {kind.value}: the shift {a}-{b} is {word[up]}, {kind.value} {word[kind.is_upshift]}; "
                         f"{word[up]}'s types are {', '.join(t.value for t in ShiftType if t.is_upshift == up)}")
    if kind is None and torque is None and pedal is None:
        kind = ShiftType.POUS if up else ShiftType.PODS
    point = POINTS[kind][0] if kind is not None else None
    rpm_ = float(speed) if speed is not None else (point.engine_speed_rpm if point is not None else 2500.0)
    if pedal is not None:
        torque = float(engine_torque_at(float(pedal), rpm(rpm_), DEFAULT_POWERTRAIN))
    if torque is None and point is not None and (speed is None or point.engine_torque is not None):
        torque = point.engine_torque
    if torque is None:  # a power-off type's point: coasting
        sc = ShiftScenario.coasting(a, b, rpm_, gearbox=gearbox)
    else:
        sc = ShiftScenario(a, b, rpm_, float(torque), gearbox=gearbox)
    if kind is not None and sc.shift_type is not kind:
        raise AdaptError(f"--type {kind.value}: the shift {a}-{b} at {rpm_:g} rpm and {sc.engine_torque:.1f} N m is a "
                         f"{sc.shift_type.value}; give --pedal 0 for a power-off shift, a positive --torque for a "
                         "power-on one, or no --type")
    return replace(sc, duration=round(simulated_duration(sc) + T_START - 0.1, 2))


def plant_for(base: ShiftScenario, variations: Mapping[str, float], index: int, shifts: int, *,
              noise_draw: int | None = None) -> ShiftScenario:
    """The plant of shift ``index`` (0-based) of ``shifts``: ``base`` with the variations (drift linear in index).

    The packs are the same in every shift (one ``seed``); the sensor noise is a new draw in each
    (``noise_draw``, default ``index``: a real sensor's noise does not repeat from shift to shift).
    """
    kinds = {"seed": int, "clutch_torque_sensor": bool}
    fields = {VARIATIONS[k][0]: kinds.get(k, float)(v) for k, v in variations.items() if VARIATIONS[k][0]}
    drift = variations.get("friction_drift", 0.0) * (index / max(shifts - 1, 1))
    fields["friction_scale"] = fields.get("friction_scale", 1.0) * (1.0 + drift)
    return replace(base, **fields, noise_draw=index if noise_draw is None else int(noise_draw))


def estimator_model(scenario: ShiftScenario, plan) -> EstimatorModel:
    """The estimator's numbers for ``scenario`` (the TCU's vehicle model: mass, wheels, road load at the speed).

    The vehicle and wheels reflected to the input shaft in the old gear,
    :math:`J_v = (m r_w^2 + J_w)/(i_{old} i_{fd})^2`, and the road load there,
    :math:`T_{road} = r_w (m g (c_{rr} + \\sin\\alpha) + \\tfrac12 \\rho C_d A v^2)/(i_{old} i_{fd})`.
    """
    p = scenario.params
    io = gear_numbers(scenario.from_gear, p)[0] * p.final_drive_ratio
    v = math.pi * scenario.engine_speed_rpm / 30 / io * p.wheel_radius
    road = (p.vehicle_mass * p.gravity * (p.rolling_resistance * math.tanh(v / p.rolling_speed_epsilon)
                                          + math.sin(scenario.grade)) + 0.5 * p.air_density * p.drag_area * v * v)
    return EstimatorModel.of_plan(plan, vehicle_inertia=(p.vehicle_mass * p.wheel_radius**2 + p.wheel_inertia) / io**2,
                                  road_torque=road * p.wheel_radius / io)


ENGINE_RESERVE_MARGIN = 0.01
"""Share of the engine's torque range the TCU keeps in reserve, planning on a torque it believes [-].

The TCU plans on the engine torque it believes (told x learnt bias): a belief 0.2 % low (0.998 learnt for a
true 1.0 under 2 rpm of noise) let the MIMO MPC's raise ask 0.07 N m beyond the true full load (a constraint
violation, session 11), and a belief 0.25 % high let its cut reach 200.5 N m where 80 % of the true 250 N m is
200 (the 1 -> 2 after a learning drive, session 12).  The bias is learnt to within 1 % in experiment 5 (0.839 for
0.833), so 1 % is kept free at both ends: the raise stops 1 % below the full load and the cut 1 % short of its
limit :math:`c_{max}`."""


CUT_BELIEF_SIGMAS = 2.0
"""How many of the torque estimate's standard deviations the TCU's cut keeps below its limit [-].

The TCU cuts at most :func:`tcu_cut_fraction` of the torque the estimate's lower bound
:math:`\\hat\\beta - k\\,\\sigma_\\beta` gives (:meth:`~shift_control.estimation.EstimatingController.cut_limit`):
in a learning drive the estimator read the engine 5 % strong with :math:`\\sigma_\\beta` 0.033 (a 2 -> 3
under friction -20 %, session 13), 1.5 of its sigma, and the cut asked 57.0 N m where 80 % of the engine's torque
was 56.0.  Two sigma leave every learning drive of experiment 5d without a violation sample."""


def tcu_cut_fraction() -> float:
    """The largest share of the engine's torque the TCU cuts [-]: :math:`c_{max}` less :data:`ENGINE_RESERVE_MARGIN`
    of it."""
    from shift_control.pid_shift import PIDShiftSettings

    return PIDShiftSettings().max_cut_fraction * (1.0 - ENGINE_RESERVE_MARGIN)


def controller_for(kind: str, scenario: ShiftScenario, pedal: float, overrides: Mapping[str, object], **objects):
    """The controller ``kind`` (a registry id) for ``scenario`` -- the one place controllers are looked up.

    The engine may be raised up to its full load less :data:`ENGINE_RESERVE_MARGIN` of it, and cut by at most
    :math:`c_{max}` less the same share of it (the TCU's torque is a belief); ``overrides`` (flat settings) may set
    ``max_cut_fraction`` itself."""
    from .compare import make_controller
    from .scenarios import full_load_limit

    e_max = full_load_limit(scenario) * (1.0 - ENGINE_RESERVE_MARGIN)
    cut = {"max_cut_fraction": tcu_cut_fraction()}
    return make_controller(kind, scenario, pedal, {**cut, **dict(overrides)}, max_engine_torque=e_max, **objects)


def _tcu_controller(kind: str, belief: ShiftScenario, pedal: float, duration: float, cell, base) -> object:
    """The controller planned for ``belief`` with the cell's fill time and handover applied; without a clutch torque
    sensor (:attr:`~bondshift.scenarios.ShiftScenario.clutch_torque_sensor`) reading the clutch torques from the
    shift's derived modes and the output-shaft torque (:func:`bondshift.torque_sensing.observed`), inside the
    estimator: with the capacities in true torque."""
    from .torque_sensing import observed

    settings: dict[str, object] = {"speed_time": float(duration), "t_start": T_START}
    objects = {}
    if base.get("trajectory") is not None:
        objects["trajectory"] = replace(base["trajectory"], handover_time=base["trajectory"].handover_time
                                        + cell.handover_offset_s)
    elif base.get("torque_time") is not None:
        settings["torque_time"] = base["torque_time"] + cell.handover_offset_s
    ctl = controller_for(kind, belief, pedal, settings, **objects)
    ctl.machine.settings = replace(ctl.machine.settings, fill_time=ctl.machine.settings.fill_time
                                   + cell.fill_offset_s)
    return ctl if belief.clutch_torque_sensor else observed(ctl, belief)


def controller_defaults(kind: str, scenario: ShiftScenario, duration: float) -> dict:
    """The settings of ``kind`` on ``scenario`` that the adaptation offsets: its planned path's settings
    (``trajectory``) or its torque-phase time (``torque_time``), whichever the controller has."""
    ctl = controller_for(kind, scenario, scenario.pedal, {"speed_time": float(duration), "t_start": T_START})
    traj = getattr(ctl, "trajectory", None)
    return {"trajectory": traj.settings if traj is not None else None,
            "torque_time": getattr(getattr(ctl, "s", None), "torque_time", None)}


class PedalDriver:
    """The driver's pedal over a shift, around the TCU stack: a step to ``pedal`` at ``time_s``, read by the TCU.

    Every sample the measurement the stack sees gets the pedal sensor's reading (signal
    ``"pedal"``, what :class:`~shift_control.estimation.EstimatingController` watches), and the
    command's pedal is the driver's: ``initial`` before ``time_s`` [s], ``pedal`` from it on (None:
    no change).  A change inside a shift is the disturbance a TCU must not learn from.
    """

    def __init__(self, inner, initial: float, time_s: float = math.inf, pedal: float | None = None):
        self.inner, self.initial, self.time_s, self.pedal = inner, float(initial), float(time_s), pedal

    def at(self, t: float) -> float:
        """The driver's pedal at ``t`` [s]."""
        return self.initial if self.pedal is None or t < self.time_s - 1e-9 else float(self.pedal)

    def __call__(self, meas):
        """One sample: the pedal read into the measurement and set in the command."""
        from simulator import Command, Measurement

        p = self.at(float(meas.time))
        cmd = self.inner(Measurement(meas.time, {**meas.signals, "pedal": p}, meas.locked))
        return Command({**cmd.inputs, "pedal": p}, cmd.capacity)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


def tcu_view(plant: ShiftScenario) -> ShiftScenario:
    """What the TCU's models know of ``plant``: the same shift and operating point without the variations."""
    return replace(plant, friction_scale=1.0, actuator_lag_scale=1.0, friction_spread=0.0, fill_volume_scale=1.0,
                   torque_estimate_scale=1.0, speed_noise_rpm=0.0, seed=0, noise_draw=0)


def tcu_shift(kind: str, plant: ShiftScenario, state: AdaptationState, duration: float, base: dict,
               noise_rpm: float, pedal_change: tuple[float, float] | None = None,
               pedal_sensor: bool = True) -> tuple[dict, object, str]:
    """One shift of the TCU stack on ``plant``, started from ``state`` (read, not updated: the caller learns from
    the observation); ``pedal_change`` = (time after the shift starts [s], pedal); ``base`` is
    :func:`controller_defaults` of the shift.

    Returns the metrics (with ``_run``, ``_estimator``, ``_lag``, ``_elements`` and ``_start``: the
    :class:`~shift_control.cell_prior.CellPrior` the shift started from), the observation and the cell key.

    Without ``pedal_sensor`` the TCU does not read the pedal: a disturbed shift is then caught by the
    outlier rule or not at all.
    """
    from .experiments import _extra_metrics, plan_for
    from .scenarios import SensedController

    told = plant.engine_torque * plant.torque_estimate_scale
    nominal_view = tcu_view(plant)
    key = cell_key(plant.from_gear, plant.to_gear, told, plant.engine_speed_rpm,  # the TCU's own signal
                   shift_type=nominal_view.shift_type.value)
    elements = shift_elements(nominal_view)
    start = state.start(key, elements)
    cell = start.cell
    full = _full_load(nominal_view)
    pedal = plant.pedal  # the driver's
    power_on = nominal_view.shift_type.power_on

    def belief(torque: float) -> ShiftScenario:
        # power-on: planned for the torque the TCU believes; power-off: the pedal is released, the plan the coast's
        return replace(nominal_view, engine_torque=min(max(float(torque), 1.0), full)) if power_on else nominal_view

    first = belief(told * cell.torque_bias)
    plan = plan_for(first)
    std = state.rules.cell_std(cell.shifts)
    est = FrictionTorqueEstimator(estimator_model(first, plan), prior=(cell.torque_bias, cell.friction_gain),
                                  prior_std=(max(std, 0.05), max(std, 0.05)),
                                  settings=EstimatorSettings(speed_noise=max(noise_rpm, 0.5) * math.pi / 30))
    ctl = EstimatingController(
        _tcu_controller(kind, first, pedal, duration, cell, base), est, other_gain=cell.offgoing_gain,
        output_speed=output_speed_signal(plant.params.gearbox),
        expected_kiss_s=DEFAULT_ACTUATOR.fill_time + DEFAULT_ACTUATOR.dead_time + plant.dt,
        factory=(lambda torque: _tcu_controller(kind, belief(torque), pedal, duration, cell, base)) if power_on
        else None, replan_time=T_START - plant.dt, pedal_signal="pedal" if pedal_sensor else None,
        max_cut_fraction=tcu_cut_fraction(), cut_sigmas=CUT_BELIEF_SIGMAS)
    # the TCU's pressure layer: requests compensated for the cell's learnt actuator time constant
    ctl = LagCompensatingController(ctl, ctl.on, (ctl.on, ctl.off), dt=plant.dt,
                                    model_time_constant=DEFAULT_ACTUATOR.time_constant,
                                    time_constant=cell.time_constant_s, limits=getattr(ctl.inner, "limit", {}))
    at, new_pedal = pedal_change if pedal_change is not None else (math.inf, None)
    # the sensors' errors inside, the driver (and the TCU's pedal sensor) outside: the scenario's own sensing off
    stack = PedalDriver(SensedController(ctl, plant, pedal), pedal, T_START + at, new_pedal)
    run = run_shift(replace(plant, torque_estimate_scale=1.0, speed_noise_rpm=0.0, clutch_torque_sensor=True), stack,
                    kind)
    m = dict(run.metrics)
    m.update(_extra_metrics(run, ctl.inner))
    inner = ctl.inner
    m["completed"] = all(final_swap(run))
    m["_run"], m["_estimator"] = run, est
    m["phase_timeouts"] = int(inner.machine.timeouts)
    act = HydraulicActuator(clutch=plant.params.gearbox.pack(plan.oncoming))  # the oncoming pack: k_T, limit
    m["_lag"] = ctl.identify(DEFAULT_ACTUATOR.dead_time, max_capacity=act.max_capacity,
                             max_step=act.k_torque * DEFAULT_ACTUATOR.rate_limit * plant.dt)
    m["pedal_moved"] = ctl.pedal_moved
    m["_elements"], m["_start"] = elements, start
    return m, ctl.observation(), key


def shift_elements(scenario: ShiftScenario) -> ShiftElements:
    """The clutches of ``scenario``'s shift from its gearbox's shift table, as the adaptation records them (the
    acting one: the speed phase's, :func:`~shift_control.phases.manipulated_clutch` of its type)."""
    from gearbox_models.shift_table import shift_elements_of_shift

    off, on, _ = shift_elements_of_shift(scenario.from_gear, scenario.to_gear, scenario.params.gearbox)
    return ShiftElements(on, off, manipulated_clutch(scenario.shift_type, on, off))


def _full_load(scenario: ShiftScenario) -> float:
    from .scenarios import _full_load as full

    return full(scenario.engine_speed_rpm, scenario.params)


ROW_KEYS = ("completed", "peak_jerk_mps3", "clutch_energy_J", "constraint_violations", "phase_timeouts",
            "speed_phase_s", "rms_jerk_mps3", "vdv_mps175")
"""Metrics of each shift in the document (the first four are the CLI's promise)."""


def _learnt(update: Mapping) -> str:
    """The table's "learnt" cell of one shift's update: yes, weakly (at a weight), partly (what was kept) or why it
    was rejected."""
    if not update.get("accepted"):
        return update.get("reason") or "-"
    kept = update.get("kept") or []
    if kept:
        return f"partly ({', '.join(kept)} kept)"
    weight = update.get("weight", 1.0)
    return f"weakly (weight {weight:.2f})" if weight < 1.0 else "yes"


def _accepted_mark(update: Mapping) -> str:
    """``y`` learnt, ``w`` weakly (the estimates at a weight below 1), ``p`` partly (the estimates kept), ``-``
    rejected."""
    if not update.get("accepted"):
        return "-"
    return "p" if update.get("kept") else ("w" if update.get("weight", 1.0) < 1.0 else "y")


def row_of(m: Mapping) -> dict:
    """The :data:`ROW_KEYS` of one shift's metrics, typed for the document."""
    return {k: (m[k] if k == "completed" else (int(m[k]) if k in ("constraint_violations", "phase_timeouts")
                                                 else float(m[k]))) for k in ROW_KEYS}


def run_sequence(kind: str = "mimo_mpc", variations: Mapping[str, float] | Sequence[str] = (), shifts: int = 10, *,
                 adapt: bool = True, shift: str = "3-4", scenario: ShiftScenario | None = None,
                 duration: float = 0.4, state: AdaptationState | None = None, nominal: dict | None = None,
                 keep_runs: bool = False, pedal_changes: Mapping[int, tuple[float, float]] | None = None,
                 pedal_sensor: bool = True) -> dict:
    """``shifts`` consecutive shifts of ``kind`` on the varied plant, learning between them when ``adapt``.

    ``scenario`` is the shift and operating point (:func:`shift_scenario`; default that of
    ``shift``); ``pedal_changes`` maps a shift's number (1-based) to ``(time_s, pedal)``: the
    driver moves the pedal to ``pedal`` ``time_s`` [s] after that shift starts (:class:`PedalDriver`);
    with ``pedal_sensor`` the TCU reads the pedal and never learns from a shift in which it moved.

    Returns
    -------
    dict
        ``controller``, ``shift``, ``type``, ``engine_speed_rpm``, ``engine_torque`` (the operating
        point), ``variations``, ``adapt``, ``nominal`` (:data:`ROW_KEYS` of the
        same stack on the nominal plant), ``shifts`` (per shift: :data:`ROW_KEYS`, ``friction_scale``
        of the plant, ``estimate`` (``torque_bias``, ``friction_gain`` at the end of the shift),
        ``update`` (``accepted``, ``reason``), ``cell`` (the learnt values after it)), ``state`` (the
        :class:`~shift_control.adaptation.AdaptationState`, not JSON) and ``wall_time_s``.

    Raises
    ------
    AdaptError
        For a bad variation, shift or count.
    """
    t0 = time.perf_counter()
    var = parse_variations(variations)
    if isinstance(shifts, bool) or not isinstance(shifts, int) or not 1 <= shifts <= 200:
        raise AdaptError(f"--shifts must be an integer in [1, 200], found {shifts!r}")
    base_scenario = scenario if scenario is not None else shift_scenario(shift)
    changes = dict(pedal_changes or {})
    for n, change in changes.items():
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= shifts:
            raise AdaptError(f"pedal change of shift {n!r}: the shifts are numbered 1..{shifts}")
        if not (len(change) == 2 and 0.0 <= change[0] and 0.0 <= change[1] <= 1.0):
            raise AdaptError(f"pedal change of shift {n}: expected (time_s >= 0, pedal in 0..1), found {change!r}")
    gearbox = base_scenario.params.gearbox.name
    state = state if state is not None else AdaptationState(gearbox=gearbox)
    if state.gearbox != gearbox:
        raise AdaptError(f"adaptation state of gearbox {state.gearbox!r} for a shift of {gearbox!r}")
    base = controller_defaults(kind, base_scenario, duration)
    noise = var.get("speed_noise", 0.0)
    if nominal is None:  # the same stack (and sensors) on the nominal plant
        sensing = {"clutch_torque_sensor": bool(var["clutch_torque_sensor"])} if "clutch_torque_sensor" in var else {}
        m, _, _ = tcu_shift(kind, replace(base_scenario, **sensing), AdaptationState(gearbox=gearbox), duration, base,
                            0.0)
        nominal = row_of(m)
    rows = []
    for i in range(shifts):
        plant = plant_for(base_scenario, var, i, shifts)
        m, obs, key = tcu_shift(kind, plant, state if adapt else AdaptationState(gearbox=gearbox), duration, base,
                                 noise, changes.get(i + 1), pedal_sensor)
        row = row_of(m)
        start = m["_start"]
        row.update(index=i + 1, friction_scale=plant.friction_scale, cell_key=key,
                   start={"learnt": start.learnt, "from": dict(start.sources)},
                   estimate={"torque_bias": obs.torque_bias, "friction_gain": obs.friction_gain,
                             "fill_delay_s": obs.fill_delay_s, "flare_rpm": obs.flare_rpm,
                             "time_constant_s": m["_lag"].time_constant_s if m["_lag"].identified else None,
                             "disturbed": obs.disturbed,
                             "pedal_moved": m["pedal_moved"]})
        if adapt:
            rep = state.update(key, obs, m["_lag"], m["_elements"])
            row["update"] = {"accepted": rep.accepted, "reason": rep.reason, "kept": list(rep.kept),
                             "weight": rep.weight}
            row["cell"] = {k: v for k, v in vars(rep.after).items()}
        if keep_runs:
            row["_run"], row["_estimator"] = m["_run"], m["_estimator"]
        rows.append(row)
    return {"controller": kind, "shift": f"{base_scenario.from_gear}-{base_scenario.to_gear}",
            "type": base_scenario.shift_type.value, "engine_speed_rpm": base_scenario.engine_speed_rpm,
            "engine_torque": base_scenario.engine_torque, "variations": var, "adapt": bool(adapt),
            "nominal": nominal, "shifts": rows, "state": state, "wall_time_s": time.perf_counter() - t0}


def document(result: Mapping) -> dict:
    """The JSON document of :func:`run_sequence` (without the state object and the runs)."""
    doc = {k: v for k, v in result.items() if k != "state"}
    doc["shifts"] = [{k: v for k, v in r.items() if not k.startswith("_")} for r in result["shifts"]]
    return doc


def start_line(row: Mapping) -> str:
    """One line saying which learnt cells a shift's new cell started from (``row`` of :func:`run_sequence`)."""
    by: dict[str, list[str]] = {}
    for quantity, source in row["start"]["from"].items():
        by.setdefault(source, []).append(quantity)
    parts = "; ".join(f"{', '.join(q)} from {source}" for source, q in by.items())
    return f"shift {row['index']} starts its new cell {row['cell_key']} from what the learnt cells know: {parts}"


def run_command(shift: str, kind: str, vary: Sequence[str], shifts: int, adapt: bool, state_path: str | None,
                as_json: bool, *, shift_type: str | None = None, speed: float | None = None,
                torque: float | None = None, pedal: float | None = None, gearbox: str = "") -> str:
    """What ``bondshift adapt`` prints (the state file loaded before and written after, when given).

    ``shift_type``, ``speed``, ``torque``, ``pedal`` and ``gearbox`` choose the shift's operating
    point (:func:`shift_scenario`).
    """
    import json
    from pathlib import Path

    from shift_control.registry import UnsupportedShiftError, check_supported

    if kind not in ADAPTING_CONTROLLERS:
        raise AdaptError(f"-c {kind}: adaptation runs the closed loops {', '.join(ADAPTING_CONTROLLERS[:-1])} and "
                         f"{ADAPTING_CONTROLLERS[-1]}")
    scenario = shift_scenario(shift, shift_type, speed=speed, torque=torque, pedal=pedal, gearbox=gearbox)
    try:
        check_supported(kind, scenario.shift_type, f"{scenario.from_gear}->{scenario.to_gear}")
    except UnsupportedShiftError as exc:
        raise AdaptError(f"-c {kind}: {exc}") from None
    gearbox_name = scenario.params.gearbox.name
    state = None
    if state_path is not None and Path(state_path).exists():
        state = load_state(state_path, gearbox=gearbox_name, rules=AdaptationRules())
    result = run_sequence(kind, vary, shifts, adapt=adapt, scenario=scenario, state=state)
    if state_path is not None and adapt:
        result["state"].save(state_path)
    if as_json:
        return json.dumps(document(result), indent=2, allow_nan=False)
    nom = result["nominal"]
    lines = [f"{kind} {result['shift']} {result['type']} at {result['engine_speed_rpm']:g} rpm / "
             f"{result['engine_torque']:.1f} N m, variations {result['variations'] or 'none'}, "
             f"adaptation {'on' if adapt else 'off'}; "
             f"nominal: peak jerk {nom['peak_jerk_mps3']:.2f} m/s^3, clutch energy {nom['clutch_energy_J']:.0f} J",
             " #  done  jerk pk  jerk/nom  E_cl [J]  E/nom  viol  timeouts  beta^   mu^   learnt"]
    lines[1:1] = [start_line(r) for r in result["shifts"] if r["start"]["from"]]
    for r in result["shifts"]:
        upd = r.get("update", {})
        lines.append(f"{r['index']:2d}  {'yes' if r['completed'] else 'no ':>4}  {r['peak_jerk_mps3']:7.2f}  "
                     f"{r['peak_jerk_mps3'] / nom['peak_jerk_mps3']:8.2f}  {r['clutch_energy_J']:8.0f}  "
                     f"{r['clutch_energy_J'] / nom['clutch_energy_J']:5.2f}  {r['constraint_violations']:4d}  "
                     f"{r['phase_timeouts']:8d}  {r['estimate']['torque_bias']:5.3f}  "
                     f"{r['estimate']['friction_gain']:5.3f}  "
                     f"{_learnt(upd)}")
    if state_path is not None and adapt:
        lines.append(f"adaptation state written to {state_path}")
    return "\n".join(lines)


# ============================================================================== the experiment
EXPERIMENT_VARIATIONS: Mapping[str, Mapping[str, float]] = {
    "friction -20 %": {"friction": 0.8},
    "friction +20 %": {"friction": 1.2},
    "pack spread +-20 %": {"friction_spread": 0.2, "seed": 3},
    "friction drift -20 %": {"friction_drift": -0.2},
    "actuator lag x2": {"actuator_lag": 2.0},
    "fill volume +20 %": {"fill_volume": 1.2},
    "fill volume -20 %": {"fill_volume": 0.8},
    "T_e estimate -20 %": {"torque_estimate": 0.8},
    "T_e estimate +20 %": {"torque_estimate": 1.2},
    "friction -20 %, T_e +20 % (CLI)": {"friction": 0.8, "torque_estimate": 1.2},
}
"""The cases of the experiment; each also runs with the speed-sensor noise :data:`REAL_SENSOR_NOISE_RPM`."""


TYPE_SHIFTS: Sequence[tuple[str, str]] = (("3-4", "POUS"), ("4-5", "PFUS"), ("4-3", "PODS"), ("3-2", "PFDS"))
"""The second table's shifts, one per type, each at its type's operating point (:func:`shift_scenario`)."""

TYPE_VARIATIONS: Mapping[str, Mapping[str, float]] = {
    "friction -20 %": {"friction": 0.8},
    "friction +20 %": {"friction": 1.2},
    "fill volume -20 %": {"fill_volume": 0.8},
    "T_e estimate +20 %": {"torque_estimate": 1.2},
}
"""The variations of the second table (four of :data:`EXPERIMENT_VARIATIONS`, to keep the run a few minutes)."""


def experiment(shifts: int = 10, controllers: Sequence[str] = ("mimo_mpc", "pid"),
               cases: Mapping[str, Mapping[str, float]] = EXPERIMENT_VARIATIONS, noise: float = REAL_SENSOR_NOISE_RPM,
               progress=None, scenario: ShiftScenario | None = None, label: str = "") -> list[dict]:
    """Every case x controller x adaptation on/off (:func:`run_sequence`), with sensor noise; the rows.

    ``scenario`` is the shift (default the 3 -> 4 POUS); ``label`` is put before each case's name.
    """
    rows = []
    nominal = {}
    for name, var in cases.items():
        v = {**var, "speed_noise": noise} if noise else dict(var)
        for kind in controllers:
            for adapt in (True, False):
                r = run_sequence(kind, v, shifts, adapt=adapt, nominal=nominal.get(kind), scenario=scenario)
                nominal[kind] = r["nominal"]
                r["case"] = f"{label}{name}"
                rows.append(r)
                if progress:
                    progress(f"{label}{name} {kind} adapt={adapt}: {r['wall_time_s']:.1f} s")
    return rows


def type_experiment(shifts: int = 5, controllers: Sequence[str] = ("mimo_mpc", "pid"),
                    cases: Sequence[tuple[str, str]] = TYPE_SHIFTS,
                    variations: Mapping[str, Mapping[str, float]] = TYPE_VARIATIONS,
                    noise: float = REAL_SENSOR_NOISE_RPM, progress=None) -> list[dict]:
    """The second table: :func:`experiment` on one shift of each type (``cases``: ``(FROM-TO, type)``)."""
    rows = []
    for shift, kind in cases:
        sc = shift_scenario(shift, kind)
        rows += experiment(shifts, controllers, variations, noise, progress, scenario=sc,
                           label=f"{shift} {sc.shift_type.value}: ")
    return rows


def summary(rows: Sequence[Mapping], *, markdown: bool = False, after: int = 5) -> str:
    """Per case and controller: first-shift and shift-``after`` peak jerk over nominal and the PID, heat, targets."""
    by = {(r["case"], r["controller"], r["adapt"]): r for r in rows}
    head = ["case", "controller", "adapt", "jerk 1st/nom", f"jerk {after}th/nom", f"best of 1..{after}/nom",
            f"jerk {after}th/PID", f"E {after}th/nom", "max E/nom", "viol", "timeouts", "done", "targets"]
    body = []
    for (case, kind, adapt), r in by.items():
        nom, s = r["nominal"], r["shifts"]
        j = [x["peak_jerk_mps3"] / nom["peak_jerk_mps3"] for x in s]
        e = [x["clutch_energy_J"] / nom["clutch_energy_J"] for x in s]
        k = min(after, len(s)) - 1
        pid = by.get((case, "pid", adapt))
        vs_pid = s[k]["peak_jerk_mps3"] / pid["shifts"][k]["peak_jerk_mps3"] if pid and kind != "pid" else math.nan
        viol = sum(x["constraint_violations"] for x in s)
        tout = sum(x["phase_timeouts"] for x in s)
        done = all(x["completed"] for x in s)
        ok = (j[0] <= 2.0 and j[k] <= 1.3 and (kind == "pid" or vs_pid <= 0.8) and max(e[k:]) <= 1.1
              and viol == 0 and tout == 0 and done)
        body.append([case, kind, "on" if adapt else "off", f"{j[0]:.2f}", f"{j[k]:.2f}", f"{min(j[:k + 1]):.2f}",
                     "-" if math.isnan(vs_pid) else f"{vs_pid:.2f}", f"{e[k]:.2f}", f"{max(e):.2f}", str(viol),
                     str(tout), "yes" if done else "no", "met" if ok else "missed"])
    return text_table(head, body, markdown=markdown, align="right")


def learning_figure(rows: Sequence[Mapping], path, cases: Sequence[str] | None = None):
    """Peak jerk and clutch heat per shift over nominal, adaptation on (solid) and off (dashed), per case."""
    import matplotlib
    from matplotlib.figure import Figure

    cases = list(dict.fromkeys(r["case"] for r in rows)) if cases is None else list(cases)
    fig = Figure(figsize=(10, 7))
    axes = fig.subplots(2, 1, sharex=True)
    colors = matplotlib.colormaps["tab10"].colors
    for ci, case in enumerate(cases):
        for r in rows:
            if r["case"] != case or r["controller"] != "mimo_mpc":
                continue
            n = [x["index"] for x in r["shifts"]]
            style = "-" if r["adapt"] else ":"
            label = case if r["adapt"] else None
            axes[0].plot(n, [x["peak_jerk_mps3"] / r["nominal"]["peak_jerk_mps3"] for x in r["shifts"]], style,
                         color=colors[ci % 10], marker="o" if r["adapt"] else None, ms=3, label=label)
            axes[1].plot(n, [x["clutch_energy_J"] / r["nominal"]["clutch_energy_J"] for x in r["shifts"]], style,
                         color=colors[ci % 10], marker="o" if r["adapt"] else None, ms=3)
    axes[0].axhline(1.3, color="k", lw=0.8, ls="--")
    axes[0].axhline(2.0, color="k", lw=0.8, ls="-.")
    axes[1].axhline(1.1, color="k", lw=0.8, ls="--")
    axes[0].set_ylabel("peak jerk / nominal [-]")
    axes[1].set_ylabel("clutch heat / nominal [-]")
    axes[1].set_xlabel("shift in the sequence")
    axes[0].set_title("MIMO MPC, 3->4 POUS: adaptation on (solid) and off (dotted); targets dashed")
    axes[0].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.0))
    fig.tight_layout()
    with atomic_output(path) as tmp:  # a temporary file, renamed into place when complete
        fig.savefig(tmp, dpi=110)
    return path


def convergence_figure(path, variations: Mapping[str, float] | None = None):
    """The online estimates over one shift (first shift, no prior knowledge) against the truth."""
    import numpy as np
    from matplotlib.figure import Figure

    var = dict(variations or {"friction": 0.8, "torque_estimate": 1.2, "speed_noise": REAL_SENSOR_NOISE_RPM})
    r = run_sequence("mimo_mpc", var, 1, adapt=False, keep_runs=True)
    tr = r["shifts"][0]["_estimator"].trace()
    run = r["shifts"][0]["_run"]
    fig = Figure(figsize=(8, 4))
    ax = fig.subplots()
    for name, truth, c in (("beta", 1.0 / var.get("torque_estimate", 1.0), "C0"),
                           ("mu", var.get("friction", 1.0), "C1")):
        ax.plot(tr["time"], tr[name], "o-", color=c, ms=3, label=f"{name} estimate")
        ax.fill_between(tr["time"], tr[name] - 2 * tr[f"std_{name}"], tr[name] + 2 * tr[f"std_{name}"], color=c,
                        alpha=0.15)
        ax.axhline(truth, color=c, ls="--", lw=0.8, label=f"{name} true")
    for ph in run.results.phases:
        ax.axvspan(ph.start, ph.end, color="0.9" if ph.name in ("PREP", "SPEED") else "0.97", zorder=0)
        ax.text(0.5 * (ph.start + ph.end), 0.62, ph.name, ha="center", fontsize=7)
    ax.set_xlim(0, float(np.max(tr["time"])) + 0.1)
    ax.set_ylim(0.6, 1.3)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("gain [-]")
    ax.set_title("Online estimation in the first shift: mu -20 %, T_e estimate +20 %, 2 rpm noise (2 sigma band)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_output(path) as tmp:  # a temporary file, renamed into place when complete
        fig.savefig(tmp, dpi=110)
    return path


def _per_gearbox(experiment, summary_of, title: str, column: str, markdown: bool, progress) -> dict[str, list]:
    """Print ``experiment``'s table (``summary_of``) on each gearbox, then each row's jerk over nominal per shift
    (``column``: the row's field after its variation and controller); returns the rows per gearbox."""
    out = {}
    for gearbox in ("", "zf-8hp70"):
        results = out[gearbox] = experiment(gearbox=gearbox, progress=progress)
        print(f"\n{gearbox or 'seven-speed'}: {title}")
        print(summary_of(results, markdown=markdown))
        for r in results:
            print(f"{r['variation']}, {r['controller']}, {r[column]}: jerk/nom "
                  + " ".join(f"{x['shift']}:{x['ratio']:.2f}" for x in r["shifts"]))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m bondshift.adapt [--markdown] [--shifts N] [--figure PATH] [--types | --transfer | --learn-drive]``:
    experiment 5."""
    import argparse
    import datetime
    import sys

    from .experiments import machine_note

    ap = argparse.ArgumentParser(prog="python -m bondshift.adapt", description=main.__doc__)
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--shifts", type=int, default=None, help="shifts per sequence (10; with --types 5)")
    ap.add_argument("--figure", default="docs/img/adapt_learning.png")
    ap.add_argument("--convergence", default="docs/img/adapt_convergence.png")
    ap.add_argument("--types", action="store_true", help="the second table only: one shift of each type "
                    "(TYPE_SHIFTS x TYPE_VARIATIONS, 5 shifts)")
    ap.add_argument("--transfer", action="store_true", help="experiment 5c only: the first shift of a cell after "
                    "other cells learnt its packs, and a car's first drives (bondshift.adapt_transfer)")
    ap.add_argument("--learn-drive", action="store_true", help="experiment 5d only: the road after a learning drive "
                    "(both gearboxes) and the 3 -> 4 sequences started from one (bondshift.learn_drive)")
    ap.add_argument("--road-figure", default="docs/img/learn_drive_road.png", help="with --learn-drive: the road's "
                    "figure (bondshift.learn_drive.road_figure; empty: none)")
    ap.add_argument("--no-clutch-torque-sensor", action="store_true", help="the 3 -> 4 table with a TCU that observes "
                    "the clutch torques (clutch_torque_sensor=0 in every case; experiment 6c); no figures")
    args = ap.parse_args(argv)
    print(f"{datetime.date.today().isoformat()}, {machine_note()}")
    t0 = time.perf_counter()
    say = lambda m: print(m, file=sys.stderr)  # noqa: E731
    if args.transfer:
        from .adapt_transfer import drive_experiment, drive_summary, transfer_experiment, transfer_summary

        rows = transfer_experiment(progress=say)
        print(transfer_summary(rows, markdown=args.markdown))
        for r in rows:
            print(f"{r['case']}, {r['variation']}, {r['controller']}: own jerk/nom "
                  + " ".join(f"{x['peak_jerk_mps3'] / r['nominal']['peak_jerk_mps3']:.2f}" for x in r["own"]))
        _per_gearbox(drive_experiment, drive_summary, "a car's first drives (drive_shifts, 2 rounds)", "mode",
                     args.markdown, say)
        print(f"wall {time.perf_counter() - t0:.0f} s; {machine_note()}")
        return 0
    if args.learn_drive:
        from .learn_drive import road_experiment, road_figure, road_summary, sequence_experiment

        road = _per_gearbox(road_experiment, road_summary, "one round of the road, fresh and after a learning drive",
                            "start", args.markdown, say)
        if args.road_figure:
            print("wrote", road_figure(road, args.road_figure))
        rows = sequence_experiment(args.shifts or 10, progress=say)
        print("\nthe 3 -> 4 sequences of experiment 5, each after a learning drive on its plant")
        print(summary(rows, markdown=args.markdown))
        print(f"wall {time.perf_counter() - t0:.0f} s; {machine_note()}")
        return 0
    if args.types:
        rows = type_experiment(args.shifts or 5, progress=say)
        print(summary(rows, markdown=args.markdown))
        for r in rows:
            print(f"{r['case']} {r['controller']} adapt={r['adapt']}: jerk/nom "
                  + " ".join(f"{x['peak_jerk_mps3'] / r['nominal']['peak_jerk_mps3']:.2f}" for x in r["shifts"])
                  + "; accepted " + "".join(_accepted_mark(x.get("update", {})) for x in r["shifts"])
                  + "; mu^ " + " ".join(f"{x['estimate']['friction_gain']:.3f}" for x in r["shifts"]))
        print("nominal:", {(r["shift"], r["type"], r["controller"]): {k: r["nominal"][k] for k in ROW_KEYS[:3]}
                           for r in rows})
        print(f"wall {time.perf_counter() - t0:.0f} s; {machine_note()}")
        return 0
    cases = EXPERIMENT_VARIATIONS
    if args.no_clutch_torque_sensor:
        cases = {k: {**v, "clutch_torque_sensor": 0.0} for k, v in cases.items()}
        args.figure = args.convergence = ""
    rows = experiment(args.shifts or 10, cases=cases, progress=say)
    print(summary(rows, markdown=args.markdown))
    for r in rows:
        if r["controller"] == "mimo_mpc" or r["adapt"]:
            print(f"{r['case']} {r['controller']} adapt={r['adapt']}: jerk/nom "
                  + " ".join(f"{x['peak_jerk_mps3'] / r['nominal']['peak_jerk_mps3']:.2f}" for x in r["shifts"])
                  + "; E/nom " + " ".join(f"{x['clutch_energy_J'] / r['nominal']['clutch_energy_J']:.2f}"
                                          for x in r["shifts"]))
    print("nominal:", {k: r["nominal"] for k, r in {r["controller"]: r for r in rows}.items()})
    if args.figure:
        print("wrote", learning_figure(rows, args.figure))
    if args.convergence:
        print("wrote", convergence_figure(args.convergence))
    print(f"wall {time.perf_counter() - t0:.0f} s; {machine_note()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
