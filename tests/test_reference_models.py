"""Hand-derived reference models compared symbolically with the derivation.

Each test writes down the equations by hand (Newton / Kirchhoff on the physical system,
not on the bond graph) and checks ``sympy.simplify(expected - got) == 0`` for the mass
matrix, the forcing, the explicit right-hand side, and for selected outputs: the states
chosen, which storage is in derivative causality, and reaction efforts.
"""

from __future__ import annotations

import pytest
import sympy as sp

from bondgraph import TF, Builder, I, OneJunction, Se, Sf, ZeroJunction
from bondgraph.library import (
    dc_motor_with_gear,
    mass_spring_damper,
    series_rlc,
    two_inertias_geared,
    two_inertias_shaft,
)

S = sp.Symbol


def assert_zero(expr, what: str = "") -> None:
    """``simplify(expr) == 0`` for a scalar or every entry of a matrix."""
    if isinstance(expr, sp.MatrixBase):
        for i, entry in enumerate(expr):
            assert sp.simplify(entry) == 0, f"{what} entry {i}: {entry}"
    else:
        assert sp.simplify(expr) == 0, f"{what}: {expr}"


def assert_equal(expected, got, what: str = "") -> None:
    if isinstance(expected, sp.MatrixBase):
        assert expected.shape == got.shape, f"{what}: shape {got.shape}, expected {expected.shape}"
    assert_zero(sp.sympify(expected) - got, what)


def assert_model(model, states, M, f) -> None:
    assert model.states == tuple(states)
    assert_equal(sp.Matrix(M), model.mass_matrix, "mass matrix")
    assert_equal(sp.Matrix(f), model.forcing, "forcing")
    assert_equal(sp.Matrix(M).LUsolve(sp.Matrix(f)), model.rhs, "rhs")


def energy_balance(model) -> sp.Expr:
    return model.time_derivative(model.stored_energy()) - (model.source_power() - model.dissipation())


# --- mass-spring-damper --------------------------------------------------------------------------
def test_mass_spring_damper():
    g = mass_spring_damper()
    m = g.derive()
    I_m, C_k, R_d, F, v, x = S("I_m"), S("C_k"), S("R_d"), S("e_F"), S("v"), S("x")
    # m dv/dt = F - d v - x / C,  dx/dt = v
    assert_model(m, [v, x], [[I_m, 0], [0, 1]], [F - R_d * v - x / C_k, v])
    assert dict(g.causality().storage_causality) == {"m": "integral", "k": "integral"}
    assert m.inputs == (F,)
    assert m.parameters == (C_k, I_m, R_d)
    assert_equal(x / C_k, m.effort("k"), "spring force")
    assert_equal(R_d * v, m.effort("d"), "damper force")
    assert_equal(v, m.flow("d"))
    assert_equal(I_m * v**2 / 2 + x**2 / (2 * C_k), m.stored_energy())
    assert_equal(R_d * v**2, m.dissipation())
    assert_zero(energy_balance(m))
    assert m.is_linear


def test_mass_spring_damper_state_space():
    m = mass_spring_damper().derive()
    ss = m.state_space()
    I_m, C_k, R_d = S("I_m"), S("C_k"), S("R_d")
    assert_equal(sp.Matrix([[-R_d / I_m, -1 / (C_k * I_m)], [1, 0]]), ss.A)
    assert_equal(sp.Matrix([[1 / I_m], [0]]), ss.B)
    assert ss.state_names == ("v", "x") and ss.input_names == ("e_F",)


# --- series RLC ----------------------------------------------------------------------------------
def test_series_rlc():
    m = series_rlc().derive()
    L, Cc, Rr, V, i, q = S("I_L"), S("C_C"), S("R_R"), S("e_V"), S("i_L"), S("q_C")
    # L di/dt = V - R i - q / C,  dq/dt = i
    assert_model(m, [i, q], [[L, 0], [0, 1]], [V - Rr * i - q / Cc, i])
    assert_equal(q / Cc, m.effort("C"), "capacitor voltage")
    assert_equal(Rr * i, m.effort("R"), "resistor voltage")
    assert_equal(V * i, m.source_power())
    assert_zero(energy_balance(m))


