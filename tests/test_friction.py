"""Friction laws of gearbox_models.friction: shape, limits, symbolic = numeric, validation."""

import math
from dataclasses import fields

import numpy as np
import pytest
import sympy as sp

from gearbox_models.friction import (
    DEFAULT_STATIC_RATIO,
    FRICTION_MODELS,
    NUMPY,
    SYMPY,
    Coulomb,
    CoulombViscous,
    FrictionModelError,
    FrictionParameterError,
    Karnopp,
    Stribeck,
    dynamic_torque,
    friction_capacity,
    friction_model,
    static_torque,
)
from gearbox_models.parameters import ClutchPack, effective_radius

LAWS = [Coulomb(), CoulombViscous(), Stribeck(), Karnopp(), Stribeck(w_s=0.7, delta=0.6, K_v=0.0, static_ratio=1.4)]
IDS = ["coulomb", "viscous", "stribeck", "karnopp", "stribeck-odd-params"]
T_MAX = ClutchPack().max_dynamic_torque

w, c, a = sp.symbols("w c a", real=True)

# nodes the CasADi translator (codegen.sx) handles and the laws may use
ALLOWED_NODES = (
    sp.Symbol, sp.Number, sp.Add, sp.Mul, sp.Pow, sp.sign, sp.exp, sp.Abs, sp.Min, sp.Max,
    sp.Piecewise, sp.core.containers.Tuple, sp.functions.elementary.piecewise.ExprCondPair,
    sp.StrictLessThan, sp.logic.boolalg.BooleanTrue,
)


def _points(n=400, seed=0):
    rng = np.random.default_rng(seed)
    slip = rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(-3, 2.7, n)  # 1e-3 .. 500 rad/s
    cap = rng.uniform(0.0, T_MAX, n)
    applied = rng.uniform(-1.5 * T_MAX, 1.5 * T_MAX, n)
    return slip, cap, applied


def _numeric(law, slip, cap, applied=None):
    return law.torque(slip, cap, applied=applied, backend=NUMPY)


# ----------------------------------------------------------------------------- symbolic == numeric


