"""``bondshift controllers``: the registry's ids, the types each runs, the tunings it ships with."""

from __future__ import annotations

import json

from cli_helpers import run_main

from shift_control.registry import CONTROLLERS
from shift_control.tunings import all_tunings


def test_the_json_lists_every_id_with_its_types_and_its_tunings(capsys):
    code, out, err = run_main(capsys, "controllers", "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)["controllers"]
    assert [c["id"] for c in doc] == list(CONTROLLERS)
    by_id = {c["id"]: c for c in doc}
    assert by_id["pid"]["shift_types"] == ["PFDS", "PFUS", "PODS", "POUS"]
    assert by_id["mpc"]["shift_types"] == ["PFDS", "PFUS", "PODS", "POUS"]
    listed = {t["file"] for c in doc for t in c["tunings"]}
    assert listed == {t.path.name for t in all_tunings().values()}  # every shipped tuning under its id
    for c in doc:
        for t in c["tunings"]:
            assert t["cost"] > 0 and t["reproduce"]
    # every type an id runs has a default tuning of that id (the ramp is untuned)
    for c in doc:
        if c["id"] == "ramp":
            assert c["tunings"] == []
            continue
        covered = {x for t in c["tunings"] for x in t["default_for"] if "-" not in x}
        assert set(c["shift_types"]) <= covered, c["id"]


def test_the_text_names_each_id_and_how_to_use_a_variant(capsys):
    code, out, _ = run_main(capsys, "controllers")
    assert code == 0
    for cid in CONTROLLERS:
        assert any(line.startswith(cid + " ") for line in out.splitlines()), cid
    assert "a variant: --calibration " in out and "mimo_mpc-comfort.toml" in out
