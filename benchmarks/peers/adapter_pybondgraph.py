"""Adapter for ``pyBondGraph`` 0.4.1 (run in the peers venv).

API (read from its installed source, ``pyBondGraph/bondgraph.py``): ``BondGraph.connect(a, b)``
(power from ``a`` to ``b``; a two-port's bond into it is its primary), ``assign_causality()``
(SCAP; raises ``DerivativeCausalityError`` for storage in derivative causality) and
``get_solution_equations()``, which solves all element equations with ``sympy.solve`` for
the state derivatives and every bond effort and flow.

pyBondGraph 0.4.1 declares ``Requires-Python >=3.13``.  The only newer syntax its source
uses is the ``type X = ...`` alias statement (PEP 695, five lines).  On an older interpreter
this adapter imports it through a loader that rewrites those statements to plain
assignments ``X = ...``; nothing else is changed (the runner installs it with
``--ignore-requires-python`` in that case, and reports the interpreter used).
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import re
import sys

import _adapter

_TYPE_ALIAS = re.compile(rb"^(\s*)type\s+([A-Za-z_]\w*)\s*=", re.M)


class _AliasLoader(importlib.machinery.SourceFileLoader):
    def source_to_code(self, data, path, *, _optimize=-1):
        return compile(_TYPE_ALIAS.sub(rb"\1\2 =", data), path, "exec", dont_inherit=True, optimize=_optimize)


class _AliasFinder(importlib.abc.MetaPathFinder):
    """Load ``pyBondGraph`` and its submodules with :class:`_AliasLoader`."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "pyBondGraph" and not fullname.startswith("pyBondGraph."):
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or not isinstance(spec.loader, importlib.machinery.SourceFileLoader):
            return spec
        loader = _AliasLoader(fullname, spec.origin)
        return importlib.util.spec_from_file_location(
            fullname, spec.origin, loader=loader, submodule_search_locations=spec.submodule_search_locations
        )


def _tool():
    if sys.version_info < (3, 12) and not any(isinstance(f, _AliasFinder) for f in sys.meta_path):
        sys.dont_write_bytecode = True  # keep the rewritten bytecode out of site-packages
        sys.meta_path.insert(0, _AliasFinder())
    import pyBondGraph

    return pyBondGraph


def version() -> str:
    from importlib.metadata import version as v

    _tool()
    py = f"{sys.version_info[0]}.{sys.version_info[1]}"
    shim = "" if sys.version_info >= (3, 12) else f" (on Python {py}, PEP 695 shim)"
    return v("pyBondGraph") + shim


def _chain(n: int, damped: bool):
    pbg = _tool()
    g = pbg.BondGraph()
    se = pbg.SourceEffort("T", "T")
    prev = None
    for k in range(n):
        w = pbg.OneJunction(f"w{k}")
        if k == 0:
            g.connect(se, w)
        g.connect(w, pbg.Inductor(f"J{k}", f"J{k}"))
        if k:
            if damped:
                s = pbg.ZeroJunction(f"s{k}")
                g.connect(prev, s)
                g.connect(s, w)
                g.connect(s, pbg.Resistor(f"d{k}", f"d{k}"))
            else:
                tf = pbg.Transformer(f"G{k}", f"G{k}")
                g.connect(prev, tf)
                g.connect(tf, w)
        prev = w
    return g


def causality(g) -> None:
    g.assign_causality()


def derive(g) -> dict:
    solution = g.get_solution_equations()
    if not solution:
        raise RuntimeError("sympy.solve returned no solution")
    return {"n_states": len(g.state_vars)}


PEER = _adapter.Peer(
    name="pyBondGraph",
    version=version,
    build_damped=lambda n: _chain(n, damped=True),
    build_rigid=lambda n: _chain(n, damped=False),
    causality=causality,
    derive=derive,
)

if __name__ == "__main__":
    _adapter.main(PEER)
