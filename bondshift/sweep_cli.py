"""``bondshift sweep``: run a scenario sweep on Dask, and analyse its results.

Mount in :mod:`bondshift.cli` with either (or both)::

    app.command("sweep")(sweep_command)        # bondshift sweep SPEC [options]
    app.add_typer(sweep_app, name="sweeps")    # bondshift sweeps run|pareto|calibrate ...

Errors a user can cause raise :class:`bondshift.sweep.SweepError` (a ``ValueError``: one
readable line through ``bondshift.cli.main``).
"""

from __future__ import annotations

from typing import Annotated

import typer

from .extras import require_extra

__all__ = ["calibrate_command", "pareto_command", "sweep_app", "sweep_command"]

sweep_app = typer.Typer(name="sweeps", help="Scenario sweeps on Dask: run, Pareto front, calibration.",
                        no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False,
                        rich_markup_mode=None)

_OUT = typer.Option("-o", "--out", help="Results folder (a Parquet dataset, written as runs finish).")
_OBJ = typer.Option("--objectives", help="Comma-separated objectives (default: those of the sweep's spec).")
_RESULTS_MODULES = ("pyarrow", "pandas")
"""What a sweep needs without Dask (--serial) and to read its results: the Parquet dataset and its DataFrame."""
_FORCE = typer.Option("--force", help="Replace an output file (figure, calibration) that exists.")


def _usage_error(message: str):
    """A usage error of the current command: one line, exit code 2 (through bondshift.cli.main)."""
    import click

    raise click.UsageError(message, ctx=click.get_current_context(silent=True))


def check_sweep_options(*, scheduler: str | None, workers: int | None, serial: bool, resume: bool,
                        overwrite: bool, retry_failed: bool) -> None:
    """Refuse option combinations of ``bondshift sweep`` that would be ignored or contradict each other.

    (The ranges, ``--workers``/``--batch-size``/``--max-runs`` >= 1, are checked by the options.)

    Raises
    ------
    click.UsageError
        One line naming the options and the fix.
    """
    if retry_failed and not resume:
        _usage_error("--retry-failed runs the failed runs of a sweep again: it needs --resume")
    if resume and overwrite:
        _usage_error("--overwrite replaces the results that --resume would continue: give one of them")
    if serial and scheduler:
        _usage_error("--serial runs in this process, --scheduler on a cluster: give one of them")
    if workers is not None and (serial or scheduler):
        _usage_error(f"--workers sizes the LocalCluster, which {'--serial' if serial else '--scheduler'} does not "
                     "start: drop --workers")


