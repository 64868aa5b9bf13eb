"""Gearboxes as values: the ZF 8HP70 derived to its published ratios, the synthesised shift tables,
the kinematic route against the bond-graph route on every lock combination, and bad gearboxes."""

import itertools
import math

import pytest
import sympy as sp

from gearbox_models.gearbox import (
    Gearbox,
    GearboxError,
    brake,
    clutch,
    double_pinion_set,
    ravigneaux_set,
    simple_set,
    table_pairs,
)
from gearbox_models.gearboxes import UnknownGearboxError, as_gearbox, load_gearbox
from gearbox_models.kinematics import kinematic_mode, rigid_with_input
from gearbox_models.modes import GEAR, analyse_mode
from gearbox_models.parameters import DEFAULT_GEARBOX
from gearbox_models.seven_speed import SHIFT_TABLE, seven_speed_gearbox
from gearbox_models.shift_table import analyse_gear, shift_elements_of_shift
from gearbox_models.synthesis import synthesise_table
from gearbox_models.zf_8hp70 import PRODUCTION_TABLE, zf_8hp70

# Published ratios of the 8HP70 (first series): expectations only, never inputs.
PUBLISHED_8HP = {"1": 4.696, "2": 3.130, "3": 2.104, "4": 1.667, "5": 1.285, "6": 1.000, "7": 0.839, "8": 0.667,
                 "R": -3.297}


@pytest.fixture(scope="module")
def hp8():
    return zf_8hp70()


def _significant(x: float, digits: int = 4) -> float:
    return float(f"{x:.{digits}g}")


@pytest.mark.parametrize("gear", list(PUBLISHED_8HP))
def test_8hp_ratios_come_out_of_the_derivation(hp8, gear):
    ratio = float(analyse_gear(gear, hp8).ratio)
    assert round(ratio, 3) == PUBLISHED_8HP[gear]  # to the digits published (4 significant, 3 below 1)
    assert _significant(ratio, 3) == _significant(PUBLISHED_8HP[gear], 3)


def test_8hp_degrees_of_freedom(hp8):
    assert analyse_mode((), hp8).dof == 4
    for gear in hp8.table:
        assert analyse_mode(hp8.table[gear], hp8).dof == 1, gear


def test_8hp_synthesised_table_is_the_production_table():
    proposal = synthesise_table(zf_8hp70(with_table=False))
    assert proposal.dof == 4
    assert proposal.table == {g: frozenset(els) for g, els in PRODUCTION_TABLE.items()}
    assert proposal.neutral == ("A", "B")
    assert [s[:2] for s in proposal.single_swap_shifts] == list(itertools.pairwise("12345678"))
    assert proposal.spread == pytest.approx(4.696 / 0.667, rel=2e-3)
    kinds = {c.kind for c in proposal.combinations}
    assert len(proposal.combinations) == math.comb(5, 3) and kinds == {"gear", "input locked"}


def test_7_speed_synthesised_table_contains_the_thesis_table():
    proposal = synthesise_table(seven_speed_gearbox())
    assert proposal.table == SHIFT_TABLE  # 3rd: Cl2+Cl3 chosen over Cl2+Cl4 by the smaller element load
    third = next(g for g in proposal.gears if g.gear == "3")
    assert set(third.alternatives) == {("Cl2", "Cl4"), ("Cl3", "Cl4")}
    assert proposal.neutral == ("Br2",)


def test_synthesis_needs_numbers():
    with pytest.raises(GearboxError, match="needs numeric ratios"):
        synthesise_table(seven_speed_gearbox(None))


@pytest.mark.parametrize("factory", [seven_speed_gearbox, zf_8hp70], ids=["seven-speed", "zf-8hp70"])
def test_kinematic_route_agrees_with_the_bond_graph_on_every_combination(factory):
    """Independent routes: the bond-graph derivation and the bare speed constraints classify alike."""
    gb = factory()
    for k in range(len(gb.elements) + 1):
        for locked in itertools.combinations(gb.element_names, k):
            mode, km = analyse_mode(locked, gb), kinematic_mode(gb, locked)
            assert mode.kind == km.kind, (locked, mode.reason, km.reason)
            if mode.kind == GEAR:
                assert float(mode.ratio) == pytest.approx(km.ratio, rel=1e-12), locked
            elif mode.model is not None:
                assert mode.dof == km.dof, locked


