"""Saving and loading bond graphs (JSON and YAML): round trips, schema and error messages."""

import copy
import dataclasses
import json

import pytest
import sympy as sp
import yaml

from bondgraph import (
    TF,
    Bond,
    BondGraph,
    Builder,
    ElementError,
    ExpressionError,
    GraphValidationError,
    I,
    OneJunction,
    PortRef,
    R,
    Se,
    Sf,
    Switched,
)
from bondgraph import io as bgio
from bondgraph.io import FileFormatError, dumps, from_dict, load, loads, save, to_dict
from bondgraph.library import EXAMPLES, damped_chain, rigid_chain, two_inertias_geared

FRICTION_LAW = (
    "F0*tanh(f/v0) + c*Abs(f)*sign(f) + Piecewise((d*f, f < -v0), (-d*f, And(f > v0, c > 0)), (0, True))"
    " + k*Min(f, 0) + k*Max(f, 0)"
)


def featured_graph() -> BondGraph:
    """Switched element, nonlinear R law, modulated TF and Se, floats, an exposed port, preferred states."""
    b = Builder("featured")
    b.add(
        Se("Tin", effort="tau_in*(1 + 0.5*sin(phi))", signals=["tau_in", "phi"]),
        OneJunction("w1"),
        I("J1", state="w1", inertia="0.25"),
        R("fric", law=FRICTION_LAW, inverse_law="e/(F0 + c)"),
        TF("G", ratio="h3/(1 + h3)", signals=["h3"]),
        OneJunction("w2"),
        I("J2", inertia="J2_0 + 1/3", state="w2"),
        Switched(
            "Cl",
            {"slipping": Se("Cl", effort="-tau_c", signals=["tau_c"]), "locked": Sf("Cl", flow=0)},
            default="slipping",
        ),
        R("d", resistance=sp.Float(0.1) + sp.Float(0.2)),
    )
    b.chain("Tin", "w1", "J1")
    b.bond("w1", "fric")
    b.bond("w1", "G.p1")
    b.bond("G.p2", "w2")
    b.bond("w2", "J2")
    b.bond("w2", "Cl")
    b.bond("w2", "d")
    b.expose("out", "w2")
    b.prefer_states("J2", "J1")
    return b.build()


def component_graph() -> BondGraph:
    """Two instances of a geared stage: dotted element names and ends like ``a.G.p1``.

    The stage's inertia takes its default state symbol, named after the element, so that the
    instances get their own states (``f_a_J``, ``f_c_J``): an explicit ``state="w"`` would be
    one state symbol for two elements, an error.
    """
    stage = Builder("stage")
    stage.add(OneJunction("w_in"), TF("G"), OneJunction("w_out"), I("J"))
    stage.bond("w_in", "G.p1")
    stage.bond("G.p2", "w_out")
    stage.bond("w_out", "J")
    stage.expose("in", "w_in").expose("out", "w_out")
    stage = stage.build()
    b = Builder("two-stages")
    a = b.instance(stage, "a")
    c = b.instance(stage, "c")
    b.add(Se("T"), OneJunction("w0"), I("J0", state="w0"), R("loss"))
    b.chain("T", "w0", "J0")
    b.bond("w0", a["in"])
    b.bond(a["out"], c["in"])
    b.bond(c["out"], "loss")
    b.expose("shaft", c["out"])
    return b.build()


def ambiguous_graph() -> BondGraph:
    """An element called ``x.p1`` next to a TF ``x``: the end ``x.p1`` must be written as a mapping."""
    elements = {
        "S": Se("S"),
        "j": OneJunction("j"),
        "x": TF("x"),
        "k": OneJunction("k"),
        "x.p1": R("x.p1"),
        "m": I("m"),
    }
    bonds = (
        Bond("b1", PortRef("S", "p"), PortRef("j")),
        Bond("b2", PortRef("j"), PortRef("x", "p1")),
        Bond("b3", PortRef("x", "p2"), PortRef("k")),
        Bond("b4", PortRef("k"), PortRef("x.p1", "p")),
        Bond("b5", PortRef("k"), PortRef("m", "p")),
    )
    return BondGraph("ambiguous", elements, bonds)


