"""The restricted expression parser: what it accepts, what it rejects, and printing round trips."""

import pytest
import sympy as sp

from bondgraph.errors import ExpressionError
from bondgraph.expressions import ALLOWED_FUNCTIONS, as_expression, expression_to_text, parse_expression

f, e, x, y, h3, F0, v0 = sp.symbols("f e x y h3 F0 v0")

ACCEPTED = [
    ("x", x),
    ("  x  ", x),
    ("3", sp.Integer(3)),
    ("-3", sp.Integer(-3)),
    ("+x", x),
    ("-x", -x),
    ("1/3", sp.Rational(1, 3)),
    ("-1/3", sp.Rational(-1, 3)),
    ("0.5", sp.Float(0.5)),
    ("-0.25*f", sp.Float(-0.25) * f),
    ("1e-3", sp.Float(1e-3)),
    ("2.5e10", sp.Float(2.5e10)),
    ("0.30000000000000004", sp.Float(0.1 + 0.2)),
    ("pi", sp.pi),
    ("2*pi*x", 2 * sp.pi * x),
    ("E", sp.E),
    ("x**2", x**2),
    ("x**-1", 1 / x),
    ("x**(1/2)", sp.sqrt(x)),
    ("2**10", sp.Integer(1024)),
    ("h3/(1 + h3)", h3 / (1 + h3)),
    ("F0*tanh(f/v0)", F0 * sp.tanh(f / v0)),
    ("sin(x) + cos(y) - tan(x)", sp.sin(x) + sp.cos(y) - sp.tan(x)),
    ("atan(x) + atan2(y, x)", sp.atan(x) + sp.atan2(y, x)),
    ("exp(-x)*log(y)", sp.exp(-x) * sp.log(y)),
    ("sqrt(x**2 + y**2)", sp.sqrt(x**2 + y**2)),
    ("Abs(f)", sp.Abs(f)),
    ("abs(f)", sp.Abs(f)),
    ("sign(f)", sp.sign(f)),
    ("Min(x, y)", sp.Min(x, y)),
    ("max(x, y, 1)", sp.Max(x, y, 1)),
    ("Heaviside(x)", sp.Heaviside(x)),
    ("Heaviside(x, 1/2)", sp.Heaviside(x, sp.Rational(1, 2))),
    ("Piecewise((-F0, f < 0), (F0, True))", sp.Piecewise((-F0, f < 0), (F0, True))),
    ("Piecewise((f, f >= 0), (0, True))", sp.Piecewise((f, f >= 0), (0, True))),
    ("Piecewise((1, 0 < f < 1), (0, True))", sp.Piecewise((1, sp.And(f > 0, f < 1)), (0, True))),
    ("Piecewise((1, And(f > 0, x <= 1)), (0, True))", sp.Piecewise((1, sp.And(f > 0, x <= 1)), (0, True))),
    ("Piecewise((1, f > 0 and x < 1), (0, True))", sp.Piecewise((1, sp.And(f > 0, x < 1)), (0, True))),
    ("Piecewise((1, (f > 0) | (x < 1)), (0, True))", sp.Piecewise((1, sp.Or(f > 0, x < 1)), (0, True))),
    ("Piecewise((1, Not(f > 0)), (0, True))", sp.Piecewise((1, f <= 0), (0, True))),
    ("Piecewise((1, Eq(f, 0)), (0, True))", sp.Piecewise((1, sp.Eq(f, 0)), (0, True))),
    ("Piecewise((1, f != 0), (0, True))", sp.Piecewise((1, sp.Ne(f, 0)), (0, True))),
    ("e/R_d", e / sp.Symbol("R_d")),
    ("I + ooh", sp.Symbol("I") + sp.Symbol("ooh")),  # plain symbols, not sympy's I (oo itself is rejected)
]


@pytest.mark.parametrize(("text", "expected"), ACCEPTED, ids=[t for t, _ in ACCEPTED])
def test_accepted_expressions(text, expected):
    assert parse_expression(text) == expected