def sweep_command(
    spec: Annotated[str, typer.Argument(help="Sweep spec: a .toml, .yaml or .json file.")],
    out: Annotated[str, _OUT] = "bondshift-sweep",
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Dask scheduler tcp://HOST:PORT (default: a LocalCluster).")
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", min=1, help="Worker processes of the LocalCluster (default: one per core)."),
    ] = None,
    serial: Annotated[bool, typer.Option("--serial", help="Run in this process, without Dask.")] = False,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue the sweep in --out (same spec), skipping runs done.")
    ] = False,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Delete the results already in --out and start afresh.")
    ] = False,
    retry_failed: Annotated[bool, typer.Option("--retry-failed", help="With --resume: run failed runs again.")] = False,
    batch_size: Annotated[
        int | None,
        typer.Option("--batch-size", min=1, help="Runs per Dask task (default: sized as the sweep goes)."),
    ] = None,
    max_runs: Annotated[int | None, typer.Option("--max-runs", min=1, help="Stop after this many new runs.")] = None,
    pareto: Annotated[str | None, typer.Option("--pareto", help="Also plot the Pareto front to this PNG.")] = None,
    calibration: Annotated[
        str | None, typer.Option("--calibration", help="Also write the best settings per shift (.toml or .json).")
    ] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
    gearbox: Annotated[str, typer.Option("--gearbox", help="Gearbox of every run (a library name or a gearbox "
                                         "file) when the spec names none.")] = "",
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """Run the scenario sweep SPEC; results stream to a Parquet dataset in --out.

    Interrupt with Ctrl-C at any time: finished runs are on disk; `--resume` continues
    (with the same spec: a changed one is refused, naming the change).

    Examples: `bondshift sweep upshifts.toml -o runs/`, `bondshift sweep upshifts.toml -o runs/ --resume`,
    `bondshift sweep upshifts.toml --scheduler tcp://10.0.0.5:8786 --calibration calibration.toml`
    """
    from .files import refuse_overwrite
    from .sweep import load_results, load_spec, plot_pareto, run_sweep, write_calibration

    check_sweep_options(scheduler=scheduler, workers=workers, serial=serial, resume=resume, overwrite=overwrite,
                        retry_failed=retry_failed)
    require_extra("sweep", "bondshift sweep", _RESULTS_MODULES if serial else None)  # before the heavy imports
    if pareto:
        refuse_overwrite(pareto, force, "--pareto")
    if calibration:
        refuse_overwrite(calibration, force, "--calibration")
    the_spec = load_spec(spec, gearbox=gearbox or None)
    try:
        summary = run_sweep(the_spec, out, executor="serial" if serial else "dask", scheduler=scheduler,
                            n_workers=workers, resume=resume, retry_failed=retry_failed, overwrite=overwrite,
                            batch_size=batch_size, max_runs=max_runs, progress=not quiet)
    except KeyboardInterrupt:
        try:
            saved = f"{len(load_results(out))} runs are saved in {out}/; continue with --resume"
        except Exception:  # interrupted before the folder was prepared
            saved = "no runs were saved"
        from .cli import report_interrupted

        report_interrupted(f"interrupted: {saved}")
        raise typer.Exit(130) from None
    typer.echo(summary.line())
    if pareto or calibration:
        df = load_results(out)
        if pareto:
            typer.echo(f"wrote {plot_pareto(df, pareto, the_spec.objectives)}")
        if calibration:
            path = write_calibration(df, calibration, the_spec.objectives, the_spec.weights, source=the_spec.name)
            typer.echo(f"wrote {path}")


def _objectives(results: str, objectives: str | None) -> tuple[str, ...]:
    from .sweep import DEFAULT_OBJECTIVES, stored_spec

    if objectives:
        return tuple(o.strip() for o in objectives.split(",") if o.strip())
    return tuple((stored_spec(results) or {}).get("objectives", DEFAULT_OBJECTIVES))


def pareto_command(
    results: Annotated[str, typer.Argument(help="Results folder of a sweep.")],
    output: Annotated[str, typer.Option("-o", "--output", help="PNG file.")] = "pareto.png",
    objectives: Annotated[str | None, _OBJ] = None,
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """Plot the Pareto front of a sweep (default: jerk vs clutch energy vs shift time) and list its runs."""
    require_extra("sweep", "bondshift sweeps pareto", _RESULTS_MODULES)
    from .files import refuse_overwrite
    from .sweep import load_results, pareto_front, plot_pareto

    refuse_overwrite(output, force, "-o")
    objs = _objectives(results, objectives)
    df = load_results(results)
    front = pareto_front(df, objs)
    cols = [c for c in ("run_id", "from_gear", "to_gear", "controller") if c in front.columns]
    cols += [c for c in front.columns if "." in c and front[c].notna().any() and c.split(".")[0] in ("ramp", "pid")]
    typer.echo(front[cols + list(objs)].to_string(index=False))
    typer.echo(f"wrote {plot_pareto(df, output, objs)}")


def calibrate_command(
    results: Annotated[str, typer.Argument(help="Results folder of a sweep.")],
    output: Annotated[str, typer.Option("-o", "--output", help="Calibration file.")] = "calibration.toml",
    objectives: Annotated[str | None, _OBJ] = None,
    force: Annotated[bool, _FORCE] = False,
) -> None:
    """Write the best controller settings per shift type of a sweep as a calibration file."""
    require_extra("sweep", "bondshift sweeps calibrate", _RESULTS_MODULES)
    from .files import refuse_overwrite
    from .sweep import load_results, stored_spec, write_calibration

    refuse_overwrite(output, force, "-o")
    objs = _objectives(results, objectives)
    info = stored_spec(results) or {}
    path = write_calibration(load_results(results), output, objs, info.get("weights"), source=info.get("name", ""))
    typer.echo(f"wrote {path}")


sweep_app.command("run")(sweep_command)
sweep_app.command("pareto")(pareto_command)
sweep_app.command("calibrate")(calibrate_command)
