"""The main demo (for now: derive a geared DC-motor drive and show its causality and equations)."""

from __future__ import annotations

import typer

from bondgraph.library import dc_motor_with_gear


def run_demo() -> None:
    """Derive the DC motor with gear (GY + TF + I) and print causality, equations and state space."""
    graph = dc_motor_with_gear()
    causal = graph.causality()
    typer.echo(causal.describe())
    model = graph.derive()
    typer.echo("")
    typer.echo(model.pretty())
    ss = model.state_space()
    typer.echo("")
    typer.echo(f"A = {ss.A.tolist()}")
    typer.echo(f"B = {ss.B.tolist()}")
