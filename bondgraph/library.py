"""Reference bond graphs: small textbook models and scalable chains.

They serve as examples, as hand-derivable references in the tests, and as benchmark
workloads.  Every function returns a validated :class:`~bondgraph.graph.BondGraph`.
"""

from __future__ import annotations

from collections.abc import Sequence

from .elements import GY, TF, C, I, OneJunction, R, Se, ZeroJunction
from .graph import BondGraph, Builder

__all__ = [
    "EXAMPLES",
    "damped_chain",
    "dc_motor_with_gear",
    "mass_spring_damper",
    "rigid_chain",
    "series_rlc",
    "two_inertias_geared",
    "two_inertias_shaft",
]


def mass_spring_damper() -> BondGraph:
    """Mass ``m`` [kg], spring ``k`` (compliance ``C_k`` [m/N]), damper ``d`` [N s/m], force ``e_F`` [N].

    :math:`m \\dot v = F - d v - q/C_k`, :math:`\\dot q = v`.
    """
    b = Builder("mass-spring-damper")
    b.add(Se("F"), OneJunction("v"), I("m", state="v"), C("k", state="x"), R("d"))
    b.bond("F", "v")
    for el in ("m", "k", "d"):
        b.bond("v", el)
    return b.build()


def series_rlc() -> BondGraph:
    """Voltage source ``e_V`` [V], resistor ``R_R`` [Ohm], inductor ``I_L`` [H], capacitor ``C_C`` [F] in series."""
    b = Builder("series-rlc")
    b.add(Se("V"), OneJunction("i"), R("R"), I("L", state="i_L"), C("C", state="q_C"))
    b.bond("V", "i")
    for el in ("R", "L", "C"):
        b.bond("i", el)
    return b.build()


def dc_motor_with_gear() -> BondGraph:
    """DC motor (GY, constant ``r_K`` [N m/A]) driving a load through a gear (TF ``n_G``).

    Electrical side: voltage ``e_V``, resistance ``R_Ra``, inductance ``I_La``.  Mechanical:
    rotor inertia ``I_Jm`` rigidly geared to load inertia ``I_Jl`` (derivative causality),
    bearing friction ``R_b`` on the load.  Two states: current and motor speed.
    """
    b = Builder("dc-motor-gear")
    b.add(
        Se("V"), OneJunction("i"), R("Ra"), I("La", state="i_a"), GY("K"),
        OneJunction("wm"), I("Jm", state="w_m"), TF("G"), OneJunction("wl"), I("Jl", state="w_l"), R("b"),
    )
    b.bond("V", "i")
    b.bond("i", "Ra")
    b.bond("i", "La")
    b.bond("i", "K.p1")
    b.bond("K.p2", "wm")
    b.bond("wm", "Jm")
    b.bond("wm", "G.p1")
    b.bond("G.p2", "wl")
    b.bond("wl", "Jl")
    b.bond("wl", "b")
    return b.prefer_states("La", "Jm").build()


def two_inertias_geared() -> BondGraph:
    """Torque ``e_T`` on ``I_J1``, geared by ``n_G`` (``w2 = n w1``) to ``I_J2``: one state.

    :math:`(J_1 + n^2 J_2)\\,\\dot w_1 = T`.
    """
    b = Builder("two-inertias-geared")
    b.add(Se("T"), OneJunction("w1"), I("J1", state="w1"), TF("G"), OneJunction("w2"), I("J2", state="w2"))
    b.bond("T", "w1")
    b.bond("w1", "J1")
    b.bond("w1", "G.p1")
    b.bond("G.p2", "w2")
    b.bond("w2", "J2")
    return b.build()


def two_inertias_shaft() -> BondGraph:
    """Torque ``e_T`` on ``I_J1``, joined to ``I_J2`` by a shaft of compliance ``C_k`` and damping ``R_d``.

    Three states: both speeds and the shaft twist.
    """
    b = Builder("two-inertias-shaft")
    b.add(
        Se("T"), OneJunction("w1"), I("J1", state="w1"), ZeroJunction("tw"), OneJunction("dw"),
        C("k", state="theta"), R("d"), OneJunction("w2"), I("J2", state="w2"),
    )
    b.bond("T", "w1")
    b.bond("w1", "J1")
    b.bond("w1", "tw")
    b.bond("tw", "w2")
    b.bond("tw", "dw")
    b.bond("dw", "k")
    b.bond("dw", "d")
    b.bond("w2", "J2")
    return b.build()


def damped_chain(n: int) -> BondGraph:
    """``n`` inertias in a row, each neighbour pair joined by a damper (``n`` states)."""
    b = Builder(f"damped-chain-{n}")
    b.add(Se("T"))
    for k in range(n):
        b.add(OneJunction(f"w{k}"), I(f"J{k}", state=f"w{k}"))
        b.bond(f"w{k}", f"J{k}")
        if k:
            b.add(ZeroJunction(f"s{k}"), R(f"d{k}"))
            b.bond(f"w{k - 1}", f"s{k}")
            b.bond(f"s{k}", f"w{k}")
            b.bond(f"s{k}", f"d{k}")
    b.bond("T", "w0")
    return b.build()


def rigid_chain(n: int, ratios: Sequence[object] | None = None, *, alternating: bool = False) -> BondGraph:
    """``n`` inertias rigidly coupled by transformers: one state, ``n - 1`` in derivative causality.

    Parameters
    ----------
    n
        Number of inertias ``J0 .. J{n-1}`` (symbols ``I_Jk`` [kg m^2], states ``wk``).
    ratios
        The ``n - 1`` ratios of the transformers ``G1 .. G{n-1}`` (numbers, expressions or
        text); default the symbols ``n_Gk``.
    alternating
        Reverse every odd transformer (power enters it from ``w{k}`` and leaves to
        ``w{k-1}``), so that ``w{k-1} = n_Gk w{k}``; by default every transformer points
        forward, ``w{k} = n_Gk w{k-1}``.

    Notes
    -----
    The reflected inertia on ``w0`` is :math:`\\sum_k I_k \\prod_{j \\le k} g_j^2` with
    :math:`g_j = n_j` forward and :math:`1/n_j` reversed.
    """
    if ratios is not None and len(ratios) != n - 1:
        raise ValueError(f"rigid_chain({n}): expected {n - 1} ratios, found {len(ratios)}")
    b = Builder(f"rigid-chain-{n}")
    b.add(Se("T"))
    for k in range(n):
        b.add(OneJunction(f"w{k}"), I(f"J{k}", state=f"w{k}"))
        b.bond(f"w{k}", f"J{k}")
        if k:
            b.add(TF(f"G{k}", ratio=None if ratios is None else ratios[k - 1]))
            if alternating and k % 2:
                b.bond(f"w{k}", f"G{k}.p1")
                b.bond(f"G{k}.p2", f"w{k - 1}")
            else:
                b.bond(f"w{k - 1}", f"G{k}.p1")
                b.bond(f"G{k}.p2", f"w{k}")
    b.bond("T", "w0")
    return b.build()


EXAMPLES = {
    "mass-spring-damper": mass_spring_damper,
    "series-rlc": series_rlc,
    "dc-motor-gear": dc_motor_with_gear,
    "two-inertias-geared": two_inertias_geared,
    "two-inertias-shaft": two_inertias_shaft,
}
"""Name -> factory of the small reference models (used by ``bondshift derive``)."""
