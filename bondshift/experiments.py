"""Experiments of issue 6: the 3 -> 4 power-on upshift under ramps, PID, MPC and MIMO MPC.

Experiment 2, :func:`head_to_head`: every controller on :class:`~bondshift.scenarios.ShiftScenario`
at the same target speed-phase durations (0.3, 0.4, 0.5 s), with the metrics of
:func:`simulator.metrics.compute_metrics` plus constraint violations, solver failures and
step times; :func:`format_table` prints the rows and the MPC-vs-PID ratios.

Experiment 1, :func:`thesis_reproduction`: the thesis' MPC horizons (``Np`` 10, ``Nc`` 3)
and weights on the same shift.  :func:`robustness`: the nominal tunings on plants with
another friction law.  :func:`tune_all`: the tuning behind the controllers' defaults (the
cost :func:`shift_cost`, the same plant and budget for PID and MPC).  Run
``python -m bondshift.experiments [--tune] [--markdown]``; results in ``docs/experiments.md``.

The controllers are built by :func:`make_controller` from the scenario: the shift plan
(:func:`shift_control.strategy.plan_shift`) at the operating point, the pedal of the
operating point, the capacity limits of the clutch packs.  The closed-loop ones are
:class:`shift_control.closed_loop.ShiftController` with a PID, MPC or MIMO MPC speed phase;
the ramp baseline is :func:`bondshift.scenarios.ramp_controller` with its ``t_speed`` set
to the target duration.

Metrics added to those of :func:`~bondshift.scenarios.run_shift`
----------------------------------------------------------------
``constraint_violations``
    Samples of the shift window (PREP .. REINST) at which a clutch capacity is outside
    :math:`[0, T_{max}]` of its pack, the engine torque intervention cuts more than
    :math:`c_{max} T_{in}`, the engine torque is above the full-load torque at its present
    speed (the signal ``tau_engine_full_load``; the drag and the full load move with the
    engine speed during a shift), or the engine
    (input) speed flares more than :data:`FLARE_RPM` above its value at the start of the speed phase.
``solver_failures``, ``step_time_median_us``, ``step_time_p99_us``
    From the controller (:meth:`shift_control.closed_loop.ShiftController.stats`); the
    ramp has no speed-phase law (NaN step times, 0 failures).
``vdv_shift_mps175``
    The VDV of the *change* of the vehicle acceleration from its value at t = 0.  Since the
    simulator's ``vdv_mps175`` starts the Wd filter in steady state
    (:func:`simulator.metrics.frequency_weighted`, ``steady_start``) the two are the same
    (Wd has no gain at DC); kept as the check of that.  Before, the filter started at rest and
    its start-up transient (Wd's 0.4 Hz high-pass on the initial 2.2 m/s^2) dominated
    ``vdv_mps175`` for every controller alike.
``peak_jerk_after_torque_phase_mps3``
    Peak filtered jerk in SPEED and REINST only -- the part of the shift where the
    controllers differ (the phases before are shared).
``speed_tracking_rms_rads``
    RMS of (profile - measured oncoming slip) over the speed phase, times the input speed
    per unit slip [rad/s] (closed-loop controllers only).

A kick-down's ``torque_response_s`` (what the driver who pressed the pedal waits for) comes with the
metrics of :func:`~bondshift.scenarios.run_shift`.
"""

from __future__ import annotations

import dataclasses
import math
import platform
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from controllers.pid import PIDGains
from gearbox_models.vehicle_parameters import rpm
from shift_control.mpc_tuning import MPCTuning
from shift_control.phases import ShiftType
from shift_control.pid_shift import PIDShiftSettings
from shift_control.registry import label
from shift_control.strategy import plan_shift
from shift_control.trajectory import TrajectorySettings
from shift_control.tuning import CostScales, shift_cost
from shift_control.tunings import MIMO_TRAJECTORY, TRAJECTORY_PID_GAINS

from .scenarios import (
    ShiftRun,
    ShiftScenario,
    build_plant,
    final_swap,
    gear_numbers,
    initial_state,
    run_shift,
)

__all__ = [
    "BASE_TUNING",
    "CONTROLLERS",
    "FLARE_RPM",
    "MIMO_BOUNDS",
    "MPC_BOUNDS",
    "NOMINAL",
    "PROJECT_COST",
    "RATIO_KEYS",
    "ROW_KEYS",
    "THESIS_WEIGHTS",
    "TUNING_DURATIONS",
    "CostScales",
    "ExperimentError",
    "MPCTuningResult",
    "TuningReport",
    "calibrate_landing",
    "cost_target",
    "evaluate",
    "format_table",
    "head_to_head",
    "machine_note",
    "main",
    "make_controller",
    "output_acceleration",
    "plan_for",
    "ratios",
    "robustness",
    "shift_cost",
    "thesis_reproduction",
    "thesis_tuning",
    "tune_all",
    "tune_mpc_weights",
    "tune_pid_gains",
    "tuning_cost",
]

NOMINAL = ShiftScenario()
"""The nominal scenario: the thesis' 3 -> 4 power-on upshift at 2500 rpm and 250 N m."""

BASE_TUNING = MPCTuning()
"""The fields :func:`tune_mpc_weights` does not tune come from here."""

CONTROLLERS = ("ramp", "pid", "mpc", "mimo_mpc", "pid_trajectory")
"""The controllers of the head to head (registry ids, :mod:`shift_control.registry`), in table order; their
display labels are :func:`shift_control.registry.label` (``"mimo_mpc"``).  ``"pid_trajectory"`` is the
MIMO MPC's planned trajectory with PID feedback on the engine torque instead of the MPC
(:class:`shift_control.speed_laws.TrajectoryPIDLaw`): what the plan alone is worth."""

