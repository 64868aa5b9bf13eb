r"""Where a new cell starts: what the learnt cells already know of its clutches, its engine and its shift.

A cell (:func:`shift_control.adaptation.cell_key`) is one shift at one operating point.  Much of
what it learns is not a property of that pair but of a **pack** or of the **engine**: the
friction gain is the acting clutch's, the kiss point and the pressure lag are the oncoming
clutch's circuit, the torque bias is the engine map's error.  A TCU that meets a shift at an
operating point for the first time therefore starts it from what other cells learnt, not from
the nominal values (measured on the 3 -> 4 under friction -20 %: the first shift at 175 N m
after four at 275 N m ran at 8.95 m/s^3 from the nominal values and at 1.49 m/s^3, 0.97 x its
nominal, from the learnt ones).

:func:`prior_cell` builds the start of a cell never learnt from the learnt ones, per quantity:

* the **same shift and type** at another operating point: the nearest such cell whole (its
  estimates, offgoing gain, fill and handover offsets, time constant), when one has learnt its
  estimates;
* otherwise, per quantity, from the nearest learnt cell that shares the element it belongs to:
  ``friction_gain`` from a cell whose acting clutch (the clutch whose friction the speed phase
  is estimated with) is this cell's acting clutch; ``offgoing_gain`` from a cell whose acting
  clutch is this cell's offgoing one, never above the prior friction gain (the update's rule: a
  strong offgoing pressure costs little, a weak one flares); ``fill_offset_s`` and
  ``time_constant_s`` from a cell with the same oncoming clutch; ``torque_bias`` from a cell of
  the same power class (power-on shifts, POUS and PODS, tell the engine's driving torque;
  power-off ones its drag);
* ``handover_offset_s`` and the friction trend only from the same shift (the trend is counted in
  that shift's own shifts): elsewhere 0.

"Nearest" is the operating-point distance :math:`|\Delta T|/T_{band} + |\Delta n|/n_{band}` in
the bands of the cell keys, ties broken by more learnt evidence.  A cell's estimates count as
learnt once a shift taught them (``estimate_weight > 0``: converged, or weak at its weight), its
measured quantities after one accepted shift (``accepted >= 1``).  The prior's counts are zero:
the cell's uncertainty is the rules' :math:`\sigma_0` and its first shift is learnt at the full
gain.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from .errors import ShiftControlError

if TYPE_CHECKING:  # the cell's dataclass lives with the rules that update it
    from .adaptation import CellState

__all__ = ["CellPrior", "ShiftElements", "prior_cell"]

_KEY = re.compile(r"^(?P<shift>[^@]+)@(?P<torque>-?[0-9.e+-]+)Nm@(?P<speed>-?[0-9.e+-]+)rpm$")
_POWER_ON = ("POUS", "PODS")


@dataclass(frozen=True)
class ShiftElements:
    """The clutches a cell's shift acts with (gearbox element names, e.g. ``"Cl1"``).

    Attributes
    ----------
    oncoming, offgoing
        The elements the shift applies and releases.
    acting
        The clutch whose friction gain the speed phase is estimated with
        (:func:`~shift_control.phases.manipulated_clutch`: the oncoming one in a torque-speed
        sequence, the offgoing one in a speed-torque sequence).
    """

    oncoming: str
    offgoing: str
    acting: str

    def __post_init__(self):
        for name in ("oncoming", "offgoing", "acting"):
            v = getattr(self, name)
            if not isinstance(v, str) or not v:
                raise ShiftControlError(f"shift elements: {name} must be an element name, found {v!r}")
        if self.acting not in (self.oncoming, self.offgoing):
            raise ShiftControlError(f"shift elements: the acting clutch {self.acting!r} is neither the oncoming "
                                    f"{self.oncoming!r} nor the offgoing {self.offgoing!r}")

    @classmethod
    def of_cell(cls, cell: CellState) -> ShiftElements | None:
        """The elements a learnt cell recorded (None for a cell learnt without them)."""
        if not (cell.oncoming_clutch and cell.offgoing_clutch and cell.acting_clutch):
            return None
        return cls(cell.oncoming_clutch, cell.offgoing_clutch, cell.acting_clutch)


@dataclass(frozen=True)
class CellPrior:
    """The start of one shift's cell: ``cell`` (learnt, a prior or the nominal), ``sources`` (quantity -> the key of
    the learnt cell it came from; empty for a learnt or a nominal start) and whether the cell was ``learnt``."""

    cell: CellState
    learnt: bool
    sources: Mapping[str, str] = field(default_factory=dict)


def _operating_point(key: str) -> tuple[str, float, float] | None:
    m = _KEY.match(key)
    return (m["shift"], float(m["torque"]), float(m["speed"])) if m else None


def _power_class(shift: str) -> str:
    kind = shift.partition("/")[2]
    return "on" if kind in _POWER_ON else ("off" if kind else "")


def _nearest(cells: Mapping[str, CellState], key: str, wanted, bands: tuple[float, float]) -> str | None:
    """The key of the nearest cell (operating-point distance, then more evidence) that ``wanted(key, cell)`` accepts."""
    here = _operating_point(key)
    best, best_rank = None, None
    for k, c in cells.items():
        there = _operating_point(k)
        if k == key or there is None or here is None or not wanted(there[0], c):
            continue
        d = abs(there[1] - here[1]) / bands[0] + abs(there[2] - here[2]) / bands[1]
        rank = (d, -c.estimate_weight, -c.accepted, k)
        if best_rank is None or rank < best_rank:
            best, best_rank = k, rank
    return best


def prior_cell(cells: Mapping[str, CellState], key: str, elements: ShiftElements | None, fresh: CellState,
               bands: tuple[float, float], offgoing_floor: float) -> CellPrior:
    """The start of cell ``key`` (see the module docstring).

    Parameters
    ----------
    cells
        The learnt cells (key -> state).
    key
        The cell of the coming shift.
    elements
        Its clutches (None: nothing is shared with other shifts, only the same shift's cells).
    fresh
        The nominal cell (the start when nothing learnt applies).
    bands
        Widths of the cells' torque [N m] and speed [rpm] bands.
    offgoing_floor
        Lower bound of ``offgoing_gain``.
    """
    if key in cells:
        return CellPrior(cells[key], True)
    here = _operating_point(key)
    if here is None:
        return CellPrior(fresh, False)
    shift = here[0]
    tags = {} if elements is None else {"oncoming_clutch": elements.oncoming, "offgoing_clutch": elements.offgoing,
                                        "acting_clutch": elements.acting}
    same = _nearest(cells, key, lambda s, c: s == shift and c.estimate_weight > 0, bands)
    if same is not None:
        c = cells[same]
        start = replace(c, friction_trend=0.0, friction_last=c.friction_gain, shifts=0, rejected=0, accepted=0,
                        estimate_weight=0.0, **tags)
        return CellPrior(start, False, {q: same for q in _SHIFT_QUANTITIES})
    if elements is None:
        return CellPrior(replace(fresh, **tags), False)
    values, sources = {}, {}

    def take(quantity: str, wanted, attribute: str | None = None):
        k = _nearest(cells, key, wanted, bands)
        if k is not None:
            values[quantity] = getattr(cells[k], attribute or quantity)
            sources[quantity] = k

    take("friction_gain", lambda s, c: c.estimate_weight > 0 and c.acting_clutch == elements.acting)
    take("offgoing_gain", lambda s, c: c.estimate_weight > 0 and c.acting_clutch == elements.offgoing, "friction_gain")
    for q in ("fill_offset_s", "time_constant_s"):
        take(q, lambda s, c: c.accepted >= 1 and c.oncoming_clutch == elements.oncoming)
    power = _power_class(shift)
    take("torque_bias", lambda s, c: c.estimate_weight > 0 and power != "" and _power_class(s) == power)
    mu = values.get("friction_gain", fresh.friction_gain)
    values["offgoing_gain"] = min(values.get("offgoing_gain", fresh.offgoing_gain), max(mu, offgoing_floor))
    if values["offgoing_gain"] != fresh.offgoing_gain and "offgoing_gain" not in sources and "friction_gain" in sources:
        sources["offgoing_gain"] = sources["friction_gain"]
    return CellPrior(replace(fresh, **values, friction_last=mu, **tags), False, sources)


_SHIFT_QUANTITIES = ("torque_bias", "friction_gain", "offgoing_gain", "fill_offset_s", "handover_offset_s",
                     "time_constant_s")
