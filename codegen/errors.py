"""Typed errors of the code generator.

Every error is a :class:`ValueError` (through :class:`CodegenError`), names the thing
concerned (the sympy node, the output, the mode, the compiler) and suggests a fix.
"""

from __future__ import annotations

__all__ = [
    "CodegenError",
    "CompilationError",
    "CompilerNotFoundError",
    "MissingDependencyError",
    "NotLinearError",
    "OutputSpecError",
    "ParameterError",
    "UnknownSymbolError",
    "UnsupportedExpressionError",
]


class CodegenError(ValueError):
    """Base class of every error raised by :mod:`codegen` (a :class:`ValueError`)."""


class UnsupportedExpressionError(CodegenError):
    """A sympy node that has no CasADi translation.

    Attributes
    ----------
    node_type
        Name of the sympy class (e.g. ``"Derivative"``).
    expression
        The offending sub-expression, as text (shortened).
    """

    def __init__(self, node_type: str, expression: str, supported: str):
        self.node_type = node_type
        self.expression = expression
        super().__init__(
            f"cannot translate sympy {node_type} to CasADi (in {expression}); supported are {supported}. "
            "Rewrite the law with these functions (e.g. a smooth tanh instead of an unsupported step)."
        )


class UnknownSymbolError(CodegenError):
    """A free symbol that is neither a state, an input nor a parameter of the function."""


class OutputSpecError(CodegenError):
    """An output specification names an unknown element, bond or signal, or has a bad form."""


class ParameterError(CodegenError):
    """Parameter values name unknown parameters, are not numbers, or are missing."""


class NotLinearError(CodegenError):
    """A linear form (A, B, C, D) was asked of a nonlinear model or output map."""


class CompilerNotFoundError(CodegenError):
    """No C compiler was found for the compiled path."""


class CompilationError(CodegenError):
    """The C compiler failed on the generated source."""


class MissingDependencyError(CodegenError, ImportError):
    """An optional dependency (e.g. python-control) is not installed."""