REJECTED = [
    ("__import__('os').system('x')", "calling the result of a Attribute"),
    ("__import__('os')", "the function '__import__'"),
    ("a.b", "the construct Attribute"),
    ("lambda: 1", "the construct Lambda"),
    ("[1,2]", "the construct List"),
    ("open('f')", "the function 'open'"),
    ("eval('1')", "the function 'eval'"),
    ("x[0]", "the construct Subscript"),
    ("{1: 2}", "the construct Dict"),
    ("{1}", "the construct Set"),
    ("[i for i in x]", "the construct ListComp"),
    ("(i for i in x)", "the construct GeneratorExp"),
    ("x if y else 1", "the construct IfExp"),
    ("(y := 1)", "the construct NamedExpr"),
    ("f'{x}'", "the construct JoinedStr"),
    ("'text'", "the constant 'text'"),
    ("None", "the constant None"),
    ("...", "the constant Ellipsis"),
    ("1j", "a complex number"),
    ("_x", "names may not start with '_'"),
    ("x // y", "the operator FloorDiv"),
    ("x % y", "the operator Mod"),
    ("x @ y", "the operator MatMult"),
    ("x & y", "the operator BitAnd"),
    ("x ^ y", "the operator BitXor"),
    ("sin(x=1)", "a keyword argument"),
    ("max(*x)", "a starred argument"),
    ("g(x)", "the function 'g'"),
    ("And(x > 0, y > 0)", "outside the condition of a Piecewise"),
    ("x > 0", "outside the condition of a Piecewise"),
    ("True", "outside the condition of a Piecewise"),
    ("1, 2", "a tuple outside"),
    ("Piecewise((1, x > 0), 2)", "not an \\(expression, condition\\) pair"),
    ("Piecewise((1, x), (0, True))", "'x' as a Piecewise condition"),
    ("Piecewise((1, x is None), (0, True))", "the comparison Is"),
    ("Piecewise()", "without \\(expression, condition\\) pairs"),
    ("atan2(x)", "wrong arguments to atan2\\(\\)"),
    ("sqrt()", "wrong arguments to sqrt\\(\\)"),
    ("1/0", "infinite or undefined"),
    ("log(0)", "infinite or undefined"),
    ("Min()", "infinite or undefined"),
    ("1e400", "too large for a double"),
    ("sqrt(-1)", "complex value"),
    ("9**9**9", "more than 300 digits"),
    ("-" * 200 + "x", "nested more than"),
    ("(" * 300 + "x" + ")" * 300, "nested|cannot parse"),
    ("x +", "cannot parse"),
    ("", "cannot parse"),
    ("import os", "cannot parse"),
    ("x; y", "cannot parse"),
    ("x" * 10_001, "longer than"),
]


@pytest.mark.parametrize(("text", "message"), REJECTED, ids=[t[:30] for t, _ in REJECTED])
def test_rejected_expressions(text, message):
    with pytest.raises(ExpressionError, match=message):
        parse_expression(text, context="ratio of TF 'G'")


def test_error_names_the_context_and_the_allowed_functions():
    with pytest.raises(ExpressionError, match="ratio of TF 'G'") as info:
        parse_expression("open('f')", context="ratio of TF 'G'")
    assert "tanh" in str(info.value)


def test_long_text_is_shortened_in_messages():
    with pytest.raises(ExpressionError) as info:
        parse_expression("x + " * 1000 + "[1]")
    assert len(str(info.value)) < 600


def test_non_string_is_rejected():
    with pytest.raises(ExpressionError, match="expected a string"):
        parse_expression(3)


@pytest.mark.parametrize(
    "expr",
    [
        sp.Piecewise((f, f > 0), (0, True)),
        sp.Piecewise((-F0, f < -v0), (F0 * f / v0, f <= v0), (F0, True)),
        sp.Piecewise((f, sp.And(f > 0, x < 1)), (0, True)),
        sp.Piecewise((1, sp.Or(sp.Eq(f, 0), sp.Ne(x, 1))), (2, True)),
        sp.Float(0.1),
        sp.Float(0.1) + sp.Float(0.2),
        sp.Float(-2.5) * f,
        sp.Float(-0.5) ** f,
        f ** sp.Float(-0.5),
        sp.Float(1e-300),
        sp.Float(3.0),
        sp.Rational(1, 3),
        sp.Rational(-7, 2) * f,
        sp.Integer(-3),
        sp.Integer(10) ** 30,
        sp.pi / 2,
        sp.E * x,
        -f,
        1 / (1 + f),
        F0 * sp.tanh(f / v0) + sp.Abs(f) * sp.sign(f) + sp.Min(f, x) - sp.Max(f, 1),
        sp.Heaviside(f, 0),
        sp.atan2(y, x) + sp.sqrt(x),
        sp.exp(-f) * sp.log(x),
    ],
    ids=str,
)
def test_printing_round_trips(expr):
    text = expression_to_text(expr)
    assert parse_expression(text) == expr


def test_allowed_functions_all_round_trip():
    for name in ALLOWED_FUNCTIONS:
        if name in ("Piecewise", "atan2", "Min", "Max", "min", "max"):
            continue
        expr = parse_expression(f"{name}(x)")
        assert parse_expression(expression_to_text(expr)) == expr


@pytest.mark.parametrize(
    ("value", "expected"),
    [(2, sp.Integer(2)), (0.5, sp.Float(0.5)), ("x/2", x / 2), (x + 1, x + 1)],
    ids=str,
)
def test_as_expression(value, expected):
    assert as_expression(value) == expected


@pytest.mark.parametrize("value", [True, None, [1], object()], ids=repr)
def test_as_expression_rejects(value):
    with pytest.raises(ExpressionError, match="expected a number"):
        as_expression(value)
