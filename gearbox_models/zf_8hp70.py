"""The ZF 8HP70 eight-speed automatic transmission as a library gearbox (``zf-8hp70``).

Topology (the 8HP's published gear-set data, first series 2008, and its service description
of the power flow per gear): four simple planetary sets with the tooth counts

====  ==========  ===========
set   sun teeth   ring teeth
====  ==========  ===========
1     48          96
2     48          96
3     69          111
4     23          85
====  ==========  ===========

permanently joined as S1 = S2 (common sun shaft), C1 = R4, R2 = S3, R3 = S4; the input
(turbine shaft) is C2, the output C4.  Five shift elements: brakes ``A`` (S1/S2) and ``B``
(R1), clutches ``C`` (C2 - R3/S4), ``D`` (C3 - C4) and ``E`` (R2/S3 - R3/S4).  With all five
open the train has four degrees of freedom; each gear engages three elements.

The published ratios (4.696, 3.130, 2.104, 1.667, 1.285, 1.000, 0.839, 0.667, R -3.297) are
*not* used here: they are expectations in ``tests/test_zf_8hp70.py``, and the derivation
must produce them from the tooth counts.

Member inertias are not published.  **[E]** engineering estimates, scaled from the thesis'
members (:class:`~gearbox_models.parameters.GearboxParameters`, 0.005-0.020 kg m^2 for a
7-speed of similar torque capacity) by the pitch diameter of each set (set 4's ring of 85
teeth and the 111-tooth ring of set 3 are the largest): sun shafts 0.004-0.006, rings
0.008-0.014, carriers 0.010-0.016 kg m^2, members that carry a clutch drum (C2 = input with
the C drum, R3 with the E drum, C4 = output with the D drum) at the upper end.  Clutch
packs: the project's default pack for the clutches, the brake pack (8 faces) for A and B,
as for the thesis' gearbox ([E], :data:`~gearbox_models.parameters.DEFAULT_CLUTCHES`).
"""

from __future__ import annotations

from .gearbox import Gearbox, brake, clutch, inertia_pairs, simple_set, table_pairs
from .parameters import ClutchPack

__all__ = ["NAME", "PRODUCTION_TABLE", "zf_8hp70"]

NAME = "zf-8hp70"
"""The library name."""

PRODUCTION_TABLE = {
    "1": ("A", "B", "C"),
    "2": ("A", "B", "E"),
    "3": ("B", "C", "E"),
    "4": ("B", "D", "E"),
    "5": ("B", "C", "D"),
    "6": ("C", "D", "E"),
    "7": ("A", "C", "D"),
    "8": ("A", "D", "E"),
    "R": ("A", "B", "D"),
}
"""Gear -> engaged elements of the production shift table (service description)."""

INERTIAS = {
    "S1": 0.005, "R1": 0.009, "C1": 0.010,    # [E] set 1 (48/96)
    "S2": 0.004, "R2": 0.009, "C2": 0.016,    # [E] set 2; C2 is the input with the C drum
    "S3": 0.005, "R3": 0.014, "C3": 0.012,    # [E] set 3 (69/111); R3 carries the E drum
    "S4": 0.004, "R4": 0.013, "C4": 0.016,    # [E] set 4 (23/85); C4 is the output with the D drum
}
"""Member -> inertia [kg m^2], [E] (see the module docstring)."""

_PROVENANCE = (
    ("topology and tooth counts", "ZF 8HP published gear-set data (first series, 2008) and service description"),
    ("shift table", "production table of the service description (PRODUCTION_TABLE)"),
    ("inertias", "[E] scaled from the thesis' members by set size (module docstring)"),
    ("packs", "[E] the project's default clutch pack; 8-face brake packs for A and B"),
)


def zf_8hp70(*, symbolic: bool = False, with_table: bool = True) -> Gearbox:
    """The ZF 8HP70.

    Parameters
    ----------
    symbolic
        Leave the ratios as symbols ``h_set1 .. h_set4`` (no tooth counts) and the inertias as
        ``I_<member>``.
    with_table
        Carry the production shift table; ``False`` leaves the table to the synthesis
        (:func:`gearbox_models.synthesis.synthesise_table`).
    """
    teeth = {"set1": (48, 96), "set2": (48, 96), "set3": (69, 111), "set4": (23, 85)}
    sets = tuple(
        simple_set(name, sun=f"S{name[-1]}", ring=f"R{name[-1]}", carrier=f"C{name[-1]}",
                   teeth=None if symbolic else {"sun": zs, "ring": zr})
        for name, (zs, zr) in teeth.items()
    )
    brake_pack = ClutchPack(faces=8)
    return Gearbox(
        name=NAME,
        sets=sets,
        elements=(brake("A", "S1", brake_pack), brake("B", "R1", brake_pack), clutch("C", "C2", "R3"),
                  clutch("D", "C3", "C4"), clutch("E", "R2", "R3")),
        input="C2",
        output="C4",
        joins=(("S1", "S2"), ("C1", "R4"), ("R2", "S3"), ("R3", "S4")),
        inertias=() if symbolic else inertia_pairs(INERTIAS),
        shift_table=table_pairs(PRODUCTION_TABLE) if with_table else (),
        preferred_states=("C2", "C4"),
        provenance=_PROVENANCE,
    )
