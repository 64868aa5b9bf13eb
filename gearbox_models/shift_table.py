"""Per-gear analysis of a gearbox's shift table, and the elements of a shift.

The table (:attr:`Gearbox.table <gearbox_models.gearbox.Gearbox.table>`: the gearbox's own,
or the synthesised proposal) says which shift elements are engaged in each gear.  Everything
else (ratios, reflected inertias, static element torques, which element is oncoming and
offgoing in a shift) is derived from it and from the bond graph.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import sympy as sp

from .gearbox import Gearbox
from .modes import GEAR, ModeAnalysis, analyse_mode, default_gearbox

__all__ = ["GearAnalysis", "ShiftElementsError", "analyse_gear", "shift_elements_of_shift"]


class ShiftElementsError(ValueError):
    """A gear is unknown, or a shift is not a single swap of one element."""


@dataclass(frozen=True, eq=False)
class GearAnalysis:
    """A gear of the shift table, derived (each quantity computed on first use).

    Attributes
    ----------
    gear
        Gear name (``"1"`` .. ``"7"``, ``"R"`` for the thesis' gearbox).
    mode
        The underlying :class:`~gearbox_models.modes.ModeAnalysis`.
    """

    gear: str
    mode: ModeAnalysis

    @cached_property
    def ratio(self) -> sp.Expr:
        """``w_in / w_out`` (negative for reverse), in the gearbox's ratio symbols or values."""
        return self.mode.ratio

    @cached_property
    def reflected_inertia(self) -> sp.Expr:
        """Inertia of the gearbox reflected to the input shaft [kg m^2]."""
        return self.mode.reflected_inertia

    @cached_property
    def static_torques(self) -> dict[str, sp.Expr]:
        """Locked element -> torque per unit input torque (quasi-static, lossless)."""
        return self.mode.static_torques()


def _table(gearbox: Gearbox | None) -> tuple[Gearbox, dict[str, frozenset[str]]]:
    gb = default_gearbox() if gearbox is None else gearbox
    return gb, gb.table


def analyse_gear(gear: str, gearbox: Gearbox | None = None) -> GearAnalysis:
    """Derive gear ``gear`` of ``gearbox``'s shift table (default: the symbolic thesis' 7-speed).

    Raises
    ------
    ShiftElementsError
        For a gear that is not in the table.
    ValueError
        (a modelling error) for a row that does not derive to a gear.
    """
    gb, table = _table(gearbox)
    if gear not in table:
        raise ShiftElementsError(f"unknown gear {gear!r} of {gb.name}; gears are {list(table)}")
    mode = analyse_mode(table[gear], gb)
    if mode.kind != GEAR:
        raise ValueError(f"gear {gear} of {gb.name} ({sorted(mode.locked)} locked) is {mode.kind}: {mode.reason}")
    return GearAnalysis(gear, mode)


def shift_elements_of_shift(from_gear: str, to_gear: str,
                            gearbox: Gearbox | None = None) -> tuple[str, str, frozenset[str]]:
    """``(offgoing, oncoming, staying)`` for a single-swap shift between two gears of ``gearbox``.

    Raises
    ------
    ShiftElementsError
        When the shift is not a single swap of one element (e.g. 1 -> 5), or a gear is unknown.
    """
    gb, table = _table(gearbox)
    for g in (from_gear, to_gear):
        if g not in table:
            raise ShiftElementsError(f"unknown gear {g!r} of {gb.name}; gears are {list(table)}")
    a, b = table[from_gear], table[to_gear]
    off, on = a - b, b - a
    if len(off) != 1 or len(on) != 1:
        raise ShiftElementsError(
            f"the shift {from_gear} -> {to_gear} of {gb.name} swaps {sorted(off)} for {sorted(on)}; only shifts that "
            "release one element and apply one are single-step shifts"
        )
    return next(iter(off)), next(iter(on)), a & b
