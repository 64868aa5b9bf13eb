"""The ``bondshift`` command line.

Every error a user can cause ends in one readable line on stderr and a non-zero exit code;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Annotated


def _interrupted_at_start_up(signum, frame) -> None:  # pragma: no cover - exercised by a subprocess test
    """Ctrl-C while the console script loads its modules: one line and exit 130, not a traceback."""
    os.write(2, b"interrupted\n")
    os._exit(130)


if os.path.basename(sys.argv[0]).removesuffix(".exe") == "bondshift":  # the console script only, not importers
    signal.signal(signal.SIGINT, _interrupted_at_start_up)

import typer  # noqa: E402  (after the start-up handler: importing the command line takes seconds)

from . import __version__  # noqa: E402

app = typer.Typer(
    name="bondshift",
    help="Bond graphs to gear-shift controllers: derive, generate code, simulate and control.\n\n"
    "Example: `bondshift demo`, then `bondshift compare --scenario examples/scenario-3-4.toml`",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts are plain: "[rpm]" is a unit, not a rich style tag
)

_state = {"debug": False}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"bondshift {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks instead of one-line errors.")] = False,
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    _state["debug"] = debug


@app.command()
def demo() -> None:
    """Run the main demo: derive the gearbox, compare shift controllers on a 3 -> 4 upshift.

    Writes shift diagrams (PNG, SVG) and metrics (CSV, JSON) to ./bondshift-out/.

    Example: `bondshift demo`
    """
    from .demo import run_demo

    run_demo()


def _either(names: tuple[str, ...]) -> str:
    """``"a, b or c"``."""
    return f"{', '.join(names[:-1])} or {names[-1]}" if len(names) > 1 else names[0]


CONTROLLER_IDS = ("ramp", "pid", "mpc", "mimo_mpc", "pid_trajectory")
"""The controller ids named in ``simulate --help`` (``shift_control.registry.CONTROLLERS``, which a test compares;
written out so that ``--help`` does not import the registry and numpy, ~0.5 s)."""

ADAPTING_IDS = ("mimo_mpc", "mpc", "pid")
"""The ids ``adapt --help`` names (``bondshift.adapt.ADAPTING_CONTROLLERS``, compared by the same test)."""

FRICTION_LAWS = ("coulomb", "viscous", "stribeck", "karnopp")
"""The friction laws ``--friction`` names (``gearbox_models.friction.FRICTION_MODELS``, compared by the test)."""

_FROM = typer.Option("--from", help="Gear before the shift.")
_TO = typer.Option("--to", help="Gear after the shift.")
_SPEED = typer.Option("--speed", help="Engine speed before the shift [rpm].")
_TORQUE = typer.Option("--torque", help="Engine torque before the shift [N m].")
_PEDAL = typer.Option("--pedal", help="Pedal 0..1 instead of --torque: the engine torque of the map at --speed "
                      "(0: pedal released, the power-off shift at the engine's drag).")
_FRICTION = typer.Option("--friction", help=f"Friction model: {', '.join(FRICTION_LAWS)}.")
_DT = typer.Option("--dt", help="Controller sample time [s].")
_DURATION = typer.Option("--duration", help="Simulated time [s].")
_OUT = typer.Option("-o", "--out", help="Output folder for figures and metrics, used as given. Without -o, each run "
                    "writes to a new folder of its own, bondshift-out/COMMAND-SHIFT-TIME/, linked as "
                    "bondshift-out/latest.")
_GEARBOX = typer.Option("--gearbox", help="Gearbox: a library name (seven-speed, zf-8hp70) or a gearbox file "
                        "(.toml/.yaml); default the thesis' seven-speed.")
_JSON = typer.Option("--json", help="Print the metrics.json document on stdout (nothing else; no progress bar).")
_NO_FIGURES = typer.Option("--no-figures", help="Write the metrics only (metrics.json, metrics.csv), no diagrams: "
                           "about 1 s faster. Without it the diagrams are written after the metrics and the table "
                           "(by a second process when a core is free).")
_CALIBRATION = typer.Option(
    "--calibration", help="Calibration file (.toml or .json) of `bondshift sweep` or `bondshift tune`, or a folder of "
    "them: the settings it gives a controller on this shift replace the controller's tuned defaults. Repeatable (one "
    "file per controller); a file of another gearbox or shift type is refused (a folder's are passed over).")
_SCENARIO = typer.Option("--scenario", help="Scenario file (.toml, .yaml or .json): operating point, controllers "
                         "and their settings. Options given on the command line override the file.")


@app.command()
def simulate(
    ctx: typer.Context,
    controller: Annotated[
        str, typer.Option("--controller", "-c", help=f"{_either(CONTROLLER_IDS)}.")
    ] = "pid",
    from_gear: Annotated[str, _FROM] = "3",
    to_gear: Annotated[str, _TO] = "4",
    speed: Annotated[float, _SPEED] = 2500.0,
    torque: Annotated[float, _TORQUE] = 250.0,
    pedal: Annotated[float | None, _PEDAL] = None,
    friction: Annotated[str, _FRICTION] = "coulomb",
    dt: Annotated[float, _DT] = 0.01,
    duration: Annotated[float, _DURATION] = 3.0,
    gearbox: Annotated[str, _GEARBOX] = "",
    scenario: Annotated[str | None, _SCENARIO] = None,
    out: Annotated[str, _OUT] = "bondshift-out",
    as_json: Annotated[bool, _JSON] = False,
    no_figures: Annotated[bool, _NO_FIGURES] = False,
    calibration: Annotated[list[str] | None, _CALIBRATION] = None,
) -> None:
    """Simulate one shift (any type, any gearbox) with one controller and write its diagram and metrics.

    Examples: `bondshift simulate -c pid`, `bondshift simulate -c ramp --from 2 --to 3 --speed 3000`,
    `bondshift simulate -c pid --gearbox zf-8hp70 --from 7 --to 8`,
    `bondshift simulate --scenario examples/scenario-3-4.toml -c pid --json`,
    `bondshift simulate -c pid --calibration calibration.toml` (written by `bondshift sweep` or `bondshift tune`)
    """
    from .shift_command import run_shift_command

    _exit_if_failed(run_shift_command(ctx, [controller], controller_param="controller", scenario_path=scenario,
                                      out=out, as_json=as_json, single=True, figures=not no_figures,
                                      calibrations=calibration or ()))


EXIT_FAILED_SHIFT = 1
"""Exit status of ``simulate``/``compare`` when a run's shift failed (its files and table are still written)."""


