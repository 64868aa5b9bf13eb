"""Non-finite numbers and oversized input in bond-graph files (issue 17, items 4 and 11).

A file's ``NaN`` must never become a symbol ``nan``; a 600-byte file must never hang or
exhaust memory.  Every case is an error naming the file and, where there is one, the
element and the field, and each is raised quickly (the whole module runs in about a second;
no timing is asserted).
"""

from __future__ import annotations

import json

import pytest
import sympy as sp

from bondgraph import I, OneJunction, Se
from bondgraph.errors import ExpressionError
from bondgraph.expressions import MAX_DIGITS, MAX_EXPONENT, parse_expression
from bondgraph.graph import Builder
from bondgraph.io import MAX_NESTING, MAX_VALUES, FileFormatError, load, loads

PLACE = "@VALUE@"

JSON_DOC = """{"format": "bondshift.bondgraph", "version": 1, "name": "one-mass",
 "elements": [{"name": "F", "kind": "Se"}, {"name": "v", "kind": "1"},
              {"name": "J", "kind": "I", "state": "w", "inertia": @VALUE@}],
 "bonds": [{"tail": "F", "head": "v"}, {"tail": "v", "head": "J"}]}
"""

YAML_DOC = """format: bondshift.bondgraph
version: 1
name: one-mass
elements:
- {name: F, kind: Se}
- {name: v, kind: '1'}
- {name: J, kind: I, state: w, inertia: @VALUE@}
bonds:
- {tail: F, head: v}
- {tail: v, head: J}
"""

WHERE = r"I 'J', field 'inertia'"

JSON_CASES = [
    ("NaN", r"the number NaN is not a finite number"),
    ("Infinity", r"the number Infinity is not a finite number"),
    ("-Infinity", r"the number -Infinity is not a finite number"),
    ("1e400", r"the number 1e400 is not a finite number \(beyond the range of a double\)"),
    ("-1.5e999", r"the number -1.5e999 is not a finite number"),
    ("1" * 5000, rf"is more than {MAX_DIGITS} digits"),
    ('"nan"', r"'nan' in 'nan' stands for a non-finite number"),
    ('"2*inf"', r"'inf' in '2\*inf' stands for a non-finite number"),
    ('"oo"', r"'oo' in 'oo' stands for a non-finite number"),
    ('"zoo + J0"', r"'zoo' in 'zoo \+ J0' stands for a non-finite number"),
    ('"Infinity"', r"'Infinity' in 'Infinity' stands for a non-finite number"),
    ('"1e400"', r"too large for a double"),
    ('"10.0**400"', r"contains the number 1.000e\+400, too large for a double"),
    ('"10**9999"', rf"the power 10\*\*9999 .* has more than {MAX_DIGITS} digits"),
    ('"' + "7" * 5000 + '"', rf"has more than {MAX_DIGITS} digits \(5000\)"),
    ('"(x + 1)**9999"', rf"the power \(x \+ 1\)\*\*9999 .* exponent above {MAX_EXPONENT}"),
    ('"1/0"', r"infinite or undefined"),
]

YAML_CASES = [
    (".nan", r"the number \.nan is not a finite number"),
    (".NaN", r"the number \.NaN is not a finite number"),
    (".inf", r"the number \.inf is not a finite number"),
    ("-.inf", r"the number -\.inf is not a finite number"),
    ("1.0e+400", r"the number 1\.0e\+400 is not a finite number"),
    ("1" * 5000, rf"is more than {MAX_DIGITS} digits"),
    ("nan", r"'nan' in 'nan' stands for a non-finite number"),
    ("1e400", r"too large for a double"),  # YAML 1.1 reads 1e400 (no dot) as text
    ("'(x+1)**9999'", rf"exponent above {MAX_EXPONENT}"),
    ("10**9999", rf"more than {MAX_DIGITS} digits"),
]


def _write(tmp_path, name: str, text: str):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(("token", "pattern"), JSON_CASES, ids=[c[0][:12] for c in JSON_CASES])
def test_a_bad_number_in_a_json_file_names_file_element_and_field(tmp_path, token, pattern):
    path = _write(tmp_path, "bad.json", JSON_DOC.replace(PLACE, token))
    with pytest.raises(ExpressionError, match=rf"bad\.json: {WHERE}: .*{pattern}") as info:
        load(path)
    assert len(str(info.value)) < 600  # one readable line, not the number echoed in full


@pytest.mark.parametrize(("token", "pattern"), YAML_CASES, ids=[c[0][:12] for c in YAML_CASES])
def test_a_bad_number_in_a_yaml_file_names_file_element_and_field(tmp_path, token, pattern):
    path = _write(tmp_path, "bad.yaml", YAML_DOC.replace(PLACE, token))
    with pytest.raises(ExpressionError, match=rf"bad\.yaml: {WHERE}: .*{pattern}") as info:
        load(path)
    assert len(str(info.value)) < 600


def test_a_finite_number_is_still_read_as_a_number(tmp_path):
    for name, doc in (("ok.json", JSON_DOC.replace(PLACE, "2.5e-3")), ("ok.yaml", YAML_DOC.replace(PLACE, "2.5e-3"))):
        graph = load(_write(tmp_path, name, doc))
        assert graph.elements["J"].inertia == sp.Float(2.5e-3)


def test_a_non_finite_number_given_in_python_data_is_an_error():
    from bondgraph.io import from_dict

    data = json.loads(JSON_DOC.replace(PLACE, "1"))
    data["elements"][2]["inertia"] = float("nan")
    with pytest.raises(ExpressionError, match=rf"{WHERE}: the number nan is not a finite number"):
        from_dict(data)
    data["elements"][2]["inertia"] = 10**5000
    with pytest.raises(ExpressionError, match=rf"{WHERE}: an integer of about 5000 digits has more than"):
        from_dict(data)