GRAPHS = {
    **{name: factory for name, factory in EXAMPLES.items()},
    "damped-chain-5": lambda: damped_chain(5),
    "rigid-chain-5": lambda: rigid_chain(5),
    "featured": featured_graph,
    "components": component_graph,
    "ambiguous": ambiguous_graph,
}


def modes_of(graph: BondGraph):
    if not graph.switched:
        return [None]
    return [{s.name: m} for s in graph.switched for m in s.modes]


def assert_same_model(g1: BondGraph, g2: BondGraph, mode=None):
    m1, m2 = g1.derive(mode), g2.derive(mode)
    assert m1.states == m2.states
    assert m1.state_elements == m2.state_elements
    assert m1.inputs == m2.inputs
    assert m1.parameters == m2.parameters
    assert m1.mass_matrix.shape == m2.mass_matrix.shape
    assert m1.forcing.shape == m2.forcing.shape
    assert all(sp.simplify(a - b) == 0 for a, b in zip(m1.mass_matrix, m2.mass_matrix, strict=True))
    assert all(sp.simplify(a - b) == 0 for a, b in zip(m1.forcing, m2.forcing, strict=True))
    assert set(m1.implicit_outputs) == set(m2.implicit_outputs)
    assert dict(g1.causality(mode).effort_setter) == dict(g2.causality(mode).effort_setter)


def assert_same_graph(g1: BondGraph, g2: BondGraph):
    assert g2.name == g1.name
    assert list(g2.elements) == list(g1.elements)
    assert dict(g2.elements) == dict(g1.elements)
    assert g2.bonds == g1.bonds
    assert dict(g2.ports) == dict(g1.ports)
    assert g2.preferred_states == g1.preferred_states


# --- round trips ---------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".json", ".yaml", ".yml"])
@pytest.mark.parametrize("name", list(GRAPHS))
def test_round_trip_through_a_file(tmp_path, name, suffix):
    graph = GRAPHS[name]()
    path = save(graph, tmp_path / f"graph{suffix}")
    back = load(path)
    assert_same_graph(graph, back)
    for mode in modes_of(graph):
        assert_same_model(graph, back, mode)


def test_file_is_plain_data_with_text_expressions(tmp_path):
    graph = featured_graph()
    data = json.loads(save(graph, tmp_path / "g.json").read_text())
    assert data["format"] == "bondshift.bondgraph"
    assert data["version"] == 1
    by_name = {e["name"]: e for e in data["elements"]}
    assert by_name["G"] == {"name": "G", "kind": "TF", "ratio": "h3/(h3 + 1)", "signals": ["h3"]}
    assert by_name["w1"] == {"name": "w1", "kind": "1"}  # None fields and empty signals omitted
    assert by_name["d"]["resistance"] == "0.30000000000000004"  # floats keep every bit
    assert "Piecewise((" in by_name["fric"]["law"]
    assert by_name["Cl"]["modes"] == {
        "slipping": {"kind": "Se", "effort": "-tau_c", "signals": ["tau_c"]},
        "locked": {"kind": "Sf", "flow": "0"},
    }
    assert by_name["Cl"]["default"] == "slipping"
    assert data["ports"] == {"out": "w2"}
    assert data["preferred_states"] == ["J2", "J1"]
    assert {"name": "b4", "tail": "w1", "head": "G.p1"} in data["bonds"]
    yaml_data = yaml.safe_load(dumps(graph, "yaml"))
    assert yaml_data == data


def test_ambiguous_end_is_written_as_a_mapping():
    data = to_dict(ambiguous_graph())
    ends = {b["name"]: (b["tail"], b["head"]) for b in data["bonds"]}
    assert ends["b2"] == ("j", {"element": "x", "port": "p1"})
    assert ends["b4"] == ("k", "x.p1")


def test_component_ends_keep_their_prefix():
    data = to_dict(component_graph())
    heads = [b["head"] for b in data["bonds"]]
    assert "a.G.p1" in heads and "c.G.p1" in heads
    assert data["ports"] == {"shaft": "c.w_out"}


