"""Planetary components: derived kinematics satisfy the Willis relations, torques balance."""

import pytest
import sympy as sp

from bondgraph import Builder, ElementError, Se
from gearbox_models.planetary import ravigneaux, simple_planetary

h, h1, h2 = sp.symbols("h h1 h2")


def _closed(component, torques):
    b = Builder("closed")
    ports = b.instance(component, "g")
    for port in torques:
        b.add(Se(f"T_{port}", effort=f"tau_{port}", signals=(f"tau_{port}",)))
        b.bond(f"T_{port}", ports[port])
    return b.build()


def _speed(model, member_junction_inertia):
    return model.flow(member_junction_inertia)


def test_simple_set_willis_relation_and_two_states():
    model = _closed(simple_planetary(h), ["sun", "ring"]).derive()
    assert model.n_states == 2
    ws, wr, wc = (model.flow(f"g.I_{m}") for m in ("S", "R", "C"))
    assert sp.simplify(wc - (ws + h * wr) / (1 + h)) == 0
    assert model.causal_graph.storage_causality["g.I_C"] == "derivative"


def test_simple_set_torque_relations():
    """Massless members: the set's torques on sun, ring, carrier are T_s = T_r/h, T_c = -(T_s + T_r)."""
    b = Builder("massless")
    ports = b.instance(simple_planetary(h, inertias=False), "g")
    b.add(Se("T_c", effort="tau_c", signals=("tau_c",)))
    b.bond("T_c", ports["carrier"])
    from bondgraph import I

    b.add(I("Js", state="ws"), I("Jr", state="wr"))
    b.bond(ports["sun"], "Js")
    b.bond(ports["ring"], "Jr")
    model = b.build().derive()
    tau_c = sp.Symbol("tau_c")
    # static reaction: with the inertias' accelerations, torque into the set at sun and ring
    sub = dict.fromkeys(model.state_derivatives, 0)
    t_sun = model.implicit_outputs[("e", model.graph.bonds_of("Js")[0].name)].xreplace(sub)
    t_ring = model.implicit_outputs[("e", model.graph.bonds_of("Jr")[0].name)].xreplace(sub)
    assert sp.simplify(t_sun - t_ring / h) == 0
    assert sp.simplify(t_sun + t_ring - tau_c) == 0


def test_ravigneaux_relations():
    model = _closed(ravigneaux(h1, h2), ["carrier", "ring"]).derive()
    assert model.n_states == 2
    w = {m: model.flow(f"g.I_{m}") for m in ("S1", "S2", "C", "R")}
    assert sp.simplify(w["S2"] - ((1 + h2) * w["C"] - h2 * w["R"])) == 0
    assert sp.simplify(w["S1"] - ((1 - h2 / h1) * w["C"] + h2 / h1 * w["R"])) == 0


def test_ravigneaux_torque_relation_T_s2():
    """Thesis eq. 3.15, ``T_s2 = T_r/h2 + T_s1/h1``, for the torques applied to a massless set."""
    from bondgraph import I

    b = Builder("rav-static")
    ports = b.instance(ravigneaux(h1, h2, inertias=False), "g")
    for p in ("sun1", "sun2"):
        b.add(Se(f"T_{p}", effort=f"tau_{p}", signals=(f"tau_{p}",)))
        b.bond(f"T_{p}", ports[p])
    b.add(I("Jc", state="wc"), I("Jr", state="wr"))
    b.bond(ports["carrier"], "Jc")
    b.bond(ports["ring"], "Jr")
    model = b.build().derive()
    assert model.n_states == 2
    t_s1, t_s2 = sp.symbols("tau_sun1 tau_sun2")
    t_r = -model.effort("Jr")  # the ring pushes on the set with minus what the set applies to it
    assert sp.simplify(t_s2 - (t_r / h2 + t_s1 / h1)) == 0


def test_ports_must_be_complete():
    with pytest.raises(ElementError, match="missing \\['carrier'\\]"):
        simple_planetary(h, members={"sun": "S", "ring": "R"})
