"""Shift elements as switchable bond-graph elements: clutches between two members, brakes to ground.

A shift element is a :class:`~bondgraph.Switched` one-port on the slip speed:

* ``"slipping"``: it imposes its torque ``tau_<name>`` [N m] (an input, e.g. the clutch
  torque from a friction law or a controller), dissipating ``tau * w_slip``;
* ``"locked"``: a zero-flow source, the slip speed is zero and the torque becomes a
  reaction (an output of the derived model).

A clutch between members ``a`` and ``b`` sits on a 0-junction whose flow balance gives the
slip speed :math:`\\omega_a - \\omega_b`; a brake sits directly on its member's junction
(slip speed :math:`\\omega_a`).  Positive torque opposes positive slip.
"""

from __future__ import annotations

from bondgraph import Builder, Se, Sf, Switched, ZeroJunction

__all__ = ["LOCKED", "SLIPPING", "add_brake", "add_clutch", "shift_element"]

SLIPPING = "slipping"
LOCKED = "locked"


def shift_element(name: str, default: str = SLIPPING) -> Switched:
    """The switched one-port of a clutch or brake called ``name`` (torque input ``tau_<name>``)."""
    torque = f"tau_{name}"
    return Switched(
        name,
        {SLIPPING: Se(name, effort=torque, signals=(torque,)), LOCKED: Sf(name, flow=0)},
        default=default,
    )


def add_clutch(b: Builder, name: str, a: str, c: str) -> None:
    """Add clutch ``name`` between member junctions ``a`` and ``c`` (slip ``w_a - w_c``)."""
    slip = f"slip_{name}"
    b.add(ZeroJunction(slip), shift_element(name))
    b.bond(a, slip)
    b.bond(slip, c)
    b.bond(slip, name)


def add_brake(b: Builder, name: str, member: str) -> None:
    """Add brake ``name`` between member junction ``member`` and ground (slip ``w_member``)."""
    b.add(shift_element(name))
    b.bond(member, name)