def test_hand_written_yaml_with_unquoted_numbers_and_aliases():
    text = """
format: bondshift.bondgraph
version: 1
name: hand-written
elements:
  - {name: T, kind: Se, effort: 2.5}
  - {name: w, kind: 1}
  - {name: J, kind: I, inertia: 3, state: w}
  - {name: d, kind: R, resistance: 0.5}
  - name: brake
    kind: Switched
    modes:
      open: {kind: Se, effort: 0}
      closed: {kind: R, law: "b*f"}
bonds:
  - {tail: T, head: w}
  - {tail: w, head: {element: J}}
  - {tail: w, head: d}
  - {name: brake_bond, tail: w, head: brake}
"""
    graph = loads(text, "yaml")
    assert graph.elements["T"].effort == sp.Float(2.5)
    assert graph.elements["J"].inertia == sp.Integer(3)
    assert isinstance(graph.elements["w"], OneJunction)
    assert [b.name for b in graph.bonds] == ["b1", "b2", "b3", "brake_bond"]
    assert graph.elements["brake"].default == "open"
    model = graph.derive({"brake": "closed"})
    w, b = sp.symbols("w b")
    assert sp.simplify(model.forcing[0] - (sp.Float(2.5) - sp.Float(0.5) * w - b * w)) == 0


def test_schema_covers_every_field_of_every_element_class():
    for kind, (cls, spec) in bgio._KINDS.items():
        fields = {f.name for f in dataclasses.fields(cls) if f.init} - {"name"}
        assert fields == set(spec), kind
        assert cls.kind == kind


# --- expressions that cannot be stored ------------------------------------------------------------
def test_undefined_function_cannot_be_stored():
    t = sp.Symbol("t")
    graph = BondGraph(
        "g",
        {"S": Se("S", effort=sp.Function("u")(t)), "m": I("m")},
        (Bond("b1", PortRef("S", "p"), PortRef("m", "p")),),
    )
    with pytest.raises(ExpressionError, match=r"Se 'S', field 'effort'.*cannot be stored"):
        to_dict(graph)


def test_high_precision_float_cannot_be_stored_exactly():
    graph = BondGraph(
        "g",
        {"S": Se("S"), "m": I("m", inertia=sp.Float("0.1", 30))},
        (Bond("b1", PortRef("S", "p"), PortRef("m", "p")),),
    )
    with pytest.raises(ExpressionError, match=r"I 'm', field 'inertia'.*cannot be stored exactly"):
        to_dict(graph)


# --- errors when loading ----------------------------------------------------------------------------
@pytest.fixture
def data():
    return to_dict(two_inertias_geared())


def element(data, name):
    return next(e for e in data["elements"] if e["name"] == name)


def test_unknown_kind(data):
    element(data, "w1")["kind"] = "Q"
    with pytest.raises(FileFormatError, match=r"element 2 \('w1'\): unknown kind 'Q'; expected one of \['Se'"):
        from_dict(data)


def test_missing_name(data):
    del data["elements"][0]["name"]
    with pytest.raises(FileFormatError, match=r"element 1 \(kind 'Se'\): 'name' is missing"):
        from_dict(data)


def test_missing_kind(data):
    del element(data, "J1")["kind"]
    with pytest.raises(FileFormatError, match=r"'J1'\): 'kind' is missing"):
        from_dict(data)


def test_unknown_field(data):
    element(data, "J1")["inertiaa"] = "2"
    with pytest.raises(
        FileFormatError, match=r"I 'J1': unknown field\(s\) \['inertiaa'\]; the fields of I are: inertia, state"
    ):
        from_dict(data)


def test_field_of_wrong_type(data):
    element(data, "J1")["state"] = 3
    element(data, "G")["signals"] = [1]
    with pytest.raises(FileFormatError) as info:
        from_dict(data)
    text = str(info.value)
    assert "I 'J1', field 'state': expected a string, found the int 3" in text
    assert "TF 'G', field 'signals': expected a list of signal names" in text