PROJECT_COST = CostScales()
"""The project's cost scales (:class:`shift_control.tuning.CostScales`: 5 m/s^3, 3.5 kJ, 5 rad/s, 20 %)."""

FLARE_RPM = 30.0
"""Input-speed flare above the speed-phase start that counts as a constraint violation [rpm]."""

MAX_CUT_FRACTION = PIDShiftSettings().max_cut_fraction


class ExperimentError(ValueError):
    """An experiment asked for something it cannot run (unknown controller, bad duration)."""


# ============================================================================== set-up
def output_acceleration(scenario: ShiftScenario) -> float:
    """Expected gearbox output-shaft acceleration in the new gear [rad/s^2].

    The new gear's static output torque against the road load at the operating point,
    over the vehicle's mass plus the wheels' inertia:
    :math:`\\dot\\omega_{out} = \\frac{i_{fd}}{r_w}\\,
    \\frac{T_{in} i_{new} i_{fd}/r_w - m g c_{rr} - \\tfrac12\\rho C_d A v^2 - m g \\sin\\alpha}{m + J_w/r_w^2}`.
    """
    p = scenario.params
    w_e = rpm(scenario.engine_speed_rpm)
    i_old, i_new = gear_numbers(scenario.from_gear, p)[0], gear_numbers(scenario.to_gear, p)[0]
    v = w_e / (i_old * p.final_drive_ratio) * p.wheel_radius
    drive = scenario.engine_torque * i_new * p.final_drive_ratio / p.wheel_radius
    road = (p.vehicle_mass * p.gravity * (p.rolling_resistance * math.tanh(v / p.rolling_speed_epsilon)
                                          + math.sin(scenario.grade))
            + 0.5 * p.air_density * p.drag_area * v * v)
    a = (drive - road) / (p.vehicle_mass + p.wheel_inertia / p.wheel_radius**2)
    return a * p.final_drive_ratio / p.wheel_radius


def plan_for(scenario: ShiftScenario):
    """The :class:`~shift_control.strategy.ShiftPlan` of the scenario's shift at its operating point."""
    p = scenario.params
    w_out = rpm(scenario.engine_speed_rpm) / gear_numbers(scenario.from_gear, p)[0]
    return plan_shift(scenario.from_gear, scenario.to_gear, scenario.engine_torque, w_out, params=p.gearbox,
                      external_input_inertia=p.engine_pump_inertia + p.turbine_inertia,
                      output_acceleration=output_acceleration(scenario))


def make_controller(kind: str, scenario: ShiftScenario = NOMINAL, duration: float = 0.4, *,
                    gains: PIDGains | None = None, tuning: MPCTuning | None = None,
                    settings: PIDShiftSettings | None = None, solver: str = "auto",
                    trajectory: TrajectorySettings | bool | None = None, tuning_name: str | None = None,
                    overrides: Mapping[str, float] | None = None):
    """A controller of the head to head for ``scenario`` with target speed-phase duration ``duration`` [s].

    :func:`bondshift.compare.make_controller` (the one entry point, over
    :mod:`shift_control.registry`) with the target duration set: the ramp's ``t_speed``, the
    closed loops' ``speed_time``.

    Parameters
    ----------
    kind
        A registry id (:data:`CONTROLLERS`: ``"ramp"``, ``"pid"``, ``"mpc"``, ``"mimo_mpc"``,
        ``"pid_trajectory"``).
    gains, tuning, settings
        Replace the default tuning's objects (:func:`shift_control.tunings.default_tuning`);
        ``settings`` gets ``speed_time = duration``.
    trajectory
        ``mimo_mpc`` and ``pid_trajectory``: the planned output-torque path
        (:class:`shift_control.trajectory.TrajectorySettings`, default the tuning's);
        ``False`` for the speed-phase-only MIMO MPC (the shared handover ramps, engine cut
        within ``[0, c_max T_in]``, its ``speed-phase`` tuning).
    tuning_name
        Start from this named tuning of ``kind`` (e.g. ``"comfort"``).
    overrides
        Flat settings over the tuning's (and over ``settings``), e.g. ``{"torque_use": 0.8}``;
        not for the ramp.

    Raises
    ------
    ExperimentError
        For an unknown kind, a non-positive duration or overrides for the ramp.
    """
    from .compare import make_controller as make

    if kind not in CONTROLLERS:
        raise ExperimentError(f"unknown controller {kind!r}; controllers are {list(CONTROLLERS)}")
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not duration > 0:
        raise ExperimentError(f"target speed-phase duration must be a positive number [s], found {duration!r}")
    plant = build_plant(scenario.friction, scenario.params)
    _, pedal = initial_state(plant, scenario)
    if kind == "ramp":
        if overrides:
            raise ExperimentError(f"the ramp takes no settings overrides, found {sorted(overrides)}")
        return make("ramp", scenario, pedal, {"t_speed": float(duration)})
    objects = {"gains": gains, "tuning": tuning, "trajectory": None if trajectory is True else trajectory}
    # a settings object: its fields as flat settings over the tuning's
    flat = {"speed_time": float(duration)} if settings is None else dataclasses.asdict(
        replace(settings, speed_time=float(duration)))
    return make(kind, scenario, pedal, {**flat, **(overrides or {})}, tuning_name=tuning_name, **objects)


