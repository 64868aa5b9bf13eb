"""Zero-order-hold discretisation of a continuous linear state space.

With the input held constant over a sample of length ``dt``,

.. math:: x_{k+1} = A_d x_k + B_d u_k, \\qquad
          \\exp\\left(\\begin{bmatrix} A & B \\\\ 0 & 0 \\end{bmatrix} dt\\right)
          = \\begin{bmatrix} A_d & B_d \\\\ 0 & I \\end{bmatrix},

and ``C``, ``D`` are unchanged (the method of ``scipy.signal.cont2discrete(..., method="zoh")``).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from .errors import CodegenError

__all__ = ["zoh"]


def zoh(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Discretise ``(A, B, C, D)`` with a zero-order hold at sample time ``dt``.

    Parameters
    ----------
    A, B, C, D
        Continuous-time matrices (``n x n``, ``n x m``, ``p x n``, ``p x m``).
    dt
        Sample time [s], positive and finite.

    Returns
    -------
    tuple of numpy.ndarray
        ``(Ad, Bd, C, D)``.

    Raises
    ------
    CodegenError
        For a non-positive or non-finite ``dt`` or inconsistent shapes.
    """
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise CodegenError(f"sample time dt={dt!r} is not a number; give it in seconds, e.g. dt=0.01") from None
    if not (math.isfinite(dt) and dt > 0):
        raise CodegenError(f"sample time dt={dt} must be positive and finite; give it in seconds, e.g. dt=0.01")
    A, B, C, D = (np.asarray(mat, dtype=float) for mat in (A, B, C, D))
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise CodegenError(f"A must be a square matrix, found shape {A.shape}")
    n = A.shape[0]
    if B.ndim != 2 or B.shape[0] != n:
        raise CodegenError(f"B must have {n} rows (one per state), found shape {B.shape}")
    m = B.shape[1]
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A * dt
    block[:n, n:] = B * dt
    E = scipy.linalg.expm(block)
    return E[:n, :n], E[:n, n:], C, D
