"""Hybrid simulation on a two-inertia clutch: lock-up without chatter, break-loose, energy, momentum."""

import numpy as np
import pytest
import sympy as sp

from bondgraph import Builder, I, OneJunction, R, Se, Sf, Switched, ZeroJunction
from simulator import Command, FrictionSpec, HybridPlant, HybridSimulator, SimulationError

J1, J2, D2 = 0.2, 0.5, 0.05


def clutch_graph():
    b = Builder("clutch")
    clutch = Switched("K", {"slipping": Se("K", effort="tau_K", signals=("tau_K",)), "locked": Sf("K", flow=0)})
    b.add(Se("T", effort="tau_in", signals=("tau_in",)), OneJunction("w1"), I("J1", inertia=J1, state="w1"),
          ZeroJunction("s"), clutch, OneJunction("w2"), I("J2", inertia=J2, state="w2"), R("d", resistance=D2),
          Se("L", effort="tau_load", signals=("tau_load",)))
    b.bond("T", "w1")
    b.bond("w1", "J1")
    b.bond("w1", "s")
    b.bond("s", "K")
    b.bond("s", "w2")
    b.bond("w2", "J2")
    b.bond("w2", "d")
    b.bond("w2", "L")
    return b.build()


@pytest.fixture(scope="module")
def plant():
    return HybridPlant(clutch_graph(), {"K": FrictionSpec.coulomb(static_ratio=1.2)}, {}, ["tau_in", "tau_load"])


def ramp_controller(capacity_rate=400.0, load=lambda t: 0.0):
    def ctrl(meas):
        return Command({"tau_in": 0.0, "tau_load": load(meas.time)}, {"K": capacity_rate * meas.time})

    return ctrl


def test_lock_up_happens_once_without_chatter(plant):
    sim = HybridSimulator(plant, dt=0.01)
    out = sim.run(1.0, {"J1": 100.0, "J2": 0.0}, set(), ramp_controller())
    switches = [s for s in out.mode_switches if s.new == "locked"]
    assert len(out.mode_switches) == 1, out.mode_switches
    assert switches[0].element == "K"
    assert 0.05 < switches[0].time < 1.0
    # after lock-up both inertias turn together
    w1, w2 = out.signals["f(J1)"][-1], out.signals["f(J2)"][-1]
    assert w1 == pytest.approx(w2, rel=1e-6)


def test_lock_up_instant_matches_the_analytic_slip(plant):
    """Reference: the same two-inertia ODE integrated by scipy to its slip zero crossing.

    The ideal actuator reaches each sample's request at the end of that sample (linear in
    between), so a requested ramp ``400 t`` acts as ``400 (t - dt)``.
    """
    sim = HybridSimulator(plant, dt=0.01)
    out = sim.run(1.0, {"J1": 100.0, "J2": 0.0}, set(), ramp_controller())
    t_lock = out.mode_switches[0].time
    # integrate the exact slip ODE with the damper numerically as the reference
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        tau = 400.0 * max(t - 0.01, 0.0)
        return [-tau / J1, (tau - D2 * y[1]) / J2]

    ev = lambda t, y: y[0] - y[1]  # noqa: E731
    ev.terminal = True
    ref = solve_ivp(rhs, (0, 1), [100.0, 0.0], events=ev, rtol=1e-11, atol=1e-11)
    assert t_lock == pytest.approx(ref.t_events[0][0], abs=1e-6)


def test_energy_balance_closes(plant):
    sim = HybridSimulator(plant, dt=0.01)
    out = sim.run(1.0, {"J1": 100.0, "J2": 0.0}, set(), ramp_controller(load=lambda t: 5.0 * t))
    non_storage = sum(v for k, v in out.energy.items() if k not in ("E(J1)", "E(J2)"))
    delta = out.energy_final_stored - out.energy_initial_stored
    scale = out.energy_initial_stored
    assert abs(delta + non_storage) / scale < 1e-6
    assert out.energy["E(K)"] > 0  # clutch heat
    assert out.energy["E(d)"] > 0  # damper dissipation


def test_break_loose_when_load_exceeds_static_capacity(plant):
    sim = HybridSimulator(plant, dt=0.01)

    def ctrl(meas):
        return Command({"tau_in": 0.0, "tau_load": 1000.0 * max(0.0, meas.time - 0.2)}, {"K": 100.0})

    out = sim.run(1.0, {"J1": 10.0, "J2": 10.0}, {"K"}, ctrl, initial_capacity={"K": 100.0})
    assert [s.new for s in out.mode_switches] == ["slipping"]
    # the reaction when it breaks loose is the static capacity 1.2 x 100 N m
    t = out.mode_switches[0].time
    w = out.signals["f(J2)"][int(t / 0.01)]
    reaction = J1 / (J1 + J2) * (1000.0 * (t - 0.2 - 0.01) + D2 * w)  # share of the load J1 must follow
    assert reaction == pytest.approx(120.0, rel=0.05)


def test_momentum_is_continuous_across_lock_up(plant):
    sim = HybridSimulator(plant, dt=0.01)
    out = sim.run(0.6, {"J1": 100.0, "J2": 0.0}, set(), ramp_controller())
    p = J1 * out.signals["f(J1)"] + J2 * out.signals["f(J2)"]
    # without input torque only the damper changes the total momentum: no jump at the switch
    assert np.all(np.abs(np.diff(p)) < 0.01 * 0.05 * 100 + 1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 1e-6}, "below the integrator's minimum"),
    ],
)
def test_bad_sample_time(plant, kwargs, match):
    with pytest.raises(SimulationError, match=match):
        HybridSimulator(plant, **kwargs)


def test_sample_time_must_divide_duration(plant):
    with pytest.raises(SimulationError, match="does not divide the duration"):
        HybridSimulator(plant, dt=0.03).run(1.0, {"J1": 1.0, "J2": 0.0}, set(), ramp_controller())


def test_unknown_element_and_inputs_are_rejected(plant):
    sim = HybridSimulator(plant, dt=0.01)
    with pytest.raises(SimulationError, match=r"unknown element\(s\) \['Q'\]"):
        sim.run(0.1, {"J1": 1.0, "J2": 0.0}, {"Q"}, ramp_controller())
    with pytest.raises(SimulationError, match="unknown external inputs"):
        sim.run(0.1, {"J1": 1.0, "J2": 0.0}, set(), lambda m: Command({"pedal": 1.0}, {}))


def test_missing_friction_law_is_rejected():
    with pytest.raises(ValueError, match="no friction law"):
        HybridPlant(clutch_graph(), {}, {}, ["tau_in", "tau_load"])


def test_friction_spec_coulomb_is_signed():
    spec = FrictionSpec.coulomb()
    w, c = spec.slip, spec.capacity
    assert spec.torque.subs({w: -2, c: 3}) == -3
    assert sp.Symbol("c") in spec.torque.free_symbols
