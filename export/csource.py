"""The C of an export target: CasADi-generated functions and their work sizes.

Three functions are generated with :class:`casadi.CodeGenerator` (with a header), all with
arguments ``x``, ``u`` and, when the target has symbolic parameters, ``p``:

* ``<id>_dynamics`` -> ``xdot`` (``nx``),
* ``<id>_outputs`` -> ``y`` (``ny``),
* ``<id>_jacobian`` -> the dense Jacobian of ``[xdot; y]`` with respect to ``[x; u]``,
  column-major, ``(nx + ny) x (nx + nu)`` (FMI directional derivatives, dependencies).

Every function follows CasADi's calling convention
``int f(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)``;
:class:`WorkSizes` gives the sizes of ``arg``, ``res``, ``iw`` and ``w`` that cover all three.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .target import ExportTarget

__all__ = ["GeneratedC", "WorkSizes", "export_functions", "jacobian_sparsity", "write_casadi_sources"]


@dataclass(frozen=True)
class WorkSizes:
    """Sizes of CasADi's work arrays (at least 1 each, so that C arrays are never empty)."""

    arg: int
    res: int
    iw: int
    w: int


@dataclass(frozen=True)
class GeneratedC:
    """Files written by :func:`write_casadi_sources`."""

    source: Path
    header: Path
    sizes: WorkSizes


def export_functions(target: ExportTarget) -> tuple[ca.Function, ca.Function, ca.Function]:
    """``(dynamics, outputs, jacobian)`` of ``target`` (see the module docstring)."""
    fns = target.functions
    x = ca.SX.sym("x", fns.n_states)
    u = ca.SX.sym("u", fns.n_inputs)
    p = ca.SX.sym("p", fns.n_parameters)
    args = [x, u] + ([p] if fns.n_parameters else [])
    names = ["x", "u"] + (["p"] if fns.n_parameters else [])
    xdot = fns.dynamics(*args)
    y = fns.outputs(*args)
    jac = ca.densify(ca.jacobian(ca.vertcat(xdot, y), ca.vertcat(x, u)))
    ident = target.identifier
    return (
        ca.Function(f"{ident}_dynamics", args, [xdot], names, ["xdot"]),
        ca.Function(f"{ident}_outputs", args, [y], names, ["y"]),
        ca.Function(f"{ident}_jacobian", args, [jac], names, ["J"]),
    )


def jacobian_sparsity(target: ExportTarget) -> np.ndarray:
    """Structural dependency of ``[xdot; y]`` on ``[x; u]``: a boolean ``(nx + ny, nx + nu)`` array."""
    fns = target.functions
    x = ca.SX.sym("x", fns.n_states)
    u = ca.SX.sym("u", fns.n_inputs)
    args = [x, u] + ([ca.SX.sym("p", fns.n_parameters)] if fns.n_parameters else [])
    J = ca.jacobian(ca.vertcat(fns.dynamics(*args), fns.outputs(*args)), ca.vertcat(x, u))
    rows, cols = J.sparsity().get_triplet()
    out = np.zeros(J.shape, dtype=bool)
    for r, c in zip(rows, cols, strict=True):
        if not ca.is_equal(J[r, c], 0):  # structurally present, numerically zero after frozen numbers
            out[r, c] = True
    return out


def work_sizes(functions: tuple[ca.Function, ...]) -> WorkSizes:
    """Work-array sizes covering every function of ``functions``."""
    return WorkSizes(
        arg=max(1, *(max(f.sz_arg(), f.n_in()) for f in functions)),
        res=max(1, *(max(f.sz_res(), f.n_out()) for f in functions)),
        iw=max(1, *(f.sz_iw() for f in functions)),
        w=max(1, *(f.sz_w() for f in functions)),
    )


def write_casadi_sources(target: ExportTarget, folder: Path) -> GeneratedC:
    """Write ``<id>_casadi.c`` and ``<id>_casadi.h`` into ``folder`` (which must exist).

    Returns
    -------
    GeneratedC
        The two paths and the work sizes.
    """
    functions = export_functions(target)
    stem = f"{target.identifier}_casadi"
    cg = ca.CodeGenerator(f"{stem}.c", {"with_header": True, "casadi_real": "double"})
    for f in functions:
        cg.add(f)
    cg.generate(str(folder) + "/")
    return GeneratedC(folder / f"{stem}.c", folder / f"{stem}.h", work_sizes(functions))
