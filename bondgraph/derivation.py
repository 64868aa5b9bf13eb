"""From a causal graph to equations: ``M(x) dx/dt = f(x, u)``, without ``solve``.

Bond variables are evaluated along the causal order (a topological order of the local
equations, strongly connected components being algebraic loops), each as an
:class:`~bondgraph.affine.Affine` in the unknowns.  Storage in derivative causality
contributes ``gain * D`` where ``D`` is the time derivative of the variable imposed on it;
``D`` is computed by differentiating along the same causal order (chain rule through the
junction structure), which expresses it in state derivatives.  Eliminating the ``D``'s
leaves, for each integral-causality storage element, a row of ``M dx/dt = f``.

For a mechanical junction structure, with ``w = J x`` the flows of all inertias in terms
of the independent ones, this produces ``M = J^T diag(I) J`` and the input matrix
``J^T`` applied to the source efforts (the result the thesis derives by hand).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import networkx as nx
import sympy as sp

from .affine import Affine, Unknowns
from .causality import CausalGraph
from .errors import AlgebraicLoopError, DerivationError
from .graph import Mode
from .local_equations import LocalEquation, LocalSystem, Var, local_equations, placeholder
from .model import Model
from .nesting import balance

__all__ = ["derive"]

_SIMPLIFY_AUTO_BONDS = 80
_DENSE_LIMIT = 64  # above this many states the mass matrix is stored sparse


def derive(
    cg: CausalGraph,
    *,
    states: str = "flow",
    simplify: bool | None = None,
    mode: Mode = (),
) -> Model:
    """Derive the equations of a causal graph.

    Parameters
    ----------
    cg
        The causal graph (:meth:`BondGraph.causality`).
    states
        ``"flow"``: inertias contribute their flow (angular speed) as state, as in the
        thesis; ``"energy"``: their momentum.  Capacitances always contribute their
        displacement.
    simplify
        Simplify every entry of the result (``None``: only for graphs of at most 80 bonds,
        since simplification of large nested expressions costs more than it gives).

    Returns
    -------
    Model
        Frozen; holds ``M``, ``f``, states, inputs, parameters and every bond variable.
    """
    if states not in ("flow", "energy"):
        raise DerivationError(f"states must be 'flow' or 'energy', found {states!r}")
    local = local_equations(cg, states)
    ev = _Evaluator(cg, local)
    ev.run()
    if simplify is None:
        simplify = len(cg.graph.bonds) <= _SIMPLIFY_AUTO_BONDS
    return ev.model(mode, states, simplify)


class _Evaluator:
    def __init__(self, cg: CausalGraph, local: LocalSystem):
        self.cg = cg
        self.local = local
        self.unknowns = Unknowns()
        self.value: dict[Var, Affine] = {}
        self.ddt: dict[Var, Affine] = {}
        self.input_derivatives: dict[sp.Symbol, sp.Symbol] = {}
        self.state_derivative = {s.state: s.derivative for s in local.slots}
        for s in local.slots:
            self.unknowns.add_state_derivative(s.derivative)
        self.signals = set(local.signals)

    # --- the order ---------------------------------------------------------------------
    def run(self) -> None:
        g = nx.DiGraph()
        eqs = self.local.equations
        root = self.local.root
        for var, eq in eqs.items():
            g.add_node(("v", var))
            for dep in eq.deps:
                g.add_edge(("v", root(dep)), ("v", var))
            if eq.derivative_of is not None:
                target = root(eq.derivative_of)
                g.add_edge(("d", target), ("v", var))
                self._add_ddt_edges(g, target)
        for var in eqs:
            if var not in self.local.alias and ("v", var) not in g:
                g.add_node(("v", var))
        missing = [v for v in self._all_vars() if root(v) not in eqs]
        if missing:
            raise DerivationError(f"no equation defines {sorted(set(missing))} (internal causality error)")
        for comp in self._components(g):
            if len(comp) == 1:
                node = next(iter(comp))
                if g.has_edge(node, node):
                    self._solve_loop(comp)
                elif node[0] == "v":
                    self.value[node[1]] = self._evaluate(eqs[node[1]])
                else:
                    self.ddt[node[1]] = self._differentiate(eqs[node[1]])
            else:
                self._solve_loop(comp)

    def _all_vars(self):
        for b in self.cg.graph.bonds:
            yield ("e", b.name)
            yield ("f", b.name)

    def _add_ddt_edges(self, g: nx.DiGraph, var: Var) -> None:
        stack = [var]
        eqs = self.local.equations
        root = self.local.root
        while stack:
            v = stack.pop()
            if ("d", v) in g and g.nodes[("d", v)].get("done"):
                continue
            g.add_node(("d", v), done=True)
            eq = eqs[v]
            if eq.derivative_of is not None:
                raise DerivationError(
                    f"the derivative of the output of {eq.element!r} (itself in derivative causality) is needed: "
                    "this is a higher-index system; add a compliance (C) or an inertia (I) to decouple it"
                )
            g.add_edge(("v", v), ("d", v))
            for dep in eq.deps:
                r = root(dep)
                g.add_edge(("d", r), ("d", v))
                g.add_edge(("v", r), ("d", v))
                stack.append(r)

    def _components(self, g: nx.DiGraph):
        cond = nx.condensation(g)
        members = cond.graph["mapping"]
        groups: dict[int, set] = {}
        for node, c in members.items():
            groups.setdefault(c, set()).add(node)
        for c in nx.topological_sort(cond):
            yield groups[c]

    # --- values --------------------------------------------------------------------------
    def _val(self, var: Var) -> Affine:
        return self.value[self.local.root(var)]

    def _evaluate(self, eq: LocalEquation) -> Affine:
        if eq.derivative_of is not None:
            d = self.ddt[self.local.root(eq.derivative_of)]
            return self.unknowns.combine([(eq.gain, d)])
        if eq.nonlinear is not None:
            return Affine(self._nonlinear_value(eq))
        return self.unknowns.combine([(c, self._val(v)) for c, v in eq.terms], eq.const)

    def _nonlinear_value(self, eq: LocalEquation) -> sp.Expr:
        subs = {}
        for dep in eq.deps:
            a = self._val(dep)
            if not a.is_pure:
                raise DerivationError(
                    f"the nonlinear law of {eq.element!r} takes a variable that depends on the acceleration of "
                    "storage in derivative causality; make the law linear or add compliance between them"
                )
            subs[placeholder(dep)] = a.const
        return eq.nonlinear.xreplace(subs)

    # --- time derivatives ----------------------------------------------------------------
    def _ddt_expr(self, expr: sp.Expr) -> Affine:
        """d/dt of an expression in states, signals and parameters."""
        lin: dict[sp.Symbol, sp.Expr] = {}
        const = []
        for s in expr.free_symbols:
            if s in self.state_derivative:
                lin[self.state_derivative[s]] = sp.diff(expr, s)
            elif s in self.signals:
                const.append(sp.diff(expr, s) * self._input_derivative(s))
        return Affine(sp.Add(*const), {k: v for k, v in lin.items() if v != 0})

    def _input_derivative(self, s: sp.Symbol) -> sp.Symbol:
        if s not in self.input_derivatives:
            self.input_derivatives[s] = sp.Symbol(f"{s.name}_dot")
        return self.input_derivatives[s]

    def _differentiate(self, eq: LocalEquation) -> Affine:
        root = self.local.root
        if eq.nonlinear is not None:
            subs = {placeholder(d): self._val(d).const for d in eq.deps}
            terms = [
                (sp.diff(eq.nonlinear, placeholder(d)).xreplace(subs), self.ddt[root(d)]) for d in eq.deps
            ]
            direct = [
                sp.diff(eq.nonlinear, u).xreplace(subs) * self._input_derivative(u)
                for u in eq.nonlinear.free_symbols & self.signals
            ]
            result = self.unknowns.combine(terms, sp.Add(*direct))
        else:
            terms = [(c, self.ddt[root(v)]) for c, v in eq.terms]
            for c, v in eq.terms:
                if self._depends(c):  # a modulated ratio: d/dt(n(u)) * value
                    terms.append((self._ddt_expr(c).const, self._val(v)))
            result = self.unknowns.combine([*terms, (sp.S.One, self._ddt_expr(eq.const))])
        return self._register(eq.var, result)

    def _depends(self, expr: sp.Expr) -> bool:
        return bool(expr.free_symbols & (self.signals | set(self.state_derivative)))

    def _register(self, var: Var, result: Affine) -> Affine:
        """If ``var`` feeds storage in derivative causality, name its derivative ``D``."""
        if not self._feeds_derivative(var):
            return result
        d = sp.Symbol(f"D[{var[0]}[{var[1]}]]")
        self.unknowns.add_derivative(d, result)
        return Affine(sp.S.Zero, {d: sp.S.One})

    def _feeds_derivative(self, var: Var) -> bool:
        if not hasattr(self, "_derivative_targets"):
            self._derivative_targets = {
                self.local.root(eq.derivative_of)
                for eq in self.local.equations.values()
                if eq.derivative_of is not None
            }
        return var in self._derivative_targets

    # --- algebraic loops ---------------------------------------------------------------
    def _solve_loop(self, comp: set) -> None:
        """Solve a strongly connected set of local equations (a zero-order causal loop).

        Loops through the junction structure (e.g. two planetary meshes that share two
        members) are linear: ``v = C v + r`` with ``r`` affine in the unknowns, solved as
        ``v = (1 - C)^-1 r``; the time derivatives of the same variables form the same
        linear system.  Nonlinear loops are reported.
        """
        eqs = self.local.equations
        root = self.local.root
        kinds = {n[0] for n in comp}
        vars_ = sorted(n[1] for n in comp)
        elements = sorted({eqs[v].element for v in vars_})
        if kinds == {"v", "d"} or any(eqs[v].derivative_of is not None for v in vars_):
            raise AlgebraicLoopError(
                f"a causal loop through {elements} contains the derivative of its own variables "
                "(a higher-index loop); add compliance (C) to break it"
            )
        nonlinear = [eqs[v].element for v in vars_ if eqs[v].nonlinear is not None]
        if nonlinear:
            raise AlgebraicLoopError(
                f"nonlinear algebraic loop through {elements} (nonlinear laws of {sorted(set(nonlinear))}); "
                "give one of the R elements a law in the other causality, or add a storage element to break it"
            )
        index = {v: i for i, v in enumerate(vars_)}
        n = len(vars_)
        coupling = sp.zeros(n, n)
        rhs: list[Affine] = []
        differentiate = kinds == {"d"}
        for i, v in enumerate(vars_):
            eq = eqs[v]
            outside = []
            for c, dep in eq.terms:
                r = root(dep)
                if r in index:
                    coupling[i, index[r]] += c
                else:
                    outside.append((c, self.ddt[r] if differentiate else self.value[r]))
                if differentiate and self._depends(c):
                    outside.append((self._ddt_expr(c).const, self.value[r]))
            const = self._ddt_expr(eq.const) if differentiate else Affine(eq.const)
            rhs.append(self.unknowns.combine([*outside, (sp.S.One, const)]))
        system = sp.eye(n) - coupling
        if system.det() == 0:
            raise AlgebraicLoopError(
                f"singular algebraic loop through {elements}: the junction structure does not determine "
                f"{[f'{k}[{b}]' for k, b in vars_]} (check the ratios and the power directions)"
            )
        try:
            inverse = _exact_inverse(system)
        except ValueError:  # singular although det() != 0: floating-point entries (e.g. 0.9413 * ...)
            raise AlgebraicLoopError(
                f"singular algebraic loop through {elements}: the junction structure does not determine "
                f"{[f'{k}[{b}]' for k, b in vars_]} (check the ratios and the power directions)"
            ) from None
        for i, v in enumerate(vars_):
            terms = [(inverse[i, j], rhs[j]) for j in range(n) if inverse[i, j] != 0]
            result = self.unknowns.combine(terms)
            if differentiate:
                self.ddt[v] = self._register(v, result)
            else:
                self.value[v] = result

    def _output_expression(self, key: Var) -> sp.Expr:
        form = self.unknowns.eliminate_all(self._val(key))
        return balance(form.const) + sp.Add(*(balance(c) * k for k, c in form.lin.items()))

    # --- assembly -------------------------------------------------------------------------
    def model(self, mode: Mode, states: str, simplify: bool) -> Model:
        slots = self.local.slots
        n = len(slots)
        xdots = [s.derivative for s in slots]
        col = {d: j for j, d in enumerate(xdots)}
        mass = sp.zeros(n, n) if n <= _DENSE_LIMIT else sp.SparseMatrix(n, n, {})
        forcing = sp.zeros(n, 1)
        for i, s in enumerate(slots):
            form = self.unknowns.eliminate_all(self.unknowns.combine([(s.sign, self._val(s.integrates))]))
            mass[i, i] = s.mass
            for k, c in form.lin.items():
                mass[i, col[k]] -= balance(c)
            forcing[i] = balance(form.const)
        storage_params = [el.parameter for el in self.cg.graph.elements.values() if hasattr(el, "parameter")
                          and el.kind in ("I", "C") and isinstance(el.parameter, sp.Symbol)]
        signals = [*(s.state for s in slots), *self.local.signals, *self.input_derivatives.values()]
        if simplify:
            mass = sp.ImmutableMatrix(mass.applyfunc(lambda e: _tidy(e, storage_params)))
            forcing = sp.ImmutableMatrix(forcing.applyfunc(lambda e: _tidy(e, signals)))
        else:
            mass = sp.ImmutableMatrix(mass) if n <= _DENSE_LIMIT else sp.ImmutableSparseMatrix(mass)
            forcing = sp.ImmutableMatrix(forcing)
        tidy = (lambda e: _tidy(e, signals)) if simplify else (lambda e: e)
        keys = [(kind, b.name) for b in self.cg.graph.bonds for kind in ("e", "f")]
        outputs = LazyOutputs(keys, self._output_expression, tidy)
        inputs = tuple(self.local.signals) + tuple(self.input_derivatives.values())
        return Model.create(
            name=self.cg.graph.name,
            mode=mode,
            state_form=states,
            causal_graph=self.cg,
            states=tuple(s.state for s in slots),
            state_elements=tuple(s.element for s in slots),
            state_derivatives=tuple(xdots),
            inputs=inputs,
            mass_matrix=mass,
            forcing=forcing,
            implicit_outputs=outputs,
            input_derivatives=tuple(self.input_derivatives.values()),
        )


class LazyOutputs(Mapping):
    """Bond variables as expressions, computed on first access.

    Expressing every bond variable in the state derivatives costs more than the derivation
    itself on long rigid chains (each flow is a product along the chain), so it is done per
    variable, when asked for.
    """

    def __init__(self, keys, compute, tidy):
        self._keys = list(keys)
        self._known = set(self._keys)
        self._compute = compute
        self._tidy = tidy
        self._values: dict = {}

    def __getitem__(self, key):
        if key not in self._known:
            raise KeyError(key)
        if key not in self._values:
            self._values[key] = self._tidy(self._compute(key))
        return self._values[key]

    def __iter__(self):
        return iter(self._keys)

    def __len__(self):
        return len(self._keys)


def _tidy(expr: sp.Expr, over: list[sp.Symbol]) -> sp.Expr:
    """Readable form of one entry: collected over ``over``, each coefficient factored.

    Mass-matrix entries are collected over the storage parameters (the thesis' form
    ``I_C2 + I_S2 (h2 + 1)^2 + ...``), forcing terms over states and inputs.  Parts that
    are nonlinear in ``over`` are left as they are, cancelled.
    """
    if expr == 0 or expr.is_Atom:
        return expr
    if _expanded_terms(expr) > _TIDY_MAX_TERMS:  # e.g. (x + 1)**9999: expanding would not end
        return expr
    expanded = sp.expand(expr)
    try:
        parts = sp.collect(expanded, over, evaluate=False) if over else {sp.S.One: expanded}
    except Exception:  # pragma: no cover - collect is heuristic on exotic input
        return expr
    out = []
    for monomial, coeff in parts.items():
        if coeff.free_symbols & set(over) or sp.count_ops(coeff) > 400:
            out.append(monomial * sp.cancel(coeff))
        else:
            out.append(monomial * sp.factor(coeff))
    return sp.Add(*out)


_TIDY_MAX_TERMS = 2000
"""Largest number of terms (an upper bound) the expansion in :func:`_tidy` may produce."""


def _expanded_terms(expr: sp.Expr, cap: int = _TIDY_MAX_TERMS) -> int:
    """An upper bound of the number of terms of ``expand(expr)`` (capped just above ``cap``).

    Sums add, products multiply, a positive integer power ``b**n`` of a sum of ``t`` terms
    has at most ``binomial(t + n - 1, n)``; everything else counts one.  Iterative, so any
    depth is fine.
    """
    order, stack = [], [expr]
    while stack:
        e = stack.pop()
        order.append(e)
        if e.is_Add or e.is_Mul or (e.is_Pow and e.exp.is_Integer and e.exp > 0):
            stack.extend(e.args)
    terms: dict[sp.Basic, int] = {}
    for e in reversed(order):
        if e in terms:
            continue
        if e.is_Add:
            n = sum(terms[a] for a in e.args)
        elif e.is_Mul:
            n = 1
            for a in e.args:
                n = min(n * terms[a], cap + 1)
        elif e.is_Pow and e.exp.is_Integer and e.exp > 0:
            t = terms[e.base]
            n = 1 if t == 1 else min(math.comb(t + int(min(e.exp, 10 * cap)) - 1, t - 1), cap + 1)
        else:
            n = 1
        terms[e] = min(n, cap + 1)
    return terms[expr]


def _exact_inverse(m: sp.Matrix) -> sp.Matrix:
    """Inverse with entries as cancelled rational functions (polynomial-domain arithmetic)."""
    from sympy.polys.matrices import DomainMatrix

    try:
        return DomainMatrix.from_Matrix(m).to_field().inv().to_Matrix()
    except Exception:  # non-rational entries (e.g. modulated ratios with functions): plain inverse
        return m.inv()
