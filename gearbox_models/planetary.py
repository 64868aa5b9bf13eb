"""Planetary gear sets as bond-graph components: a simple set and the Ravigneaux compound set.

Each set is a component (a :class:`~bondgraph.BondGraph` with ports) whose members are
1-junctions (a member's speed is common to everything attached to it), each with an
optional inertia.  Ports are the member junctions, so any number of shift elements or
shafts can be bonded to a member.

Ratios follow the thesis: for a simple set :math:`h = z_r/z_s`; for the Ravigneaux set
:math:`h_1 = z_{s1}/z_{s2}`, :math:`h_2 = z_r/z_{s2}`.  Speeds (thesis eq. 3.11-3.15):

* simple set: :math:`\\omega_c = (\\omega_s + h\\,\\omega_r)/(1+h)`;
* Ravigneaux: :math:`\\omega_{s2} = (1+h_2)\\,\\omega_c - h_2\\,\\omega_r` (short-pinion train)
  and :math:`\\omega_{s1} = (1 - h_2/h_1)\\,\\omega_c + (h_2/h_1)\\,\\omega_r` (long pinions).
"""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp

from bondgraph import BondGraph, Builder, I, OneJunction
from bondgraph.expressions import as_expression

from .kinematics import add_willis_relation

__all__ = ["double_pinion_planetary", "member_inertia", "member_speed", "ravigneaux", "simple_planetary"]


def member_inertia(member: str) -> sp.Symbol:
    """The inertia symbol of a member, ``I_<member>`` [kg m^2]."""
    return sp.Symbol(f"I_{member}")


def member_speed(member: str) -> sp.Symbol:
    """The speed symbol of a member, ``w_<member>`` [rad/s]."""
    return sp.Symbol(f"w_{member}")


def _members(b: Builder, names: Mapping[str, str], inertias: Mapping[str, object] | bool) -> None:
    for port, member in names.items():
        b.add(OneJunction(member))
        b.expose(port, member)
        value = _inertia_for(member, inertias)
        if value is not None:
            b.add(I(f"I_{member}", inertia=value, state=f"w_{member}"))
            b.bond(member, f"I_{member}")


def _inertia_for(member: str, inertias: Mapping[str, object] | bool):
    if inertias is True:
        return member_inertia(member)
    if inertias is False or inertias is None:
        return None
    if member in inertias:
        v = inertias[member]
        return None if v is None else as_expression(v, context=f"inertia of member {member!r}")
    return None


def simple_planetary(
    h: object = "h",
    *,
    name: str = "planetary",
    members: Mapping[str, str] | None = None,
    inertias: Mapping[str, object] | bool = True,
) -> BondGraph:
    """A simple planetary gear set with ports ``sun``, ring ``ring`` and ``carrier``.

    Parameters
    ----------
    h
        Ratio :math:`h = z_r/z_s` [-] (number, symbol or text).
    members
        Port -> member name (default ``{"sun": "S", "ring": "R", "carrier": "C"}``); member
        names name the symbols ``I_<member>`` and ``w_<member>``.
    inertias
        ``True``: every member gets ``I_<member>``; ``False``: none (massless members);
        a mapping member -> value (or ``None`` for no inertia) for a choice.
    """
    h = as_expression(h, context="ratio h of the simple planetary set")
    names = dict(members or {"sun": "S", "ring": "R", "carrier": "C"})
    _require_ports(names, ("sun", "ring", "carrier"), "simple planetary set")
    b = Builder(name)
    _members(b, names, inertias)
    add_willis_relation(b, f"mesh_{names['carrier']}", names["carrier"], names["sun"], 1 / (1 + h),
                        names["ring"], h / (1 + h))
    return b.build()


def double_pinion_planetary(
    h: object = "h",
    *,
    name: str = "double-pinion",
    members: Mapping[str, str] | None = None,
    inertias: Mapping[str, object] | bool = True,
) -> BondGraph:
    """A double-pinion (plus) planetary set with ports ``sun``, ``ring`` and ``carrier``.

    Two meshing planets between sun and ring reverse the sign of the Willis relation:
    :math:`\\omega_s - \\omega_c = +h\\,(\\omega_r - \\omega_c)`, so the ring turns at
    :math:`\\omega_r = \\omega_s/h + (1 - 1/h)\\,\\omega_c` (:math:`h = z_r/z_s > 1`).

    Parameters
    ----------
    h
        Ratio :math:`h = z_r/z_s` [-].
    members, inertias
        As for :func:`simple_planetary`.
    """
    h = as_expression(h, context="ratio h of the double-pinion planetary set")
    names = dict(members or {"sun": "S", "ring": "R", "carrier": "C"})
    _require_ports(names, ("sun", "ring", "carrier"), "double-pinion planetary set")
    b = Builder(name)
    _members(b, names, inertias)
    add_willis_relation(b, f"mesh_{names['ring']}", names["ring"], names["sun"], 1 / h, names["carrier"], 1 - 1 / h)
    return b.build()


def ravigneaux(
    h1: object = "h1",
    h2: object = "h2",
    *,
    name: str = "ravigneaux",
    members: Mapping[str, str] | None = None,
    inertias: Mapping[str, object] | bool = True,
) -> BondGraph:
    """A Ravigneaux set: suns ``sun1``, ``sun2``, common ``carrier`` and ``ring``.

    Parameters
    ----------
    h1, h2
        :math:`h_1 = z_{s1}/z_{s2}`, :math:`h_2 = z_r/z_{s2}` [-].
    members
        Port -> member name (default ``sun1: S1, sun2: S2, carrier: C, ring: R``).
    inertias
        As for :func:`simple_planetary`.
    """
    h1 = as_expression(h1, context="ratio h1 of the Ravigneaux set")
    h2 = as_expression(h2, context="ratio h2 of the Ravigneaux set")
    names = dict(members or {"sun1": "S1", "sun2": "S2", "carrier": "C", "ring": "R"})
    _require_ports(names, ("sun1", "sun2", "carrier", "ring"), "Ravigneaux set")
    b = Builder(name)
    _members(b, names, inertias)
    c, r = names["carrier"], names["ring"]
    add_willis_relation(b, f"mesh_{names['sun2']}", names["sun2"], c, 1 + h2, r, -h2)
    add_willis_relation(b, f"mesh_{names['sun1']}", names["sun1"], c, 1 - h2 / h1, r, h2 / h1)
    return b.build()


def _require_ports(names: Mapping[str, str], ports: tuple[str, ...], what: str) -> None:
    from bondgraph.errors import ElementError

    missing = [p for p in ports if p not in names]
    extra = [p for p in names if p not in ports]
    if missing or extra:
        raise ElementError(
            f"{what}: members must map exactly the ports {list(ports)}; missing {missing}, unexpected {extra}"
        )
