"""Shift-table synthesis: the gears a topology can make, derived from its bond graph.

Given only a :class:`~gearbox_models.gearbox.Gearbox`'s topology, :func:`synthesise_table`

1. derives the train with every element open: :math:`n` degrees of freedom;
2. derives and classifies every combination of :math:`n - 1` engaged elements
   (:func:`~gearbox_models.modes.analyse_mode`): gear (with its ratio), free, input locked,
   output locked or over-constrained;
3. proposes the gears: the forward gears ordered by falling ratio (``1``, ``2``, ...), the
   reverse gears (``R``, then ``R2`` ... by falling magnitude) and a neutral ``N`` (the
   elements that first gear and reverse share, when that leaves the output free: both are
   then reached by applying one element).  Where several combinations give one ratio, the
   proposal keeps the one with the most single-swap shifts to its neighbours, then the one
   whose most loaded element carries the least static torque, and lists the others as
   alternatives;
4. reports the ratio steps, the spread and the single-swap shifts between neighbouring
   gears.

Ratios need numbers: the gearbox's values are substituted into the derived expressions.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache

import sympy as sp

from .gearbox import Gearbox, GearboxError
from .modes import FREE, GEAR, ModeAnalysis, analyse_mode

__all__ = ["Combination", "ProposedGear", "ShiftTableProposal", "synthesise_table"]

_RATIO_RTOL = 1e-9
"""Two ratios closer than this (relative) are the same gear."""


@dataclass(frozen=True)
class Combination:
    """One engagement combination tried: its elements, kind and ratio (``None`` unless a gear)."""

    elements: tuple[str, ...]
    kind: str
    ratio: float | None
    reason: str


@dataclass(frozen=True)
class ProposedGear:
    """A gear of the proposal: name, engaged elements, ratio and the alternatives of equal ratio."""

    gear: str
    elements: tuple[str, ...]
    ratio: float
    alternatives: tuple[tuple[str, ...], ...] = ()


@dataclass(frozen=True)
class ShiftTableProposal:
    """The result of :func:`synthesise_table`.

    Attributes
    ----------
    gearbox
        Name of the gearbox.
    dof
        Degrees of freedom with every element open.
    gears
        Forward gears by falling ratio, then the reverse gears.
    neutral
        Elements engaged in neutral (may be empty).
    combinations
        Every combination tried, classified.
    """

    gearbox: str
    dof: int
    gears: tuple[ProposedGear, ...]
    neutral: tuple[str, ...]
    combinations: tuple[Combination, ...] = field(repr=False)

    @property
    def table(self) -> dict[str, frozenset[str]]:
        """Gear -> engaged elements (the form of :attr:`Gearbox.shift_table`), neutral excluded."""
        return {g.gear: frozenset(g.elements) for g in self.gears}

    @property
    def forward(self) -> tuple[ProposedGear, ...]:
        """The forward gears."""
        return tuple(g for g in self.gears if g.ratio > 0)

    @property
    def steps(self) -> tuple[float, ...]:
        """Ratio steps :math:`i_k / i_{k+1}` between neighbouring forward gears."""
        fw = self.forward
        return tuple(a.ratio / b.ratio for a, b in itertools.pairwise(fw))

    @property
    def spread(self) -> float:
        """Spread :math:`i_1 / i_n` of the forward gears (``nan`` with fewer than two)."""
        fw = self.forward
        return fw[0].ratio / fw[-1].ratio if len(fw) >= 2 else math.nan

    @property
    def single_swap_shifts(self) -> tuple[tuple[str, str, str, str], ...]:
        """``(from, to, offgoing, oncoming)`` for neighbouring forward gears that differ by one swap."""
        out = []
        for a, b in itertools.pairwise(self.forward):
            off, on = set(a.elements) - set(b.elements), set(b.elements) - set(a.elements)
            if len(off) == 1 and len(on) == 1:
                out.append((a.gear, b.gear, next(iter(off)), next(iter(on))))
        return tuple(out)

    def as_dict(self) -> dict:
        """JSON-ready: ``gears``, ``neutral``, ``combinations``, ``steps``, ``spread``, ``shifts``."""
        return {
            "gearbox": self.gearbox,
            "dof_all_open": self.dof,
            "gears": [{"gear": g.gear, "elements": sorted(g.elements), "ratio": g.ratio,
                       "alternatives": [sorted(a) for a in g.alternatives]} for g in self.gears],
            "neutral": sorted(self.neutral),
            "steps": list(self.steps),
            "spread": self.spread,
            "single_swap_shifts": [{"from": a, "to": b, "offgoing": off, "oncoming": on}
                                   for a, b, off, on in self.single_swap_shifts],
            "combinations": [{"elements": sorted(c.elements), "kind": c.kind, "ratio": c.ratio, "reason": c.reason}
                             for c in self.combinations],
        }


def _number(expr: sp.Expr, sub: Mapping, gb: Gearbox, what: str) -> float:
    value = sp.sympify(expr).xreplace(sub)
    if not value.is_number:
        raise GearboxError([f"{what} needs numeric ratios; {sorted(map(str, value.free_symbols))} have no value "
                            "(give tooth counts or ratios for every set)"], gb.name)
    return float(value)


def synthesise_table(gearbox: Gearbox) -> ShiftTableProposal:
    """Propose the shift table of ``gearbox`` from its topology (see the module docstring).

    Cached per gearbox value.

    Raises
    ------
    GearboxError
        When a ratio has no numeric value, or no combination makes a forward gear.
    """
    return _synthesise(gearbox)


@lru_cache(maxsize=16)
def _synthesise(gb: Gearbox) -> ShiftTableProposal:
    dof = analyse_mode((), gb).dof
    sub = gb.substitutions()
    combos, gears = [], []
    for els in itertools.combinations(gb.element_names, max(dof - 1, 0)):
        mode = analyse_mode(els, gb)
        ratio = _number(mode.ratio, sub, gb, "synthesising the shift table") if mode.kind == GEAR else None
        combos.append(Combination(tuple(els), mode.kind, ratio, mode.reason))
        if ratio is not None:
            gears.append((ratio, mode))
    forward = _groups([g for g in gears if g[0] > 0])
    reverse = _groups([g for g in gears if g[0] < 0], key=lambda r: -abs(r))
    if not forward:
        raise GearboxError([f"no combination of {dof - 1} engaged elements makes a forward gear; the "
                            f"combinations are {[(c.elements, c.kind) for c in combos]}"], gb.name)
    chosen_fw = _choose(forward, sub)
    chosen_rv = _choose(reverse, sub)
    proposed = [_proposed(str(i + 1), g) for i, g in enumerate(chosen_fw)]
    proposed += [_proposed("R" if i == 0 else f"R{i + 1}", g) for i, g in enumerate(chosen_rv)]
    neutral = _neutral(gb, proposed)
    return ShiftTableProposal(gb.name, dof, tuple(proposed), neutral, tuple(combos))


def _groups(gears, key=lambda r: -r) -> list[list[tuple[float, ModeAnalysis]]]:
    """Gears grouped by equal ratio, groups ordered by ``key`` of the ratio."""
    groups: list[list[tuple[float, ModeAnalysis]]] = []
    for ratio, mode in sorted(gears, key=lambda g: (key(g[0]), sorted(g[1].locked))):
        if groups and math.isclose(groups[-1][0][0], ratio, rel_tol=_RATIO_RTOL):
            groups[-1].append((ratio, mode))
        else:
            groups.append([(ratio, mode)])
    return groups


def _choose(groups, sub) -> list[tuple[float, ModeAnalysis, tuple]]:
    """One combination per group: most single swaps to the neighbours' candidates, then least load."""
    chosen = []
    for i, group in enumerate(groups):
        neighbours = [m.locked for j in (i - 1, i + 1) if 0 <= j < len(groups) for _, m in groups[j]]

        def score(item, neighbours=neighbours):
            _, mode = item
            swaps = sum(len(mode.locked - n) == 1 and len(n - mode.locked) == 1 for n in neighbours)
            return (-swaps, _max_load(mode, sub), sorted(mode.locked))

        ranked = sorted(group, key=score)
        ratio, mode = ranked[0]
        chosen.append((ratio, mode, tuple(tuple(sorted(m.locked)) for _, m in ranked[1:])))
    return chosen


def _max_load(mode: ModeAnalysis, sub) -> float:
    """Largest static torque per unit input torque of the engaged elements."""
    loads = [sp.sympify(v).xreplace(sub) for v in mode.static_torques().values()]
    return max((abs(float(v)) for v in loads if v.is_number), default=math.inf)


def _proposed(name: str, chosen) -> ProposedGear:
    ratio, mode, alternatives = chosen
    return ProposedGear(name, tuple(sorted(mode.locked)), ratio, alternatives)


def _neutral(gb: Gearbox, gears: list[ProposedGear]) -> tuple[str, ...]:
    first = next((g for g in gears if g.gear == "1"), None)
    rev = next((g for g in gears if g.gear == "R"), None)
    if first is None or rev is None:
        return ()
    shared = tuple(sorted(set(first.elements) & set(rev.elements)))
    return shared if analyse_mode(shared, gb).kind == FREE else ()
