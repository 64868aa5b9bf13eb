"""What ``bondshift cycle`` does once its options are parsed: run a drive cycle, write and print it.

The cycle is :func:`bondshift.cycle.run_cycle` on a built-in pedal profile
(:data:`bondshift.cycle.PROFILES`) or a CSV file (``time_s,pedal[,grade_rad]``), with the
PID or the ramp shift controller for every shift.  Written to the output folder:

* ``cycle_overview.png`` / ``.svg`` (:func:`cycle_figure`): pedal, gear, vehicle and engine
  speed over time, the shift phases shaded and every shift marked and named;
* ``cycle_shifts.csv``: one row per shift (the keys of :data:`SHIFT_COLUMNS`);
* ``cycle.json`` (:func:`cycle_document`): profile, controller, settings, the shifts with
  their metrics, the refused shifts, totals and the energy bookkeeping, validated against
  ``bondshift/schemas/cycle.schema.json`` (:func:`validate_cycle`).

Output: the per-shift table (:func:`bondshift.cycle.format_shift_table`), a totals line and
the files written; with ``--json`` the ``cycle.json`` document and nothing else on stdout.
A spinner goes to stderr while the cycle runs when stderr is a terminal and ``--json`` is off
(``run_cycle`` reports no progress, so it shows the elapsed time, not a fraction done).

``--calibration FILE`` (a sweep's calibration, :func:`bondshift.calibration.load_calibration`)
gives every shift of the cycle the settings the file names for the cycle's controller on that
gear pair (:func:`load_cycle_calibration`); the shifts it does not name run at the defaults, and
``cycle.json`` says which shifts were calibrated.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

from .cycle import CONTROLLER_KINDS, PROFILES, CycleError, CycleResult, CycleSettings, PedalProfile, get_profile
from .schema import MetricsSchemaError

__all__ = [
    "CYCLE_JSON",
    "FIGURE_STEM",
    "SCHEMA_VERSION",
    "SHIFTS_CSV",
    "SHIFT_COLUMNS",
    "SHIFT_TYPES",
    "CycleRun",
    "CycleSchemaError",
    "ResolvedProfile",
    "check_controller",
    "check_cycle_length",
    "cycle_document",
    "cycle_figure",
    "cycle_status",
    "load_cycle_calibration",
    "load_cycle_schema",
    "read_cycle",
    "resolve_profile",
    "run_cycle_command",
    "validate_cycle",
    "write_cycle_files",
]

SCHEMA_VERSION = 1
"""Version of the ``cycle.json`` shape."""

CYCLE_JSON = "cycle.json"
SHIFTS_CSV = "cycle_shifts.csv"
FIGURE_STEM = "cycle_overview"
"""File names written to the output folder (the figure as ``.png`` and ``.svg``)."""

SHIFT_TYPES = ("POUS", "PODS", "PFUS", "PFDS")
"""The four shift types, in the order the totals list them."""

SHIFT_COLUMNS = ("index", "shift", "from_gear", "to_gear", "type", "start_s", "end_s", "pedal", "engine_torque",
                 "engine_speed_rpm", "vehicle_speed_kmh", "speed_phase_s", "torque_phase_s", "peak_jerk_mps3",
                 "rms_jerk_mps3", "clutch_energy_J", "output_torque_dip_pct", "completed", "timeouts")
"""Keys of a shift in ``cycle.json`` and columns of ``cycle_shifts.csv``, in order."""

_SCHEMA_FILE = "cycle.schema.json"
_OTHER_CONTROLLERS = ("mpc", "mimo_mpc", "pid_multi")  # single-shift controllers of bondshift.compare


class CycleSchemaError(MetricsSchemaError):
    """A ``cycle.json`` document that does not match its schema (the message starts with the JSON path)."""


# ================================================================================ schema
@lru_cache(maxsize=1)
def _schema() -> dict[str, Any]:
    text = resources.files("bondshift").joinpath("schemas").joinpath(_SCHEMA_FILE).read_text(encoding="utf-8")
    return json.loads(text)


def load_cycle_schema() -> dict[str, Any]:
    """The ``cycle.json`` JSON Schema (draft 2020-12) as a dict (a fresh copy).

    Returns
    -------
    dict
        The parsed ``bondshift/schemas/cycle.schema.json`` (package data).
    """
    return copy.deepcopy(_schema())


def validate_cycle(document: Any, *, backend: str | None = None, source: str | None = None) -> None:
    """Check a ``cycle.json`` document against its schema.

    Parameters
    ----------
    document : object
        The parsed JSON document.
    backend : {"jsonschema"}, optional
        Kept for callers that name it: ``jsonschema`` is the only validator
        (:func:`bondshift.schema.schema_errors`).
    source : str, optional
        Named at the start of the error message (e.g. the file name).

    Raises
    ------
    CycleSchemaError
        If the document does not match (NaN and Infinity included): the JSON path of the
        first problem and what was expected there, e.g. ``$.shifts[0].type: expected one of
        "POUS", ...``.
    ValueError
        For a ``backend`` other than ``"jsonschema"``.
    """
    from .schema import check_backend, json_path, schema_errors

    check_backend(backend)
    errors = schema_errors(_schema(), document)
    if errors:
        seen: dict[tuple[str, str], None] = {}
        for e in sorted(errors, key=lambda e: [str(p) for p in e.path]):
            seen.setdefault((json_path(e.path), e.expected), None)
        raise CycleSchemaError(list(seen), source)


def read_cycle(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate a ``cycle.json``.

    Raises
    ------
    CycleSchemaError
        If the file is not JSON or does not match the schema (the message names the file).
    """
    path = Path(path)
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise CycleSchemaError([("$", f"expected a JSON document: {exc}")], str(path)) from None
    validate_cycle(document, source=str(path))
    return document


