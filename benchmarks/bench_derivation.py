"""Time of building, causality assignment and derivation versus model size.

Workloads (issue 2):

* ``damped``: :func:`bondgraph.library.damped_chain` -- N inertias on 1-junctions joined by
  0-junction dampers, N states;
* ``rigid``: :func:`bondgraph.library.rigid_chain` -- N inertias rigidly coupled by TFs,
  1 state and N-1 inertias in derivative causality;
* ``large``: :func:`bondgraph.library.rigid_chain` at N = 1000 with symbolic and numeric ratios,
  every TF forward or every other one reversed: derive, ``str``, ``state_space``, ``subs``,
  ``lambdify``, each under 5 s, and the value checked (issue 17 item 9);
* ``gearbox``: the 7-speed gearbox (``gearbox_models.seven_speed()``), all shift elements
  slipping and the 8 gear modes, each on a fresh graph -- skipped while it does not exist.

Targets, reported as PASS/FAIL (never asserted): build + causality + derive under 5 s at
N = 1000 for each chain; causality assignment near-linear (empirical exponent between the
two largest sizes at most :data:`LINEAR_EXPONENT_MAX`); the gearbox's 9 modes together
under 2 s.  With ``--peers`` the installable peer tools run on the same chains, side by
side (see :mod:`benchmarks.peers.runner`).

Run: ``python -m benchmarks.bench_derivation [--sizes 10 100 1000] [--peers]``.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import sympy as sp
from sympy.core.cache import clear_cache

from bondgraph import BondGraph
from bondgraph.causality import assign_causality
from bondgraph.library import damped_chain, rigid_chain

__all__ = ["Timing", "main", "measure_chain", "measure_gearbox"]

TARGET_TOTAL_S = 5.0
TARGET_N = 1000
TARGET_GEARBOX_S = 2.0
LINEAR_EXPONENT_MAX = 1.2
"""Largest empirical exponent of causality time versus size still called near-linear."""

CHAINS: dict[str, Callable[[int], BondGraph]] = {"damped": damped_chain, "rigid": rigid_chain}

SHIFT_ELEMENTS = ("Cl1", "Cl2", "Cl3", "Cl4", "Br1", "Br2")
GEAR_MODES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("all slipping", ()),
    ("1", ("Cl2", "Br2")),
    ("2", ("Cl2", "Br1")),
    ("3", ("Cl2", "Cl3")),
    ("4", ("Cl1", "Cl2")),
    ("5", ("Cl1", "Cl4")),
    ("6", ("Cl1", "Cl3")),
    ("7", ("Cl1", "Br1")),
    ("R", ("Cl3", "Br2")),
)
"""Gear -> the shift elements locked in it (all others slipping)."""


@dataclass
class Timing:
    """Median times in seconds of one workload over ``runs`` runs."""

    name: str
    n: int
    runs: int
    build: float = math.nan
    causality: float = math.nan
    derive: float = math.nan
    total: float = math.nan
    cpu: float = math.nan
    bonds: int = 0
    states: int = 0
    derivative: int = 0
    error: str = ""
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _fresh() -> None:
    """Forget what earlier runs computed, so repeats do not hit sympy's cache."""
    clear_cache()
    gc.collect()


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    text = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return text if len(text) <= 120 else text[:117] + "..."


def _one_run(make: Callable[[], BondGraph], mode: dict | None = None) -> tuple[float, ...]:
    """``(build, causality, derive, total, cpu)`` seconds of one run, and the graph."""
    _fresh()
    c0 = time.process_time()
    t0 = time.perf_counter()
    g = make()
    t1 = time.perf_counter()
    g.causality(mode)
    t2 = time.perf_counter()
    g.derive(mode)  # reuses the cached causal graph of the line above
    t3 = time.perf_counter()
    cpu = time.process_time() - c0
    return (t1 - t0, t2 - t1, t3 - t2, t3 - t0, cpu), g


