"""The thesis' 7-speed automatic transmission, assembled from its components.

Structure (thesis section 2.1):

* simple planetary set 3: ring ``R3`` = input (turbine shaft), sun ``S3`` grounded,
  carrier ``C3``;
* Ravigneaux set: suns ``S1``, ``S2``, common carrier ``C2``, common ring ``R2`` = output;
* clutches ``Cl1`` (R3-C2), ``Cl2`` (C3-S1), ``Cl3`` (C3-S2), ``Cl4`` (C2-R2) and brakes
  ``Br1`` (S2), ``Br2`` (C2), each switchable between slipping and locked.

:func:`seven_speed_component` is the gearbox with ports ``input`` and ``output`` (the
member junctions of R3 and R2) to build a powertrain around; :func:`seven_speed` closes it
with the input torque ``tau_in`` on R3 and the load torque ``tau_out`` on R2, as in the
thesis' model.  Nothing here is typed in from the thesis' matrices: they follow from the
derivation.
"""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp

from bondgraph import BondGraph, Builder, ElementError, Se, Sf

from .planetary import ravigneaux, simple_planetary
from .shift_elements import add_brake, add_clutch

__all__ = [
    "BRAKES",
    "CLUTCHES",
    "MEMBERS",
    "RATIO_SYMBOLS",
    "SHIFT_ELEMENTS",
    "STATE_MEMBERS",
    "seven_speed",
    "seven_speed_component",
]

CLUTCHES = {"Cl1": ("R3", "C2"), "Cl2": ("C3", "S1"), "Cl3": ("C3", "S2"), "Cl4": ("C2", "R2")}
"""Clutch -> the two members it joins (slip speed ``w_first - w_second``)."""
BRAKES = {"Br1": "S2", "Br2": "C2"}
"""Brake -> the member it holds to ground (slip speed ``w_member``)."""
SHIFT_ELEMENTS = (*CLUTCHES, *BRAKES)
"""All six shift elements, in the thesis' order of ``tau``."""
MEMBERS = ("R3", "C3", "S3", "S1", "S2", "C2", "R2")
"""Rotating members of the gearbox (S3 is grounded and carries no state)."""
STATE_MEMBERS = ("R3", "C2", "R2")
"""Members whose inertias causality is asked to try first (the thesis' states)."""
RATIO_SYMBOLS = sp.symbols("h1 h2 h3", positive=True)
"""The symbols ``h1 = zs1/zs2``, ``h2 = zr/zs2``, ``h3 = zr3/zs3`` used by default."""

_PORT = {"R3": "set3.ring", "C3": "set3.carrier", "S3": "set3.sun", "S1": "rav.sun1", "S2": "rav.sun2",
         "C2": "rav.carrier", "R2": "rav.ring"}


def seven_speed_component(
    h1: object = None, h2: object = None, h3: object = None, *, inertias: Mapping[str, object] | None = None
) -> BondGraph:
    """The gearbox as a component with ports ``input`` (R3) and ``output`` (R2).

    Parameters
    ----------
    h1, h2, h3
        Ratios (numbers, symbols or text); default the positive symbols ``h1, h2, h3``.
    inertias
        Member -> inertia [kg m^2] (numbers or expressions) for any of
        ``R3, C3, C2, S2, S1, R2``; members not given keep the symbol ``I_<member>``.
        Member speeds are ``w_<member>``.
    """
    b = Builder("seven-speed")
    _assemble(b, h1, h2, h3, inertias)
    b.expose("input", _PORT["R3"])
    b.expose("output", _PORT["R2"])
    return b.build()


def seven_speed(
    h1: object = None, h2: object = None, h3: object = None, *, inertias: Mapping[str, object] | None = None
) -> BondGraph:
    """The closed gearbox model of the thesis: input torque ``tau_in`` on R3, load ``tau_out`` on R2.

    Inputs, in the thesis' order: ``tau_Cl1 .. tau_Cl4, tau_Br1, tau_Br2, tau_out, tau_in``
    [N m] (the shift elements' torques while they slip, the load and the turbine torque).
    Modes name the shift elements directly, e.g. ``derive({"Cl2": "locked", "Br2": "locked"})``.
    """
    b = Builder("seven-speed")
    _assemble(b, h1, h2, h3, inertias)
    b.add(Se("T_out", effort="tau_out", signals=("tau_out",)), Se("T_in", effort="tau_in", signals=("tau_in",)))
    b.bond(_PORT["R2"], "T_out")
    b.bond("T_in", _PORT["R3"])
    return b.build()


def _assemble(b: Builder, h1, h2, h3, inertias: Mapping[str, object] | None = None) -> None:
    given = dict(inertias or {})
    unknown = sorted(set(given) - (set(MEMBERS) - {"S3"}))
    if unknown:
        raise ElementError(f"no member {unknown} with an inertia; members are {[m for m in MEMBERS if m != 'S3']}")
    inertia = {m: given.get(m, f"I_{m}") for m in MEMBERS if m != "S3"}
    s1, s2, s3 = RATIO_SYMBOLS
    h1 = s1 if h1 is None else h1
    h2 = s2 if h2 is None else h2
    h3 = s3 if h3 is None else h3
    b.instance(
        simple_planetary(h3, name="set3", members={"sun": "S3", "ring": "R3", "carrier": "C3"},
                         inertias={"R3": inertia["R3"], "C3": inertia["C3"], "S3": None}),
        "set3",
    )
    b.instance(ravigneaux(h1, h2, name="ravigneaux",
                          members={"sun1": "S1", "sun2": "S2", "carrier": "C2", "ring": "R2"},
                          inertias={m: inertia[m] for m in ("S1", "S2", "C2", "R2")}), "rav")
    b.add(Sf("ground", flow=0))
    b.bond(_PORT["S3"], "ground")
    for name, (a, c) in CLUTCHES.items():
        add_clutch(b, name, _PORT[a], _PORT[c])
    for name, member in BRAKES.items():
        add_brake(b, name, _PORT[member])
    b.prefer_states(*(inertia_element(m) for m in STATE_MEMBERS))


def inertia_element(member: str) -> str:
    """Element name of a member's inertia inside the assembled gearbox (e.g. ``set3.I_R3``)."""
    prefix = "set3" if member in ("R3", "C3", "S3") else "rav"
    return f"{prefix}.I_{member}"
