"""A restricted expression parser: text -> sympy, with nothing evaluated as code.

Expressions in files and in element declarations are parsed with Python's :mod:`ast` and
rebuilt node by node from a whitelist: numbers, symbols, ``+ - * / **``, unary minus,
comparisons inside ``Piecewise``, and the functions in :data:`ALLOWED_FUNCTIONS`.
Attribute access, subscripts, lambdas, comprehensions, keyword arguments and every other
construct are rejected with :class:`~bondgraph.errors.ExpressionError`.  ``sympify`` is
never called on text (it uses ``eval``).
"""

from __future__ import annotations

import ast
import numbers
from collections.abc import Callable

import sympy as sp

from .errors import ExpressionError

__all__ = ["ALLOWED_FUNCTIONS", "as_expression", "expression_to_text", "parse_expression"]

ALLOWED_FUNCTIONS: dict[str, Callable[..., sp.Expr]] = {
    "sin": sp.sin,
    "cos": sp.cos,
    "tan": sp.tan,
    "tanh": sp.tanh,
    "atan": sp.atan,
    "atan2": sp.atan2,
    "exp": sp.exp,
    "log": sp.log,
    "sqrt": sp.sqrt,
    "Abs": sp.Abs,
    "abs": sp.Abs,
    "sign": sp.sign,
    "Min": sp.Min,
    "Max": sp.Max,
    "min": sp.Min,
    "max": sp.Max,
    "Piecewise": sp.Piecewise,
    "Heaviside": sp.Heaviside,
}
"""Function names admitted by :func:`parse_expression`, mapped to their sympy functions."""

_CONSTANTS = {"pi": sp.pi, "E": sp.E}

_BINOPS = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
}

_COMPARE = {
    ast.Lt: sp.Lt,
    ast.LtE: sp.Le,
    ast.Gt: sp.Gt,
    ast.GtE: sp.Ge,
}

_MAX_LENGTH = 10_000


def parse_expression(text: str, *, context: str = "expression") -> sp.Expr:
    """Parse ``text`` into a sympy expression using only whitelisted constructs.

    Parameters
    ----------
    text
        The expression, e.g. ``"h3/(1 + h3)"`` or ``"F0*tanh(f/v0)"``.
    context
        What the expression is for; it appears in error messages
        (e.g. ``"ratio of TF 'T1'"``).

    Raises
    ------
    ExpressionError
        On syntax errors and on any construct outside the whitelist.
    """
    if not isinstance(text, str):
        raise ExpressionError(f"{context}: expected a string, found {type(text).__name__}")
    if len(text) > _MAX_LENGTH:
        raise ExpressionError(f"{context}: expression longer than {_MAX_LENGTH} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"{context}: cannot parse {text!r}: {exc.msg}") from None
    return _Builder(text, context).visit(tree.body)


class _Builder:
    def __init__(self, text: str, context: str):
        self.text = text
        self.context = context

    def fail(self, what: str) -> ExpressionError:
        allowed = ", ".join(sorted(ALLOWED_FUNCTIONS))
        return ExpressionError(
            f"{self.context}: {what} is not allowed in {self.text!r}; "
            f"use numbers, symbols, + - * / ** and the functions {allowed}"
        )

    def visit(self, node: ast.AST) -> sp.Expr:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool):
                return sp.true if node.value else sp.false
            if not isinstance(node.value, numbers.Number):
                raise self.fail(f"the constant {node.value!r}")
            if isinstance(node.value, complex):
                raise self.fail("a complex number")
            return sp.nsimplify(node.value) if isinstance(node.value, int) else sp.Float(node.value)
        if isinstance(node, ast.Name):
            if node.id in _CONSTANTS:
                return _CONSTANTS[node.id]
            if node.id.startswith("_"):
                raise self.fail(f"the name {node.id!r} (names may not start with '_')")
            return sp.Symbol(node.id)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](self.visit(node.left), self.visit(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            operand = self.visit(node.operand)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.Call):
            return self.call(node)
        if isinstance(node, ast.Tuple):
            return sp.Tuple(*(self.visit(e) for e in node.elts))
        if isinstance(node, ast.Compare):
            return self.compare(node)
        raise self.fail(f"the construct {type(node).__name__}")

    def call(self, node: ast.Call) -> sp.Expr:
        if not isinstance(node.func, ast.Name) or node.func.id not in ALLOWED_FUNCTIONS:
            name = node.func.id if isinstance(node.func, ast.Name) else type(node.func).__name__
            raise self.fail(f"the function {name!r}")
        if node.keywords:
            raise self.fail("a keyword argument")
        args = [self.visit(a) for a in node.args]
        if node.func.id == "Piecewise":
            pieces = []
            for a in args:
                if not isinstance(a, sp.Tuple) or len(a) != 2:
                    raise self.fail("a Piecewise argument that is not an (expression, condition) pair")
                pieces.append((a[0], a[1]))
            return sp.Piecewise(*pieces)
        return ALLOWED_FUNCTIONS[node.func.id](*args)

    def compare(self, node: ast.Compare) -> sp.Basic:
        if len(node.ops) != 1 or type(node.ops[0]) not in _COMPARE:
            raise self.fail("a chained or equality comparison")
        return _COMPARE[type(node.ops[0])](self.visit(node.left), self.visit(node.comparators[0]))


def as_expression(value: object, *, context: str = "value") -> sp.Expr:
    """Turn a user value (number, string, sympy expression) into a sympy expression.

    Strings go through :func:`parse_expression`; numbers become exact sympy numbers where
    they are integers; sympy objects pass unchanged.
    """
    if isinstance(value, sp.Basic):
        return value
    if isinstance(value, bool):
        raise ExpressionError(f"{context}: expected a number or an expression, found a bool")
    if isinstance(value, numbers.Integral):
        return sp.Integer(int(value))
    if isinstance(value, numbers.Real):
        return sp.Float(float(value))
    if isinstance(value, str):
        return parse_expression(value, context=context)
    raise ExpressionError(
        f"{context}: expected a number, a string or a sympy expression, found {type(value).__name__}"
    )


def expression_to_text(expr: sp.Basic) -> str:
    """Text form of ``expr`` that :func:`parse_expression` reads back to an equal expression."""
    return _str_printer.doprint(expr)


class _Printer(sp.printing.str.StrPrinter):
    """``str`` printing with ``Piecewise`` written as calls the parser accepts."""

    def _print_Piecewise(self, expr):
        pieces = ", ".join(f"({self._print(e)}, {self._print(c)})" for e, c in expr.args)
        return f"Piecewise({pieces})"


_str_printer = _Printer({"full_prec": True})
