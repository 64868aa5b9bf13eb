"""Component instances get their own states; members are read by name (issue 12 item 8, issue 17 item 6).

* two storage elements with one state symbol (two instances of one component with explicit
  state names) are a :class:`GraphValidationError` naming both elements and the symbol,
  reported with every other problem; distinct member names derive distinct states;
* ``Model.flow`` of a 1-junction is its common flow (a massless member's speed, checked
  against Willis' relation derived by hand), ``Model.effort`` of a 0-junction its common
  effort; the other combinations are errors that point to ``bond_flow``/``bond_effort``.
"""

from __future__ import annotations

import pytest
import sympy as sp

from bondgraph import C, DerivationError, GraphValidationError, I, OneJunction, Se
from bondgraph.graph import Builder
from bondgraph.library import two_inertias_shaft
from gearbox_models.planetary import simple_planetary

h = sp.Symbol("h")


def _two_sets(front: dict | None = None, rear: dict | None = None) -> Builder:
    """Two planetary sets whose suns are driven by two torques and whose rings are joined."""
    b = Builder("two-sets")
    f = b.instance(simple_planetary(h, members=front), "front")
    r = b.instance(simple_planetary(h, members=rear), "rear")
    b.add(Se("T_f", effort="tau_f", signals=["tau_f"]), Se("T_r", effort="tau_r", signals=["tau_r"]))
    b.bond("T_f", f["sun"])
    b.bond("T_r", r["sun"])
    return b


def test_two_instances_with_the_same_state_names_are_an_error_naming_both():
    with pytest.raises(GraphValidationError) as info:
        _two_sets().build()
    text = str(info.value)
    assert "'front.I_S' and 'rear.I_S'" in text
    assert "state symbol 'w_S'" in text
    assert "member names" in text
    assert len([p for p in info.value.problems if "same state symbol" in p]) == 3  # S, R and C


def test_a_state_clash_is_reported_with_the_other_problems():
    b = _two_sets()
    b.add(OneJunction("loose"))
    with pytest.raises(GraphValidationError, match=r"(?s)junction 'loose' has 0 bond.*same state symbol 'w_S'"):
        b.build()


def test_a_state_clash_between_an_inertia_and_a_compliance_is_an_error():
    b = Builder("clash")
    b.add(Se("F"), OneJunction("v"), I("m", state="x"), C("k", state="x"))
    b.chain("F", "v", "m")
    b.bond("v", "k")
    with pytest.raises(GraphValidationError, match=r"'m' and 'k' have the same state symbol 'x'"):
        b.build()


def test_a_shared_parameter_is_allowed():
    """Two members with the same inertia symbol (the same value) is a modelling choice, not a clash."""
    b = Builder("shared")
    b.add(Se("F"), OneJunction("v1"), I("m1", inertia="J", state="w1"), OneJunction("v2"),
          I("m2", inertia="J", state="w2"), Se("G"))
    b.chain("F", "v1", "m1")
    b.chain("G", "v2", "m2")
    model = b.build().derive()
    assert model.states == (sp.Symbol("w1"), sp.Symbol("w2"))
    assert model.parameters == (sp.Symbol("J"),)


def test_distinct_member_names_derive_distinct_states():
    front = {"sun": "S1", "ring": "R1", "carrier": "C1"}
    rear = {"sun": "S2", "ring": "R2", "carrier": "C2"}
    model = _two_sets(front, rear).build().derive()
    names = [s.name for s in model.states]
    assert len(names) == len(set(names)) == 4  # two DOF per free set
    assert {n[-1] for n in names} == {"1", "2"}  # states of both sets
    assert {s.name for s in model.parameters} >= {"I_S1", "I_S2", "I_R1", "I_R2", "I_C1", "I_C2"}


