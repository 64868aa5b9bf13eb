"""The thesis' published matrices, transcribed as a reference to compare against, never used as a result.

Provenance: the master's thesis "Controlling of automatic transmission gear shift by using model
predictive control", section 3 and appendix A, as restated in the project's digest of it
(``spec/thesis-digest.md``, section 2: the extraction of the thesis garbles its formulas, the
digest gives them whole).  The thesis writes the 7-speed gearbox with every shift element
slipping as ``A dx/dt = B tau`` with ``x = [w_R3, w_C2, w_R2]``,
``tau = [tau_Cl1, tau_Cl2, tau_Cl3, tau_Cl4, tau_Br1, tau_Br2, tau_out, tau_in]`` and the slip
and shaft speeds ``[w_Cl1, ..., w_Br2, w_out, w_in] = U x``, with ``k3 = h3/(1 + h3)``.

bondshift derives its own ``A``, ``B`` and ``U`` from the bond graph
(:func:`gearbox_models.seven_speed.seven_speed_gearbox`); these constants are only what the
derived matrices are checked against (:func:`gearbox_models.report.thesis_comparison`, shown
by ``bondshift derive seven-speed``, and tests/test_seven_speed.py).  Nothing computes with them.
"""

from __future__ import annotations

import sympy as sp

__all__ = ["SOURCE", "THESIS_A", "THESIS_B", "THESIS_INPUTS", "THESIS_STATES", "THESIS_U", "THESIS_U_ROWS"]

SOURCE = "thesis section 3 and appendix A, as restated in the project's digest"
"""Where the matrices come from, as the report names it."""

THESIS_STATES = ("w_R3", "w_C2", "w_R2")
"""The thesis' state vector (speeds of the inertias in integral causality)."""
THESIS_INPUTS = ("tau_Cl1", "tau_Cl2", "tau_Cl3", "tau_Cl4", "tau_Br1", "tau_Br2", "tau_out", "tau_in")
"""The thesis' input vector (the columns of B)."""
THESIS_U_ROWS = ("w_Cl1", "w_Cl2", "w_Cl3", "w_Cl4", "w_Br1", "w_Br2", "w_out", "w_in")
"""The rows of U: slip speeds of the six shift elements, then the output and input shaft speeds."""

_h1, _h2, _h3 = sp.symbols("h1 h2 h3", positive=True)
_I_R3, _I_C3, _I_C2, _I_S2, _I_S1, _I_R2 = sp.symbols("I_R3 I_C3 I_C2 I_S2 I_S1 I_R2")
_k3 = _h3 / (1 + _h3)
_a23 = -_I_S2 * (_h2**2 + _h2) + _I_S1 * (_h2 / _h1 - (_h2 / _h1) ** 2)

THESIS_A = sp.ImmutableMatrix([
    [_I_R3 + _I_C3 * _k3**2, 0, 0],
    [0, _I_C2 + _I_S2 * (_h2**2 + 2 * _h2 + 1) + _I_S1 * ((_h2 / _h1) ** 2 - 2 * _h2 / _h1 + 1), _a23],
    [0, _a23, _I_R2 + _I_S2 * _h2**2 + _I_S1 * (_h2 / _h1) ** 2],
])
"""The thesis' mass matrix A (3 x 3, symmetric)."""

THESIS_B = sp.ImmutableMatrix([
    [-1, -_k3, -_k3, 0, 0, 0, 0, 1],
    [1, 1 - _h2 / _h1, 1 + _h2, -1, -_h2 - 1, -1, 0, 0],
    [0, _h2 / _h1, -_h2, 1, _h2, 0, -1, 0],
])
"""The thesis' input matrix B (3 x 8; power conservation: ``B = [-U[0:7]^T, U[7]^T]``)."""

THESIS_U = sp.ImmutableMatrix([
    [1, -1, 0],
    [_k3, _h2 / _h1 - 1, -_h2 / _h1],
    [_k3, -1 - _h2, _h2],
    [0, 1, -1],
    [0, 1 + _h2, -_h2],
    [0, 1, 0],
    [0, 0, 1],
    [1, 0, 0],
])
"""The thesis' speed map U (8 x 3), rows :data:`THESIS_U_ROWS`."""
