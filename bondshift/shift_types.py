"""Experiment 4, first half: every single-step shift in every shift type, ramp against PID.

The 12 single-step shifts of the seven forward gears
(:func:`shift_control.strategy.all_single_step_shifts`) in the two types each can occur in
(upshifts POUS and PFUS, downshifts PODS and PFDS): 24 cases, each simulated on the full
powertrain (:func:`bondshift.scenarios.run_shift`, lock-up closed, hydraulic actuators on
the oncoming and offgoing clutches, Coulomb friction) under

* ``ramp``: the open-loop ramp baseline for a planned shift
  (:func:`bondshift.scenarios.ramp_for_plan`: TSS or STS ramps, the derived speed-phase
  inertia, ``t_speed`` 0.4 s);
* ``pid``: :class:`shift_control.pid_shift.PIDShiftController` (every type; gains tuned over 13
  power-on shifts, :data:`shift_control.tunings.DEFAULT_GAINS`), built by
  :func:`bondshift.scenarios.pid_for_plan`.

Operating points (:data:`OPERATING_POINTS`), chosen so that the engine speed before and
after every shift of the type stays within the engine's map (1000-6000 rpm):

====== ================ ============================= ===============================
type   engine speed     engine torque                 after the shift
====== ================ ============================= ===============================
POUS   2500 rpm         250 N m (the thesis' point)   1360 (1->2) .. 2150 rpm
PFUS   2500 rpm         coast: pedal 0, -21.5 N m     as POUS (a tip-out upshift)
PODS   2000 rpm         250 N m (a kick-down)         2320 .. 3680 rpm (2->1)
PFDS   1300 rpm         coast: pedal 0, -16.2 N m     1510 .. 2390 rpm (coasting down)
====== ================ ============================= ===============================

The simulated time of each case follows from the physics of its speed phase
(:func:`simulated_duration`): an STS shift can only be driven by the input torque, so a
power-off upshift on the engine's drag takes seconds.

Run ``python -m bondshift.shift_types [--markdown]``; results in ``docs/experiments.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from shift_control.phases import ShiftType
from shift_control.strategy import ShiftCase, all_single_step_shifts

from .scenarios import (
    GEARBOX_PREFIX,
    ShiftScenario,
    build_plant,
    energy_report,
    final_locked,
    pid_for_plan,
    ramp_for_plan,
    run_shift,
)
from .text_table import text_table

__all__ = [
    "CONTROLLER_KINDS",
    "OPERATING_POINTS",
    "TABLE_KEYS",
    "OperatingPoint",
    "ShiftTypeError",
    "format_rows",
    "main",
    "run_case",
    "scenario_for",
    "shift_type_table",
    "simulated_duration",
]

CONTROLLER_KINDS = ("ramp", "pid")
"""The controllers of the experiment."""

TARGET_SPEED_TIME = 0.4
"""Target speed-phase duration of both controllers [s] (their defaults)."""


class ShiftTypeError(ValueError):
    """An unknown controller kind or a bad operating point (the message names it and the allowed values)."""


@dataclass(frozen=True)
class OperatingPoint:
    """Where a shift type is run.

    Attributes
    ----------
    engine_speed_rpm
        Engine speed before the shift [rpm].
    engine_torque
        Engine torque [N m]; None for a power-off type: the coast torque (pedal 0).
    """

    engine_speed_rpm: float
    engine_torque: float | None = None


OPERATING_POINTS: Mapping[ShiftType, OperatingPoint] = {
    ShiftType.POUS: OperatingPoint(2500.0, 250.0),
    ShiftType.PFUS: OperatingPoint(2500.0, None),
    ShiftType.PODS: OperatingPoint(2000.0, 250.0),
    ShiftType.PFDS: OperatingPoint(1300.0, None),
}
"""Operating point of each shift type (see the module docstring)."""


def simulated_duration(scenario: ShiftScenario, *, dt: float = 0.01, torque_use: float = 0.7) -> float:
    """Simulated time for a shift [s]: start, fill and torque phases, the speed phase, 0.5 s to settle.

    The speed phase is at least :data:`TARGET_SPEED_TIME`; in an STS shift (the input torque
    alone drives the speed change) at least the PID's feasible duration
    :math:`\\tfrac{15}{8} J |\\Delta\\omega| / (u |T_{in}|)` with the derived speed-phase
    inertia :math:`J`, the input-speed change :math:`\\Delta\\omega` and ``torque_use`` :math:`u`.
    Rounded up to a whole number of ``dt``.
    """
    from .experiments import plan_for

    plan = plan_for(scenario)
    speed = TARGET_SPEED_TIME
    if not plan.shift_type.torque_first:
        speed = max(speed, 1.875 * plan.input_inertia * abs(plan.input_speed_change) / (torque_use * abs(
            plan.input_torque)))
    total = 0.1 + 0.14 + 0.5 + 1.2 * speed + 0.15 + 0.5
    return math.ceil(total / dt - 1e-9) * dt


def scenario_for(case: ShiftCase, points: Mapping[ShiftType, OperatingPoint] = OPERATING_POINTS) -> ShiftScenario:
    """The scenario of one case at its type's operating point, with :func:`simulated_duration`.

    Raises
    ------
    ShiftTypeError
        When ``points`` has no operating point for the case's type.
    """
    if case.shift_type not in points:
        raise ShiftTypeError(f"no operating point for {case.shift_type.value}; points are given for "
                             f"{[t.value for t in points]}")
    op = points[case.shift_type]
    if op.engine_torque is None:
        sc = ShiftScenario.coasting(case.from_gear, case.to_gear, op.engine_speed_rpm)
    else:
        sc = ShiftScenario(case.from_gear, case.to_gear, op.engine_speed_rpm, op.engine_torque)
    if sc.shift_type is not case.shift_type:
        raise ShiftTypeError(f"the operating point {op} gives a {sc.shift_type.value}, not the case's "
                             f"{case.shift_type.value}")
    return ShiftScenario(sc.from_gear, sc.to_gear, sc.engine_speed_rpm, sc.engine_torque,
                         duration=simulated_duration(sc))


def _controller(kind: str, scenario: ShiftScenario):
    from .experiments import plan_for

    plan = plan_for(scenario)
    inputs = {"pedal": scenario.pedal, "grade": scenario.grade}
    if kind == "ramp":
        return ramp_for_plan(plan, inputs=inputs)
    return pid_for_plan(plan, inputs=inputs, dt=scenario.dt)


TABLE_KEYS = ("speed_phase_s", "torque_phase_s", "peak_jerk_mps3", "rms_jerk_mps3", "clutch_energy_J",
              "output_torque_dip_pct")
"""The metrics of a row, in table order (from :func:`simulator.metrics.compute_metrics`)."""


def run_case(case: ShiftCase, kind: str, points: Mapping[ShiftType, OperatingPoint] = OPERATING_POINTS) -> dict:
    """Simulate one case under ``kind`` (``"ramp"`` or ``"pid"``) and return its row.

    Returns
    -------
    dict
        ``shift`` ("3->4"), ``type``, ``controller``, ``engine_speed_rpm``, ``engine_torque``
        [N m], the :data:`TABLE_KEYS` metrics, ``completed`` (the offgoing element released
        and the oncoming one locked at the end, every phase of the sequence run),
        ``timeouts`` (phases ended by their timeout), ``mode_switches`` (how many),
        ``constraint_violations``, ``energy_residual`` (energy-balance residual over the
        largest energy flow [-]), ``duration_s`` (simulated), ``wall_time_s`` and
        ``error`` (the message if the simulation failed, else ``""``).

    Raises
    ------
    ShiftTypeError
        For an unknown ``kind``.
    """
    if kind not in CONTROLLER_KINDS:
        raise ShiftTypeError(f"unknown controller {kind!r}; controllers are {list(CONTROLLER_KINDS)}")
    sc = scenario_for(case, points)
    row = {"shift": f"{case.from_gear}->{case.to_gear}", "type": case.shift_type.value, "controller": kind,
           "engine_speed_rpm": sc.engine_speed_rpm, "engine_torque": sc.engine_torque, "duration_s": sc.duration,
           "error": ""}
    ctl = _controller(kind, sc)
    t0 = time.perf_counter()
    try:
        run = run_shift(sc, ctl, kind)
    except (RuntimeError, ValueError, ArithmeticError) as exc:
        row.update({k: math.nan for k in TABLE_KEYS}, completed=False, timeouts=0, mode_switches=0,
                   constraint_violations=0, energy_residual=math.nan, wall_time_s=time.perf_counter() - t0,
                   error=f"{type(exc).__name__}: {exc}")
        return row
    row.update({k: run.metrics[k] for k in TABLE_KEYS})
    row["wall_time_s"] = time.perf_counter() - t0
    row["constraint_violations"] = run.metrics["constraint_violations"]
    row["mode_switches"] = len(run.raw.mode_switches)
    row["timeouts"] = int(ctl.machine.timeouts if hasattr(ctl, "machine") else ctl.timeouts)
    final = final_locked(run)
    phases = {p.name for p in run.results.phases}
    row["completed"] = bool(GEARBOX_PREFIX + ctl_oncoming(ctl) in final and GEARBOX_PREFIX + ctl_offgoing(ctl)
                            not in final and {"PREP", "TORQUE", "SPEED", "REINST"} <= phases)
    rep = energy_report(run.raw, build_plant(sc.friction, sc.params, sc.friction_scale))
    flows = [abs(v) for k, v in rep.items() if isinstance(v, float) and k not in ("residual_J", "other_J")]
    flows += [abs(v) for v in rep["clutch_heat_J"].values()]
    row["energy_residual"] = abs(rep["residual_J"]) / max(flows)
    return row


def ctl_oncoming(ctl) -> str:
    """The oncoming element's gearbox name (without prefix) of a ramp or PID shift controller."""
    name = ctl.on if hasattr(ctl, "on") else ctl.oncoming
    return name.removeprefix(GEARBOX_PREFIX)


