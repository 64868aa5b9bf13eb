"""A planetary gearbox as a value: gear sets, joins, shift elements, input, output, inertias, table.

A :class:`Gearbox` is frozen and compares by content, so it can key caches.  It describes

* **gear sets** (:class:`GearSet`): simple, double-pinion or Ravigneaux, each with its members
  (port -> member name) and its ratios, given as tooth counts or as ratios (numbers or
  symbols);
* **joins**: groups of members rigidly joined into one rotating shaft (e.g. ``S1 = S2``);
* **grounded** members (held to the housing for good, e.g. the thesis' sun S3);
* **shift elements** (:class:`ShiftElement`): a clutch between two members or a brake from a
  member to the housing, each with its :class:`~gearbox_models.parameters.ClutchPack`;
* the **input** and **output** members, member **inertias** [kg m^2] (symbols ``I_<member>``
  where no number is given; members named in ``massless`` have none) and, optionally, a
  **shift table** (gear -> engaged elements).

Member names are global: every member of every set has its own name, which names its speed
``w_<member>`` [rad/s] and inertia ``I_<member>``.  :meth:`Gearbox.bond_graph` builds the
bond graph from the existing components (:mod:`gearbox_models.planetary`,
:mod:`gearbox_models.shift_elements`): set ``s`` is instanced under the prefix ``s`` (member
junction ``s.<member>``, inertia ``s.I_<member>``), a join is a bond between member
junctions, a grounded member sits on a zero-flow source.

Validation collects every problem at once into one :class:`GearboxError` naming the set,
member or element concerned.
"""

from __future__ import annotations

import itertools
import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import networkx as nx
import sympy as sp

from bondgraph.expressions import as_expression

from .parameters import ClutchPack

__all__ = [
    "BRAKE",
    "CLUTCH",
    "SET_KINDS",
    "GearSet",
    "Gearbox",
    "GearboxError",
    "ShiftElement",
    "brake",
    "clutch",
    "double_pinion_set",
    "gear_set",
    "ravigneaux_set",
    "simple_set",
]

CLUTCH = "clutch"
BRAKE = "brake"

SET_KINDS: Mapping[str, dict] = MappingProxyType({
    "simple": {"ports": ("sun", "ring", "carrier"), "ratios": ("h",), "teeth": ("sun", "ring")},
    "double-pinion": {"ports": ("sun", "ring", "carrier"), "ratios": ("h",), "teeth": ("sun", "ring")},
    "ravigneaux": {"ports": ("sun1", "sun2", "carrier", "ring"), "ratios": ("h1", "h2"),
                   "teeth": ("sun1", "sun2", "ring")},
})
"""Kind -> its ports, ratio names and tooth-count names.

Ratios: simple and double-pinion :math:`h = z_r/z_s`; Ravigneaux :math:`h_1 = z_{s1}/z_{s2}`,
:math:`h_2 = z_r/z_{s2}` (thesis notation).
"""


class GearboxError(ValueError):
    """A gearbox description is invalid; ``problems`` lists every problem found."""

    def __init__(self, problems: Iterable[str], subject: str = ""):
        self.problems = list(problems)
        self.subject = subject
        head = f"gearbox {subject!r}: " if subject else ""
        super().__init__(head + "; ".join(self.problems))


def _is_number(v: object) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _as_ratio(value: object, context: str) -> sp.Expr:
    """A ratio or inertia as a sympy number or expression (non-finite numbers refused)."""
    if _is_number(value) and not math.isfinite(float(value)):
        raise GearboxError([f"{context} must be a finite number, found {value!r}"])
    return as_expression(value, context=context)


