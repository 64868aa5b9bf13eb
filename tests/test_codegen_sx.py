"""The sympy -> CasADi SX translator: every supported node against sympy's lambdify, errors, depth."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from codegen import SUPPORTED, SXTranslator, UnknownSymbolError, UnsupportedExpressionError, to_sx

x, y, z = sp.symbols("x y z")
RTOL = 1e-12

CASES = {
    "add_mul": x + 2 * y - 3 * x * z,
    "division": x / (1 + y**2),
    "integer_powers": x**2 + y**3 - z**-2 + x**-1,
    "rational_powers": sp.sqrt(1 + x**2) + (2 + y**2) ** sp.Rational(3, 2) + (1 + z**2) ** sp.Rational(-1, 2)
    + (3 + x**2) ** sp.Rational(1, 3),
    "symbolic_power": (1 + x**2) ** y,
    "float_rational_pi": sp.Float("0.125") * x + sp.Rational(2, 7) * y + sp.pi * z + sp.E,
    "exp_log": sp.exp(x) + sp.log(2 + y**2),
    "trig": sp.sin(x) * sp.cos(y) + sp.tan(z / 4) + sp.atan(x) + sp.atan2(y, z),
    "hyperbolic": sp.tanh(x) + sp.sinh(y / 2) + sp.cosh(z / 3),
    "abs_sign": sp.Abs(x) * sp.sign(y) + sp.sign(z),
    "min_max": sp.Min(x, y, 0.5) + sp.Max(x, z) - sp.Max(y, 0),
    "heaviside": sp.Heaviside(x) + 2 * sp.Heaviside(y, 1) + sp.Heaviside(z - 1, 0),
    "piecewise": sp.Piecewise((x**2, x > 0.5), (y, x <= -0.5), (z, True)),
    "piecewise_relationals": sp.Piecewise(
        (1, sp.And(x < y, y >= z)), (2, sp.Or(sp.Eq(x, 0.25), sp.Ne(y, z))), (3, True)
    ),
    "piecewise_not": sp.Piecewise((x, sp.Not(x > y)), (-y, True)),
    "floor_ceiling": sp.floor(3 * x) + sp.ceiling(2 * y),
    "friction_law": 0.3 * sp.tanh(x / 0.01) + sp.Piecewise((0.1 * x, x > 0), (0.2 * x**3, True)) + 0.05 * sp.sign(x),
}


def _sx_function(expr):
    syms = [ca.SX.sym(s.name) for s in (x, y, z)]
    out = to_sx(expr, dict(zip((x, y, z), syms, strict=True)))
    return ca.Function("f", [ca.vertcat(*syms)], [out])


@pytest.mark.parametrize("name", sorted(CASES))
def test_translation_matches_lambdify(name):
    expr = CASES[name]
    ref = sp.lambdify((x, y, z), expr, "numpy")
    fn = _sx_function(expr)
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    for _ in range(25):
        pt = rng.uniform(-2, 2, 3)
        expected = float(ref(*pt))
        got = float(fn(pt))
        assert got == pytest.approx(expected, rel=RTOL, abs=RTOL), (name, pt)


def test_piecewise_without_default_is_nan_outside():
    fn = _sx_function(sp.Piecewise((x, x > 0)))
    assert float(fn([1.0, 0, 0])) == 1.0
    assert np.isnan(float(fn([-1.0, 0, 0])))


def test_untaken_piecewise_branch_does_not_leak_nan():
    fn = _sx_function(sp.Piecewise((sp.log(x), x > 0), (0, True)))
    assert float(fn([-1.0, 0, 0])) == 0.0


def test_numbers_and_booleans():
    assert float(to_sx(sp.Rational(1, 3), {})) == pytest.approx(1 / 3, rel=1e-15)
    assert float(to_sx(sp.pi, {})) == pytest.approx(np.pi, rel=1e-15)
    assert float(to_sx(sp.Integer(-7), {})) == -7.0
    assert float(to_sx(sp.Piecewise((2, sp.true)), {})) == 2.0


def test_frozen_symbols_become_constants():
    out = to_sx(x * y, {x: 2.0, "y": 3.0})
    assert out.is_constant() and float(out) == 6.0


def test_shared_subexpressions_are_translated_once():
    xs, ys = ca.SX.sym("x"), ca.SX.sym("y")
    inner = sp.exp(x + y)
    tr = SXTranslator({x: xs, y: ys})
    fn = ca.Function("f", [xs, ys], [tr(inner + 1), tr(2 * inner)])
    assert tr(inner) is tr(inner)
    cg = ca.CodeGenerator("shared")
    cg.add(fn)
    assert cg.dump().count("exp(") == 1


def test_column_of_matrix_and_empty():
    col = to_sx(sp.Matrix([x, 2 * x]), {x: ca.SX.sym("x")})
    assert col.shape == (2, 1)
    assert to_sx(sp.Matrix(0, 1, []), {}).shape == (0, 1)


@pytest.mark.parametrize(
    "expr, node",
    [
        (sp.Derivative(sp.Function("g")(x), x), "Derivative"),
        (sp.Function("g")(x), "undefined function 'g'"),
        (sp.Mod(x, 2) + x, "Mod"),
        (x * sp.I, "ImaginaryUnit"),
        (sp.zoo * x, "ComplexInfinity"),
    ],
)
def test_unsupported_nodes_raise_a_typed_error_naming_the_node(expr, node):
    with pytest.raises(UnsupportedExpressionError) as info:
        to_sx(expr, {x: ca.SX.sym("x")})
    err = info.value
    assert isinstance(err, ValueError)
    assert node in str(err) and "supported are" in str(err)
    assert "Piecewise" in SUPPORTED and "tanh" in SUPPORTED


def test_unknown_symbol_is_named():
    with pytest.raises(UnknownSymbolError, match="'y'"):
        to_sx(x + y, {x: ca.SX.sym("x")})


def test_deep_expression_does_not_recurse():
    # a rigid-chain-like nesting, 3000 levels deep (beyond Python's recursion limit)
    syms = sp.symbols("a0:3000")
    expr = syms[-1]
    for s in reversed(syms[:-1]):
        expr = s * (1 + expr)
    sx = [ca.SX.sym(s.name) for s in syms]
    fn = ca.Function("deep", [ca.vertcat(*sx)], [to_sx(expr, dict(zip(syms, sx, strict=True)))])
    assert float(fn(np.ones(len(syms)))) == pytest.approx(len(syms), rel=1e-12)
