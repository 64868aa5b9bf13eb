"""Per-mode models: causal derivation (locks as zero-flow sources) vs the constraint view.

Independent route: from the all-slipping model ``A xdot = B tau`` and the slip map ``U``,
locking elements L adds the constraints ``U_L xdot = 0``; the locked torques become
multipliers.  Solving the KKT system

    [[A, -B_L], [U_L, 0]] [xdot; tau_L] = [B_free tau_free; 0]

must give the same accelerations and the same reaction torques as the model derived by
causality for that mode.  Checked numerically at random parameters, states and inputs.
"""

import itertools

import numpy as np
import pytest
import sympy as sp

from gearbox_models.modes import (
    FREE,
    GEAR,
    INPUT_LOCKED,
    OUTPUT_LOCKED,
    analyse_mode,
    default_gearbox,
    slip_speed_outputs,
)
from gearbox_models.seven_speed import SHIFT_ELEMENTS, inertia_element

RNG = np.random.default_rng(7)
FULL_STATES = ("R3", "C2", "R2")


@pytest.fixture(scope="module")
def reference():
    model = default_gearbox().derive()
    U = sp.Matrix(slip_speed_outputs(model)).jacobian(model.states)
    return model, model.mass_matrix, model.input_matrix, U


def _modes_with_dynamics():
    out = []
    for k in (1, 2, 3):
        for locked in itertools.combinations(SHIFT_ELEMENTS, k):
            out.append(frozenset(locked))
    return out


def _random_values(model_symbols):
    vals = {}
    for s in model_symbols:
        if s.name.startswith("h"):
            vals[s] = RNG.uniform(0.7, 3.0)
        elif s.name.startswith("I_"):
            vals[s] = RNG.uniform(0.005, 0.05)
        else:
            vals[s] = RNG.uniform(-300, 300)
    return vals


@pytest.mark.parametrize("locked", _modes_with_dynamics(), ids=lambda s: "+".join(sorted(s)))
def test_causal_mode_matches_constraint_view(reference, locked):
    full, A, B, U = reference
    analysis = analyse_mode(locked)
    if analysis.model is None:
        # over-constrained: the constraint rows must then be redundant (rank-deficient) or contradict
        U_L = U[[SHIFT_ELEMENTS.index(n) for n in sorted(locked)], :]
        vals = _random_values(U_L.free_symbols)
        assert np.linalg.matrix_rank(np.array(U_L.subs(vals), dtype=float)) < len(locked)
        return
    model = analysis.model
    names = [sp.Symbol(f"tau_{n}") for n in SHIFT_ELEMENTS] + [sp.Symbol("tau_out"), sp.Symbol("tau_in")]
    symbols = set(full.parameters) | set(names) | set(model.states)
    vals = _random_values(symbols)
    idx_l = [SHIFT_ELEMENTS.index(n) for n in SHIFT_ELEMENTS if n in locked]
    idx_f = [j for j in range(8) if j not in idx_l]
    An = np.array(A.subs(vals), dtype=float)
    Bn = np.array(B.subs(vals), dtype=float)
    Un = np.array(U.subs(vals), dtype=float)
    tau = np.array([vals[s] for s in names])
    kkt = np.block([[An, -Bn[:, idx_l]], [Un[idx_l, :], np.zeros((len(idx_l), len(idx_l)))]])
    rhs = np.concatenate([Bn[:, idx_f] @ tau[idx_f], np.zeros(len(idx_l))])
    sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
    xdot_ref, tau_l_ref = sol[:3], sol[3:]
    # the causal model, evaluated numerically: solve M xdot = f, then map to R3, C2, R2
    M = np.array(model.mass_matrix.subs(vals), dtype=float)
    f = np.array(model.forcing.subs(vals), dtype=float).ravel()
    xd = np.linalg.solve(M, f) if model.n_states else np.zeros(0)
    sub = {**vals, **dict(zip(model.state_derivatives, xd, strict=True))}
    speeds = sp.Matrix([model.flow(inertia_element(m)) for m in FULL_STATES])
    jac = np.array(speeds.jacobian(model.states).subs(vals), dtype=float) if model.n_states else np.zeros((3, 0))
    np.testing.assert_allclose(jac @ xd, xdot_ref, rtol=1e-9, atol=1e-9 * max(1, np.abs(xdot_ref).max()))
    for n, ref in zip([SHIFT_ELEMENTS[i] for i in idx_l], tau_l_ref, strict=True):
        bond = model.graph.bonds_of(n)[0].name
        got = float(model.implicit_outputs[("e", bond)].subs(sub))
        assert got == pytest.approx(ref, rel=1e-8, abs=1e-8 * max(1.0, abs(ref))), n


def test_every_gear_of_the_table_is_one_dof():
    from gearbox_models.seven_speed import SHIFT_TABLE

    for gear, locked in SHIFT_TABLE.items():
        a = analyse_mode(locked)
        assert a.kind == GEAR, gear
        assert a.dof == 1


def test_single_locks_leave_two_dof():
    for n in SHIFT_ELEMENTS:
        a = analyse_mode({n})
        assert (a.kind, a.dof) == (FREE, 2), n


def test_locked_input_and_output_are_not_gears():
    assert analyse_mode({"Cl3", "Br1"}).kind == INPUT_LOCKED
    assert analyse_mode({"Cl4", "Br1"}).kind == OUTPUT_LOCKED
    with pytest.raises(ValueError, match="input locked"):
        _ = analyse_mode({"Cl3", "Br1"}).ratio


def test_unknown_shift_element_is_rejected():
    with pytest.raises(ValueError, match=r"unknown shift element.*Cl9"):
        analyse_mode({"Cl9"})