# ============================================================================= gear sets
@dataclass(frozen=True)
class GearSet:
    """One planetary gear set.

    Attributes
    ----------
    name
        Set name; the bond-graph instance prefix of its elements.
    kind
        ``"simple"``, ``"double-pinion"`` or ``"ravigneaux"`` (see :data:`SET_KINDS`).
    members
        ``(port, member)`` pairs, one per port of the kind.
    ratio_symbols
        One positive symbol per ratio of the kind (default ``h_<set>``, ``h1_<set>``, ...).
    ratio_values
        The ratios' values (exact numbers or expressions), ``None`` where left symbolic.
    teeth
        ``(name, count)`` pairs when the set was given by tooth counts, else ``()``.
    """

    name: str
    kind: str
    members: tuple[tuple[str, str], ...]
    ratio_symbols: tuple[sp.Symbol, ...]
    ratio_values: tuple[sp.Expr | None, ...]
    teeth: tuple[tuple[str, int], ...] = ()

    @property
    def member_of(self) -> dict[str, str]:
        """Port -> member name."""
        return dict(self.members)

    @property
    def member_names(self) -> tuple[str, ...]:
        """The members of this set."""
        return tuple(m for _, m in self.members)

    def ratio(self, name: str, *, symbolic: bool = False) -> sp.Expr:
        """The ratio ``name`` (``"h"``, ``"h1"``, ``"h2"``): its value, or its symbol."""
        i = SET_KINDS[self.kind]["ratios"].index(name)
        value = self.ratio_values[i]
        return self.ratio_symbols[i] if symbolic or value is None else value

    def problems(self) -> list[str]:
        """Every problem of this set alone (kind, ports, ratio ranges)."""
        where = f"set {self.name!r}"
        if self.kind not in SET_KINDS:
            return [f"{where}: kind {self.kind!r} is not one of {list(SET_KINDS)}"]
        out = []
        ports = SET_KINDS[self.kind]["ports"]
        given = [p for p, _ in self.members]
        if sorted(given) != sorted(ports):
            out.append(f"{where}: a {self.kind} set has members {list(ports)}, found {given}")
        names = [m for _, m in self.members]
        if len(set(names)) != len(names):
            out.append(f"{where}: one member name is used for two ports ({names}); name every member on its own")
        values = dict(zip(SET_KINDS[self.kind]["ratios"], self.ratio_values, strict=True))
        for rname, v in values.items():
            if v is not None and v.is_number and (not v.is_real or not v.is_finite or v <= 0):
                out.append(f"{where}: ratio {rname} must be a positive finite number, found {v}")
        out += self._range_problems(values)
        return out

    def _range_problems(self, values: Mapping[str, sp.Expr | None]) -> list[str]:
        where = f"set {self.name!r}"
        numeric = {k: float(v) for k, v in values.items() if v is not None and v.is_number and v.is_finite and v > 0}
        if self.kind in ("simple", "double-pinion") and "h" in numeric and numeric["h"] <= 1:
            return [f"{where}: h = z_ring/z_sun must exceed 1 (a ring has more teeth than its sun), "
                    f"found {numeric['h']:g}"]
        if self.kind == "ravigneaux" and {"h1", "h2"} <= numeric.keys() and numeric["h2"] <= numeric["h1"]:
            return [f"{where}: the teeth cannot mesh: h2 = z_ring/z_sun2 ({numeric['h2']:g}) must exceed "
                    f"h1 = z_sun1/z_sun2 ({numeric['h1']:g}), since the long pinion meshes sun 1 and the ring"]
        return []


def _make_set(kind: str, name: str, members: Mapping[str, str], teeth, ratios, symbols) -> GearSet:
    spec = SET_KINDS[kind]
    problems = []
    ratio_symbols = tuple(
        sp.Symbol(str(symbols.get(r)) if symbols and r in symbols else f"{r}_{name}", positive=True)
        for r in spec["ratios"]
    )
    if teeth is not None and ratios is not None:
        problems.append(f"set {name!r}: give tooth counts or ratios, not both")
    values: list[sp.Expr | None] = [None] * len(spec["ratios"])
    teeth_pairs: tuple[tuple[str, int], ...] = ()
    if teeth is not None:
        teeth = dict(teeth)
        bad = [f"{k}={v!r}" for k, v in teeth.items()
               if not (isinstance(v, numbers.Integral) and not isinstance(v, bool) and v > 0)]
        if bad or sorted(teeth) != sorted(spec["teeth"]):
            problems.append(f"set {name!r}: tooth counts must be positive integers for {list(spec['teeth'])}, "
                            f"found {teeth}")
        else:
            teeth_pairs = tuple((k, int(teeth[k])) for k in spec["teeth"])
            values = _ratios_from_teeth(kind, dict(teeth_pairs))
    elif ratios is not None:
        ratios = dict(ratios)
        unknown = sorted(set(ratios) - set(spec["ratios"]))
        if unknown:
            problems.append(f"set {name!r}: unknown ratio(s) {unknown}; a {kind} set has {list(spec['ratios'])}")
        for i, r in enumerate(spec["ratios"]):
            if r in ratios and ratios[r] is not None:
                try:
                    values[i] = _as_ratio(ratios[r], f"ratio {r} of set {name!r}")
                except ValueError as exc:
                    problems.append(str(exc))
    if problems:
        raise GearboxError(problems)
    return GearSet(name, kind, tuple(members.items()), ratio_symbols, tuple(values), teeth_pairs)


