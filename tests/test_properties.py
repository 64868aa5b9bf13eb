"""Property tests of the core on randomly generated, causally valid bond graphs.

The strategy builds small trees of 0- and 1-junctions, joined directly or through TF and GY
two-ports (fixed, symbolic or modulated ratios), with I, C, R, Se and Sf one-ports hung on
them; bond directions are random.  Each derived model is then checked against the physics
that holds for *every* bond graph: power conservation at junctions and two-ports, the
constitutive laws along the derived solution, the energy balance, non-negative dissipation,
and agreement of the flow and energy state forms.  The checks are numerical, at random
points (states, inputs, input derivatives, positive parameters), which keeps the file fast.
"""

from __future__ import annotations

import random

import pytest
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from bondgraph import (
    EFFORT,
    FLOW,
    GY,
    TF,
    AlgebraicLoopError,
    Builder,
    C,
    CausalityError,
    DerivationError,
    I,
    OneJunction,
    R,
    Se,
    Sf,
    ZeroJunction,
)
from bondgraph.elements import Junction

POSITIVE = [sp.Rational(1, 2), sp.Integer(1), sp.Integer(2), sp.Integer(3)]
RATIOS = [sp.Integer(-2), sp.Rational(1, 2), sp.Integer(3)]
PLACEHOLDER_PREFIXES = ("e[", "f[", "D[")

# the loaded profile (tests/conftest.py) sets max_examples and deadline; each example is a derivation
SETTINGS = settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@st.composite
def bond_graphs(draw, max_junctions: int = 4, nonlinear: bool = False, loops: bool = False):
    """A random tree of junctions with one-ports; every junction has at least two bonds.

    Some storage elements are declared preferred states.  With ``nonlinear``, resistors may
    be the passive cubic ``e = c f**3`` (with its inverse law, so either causality works).
    With ``loops``, one or two extra links (direct, TF or GY) close loops between junctions.
    """
    b = Builder("random")
    n_junctions = draw(st.integers(1, max_junctions))
    junctions = []
    for k in range(n_junctions):
        kind = draw(st.sampled_from([ZeroJunction, OneJunction]))
        junctions.append(f"j{k}")
        b.add(kind(f"j{k}"))
    degree = dict.fromkeys(junctions, 0)
    counter = iter(range(1, 1000))

    def bond_either_way(x: str, y: str) -> None:
        if draw(st.booleans()):
            b.bond(x, y)
        else:
            b.bond(y, x)

    for k in range(1, n_junctions):
        parent, child = junctions[draw(st.integers(0, k - 1))], junctions[k]
        link = draw(st.sampled_from(["direct", "TF", "GY"]))
        if link == "direct":
            bond_either_way(parent, child)
        else:
            name = f"{'T' if link == 'TF' else 'G'}{next(counter)}"
            ratio = draw(st.one_of(st.none(), st.sampled_from(RATIOS), st.just("modulated")))
            signals: tuple[str, ...] = ()
            if ratio == "modulated":
                ratio, signals = f"u_{name}", (f"u_{name}",)
            b.add((TF if link == "TF" else GY)(name, ratio=ratio, signals=signals))
            first, second = (parent, child) if draw(st.booleans()) else (child, parent)
            b.bond(first, f"{name}.p1")
            b.bond(f"{name}.p2", second)
        degree[parent] += 1
        degree[child] += 1
    if loops and n_junctions >= 2:
        for _ in range(draw(st.integers(1, 2))):
            first = draw(st.sampled_from(junctions))
            second = draw(st.sampled_from([j for j in junctions if j != first]))
            link = draw(st.sampled_from(["direct", "TF", "GY"]))
            if link == "direct":
                b.bond(first, second)
            else:
                name = f"{'T' if link == 'TF' else 'G'}{next(counter)}"
                b.add((TF if link == "TF" else GY)(name, ratio=draw(st.one_of(st.none(), st.sampled_from(RATIOS)))))
                b.bond(first, f"{name}.p1")
                b.bond(f"{name}.p2", second)
            degree[first] += 1
            degree[second] += 1

    storage: list[str] = []

    def one_port(junction: str, kind: str) -> None:
        name = f"{kind}{next(counter)}"
        param = draw(st.one_of(st.none(), st.sampled_from(POSITIVE)))
        if kind == "R" and nonlinear and draw(st.booleans()):
            c = param if param is not None else sp.Symbol(f"c_{name}")
            law = c * FLOW**3
            inverse = sp.sign(EFFORT) * (sp.Abs(EFFORT) / c) ** sp.Rational(1, 3)
            b.add(R(name, law=law, inverse_law=inverse))
            bond_either_way(junction, name)
            degree[junction] += 1
            return
        if kind in ("I", "C"):
            storage.append(name)
        el = {
            "I": lambda: I(name, inertia=param),
            "C": lambda: C(name, compliance=param),
            "R": lambda: R(name, resistance=param),
            "Se": lambda: Se(name),
            "Sf": lambda: Sf(name),
        }[kind]()
        b.add(el)
        bond_either_way(junction, name)
        degree[junction] += 1

    for j in junctions:
        for _ in range(draw(st.integers(0, 2))):
            one_port(j, draw(st.sampled_from(["I", "I", "C", "R", "R", "Se", "Sf"])))
        while degree[j] < 2:
            one_port(j, draw(st.sampled_from(["I", "C", "R"])))
    b.prefer_states(*(n for n in storage if draw(st.integers(0, 3)) == 0))
    return b.build()


