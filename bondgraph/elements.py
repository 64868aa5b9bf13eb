"""Bond-graph elements: sources, storage, dissipation, two-ports, junctions, switched elements.

Every element is a frozen dataclass with a name.  Parameters are sympy expressions; when a
parameter is not given, a symbol named after the element is used (``I_<name>``,
``C_<name>``, ``R_<name>``, ``n_<name>``, ``r_<name>``), so renaming an element (for instance
when a component is instanced under a prefix) renames its default symbols with it.

Ports
-----
* one-port elements (``Se``, ``Sf``, ``I``, ``C``, ``R``, ``Switched``) have the port ``"p"``;
* two-ports (``TF``, ``GY``) have ``"p1"`` (power in) and ``"p2"`` (power out);
* junctions accept any number of bonds; their ports are the bonds themselves.

Constitutive relations (``e`` effort, ``f`` flow, ``p`` momentum, ``q`` displacement)
-------------------------------------------------------------------------------------
* ``Se``: :math:`e = e_s(u)`;  ``Sf``: :math:`f = f_s(u)` (modulated by named signals ``u``)
* ``I``: :math:`p = I f`, :math:`\\dot p = e`;  ``C``: :math:`q = C e`, :math:`\\dot q = f`
* ``R``: :math:`e = R f` or a nonlinear law :math:`e = \\phi(f)` (and/or :math:`f = \\phi^{-1}(e)`)
* ``TF`` (ratio ``n``): :math:`f_2 = n f_1`, :math:`e_1 = n e_2`
* ``GY`` (ratio ``r``): :math:`e_1 = r f_2`, :math:`e_2 = r f_1`
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import ClassVar

import sympy as sp

from .errors import ElementError
from .expressions import as_expression

__all__ = [
    "EFFORT",
    "FLOW",
    "GY",
    "TF",
    "C",
    "Element",
    "I",
    "Junction",
    "OneJunction",
    "OnePort",
    "R",
    "Se",
    "Sf",
    "Switched",
    "ZeroJunction",
    "symbol_name",
]

FLOW = sp.Symbol("f")
"""Placeholder for the flow in the law of an :class:`R` (write laws in terms of ``f``)."""
EFFORT = sp.Symbol("e")
"""Placeholder for the effort in the inverse law of an :class:`R` (in terms of ``e``)."""

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*(\.[A-Za-z][A-Za-z0-9_]*)*$")


def symbol_name(element_name: str) -> str:
    """The part of a symbol name that stands for an element (dots become underscores)."""
    return element_name.replace(".", "_")


def _check_name(name: object, kind: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise ElementError(
            f"{kind} name {name!r} is not valid: use letters, digits and '_', starting with a "
            "letter (dots separate component prefixes), e.g. 'J_motor'"
        )
    return name


def _expr_or_none(value, context: str) -> sp.Expr | None:
    return None if value is None else as_expression(value, context=context)


def _signals(values, context: str) -> tuple[str, ...]:
    if isinstance(values, str):
        values = (values,)
    out = tuple(values)
    for s in out:
        if not isinstance(s, str) or not re.match(r"^[A-Za-z][A-Za-z0-9_]*$", s):
            raise ElementError(f"{context}: signal name {s!r} is not a valid identifier")
    return out


@dataclass(frozen=True)
class Element:
    """Base class: a named bond-graph element.

    Attributes
    ----------
    name
        Unique name in its graph.
    signals
        Names of the free symbols of the element's expressions that are time-varying input
        signals (modulation); every other free symbol is a parameter.
    """

    name: str
    kind: ClassVar[str] = "element"
    ports: ClassVar[tuple[str, ...] | None] = ()

    def __post_init__(self):
        _check_name(self.name, self.kind)

    def renamed(self, name: str) -> Element:
        """A copy under another name (default symbols follow the name)."""
        return replace(self, name=name)

    @property
    def tag(self) -> str:
        """Name as used inside symbol names."""
        return symbol_name(self.name)

    def signal_symbols(self) -> tuple[sp.Symbol, ...]:
        """The element's input signals as symbols."""
        return tuple(sp.Symbol(s) for s in getattr(self, "signals", ()))

    def expressions(self) -> tuple[sp.Expr, ...]:
        """Every expression of the element (for parameter collection)."""
        return ()

    def parameter_symbols(self) -> set[sp.Symbol]:
        """Free symbols of the element's expressions that are not signals or placeholders."""
        syms: set[sp.Symbol] = set()
        for e in self.expressions():
            syms |= e.free_symbols
        return syms - set(self.signal_symbols()) - {FLOW, EFFORT}