# ================================================================================ the options
def check_controller(name: str) -> str:
    """``name`` if a cycle can run it (:data:`bondshift.cycle.CONTROLLER_KINDS`).

    Raises
    ------
    bondshift.cycle.CycleError
        For any other name; the message lists the cycle's controllers and, for a
        single-shift controller (MPC, ...), where it does run.
    """
    if name in CONTROLLER_KINDS:
        return name
    hint = (f"; {name} runs single shifts only: bondshift simulate -c {name}" if name in _OTHER_CONTROLLERS
            else "")
    raise CycleError(f"unknown cycle controller {name!r}; a drive cycle runs {' or '.join(CONTROLLER_KINDS)} "
                     f"for every shift type{hint}")


def load_cycle_calibration(calibration: str | None, controller: str):
    """``--calibration FILE`` for a cycle run by ``controller``, or None without one.

    Raises
    ------
    bondshift.calibration.CalibrationError
        For a file that cannot be read or checked (the message names it and the key).
    bondshift.cycle.CycleError
        When the file calibrates no shift for ``controller`` (it would change nothing: the
        message lists what it does calibrate).
    """
    if calibration is None:
        return None
    from .calibration import load_calibration

    cal = load_calibration(calibration)
    mine = [f"{a}-{b}" for (a, b), entry in cal.shifts.items() if controller in entry.controllers]
    if not mine:
        have = ", ".join(f"{a}-{b} ({'/'.join(e.controllers)})" for (a, b), e in cal.shifts.items()) or "nothing"
        raise CycleError(f"--calibration {calibration} has no {controller} settings for any shift (it calibrates "
                         f"{have}); run the cycle with one of those controllers, or sweep the {controller}")
    return cal


@dataclass(frozen=True)
class ResolvedProfile:
    """A profile chosen on the command line: the profile, where it came from and its start."""

    profile: PedalProfile
    source: str
    file: str | None
    start: dict[str, Any]


