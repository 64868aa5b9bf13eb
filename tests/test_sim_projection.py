"""State projection at a mode switch: energy closes on a gear train whose state sits on a light member.

Issue 17 item 10: the new mode's state used to be read from the old speeds of its state
elements.  At a located lock-up a slip of about (event tolerance x slip rate) is left; read
on a light member (here the ring, 0.002 kg m^2), that slip moved the heavy carrier and load
and the stored energy differed from the integrated storage power by 5e-6 of it.  The state is
now the kinetic-energy-metric projection of the old speeds onto the new kinematics
(:meth:`simulator.plant.ModePlant.project`).
"""

import numpy as np
import pytest

from bondgraph import Builder, I, OneJunction, R, Se
from gearbox_models.gearbox import Gearbox, brake, clutch, inertia_pairs, simple_set, table_pairs
from simulator import Command, FrictionSpec, HybridPlant, HybridSimulator
from simulator.plant import ModePlant, Projection

INERTIAS = {"S": 0.01, "R": 0.002, "C": 0.03}  # kg m^2: the ring is the light member
LOAD = 0.5  # kg m^2
RATIO_1 = 1 + 72 / 30  # first gear: ring braked, sun in, carrier out


def two_speed(preferred: str) -> Gearbox:
    """One simple set: brake B on the ring (1st, 3.4), clutch K sun-carrier (2nd, direct)."""
    return Gearbox("two-speed", (simple_set("set", sun="S", ring="R", carrier="C", teeth={"sun": 30, "ring": 72}),),
                   (brake("B", "R"), clutch("K", "S", "C")), input="S", output="C",
                   inertias=inertia_pairs(INERTIAS), shift_table=table_pairs({"1": ["B"], "2": ["K"]}),
                   preferred_states=(preferred,))


def bench(preferred: str) -> HybridPlant:
    """The gearbox between an input torque ``tau_in`` and a load inertia with a damper."""
    b = Builder(f"bench_{preferred}")
    ports = b.instance(two_speed(preferred).component(), "gb")
    b.add(Se("T_in", effort="tau_in", signals=("tau_in",)), OneJunction("load"), I("J_L", inertia=LOAD, state="w_L"),
          R("d", resistance=0.01))
    b.bond("T_in", ports["input"])
    b.bond(ports["output"], "load")
    b.bond("load", "J_L")
    b.bond("load", "d")
    friction = {"gb.B": FrictionSpec.coulomb(1.2), "gb.K": FrictionSpec.coulomb(1.2)}
    return HybridPlant(b.build(), friction, {}, ["tau_in"])


@pytest.fixture(scope="module", params=["R", "S"])
def plant(request):
    return bench(request.param)


def shift(plant: HybridPlant):
    """1 -> 2: B released on a ramp (breaks loose), K applied at 2000 N m/s until it locks."""
    def ctrl(meas):
        t = meas.time
        return Command({"tau_in": 50.0}, {"gb.B": max(0.0, 200.0 - 1000.0 * t), "gb.K": 2000.0 * t})

    w_in = 300.0
    start = {"gb.set.I_S": w_in, "gb.set.I_C": w_in / RATIO_1, "gb.set.I_R": 0.0, "J_L": w_in / RATIO_1}
    return HybridSimulator(plant, dt=0.01).run(0.3, start, {"gb.B"}, ctrl, initial_capacity={"gb.B": 200.0})


def closure(plant: HybridPlant, out) -> float:
    """(stored energy change + energy into every other one-port) / initial stored energy."""
    storage = {f"E({n})" for n in plant.storage}
    others = sum(v for k, v in out.energy.items() if k not in storage)
    return (out.energy_final_stored - out.energy_initial_stored + others) / out.energy_initial_stored


def test_the_ring_state_is_what_the_test_is_about(plant):
    assert plant.mode(frozenset({"gb.K"})).state_elements in (("gb.set.I_R",), ("gb.set.I_S",))
    assert "gb.set.I_C" not in plant.mode(frozenset()).state_elements


def test_energy_closes_over_the_shift(plant):
    out = shift(plant)
    assert [(s.element, s.new) for s in out.mode_switches] == [("gb.B", "slipping"), ("gb.K", "locked")]
    assert abs(closure(plant, out)) < 1e-6
    assert out.energy["E(gb.K)"] > 0 and out.energy["E(gb.B)"] > 0


def test_reading_the_state_without_projection_breaks_the_closure(plant, monkeypatch):
    """The bug, reproduced: the plain read of the old speeds leaves 5e-6 (ring) / 1.1e-5 (sun) unbalanced."""
    monkeypatch.setattr(ModePlant, "project", lambda self, storage, u: Projection(self.state_from(storage), 0.0, 0.0))
    assert abs(closure(plant, shift(plant))) > 2e-6


def test_the_energy_booked_at_a_coulomb_lock_up_is_second_order(plant, monkeypatch):
    """The projection's loss is 1/2 |dv|^2_M for a residual slip of ~1e-4 rad/s: far below the promise."""
    losses = []
    original = ModePlant.project

    def spy(self, storage, u):
        result = original(self, storage, u)
        losses.append(result.energy_loss)
        return result

    monkeypatch.setattr(ModePlant, "project", spy)
    out = shift(plant)
    assert losses and all(loss >= -1e-12 for loss in losses)
    assert sum(losses) < 1e-9 * out.energy_initial_stored


def _speeds(mode: ModePlant, x) -> dict[str, float]:
    v, _ = mode.inertia_kinematics(x, np.zeros(1))
    return dict(zip(mode.plant.inertias, v, strict=True))


def test_projection_is_exact_when_the_old_speeds_satisfy_the_new_constraints(plant):
    """Speeds of the locked gear projected onto the same mode or a freer one: the state does not change."""
    first, free = plant.mode(frozenset({"gb.B"})), plant.mode(frozenset())
    x = np.array([300.0] * first.n_x)
    storage = _speeds(first, x)
    for target in (first, free):
        p = target.project(storage, np.zeros(1))
        np.testing.assert_array_equal(p.state, target.state_from(storage))
        assert p.speed_change == 0.0 and abs(p.energy_loss) < 1e-9


def test_projection_conserves_generalized_momentum_and_removes_kinetic_energy(plant):
    """Speeds 2 rad/s off the locked kinematics: the projection satisfies them, K^T M v is unchanged."""
    locked = plant.mode(frozenset({"gb.K"}))
    storage = {"gb.set.I_S": 102.0, "gb.set.I_R": 99.0, "gb.set.I_C": 100.0, "J_L": 100.0}
    p = locked.project(storage, np.zeros(1))
    v_new, K = locked.inertia_kinematics(p.state, np.zeros(1))
    v_old = np.array([storage[n] for n in plant.inertias])
    m = np.array([plant.storage_parameter[n] for n in plant.inertias])
    assert np.ptp(v_new) < 1e-12 * abs(v_new[0])  # K locked: every member turns with the load
    np.testing.assert_allclose(K.T @ (m * v_new), K.T @ (m * v_old), rtol=1e-13)
    assert p.energy_loss == pytest.approx(0.5 * np.dot(m, (v_old - v_new) ** 2), rel=1e-9)
    assert p.energy_loss > 0 and p.speed_change == pytest.approx(np.max(np.abs(v_new - v_old)))
    plain = _speeds(locked, locked.state_from(storage))  # the old read: the state element's speed for all
    assert np.dot(m, np.array(list(plain.values()))) != pytest.approx(np.dot(m, v_old), rel=1e-6)