# --- members' speeds by name ------------------------------------------------------------------
def _massless(member: str):
    """A planetary set in which ``member`` has no inertia, every member driven by a torque."""
    inertias = {m: sp.Symbol(f"I_{m}") for m in ("S", "R", "C") if m != member}
    b = Builder("massless")
    ports = b.instance(simple_planetary(h, inertias=inertias), "set")
    for port in ("sun", "ring", "carrier"):
        b.add(Se(f"T_{port}", effort=f"tau_{port}", signals=[f"tau_{port}"]))
        b.bond(f"T_{port}", ports[port])
    return b.build().derive()


@pytest.mark.parametrize(
    ("member", "willis"),
    [
        # w_C = (w_S + h w_R)/(1 + h), solved by hand for the member without inertia
        ("C", lambda s, r, c: (s + h * r) / (1 + h)),
        ("S", lambda s, r, c: (1 + h) * c - h * r),
        ("R", lambda s, r, c: ((1 + h) * c - s) / h),
    ],
)
def test_the_speed_of_a_massless_member_is_its_willis_speed(member, willis):
    model = _massless(member)
    speed = {m: (model.flow(f"set.I_{m}") if m != member else None) for m in ("S", "R", "C")}
    expected = willis(speed["S"], speed["R"], speed["C"])
    got = model.flow(f"set.{member}")
    assert sp.simplify(got - expected) == 0


def test_the_flow_of_a_member_with_inertia_is_the_flow_into_its_inertia():
    model = _massless("C")
    for m in ("S", "R"):
        assert sp.simplify(model.flow(f"set.{m}") - model.flow(f"set.I_{m}")) == 0
        assert model.flow(f"set.I_{m}") == sp.Symbol(f"w_{m}")


def test_the_common_flow_has_the_same_sign_whatever_the_bond_directions():
    """A 1-junction fed by a source (bond into it) and feeding an inertia: flow = the inertia's speed."""
    b = Builder("dir")
    b.add(Se("F"), OneJunction("v"), I("m", state="w"), OneJunction("u"), I("n", state="z"))
    b.chain("F", "v", "m")
    b.bond("u", "v")  # a second junction bonded *into* v (power from u to v)
    b.bond("u", "n")
    model = b.build().derive()
    assert sp.simplify(model.flow("v") - model.flow("m")) == 0
    assert sp.simplify(model.flow("u") - model.flow("n")) == 0
    assert sp.simplify(model.flow("u") - model.flow("v")) == 0  # u and v joined by a bond share its flow


def test_the_effort_of_a_zero_junction_is_its_common_effort():
    """The shaft torque: spring theta/C_k plus damper R_d times the twist rate w1 - w2 (by hand)."""
    model = two_inertias_shaft().derive()
    theta, ck, rd, w1, w2 = sp.symbols("theta C_k R_d w1 w2")
    assert sp.simplify(model.effort("tw") - (theta / ck + rd * (w1 - w2))) == 0
    assert sp.simplify(model.effort("tw") - model.effort("k") - model.effort("d")) == 0


@pytest.mark.parametrize(
    ("call", "element", "pattern"),
    [
        ("flow", "tw", r"0 'tw' has no single flow \(a 0-junction has one common effort.*bond_flow\(bond\)"),
        ("effort", "w1", r"1 'w1' has no single effort \(a 1-junction has one common flow.*bond_effort\(bond\)"),
    ],
)
def test_a_variable_a_junction_does_not_have_is_an_error(call, element, pattern):
    model = two_inertias_shaft().derive()
    with pytest.raises(DerivationError, match=pattern):
        getattr(model, call)(element)


def test_a_two_port_has_no_single_flow():
    model = _massless("C")
    tf = next(n for n, e in model.graph.elements.items() if e.kind == "TF")
    with pytest.raises(DerivationError, match=r"TF .* has no single flow .*different flow at each of its ports"):
        model.flow(tf)


def test_an_unknown_element_is_a_key_error_listing_the_elements():
    model = two_inertias_shaft().derive()
    with pytest.raises(KeyError, match=r"no element 'nope'; elements are \['T'"):
        model.flow("nope")
