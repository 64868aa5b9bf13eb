"""Affine forms over derivative unknowns, with elimination that keeps expressions nested.

During derivation every bond variable is an :class:`Affine`: a sympy expression in states
and inputs plus a linear combination of *unknowns*: the state derivatives and, for storage
in derivative causality, the symbols ``D`` standing for the time derivative of the
variable imposed on them.  Each ``D`` has a definition (an :class:`Affine` in earlier
unknowns) and a creation index.

Eliminating a ``D`` as soon as every unknown of its definition is already present in a
form merges terms instead of multiplying them out.  For a chain of inertias rigidly
coupled by transformers this yields the reflected inertia in nested (Horner) form
``J0 + n0**2*(J1 + n1**2*(J2 + ...))``, linear in the chain length, where substituting
naively gives the flat sum of products whose size grows with the square of the length.
"""

from __future__ import annotations

from collections.abc import Iterable

import sympy as sp

__all__ = ["Affine", "Unknowns"]


class Affine:
    """``const + sum(coeff * unknown)``; immutable by convention."""

    __slots__ = ("const", "lin")

    def __init__(self, const: sp.Expr = sp.S.Zero, lin: dict[sp.Symbol, sp.Expr] | None = None):
        self.const = const
        self.lin = lin or {}

    @property
    def is_pure(self) -> bool:
        """True when no unknown appears."""
        return not self.lin

    def expr(self) -> sp.Expr:
        """The form as one sympy expression (unknowns as plain symbols)."""
        return sp.Add(self.const, *(c * k for k, c in self.lin.items()))

    def __repr__(self) -> str:
        return f"Affine({self.const}, {self.lin})"


class Unknowns:
    """Registry of unknowns (state derivatives and ``D`` symbols) and their definitions."""

    def __init__(self):
        self.index: dict[sp.Symbol, int] = {}
        self.definition: dict[sp.Symbol, Affine] = {}

    def add_state_derivative(self, symbol: sp.Symbol) -> None:
        """Register a state derivative (never eliminated)."""
        self.index[symbol] = -1

    def add_derivative(self, symbol: sp.Symbol, definition: Affine) -> None:
        """Register ``symbol = definition`` (definition in earlier unknowns)."""
        self.index[symbol] = len(self.index)
        self.definition[symbol] = definition

    def combine(self, terms: Iterable[tuple[sp.Expr, Affine]], const: sp.Expr = sp.S.Zero) -> Affine:
        """``const + sum(c * a)``, with merging elimination (see module docstring)."""
        consts = [const]
        lin: dict[sp.Symbol, list[sp.Expr]] = {}
        for c, a in terms:
            if a.const != 0:
                consts.append(_scale(c, a.const))
            for k, v in a.lin.items():
                lin.setdefault(k, []).append(_product(c, v) if c != 1 else v)
        out = {k: sp.Add(*v) for k, v in lin.items()}
        form = Affine(sp.Add(*consts), {k: v for k, v in out.items() if v != 0})
        return self.merge(form)

    def merge(self, form: Affine) -> Affine:
        """Eliminate every ``D`` whose definition uses only unknowns already in ``form``."""
        if len(form.lin) < 2:
            return form
        changed = True
        while changed:
            changed = False
            for d in sorted(form.lin, key=self.index.__getitem__, reverse=True):
                definition = self.definition.get(d)
                if definition is None:
                    continue
                others = form.lin.keys() - {d}
                if definition.lin and definition.lin.keys() <= others:
                    form = self._substitute(form, d)
                    changed = True
                    break
        return form

    def eliminate_all(self, form: Affine) -> Affine:
        """Eliminate every ``D``, newest first; the result has state derivatives only."""
        while True:
            ds = [d for d in form.lin if d in self.definition]
            if not ds:
                return form
            form = self._substitute(form, max(ds, key=self.index.__getitem__))

    def _substitute(self, form: Affine, d: sp.Symbol) -> Affine:
        c = form.lin[d]
        definition = self.definition[d]
        lin = {k: v for k, v in form.lin.items() if k != d}
        for k, v in definition.lin.items():
            term = _product(c, v)
            lin[k] = lin[k] + term if k in lin else term
            if lin[k] == 0:
                del lin[k]
        const = form.const + _product(c, definition.const) if definition.const != 0 else form.const
        return Affine(const, lin)


_FLAT_LIMIT = 8


def _scale(c: sp.Expr, e: sp.Expr) -> sp.Expr:
    """``c * e``, keeping a long product nested instead of re-flattening it.

    Along a chain of transformers each flow is the previous one times a ratio; flattening
    the product at every step costs the square of the chain length.
    """
    if c == 1:
        return e
    if e.is_Add:
        return _product(c, e)
    if e.is_Mul and not getattr(c, "is_Number", True) and (len(e.args) >= _FLAT_LIMIT or any(a.is_Mul for a in e.args)):
        return sp.Mul(c, e, evaluate=False)  # already long, or already nested: keep nesting
    return c * e


def _product(c: sp.Expr, e: sp.Expr) -> sp.Expr:
    """``c * e``, without distributing a number ``c`` over a sum ``e``.

    sympy rewrites ``2*(x + y)`` as ``2*x + 2*y``; along a chain of transformers with numeric
    ratios every step would redistribute the whole sum built so far (a cost quadratic in the
    chain length).  The product is kept as it is instead (``Mul(c, e)`` unevaluated); sympy
    does not redistribute it when it is multiplied or added later.
    """
    if getattr(c, "is_Number", False) and e.is_Add:
        if c == 0:
            return sp.S.Zero
        return sp.Mul(c, e, evaluate=False)
    return c * e
