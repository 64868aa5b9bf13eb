"""The derived model: ``M(x) dx/dt = f(x, u)`` with every bond variable as an output.

A :class:`Model` is frozen.  It keeps the implicit form (mass matrix ``M`` and forcing
``f``), the states (named after their storage elements), inputs (source and modulation
signals), parameters, and, for every bond, the effort and the flow as expressions of the
states, inputs and state derivatives.  Explicit forms are computed on request and cached:
``dx/dt = M^-1 f``, outputs as functions of ``(x, u)`` only (for derivative-causality
systems the reaction efforts depend on the inputs), and for linear models the state space
``(A, B, C, D)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import sympy as sp

from .elements import C, I, OneJunction, OnePort, R, Se, Sf, ZeroJunction
from .errors import DerivationError

if TYPE_CHECKING:
    from .causality import CausalGraph
    from .graph import Mode
    from .statespace import LinearStateSpace

__all__ = ["Model"]


@dataclass(frozen=True, eq=False)
class Model:
    """Equations derived from a bond graph in one mode.

    Attributes
    ----------
    name, mode
        Graph name and the mode (switched element -> mode name) derived.
    state_form
        ``"flow"`` (inertia flows as states) or ``"energy"`` (momenta).
    states, state_elements, state_derivatives
        State symbols, the storage element each belongs to, and the symbols ``x_dot``.
    inputs
        Input signals (source values and modulation signals; input derivatives last, where
        a flow source drives storage in derivative causality).
    parameters
        Every other free symbol, sorted by name.
    mass_matrix, forcing
        ``M`` and ``f`` of ``M dx/dt = f(x, u)``.
    implicit_outputs
        ``("e"|"f", bond) -> expression`` in states, inputs and state derivatives.
    causal_graph
        The causal graph the model was derived from.
    """

    name: str
    mode: Mode
    state_form: str
    states: tuple[sp.Symbol, ...]
    state_elements: tuple[str, ...]
    state_derivatives: tuple[sp.Symbol, ...]
    inputs: tuple[sp.Symbol, ...]
    parameters: tuple[sp.Symbol, ...]
    mass_matrix: sp.ImmutableMatrix
    forcing: sp.ImmutableMatrix
    implicit_outputs: Mapping[tuple[str, str], sp.Expr]
    causal_graph: CausalGraph
    input_derivatives: tuple[sp.Symbol, ...] = ()
    _cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def create(cls, **kw) -> Model:
        """Build a model; its parameters are those of the elements (the only source of symbols)."""
        known = set(kw["states"]) | set(kw["inputs"]) | set(kw["state_derivatives"])
        free: set[sp.Symbol] = set()
        for el in kw["causal_graph"].graph.elements.values():
            free |= el.parameter_symbols()
        kw["parameters"] = tuple(sorted(free - known, key=lambda s: s.name))
        return cls(**kw)

    # --- sizes and structure ---------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """Number of states (storage elements in integral causality)."""
        return len(self.states)

    @property
    def graph(self):
        """The mode-resolved bond graph."""
        return self.causal_graph.graph

    @cached_property
    def is_linear(self) -> bool:
        """True when ``M`` is constant and ``f`` is affine in states and inputs."""
        xu = set(self.states) | set(self.inputs)
        if self.mass_matrix.free_symbols & xu:
            return False
        return all(not (sp.diff(fi, s).free_symbols & xu) for fi in self.forcing for s in fi.free_symbols & xu)

    # --- explicit forms -----------------------------------------------------------------------
    @cached_property
    def rhs(self) -> sp.ImmutableMatrix:
        """``dx/dt = M^-1 f`` (solved structurally for diagonal ``M``; not simplified: apply
        ``sympy.simplify`` where a readable form is wanted, it is costly on large models)."""
        M, f = self.mass_matrix, self.forcing
        if self.n_states == 0:
            return sp.ImmutableMatrix(0, 1, [])
        if M.is_diagonal():
            return sp.ImmutableMatrix([f[i] / M[i, i] for i in range(self.n_states)])
        return sp.ImmutableMatrix(M.LUsolve(f))

    def _explicit(self, expr: sp.Expr) -> sp.Expr:
        if not (expr.free_symbols & set(self.state_derivatives)):
            return expr
        sub = dict(zip(self.state_derivatives, self.rhs, strict=True))
        return expr.xreplace(sub)

    def bond_effort(self, bond: str) -> sp.Expr:
        """Effort on ``bond`` as a function of states and inputs."""
        return self._output(("e", bond))

    def bond_flow(self, bond: str) -> sp.Expr:
        """Flow on ``bond`` as a function of states and inputs."""
        return self._output(("f", bond))

    def _output(self, key: tuple[str, str]) -> sp.Expr:
        if key not in self.implicit_outputs:
            bonds = [b.name for b in self.graph.bonds]
            raise KeyError(f"{self.name!r} has no bond {key[1]!r}; bonds are {bonds}")
        cache_key = ("out", key)
        if cache_key not in self._cache:
            self._cache[cache_key] = self._explicit(self.implicit_outputs[key])
        return self._cache[cache_key]

    def element_bond(self, kind: str, element: str) -> tuple[str, int]:
        """The bond carrying ``element``'s effort (``kind="e"``) or flow (``"f"``), and its sign.

        The variable is ``sign * bond variable`` of the returned bond:

        * a one-port: its bond, the flow oriented into the element (``sign = -1`` when the
          bond points away from it), so that effort * flow is the power into it;
        * ``"f"`` of a 1-junction: its common flow, the bond flow of any of its bonds (all
          equal, ``sign = +1``); it is the flow into every one-port bonded from the junction
          (a member inertia) and the speed of a massless planetary member;
        * ``"e"`` of a 0-junction: its common effort, likewise.

        Parameters
        ----------
        kind
            ``"e"`` or ``"f"``.
        element
            An element name of the model's graph.

        Raises
        ------
        KeyError
            For an unknown element (the message lists the elements).
        DerivationError
            For a variable that is not unique: the effort of a 1-junction, the flow of a
            0-junction, either variable of a two-port (use :meth:`bond_effort` or
            :meth:`bond_flow` on one of its bonds).
        """
        el = self.graph.elements.get(element)
        if el is None:
            raise KeyError(f"{self.name!r} has no element {element!r}; elements are {list(self.graph.elements)}")
        bonds = self.graph.bonds_of(element)
        if isinstance(el, OnePort):
            b = bonds[0]
            return b.name, (1 if kind == "e" or b.head.element == element else -1)
        common = {"f": OneJunction, "e": ZeroJunction}[kind]
        if isinstance(el, common) and bonds:
            return bonds[0].name, 1
        raise DerivationError(_not_unique(el, kind, [b.name for b in bonds]))

    def effort(self, element: str) -> sp.Expr:
        """Effort of one-port ``element`` (e.g. a locked clutch's reaction torque [N m]) or the
        common effort of 0-junction ``element``; see :meth:`element_bond`."""
        bond, sign = self.element_bond("e", element)
        return sign * self.bond_effort(bond)

    def flow(self, element: str) -> sp.Expr:
        """Flow of one-port ``element``, oriented into it (power in = effort * flow), or the
        common flow of 1-junction ``element`` (a member's speed [rad/s]); see :meth:`element_bond`."""
        bond, sign = self.element_bond("f", element)
        return sign * self.bond_flow(bond)

    def power(self, element: str) -> sp.Expr:
        """Power flowing into one-port ``element`` [W]."""
        return self.effort(element) * self.flow(element)

    # --- energy ---------------------------------------------------------------------------
    def stored_energy(self) -> sp.Expr:
        """Total stored energy :math:`\\sum I f^2/2 + \\sum C e^2/2` [J]."""
        terms = []
        for el in self.graph.elements.values():
            if isinstance(el, I):
                terms.append(el.parameter * self.flow(el.name) ** 2 / 2)
            elif isinstance(el, C):
                terms.append(el.parameter * self.effort(el.name) ** 2 / 2)
        return sp.Add(*terms)

    def dissipation(self) -> sp.Expr:
        """Power dissipated in all R elements [W]."""
        return sp.Add(*(self.power(el.name) for el in self.graph.of_kind(R)))

    def source_power(self) -> sp.Expr:
        """Power delivered by all sources into the system [W]."""
        return sp.Add(*(-self.power(el.name) for el in self.graph.of_kind(Se, Sf)))

    def time_derivative(self, expr: sp.Expr) -> sp.Expr:
        """:math:`d/dt` of ``expr(x, u)`` along the model.

        An input whose derivative is itself an input of the model (one of
        :attr:`input_derivatives`, e.g. a flow source driving storage in derivative
        causality, or a modulated ratio) contributes ``d(expr)/du * u_dot``, so that the
        result is consistent with the equations, which contain ``u_dot``; every other input
        is held constant.
        """
        terms = [sp.diff(expr, x) * r for x, r in zip(self.states, self.rhs, strict=True)]
        by_name = {u.name: u for u in self.inputs}
        for du in self.input_derivatives:
            u = by_name.get(du.name.removesuffix("_dot"))
            if u is not None and u != du:
                terms.append(sp.diff(expr, u) * du)
        return sp.Add(*terms)

    # --- linear forms ---------------------------------------------------------------------------
    def _require_linear(self, what: str) -> None:
        if not self.is_linear:
            raise DerivationError(
                f"{what} needs a linear model; {self.name!r} has a state-dependent mass matrix or a "
                "nonlinear forcing term (linearise it first: model.linearize(x0, u0))"
            )

    @cached_property
    def forcing_state_matrix(self) -> sp.ImmutableMatrix:
        """:math:`K = \\partial f/\\partial x` of the implicit form (linear models)."""
        self._require_linear("forcing_state_matrix")
        if not self.states:
            return sp.ImmutableMatrix(0, 0, [])
        return _tidy_matrix(self.forcing.jacobian(self.states))

    @cached_property
    def input_matrix(self) -> sp.ImmutableMatrix:
        """:math:`B = \\partial f/\\partial u` of the implicit form ``M dx/dt = K x + B u``."""
        self._require_linear("input_matrix")
        return _tidy_matrix(self.forcing.jacobian(self.inputs))

    def output_matrix(self, outputs: Sequence[sp.Expr]) -> tuple[sp.ImmutableMatrix, sp.ImmutableMatrix]:
        """``(C, D)`` such that ``outputs = C x + D u`` (outputs linear in ``x, u``)."""
        y = sp.Matrix(list(outputs))
        Cm = y.jacobian(self.states) if self.states else sp.zeros(len(outputs), 0)
        Dm = y.jacobian(self.inputs)
        return sp.ImmutableMatrix(Cm.applyfunc(_simplify_small)), sp.ImmutableMatrix(Dm.applyfunc(_simplify_small))

    def state_space(self, outputs: Mapping[str, sp.Expr] | None = None) -> LinearStateSpace:
        """The linear state space ``dx/dt = A x + B u``, ``y = C x + D u`` with named signals.

        ``outputs`` maps output names to expressions of states and inputs (e.g.
        ``{"w_slip": model.flow("Cl1")}``); by default the outputs are the states.
        """
        from .statespace import LinearStateSpace

        self._require_linear("state_space")
        outputs = dict(outputs) if outputs is not None else {str(x): x for x in self.states}
        minv = _inverse(self.mass_matrix) if self.n_states else self.mass_matrix
        A = (minv * self.forcing_state_matrix).applyfunc(_simplify_small) if self.n_states else sp.zeros(0, 0)
        B = (minv * self.input_matrix).applyfunc(_simplify_small)
        Cm, Dm = self.output_matrix(list(outputs.values()))
        return LinearStateSpace(
            sp.ImmutableMatrix(A), sp.ImmutableMatrix(B), Cm, Dm,
            tuple(str(x) for x in self.states), tuple(str(u) for u in self.inputs), tuple(outputs),
            self.parameters,
        )

    def linearize(self, x0: Mapping, u0: Mapping) -> Model:
        """First-order expansion about ``(x0, u0)`` (deviation variables keep their names)."""
        sub = {**x0, **u0}
        M0 = self.mass_matrix.subs(sub)
        f0 = self.forcing.subs(sub)
        K = self.forcing.jacobian(self.states).subs(sub)
        Bm = self.forcing.jacobian(self.inputs).subs(sub)
        lin = f0 + K * sp.Matrix(self.states) + Bm * sp.Matrix(self.inputs)
        return Model(
            f"{self.name}(linearised)", self.mode, self.state_form, self.states, self.state_elements,
            self.state_derivatives, self.inputs, self.parameters, sp.ImmutableMatrix(M0),
            sp.ImmutableMatrix(lin), self.implicit_outputs, self.causal_graph, self.input_derivatives,
        )

    # --- printing -----------------------------------------------------------------------------
    def equations(self) -> list[sp.Eq]:
        """The state equations ``sum_j M_ij dx_j/dt = f_i`` as sympy equations."""
        out = []
        for i in range(self.n_states):
            lhs = sp.Add(*(self.mass_matrix[i, j] * self.state_derivatives[j] for j in range(self.n_states)))
            out.append(sp.Eq(lhs, self.forcing[i]))
        return out

    def __str__(self) -> str:
        return self.pretty()

    def pretty(self) -> str:
        """Plain-text summary: causality, states, inputs and the state equations."""
        cg = self.causal_graph
        lines = [f"model {self.name!r}" + (f" in mode {dict(self.mode)}" if self.mode else "")]
        for n, c in cg.storage_causality.items():
            lines.append(f"  {self.graph.elements[n].kind} {n}: {c} causality")
        lines.append(f"  states: {', '.join(map(str, self.states)) or '(none)'}")
        lines.append(f"  inputs: {', '.join(map(str, self.inputs)) or '(none)'}")
        lines.append(f"  parameters: {', '.join(map(str, self.parameters)) or '(none)'}")
        lines.append("  equations (M dx/dt = f):")
        for eq in self.equations():
            lines.append(f"    {sp.sstr(eq.lhs)} = {sp.sstr(eq.rhs)}")
        return "\n".join(lines)

    def latex(self) -> str:
        """LaTeX of ``M \\dot x = f``."""
        xd = sp.Matrix(self.state_derivatives)
        return f"{sp.latex(self.mass_matrix)} {sp.latex(xd)} = {sp.latex(self.forcing)}"


def _not_unique(el, kind: str, bonds: list[str]) -> str:
    """The message for an effort or flow that an element does not have as one value."""
    what = {"e": "effort", "f": "flow"}[kind]
    method = {"e": "bond_effort", "f": "bond_flow"}[kind]
    if el.kind == "0":
        why = "a 0-junction has one common effort, but its flows differ from bond to bond"
    elif el.kind == "1":
        why = "a 1-junction has one common flow, but its efforts differ from bond to bond"
    else:
        why = f"a {el.kind} has a different {what} at each of its ports"
    return f"{el.kind} {el.name!r} has no single {what} ({why}); use {method}(bond) with one of its bonds {bonds}"


def _tidy_matrix(m: sp.Matrix) -> sp.ImmutableMatrix:
    """Simplify entry by entry for small matrices (readability); leave large ones as they are."""
    if len(m) <= 400:
        m = m.applyfunc(_simplify_small)
    return sp.ImmutableMatrix(m)


def _inverse(m: sp.Matrix) -> sp.Matrix:
    """``m**-1``: entry-wise for a diagonal ``m`` (sympy's general inverse expands the entries,
    which on a long chain's reflected inertia does not end), else sympy's inverse."""
    if m.is_diagonal():
        return sp.diag(*(1 / m[i, i] for i in range(m.rows)))
    return m.inv()


_SIMPLIFY_MAX_NODES = 400
"""Entries of more nodes than this are left as derived by :func:`_simplify_small` (simplify is
super-linear: on the reflected inertia of a 1000-inertia chain it does not end)."""


def _simplify_small(expr: sp.Expr) -> sp.Expr:
    """``sympy.simplify(expr)`` for an entry of at most :data:`_SIMPLIFY_MAX_NODES` nodes, else ``expr``."""
    count = 0
    stack = [expr]
    while stack:
        e = stack.pop()
        count += 1
        if count > _SIMPLIFY_MAX_NODES:
            return expr
        stack.extend(e.args)
    return sp.simplify(expr)
