"""Reading and writing bond graphs as JSON or YAML files (a versioned schema).

The file format (version 1) is a mapping, for example (an excerpt)::

    format: bondshift.bondgraph
    version: 1
    name: two-inertias-geared
    elements:
      - {name: T, kind: Se}
      - {name: w1, kind: "1"}
      - {name: J1, kind: I, state: w1}
      - {name: G, kind: TF, ratio: "h3/(1 + h3)", signals: [h3]}
      - name: Cl1
        kind: Switched
        default: slipping
        modes:
          slipping: {kind: Se, effort: tau_Cl1, signals: [tau_Cl1]}
          locked: {kind: Sf, flow: "0"}
    bonds:
      - {name: b1, tail: T, head: w1}
      - {name: b3, tail: w1, head: G.p1}
    ports: {shaft: J1}
    preferred_states: [J1]

* ``kind`` is one of ``Se Sf I C R TF GY 0 1 Switched`` (``ZeroJunction``/``OneJunction``
  and ``J0``/``J1`` are accepted too, and so are the YAML integers ``0``/``1``).
* The other keys of an element are the fields of its class (see :mod:`bondgraph.elements`);
  fields left at ``None`` are omitted.  Expression fields (``effort``, ``flow``,
  ``inertia``, ``compliance``, ``resistance``, ``law``, ``inverse_law``, ``ratio``) are
  written as text with :func:`~bondgraph.expressions.expression_to_text` and read back
  only through the restricted parser :func:`~bondgraph.expressions.parse_expression`
  (numbers written by hand in a YAML file are accepted and parsed from their text).
* A bond end, and an exposed port, is ``"element"``, ``"element.port"`` (resolved like
  :meth:`~bondgraph.graph.Builder.resolve`, so ``"gear.G.p1"`` is port ``p1`` of the
  element ``gear.G``) or a mapping ``{element: ..., port: ...}``, which is written when the
  string form would be ambiguous.  Bond names may be omitted (``b1``, ``b2``, ... by position).

Errors: problems with the shape of the file (unknown kind or field, missing name, wrong
version, malformed bond end, ...) are all collected and raised together as one
:class:`FileFormatError`; forbidden or malformed expressions raise
:class:`~bondgraph.errors.ExpressionError`, invalid element values
:class:`~bondgraph.errors.ElementError`, and structural problems of the graph
:class:`~bondgraph.errors.GraphValidationError` (from :class:`~bondgraph.graph.BondGraph`
validation).  Every message names the element and field concerned.

Limits: a file is data from outside, so reading one is bounded, and every bound is an error
naming the file (and the element and field where there is one), raised before any work
that the bound protects: at most :data:`MAX_DOCUMENT_CHARS` characters, nesting at most
:data:`MAX_NESTING` levels deep, at most :data:`MAX_VALUES` values *after* YAML aliases are
expanded (a "billion laughs" file of a few hundred bytes is refused while it is composed,
before anything is built from it), no alias that contains itself, and no non-finite or
oversized number: JSON ``NaN``/``Infinity`` tokens, YAML ``.nan``/``.inf``, numbers that
overflow a double (``1.0e+400``) and integers of more than
:data:`~bondgraph.expressions.MAX_DIGITS` digits are errors, never a symbol ``nan`` or a
Python conversion error.  Expressions have the limits of
:func:`~bondgraph.expressions.parse_expression`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import reprlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import sympy as sp
import yaml

from .elements import GY, TF, C, Element, I, OneJunction, OnePort, R, Se, Sf, Switched, ZeroJunction
from .errors import ElementError, ExpressionError, GraphValidationError, _ProblemListError
from .expressions import MAX_DIGITS, expression_to_text, parse_expression
from .graph import Bond, BondGraph, PortRef

__all__ = [
    "FORMAT",
    "MAX_DOCUMENT_CHARS",
    "MAX_NESTING",
    "MAX_VALUES",
    "VERSION",
    "FileFormatError",
    "dumps",
    "from_dict",
    "load",
    "loads",
    "save",
    "to_dict",
]

FORMAT = "bondshift.bondgraph"
"""Value of the ``format`` key of every bond-graph file."""
VERSION = 1
"""The schema version written by :func:`to_dict` (and the only one :func:`from_dict` reads)."""


MAX_DOCUMENT_CHARS = 20_000_000
"""Largest bond-graph file read [characters] (a rigid chain of 1000 inertias takes about 0.3 MB)."""
MAX_NESTING = 64
"""Deepest nesting of mappings and lists in a file (the schema needs 6 levels)."""
MAX_VALUES = 1_000_000
"""Most values (scalars, lists, mappings) in a file, counted after YAML aliases are expanded."""


class FileFormatError(_ProblemListError):
    """A bond-graph file (or dict) does not follow the schema; lists every problem found."""

    headline = "file format problem(s)"


# --- the schema of the elements ------------------------------------------------------------
_EXPR = "expression"
_SIGNALS = "signals"
_STRING = "string"
_MODES = "modes"

_KINDS: dict[str, tuple[type[Element], dict[str, str]]] = {
    "Se": (Se, {"effort": _EXPR, "signals": _SIGNALS}),
    "Sf": (Sf, {"flow": _EXPR, "signals": _SIGNALS}),
    "I": (I, {"inertia": _EXPR, "state": _STRING}),
    "C": (C, {"compliance": _EXPR, "state": _STRING}),
    "R": (R, {"resistance": _EXPR, "law": _EXPR, "inverse_law": _EXPR, "signals": _SIGNALS}),
    "TF": (TF, {"ratio": _EXPR, "signals": _SIGNALS}),
    "GY": (GY, {"ratio": _EXPR, "signals": _SIGNALS}),
    "0": (ZeroJunction, {}),
    "1": (OneJunction, {}),
    "Switched": (Switched, {"modes": _MODES, "default": _STRING}),
}
"""Kind -> (element class, field -> field type) of schema version 1."""

_ALIASES: dict[object, str] = {"ZeroJunction": "0", "OneJunction": "1", "J0": "0", "J1": "1", 0: "0", 1: "1"}
_SWITCHABLE_KINDS = ("Se", "Sf", "R")
_TOP_LEVEL = ("format", "version", "name", "elements", "bonds", "ports", "preferred_states")
_END_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_]*(\.[A-Za-z][A-Za-z0-9_]*)*$")
_SUFFIXES = {".json": "json", ".yaml": "yaml", ".yml": "yaml"}


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 3, 4, 4, 50, 50
_REPR.maxlong = 40


def _brief(value: object) -> str:
    """``repr(value)``, bounded whatever the size of ``value`` (strings, lists and mappings shortened)."""
    return _REPR.repr(value)


def _describe(value: object) -> str:
    """``"the int 3"``-style description of a value found in a file (bounded, whatever its size)."""
    if value is None:
        return "nothing (null)"
    if isinstance(value, _BadNumber):
        return f"the number {value} ({value.reason})"
    text = _REPR.repr(value)
    text = text if len(text) <= 60 else text[:57] + "..."
    return f"the {type(value).__name__} {text}"


class _BadNumber:
    """A number of a file that may not be used (non-finite or too long), kept to be reported in context."""

    __slots__ = ("reason", "text")

    def __init__(self, text: str, reason: str):
        self.text = text if len(text) <= 24 else f"{text[:12]}...{text[-6:]} ({len(text)} characters)"
        self.reason = reason

    def __repr__(self) -> str:
        return self.text

    __str__ = __repr__


_NOT_FINITE = "not a finite number"
_TOO_LONG = f"more than {MAX_DIGITS} digits"


def _json_constant(token: str) -> _BadNumber:
    return _BadNumber(token, _NOT_FINITE)  # NaN, Infinity, -Infinity


def _json_float(text: str) -> float | _BadNumber:
    if len(text) > MAX_DIGITS + 20:
        return _BadNumber(text, _TOO_LONG)
    value = float(text)
    return value if math.isfinite(value) else _BadNumber(text, f"{_NOT_FINITE} (beyond the range of a double)")


def _json_int(text: str) -> int | _BadNumber:
    return _BadNumber(text, _TOO_LONG) if len(text.lstrip("-")) > MAX_DIGITS else int(text)


class _DocumentLimitError(Exception):
    """Internal: a document exceeds a limit of this module; the message says which."""


class _BoundedLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with this module's limits: nesting, values after alias expansion, numbers."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_NESTING:
                mark = self.peek_event().start_mark
                raise _DocumentLimitError(
                    f"the document is nested more than {MAX_NESTING} levels deep (line {mark.line + 1}); "
                    "a bond-graph file needs 6"
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def compose_document(self):
        node = super().compose_document()
        _check_expanded_size(node)
        return node

    def construct_yaml_int(self, node):
        digits = sum(ch.isdigit() for ch in node.value)
        if digits > MAX_DIGITS:
            return _BadNumber(node.value, _TOO_LONG)
        return super().construct_yaml_int(node)

    def construct_yaml_float(self, node):
        value = super().construct_yaml_float(node)
        return value if math.isfinite(value) else _BadNumber(node.value, _NOT_FINITE)


_BoundedLoader.add_constructor("tag:yaml.org,2002:int", _BoundedLoader.construct_yaml_int)
_BoundedLoader.add_constructor("tag:yaml.org,2002:float", _BoundedLoader.construct_yaml_float)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _check_expanded_size(root: yaml.Node | None) -> None:
    """Raise :class:`_DocumentLimitError` if ``root`` expands (aliases copied out) to more than :data:`MAX_VALUES`.

    Each distinct node is visited once (sizes are memoised), so a billion-laughs document is
    measured in the time of its text.
    """
    if root is None:
        return
    size: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            on_path.discard(key)
            size[key] = 1 + sum(size[id(c)] for c in _children(node))
            if size[key] > MAX_VALUES:
                raise _DocumentLimitError(
                    f"the document expands to more than {MAX_VALUES} values through its aliases (*name) "
                    f"(line {node.start_mark.line + 1}); write the values out or use fewer aliases"
                )
            continue
        if key in size:
            continue
        if key in on_path:
            raise _DocumentLimitError(
                f"an alias contains itself (line {node.start_mark.line + 1}); a bond-graph file is a tree"
            )
        on_path.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in size)


def _check_data_size(data: object) -> None:
    """Raise :class:`_DocumentLimitError` if parsed JSON ``data`` is nested or sized beyond the limits."""
    count = 0
    stack = [(data, 1)]
    while stack:
        value, depth = stack.pop()
        count += 1
        if depth > MAX_NESTING:
            raise _DocumentLimitError(f"the document is nested more than {MAX_NESTING} levels deep; a bond-graph "
                                      "file needs 6")
        if count > MAX_VALUES:
            raise _DocumentLimitError(f"the document has more than {MAX_VALUES} values")
        if isinstance(value, dict):
            stack.extend((v, depth + 1) for v in value.values())
        elif isinstance(value, list):
            stack.extend((v, depth + 1) for v in value)


# --- writing ----------------------------------------------------------------------------------
def to_dict(graph: BondGraph) -> dict[str, Any]:
    """The graph as plain data (dicts, lists, strings, ints) following schema version 1.

    Parameters
    ----------
    graph
        The bond graph to store.

    Returns
    -------
    dict
        JSON- and YAML-serialisable; :func:`from_dict` turns it back into an equal graph.

    Raises
    ------
    ExpressionError
        If an expression has no text form that reads back to an equal expression (an
        undefined function, a symbol whose name is not an identifier, a float of more than
        double precision).
    """
    elements = graph.elements
    return {
        "format": FORMAT,
        "version": VERSION,
        "name": graph.name,
        "elements": [_element_to_dict(el) for el in elements.values()],
        "bonds": [
            {"name": b.name, "tail": _end_to_data(b.tail, elements), "head": _end_to_data(b.head, elements)}
            for b in graph.bonds
        ],
        "ports": {name: _end_to_data(ref, elements) for name, ref in graph.ports.items()},
        "preferred_states": list(graph.preferred_states),
    }


def _element_to_dict(el: Element) -> dict[str, Any]:
    out: dict[str, Any] = {"name": el.name, "kind": el.kind}
    out.update(_fields_to_dict(el, f"{el.kind} {el.name!r}"))
    return out


def _fields_to_dict(el: Element, where: str) -> dict[str, Any]:
    if el.kind not in _KINDS:
        raise FileFormatError([f"{where}: elements of kind {el.kind!r} have no file representation"])
    spec = _KINDS[el.kind][1]
    unknown = [f.name for f in dataclasses.fields(el) if f.init and f.name != "name" and f.name not in spec]
    if unknown:  # a field added to an element class but not to this schema
        raise FileFormatError([f"{where}: field(s) {unknown} have no file representation in version {VERSION}"])
    out: dict[str, Any] = {}
    for name, ftype in spec.items():
        value = getattr(el, name)
        if value is None or (ftype == _SIGNALS and not value):
            continue
        if ftype == _EXPR:
            out[name] = _expression_to_text(value, f"{where}, field {name!r}")
        elif ftype == _SIGNALS:
            out[name] = list(value)
        elif ftype == _MODES:
            out[name] = {
                mode: {"kind": law.kind, **_fields_to_dict(law, f"{where}, mode {mode!r}")}
                for mode, law in value.items()
            }
        else:
            out[name] = value
    return out


def _expression_to_text(expr: sp.Basic, where: str) -> str:
    text = expression_to_text(expr)
    try:
        back = parse_expression(text, context=where)
    except ExpressionError as exc:
        raise ExpressionError(
            f"{where}: the expression {text!r} cannot be stored in a file ({exc}); use numbers, "
            "symbols with identifier names and the functions of bondgraph.expressions.ALLOWED_FUNCTIONS"
        ) from None
    if back != expr and not _same_value(back, expr):
        raise ExpressionError(
            f"{where}: the expression {expr} cannot be stored exactly as text (it would read back as "
            f"{back}); use exact numbers (Rational) or double-precision floats"
        )
    return text


def _same_value(a: sp.Basic, b: sp.Basic) -> bool:
    try:
        return bool(sp.simplify(a - b) == 0)
    except (TypeError, ValueError):  # e.g. relational or boolean values
        return False


def _end_to_data(ref: PortRef, elements: Mapping[str, Element]) -> str | dict[str, str | None]:
    text = str(ref)
    if _resolve(text, elements) == ref:
        return text
    return {"element": ref.element, "port": ref.port}


def _resolve(text: str, elements: Mapping[str, Element]) -> PortRef:
    """``"element"`` or ``"element.port"`` -> :class:`PortRef` (as :meth:`Builder.resolve`)."""
    if text in elements:
        return PortRef(text, "p" if isinstance(elements[text], OnePort) else None)
    head, _, port = text.rpartition(".")
    if head in elements:
        return PortRef(head, port)
    return PortRef(text, None)


def dumps(graph: BondGraph, format: str = "json") -> str:
    """The graph as JSON or YAML text.

    Parameters
    ----------
    graph
        The bond graph.
    format
        ``"json"`` or ``"yaml"``.

    Returns
    -------
    str
        The text of the file :func:`save` would write.
    """
    data = to_dict(graph)
    if format == "json":
        return json.dumps(data, indent=2, ensure_ascii=False) + "\n"
    if format == "yaml":
        return yaml.safe_dump(data, sort_keys=False, allow_unicode=True, default_flow_style=False, width=1000)
    raise FileFormatError([f"unknown format {format!r}; expected 'json' or 'yaml'"])


def save(graph: BondGraph, path: str | os.PathLike) -> Path:
    """Write ``graph`` to ``path``, as JSON (``.json``) or YAML (``.yaml``, ``.yml``).

    Parameters
    ----------
    graph
        The bond graph.
    path
        Destination; its suffix selects the format.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    FileFormatError
        For an unknown suffix.
    ExpressionError
        If an expression of the graph cannot be stored as text (see :func:`to_dict`).
    """
    path = Path(path)
    text = dumps(graph, _format_of(path))
    path.write_text(text, encoding="utf-8")
    return path


def _format_of(path: Path) -> str:
    fmt = _SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise FileFormatError(
            [f"cannot tell the format of {str(path)!r} from its suffix {path.suffix!r}; use .json, .yaml or .yml"]
        )
    return fmt


# --- reading ----------------------------------------------------------------------------------
def loads(text: str, format: str = "json", *, source: str | None = None) -> BondGraph:
    """Read a graph from JSON or YAML text.

    Parameters
    ----------
    text
        The file contents.
    format
        ``"json"`` or ``"yaml"`` (YAML is read with :func:`yaml.safe_load` only).
    source
        Where the text comes from (a file name), used in error messages.

    Returns
    -------
    BondGraph
        The validated graph.

    Raises
    ------
    FileFormatError, ExpressionError, ElementError, GraphValidationError
        See :func:`from_dict`; text that is not valid JSON/YAML is a :class:`FileFormatError`.
    """
    where = source or f"{format} text"
    if format not in ("json", "yaml"):
        raise FileFormatError([f"unknown format {format!r}; expected 'json' or 'yaml'"], where)
    if len(text) > MAX_DOCUMENT_CHARS:
        raise FileFormatError(
            [f"the document has {len(text)} characters, more than {MAX_DOCUMENT_CHARS} "
             "(bondgraph.io.MAX_DOCUMENT_CHARS)"],
            where,
        )
    try:
        data = _parse_json(text) if format == "json" else _parse_yaml(text)
    except _DocumentLimitError as exc:
        raise FileFormatError([str(exc)], where) from None
    except json.JSONDecodeError as exc:
        raise FileFormatError([f"not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}"], where) from None
    except yaml.YAMLError as exc:
        raise FileFormatError([f"not valid YAML: {' '.join(str(exc).split())[:300]}"], where) from None
    return from_dict(data, source=where)


def _parse_json(text: str) -> object:
    try:
        data = json.loads(text, parse_constant=_json_constant, parse_float=_json_float, parse_int=_json_int)
    except RecursionError:
        raise _DocumentLimitError(f"the document is nested more than {MAX_NESTING} levels deep") from None
    _check_data_size(data)
    return data


_DEEP_FLOW = re.compile(rf"(?:[\[{{]\s*){{{MAX_NESTING + 1}}}")


def _parse_yaml(text: str) -> object:
    if _DEEP_FLOW.search(text):  # the scanner is slow on thousands of open brackets: refuse them first
        raise _DocumentLimitError(f"the document is nested more than {MAX_NESTING} levels deep (a run of brackets)")
    loader = _BoundedLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def load(path: str | os.PathLike) -> BondGraph:
    """Read a graph written by :func:`save` (or by hand): JSON or YAML by the suffix.

    Parameters
    ----------
    path
        A ``.json``, ``.yaml`` or ``.yml`` file.

    Returns
    -------
    BondGraph
        The validated graph.

    Raises
    ------
    FileFormatError
        For an unknown suffix, text that is not UTF-8/JSON/YAML, or data off the schema.
    ExpressionError, ElementError, GraphValidationError
        See :func:`from_dict`.
    OSError
        If the file cannot be read.
    """
    path = Path(path)
    fmt = _format_of(path)
    size = path.stat().st_size
    if size > 4 * MAX_DOCUMENT_CHARS:  # UTF-8 takes at most 4 bytes a character; loads checks the characters
        raise FileFormatError([f"the file has {size} bytes, far more than a bond-graph file (at most "
                               f"{MAX_DOCUMENT_CHARS} characters, bondgraph.io.MAX_DOCUMENT_CHARS)"], str(path))
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileFormatError([f"not UTF-8 text: {exc.reason} at byte {exc.start}"], str(path)) from None
    return loads(text, fmt, source=str(path))


def from_dict(data: object, *, source: str | None = None) -> BondGraph:
    """Build a graph from data following the schema (the inverse of :func:`to_dict`).

    Parameters
    ----------
    data
        The mapping read from a file.
    source
        Where the data comes from (a file name), used in error messages.

    Returns
    -------
    BondGraph
        The validated graph.

    Raises
    ------
    FileFormatError
        Listing every problem with the shape of the data: wrong ``format`` or ``version``,
        unknown or missing keys, unknown element kinds or fields, values of the wrong type,
        malformed bond ends.
    ExpressionError
        For expressions that are malformed or use a forbidden construct (every one found).
    ElementError
        For element values the element classes reject (a negative inertia, a bad name).
    GraphValidationError
        For structural problems of the graph (dangling ports, unknown elements in bonds,
        unknown preferred states, ...).
    """
    reader = _Reader(source)
    return reader.read(data)


def _unusable_number(value: object) -> str:
    """Why ``value`` (read from a file) is a number that may not be used, or ``""``."""
    if isinstance(value, _BadNumber):
        return f"the number {value} is {value.reason}"
    if isinstance(value, float) and not math.isfinite(value):
        return f"the number {value!r} is {_NOT_FINITE}"
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() * math.log10(2) > MAX_DIGITS:
        return f"an integer of about {value.bit_length() * math.log10(2):.0f} digits has {_TOO_LONG}"
    return ""


class _SkipError(Exception):
    """Internal: an item has problems (already recorded by :class:`_Reader`); skip it."""


class _Reader:
    def __init__(self, source: str | None):
        self.source = source
        self.prefix = f"{source}: " if source else ""
        self.format_problems: list[str] = []
        self.expression_problems: list[str] = []
        self.element_problems: list[str] = []

    def problem(self, text: str) -> None:
        self.format_problems.append(text)

    def read(self, data: object) -> BondGraph:
        if not isinstance(data, Mapping):
            raise FileFormatError([f"expected a mapping at the top level, found {_describe(data)}"], self.source or "")
        self.header(data)
        name = data.get("name")
        if not isinstance(name, str) or not name:
            self.problem(f"'name' (the graph's name) must be a non-empty string, found {_describe(name)}")
            name = "graph"
        elements = self.elements(data.get("elements"), "elements" in data)
        bonds = self.bonds(data.get("bonds", []), elements)
        ports = self.ports(data.get("ports", {}), elements)
        preferred = self.preferred(data.get("preferred_states", []))
        self.raise_problems()
        graph_problems = [
            f"preferred state {n!r} is not an element of the graph" for n in preferred if n not in elements
        ]
        try:
            graph = BondGraph(name, elements, tuple(bonds), ports, tuple(preferred))
        except GraphValidationError as exc:
            raise GraphValidationError([*exc.problems, *graph_problems], exc.subject) from None
        if graph_problems:
            raise GraphValidationError(graph_problems, name)
        return graph

    def raise_problems(self) -> None:
        if self.format_problems:
            raise FileFormatError(self.format_problems, self.source or "")
        if self.expression_problems:
            raise ExpressionError("\n".join(self.expression_problems))
        if self.element_problems:
            raise ElementError("\n".join(self.element_problems))

    # --- header ------------------------------------------------------------------------------
    def header(self, data: Mapping) -> None:
        unknown = [k for k in data if k not in _TOP_LEVEL]
        if unknown:
            self.problem(f"unknown top-level key(s) {_brief(unknown)}; the keys are {list(_TOP_LEVEL)}")
        fmt = data.get("format")
        if fmt != FORMAT:
            self.problem(
                f"'format' must be {FORMAT!r}, found {_describe(fmt)}"
                + ("" if "format" in data else " (is this a bond-graph file?)")
            )
        version = data.get("version")
        if "version" not in data:
            self.problem(f"'version' is missing; this version of bondshift reads version {VERSION}")
        elif not isinstance(version, int) or isinstance(version, bool) or version != VERSION:
            newer = isinstance(version, int) and not isinstance(version, bool) and version > VERSION
            self.problem(
                f"'version' {_brief(version)} is not supported; this version of bondshift reads version {VERSION}"
                + (" (the file was written by a newer bondshift: upgrade)" if newer else "")
            )

    # --- elements ----------------------------------------------------------------------------
    def elements(self, items: object, present: bool) -> dict[str, Element]:
        out: dict[str, Element] = {}
        if not present:
            self.problem("'elements' is missing: expected a list of elements")
            return out
        if not isinstance(items, list):
            self.problem(f"'elements' must be a list of elements, found {_describe(items)}")
            return out
        for index, item in enumerate(items):
            el = self.element(item, index)
            if el is None:
                continue
            if el.name in out:
                self.problem(f"element {index + 1}: the name {_brief(el.name)} is used twice; names must be unique")
                continue
            out[el.name] = el
        return out

    def element(self, item: object, index: int) -> Element | None:
        label = f"element {index + 1}"
        if not isinstance(item, Mapping):
            self.problem(f"{label}: expected a mapping with 'name' and 'kind', found {_describe(item)}")
            return None
        name = item.get("name")
        if "name" not in item:
            self.problem(f"{label} (kind {_brief(item.get('kind'))}): 'name' is missing")
            return None
        if not isinstance(name, str):
            self.problem(f"{label}: 'name' must be a string, found {_describe(name)}")
            return None
        kind = self.kind(item, f"{label} ({_brief(name)})", None)
        if kind is None:
            return None
        where = f"{kind} {_brief(name)}"
        fields = {k: v for k, v in item.items() if k not in ("name", "kind")}
        try:
            kwargs = self.fields(kind, fields, where, name)
        except _SkipError:
            return None
        cls = _KINDS[kind][0]
        try:
            return cls(name, **kwargs)
        except ElementError as exc:
            self.element_problems.append(f"{self.prefix}{exc}")
        except ExpressionError as exc:  # pragma: no cover - expressions arrive parsed
            self.expression_problems.append(f"{self.prefix}{exc}")
        return None

    def kind(self, item: Mapping, label: str, allowed: tuple[str, ...] | None) -> str | None:
        if "kind" not in item:
            self.problem(f"{label}: 'kind' is missing; expected one of {list(allowed or _KINDS)}")
            return None
        raw = item["kind"]
        kind = _ALIASES.get(raw, raw) if isinstance(raw, (str, int)) and not isinstance(raw, bool) else None
        if kind not in _KINDS or (allowed is not None and kind not in allowed):
            self.problem(f"{label}: unknown kind {_brief(raw)}; expected one of {list(allowed or _KINDS)}")
            return None
        return kind

    def fields(self, kind: str, fields: Mapping, where: str, name: str) -> dict[str, Any]:
        spec = _KINDS[kind][1]
        bad = False
        unknown = [k for k in fields if k not in spec]
        if unknown:
            known = ", ".join(spec) if spec else "none besides 'name' and 'kind'"
            self.problem(f"{where}: unknown field(s) {_brief(unknown)}; the fields of {kind} are: {known}")
            bad = True
        out: dict[str, Any] = {}
        for field, value in fields.items():
            if field not in spec:
                continue
            ftype = spec[field]
            context = f"{self.prefix}{where}, field {field!r}"
            if value is None:
                continue  # an explicit null means "default", like an omitted field
            if ftype == _EXPR:
                unusable = _unusable_number(value)
                if unusable:
                    self.expression_problems.append(f"{context}: {unusable}; give a finite value within the range "
                                                    "of a double")
                    bad = True
                    continue
                if isinstance(value, bool) or not isinstance(value, (str, int, float)):
                    self.problem(f"{where}, field {field!r}: expected an expression as text, found {_describe(value)}")
                    bad = True
                    continue
                text = value if isinstance(value, str) else repr(value)
                try:
                    out[field] = parse_expression(text, context=context)
                except ExpressionError as exc:
                    self.expression_problems.append(str(exc))
                    bad = True
            elif ftype == _SIGNALS:
                if isinstance(value, str):
                    value = [value]
                if not isinstance(value, list) or not all(isinstance(s, str) for s in value):
                    self.problem(f"{where}, field {field!r}: expected a list of signal names, found {_describe(value)}")
                    bad = True
                    continue
                out[field] = tuple(value)
            elif ftype == _STRING:
                if not isinstance(value, str):
                    self.problem(f"{where}, field {field!r}: expected a string, found {_describe(value)}")
                    bad = True
                    continue
                out[field] = value
            elif ftype == _MODES:
                modes = self.modes(value, where, name)
                if modes is None:
                    bad = True
                    continue
                out[field] = modes
        if kind == "Switched" and "modes" not in fields:
            self.problem(f"{where}: 'modes' is missing; expected a mapping mode name -> Se, Sf or R")
            bad = True
        if bad:
            raise _SkipError
        return out

    def modes(self, value: object, where: str, name: str) -> dict[str, Element] | None:
        if not isinstance(value, Mapping) or not value:
            self.problem(
                f"{where}, field 'modes': expected a non-empty mapping mode name -> "
                f"{{kind: Se|Sf|R, ...}}, found {_describe(value)}"
            )
            return None
        out: dict[str, Element] = {}
        ok = True
        for mode, item in value.items():
            label = f"{where}, mode {_brief(mode)}"
            if not isinstance(mode, str):
                self.problem(f"{label}: a mode name must be a string, found {_describe(mode)} (quote it in YAML)")
                ok = False
                continue
            if not isinstance(item, Mapping):
                self.problem(f"{label}: expected a mapping with 'kind' (Se, Sf or R), found {_describe(item)}")
                ok = False
                continue
            if "name" in item and item["name"] != name:
                self.problem(
                    f"{label}: 'name' {_brief(item['name'])} differs from the switched element's name; "
                    "a mode takes the name of its element, remove 'name'"
                )
                ok = False
                continue
            kind = self.kind(item, label, _SWITCHABLE_KINDS)
            if kind is None:
                ok = False
                continue
            fields = {k: v for k, v in item.items() if k not in ("name", "kind")}
            try:
                kwargs = self.fields(kind, fields, label, name)
            except _SkipError:
                ok = False
                continue
            try:
                out[mode] = _KINDS[kind][0](name, **kwargs)
            except ElementError as exc:
                self.element_problems.append(f"{self.prefix}{exc}")
                ok = False
        return out if ok else None

    # --- bonds, ports, preferred states --------------------------------------------------------
    def bonds(self, items: object, elements: Mapping[str, Element]) -> list[Bond]:
        if not isinstance(items, list):
            self.problem(f"'bonds' must be a list of bonds, found {_describe(items)}")
            return []
        out = []
        for index, item in enumerate(items):
            label = f"bond {index + 1}"
            if not isinstance(item, Mapping):
                self.problem(f"{label}: expected a mapping with 'tail' and 'head', found {_describe(item)}")
                continue
            name = item.get("name", f"b{index + 1}")
            if not isinstance(name, str) or not name:
                self.problem(f"{label}: 'name' must be a non-empty string, found {_describe(name)}")
                continue
            label = f"bond {_brief(name)}"
            unknown = [k for k in item if k not in ("name", "tail", "head")]
            if unknown:
                self.problem(f"{label}: unknown field(s) {_brief(unknown)}; the fields of a bond are: name, tail, head")
            ends = []
            for end in ("tail", "head"):
                if end not in item:
                    self.problem(
                        f"{label}: {end!r} is missing; expected 'element', 'element.port' or {{element, port}}"
                    )
                    continue
                ref = self.end(item[end], elements, f"{label}, {end}")
                if ref is not None:
                    ends.append(ref)
            if len(ends) == 2 and not unknown:
                out.append(Bond(name, ends[0], ends[1]))
        return out

    def end(self, value: object, elements: Mapping[str, Element], label: str) -> PortRef | None:
        expected = "expected 'element', 'element.port' or a mapping {element: ..., port: ...}"
        if isinstance(value, str):
            if not _END_PATTERN.match(value):
                self.problem(f"{label}: malformed bond end {_brief(value)}; {expected}")
                return None
            return _resolve(value, elements)
        if isinstance(value, Mapping):
            unknown = [k for k in value if k not in ("element", "port")]
            element = value.get("element")
            port = value.get("port")
            if unknown or not isinstance(element, str) or not element or not (port is None or isinstance(port, str)):
                self.problem(f"{label}: malformed bond end {_brief(value)}; {expected} (element and port as strings)")
                return None
            if "port" not in value:
                return _resolve(element, elements) if element in elements else PortRef(element, None)
            return PortRef(element, port)
        self.problem(f"{label}: malformed bond end {_describe(value)}; {expected}")
        return None

    def ports(self, value: object, elements: Mapping[str, Element]) -> dict[str, PortRef]:
        if not isinstance(value, Mapping):
            self.problem(f"'ports' must be a mapping port name -> element end, found {_describe(value)}")
            return {}
        out = {}
        for name, end in value.items():
            if not isinstance(name, str):
                self.problem(f"'ports': a port name must be a string, found {_describe(name)}")
                continue
            ref = self.end(end, elements, f"port {_brief(name)}")
            if ref is not None:
                out[name] = ref
        return out

    def preferred(self, value: object) -> list[str]:
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            self.problem(f"'preferred_states' must be a list of element names, found {_describe(value)}")
            return []
        return list(value)