def _ratios_from_teeth(kind: str, z: Mapping[str, int]) -> list[sp.Expr]:
    if kind == "ravigneaux":
        return [sp.Rational(z["sun1"], z["sun2"]), sp.Rational(z["ring"], z["sun2"])]
    return [sp.Rational(z["ring"], z["sun"])]


def gear_set(kind: str, name: str, members: Mapping[str, str], *, teeth: Mapping[str, int] | None = None,
             ratios: Mapping[str, object] | None = None, symbols: Mapping[str, str] | None = None) -> GearSet:
    """A set of any kind of :data:`SET_KINDS`: ``members`` maps its ports to member names.

    ``teeth`` (names of the kind's ``teeth``) or ``ratios`` (its ``ratios``), or neither for
    symbols; ``symbols`` renames the ratio symbols (default ``<ratio>_<name>``).
    """
    if kind not in SET_KINDS:
        raise GearboxError([f"set {name!r}: kind {kind!r} is not one of {list(SET_KINDS)}"])
    return _make_set(kind, name, members, teeth, ratios, symbols)


def simple_set(name: str, *, sun: str, ring: str, carrier: str, teeth: Mapping[str, int] | None = None,
               h: object = None, symbol: str | None = None) -> GearSet:
    """A simple (single-pinion) set: :math:`\\omega_c = (\\omega_s + h\\,\\omega_r)/(1+h)`.

    Parameters
    ----------
    name
        Set name.
    sun, ring, carrier
        Member names.
    teeth
        ``{"sun": z_s, "ring": z_r}``; or give ``h = z_r/z_s`` directly (number, symbol or
        text), or neither for a symbolic ratio.
    symbol
        Name of the ratio symbol (default ``h_<name>``).
    """
    return _make_set("simple", name, {"sun": sun, "ring": ring, "carrier": carrier}, teeth,
                     None if h is None else {"h": h}, {"h": symbol} if symbol else None)


def double_pinion_set(name: str, *, sun: str, ring: str, carrier: str, teeth: Mapping[str, int] | None = None,
                      h: object = None, symbol: str | None = None) -> GearSet:
    """A double-pinion set: :math:`\\omega_s - \\omega_c = h\\,(\\omega_r - \\omega_c)`; see :func:`simple_set`."""
    return _make_set("double-pinion", name, {"sun": sun, "ring": ring, "carrier": carrier}, teeth,
                     None if h is None else {"h": h}, {"h": symbol} if symbol else None)


def ravigneaux_set(name: str, *, sun1: str, sun2: str, carrier: str, ring: str,
                   teeth: Mapping[str, int] | None = None, h1: object = None, h2: object = None,
                   symbols: Mapping[str, str] | None = None) -> GearSet:
    """A Ravigneaux set (two suns, one carrier, one ring); ``teeth`` names ``sun1, sun2, ring``.

    :math:`h_1 = z_{s1}/z_{s2}`, :math:`h_2 = z_r/z_{s2}`; see :mod:`gearbox_models.planetary`.
    """
    ratios = {k: v for k, v in (("h1", h1), ("h2", h2)) if v is not None} or None
    return _make_set("ravigneaux", name, {"sun1": sun1, "sun2": sun2, "carrier": carrier, "ring": ring},
                     teeth, ratios, symbols)


# ============================================================================= shift elements
@dataclass(frozen=True)
class ShiftElement:
    """A clutch (two members) or a brake (one member and the housing).

    Attributes
    ----------
    name
        Element name; its torque input is ``tau_<name>`` [N m] while it slips.
    members
        ``(a, b)`` for a clutch (slip speed :math:`\\omega_a - \\omega_b`), ``(a,)`` for a brake
        (slip speed :math:`\\omega_a`).
    pack
        Friction pack data (capacity, friction coefficients).
    """

    name: str
    members: tuple[str, ...]
    pack: ClutchPack = field(default_factory=ClutchPack)

    @property
    def kind(self) -> str:
        """``"clutch"`` or ``"brake"``."""
        return CLUTCH if len(self.members) == 2 else BRAKE