def derived(graph, **kw):
    """The flow-form model, or an ``assume`` failure for causally invalid graphs."""
    try:
        graph.causality()
    except CausalityError:
        assume(False)
    return graph.derive(**kw)


def point(model, rng: random.Random) -> dict:
    """Random values: states and inputs in +-[0.5, 2], parameters in [0.5, 3].

    The values come from a generator seeded by ``rng``: hypothesis' own random tends to the
    ends of the ranges, where a loop's determinant (e.g. ``4 n1 n2 - 1``) can vanish.
    """
    rng = random.Random(rng.getrandbits(64))
    vals = {}
    for s in (*model.states, *model.inputs):
        vals[s] = sp.Float(rng.choice([-1, 1]) * rng.uniform(0.5, 2.0))
    for p in model.parameters:
        vals[p] = sp.Float(rng.uniform(0.5, 3.0))
    return vals


def num(expr: sp.Expr, vals: dict) -> float:
    value = sp.sympify(expr).xreplace(vals).evalf()
    assert not value.free_symbols, f"unresolved symbols {value.free_symbols} in {expr}"
    return float(value)


def assert_sums_to_zero(terms: list[float], what: str) -> None:
    scale = 1.0 + sum(abs(t) for t in terms)
    assert abs(sum(terms)) <= 1e-8 * scale, f"{what}: {terms} sums to {sum(terms)}"


def assert_close(a: float, b: float, what: str) -> None:
    assert abs(a - b) <= 1e-8 * (1.0 + abs(a) + abs(b)), f"{what}: {a} != {b}"


def _placeholders(expr: sp.Expr) -> set[str]:
    return {s.name for s in sp.sympify(expr).free_symbols if s.name.startswith(PLACEHOLDER_PREFIXES)}


# --- the strategy itself --------------------------------------------------------------------
@SETTINGS
@given(bond_graphs())
def test_generated_graphs_are_small_and_valid(graph):
    assert len(graph.elements) <= 15
    for name, el in graph.elements.items():
        n = len(graph.bonds_of(name))
        assert n >= 2 if isinstance(el, Junction) else n == len(el.ports)


# --- (a) power conservation -------------------------------------------------------------------
@SETTINGS
@given(bond_graphs(), st.randoms(use_true_random=False))
def test_power_is_conserved_at_junctions_and_two_ports(graph, rng):
    model = derived(graph)
    vals = point(model, rng)
    e = {b.name: num(model.bond_effort(b.name), vals) for b in graph.bonds}
    f = {b.name: num(model.bond_flow(b.name), vals) for b in graph.bonds}
    for name, el in graph.elements.items():
        bonds = graph.bonds_of(name)
        if isinstance(el, Junction):
            # power into the junction, signed by the half-arrows, sums to zero
            signed = [(1 if b.head.element == name else -1) * e[b.name] * f[b.name] for b in bonds]
            assert_sums_to_zero(signed, f"power at {el.kind}-junction {name}")
            common = e if isinstance(el, ZeroJunction) else f
            for b in bonds[1:]:
                assert_close(common[b.name], common[bonds[0].name], f"common variable of junction {name}")
        elif isinstance(el, (TF, GY)):
            b1, b2 = graph.bond_at(name, "p1"), graph.bond_at(name, "p2")
            assert_close(e[b1.name] * f[b1.name], e[b2.name] * f[b2.name], f"power through {el.kind} {name}")
            n = num(el.parameter, vals)
            if isinstance(el, TF):  # f2 = n f1, e1 = n e2
                assert_close(f[b2.name], n * f[b1.name], f"flow law of TF {name}")
                assert_close(e[b1.name], n * e[b2.name], f"effort law of TF {name}")
            else:  # e1 = r f2, e2 = r f1
                assert_close(e[b1.name], n * f[b2.name], f"law of GY {name} at p1")
                assert_close(e[b2.name], n * f[b1.name], f"law of GY {name} at p2")


