"""Typed errors of the bond-graph core.

Every error names the element, port or bond concerned, says what was expected and what
was found, and suggests a fix.  Validation collects *all* problems of a graph before it
raises, so one run tells the user everything that is wrong (the pattern of
``sympy.physics.mechanics.system``).
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "AlgebraicLoopError",
    "BondGraphError",
    "CausalityError",
    "DerivationError",
    "ElementError",
    "ExpressionError",
    "GraphValidationError",
    "ModeError",
]


class BondGraphError(ValueError):
    """Base class of every error raised by :mod:`bondgraph` (a :class:`ValueError`)."""


class ElementError(BondGraphError):
    """An element was declared with an invalid name, parameter or law."""


class _ProblemListError(BondGraphError):
    """An error that carries a list of independent problems, all reported at once."""

    headline = "problems found"

    def __init__(self, problems: Iterable[str], subject: str = ""):
        self.problems: tuple[str, ...] = tuple(problems)
        self.subject = subject
        where = f" in {subject!r}" if subject else ""
        n = len(self.problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{n} {self.headline}{where}:\n{lines}")

    def one_line(self) -> str:
        """The error as a single line (for command-line tools)."""
        where = f" in {self.subject!r}" if self.subject else ""
        return f"{len(self.problems)} {self.headline}{where}: " + "; ".join(self.problems)


class GraphValidationError(_ProblemListError):
    """The structure of a bond graph is invalid (arity, names, dangling ports, ...)."""

    headline = "structural problem(s)"


class CausalityError(_ProblemListError):
    """Causality cannot be assigned without conflict (e.g. two flow sources on a 1-junction)."""

    headline = "causal conflict(s)"


class ModeError(BondGraphError):
    """A mode names an unknown switched element or an unknown mode of one."""


class AlgebraicLoopError(BondGraphError):
    """A zero-order causal loop that cannot be solved symbolically."""


class ExpressionError(BondGraphError):
    """An expression (from a file or a law) uses something that is not allowed."""


class DerivationError(BondGraphError):
    """The equations cannot be derived (e.g. a nonlinear law fed by a derivative-causality term)."""
