"""Output specifications: which bond variables a generated output map returns.

An output is given as one of

* ``"e(Cl1)"`` / ``"f(Cl1)"`` – effort / flow of the one-port element ``Cl1`` (a locked
  clutch's reaction torque, a slipping clutch's slip speed; the flow is oriented into the
  element);
* ``"e[b3]"`` / ``"f[b3]"`` – effort / flow on bond ``b3``;
* the name of a state, input or parameter of the model (e.g. ``"w1"``);
* a sympy expression in the model's symbols;
* a callable ``model -> sympy expression`` (for anything else).

The helpers :func:`effort`, :func:`flow`, :func:`bond_effort` and :func:`bond_flow` build
the strings.  Element and bond specifications mean the same in every mode of a switched
graph, so the output maps of all modes have the same layout.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from typing import Union

import sympy as sp

from bondgraph import Model, OnePort

from .errors import OutputSpecError

__all__ = ["OutputSpec", "bond_effort", "bond_flow", "effort", "flow", "normalize_outputs", "resolve_output"]

OutputSpec = Union[str, sp.Expr, Callable[[Model], sp.Expr]]  # noqa: UP007 - a runtime alias
"""Accepted forms of one output (see the module docstring)."""

_ELEMENT = re.compile(r"^\s*(e|f)\(\s*([A-Za-z][\w.]*)\s*\)\s*$")
_BOND = re.compile(r"^\s*(e|f)\[\s*([^\]]+?)\s*\]\s*$")


def effort(element: str) -> str:
    """Output spec of the effort of one-port ``element`` (e.g. a reaction torque)."""
    return f"e({element})"


def flow(element: str) -> str:
    """Output spec of the flow into one-port ``element`` (e.g. a clutch's slip speed)."""
    return f"f({element})"


def bond_effort(bond: str) -> str:
    """Output spec of the effort on ``bond``."""
    return f"e[{bond}]"


def bond_flow(bond: str) -> str:
    """Output spec of the flow on ``bond``."""
    return f"f[{bond}]"


def normalize_outputs(outputs: Mapping[str, OutputSpec] | Sequence[OutputSpec] | None) -> dict[str, OutputSpec] | None:
    """Outputs as an ordered ``name -> spec`` dict (a sequence names each output by its spec).

    Raises
    ------
    OutputSpecError
        For a duplicate name or a sequence entry that cannot name itself (a callable).
    """
    if outputs is None:
        return None
    if isinstance(outputs, Mapping):
        return {str(k): v for k, v in outputs.items()}
    if isinstance(outputs, (str, sp.Basic)) or callable(outputs):
        outputs = [outputs]
    out: dict[str, OutputSpec] = {}
    for spec in outputs:
        if callable(spec) and not isinstance(spec, sp.Basic):
            raise OutputSpecError(
                f"output {spec!r} is a callable without a name; pass outputs as a mapping {{'name': callable}}"
            )
        name = spec if isinstance(spec, str) else sp.sstr(spec)
        if name in out:
            raise OutputSpecError(f"output {name!r} is given twice; give each output once")
        out[name] = spec
    return out


def resolve_output(model: Model, name: str, spec: OutputSpec) -> sp.Expr:
    """The expression of one output of ``model``.

    Element and bond outputs are returned in *implicit* form: in states, inputs,
    parameters and the state derivatives ``model.state_derivatives`` (the code generator
    binds those to the generated ``xdot``, so no symbolic substitution or simplification
    is needed on large models).

    Raises
    ------
    OutputSpecError
        Naming the output and the unknown element, bond or symbol, with the valid choices.
    """
    if isinstance(spec, str):
        return _resolve_text(model, name, spec)
    if isinstance(spec, sp.Basic):
        return sp.sympify(spec)
    if callable(spec):
        try:
            expr = spec(model)
        except Exception as exc:  # a user callable: say which output failed
            raise OutputSpecError(f"output {name!r}: calling its function on the model failed: {exc}") from exc
        if not isinstance(expr, (sp.Basic, int, float)):
            raise OutputSpecError(
                f"output {name!r}: its function returned {type(expr).__name__}, not a sympy expression"
            )
        return sp.sympify(expr)
    raise OutputSpecError(
        f"output {name!r}: {spec!r} is not an output spec; use 'e(element)', 'f(element)', 'e[bond]', "
        "'f[bond]', a state/input name, a sympy expression or a callable model -> expression"
    )


def _bond_variable(model: Model, name: str, kind: str, bond: str) -> sp.Expr:
    try:
        return model.implicit_outputs[(kind, bond)]
    except KeyError:
        bonds = [b.name for b in model.graph.bonds]
        raise OutputSpecError(f"output {name!r}: {model.name!r} has no bond {bond!r}; bonds are {bonds}") from None


def _element_variable(model: Model, name: str, kind: str, element: str) -> sp.Expr:
    graph = model.graph
    el = graph.elements.get(element)
    if not isinstance(el, OnePort):
        ones = [n for n, e in graph.elements.items() if isinstance(e, OnePort)]
        what = "has no element" if el is None else f"has {el.kind} {element!r}, not a one-port, as"
        raise OutputSpecError(
            f"output {name!r}: {model.name!r} {what} {element!r}; one-port elements are {ones} "
            "(for a two-port or a junction use 'e[bond]' / 'f[bond]')"
        )
    bond = graph.bonds_of(element)[0]
    value = _bond_variable(model, name, kind, bond.name)
    if kind == "f" and bond.head.element != element:  # flows are oriented into the element
        value = -value
    return value


def _resolve_text(model: Model, name: str, text: str) -> sp.Expr:
    m = _ELEMENT.match(text)
    if m:
        return _element_variable(model, name, *m.groups())
    m = _BOND.match(text)
    if m:
        return _bond_variable(model, name, *m.groups())
    symbols = {s.name: s for s in (*model.states, *model.inputs, *model.parameters)}
    if text.strip() in symbols:
        return symbols[text.strip()]
    raise OutputSpecError(
        f"output {name!r}: {text!r} is neither 'e(element)', 'f(element)', 'e[bond]', 'f[bond]' nor a state, "
        f"input or parameter of {model.name!r} in mode {dict(model.mode)} (states: "
        f"{[s.name for s in model.states]}, inputs: {[s.name for s in model.inputs]}); for a storage element "
        "that is not a state in this mode use its flow, e.g. 'f(J2)'"
    )
