"""Depth of nested expressions, and rebalancing of long Horner chains to logarithmic depth.

The derivation keeps the reflected inertia of a rigid chain in nested (Horner) form,
``a0 + m0*(a1 + m1*(a2 + ...))``: its size is linear in the chain length, but its depth is
too, about two levels per element.  sympy's printers, ``subs``, ``lambdify`` and
``simplify`` recurse over the tree, so past ~150 elements they raise ``RecursionError``.

:func:`balance` rewrites such a chain of ``K`` levels by halves,
``H(i, j) = S(i, m) + P(i, m) * H(m, j)`` with ``P`` the product of the level factors of
``[i, m)``, which is equal, of depth ``O(log K)`` and of size ``O(K log K)``.  When the
factors are numbers, the products of the halves are numbers and sympy distributes them, so
that a numeric chain comes out as a flat sum of ``K`` terms, built in ``O(K log K)``.
"""

from __future__ import annotations

import sympy as sp

__all__ = ["BALANCE_DEPTH", "balance", "depth"]

BALANCE_DEPTH = 60
"""Expressions nested deeper than this are rebalanced by :func:`balance` (shallower ones are kept)."""


def depth(expr: sp.Basic) -> int:
    """Nesting depth of ``expr`` (an atom has depth 1); iterative, shared subtrees counted once."""
    known: dict[int, int] = {}
    stack: list[tuple[sp.Basic, bool]] = [(expr, False)]
    while stack:
        e, ready = stack.pop()
        key = id(e)
        if key in known:
            continue
        if ready or not e.args:
            known[key] = 1 + max((known[id(a)] for a in e.args), default=0)
            continue
        stack.append((e, True))
        stack.extend((a, False) for a in e.args if id(a) not in known)
    return known[id(expr)]


def balance(expr: sp.Expr, limit: int = BALANCE_DEPTH) -> sp.Expr:
    """``expr``, equal, with every Horner chain rebalanced if ``expr`` is nested deeper than ``limit``.

    Parameters
    ----------
    expr
        Any expression; one of depth at most ``limit`` is returned unchanged (the same object).
    limit
        Depth above which to rebalance.

    Returns
    -------
    sympy.Expr
        An equal expression of depth ``O(log)`` in the chain lengths.
    """
    if not isinstance(expr, sp.Expr) or depth(expr) <= limit:
        return expr
    return _balanced(expr, limit)


def _balanced(expr: sp.Expr, limit: int) -> sp.Expr:
    levels, tail = _unroll(expr)
    if not levels:  # not a chain at its top: rebalance the arguments
        if depth(expr) <= limit:
            return expr
        return expr.func(*(_balanced(a, limit) if isinstance(a, sp.Expr) else a for a in expr.args))
    parts = [(_balanced(a, limit), _balanced(m, limit)) for a, m in levels]
    s, p = _halves(parts, 0, len(parts))
    return s + p * _balanced(tail, limit)


def _unroll(expr: sp.Expr) -> tuple[list[tuple[sp.Expr, sp.Expr]], sp.Expr]:
    """``expr = a0 + m0*(a1 + m1*(... + m_{K-1}*tail))`` as ``([(a0, m0), ...], tail)``, iteratively.

    A level is a sum with one term ``m * (sum)`` (the deepest such term) or a product with
    one sum factor (then ``a = 0``); anything else ends the chain.
    """
    levels = []
    e = expr
    while True:
        split = _level(e)
        if split is None:
            return levels, e
        a, m, e = split
        levels.append((a, m))


def _level(e: sp.Expr) -> tuple[sp.Expr, sp.Expr, sp.Expr] | None:
    if e.is_Mul:
        sums = [f for f in e.args if f.is_Add]
        if len(sums) != 1:
            return None
        inner = sums[0]
        rest = [f for f in e.args if f is not inner]
        return sp.S.Zero, sp.Mul(*rest), inner
    if e.is_Add:
        nested = [t for t in e.args if t.is_Mul and sum(1 for f in t.args if f.is_Add) == 1]
        if not nested:
            return None
        term = max(nested, key=_chain_length)
        others = [t for t in e.args if t is not term]
        inner = next(f for f in term.args if f.is_Add)
        factors = [f for f in term.args if f is not inner]
        return sp.Add(*others), sp.Mul(*factors), inner
    return None


def _chain_length(term: sp.Expr, cap: int = 64) -> int:
    """How many nested sums follow below ``term`` along first sum factors (up to ``cap``): picks the spine."""
    n = 0
    e = term
    while n < cap:
        inner = next((f for f in e.args if f.is_Add), None) if e.is_Mul else None
        if inner is None and e.is_Add:
            inner = next((f for t in e.args if t.is_Mul for f in t.args if f.is_Add), None)
        if inner is None:
            return n
        e = inner
        n += 1
    return n


def _halves(parts: list[tuple[sp.Expr, sp.Expr]], i: int, j: int) -> tuple[sp.Expr, sp.Expr]:
    """``(S, P)`` with ``H(i, j)(inner) = S + P * inner`` for the levels ``[i, j)``."""
    if j - i == 1:
        return parts[i]
    m = (i + j) // 2
    s1, p1 = _halves(parts, i, m)
    s2, p2 = _halves(parts, m, j)
    return s1 + p1 * s2, p1 * p2
