"""Drawing bond graphs as Graphviz DOT, with causal strokes; rendering through Graphviz."""

import re
import shutil

import pytest

from bondgraph import Builder, I, OneJunction, Se, Sf, Switched
from bondgraph.drawing import DrawingError, draw, render, to_dot
from bondgraph.errors import BondGraphError
from bondgraph.library import EXAMPLES, damped_chain, rigid_chain, two_inertias_geared

EDGE = re.compile(r'^\s*"(?P<tail>[^"]+)" -> "(?P<head>[^"]+)" \[(?P<attrs>.*)\];$')
NODE = re.compile(r'^\s*"(?P<name>[^"]+)" \[(?P<attrs>.*)\];$')
ATTR = re.compile(r'(\w+)="((?:[^"\\]|\\.)*)"')

GRAPHS = {**EXAMPLES, "damped-chain-3": lambda: damped_chain(3), "rigid-chain-3": lambda: rigid_chain(3)}

needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz 'dot' is not installed")


def parse(dot: str):
    """Nodes name -> attributes, and edges label -> (tail, head, attributes), of DOT from to_dot."""
    nodes, edges = {}, {}
    for line in dot.splitlines():
        if m := EDGE.match(line):
            attrs = dict(ATTR.findall(m["attrs"]))
            edges[attrs.get("label", f"{m['tail']}->{m['head']}")] = (m["tail"], m["head"], attrs)
        elif (m := NODE.match(line)) and m["name"] not in ("graph", "node", "edge"):
            nodes[m["name"]] = dict(ATTR.findall(m["attrs"]))
    return nodes, edges


def stroke_ends(attrs: dict) -> set[str]:
    ends = set()
    if attrs.get("arrowhead", "").startswith("tee"):
        ends.add("head")
    if attrs.get("dir") == "both" and attrs.get("arrowtail") == "tee":
        ends.add("tail")
    return ends


def switched_graph():
    b = Builder("clutch")
    b.add(
        Se("T"),
        OneJunction("w"),
        I("J", state="w"),
        Switched("Cl", {"slipping": Se("Cl", effort="tau_c", signals=["tau_c"]), "locked": Sf("Cl", flow=0)}),
    )
    b.chain("T", "w", "J")
    b.bond("w", "Cl")
    b.expose("shaft", "w")
    return b.build()


def assert_well_formed(dot: str):
    assert dot.startswith("digraph ")
    assert dot.rstrip().endswith("}")
    assert dot.count("{") == dot.count("}")
    body = re.sub(r'\\.', "", dot)
    assert body.count('"') % 2 == 0


@pytest.mark.parametrize("name", list(GRAPHS))
def test_plain_graph_has_every_element_and_bond(name):
    graph = GRAPHS[name]()
    dot = to_dot(graph)
    assert_well_formed(dot)
    nodes, edges = parse(dot)
    assert set(nodes) == set(graph.elements)
    for el in graph.elements.values():
        label = nodes[el.name]["label"]
        if el.kind in ("0", "1"):
            assert label == el.kind
            assert nodes[el.name]["xlabel"] == el.name
        else:
            assert label.split("\\n")[0] == f"{el.kind}: {el.name}"
    assert set(edges) == {b.name for b in graph.bonds}
    for b in graph.bonds:
        tail, head, attrs = edges[b.name]
        assert (tail, head) == (b.tail.element, b.head.element)  # power direction
        assert attrs["arrowhead"] == "lvee"
        assert not stroke_ends(attrs)


@pytest.mark.parametrize("name", list(GRAPHS))
def test_causal_strokes_follow_the_causal_graph(name):
    cg = GRAPHS[name]().causality()
    dot = to_dot(cg)
    assert_well_formed(dot)
    _, edges = parse(dot)
    for b in cg.graph.bonds:
        attrs = edges[b.name][2]
        assert stroke_ends(attrs) == {cg.stroke_end(b)}, b.name
        assert attrs["arrowhead"].endswith("lvee")  # the half-arrow stays at the head


