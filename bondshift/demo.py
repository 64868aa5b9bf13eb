"""The main demo: derive the 7-speed gearbox, then compare shift controllers on the 3 -> 4 upshift.

Writes the shift diagrams (PNG, SVG) and the metrics (CSV, JSON) to ``./bondshift-out/``.
PID, MPC and MIMO MPC share one phase structure and differ in the speed phase.
"""

from __future__ import annotations

import time
from pathlib import Path

import typer

DEMO_CONTROLLERS = ("ramp", "pid", "mpc", "mimo_mpc")


def available_controllers() -> list[str]:
    """The demo's controllers."""
    return list(DEMO_CONTROLLERS)


def _progress_line(task: str, done: int, total: int) -> None:
    """Progress as plain lines (when stderr is not a terminal, e.g. in a CI log)."""
    if task == "writing files":
        typer.echo(f"  writing files ({done}/{total} controllers done) ...")
    else:
        typer.echo(f"  [{done + 1}/{total}] simulating {task} ...")


def run_demo(out_dir: str = "bondshift-out") -> None:
    """Derive the gearbox (summary), simulate the 3 -> 4 power-on upshift per controller, write files.

    A progress bar (controllers done / total) is shown on stderr when it is a terminal; otherwise
    each step is one line on stdout.

    Parameters
    ----------
    out_dir : str
        Output folder of the diagrams and metrics.
    """
    from gearbox_models.report import seven_speed_summary

    t0 = time.perf_counter()
    s = seven_speed_summary()
    n_derivative = sum(c == "derivative" for c in s["causality"].values())
    typer.echo(f"7-speed gearbox derived from its bond graph in {time.perf_counter() - t0:.1f} s: "
               f"states {s['states']}, {n_derivative} inertias in derivative causality")
    typer.echo("  gear ratios: " + ", ".join(f"{g['gear']}: {g['ratio']:.3f}" for g in s["gears"]))
    typer.echo("  (`bondshift derive seven-speed` prints A, B, U and the comparison with the thesis)\n")

    from .compare import compare
    from .progress import controller_progress
    from .scenarios import ShiftScenario

    names = available_controllers()
    typer.echo(f"3 -> 4 power-on upshift, 250 N m at 2500 rpm (55 km/h), controllers: {', '.join(names)}")
    t0 = time.perf_counter()
    with controller_progress(len(names), fallback=_progress_line) as progress:
        result = compare(ShiftScenario(), names, out_dir, progress=progress)
    typer.echo(f"done in {time.perf_counter() - t0:.1f} s (a fresh checkout first compiles the mode functions to C)\n")
    typer.echo(result.table())
    typer.echo(f"\nwrote to {Path(out_dir).resolve()}:")
    for f in result.files:
        typer.echo(f"  {f.name}")
