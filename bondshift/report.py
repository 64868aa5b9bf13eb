"""Text, LaTeX and JSON reports of derived models."""

from __future__ import annotations

import json

import sympy as sp

from bondgraph import BondGraph, Model


def model_summary(model: Model) -> dict:
    """A JSON-ready description of a derived model."""
    cg = model.causal_graph
    return {
        "name": model.name,
        "mode": dict(model.mode),
        "states": [str(x) for x in model.states],
        "state_elements": list(model.state_elements),
        "inputs": [str(u) for u in model.inputs],
        "parameters": [str(p) for p in model.parameters],
        "storage_causality": dict(cg.storage_causality),
        "mass_matrix": [[sp.sstr(e) for e in row] for row in model.mass_matrix.tolist()],
        "forcing": [sp.sstr(e) for e in model.forcing],
        "equations": [f"{sp.sstr(eq.lhs)} = {sp.sstr(eq.rhs)}" for eq in model.equations()],
    }


def model_report(graph: BondGraph, *, latex: bool = False, as_json: bool = False,
                 mode: dict[str, str] | None = None) -> str:
    """Derive ``graph`` (in ``mode``, default every switched element's default) and describe it."""
    model = graph.derive(mode)
    if as_json:
        return json.dumps(model_summary(model), indent=2)
    if latex:
        return model.latex()
    return model.pretty()