def clutch(name: str, a: str, b: str, pack: ClutchPack | None = None) -> ShiftElement:
    """A clutch joining members ``a`` and ``b`` when locked."""
    return ShiftElement(name, (a, b), pack or ClutchPack())


def brake(name: str, member: str, pack: ClutchPack | None = None) -> ShiftElement:
    """A brake holding ``member`` to the housing when locked."""
    return ShiftElement(name, (member,), pack or ClutchPack())


# ============================================================================= the gearbox
@dataclass(frozen=True)
class Gearbox:
    """A planetary gearbox (see the module docstring).

    Attributes
    ----------
    name
        Gearbox name.
    sets
        The gear sets.
    elements
        The shift elements, in the order of their torque inputs.
    input, output
        Input (turbine) and output members.
    joins
        Groups of members joined into one shaft.
    grounded
        Members held to the housing for good.
    inertias
        ``(member, value)`` pairs [kg m^2]; members not listed keep the symbol ``I_<member>``.
    massless
        Members without inertia.
    shift_table
        ``(gear, engaged elements)`` pairs, or ``()`` to use the synthesised table
        (:func:`gearbox_models.synthesis.synthesise_table`).
    preferred_states
        Members whose inertias causality should try first as states.
    provenance
        ``(topic, text)`` pairs: where the data come from.
    """

    name: str
    sets: tuple[GearSet, ...]
    elements: tuple[ShiftElement, ...]
    input: str
    output: str
    joins: tuple[tuple[str, ...], ...] = ()
    grounded: tuple[str, ...] = ()
    inertias: tuple[tuple[str, sp.Expr], ...] = ()
    massless: tuple[str, ...] = ()
    shift_table: tuple[tuple[str, frozenset[str]], ...] = ()
    preferred_states: tuple[str, ...] = ()
    provenance: tuple[tuple[str, str], ...] = field(default=(), compare=False)

    def __post_init__(self):
        try:  # plain numbers given as inertias become expressions (non-finite ones are refused here)
            object.__setattr__(self, "inertias", tuple((m, _as_ratio(v, f"inertia of member {m!r}"))
                                                       for m, v in self.inertias))
        except GearboxError as exc:
            raise GearboxError(exc.problems, self.name) from None
        problems = validate_gearbox(self)
        if problems:
            raise GearboxError(problems, self.name)
        order = {m: i for i, m in enumerate(self.members)}  # one value, whatever order the inertias came in
        object.__setattr__(self, "inertias", tuple(sorted(self.inertias, key=lambda mv: order[mv[0]])))

    # --- names ------------------------------------------------------------------------------
    @cached_property
    def members(self) -> tuple[str, ...]:
        """Every member of every set, in set order."""
        return tuple(m for s in self.sets for m in s.member_names)

    @cached_property
    def set_of(self) -> dict[str, GearSet]:
        """Member -> the set it belongs to."""
        return {m: s for s in self.sets for m in s.member_names}

    @cached_property
    def shafts(self) -> tuple[tuple[str, ...], ...]:
        """The rotating shafts: groups of joined members (a lone member is its own shaft)."""
        return _shafts(self.members, self.joins)

    def shaft_of(self, member: str) -> tuple[str, ...]:
        """The shaft (joined members) ``member`` belongs to."""
        for shaft in self.shafts:
            if member in shaft:
                return shaft
        raise GearboxError([f"no member {member!r}; members are {list(self.members)}"], self.name)

    @property
    def element_names(self) -> tuple[str, ...]:
        """Shift element names, in order."""
        return tuple(e.name for e in self.elements)

    def element(self, name: str) -> ShiftElement:
        """The shift element ``name``."""
        for e in self.elements:
            if e.name == name:
                return e
        raise GearboxError([f"no shift element {name!r}; the shift elements are {list(self.element_names)}"],
                           self.name)

    def pack(self, name: str) -> ClutchPack:
        """The friction pack of element ``name``."""
        return self.element(name).pack

    @property
    def packs(self) -> dict[str, ClutchPack]:
        """Element -> friction pack."""
        return {e.name: e.pack for e in self.elements}

    @property
    def table(self) -> dict[str, frozenset[str]]:
        """The shift table: the given one, else the synthesised proposal (gear -> engaged elements)."""
        if self.shift_table:
            return dict(self.shift_table)
        from .synthesis import synthesise_table

        return synthesise_table(self).table

    @property
    def gears(self) -> tuple[str, ...]:
        """Gear names of :attr:`table`, in table order."""
        return tuple(self.table)

    @property
    def forward_gears(self) -> tuple[str, ...]:
        """The forward gears (every gear but reverse ``R*`` and neutral ``N``), in table order."""
        return tuple(g for g in self.gears if not g.startswith(("R", "N")))

    def member_junction(self, member: str) -> str:
        """Element name of ``member``'s 1-junction in :meth:`bond_graph` (its speed by name)."""
        return f"{self.set_of[member].name}.{member}"

    def inertia_element(self, member: str) -> str:
        """Element name of ``member``'s inertia in :meth:`bond_graph` (e.g. ``set3.I_R3``)."""
        return f"{self.set_of[member].name}.I_{member}"

    # --- parameters -------------------------------------------------------------------------
    def inertia_symbol(self, member: str) -> sp.Symbol:
        """``I_<member>`` [kg m^2]."""
        return sp.Symbol(f"I_{member}")

    @cached_property
    def held_members(self) -> frozenset[str]:
        """Every member of a grounded shaft (they turn never and carry no inertia)."""
        return frozenset(m for g in self.grounded for m in self.shaft_of(g))

    def has_inertia(self, member: str) -> bool:
        """Whether ``member`` carries an inertia element (not massless, not grounded)."""
        return member not in self.massless and member not in self.held_members

    def substitutions(self) -> dict[sp.Symbol, sp.Expr]:
        """``{symbol: value}`` of every ratio and inertia given as a value."""
        out: dict[sp.Symbol, sp.Expr] = {}
        for s in self.sets:
            for sym, v in zip(s.ratio_symbols, s.ratio_values, strict=True):
                if v is not None:
                    out[sym] = v
        for m, v in self.inertias:
            out[self.inertia_symbol(m)] = v
        return out

    @property
    def is_numeric(self) -> bool:
        """Whether every ratio and every inertia has a number (needed to simulate)."""
        return not self.missing_values()

    def missing_values(self) -> list[str]:
        """The symbols without a numeric value (ratios and inertias)."""
        sub = self.substitutions()
        out = [str(sym) for s in self.sets for sym in s.ratio_symbols if not _numeric(sub.get(sym))]
        out += [f"I_{m}" for m in self.members if self.has_inertia(m) and not _numeric(sub.get(self.inertia_symbol(m)))]
        return out

    def require_numeric(self, what: str = "simulating it") -> None:
        """Raise :class:`GearboxError` naming every symbol left without a value."""
        missing = self.missing_values()
        if missing:
            raise GearboxError(
                [f"{what} needs a number for every ratio and member inertia; {missing} have none (give tooth "
                 "counts or ratios for every set and an inertia for every member)"], self.name)

    def symbolic(self) -> Gearbox:
        """The same topology with every ratio and inertia left as its symbol (for derivations; built once)."""
        from dataclasses import replace

        if "_symbolic" not in self.__dict__:  # memoised beside the (frozen) fields: not part of the value
            sets = tuple(replace(s, ratio_values=(None,) * len(s.ratio_values), teeth=()) for s in self.sets)
            self.__dict__["_symbolic"] = replace(self, sets=sets, inertias=())
        return self.__dict__["_symbolic"]

    # --- bond graphs ------------------------------------------------------------------------
    def component(self, *, symbolic: bool = False):
        """The gearbox as a bond-graph component with ports ``input`` and ``output``."""
        from .gearbox_graph import gearbox_component

        return gearbox_component(self, symbolic=symbolic)

    def bond_graph(self, *, symbolic: bool = False):
        """The closed gearbox: input torque ``tau_in`` on the input, load ``tau_out`` on the output."""
        from .gearbox_graph import closed_gearbox

        return closed_gearbox(self, symbolic=symbolic)

    def mode(self, locked: Iterable[str]) -> dict[str, str]:
        """The mode locking ``locked`` and letting every other element slip."""
        from .shift_elements import LOCKED, SLIPPING

        locked = set(locked)
        unknown = sorted(locked - set(self.element_names))
        if unknown:
            raise GearboxError([f"unknown shift element(s) {unknown}; the shift elements are "
                                f"{list(self.element_names)}"], self.name)
        return {n: (LOCKED if n in locked else SLIPPING) for n in self.element_names}

    def derive(self, mode: Mapping[str, str] | Iterable[str] | None = None, *, symbolic: bool = False):
        """Derive the closed gearbox in ``mode`` (a mode mapping or the locked elements).

        With the values the gearbox has (symbols where it has none); ``symbolic=True`` uses symbols only.
        """
        if mode is not None and not isinstance(mode, Mapping):
            mode = self.mode(mode)
        return self.bond_graph(symbolic=symbolic).derive(mode)

    def __str__(self) -> str:
        return (f"Gearbox {self.name!r}: {len(self.sets)} sets, {len(self.elements)} shift elements "
                f"({', '.join(self.element_names)}), input {self.input}, output {self.output}")


