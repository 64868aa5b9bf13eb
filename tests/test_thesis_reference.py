"""``bondshift derive seven-speed`` compares the derived A, B, U with the thesis' matrices entry by entry."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest
import sympy as sp

from bondshift.cli import main
from gearbox_models import thesis_reference as ref
from gearbox_models.report import _model_and_slip_map, thesis_comparison
from gearbox_models.seven_speed import seven_speed_gearbox


@pytest.fixture(scope="module")
def derived():
    return _model_and_slip_map(seven_speed_gearbox(), ())


def test_reference_is_consistent_with_itself():
    """The transcription keeps the thesis' own identities: A symmetric, B = [-U[0:7]^T, U[7]^T]."""
    assert ref.THESIS_A.shape == (3, 3) and ref.THESIS_B.shape == (3, 8) and ref.THESIS_U.shape == (8, 3)
    assert sp.simplify(ref.THESIS_A - ref.THESIS_A.T) == sp.zeros(3, 3)
    power = sp.Matrix.hstack(-ref.THESIS_U[:7, :].T, ref.THESIS_U[7, :].T)
    assert sp.simplify(ref.THESIS_B - power) == sp.zeros(3, 8)


def test_derived_matrices_equal_the_thesis_entry_by_entry(derived):
    c = thesis_comparison(*derived)
    assert c["order_matches"] and c["equal"]
    assert [len(r) for r in c["matrices"]["A"]] == [3, 3, 3]
    assert [len(r) for r in c["matrices"]["B"]] == [8, 8, 8]
    assert [len(r) for r in c["matrices"]["U"]] == [3] * 8
    assert all(d is None for rows in c["matrices"].values() for row in rows for d in row)


def test_a_different_entry_is_shown_as_its_difference(derived):
    model, U = derived
    I_R3 = next(s for s in model.mass_matrix.free_symbols if s.name == "I_R3")
    A = sp.Matrix(model.mass_matrix)
    A[0, 0] = A[0, 0] + 2 * I_R3  # as if the derivation had counted the ring inertia three times
    U2 = sp.Matrix(U)
    U2[7, 0] = 2
    wrong = SimpleNamespace(states=model.states, inputs=model.inputs, mass_matrix=A, input_matrix=model.input_matrix)
    c = thesis_comparison(wrong, U2)
    assert not c["equal"]
    assert c["matrices"]["A"][0] == ["-2*I_R3", None, None]
    assert c["matrices"]["U"][7] == ["-1", None, None]
    assert all(d is None for row in c["matrices"]["B"] for d in row)


def test_states_in_another_order_are_not_compared(derived):
    model, U = derived
    swapped = SimpleNamespace(states=tuple(reversed(model.states)), inputs=model.inputs,
                              mass_matrix=model.mass_matrix, input_matrix=model.input_matrix)
    c = thesis_comparison(swapped, U)
    assert not c["order_matches"] and not c["equal"] and c["matrices"] == {}


def test_cli_prints_the_comparison_and_json_carries_it(capsys):
    assert main(["derive", "seven-speed"]) == 0
    out = capsys.readouterr().out
    section = out[out.index("comparison with the thesis' matrices"):]
    assert "A: all 9 entries equal" in section and "B: all 24 entries equal" in section
    assert "U: all 24 entries equal" in section
    assert "    w_R3   [equal, equal, equal]" in section
    assert "    w_in   [equal, equal, equal]" in section
    assert section.rstrip().endswith("A, B and U equal the thesis'")
    assert main(["derive", "seven-speed", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["thesis_comparison"]["equal"] is True
    assert doc["thesis_comparison"]["row_names"]["U"] == list(ref.THESIS_U_ROWS)