# ============================================================================== evaluation
def _speed_phase(run: ShiftRun) -> tuple[float, float] | None:
    for ph in run.results.phases:
        if ph.name == "SPEED":
            return ph.start, ph.end
    return None


def _extra_metrics(run: ShiftRun, controller) -> dict:
    """The metrics this module adds (see the module docstring)."""
    from simulator.metrics import compute_metrics, jerk, peak_abs, vdv

    res = run.results
    packs = run.scenario.params.gearbox.packs
    bounds = {f"cap_{e}": (0.0, pack.max_dynamic_torque) for e, pack in packs.items() if f"cap_{e}" in res.signals}
    # the engine may be cut by at most c_max of the torque it gives at that sample, before the cut (not at all
    # when it drags), and raised up to its full-load torque at its present speed (the driver's demand, the drag
    # and the full load move with the engine's speed in the shift)
    bounds["tau_int"] = (None, MAX_CUT_FRACTION * np.maximum(res["tau_engine"] + res["tau_int"], 0.0))
    bounds["tau_engine"] = (None, "tau_engine_full_load")
    m = compute_metrics(res, vehicle_acceleration="a_vehicle", output_torque="tau_shaft",
                        clutch_elements=tuple(run.metrics["clutch_energy_by_element_J"]), bounds=bounds).as_dict()
    out = {"constraint_violations": m["constraint_violations"]}
    sp = _speed_phase(run)
    t = res.time
    if sp is not None:
        w = res["w_turbine_rpm"]
        k0 = int(np.searchsorted(t, sp[0]))
        window = (t >= sp[0]) & (t <= max(ph.end for ph in res.phases))
        if run.scenario.upshift:
            top = w[k0] + FLARE_RPM
        else:  # a downshift raises the input by design: a flare is what rises above the new gear's speed
            top = res.metadata["gear_ratios"][run.scenario.to_gear] * res["w_output_rpm"] + FLARE_RPM
        out["flare_samples"] = int(np.count_nonzero(window & (w > top)))
        out["constraint_violations"] += out["flare_samples"]
    phases = res.phases
    window = (min(ph.start for ph in phases), max(ph.end for ph in phases)) if phases else None
    a = res["a_vehicle"]
    out["vdv_shift_mps175"] = vdv(t, a - a[0], window=window)
    tj, j = jerk(t, a)
    late = [ph for ph in phases if ph.name in ("SPEED", "REINST")]
    out["peak_jerk_after_torque_phase_mps3"] = (peak_abs(tj, j, (min(ph.start for ph in late),
                                                                 max(ph.end for ph in late)))
                                                if late else math.nan)
    stats = controller.stats() if hasattr(controller, "stats") else {}
    out["solver_failures"] = int(stats.get("solver_failures", 0))
    for k in ("step_time_median_us", "step_time_p99_us", "law_time_median_us", "law_time_p99_us"):
        out[k] = float(stats.get(k, math.nan))
    out["phase_timeouts"] = int(stats.get("phase_timeouts", 0))
    out["landing_replans"] = int(stats.get("landing_replans", 0))  # an overdue POUS landing re-planned (speed_laws)
    trace = getattr(controller, "trace", None)
    out["speed_tracking_rms_rads"] = _tracking_rms(controller) if trace else math.nan
    return out


def _tracking_rms(controller) -> float:
    """RMS tracking error over the speed phase [rad/s]: profile minus measured oncoming slip, times ``G``.

    ``G`` (input speed per unit slip) turns the slip error into input-speed units.  The
    speed-phase PID is ``controller.law.pid`` (the shared-phase controllers; the MPCs' shadow
    PID holds their profile) or ``controller.speed`` (:class:`~shift_control.pid_shift.PIDShiftController`,
    whose trace has the slip in its third column).
    """
    law = getattr(controller, "law", None)
    pid = getattr(law, "pid", None) if law is not None else getattr(controller, "speed", None)
    if pid is None or pid.profile is None or not controller.trace:
        return math.nan
    tr = np.array(controller.trace)
    ref = pid.profile.value(tr[:, 0])
    slip = np.abs(tr[:, 1] if law is not None else tr[:, 2])
    return float(np.sqrt(np.mean(((ref - slip) * pid.G) ** 2)))


def cost_target(controller, scenario: ShiftScenario, duration: float) -> float:
    """The speed-phase duration a shift's cost measures against [s]: the target, or the feasible one.

    A power-on upshift (TSS, the oncoming clutch pulls the input down with the engine's help) has
    the requested ``duration``.  The other types' profiles stretch the request to what the input
    torque and the acting clutch can do (an STS shift is driven by the input torque alone, a
    PFDS by a blip within full load): their target is the duration of the profile the
    controller tracked (:func:`bondshift.compare.speed_phase_target`'s), ``duration`` when it
    has none (the ramp), or the duration the law plans its phase for when it says so
    (``law.speed_phase_duration``: a PFDS landing stretches the MIMO MPC's profile past its
    phase's end, :mod:`shift_control.landing`).
    """
    from .compare import _speed_profile

    if scenario.shift_type is ShiftType.POUS:
        return float(duration)
    planned = getattr(getattr(controller, "law", None), "speed_phase_duration", None)
    if planned is not None:  # a law whose profile runs past the phase's end (shift_control.landing)
        return float(planned)
    profile = _speed_profile(controller)
    return float(profile.duration) if profile is not None else float(duration)


