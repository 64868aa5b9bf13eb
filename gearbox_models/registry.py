"""Models and reports that the command line knows by name."""

from __future__ import annotations

from .planetary import simple_planetary
from .report import seven_speed_report


def _planetary():
    """A simple planetary set with its three member inertias and torques on sun and ring."""
    from bondgraph import Builder, Se

    b = Builder("planetary")
    ports = b.instance(simple_planetary("h"), "set")
    b.add(Se("T_s", effort="tau_s", signals=("tau_s",)), Se("T_r", effort="tau_r", signals=("tau_r",)))
    b.bond("T_s", ports["sun"])
    b.bond("T_r", ports["ring"])
    return b.build()


def _seven_speed():
    """The thesis' 7-speed gearbox (simple set + Ravigneaux, 4 clutches, 2 brakes)."""
    from .seven_speed import seven_speed

    return seven_speed()


def _zf_8hp70():
    """The ZF 8HP70 8-speed gearbox (4 simple sets, 3 clutches, 2 brakes), symbolic ratios and inertias."""
    from .zf_8hp70 import zf_8hp70

    return zf_8hp70(symbolic=True).bond_graph()


MODELS = {"seven-speed": _seven_speed, "zf-8hp70": _zf_8hp70, "planetary": _planetary}
"""Name -> factory of a bond graph."""

REPORTS = {"seven-speed": seven_speed_report}
"""Name -> a report function ``(latex, as_json) -> str`` replacing the generic gearbox report."""
