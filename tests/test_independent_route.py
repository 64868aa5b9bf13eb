"""The same models derived by a route that never looks at the bond graph.

Kinematics are written by hand as ``w = J(x) xdot`` (the speed of every inertia in terms of
the independent coordinates).  Two routes then give the equations of motion:

* virtual power: ``M = J^T diag(I) J`` and generalised forces ``Q = J^T tau``;
* Lagrange: ``d/dt dL/dqdot - dL/dq + dD/dqdot = Q`` with kinetic co-energy ``T``,
  potential ``V`` (springs, capacitors) and Rayleigh dissipation ``D`` (dampers, resistors),
  differentiated symbolically here, row by row.

Both are compared with :meth:`BondGraph.derive` entry by entry (``simplify(a - b) == 0``).
"""

from __future__ import annotations

import pytest
import sympy as sp

from bondgraph import TF, Builder, I, OneJunction, R, Se, Sf, Switched, ZeroJunction
from bondgraph.library import (
    damped_chain,
    dc_motor_with_gear,
    mass_spring_damper,
    rigid_chain,
    two_inertias_geared,
    two_inertias_shaft,
)

S = sp.Symbol


def assert_same(expected: sp.Matrix, got: sp.Matrix, what: str) -> None:
    assert expected.shape == got.shape, f"{what}: shape {got.shape}, expected {expected.shape}"
    for i, (a, b) in enumerate(zip(expected, got, strict=True)):
        assert sp.simplify(a - b) == 0, f"{what} entry {i}: expected {a}, derived {b}"


def virtual_power(J: sp.Matrix, inertias: list, torques: list) -> tuple[sp.Matrix, sp.Matrix]:
    """``M = J^T diag(I) J`` and ``Q = J^T tau`` for rigid kinematics ``w = J x``."""
    return J.T * sp.diag(*inertias) * J, J.T * sp.Matrix(torques)


def lagrange(q: list, qd: list, T: sp.Expr, V: sp.Expr = 0, D: sp.Expr = 0, Q: list | None = None):
    """``A qdd = b`` from Lagrange's equations with Rayleigh dissipation (no time dependence)."""
    L = T - V
    Q = Q or [0] * len(q)
    n = len(q)
    A = sp.zeros(n, n)
    b = sp.zeros(n, 1)
    for i in range(n):
        p = sp.diff(L, qd[i])  # generalised momentum
        for j in range(n):
            A[i, j] = sp.diff(p, qd[j])
        # d/dt p = sum_j dp/dqd_j qdd_j + sum_j dp/dq_j qd_j
        b[i] = Q[i] + sp.diff(L, q[i]) - sp.diff(D, qd[i]) - sum(sp.diff(p, q[j]) * qd[j] for j in range(n))
    return A, b


# --- rigid gear trains: virtual power and Lagrange -----------------------------------------------
def test_two_inertias_geared():
    J1, J2, n, T, w1 = S("I_J1"), S("I_J2"), S("n_G"), S("e_T"), S("w1")
    m = two_inertias_geared().derive()
    J = sp.Matrix([[1], [n]])  # w = (w1, n w1)
    M, Q = virtual_power(J, [J1, J2], [T, 0])
    assert_same(M, m.mass_matrix, "M")
    assert_same(Q, m.forcing, "f")
    A, b = lagrange([S("phi1")], [w1], (J1 * w1**2 + J2 * (n * w1) ** 2) / 2, Q=[T])
    assert_same(A, m.mass_matrix, "Lagrange M")
    assert_same(b, m.forcing, "Lagrange f")


@pytest.mark.parametrize("length", [2, 4, 6])
def test_rigid_chain_reflected_inertia(length):
    m = rigid_chain(length).derive()
    w0, T = S("w0"), S("e_T")
    ratios = [S(f"n_G{k}") for k in range(1, length)]
    gains = [sp.Integer(1)]
    for n in ratios:
        gains.append(gains[-1] * n)  # w_k = n_1 ... n_k w0
    J = sp.Matrix(gains)
    M, Q = virtual_power(J, [S(f"I_J{k}") for k in range(length)], [T] + [0] * (length - 1))
    assert m.states == (w0,)
    assert_same(M, m.mass_matrix, "M")
    assert_same(Q, m.forcing, "f")
    for k in range(length):
        assert sp.simplify(m.flow(f"J{k}") - gains[k] * w0) == 0


