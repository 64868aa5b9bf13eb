"""Every lock combination of each library gearbox classified: bond-graph route vs the kinematic route.

``python -m benchmarks.bench_gearboxes [--runs 3]`` prints one row per gearbox: the number of
combinations (all :math:`2^n` subsets of its shift elements), the wall time to build the bond
graph and assign causality and derive every one of them (:func:`gearbox_models.modes.analyse_mode`,
caches cleared before each run, median of the runs), the time of the bare speed-constraint
classification (:func:`gearbox_models.kinematics.kinematic_mode`) of the same combinations, their
ratio, the time of the shift-table synthesis, and whether the targets (under 2 s per gearbox for
the derivations) are met.  The two routes must agree on every combination (checked here too).
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import time
from collections.abc import Sequence

TARGET_S = 2.0
"""Target wall time to classify every combination of one gearbox by derivation [s]."""


def _clear_caches() -> None:
    from gearbox_models import gearbox_graph, modes, synthesis

    modes._analyse.cache_clear()
    gearbox_graph.closed_gearbox.cache_clear()
    gearbox_graph.gearbox_component.cache_clear()
    synthesis._synthesise.cache_clear()


def _combinations(gb) -> list[tuple[str, ...]]:
    names = gb.element_names
    return [c for k in range(len(names) + 1) for c in itertools.combinations(names, k)]


def measure(name: str, runs: int) -> dict:
    """Timings of one library gearbox (see the module docstring)."""
    from gearbox_models.gearboxes import load_gearbox
    from gearbox_models.kinematics import kinematic_mode
    from gearbox_models.modes import analyse_mode
    from gearbox_models.synthesis import synthesise_table

    gb = load_gearbox(name)
    combos = _combinations(gb)
    derive_times, kin_times, synth_times = [], [], []
    for _ in range(runs):
        _clear_caches()
        t0 = time.perf_counter()
        kinds = [analyse_mode(c, gb).kind for c in combos]
        derive_times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        kin = [kinematic_mode(gb, c).kind for c in combos]
        kin_times.append(time.perf_counter() - t0)
        _clear_caches()
        t0 = time.perf_counter()
        synthesise_table(gb)
        synth_times.append(time.perf_counter() - t0)
    if kinds != kin:
        differ = [c for c, a, b in zip(combos, kinds, kin, strict=True) if a != b]
        raise RuntimeError(f"{name}: the two routes disagree on {differ}")
    return {"gearbox": name, "combinations": len(combos), "derive_s": statistics.median(derive_times),
            "kinematic_s": statistics.median(kin_times), "synthesis_s": statistics.median(synth_times),
            "gears": sum(k == "gear" for k in kinds)}


def report(rows: Sequence[dict]) -> str:
    """The table of :func:`measure` rows."""
    head = (f"{'gearbox':12s} {'combinations':>12s} {'gears':>5s} {'derive all [s]':>15s} {'kinematic [s]':>14s} "
            f"{'ratio':>7s} {'synthesis [s]':>14s}  target < {TARGET_S:g} s")
    lines = [head, "-" * len(head)]
    for r in rows:
        ok = "met" if r["derive_s"] < TARGET_S else "MISSED"
        lines.append(f"{r['gearbox']:12s} {r['combinations']:12d} {r['gears']:5d} {r['derive_s']:15.3f} "
                     f"{r['kinematic_s']:14.3f} {r['derive_s'] / r['kinematic_s']:7.1f} {r['synthesis_s']:14.3f}  {ok}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> list[dict]:
    """Run and print the table (``--runs N``, median reported)."""
    from gearbox_models.gearboxes import gearbox_names

    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_gearboxes", description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="runs per gearbox (median reported)")
    args = ap.parse_args(argv)
    rows = [measure(n, max(1, args.runs)) for n in gearbox_names()]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"gearbox classification (every lock combination), {os.cpu_count()} cores, load {load:.2f}")
    print(report(rows))
    return rows


if __name__ == "__main__":
    main()
