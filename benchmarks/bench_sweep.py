"""Sweep throughput (runs per second): serial versus a Dask LocalCluster of 1 and 2 workers.

Workload: a grid of ``--runs`` power-on upshifts (default 24: 3 -> 4 and 2 -> 3, three
engine torques, four ramp speed-phase times), ``duration`` 3 s, dt 10 ms, ramp
controller, written to a Parquet dataset in a temporary folder as ``bondshift sweep`` does.

Each executor runs the same grid into a fresh folder, the three taking turns for
``--repeats`` rounds (the best is reported, and the median of the rounds' ratios).  Not
timed: starting the cluster and the warm-up (:func:`bondshift.sweep.warm_up`: every worker
process builds the plant and compiles the modes of each shift once).  Timed: from
submitting the first task to the last Parquet part on disk (``SweepSummary.wall_time_s``), i.e. simulation, metrics,
transfer of the rows to the client and the Parquet writes.  The rows of every executor are
checked to be identical to the serial ones (metrics, status).

For reference the machine's own limit is printed: two independent processes (no Dask, no
Parquet), each simulating half the grid after its warm-up, against one process
simulating all of it.  On a shared or virtualised 2-core machine this is well below 2x
(the two cores slow each other down), and the Dask ratio cannot beat it.

Target (issue 8): 2 workers at least 1.7x the serial throughput on this 2-core machine.
Reported as PASS/FAIL, never asserted.  The load average is printed before and after, and
the CPU time other processes took meanwhile (the machine's busy time less this process and
its children's): the figures mean something only when that is close to zero.

``--breakdown`` adds where the CPU goes with 2 workers (``psutil``: the CPU time of the
runs, ``cpu_time_s`` of the rows, the rest of the worker processes, and this process, which
holds the client, the scheduler and the nannies), with :data:`bondshift.sweep.DASK_CONFIG`
and with Dask's default settings.  That is less sensitive to other load than the
throughput, and is how the Dask overhead was found: with the defaults the profiler,
event-loop ticks and memory polls cost about a tenth of a core per worker.

Usage: ``python -m benchmarks.bench_sweep [--runs N] [--duration S] [--repeats R] [--breakdown]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
from pathlib import Path

TARGET = 1.7


def spec(runs: int, duration: float):
    """A grid of about ``runs`` runs (3 torques x 2 shifts x n ramp times)."""
    from bondshift.sweep import SweepSpec

    n = max(1, round(runs / 6))
    t_speed = [round(0.3 + 0.3 * i / max(1, n - 1), 4) for i in range(n)]
    return SweepSpec.from_dict({
        "name": "bench",
        "metrics": ["shift_time_s", "peak_jerk_mps3", "clutch_energy_J"],
        "parameters": {"shift": ["3-4", "2-3"], "engine_torque": [150, 200, 250], "duration": duration,
                       "ramp": {"t_speed": t_speed}},
    })


def _rows(out: Path):
    from bondshift.sweep import load_results

    df = load_results(out)
    cols = ["run_id", "status", "shift_time_s", "peak_jerk_mps3", "clutch_energy_J"]
    return df[cols].sort_values("run_id").reset_index(drop=True)


EXECUTORS = (("serial", None), ("dask", 1), ("dask", 2))


def measure(the_spec, repeats: int, tmp: Path) -> tuple[dict, dict]:
    """Throughputs [runs/s] of each executor over ``repeats`` rounds, and the rows of each's last round.

    The executors take turns within a round (serial, x1, x2, then again), so that load from
    elsewhere that comes and goes falls on all of them alike rather than on one phase.
    """
    from bondshift.sweep import run_sweep

    rates: dict = {e: [] for e in EXECUTORS}
    rows: dict = {}
    for r in range(repeats):
        for executor, workers in EXECUTORS:
            out = tmp / f"{executor}-{workers}-{r}"
            s = run_sweep(the_spec, out, executor=executor, n_workers=workers)
            if s.failed:
                raise RuntimeError(f"{s.failed} runs failed in the benchmark grid")
            rates[executor, workers].append(s.throughput)
            rows[executor, workers] = _rows(out)
    return rates, rows


def _half(runs, barrier, queue) -> None:
    import time

    from bondshift.sweep import run_batch, warm_up

    warm_up(runs)
    barrier.wait()
    t0 = time.perf_counter()
    run_batch(runs, ("shift_time_s",))
    queue.put(time.perf_counter() - t0)


def ceiling(the_spec) -> float:
    """Speed-up of two independent processes, each simulating half the grid (no Dask): the machine's limit."""
    import multiprocessing as mp
    import time

    from bondshift.sweep import run_batch, warm_up

    runs = the_spec.runs()
    warm_up(runs)
    t0 = time.perf_counter()
    run_batch(runs, ("shift_time_s",))
    one = time.perf_counter() - t0
    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(3), ctx.Queue()
    procs = [ctx.Process(target=_half, args=(runs[i::2], barrier, queue)) for i in range(2)]
    for p in procs:
        p.start()
    barrier.wait()
    t0 = time.perf_counter()
    times = [queue.get() for _ in procs]
    wall = time.perf_counter() - t0
    for p in procs:
        p.join()
    return one / max(wall, *times)


