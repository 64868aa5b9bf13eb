"""The error of shift controllers and a checked number."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ShiftControlError", "check_finite"]


class ShiftControlError(ValueError):
    """A shift controller set up with a bad parameter or run on an unsuitable shift (named in the message)."""


def check_finite(name: str, v: object, *, positive: bool = False, non_negative: bool = False,
                 error: type[ShiftControlError] = ShiftControlError) -> float:
    """``v`` as a float, or ``error`` (a :class:`ShiftControlError`) naming ``name`` (not finite, wrong sign)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
        raise error(f"{name} must be a finite number, found {v!r}")
    if positive and not v > 0:
        raise error(f"{name} must be positive, found {v!r}")
    if non_negative and not v >= 0:
        raise error(f"{name} must be non-negative, found {v!r}")
    return float(v)