def evaluate(kind: str, scenario: ShiftScenario = NOMINAL, duration: float = 0.4, **kwargs) -> dict:
    """Run one controller on ``scenario`` and return its metrics (those of run_shift plus the added ones).

    ``kwargs`` go to :func:`make_controller`.  The returned dict also has ``controller``,
    ``target_s``, ``wall_time_s`` and ``oncoming_locked`` / ``offgoing_released`` (the shift
    completed: Cl1 locked, Cl3 slipping at the end).
    """
    ctl = make_controller(kind, scenario, duration, **kwargs)
    run = run_shift(scenario, ctl, kind)
    m = dict(run.metrics)
    m.update(_extra_metrics(run, ctl))
    on_locked, off_released = final_swap(run)
    m.update(controller=kind, target_s=float(duration), wall_time_s=run.wall_time_s,
             oncoming_locked=on_locked, offgoing_released=off_released,
             cost_target_s=cost_target(ctl, scenario, duration))
    m["_run"] = run
    m["_controller"] = ctl
    return m





# ============================================================================== cost
# CostScales and shift_cost: shift_control.tuning (the one cost every controller is tuned on), imported above.


# ============================================================================== experiment 2
ROW_KEYS = ("speed_phase_s", "peak_jerk_mps3", "peak_jerk_after_torque_phase_mps3", "rms_jerk_mps3",
            "vdv_mps175", "vdv_shift_mps175", "clutch_energy_J", "output_torque_dip_pct",
            "constraint_violations", "solver_failures", "step_time_median_us", "step_time_p99_us")
"""Metrics kept in the head-to-head rows (besides ``controller`` and ``target_s``)."""

RATIO_KEYS = ("peak_jerk_mps3", "peak_jerk_after_torque_phase_mps3", "vdv_mps175", "clutch_energy_J")


def head_to_head(durations: Sequence[float] = (0.3, 0.4, 0.5), scenario: ShiftScenario = NOMINAL,
                 controllers: Iterable[str] = CONTROLLERS) -> list[dict]:
    """Experiment 2: every controller at every target speed-phase duration on ``scenario``.

    Returns
    -------
    list of dict
        One row per (duration, controller) with ``controller``, ``target_s``, the
        :data:`ROW_KEYS` metrics, ``completed`` and, for the MPC rows, ``vs_PID``: the
        ratio MPC / PID of each of :data:`RATIO_KEYS` at the same target duration; with two
        or more durations also ``vs_PID_same_measured``: peak jerk and clutch energy over the
        PID's, interpolated linearly to the MPC's *measured* speed-phase duration.

    The tuning, the tables and what they show are in ``docs/experiments.md``.
    """
    rows = []
    for d in durations:
        block = {}
        for kind in controllers:
            m = evaluate(kind, scenario, d)
            row = {"controller": kind, "target_s": float(d)}
            row.update({k: m[k] for k in ROW_KEYS})
            row["completed"] = bool(m["oncoming_locked"] and m["offgoing_released"])
            block[kind] = row
            rows.append(row)
        pid = block.get("pid")
        for kind in ("mpc", "mimo_mpc", "pid_trajectory"):
            if kind in block and pid is not None:
                block[kind]["vs_PID"] = {k: block[kind][k] / pid[k] if pid[k] else math.nan for k in RATIO_KEYS}
    pid_rows = sorted((r for r in rows if r["controller"] == "pid"), key=lambda r: r["speed_phase_s"])
    if len(pid_rows) >= 2:
        for r in rows:
            if "vs_PID" in r:
                r["vs_PID_same_measured"] = {
                    k: r[k] / _pid_at(pid_rows, r["speed_phase_s"], k) for k in ("peak_jerk_mps3", "clutch_energy_J")}
    return rows


def _pid_at(pid_rows: Sequence[Mapping], duration: float, key: str) -> float:
    """The PID's ``key`` at the measured speed-phase ``duration``: linear through its two nearest rows."""
    ts = np.array([r["speed_phase_s"] for r in pid_rows])
    ys = np.array([r[key] for r in pid_rows])
    i = int(np.clip(np.searchsorted(ts, duration), 1, len(ts) - 1))
    t0, t1, y0, y1 = ts[i - 1], ts[i], ys[i - 1], ys[i]
    return float(y0 + (y1 - y0) * (duration - t0) / (t1 - t0)) if t1 != t0 else float(y0)


_COLUMNS = (("controller", "controller", "{:<9s}"), ("target_s", "T [s]", "{:5.2f}"),
            ("speed_phase_s", "speed [s]", "{:9.2f}"), ("peak_jerk_mps3", "jerk pk", "{:7.2f}"),
            ("peak_jerk_after_torque_phase_mps3", "pk SPD+RE", "{:9.2f}"), ("rms_jerk_mps3", "jerk rms", "{:8.2f}"),
            ("vdv_mps175", "VDV", "{:5.3f}"),
            ("clutch_energy_J", "E_cl [J]", "{:8.0f}"), ("output_torque_dip_pct", "dip %", "{:5.1f}"),
            ("constraint_violations", "viol", "{:4d}"), ("solver_failures", "fail", "{:4d}"),
            ("step_time_median_us", "med us", "{:6.1f}"), ("step_time_p99_us", "p99 us", "{:6.1f}"))


def _display(controller: str) -> str:
    """The display label of a registry id (:func:`shift_control.registry.label`); other names as they are."""
    try:
        return label(controller)
    except ValueError:
        return str(controller)