h = S("h", positive=True)


def planetary(ring_held: bool = False):
    b = Builder("planetary")
    for member in ("s", "r", "c"):
        b.add(OneJunction(member), I(f"J{member}", state=f"w_{member}"), Se(f"T{member}"))
        b.bond(member, f"J{member}")
        b.bond(f"T{member}", member)
    b.add(TF("Gs", ratio=1 / (1 + h)), TF("Gr", ratio=h / (1 + h)), ZeroJunction("mesh"))
    b.chain("s", "Gs.p1")
    b.chain("Gs.p2", "mesh")
    b.chain("r", "Gr.p1")
    b.chain("Gr.p2", "mesh", "c")
    if ring_held:
        b.add(Sf("ground", flow=0))
        b.bond("ground", "r")
    return b.build()


def test_planetary_by_virtual_power_and_lagrange():
    m = planetary().derive()
    Js, Jr, Jc, Ts, Tr, Tc = (S(n) for n in ("I_Js", "I_Jr", "I_Jc", "e_Ts", "e_Tr", "e_Tc"))
    ws, wr = S("w_s"), S("w_r")
    # Willis: w_c = (w_s + h w_r) / (1 + h)
    J = sp.Matrix([[1, 0], [0, 1], [1 / (1 + h), h / (1 + h)]])
    M, Q = virtual_power(J, [Js, Jr, Jc], [Ts, Tr, Tc])
    assert m.states == (ws, wr)
    assert_same(M, m.mass_matrix, "M")
    assert_same(Q, m.forcing, "f")
    wc = (ws + h * wr) / (1 + h)
    A, b = lagrange(
        [S("phi_s"), S("phi_r")], [ws, wr], (Js * ws**2 + Jr * wr**2 + Jc * wc**2) / 2,
        Q=[Ts + Tc / (1 + h), Tr + h * Tc / (1 + h)],  # virtual work of the member torques
    )
    assert_same(A, m.mass_matrix, "Lagrange M")
    assert_same(b, m.forcing, "Lagrange f")
    assert_same(A.LUsolve(b), m.rhs, "rhs")


def test_planetary_ring_held_by_virtual_power():
    m = planetary(ring_held=True).derive()
    Js, Jr, Jc, Ts, Tr, Tc = (S(n) for n in ("I_Js", "I_Jr", "I_Jc", "e_Ts", "e_Tr", "e_Tc"))
    J = sp.Matrix([[1], [0], [1 / (1 + h)]])  # w_r = 0
    M, Q = virtual_power(J, [Js, Jr, Jc], [Ts, Tr, Tc])
    assert_same(M, m.mass_matrix, "M")
    assert_same(Q, m.forcing, "f")


def clutch_pair():
    b = Builder("clutch-pair")
    b.add(
        Se("T"), OneJunction("w1"), I("J1", state="w1"), ZeroJunction("slip"), OneJunction("w2"),
        I("J2", state="w2"), R("d"),
        Switched("Cl", {"slipping": Se("Cl", effort="tau", signals=["tau"]), "locked": Sf("Cl", flow=0)}),
    )
    b.chain("T", "w1", "J1")
    b.chain("w1", "slip", "w2", "J2")
    b.bond("slip", "Cl")
    b.bond("w2", "d")
    return b.build()


def test_switched_clutch_by_virtual_power():
    g = clutch_pair()
    J1, J2, d, T, tau, w1, w2 = (S(n) for n in ("I_J1", "I_J2", "R_d", "e_T", "tau", "w1", "w2"))
    slipping = g.derive({"Cl": "slipping"})
    # two free inertias; the clutch torque tau acts on J1 against, on J2 along
    M, Q = virtual_power(sp.eye(2), [J1, J2], [T - tau, tau - d * w2])
    assert_same(M, slipping.mass_matrix, "slipping M")
    assert_same(Q, slipping.forcing, "slipping f")
    locked = g.derive({"Cl": "locked"})
    # w2 = w1
    M, Q = virtual_power(sp.Matrix([[1], [1]]), [J1, J2], [T, -d * w1])
    assert_same(M, locked.mass_matrix, "locked M")
    assert_same(Q, locked.forcing, "locked f")


