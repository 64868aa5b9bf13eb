"""Adapter for the PyPI package ``bondgraph`` 0.2 (import name ``bondgraph``; run in the peers venv).

API (read from its installed source, ``bondgraph/core.py``): ``BondGraph.add(Bond(a, b))``,
``assign_causalities()``, ``get_state_equations()`` -> ``{momentum: rhs}``.  Inertias are
``Element_I(name, inertia, momentum)``, dampers ``Element_R``, 1-/0-junctions
``JunctionEqualFlow``/``JunctionEqualEffort``; a ``Transformer``'s bond into it is its
port 1.  It has no derivative causality: a storage element that does not get its
preferred causality makes ``assign_causalities`` raise.
"""

from __future__ import annotations

import importlib
import re

import _adapter

_BOND_VAR = re.compile(r"^[ef]_\d+$")


def _tool():
    # The peer's import name is bondshift's too: this runs in the peers' venv only.
    core = importlib.import_module("bondgraph.core")
    el = importlib.import_module("bondgraph.elements")
    j = importlib.import_module("bondgraph.junctions")
    common = importlib.import_module("bondgraph.common")
    return core, el, j, common.Bond


def version() -> str:
    from importlib.metadata import version as v

    _tool()  # fails here if the package (not bondshift's own bondgraph) is missing
    return v("bondgraph")


def _chain(n: int, damped: bool):
    from sympy import Symbol

    core, el, j, Bond = _tool()
    g = core.BondGraph()
    se = el.Source_effort("T", Symbol("T"))
    prev = None
    for k in range(n):
        w = j.JunctionEqualFlow(f"w{k}")
        if k == 0:
            g.add(Bond(se, w))
        g.add(Bond(w, el.Element_I(f"J{k}", Symbol(f"J{k}"), Symbol(f"p{k}"))))
        if k:
            if damped:
                s = j.JunctionEqualEffort(f"s{k}")
                g.add(Bond(prev, s))
                g.add(Bond(s, w))
                g.add(Bond(s, el.Element_R(f"d{k}", Symbol(f"d{k}"))))
            else:
                tf = el.Transformer(f"G{k}", Symbol(f"G{k}"))
                g.add(Bond(prev, tf))
                g.add(Bond(tf, w))
        prev = w
    return g


def causality(g) -> None:
    g.assign_causalities()


def derive(g) -> dict:
    eqs = g.get_state_equations()
    out: dict = {"n_states": len(eqs)}
    # It returns without complaint on rigid coupling, but leaves bond variables (e_k, f_k)
    # unresolved in the right-hand sides: flag that instead of timing it as a success.
    left = {s.name for rhs in eqs.values() for s in rhs.free_symbols if _BOND_VAR.match(s.name)}
    if left:
        first = min(left, key=lambda name: int(name[2:]))
        out["wrong"] = (
            "no error raised, but one ODE per inertia whose right-hand sides still contain unresolved "
            f"bond variables (e.g. {first}); rigidly coupled inertias have 1 state"
        )
    return out


PEER = _adapter.Peer(
    name="bondgraph",
    version=version,
    build_damped=lambda n: _chain(n, damped=True),
    build_rigid=lambda n: _chain(n, damped=False),
    causality=causality,
    derive=derive,
)

if __name__ == "__main__":
    _adapter.main(PEER)
