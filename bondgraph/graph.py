"""The bond-graph container: elements, bonds with power direction, exposed ports, validation.

A :class:`BondGraph` is an immutable value.  Build one with a :class:`Builder` (which
collects declarations and validates them all at once in :meth:`Builder.build`) or load one
from a file (:mod:`bondgraph.io`).  A graph that exposes ports is a *component*: it can be
instanced in another builder under a prefix, nested to any depth.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING

from .elements import GY, TF, C, Element, I, Junction, OnePort, Switched, _check_name
from .errors import GraphValidationError, ModeError

if TYPE_CHECKING:
    from .causality import CausalGraph
    from .model import Model

__all__ = ["Bond", "BondGraph", "Builder", "Mode", "PortRef"]


@dataclass(frozen=True, order=True)
class PortRef:
    """One end of a bond: an element and, for two-ports, its port (``None`` at junctions)."""

    element: str
    port: str | None = None

    def __str__(self) -> str:
        return self.element if self.port in (None, "p") else f"{self.element}.{self.port}"


@dataclass(frozen=True)
class Bond:
    """A power bond; power flows from ``tail`` to ``head`` (the half-arrow is at the head)."""

    name: str
    tail: PortRef
    head: PortRef

    def end(self, element: str) -> str:
        """``"tail"`` or ``"head"``: which end attaches to ``element``."""
        return "tail" if self.tail.element == element else "head"

    def other(self, element: str) -> PortRef:
        """The end that does not attach to ``element``."""
        return self.head if self.tail.element == element else self.tail

    def ref(self, element: str) -> PortRef:
        """The end that attaches to ``element``."""
        return self.tail if self.tail.element == element else self.head

    def __str__(self) -> str:
        return f"{self.name} ({self.tail} -> {self.head})"


Mode = tuple[tuple[str, str], ...]
"""A mode: sorted ``(switched element, mode name)`` pairs covering every switched element."""


@dataclass(frozen=True, eq=False)
class BondGraph:
    """An immutable, validated bond graph.

    Attributes
    ----------
    name
        Name of the graph (used in messages and as the default model name).
    elements
        Element name -> element, in declaration order.
    bonds
        The bonds, in declaration order.
    ports
        Exposed port name -> the element end it stands for (empty for a closed model).
    preferred_states
        Storage elements that causality assignment treats first, in this order, so that they
        get integral causality where any choice exists (e.g. the thesis' ``R3, C2, R2``).
    """

    name: str
    elements: Mapping[str, Element]
    bonds: tuple[Bond, ...]
    ports: Mapping[str, PortRef] = field(default_factory=dict)
    preferred_states: tuple[str, ...] = ()
    _incidence: Mapping[str, tuple[Bond, ...]] = field(init=False, repr=False)
    _cache: dict = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "elements", MappingProxyType(dict(self.elements)))
        object.__setattr__(self, "ports", MappingProxyType(dict(self.ports)))
        object.__setattr__(self, "bonds", tuple(self.bonds))
        object.__setattr__(self, "preferred_states", tuple(self.preferred_states))
        incidence: dict[str, list[Bond]] = {n: [] for n in self.elements}
        for b in self.bonds:
            for end in (b.tail, b.head):
                if end.element in incidence:
                    incidence[end.element].append(b)
        object.__setattr__(self, "_incidence", MappingProxyType({k: tuple(v) for k, v in incidence.items()}))
        object.__setattr__(self, "_cache", {})
        problems = validate_structure(self)
        if problems:
            raise GraphValidationError(problems, self.name)

    # --- queries -------------------------------------------------------------------------
    def bonds_of(self, element: str) -> tuple[Bond, ...]:
        """Bonds attached to ``element``, in declaration order."""
        return self._incidence[element]

    def bond(self, name: str) -> Bond:
        """The bond called ``name``."""
        for b in self.bonds:
            if b.name == name:
                return b
        raise KeyError(f"no bond {name!r} in {self.name!r}; bonds are {[b.name for b in self.bonds]}")

    def bond_at(self, element: str, port: str = "p") -> Bond:
        """The bond at ``element``'s ``port`` (one-ports: ``"p"``; two-ports: ``"p1"``/``"p2"``)."""
        for b in self._incidence[element]:
            ref = b.ref(element)
            if ref.port == port or (b.tail.element == b.head.element == element):
                return b
        raise KeyError(f"element {element!r} has no bond at port {port!r}")

    def of_kind(self, *kinds: type) -> Iterator[Element]:
        """Elements that are instances of ``kinds``, in declaration order."""
        return (e for e in self.elements.values() if isinstance(e, kinds))

    @property
    def switched(self) -> tuple[Switched, ...]:
        """The switched (mode-dependent) elements."""
        return tuple(self.of_kind(Switched))

    def to_networkx(self):
        """The graph as a :class:`networkx.MultiDiGraph` (edges follow power direction)."""
        import networkx as nx

        g = nx.MultiDiGraph(name=self.name)
        for n, e in self.elements.items():
            g.add_node(n, kind=e.kind, element=e)
        for b in self.bonds:
            g.add_edge(b.tail.element, b.head.element, key=b.name, tail_port=b.tail.port, head_port=b.head.port)
        return g

    # --- modes ---------------------------------------------------------------------------
    def mode(self, mode: Mapping[str, str] | Iterable[tuple[str, str]] | None = None) -> Mode:
        """Normalise a (partial) mode to a full :data:`Mode`, checking every name.

        Raises
        ------
        ModeError
            For an unknown switched element or an unknown mode name; all are reported.
        """
        given = dict(mode or {})
        switched = {s.name: s for s in self.switched}
        problems = []
        for name, m in given.items():
            if name not in switched:
                problems.append(
                    f"{name!r} is not a switched element (switched elements: {sorted(switched) or 'none'})"
                )
            elif m not in switched[name].modes:
                problems.append(f"{name!r} has no mode {m!r} (modes: {sorted(switched[name].modes)})")
        if problems:
            raise ModeError(f"invalid mode for {self.name!r}: " + "; ".join(problems))
        return tuple(sorted((n, given.get(n, s.default)) for n, s in switched.items()))

    def in_mode(self, mode: Mapping[str, str] | None = None) -> BondGraph:
        """This graph with every switched element replaced by its law in ``mode``."""
        full = dict(self.mode(mode))
        if not full:
            return self
        key = ("in_mode", tuple(sorted(full.items())))
        if key not in self._cache:
            elements = {
                n: (e.in_mode(full[n]) if isinstance(e, Switched) else e) for n, e in self.elements.items()
            }
            self._cache[key] = BondGraph(self.name, elements, self.bonds, self.ports, self.preferred_states)
        return self._cache[key]

    # --- transforms ------------------------------------------------------------------------
    def causality(self, mode: Mapping[str, str] | None = None) -> CausalGraph:
        """Assign causality (SCAP) for ``mode``; see :func:`bondgraph.causality.assign_causality`."""
        from .causality import assign_causality

        key = ("causality", self.mode(mode))
        if key not in self._cache:
            self._cache[key] = assign_causality(self.in_mode(mode))
        return self._cache[key]

    def derive(
        self,
        mode: Mapping[str, str] | None = None,
        *,
        states: str = "flow",
        simplify: bool | None = None,
    ) -> Model:
        """Derive the equations of ``mode`` (cached per mode and options).

        See :func:`bondgraph.derivation.derive` for the meaning of the options.
        """
        from .derivation import derive

        key = ("derive", self.mode(mode), states, simplify)
        if key not in self._cache:
            self._cache[key] = derive(self.causality(mode), states=states, simplify=simplify, mode=self.mode(mode))
        return self._cache[key]


# --- validation ------------------------------------------------------------------------------
def validate_structure(graph: BondGraph) -> list[str]:
    """Every structural problem of ``graph``, as readable sentences (empty if valid)."""
    problems: list[str] = []
    names = graph.elements
    bond_names: set[str] = set()
    for b in graph.bonds:
        if b.name in bond_names:
            problems.append(f"bond name {b.name!r} is used twice; give each bond its own name")
        bond_names.add(b.name)
        for end in (b.tail, b.head):
            if end.element not in names:
                problems.append(
                    f"bond {b.name!r} ends at {end.element!r}, which is not an element of the graph; "
                    "add the element or fix the name"
                )
        if b.tail.element == b.head.element:
            problems.append(f"bond {b.name!r} connects {b.tail.element!r} to itself; connect two different elements")
    exposed = {ref.element for ref in graph.ports.values()}
    for name, el in names.items():
        bonds = graph._incidence[name]
        if isinstance(el, Junction):
            for b in bonds:
                port = b.ref(name).port
                if port is not None and b.tail.element != b.head.element:
                    problems.append(
                        f"bond {b.name!r} attaches to port {port!r} of {el.kind}-junction {name!r}; a junction has "
                        f"no named ports, bond to {name!r} itself"
                    )
            if len(bonds) < 2 and name not in exposed:
                problems.append(
                    f"{el.kind}-junction {name!r} has {len(bonds)} bond(s); a junction needs at least 2 "
                    "(connect more elements or remove it)"
                )
            continue
        problems.extend(_port_problems(graph, el, bonds, exposed))
    for pname, ref in graph.ports.items():
        if ref.element not in names:
            problems.append(f"port {pname!r} refers to {ref.element!r}, which is not an element of the graph")
    problems.extend(_state_clashes(graph))
    return problems


def _state_clashes(graph: BondGraph) -> list[str]:
    """One problem per state symbol that two or more storage elements (I, C) would share.

    A state symbol names one degree of freedom, so two storage elements with the same state
    symbol (typically two instances of one component whose members were given explicit
    state names, e.g. two ``simple_planetary()`` sets both with ``w_S``) would silently be
    derived as one variable: that is never legitimate.  Shared *parameter* symbols (two
    members with the same inertia ``I_S``) are not flagged: giving two elements the same
    value is a legitimate modelling choice.
    """
    owners: dict[str, list[str]] = {}
    for name, el in graph.elements.items():
        if isinstance(el, (I, C)):
            owners.setdefault(el.flow_state.name, []).append(name)
    problems = []
    for state, elements in owners.items():
        if len(elements) > 1:
            listed = " and ".join(repr(e) for e in elements)
            problems.append(
                f"storage elements {listed} have the same state symbol {state!r}, so they would be derived as one "
                "variable; give each its own state name (state=...), or give each component instance its own "
                "member names (e.g. simple_planetary(h, members={...}))"
            )
    return problems


def _port_problems(graph: BondGraph, el: Element, bonds: tuple[Bond, ...], exposed: set[str]) -> list[str]:
    problems = []
    used: dict[str, int] = {}
    for b in bonds:
        port = b.ref(el.name).port
        if port not in el.ports:
            if port is None:
                problems.append(
                    f"bond {b.name!r} attaches to {el.kind} {el.name!r} without naming a port; "
                    f"use one of {[f'{el.name}.{q}' for q in el.ports]}"
                )
            else:
                problems.append(
                    f"bond {b.name!r} attaches to port {port!r} of {el.kind} {el.name!r}, which has ports "
                    f"{list(el.ports)}"
                )
            continue
        used[port] = used.get(port, 0) + 1
        if isinstance(el, (TF, GY)):
            expected = "head" if port == "p1" else "tail"
            if b.end(el.name) != expected:
                direction = "into" if port == "p1" else "out of"
                problems.append(
                    f"bond {b.name!r} at port {port} of {el.kind} {el.name!r} must point {direction} the "
                    f"{el.kind} (power enters at p1 and leaves at p2); reverse the bond or swap the ports"
                )
    exposed_ports = {r.port for r in graph.ports.values() if r.element == el.name}
    for port in el.ports:
        n = used.get(port, 0)
        if n == 0 and port not in exposed_ports:
            what = "one-port " if isinstance(el, OnePort) else ""
            problems.append(
                f"{what}{el.kind} {el.name!r}: port {port!r} is dangling (no bond); connect it or remove the element"
            )
        elif n > 1:
            problems.append(
                f"{el.kind} {el.name!r}: port {port!r} has {n} bonds; a port takes exactly one bond "
                "(put a junction in between)"
            )
    return problems


# --- building --------------------------------------------------------------------------------
class Builder:
    """Collects elements, bonds, components and ports; :meth:`build` validates them all at once.

    Examples
    --------
    >>> from bondgraph import Builder, Se, I, R, OneJunction
    >>> b = Builder("mass-damper")
    >>> b.add(Se("F"), OneJunction("v"), I("m"), R("d"))
    >>> b.bond("F", "v"); b.bond("v", "m"); b.bond("v", "d")
    >>> g = b.build()
    """

    def __init__(self, name: str = "model"):
        self.name = name
        self._elements: dict[str, Element] = {}
        self._bonds: list[Bond] = []
        self._ports: dict[str, PortRef] = {}
        self._component_ports: dict[str, PortRef] = {}
        self._preferred: list[str] = []
        self._problems: list[str] = []

    # elements
    def add(self, *elements: Element) -> Builder:
        """Add elements (duplicate names are reported by :meth:`build`)."""
        for el in elements:
            if not isinstance(el, Element):
                self._problems.append(f"{el!r} is not a bond-graph element (got {type(el).__name__})")
                continue
            if el.name in self._elements:
                self._problems.append(
                    f"element name {el.name!r} is used twice ({self._elements[el.name].kind} and {el.kind}); "
                    "names must be unique"
                )
                continue
            self._elements[el.name] = el
        return self

    def __contains__(self, name: str) -> bool:
        return name in self._elements

    # bonds
    def resolve(self, end: str | PortRef) -> PortRef:
        """Resolve ``"element"``, ``"element.port"`` or ``"component.port"`` to a :class:`PortRef`."""
        if isinstance(end, PortRef):
            return end
        if end in self._component_ports:
            return self._component_ports[end]
        if end in self._elements:
            el = self._elements[end]
            return PortRef(end, "p" if isinstance(el, OnePort) else None)
        head, _, port = end.rpartition(".")
        if head in self._elements:
            return PortRef(head, port)
        return PortRef(end, None)

    def bond(self, tail: str | PortRef, head: str | PortRef, name: str | None = None) -> str:
        """Add a bond with power from ``tail`` to ``head``; returns the bond's name."""
        name = name or f"b{len(self._bonds) + 1}"
        self._bonds.append(Bond(name, self.resolve(tail), self.resolve(head)))
        return name

    def chain(self, *ends: str | PortRef) -> list[str]:
        """Bond ``ends[0] -> ends[1] -> ...`` in sequence; returns the bond names."""
        return [self.bond(a, b) for a, b in itertools.pairwise(ends)]

    # ports and components
    def expose(self, port: str, end: str | PortRef) -> Builder:
        """Expose ``end`` as the component port ``port``."""
        if port in self._ports:
            self._problems.append(f"port {port!r} is exposed twice")
        self._ports[port] = self.resolve(end)
        return self

    def prefer_states(self, *storage: str) -> Builder:
        """Ask causality assignment to try these storage elements first (see :class:`BondGraph`)."""
        self._preferred.extend(storage)
        return self

    def instance(self, component: BondGraph, prefix: str) -> dict[str, str]:
        """Copy ``component`` in under ``prefix``; returns its port names as ``prefix.port``.

        Element and bond names get ``prefix.`` in front, so default parameter symbols become
        e.g. ``I_prefix_member``; symbols given explicitly are kept.

        Explicit symbols are kept on purpose: two instances may share a parameter (two
        members with the same inertia value ``I_S``), which is legitimate.  A *state* symbol
        shared by two storage elements is never legitimate (it would make two degrees of
        freedom one variable), so :meth:`build` reports it, naming both elements and the
        symbol, together with every other problem: give the instances their own member or
        state names.
        """
        try:
            _check_name(prefix, "component prefix")
        except ValueError as exc:
            self._problems.append(str(exc))
            return {}
        rename = {n: f"{prefix}.{n}" for n in component.elements}
        self.add(*(el.renamed(rename[n]) for n, el in component.elements.items()))
        for b in component.bonds:
            self._bonds.append(
                Bond(
                    f"{prefix}.{b.name}",
                    PortRef(rename.get(b.tail.element, b.tail.element), b.tail.port),
                    PortRef(rename.get(b.head.element, b.head.element), b.head.port),
                )
            )
        out = {}
        for pname, ref in component.ports.items():
            full = f"{prefix}.{pname}"
            self._component_ports[full] = PortRef(rename[ref.element], ref.port)
            out[pname] = full
        self._preferred.extend(rename[n] for n in component.preferred_states if n in rename)
        return out

    def build(self) -> BondGraph:
        """Validate everything collected and return the :class:`BondGraph`.

        Raises
        ------
        GraphValidationError
            Listing every problem found.
        """
        problems = list(self._problems)
        for n in self._preferred:
            if n not in self._elements:
                problems.append(f"preferred state {n!r} is not an element of the graph")
            elif not isinstance(self._elements[n], (I, C)):
                problems.append(
                    f"preferred state {n!r} is not a storage element (I or C) but {self._elements[n].kind} {n!r}"
                )
        try:
            graph = BondGraph(self.name, self._elements, tuple(self._bonds), self._ports, tuple(self._preferred))
        except GraphValidationError as exc:
            problems.extend(exc.problems)
            raise GraphValidationError(problems, self.name) from None
        if problems:
            raise GraphValidationError(problems, self.name)
        return graph
