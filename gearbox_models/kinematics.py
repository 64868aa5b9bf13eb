"""The kinematic building block of planetary gear sets: a linear Willis relation.

Every planetary train imposes a relation of the form

.. math:: \\omega_\\text{out} = k_1\\,\\omega_1 + k_2\\,\\omega_2, \\qquad k_1 + k_2 = 1,

between three members.  As a bond graph it is a 0-junction fed by two transformers: the
flows into the 0-junction add up to the third member's speed, and its common effort is the
torque on that member; power conservation of the junction structure gives the torques on
the other two members, :math:`-k_1 T` and :math:`-k_2 T`.
"""

from __future__ import annotations

import sympy as sp

from bondgraph import TF, Builder, ZeroJunction

__all__ = ["add_willis_relation"]


def add_willis_relation(
    b: Builder, name: str, out: str, first: str, k1: sp.Expr, second: str, k2: sp.Expr
) -> None:
    """Add ``w_out = k1 w_first + k2 w_second`` between three member junctions of ``b``.

    Parameters
    ----------
    b
        The builder holding the member 1-junctions ``out``, ``first`` and ``second``.
    name
        Prefix of the elements added (a 0-junction ``name`` and transformers
        ``name_<first>``, ``name_<second>``).
    k1, k2
        Speed coefficients [-]; they sum to one for a planetary train.
    """
    t1, t2 = f"{name}_{first}", f"{name}_{second}"
    b.add(ZeroJunction(name), TF(t1, ratio=k1), TF(t2, ratio=k2))
    b.bond(first, f"{t1}.p1")
    b.bond(f"{t1}.p2", name)
    b.bond(second, f"{t2}.p1")
    b.bond(f"{t2}.p2", name)
    b.bond(name, out)
