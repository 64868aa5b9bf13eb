"""Evaluation time of the generated dynamics: sympy-lambdify vs CasADi SX vs compiled C.

For each workload (reference models and, when it exists, the 7-speed gearbox in two
modes), with every parameter frozen to a number as the simulator uses it, the time per
evaluation of ``xdot = f(x, u)`` is measured for

* ``sympy lambdify (numpy), per call`` – a Python call per point;
* ``sympy lambdify (numpy), vectorised`` – one call on arrays of ``N`` points;
* ``CasADi SX, per call`` – ``Function.__call__`` from Python (dominated by Python overhead);
* ``CasADi SX, map(N)`` – one call of ``Function.map(N)`` (the SX virtual machine);
* ``compiled C, per call`` – the ``casadi.external`` function called from Python;
* ``compiled C, per call (DM args, .call)`` – the same with ``DM`` arguments in a list
  (no numpy conversion): the cheapest call from Python;
* ``compiled C, external.map(N)`` – ``map(N)`` of the external function (CasADi calls
  the shared library once per point, with its per-call bookkeeping);
* ``compiled C, map compiled in C(N)`` – ``Function.map(N)`` of the SX dynamics itself
  generated and compiled: one C loop over the points, i.e. the function time without
  Python or CasADi-dispatch overhead.  The target applies to this row.

Arguments of the per-call rows are numpy arrays (as a simulator passes them); the batched
rows take CasADi ``DM`` matrices converted once.

Target (issue 4), reported as PASS/FAIL and never asserted: compiled C under 1 microsecond
per evaluation, measured batched.

Run: ``python -m benchmarks.bench_codegen [--batch 20000] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import importlib
import time
import timeit
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
import sympy as sp

from bondgraph import BondGraph
from bondgraph.library import damped_chain, two_inertias_shaft
from codegen import CompilerNotFoundError, compile_functions, make_functions

__all__ = ["TARGET_COMPILED_S", "Row", "main", "measure"]

TARGET_COMPILED_S = 1e-6
"""Target time per evaluation of the compiled dynamics (batched)."""
COMPILED_LOOP = "compiled C, map compiled in C"
"""Label of the row the target applies to."""


@dataclass(frozen=True)
class Row:
    """One measurement: ``seconds`` per evaluation of ``method`` on ``workload``."""

    workload: str
    method: str
    seconds: float


def _seven_speed() -> Callable[[], BondGraph] | None:
    try:
        factory = getattr(importlib.import_module("gearbox_models"), "seven_speed", None)
        if not callable(factory):
            factory = getattr(importlib.import_module("gearbox_models.seven_speed"), "seven_speed", None)
    except ImportError:
        return None
    return factory if callable(factory) else None


def workloads() -> list[tuple[str, BondGraph, dict]]:
    """``(label, graph, mode)`` of the measured models."""
    out = [
        ("two-inertias-shaft (3 states)", two_inertias_shaft(), {}),
        ("damped-chain-10 (10 states)", damped_chain(10), {}),
    ]
    factory = _seven_speed()
    if factory is not None:
        g = factory()
        out.append(("seven-speed, all slipping", g, {}))
        out.append(("seven-speed, 1st gear (Cl2+Br2)", g, {"Cl2": "locked", "Br2": "locked"}))
    return out


def _best(stmt: Callable[[], object], number: int, repeat: int) -> float:
    return min(timeit.repeat(stmt, number=number, repeat=repeat)) / number


def _calls_for(stmt: Callable[[], object], budget_s: float = 0.05) -> int:
    t0 = time.perf_counter()
    stmt()
    one = max(time.perf_counter() - t0, 1e-7)
    return max(1, int(budget_s / one))


def measure(label: str, graph: BondGraph, mode: dict, batch: int, repeat: int) -> list[Row]:
    """Time every method on one model in one mode."""
    model = graph.derive(mode)
    rng = np.random.default_rng(0)
    values = {p.name: float(v) for p, v in zip(model.parameters, rng.uniform(0.5, 2.0, len(model.parameters)),
                                               strict=True)}
    fns = make_functions(model, parameters=values, jacobians=False)
    nx, nu = fns.n_states, fns.n_inputs
    x1, u1 = rng.uniform(-1, 1, nx), rng.uniform(-1, 1, nu)
    X, U = rng.uniform(-1, 1, (nx, batch)), rng.uniform(-1, 1, (nu, batch))
    rows: list[Row] = []

    # sympy: M^-1 f with the parameters substituted (the same function the CasADi ones compute)
    sub = {p: values[p.name] for p in model.parameters}
    M = model.mass_matrix.xreplace(sub)
    if M.free_symbols:  # state-dependent mass matrix: the symbolic inverse
        rhs = list(model.rhs.xreplace(sub))
    else:
        minv = np.linalg.inv(np.array(M.tolist(), dtype=float))
        rhs = list(sp.Matrix(minv) * model.forcing.xreplace(sub))
    lam = sp.lambdify((model.states, model.inputs), rhs, "numpy")
    rows.append(Row(label, "sympy lambdify (numpy), per call", _per_call(lambda: lam(x1, u1), repeat)))

    def vectorised():
        return np.array(np.broadcast_arrays(*lam(X, U)))

    rows.append(Row(label, "sympy lambdify (numpy), vectorised", _best(vectorised, 3, repeat) / batch))

    rows.append(Row(label, "CasADi SX, per call", _per_call(lambda: fns.dynamics(x1, u1), repeat)))
    sx_map = fns.dynamics.map(batch)
    rows.append(Row(label, f"CasADi SX, map({batch})", _best(lambda: sx_map(X, U), 3, repeat) / batch))

    try:
        comp = fns.compile()
        # the batched function itself generated and compiled: a C loop over the points
        loop = compile_functions([fns.dynamics.map(batch)], name=f"bench_{label}_map").functions
    except CompilerNotFoundError as exc:
        print(f"  {label}: compiled C skipped ({exc})")
        return rows
    ext = comp.dynamics
    ext_map = ext.map(batch)
    c_loop = next(iter(loop.values()))
    DX, DU = ca.DM(X), ca.DM(U)  # convert once: the batched calls then measure the function, not numpy -> DM
    rows.append(Row(label, "compiled C, per call", _per_call(lambda: ext(x1, u1), repeat)))
    dx1, du1 = ca.DM(x1), ca.DM(u1)
    rows.append(Row(label, "compiled C, per call (DM args, .call)", _per_call(lambda: ext.call([dx1, du1]), repeat)))
    rows.append(Row(label, f"compiled C, external.map({batch})", _best(lambda: ext_map(DX, DU), 5, repeat) / batch))
    rows.append(Row(label, f"{COMPILED_LOOP}({batch})", _best(lambda: c_loop(DX, DU), 5, repeat) / batch))
    check = np.array(c_loop(DX, DU).full())
    ref = np.array(np.broadcast_arrays(*lam(X, U)), dtype=float).reshape(nx, batch)
    assert np.allclose(check, ref, rtol=1e-9, atol=1e-9), f"{label}: compiled and sympy disagree"
    return rows


def _per_call(stmt: Callable[[], object], repeat: int) -> float:
    return _best(stmt, _calls_for(stmt), repeat)


def _fmt(seconds: float) -> str:
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9)):
        if seconds >= scale:
            return f"{seconds / scale:8.2f} {unit}"
    return f"{seconds / 1e-9:8.2f} ns"


def print_table(rows: list[Row]) -> None:
    """The measurements per workload, with the ratio to the fastest method of that workload."""
    header = f"{'workload':34s} {'method':44s} {'time / eval':>12s} {'x fastest':>10s}"
    print(header)
    print("-" * len(header))
    for wl in dict.fromkeys(r.workload for r in rows):
        group = [r for r in rows if r.workload == wl]
        fastest = min(r.seconds for r in group)
        for r in group:
            print(f"{wl:34s} {r.method:44s} {_fmt(r.seconds):>12s} {r.seconds / fastest:10.1f}")
        print()


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table and the target verdicts."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_codegen", description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=20000, help="points per batched call (default 20000)")
    ap.add_argument("--repeat", type=int, default=5, help="repeats; the best is reported (default 5)")
    args = ap.parse_args(argv)
    print(f"code generation benchmark: casadi {ca.__version__}, sympy {sp.__version__}, batch {args.batch}")
    rows: list[Row] = []
    for label, graph, mode in workloads():
        t0 = time.perf_counter()
        rows.extend(measure(label, graph, mode, args.batch, args.repeat))
        print(f"  measured {label} in {time.perf_counter() - t0:.1f} s")
    print()
    print_table(rows)
    for r in rows:
        if r.method.startswith(COMPILED_LOOP):
            verdict = "PASS" if r.seconds < TARGET_COMPILED_S else "FAIL"
            print(f"{verdict}: compiled dynamics of {r.workload}: {_fmt(r.seconds).strip()} per evaluation "
                  f"(target < {_fmt(TARGET_COMPILED_S).strip()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
