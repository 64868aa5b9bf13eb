"""A symbolic linear state space with named signals (in the spirit of python-control's ``StateSpace``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import sympy as sp

from .errors import DerivationError

__all__ = ["LinearStateSpace"]


@dataclass(frozen=True)
class LinearStateSpace:
    """``dx/dt = A x + B u``, ``y = C x + D u`` with symbolic entries and named signals.

    Attributes
    ----------
    A, B, C, D
        The matrices (sympy, possibly with parameters).
    state_names, input_names, output_names
        Signal names, in the order of the matrix rows/columns.
    parameters
        Free symbols the matrices may contain.
    """

    A: sp.ImmutableMatrix
    B: sp.ImmutableMatrix
    C: sp.ImmutableMatrix
    D: sp.ImmutableMatrix
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    parameters: tuple[sp.Symbol, ...] = ()

    def subs(self, values: Mapping) -> LinearStateSpace:
        """Substitute parameter values (symbols or names as keys), all at once.

        Symbols are replaced simultaneously in one pass over each entry (``xreplace``), which
        is linear in the size of the entries; sympy's ``subs`` substitutes one symbol after the
        other, which on the entries of a 1000-inertia chain (2000 parameters) does not end.
        Keys that are not symbols go through ``subs``.
        """
        sub = {sp.Symbol(k) if isinstance(k, str) else k: sp.sympify(v) for k, v in values.items()}
        atoms = {k: v for k, v in sub.items() if isinstance(k, sp.Symbol)}
        other = {k: v for k, v in sub.items() if not isinstance(k, sp.Symbol)}

        def replace(m: sp.Matrix) -> sp.ImmutableMatrix:
            m = m.xreplace(atoms)
            return sp.ImmutableMatrix(m.subs(other) if other else m)

        mats = [replace(m) for m in (self.A, self.B, self.C, self.D)]
        rest = tuple(p for p in self.parameters if p not in sub)
        return LinearStateSpace(*mats, self.state_names, self.input_names, self.output_names, rest)

    def numeric(self, values: Mapping | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` as float arrays after substituting ``values``.

        Raises
        ------
        DerivationError
            Naming the parameters that were left without a value.
        """
        ss = self.subs(values or {})
        free = set().union(*(m.free_symbols for m in (ss.A, ss.B, ss.C, ss.D)))
        if free:
            raise DerivationError(
                f"no value given for {sorted(map(str, free))}; pass them in values={{...}}"
            )
        return tuple(np.array(m.tolist(), dtype=float).reshape(m.shape) for m in (ss.A, ss.B, ss.C, ss.D))