def format_table(rows: Sequence[Mapping], markdown: bool = False) -> str:
    """The head-to-head rows as a text (or Markdown) table, then the MPC / PID ratios."""
    head = [c[1] for c in _COLUMNS]
    lines = []
    body = []
    for r in rows:
        cells = []
        for key, _, fmt in _COLUMNS:
            v = _display(r.get(key, math.nan)) if key == "controller" else r.get(key, math.nan)
            if isinstance(v, float) and not math.isfinite(v):
                cells.append("-")
            else:
                cells.append(fmt.format(int(v) if "d}" in fmt else v).strip() if markdown else
                             fmt.format(int(v) if "d}" in fmt else v))
        body.append(cells)
    if markdown:
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "|".join("---" for _ in head) + "|")
        lines += ["| " + " | ".join(c) + " |" for c in body]
    else:
        widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
        lines.append("  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True)))
        lines += ["  ".join(c.rjust(w) for c, w in zip(b, widths, strict=True)) for b in body]
    ratio_rows = [r for r in rows if "vs_PID" in r]
    if ratio_rows:
        lines.append("")
        rhead = ["controller", "T [s]", *(k for k in RATIO_KEYS)]
        if markdown:
            lines.append("| " + " | ".join(rhead) + " |")
            lines.append("|" + "|".join("---" for _ in rhead) + "|")
        else:
            lines.append("ratio to the PID at the same target: " + ", ".join(RATIO_KEYS))
        for r in ratio_rows:
            vals = [f"{r['vs_PID'][k]:.2f}" for k in RATIO_KEYS]
            cells = [_display(r["controller"]), f"{r['target_s']:.2f}", *vals]
            lines.append("| " + " | ".join(cells) + " |" if markdown else "  ".join(cells))
    return "\n".join(lines)


def ratios(rows: Sequence[Mapping], kind: str = "mpc") -> dict[float, dict[str, float]]:
    """``target -> {metric: kind / PID}`` from :func:`head_to_head` rows."""
    return {r["target_s"]: dict(r["vs_PID"]) for r in rows if r["controller"] == kind and "vs_PID" in r}


# ============================================================================== tuning
TUNING_DURATIONS = (0.3, 0.4, 0.5)
"""Target durations the tuning cost is averaged over (the head-to-head's)."""


def tuning_cost(kind: str, scenario: ShiftScenario = NOMINAL, durations: Sequence[float] = TUNING_DURATIONS,
                scales: CostScales = PROJECT_COST, **kwargs) -> float:
    """Mean :func:`shift_cost` of ``kind`` over ``durations`` (``kwargs`` to :func:`make_controller`).

    The cost knows the shift type: its target duration is :func:`cost_target` (the requested one
    in a power-on upshift, the feasible profile's in the other types), and a downshift's flare
    is measured against the new gear's synchronous speed (:func:`evaluate`'s
    ``constraint_violations``).
    """
    costs = []
    for d in durations:
        m = evaluate(kind, scenario, d, **kwargs)
        costs.append(shift_cost(m, m["cost_target_s"], scales))
    return float(np.mean(costs))


def calibrate_landing(candidates: Sequence[float] = (0.25, 0.5, 1.0, 2.0), scenario: ShiftScenario = NOMINAL,
                      gains: PIDGains | None = None) -> tuple[float, dict[float, float]]:
    """The landing slip of the shared reference profile: the candidate with the lowest PID :func:`tuning_cost`.

    The landing slip :math:`s_l` (the profile ends at :math:`-s_l`, so that the clutch
    crosses zero slip and locks) belongs to the reference every closed-loop controller
    tracks, so it is chosen once, with the baseline PID at ``gains`` (default the PID
    defaults), and then fixed for every controller.  Returns the best and all costs.
    """
    costs = {}
    for s_l in candidates:
        settings = replace(PIDShiftSettings(), landing_slip=float(s_l))
        costs[float(s_l)] = tuning_cost("pid", scenario, gains=gains, settings=settings)
    best = min(costs, key=costs.get)
    return best, costs


def tune_pid_gains(settings: PIDShiftSettings, scenario: ShiftScenario = NOMINAL, *,
                   n_screen: int = 16, max_evaluations: int = 80, seed: int = 0, kind: str = "pid",
                   x0: PIDGains | None = None, scales: CostScales = PROJECT_COST):
    """Speed-phase PID gains by :func:`shift_control.tuning.tune_pid` on the mean :func:`shift_cost`.

    Box (log10): ``kp`` 1-100 1/s, ``ki`` 1-3000 1/s^2, ``kd`` 0.001-0.3 (as the PID's own
    tuning); each evaluation simulates the three target durations.  ``kind`` ``"pid"`` or
    ``"pid_trajectory"``; ``x0`` starts the search there (a second round: ``n_screen=1``).
    """
    from shift_control.tuning import tune_pid

    if kind not in ("pid", "pid_trajectory"):
        raise ExperimentError(f"tune_pid_gains tunes 'PID' or 'PID (trajectory)', found {kind!r}")
    return tune_pid(lambda g: tuning_cost(kind, scenario, gains=g, settings=settings, scales=scales),
                    {"kp": (1.0, 100.0), "ki": (1.0, 3000.0), "kd": (0.001, 0.3)}, n_screen=n_screen,
                    max_evaluations=max_evaluations, seed=seed, x0=x0)


MPC_BOUNDS = {"Np": (8.0, 40.0), "r_clutch": (1e-3, 10.0), "r_du_clutch": (0.05, 20.0),
              "disturbance_noise": (1e-3, 10.0)}
"""Log10 search box of the SISO MPC's tuning (``Np`` rounded to an integer)."""
MIMO_BOUNDS = {**MPC_BOUNDS, "r_engine": (1e-3, 10.0), "r_du_engine": (0.05, 20.0),
               "q_output": (1e-3, 10.0), "traj.handover_time": (0.06, 0.25), "traj.exponent": (2.0, 10.0)}
"""Log10 search box of the MIMO MPC's tuning: weights, horizon, observer noise and (``traj.``) the
planned trajectory's handover time [s] and slip-profile exponent."""
TRAJECTORY_PID_BOUNDS = {"kp": (1.0, 100.0), "ki": (1.0, 3000.0), "kd": (0.001, 0.3),
                         "traj.handover_time": (0.06, 0.25), "traj.exponent": (2.0, 10.0)}
"""Log10 search box of ``"pid_trajectory"``: the PID's gains box and the MIMO MPC's trajectory box."""


@dataclass(frozen=True)
class MPCTuningResult:
    """Outcome of :func:`tune_mpc_weights`: best tuning and cost, the screening best, evaluations."""

    tuning: MPCTuning
    cost: float
    start_tuning: MPCTuning
    start_cost: float
    n_evaluations: int
    history: tuple[tuple[MPCTuning, float], ...]
    trajectory: TrajectorySettings | None = None


def tune_mpc_weights(kind: str, settings: PIDShiftSettings, scenario: ShiftScenario = NOMINAL, *,
                     gains: PIDGains | None = None, base: MPCTuning = BASE_TUNING,
                     bounds: Mapping[str, tuple[float, float]] | None = None, n_screen: int = 16,
                     max_evaluations: int = 80, seed: int = 0,
                     x0: tuple[MPCTuning, TrajectorySettings | None] | None = None,
                     scales: CostScales = PROJECT_COST) -> MPCTuningResult:
    """MPC weights, horizon and observer noise on the same cost and budget as :func:`tune_pid_gains`.

    Also tunes the gains and trajectory of ``"pid_trajectory"`` (the MIMO MPC's plan with
    PID feedback; box :data:`TRAJECTORY_PID_BOUNDS`, ``base`` :data:`TRAJECTORY_PID_GAINS`), so
    that the plan alone gets the same search as the MPC that uses it.

    The search of every tuning, :func:`shift_control.tuning.log_search`, on :class:`MPCTuning` fields: a log10
    box (:data:`MPC_BOUNDS` / :data:`MIMO_BOUNDS`), a scrambled Sobol screening of
    ``n_screen`` points (the box centre first), then bounded adaptive Nelder-Mead from the
    best of them until ``max_evaluations`` cost evaluations are spent.  ``q`` stays 1 (only
    the ratios of the weights matter), ``Nc`` stays ``base.Nc``.  ``x0`` (a tuning and, MIMO,
    trajectory settings) replaces the box centre as the first screening point; with
    ``n_screen=1`` the search is a second Nelder-Mead round from there.
    """
    from shift_control.tuning import log_search

    if kind not in ("mpc", "mimo_mpc", "pid_trajectory"):
        raise ExperimentError(f"tune_mpc_weights tunes 'mpc', 'mimo_mpc' or 'pid_trajectory', found {kind!r}")
    if kind == "pid_trajectory":
        base = base if isinstance(base, PIDGains) else TRAJECTORY_PID_GAINS
    default_bounds = {"mpc": MPC_BOUNDS, "mimo_mpc": MIMO_BOUNDS, "pid_trajectory": TRAJECTORY_PID_BOUNDS}[kind]
    bounds = dict(bounds or default_bounds)
    keyword = "gains" if isinstance(base, PIDGains) else "tuning"

    def split(values: Mapping[str, float]) -> tuple[MPCTuning, TrajectorySettings | None]:
        values = dict(values)
        traj = {n.removeprefix("traj."): values.pop(n) for n in list(values) if n.startswith("traj.")}
        return replace(base, **values), (replace(MIMO_TRAJECTORY, **traj) if traj else None)

    def cost(values: Mapping[str, float]) -> float:
        t, traj = split(values)
        extra = {"trajectory": traj} if traj is not None else {}
        extra[keyword] = t
        if keyword == "tuning":
            extra["gains"] = gains
        return tuning_cost(kind, scenario, settings=settings, scales=scales, **extra)

    start = None
    if x0 is not None:
        tuning, traj = x0
        start = {n: getattr(traj or MIMO_TRAJECTORY, n.removeprefix("traj.")) if n.startswith("traj.") else
                 getattr(tuning, n) for n in bounds}
    r = log_search(cost, bounds, x0=start, integers={"Np": base.Nc} if "Np" in bounds else None, n_screen=n_screen,
                   max_evaluations=max_evaluations, seed=seed, error=ExperimentError)
    best_t, best_traj = split(r.values)
    return MPCTuningResult(best_t, r.cost, split(r.start_values)[0], r.start_cost, r.n_evaluations,
                           tuple((split(v)[0], c) for v, c in r.history), best_traj)


@dataclass(frozen=True)
class TuningReport:
    """Everything :func:`tune_all` found, with the wall time of each step [s].

    ``pid``, ``mpc``, ``mimo``, ``twin``: ``(round 1, round 2)`` results of the PID, the SISO
    MPC, the MIMO MPC and ``"pid_trajectory"``.
    """

    landing_slip: float
    landing_costs: dict
    pid: tuple
    mpc: tuple[MPCTuningResult, MPCTuningResult]
    mimo: tuple[MPCTuningResult, MPCTuningResult]
    twin: tuple[MPCTuningResult, MPCTuningResult]
    wall_time_s: dict


def tune_all(scenario: ShiftScenario = NOMINAL, *, max_evaluations: int = 80, n_screen: int = 16,
             seed: int = 0, scales: CostScales = PROJECT_COST, kinds: Sequence[str] = CONTROLLERS[1:]) -> TuningReport:
    """The whole tuning behind the defaults of :mod:`shift_control.closed_loop`, in order.

    1. :func:`calibrate_landing` (4 candidates x 3 durations, PID at its previous defaults);
    2. every controller gets the same two rounds on the same cost (:func:`tuning_cost`, each
       evaluation 3 simulated shifts): round 1, ``n_screen`` Sobol points and Nelder-Mead to
       ``max_evaluations``; round 2, Nelder-Mead from round 1's best, ``max_evaluations``
       more.  The PID (:func:`tune_pid_gains`: 3 gains), then with the PID's gains as fallback
       the SISO MPC (4 values), the MIMO MPC (9: weights, horizon, noise and its trajectory)
       and its PID twin ``"pid_trajectory"`` (5: gains and trajectory), by
       :func:`tune_mpc_weights` (only the ``kinds`` named; the PID always).

    ``scales`` weighs the terms of :func:`shift_cost` (the same for every controller).
    """
    import time

    from shift_control.pid_shift import DEFAULT_GAINS

    wall = {}
    t0 = time.perf_counter()
    landing, costs = calibrate_landing(scenario=scenario, gains=DEFAULT_GAINS)
    wall["landing"] = time.perf_counter() - t0
    settings = replace(PIDShiftSettings(), landing_slip=landing)
    budget = {"max_evaluations": max_evaluations, "seed": seed, "scales": scales}
    t0 = time.perf_counter()
    pid1 = tune_pid_gains(settings, scenario, n_screen=n_screen, **budget)
    pid2 = tune_pid_gains(settings, scenario, n_screen=1, x0=pid1.gains, **budget)
    wall["pid"] = time.perf_counter() - t0
    gains = min((pid1, pid2), key=lambda r: r.cost).gains
    out = {k: None for k in ("mpc", "mimo_mpc", "pid_trajectory")}
    for kind in (k for k in out if k in kinds):
        t0 = time.perf_counter()
        fallback = {"gains": gains} if kind != "pid_trajectory" else {}
        first = tune_mpc_weights(kind, settings, scenario, n_screen=n_screen, **fallback, **budget)
        second = tune_mpc_weights(kind, settings, scenario, n_screen=1, x0=(first.tuning, first.trajectory),
                                  **fallback, **budget)
        out[kind] = (first, second)
        wall[kind] = time.perf_counter() - t0
    return TuningReport(landing, costs, (pid1, pid2), out["mpc"], out["mimo_mpc"], out["pid_trajectory"], wall)


CALIBRATIONS = ("comfort", "default", "low heat")
"""The MIMO MPC's tunings along the jerk-heat trade-off (:func:`calibration_front`)."""


def calibration_front(durations: Sequence[float] = (0.3, 0.4, 0.5), scenario: ShiftScenario = NOMINAL) -> list[dict]:
    """The MIMO MPC against the PID tuned on the same cost, for three weights of the heat.

    ``"comfort"`` (energy scale 5 kJ): :data:`~shift_control.tunings.MIMO_MPC_COMFORT_TUNING`;
    ``"default"`` (3.5 kJ, the project's cost): :data:`~shift_control.tunings.MIMO_MPC_TUNING`;
    both against :data:`shift_control.tunings.PID_GAINS`, the PID's optimum on both costs.  ``"low heat"`` (2.5 kJ):
    :data:`~shift_control.tunings.MIMO_MPC_LOW_HEAT_TUNING` against
    :data:`~shift_control.tunings.LOW_HEAT_PID_GAINS`.  One row per (calibration, duration)
    with the MIMO MPC's and the PID's speed phase, peak jerk, VDV and clutch energy and their
    ratios.
    """
    sets = {"comfort": ({"tuning_name": "comfort"}, {}), "default": ({}, {}),
            "low heat": ({"tuning_name": "low-heat"}, {"tuning_name": "low-heat"})}
    rows = []
    for name, (mimo_kw, pid_kw) in sets.items():
        for d in durations:
            mimo, pid = evaluate("mimo_mpc", scenario, d, **mimo_kw), evaluate("pid", scenario, d, **pid_kw)
            row = {"calibration": name, "target_s": float(d)}
            for k in ("speed_phase_s", "peak_jerk_mps3", "vdv_mps175", "clutch_energy_J", "constraint_violations"):
                row[f"mimo_{k}"], row[f"pid_{k}"] = mimo[k], pid[k]
            for k in ("peak_jerk_mps3", "vdv_mps175", "clutch_energy_J"):
                row[f"ratio_{k}"] = mimo[k] / pid[k]
            rows.append(row)
    return rows


# ============================================================================== experiment 1
THESIS_WEIGHTS = ((0.001, 0.0), (1.0, 0.0), (0.9, 0.1))
"""The thesis' MPC weights ``(q, r)``: output weight and MV weight."""


def thesis_tuning(q: float, r: float, r_du: float = 0.1) -> MPCTuning:
    """The thesis' MPC as an :class:`~shift_control.mpc_tuning.MPCTuning`.

    :meth:`controllers.mpc.MPCSettings.thesis` horizons (``Np`` 10, ``Nc`` 3, moves in the
    first two samples and the last held, MATLAB's default blocking), output weight ``q`` on
    the input speed [rad/s] and MV weight ``r`` on the clutch request [N m] towards zero
    (MATLAB's nominal MV), both unscaled; move suppression ``r_du`` (the
    :class:`~controllers.mpc.MPCSettings` default 0.1, the thesis does not give one).  No
    clutch feedforward: the MV is the whole request.  The engine cut, the reference, the
    actuator model in the prediction and the observer are those of the head to head.
    """
    return MPCTuning(Np=10, Nc=3, q=float(q), r_clutch=float(r), r_du_clutch=float(r_du), y_scale=1.0, u_scale=1.0,
                     du_max_clutch=1e4, feedforward=False, geometric_blocks=False)


def thesis_reproduction(weights: Sequence[tuple[float, float]] = THESIS_WEIGHTS,
                        scenario: ShiftScenario = NOMINAL, duration: float = 0.4,
                        settings: PIDShiftSettings | None = None, with_feedforward: bool = True) -> list[dict]:
    """Experiment 1: the thesis' MPC (:func:`thesis_tuning`) on the 3 -> 4 shift, one row per ``(q, r)``.

    With ``with_feedforward`` each weight pair is also run around the clutch feedforward
    (the head-to-head formulation, same horizons and weights): what the feedforward alone
    changes.  Rows carry ``q``, ``r``, ``feedforward`` and the :data:`ROW_KEYS` metrics plus
    ``speed_tracking_rms_rads`` and ``completed``.
    """
    rows = []
    for q, r in weights:
        for ff in ((False, True) if with_feedforward else (False,)):
            tuning = replace(thesis_tuning(q, r), feedforward=ff)
            if ff:
                tuning = replace(tuning, u_scale=1.0)
            m = evaluate("mpc", scenario, duration, tuning=tuning, settings=settings)
            row = {"controller": "MPC thesis", "q": q, "r": r, "feedforward": ff, "target_s": float(duration)}
            row.update({k: m[k] for k in (*ROW_KEYS, "speed_tracking_rms_rads", "phase_timeouts")})
            row["completed"] = bool(m["oncoming_locked"] and m["offgoing_released"])
            rows.append(row)
    return rows


# ============================================================================== robustness
def robustness(frictions: Sequence[str] = ("stribeck", "viscous"), duration: float = 0.4,
               controllers: Iterable[str] = CONTROLLERS) -> list[dict]:
    """The nominal tunings on plants with another clutch friction law (a model error none was tuned for).

    One row per friction law and controller with the :data:`ROW_KEYS` metrics,
    ``speed_tracking_rms_rads``, ``completed`` and ``error`` (the message when the plant
    integration failed, else ``""``).
    """
    rows = []
    for friction in frictions:
        scenario = ShiftScenario(friction=friction)
        for kind in controllers:
            row = {"controller": kind, "friction": friction, "target_s": float(duration), "error": ""}
            try:
                m = evaluate(kind, scenario, duration)
            except (RuntimeError, ValueError, ArithmeticError) as exc:
                row["error"] = f"{type(exc).__name__}: {exc}"
                rows.append(row)
                continue
            row.update({k: m[k] for k in (*ROW_KEYS, "speed_tracking_rms_rads", "phase_timeouts")})
            row["completed"] = bool(m["oncoming_locked"] and m["offgoing_released"])
            rows.append(row)
    return rows


def machine_note() -> str:
    """``"<cpu count> cores, load average a, b, c, python x.y"`` for the results' header."""
    import os

    try:
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "n/a"
    return f"{os.cpu_count()} cores, load average {load}, python {platform.python_version()}"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m bondshift.experiments [--tune] [--markdown]``: print the experiments' tables."""
    import argparse
    import datetime

    ap = argparse.ArgumentParser(prog="python -m bondshift.experiments", description=main.__doc__)
    ap.add_argument("--tune", action="store_true", help="rerun the tuning (about 2 minutes) and print it")
    ap.add_argument("--markdown", action="store_true", help="Markdown tables")
    args = ap.parse_args(argv)
    print(f"{datetime.date.today().isoformat()}, {machine_note()}")
    if args.tune:
        rep = tune_all()
        print(f"landing slip {rep.landing_slip} (costs {rep.landing_costs})")
        for i, r in enumerate(rep.pid, 1):
            print(f"PID round {i}: {r.gains} cost {r.cost:.4f} ({r.n_evaluations} evaluations)")
        for name, pair in (("mpc", rep.mpc), ("mimo_mpc", rep.mimo), ("pid_trajectory", rep.twin)):
            for i, r in enumerate(pair or (), 1):
                print(f"{name} round {i}: {r.tuning} {r.trajectory} cost {r.cost:.4f}")
        print(f"wall times {rep.wall_time_s}")
    rows = head_to_head()
    print(format_table(rows, markdown=args.markdown))
    for r in rows:
        if "vs_PID_same_measured" in r:
            v = r["vs_PID_same_measured"]
            print(f"{r['controller']} {r['target_s']:.2f}: vs PID at the same measured duration: peak jerk "
                  f"{v['peak_jerk_mps3']:.2f}, clutch energy {v['clutch_energy_J']:.2f}")
    print()
    for r in calibration_front():
        print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()})
    print()
    for r in thesis_reproduction():
        print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()})
    print()
    for r in robustness():
        print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()})
    print(machine_note())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