@dataclass(frozen=True)
class OnePort(Element):
    """An element with the single port ``"p"``."""

    ports: ClassVar[tuple[str, ...]] = ("p",)


@dataclass(frozen=True)
class Se(OnePort):
    """Effort source :math:`e = e_s`.

    Parameters
    ----------
    name
        Element name.
    effort
        Expression of the imposed effort [effort unit, e.g. N m].  When omitted, the input
        signal ``e_<name>`` (or ``signal`` if given).
    signals
        Which free symbols of ``effort`` are input signals.
    """

    effort: sp.Expr | None = None
    signals: tuple[str, ...] = ()
    kind: ClassVar[str] = "Se"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "effort", _expr_or_none(self.effort, f"effort of Se {self.name!r}"))
        object.__setattr__(self, "signals", _signals(self.signals, f"Se {self.name!r}"))

    @property
    def value(self) -> sp.Expr:
        """The imposed effort."""
        return self.effort if self.effort is not None else sp.Symbol(f"e_{self.tag}")

    def signal_symbols(self):
        if self.effort is None:
            return (sp.Symbol(f"e_{self.tag}"),)
        return super().signal_symbols()

    def expressions(self):
        return (self.value,)


@dataclass(frozen=True)
class Sf(OnePort):
    """Flow source :math:`f = f_s`; ``flow=0`` is a kinematic constraint (a lock, ground).

    Parameters
    ----------
    flow
        Expression of the imposed flow [flow unit, e.g. rad/s]; default input ``f_<name>``.
    signals
        Which free symbols of ``flow`` are input signals.
    """

    flow: sp.Expr | None = None
    signals: tuple[str, ...] = ()
    kind: ClassVar[str] = "Sf"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "flow", _expr_or_none(self.flow, f"flow of Sf {self.name!r}"))
        object.__setattr__(self, "signals", _signals(self.signals, f"Sf {self.name!r}"))

    @property
    def value(self) -> sp.Expr:
        """The imposed flow."""
        return self.flow if self.flow is not None else sp.Symbol(f"f_{self.tag}")

    def signal_symbols(self):
        if self.flow is None:
            return (sp.Symbol(f"f_{self.tag}"),)
        return super().signal_symbols()

    def expressions(self):
        return (self.value,)


def _positive_if_number(expr: sp.Expr | None, what: str) -> None:
    if expr is not None and expr.is_number and not (expr.is_real and expr > 0):
        raise ElementError(f"{what} must be positive, found {expr}; pass a positive value or a symbol")


@dataclass(frozen=True)
class I(OnePort):
    """Inertia (inductance), :math:`p = I f`, :math:`\\dot p = e`.

    Parameters
    ----------
    inertia
        :math:`I` [kg m^2 for rotation, kg for translation, H for inductance]; default
        symbol ``I_<name>``.
    state
        Name of the flow state (e.g. ``"w_R3"``); default ``f_<name>``.  The momentum state
        is ``p_<name>``.
    """

    inertia: sp.Expr | None = None
    state: str | None = None
    kind: ClassVar[str] = "I"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "inertia", _expr_or_none(self.inertia, f"inertia of I {self.name!r}"))
        _positive_if_number(self.inertia, f"inertia of I {self.name!r}")

    @property
    def parameter(self) -> sp.Expr:
        """The inertia :math:`I`."""
        return self.inertia if self.inertia is not None else sp.Symbol(f"I_{self.tag}")

    @property
    def flow_state(self) -> sp.Symbol:
        """The flow (e.g. angular speed) used as state in flow form."""
        return sp.Symbol(self.state or f"f_{self.tag}")

    @property
    def energy_state(self) -> sp.Symbol:
        """The momentum used as state in energy form."""
        return sp.Symbol(f"p_{self.tag}")

    def expressions(self):
        return (self.parameter,)