def ctl_offgoing(ctl) -> str:
    """The offgoing element's gearbox name (without prefix) of a ramp or PID shift controller."""
    name = ctl.off if hasattr(ctl, "off") else ctl.offgoing
    return name.removeprefix(GEARBOX_PREFIX)


def shift_type_table(cases: Iterable[ShiftCase] | None = None, controllers: Sequence[str] = CONTROLLER_KINDS,
                     points: Mapping[ShiftType, OperatingPoint] = OPERATING_POINTS) -> list[dict]:
    """Rows of :func:`run_case` for every case (default all 24) and controller, cases in table order."""
    cases = all_single_step_shifts() if cases is None else tuple(cases)
    return [run_case(c, k, points) for c in cases for k in controllers]


def format_rows(rows: Sequence[Mapping], *, markdown: bool = False) -> str:
    """The rows as a table (plain or Markdown): one line per case and controller."""
    head = ["shift", "type", "ctrl", "n [rpm]", "T [N m]", "speed [s]", "torque [s]", "jerk pk", "jerk rms",
            "E_cl [J]", "dip %", "done", "timeouts", "switches"]
    body = []
    for r in rows:
        if r["error"]:
            body.append([r["shift"], r["type"], r["controller"], f"{r['engine_speed_rpm']:.0f}",
                         f"{r['engine_torque']:.1f}", f"failed: {r['error'][:60]}", *[""] * 8])
            continue
        body.append([r["shift"], r["type"], r["controller"], f"{r['engine_speed_rpm']:.0f}",
                     f"{r['engine_torque']:.1f}", _num(r["speed_phase_s"]), _num(r["torque_phase_s"]),
                     _num(r["peak_jerk_mps3"]), _num(r["rms_jerk_mps3"]), _num(r["clutch_energy_J"], 0),
                     _num(r["output_torque_dip_pct"], 1), "yes" if r["completed"] else "no", str(r["timeouts"]),
                     str(r["mode_switches"])])
    return text_table(head, body, markdown=markdown, align="right")


def _num(x: float, digits: int = 2) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m bondshift.shift_types [--markdown]``: every shift type on its gear pairs, ramp and PID."""
    import argparse
    import datetime

    from .experiments import machine_note

    ap = argparse.ArgumentParser(prog="python -m bondshift.shift_types", description=main.__doc__)
    ap.add_argument("--markdown", action="store_true", help="a Markdown table")
    args = ap.parse_args(argv)
    print(f"{datetime.date.today().isoformat()}, {machine_note()}")
    t0 = time.perf_counter()
    rows = shift_type_table()
    print(format_rows(rows, markdown=args.markdown))
    done = sum(r["completed"] for r in rows)
    worst = max((r["energy_residual"] for r in rows if not r["error"]), default=math.nan)
    print(f"{done} of {len(rows)} completed; largest energy-balance residual {worst:.1e}; "
          f"wall {time.perf_counter() - t0:.1f} s; {machine_note()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