# --- constitutive laws along the derived equations ----------------------------------------------
@SETTINGS
@given(bond_graphs(), st.randoms(use_true_random=False))
def test_one_port_laws_hold_along_the_solution(graph, rng):
    model = derived(graph)
    vals = point(model, rng)
    for name, el in graph.elements.items():
        if isinstance(el, I):  # e = I d/dt f
            lhs = num(model.effort(name), vals)
            rhs = num(el.parameter * model.time_derivative(model.flow(name)), vals)
        elif isinstance(el, C):  # f = C d/dt e
            lhs = num(model.flow(name), vals)
            rhs = num(el.parameter * model.time_derivative(model.effort(name)), vals)
        elif isinstance(el, R):  # e = R f
            lhs = num(model.effort(name), vals)
            rhs = num(el.parameter * model.flow(name), vals)
        elif isinstance(el, Se):
            lhs, rhs = num(model.effort(name), vals), num(el.value, vals)
        elif isinstance(el, Sf):  # the imposed flow is the flow of its bond (oriented by the half-arrow)
            b = graph.bonds_of(name)[0]
            lhs, rhs = num(model.bond_flow(b.name), vals), num(el.value, vals)
        else:
            continue
        assert_close(lhs, rhs, f"law of {el.kind} {name}")


# --- (b) dissipation ----------------------------------------------------------------------------
@SETTINGS
@given(bond_graphs(), st.randoms(use_true_random=False))
def test_linear_positive_resistors_dissipate(graph, rng):
    model = derived(graph)
    assume(any(isinstance(el, R) for el in graph.elements.values()))
    for _ in range(3):
        vals = point(model, rng)
        for el in graph.of_kind(R):
            assert num(model.power(el.name), vals) >= -1e-12, f"R {el.name} generates power"
        assert num(model.dissipation(), vals) >= -1e-12


# --- (c) energy balance -------------------------------------------------------------------------
@SETTINGS
@given(bond_graphs(), st.randoms(use_true_random=False))
def test_energy_balance_dE_dt_equals_source_power_minus_dissipation(graph, rng):
    model = derived(graph)
    balance = model.time_derivative(model.stored_energy()) - (model.source_power() - model.dissipation())
    vals = point(model, rng)
    scale = 1.0 + abs(num(model.source_power(), vals)) + abs(num(model.dissipation(), vals))
    assert abs(num(balance, vals)) <= 1e-8 * scale


# --- placeholders -------------------------------------------------------------------------------
@SETTINGS
@given(bond_graphs())
def test_no_bond_variable_placeholder_survives(graph):
    model = derived(graph)
    assert set(model.implicit_outputs) == {(k, b.name) for b in graph.bonds for k in ("e", "f")}
    for key, expr in model.implicit_outputs.items():
        assert not _placeholders(expr), f"{key} = {expr}"
    for entry in (*model.mass_matrix, *model.forcing, *model.rhs):
        assert not _placeholders(entry), entry
    allowed = set(model.states) | set(model.inputs) | set(model.parameters) | set(model.state_derivatives)
    for expr in (*model.implicit_outputs.values(), *model.mass_matrix, *model.forcing):
        assert sp.sympify(expr).free_symbols <= allowed


def test_placeholder_check_detects_an_unresolved_bond_variable():
    # the check above must be able to fail: the local equations do contain placeholders
    assert _placeholders(sp.Symbol("e[b1]") + sp.Symbol("x")) == {"e[b1]"}
    assert _placeholders(sp.Symbol("D[f[b2]]")) == {"D[f[b2]]"}
    assert not _placeholders(sp.Symbol("e_F") * sp.Symbol("f_b"))