@pytest.mark.parametrize(
    ("version", "message"),
    [
        (2, r"'version' 2 is not supported; this version of bondshift reads version 1 \(.*upgrade\)"),
        ("1", r"'version' '1' is not supported"),
        (True, r"'version' True is not supported"),
    ],
)
def test_wrong_version(data, version, message):
    data["version"] = version
    with pytest.raises(FileFormatError, match=message):
        from_dict(data)


def test_missing_version_and_format(data):
    del data["version"]
    del data["format"]
    with pytest.raises(FileFormatError) as info:
        from_dict(data)
    assert len(info.value.problems) == 2
    assert "'format' must be 'bondshift.bondgraph'" in str(info.value)
    assert "'version' is missing" in str(info.value)


def test_unknown_top_level_key(data):
    data["elemnts"] = []
    with pytest.raises(FileFormatError, match=r"unknown top-level key\(s\) \['elemnts'\]"):
        from_dict(data)


def test_top_level_not_a_mapping():
    with pytest.raises(FileFormatError, match="expected a mapping at the top level, found the list"):
        from_dict([1, 2])


@pytest.mark.parametrize(
    ("end", "message"),
    [
        ("w1..p1", r"bond 'b3', head: malformed bond end 'w1..p1'"),
        ("G p1", r"malformed bond end 'G p1'"),
        (3, r"malformed bond end the int 3; expected 'element', 'element.port' or a mapping"),
        ({"elem": "G", "port": "p1"}, r"malformed bond end \{'elem': 'G', 'port': 'p1'\}"),
        ({"element": "G", "port": 1}, r"malformed bond end"),
        (None, r"malformed bond end nothing \(null\)"),
    ],
    ids=str,
)
def test_malformed_bond_end(data, end, message):
    data["bonds"][2]["head"] = end
    with pytest.raises(FileFormatError, match=message):
        from_dict(data)


def test_missing_bond_end(data):
    del data["bonds"][0]["tail"]
    with pytest.raises(FileFormatError, match=r"bond 'b1': 'tail' is missing"):
        from_dict(data)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("__import__('os').system('x')", "calling the result of a Attribute"),
        ("a.b", "the construct Attribute"),
        ("lambda: 1", "the construct Lambda"),
        ("[1,2]", "the construct List"),
        ("open('f')", "the function 'open'"),
        ("1/(", "cannot parse"),
    ],
)
def test_forbidden_expression(data, text, message):
    element(data, "G")["ratio"] = text
    with pytest.raises(ExpressionError, match=r"TF 'G', field 'ratio': " + message):
        from_dict(data)


def test_expression_of_wrong_type(data):
    element(data, "G")["ratio"] = [1, 2]
    with pytest.raises(FileFormatError, match=r"TF 'G', field 'ratio': expected an expression as text, found the list"):
        from_dict(data)


def test_every_problem_is_reported_at_once(data):
    element(data, "w1")["kind"] = "Q"
    element(data, "J1")["mass"] = "2"
    data["bonds"][0]["head"] = 7
    with pytest.raises(FileFormatError) as info:
        from_dict(data, source="model.yaml")
    assert len(info.value.problems) == 3
    assert "in 'model.yaml'" in str(info.value)
    assert info.value.one_line().count(";") >= 2


def test_element_values_are_checked(data):
    element(data, "J1")["inertia"] = "-1"
    with pytest.raises(ElementError, match="inertia of I 'J1' must be positive"):
        from_dict(data)


def test_invalid_element_name(data):
    element(data, "J2")["name"] = "2J"
    with pytest.raises(ElementError, match="I name '2J' is not valid"):
        from_dict(data)


def test_duplicate_element(data):
    data["elements"].append({"name": "J1", "kind": "I"})
    with pytest.raises(FileFormatError, match="the name 'J1' is used twice"):
        from_dict(data)


def test_structural_errors_come_from_validation(data):
    del data["bonds"][-1]
    with pytest.raises(GraphValidationError, match="'J2': port 'p' is dangling"):
        from_dict(data)