def test_member_speeds_by_name(hp8):
    """A member's speed by name (its junction), against the Willis relation of its set."""
    model = hp8.derive(hp8.table["5"])
    w = {m: model.flow(hp8.member_junction(m)) for m in hp8.members}
    h4 = sp.Rational(85, 23)
    assert sp.simplify((1 + h4) * w["C4"] - w["S4"] - h4 * w["R4"]) == 0
    assert sp.simplify(w["C1"] - w["R4"]) == 0  # joined
    assert sp.simplify(w["R1"]) == 0  # brake B holds R1 in 5th


def test_input_side_members():
    assert rigid_with_input(seven_speed_gearbox()) == pytest.approx({"R3": 1.0, "C3": 1.4074 / 2.4074})
    assert rigid_with_input(zf_8hp70()) == {"C2": 1.0}


def test_library_and_conversions():
    assert load_gearbox() == seven_speed_gearbox(DEFAULT_GEARBOX) == as_gearbox(DEFAULT_GEARBOX)
    assert load_gearbox("zf-8hp70") is load_gearbox("zf-8hp70")
    with pytest.raises(UnknownGearboxError, match="unknown gearbox 'zf-9hp'"):
        load_gearbox("zf-9hp")
    assert shift_elements_of_shift("1", "2", zf_8hp70()) == ("C", "E", frozenset({"A", "B"}))
    with pytest.raises(ValueError, match="unknown gear '9' of zf-8hp70"):
        shift_elements_of_shift("8", "9", zf_8hp70())


def test_double_pinion_set_willis():
    """A double-pinion set: w_s - w_c = h (w_r - w_c), derived from its bond graph."""
    h = sp.Rational(5, 2)
    gb = Gearbox("dp", (double_pinion_set("p", sun="S", ring="R", carrier="C", h=h),),
                 (brake("B", "C"), clutch("K", "S", "C")), input="S", output="R")
    model = gb.derive({"B"})
    w_s, w_r = (model.flow(gb.member_junction(m)) for m in ("S", "R"))
    assert sp.simplify(w_s - h * w_r) == 0  # carrier held: the ring turns with the sun, reduced by h
    assert float(analyse_mode({"B"}, gb).ratio) == pytest.approx(2.5)
    assert float(analyse_mode({"K"}, gb).ratio) == pytest.approx(1.0)


# ----------------------------------------------------------------------------- bad gearboxes
def _simple_box(**changes):
    fields = dict(
        name="box",
        sets=(simple_set("front", sun="S1", ring="R1", carrier="C1", teeth={"sun": 30, "ring": 72}),
              simple_set("rear", sun="S2", ring="R2", carrier="C2", teeth={"sun": 30, "ring": 72})),
        elements=(brake("B1", "S1"), brake("B2", "C2"), clutch("K", "R1", "S1")),
        input="R1", output="C1", joins=(("S1", "S2"), ("C1", "R2")),
    )
    fields.update(changes)
    return Gearbox(**fields)


def test_the_simple_box_is_valid():
    gb = _simple_box()
    assert [g.ratio for g in synthesise_table(gb).gears] == pytest.approx([58 / 24, 34 / 24, 1.0])