def _exit_if_failed(result) -> None:
    """One line on stderr and exit status 1 when a shift of ``result`` (a Comparison) failed."""
    line = result.failure_line()
    if line:
        typer.echo(line, err=True)
        raise typer.Exit(EXIT_FAILED_SHIFT)


@app.command()
def compare(
    ctx: typer.Context,
    controllers: Annotated[str, typer.Option("--controllers", help="Comma-separated controller names.")] = "ramp,pid",
    from_gear: Annotated[str, _FROM] = "3",
    to_gear: Annotated[str, _TO] = "4",
    speed: Annotated[float, _SPEED] = 2500.0,
    torque: Annotated[float, _TORQUE] = 250.0,
    pedal: Annotated[float | None, _PEDAL] = None,
    friction: Annotated[str, _FRICTION] = "coulomb",
    dt: Annotated[float, _DT] = 0.01,
    duration: Annotated[float, _DURATION] = 3.0,
    gearbox: Annotated[str, _GEARBOX] = "",
    scenario: Annotated[str | None, _SCENARIO] = None,
    out: Annotated[str, _OUT] = "bondshift-out",
    as_json: Annotated[bool, _JSON] = False,
    no_figures: Annotated[bool, _NO_FIGURES] = False,
    calibration: Annotated[list[str] | None, _CALIBRATION] = None,
) -> None:
    """Compare controllers on one shift: a metrics table, diagrams and an overlay.

    Examples: `bondshift compare --controllers ramp,pid --speed 3000`,
    `bondshift compare --gearbox my-gearbox.toml --from 1 --to 2`,
    `bondshift compare --scenario examples/scenario-3-4.toml --json > metrics.json`,
    `bondshift compare --controllers pid,mimo_mpc --from 6 --to 7 --calibration mimo_mpc-seven-speed-pous-6-7.toml`
    (written by `bondshift tune`)
    """
    from .shift_command import run_shift_command

    names = [c.strip() for c in controllers.split(",") if c.strip()]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated or not names:
        _usage_error(f"--controllers {controllers!r}: " + (f"{', '.join(repeated)} is named twice; name each "
                     "controller once" if repeated else "name at least one controller, e.g. ramp,pid"))
    _exit_if_failed(run_shift_command(ctx, names, controller_param="controllers", scenario_path=scenario, out=out,
                                      as_json=as_json, figures=not no_figures, calibrations=calibration or ()))