# --- DC motor with gear ----------------------------------------------------------------------------
def test_dc_motor_with_gear():
    g = dc_motor_with_gear()
    m = g.derive()
    La, Ra, K, Jm, Jl, n, b = (S(s) for s in ("I_La", "R_Ra", "r_K", "I_Jm", "I_Jl", "n_G", "R_b"))
    V, i, w = S("e_V"), S("i_a"), S("w_m")
    # La di/dt = V - Ra i - K w;  (Jm + n^2 Jl) dw/dt = K i - n^2 b w  (load speed n w)
    assert_model(m, [i, w], [[La, 0], [0, Jm + n**2 * Jl]], [V - Ra * i - K * w, K * i - n**2 * b * w])
    cg = g.causality()
    assert cg.states == ("La", "Jm")
    assert dict(cg.storage_causality) == {"La": "integral", "Jm": "integral", "Jl": "derivative"}
    assert cg.derivative_storage == ("Jl",)
    dw = m.rhs[1]
    assert_equal(n * w, m.flow("Jl"), "load speed")
    assert_equal(Jl * n * dw, m.effort("Jl"), "reaction torque of the load inertia")
    assert_equal(K * w, m.bond_effort("b4"), "back emf (GY e1 = r f2)")
    assert_equal(K * i, m.bond_effort("b5"), "motor torque (GY e2 = r f1)")
    # TF: e1 = n e2, f2 = n f1
    assert_equal(n * m.bond_effort("b8"), m.bond_effort("b7"), "gear torque")
    assert_equal(n * m.bond_flow("b7"), m.bond_flow("b8"), "gear speed")
    assert_equal(b * n**2 * w**2 + Ra * i**2, m.dissipation())
    assert_zero(energy_balance(m))


# --- two inertias, rigid gear --------------------------------------------------------------------
def test_two_inertias_geared_reduced_inertia():
    g = two_inertias_geared()
    m = g.derive()
    J1, J2, n, T, w1 = S("I_J1"), S("I_J2"), S("n_G"), S("e_T"), S("w1")
    assert_model(m, [w1], [[J1 + n**2 * J2]], [T])
    assert g.causality().derivative_storage == ("J2",)
    assert_equal(n * w1, m.flow("J2"))
    # the reaction torque that accelerates J2, and the torque J1 feels through the mesh
    assert_equal(J2 * n * T / (J1 + n**2 * J2), m.effort("J2"))
    assert_equal(J2 * n**2 * T / (J1 + n**2 * J2), m.bond_effort("b3"))
    assert_equal((J1 + n**2 * J2) * w1**2 / 2, m.stored_energy())
    assert_zero(energy_balance(m))


def test_two_inertias_geared_with_the_other_state_preferred():
    g0 = two_inertias_geared()
    b = Builder("geared-other")
    b.add(*g0.elements.values())
    for bond in g0.bonds:
        b.bond(bond.tail, bond.head, name=bond.name)
    g = b.prefer_states("J2").build()
    m = g.derive()
    J1, J2, n, T, w2 = S("I_J1"), S("I_J2"), S("n_G"), S("e_T"), S("w2")
    # w1 = w2 / n: (J2 + J1 / n^2) dw2/dt = T / n
    assert g.causality().derivative_storage == ("J1",)
    assert_model(m, [w2], [[J2 + J1 / n**2]], [T / n])