def _numeric(v) -> bool:
    return v is not None and sp.sympify(v).is_number


def _shafts(members: Sequence[str], joins: Sequence[Sequence[str]]) -> tuple[tuple[str, ...], ...]:
    g = nx.Graph()
    g.add_nodes_from(members)
    for group in joins:
        for a, b in itertools.pairwise(group):
            g.add_edge(a, b)
    order = {m: i for i, m in enumerate(members)}
    comps = [tuple(sorted(c, key=order.__getitem__)) for c in nx.connected_components(g)]
    return tuple(sorted(comps, key=lambda c: order[c[0]]))


# ============================================================================= validation
def validate_gearbox(gb: Gearbox) -> list[str]:
    """Every problem of ``gb`` as a sentence naming the set, member or element (empty if valid)."""
    problems: list[str] = []
    for s in gb.sets:
        problems += s.problems()
    problems += _name_problems(gb)
    members = [m for s in gb.sets for _, m in s.members]
    known = set(members)
    problems += _reference_problems(gb, known)
    if problems:
        return problems
    shafts = _shafts(members, gb.joins)
    shaft = {m: i for i, sh in enumerate(shafts) for m in sh}
    grounded = {shaft[m] for m in gb.grounded}
    problems += _element_problems(gb, shaft, grounded)
    if shaft[gb.input] == shaft[gb.output]:
        problems.append(f"input {gb.input!r} and output {gb.output!r} are one shaft; they must turn apart")
    for end in ("input", "output"):
        if shaft[getattr(gb, end)] in grounded:
            problems.append(f"the {end} member {getattr(gb, end)!r} is grounded; it cannot turn")
    if not _connected(gb, shaft):
        problems.append(f"there is no path from the input {gb.input!r} to the output {gb.output!r} through the "
                        "gear sets and shift elements; join or connect them")
    problems += _table_problems(gb)
    return problems