@dataclass(frozen=True)
class C(OnePort):
    """Capacitance (compliance), :math:`q = C e`, :math:`\\dot q = f`.

    Parameters
    ----------
    compliance
        :math:`C` [rad/(N m) for a torsion spring, i.e. 1/stiffness; F for a capacitor];
        default symbol ``C_<name>``.
    state
        Name of the displacement state (e.g. ``"theta_shaft"``); default ``q_<name>``.
    """

    compliance: sp.Expr | None = None
    state: str | None = None
    kind: ClassVar[str] = "C"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(
            self, "compliance", _expr_or_none(self.compliance, f"compliance of C {self.name!r}")
        )
        _positive_if_number(self.compliance, f"compliance of C {self.name!r}")

    @property
    def parameter(self) -> sp.Expr:
        """The compliance :math:`C`."""
        return self.compliance if self.compliance is not None else sp.Symbol(f"C_{self.tag}")

    @property
    def flow_state(self) -> sp.Symbol:
        """The displacement state (used in both flow and energy form)."""
        return sp.Symbol(self.state or f"q_{self.tag}")

    energy_state = flow_state

    def expressions(self):
        return (self.parameter,)


def _law(value, placeholder: sp.Symbol, context: str) -> sp.Expr | None:
    if value is None:
        return None
    if callable(value) and not isinstance(value, sp.Basic):
        try:
            value = value(placeholder)
        except Exception as exc:  # a user callable: report what it did
            raise ElementError(f"{context}: calling the law with a sympy symbol failed: {exc}") from exc
    expr = as_expression(value, context=context)
    return expr


@dataclass(frozen=True)
class R(OnePort):
    """Resistance: linear :math:`e = R f`, or a nonlinear law.

    Parameters
    ----------
    resistance
        :math:`R` for a linear element [N m s/rad, Ohm]; default symbol ``R_<name>`` when
        no law is given.
    law
        Nonlinear effort law :math:`e = \\phi(f)` as an expression in ``f`` (text, sympy
        expression, or a callable taking the flow symbol).  Resistance causality.
    inverse_law
        Flow law :math:`f = \\phi^{-1}(e)` in ``e``; needed when causality makes the R take an
        effort (conductance causality).
    signals
        Free symbols of the laws that are input signals (a modulated R).
    """

    resistance: sp.Expr | None = None
    law: sp.Expr | None = None
    inverse_law: sp.Expr | None = None
    signals: tuple[str, ...] = ()
    kind: ClassVar[str] = "R"

    def __post_init__(self):
        super().__post_init__()
        ctx = f"R {self.name!r}"
        object.__setattr__(self, "resistance", _expr_or_none(self.resistance, f"resistance of {ctx}"))
        object.__setattr__(self, "law", _law(self.law, FLOW, f"law of {ctx}"))
        object.__setattr__(self, "inverse_law", _law(self.inverse_law, EFFORT, f"inverse law of {ctx}"))
        object.__setattr__(self, "signals", _signals(self.signals, ctx))
        if self.resistance is not None and (self.law is not None or self.inverse_law is not None):
            raise ElementError(f"{ctx}: give either a resistance or a law, not both")
        if self.law is not None and EFFORT in self.law.free_symbols:
            raise ElementError(f"{ctx}: the law e = phi(f) must not contain 'e'")
        if self.inverse_law is not None and FLOW in self.inverse_law.free_symbols:
            raise ElementError(f"{ctx}: the inverse law f = phi(e) must not contain 'f'")
        _positive_if_number(self.resistance, f"resistance of {ctx}")

    @property
    def is_linear(self) -> bool:
        """True for a linear resistance."""
        return self.law is None and self.inverse_law is None

    @property
    def parameter(self) -> sp.Expr:
        """The resistance :math:`R` of a linear element."""
        return self.resistance if self.resistance is not None else sp.Symbol(f"R_{self.tag}")

    def effort_law(self) -> sp.Expr | None:
        """:math:`e(f)` in terms of :data:`FLOW`, or ``None`` if only the inverse is known."""
        if self.is_linear:
            return self.parameter * FLOW
        return self.law

    def flow_law(self) -> sp.Expr | None:
        """:math:`f(e)` in terms of :data:`EFFORT`, or ``None`` if only the law is known."""
        if self.is_linear:
            return EFFORT / self.parameter
        return self.inverse_law

    @property
    def preferred_causality(self) -> str:
        """``"resistance"`` (flow in, effort out) or ``"conductance"``."""
        return "resistance" if self.effort_law() is not None else "conductance"

    def expressions(self):
        return tuple(e for e in (self.effort_law(), self.flow_law()) if e is not None)


