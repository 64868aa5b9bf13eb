"""Errors of :mod:`export`: every one is a :class:`ValueError` naming what to fix."""

from __future__ import annotations

__all__ = [
    "ExportError",
    "InvalidIdentifierError",
    "ModeNotDerivableError",
    "NotLinearModeError",
    "TargetExistsError",
    "UnboundParameterError",
]


class ExportError(ValueError):
    """Base class of the export errors."""


class ModeNotDerivableError(ExportError):
    """The requested mode of the model does not derive (causal conflict, singular loop, bad mode)."""


class UnboundParameterError(ExportError):
    """Symbolic parameters without a value: an artefact needs a (start) value for each."""


class TargetExistsError(ExportError, FileExistsError):
    """The target file or folder exists (and is not empty); pass ``force=True`` (``--force``)."""


class InvalidIdentifierError(ExportError):
    """A name that is not a C identifier even after sanitising."""


class NotLinearModeError(ExportError):
    """A linear-only export (.mat) of a mode whose dynamics or outputs are not affine in x and u."""
