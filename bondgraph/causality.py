"""Sequential causality assignment (SCAP, Karnopp-Rosenberg) with a work queue.

Causality is recorded per bond as the element that *sets the effort* on it (the causal
stroke is drawn at the other end, the one that receives the effort).  The procedure:

1. fixed causality of the sources (``Se`` sets effort, ``Sf`` sets flow), each propagated;
2. storage elements, preferred states first, each tried in integral causality and
   propagated; if that leads to a conflict it is rolled back and the element takes
   derivative causality (rigid coupling, as in a gear train);
3. ``R`` elements not yet fixed, in their preferred causality (rolled back like storage);
4. bonds still open (zero-order loops between junctions) are chosen arbitrarily and marked.

Propagation uses the constraint of each multiport on the number ``s`` of its bonds whose
effort it sets itself: a 0-junction with ``n`` bonds sets ``n - 1``, a 1-junction and a
``TF`` set exactly one, a ``GY`` sets none or both.  Each bond is assigned once and each
element is revisited only when one of its bonds gets assigned, so the cost is linear in
the number of bonds for bounded junction degree.  All conflicts are collected and raised
together in one :class:`~bondgraph.errors.CausalityError`.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from .elements import GY, TF, C, Element, I, OneJunction, R, Se, Sf, ZeroJunction
from .errors import CausalityError
from .graph import Bond, BondGraph

__all__ = ["CausalGraph", "assign_causality"]

INTEGRAL = "integral"
DERIVATIVE = "derivative"
RESISTANCE = "resistance"
CONDUCTANCE = "conductance"


@dataclass(frozen=True, eq=False)
class CausalGraph:
    """A bond graph with causality assigned (the result of :func:`assign_causality`).

    Attributes
    ----------
    graph
        The (mode-resolved) bond graph.
    effort_setter
        Bond name -> name of the element that imposes the effort on the bond.
    storage_causality
        Storage element name -> ``"integral"`` or ``"derivative"``.
    resistor_causality
        R element name -> ``"resistance"`` (flow in, effort out) or ``"conductance"``.
    arbitrary_bonds
        Bonds whose causality was chosen arbitrarily (step 4): they close zero-order loops.
    """

    graph: BondGraph
    effort_setter: Mapping[str, str]
    storage_causality: Mapping[str, str]
    resistor_causality: Mapping[str, str]
    arbitrary_bonds: tuple[str, ...] = ()
    _state_order: tuple[str, ...] = field(default=(), repr=False)

    @property
    def states(self) -> tuple[str, ...]:
        """Storage elements in integral causality, in declaration order (the order of ``Model.states``)."""
        return self._state_order

    @property
    def derivative_storage(self) -> tuple[str, ...]:
        """Storage elements in derivative causality (dependent, eliminated)."""
        return tuple(n for n, c in self.storage_causality.items() if c == DERIVATIVE)

    def sets_effort(self, element: str, bond: Bond) -> bool:
        """True if ``element`` imposes the effort on ``bond``."""
        return self.effort_setter[bond.name] == element

    def stroke_end(self, bond: Bond | str) -> str:
        """``"tail"`` or ``"head"``: the end where the causal stroke is drawn.

        The stroke marks the end whose element *receives* the effort.
        """
        b = self.graph.bond(bond) if isinstance(bond, str) else bond
        return "head" if self.effort_setter[b.name] == b.tail.element else "tail"

    def describe(self) -> str:
        """Plain-text table of storage causality and causal strokes."""
        lines = [f"causality of {self.graph.name!r}"]
        for n, c in self.storage_causality.items():
            el = self.graph.elements[n]
            lines.append(f"  {el.kind} {n}: {c}")
        for n, c in self.resistor_causality.items():
            lines.append(f"  R {n}: {c}")
        for b in self.graph.bonds:
            lines.append(f"  bond {b.name}: {b.tail} -> {b.head}, effort set by {self.effort_setter[b.name]}")
        return "\n".join(lines)


def _allowed_self_counts(el: Element, n: int) -> tuple[int, ...] | None:
    if isinstance(el, ZeroJunction):
        return (n - 1,)
    if isinstance(el, OneJunction):
        return (1,)
    if isinstance(el, TF):
        return (1,)
    if isinstance(el, GY):
        return (0, 2)
    return None


class _Assigner:
    def __init__(self, graph: BondGraph):
        self.g = graph
        self.setter: dict[str, str] = {}
        self.origin: dict[str, str] = {}
        self.trail: list[str] = []
        self.conflicts: list[str] = []
        # element -> the conflict reported there; a conflicted element is not checked again, so
        # one clash is reported once and not again through every later choice near it
        self.conflicted: dict[str, str] = {}
        self._where: dict[str, str] = {}  # conflict message -> the element where it was found

    def set(self, bond: Bond, setter: str, origin: str) -> None:
        self.setter[bond.name] = setter
        self.origin[bond.name] = origin
        self.trail.append(bond.name)

    def rollback(self, mark: int) -> None:
        for name in self.trail[mark:]:
            del self.setter[name]
            del self.origin[name]
        del self.trail[mark:]

    def try_assign(self, bond: Bond, setter: str, origin: str) -> list[str]:
        """Assign and propagate; returns conflicts found (state kept, caller may roll back)."""
        self.set(bond, setter, origin)
        return self.propagate([bond.tail.element, bond.head.element], origin)

    def propagate(self, start: list[str], origin: str) -> list[str]:
        queue = deque(start)
        found: list[str] = []
        while queue:
            name = queue.popleft()
            if name in self.conflicted:
                continue
            el = self.g.elements[name]
            bonds = self.g.bonds_of(name)
            problem = self.check_one_port(el, bonds)
            if problem:
                self._where[problem] = name
                found.append(problem)
                continue
            allowed = _allowed_self_counts(el, len(bonds))
            if allowed is None:
                continue
            own = [b for b in bonds if self.setter.get(b.name) == name]
            open_ = [b for b in bonds if b.name not in self.setter]
            feasible = [c for c in allowed if len(own) <= c <= len(own) + len(open_)]
            if not feasible:
                problem = self.junction_conflict(el, bonds, allowed, len(own))
                self._where[problem] = name
                found.append(problem)
                continue
            if len(feasible) != 1 or not open_:
                continue
            c = feasible[0]
            if c == len(own):
                forced = [(b, b.other(name).element) for b in open_]
            elif c == len(own) + len(open_):
                forced = [(b, name) for b in open_]
            else:
                continue
            for b, who in forced:
                self.set(b, who, origin)
                queue.append(b.other(name).element)
        return found

    def accept(self, found: list[str]) -> list[str]:
        """Record conflicts that stand; returns those at elements not already in conflict."""
        new = []
        for problem in found:
            where = self._where.get(problem, problem)
            if where not in self.conflicted:
                self.conflicted[where] = problem
                new.append(problem)
        return new

    def check_one_port(self, el: Element, bonds: tuple[Bond, ...]) -> str | None:
        if not isinstance(el, (Se, Sf)) or not bonds:
            return None
        b = bonds[0]
        if b.name not in self.setter:
            return None
        sets = self.setter[b.name] == el.name
        if isinstance(el, Se) and not sets:
            return (
                f"effort source {el.name!r} cannot impose its effort on bond {b.name!r}: the effort there is "
                f"already imposed (through the causality of {self.origin[b.name]!r}); two effort sources fix "
                "the same effort, remove one or put a storage or R element between them"
            )
        if isinstance(el, Sf) and sets:
            return (
                f"flow source {el.name!r} cannot impose its flow on bond {b.name!r}: the flow there is already "
                f"imposed (through the causality of {self.origin[b.name]!r}); two flow sources fix the same "
                "flow, remove one or put a storage or R element between them"
            )
        return None

    def junction_conflict(self, el: Element, bonds, allowed, own: int) -> str:
        name = el.name
        assigned = [b for b in bonds if b.name in self.setter]
        if isinstance(el, (ZeroJunction, OneJunction)):
            zero = isinstance(el, ZeroJunction)
            what = "effort" if zero else "flow"
            # a neighbour imposes the effort of a 0-junction, or the flow of a 1-junction
            imposing = [b for b in assigned if (self.setter[b.name] != name) == zero]
            if len(imposing) > 1:
                sources = "effort sources" if zero else "flow sources"
                return (
                    f"{el.kind}-junction {name!r}: its {what} is imposed by more than one bond: "
                    + ", ".join(f"{b.name} (from {self.origin[b.name]!r})" for b in imposing)
                    + f"; two {sources} (or a source and a locked element) fix the same {what}, remove one "
                    "or put a storage or R element between them"
                )
            return (
                f"{el.kind}-junction {name!r}: no bond imposes its {what} (bonds "
                + ", ".join(f"{b.name} (from {self.origin[b.name]!r})" for b in assigned)
                + f"); its {what} is undetermined, connect a storage or R element that can set it"
            )
        detail = ", ".join(
            f"{b.name} (effort set by {self.setter[b.name]!r}, from {self.origin[b.name]!r})" for b in assigned
        )
        rule = (
            "a TF passes the effort through one port and the flow through the other"
            if isinstance(el, TF)
            else "a GY takes the flow at both ports or the effort at both"
        )
        return (
            f"{el.kind} {name!r}: inconsistent causality at its ports: {detail}; {rule}: two sources "
            "(or a source and a locked element) fix the same variable on its two sides"
        )


def _storage_order(graph: BondGraph) -> list[str]:
    storage = [e.name for e in graph.of_kind(I, C)]
    preferred = [n for n in graph.preferred_states if n in set(storage)]
    return preferred + [n for n in storage if n not in set(preferred)]


def _choose(a: _Assigner, el: Element, first_setter: str, second_setter: str) -> list[str]:
    bond = a.g.bonds_of(el.name)[0]
    mark = len(a.trail)
    found = a.try_assign(bond, first_setter, el.name)
    if not found:
        return []
    a.rollback(mark)
    mark = len(a.trail)
    found = a.try_assign(bond, second_setter, el.name)
    if found:
        a.rollback(mark)
    return found


def assign_causality(graph: BondGraph) -> CausalGraph:
    """Assign causality to every bond of ``graph`` (switched elements already resolved).

    Greedy SCAP can give a storage element integral causality although closed zero-order
    loops (e.g. two planetary meshes joined by a locked clutch) determine its flow; the
    loops then cannot be closed.  In that case the assignment is repeated with storage
    elements moved to derivative causality, fewest moves first (newest choices first),
    and the first complete, consistent assignment is returned.  A complete consistent
    assignment expresses every flow through the integral-causality ones, so its state
    count is the true number of independent storage variables.

    Raises
    ------
    CausalityError
        Listing every conflict (two flow sources on a 1-junction, two effort sources on a
        0-junction, locks that contradict each other, a switched element left unresolved).
    """
    try:
        return _assign_once(graph, frozenset())
    except CausalityError as exc:
        if not getattr(exc, "integral_states", None):
            raise
        first = exc
    queue = [(frozenset(), first.integral_states)]
    tried = {frozenset()}
    attempts = 0
    while queue and attempts < _REPAIR_LIMIT:
        forced, states = queue.pop(0)
        for s in reversed(states):
            candidate = forced | {s}
            if candidate in tried:
                continue
            tried.add(candidate)
            attempts += 1
            try:
                return _assign_once(graph, candidate)
            except CausalityError as exc:
                if getattr(exc, "integral_states", None):
                    queue.append((candidate, exc.integral_states))
    raise first


_REPAIR_LIMIT = 64


def _assign_once(graph: BondGraph, forced_derivative: frozenset[str]) -> CausalGraph:
    """One SCAP pass; storage in ``forced_derivative`` is not offered integral causality."""
    from .elements import Switched

    unresolved = [e.name for e in graph.of_kind(Switched)]
    if unresolved:
        raise CausalityError(
            [f"switched element {n!r} has no mode here; call graph.causality(mode) or graph.in_mode(mode)"
             for n in unresolved],
            graph.name,
        )
    a = _Assigner(graph)
    conflicts: list[str] = []
    # 1. sources: every source's own bond first, then the consequences, so that two sources
    # fixing the same variable meet at one junction and are reported there once, by name
    fixed: list[Se | Sf] = []
    for el in graph.of_kind(Se, Sf):
        b = graph.bonds_of(el.name)[0]
        if b.name in a.setter:  # two sources bonded directly to each other
            problem = a.check_one_port(el, (b,))
            if problem:
                a._where[problem] = el.name
                conflicts.extend(a.accept([problem]))
            continue
        a.set(b, el.name if isinstance(el, Se) else b.other(el.name).element, el.name)
        fixed.append(el)
    for el in fixed:
        conflicts.extend(a.accept(a.propagate([graph.bonds_of(el.name)[0].other(el.name).element], el.name)))
    # 2. storage
    storage: dict[str, str] = {}
    for name in _storage_order(graph):
        el = graph.elements[name]
        b = graph.bonds_of(name)[0]
        integral_setter = b.other(name).element if isinstance(el, I) else name
        derivative_setter = name if isinstance(el, I) else b.other(name).element
        if b.name not in a.setter:
            first = derivative_setter if name in forced_derivative else integral_setter
            conflicts.extend(a.accept(_choose(a, el, first, derivative_setter)))
        if b.name in a.setter:
            storage[name] = INTEGRAL if a.setter[b.name] == integral_setter else DERIVATIVE
    # 3. resistors
    resist: dict[str, str] = {}
    for el in graph.of_kind(R):
        b = graph.bonds_of(el.name)[0]
        own = el.name
        other = b.other(el.name).element
        if b.name not in a.setter:
            first, second = (own, other) if el.preferred_causality == RESISTANCE else (other, own)
            conflicts.extend(a.accept(_choose(a, el, first, second)))
        if b.name in a.setter:
            resist[el.name] = RESISTANCE if a.setter[b.name] == own else CONDUCTANCE
    # 4. open internal bonds: zero-order loops, closed by a small backtracking search
    open_bonds = [b for b in graph.bonds if b.name not in a.setter]
    arbitrary = [b.name for b in open_bonds]
    loops_failed = False
    if open_bonds and not conflicts:
        found = _close_loops(a, open_bonds)
        loops_failed = bool(found)
        conflicts.extend(found)
    if conflicts:
        error = CausalityError(list(dict.fromkeys(conflicts)), graph.name)
        if loops_failed:  # a repair may exist: let the caller move storage to derivative causality
            error.integral_states = [n for n in _storage_order(graph) if storage.get(n) == INTEGRAL]
        raise error
    ordered_storage = {n: storage[n] for n in (e.name for e in graph.of_kind(I, C))}
    # the derived model numbers its states in declaration order; report them the same way
    ordered_states = [n for n in ordered_storage if ordered_storage[n] == INTEGRAL]
    return CausalGraph(
        graph,
        MappingProxyType(dict(a.setter)),
        MappingProxyType(ordered_storage),
        MappingProxyType(resist),
        tuple(arbitrary),
        tuple(ordered_states),
    )


_SEARCH_LIMIT = 20_000


def _close_loops(a: _Assigner, open_bonds: list[Bond]) -> list[str]:
    """Orient the bonds left open, backtracking over choices that end in a conflict.

    Greedy orientation can fail on consistent zero-order loops (two planetary meshes
    coupling the same two members, closed by locked clutches) although a consistent
    assignment exists; the depth-first search finds one, or proves there is none.
    """
    budget = [_SEARCH_LIMIT]
    first_conflicts: list[str] = []

    def search() -> bool:
        pending = [b for b in open_bonds if b.name not in a.setter]
        if not pending:
            return True
        b = pending[0]
        for setter in (b.tail.element, b.head.element):
            budget[0] -= 1
            if budget[0] < 0:
                return False
            mark = len(a.trail)
            found = a.try_assign(b, setter, b.name)
            if not found and search():
                return True
            if found and not first_conflicts:
                first_conflicts.extend(found)
            a.rollback(mark)
        return False

    if search():
        return []
    if budget[0] < 0:
        return [f"causality search gave up after {_SEARCH_LIMIT} choices on the loops through "
                f"{[b.name for b in open_bonds]}"]
    return first_conflicts or [f"no consistent causality for the bonds {[b.name for b in open_bonds]}"]