def resolve_profile(name: str | None, csv_file: str | None) -> ResolvedProfile:
    """The profile of ``bondshift cycle [PROFILE] [--csv FILE]``.

    Parameters
    ----------
    name : str or None
        PROFILE: a built-in name (:data:`bondshift.cycle.PROFILES`) or a path ending in
        ``.csv``; None: ``--csv`` or else ``"thesis"``.
    csv_file : str or None
        ``--csv FILE``.

    Returns
    -------
    ResolvedProfile
        With the start the built-in profile is meant for (``{}`` for a CSV file: the
        :class:`bondshift.cycle.CycleSettings` defaults).

    Raises
    ------
    bondshift.cycle.CycleError
        When both PROFILE and ``--csv`` are given.
    bondshift.cycle.ProfileError
        For an unknown name (listing the built-in ones) or a bad CSV file (with the line).
    """
    if name is not None and csv_file is not None:
        raise CycleError(f"give a built-in PROFILE ({', '.join(PROFILES)}) or --csv FILE, not both "
                         f"(found {name!r} and --csv {csv_file})")
    spec = csv_file if csv_file is not None else (name if name is not None else "thesis")
    if csv_file is not None or spec.lower().endswith(".csv"):
        return ResolvedProfile(get_profile(Path(spec)), "csv", spec, {})
    prof = get_profile(spec)
    return ResolvedProfile(prof, "built-in", None, dict(PROFILES[spec][1]))


def check_cycle_length(chosen: ResolvedProfile, settings: CycleSettings) -> None:
    """Refuse a profile longer than :data:`bondshift.limits.MAX_CYCLE_DURATION_S` (or too many steps of ``dt``).

    Raises
    ------
    bondshift.cycle.CycleError
        Naming the CSV file (or the profile), its duration and the limit.
    """
    from .limits import MAX_CYCLE_DURATION_S, check_duration

    what = (f"--csv {chosen.file}: the profile (its last time_s)" if chosen.file is not None
            else f"profile {chosen.profile.name!r}")
    check_duration(float(chosen.profile.duration), MAX_CYCLE_DURATION_S, what, dt=settings.dt, error=CycleError,
                   hint="split it into several cycles")


# ================================================================================ the document
def _finite(x: Any) -> Any:
    if isinstance(x, bool) or x is None or isinstance(x, (str, int)):
        return x
    x = float(x)
    return x if math.isfinite(x) else None


def _shift_entry(row: Mapping[str, Any]) -> dict[str, Any]:
    a, b = row["shift"].split("->")
    out = {**row, "from_gear": a, "to_gear": b}
    for k in ("start_s", "end_s"):  # sample times: 2.28, not 2.2800000000000002
        out[k] = None if out[k] is None else round(float(out[k]), 9)
    return {k: _finite(out[k]) for k in SHIFT_COLUMNS}


