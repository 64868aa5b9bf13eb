"""sympy -> CasADi SX, without recursion.

The derived expressions of large bond graphs are deep (a rigid chain of ``n`` inertias
nests ``n`` levels of ``I + n**2 * (...)``), so the translation is an explicit-stack,
post-order walk over the sympy tree.  It is memoised by node identity: a subexpression
shared between entries (or between the dynamics and the outputs, if one translator
serves both) becomes one SX node, computed once in the generated code.

Supported sympy nodes are listed in :data:`SUPPORTED`; anything else raises
:class:`~codegen.errors.UnsupportedExpressionError` naming the node.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping

import casadi as ca
import sympy as sp
from sympy.core.function import AppliedUndef

from .errors import UnknownSymbolError, UnsupportedExpressionError

__all__ = ["SUPPORTED", "SXTranslator", "to_sx"]

SX = ca.SX


def _fold(op: Callable, vals: list) -> SX:
    acc = vals[0]
    for v in vals[1:]:
        acc = op(acc, v)
    return acc


def _add(node: sp.Add, vals: list) -> SX:
    return _fold(lambda a, b: a + b, vals)


def _mul(node: sp.Mul, vals: list) -> SX:
    if node.args[0] is sp.S.NegativeOne and len(vals) > 1:
        return -_fold(lambda a, b: a * b, vals[1:])
    return _fold(lambda a, b: a * b, vals)


def _pow(node: sp.Pow, vals: list) -> SX:
    base, exp = vals
    e = node.exp
    if e is sp.S.Half:
        return ca.sqrt(base)
    if e == sp.Rational(-1, 2):
        return 1 / ca.sqrt(base)
    if e.is_Number:
        return base ** float(e)  # constpow; CasADi prints x**2 as sq(x), x**-1 as 1/x
    return ca.power(base, exp)


def _heaviside(node: sp.Heaviside, vals: list) -> SX:
    x = vals[0]
    h0 = vals[1] if len(vals) > 1 else SX(0.5)
    return ca.if_else(x > 0, SX(1.0), ca.if_else(x < 0, SX(0.0), h0))


def _piecewise(node: sp.Piecewise, vals: list) -> SX:
    pairs = [(vals[2 * k], vals[2 * k + 1]) for k in range(len(node.args))]
    last_expr, _ = pairs[-1]
    if node.args[-1].cond is sp.true:
        acc, pairs = last_expr, pairs[:-1]
    else:
        acc = SX(math.nan)  # sympy's Piecewise is undefined where no condition holds
    for expr, cond in reversed(pairs):
        acc = ca.if_else(cond, expr, acc)
    return acc


def _unary(fn: Callable) -> Callable:
    return lambda node, vals: fn(vals[0])


_HANDLERS: dict[type, Callable] = {
    sp.Add: _add,
    sp.Mul: _mul,
    sp.Pow: _pow,
    sp.Piecewise: _piecewise,
    sp.Heaviside: _heaviside,
    sp.exp: _unary(ca.exp),
    sp.log: _unary(ca.log),
    sp.sin: _unary(ca.sin),
    sp.cos: _unary(ca.cos),
    sp.tan: _unary(ca.tan),
    sp.asin: _unary(ca.asin),
    sp.acos: _unary(ca.acos),
    sp.atan: _unary(ca.atan),
    sp.sinh: _unary(ca.sinh),
    sp.cosh: _unary(ca.cosh),
    sp.tanh: _unary(ca.tanh),
    sp.Abs: _unary(ca.fabs),
    sp.sign: _unary(ca.sign),
    sp.floor: _unary(ca.floor),
    sp.ceiling: _unary(ca.ceil),
    sp.erf: _unary(ca.erf),
    sp.atan2: lambda node, vals: ca.atan2(vals[0], vals[1]),
    sp.Min: lambda node, vals: _fold(ca.fmin, vals),
    sp.Max: lambda node, vals: _fold(ca.fmax, vals),
    sp.StrictLessThan: lambda node, vals: vals[0] < vals[1],
    sp.LessThan: lambda node, vals: vals[0] <= vals[1],
    sp.StrictGreaterThan: lambda node, vals: vals[0] > vals[1],
    sp.GreaterThan: lambda node, vals: vals[0] >= vals[1],
    sp.Equality: lambda node, vals: vals[0] == vals[1],
    sp.Unequality: lambda node, vals: vals[0] != vals[1],
    sp.And: lambda node, vals: _fold(ca.logic_and, vals),
    sp.Or: lambda node, vals: _fold(ca.logic_or, vals),
    sp.Not: lambda node, vals: ca.logic_not(vals[0]),
}

SUPPORTED = (
    "Symbol, Integer, Rational, Float, pi/E (number symbols), oo, True/False, Add, Mul, Pow (integer, "
    "rational and symbolic exponents), " + ", ".join(
        c.__name__ for c in _HANDLERS if c not in (sp.Add, sp.Mul, sp.Pow)
    )
)
"""Human-readable list of the sympy nodes the translator handles (used in error messages)."""


def _children(node: sp.Basic) -> tuple:
    if isinstance(node, sp.Piecewise):
        return tuple(a for pair in node.args for a in pair.args)
    return node.args


def _node_type(node: sp.Basic) -> str:
    if isinstance(node, AppliedUndef):
        return f"undefined function {type(node).__name__!r}"
    return type(node).__name__


def _short(node: sp.Basic, limit: int = 160) -> str:
    try:
        text = sp.sstr(node)
    except RecursionError:
        return f"<{type(node).__name__} too deep to print>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


class SXTranslator:
    """Translate sympy expressions to CasADi SX over a fixed symbol table.

    Parameters
    ----------
    symbols
        sympy symbol (or its name) -> SX symbol or number.  Numbers freeze a symbol to a
        value (e.g. a parameter).
    context
        What is being translated (used in error messages, e.g. ``"dynamics of 'gearbox'"``).

    Notes
    -----
    One translator keeps its memo across calls, so translating the dynamics and then the
    outputs with the same translator shares their common subexpressions.
    """

    def __init__(self, symbols: Mapping[sp.Symbol | str, SX | float], context: str = "expression"):
        self.context = context
        self._by_symbol: dict[sp.Symbol, SX] = {}
        by_name: dict[str, list[SX]] = {}
        for k, v in symbols.items():
            sx = v if isinstance(v, SX) else SX(float(v))
            if isinstance(k, str):
                by_name.setdefault(k, []).append(sx)
            else:
                self._by_symbol[k] = sx
                by_name.setdefault(k.name, []).append(sx)
        self._by_name = {k: v[0] for k, v in by_name.items() if len(v) == 1}
        self._memo: dict[int, SX] = {}
        self._keep: list[sp.Basic] = []  # keeps translated nodes alive, so ids stay unique

    def bind(self, symbol: sp.Symbol | str, value: SX | float) -> None:
        """Add ``symbol -> value`` to the table (before translating expressions that use it)."""
        sx = value if isinstance(value, SX) else SX(float(value))
        if isinstance(symbol, str):
            self._by_name[symbol] = sx
        else:
            self._by_symbol[symbol] = sx
            self._by_name.setdefault(symbol.name, sx)

    def matrix(self, matrix: sp.MatrixBase) -> SX:
        """A sympy matrix as a dense SX matrix of the same shape."""
        rows, cols = matrix.shape
        out = SX(rows, cols)
        for i in range(rows):
            for j in range(cols):
                entry = matrix[i, j]
                if entry != 0:
                    out[i, j] = self(entry)
        return out

    # --- leaves -------------------------------------------------------------------------
    def _atom(self, node: sp.Basic) -> SX:
        if isinstance(node, sp.Symbol):
            if node in self._by_symbol:
                return self._by_symbol[node]
            if node.name in self._by_name:
                return self._by_name[node.name]
            known = sorted(self._by_name)
            shown = ", ".join(known[:30]) + (", ..." if len(known) > 30 else "")
            raise UnknownSymbolError(
                f"symbol {node.name!r} in the {self.context} is not a state, input or parameter "
                f"(known symbols: {shown or 'none'}); declare it as a signal of its element or give it a value"
            )
        if node is sp.true:
            return SX(1.0)
        if node is sp.false:
            return SX(0.0)
        if isinstance(node, (sp.Rational, sp.Float, sp.NumberSymbol)) or node in (sp.oo, -sp.oo, sp.nan):
            return SX(float(node))
        raise UnsupportedExpressionError(_node_type(node), _short(node), SUPPORTED)

    @staticmethod
    def _handler(node: sp.Basic) -> Callable:
        """The handler of a compound node (checked before its children are visited)."""
        handler = _HANDLERS.get(type(node))
        if handler is None:
            for cls, h in _HANDLERS.items():  # subclasses (e.g. user-defined Piecewise variants)
                if isinstance(node, cls):
                    handler = h
                    break
        if handler is None:
            raise UnsupportedExpressionError(_node_type(node), _short(node), SUPPORTED)
        return handler

    # --- the walk -------------------------------------------------------------------------
    def __call__(self, expr: sp.Basic | float) -> SX:
        """The SX of one scalar expression."""
        if not isinstance(expr, sp.Basic):
            expr = sp.sympify(expr)
        memo = self._memo
        stack = [expr]
        while stack:
            node = stack[-1]
            key = id(node)
            if key in memo:
                stack.pop()
                continue
            children = _children(node)
            if not children:
                stack.pop()
                memo[key] = self._atom(node)
                self._keep.append(node)
                continue
            handler = self._handler(node)
            pending = [c for c in children if id(c) not in memo]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            memo[key] = handler(node, [memo[id(c)] for c in children])
            self._keep.append(node)
        return memo[id(expr)]

    def column(self, exprs: Iterable[sp.Basic]) -> SX:
        """The entries of ``exprs`` (a sympy matrix or any iterable) as one SX column."""
        vals = [self(e) for e in exprs]
        if not vals:
            return SX(0, 1)
        return ca.vertcat(*vals)


def to_sx(exprs: sp.Basic | Iterable[sp.Basic], symbols: Mapping[sp.Symbol | str, SX | float]) -> SX:
    """Translate one expression or a column of expressions to SX (see :class:`SXTranslator`)."""
    tr = SXTranslator(symbols)
    if isinstance(exprs, sp.Basic) and not isinstance(exprs, sp.MatrixBase):
        return tr(exprs)
    return tr.column(exprs)
