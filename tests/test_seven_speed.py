"""Acceptance: the 7-speed gearbox derived from its bond graph equals the thesis' model.

The thesis' matrices (digest section 2) are typed in here as expectations only; the model
derives them from the bond graph.  Comparisons are ``sympy.simplify(expected - got) == 0``.
"""

import pytest
import sympy as sp

from gearbox_models.modes import (
    GEAR,
    INPUT_LOCKED,
    OUTPUT_LOCKED,
    OVER_CONSTRAINED,
    analyse_mode,
    default_gearbox,
    slip_speed_outputs,
)
from gearbox_models.seven_speed import SHIFT_ELEMENTS, inertia_element

h1, h2, h3 = sp.symbols("h1 h2 h3", positive=True)
I_R3, I_C3, I_C2, I_S2, I_S1, I_R2 = sp.symbols("I_R3 I_C3 I_C2 I_S2 I_S1 I_R2")
k3 = h3 / (1 + h3)

THESIS_A = sp.Matrix(
    [
        [I_R3 + I_C3 * k3**2, 0, 0],
        [
            0,
            I_C2 + I_S2 * (h2**2 + 2 * h2 + 1) + I_S1 * ((h2 / h1) ** 2 - 2 * h2 / h1 + 1),
            -I_S2 * (h2**2 + h2) + I_S1 * (h2 / h1 - (h2 / h1) ** 2),
        ],
        [
            0,
            -I_S2 * (h2**2 + h2) + I_S1 * (h2 / h1 - (h2 / h1) ** 2),
            I_R2 + I_S2 * h2**2 + I_S1 * (h2 / h1) ** 2,
        ],
    ]
)
THESIS_B = sp.Matrix(
    [
        [-1, -k3, -k3, 0, 0, 0, 0, 1],
        [1, 1 - h2 / h1, 1 + h2, -1, -h2 - 1, -1, 0, 0],
        [0, h2 / h1, -h2, 1, h2, 0, -1, 0],
    ]
)
THESIS_U = sp.Matrix(
    [
        [1, -1, 0],
        [k3, h2 / h1 - 1, -h2 / h1],
        [k3, -1 - h2, h2],
        [0, 1, -1],
        [0, 1 + h2, -h2],
        [0, 1, 0],
        [0, 0, 1],
        [1, 0, 0],
    ]
)


@pytest.fixture(scope="module")
def all_slipping():
    return default_gearbox().derive()


def test_three_integral_three_derivative(all_slipping):
    causality = all_slipping.causal_graph.storage_causality
    integral = {n for n, c in causality.items() if c == "integral"}
    derivative = {n for n, c in causality.items() if c == "derivative"}
    assert integral == {inertia_element(m) for m in ("R3", "C2", "R2")}
    assert derivative == {inertia_element(m) for m in ("C3", "S1", "S2")}


def test_states_and_inputs_in_thesis_order(all_slipping):
    assert [str(x) for x in all_slipping.states] == ["w_R3", "w_C2", "w_R2"]
    expected = [f"tau_{n}" for n in SHIFT_ELEMENTS] + ["tau_out", "tau_in"]
    assert [str(u) for u in all_slipping.inputs] == expected


@pytest.mark.parametrize("i", range(3))
@pytest.mark.parametrize("j", range(3))
def test_mass_matrix_equals_thesis_A(all_slipping, i, j):
    assert sp.simplify(THESIS_A[i, j] - all_slipping.mass_matrix[i, j]) == 0


@pytest.mark.parametrize("i", range(3))
@pytest.mark.parametrize("j", range(8))
def test_input_matrix_equals_thesis_B(all_slipping, i, j):
    assert sp.simplify(THESIS_B[i, j] - all_slipping.input_matrix[i, j]) == 0


def test_forcing_has_no_state_terms(all_slipping):
    assert all_slipping.forcing_state_matrix == sp.zeros(3, 3)


def test_slip_map_equals_thesis_U(all_slipping):
    U = sp.Matrix(slip_speed_outputs(all_slipping)).jacobian(all_slipping.states)
    for i in range(8):
        for j in range(3):
            assert sp.simplify(THESIS_U[i, j] - U[i, j]) == 0, (i, j)


def test_explicit_form_L_equals_A_inverse_B(all_slipping):
    L = THESIS_A.inv() * THESIS_B
    ss = all_slipping.state_space()
    for i in range(3):
        for j in range(8):
            assert sp.simplify(L[i, j] - ss.B[i, j]) == 0, (i, j)


def test_power_conservation_B_is_minus_U_transpose(all_slipping):
    U = sp.Matrix(slip_speed_outputs(all_slipping)).jacobian(all_slipping.states)
    B = all_slipping.input_matrix
    for j in range(7):
        assert sp.simplify(B[:, j] + U[j, :].T) == sp.zeros(3, 1)
    assert sp.simplify(B[:, 7] - U[7, :].T) == sp.zeros(3, 1)


def test_three_four_shift_mode_keeps_two_states():
    """C2 locked, C1 and C3 slipping: the derivation says how many states remain."""
    mode = analyse_mode({"Cl2"})
    assert mode.dof == 2
    assert mode.kind == "free"


@pytest.mark.parametrize(
    ("locked", "kind"),
    [
        ({"Cl3", "Br1"}, INPUT_LOCKED),
        ({"Cl1", "Br2"}, INPUT_LOCKED),
        ({"Cl4", "Br1"}, OUTPUT_LOCKED),
        ({"Br1", "Br2"}, OUTPUT_LOCKED),
        ({"Cl2", "Cl3", "Cl4"}, OVER_CONSTRAINED),
        ({"Cl2", "Cl4"}, GEAR),
    ],
)
def test_special_modes_are_named(locked, kind):
    assert analyse_mode(locked).kind == kind


def test_locked_element_torque_is_a_reaction_output():
    mode = analyse_mode({"Cl2", "Cl3"})
    model = mode.model
    reaction = model.effort("Cl3")
    assert sp.Symbol("tau_Cl3") not in model.inputs
    assert reaction.free_symbols & {sp.Symbol("tau_in"), sp.Symbol("tau_out")}