CYCLE_PROFILES = ("thesis", "short")
"""The built-in pedal profiles named in ``cycle --help`` (the keys of ``bondshift.cycle.PROFILES``, which a test
compares; written out so that ``--help`` does not import the drive cycle, ~1.4 s)."""


@app.command()
def cycle(
    ctx: typer.Context,
    profile: Annotated[
        str | None,
        typer.Argument(metavar="PROFILE", show_default=False,
                       help=f"Built-in pedal profile: {', '.join(CYCLE_PROFILES)} (default thesis); or a .csv file, "
                       "as --csv; or a built-in speed trace driven from standstill: wltc3b (WLTC class 3b, 1800 s), "
                       "nedc."),
    ] = None,
    controller: Annotated[
        str, typer.Option("--controller", "-c", help="Shift controller of every shift (a registry id that runs every "
                          "shift type): pid, mimo_mpc or ramp.")
    ] = "pid",
    csv_file: Annotated[
        str | None,
        typer.Option("--csv", help="Pedal profile from a CSV file instead of PROFILE: header time_s,pedal[,grade_rad] "
                     "(time in s from 0, pedal 0..1, road grade in rad)."),
    ] = None,
    start_gear: Annotated[
        str | None, typer.Option("--start-gear", help="Gear at t = 0 (default: the built-in profile's; 2 for a CSV).")
    ] = None,
    start_speed: Annotated[
        float | None,
        typer.Option("--start-speed", help="Engine speed at t = 0 in rpm (default: the built-in profile's; 2000 for a "
                     "CSV). The car starts rolling, never from rest."),
    ] = None,
    speed_trace: Annotated[
        str | None,
        typer.Option("--speed-trace", help="Drive a speed trace from standstill (driver model with pedal and brake): a "
                     "CSV file with the header time_s,speed_kmh[,grade_rad]; checked before the drive (time, gaps, "
                     "speeds the car cannot reach)."),
    ] = None,
    calibration: Annotated[
        str | None,
        typer.Option("--calibration", help="Calibration file (.toml or .json) of a sweep or `bondshift tune`, or a "
                     "folder of them (`bondshift tune --all --write DIR`): every shift of the cycle runs with the "
                     "settings named for the controller on its gear pair and type, the others at the defaults; "
                     "cycle.json lists the calibrated shifts."),
    ] = None,
    out: Annotated[str, _OUT] = "bondshift-out",
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the cycle.json document on stdout (nothing else; no progress).")
    ] = False,
    gearbox: Annotated[str, _GEARBOX] = "",
) -> None:
    """Drive a pedal profile through the whole powertrain: the schedule picks the gears, a PID or ramp runs each shift.

    Prints the per-shift metrics table; writes cycle_overview.png/.svg, cycle_shifts.csv and cycle.json to OUT.

    The figure: pedal, gear, vehicle and engine speed, every shift marked and named.

    cycle.json: profile, settings, shifts, totals, energy (schema bondshift/schemas/cycle.schema.json).

    A speed trace (wltc3b, nedc, --speed-trace FILE) is driven from standstill: the figure shows speed against the
    trace, gear, engine speed, pedal and brake, output torque and pack temperatures; cycle.json adds the GTR 15 trace
    error (trace.violations, trace.violation_time_s) and peak_temperature_C per pack.

    Examples: `bondshift cycle`, `bondshift cycle short -c ramp -o out`,
    `bondshift cycle --csv drive.csv --start-gear 2 --start-speed 1800 --json`, `bondshift cycle wltc3b --json`
    """
    from pathlib import Path

    from .cycle_command import run_cycle_command
    from .run_folder import link_latest, output_folder
    from .shift_command import given_on_command_line

    out_dir, run = output_folder(out, "out" in given_on_command_line(ctx), "cycle",
                                 Path(speed_trace or csv_file or profile or "thesis").stem)
    run_cycle_command(profile, controller=controller, csv_file=csv_file, calibration=calibration, out=out_dir,
                      as_json=as_json, start_gear=start_gear, start_speed=start_speed, gearbox=gearbox or None,
                      speed_trace=speed_trace)
    if run:
        link_latest(out_dir)


