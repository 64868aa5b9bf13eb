"""``bondshift export``: derived models out of Python (FMU, MATLAB .mat, callable C).

Mounted in :mod:`bondshift.cli` as ``app.add_typer(export_app, name="export")``::

    bondshift export fmu seven-speed --mode Cl2=locked -o speed_phase.fmu
    bondshift export fmu mass-spring-damper --param I_m=2 --param C_k=0.01 --param R_d=0.5 -o msd.fmu

Every error a user can cause is a ``ValueError`` naming what to fix (one line through
``bondshift.cli.main``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

__all__ = ["export_app", "parse_assignments", "resolve_target"]

export_app = typer.Typer(name="export", help="Export a derived model and mode: FMI 2.0 FMU, MATLAB .mat, C, and "
                         "the MPC as embedded C.\n\nExamples: `bondshift export fmu seven-speed --mode Cl2=locked "
                         "-o speed_phase.fmu`, `bondshift export controller --shift 3-4 -c mimo_mpc -o tcu/`",
                         no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False,
                         rich_markup_mode=None)

_MODEL = typer.Argument(help="A library model or gearbox name, a gearbox file (.toml/.yaml) or a bond-graph file.")
_MODE = typer.Option("--mode", help="Modes, e.g. Cl2=locked or A=locked,B=locked (a bare name means locked).")
_PARAM = typer.Option("--param", help="NAME=VALUE: start value of a symbolic parameter (repeatable).")
_OUTPUT = typer.Option("--output", help="An output spec, e.g. 'f(Cl3)' or 'e(Cl2)' (repeatable; default: every "
                                        "inertia's flow, every compliance's effort, every locked element's effort).")
_ID = typer.Option("--id", help="Model identifier (a C identifier; default from the output file name).")
_FORCE = typer.Option("--force", help="Replace the output if it exists.")
_SYMBOLIC = typer.Option("--symbolic", help="Gearbox: keep ratios and inertias symbolic, as parameters "
                                            "starting at the gearbox's numbers.")


class AssignmentError(ValueError):
    """A ``NAME=VALUE`` option that is not one."""


def parse_assignments(items: list[str] | None, option: str) -> dict[str, float]:
    """``["I_m=2", "C_k=0.01"]`` -> ``{"I_m": 2.0, "C_k": 0.01}``.

    Raises
    ------
    AssignmentError
        For an item without ``=``, an empty name or a value that is not a number.
    """
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name.strip():
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise AssignmentError(f"{option} {item!r}: expected NAME=VALUE with a number, e.g. {option} I_m=0.5") \
                from None
    return out


def resolve_target(model: str, mode: list[str] | None, params: list[str] | None, outputs: list[str] | None,
                   identifier: str | None, symbolic: bool = False):
    """The :class:`export.ExportTarget` of a model name/file and the command-line options."""
    from export import export_target, gearbox_target

    from .gearbox_command import locked_elements
    from .models import gearbox_for, load_model, parse_mode

    values = parse_assignments(params, "--param")
    gearbox = gearbox_for(model)
    if gearbox is not None:
        return gearbox_target(gearbox, locked_elements(gearbox, mode), values, outputs, symbolic=symbolic,
                              identifier=identifier)
    if symbolic:
        raise AssignmentError(f"--symbolic applies to gearboxes; {model!r} is not one (its symbols are parameters "
                              "already: give their start values with --param)")
    return export_target(load_model(model), parse_mode(mode) or None, values, outputs, identifier=identifier)


def _identifier(identifier: str | None, out: Path) -> str:
    from export import c_identifier

    return c_identifier(identifier or out.stem, "model identifier (--id, default the output file name)")


@export_app.command("fmu")
def fmu_command(
    model: Annotated[str, _MODEL],
    out: Annotated[Path, typer.Option("-o", "--out", help="The .fmu file to write.")],
    mode: Annotated[list[str] | None, _MODE] = None,
    param: Annotated[list[str] | None, _PARAM] = None,
    output: Annotated[list[str] | None, _OUTPUT] = None,
    start: Annotated[list[str] | None, typer.Option("--start", help="NAME=VALUE: start value of a state or an "
                                                                    "input (repeatable; default 0).")] = None,
    identifier: Annotated[str | None, _ID] = None,
    symbolic: Annotated[bool, _SYMBOLIC] = False,
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """Write an FMI 2.0 FMU (Model Exchange and Co-Simulation) of a model in one mode.

    Examples: `bondshift export fmu seven-speed --mode Cl2=locked -o speed_phase.fmu`,
    `bondshift export fmu mass-spring-damper --param I_m=2 --param C_k=0.01 --param R_d=0.5 -o msd.fmu`
    """
    from export import export_fmu
    from export.atomic import check_target

    check_target(out, force)  # before deriving: refuse early
    target = resolve_target(model, mode, param, output, _identifier(identifier, out), symbolic)
    starts = parse_assignments(start, "--start")
    states = set(target.functions.state_names)
    unknown = sorted(set(starts) - states - set(target.functions.input_names))
    if unknown:
        raise AssignmentError(f"--start {unknown}: not states or inputs of this mode (states "
                              f"{list(target.functions.state_names)}, inputs {list(target.functions.input_names)})")
    path = export_fmu(target, out, force=force, x_start={k: v for k, v in starts.items() if k in states},
                      u_start={k: v for k, v in starts.items() if k not in states})
    fns = target.functions
    typer.echo(f"wrote {path} ({target.identifier}: {fns.n_states} states, {fns.n_inputs} inputs, "
               f"{fns.n_outputs} outputs, {fns.n_parameters} parameters)")


@export_app.command("mat")
def mat_command(
    model: Annotated[str, _MODEL],
    out: Annotated[Path, typer.Option("-o", "--out", help="The .mat file to write.")],
    mode: Annotated[list[str] | None, _MODE] = None,
    param: Annotated[list[str] | None, _PARAM] = None,
    output: Annotated[list[str] | None, _OUTPUT] = None,
    dt: Annotated[float | None, typer.Option("--dt", help="Also write the zero-order hold Ad, Bd at this "
                                                          "sample time [s].")] = None,
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """Write a linear mode as a MATLAB .mat file: A, B, C, D (and Ad, Bd, dt), names, units.

    Example: `bondshift export mat seven-speed --mode Cl2=locked --dt 0.01 -o speed_phase.mat`
    """
    from export.atomic import check_target
    from export.matfile import export_mat

    check_target(out, force)
    target = resolve_target(model, mode, param, output, None)
    path = export_mat(target, out, dt=dt, force=force)
    fns = target.functions
    typer.echo(f"wrote {path} (A {fns.n_states}x{fns.n_states}, B {fns.n_states}x{fns.n_inputs}, "
               f"C {fns.n_outputs}x{fns.n_states}{'' if dt is None else f', Ad, Bd at dt = {dt} s'})")


@export_app.command("c")
def c_command(
    model: Annotated[str, _MODEL],
    out: Annotated[Path, typer.Option("-o", "--out", help="The folder to write (<id>.h, <id>.c and the "
                                                          "CasADi-generated C).")],
    mode: Annotated[list[str] | None, _MODE] = None,
    param: Annotated[list[str] | None, _PARAM] = None,
    output: Annotated[list[str] | None, _OUTPUT] = None,
    identifier: Annotated[str | None, _ID] = None,
    symbolic: Annotated[bool, _SYMBOLIC] = False,
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """Write the C of a mode's dynamics, outputs and Jacobian with a header a C or Simulink user can call.

    Example: `bondshift export c seven-speed --mode Cl2=locked -o speed_phase/ --id speed_phase`
    """
    from export.atomic import check_target
    from export.c_api import export_c

    check_target(out, force, folder=True)
    target = resolve_target(model, mode, param, output, _identifier(identifier, out), symbolic)
    folder = export_c(target, out, force=force)
    typer.echo(f"wrote {folder}/{target.identifier}.h and .c (+ {target.identifier}_casadi.h/.c): "
               f"{target.identifier}_xdot, {target.identifier}_y, {target.identifier}_jac")


MPC_CONTROLLERS = ("mpc", "mimo_mpc")
"""The shift controllers whose speed phase is an offset-free MPC (exported by `bondshift export controller`)."""


def _parse_shift(shift: str) -> tuple[str, str]:
    from_gear, sep, to_gear = shift.partition("-")
    if not sep or not from_gear.strip() or not to_gear.strip():
        raise AssignmentError(f"--shift {shift!r}: expected FROM-TO, e.g. --shift 3-4")
    return from_gear.strip(), to_gear.strip()


def record_controller_run(name: str, scenario):
    """Simulate `scenario` under shift controller `name` and record its MPC's samples.

    Returns
    -------
    tuple
        `(ctl, x_pred0, u_prev0, samples)`: the :class:`~controllers.mpc.OffsetFreeMPC` of the speed
        phase, its state after the speed phase's reset, and per sample the arguments of
        :meth:`~controllers.mpc.OffsetFreeMPC.update` (`y`, `R`, `D`, `u_min`, `u_max`) and
        its results (`status`, `u`, `x_pred`) as :func:`export.controller.write_test_vectors` takes them.

    Raises
    ------
    AssignmentError
        For a controller without an MPC, or a run in which its speed phase never started.
    """
    import numpy as np

    from .compare import make_controller
    from .scenarios import build_plant, initial_state, run_shift

    if name not in MPC_CONTROLLERS:
        raise AssignmentError(f"-c {name!r}: the controllers with an MPC are {', '.join(MPC_CONTROLLERS)}")
    plant = build_plant(scenario.friction, scenario.params, scenario.friction_scale)
    _, pedal = initial_state(plant, scenario)
    controller = make_controller(name, scenario, pedal)
    ctl = controller.law.controller
    rec: dict = {"samples": [], "start": None}
    update, reset = ctl.update, ctl.reset

    def recording_reset(x, u):
        reset(x, u)
        if rec["start"] is None:
            rec["start"] = (ctl.observer._x.copy(), ctl.mpc.u_prev.copy())
        else:
            rec["done"] = True  # a second speed phase: the vectors hold the first one

    def recording_update(y, R, D=None, *, u_min=None, u_max=None, **kw):
        u, info = update(y, R, D, u_min=u_min, u_max=u_max, **kw)
        if not rec.get("done"):
            rec["samples"].append({"y": np.array(y, dtype=float), "R": np.array(R, dtype=float),
                                   "D": np.array(D, dtype=float), "u_min": np.array(u_min, dtype=float),
                                   "u_max": np.array(u_max, dtype=float), "status": 1 if info.ok else int(info.status),
                                   "u": np.array(u, dtype=float), "x_pred": ctl.observer._x.copy()})
        return u, info

    ctl.update, ctl.reset = recording_update, recording_reset
    try:
        run_shift(scenario, controller, name)
    finally:
        del ctl.update, ctl.reset  # the instance attributes go; the methods are back
    if rec["start"] is None or not rec["samples"]:
        raise AssignmentError(f"the {name} run of the {scenario.from_gear}->{scenario.to_gear} shift never reached "
                              "its speed phase: no MPC samples to record")
    return ctl, rec["start"][0], rec["start"][1], rec["samples"]


@export_app.command("controller")
def controller_command(
    out: Annotated[Path, typer.Option("-o", "--out", help="The folder to write (<id>.h, <id>.c, replay.c, "
                                                          "test_vectors.txt).")],
    shift: Annotated[str, typer.Option("--shift", help="The shift FROM-TO (the MPCs run the 3-4 power-on "
                                                       "upshift).")] = "3-4",
    controller: Annotated[str, typer.Option("-c", "--controller", help="mpc or mimo_mpc (as tuned).")] = "mimo_mpc",
    identifier: Annotated[str | None, _ID] = None,
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """Write a shift controller's MPC sample as self-contained C, with test vectors from its Python run.

    The C is the offset-free MPC's sample (observer, condensed QP with bounds and soft constraints, move,
    prediction); the speed reference, the feedforward and the PID fallback stay with the caller.

    Example: `bondshift export controller --shift 3-4 -c mimo_mpc -o tcu/`
    """
    from export.atomic import check_target
    from export.controller import export_controller, write_test_vectors

    from .scenarios import ShiftScenario

    check_target(out, force, folder=True)
    ident = _identifier(identifier, out)
    from_gear, to_gear = _parse_shift(shift)
    ctl, x0, u0, samples = record_controller_run(controller, ShiftScenario(from_gear=from_gear, to_gear=to_gear))
    folder = export_controller(ctl, out, identifier=ident, force=force)
    write_test_vectors(folder / "test_vectors.txt", x0, u0, samples)
    typer.echo(f"wrote {folder}/{ident}.h, {ident}.c, replay.c and test_vectors.txt ({len(samples)} samples of "
               f"the {from_gear}->{to_gear} speed phase; {ctl.mpc.n_z} QP variables, {ctl.mpc.G.shape[0]} rows); "
               f"check: gcc -O2 -o replay replay.c {ident}.c -lm && ./replay test_vectors.txt")
