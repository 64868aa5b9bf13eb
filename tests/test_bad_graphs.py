"""Bad input is rejected with a typed error and a readable message.

Every case is one row of a table: a callable that builds (and, where needed, assigns
causality to or derives) a bad graph, the error type expected and a pattern the message
must contain.  Then: several problems in one graph are reported together, and every error
type is a :class:`ValueError`.
"""

from __future__ import annotations

import pytest
import sympy as sp

import bondgraph
from bondgraph import (
    GY,
    TF,
    AlgebraicLoopError,
    BondGraphError,
    Builder,
    C,
    CausalityError,
    DerivationError,
    ElementError,
    GraphValidationError,
    I,
    ModeError,
    OneJunction,
    R,
    Se,
    Sf,
    Switched,
    ZeroJunction,
    assign_causality,
)


def mass_on(builder: Builder, junction: str = "v", mass: str = "m") -> Builder:
    """A 1-junction with an inertia and a force source: the valid core of many cases."""
    builder.add(Se("F"), OneJunction(junction), I(mass))
    builder.bond("F", junction)
    builder.bond(junction, mass)
    return builder


def geared(port_in: str = "G.p1", port_out: str = "G.p2", kind=TF, reverse_in: bool = False) -> Builder:
    b = mass_on(Builder("geared"))
    b.add(kind("G"), OneJunction("w"), I("m2"))
    if reverse_in:
        b.bond(port_in, "v")
    else:
        b.bond("v", port_in)
    b.bond(port_out, "w")
    b.bond("w", "m2")
    return b


def _duplicate_names():
    b = mass_on(Builder("dup"))
    b.add(R("m"))
    return b.build()


def _duplicate_bond_names():
    b = mass_on(Builder("dup-bond"))
    b.add(R("d"))
    b.bond("v", "d", name="b1")
    return b.build()


def _unknown_element():
    b = mass_on(Builder("unknown"))
    b.bond("v", "spring")
    return b.build()


def _dangling_one_port():
    b = mass_on(Builder("dangling"))
    b.add(R("d"))
    return b.build()


def _one_port_two_bonds():
    b = mass_on(Builder("two-bonds"))
    b.add(OneJunction("w"), R("d"))
    b.bond("w", "m")
    b.bond("w", "d")
    return b.build()


def _tf_one_bond():
    b = mass_on(Builder("tf-one-bond"))
    b.add(TF("G"))
    b.bond("v", "G.p1")
    return b.build()


def _tf_wrong_direction():
    return geared(reverse_in=True).build()


def _gy_three_bonds():
    b = geared(kind=GY)
    b.add(R("d"))
    b.bond("d", "G.p1")
    return b.build()


def _gy_bad_port():
    return geared(port_in="G.in", kind=GY).build()


def _gy_no_port():
    return geared(port_in="G", kind=GY).build()


def _junction_one_bond():
    b = mass_on(Builder("lonely"))
    b.add(ZeroJunction("z"), R("d"))
    b.bond("z", "d")
    return b.build()


def _junction_named_port():
    b = Builder("junction-port")
    b.add(Se("F"), OneJunction("v"), I("m"))
    b.bond("F", "v.left")
    b.bond("v", "m")
    return b.build()


def _self_bond():
    b = mass_on(Builder("self"))
    b.bond("v", "v")
    return b.build()


def _not_an_element():
    b = mass_on(Builder("not-element"))
    b.add("spring")
    return b.build()


def _unknown_preferred_state():
    return mass_on(Builder("preferred")).prefer_states("spring").build()


def _preferred_state_not_storage():
    b = mass_on(Builder("preferred-R"))
    b.add(R("d"))
    b.bond("v", "d")
    return b.prefer_states("d").build()


def _two_flow_sources():
    b = Builder("two-sf")
    b.add(Sf("A"), Sf("B"), OneJunction("v"), I("m"))
    b.bond("A", "v")
    b.bond("B", "v")
    b.bond("v", "m")
    return b.build().causality()


def _two_effort_sources():
    b = Builder("two-se")
    b.add(Se("A"), Se("B"), ZeroJunction("u"), C("k"))
    b.bond("A", "u")
    b.bond("B", "u")
    b.bond("u", "k")
    return b.build().causality()


def _two_effort_sources_bonded():
    b = Builder("se-se")
    b.add(Se("A"), Se("B"))
    b.bond("A", "B")
    return b.build().causality()


