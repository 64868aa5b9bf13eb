"""The plant checks the sign convention it relies on and refuses elements that would create energy (issue 17 item 3).

The plant sets a slipping element's effort to ``sign(slip) * phi(|slip|, capacity)``: that is
dissipative only if the slipping mode's effort is exactly its torque signal and ``phi >= 0``.
A slipping effort ``-tau_K`` ran before and took -12.8 kJ out of the clutch of this two-inertia
test rig (the speeds ran apart instead of locking).
"""

import math

import pytest
import sympy as sp

from bondgraph import Builder, I, OneJunction, R, Se, Sf, Switched, ZeroJunction
from simulator import Command, FrictionSpec, HybridPlant, HybridSimulator
from simulator.plant import PlantConventionError

J1, J2, D2 = 0.2, 0.5, 0.05
INPUTS = ["tau_in", "tau_load"]


def rig(slipping=None, locked=None, name="rig", reverse=False):
    """Engine inertia, clutch K, load inertia with a damper; the clutch modes can be replaced."""
    b = Builder(name)
    modes = {"slipping": slipping or Se("K", effort="tau_K", signals=("tau_K",)), "locked": locked or Sf("K", flow=0)}
    b.add(Se("T", effort="tau_in", signals=("tau_in",)), OneJunction("w1"), I("J1", inertia=J1, state="w1"),
          ZeroJunction("s"), Switched("K", modes), OneJunction("w2"), I("J2", inertia=J2, state="w2"),
          R("d", resistance=D2), Se("L", effort="tau_load", signals=("tau_load",)))
    for tail, head in (("T", "w1"), ("w1", "J1"), ("w1", "s"), ("K", "s") if reverse else ("s", "K"), ("s", "w2"),
                       ("w2", "J2"), ("w2", "d"), ("w2", "L")):
        b.bond(tail, head)
    return b.build()


def coulomb(sign=1.0):
    w, c = sp.symbols("w c")
    return FrictionSpec(sign * c * sp.sign(w), w, c, 1.2)


def run(plant):
    sim = HybridSimulator(plant, dt=0.01)
    return sim.run(0.5, {"J1": 100.0, "J2": 0.0}, set(),
                   lambda m: Command({"tau_in": 0.0, "tau_load": 0.0}, {"K": 400.0 * m.time}))


@pytest.mark.parametrize("reverse", [False, True])
def test_a_conventional_clutch_dissipates_and_locks_with_either_bond_orientation(reverse):
    out = run(HybridPlant(rig(reverse=reverse, name=f"rig{reverse}"), {"K": coulomb()}, {}, INPUTS))
    assert out.energy["E(K)"] > 0
    assert [s.new for s in out.mode_switches] == ["locked"]
    lost = out.energy_initial_stored - out.energy_final_stored
    assert lost == pytest.approx(out.energy["E(K)"] + out.energy["E(d)"], rel=1e-6)


@pytest.mark.parametrize(
    ("slipping", "locked", "match"),
    [
        (Se("K", effort="-tau_K", signals=("tau_K",)), None,
         r"switchable element 'K': its slipping mode has effort -tau_K of signal tau_K, but the plant sets the "
         r"effort to the friction torque itself, so it must be exactly one torque signal"),
        (Se("K", effort="2*tau_K", signals=("tau_K",)), None, r"effort 2\*tau_K of signal tau_K"),
        (Se("K", effort="tau_K + tau_in", signals=("tau_K", "tau_in")), None, r"signals \[tau_K, tau_in\]"),
        (None, Sf("K", flow=1), r"locked mode imposes the flow 1, not 0"),
        (Sf("K", flow=0), None, r"has modes .*the plant needs a switchable element's mode 'slipping' is an effort"),
    ],
)
def test_modes_against_the_convention_are_refused(slipping, locked, match):
    with pytest.raises(PlantConventionError, match=match) as info:
        HybridPlant(rig(slipping, locked), {"K": coulomb()}, {}, INPUTS)
    assert info.value.element == "K"
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("torque", "match"),
    [
        (lambda w, c: -c * sp.sign(w), r"friction law of 'K' gives -1 N m at slip 1e-09 rad/s and capacity 1 N m"),
        (lambda w, c: c * sp.sign(w) - 0.01 * w,
         r"gives -1e-11 N m at slip 1e-09 rad/s and capacity 0 N m \(c\*sign\(w\) - 0\.01\*w\)"),
        (lambda w, c: c / (w - 1), r"gives -1 N m at slip 1e-09|gives (inf|nan|-inf) N m"),
    ],
)
def test_a_friction_law_that_would_create_energy_is_refused(torque, match):
    w, c = sp.symbols("w c")
    with pytest.raises(PlantConventionError, match=match):
        HybridPlant(rig(), {"K": FrictionSpec(torque(w, c), w, c, 1.2)}, {}, INPUTS)


@pytest.mark.parametrize("ratio", [0.0, -1.0, math.nan])
def test_a_static_ratio_must_be_positive(ratio):
    w, c = sp.symbols("w c")
    with pytest.raises(PlantConventionError, match=r"static_ratio .* must be a positive number"):
        HybridPlant(rig(), {"K": FrictionSpec(c * sp.sign(w), w, c, ratio)}, {}, INPUTS)
