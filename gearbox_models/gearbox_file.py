"""Gearbox description files (TOML or YAML, one schema), read without evaluating anything.

A file holds the content of a :class:`~gearbox_models.gearbox.Gearbox`::

    format = "bondshift.gearbox"
    version = 1
    name = "simpson-3"
    input = "S"                       # member names are global
    output = "C2"
    joins = [["S1", "S2"]]            # optional: members joined into one shaft
    grounded = []                     # optional: members held to the housing for good
    massless = []                     # optional: members without inertia

    [[sets]]
    name = "front"
    kind = "simple"                   # simple | double-pinion | ravigneaux
    sun = "S1"                        # one key per port of the kind
    ring = "R1"
    carrier = "C1"
    teeth = { sun = 30, ring = 72 }   # or: ratios = { h = 2.4 }  (a number or a symbol name)

    [[elements]]
    name = "A"
    kind = "clutch"                   # clutch (two members) | brake (one member)
    members = ["R1", "C2"]
    pack = { faces = 8 }              # optional: ClutchPack fields

    [inertias]                        # optional, kg m^2; members not given stay symbolic
    S1 = 0.004

    [shift_table]                     # optional; else `bondshift gears` proposes one
    "1" = ["A", "B"]

    [provenance]                      # optional: where the data come from
    inertias = "[E] scaled from ..."

YAML files have the same keys.  TOML is read with :mod:`tomllib`, YAML with a safe loader
that refuses aliases (no billion laughs); files are at most :data:`MAX_FILE_BYTES`.  Every
error is one :class:`GearboxFileError` naming the file and the key path
(``sets[2].teeth.ring``), what was expected and what was found.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from .gearbox import (
    SET_KINDS,
    Gearbox,
    GearboxError,
    brake,
    clutch,
    gear_set,
    inertia_pairs,
    table_pairs,
)
from .parameters import ClutchPack

__all__ = ["FORMAT", "MAX_FILE_BYTES", "GearboxFileError", "is_gearbox_file", "load_gearbox_file"]

FORMAT = "bondshift.gearbox"
"""The value of the ``format`` key."""
VERSION = 1
MAX_FILE_BYTES = 1_000_000
"""Largest gearbox file read [bytes]."""
SUFFIXES = (".toml", ".yaml", ".yml")

_TOP = {"format", "version", "name", "input", "output", "joins", "grounded", "massless", "sets", "elements",
        "inertias", "shift_table", "preferred_states", "provenance", "description"}
_SET = {"name", "kind", "teeth", "ratios"}
_ELEMENT = {"name", "kind", "members", "pack"}
_PACK = {f.name for f in dataclasses.fields(ClutchPack)}


class GearboxFileError(ValueError):
    """A gearbox file cannot be read: names the file and the key path."""


class _NoAliasLoader(yaml.SafeLoader):
    """A safe loader that refuses anchors and aliases (they can expand exponentially)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise GearboxFileError(f"YAML aliases are not allowed in a gearbox file (line {event.start_mark.line + 1})")
        return super().compose_node(parent, index)


def is_gearbox_file(path: str | Path) -> bool:
    """Whether ``path`` looks like a gearbox file: a TOML file, or YAML with ``format: bondshift.gearbox``."""
    p = Path(path)
    if p.suffix.lower() == ".toml":
        return True
    if p.suffix.lower() not in (".yaml", ".yml") or not p.is_file():
        return False
    head = p.read_text(encoding="utf-8", errors="replace")[:4000]
    return FORMAT in head


def _read(path: Path) -> Any:
    if not path.is_file():
        raise GearboxFileError(f"{path}: no such gearbox file")
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise GearboxFileError(f"{path}: {size} bytes; a gearbox file is at most {MAX_FILE_BYTES} bytes")
    text = path.read_text(encoding="utf-8")
    try:
        if path.suffix.lower() == ".toml":
            return tomllib.loads(text)
        return yaml.load(text, Loader=_NoAliasLoader)
    except GearboxFileError as exc:
        raise GearboxFileError(f"{path}: {exc}") from None
    except (tomllib.TOMLDecodeError, yaml.YAMLError, RecursionError) as exc:
        raise GearboxFileError(f"{path}: not valid {path.suffix.lstrip('.').upper()}: "
                               f"{str(exc).splitlines()[0]}") from None