def _duplicates(names: Iterable[str]) -> list[str]:
    seen, dup = set(), []
    for n in names:
        if n in seen and n not in dup:
            dup.append(n)
        seen.add(n)
    return dup


def _name_problems(gb: Gearbox) -> list[str]:
    out = []
    for what, names in (("set", [s.name for s in gb.sets]), ("member", [m for s in gb.sets for _, m in s.members]),
                        ("shift element", [e.name for e in gb.elements]), ("gear", [g for g, _ in gb.shift_table])):
        for d in _duplicates(names):
            out.append(f"{what} name {d!r} is used twice; give each {what} its own name")
    for n in [s.name for s in gb.sets] + [m for s in gb.sets for _, m in s.members] + [e.name for e in gb.elements]:
        if not n or not n.replace("_", "a").isalnum() or n[0].isdigit():
            out.append(f"name {n!r} is not usable: use letters, digits and '_' (not first a digit)")
    clash = set(gb.element_names) & {m for s in gb.sets for _, m in s.members}
    out += [f"{c!r} names both a member and a shift element; rename one" for c in sorted(clash)]
    if not gb.sets:
        out.append("a gearbox needs at least one gear set")
    if not gb.elements:
        out.append("a gearbox needs at least one shift element")
    return out


def _reference_problems(gb: Gearbox, known: set[str]) -> list[str]:
    out = []

    def check(member: str, where: str) -> None:
        if member not in known:
            out.append(f"{where} names member {member!r}, which no set has; members are {sorted(known)}")

    for i, group in enumerate(gb.joins):
        if len(group) < 2:
            out.append(f"join {i + 1} {list(group)} joins fewer than two members")
        for m in group:
            check(m, f"join {'='.join(group)}")
    for d in _duplicates([m for g in gb.joins for m in g]):
        out.append(f"member {d!r} appears in two joins; put all members of one shaft in one join")
    for e in gb.elements:
        if len(e.members) not in (1, 2):
            out.append(f"shift element {e.name!r} has {len(e.members)} members; a clutch has two, a brake one")
        for m in e.members:
            check(m, f"{e.kind} {e.name!r}")
        if not isinstance(e.pack, ClutchPack):
            out.append(f"shift element {e.name!r}: pack must be a ClutchPack, found {type(e.pack).__name__}")
    check(gb.input, "the input")
    check(gb.output, "the output")
    for m in gb.grounded:
        check(m, "grounded")
    for m in gb.massless:
        check(m, "massless")
    for m, v in gb.inertias:
        check(m, "inertias")
        if m in gb.massless:
            out.append(f"member {m!r} is massless and has an inertia; remove one")
        if v.is_number and (not v.is_finite or not v.is_real or v <= 0):
            out.append(f"the inertia of member {m!r} must be a positive finite number [kg m^2], found {v}")
    for m in gb.preferred_states:
        check(m, "preferred_states")
    for gear, engaged in gb.shift_table:
        unknown = sorted(set(engaged) - {e.name for e in gb.elements})
        if unknown:
            out.append(f"shift table gear {gear!r} engages unknown element(s) {unknown}; the shift elements are "
                       f"{[e.name for e in gb.elements]}")
    return out


