"""Run several shift controllers on one scenario and write what a user looks at.

``compare(scenario, ["ramp", "pid", "mpc"], out_dir)`` simulates each controller, prints
nothing, and writes into ``out_dir``: one shift diagram per controller and an overlay (PNG
and SVG), ``metrics.csv`` (one row per controller) and ``metrics.json`` (validated against
``bondshift/schemas/metrics.schema.json``).  Controllers are the registry's ids
(:mod:`shift_control.registry`, :data:`CONTROLLERS`), built by :func:`make_controller` -- the
one entry point of every command, the experiments, the sweeps and the calibrations -- from
the scenario and the pedal of its operating point, with settings (:data:`CONTROLLER_SETTINGS`:
PID gains, the ramp's timing, MPC weights, ...) checked by :func:`check_settings`.

The runs' results carry the target of the speed phase: for the closed-loop controllers the
oncoming slip their speed-phase law tracks (its minimum-jerk profile), as the signal
``w_<oncoming>_target`` [rad/s], NaN outside the speed phase (:func:`speed_phase_target`);
the shift diagrams draw it dashed, labelled "target".
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from shift_control.registry import CONTROLLERS as REGISTRY
from shift_control.registry import (
    ControllerSettingsError,
    ShiftContext,
    UnknownControllerError,
    build,
    check_settings,
    setting_types,
    settings_objects,
)
from shift_control.registry import check_supported as _check_supported

from .scenarios import (
    GEARBOX_PREFIX,
    LOCKUP,
    LOCKUP_CAPACITY,
    ShiftRun,
    ShiftScenario,
    build_plant,
    initial_state,
    run_shift,
)

__all__ = [
    "CONTROLLERS",
    "CONTROLLER_SETTINGS",
    "TARGET_SIGNAL",
    "Comparison",
    "ControllerSettingsError",
    "Progress",
    "UnknownControllerError",
    "check_settings",
    "check_supported",
    "compare",
    "make_controller",
    "settings_objects",
    "shift_context",
    "speed_phase_target",
    "write_figures",
]


CONTROLLERS = REGISTRY
"""Controller id -> :class:`shift_control.registry.ControllerSpec` (the registry: ``ramp``, ``pid``, ``mpc``,
``mimo_mpc``, ``pid_trajectory``); :func:`make_controller` builds one for a scenario."""

CONTROLLER_SETTINGS: dict[str, dict[str, type]] = {c: setting_types(c) for c in REGISTRY}
"""Controller id -> setting -> type (``float``, ``int`` or ``bool``) that :func:`make_controller` takes.

* ``ramp``: :class:`shift_control.ramps.RampSettings` (``t_speed`` is the speed-phase time).
* ``pid``: :class:`controllers.pid.PIDGains` (``kp``, ``ki``, ``kd``, ``tf``) and
  :class:`shift_control.pid_shift.PIDShiftSettings` (``speed_time`` is the target speed-phase duration).
* ``mpc``, ``mimo_mpc``: :class:`shift_control.mpc_tuning.MPCTuning` (``Np``, ``Nc``, ``q``,
  ``r_clutch``, ...), plus the gains of the fallback PID and the shared shift settings; ``mimo_mpc``
  and ``pid_trajectory`` also the planned trajectory's (``trajectory_handover_time``, ...).

