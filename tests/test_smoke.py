"""The pipeline end to end on the smallest geared model."""

import sympy as sp

from bondgraph.library import two_inertias_geared


def test_geared_pair_has_one_state_and_reflected_inertia():
    model = two_inertias_geared().derive()
    J1, J2, n = sp.symbols("I_J1 I_J2 n_G")
    assert model.n_states == 1
    assert sp.simplify(model.mass_matrix[0, 0] - (J1 + n**2 * J2)) == 0