def measure_chain(name: str, n: int, runs: int) -> Timing:
    """Median build / causality / derive / total time of chain ``name`` with ``n`` inertias."""
    make = CHAINS[name]
    rows = []
    g = None
    try:
        for _ in range(runs):
            row, g = _one_run(lambda: make(n))
            rows.append(row)
    except Exception as exc:
        return Timing(name, n, runs, error=_short(exc))
    cg = g.causality()
    med = [statistics.median(col) for col in zip(*rows, strict=True)]
    return Timing(
        name, n, runs, *med, bonds=len(g.bonds), states=len(cg.states), derivative=len(cg.derivative_storage)
    )


@dataclass
class Scaling:
    """Causality assignment alone on one chain at two sizes, and the empirical exponents."""

    name: str
    n: tuple[int, int]
    bonds: tuple[int, int]
    seconds: tuple[float, float]
    calls: tuple[int, int]

    @property
    def exponent(self) -> float:
        """``k`` of ``t ~ bonds**k`` from the best-of-repeats times."""
        return exponent(*self.seconds, *self.bonds)

    @property
    def call_exponent(self) -> float:
        """The same from the number of Python function calls: deterministic, free of timing noise."""
        return exponent(*self.calls, *self.bonds)

    def as_dict(self) -> dict:
        return {**self.__dict__, "exponent": self.exponent, "call_exponent": self.call_exponent}


def causality_time(g: BondGraph, min_runs: int = 5, min_seconds: float = 0.5) -> float:
    """Best time of :func:`assign_causality` alone on ``g``, repeated at least ``min_runs`` times
    and ``min_seconds`` long (the minimum is the least disturbed by other load on the machine)."""
    times = []
    start = time.perf_counter()
    while len(times) < min_runs or (time.perf_counter() - start < min_seconds and len(times) < 1000):
        t0 = time.perf_counter()
        assign_causality(g)
        times.append(time.perf_counter() - t0)
    return min(times)


def causality_calls(g: BondGraph) -> int:
    """Python function calls made by one :func:`assign_causality` on ``g``."""
    import cProfile
    import pstats

    prof = cProfile.Profile()
    prof.runcall(assign_causality, g)
    return pstats.Stats(prof).total_calls


def measure_scaling(name: str, n_small: int, n_large: int) -> Scaling:
    graphs = [CHAINS[name](n) for n in (n_small, n_large)]
    _fresh()
    return Scaling(
        name,
        (n_small, n_large),
        tuple(len(g.bonds) for g in graphs),
        tuple(causality_time(g) for g in graphs),
        tuple(causality_calls(g) for g in graphs),
    )


def exponent(y_small: float, y_large: float, x_small: float, x_large: float) -> float:
    """Empirical exponent ``k`` of ``y ~ x**k`` between two points."""
    if not (y_small > 0 and y_large > 0 and x_small > 0 and x_large > 0) or x_small == x_large:
        return math.nan
    return math.log(y_large / y_small) / math.log(x_large / x_small)


# --- the gearbox ------------------------------------------------------------------------------
def _seven_speed_factory() -> tuple[Callable[[], BondGraph] | None, str]:
    try:
        import gearbox_models
    except Exception as exc:
        return None, f"gearbox_models does not import ({_short(exc)})"
    obj = getattr(gearbox_models, "seven_speed", None)
    if obj is not None and not callable(obj):  # a module of that name
        obj = getattr(obj, "seven_speed", None)
    if obj is None:
        try:
            from gearbox_models import seven_speed as mod  # a submodule not re-exported

            obj = getattr(mod, "seven_speed", None)
        except ImportError:
            obj = None
    if not callable(obj):
        return None, "gearbox_models provides no seven_speed() yet"
    return obj, ""


def measure_gearbox(runs: int = 1) -> tuple[list[Timing], str]:
    """All-slipping and the 8 gear modes of the 7-speed gearbox, each on a fresh graph."""
    factory, why = _seven_speed_factory()
    if factory is None:
        return [], why
    out = []
    for label, locked in GEAR_MODES:
        try:
            probe = factory()
            names = [s.name for s in probe.switched]
            missing = [s for s in (*SHIFT_ELEMENTS, *locked) if s not in names]
            if missing:
                out.append(Timing(label, 0, 0, error=f"no switched element(s) {sorted(set(missing))}"))
                continue
            mode = {s: ("locked" if s in locked else "slipping") for s in SHIFT_ELEMENTS}
            rows = []
            for _ in range(runs):
                row, g = _one_run(factory, mode)
                rows.append(row)
            cg = g.causality(mode)
            med = [statistics.median(col) for col in zip(*rows, strict=True)]
            t = Timing(label, 0, runs, *med, bonds=len(g.bonds), states=len(cg.states),
                       derivative=len(cg.derivative_storage))
            t.extra["locked"] = "+".join(locked) or "-"
            out.append(t)
        except Exception as exc:
            t = Timing(label, 0, runs, error=_short(exc))
            t.extra["locked"] = "+".join(locked) or "-"
            out.append(t)
    return out, ""