@app.command()
def derive(
    model: Annotated[str, typer.Argument(help="Model or gearbox name (see `bondshift models`), a .json/.yaml "
                                              "bond-graph file or a .toml/.yaml gearbox file.")],
    latex: Annotated[bool, typer.Option("--latex", help="Print the equations as LaTeX.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON document instead of text.")] = False,
    mode: Annotated[
        list[str] | None, typer.Option("--mode", help="Switched element modes, ELEMENT=MODE[,ELEMENT=MODE...] "
                                                      "(repeatable; a bare name means locked).")
    ] = None,
) -> None:
    """Assign causality and derive the state equations of a model or a gearbox.

    Examples: `bondshift derive seven-speed`, `bondshift derive seven-speed --latex`,
    `bondshift derive zf-8hp70 --mode A=locked,B=locked`, `bondshift derive my-gearbox.toml`,
    `bondshift derive dc-motor-gear --json`
    """
    if latex and as_json:
        _usage_error("--latex and --json are two output formats: give one of them")
    from .gearbox_command import derive_text

    typer.echo(derive_text(model, mode, latex=latex, as_json=as_json))


@app.command()
def controllers(
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON document instead of text.")] = False,
) -> None:
    """List the shift controllers by id: what each runs (shift types) and the tunings it ships with.

    The ids are what every command (-c, --controllers), sweep spec and calibration file names.

    Examples: `bondshift controllers`, `bondshift controllers --json`
    """
    from .controllers_command import controllers_text

    typer.echo(controllers_text(as_json=as_json))


@app.command()
def gears(
    gearbox: Annotated[str, typer.Argument(help="Gearbox name (seven-speed, zf-8hp70) or a gearbox file.")],
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON document instead of text.")] = False,
) -> None:
    """Propose the shift table of a gearbox from its topology: every engagement combination derived and classified.

    Prints the forward gears by ratio, reverse and neutral, the ratio steps and spread, the single-swap shifts,
    and (when the gearbox has a table) whether its table is among the proposals.

    Examples: `bondshift gears zf-8hp70`, `bondshift gears my-gearbox.toml --json`
    """
    from .gearbox_command import gears_text

    typer.echo(gears_text(gearbox, as_json=as_json))


