"""The main demo: derive the 7-speed gearbox, then simulate the thesis' 3 -> 4 power-on upshift.

For now the shift runs with the open-loop ramp baseline; the PID and MPC controllers join
it as they land.
"""

from __future__ import annotations

import time

import typer


def run_demo() -> None:
    """Derive the gearbox (matrices and ratios), then simulate and rate a 3 -> 4 upshift."""
    from gearbox_models.report import seven_speed_report

    t0 = time.perf_counter()
    typer.echo(seven_speed_report())
    typer.echo(f"(derived in {time.perf_counter() - t0:.1f} s)\n")

    from .scenarios import ShiftScenario, run_shift

    typer.echo("Simulating the 3 -> 4 power-on upshift (250 N m at 2500 rpm, ramps, hydraulic actuators) ...")
    t0 = time.perf_counter()
    run = run_shift(ShiftScenario())
    typer.echo(f"done in {time.perf_counter() - t0:.1f} s (simulation loop {run.wall_time_s * 1e3:.0f} ms, "
               "first run includes compiling the mode functions to C)")
    for s in run.raw.mode_switches:
        typer.echo(f"  t = {s.time:.4f} s  {s.element}: {s.old} -> {s.new} ({s.reason})")
    typer.echo("metrics (ramp baseline):")
    for k, v in run.metrics.items():
        if isinstance(v, dict):
            v = ", ".join(f"{a} {b:.0f}" for a, b in v.items() if b)
        elif isinstance(v, float):
            v = f"{v:.3g}"
        typer.echo(f"  {k:28s} {v}")