def _flow_source_against_lock():
    b = Builder("driven-lock")
    brake = Switched("brake", {"open": Se("brake", effort=0), "locked": Sf("brake", flow=0)})
    b.add(Sf("drive"), OneJunction("v"), I("m"), brake)
    b.chain("drive", "v", "m")
    b.bond("v", "brake")
    return b.build().causality({"brake": "locked"})


def _flow_sources_through_a_gear():
    b = Builder("sf-tf-sf")
    b.add(Sf("A"), Sf("B"), OneJunction("v"), OneJunction("w"), TF("G"), I("m"), I("m2"))
    b.chain("A", "v", "G.p1")
    b.chain("G.p2", "w", "m2")
    b.bond("v", "m")
    b.bond("B", "w")
    return b.build().causality()


def _only_effort_sources_on_1_junction():
    b = Builder("se-1-se")
    b.add(Se("A"), Se("B"), OneJunction("v"))
    b.chain("A", "v", "B")
    return b.build().causality()


def _effort_sources_on_both_sides_of_a_tf():
    b = Builder("se-tf-se")
    b.add(Se("A"), Se("B"), TF("G"))
    b.bond("A", "G.p1")
    b.bond("G.p2", "B")
    return b.build().causality()


def _effort_and_flow_source_on_a_gy():
    b = Builder("se-gy-sf")
    b.add(Se("A"), Sf("B"), GY("K"))
    b.bond("A", "K.p1")
    b.bond("K.p2", "B")
    return b.build().causality()


def _parallel_bonds_between_0_junctions():
    b = Builder("parallel")
    b.add(Se("F"), OneJunction("a"), I("m"), ZeroJunction("z1"), ZeroJunction("z2"), C("k"), R("d"))
    b.chain("F", "a", "m")
    b.chain("a", "z1")
    b.bond("z1", "z2")
    b.bond("z1", "z2")
    b.chain("z2", "k")
    b.bond("z2", "d")
    return b.build().derive()


def _clutch_graph():
    b = mass_on(Builder("clutch"))
    b.add(Switched("K", {"slipping": Se("K"), "locked": Sf("K", flow=0)}))
    b.bond("v", "K")
    return b.build()


def _unknown_mode():
    return _clutch_graph().derive({"K": "welded"})


def _unknown_switched_element():
    return _clutch_graph().derive({"Q": "locked"})


def _unresolved_switched_element():
    return assign_causality(_clutch_graph())


def _ladder(r2: R):
    b = Builder("ladder")
    b.add(Se("V"), OneJunction("a"), R("r1"), ZeroJunction("n"), r2, OneJunction("m"), R("r3"), C("c"))
    b.chain("V", "a", "r1")
    b.chain("a", "n", "r2")
    b.chain("n", "m", "r3")
    b.bond("m", "c")
    return b.build()


def _nonlinear_algebraic_loop():
    # r1 and r3 in series with r2 across them form a zero-order loop; r2 is a cubic
    return _ladder(R("r2", law="f**3", inverse_law="Abs(e)**(1/3)*sign(e)")).derive()


def _law_missing_for_causality():
    # the source imposes the effort on the R, which only knows e = phi(f)
    b = Builder("law-missing")
    b.add(Se("V"), ZeroJunction("n"), R("r", law="f**3"), C("c"))
    b.chain("V", "n", "r")
    b.bond("n", "c")
    return b.build().derive()


def _bad_state_form():
    return mass_on(Builder("form")).build().derive(states="momentum")