def cycle_document(result: CycleResult, *, source: str = "built-in", file: str | None = None,
                   run_wall_time_s: float | None = None, calibration=None) -> dict[str, Any]:
    """The ``cycle.json`` document of a cycle (plain JSON data, valid against the schema).

    Parameters
    ----------
    result : bondshift.cycle.CycleResult
        The cycle.
    source : {"built-in", "csv"}
        Where the profile came from.
    file : str, optional
        The CSV file as given.
    run_wall_time_s : float, optional
        Wall time of ``run_cycle`` as a whole [s]; default the simulation's.
    calibration : bondshift.calibration.Calibration, optional
        The calibration the cycle ran with: the document's ``calibration`` names its file, the
        gear pairs it calibrates for the cycle's controller and the shifts that used it.

    Returns
    -------
    dict
        ``schema_version``, ``profile``, ``controller``, ``settings``, ``shifts``,
        ``refused``, ``totals`` and ``energy`` (see ``bondshift/schemas/cycle.schema.json``);
        non-finite numbers are null.

    Raises
    ------
    CycleSchemaError
        If the document does not match the schema (a bug, never the user's input).
    """
    prof = result.profile
    shifts = [_shift_entry(r) for r in result.shifts]
    by_type = {t: sum(s["type"] == t for s in shifts) for t in SHIFT_TYPES}
    done_by_type = {t: sum(s["type"] == t and s["completed"] for s in shifts) for t in SHIFT_TYPES}
    energy = {k: ({e: float(v) for e, v in val.items()} if isinstance(val, Mapping) else float(val))
              for k, val in result.energy.items()}
    document = {
        "schema_version": SCHEMA_VERSION,
        "profile": {"name": prof.name, "source": source, "file": file, "duration_s": prof.duration,
                    "breakpoints": len(prof.time), "max_pedal": max(prof.pedal),
                    "max_grade_rad": max(abs(g) for g in prof.grade)},
        "controller": result.controller,
        "settings": asdict(result.settings),
        "shifts": shifts,
        "refused": [{"time_s": float(t), "from_gear": a, "to_gear": b, "reason": " ".join(str(why).split())}
                    for t, a, b, why in result.refused],
        "totals": {
            "shifts": len(shifts),
            "completed": sum(bool(s["completed"]) for s in shifts),
            "timeouts": sum(int(s["timeouts"]) for s in shifts),
            "refused": len(result.refused),
            "by_type": by_type,
            "completed_by_type": done_by_type,
            "clutch_energy_J": float(sum(s["clutch_energy_J"] for s in shifts if s["clutch_energy_J"] is not None)),
            "simulated_time_s": float(result.results.time[-1]),
            "wall_time_s": float(result.wall_time_s),
            "run_wall_time_s": float(result.wall_time_s if run_wall_time_s is None else run_wall_time_s),
        },
        "energy": {k: _finite(v) if not isinstance(v, dict) else v for k, v in energy.items()},
        "calibration": None if calibration is None else {
            "file": calibration.path or None,
            "gear_pairs": sorted(f"{a}-{b}" for (a, b), e in calibration.shifts.items()
                                 if result.controller in e.controllers),
            "calibrated_shifts": [r.index for r in result.records if r.calibrated]},
    }
    validate_cycle(document)
    return document


# ================================================================================ the files
def cycle_figure(result: CycleResult, *, title: str | None = None):
    """The cycle overview: :func:`bondshift.plots.cycle_overview` plus the engine speed and the shifts named.

    Three panels over time: pedal [%] (the engine's, held during a shift, and the driver's
    dotted), the engaged gear, and vehicle speed [km/h] with the engine speed [rpm] on a
    second axis.  The shift phases are shaded; each shift is marked by a dashed line at its
    start on every panel and named (``1->2 POUS``) above the first.

    Parameters
    ----------
    result : bondshift.cycle.CycleResult
        The cycle.
    title : str, optional
        Default ``"drive cycle <profile>, <controller> shift controller"``.

    Returns
    -------
    matplotlib.figure.Figure
        :data:`bondshift.plots.CYCLE_FIGSIZE` (1200 x 720 pixels saved at the module's DPI);
        the added lines have the gids ``line-driver_pedal``, ``line-engine_speed`` and
        ``shift-<index>``.
    """
    import matplotlib
    from matplotlib.transforms import blended_transform_factory

    from .plots import STYLE, cycle_overview

    res = result.results
    title = title if title is not None else f"drive cycle {result.profile.name}, {result.controller} shift controller"
    fig = cycle_overview(res, title=title)
    pedal_ax, _, speed_ax = fig.axes[:3]
    with matplotlib.rc_context(STYLE):
        (line,) = pedal_ax.plot(res.time, 100.0 * res["driver_pedal"], color="#009E73", linestyle=":",
                                linewidth=1.0, label="driver")
        line.set_gid("line-driver_pedal")
        pedal_ax.legend(handles=[pedal_ax.get_lines()[0], line], labels=["engine", "driver"], loc="upper right",
                        ncols=2)
        engine_ax = speed_ax.twinx()
        engine_ax.grid(False)
        (line,) = engine_ax.plot(res.time, res["w_engine_rpm"], color="#D55E00", linewidth=1.0,
                                 label="engine speed")
        line.set_gid("line-engine_speed")
        engine_ax.set_ylabel("engine speed [rpm]", color="#D55E00")
        engine_ax.tick_params(axis="y", colors="#D55E00")
        speed_ax.legend(handles=[speed_ax.get_lines()[0], line], labels=["vehicle", "engine"], loc="upper left",
                        ncols=2)
        trans = blended_transform_factory(pedal_ax.transData, pedal_ax.transAxes)
        for s in result.shifts:
            for ax in fig.axes[:3]:
                mark = ax.axvline(s["start_s"], color="0.35", linestyle="--", linewidth=0.7, zorder=1)
                mark.set_gid(f"shift-{s['index']}")
            text = pedal_ax.text(s["start_s"], 1.02, f"{s['shift']}\n{s['type']}", transform=trans, ha="center",
                                 va="bottom", fontsize=7, color="0.2", clip_on=False)
            text.set_gid(f"shift-label-{s['index']}")
    return fig


