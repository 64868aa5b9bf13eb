"""Causality assignment: inspectable strokes, preferred states, switched elements, scaling."""

from __future__ import annotations

import pytest
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from test_properties import bond_graphs

from bondgraph import (
    GY,
    TF,
    Builder,
    C,
    CausalGraph,
    CausalityError,
    I,
    OneJunction,
    R,
    Se,
    Sf,
    Switched,
    ZeroJunction,
    causality,
)
from bondgraph.library import (
    damped_chain,
    dc_motor_with_gear,
    mass_spring_damper,
    rigid_chain,
    two_inertias_geared,
    two_inertias_shaft,
)

S = sp.Symbol


def check_causal_rules(cg: CausalGraph) -> None:
    """Every element's causal constraint holds on the assigned strokes."""
    g = cg.graph
    assert set(cg.effort_setter) == {b.name for b in g.bonds}
    for b in g.bonds:
        assert cg.effort_setter[b.name] in (b.tail.element, b.head.element)
        receiver = b.head.element if cg.stroke_end(b) == "head" else b.tail.element
        assert receiver != cg.effort_setter[b.name]  # the stroke is at the end that receives the effort
        assert cg.stroke_end(b.name) == cg.stroke_end(b)
    for name, el in g.elements.items():
        bonds = g.bonds_of(name)
        own = sum(cg.sets_effort(name, b) for b in bonds)
        if isinstance(el, ZeroJunction):
            assert own == len(bonds) - 1, f"0-junction {name}: exactly one bond brings the effort"
        elif isinstance(el, OneJunction):
            assert own == 1, f"1-junction {name}: exactly one bond brings the flow"
        elif isinstance(el, TF):
            assert own == 1
        elif isinstance(el, GY):
            assert own in (0, 2)
        elif isinstance(el, Se):
            assert own == 1
        elif isinstance(el, Sf):
            assert own == 0
        elif isinstance(el, I):
            expected = "derivative" if own else "integral"
            assert cg.storage_causality[name] == expected
        elif isinstance(el, C):
            expected = "integral" if own else "derivative"
            assert cg.storage_causality[name] == expected
        elif isinstance(el, R):
            assert cg.resistor_causality[name] == ("resistance" if own else "conductance")
    assert set(cg.states) == {n for n, c in cg.storage_causality.items() if c == "integral"}
    assert set(cg.derivative_storage) == {n for n, c in cg.storage_causality.items() if c == "derivative"}


# --- strokes ---------------------------------------------------------------------------------------
def test_strokes_of_the_mass_spring_damper():
    cg = mass_spring_damper().causality()
    check_causal_rules(cg)
    # F -> v: the source sets the effort, the stroke is at the junction end
    assert cg.effort_setter == {"b1": "F", "b2": "v", "b3": "k", "b4": "d"}
    assert [cg.stroke_end(b) for b in ("b1", "b2", "b3", "b4")] == ["head", "head", "tail", "tail"]
    assert cg.storage_causality == {"m": "integral", "k": "integral"}
    assert cg.resistor_causality == {"d": "resistance"}
    assert cg.states == ("m", "k")
    assert cg.derivative_storage == ()
    text = cg.describe()
    assert "I m: integral" in text and "bond b1: F -> v, effort set by F" in text


@pytest.mark.parametrize(
    "factory", [mass_spring_damper, dc_motor_with_gear, two_inertias_geared, two_inertias_shaft],
)
def test_library_models_obey_the_causal_rules(factory):
    check_causal_rules(factory().causality())


def test_rigid_gear_puts_the_second_inertia_in_derivative_causality():
    cg = two_inertias_geared().causality()
    check_causal_rules(cg)
    assert cg.storage_causality == {"J1": "integral", "J2": "derivative"}
    assert cg.effort_setter["b5"] == "J2"  # the dependent inertia imposes its effort (d/dt of its flow)
    assert cg.stroke_end("b5") == "tail"


@settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(bond_graphs())
def test_random_graphs_obey_the_causal_rules(graph):
    try:
        cg = graph.causality()
    except CausalityError:
        assume(False)
    check_causal_rules(cg)
    assert cg.graph is graph


# --- preferred states ---------------------------------------------------------------------------
def rebuild(graph, *preferred: str):
    b = Builder(graph.name)
    b.add(*graph.elements.values())
    for bond in graph.bonds:
        b.bond(bond.tail, bond.head, name=bond.name)
    return b.prefer_states(*preferred).build()


def test_preferred_states_are_honoured():
    g = dc_motor_with_gear()
    assert g.causality().states == ("La", "Jm")
    other = rebuild(g, "Jl", "La")
    cg = other.causality()
    check_causal_rules(cg)
    assert cg.states == ("La", "Jl")  # in declaration order, as the model's states
    assert cg.derivative_storage == ("Jm",)
    m = other.derive()
    assert m.states == (S("i_a"), S("w_l"))
    assert m.state_elements == cg.states
    n, Jm, Jl = S("n_G"), S("I_Jm"), S("I_Jl")
    assert sp.simplify(m.mass_matrix[1, 1] - (Jl + Jm / n**2)) == 0


def test_a_preferred_state_that_cannot_be_integral_is_not_forced():
    b = Builder("driven")
    b.add(Sf("drive"), OneJunction("v"), I("m"), R("d"))
    b.chain("drive", "v", "m")
    b.bond("v", "d")
    cg = b.prefer_states("m").build().causality()
    assert cg.storage_causality == {"m": "derivative"} and cg.states == ()


def test_preferred_states_come_from_instanced_components():
    comp = rebuild(two_inertias_geared(), "J2")
    b = Builder("outer")
    b.instance(comp, "box")
    g = b.build()
    assert g.preferred_states == ("box.J2",)
    assert g.causality().states == ("box.J2",)


# --- switched elements ------------------------------------------------------------------------------
def clutch_pair():
    b = Builder("clutch-pair")
    b.add(
        Se("T"), OneJunction("w1"), I("J1", state="w1"), ZeroJunction("slip"), OneJunction("w2"),
        I("J2", state="w2"), R("d"),
        Switched("Cl", {"slipping": Se("Cl", effort="tau", signals=["tau"]), "locked": Sf("Cl", flow=0)}),
    )
    b.chain("T", "w1", "J1")
    b.chain("w1", "slip", "w2", "J2")
    b.bond("slip", "Cl", name="clutch")
    b.bond("w2", "d")
    return b.build()


def test_locking_a_clutch_removes_one_state_and_makes_its_torque_a_reaction():
    g = clutch_pair()
    slipping, locked = g.derive({"Cl": "slipping"}), g.derive({"Cl": "locked"})
    assert slipping.n_states == 2 and locked.n_states == 1
    assert slipping.mode == (("Cl", "slipping"),) and locked.mode == (("Cl", "locked"),)
    tau = S("tau")
    assert slipping.effort("Cl") == tau and tau in slipping.inputs
    assert sp.simplify(slipping.flow("Cl") - (S("w1") - S("w2"))) == 0
    # locked: no slip, and the torque is an output of the states and the remaining inputs
    assert locked.flow("Cl") == 0
    assert tau not in locked.inputs
    J1, J2, d, T, w1 = S("I_J1"), S("I_J2"), S("R_d"), S("e_T"), S("w1")
    # J2 dw/dt = tau - d w and (J1 + J2) dw/dt = T - d w  =>  tau = (J2 T + J1 d w) / (J1 + J2)
    assert sp.simplify(locked.effort("Cl") - (J2 * T + J1 * d * w1) / (J1 + J2)) == 0
    cg = g.causality({"Cl": "locked"})
    check_causal_rules(cg)
    assert cg.derivative_storage == ("J2",)
    assert cg.effort_setter["clutch"] == "slip"