@app.command()
def draw(
    model: Annotated[str, typer.Argument(help="Model name (see `bondshift models`) or a .json/.yaml file.")],
    output: Annotated[
        str, typer.Option("-o", "--output", help="Output file: .svg, .png, .pdf or .dot.")
    ] = "bondgraph.svg",
    mode: Annotated[
        list[str] | None, typer.Option("--mode", help="Switched element mode, ELEMENT=MODE (repeatable).")
    ] = None,
    plain: Annotated[bool, typer.Option("--no-causality", help="Draw without causal strokes.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Replace the output file if it exists.")] = False,
) -> None:
    """Draw a bond graph with its causal strokes (Graphviz).

    Derivative-causality storage is drawn dashed red, states double-bordered blue.

    Examples: `bondshift draw seven-speed -o gearbox.svg`,
    `bondshift draw seven-speed --mode Cl2=locked --mode Cl3=locked -o third.svg`
    """
    from bondgraph.drawing import DrawingError
    from bondgraph.drawing import draw as draw_graph

    from .files import atomic_output, refuse_overwrite
    from .models import load_model, parse_mode

    refuse_overwrite(output, force, "-o")
    graph = load_model(model)
    subject = graph if plain else graph.causality(parse_mode(mode))
    with atomic_output(output) as tmp:  # a killed draw leaves no half-written file
        try:
            draw_graph(subject, tmp, title=graph.name)
        except DrawingError as exc:  # name the user's file, not the temporary one
            raise DrawingError(str(exc).replace(str(tmp), str(output))) from None
    typer.echo(f"wrote {output}")


def _mount_sweeps() -> None:
    from .sweep_cli import sweep_app, sweep_command

    app.command("sweep")(sweep_command)
    app.add_typer(sweep_app, name="sweeps")


_mount_sweeps()


def _mount_export() -> None:
    from .export_cli import export_app

    app.add_typer(export_app, name="export")


_mount_export()


@app.command()
def adapt(
    shift: Annotated[str, typer.Option("--shift", help="The shift FROM-TO, any single swap (3-4, 5-4 ...).")] = "3-4",
    shift_type: Annotated[
        str | None,
        typer.Option("--type", help="POUS, PODS, PFUS or PFDS: without --torque/--pedal/--speed, the type's operating "
                     "point of experiment 6; with them, checked against the type they give."),
    ] = None,
    speed: Annotated[float | None, typer.Option("--speed", help="Engine speed before the shift [rpm].")] = None,
    torque: Annotated[float | None, _TORQUE] = None,
    pedal: Annotated[float | None, _PEDAL] = None,
    gearbox: Annotated[str, _GEARBOX] = "",
    controller: Annotated[str, typer.Option("--controller", "-c", help=f"{_either(ADAPTING_IDS)}.")] = "mimo_mpc",
    vary: Annotated[
        list[str] | None,
        typer.Option("--vary", help="Plant variation KEY=VALUE (repeatable): friction, friction_spread, "
                     "friction_drift, actuator_lag, fill_volume, torque_estimate, speed_noise [rpm], "
                     "clutch_torque_sensor (0: observed), seed."),
    ] = None,
    shifts: Annotated[int, typer.Option("--shifts", help="Consecutive shifts in the sequence.")] = 10,
    no_adapt: Annotated[bool, typer.Option("--no-adapt", help="No shift-to-shift learning (online estimation "
                                                               "still acts).")] = False,
    state: Annotated[
        str | None, typer.Option("--state", help="Adaptation state file (JSON): loaded if it exists, written after.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the JSON document (nominal, shifts).")] = False,
) -> None:
    """Run consecutive shifts on a varied plant with online estimation and shift-to-shift adaptation.

    Examples: `bondshift adapt --shift 3-4 -c mimo_mpc --vary friction=0.8 --vary torque_estimate=1.2 --shifts 10`,
    `bondshift adapt -c pid --vary fill_volume=1.2 --no-adapt --json`, `bondshift adapt --shift 5-4 --type PFDS`
    """
    from .adapt import run_command

    typer.echo(run_command(shift, controller, vary or [], shifts, not no_adapt, state, as_json, shift_type=shift_type,
                           speed=speed, torque=torque, pedal=pedal, gearbox=gearbox))