def _csv_value(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    return v


def write_cycle_files(result: CycleResult, document: Mapping[str, Any], out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write the overview figure, ``cycle_shifts.csv`` and ``cycle.json``; return the paths.

    ``cycle.json`` is validated first; every file is replaced atomically
    (:func:`bondshift.files.atomic_output`: a temporary file, then renamed).  The CSV has a
    header of :data:`SHIFT_COLUMNS`, empty cells for missing metrics and ``true``/``false`` for ``completed``.

    Raises
    ------
    CycleSchemaError
        If ``document`` does not match the schema (nothing is written).
    """
    from .files import write_text_atomic
    from .plots import save_figure

    validate_cycle(document)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig = cycle_figure(result)
    files = save_figure(fig, out / FIGURE_STEM)
    table = io.StringIO()
    w = csv.writer(table)
    w.writerow(SHIFT_COLUMNS)
    for s in document["shifts"]:
        w.writerow([_csv_value(s[k]) for k in SHIFT_COLUMNS])
    files.append(write_text_atomic(out / SHIFTS_CSV, table.getvalue(), newline=""))
    text = json.dumps(document, indent=2, allow_nan=False, ensure_ascii=False) + "\n"
    files.append(write_text_atomic(out / CYCLE_JSON, text))
    return files


# ================================================================================ the command
@contextmanager
def cycle_status(description: str, *, enabled: bool | None = None, total: float | None = None
                 ) -> Iterator[Callable[..., None]]:
    """A progress bar (simulated seconds of ``total``) or a spinner, with the elapsed time, on stderr.

    Parameters
    ----------
    description : str
        What is running.
    enabled : bool, optional
        Show it; default when stderr is a terminal (:func:`bondshift.progress.is_terminal`).
    total : float, optional
        Simulated time of the run [s]: a bar with the simulated time done; None: a spinner.

    Yields
    ------
    callable
        ``update(description=None, completed=None)``: what is running now and, with a total,
        how many simulated seconds are done (does nothing when the display is off).
    """
    from .progress import is_terminal

    if not (is_terminal() if enabled is None else enabled):
        yield lambda description=None, completed=None: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    columns = [SpinnerColumn(), TextColumn("{task.description}")]
    if total is not None:
        columns += [BarColumn(), TextColumn("{task.completed:.1f}/{task.total:.1f} s simulated")]
    bar = Progress(*columns, TimeElapsedColumn(), console=Console(stderr=True), transient=False)
    task = bar.add_task(description, total=total)

    def update(description: str | None = None, completed: float | None = None) -> None:
        bar.update(task, **({} if description is None else {"description": description}),
                   **({} if completed is None else {"completed": completed}))

    with bar:
        yield update
        bar.update(task, description=f"{description}: done", total=total or 1, completed=total or 1)


@dataclass(frozen=True)
class CycleRun:
    """What ``bondshift cycle`` produced: the result, its document and the files written."""

    result: CycleResult
    document: dict[str, Any]
    files: list[Path]


def _powertrain(gearbox: str | None):
    """The default powertrain, around ``gearbox`` when one is named."""
    from dataclasses import replace

    from gearbox_models.gearboxes import load_gearbox
    from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN

    return DEFAULT_POWERTRAIN if not gearbox else replace(DEFAULT_POWERTRAIN, gearbox=load_gearbox(gearbox))


def run_cycle_command(profile: str | None = None, *, controller: str = "pid", csv_file: str | None = None,
                      calibration: str | None = None, out: str | os.PathLike[str] = "bondshift-out",
                      as_json: bool = False, start_gear: str | None = None, start_speed: float | None = None,
                      echo=None, gearbox: str | None = None) -> CycleRun:
    """Run ``bondshift cycle``: check the options, simulate, write the files, print.

    Parameters
    ----------
    profile : str, optional
        PROFILE (a built-in name or a ``.csv`` path); default ``"thesis"`` without ``--csv``.
    controller : str
        ``pid`` or ``ramp``.
    csv_file : str, optional
        ``--csv FILE`` (``time_s,pedal[,grade_rad]``).
    calibration : str, optional
        ``--calibration FILE``: the sweep's settings per gear pair (:func:`load_cycle_calibration`).
    out : path-like
        Output folder.
    as_json : bool
        Print the ``cycle.json`` document only (no table, no spinner).
    start_gear, start_speed : optional
        Override the start (gear; engine speed [rpm]) of the built-in profile, or the
        :class:`bondshift.cycle.CycleSettings` defaults for a CSV profile.
    echo : callable, optional
        Prints a line to stdout (default :func:`typer.echo`).
    gearbox : str, optional
        ``--gearbox``: a library gearbox or a gearbox file (default the thesis' 7-speed).

    Returns
    -------
    CycleRun

    Raises
    ------
    bondshift.cycle.CycleError
        For a controller a cycle cannot run, a calibration without its settings, PROFILE together with
        ``--csv``, a bad start, or a run that fails.
    bondshift.cycle.ProfileError
        For an unknown profile or a bad CSV file.
    """
    from .cycle import run_cycle

    if echo is None:
        import typer

        echo = typer.echo
    check_controller(controller)
    cal = load_cycle_calibration(calibration, controller)
    chosen = resolve_profile(profile, csv_file)
    start = dict(chosen.start)
    if start_gear is not None:
        start["start_gear"] = str(start_gear)
    if start_speed is not None:
        start["start_engine_speed_rpm"] = float(start_speed)
    settings = CycleSettings(**start)
    prof = chosen.profile
    check_cycle_length(chosen, settings)
    with cycle_status(f"simulating the {prof.name} cycle with the {controller}",
                      enabled=False if as_json else None, total=prof.duration) as status:
        t0 = time.perf_counter()
        result = run_cycle(prof, controller, settings=settings, calibration=cal, params=_powertrain(gearbox),
                           progress=lambda t, _total: status(completed=t))
        run_wall = time.perf_counter() - t0
        status("writing files")
        document = cycle_document(result, source=chosen.source, file=chosen.file, run_wall_time_s=run_wall,
                                  calibration=cal)
        files = write_cycle_files(result, document, out)
    if as_json:
        echo(json.dumps(document, indent=2, allow_nan=False))
        return CycleRun(result, document, files)
    tot = document["totals"]
    echo(f"drive cycle {prof.name} ({prof.duration:g} s), {controller}: start in gear {settings.start_gear} at "
         f"{settings.start_engine_speed_rpm:g} rpm")
    echo(result.table())
    for r in document["refused"]:
        echo(f"refused at {r['time_s']:.2f} s: {r['from_gear']}->{r['to_gear']}: {r['reason']}")
    kinds = ", ".join(f"{n} {t}" for t, n in tot["by_type"].items() if n)
    energy = document["energy"]
    echo(f"{tot['shifts']} shifts ({kinds or 'none'}), {tot['completed']} completed, {tot['refused']} refused; "
         f"clutch energy {tot['clutch_energy_J']:.0f} J of {energy['engine_work_J']:.0f} J engine work; simulated "
         f"{tot['simulated_time_s']:g} s in {tot['wall_time_s']:.1f} s ({run_wall:.1f} s with set-up)")
    echo(f"wrote {len(files)} files to {out}/")
    return CycleRun(result, document, files)