@dataclass(frozen=True)
class _TwoPort(Element):
    ratio: sp.Expr | None = None
    signals: tuple[str, ...] = ()
    ports: ClassVar[tuple[str, ...]] = ("p1", "p2")
    _prefix: ClassVar[str] = "n"

    def __post_init__(self):
        super().__post_init__()
        ctx = f"ratio of {self.kind} {self.name!r}"
        object.__setattr__(self, "ratio", _expr_or_none(self.ratio, ctx))
        object.__setattr__(self, "signals", _signals(self.signals, f"{self.kind} {self.name!r}"))
        if self.ratio is not None and self.ratio.is_number and self.ratio == 0:
            raise ElementError(f"{ctx} is zero; a zero ratio disconnects the ports, remove the element")

    @property
    def parameter(self) -> sp.Expr:
        """The ratio."""
        return self.ratio if self.ratio is not None else sp.Symbol(f"{self._prefix}_{self.tag}")

    def expressions(self):
        return (self.parameter,)


@dataclass(frozen=True)
class TF(_TwoPort):
    """Transformer (gear pair, lever): :math:`f_2 = n f_1`, :math:`e_1 = n e_2`.

    Power enters at ``p1`` and leaves at ``p2``.  The ratio ``n`` may be negative (an
    external gear pair) and may be modulated by signals.
    """

    kind: ClassVar[str] = "TF"
    _prefix: ClassVar[str] = "n"


@dataclass(frozen=True)
class GY(_TwoPort):
    """Gyrator (DC machine): :math:`e_1 = r f_2`, :math:`e_2 = r f_1`.

    Power enters at ``p1`` and leaves at ``p2``; ``r`` is e.g. a motor constant [N m/A].
    """

    kind: ClassVar[str] = "GY"
    _prefix: ClassVar[str] = "r"


@dataclass(frozen=True)
class Junction(Element):
    """Base of the junctions; they take any number (>= 2) of bonds."""

    ports: ClassVar[None] = None


@dataclass(frozen=True)
class ZeroJunction(Junction):
    """0-junction: common effort, flows sum to zero (signed by power direction)."""

    kind: ClassVar[str] = "0"


@dataclass(frozen=True)
class OneJunction(Junction):
    """1-junction: common flow, efforts sum to zero (signed by power direction)."""

    kind: ClassVar[str] = "1"


_SWITCHABLE = (Se, Sf, R)


@dataclass(frozen=True)
class Switched(OnePort):
    """A one-port with alternative constitutive forms, one per mode.

    Example: a friction pair that is an effort source while slipping and a zero-flow source
    while locked (the torque then becomes a reaction, an output of the derived model)::

        Switched("Cl1", {"slipping": Se("Cl1", effort="tau_Cl1", signals=["tau_Cl1"]),
                         "locked": Sf("Cl1", flow=0)}, default="slipping")

    Parameters
    ----------
    modes
        Mode name -> an ``Se``, ``Sf`` or ``R`` (its name is replaced by this element's).
    default
        The mode used when a derivation does not name this element.
    """

    modes: Mapping[str, OnePort] = field(default_factory=dict)
    default: str = ""
    kind: ClassVar[str] = "Switched"

    def __post_init__(self):
        super().__post_init__()
        if not self.modes:
            raise ElementError(f"Switched {self.name!r}: give at least one mode")
        fixed = {}
        for mode, law in self.modes.items():
            if not isinstance(law, _SWITCHABLE):
                raise ElementError(
                    f"Switched {self.name!r}: mode {mode!r} must be an Se, Sf or R, "
                    f"found {type(law).__name__}"
                )
            fixed[str(mode)] = law.renamed(self.name)
        object.__setattr__(self, "modes", MappingProxyType(fixed))
        default = self.default or next(iter(fixed))
        if default not in fixed:
            raise ElementError(
                f"Switched {self.name!r}: default mode {default!r} is not one of {sorted(fixed)}"
            )
        object.__setattr__(self, "default", default)

    def __hash__(self):
        return hash((self.name, tuple(self.modes.items()), self.default))

    def __eq__(self, other):
        return (
            isinstance(other, Switched)
            and self.name == other.name
            and dict(self.modes) == dict(other.modes)
            and self.default == other.default
        )

    def renamed(self, name: str) -> Switched:
        return Switched(name, {m: law.renamed(name) for m, law in self.modes.items()}, self.default)

    def in_mode(self, mode: str) -> OnePort:
        """The element acting in ``mode``."""
        return self.modes[mode]

    def expressions(self):
        return tuple(e for law in self.modes.values() for e in law.expressions())

    def signal_symbols(self):
        return tuple(dict.fromkeys(s for law in self.modes.values() for s in law.signal_symbols()))


ElementFactory = Callable[..., Element]