@app.command("learn-drive")
def learn_drive(
    state: Annotated[str, typer.Option("--state", help="Adaptation state file (JSON) to write; loaded first if it "
                                                       "exists, and the drive goes on learning it.")],
    gearbox: Annotated[str, _GEARBOX] = "",
    controller: Annotated[str, typer.Option("--controller", "-c", help=f"{_either(ADAPTING_IDS)}.")] = "mimo_mpc",
    vary: Annotated[
        list[str] | None,
        typer.Option("--vary", help="Plant variation KEY=VALUE (repeatable), as for adapt."),
    ] = None,
    pedal: Annotated[float, typer.Option("--pedal", help="Pedal 0..1 of the upshifts (a light throttle).")] = 0.2,
    speed: Annotated[float, typer.Option("--speed", help="Engine speed at which each upshift starts [rpm].")] = 2000.0,
    rounds: Annotated[int, typer.Option("--rounds", help="Times the drive is repeated.")] = 2,
    no_coast: Annotated[bool, typer.Option("--no-coast", help="Upshifts only: no coasting down through the "
                                                              "gears after them.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the JSON document (drive, shifts, cells).")] = False,
) -> None:
    """Teach a TCU its cells before the first road shift: every upshift at a light pedal, then every coast downshift.

    The service procedure of a new or repaired transmission (a "drive learn"), on the varied plant; the state it
    writes is what `bondshift adapt --state FILE` starts from.  Example:
    `bondshift learn-drive --state car.json --vary friction=0.8 --vary speed_noise=2`, then
    `bondshift adapt --state car.json --shift 3-4 --vary friction=0.8 --vary speed_noise=2 --shifts 1`.
    """
    from .learn_drive import LearnDrive, learn_command

    drive = LearnDrive(pedal=pedal, speed_rpm=speed, rounds=rounds, coast_downshifts=not no_coast)
    typer.echo(learn_command(controller, vary or [], state, gearbox=gearbox, drive=drive, as_json=as_json))


TUNABLE_IDS = ("pid", "mpc", "mimo_mpc")
"""The ids ``tune --help`` names (``bondshift.tune_command.TUNABLE``, compared by the startup test)."""
TUNE_NOISE_RPM = 2.0
"""``tune --noise``'s default (``bondshift.results.TUNING_NOISE_RPM``, compared by the startup test)."""


