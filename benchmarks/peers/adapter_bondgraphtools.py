"""Adapter for ``BondGraphTools`` 0.4.6 (run in the peers venv).

API (read from its installed source): ``bgt.new(kind, name=..., value={param: symbol})``,
``model.add(...)``, ``bgt.connect(tail, head)`` (two-port ports as ``(component, 0|1)``,
0 the primary).  It has no causality step: ``model.constitutive_relations`` reduces the
whole implicit system (a DAE in the momenta ``x_i``, their derivatives ``dx_i`` and the
inputs ``u_i``), which is also how it handles rigidly coupled inertias.
"""

from __future__ import annotations

import os
import sys

import _adapter


def _tool():
    # BondGraphTools prints a warning about the optional scikit.odes on import; keep stdout JSON only.
    saved = sys.stdout
    sys.stdout = open(os.devnull, "w")
    try:
        import BondGraphTools as bgt  # noqa: N813 (its documented alias)
    finally:
        sys.stdout.close()
        sys.stdout = saved
    return bgt


def version() -> str:
    return _tool().version


def _chain(n: int, damped: bool):
    from sympy import Symbol

    bgt = _tool()
    m = bgt.new(name="chain")
    se = bgt.new("Se", name="T")
    m.add(se)
    prev = None
    for k in range(n):
        w = bgt.new("1", name=f"w{k}")
        inertia = bgt.new("I", name=f"J{k}", value={"L": Symbol(f"J{k}")})
        m.add(w, inertia)
        if k == 0:
            bgt.connect(se, w)
        bgt.connect(w, inertia)
        if k:
            if damped:
                s = bgt.new("0", name=f"s{k}")
                r = bgt.new("R", name=f"d{k}", value={"r": Symbol(f"d{k}")})
                m.add(s, r)
                bgt.connect(prev, s)
                bgt.connect(s, w)
                bgt.connect(s, r)
            else:
                tf = bgt.new("TF", name=f"G{k}", value={"r": Symbol(f"G{k}")})
                m.add(tf)
                bgt.connect(prev, (tf, 0))
                bgt.connect((tf, 1), w)
        prev = w
    return m


def derive(m) -> dict:
    relations = m.constitutive_relations
    return {"n_states": len(m.state_vars), "n_relations": len(relations)}


PEER = _adapter.Peer(
    name="BondGraphTools",
    version=version,
    build_damped=lambda n: _chain(n, damped=True),
    build_rigid=lambda n: _chain(n, damped=False),
    causality=None,
    derive=derive,
)

if __name__ == "__main__":
    _adapter.main(PEER)
