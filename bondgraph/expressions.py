"""A restricted expression parser: text -> sympy, with nothing evaluated as code.

Expressions in files and in element declarations are parsed with Python's :mod:`ast` and
rebuilt node by node from a whitelist: numbers, symbols, ``+ - * / **``, unary minus, the
constants ``pi`` and ``E``, the functions in :data:`ALLOWED_FUNCTIONS` and, inside the
conditions of ``Piecewise`` only, comparisons, ``True``/``False`` and the logical
connectives in :data:`CONDITION_FUNCTIONS` (also written ``and``/``or``/``not`` or
``&``/``|``/``~``).  Attribute access, subscripts, lambdas, comprehensions, keyword
arguments and every other construct are rejected with
:class:`~bondgraph.errors.ExpressionError`.  ``sympify`` is never called on text (it uses
``eval``).

:func:`expression_to_text` prints an expression in the form :func:`parse_expression`
reads back to an equal expression (double-precision floats are printed with all their
digits, ``Piecewise`` conditions with ``And``/``Or``/``Not`` calls).
"""

from __future__ import annotations

import ast
import math
import numbers
import re
from collections.abc import Callable

import sympy as sp

from .errors import ExpressionError

__all__ = [
    "ALLOWED_FUNCTIONS",
    "CONDITION_FUNCTIONS",
    "MAX_DEPTH",
    "MAX_DIGITS",
    "MAX_EXPONENT",
    "MAX_LENGTH",
    "NON_FINITE_NAMES",
    "as_expression",
    "expression_to_text",
    "parse_expression",
]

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

CONDITION_FUNCTIONS: dict[str, Callable[..., sp.Basic]] = {
    "And": sp.And,
    "Or": sp.Or,
    "Not": sp.Not,
    "Eq": sp.Eq,
    "Ne": sp.Ne,
}
"""Functions admitted only inside the conditions of ``Piecewise``."""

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
    ast.Eq: sp.Eq,
    ast.NotEq: sp.Ne,
}

MAX_LENGTH = 10_000
"""Longest expression text accepted [characters]."""
MAX_DEPTH = 100
"""Deepest nesting of operations accepted (deeper input is rejected, not a RecursionError)."""
MAX_DIGITS = 300
"""Most decimal digits of an exact number, written or produced by a power (``10**9999`` and a
5000-digit literal are rejected; doubles end near 1e308, and Python refuses to print integers
of more than 4300 digits)."""
MAX_EXPONENT = 100
"""Largest absolute numeric exponent of a non-numeric base (``(x + 1)**9999`` is rejected: its
expansion during derivation would not end)."""
NON_FINITE_NAMES = frozenset({"nan", "NaN", "NAN", "inf", "Inf", "INF", "infinity", "Infinity", "oo", "zoo"})
"""Names that stand for a non-finite number in some notation; rejected as symbol names, since a
file's ``NaN`` must never become a symbol."""

_NON_FINITE = (sp.zoo, sp.oo, -sp.oo, sp.nan)
_LONG_NUMBER = re.compile(rf"\d{{{MAX_DIGITS + 1},}}")