def _cpu(p) -> float:
    t = p.cpu_times()
    return t.user + t.system


def breakdown(the_spec, tmp: Path, dask_defaults: bool) -> str:
    """CPU per run with a LocalCluster x2: in the runs, in the rest of the workers, in this process.

    This process holds the client, the scheduler and the nannies of the LocalCluster.
    """
    import dask
    import psutil
    from distributed import Client, LocalCluster

    from bondshift.sweep import DASK_CONFIG, _warm_set, load_results, run_sweep, warm_up

    with dask.config.set({} if dask_defaults else DASK_CONFIG):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    try:
        client.run(warm_up, _warm_set(the_spec.runs()))
        workers = [psutil.Process(pid) for pid in client.run(os.getpid).values()]
        me = psutil.Process()
        out = tmp / f"breakdown-{dask_defaults}"
        before = sum(_cpu(p) for p in workers), _cpu(me)
        s = run_sweep(the_spec, out, client=client, warm=False)
        after = sum(_cpu(p) for p in workers), _cpu(me)
        runs = float(load_results(out)["cpu_time_s"].sum())
    finally:
        client.close()
        cluster.close()
    n = s.ran
    return (f"runs {1000 * runs / n:5.1f} ms/run, besides them per run: workers "
            f"{1000 * (after[0] - before[0] - runs) / n:4.1f} ms, client+scheduler+nannies "
            f"{1000 * (after[1] - before[1]) / n:4.1f} ms; {s.throughput:.2f} runs/s")


def _load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def _busy() -> tuple[float, float, float]:
    """(wall, CPU seconds of the whole machine, CPU seconds of this process and its finished children)."""
    import time

    import psutil

    m, p = psutil.cpu_times(), psutil.Process().cpu_times()
    machine = m.user + m.nice + m.system + getattr(m, "irq", 0.0) + getattr(m, "softirq", 0.0)
    return time.perf_counter(), machine, p.user + p.system + p.children_user + p.children_system


def _others(start: tuple[float, float, float]) -> str:
    """How busy the machine was with other processes since ``start`` (what makes the figures noisy)."""
    end = _busy()
    wall, machine, mine = (b - a for a, b in zip(start, end, strict=True))
    other = max(0.0, machine - mine)
    return f"other processes used {other:.1f} CPU-s in {wall:.0f} s ({100 * other / (wall * os.cpu_count()):.0f} % " \
           f"of the machine)"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=24, help="Grid size (rounded to a multiple of 6).")
    ap.add_argument("--duration", type=float, default=3.0, help="Simulated time of each run [s].")
    ap.add_argument("--repeats", type=int, default=2,
                    help="Rounds of serial, x1, x2 in turn (best and median reported).")
    ap.add_argument("--breakdown", action="store_true", help="Also show where the CPU goes with 2 workers.")
    args = ap.parse_args(argv)
    the_spec = spec(args.runs, args.duration)
    n = len(the_spec.runs())
    print(f"sweep throughput: {n} runs of {args.duration:g} s (ramp, 3->4 and 2->3), {os.cpu_count()} cores, "
          f"best of {args.repeats}; before: {_load()}")
    start = _busy()
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as d:
        tmp = Path(d)
        rates, rows = measure(the_spec, args.repeats, tmp)
        serial = max(rates["serial", None])
        print(f"  {'serial':18s} {serial:7.2f} runs/s (median {statistics.median(rates['serial', None]):.2f})")
        for w in (1, 2):
            r = rates["dask", w]
            same = rows["dask", w].equals(rows["serial", None])
            per_round = statistics.median(x / y for x, y in zip(r, rates["serial", None], strict=True))
            print(f"  {f'LocalCluster x{w}':18s} {max(r):7.2f} runs/s (median {statistics.median(r):.2f})  "
                  f"{max(r) / serial:5.2f}x serial (median of rounds {per_round:.2f}x)  "
                  f"rows identical to serial: {'yes' if same else 'NO'}")
        if args.breakdown:
            for defaults in (False, True):
                label = "Dask defaults" if defaults else "DASK_CONFIG"
                print(f"  {'CPU, ' + label:18s} {breakdown(the_spec, tmp, defaults)}")
    limit = ceiling(the_spec)
    print(f"  {'2 plain processes':18s} {limit:5.2f}x one process (no Dask, no Parquet: what the machine allows)")
    ratio = max(rates["dask", 2]) / serial
    verdict = "PASS" if ratio >= TARGET else "FAIL"
    print(f"  2 workers / serial = {ratio:.2f}x (target >= {TARGET}x): {verdict}; after: {_load()}; "
          f"{_others(start)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