def test_default_mode_and_partial_modes():
    g = clutch_pair()
    assert g.mode() == (("Cl", "slipping"),)
    assert g.mode({"Cl": "locked"}) == (("Cl", "locked"),)
    assert g.in_mode() is g.in_mode({"Cl": "slipping"})
    assert isinstance(g.in_mode({"Cl": "locked"}).elements["Cl"], Sf)
    assert g.elements["Cl"].kind == "Switched"  # the graph itself is unchanged


def test_derived_modes_are_cached():
    g = clutch_pair()
    locked = g.derive({"Cl": "locked"})
    assert g.derive({"Cl": "locked"}) is locked
    assert g.derive() is g.derive({"Cl": "slipping"})
    assert g.derive({"Cl": "slipping"}) is not locked
    assert g.derive({"Cl": "locked"}, states="energy") is not locked
    assert g.causality({"Cl": "locked"}) is g.causality({"Cl": "locked"})
    assert locked.causal_graph is g.causality({"Cl": "locked"})


def test_switched_elements_in_many_modes():
    b = Builder("two-clutches")
    b.add(Se("T"), OneJunction("w1"), I("J1"), OneJunction("w2"), I("J2"), OneJunction("w3"), I("J3"))
    b.chain("T", "w1", "J1")
    b.bond("w2", "J2")
    b.bond("w3", "J3")
    for k, (left, right) in enumerate([("w1", "w2"), ("w2", "w3")], start=1):
        b.add(ZeroJunction(f"s{k}"), Switched(f"K{k}", {"open": Se(f"K{k}", effort=0), "locked": Sf(f"K{k}", flow=0)}))
        b.chain(left, f"s{k}", right)
        b.bond(f"s{k}", f"K{k}")
    g = b.build()
    counts = {}
    for m1 in ("open", "locked"):
        for m2 in ("open", "locked"):
            counts[(m1, m2)] = g.derive({"K1": m1, "K2": m2}).n_states
    assert counts == {("open", "open"): 3, ("open", "locked"): 2, ("locked", "open"): 2, ("locked", "locked"): 1}
    both = g.derive({"K1": "locked", "K2": "locked"})
    J1, J2, J3, T = S("I_J1"), S("I_J2"), S("I_J3"), S("e_T")
    assert sp.simplify(both.mass_matrix[0, 0] - (J1 + J2 + J3)) == 0
    assert sp.simplify(both.forcing[0] - T) == 0


# --- scaling of the assignment ------------------------------------------------------------------
@pytest.mark.parametrize("factory", [rigid_chain, damped_chain])
def test_assignment_work_grows_linearly(factory, monkeypatch):
    """Each bond is assigned a bounded number of times and each element visited a bounded number."""
    counts = {"set": 0, "visit": 0}
    original_set = causality._Assigner.set
    original_check = causality._Assigner.check_one_port

    def counting_set(self, *args):
        counts["set"] += 1
        return original_set(self, *args)

    def counting_check(self, *args):
        counts["visit"] += 1
        return original_check(self, *args)

    monkeypatch.setattr(causality._Assigner, "set", counting_set)
    monkeypatch.setattr(causality._Assigner, "check_one_port", counting_check)
    per_bond = []
    for n in (10, 40, 160):
        counts.update(set=0, visit=0)
        g = factory(n)
        cg = causality.assign_causality(g)
        check_causal_rules(cg)
        per_bond.append((counts["set"] / len(g.bonds), counts["visit"] / len(g.bonds)))
    for sets, visits in per_bond:
        assert sets <= 4 and visits <= 8, per_bond
    # no growth with the size: the work per bond of the largest is close to the smallest's
    assert per_bond[-1][0] <= 1.25 * per_bond[0][0] + 0.1, per_bond
    assert per_bond[-1][1] <= 1.25 * per_bond[0][1] + 0.1, per_bond


def test_long_chains_get_the_expected_causality():
    cg = rigid_chain(300).causality()
    assert cg.states == ("J0",)
    assert len(cg.derivative_storage) == 299
    cg = damped_chain(300).causality()
    assert len(cg.states) == 300 and cg.derivative_storage == ()
