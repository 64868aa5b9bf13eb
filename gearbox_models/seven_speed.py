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

from bondgraph import BondGraph, ElementError

from .gearbox import Gearbox, brake, clutch, inertia_pairs, ravigneaux_set, simple_set, table_pairs
from .parameters import DEFAULT_CLUTCHES, DEFAULT_GEARBOX, GearboxParameters

__all__ = [
    "BRAKES",
    "CLUTCHES",
    "MEMBERS",
    "NAME",
    "RATIO_SYMBOLS",
    "SHIFT_ELEMENTS",
    "SHIFT_TABLE",
    "STATE_MEMBERS",
    "inertia_element",
    "seven_speed",
    "seven_speed_component",
    "seven_speed_gearbox",
]

NAME = "seven-speed"
"""The library name of the thesis' gearbox."""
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
SHIFT_TABLE: dict[str, frozenset[str]] = {
    "1": frozenset({"Cl2", "Br2"}),
    "2": frozenset({"Cl2", "Br1"}),
    "3": frozenset({"Cl2", "Cl3"}),
    "4": frozenset({"Cl1", "Cl2"}),
    "5": frozenset({"Cl1", "Cl4"}),
    "6": frozenset({"Cl1", "Cl3"}),
    "7": frozenset({"Cl1", "Br1"}),
    "R": frozenset({"Cl3", "Br2"}),
}
"""Gear -> locked shift elements (thesis table 2.1, checked against the kinematics)."""

_PROVENANCE = (
    ("topology", "thesis section 2.1: simple set 3 (S3 grounded, R3 input) and a Ravigneaux set (R2 output)"),
    ("shift table", "thesis table 2.1 (restated in the digest), checked against the kinematics"),
    ("ratios and inertias", "gearbox_models.parameters.GearboxParameters (fit and [E] estimates there)"),
    ("packs", "gearbox_models.parameters.DEFAULT_CLUTCHES ([E])"),
)


def seven_speed_gearbox(
    params: GearboxParameters | None = DEFAULT_GEARBOX, *, h1: object = None, h2: object = None,
    h3: object = None, inertias: Mapping[str, object] | None = None,
) -> Gearbox:
    """The thesis' 7-speed as a :class:`~gearbox_models.gearbox.Gearbox` value.

    Parameters
    ----------
    params
        Ratios and inertias (default :data:`~gearbox_models.parameters.DEFAULT_GEARBOX`);
        ``None`` leaves them as the symbols ``h1, h2, h3`` and ``I_<member>``.
    h1, h2, h3, inertias
        Override single values (numbers, symbols or text); ``inertias`` maps any of
        ``R3, C3, C2, S2, S1, R2`` to its inertia [kg m^2].
    """
    given = dict(inertias or {})
    unknown = sorted(set(given) - (set(MEMBERS) - {"S3"}))
    if unknown:
        raise ElementError(f"no member {unknown} with an inertia; members are {[m for m in MEMBERS if m != 'S3']}")
    values = {} if params is None else {"h1": params.h1, "h2": params.h2, "h3": params.h3}
    values.update({k: v for k, v in (("h1", h1), ("h2", h2), ("h3", h3)) if v is not None})
    member_inertia = {} if params is None else {m: getattr(params, f"I_{m}") for m in MEMBERS if m != "S3"}
    member_inertia.update(given)
    return Gearbox(
        name=NAME,
        sets=(
            simple_set("set3", sun="S3", ring="R3", carrier="C3", h=values.get("h3"), symbol="h3"),
            ravigneaux_set("rav", sun1="S1", sun2="S2", carrier="C2", ring="R2", h1=values.get("h1"),
                           h2=values.get("h2"), symbols={"h1": "h1", "h2": "h2"}),
        ),
        elements=(*(clutch(n, a, c, DEFAULT_CLUTCHES[n]) for n, (a, c) in CLUTCHES.items()),
                  *(brake(n, m, DEFAULT_CLUTCHES[n]) for n, m in BRAKES.items())),
        input="R3",
        output="R2",
        grounded=("S3",),
        inertias=inertia_pairs(member_inertia),
        shift_table=table_pairs(SHIFT_TABLE),
        preferred_states=STATE_MEMBERS,
        provenance=_PROVENANCE,
    )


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
    return seven_speed_gearbox(None, h1=h1, h2=h2, h3=h3, inertias=inertias).component()


def seven_speed(
    h1: object = None, h2: object = None, h3: object = None, *, inertias: Mapping[str, object] | None = None
) -> BondGraph:
    """The closed gearbox model of the thesis: input torque ``tau_in`` on R3, load ``tau_out`` on R2.

    Inputs, in the thesis' order: ``tau_Cl1 .. tau_Cl4, tau_Br1, tau_Br2, tau_out, tau_in``
    [N m] (the shift elements' torques while they slip, the load and the turbine torque).
    Modes name the shift elements directly, e.g. ``derive({"Cl2": "locked", "Br2": "locked"})``.
    """
    return seven_speed_gearbox(None, h1=h1, h2=h2, h3=h3, inertias=inertias).bond_graph()


def inertia_element(member: str) -> str:
    """Element name of a member's inertia inside the assembled gearbox (e.g. ``set3.I_R3``)."""
    return seven_speed_gearbox(None).inertia_element(member)