CASES = [
    # (id, action, error type, message pattern)
    ("duplicate-element-name", _duplicate_names, GraphValidationError, r"element name 'm' is used twice"),
    ("duplicate-bond-name", _duplicate_bond_names, GraphValidationError, r"bond name 'b1' is used twice"),
    ("bond-to-unknown-element", _unknown_element, GraphValidationError, r"'spring', which is not an element"),
    ("dangling-one-port", _dangling_one_port, GraphValidationError, r"R 'd': port 'p' is dangling"),
    ("one-port-with-two-bonds", _one_port_two_bonds, GraphValidationError, r"I 'm': port 'p' has 2 bonds"),
    ("tf-with-one-bond", _tf_one_bond, GraphValidationError, r"TF 'G': port 'p2' is dangling"),
    ("tf-wrong-power-direction", _tf_wrong_direction, GraphValidationError, r"must point into the TF"),
    ("gy-with-three-bonds", _gy_three_bonds, GraphValidationError, r"GY 'G': port 'p1' has 2 bonds"),
    ("gy-bad-port-name", _gy_bad_port, GraphValidationError, r"port 'in' of GY 'G', which has ports \['p1', 'p2'\]"),
    ("gy-without-port", _gy_no_port, GraphValidationError, r"GY 'G' without naming a port; use one of"),
    ("junction-with-one-bond", _junction_one_bond, GraphValidationError, r"0-junction 'z' has 1 bond"),
    ("junction-with-port-name", _junction_named_port, GraphValidationError, r"junction has no named ports"),
    ("self-bond", _self_bond, GraphValidationError, r"connects 'v' to itself"),
    ("not-an-element", _not_an_element, GraphValidationError, r"'spring' is not a bond-graph element"),
    ("unknown-preferred-state", _unknown_preferred_state, GraphValidationError, r"preferred state 'spring'"),
    ("preferred-state-not-storage", _preferred_state_not_storage, GraphValidationError, r"not a storage element"),
    ("invalid-element-name", lambda: I("2nd mass"), ElementError, r"name '2nd mass' is not valid"),
    ("element-name-not-text", lambda: R(42), ElementError, r"name 42 is not valid"),
    ("negative-inertia", lambda: I("m", inertia=-1), ElementError, r"inertia of I 'm' must be positive, found -1"),
    ("zero-compliance", lambda: C("k", compliance=0), ElementError, r"compliance of C 'k' must be positive"),
    ("negative-resistance", lambda: R("d", resistance="-2"), ElementError, r"must be positive, found -2"),
    ("zero-tf-ratio", lambda: TF("G", ratio=0), ElementError, r"ratio of TF 'G' is zero"),
    ("resistance-and-law", lambda: R("d", resistance=1, law="f**3"), ElementError, r"either a resistance or a law"),
    ("switched-with-storage", lambda: Switched("K", {"a": I("K")}), ElementError, r"must be an Se, Sf or R"),
    ("switched-bad-default", lambda: Switched("K", {"a": Se("K")}, default="b"), ElementError, r"default mode 'b'"),
    ("two-flow-sources-on-1-junction", _two_flow_sources, CausalityError,
     r"1-junction 'v': its flow is imposed by more than one bond: b1 \(from 'A'\), b2 \(from 'B'\)"),
    ("two-effort-sources-on-0-junction", _two_effort_sources, CausalityError,
     r"0-junction 'u': its effort is imposed by more than one bond: b1 \(from 'A'\), b2 \(from 'B'\)"),
    ("effort-sources-bonded", _two_effort_sources_bonded, CausalityError, r"effort source 'B' cannot impose"),
    ("flow-source-against-lock", _flow_source_against_lock, CausalityError, r"from 'drive'.*from 'brake'"),
    ("flow-sources-through-gear", _flow_sources_through_a_gear, CausalityError, r"'A'.*'B'|'B'.*'A'"),
    ("only-effort-sources-on-1-junction", _only_effort_sources_on_1_junction, CausalityError,
     r"1-junction 'v': no bond imposes its flow"),
    ("effort-sources-on-both-sides-of-tf", _effort_sources_on_both_sides_of_a_tf, CausalityError,
     r"TF 'G': inconsistent causality at its ports.*'A'.*'B'"),
    ("effort-and-flow-source-on-gy", _effort_and_flow_source_on_a_gy, CausalityError,
     r"GY 'K': inconsistent causality.*a GY takes the flow at both ports or the effort at both"),
    ("parallel-bonds-between-0-junctions", _parallel_bonds_between_0_junctions, AlgebraicLoopError,
     r"singular junction structure: the bonds \['b4', 'b5'\] join the junctions \['z1', 'z2'\]"),
    ("unknown-mode", _unknown_mode, ModeError, r"'K' has no mode 'welded' \(modes: \['locked', 'slipping'\]\)"),
    ("unknown-switched-element", _unknown_switched_element, ModeError, r"'Q' is not a switched element"),
    ("unresolved-switched-element", _unresolved_switched_element, CausalityError, r"switched element 'K' has no mode"),
    ("nonlinear-algebraic-loop", _nonlinear_algebraic_loop, AlgebraicLoopError, r"nonlinear algebraic loop.*'r2'"),
    ("law-missing-for-causality", _law_missing_for_causality, DerivationError,
     r"R 'r' is in conductance causality.*inverse law"),
    ("unknown-state-form", _bad_state_form, DerivationError, r"states must be 'flow' or 'energy'"),
]