def _element_problems(gb: Gearbox, shaft: Mapping[str, int], grounded: set[int]) -> list[str]:
    out = []
    for e in gb.elements:
        if e.kind == CLUTCH:
            a, b = e.members
            if a == b:
                out.append(f"clutch {e.name!r} joins member {a!r} to itself")
            elif shaft[a] == shaft[b]:
                out.append(f"clutch {e.name!r} joins {a!r} and {b!r}, which are already one shaft (joined)")
            elif shaft[a] in grounded and shaft[b] in grounded:
                out.append(f"clutch {e.name!r} joins two grounded members {a!r} and {b!r}; it could never slip")
        elif shaft[e.members[0]] in grounded:
            out.append(f"brake {e.name!r} holds {e.members[0]!r}, which is grounded already")
    return out


def _connected(gb: Gearbox, shaft: Mapping[str, int]) -> bool:
    g = nx.Graph()
    g.add_nodes_from(set(shaft.values()))
    for s in gb.sets:
        ids = [shaft[m] for m in s.member_names]
        g.add_edges_from(itertools.pairwise(ids))
    for e in gb.elements:
        if e.kind == CLUTCH:
            g.add_edge(shaft[e.members[0]], shaft[e.members[1]])
    return nx.has_path(g, shaft[gb.input], shaft[gb.output])


def _table_problems(gb: Gearbox) -> list[str]:
    """Rows of a given shift table that are not gears, classified by the kinematics (cheap)."""
    from .kinematics import GEAR, kinematic_mode

    out = []
    for gear, engaged in gb.shift_table:
        km = kinematic_mode(gb, engaged)
        if km.kind != GEAR:
            out.append(f"shift table gear {gear!r} engages {sorted(engaged)}, which is not a gear of this topology "
                       f"but {km.kind} ({km.reason})")
        elif gear.startswith("R") and km.ratio > 0:
            out.append(f"shift table gear {gear!r} ({sorted(engaged)}) turns the output forwards (ratio "
                       f"{km.ratio:.4g}); a reverse gear needs a negative ratio")
        elif not gear.startswith(("R", "N")) and km.ratio < 0:
            out.append(f"shift table gear {gear!r} ({sorted(engaged)}) turns the output backwards (ratio "
                       f"{km.ratio:.4g}); name a reverse gear R")
    return out


# ============================================================================= construction help
def inertia_pairs(values: Mapping[str, object] | None, context: str = "inertia") -> tuple[tuple[str, sp.Expr], ...]:
    """``{member: value}`` -> validated ``(member, expression)`` pairs."""
    out = []
    for m, v in (values or {}).items():
        if v is None:
            continue
        out.append((m, _as_ratio(v, f"{context} of member {m!r}")))
    return tuple(out)


def table_pairs(table: Mapping[str, Iterable[str]] | None) -> tuple[tuple[str, frozenset[str]], ...]:
    """``{gear: elements}`` -> ``(gear, frozenset)`` pairs in order."""
    return tuple((str(g), frozenset(els)) for g, els in (table or {}).items())