@app.command()
def tune(
    controller: Annotated[str, typer.Option("--controller", "-c", help=f"{_either(TUNABLE_IDS)}.")] = "mimo_mpc",
    shift: Annotated[str, typer.Option("--shift", help="The shift FROM-TO, e.g. 6-7 or 5-4.")] = "3-4",
    shift_type: Annotated[
        str | None, typer.Option("--type", help="POUS, PODS, PFUS or PFDS; default the power-on type of the "
                                 "shift's direction, or what --point gives.")
    ] = None,
    gearbox: Annotated[str, _GEARBOX] = "",
    point: Annotated[
        list[str] | None,
        typer.Option("--point", help="Operating point RPM:TORQUE (e.g. 2500:250) or RPM:coast (pedal released); "
                     "repeatable; the cost is the mean over them. Default: the type's two points of experiment 6.")
    ] = None,
    screen: Annotated[int, typer.Option("--screen", help="Points screened before Nelder-Mead (x0 and Sobol).")] = 16,
    evaluations: Annotated[int, typer.Option("--evaluations", help="Cost evaluations in all (each simulates "
                                             "the shift at every point).")] = 80,
    write: Annotated[
        str | None, typer.Option("--write", help="The tuning file to write (default ./CONTROLLER-GEARBOX-TYPE-FROM-"
                                 "TO.toml); with --all the folder the files go to (default .).")
    ] = None,
    every: Annotated[bool, typer.Option("--all", help="Every shift between neighbouring gears, up and down, each "
                                        "power-on and power-off, at its type's two points: one file each.")] = False,
    noise: Annotated[float, typer.Option("--noise", help="Speed-sensor noise [rpm, 1 sigma]: each point runs on "
                                         "exact speeds and once more with it, as the shipped tunings are found (0: "
                                         "exact speeds only).")] = TUNE_NOISE_RPM,
    noise_draws: Annotated[int, typer.Option("--noise-draws", help="Noisy runs per point, each a draw of its own; "
                                             "their mean weighs as much as the exact run's (1-8).")] = 1,
    skips: Annotated[bool, typer.Option("--skips", help="With --all: also every shift that skips gears and one "
                                        "element swap makes (e.g. 7-5), up and down.")] = False,
    workers: Annotated[int, typer.Option("--workers", help="With --all: Dask worker processes of a LocalCluster "
                                         "(1: in this process).")] = 1,
    scheduler: Annotated[str | None, typer.Option("--scheduler", help="With --all: a running Dask scheduler "
                                                  "(tcp://HOST:PORT) instead of a LocalCluster.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON (no progress bar).")] = False,
) -> None:
    """Tune a controller for one shift of any gearbox by the procedure of the shipped tunings; write a tuning file.

    The search (log-scale Sobol screening, then bounded Nelder-Mead) minimises the project's shift cost
    (peak jerk, clutch heat, speed tracking, speed-phase duration, violations) averaged over the operating
    points. The file is a calibration file: apply it with `simulate --calibration FILE` or
    `compare --calibration FILE`.

    Examples: `bondshift tune -c mimo_mpc --shift 6-7 --gearbox zf-8hp70`,
    `bondshift tune -c pid --shift 5-4 --type PFDS --point 1500:coast --evaluations 40`,
    `bondshift tune -c mimo_mpc --shift 1-2 --gearbox my-gearbox.toml --write my-1-2.toml`,
    `bondshift tune -c mimo_mpc --gearbox my-gearbox.toml --all --write tunings/` (then `--calibration tunings/`),
    `bondshift tune -c pid --all --skips --write tunings/` (the shifts that skip gears too)
    """
    import json

    if every:
        from .tune_command import run_tune_all

        given = [n for n, v in (("--type", shift_type), ("--point", point)) if v]
        if given:
            _usage_error(f"--all tunes every shift at its type's points; leave out {' and '.join(given)}")
        typer.echo(run_tune_all(controller, gearbox, write or ".", screen, evaluations, as_json, workers=workers,
                                scheduler=scheduler, skips=skips, noise_rpm=noise, noise_draws=noise_draws))
        return
    if skips:
        _usage_error("--skips adds the shifts that skip gears to --all; one shift is named by --shift")
    if workers != 1 or scheduler is not None:
        _usage_error("--workers and --scheduler spread the shifts of --all; one shift's search runs in this process")

    from .files import write_text_atomic
    from .progress import evaluation_progress
    from .tune_command import (
        default_path,
        document,
        evaluations_of,
        run_tune,
        summary_line,
        tune_request,
        tuning_file_text,
    )

    req = tune_request(controller, shift, shift_type=shift_type, gearbox=gearbox, points=point or (),
                       n_screen=screen, max_evaluations=evaluations, noise_rpm=noise, noise_draws=noise_draws)
    with evaluation_progress(evaluations_of(req), enabled=False if as_json else None) as progress:
        found = run_tune(req, progress)
    path = str(write_text_atomic(write or default_path(req), tuning_file_text(found)))
    typer.echo(json.dumps(document(found, path), indent=2, allow_nan=False) if as_json else summary_line(found, path))


@app.command("models")
def list_models(
    as_json: Annotated[bool, typer.Option("--json", help="Print {name: description} as JSON.")] = False,
) -> None:
    """List the models that `derive` and `draw` know.

    Examples: `bondshift models`, `bondshift models --json`
    """
    from .models import available_models

    models = available_models()
    if as_json:
        import json

        typer.echo(json.dumps(models, indent=2))
        return
    for name, doc in models.items():
        typer.echo(f"{name:24s} {doc}")


def _usage_error(message: str):
    """Raise a usage error of the current command: one line, exit code 2, pointing to its --help."""
    import click

    raise click.UsageError(message, ctx=click.get_current_context(silent=True))