# --- output --------------------------------------------------------------------------------------
def table(headers: Sequence[str], rows: Sequence[Sequence[object]], right: Sequence[bool] | None = None) -> str:
    """A plain-text table with aligned columns (numbers right-aligned)."""
    cells = [[str(h) for h in headers]] + [["" if c is None else str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    right = right or [False] + [True] * (len(headers) - 1)
    def fmt(r):
        return "  ".join(c.rjust(w) if ri else c.ljust(w) for c, w, ri in zip(r, widths, right, strict=True)).rstrip()
    lines = [fmt(cells[0]), "  ".join("-" * w for w in widths)]
    lines += [fmt(r) for r in cells[1:]]
    return "\n".join(lines)


def s(x: float | None, digits: int = 3) -> str:
    """Seconds, or ``-`` when not measured."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{digits}f}"


def ratio_text(ratio: float) -> str:
    """``peer / bondshift`` as ``0.43x``, ``7.1x`` or ``1,234x``."""
    if math.isnan(ratio):
        return "-"
    return f"{ratio:.2f}x" if ratio < 1 else f"{ratio:.1f}x" if ratio < 10 else f"{ratio:,.0f}x"


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def machine() -> str:
    import os

    return (
        f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, sympy {sp.__version__}"
    )


def load() -> str:
    """The 1, 5 and 15 minute load averages (other work on the machine slows every number here)."""
    import os

    try:
        return ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


def warm_up() -> None:
    """First calls into sympy and the pipeline cost extra once per process; pay them here."""
    for make in CHAINS.values():
        make(3).derive()
    _fresh()


def chain_report(timings: list[Timing], scaling: dict[str, Scaling]) -> tuple[str, dict]:
    rows = []
    for t in timings:
        if t.error:
            rows.append([t.name, t.n, "-", "-", "-", "-", "-", "-", f"error: {t.error}", "-", t.runs])
            continue
        rows.append([t.name, t.n, t.bonds, t.states, t.derivative, s(t.build), s(t.causality), s(t.derive),
                     s(t.total), s(t.cpu), t.runs])
    text = [table(["chain", "N", "bonds", "states", "deriv.", "build [s]", "causality [s]", "derive [s]",
                   "total [s]", "cpu [s]", "runs"], rows)]
    verdicts: dict = {}
    text.append("")
    for name in CHAINS:
        by_n = {t.n: t for t in timings if t.name == name and not t.error}
        parts = []
        sc = scaling.get(name)
        if sc is not None:
            small, big = sc.n
            k_c = sc.exponent
            ok = k_c <= LINEAR_EXPONENT_MAX
            verdicts[f"{name}_causality_exponent"] = k_c
            verdicts[f"{name}_causality_call_exponent"] = sc.call_exponent
            verdicts[f"{name}_causality_linear"] = ok
            line = (
                f"causality N={small}->{big} (bonds {sc.bonds[0]}->{sc.bonds[1]}): best "
                f"{sc.seconds[0] * 1e3:.2f} -> {sc.seconds[1] * 1e3:.2f} ms, exponent {k_c:.2f} "
                f"(target <= {LINEAR_EXPONENT_MAX}) {verdict(ok)}; function calls {sc.calls[0]:,} -> "
                f"{sc.calls[1]:,}, exponent {sc.call_exponent:.2f}"
            )
            if small in by_n and big in by_n:
                line += f"; total time exponent {exponent(by_n[small].total, by_n[big].total, *sc.bonds):.2f}"
            parts.append(line)
        if TARGET_N in by_n:
            tot = by_n[TARGET_N].total
            ok = tot < TARGET_TOTAL_S
            verdicts[f"{name}_total_{TARGET_N}"] = tot
            verdicts[f"{name}_total_ok"] = ok
            parts.append(f"total at N={TARGET_N}: {tot:.2f} s (target < {TARGET_TOTAL_S:g} s) {verdict(ok)}")
        elif any(t.name == name and t.n == TARGET_N and t.error for t in timings):
            verdicts[f"{name}_total_ok"] = False
            parts.append(f"total at N={TARGET_N}: error {verdict(False)}")
        for p in parts:
            text.append(f"{name:<7} {p}")
    return "\n".join(text), verdicts


LARGE_CHAINS = (("symbolic", False), ("symbolic", True), ("numeric", False), ("numeric", True))
"""(ratios, alternating TF orientation) of the large-chain rows (issue 17 item 9)."""


def _large_ratios(kind: str, n: int) -> list | None:
    """``None`` (symbols ``n_Gk``) or ``n - 1`` exact ratios between 2/3 and 3/2 (a fixed pattern)."""
    return None if kind == "symbolic" else [sp.Rational(2 + k % 3, 2 + (k + 1) % 3) for k in range(n - 1)]


def measure_large_chain(kind: str, alternating: bool, n: int) -> dict:
    """Seconds for derive (build + causality + derivation), ``str(model)``, ``state_space()``,
    ``LinearStateSpace.subs`` of every parameter and ``lambdify`` of the mass matrix; plus a
    check of the derived reflected inertia against the closed form at those values."""
    _fresh()
    out: dict = {"chain": f"{kind}-{'alternating' if alternating else 'forward'}", "n": n}
    ratios = _large_ratios(kind, n)
    try:
        t = time.perf_counter()
        model = rigid_chain(n, ratios, alternating=alternating).derive()
        out["derive"] = time.perf_counter() - t
        t = time.perf_counter()
        out["chars"] = len(str(model))
        out["print"] = time.perf_counter() - t
        t = time.perf_counter()
        ss = model.state_space()
        out["state_space"] = time.perf_counter() - t
        values = {p: sp.Rational(11 + sum(map(ord, p.name)) % 7, 10) for p in model.parameters}
        t = time.perf_counter()
        numbers = ss.subs(values)
        out["subs"] = time.perf_counter() - t
        t = time.perf_counter()
        sp.lambdify(list(model.parameters), model.mass_matrix[0, 0])
        out["lambdify"] = time.perf_counter() - t
        gains, g = [], sp.S.One
        for k in range(n):
            if k:
                r = ratios[k - 1] if ratios else values[sp.Symbol(f"n_G{k}")]
                g = g / r if alternating and k % 2 else g * r
            gains.append(g)
        expected = sum(values[sp.Symbol(f"I_J{k}")] * gains[k] ** 2 for k in range(n))
        out["correct"] = bool(numbers.B[0, 0] == 1 / expected)
    except (RecursionError, MemoryError) as exc:
        out["error"] = _short(exc)
    return out


def large_chain_report(rows: list[dict]) -> tuple[str, dict]:
    stages = ("derive", "print", "state_space", "subs", "lambdify")
    body, verdicts = [], {}
    for r in rows:
        if "error" in r:
            body.append([r["chain"], r["n"], *(["-"] * len(stages)), "-", f"error: {r['error']}"])
            verdicts[f"large_{r['chain']}_{r['n']}_ok"] = False
            continue
        worst = max(r[k] for k in stages)
        ok = worst < TARGET_TOTAL_S and r["correct"]
        verdicts[f"large_{r['chain']}_{r['n']}_ok"] = ok
        body.append([r["chain"], r["n"], *(s(r[k], 2) for k in stages), r["chars"],
                     f"{'right' if r['correct'] else 'WRONG'} {verdict(ok)}"])
    headers = ["chain", "N", "derive [s]", "str [s]", "state_space [s]", "subs [s]", "lambdify [s]", "str chars",
               f"value, each < {TARGET_TOTAL_S:g} s"]
    return table(headers, body), verdicts


def gearbox_report(timings: list[Timing], why: str) -> tuple[str, dict]:
    if not timings:
        return f"7-speed gearbox: skipped ({why})", {}
    rows = []
    for t in timings:
        if t.error:
            rows.append([t.name, t.extra.get("locked", ""), "-", "-", "-", "-", "-", "-", f"error: {t.error}"])
        else:
            rows.append([t.name, t.extra["locked"], t.bonds, t.states, t.derivative, s(t.build), s(t.causality),
                         s(t.derive), s(t.causality + t.derive)])
    text = [table(["gear", "locked", "bonds", "states", "deriv.", "build [s]", "causality [s]", "derive [s]",
                   "caus.+derive [s]"], rows, right=[False, False] + [True] * 7)]
    ok_rows = [t for t in timings if not t.error]
    all_modes = sum(t.causality + t.derive for t in ok_rows)
    ok = len(ok_rows) == len(GEAR_MODES) and all_modes < TARGET_GEARBOX_S
    build = statistics.median(t.build for t in ok_rows) if ok_rows else math.nan
    text.append("")
    text.append(
        f"gearbox all {len(GEAR_MODES)} modes (causality + derive, fresh graph each): {all_modes:.2f} s"
        f"{'' if len(ok_rows) == len(GEAR_MODES) else f' ({len(GEAR_MODES) - len(ok_rows)} failed)'}"
        f" (target < {TARGET_GEARBOX_S:g} s) {verdict(ok)}; build {s(build)} s per graph"
    )
    return "\n".join(text), {"gearbox_all_modes": all_modes, "gearbox_ok": ok}


def peers_report(results, ours: dict[tuple[str, int], Timing], sizes, tools, limit: float) -> str:
    by = {(r.tool, r.chain, r.n): r for r in results}
    versions = {}
    for r in results:
        if r.version:
            versions.setdefault(r.tool, r.version)
    headers = ["chain", "N", "bondshift [s]"]
    for tool in tools:
        headers += [f"{tool.name} {versions.get(tool.name, tool.pin).split(' ')[0]} [s]", "ratio"]
    notes: list[str] = []

    def note(text: str) -> str:
        if text not in notes:
            notes.append(text)
        return f"[{notes.index(text) + 1}]"

    rows = []
    for chain in ("damped", "rigid"):
        for n in sorted(sizes):
            mine = ours.get((chain, n))
            row = [chain, n, s(mine.total) if mine and not mine.error else "error"]
            for tool in tools:
                r = by.get((tool.name, chain, n))
                if r is None:
                    row += ["-", "-"]
                elif r.status == "ok":
                    ratio = r.total / mine.total if mine and not mine.error and mine.total > 0 else math.nan
                    row += [s(r.total), ratio_text(ratio)]
                elif r.status == "wrong":
                    row += [f"wrong {note(r.detail)}", "-"]
                elif r.status == "timeout":
                    bound = limit / mine.total if mine and not mine.error and mine.total > 0 and limit > 0 else math.nan
                    row += [f"> {limit:g} (timeout)", "-" if math.isnan(bound) else f"> {ratio_text(bound)}"]
                elif r.status == "skipped":
                    row += ["(skipped)", "-"]
                else:
                    after = f" after {r.elapsed:.0f} s" if r.elapsed is not None and r.elapsed >= 1 else ""
                    row += [f"error{after} {note(r.detail)}", "-"]
            rows.append(row)
    out = [table(headers, rows)]
    if notes:
        out.append("")
        out += [f"[{i}] {t}" for i, t in enumerate(notes, 1)]
    vs = "; ".join(f"{k} {v}" for k, v in versions.items())
    if vs:
        out.append(f"versions: {vs}")
    return "\n".join(out)


# --- main ----------------------------------------------------------------------------------------
def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_derivation", description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000], help="chain sizes N (inertias)")
    ap.add_argument("--repeats", type=int, default=5, help="runs per size below N=1000 (median reported)")
    ap.add_argument("--large-repeats", type=int, default=1, help="runs per size from N=1000 up")
    ap.add_argument("--chains", nargs="+", choices=sorted(CHAINS), default=list(CHAINS))
    ap.add_argument("--no-gearbox", action="store_true", help="skip the 7-speed gearbox")
    ap.add_argument("--large-sizes", type=int, nargs="*", default=[TARGET_N],
                    help="sizes of the large-chain rows (symbolic/numeric ratios, forward/alternating); none: skip")
    ap.add_argument("--peers", action="store_true", help="also run the installable peer tools side by side")
    ap.add_argument("--peer-sizes", type=int, nargs="+", default=[5, 10, 50, 200])
    ap.add_argument("--peer-limit", type=float, default=60.0, help="seconds allowed per peer case")
    ap.add_argument("--peer-tools", nargs="+", default=None, help="subset of: bondgraph BondGraphTools pyBondGraph")
    ap.add_argument("--peers-venv", default=None, help="virtual environment of the peers (created if missing)")
    ap.add_argument("--json", default=None, help="also write the results to this JSON file")
    return ap.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> dict:
    """Run the benchmark, print the tables; returns the results (also written by ``--json``)."""
    args = parse_args(argv)

    def say(*a, **k):
        print(*a, **k, flush=True)

    say(f"bondshift derivation benchmark, {datetime.now():%Y-%m-%d %H:%M}; {machine()}")
    say(f"load average at start: {load()}")
    warm_up()
    results: dict = {"machine": machine(), "date": f"{datetime.now():%Y-%m-%d}", "chains": [], "verdicts": {}}
    sizes = sorted(args.sizes)
    scaling = {}
    if len(sizes) > 1:  # first, while the heap is small: causality alone at the two largest sizes
        scaling = {name: measure_scaling(name, sizes[-2], sizes[-1]) for name in args.chains}
    timings = []
    for name in args.chains:
        for n in sorted(args.sizes):
            runs = args.repeats if n < TARGET_N else args.large_repeats
            timings.append(measure_chain(name, n, max(1, runs)))
    text, verdicts = chain_report(timings, scaling)
    say()
    say("chains (build, causality, derive, total: wall-clock medians over the runs, cpu: process time of the "
        "total; sympy's cache cleared before each run)")
    say(text)
    results["chains"] = [t.as_dict() for t in timings]
    results["scaling"] = [sc.as_dict() for sc in scaling.values()]
    results["verdicts"].update(verdicts)

    if args.large_sizes:
        rows = [measure_large_chain(kind, alt, n) for n in args.large_sizes for kind, alt in LARGE_CHAINS]
        text, verdicts = large_chain_report(rows)
        say()
        say("large rigid chains (issue 17 item 9): derive = build + causality + derivation, then str(model), "
            "state_space(), LinearStateSpace.subs of every parameter, lambdify of M; value = B checked against "
            "the closed form sum I_k prod g_j^2")
        say(text)
        results["large_chains"] = rows
        results["verdicts"].update(verdicts)

    if not args.no_gearbox:
        gb, why = measure_gearbox()
        text, verdicts = gearbox_report(gb, why)
        say()
        say(text)
        results["gearbox"] = [t.as_dict() for t in gb]
        results["gearbox_skipped"] = why
        results["verdicts"].update(verdicts)

    if args.peers:
        from benchmarks.peers import runner

        tools = runner.PEERS
        if args.peer_tools:
            tools = tuple(t for t in runner.PEERS if t.name.lower() in {x.lower() for x in args.peer_tools})
        say()
        venv = runner.default_venv() if args.peers_venv is None else Path(args.peers_venv)
        python, installed = runner.ensure_venv(venv, log=say)
        if python is None:
            say("peers: skipped (no virtual environment)")
        else:
            say(f"peers ({', '.join(f'{k} {v}' for k, v in installed.items()) or 'none installed'}), "
                f"limit {args.peer_limit:g} s per case:")
            present = tuple(t for t in tools if t.dist in installed)
            peer_results = runner.run_peers(python, args.peer_sizes, args.peer_limit, tools=present, log=say)
            ours = {}
            for chain in args.chains:
                for n in sorted(args.peer_sizes):
                    ours[(chain, n)] = measure_chain(chain, n, max(1, args.repeats if n < TARGET_N else 1))
            say()
            say("bondshift versus the peers (total = build + causality + derive; ratio = peer / bondshift)")
            say(peers_report(peer_results, ours, args.peer_sizes, present, args.peer_limit))
            results["peers"] = [r.as_dict() for r in peer_results]
            results["peers_bondshift"] = [t.as_dict() for t in ours.values()]
    say()
    say(f"load average at end: {load()}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2, default=str)
        say(f"\nresults written to {args.json}")
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