# --- with springs and dampers: Lagrange with potential and Rayleigh dissipation ------------------
def test_mass_spring_damper_by_lagrange():
    m = mass_spring_damper().derive()
    I_m, C_k, R_d, F, v, x = S("I_m"), S("C_k"), S("R_d"), S("e_F"), S("v"), S("x")
    A, b = lagrange([x], [v], I_m * v**2 / 2, V=x**2 / (2 * C_k), D=R_d * v**2 / 2, Q=[F])
    # rows of the derivation: (v, x); the second is the kinematic equation dx/dt = v
    assert_same(sp.diag(A[0, 0], 1), m.mass_matrix, "M")
    assert_same(sp.Matrix([b[0], v]), m.forcing, "f")


def test_two_inertias_shaft_by_lagrange():
    m = two_inertias_shaft().derive()
    J1, J2, Ck, d, T = S("I_J1"), S("I_J2"), S("C_k"), S("R_d"), S("e_T")
    phi1, phi2, w1, w2, theta = S("phi1"), S("phi2"), S("w1"), S("w2"), S("theta")
    A, b = lagrange(
        [phi1, phi2], [w1, w2], (J1 * w1**2 + J2 * w2**2) / 2,
        V=(phi1 - phi2) ** 2 / (2 * Ck), D=d * (w1 - w2) ** 2 / 2, Q=[T, 0],
    )
    b = b.xreplace({phi1: theta + phi2})  # the twist is the state
    assert m.states == (w1, theta, w2)
    expected_M = sp.Matrix([[A[0, 0], 0, A[0, 1]], [0, 1, 0], [A[1, 0], 0, A[1, 1]]])
    assert_same(expected_M, m.mass_matrix, "M")
    assert_same(sp.Matrix([b[0], w1 - w2, b[1]]), m.forcing, "f")


@pytest.mark.parametrize("length", [2, 3, 5])
def test_damped_chain_by_lagrange(length):
    m = damped_chain(length).derive()
    ws = [S(f"w{k}") for k in range(length)]
    T = (sum(S(f"I_J{k}") * ws[k] ** 2 for k in range(length))) / 2
    D = sum(S(f"R_d{k}") * (ws[k - 1] - ws[k]) ** 2 for k in range(1, length)) / 2
    A, b = lagrange([S(f"phi{k}") for k in range(length)], ws, T, D=D, Q=[S("e_T")] + [0] * (length - 1))
    assert m.states == tuple(ws)
    assert_same(A, m.mass_matrix, "M")
    assert_same(b, m.forcing, "f")


def test_dc_motor_with_gear_by_lagrange():
    m = dc_motor_with_gear().derive()
    La, Ra, K, Jm, Jl, n, bb = (S(s) for s in ("I_La", "R_Ra", "r_K", "I_Jm", "I_Jl", "n_G", "R_b"))
    V, i, w = S("e_V"), S("i_a"), S("w_m")
    # coordinates: charge and motor angle; the load turns at n w.  The machine's coupling
    # forces (-K w on the circuit, K i on the rotor) do no net work: Q . qdot = 0 for them.
    T = La * i**2 / 2 + Jm * w**2 / 2 + Jl * (n * w) ** 2 / 2
    D = Ra * i**2 / 2 + bb * (n * w) ** 2 / 2
    A, b = lagrange([S("q"), S("phi")], [i, w], T, D=D, Q=[V - K * w, K * i])
    assert_same(A, m.mass_matrix, "M")
    assert_same(b, m.forcing, "f")
    assert_same(A.LUsolve(b), m.rhs, "rhs")


def test_lagrange_helper_is_not_trivially_equal():
    # the helper must detect a wrong model: a swapped ratio gives another mass matrix
    J1, J2, n, w1 = S("I_J1"), S("I_J2"), S("n_G"), S("w1")
    A, _ = lagrange([S("phi1")], [w1], (J1 * w1**2 + J2 * (w1 / n) ** 2) / 2)
    m = two_inertias_geared().derive()
    with pytest.raises(AssertionError):
        assert_same(A, m.mass_matrix, "M")
