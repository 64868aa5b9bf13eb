"""bondgraph: bond graphs, automatic causality and symbolic state equations.

The pipeline is a chain of explicit transforms, each returning a new frozen object::

    BondGraph --causality()--> CausalGraph --derive()--> Model --state_space()--> LinearStateSpace

This package knows nothing about gearboxes and imports nothing from the rest of bondshift.
"""

from .causality import CausalGraph, assign_causality
from .derivation import derive
from .elements import EFFORT, FLOW, GY, TF, C, Element, I, OneJunction, OnePort, R, Se, Sf, Switched, ZeroJunction
from .errors import (
    AlgebraicLoopError,
    BondGraphError,
    CausalityError,
    DerivationError,
    ElementError,
    ExpressionError,
    GraphValidationError,
    ModeError,
)
from .expressions import parse_expression
from .graph import Bond, BondGraph, Builder, PortRef
from .model import Model
from .statespace import LinearStateSpace

J0 = ZeroJunction
J1 = OneJunction

__all__ = [
    "EFFORT",
    "FLOW",
    "GY",
    "J0",
    "J1",
    "TF",
    "AlgebraicLoopError",
    "Bond",
    "BondGraph",
    "BondGraphError",
    "Builder",
    "C",
    "CausalGraph",
    "CausalityError",
    "DerivationError",
    "Element",
    "ElementError",
    "ExpressionError",
    "GraphValidationError",
    "I",
    "LinearStateSpace",
    "ModeError",
    "Model",
    "OneJunction",
    "OnePort",
    "PortRef",
    "R",
    "Se",
    "Sf",
    "Switched",
    "ZeroJunction",
    "assign_causality",
    "derive",
    "parse_expression",
]