def test_non_finite_values_given_to_elements_are_errors():
    for value in (float("nan"), float("inf"), sp.nan, sp.oo, -sp.oo * sp.Symbol("x"), sp.zoo):
        with pytest.raises(ExpressionError, match=r"inertia of I 'J'.*(not finite|infinite or undefined)"):
            I("J", inertia=value)


# --- exhaustion: each must fail fast with a one-line error naming the file --------------------
def _laughs(levels: int, width: int) -> str:
    lines = ["a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for k in range(1, levels):
        lines.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


def test_yaml_billion_laughs_is_refused_while_composed(tmp_path):
    text = YAML_DOC.replace(PLACE, "J0") + "laughs:\n" + "".join("  " + line + "\n" for line in
                                                                    _laughs(9, 9).splitlines())
    assert len(text) < 1500
    path = _write(tmp_path, "laughs.yaml", text)
    with pytest.raises(FileFormatError, match=rf"(?s)laughs\.yaml.*expands to more than {MAX_VALUES} values") as info:
        load(path)
    assert "\n" not in info.value.one_line() and len(info.value.one_line()) < 400


def test_a_moderate_alias_is_still_accepted():
    """Aliases are not refused as such: a mode shared by two switched elements reads."""
    text = """format: bondshift.bondgraph
version: 1
name: two-clutches
elements:
- {name: v, kind: '1'}
- {name: J, kind: I}
- name: A
  kind: Switched
  modes: &modes
    slipping: {kind: Se}
    locked: {kind: Sf, flow: '0'}
- {name: B, kind: Switched, modes: *modes}
bonds:
- {tail: A, head: v}
- {tail: B, head: v}
- {tail: v, head: J}
"""
    graph = loads(text, "yaml", source="aliases.yaml")
    assert set(graph.elements["B"].modes) == {"slipping", "locked"}


def test_a_nested_alias_document_gives_a_short_message_not_a_huge_line(tmp_path):
    """Aliases that expand in a wrong place (the elements list) are reported without echoing them."""
    text = _laughs(5, 9).replace("a0:", "x0:") + YAML_DOC.replace(PLACE, "J0").replace(
        "name: one-mass", "name: *a4"
    )
    path = _write(tmp_path, "nested.yaml", text)
    with pytest.raises(FileFormatError, match=r"nested\.yaml") as info:
        load(path)
    assert len(str(info.value)) < 1000


def test_a_self_referencing_alias_is_refused(tmp_path):
    path = _write(tmp_path, "loop.yaml", YAML_DOC.replace(PLACE, "J0") + "loop: &l [*l]\n")
    with pytest.raises(FileFormatError, match=r"(?s)loop\.yaml.*(alias contains itself|not valid YAML)"):
        load(path)


@pytest.mark.parametrize("depth", [MAX_NESTING + 1, 10_000])
def test_deep_yaml_nesting_is_refused(tmp_path, depth):
    path = _write(tmp_path, "deep.yaml", YAML_DOC.replace(PLACE, "J0") + "deep: " + "[" * depth + "]" * depth + "\n")
    with pytest.raises(FileFormatError, match=rf"(?s)deep\.yaml.*nested more than {MAX_NESTING} levels"):
        load(path)


@pytest.mark.parametrize("depth", [MAX_NESTING + 1, 10_000, 100_000])
def test_deep_json_nesting_is_refused(tmp_path, depth):
    doc = JSON_DOC.replace(PLACE, "1").rstrip().rstrip("}") + ', "deep": ' + "[" * depth + "]" * depth + "}"
    path = _write(tmp_path, "deep.json", doc)
    with pytest.raises(FileFormatError, match=rf"(?s)deep\.json.*nested more than {MAX_NESTING} levels"):
        load(path)


def test_a_long_value_in_a_wrong_place_is_described_briefly(tmp_path):
    doc = JSON_DOC.replace(PLACE, "1").replace('"name": "one-mass"', '"name": [' + ", ".join(["1"] * 100_000) + "]")
    with pytest.raises(FileFormatError, match=r"'name' .* must be a non-empty string, found the list \[1, 1, 1, 1, "
                                              r"\.\.\.\]") as info:
        loads(doc, "json", source="long.json")
    assert len(str(info.value)) < 400


def test_a_huge_power_given_as_a_sympy_expression_does_not_hang_the_derivation():
    """``_tidy`` (derivation's readable form) skips expanding what would not end; the model stays exact."""
    x = sp.Symbol("x")
    b = Builder("big-power")
    b.add(Se("F"), OneJunction("v"), I("m", inertia=(x + 1) ** 9999, state="w"))
    b.chain("F", "v", "m")
    model = b.build().derive()
    assert model.mass_matrix[0, 0] == (x + 1) ** 9999


def test_the_parser_limits_admit_ordinary_expressions():
    assert parse_expression(f"(x + 1)**{MAX_EXPONENT}") == (sp.Symbol("x") + 1) ** MAX_EXPONENT
    assert parse_expression("10**300") == sp.Integer(10) ** 300
    assert parse_expression("1.5e308") == sp.Float(1.5e308)


def test_a_huge_name_or_kind_is_echoed_briefly():
    data = json.loads(JSON_DOC.replace(PLACE, "1"))
    data["elements"][0] = {"name": "n" * 1_000_000, "kind": ["k"] * 100_000}
    with pytest.raises(FileFormatError, match=r"unknown kind \['k', 'k', 'k', 'k', \.\.\.\]") as info:
        loads(json.dumps(data), "json", source="huge.json")
    assert len(str(info.value)) < 400
