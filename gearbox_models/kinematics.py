"""The kinematic building block of planetary gear sets: a linear Willis relation.

Every planetary train imposes a relation of the form

.. math:: \\omega_\\text{out} = k_1\\,\\omega_1 + k_2\\,\\omega_2, \\qquad k_1 + k_2 = 1,

between three members.  As a bond graph it is a 0-junction fed by two transformers: the
flows into the 0-junction add up to the third member's speed, and its common effort is the
torque on that member; power conservation of the junction structure gives the torques on
the other two members, :math:`-k_1 T` and :math:`-k_2 T`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from bondgraph import TF, Builder, ZeroJunction

__all__ = [
    "KinematicMode",
    "add_willis_relation",
    "kinematic_mode",
    "kinematic_ratio_function",
    "rigid_with_input",
    "speed_constraints",
]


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


# ============================================================================= kinematic route
GEAR = "gear"
FREE = "free"
INPUT_LOCKED = "input locked"
OUTPUT_LOCKED = "output locked"
OVER_CONSTRAINED = "over-constrained"

_GENERIC = (sp.Rational(1709, 1000), sp.Rational(2213, 1000), sp.Rational(1931, 1000), sp.Rational(2617, 1000))
"""Generic ratio values for sets left symbolic (the rank of the kinematics is generic)."""


@dataclass(frozen=True)
class KinematicMode:
    """A mode classified from the speed constraints alone (no bond graph, no inertias).

    Attributes
    ----------
    kind
        ``gear``, ``free``, ``input locked``, ``output locked`` or ``over-constrained``.
    dof
        Degrees of freedom left (speeds not fixed by the constraints).
    ratio
        ``w_in / w_out`` of a gear at the gearbox's ratios (generic values for symbolic ones);
        ``nan`` otherwise.
    reason
        One sentence.
    """

    kind: str
    dof: int
    ratio: float
    reason: str


def speed_constraints(gearbox, locked: Iterable[str] = (), values: Mapping | None = None, *,
                      generic: bool = True) -> sp.Matrix:
    """Rows ``a . w = 0`` over the member speeds ``w`` (order :attr:`Gearbox.members`).

    One Willis row per simple or double-pinion set, two per Ravigneaux set, one per joined
    pair, grounded member and locked element.  Ratios take ``values`` (symbol -> number),
    else the gearbox's values, else generic numbers (``generic=False``: their symbols).
    """
    sub = {**gearbox.substitutions(), **dict(values or {})}
    index = {m: i for i, m in enumerate(gearbox.members)}
    rows: list[dict[int, sp.Expr]] = []
    for k, s in enumerate(gearbox.sets):
        h = [sp.sympify(v if v is not None else sym).xreplace(sub) for sym, v in zip(s.ratio_symbols, s.ratio_values,
                                                                                      strict=True)]
        h = [_exact(x) if x.is_number else (_GENERIC[(k + j) % len(_GENERIC)] if generic else x)
             for j, x in enumerate(h)]
        rows += _willis_rows(s, h, index)
    for group in gearbox.joins:
        rows += [{index[a]: 1, index[b]: -1} for a, b in itertools.pairwise(group)]
    rows += [{index[m]: 1} for m in gearbox.grounded]
    for name in locked:
        e = gearbox.element(name)
        rows.append({index[e.members[0]]: 1, index[e.members[1]]: -1} if len(e.members) == 2
                    else {index[e.members[0]]: 1})
    a = sp.zeros(len(rows), len(index))
    for i, row in enumerate(rows):
        for j, v in row.items():
            a[i, j] += v
    return a


def _exact(x: sp.Expr) -> sp.Expr:
    """Floats as the exact decimal they print as (ranks are then exact)."""
    return sp.Rational(repr(float(x))) if isinstance(x, sp.Float) else x


def _willis_rows(s, h, index) -> list[dict[int, sp.Expr]]:
    m = s.member_of
    if s.kind == "simple":  # (1 + h) w_c = w_s + h w_r
        return [{index[m["carrier"]]: 1 + h[0], index[m["sun"]]: -1, index[m["ring"]]: -h[0]}]
    if s.kind == "double-pinion":  # w_s - w_c = h (w_r - w_c)
        return [{index[m["sun"]]: 1, index[m["carrier"]]: h[0] - 1, index[m["ring"]]: -h[0]}]
    h1, h2 = h  # Ravigneaux: w_s2 = (1+h2) w_c - h2 w_r; w_s1 = (1 - h2/h1) w_c + (h2/h1) w_r
    return [{index[m["sun2"]]: 1, index[m["carrier"]]: -(1 + h2), index[m["ring"]]: h2},
            {index[m["sun1"]]: 1, index[m["carrier"]]: -(1 - h2 / h1), index[m["ring"]]: -h2 / h1}]


def kinematic_mode(gearbox, locked: Iterable[str], values: Mapping | None = None) -> KinematicMode:
    """Classify locking ``locked`` from the speed constraints (exact rational arithmetic).

    Over-constrained: a lock adds no independent constraint (redundant or contradicting
    locks: the reaction torques are statically indeterminate).  Otherwise the null space of
    the constraints gives the degrees of freedom and whether input and output can turn.
    """
    locked = tuple(locked)
    base = speed_constraints(gearbox, (), values)
    full = speed_constraints(gearbox, locked, values)
    n = full.shape[1]
    if full.rank() < base.rank() + len(locked):
        return KinematicMode(OVER_CONSTRAINED, n - full.rank(), math.nan,
                             "a lock adds no independent speed constraint (redundant locks)")
    null = full.nullspace()
    dof = len(null)
    i_in, i_out = gearbox.members.index(gearbox.input), gearbox.members.index(gearbox.output)
    w_in_free = any(v[i_in] != 0 for v in null)
    w_out_free = any(v[i_out] != 0 for v in null)
    if not w_in_free:
        return KinematicMode(INPUT_LOCKED, dof, math.nan, f"the locks hold the input {gearbox.input} at standstill")
    if not w_out_free:
        return KinematicMode(OUTPUT_LOCKED, dof, math.nan, f"the locks hold the output {gearbox.output} at standstill")
    if dof == 1:
        v = null[0]
        return KinematicMode(GEAR, 1, float(v[i_in] / v[i_out]), "one degree of freedom, input and output turning")
    return KinematicMode(FREE, dof, math.nan, f"{dof} degrees of freedom remain")


def kinematic_ratio_function(gearbox, locked: Iterable[str], symbols: Sequence[sp.Symbol]):
    """``ratio(*h)``: the overall ratio ``w_in / w_out`` of a gear at ratio values ``h`` [-].

    ``symbols`` orders the arguments.  The speed constraints are lambdified once; each call
    solves them with ``w_out = 1`` (least squares, exact for a gear) in floating point.
    """
    sym = gearbox.symbolic()
    a = speed_constraints(sym, locked, generic=False)
    fa = sp.lambdify(tuple(symbols), a, "numpy")
    i_in, i_out = sym.members.index(sym.input), sym.members.index(sym.output)
    n = a.shape[1]

    def ratio(*h: float) -> float:
        m = np.vstack([np.asarray(fa(*h), dtype=float), np.eye(n)[i_out]])
        rhs = np.zeros(m.shape[0])
        rhs[-1] = 1.0
        w = np.linalg.lstsq(m, rhs, rcond=None)[0]
        return float(w[i_in])

    return ratio


def rigid_with_input(gearbox) -> dict[str, float]:
    """Members whose speed is fixed by the input speed alone, whatever the shift elements do.

    Returns member -> :math:`\\partial\\omega_m/\\partial\\omega_{in}` (the input itself with 1):
    the members of the null space of the permanent constraints (sets, joins, grounded
    members) whose row is proportional to the input's.  For the thesis' gearbox: R3 (1) and
    C3 (:math:`h_3/(1+h_3)`, sun S3 grounded).
    """
    null = speed_constraints(gearbox).nullspace()
    basis = sp.Matrix.hstack(*null) if null else sp.zeros(len(gearbox.members), 0)
    i_in = gearbox.members.index(gearbox.input)
    row_in = basis.row(i_in)
    k = next((j for j in range(basis.shape[1]) if row_in[j] != 0), None)
    out = {}
    if k is None:
        return out
    for i, m in enumerate(gearbox.members):
        gain = basis[i, k] / row_in[k]
        if basis.row(i) == gain * row_in and gain != 0:
            out[m] = float(gain)
    return out