@pytest.mark.parametrize("law", LAWS, ids=IDS)
def test_sympy_expression_matches_numpy(law):
    expr = law.torque(w, c, applied=a, backend=SYMPY)
    assert isinstance(expr, sp.Expr)
    f = sp.lambdify((w, c, a), expr, "numpy")
    slip, cap, applied = _points()
    slip = np.concatenate([slip, [0.0, 0.5, -0.5, 1.0, -1.0]])  # band edges of the defaults
    cap = np.concatenate([cap, [300.0] * 5])
    applied = np.concatenate([applied, [50.0] * 5])
    np.testing.assert_allclose(f(slip, cap, applied), _numeric(law, slip, cap, applied), rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("law", LAWS, ids=IDS)
def test_sympy_expression_uses_only_translatable_nodes(law):
    expr = law.torque(w, c, applied=a, backend=SYMPY)
    bad = {type(n).__name__ for n in sp.preorder_traversal(expr) if not isinstance(n, ALLOWED_NODES)}
    assert not bad
    assert expr.free_symbols <= {w, c, a}


def test_backend_by_name_and_scalar_results():
    law = Stribeck()
    assert law.torque(w, c, backend="sympy") == law.torque(w, c, backend=SYMPY)
    value = law.torque(3.0, 100.0, backend="numpy")
    assert np.ndim(value) == 0 and isinstance(float(value), float)
    with pytest.raises(FrictionModelError, match="unknown backend"):
        law.torque(1.0, 1.0, backend="torch")


# ----------------------------------------------------------------------------- shape


@pytest.mark.parametrize("law", LAWS, ids=IDS)
def test_odd_symmetry(law):
    slip, cap, applied = _points(seed=1)
    np.testing.assert_allclose(_numeric(law, -slip, cap, -applied), -_numeric(law, slip, cap, applied), atol=1e-9)
    expr = law.torque(w, c, applied=a, backend=SYMPY)
    mirrored = law.torque(-w, c, applied=-a, backend=SYMPY)
    f, g = (sp.lambdify((w, c, a), e, "numpy") for e in (expr, mirrored))
    np.testing.assert_allclose(g(slip, cap, applied), -f(slip, cap, applied), atol=1e-9)


@pytest.mark.parametrize("law", [Coulomb(), CoulombViscous(), Stribeck()], ids=IDS[:3])
def test_zero_slip_gives_zero_torque(law):
    assert _numeric(law, 0.0, 500.0) == 0.0


def test_coulomb_is_capacity_times_sign():
    slip, cap, _ = _points(seed=2)
    np.testing.assert_array_equal(_numeric(Coulomb(), slip, cap), cap * np.sign(slip))


def test_viscous_saturation_is_continuous_and_clipped():
    law = CoulombViscous(w0=2.0)
    cap = 600.0
    for eps in (1e-3, 1e-6, 1e-9):
        assert abs(_numeric(law, eps, cap)) <= 2 * cap * eps / law.w0 + 1e-12
        assert abs(_numeric(law, -eps, cap)) <= 2 * cap * eps / law.w0 + 1e-12
    slip = np.linspace(-3.0, 3.0, 6001)
    t = _numeric(law, slip, cap)
    assert np.max(np.abs(np.diff(t))) <= 2 * cap / law.w0 * (slip[1] - slip[0]) + 1e-9  # Lipschitz: no jump
    np.testing.assert_allclose(t, cap * np.clip(2 * slip / law.w0, -1, 1), atol=1e-12)
    assert _numeric(law, 1.0, cap) == pytest.approx(cap)  # saturated from w0/2


@pytest.mark.parametrize("law", [Coulomb(), Stribeck()], ids=["coulomb", "stribeck"])
def test_jump_at_zero_slip_by_design(law):
    cap = 500.0
    jump = _numeric(law, 1e-9, cap) - _numeric(law, -1e-9, cap)
    expected = 2 * (cap if isinstance(law, Coulomb) else law.static_capacity(cap))
    assert jump == pytest.approx(expected, rel=1e-6)


def test_stribeck_limits():
    law = Stribeck()
    cap = 600.0
    large = np.array([20.0, 50.0, 300.0]) * law.w_s
    np.testing.assert_allclose(_numeric(law, large, cap), cap + law.K_v * large, rtol=1e-12)
    np.testing.assert_allclose(_numeric(law, -large, cap), -(cap + law.K_v * large), rtol=1e-12)
    small = np.array([1e-9, 1e-6])
    np.testing.assert_allclose(_numeric(law, small, cap), law.static_capacity(cap), rtol=1e-5)

    slip = np.linspace(-200.0, 200.0, 4001)
    assert np.all(np.abs(_numeric(law, slip, cap)) <= law.static_capacity(cap) + law.K_v * np.abs(slip) + 1e-9)
    no_viscous = Stribeck(K_v=0.0)
    assert np.all(np.abs(_numeric(no_viscous, slip, cap)) <= no_viscous.static_capacity(cap) + 1e-9)
    moving = slip[slip != 0.0]
    assert np.all(np.abs(_numeric(no_viscous, moving, cap)) >= cap - 1e-9)  # between T_c and T_s for T_s > T_c


def test_default_wet_clutch_stribeck():
    law = Stribeck()
    assert 1.1 <= law.static_ratio <= 1.2  # static above dynamic by ~15 %
    assert law.static_ratio == pytest.approx(ClutchPack().mu_static / ClutchPack().mu_dynamic)
    assert law.K_v > 0
    # non-negative slope above a small speed (3.5 w_s = 7 rad/s), at full and partial capacity
    slip = np.linspace(3.5 * law.w_s, 500.0, 20001)
    for cap in (T_MAX, 0.3 * T_MAX, 0.0):
        assert np.all(np.diff(_numeric(law, slip, cap)) >= -1e-12)
    slope = sp.diff(law.torque(w, c, backend=SYMPY).subs(sp.sign(w), 1).subs(sp.Abs(w), w), w)
    slope_f = sp.lambdify((w, c), slope, "numpy")
    assert np.min(slope_f(slip, T_MAX)) >= 0.0


# ----------------------------------------------------------------------------- Karnopp


def test_karnopp_stick_branch_saturates_applied_torque():
    law = Karnopp()
    cap = 400.0
    t_s = law.static_capacity(cap)
    slip = np.array([0.0, 0.3 * law.dw, -0.9 * law.dw])
    for applied in (0.0, 123.0, -0.99 * t_s):
        np.testing.assert_allclose(_numeric(law, slip, cap, applied), applied, atol=1e-12)
    np.testing.assert_allclose(_numeric(law, slip, cap, 5 * t_s), t_s)
    np.testing.assert_allclose(_numeric(law, slip, cap, -5 * t_s), -t_s)


def test_karnopp_slip_branch():
    law = Karnopp()
    cap = 400.0
    t_s = law.static_capacity(cap)
    # at the band edge the slip branch starts from the static capacity (plus the viscous term)
    assert _numeric(law, law.dw, cap, 0.0) == pytest.approx(t_s + law.K_v * law.dw)
    assert _numeric(law, -law.dw, cap, 0.0) == pytest.approx(-(t_s + law.K_v * law.dw))
    # the applied torque does not matter while slipping; far out it is Coulomb + viscous
    far = np.array([30.0, 100.0])
    np.testing.assert_allclose(_numeric(law, far, cap, 1e4), cap + law.K_v * far, rtol=1e-12)
    assert _numeric(law, 5.0, cap, 1e4) == _numeric(law, 5.0, cap, -1e4)


def test_karnopp_needs_applied_torque():
    assert Karnopp.needs_applied and not Stribeck.needs_applied
    with pytest.raises(FrictionModelError, match="needs the applied torque"):
        Karnopp().torque(1.0, 100.0)


def test_karnopp_slipping_torque_is_the_slip_branch_and_the_saturated_stick_branch():
    """What a hybrid plant integrates: the law outside the band, +-(T_s + K_v|w|) inside (sticking is a mode)."""
    law = Karnopp()
    cap = 400.0
    t_s = law.static_capacity(cap)
    outside = np.array([law.dw, 1.7, 30.0, -4.0])
    np.testing.assert_allclose(law.slipping_torque(outside, cap), _numeric(law, outside, cap, 0.0), rtol=1e-14)
    inside = np.array([0.2 * law.dw, -0.7 * law.dw])
    expected = np.sign(inside) * (t_s + law.K_v * np.abs(inside))
    np.testing.assert_allclose(law.slipping_torque(inside, cap), expected, rtol=1e-14)
    expr = law.slipping_torque(sp.Symbol("w"), sp.Symbol("c"), backend=SYMPY)
    assert float(expr.subs({"w": -0.2, "c": cap})) == pytest.approx(-(t_s + law.K_v * 0.2))


@pytest.mark.parametrize(("law", "band"), [(Coulomb(), 0.0), (Stribeck(), 0.0), (CoulombViscous(w0=3.0), 1.5),
                                           (Karnopp(dw=0.25), 0.25)], ids=IDS[:4])
def test_stick_band_and_slipping_torque_of_every_law(law, band):
    assert law.stick_band == band
    slip = np.array([-5.0, -0.1, 0.3, 2.0, 50.0])
    if not law.needs_applied:
        np.testing.assert_array_equal(law.slipping_torque(slip, 300.0), law.torque(slip, 300.0))


# ----------------------------------------------------------------------------- capacity


def test_capacity_law_numbers():
    r_e = effective_radius(0.090, 0.070)
    capacity = friction_capacity(6, 8e-3 * 1.6e6, 0.12, r_e)
    assert r_e == pytest.approx(2 / 3 * (0.09**3 - 0.07**3) / (0.09**2 - 0.07**2))
    assert capacity == pytest.approx(741.12, abs=0.01)  # ~740 N m
    assert capacity == pytest.approx(ClutchPack().max_dynamic_torque, rel=1e-12)
    assert dynamic_torque(0.5) == pytest.approx(capacity / 2)
    assert static_torque(1.0) / dynamic_torque(1.0) == pytest.approx(0.14 / 0.12)
    assert static_torque(1.0) == pytest.approx(Stribeck().static_capacity(dynamic_torque(1.0)))
    np.testing.assert_allclose(dynamic_torque(np.array([0.0, 1.0])), [0.0, capacity])
    com = sp.Symbol("com")
    assert sp.simplify(dynamic_torque(com) - com * capacity) == 0
    N, F, mu, r = sp.symbols("N_f F mu r_e", positive=True)
    assert friction_capacity(N, F, mu, r) == N * F * mu * r


@pytest.mark.parametrize("com", [-0.1, 1.2, math.nan, [0.5, 2.0]])
def test_command_outside_unit_interval(com):
    with pytest.raises(FrictionModelError, match="com must lie in"):
        dynamic_torque(com)


def test_for_clutch_takes_the_pack_ratio():
    pack = ClutchPack(mu_dynamic=0.11, mu_static=0.13)
    law = Stribeck().for_clutch(pack)
    assert law.static_ratio == pytest.approx(0.13 / 0.11)
    assert law.static_capacity(dynamic_torque(1.0, pack)) == pytest.approx(static_torque(1.0, pack))


# ----------------------------------------------------------------------------- validation and registry


@pytest.mark.parametrize(
    ("cls", "params", "match"),
    [
        (Stribeck, {"w_s": 0.0}, r"'stribeck', parameter w_s: must be a finite positive"),
        (Stribeck, {"w_s": -2.0}, r"'stribeck', parameter w_s"),
        (Stribeck, {"delta": 0.0}, r"'stribeck', parameter delta"),
        (Stribeck, {"delta": math.inf}, r"'stribeck', parameter delta"),
        (Stribeck, {"K_v": -0.01}, r"'stribeck', parameter K_v: must be a finite non-negative"),
        (Stribeck, {"static_ratio": 0.0}, r"'stribeck', parameter static_ratio"),
        (Stribeck, {"w_s": "fast"}, r"'stribeck', parameter w_s: must be a number"),
        (CoulombViscous, {"w0": 0.0}, r"'viscous', parameter w0"),
        (CoulombViscous, {"w0": math.nan}, r"'viscous', parameter w0"),
        (Coulomb, {"static_ratio": -1.0}, r"'coulomb', parameter static_ratio"),
        (Karnopp, {"dw": 0.0}, r"'karnopp', parameter dw"),
        (Karnopp, {"delta": -2.0}, r"'karnopp', parameter delta"),
        (Karnopp, {"w_s": None}, r"'karnopp', parameter w_s: must be a number"),
    ],
)
def test_bad_parameters(cls, params, match):
    with pytest.raises(FrictionParameterError, match=match) as info:
        cls(**params)
    assert isinstance(info.value, ValueError)
    assert info.value.parameter == next(iter(params))


def test_registry_requires_lists_the_fields():
    assert set(FRICTION_MODELS) == {"coulomb", "viscous", "stribeck", "karnopp"}
    for name, cls in FRICTION_MODELS.items():
        assert cls.name == name
        assert set(cls.requires) == {f.name for f in fields(cls)}
        assert friction_model(name) == cls()


def test_friction_model_builds_with_parameters():
    law = friction_model("stribeck", w_s=3, K_v=0.0)
    assert isinstance(law, Stribeck) and law.w_s == 3.0 and law.K_v == 0.0
    assert law.parameters()["delta"] == 2.0
    assert friction_model("karnopp", use_defaults=False, **Karnopp().parameters()) == Karnopp()
    assert Coulomb().static_ratio == DEFAULT_STATIC_RATIO


@pytest.mark.parametrize(
    ("name", "kwargs", "error", "match"),
    [
        ("dahl", {}, FrictionModelError, r"unknown friction model 'dahl'; known models: coulomb, viscous"),
        ("stribeck", {"mu": 0.1}, FrictionParameterError, r"parameter mu: unknown; .*static_ratio, w_s, delta, K_v"),
        ("viscous", {"w_s": 1.0, "x": 2}, FrictionParameterError, r"parameter w_s, x: unknown"),
        ("stribeck", {"use_defaults": False, "w_s": 1.0}, FrictionParameterError,
         r"'stribeck', parameter static_ratio, delta, K_v: missing; the parameters of 'stribeck' are"),
        ("karnopp", {"dw": None}, FrictionParameterError, r"parameter dw: missing"),
        ("stribeck", {"delta": -1.0}, FrictionParameterError, r"parameter delta: must be"),
    ],
)
def test_friction_model_errors(name, kwargs, error, match):
    with pytest.raises(error, match=match):
        friction_model(name, **kwargs)


@pytest.mark.parametrize("law", LAWS[:4], ids=IDS[:4])
def test_sympy_expression_translates_to_casadi(law):
    ca = pytest.importorskip("casadi")
    sx = pytest.importorskip("codegen.sx")
    W, C, A = (ca.SX.sym(n) for n in "wca")
    f = ca.Function("f", [W, C, A], [sx.to_sx(law.torque(w, c, applied=a, backend=SYMPY), {w: W, c: C, a: A})])
    slip, cap, applied = _points(n=50, seed=3)
    got = np.array([float(f(*x)) for x in zip(slip, cap, applied, strict=True)])
    np.testing.assert_allclose(got, _numeric(law, slip, cap, applied), rtol=1e-12, atol=1e-9)