def one_line(exc: BaseException) -> str:
    """``Type: message`` on one line (multi-problem errors joined with ';')."""
    message = exc.one_line() if hasattr(exc, "one_line") else " ".join(str(exc).split())
    return f"{type(exc).__name__}: {message}"


def _usage_line(exc: BaseException) -> str:
    """A usage error of the CLI framework as one line, with where to find help."""
    message = " ".join(exc.format_message().split())
    ctx = getattr(exc, "ctx", None)
    return f"{message} (see '{ctx.command_path} --help')" if ctx is not None else message


EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT), with the one line ``interrupted`` on stderr."""


def report_interrupted(message: str = "interrupted") -> None:
    """Print the one line of an interrupted command (``main`` then adds none of its own)."""
    typer.echo(message, err=True)
    _state["interrupt_reported"] = True


def _interrupted() -> int:
    if not _state.get("interrupt_reported"):
        report_interrupted()
    return EXIT_INTERRUPTED


def _keyboard_interrupt(signum, frame) -> None:
    """Ctrl-C: remembered, then Python's KeyboardInterrupt.

    A KeyboardInterrupt raised while a compiled library (CasADi) runs can come back as another
    error (a call that returned nothing); the flag lets :func:`main` still report it as an
    interruption (exit 130), never as a bad input.
    """
    _state["sigint"] = True
    signal.default_int_handler(signum, frame)


def _unraisable(info) -> None:
    """A KeyboardInterrupt Python could not raise (it landed in a callback, e.g. an import lock's): remembered.

    Python prints such an exception as "Exception ignored in ..." with a traceback and goes on;
    the command then ends as if nothing happened.  Remembering it lets :func:`main` end with the
    one line and exit 130 instead; any other unraisable exception goes to Python's own hook.
    """
    if isinstance(info.exc_value, KeyboardInterrupt):
        _state["sigint"] = True
        return
    sys.__unraisablehook__(info)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code.

    0 done, 2 bad input (one line on stderr), 130 interrupted (Ctrl-C, one line), or the
    code a command exits with (``typer.Exit``).
    """
    previous, sys.unraisablehook = sys.unraisablehook, _unraisable
    try:
        return _main(argv)
    finally:
        sys.unraisablehook = previous


def _main(argv: list[str] | None) -> int:
    if threading.current_thread() is threading.main_thread():  # from now on Ctrl-C is a KeyboardInterrupt
        signal.signal(signal.SIGINT, _keyboard_interrupt)
    _state["interrupt_reported"] = False
    _state["sigint"] = False
    try:
        code = app(args=argv, standalone_mode=False)
    except typer.Exit as exc:
        return _interrupted() if exc.exit_code == EXIT_INTERRUPTED else exc.exit_code
    except SystemExit as exc:  # click's own usage errors
        return int(exc.code or 0)
    except KeyboardInterrupt:
        return _interrupted()
    except Exception as exc:  # one readable line, never a traceback (unless --debug)
        if _state["debug"] or "--debug" in (argv if argv is not None else sys.argv):
            raise
        if type(exc).__name__ == "NoArgsIsHelpError":  # a bare command: its help
            exc.show()
            return exc.exit_code
        if hasattr(exc, "format_message") and hasattr(exc, "exit_code"):  # the CLI framework's usage errors
            typer.echo(f"error: {_usage_line(exc)}", err=True)
            return exc.exit_code
        if type(exc).__name__ == "Abort" or _state.get("sigint"):  # click's Ctrl-C, or one a C library swallowed
            return _interrupted()
        typer.echo(f"error: {one_line(exc)}", err=True)
        return 2
    # without standalone mode click returns the code of a typer.Exit raised in a command, and typer
    # turns a KeyboardInterrupt into Exit(130) without a word
    code = code if type(code) is int else 0
    # a Ctrl-C that Python swallowed (see _unraisable) still ends the command as interrupted
    return _interrupted() if code == EXIT_INTERRUPTED or _state.get("sigint") else code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


__all__ = ["app", "main"]