@pytest.mark.parametrize(("action", "error", "pattern"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_raises_a_typed_readable_error(action, error, pattern):
    with pytest.raises(error, match=pattern) as info:
        action()
    assert isinstance(info.value, ValueError)
    message = str(info.value)
    assert "Traceback" not in message and "NoneType" not in message


def test_the_table_covers_enough_kinds_of_bad_input():
    assert len(CASES) >= 14
    assert {c[2] for c in CASES} >= {GraphValidationError, ElementError, CausalityError, ModeError, AlgebraicLoopError}


def test_all_structural_problems_are_reported_at_once():
    b = Builder("broken")
    b.add(Se("F"), OneJunction("v"), I("m"), I("m"), R("d"), ZeroJunction("z"), TF("G"))
    b.bond("F", "v")
    b.bond("v", "m")
    b.bond("v", "spring")  # unknown element
    b.bond("z", "z")  # self-bond
    b.bond("G.p2", "v")  # TF p1 dangling
    b.prefer_states("nothing")
    with pytest.raises(GraphValidationError) as info:
        b.build()
    problems = info.value.problems
    assert len(problems) == 6, problems
    text = "\n".join(problems)
    for fragment in (
        "element name 'm' is used twice",
        "'spring', which is not an element",
        "connects 'z' to itself",
        "R 'd': port 'p' is dangling",
        "TF 'G': port 'p1' is dangling",
        "preferred state 'nothing'",
    ):
        assert fragment in text
    assert str(info.value).startswith("6 structural problem(s) in 'broken':")
    assert info.value.one_line().count(";") >= 5 and "\n" not in info.value.one_line()


def test_two_independent_causal_conflicts_are_both_reported_once():
    b = Builder("two-conflicts")
    b.add(Sf("A"), Sf("B"), OneJunction("v"), I("m"), Se("P"), Se("Q"), ZeroJunction("u"), C("k"))
    b.chain("A", "v", "m")
    b.bond("B", "v")
    b.chain("P", "u", "k")
    b.bond("Q", "u")
    with pytest.raises(CausalityError) as info:
        b.build().causality()
    problems = info.value.problems
    assert len(problems) == 2, problems
    assert "1-junction 'v'" in problems[0] and "'A'" in problems[0] and "'B'" in problems[0]
    assert "0-junction 'u'" in problems[1] and "'P'" in problems[1] and "'Q'" in problems[1]
    assert str(info.value).startswith("2 causal conflict(s) in 'two-conflicts'")


def test_one_conflict_is_reported_once():
    with pytest.raises(CausalityError) as info:
        _two_flow_sources()
    assert len(info.value.problems) == 1, info.value.problems


def test_a_conflict_does_not_hide_a_valid_part_of_the_graph():
    # the second, valid, branch does not add spurious conflicts
    b = Builder("one-bad-branch")
    b.add(Sf("A"), Sf("B"), OneJunction("v"), I("m"), TF("G"), OneJunction("w"), I("m2"), R("d"), C("k"))
    b.chain("A", "v", "m")
    b.bond("B", "v")
    b.chain("v", "G.p1")
    b.chain("G.p2", "w", "m2")
    b.bond("w", "d")
    b.bond("w", "k")
    with pytest.raises(CausalityError) as info:
        b.build().causality()
    assert len(info.value.problems) == 1, info.value.problems


def test_element_errors_name_the_element_before_any_graph_exists():
    with pytest.raises(ElementError, match="inertia of I 'J_motor'"):
        I("J_motor", inertia=sp.Integer(-3))
    I("J_motor", inertia=sp.Symbol("J", positive=True))  # a symbol is accepted
    TF("G", ratio=-2)  # negative ratios are gear pairs, not errors


@pytest.mark.parametrize(
    "error",
    [
        BondGraphError, ElementError, GraphValidationError, CausalityError, ModeError,
        AlgebraicLoopError, DerivationError, bondgraph.ExpressionError,
    ],
)
def test_every_error_type_is_a_value_error(error):
    assert issubclass(error, BondGraphError)
    assert issubclass(error, ValueError)