# --- two inertias, compliant shaft ---------------------------------------------------------------
def test_two_inertias_compliant_shaft():
    g = two_inertias_shaft()
    m = g.derive()
    J1, J2, Ck, d, T = S("I_J1"), S("I_J2"), S("C_k"), S("R_d"), S("e_T")
    w1, th, w2 = S("w1"), S("theta"), S("w2")
    shaft = th / Ck + d * (w1 - w2)  # torque transmitted by the shaft
    assert_model(m, [w1, th, w2], sp.diag(J1, 1, J2), [T - shaft, w1 - w2, shaft])
    assert set(g.causality().storage_causality.values()) == {"integral"}
    assert_equal(shaft, m.bond_effort("b4"), "shaft torque on J2")
    assert_equal(th / Ck, m.effort("k"))
    assert_equal(w1 - w2, m.flow("d"), "twist rate")
    assert_equal(d * (w1 - w2) ** 2, m.dissipation())
    assert_zero(energy_balance(m))


# --- planetary gear set --------------------------------------------------------------------------
h = sp.Symbol("h", positive=True)  # ring/sun tooth ratio


def planetary(torques: tuple[str, ...] = ("s", "r", "c")):
    """Sun, ring and carrier with inertias; w_c = (w_s + h w_r)/(1 + h) through a 0-junction."""
    b = Builder("planetary")
    for member in ("s", "r", "c"):
        b.add(OneJunction(member), I(f"J{member}", state=f"w_{member}"))
        b.bond(member, f"J{member}")
    for member in torques:
        b.add(Se(f"T{member}"))
        b.bond(f"T{member}", member)
    b.add(TF("Gs", ratio=1 / (1 + h)), TF("Gr", ratio=h / (1 + h)), ZeroJunction("mesh"))
    b.bond("s", "Gs.p1", name="sun_mesh")
    b.bond("Gs.p2", "mesh", name="sun_part")
    b.bond("r", "Gr.p1", name="ring_mesh")
    b.bond("Gr.p2", "mesh", name="ring_part")
    b.bond("mesh", "c", name="carrier_mesh")
    return b.build()


def test_planetary_equations():
    g = planetary()
    m = g.derive()
    Js, Jr, Jc = S("I_Js"), S("I_Jr"), S("I_Jc")
    Ts, Tr, Tc = S("e_Ts"), S("e_Tr"), S("e_Tc")
    ws, wr = S("w_s"), S("w_r")
    k = 1 / (1 + h)
    # Newton on each member with the mesh force F on the carrier: the carrier's equation
    #   Jc dwc/dt = Tc - F,  the sun and ring receive k F and h k F
    M = sp.Matrix([[Js + k**2 * Jc, k**2 * h * Jc], [k**2 * h * Jc, Jr + k**2 * h**2 * Jc]])
    f = sp.Matrix([Ts + k * Tc, Tr + h * k * Tc])
    assert_model(m, [ws, wr], M, f)
    cg = g.causality()
    assert cg.states == ("Js", "Jr")
    assert dict(cg.storage_causality) == {"Js": "integral", "Jr": "integral", "Jc": "derivative"}
    assert m.n_states == 2


def test_planetary_kinematics_and_torques():
    m = planetary().derive()
    ws, wr, wc = m.flow("Js"), m.flow("Jr"), m.flow("Jc")
    assert ws == S("w_s") and wr == S("w_r")
    # Willis: w_s + h w_r = (1 + h) w_c
    assert_zero(ws + h * wr - (1 + h) * wc, "Willis relation")
    assert_zero(m.bond_flow("carrier_mesh") - wc)
    # torques the mesh exerts on sun and ring: T_s = T_r / h, and they add up to the carrier's
    t_sun, t_ring, t_carrier = (m.bond_effort(b) for b in ("sun_mesh", "ring_mesh", "carrier_mesh"))
    assert_zero(t_sun - t_ring / h, "T_s = T_r / h")
    assert_zero(t_sun + t_ring - t_carrier, "torque balance of the planet carrier")
    # the derivative-causality carrier inertia: its effort is the reaction Jc dwc/dt
    dwc = (m.rhs[0] + h * m.rhs[1]) / (1 + h)
    assert_zero(m.effort("Jc") - S("I_Jc") * dwc, "reaction torque of the carrier inertia")
    # power is conserved through the mesh (no losses in the gear set)
    assert_zero(t_sun * ws + t_ring * wr - t_carrier * wc)
    assert_zero(energy_balance(m))


