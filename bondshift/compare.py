"""Run several shift controllers on one scenario and write what a user looks at.

``compare(scenario, ["ramp", "pid", "mpc"], out_dir)`` simulates each controller, prints
nothing, and writes into ``out_dir``: one shift diagram per controller and an overlay (PNG
and SVG), ``metrics.csv`` (one row per controller) and ``metrics.json`` (validated against
``bondshift/schemas/metrics.schema.json``).  Controllers are made by name through
:data:`CONTROLLERS`; each factory gets the scenario and the pedal of its operating point.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

from .scenarios import (
    GEARBOX_PREFIX,
    LOCKUP,
    LOCKUP_CAPACITY,
    ShiftRun,
    ShiftScenario,
    _pack,
    build_plant,
    initial_state,
    ramp_controller,
    run_shift,
)

__all__ = ["CONTROLLERS", "Comparison", "compare", "make_controller", "pid_controller"]


def pid_controller(scenario: ShiftScenario, pedal: float, *, gains=None, settings=None):
    """The PID shift controller (:class:`controllers.pid.PIDShiftController`) for the scenario.

    ``gains`` (:class:`controllers.pid.PIDGains`) and ``settings``
    (:class:`controllers.pid.PIDShiftSettings`) default to the ones tuned over 13 shifts.
    """
    from controllers.pid import DEFAULT_GAINS, PIDShiftController, PIDShiftSettings
    from controllers.strategy import plan_shift
    from gearbox_models.vehicle_parameters import rpm

    from .scenarios import gear_numbers

    p = scenario.params
    w_in = rpm(scenario.engine_speed_rpm)
    ratio_old, _ = gear_numbers(scenario.from_gear, p)
    ratio_new, _ = gear_numbers(scenario.to_gear, p)
    plan = plan_shift(
        scenario.from_gear, scenario.to_gear, scenario.engine_torque, w_in / ratio_old, params=p.gearbox,
        external_input_inertia=p.engine_pump_inertia + p.turbine_inertia,
        output_acceleration=_output_acceleration(scenario, ratio_new),
    )
    engaged = plan.staying | {plan.oncoming, plan.offgoing}
    limits = {GEARBOX_PREFIX + e: _pack(GEARBOX_PREFIX + e).max_dynamic_torque for e in engaged}
    return PIDShiftController(
        plan, dt=scenario.dt, gains=gains or DEFAULT_GAINS, settings=settings or PIDShiftSettings(),
        element_prefix=GEARBOX_PREFIX, inputs={"pedal": pedal, "grade": scenario.grade},
        capacity_limit=limits, held={LOCKUP: LOCKUP_CAPACITY}, input_speed_signal="f(turbine)",
    )


def _output_acceleration(scenario: ShiftScenario, ratio_new: float) -> float:
    """Output-shaft acceleration expected in the new gear [rad/s^2] (static output torque over the vehicle)."""
    p = scenario.params
    vehicle_inertia_at_output = (p.vehicle_mass * p.wheel_radius**2 + p.wheel_inertia) / p.final_drive_ratio**2
    return scenario.engine_torque * ratio_new / vehicle_inertia_at_output


def _shared(kind: str):
    """A controller of the head to head (:mod:`bondshift.experiments`): shared phases, own speed phase."""

    def factory(scenario: ShiftScenario, pedal: float):
        from .experiments import make_controller as make_shared

        return make_shared(kind, scenario)

    factory.__doc__ = f"The {kind} shift controller of the head to head (shared phase structure, tuned defaults)."
    return factory


CONTROLLERS: dict[str, Callable] = {
    "ramp": ramp_controller,
    "pid": _shared("PID"),
    "mpc": _shared("MPC"),
    "mimo_mpc": _shared("MIMO MPC"),
    "pid_multi": pid_controller,
}
"""Controller name -> factory ``(scenario, pedal) -> controller``.

``pid``, ``mpc`` and ``mimo_mpc`` share one phase structure and differ only in the speed
phase (tuned on the 3 -> 4 shift, see ``docs/experiments.md``); ``pid_multi`` is the PID
shift controller tuned over 13 single-step shifts (:mod:`controllers.pid`).
"""


def make_controller(name: str, scenario: ShiftScenario, pedal: float):
    """The controller ``name`` for ``scenario`` (see :data:`CONTROLLERS`)."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name](scenario, pedal)


@dataclass(frozen=True)
class Comparison:
    """What :func:`compare` produced."""

    scenario: ShiftScenario
    runs: Mapping[str, ShiftRun]
    files: list[Path]

    def table(self) -> str:
        """The metrics of every controller as an aligned plain-text table."""
        keys = ["speed_phase_s", "torque_phase_s", "shift_time_s", "peak_jerk_mps3", "rms_jerk_mps3", "vdv_mps175",
                "clutch_energy_J", "output_torque_dip_pct", "constraint_violations", "solver_failures"]
        head = f"{'metric':24s}" + "".join(f"{n:>12s}" for n in self.runs)
        lines = [head, "-" * len(head)]
        for k in keys:
            row = f"{k:24s}"
            for run in self.runs.values():
                v = run.metrics.get(k)
                row += f"{v:12.3g}" if isinstance(v, (int, float)) and v is not None else f"{'-':>12s}"
            lines.append(row)
        return "\n".join(lines)


def compare(
    scenario: ShiftScenario,
    controllers: Iterable[str] = ("ramp", "pid"),
    out_dir: str | Path | None = "bondshift-out",
    progress: Callable[[str], None] | None = None,
) -> Comparison:
    """Simulate ``controllers`` on ``scenario``; write figures and metrics to ``out_dir`` (None: no files)."""
    names = list(controllers)
    for n in names:
        if n not in CONTROLLERS:
            raise ValueError(f"unknown controller {n!r}; choose from {', '.join(CONTROLLERS)}")
    plant = build_plant(scenario.friction, scenario.params)
    _, pedal = initial_state(plant, scenario)
    runs = {}
    for n in names:
        if progress:
            progress(n)
        controller = make_controller(n, scenario, pedal)
        runs[n] = run_shift(scenario, controller, name=n)
        for key in ("step_time_median_us", "step_time_p99_us", "solver_failures"):
            value = getattr(controller, key, None)
            if value is not None:
                runs[n].metrics[key] = value
    files = _write(scenario, runs, out_dir) if out_dir is not None else []
    return Comparison(scenario, runs, files)


def _write(scenario: ShiftScenario, runs: Mapping[str, ShiftRun], out_dir: str | Path) -> list[Path]:
    from gearbox_models.shift_table import shift_elements_of_shift

    from .plots import ShiftSignals, save_shift_figures
    from .schema import write_metrics

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    off, on, _ = shift_elements_of_shift(scenario.from_gear, scenario.to_gear)
    signals = ShiftSignals.for_elements(on, off)
    figures = save_shift_figures({n: r.results for n, r in runs.items()}, signals, out,
                                 prefix=f"shift_{scenario.from_gear}{scenario.to_gear}")
    files = [p for paths in figures.values() for p in paths]
    description = {k: v for k, v in asdict(scenario).items() if k != "params"}
    description["name"] = f"{scenario.from_gear}->{scenario.to_gear} power-on upshift"
    files.append(write_metrics(out / "metrics.json", description, {n: r.metrics for n, r in runs.items()}))
    csv_path = out / "metrics.csv"
    keys = sorted({k for r in runs.values() for k, v in r.metrics.items() if not isinstance(v, dict)})
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["controller", *keys])
        for n, r in runs.items():
            w.writerow([n, *(r.metrics.get(k, "") for k in keys)])
    files.append(csv_path)
    return files