class _Reader:
    """Typed access to the document with key paths in every error."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, key: str, message: str):
        raise GearboxFileError(f"{self.path}: {key}: {message}")

    def mapping(self, value, key: str, allowed: set[str] | None = None) -> Mapping:
        if not isinstance(value, Mapping):
            self.fail(key, f"expected a table (mapping), found {type(value).__name__}")
        if allowed is not None:
            unknown = sorted(str(k) for k in value if k not in allowed)
            if unknown:
                self.fail(key, f"unknown key(s) {unknown}; allowed are {sorted(allowed)}")
        return value

    def string(self, value, key: str) -> str:
        if not isinstance(value, str) or not value:
            self.fail(key, f"expected a non-empty string, found {value!r}")
        return value

    def strings(self, value, key: str) -> list[str]:
        if not isinstance(value, list):
            self.fail(key, f"expected a list of names, found {type(value).__name__}")
        return [self.string(v, f"{key}[{i}]") for i, v in enumerate(value)]

    def number(self, value, key: str, *, integer: bool = False, positive: bool = True) -> float | int:
        ok = isinstance(value, numbers.Integral if integer else numbers.Real) and not isinstance(value, bool)
        if not ok:
            self.fail(key, f"expected {'an integer' if integer else 'a number'}, found {value!r}")
        if integer and abs(value) > 10**6:
            self.fail(key, f"expected an integer of at most 10^6, found one of {len(str(value))} digits")
        if not math.isfinite(value):
            self.fail(key, f"expected a finite number, found {value!r}")
        if positive and value <= 0:
            self.fail(key, f"expected a positive number, found {value!r}")
        return value

    def ratio(self, value, key: str):
        if isinstance(value, str):
            from bondgraph.expressions import parse_expression

            try:
                return parse_expression(value, context=key)
            except ValueError as exc:
                self.fail(key, str(exc))
        return self.number(value, key)


def _entries(r: _Reader, doc: Mapping, key: str, what: str) -> list:
    raw = doc.get(key)
    if not isinstance(raw, list) or not raw:
        r.fail(key, f"expected a non-empty list of {what}, found {raw!r}")
    return raw


def _sets(r: _Reader, doc: Mapping) -> tuple:
    out = []
    for i, s in enumerate(_entries(r, doc, "sets", "gear sets")):
        key = f"sets[{i}]"
        kind = r.string(r.mapping(s, key).get("kind"), f"{key}.kind")
        if kind not in SET_KINDS:
            r.fail(f"{key}.kind", f"expected one of {list(SET_KINDS)}, found {kind!r}")
        ports = SET_KINDS[kind]["ports"]
        r.mapping(s, key, _SET | set(ports))
        members = {p: r.string(s.get(p), f"{key}.{p}") for p in ports}
        name = r.string(s.get("name"), f"{key}.name")
        teeth = ratios = None
        if "teeth" in s:
            t = r.mapping(s["teeth"], f"{key}.teeth", set(SET_KINDS[kind]["teeth"]))
            teeth = {k: r.number(v, f"{key}.teeth.{k}", integer=True) for k, v in t.items()}
        if "ratios" in s:
            t = r.mapping(s["ratios"], f"{key}.ratios", set(SET_KINDS[kind]["ratios"]))
            ratios = {k: r.ratio(v, f"{key}.ratios.{k}") for k, v in t.items()}
        try:
            out.append(gear_set(kind, name, members, teeth=teeth, ratios=ratios))
        except GearboxError as exc:
            r.fail(key, "; ".join(exc.problems))
    return tuple(out)


def _elements(r: _Reader, doc: Mapping) -> tuple:
    out = []
    for i, e in enumerate(_entries(r, doc, "elements", "shift elements")):
        key = f"elements[{i}]"
        r.mapping(e, key, _ELEMENT)
        name = r.string(e.get("name"), f"{key}.name")
        kind = r.string(e.get("kind"), f"{key}.kind")
        members = r.strings(e.get("members"), f"{key}.members")
        pack = _pack(r, e.get("pack"), f"{key}.pack")
        if kind == "clutch":
            if len(members) != 2:
                r.fail(f"{key}.members", f"a clutch joins two members, found {members}")
            out.append(clutch(name, *members, pack))
        elif kind == "brake":
            if len(members) != 1:
                r.fail(f"{key}.members", f"a brake holds one member to the housing, found {members}")
            out.append(brake(name, members[0], pack))
        else:
            r.fail(f"{key}.kind", f"expected 'clutch' or 'brake', found {kind!r}")
    return tuple(out)


def _pack(r: _Reader, raw, key: str) -> ClutchPack | None:
    if raw is None:
        return None
    fields = r.mapping(raw, key, _PACK)
    values = {k: r.number(v, f"{key}.{k}", integer=(k == "faces")) for k, v in fields.items()}
    try:
        pack = ClutchPack(**values)
        _ = pack.max_static_torque  # radii checked here
    except ValueError as exc:
        r.fail(key, str(exc))
    return pack


def load_gearbox_file(path: str | Path) -> Gearbox:
    """Read a gearbox file (see the module docstring) into a validated :class:`Gearbox`.

    Raises
    ------
    GearboxFileError
        Naming the file and the key path, for every kind of problem: syntax, unknown keys,
        wrong types, non-finite or out-of-range numbers, and the gearbox's own validation
        (unknown members, clutches to themselves, table rows that are not gears, ...).
    """
    path = Path(path)
    doc = _read(path)
    r = _Reader(path)
    r.mapping(doc, "(top level)", _TOP)
    if doc.get("format", FORMAT) != FORMAT:
        r.fail("format", f"expected {FORMAT!r}, found {doc.get('format')!r} (is this a bond-graph file?)")
    if doc.get("version", VERSION) != VERSION:
        r.fail("version", f"expected {VERSION}, found {doc.get('version')!r}")
    sets, elements = _sets(r, doc), _elements(r, doc)
    inertias = {k: r.number(v, f"inertias.{k}") for k, v in r.mapping(doc.get("inertias", {}), "inertias").items()}
    table = {str(g): r.strings(v, f"shift_table.{g}")
             for g, v in r.mapping(doc.get("shift_table", {}), "shift_table").items()}
    joins = [r.strings(j, f"joins[{i}]") for i, j in enumerate(_list(r, doc, "joins"))]
    provenance = r.mapping(doc.get("provenance", {}), "provenance")
    try:
        return Gearbox(
            name=r.string(doc.get("name"), "name"),
            sets=sets,
            elements=elements,
            input=r.string(doc.get("input"), "input"),
            output=r.string(doc.get("output"), "output"),
            joins=tuple(tuple(j) for j in joins),
            grounded=tuple(r.strings(doc.get("grounded", []), "grounded")),
            inertias=inertia_pairs(inertias),
            massless=tuple(r.strings(doc.get("massless", []), "massless")),
            shift_table=table_pairs(table),
            preferred_states=tuple(r.strings(doc.get("preferred_states", []), "preferred_states")),
            provenance=tuple((str(k), str(v)) for k, v in provenance.items()),
        )
    except GearboxError as exc:
        raise GearboxFileError(f"{path}: " + "; ".join(exc.problems)) from None


def _list(r: _Reader, doc: Mapping, key: str) -> list:
    value = doc.get(key, [])
    if not isinstance(value, list):
        r.fail(key, f"expected a list, found {type(value).__name__}")
    return value
