"""The shift table of the 7-speed gearbox (thesis section 2.1) and per-gear analysis.

The table says which two shift elements are locked in each gear.  Everything else
(ratios, reflected inertias, static element torques, which element is oncoming and
offgoing in a shift) is derived from it and from the bond graph.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import sympy as sp

from bondgraph import BondGraph

from .modes import GEAR, ModeAnalysis, analyse_mode

__all__ = ["FORWARD_GEARS", "GEARS", "SHIFT_TABLE", "GearAnalysis", "analyse_gear", "shift_elements_of_shift"]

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
GEARS = tuple(SHIFT_TABLE)
FORWARD_GEARS = tuple(g for g in GEARS if g != "R")


@dataclass(frozen=True, eq=False)
class GearAnalysis:
    """A gear of the shift table, derived (each quantity computed on first use).

    Attributes
    ----------
    gear
        Gear name (``"1"`` .. ``"7"``, ``"R"``).
    mode
        The underlying :class:`~gearbox_models.modes.ModeAnalysis`.
    """

    gear: str
    mode: ModeAnalysis

    @cached_property
    def ratio(self) -> sp.Expr:
        """``w_in / w_out`` as an expression in ``h1, h2, h3`` (negative for reverse)."""
        return self.mode.ratio

    @cached_property
    def reflected_inertia(self) -> sp.Expr:
        """Inertia of the gearbox reflected to the input shaft [kg m^2]."""
        return self.mode.reflected_inertia

    @cached_property
    def static_torques(self) -> dict[str, sp.Expr]:
        """Locked element -> torque per unit input torque (quasi-static, lossless)."""
        return self.mode.static_torques()


def analyse_gear(gear: str, graph: BondGraph | None = None) -> GearAnalysis:
    """Derive gear ``gear`` of the shift table.

    Raises
    ------
    ValueError
        For a gear that is not in the table, or (a modelling error) one that does not derive
        to a gear.
    """
    if gear not in SHIFT_TABLE:
        raise ValueError(f"unknown gear {gear!r}; gears are {list(GEARS)}")
    mode = analyse_mode(SHIFT_TABLE[gear], graph)
    if mode.kind != GEAR:
        raise ValueError(f"gear {gear} ({sorted(mode.locked)} locked) is {mode.kind}: {mode.reason}")
    return GearAnalysis(gear, mode)


def shift_elements_of_shift(from_gear: str, to_gear: str) -> tuple[str, str, frozenset[str]]:
    """``(offgoing, oncoming, staying)`` for a single-swap shift between two gears.

    Raises
    ------
    ValueError
        When the shift is not a single swap of one element (e.g. 1 -> 5), or a gear is unknown.
    """
    for g in (from_gear, to_gear):
        if g not in SHIFT_TABLE:
            raise ValueError(f"unknown gear {g!r}; gears are {list(GEARS)}")
    a, b = SHIFT_TABLE[from_gear], SHIFT_TABLE[to_gear]
    off, on = a - b, b - a
    if len(off) != 1 or len(on) != 1:
        raise ValueError(
            f"the shift {from_gear} -> {to_gear} swaps {sorted(off)} for {sorted(on)}; only shifts that release one "
            "element and apply one are single-step shifts"
        )
    return next(iter(off)), next(iter(on)), a & b
