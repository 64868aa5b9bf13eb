"""Sweep throughput (runs per second): serial versus a Dask LocalCluster of 1 and 2 workers.

Workload: a grid of ``--runs`` power-on upshifts (default 24: 3 -> 4 and 2 -> 3, three
engine torques, four ramp speed-phase times), ``duration`` 3 s, dt 10 ms, ramp
controller, written to a Parquet dataset in a temporary folder as ``bondshift sweep`` does.

Each executor runs the same grid into a fresh folder.  Not timed: starting the cluster and
the warm-up (:func:`bondshift.sweep.warm_up`: every worker process builds the plant and
compiles the modes of each shift once).  Timed: from submitting the first batch to the
last Parquet part on disk (``SweepSummary.wall_time_s``), i.e. simulation, metrics,
transfer of the rows to the client and the Parquet writes.  The rows of every executor are
checked to be identical to the serial ones (metrics, status).

For reference the machine's own limit is printed: two independent processes (no Dask, no
Parquet), each simulating half the grid after its warm-up, against one process
simulating all of it.  On a shared or virtualised 2-core machine this is well below 2x
(the two cores slow each other down), and the Dask ratio cannot beat it.

Target (issue 8): 2 workers at least 1.7x the serial throughput on this 2-core machine.
Reported as PASS/FAIL, never asserted.  The load average is printed before and after: the
figures mean something only on a quiet machine (load well below 1 before the start).

``--breakdown`` adds where the CPU goes with 2 workers (``psutil``: the CPU time of the runs,
``cpu_time_s`` of the rows, the rest of the worker processes, and this process, which holds
the client, the scheduler and the nannies), with :data:`bondshift.sweep.DASK_CONFIG` and with Dask's default settings.
That is robust to other load, unlike the throughput, and is how the Dask overhead was found:
the defaults' profiler, event-loop ticks and memory polls cost about 0.2 cores on 2.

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


def measure(executor: str, workers: int | None, the_spec, repeats: int, tmp: Path):
    """Best-of-``repeats`` throughput [runs/s] and the rows of the last repeat."""
    from bondshift.sweep import run_sweep

    rates, rows = [], None
    for r in range(repeats):
        out = tmp / f"{executor}-{workers}-{r}"
        s = run_sweep(the_spec, out, executor=executor, n_workers=workers)
        if s.failed:
            raise RuntimeError(f"{s.failed} runs failed in the benchmark grid")
        rates.append(s.throughput)
        rows = _rows(out)
    return max(rates), statistics.median(rates), rows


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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=24, help="Grid size (rounded to a multiple of 6).")
    ap.add_argument("--duration", type=float, default=3.0, help="Simulated time of each run [s].")
    ap.add_argument("--repeats", type=int, default=2, help="Repeats of each executor (best is reported).")
    ap.add_argument("--breakdown", action="store_true", help="Also show where the CPU goes with 2 workers.")
    args = ap.parse_args(argv)
    the_spec = spec(args.runs, args.duration)
    n = len(the_spec.runs())
    print(f"sweep throughput: {n} runs of {args.duration:g} s (ramp, 3->4 and 2->3), {os.cpu_count()} cores, "
          f"best of {args.repeats}; before: {_load()}")
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as d:
        tmp = Path(d)
        serial, serial_med, ref = measure("serial", None, the_spec, args.repeats, tmp)
        print(f"  {'serial':18s} {serial:7.2f} runs/s (median {serial_med:.2f})")
        results = {}
        for w in (1, 2):
            best, med, rows = measure("dask", w, the_spec, args.repeats, tmp)
            same = rows.equals(ref)
            results[w] = best
            print(f"  {f'LocalCluster x{w}':18s} {best:7.2f} runs/s (median {med:.2f})  {best / serial:5.2f}x serial"
                  f"  rows identical to serial: {'yes' if same else 'NO'}")
        if args.breakdown:
            for defaults in (False, True):
                label = "Dask defaults" if defaults else "DASK_CONFIG"
                print(f"  {'CPU, ' + label:18s} {breakdown(the_spec, tmp, defaults)}")
    limit = ceiling(the_spec)
    print(f"  {'2 plain processes':18s} {limit:5.2f}x one process (no Dask, no Parquet: what the machine allows)")
    ratio = results[2] / serial
    verdict = "PASS" if ratio >= TARGET else "FAIL"
    print(f"  2 workers / serial = {ratio:.2f}x (target >= {TARGET}x): {verdict}; after: {_load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