Settings left out keep the controller's tuned defaults for the shift
(:func:`shift_control.tunings.default_tuning`).
"""


def shift_context(scenario: ShiftScenario, pedal: float) -> ShiftContext:
    """The :class:`shift_control.registry.ShiftContext` of ``scenario`` on the full powertrain.

    The shift plan at the operating point (:func:`bondshift.experiments.plan_for`), the pedal
    and grade held, the capacity limits of the engaged packs, the lock-up held closed, the
    powertrain's signal names, the full-load limit over the shift (planned trajectories) and
    the input inertia of the ramp baseline (engine, pump, turbine and the gearbox members
    rigid with the input, :func:`bondshift.scenarios.ramp_controller`).
    """
    from gearbox_models.shift_table import shift_elements_of_shift

    from .experiments import plan_for
    from .scenarios import _input_side_inertia, full_load_limit, signal_names

    p = scenario.params
    gb = p.gearbox
    off, on, stay = shift_elements_of_shift(scenario.from_gear, scenario.to_gear, gb)
    limits = {GEARBOX_PREFIX + e: gb.pack(e).max_dynamic_torque for e in (off, on, *stay)}
    signals = signal_names(p)
    return ShiftContext(plan_for(scenario), dt=scenario.dt, inputs={"pedal": pedal, "grade": scenario.grade},
                        capacity_limit=limits, held={LOCKUP: LOCKUP_CAPACITY}, element_prefix=GEARBOX_PREFIX,
                        signals=signals, params=p, max_engine_torque=full_load_limit(scenario),
                        input_inertia=p.engine_pump_inertia + p.turbine_inertia + _input_side_inertia(p))


def check_supported(name: str, scenario: ShiftScenario) -> None:
    """Raise :class:`shift_control.registry.UnsupportedShiftError` if ``name`` does not run ``scenario``'s shift type.

    One line naming the shift and what the controller runs (before anything is simulated).
    """
    _check_supported(name, scenario.shift_type, f"{scenario.from_gear}->{scenario.to_gear}")


def make_controller(name: str, scenario: ShiftScenario, pedal: float, overrides: Mapping[str, Any] | None = None,
                    *, max_engine_torque: float | None = None, **objects):
    """The controller ``name`` for ``scenario`` with the flat settings ``overrides`` applied: the one entry point.

    :func:`shift_control.registry.build` on :func:`shift_context`; :mod:`bondshift.experiments`,
    :mod:`bondshift.calibration`, the sweeps and every command build their controllers here.

    Parameters
    ----------
    name : str
        A registry id (:data:`CONTROLLERS`).
    scenario : ShiftScenario
    pedal : float
        Pedal of the operating point (:func:`bondshift.scenarios.initial_state`).
    overrides : mapping, optional
        Flat settings of :data:`CONTROLLER_SETTINGS` ``[name]`` (over the settings objects of their
        group when ``objects`` has them); the others keep the tuned defaults of the shift.
    max_engine_torque : float, optional
        The most engine torque the controller may ask for [N m] (a planned path's engine raise);
        default the engine's full load over the shift (:func:`bondshift.scenarios.full_load_limit`).
    objects
        Settings objects of :func:`shift_control.registry.build` (``settings``, ``gains``,
        ``tuning``, ``trajectory``, ``tuning_name``).

    Raises
    ------
    ControllerSettingsError
        For an unknown controller, an unknown setting or a value of the wrong type or range.
    shift_control.registry.UnsupportedShiftError
        When the controller does not run the scenario's shift type.
    """
    check_supported(name, scenario)
    context = shift_context(scenario, pedal)
    if max_engine_torque is not None:
        context = dataclasses.replace(context, max_engine_torque=float(max_engine_torque))
    return build(name, context, overrides, gearbox=scenario.params.gearbox.name, **objects)


TARGET_SIGNAL = "w_{}_target"
"""Name template of the speed-phase target in the results (``str.format`` with the oncoming element)."""


class Progress(Protocol):
    """What :func:`compare` reports progress to: ``progress(task, done, total)``.

    ``task`` is the controller about to be simulated, or ``"writing files"``; ``done`` the
    controllers finished so far, ``total`` the number of controllers.
    """

    def __call__(self, task: str, done: int, total: int) -> None: ...


def _speed_profile(controller):
    """The speed-phase profile a controller tracked (``value(t)``, ``t_start``, ``t_end``), or None.

    The closed-loop controllers of :mod:`shift_control.closed_loop` keep it in
    ``law.pid.profile`` (the MPCs' shadow PID holds their reference), the
    :class:`shift_control.pid_shift.PIDShiftController` in ``speed.profile``; the open-loop ramp has none.
    """
    law = getattr(controller, "law", None)
    holder = getattr(law, "pid", None) if law is not None else getattr(controller, "speed", None)
    return getattr(holder, "profile", None)


def speed_phase_target(controller, results, oncoming: str) -> np.ndarray | None:
    """The oncoming slip the controller's speed phase tracked, on the results' time grid [rad/s].

    The profile starts at the magnitude of the slip measured when the speed phase began and
    carries its sign here, so it overlays ``w_<oncoming>``; NaN before the profile starts and
    after the speed phase (or the profile) ends.

    Parameters
    ----------
    controller
        The controller after its run.
    results : simulator.results.Results
        The tidy results of the run (``w_<oncoming>`` in rad/s, the phases).
    oncoming : str
        Short name of the oncoming element, e.g. ``"Cl1"``.

    Returns
    -------
    numpy.ndarray or None
        None if the controller has no profile (open loop, or the speed phase never started).
    """
    profile = _speed_profile(controller)
    if profile is None:
        return None
    t = np.asarray(results.time, dtype=float)
    phase = results.phase("SPEED")
    end = min(profile.t_end, phase.end) if phase is not None else profile.t_end
    window = (t >= profile.t_start) & (t <= end)
    sign = 1.0 if float(np.interp(profile.t_start, t, results[f"w_{oncoming}"])) >= 0 else -1.0
    out = np.full(t.shape, np.nan)
    out[window] = sign * np.asarray(profile.value(t[window]), dtype=float)
    return out


def _with_target(run: ShiftRun, controller, oncoming: str) -> ShiftRun:
    """``run`` with the speed-phase target (:func:`speed_phase_target`) added to its results, if any."""
    target = speed_phase_target(controller, run.results, oncoming)
    if target is None:
        return run
    r = run.results
    name = TARGET_SIGNAL.format(oncoming)
    results = dataclasses.replace(
        r, signals={**r.signals, name: target}, units={**r.units, name: "rad/s"},
        descriptions={**r.descriptions, name: f"speed-phase target of the {oncoming} slip (the profile tracked)"},
    )
    return dataclasses.replace(run, results=results)


def _shift_name(scenario: ShiftScenario) -> str:
    """``"3->4 power-on upshift"`` (power-off at a non-positive engine torque; up/down from the ratios)."""
    from .scenarios import gear_numbers

    power = "power-on" if scenario.engine_torque > 0 else "power-off"
    old, new = gear_numbers(scenario.from_gear, scenario.params)[0], gear_numbers(scenario.to_gear, scenario.params)[0]
    kind = "upshift" if abs(new) < abs(old) else "downshift"
    return f"{scenario.from_gear}->{scenario.to_gear} {power} {kind}"


@dataclass(frozen=True)
class Comparison:
    """What :func:`compare` produced.

    Attributes
    ----------
    scenario : ShiftScenario
    runs : mapping of str to ShiftRun
        Controller name -> its run, in the order run; the results carry the speed-phase
        target (:data:`TARGET_SIGNAL`) for the closed-loop controllers.
    files : list of pathlib.Path
        Files written (empty without an output folder).
    settings : mapping of str to mapping
        Controller name -> the settings it was made with (only those given).
    label : str or None
        Free text describing the comparison (a scenario file's ``name``).
    """

    scenario: ShiftScenario
    runs: Mapping[str, ShiftRun]
    files: list[Path]
    settings: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)
    label: str | None = None

    def table(self) -> str:
        """The metrics of every controller as an aligned plain-text table."""
        keys = ["speed_phase_s", "torque_phase_s", "shift_time_s", "peak_jerk_mps3", "rms_jerk_mps3", "vdv_mps175",
                "clutch_energy_J", "output_torque_dip_pct", "constraint_violations", "solver_failures"]
        if any("torque_response_s" in r.metrics for r in self.runs.values()):  # a kick-down's
            keys.insert(3, "torque_response_s")
        head = f"{'metric':24s}" + "".join(f"{n:>12s}" for n in self.runs)
        lines = [head, "-" * len(head)]
        for k in keys:
            row = f"{k:24s}"
            for run in self.runs.values():
                v = run.metrics.get(k)
                finite = isinstance(v, (int, float)) and math.isfinite(v)
                row += f"{v:12.3g}" if finite else f"{'-':>12s}"
            lines.append(row)
        lines.append(f"{'completed':24s}" + "".join(
            f"{('no' if r.metrics.get('completed') is False else 'yes'):>12s}" for r in self.runs.values()))
        return "\n".join(lines)

    def failures(self) -> dict[str, str]:
        """Controller name -> why its shift failed, for the runs whose shift did not complete."""
        return {n: str(r.metrics.get("failure_reason") or "failed") for n, r in self.runs.items()
                if r.metrics.get("completed") is False}

    def failure_line(self) -> str | None:
        """One line naming every failed shift and why (None when all completed)."""
        failed = self.failures()
        if not failed:
            return None
        what = "; ".join(f"{n}: {reason}" for n, reason in failed.items())
        return f"failed shift {_shift_name(self.scenario)}: {what}{self._duration_hint(failed)}"

    def _duration_hint(self, failed: Mapping[str, str]) -> str:
        """``"; this shift needs about 5.2 s: give --duration 6"`` where a shift was cut off by a simulated time shorter
        than :func:`bondshift.shift_types.simulated_duration` (a coast upshift's speed phase takes seconds)."""
        from .shift_types import simulated_duration

        if not any("never locked within" in str(r) for r in failed.values()):
            return ""
        try:
            needed = simulated_duration(self.scenario)
        except ValueError:
            return ""
        if needed <= self.scenario.duration:
            return ""
        return f"; this shift needs about {needed:.1f} s: give --duration {math.ceil(needed)}"

    def description(self) -> dict[str, Any]:
        """The scenario as the ``scenario`` object of ``metrics.json`` (fields, name, controller settings)."""
        sc = self.scenario
        out = {k: v for k, v in asdict(sc).items() if k != "params"}
        out["name"] = _shift_name(sc)
        if self.label:
            out["description"] = self.label
        settings = {n: dict(v) for n, v in self.settings.items() if v}
        if settings:
            out["controller_settings"] = settings
        return out

    def document(self) -> dict[str, Any]:
        """The ``metrics.json`` document (validated against the schema), as ``--json`` prints it."""
        from .schema import metrics_document

        return metrics_document(self.description(), self.metrics_by_controller())

    def metrics_by_controller(self) -> dict[str, dict[str, Any]]:
        """Controller -> its metrics and the shift's type (what ``metrics.json`` and ``--json`` carry)."""
        kind = self.scenario.shift_type.value
        return {n: {**r.metrics, "shift_type": kind} for n, r in self.runs.items()}


def compare(
    scenario: ShiftScenario,
    controllers: Iterable[str] = ("ramp", "pid"),
    out_dir: str | Path | None = "bondshift-out",
    progress: Progress | None = None,
    settings: Mapping[str, Mapping[str, Any]] | None = None,
    label: str | None = None,
    figures: bool = True,
) -> Comparison:
    """Simulate ``controllers`` on ``scenario``; write metrics and figures to ``out_dir``.

    Parameters
    ----------
    scenario : ShiftScenario
    controllers : iterable of str
        Keys of :data:`CONTROLLERS`, in display order.
    out_dir : path-like or None
        Output folder (created); None: no files.
    progress : Progress, optional
        Called before each controller and before writing the files.
    settings : mapping of str to mapping, optional
        Controller name -> its settings (:data:`CONTROLLER_SETTINGS`); checked before anything runs.
    label : str, optional
        Description of the comparison, written as the scenario's ``description`` in ``metrics.json``.
    figures : bool
        Also write the figures (after the metrics); ``False`` writes the metrics only (the figures can
        follow with :func:`write_figures`).

    Returns
    -------
    Comparison

    Raises
    ------
    ControllerSettingsError
        For an unknown controller or bad settings (before any simulation).
    shift_control.registry.UnsupportedShiftError
        For a controller that does not run the scenario's shift type (before any simulation).
    """
    from gearbox_models.shift_table import shift_elements_of_shift
    from simulator.metrics import completion

    names = list(controllers)
    if not names:
        raise ValueError(f"no controller to compare; choose from {', '.join(CONTROLLERS)}")
    checked = {n: check_settings(n, (settings or {}).get(n)) for n in names}
    for n in names:  # an unsupported shift type is one line before anything is simulated
        check_supported(n, scenario)
    plant = build_plant(scenario.friction, scenario.params)
    _, pedal = initial_state(plant, scenario)
    _, oncoming, _ = shift_elements_of_shift(scenario.from_gear, scenario.to_gear, scenario.params.gearbox)
    runs = {}
    for i, n in enumerate(names):
        if progress:
            progress(n, i, len(names))
        controller = make_controller(n, scenario, pedal, checked[n])
        run = run_shift(scenario, controller, name=n)
        for key in ("step_time_median_us", "step_time_p99_us", "solver_failures"):
            value = getattr(controller, key, None)
            if value is not None:
                run.metrics[key] = value
        run.metrics.update(completion(run.results, run.metrics, oncoming))  # a failed shift says so
        runs[n] = _with_target(run, controller, oncoming)
    result = Comparison(scenario, runs, [], checked, label)
    if out_dir is not None:
        if progress:
            progress("writing files", len(names), len(names))
        result.files.extend(_write(result, out_dir))
        if figures:
            result.files.extend(write_figures(result, out_dir))
    return result


def _figure_window(runs, settle: float = 0.6) -> tuple[float, float] | None:
    """Time axis of the figures [s]: from the start to ``settle`` after the last phase of any run (None: all)."""
    ends = [ph.end for r in runs for ph in r.results.phases]
    if not ends:
        return None
    t_end = min(max(float(r.results.time[-1]) for r in runs), max(ends) + settle)
    return 0.0, t_end


def _signals(run: ShiftRun, oncoming: str, offgoing: str):
    """The :class:`~bondshift.plots.ShiftSignals` of a run (with its target if it has one)."""
    from .plots import ShiftSignals

    target = TARGET_SIGNAL.format(oncoming)
    signals = ShiftSignals.for_elements(oncoming, offgoing, target_speed=target if target in run.results else None)
    return signals.available(run.results)  # a record without commands or output speed draws without them


def write_figures(result: Comparison, out_dir: str | Path) -> list[Path]:
    """Write the shift figures of ``result`` (PNG and SVG, :func:`bondshift.plots.save_shift_figures`) to ``out_dir``.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    from gearbox_models.shift_table import shift_elements_of_shift

    from .plots import save_shift_figures

    scenario, runs = result.scenario, result.runs
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    off, on, _ = shift_elements_of_shift(scenario.from_gear, scenario.to_gear, scenario.params.gearbox)
    signals = {n: _signals(r, on, off) for n, r in runs.items()}
    figures = save_shift_figures({n: r.results for n, r in runs.items()}, signals, out,
                                 prefix=f"shift_{scenario.from_gear}{scenario.to_gear}",
                                 window=_figure_window(runs.values()))
    return [p for paths in figures.values() for p in paths]


def _write(result: Comparison, out_dir: str | Path) -> list[Path]:
    """Write ``metrics.json`` and ``metrics.csv`` of ``result`` to ``out_dir``."""
    from .schema import write_metrics

    runs = result.runs
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = [write_metrics(out / "metrics.json", result.description(), result.metrics_by_controller())]
    csv_path = out / "metrics.csv"
    keys = sorted({k for r in runs.values() for k, v in r.metrics.items() if not isinstance(v, dict)})
    from .files import atomic_output  # every output is replaced atomically (issue 17: no 0-byte files)

    with atomic_output(csv_path) as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["controller", *keys])
        for n, r in runs.items():
            w.writerow([n, *(r.metrics.get(k, "") for k in keys)])
    files.append(csv_path)
    return files