# --- state forms --------------------------------------------------------------------------------
@SETTINGS
@given(bond_graphs(), st.randoms(use_true_random=False))
def test_energy_form_agrees_with_flow_form(graph, rng):
    flow = derived(graph, states="flow")
    energy = graph.derive(states="energy")
    assert flow.state_elements == energy.state_elements
    vals = point(flow, rng)
    evals = {s: v for s, v in vals.items() if s not in flow.states}
    for x, p, name in zip(flow.states, energy.states, flow.state_elements, strict=True):
        el = graph.elements[name]
        evals[p] = vals[x] * num(el.parameter, vals) if isinstance(el, I) else vals[x]  # p = I w
    for b in graph.bonds:
        assert_close(num(flow.bond_effort(b.name), vals), num(energy.bond_effort(b.name), evals), f"e[{b.name}]")
        assert_close(num(flow.bond_flow(b.name), vals), num(energy.bond_flow(b.name), evals), f"f[{b.name}]")
    for x, p, name, rf, re in zip(flow.states, energy.states, flow.state_elements, flow.rhs, energy.rhs, strict=True):
        el = graph.elements[name]
        factor = num(el.parameter, vals) if isinstance(el, I) else 1.0
        assert_close(factor * num(rf, vals), num(re, evals), f"d/dt of {x} vs {p}")


@SETTINGS
@given(bond_graphs())
def test_state_count_is_the_number_of_integral_storage_elements(graph):
    model = derived(graph)
    cg = graph.causality()
    storage = [n for n, el in graph.elements.items() if isinstance(el, (I, C))]
    assert set(cg.storage_causality) == set(storage)
    assert model.state_elements == cg.states
    assert model.n_states == sum(c == "integral" for c in cg.storage_causality.values())
    assert model.mass_matrix.shape == (model.n_states, model.n_states)


@pytest.mark.parametrize("seed", range(3))
def test_energy_balance_on_a_flow_driven_inertia(seed):
    """Regression: the stored energy depends on the input here, dE/dt needs its derivative."""
    b = Builder("driven")
    b.add(Sf("V"), OneJunction("v"), I("m"), R("d"))
    b.chain("V", "v", "m")
    b.bond("v", "d")
    model = b.build().derive()
    assert model.n_states == 0 and model.input_derivatives
    balance = model.time_derivative(model.stored_energy()) - (model.source_power() - model.dissipation())
    assert sp.simplify(balance) == 0
    rng = random.Random(seed)
    vals = point(model, rng)
    assert abs(num(balance, vals)) < 1e-12


# --- nonlinear resistors ---------------------------------------------------------------------------
@SETTINGS
@given(bond_graphs(nonlinear=True), st.randoms(use_true_random=False))
def test_nonlinear_resistors_keep_the_energy_balance(graph, rng):
    try:
        model = derived(graph)
    except (AlgebraicLoopError, DerivationError) as exc:
        # documented limitations: a nonlinear law inside a zero-order loop, or fed by an
        # acceleration of storage in derivative causality
        assert "nonlinear" in str(exc)
        assume(False)
    vals = point(model, rng)
    for el in graph.of_kind(R):
        assert num(model.power(el.name), vals) >= -1e-12, f"R {el.name} generates power"
        law = el.effort_law() if el.effort_law() is not None else None
        if law is not None:
            assert_close(num(model.effort(el.name), vals), num(law.xreplace({FLOW: model.flow(el.name)}), vals),
                         f"law of R {el.name}")
    balance = model.time_derivative(model.stored_energy()) - (model.source_power() - model.dissipation())
    scale = 1.0 + abs(num(model.source_power(), vals)) + abs(num(model.dissipation(), vals))
    assert abs(num(balance, vals)) <= 1e-8 * scale


# --- junction structures with loops ------------------------------------------------------------
@SETTINGS
@given(bond_graphs(loops=True), st.randoms(use_true_random=False))
def test_graphs_with_loops_conserve_power_and_energy(graph, rng):
    """Loops through junctions are solved, or reported as singular; never left unresolved."""
    try:
        model = derived(graph)
    except AlgebraicLoopError as exc:
        assert "singular" in str(exc) or "higher-index" in str(exc), exc
        assume(False)
    except DerivationError as exc:
        assert "higher-index" in str(exc), exc
        assume(False)
    for expr in (*model.implicit_outputs.values(), *model.mass_matrix, *model.forcing):
        assert not _placeholders(expr)
    vals = point(model, rng)
    e = {b.name: num(model.bond_effort(b.name), vals) for b in graph.bonds}
    f = {b.name: num(model.bond_flow(b.name), vals) for b in graph.bonds}
    for name, el in graph.elements.items():
        if isinstance(el, Junction):
            bonds = graph.bonds_of(name)
            signed = [(1 if b.head.element == name else -1) * e[b.name] * f[b.name] for b in bonds]
            assert_sums_to_zero(signed, f"power at {el.kind}-junction {name}")
    balance = model.time_derivative(model.stored_energy()) - (model.source_power() - model.dissipation())
    scale = 1.0 + abs(num(model.source_power(), vals)) + abs(num(model.dissipation(), vals))
    assert abs(num(balance, vals)) <= 1e-8 * scale

