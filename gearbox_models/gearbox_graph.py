"""The bond graph of a :class:`~gearbox_models.gearbox.Gearbox`, built from the components.

* each set is a component (:func:`~gearbox_models.planetary.simple_planetary`,
  :func:`~gearbox_models.planetary.double_pinion_planetary`,
  :func:`~gearbox_models.planetary.ravigneaux`) instanced under its set name, so member ``m``
  of set ``s`` is the 1-junction ``s.m`` and its inertia ``s.I_m`` (state ``w_m``);
* a join is a bond between two member junctions (their speeds are equal);
* a grounded member sits on a zero-flow source ``ground`` (``ground_<member>`` when several);
* clutches and brakes are switched elements (:mod:`gearbox_models.shift_elements`).

Both graphs are cached per gearbox value (a :class:`Gearbox` compares by content).
"""

from __future__ import annotations

import itertools
from functools import lru_cache

from bondgraph import BondGraph, Builder, Se, Sf

from .gearbox import SET_KINDS
from .planetary import double_pinion_planetary, ravigneaux, simple_planetary
from .shift_elements import add_brake, add_clutch

__all__ = ["closed_gearbox", "gearbox_component"]

_FACTORIES = {"simple": simple_planetary, "double-pinion": double_pinion_planetary, "ravigneaux": ravigneaux}


def _assemble(b: Builder, gb, symbolic: bool) -> None:
    values = {} if symbolic else dict(gb.inertias)
    for s in gb.sets:
        inertias = {m: (values.get(m, gb.inertia_symbol(m)) if gb.has_inertia(m) else None) for m in s.member_names}
        ratios = [s.ratio(r, symbolic=symbolic) for r in SET_KINDS[s.kind]["ratios"]]
        b.instance(_FACTORIES[s.kind](*ratios, name=s.name, members=s.member_of, inertias=inertias), s.name)
    for group in gb.joins:
        for a, c in itertools.pairwise(group):
            b.bond(gb.member_junction(a), gb.member_junction(c), name=f"join_{a}_{c}")
    for m in gb.grounded:
        ground = "ground" if len(gb.grounded) == 1 else f"ground_{m}"
        b.add(Sf(ground, flow=0))
        b.bond(gb.member_junction(m), ground)
    for e in gb.elements:
        if len(e.members) == 2:
            add_clutch(b, e.name, gb.member_junction(e.members[0]), gb.member_junction(e.members[1]))
        else:
            add_brake(b, e.name, gb.member_junction(e.members[0]))
    b.prefer_states(*(gb.inertia_element(m) for m in gb.preferred_states if gb.has_inertia(m)))


@lru_cache(maxsize=64)
def gearbox_component(gb, *, symbolic: bool = False) -> BondGraph:
    """The gearbox with ports ``input`` and ``output`` (the member junctions), to build around."""
    b = Builder(gb.name)
    _assemble(b, gb, symbolic)
    b.expose("input", gb.member_junction(gb.input))
    b.expose("output", gb.member_junction(gb.output))
    return b.build()


@lru_cache(maxsize=64)
def closed_gearbox(gb, *, symbolic: bool = False) -> BondGraph:
    """The gearbox closed by ``T_in`` (effort ``tau_in`` into the input) and ``T_out`` (load ``tau_out``).

    Inputs: the shift elements' torques ``tau_<element>`` while they slip, then ``tau_out``
    and ``tau_in`` [N m], as in the thesis' model.
    """
    b = Builder(gb.name)
    _assemble(b, gb, symbolic)
    b.add(Se("T_out", effort="tau_out", signals=("tau_out",)), Se("T_in", effort="tau_in", signals=("tau_in",)))
    b.bond(gb.member_junction(gb.output), "T_out")
    b.bond("T_in", gb.member_junction(gb.input))
    return b.build()