def test_planetary_with_the_ring_held():
    """A zero-flow source on the ring: one state, the ring's holding torque is an output."""
    b = Builder("planetary-ring-held")
    g0 = planetary()
    b.add(*g0.elements.values(), Sf("ground", flow=0))
    for bond in g0.bonds:
        b.bond(bond.tail, bond.head, name=bond.name)
    b.bond("ground", "r", name="hold")
    g = b.build()
    m = g.derive()
    Js, Jc, Ts, Tr, Tc, ws = (S(n) for n in ("I_Js", "I_Jc", "e_Ts", "e_Tr", "e_Tc", "w_s"))
    k = 1 / (1 + h)
    assert_model(m, [ws], [[Js + k**2 * Jc]], [Ts + k * Tc])
    cg = g.causality()
    assert cg.states == ("Js",)
    assert cg.derivative_storage == ("Jr", "Jc")
    assert m.flow("Jr") == 0
    assert_zero(m.flow("Jc") - k * ws)
    dws = m.rhs[0]
    # ring at rest: Tr + T_hold = torque the mesh takes from the ring = h * (Ts - Js dws/dt)
    assert_zero(m.effort("ground") - (h * (Ts - Js * dws) - Tr), "holding torque on the ring")
    assert_zero(m.effort("Jr"), "no torque accelerates the held ring")
    assert_zero(m.source_power() - (Ts * ws + Tc * k * ws), "the ground does no work")
    assert_zero(energy_balance(m))


# --- energy (momentum) states ----------------------------------------------------------------------
CASES = {
    "mass-spring-damper": mass_spring_damper,
    "series-rlc": series_rlc,
    "dc-motor-gear": dc_motor_with_gear,
    "two-inertias-geared": two_inertias_geared,
    "two-inertias-shaft": two_inertias_shaft,
    "planetary": planetary,
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_energy_form_agrees_with_flow_form(name):
    g = CASES[name]()
    flow, energy = g.derive(), g.derive(states="energy")
    assert flow.state_form == "flow" and energy.state_form == "energy"
    assert flow.state_elements == energy.state_elements
    scale, sub = [], {}
    for x, p, el_name in zip(flow.states, energy.states, flow.state_elements, strict=True):
        el = g.elements[el_name]
        if isinstance(el, I):
            assert p == S(f"p_{el_name}")
            sub[p] = el.parameter * x  # p = I w
            scale.append(el.parameter)
        else:
            assert p == x  # a compliance keeps its displacement
            scale.append(1)
    D = sp.diag(*scale)
    # M_e dp/dt = f_e(p) with p = D w is the flow form M_f dw/dt = f_f(w)
    assert_equal(flow.mass_matrix, (energy.mass_matrix * D).xreplace(sub), "M_e D = M_f")
    assert_equal(flow.forcing, energy.forcing.xreplace(sub), "f_e(D w) = f_f(w)")
    assert_equal(D * flow.rhs, energy.rhs.xreplace(sub), "dp/dt = D dw/dt")
    for b in g.bonds:
        assert_zero(flow.bond_effort(b.name) - energy.bond_effort(b.name).xreplace(sub), f"e[{b.name}]")
        assert_zero(flow.bond_flow(b.name) - energy.bond_flow(b.name).xreplace(sub), f"f[{b.name}]")
    assert_zero(flow.stored_energy() - energy.stored_energy().xreplace(sub))
    assert_zero(energy_balance(energy))


def test_mass_spring_damper_energy_form_by_hand():
    m = mass_spring_damper().derive(states="energy")
    I_m, C_k, R_d, F, p, x = S("I_m"), S("C_k"), S("R_d"), S("e_F"), S("p_m"), S("x")
    # dp/dt = F - d p/m - x/C,  dx/dt = p/m
    assert_model(m, [p, x], sp.eye(2), [F - R_d * p / I_m - x / C_k, p / I_m])
