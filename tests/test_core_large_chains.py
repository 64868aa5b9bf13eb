"""Long rigid chains (issue 17 item 9): no RecursionError, right answer, at N = 300.

The reflected inertia on ``w0`` of ``N`` inertias coupled by transformers is computed here
independently, as the sum over the inertias of ``I_k`` times the square of the speed ratio
``w_k / w0`` (the product of the ratios up to ``k``, inverted for a reversed transformer),
and compared with the derived mass matrix.  No timing is asserted (the benchmark reports it).
"""

from __future__ import annotations

import random
from fractions import Fraction

import pytest
import sympy as sp

from bondgraph.library import rigid_chain
from bondgraph.nesting import BALANCE_DEPTH, balance, depth

N = 300


def _speed_gains(ratios, alternating: bool) -> list:
    """``w_k / w0`` for k = 0 .. N-1 (by hand: forward ``w_k = r w_{k-1}``, reversed ``w_{k-1} = r w_k``)."""
    gains = [1]
    for k, r in enumerate(ratios, start=1):
        gains.append(gains[-1] / r if alternating and k % 2 else gains[-1] * r)
    return gains


def _ratios(numeric: bool, n: int):
    if not numeric:
        return None
    rng = random.Random(17)
    return [sp.Rational(rng.randint(2, 9), rng.randint(2, 9)) for _ in range(n - 1)]


CASES = [(numeric, alternating) for numeric in (False, True) for alternating in (False, True)]
IDS = [f"{'numeric' if n else 'symbolic'}-{'alternating' if a else 'forward'}" for n, a in CASES]


@pytest.mark.parametrize(("numeric", "alternating"), CASES, ids=IDS)
def test_a_long_chain_derives_prints_and_state_spaces(numeric, alternating):
    ratios = _ratios(numeric, N)
    model = rigid_chain(N, ratios, alternating=alternating).derive()
    mass = model.mass_matrix[0, 0]
    assert depth(mass) < 4 * BALANCE_DEPTH  # rebalanced: far from Python's recursion limit
    text = str(model)
    assert "w0_dot" in text
    ss = model.state_space()
    # numeric check against the hand formula, all parameters at values
    rng = random.Random(3)
    inertia = {sp.Symbol(f"I_J{k}"): sp.Rational(rng.randint(1, 9), 10) for k in range(N)}
    ratio = {sp.Symbol(f"n_G{k}"): sp.Rational(rng.randint(11, 19), 10) for k in range(1, N)}
    values = {**inertia, **ratio}
    gains = _speed_gains(ratios if numeric else [ratio[sp.Symbol(f"n_G{k}")] for k in range(1, N)], alternating)
    expected = sum(inertia[sp.Symbol(f"I_J{k}")] * gains[k] ** 2 for k in range(N))
    assert mass.xreplace(values) == expected  # exact rationals
    numbers = ss.subs(values)
    assert numbers.B[0, 0] == 1 / expected
    assert str(ss.B[0, 0]).startswith("1/")
    assert float(sp.lambdify(list(model.parameters), mass)(*(values[p] for p in model.parameters))) == \
        pytest.approx(float(expected), rel=1e-12)


def test_sympy_subs_works_on_the_derived_chain():
    """sympy's own (sequential) ``subs`` no longer recurses too deep; a few symbols keep it quick."""
    model = rigid_chain(N).derive()
    some = {sp.Symbol("n_G1"): 2, sp.Symbol("n_G2"): 3, sp.Symbol(f"n_G{N - 1}"): 5}
    mass = model.mass_matrix[0, 0]
    assert sp.expand(mass.subs(some) - mass.xreplace(some)) == 0


def test_the_far_flow_of_a_long_chain_is_the_product_of_the_ratios():
    model = rigid_chain(N).derive()
    expected = sp.Symbol("w0") * sp.Mul(*(sp.Symbol(f"n_G{k}") for k in range(1, N)))
    assert sp.expand(model.flow(f"J{N - 1}") - expected) == 0


def test_balance_keeps_shallow_expressions_and_values():
    x, y = sp.symbols("x y")
    shallow = x + y * (x + 1)
    assert balance(shallow) is shallow
    # a Horner chain of 200 levels by hand: sum c_k x**k
    coeffs = [sp.Rational(k + 1, k + 2) for k in range(200)]
    horner = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        horner = c + sp.Mul(x, horner, evaluate=False)
    assert depth(horner) > 200
    flat = balance(horner)
    assert depth(flat) < 40
    value = Fraction(3, 7)
    assert flat.xreplace({x: sp.Rational(3, 7)}) == sum(Fraction(c.p, c.q) * value**k for k, c in enumerate(coeffs))


def test_a_wrong_number_of_ratios_is_an_error():
    with pytest.raises(ValueError, match=r"rigid_chain\(5\): expected 4 ratios, found 2"):
        rigid_chain(5, [2, 3])