def test_bond_to_unknown_element(data):
    data["bonds"][0]["tail"] = "nowhere"
    with pytest.raises(GraphValidationError, match="'nowhere', which is not an element"):
        from_dict(data)


def test_unknown_preferred_state(data):
    data["preferred_states"] = ["J9"]
    with pytest.raises(GraphValidationError, match="preferred state 'J9' is not an element"):
        from_dict(data)


# --- switched elements -------------------------------------------------------------------------------
@pytest.fixture
def switched_data():
    return to_dict(featured_graph())


def test_switched_mode_of_wrong_kind(switched_data):
    element(switched_data, "Cl")["modes"]["locked"] = {"kind": "I"}
    with pytest.raises(FileFormatError, match=r"Switched 'Cl', mode 'locked': unknown kind 'I'; expected one of"):
        from_dict(switched_data)


def test_switched_mode_name_must_be_a_string(switched_data):
    modes = element(switched_data, "Cl")["modes"]
    modes[True] = modes.pop("locked")  # what YAML makes of an unquoted `on:` or `yes:`
    with pytest.raises(FileFormatError, match="a mode name must be a string, found the bool True"):
        from_dict(switched_data)


def test_switched_without_modes(switched_data):
    del element(switched_data, "Cl")["modes"]
    with pytest.raises(FileFormatError, match="Switched 'Cl': 'modes' is missing"):
        from_dict(switched_data)


def test_switched_mode_with_a_bad_expression(switched_data):
    element(switched_data, "Cl")["modes"]["slipping"]["effort"] = "x[0]"
    with pytest.raises(ExpressionError, match=r"Switched 'Cl', mode 'slipping', field 'effort'"):
        from_dict(switched_data)


def test_switched_unknown_default(switched_data):
    element(switched_data, "Cl")["default"] = "open"
    with pytest.raises(ElementError, match="default mode 'open' is not one of"):
        from_dict(switched_data)


# --- files -------------------------------------------------------------------------------------------
def test_unknown_suffix(tmp_path):
    with pytest.raises(FileFormatError, match=r"suffix '.txt'; use .json, .yaml or .yml"):
        save(two_inertias_geared(), tmp_path / "g.txt")
    (tmp_path / "g.toml").write_text("")
    with pytest.raises(FileFormatError, match=r"use \.json, \.yaml or \.yml"):
        load(tmp_path / "g.toml")


def test_invalid_json_file(tmp_path):
    path = tmp_path / "g.json"
    path.write_text('{"format": "bondshift.bondgraph",\n "version": 1,,}')
    with pytest.raises(FileFormatError, match=r"(?s)g.json.*not valid JSON: .* at line 2, column"):
        load(path)


def test_invalid_yaml_file(tmp_path):
    path = tmp_path / "g.yaml"
    path.write_text("format: [unclosed\n")
    with pytest.raises(FileFormatError, match="not valid YAML"):
        load(path)


def test_yaml_python_tags_are_not_executed(tmp_path):
    path = tmp_path / "g.yaml"
    path.write_text("format: !!python/object/apply:os.system ['echo pwned']\nversion: 1\n")
    with pytest.raises(FileFormatError, match="not valid YAML"):
        load(path)


def test_not_utf8(tmp_path):
    path = tmp_path / "g.json"
    path.write_bytes(b"\xff\xfe{}")
    with pytest.raises(FileFormatError, match="not UTF-8"):
        load(path)


def test_errors_name_the_file(tmp_path, data):
    bad = copy.deepcopy(data)
    element(bad, "G")["ratio"] = "open('f')"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(ExpressionError, match=r"bad.yaml: TF 'G', field 'ratio'"):
        load(path)
    element(bad, "G")["ratio"] = "2"
    element(bad, "G")["gain"] = "2"
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(FileFormatError, match=r"in '.*bad.yaml'"):
        load(path)


def test_errors_are_bondgraph_errors():
    from bondgraph import BondGraphError

    assert issubclass(FileFormatError, BondGraphError)
    with pytest.raises(FileFormatError, match="unknown format 'toml'"):
        dumps(two_inertias_geared(), "toml")