def _shorten(text: str, limit: int = 80) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def parse_expression(text: str, *, context: str = "expression") -> sp.Expr:
    """Parse ``text`` into a sympy expression using only whitelisted constructs.

    Parameters
    ----------
    text
        The expression, e.g. ``"h3/(1 + h3)"``, ``"F0*tanh(f/v0)"`` or
        ``"Piecewise((-F, f < 0), (F, True))"``.
    context
        What the expression is for; it appears in error messages
        (e.g. ``"ratio of TF 'T1'"``).

    Returns
    -------
    sympy.Expr
        A finite, real scalar expression (comparisons and logic appear only inside
        ``Piecewise``).

    Raises
    ------
    ExpressionError
        On syntax errors, on any construct outside the whitelist, on wrong arguments to an
        admitted function, on infinite or undefined results (``1/0``, ``log(0)``) and on
        complex ones (``sqrt(-1)``).
    """
    if not isinstance(text, str):
        raise ExpressionError(f"{context}: expected a string, found {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"{context}: expression longer than {MAX_LENGTH} characters ({len(text)})")
    long_number = _LONG_NUMBER.search(text)
    if long_number:
        raise ExpressionError(
            f"{context}: the number {_shorten(long_number.group(), 20)!r} has more than {MAX_DIGITS} digits "
            f"({len(long_number.group())}); give a value within the range of a double"
        )
    source = text.strip()
    try:
        tree = ast.parse(source, mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"{context}: cannot parse {_shorten(text)!r}: {exc.msg}") from None
    except (RecursionError, MemoryError):
        raise ExpressionError(f"{context}: {_shorten(text)!r} is nested too deeply") from None
    builder = _Builder(source, context)
    expr = builder.visit(tree.body, 0)
    if expr.has(sp.I):
        raise ExpressionError(
            f"{context}: {_shorten(text)!r} evaluates to a complex value ({expr}); expressions must be real"
        )
    if expr.has(*_NON_FINITE):
        raise ExpressionError(
            f"{context}: {_shorten(text)!r} evaluates to an infinite or undefined value ({expr}); "
            "check for a division by zero or the logarithm of zero"
        )
    _check_numbers(expr, f"{context}: {_shorten(text)!r}")
    return expr


def _check_numbers(expr: sp.Basic, where: str) -> None:
    """Raise unless every number of ``expr`` is finite, real-sized and of at most :data:`MAX_DIGITS` digits."""
    if expr.has(*_NON_FINITE):
        raise ExpressionError(f"{where} contains an infinite or undefined number; give a finite value")
    for number in expr.atoms(sp.Number):
        if number.is_Rational:
            digits = max(math.log10(abs(number.p) or 1), math.log10(number.q))
            if digits > MAX_DIGITS:
                raise ExpressionError(
                    f"{where} contains a number of about {digits:.0f} digits, more than {MAX_DIGITS}; "
                    "give a value within the range of a double"
                )
        elif number.is_Float and not math.isfinite(float(number)):
            raise ExpressionError(f"{where} contains the number {number:.3e}, too large for a double")


class _Builder:
    def __init__(self, text: str, context: str):
        self.text = text
        self.context = context

    def fail(self, what: str, *, condition: bool = False) -> ExpressionError:
        allowed = ", ".join(sorted(ALLOWED_FUNCTIONS))
        hint = f"use numbers, symbols, + - * / ** and the functions {allowed}"
        if condition:
            hint = (
                "a Piecewise condition is a comparison (< <= > >= == !=), True/False, or "
                f"{', '.join(CONDITION_FUNCTIONS)} of conditions"
            )
        return ExpressionError(f"{self.context}: {what} is not allowed in {_shorten(self.text)!r}; {hint}")

    def apply(self, name: str, func: Callable[..., sp.Basic], args: list) -> sp.Basic:
        try:
            return func(*args)
        except (TypeError, ValueError, AttributeError) as exc:
            raise ExpressionError(
                f"{self.context}: wrong arguments to {name}() in {_shorten(self.text)!r}: {exc}"
            ) from None

    # --- numeric context -----------------------------------------------------------------
    def visit(self, node: ast.AST, depth: int) -> sp.Expr:
        if depth > MAX_DEPTH:
            raise ExpressionError(
                f"{self.context}: {_shorten(self.text)!r} is nested more than {MAX_DEPTH} levels deep"
            )
        depth += 1
        if isinstance(node, ast.Constant):
            return self.constant(node)
        if isinstance(node, ast.Name):
            if node.id in _CONSTANTS:
                return _CONSTANTS[node.id]
            if node.id in ("True", "False"):  # pragma: no cover - Constant since Python 3.8
                raise self.fail(f"the boolean {node.id}")
            if node.id.startswith("_"):
                raise self.fail(f"the name {node.id!r} (names may not start with '_')")
            if node.id in NON_FINITE_NAMES:
                raise ExpressionError(
                    f"{self.context}: {node.id!r} in {_shorten(self.text)!r} stands for a non-finite number "
                    "(NaN or infinity), which is not a valid value; give a finite number"
                )
            return sp.Symbol(node.id)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            left, right = self.visit(node.left, depth), self.visit(node.right, depth)
            if isinstance(node.op, ast.Pow):
                self.check_power(left, right)
            return _BINOPS[type(node.op)](left, right)
        if isinstance(node, ast.BinOp):
            raise self.fail(f"the operator {type(node.op).__name__}")
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            operand = self.visit(node.operand, depth)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        if isinstance(node, (ast.Compare, ast.BoolOp)) or (
            isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not)
        ):
            raise self.fail("a comparison or logical expression outside the condition of a Piecewise")
        if isinstance(node, ast.Tuple):
            raise self.fail("a tuple outside the (expression, condition) pairs of a Piecewise")
        raise self.fail(f"the construct {type(node).__name__}")

    def constant(self, node: ast.Constant) -> sp.Expr:
        value = node.value
        if isinstance(value, bool):
            raise self.fail(f"the boolean {value} outside the condition of a Piecewise")
        if not isinstance(value, numbers.Number):
            raise self.fail(f"the constant {value!r}")
        if isinstance(value, complex):
            raise self.fail("a complex number")
        if isinstance(value, int):
            return sp.Integer(value)
        if not math.isfinite(value):
            raise self.fail(f"the number {value!r} (too large for a double)")
        return sp.Float(value)

    def check_power(self, base: sp.Expr, exponent: sp.Expr) -> None:
        if exponent.is_Number and not base.is_Number and abs(exponent) > MAX_EXPONENT:
            raise ExpressionError(
                f"{self.context}: the power ({_shorten(str(base), 40)})**{exponent} in {_shorten(self.text)!r} has an "
                f"exponent above {MAX_EXPONENT} (bondgraph.expressions.MAX_EXPONENT); its expansion would not end"
            )
        if not (base.is_Rational and exponent.is_Rational):
            return
        if base in (0, 1, -1):
            return
        size = max(abs(base.p), abs(base.q))
        if abs(exponent) * math.log10(size) > MAX_DIGITS:
            raise ExpressionError(
                f"{self.context}: the power {base}**{exponent} in {_shorten(self.text)!r} has more than {MAX_DIGITS} "
                "digits (bondgraph.expressions.MAX_DIGITS); give a value within the range of a double"
            )

    def call(self, node: ast.Call, depth: int) -> sp.Expr:
        if not isinstance(node.func, ast.Name):
            raise self.fail(f"calling the result of a {type(node.func).__name__} (only named functions may be called)")
        name = node.func.id
        if name in CONDITION_FUNCTIONS:
            raise self.fail(f"the function {name!r} outside the condition of a Piecewise")
        if name not in ALLOWED_FUNCTIONS:
            raise self.fail(f"the function {name!r}")
        if node.keywords:
            raise self.fail(f"a keyword argument to {name}()")
        if any(isinstance(a, ast.Starred) for a in node.args):
            raise self.fail(f"a starred argument to {name}()")
        if name == "Piecewise":
            return self.piecewise(node, depth)
        args = [self.visit(a, depth) for a in node.args]
        return self.apply(name, ALLOWED_FUNCTIONS[name], args)

    def piecewise(self, node: ast.Call, depth: int) -> sp.Expr:
        if not node.args:
            raise self.fail("a Piecewise without (expression, condition) pairs")
        pieces = []
        for a in node.args:
            if not isinstance(a, ast.Tuple) or len(a.elts) != 2:
                raise self.fail("a Piecewise argument that is not an (expression, condition) pair")
            pieces.append((self.visit(a.elts[0], depth + 1), self.condition(a.elts[1], depth + 1)))
        return self.apply("Piecewise", sp.Piecewise, pieces)

    # --- condition context ---------------------------------------------------------------
    def condition(self, node: ast.AST, depth: int) -> sp.Basic:
        if depth > MAX_DEPTH:
            raise ExpressionError(
                f"{self.context}: {_shorten(self.text)!r} is nested more than {MAX_DEPTH} levels deep"
            )
        depth += 1
        if isinstance(node, ast.Constant) and isinstance(node.value, bool):
            return sp.true if node.value else sp.false
        if isinstance(node, ast.Compare):
            return self.compare(node, depth)
        if isinstance(node, ast.BoolOp):
            parts = [self.condition(v, depth) for v in node.values]
            return sp.And(*parts) if isinstance(node.op, ast.And) else sp.Or(*parts)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.Not, ast.Invert)):
            return sp.Not(self.condition(node.operand, depth))
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.BitAnd, ast.BitOr)):
            parts = [self.condition(node.left, depth), self.condition(node.right, depth)]
            return sp.And(*parts) if isinstance(node.op, ast.BitAnd) else sp.Or(*parts)
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in CONDITION_FUNCTIONS:
            name = node.func.id
            if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
                raise self.fail(f"a keyword or starred argument to {name}()", condition=True)
            if name in ("Eq", "Ne"):
                args = [self.visit(a, depth) for a in node.args]
            else:
                args = [self.condition(a, depth) for a in node.args]
            return self.apply(name, CONDITION_FUNCTIONS[name], args)
        raise self.fail(f"{_shorten(ast.unparse(node), 40)!r} as a Piecewise condition", condition=True)

    def compare(self, node: ast.Compare, depth: int) -> sp.Basic:
        for op in node.ops:
            if type(op) not in _COMPARE:
                raise self.fail(f"the comparison {type(op).__name__}", condition=True)
        terms = [self.visit(node.left, depth), *(self.visit(c, depth) for c in node.comparators)]
        parts = [
            self.apply(type(op).__name__, _COMPARE[type(op)], [a, b])
            for op, a, b in zip(node.ops, terms, terms[1:], strict=False)
        ]
        return parts[0] if len(parts) == 1 else sp.And(*parts)


