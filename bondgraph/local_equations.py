"""The local (per-element) equations of a causal bond graph.

For every bond variable, the element that outputs it gives one defining equation in terms
of other bond variables, states, inputs and derivative unknowns.  Sign conventions: a bond
variable is oriented by the bond's power direction; a one-port's own variables are
``e_el = e_b`` and ``f_el = s * f_b`` with ``s = +1`` when the bond points into the element,
so that ``e_el * f_el`` is the power into it.

Identity equations (the common effort of a 0-junction, the common flow of a 1-junction)
are recorded as aliases, so that copies of one variable share one value and one time
derivative.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from .causality import DERIVATIVE, RESISTANCE, CausalGraph
from .elements import EFFORT, FLOW, GY, TF, C, I, OneJunction, R, Se, Sf, ZeroJunction
from .errors import AlgebraicLoopError, DerivationError
from .graph import Bond

__all__ = ["LocalEquation", "LocalSystem", "Var", "local_equations"]

Var = tuple[str, str]
"""A bond variable: ``("e", bond)`` or ``("f", bond)``."""


def placeholder(var: Var) -> sp.Symbol:
    """The symbol standing for a bond variable inside local equations."""
    return sp.Symbol(f"{var[0]}[{var[1]}]")


@dataclass(frozen=True)
class LocalEquation:
    """``var = const + sum(coeff * dep)`` or, when ``nonlinear`` is set, ``var = nonlinear``.

    ``nonlinear`` is an expression in the placeholders of ``deps``.  ``derivative_of`` marks
    the output of a storage element in derivative causality: ``var = gain * d/dt(dep)``.
    """

    var: Var
    terms: tuple[tuple[sp.Expr, Var], ...] = ()
    const: sp.Expr = sp.S.Zero
    nonlinear: sp.Expr | None = None
    deps_: tuple[Var, ...] = ()
    derivative_of: Var | None = None
    gain: sp.Expr = sp.S.One
    element: str = ""

    @property
    def deps(self) -> tuple[Var, ...]:
        if self.nonlinear is not None:
            return self.deps_
        if self.derivative_of is not None:
            return ()
        return tuple(v for _, v in self.terms)


@dataclass
class StateSlot:
    """A storage element in integral causality: its state and the bond variable it integrates."""

    element: str
    state: sp.Symbol
    derivative: sp.Symbol
    mass: sp.Expr  # coefficient of the state derivative in the state equation
    integrates: Var  # the bond variable whose (signed) value is mass * d(state)/dt
    sign: int


@dataclass
class LocalSystem:
    """All local equations of a causal graph."""

    equations: dict[Var, LocalEquation] = field(default_factory=dict)
    alias: dict[Var, Var] = field(default_factory=dict)
    slots: list[StateSlot] = field(default_factory=list)
    signals: list[sp.Symbol] = field(default_factory=list)

    def root(self, var: Var) -> Var:
        """Follow aliases to the variable that carries the value."""
        path = []
        while var in self.alias:
            path.append(var)
            var = self.alias[var]
        for p in path:
            self.alias[p] = var
        return var


def _sign(bond: Bond, element: str) -> int:
    return 1 if bond.head.element == element else -1


def local_equations(cg: CausalGraph, states: str) -> LocalSystem:
    """Build the local equations of ``cg``; ``states`` is ``"flow"`` or ``"energy"``."""
    g = cg.graph
    sysm = LocalSystem()
    eqs = sysm.equations
    seen_signals: dict[sp.Symbol, None] = {}

    def put(eq: LocalEquation) -> None:
        eqs[eq.var] = eq

    for el in g.elements.values():
        for s in el.signal_symbols():
            seen_signals.setdefault(s, None)
        bonds = g.bonds_of(el.name)
        name = el.name
        if isinstance(el, (Se, Sf, I, C, R)):
            b = bonds[0]
            s = _sign(b, name)
            e, f = ("e", b.name), ("f", b.name)
            if isinstance(el, Se):
                put(LocalEquation(e, const=el.value, element=name))
            elif isinstance(el, Sf):
                put(LocalEquation(f, const=el.value, element=name))
            elif isinstance(el, I):
                if cg.storage_causality[name] == DERIVATIVE:
                    # e_el = I d/dt f_el, f_el = s f_b
                    put(LocalEquation(e, derivative_of=f, gain=s * el.parameter, element=name))
                else:
                    x = el.flow_state if states == "flow" else el.energy_state
                    flow = x if states == "flow" else x / el.parameter
                    put(LocalEquation(f, const=s * flow, element=name))
                    mass = el.parameter if states == "flow" else sp.S.One
                    sysm.slots.append(StateSlot(name, x, sp.Symbol(f"{x.name}_dot"), mass, e, 1))
            elif isinstance(el, C):
                if cg.storage_causality[name] == DERIVATIVE:
                    # f_el = C d/dt e_el  ->  f_b = s C d/dt e_b
                    put(LocalEquation(f, derivative_of=e, gain=s * el.parameter, element=name))
                else:
                    x = el.flow_state
                    put(LocalEquation(e, const=x / el.parameter, element=name))
                    sysm.slots.append(StateSlot(name, x, sp.Symbol(f"{x.name}_dot"), sp.S.One, f, s))
            else:  # R
                if cg.resistor_causality[name] == RESISTANCE:
                    law = el.effort_law()
                    if law is None:
                        raise _missing_law(el, cg.resistor_causality[name])
                    put(_nonlinear_or_linear(e, law, FLOW, s * placeholder(f), f, 1, name))
                else:
                    law = el.flow_law()
                    if law is None:
                        raise _missing_law(el, cg.resistor_causality[name])
                    put(_nonlinear_or_linear(f, law, EFFORT, placeholder(e), e, s, name))
        elif isinstance(el, TF):
            _two_port(cg, el, bonds, put, gyrator=False)
        elif isinstance(el, GY):
            _two_port(cg, el, bonds, put, gyrator=True)
        elif isinstance(el, (ZeroJunction, OneJunction)):
            _junction(cg, el, bonds, put, sysm.alias)
    sysm.signals = list(seen_signals)
    _check_alias_cycles(cg, sysm.alias)
    return sysm


def _check_alias_cycles(cg: CausalGraph, alias: dict[Var, Var]) -> None:
    """Raise if junction identities form a ring that no element feeds (``root`` would not end).

    Two 0-junctions joined by two parallel bonds, or a ring of 0-junctions, each take their
    common effort from the next one: no element imposes it, and the flow circulating around
    the ring is undetermined (the dual holds for 1-junctions).  Such a structure is singular.
    """
    done: set[Var] = set()
    for start in alias:
        path: dict[Var, None] = {}
        var = start
        while var in alias and var not in done:
            if var in path:
                ring = list(path)[list(path).index(var):]
                bonds = sorted({b for _, b in ring})
                junctions = sorted({
                    end.element
                    for b in bonds
                    for end in (cg.graph.bond(b).tail, cg.graph.bond(b).head)
                    if isinstance(cg.graph.elements[end.element], (ZeroJunction, OneJunction))
                })
                what = "effort" if var[0] == "e" else "flow"
                raise AlgebraicLoopError(
                    f"singular junction structure: the bonds {bonds} join the junctions {junctions} in a ring "
                    f"(parallel bonds or a loop of junctions) that passes their common {what} around, so no element "
                    f"imposes it and the {'flow' if what == 'effort' else 'effort'} around the ring is undetermined; "
                    "merge the junctions or remove one of the bonds"
                )
            path[var] = None
            var = alias[var]
        done.update(path)


def _missing_law(el: R, causality: str) -> DerivationError:
    if causality == RESISTANCE:
        needed, given = "law e = phi(f) (law=...)", "inverse law f = phi(e)"
        role = "it receives the flow and must give the effort"
    else:
        needed, given = "inverse law f = phi(e) (inverse_law=...)", "law e = phi(f)"
        role = "it receives the effort and must give the flow"
    return DerivationError(
        f"R {el.name!r} is in {causality} causality ({role}), but only its {given} is given; "
        f"give its {needed} as well"
    )


def _nonlinear_or_linear(var, law, placeholder_sym, argument, dep, outer_sign, element) -> LocalEquation:
    expr = outer_sign * law.xreplace({placeholder_sym: argument})
    p = placeholder(dep)
    coeff = sp.diff(expr, p)
    if p not in coeff.free_symbols:
        rest = sp.expand(expr - coeff * p)
        if p not in rest.free_symbols and rest == 0:
            return LocalEquation(var, terms=((coeff, dep),), element=element)
    return LocalEquation(var, nonlinear=expr, deps_=(dep,), element=element)


def _two_port(cg: CausalGraph, el, bonds, put, gyrator: bool) -> None:
    b1 = next(b for b in bonds if b.ref(el.name).port == "p1")
    b2 = next(b for b in bonds if b.ref(el.name).port == "p2")
    n = el.parameter
    e1, f1, e2, f2 = ("e", b1.name), ("f", b1.name), ("e", b2.name), ("f", b2.name)
    if not gyrator:
        if cg.sets_effort(el.name, b1):  # e1 = n e2, f2 = n f1
            put(LocalEquation(e1, terms=((n, e2),), element=el.name))
            put(LocalEquation(f2, terms=((n, f1),), element=el.name))
        else:  # e2 = e1 / n, f1 = f2 / n
            put(LocalEquation(e2, terms=((1 / n, e1),), element=el.name))
            put(LocalEquation(f1, terms=((1 / n, f2),), element=el.name))
    elif cg.sets_effort(el.name, b1):  # e1 = r f2, e2 = r f1
        put(LocalEquation(e1, terms=((n, f2),), element=el.name))
        put(LocalEquation(e2, terms=((n, f1),), element=el.name))
    else:  # f2 = e1 / r, f1 = e2 / r
        put(LocalEquation(f2, terms=((1 / n, e1),), element=el.name))
        put(LocalEquation(f1, terms=((1 / n, e2),), element=el.name))


def _junction(cg: CausalGraph, el, bonds, put, alias) -> None:
    zero = isinstance(el, ZeroJunction)
    if zero:  # the one bond whose effort a neighbour sets
        k = next(b for b in bonds if not cg.sets_effort(el.name, b))
        common, summed = "e", "f"
    else:  # the one bond whose effort the junction sets (its flow comes in)
        k = next(b for b in bonds if cg.sets_effort(el.name, b))
        common, summed = "f", "e"
    sk = _sign(k, el.name)
    for b in bonds:
        if b is not k:
            alias[(common, b.name)] = (common, k.name)
    terms = tuple((sp.Integer(-sk * _sign(b, el.name)), (summed, b.name)) for b in bonds if b is not k)
    put(LocalEquation((summed, k.name), terms=terms, element=el.name))