def test_geared_pair_strokes_and_derivative_inertia():
    cg = two_inertias_geared().causality()
    nodes, edges = parse(to_dot(cg))
    # Se imposes the effort on w1; J1 (state) receives it from w1; the TF passes the effort
    # from w2 back to w1; J2 in derivative causality imposes the effort on w2.
    expected = {"b1": "head", "b2": "head", "b3": "tail", "b4": "tail", "b5": "tail"}
    assert {name: stroke_ends(edges[name][2]) for name in expected} == {n: {e} for n, e in expected.items()}
    assert edges["b1"][2]["arrowhead"] == "teelvee"
    b5 = edges["b5"][2]
    assert (b5["dir"], b5["arrowtail"], b5["arrowhead"]) == ("both", "tee", "lvee")
    j2 = nodes["J2"]
    assert j2["color"] == "red" and "dashed" in j2["style"]
    assert "derivative" in j2["label"]
    j1 = nodes["J1"]
    assert j1["peripheries"] == "2"
    assert j1["label"] == "I: J1\\nstate w1"
    assert "dashed" not in j1.get("style", "")
    assert nodes["T"]["label"] == "Se: T"
    assert nodes["G"]["label"] == "TF: G"


def test_title_and_quoting():
    dot = to_dot(two_inertias_geared(), title='a "quoted" \\ title\nline 2')
    assert 'label="a \\"quoted\\" \\\\ title\\nline 2"' in dot
    assert_well_formed(dot)
    assert 'label="two-inertias-geared (causality)"' in to_dot(two_inertias_geared().causality())


def test_switched_element_and_ports():
    graph = switched_graph()
    nodes, edges = parse(to_dot(graph))
    assert nodes["Cl"]["label"] == "Switched: Cl\\n(slipping | locked)"
    assert "port:shaft" in nodes
    assert edges["port:shaft->w"][:2] == ("port:shaft", "w")
    nodes, _ = parse(to_dot(graph.causality({"Cl": "locked"})))
    assert nodes["Cl"]["label"] == "Sf: Cl"
    assert "derivative" in nodes["J"]["label"]


def test_tooltips_give_parameters():
    nodes, _ = parse(to_dot(switched_graph()))
    assert nodes["J"]["tooltip"] == "I = I_J"
    assert "slipping: Se e = tau_c" in nodes["Cl"]["tooltip"]


def test_wrong_input():
    with pytest.raises(DrawingError, match="expects a BondGraph or a CausalGraph"):
        to_dot("not a graph")
    assert issubclass(DrawingError, BondGraphError)


def test_render_dot_file(tmp_path):
    dot = to_dot(two_inertias_geared().causality())
    path = render(dot, tmp_path / "g.dot")
    assert path.read_text() == dot
    assert draw(two_inertias_geared(), tmp_path / "plain.gv").read_text().startswith("digraph")


def test_render_unknown_suffix(tmp_path):
    with pytest.raises(DrawingError, match=r"unknown suffix '\.jpeg'"):
        render("digraph {}", tmp_path / "g.jpeg")


def test_render_without_graphviz(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # neither `dot` nor the graphviz package can find the binary
    with pytest.raises(DrawingError, match=r"install Graphviz \(apt-get install graphviz\) or write a \.dot file"):
        render(to_dot(two_inertias_geared()), tmp_path / "g.svg")
    assert not (tmp_path / "g.svg").exists()


@needs_dot
@pytest.mark.parametrize("name", list(EXAMPLES))
def test_render_svg(tmp_path, name):
    path = draw(EXAMPLES[name]().causality(), tmp_path / f"{name}.svg")
    svg = path.read_text()
    assert "<svg" in svg
    assert "derivative causality" in svg or name != "two-inertias-geared"


@needs_dot
def test_render_png_and_errors(tmp_path):
    path = draw(switched_graph(), tmp_path / "g.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(DrawingError, match="Graphviz 'dot' failed"):
        render("digraph { a -> }", tmp_path / "bad.svg")