def as_expression(value: object, *, context: str = "value") -> sp.Expr:
    """Turn a user value (number, string, sympy expression) into a sympy expression.

    Strings go through :func:`parse_expression`; numbers become exact sympy numbers where
    they are integers; sympy objects pass unchanged.  Non-finite numbers (NaN, infinities,
    ``zoo``), numbers beyond a double and exact numbers of more than :data:`MAX_DIGITS` digits
    are an :class:`~bondgraph.errors.ExpressionError`, whatever their form.
    """
    if isinstance(value, sp.Basic):
        _check_numbers(value, context)
        return value
    if isinstance(value, bool):
        raise ExpressionError(f"{context}: expected a number or an expression, found a bool")
    if isinstance(value, numbers.Integral):
        value = sp.Integer(int(value))
        _check_numbers(value, context)
        return value
    if isinstance(value, numbers.Real):
        if not math.isfinite(float(value)):
            raise ExpressionError(f"{context}: the number {value!r} is not finite; give a finite value")
        return sp.Float(float(value))
    if isinstance(value, str):
        return parse_expression(value, context=context)
    raise ExpressionError(
        f"{context}: expected a number, a string or a sympy expression, found {type(value).__name__}"
    )


def expression_to_text(expr: sp.Basic) -> str:
    """Text form of ``expr`` that :func:`parse_expression` reads back to an equal expression.

    Double-precision floats are printed with the shortest text that reads back to the same
    double (``0.1``, ``0.30000000000000004``); floats of another precision are printed
    with all their digits but read back as doubles.  Symbols whose names are not Python
    identifiers (or are ``pi``/``E``) and undefined functions have no text form that reads
    back; :func:`bondgraph.io.to_dict` checks this and reports them.
    """
    return _str_printer.doprint(expr)


class _Printer(sp.printing.str.StrPrinter):
    """``str`` printing in the syntax :func:`parse_expression` accepts."""

    def _print_Float(self, expr):
        if expr._prec == 53:
            return repr(float(expr))
        return super()._print_Float(expr)

    def _print_Piecewise(self, expr):
        pieces = ", ".join(f"({self._print(e)}, {self._print(c)})" for e, c in expr.args)
        return f"Piecewise({pieces})"

    def _print_And(self, expr):
        return "And(" + ", ".join(self._print(a) for a in expr.args) + ")"

    def _print_Or(self, expr):
        return "Or(" + ", ".join(self._print(a) for a in expr.args) + ")"

    def _print_Not(self, expr):
        return f"Not({self._print(expr.args[0])})"


_str_printer = _Printer({"full_prec": True})