BAD_GEARBOXES = [
    (lambda: Gearbox("x", (simple_set("s", sun="S", ring="R", carrier="C", h=-2.0),), (brake("B", "C"),),
                     input="S", output="R"), "set 's': ratio h must be a positive finite number"),
    (lambda: simple_set("s", sun="S", ring="R", carrier="C", h=float("nan")), "must be a finite number"),
    (lambda: simple_set("s", sun="S", ring="R", carrier="C", h=float("inf")), "must be a finite number"),
    (lambda: _simple_box(sets=(simple_set("front", sun="S1", ring="R1", carrier="C1", h=0.8),
                               simple_set("rear", sun="S2", ring="R2", carrier="C2", h=2.4))),
     "set 'front': h = z_ring/z_sun must exceed 1"),
    (lambda: Gearbox("rav", (ravigneaux_set("r", sun1="S1", sun2="S2", carrier="C", ring="R",
                                            teeth={"sun1": 40, "sun2": 30, "ring": 40}),),
                     (brake("B", "S2"),), input="S1", output="R"), "the teeth cannot mesh"),
    (lambda: simple_set("s", sun="S", ring="R", carrier="C", teeth={"sun": 30, "ring": -72}),
     "tooth counts must be positive integers"),
    (lambda: _simple_box(elements=(brake("B1", "S1"), clutch("K", "R1", "R1"))),
     "clutch 'K' joins member 'R1' to itself"),
    (lambda: _simple_box(elements=(brake("B1", "S1"), clutch("K", "S1", "S2"))),
     "clutch 'K' joins 'S1' and 'S2', which are already one shaft"),
    (lambda: _simple_box(joins=(("S1", "S9"), ("C1", "R2"))), "join S1=S9 names member 'S9', which no set has"),
    (lambda: _simple_box(elements=(brake("B1", "X1"),)), "brake 'B1' names member 'X1', which no set has"),
    (lambda: _simple_box(shift_table=table_pairs({"1": ["B2"], "2": ["B1", "B2"]})),
     "shift table gear '2' engages \\['B1', 'B2'\\], which is not a gear of this topology but input locked"),
    (lambda: _simple_box(shift_table=table_pairs({"1": ["B9"]})), "engages unknown element\\(s\\) \\['B9'\\]"),
    (lambda: _simple_box(shift_table=table_pairs({"1": ["B1", "B2", "K"]})),
     "not a gear of this topology but over-constrained"),
    (lambda: _simple_box(elements=(brake("B1", "S1"), brake("B1", "C2"))), "shift element name 'B1' is used twice"),
    (lambda: _simple_box(sets=(simple_set("front", sun="S1", ring="R1", carrier="C1", h=2.4),
                               simple_set("front", sun="S2", ring="R2", carrier="C2", h=2.4))),
     "set name 'front' is used twice"),
    (lambda: _simple_box(joins=(("S1", "S2"),), output="C2", elements=(brake("B1", "C1"),),
                         sets=(simple_set("front", sun="S1", ring="R1", carrier="C1", h=2.4),
                               simple_set("rear", sun="S2", ring="R2", carrier="C2", h=2.4),
                               simple_set("other", sun="S3", ring="R3", carrier="C3", h=2.4)), input="R3"),
     "there is no path from the input 'R3' to the output 'C2'"),
    (lambda: _simple_box(input="C1"), "input 'C1' and output 'C1' are one shaft"),
    (lambda: _simple_box(grounded=("S1",)), "brake 'B1' holds 'S1', which is grounded already"),
    (lambda: _simple_box(inertias=(("S1", sp.Integer(-1)),)), "inertia of member 'S1' must be a positive"),
]


@pytest.mark.parametrize(("build", "match"), BAD_GEARBOXES)
def test_bad_gearboxes_are_typed_errors(build, match):
    with pytest.raises(GearboxError, match=match):
        build()


def test_every_problem_is_reported_at_once():
    with pytest.raises(GearboxError) as info:
        _simple_box(elements=(clutch("K", "R1", "R1"), brake("B2", "X")), joins=(("S1", "S9"),))
    text = str(info.value)
    assert "'S9'" in text and "'X'" in text


def test_simulating_a_symbolic_gearbox_names_what_is_missing():
    from gearbox_models.vehicle_parameters import PowertrainParameterError, PowertrainParameters

    with pytest.raises(PowertrainParameterError, match=r"gearbox 'seven-speed' has no number for \[.*'h1'"):
        PowertrainParameters(gearbox=seven_speed_gearbox(None))


def test_plain_numbers_as_inertias():
    gb = _simple_box(inertias=(("S1", 0.006), ("R1", 1)))
    assert dict(gb.inertias) == {"S1": sp.Float(0.006), "R1": sp.Integer(1)}
    with pytest.raises(GearboxError, match="inertia of member 'S1' must be a finite number"):
        _simple_box(inertias=(("S1", float("inf")),))
