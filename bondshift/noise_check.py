"""Experiment 6b: the shipped default tunings under speed-sensor noise.

Every shipped tuning was found on a plant whose speeds the controller reads exactly.  A TCU's
speed sensors are not exact (about 2 rpm, 1 sigma: :data:`bondshift.scenarios.REAL_SENSOR_NOISE_RPM`).
This check runs each case of experiment 6 (every single-swap shift between neighbouring gears of the
seven-speed in its types, the 8HP's upshifts POUS and downshifts PFDS, both operating points of the
type, :data:`bondshift.results.POINTS`) with each controller's default tuning (what ``bondshift
simulate`` runs) once on exact speeds and ``draws`` times with the noise (a draw of its own each, none
of them one a tuning search used: :data:`FIRST_DRAW`),
and reports the peak jerk: exact, the worst noisy draw, their ratio, and whether the MIMO MPC's worst
noisy shift is still below the PID's worst.

``PYTHONPATH=. python -m bondshift.noise_check [--markdown] [--noise RPM] [--draws N]``
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace

from .text_table import text_table

__all__ = ["FIRST_DRAW", "case_scenarios", "noise_cases", "noise_check", "noise_summary"]

FIRST_DRAW = 100
"""The first noise draw of the check: draws the tuning searches never saw (theirs are 0, 1, ... per scenario,
:func:`bondshift.results.with_noise`), so a tuning cannot pass by having learnt its noise."""


def noise_cases(gearbox: str = "") -> list[tuple[str, str, object, int, object]]:
    """``(from, to, type, point index, point)`` of experiment 6 on ``gearbox`` ("" the seven-speed: every single-step
    shift in every type it occurs in, :func:`~shift_control.strategy.all_single_step_shifts`, the upshifts first;
    another gearbox: :func:`bondshift.results.gearbox_cases`, POUS up, PFDS and PODS down)."""
    from shift_control.strategy import all_single_step_shifts

    from .results import POINTS, gearbox_cases

    if gearbox not in ("", "seven-speed"):
        return [(x, y, k, i, p) for x, y, k in gearbox_cases(gearbox) for i, p in enumerate(POINTS[k])]
    return [(c.from_gear, c.to_gear, c.shift_type, i, p) for c in all_single_step_shifts()
            for i, p in enumerate(POINTS[c.shift_type])]


def case_scenarios(gearboxes: Sequence[str] = ("", "zf-8hp70"), shifts: Sequence[str] | None = None):
    """``(gearbox, shift type, point index, point, scenario)`` of every case of :func:`noise_cases` on ``gearboxes``,
    the scenario on exact speeds; ``shifts`` (``"FROM-TO"`` names) keeps only those shifts' cases."""
    from .results import scenario_of

    for gearbox in gearboxes:
        for a, b, kind, i, point in noise_cases(gearbox):
            if shifts is None or f"{a}-{b}" in shifts:
                yield gearbox, kind, i, point, scenario_of(a, b, point, gearbox)


def _peak_jerk(controller: str, scenario) -> float:
    from .compare import make_controller
    from .scenarios import run_shift

    ctl = make_controller(controller, scenario, scenario.pedal, {})
    return float(run_shift(scenario, ctl, controller).metrics["peak_jerk_mps3"])


def noise_check(gearboxes: Sequence[str] = ("", "zf-8hp70"), controllers: Sequence[str] = ("mimo_mpc", "pid"), *,
                noise: float | None = None, draws: int = 3, shifts: Sequence[str] | None = None,
                progress=None) -> list[dict]:
    """Each case of :func:`noise_cases` x controller: the peak jerk on exact speeds and under ``draws`` draws of noise.

    ``shifts`` (``"FROM-TO"`` names) keeps only those shifts' cases.

    Returns one row per case: ``gearbox``, ``shift``, ``type``, ``point``, and per controller ``<id>_exact`` and
    ``<id>_noisy`` (the worst draw) [m/s^3].
    """
    from .scenarios import REAL_SENSOR_NOISE_RPM

    noise = REAL_SENSOR_NOISE_RPM if noise is None else float(noise)
    if not (math.isfinite(noise) and noise > 0) or isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ValueError(f"noise must be > 0 rpm and draws an integer >= 1, found {noise!r} and {draws!r}")
    rows = []
    for gearbox, kind, i, point, sc in case_scenarios(gearboxes, shifts):
        row = {"gearbox": gearbox or "seven-speed", "shift": f"{sc.from_gear}-{sc.to_gear}", "type": kind.value,
               "point": i + 1, "label": point.label()}
        for c in controllers:
            row[f"{c}_exact"] = _peak_jerk(c, sc)
            row[f"{c}_noisy"] = max(_peak_jerk(c, replace(sc, speed_noise_rpm=noise, noise_draw=FIRST_DRAW + d))
                                    for d in range(draws))
        rows.append(row)
        if progress:
            progress(f"{row['gearbox']} {row['shift']} {row['type']} {row['label']}")
    return rows


def noise_summary(rows: Sequence[Mapping], controllers: Sequence[str] = ("mimo_mpc", "pid"), *,
                  markdown: bool = False) -> str:
    """The table of :func:`noise_check`, then per gearbox and type how many cases keep the MIMO MPC below the PID."""
    head = ["gearbox", "shift", "type", "point"]
    for c in controllers:
        head += [f"{c} exact", f"{c} noisy (worst)", f"{c} noisy/exact"]
    first, base = controllers[0], controllers[-1]
    head.append(f"{first} < {base}: exact / noisy")
    body = []
    for r in rows:
        line = [r["gearbox"], r["shift"], r["type"], r["label"]]
        for c in controllers:
            line += [f"{r[f'{c}_exact']:.2f}", f"{r[f'{c}_noisy']:.2f}", f"{r[f'{c}_noisy'] / r[f'{c}_exact']:.2f}"]
        line.append(f"{'yes' if r[f'{first}_exact'] < r[f'{base}_exact'] else 'no'} / "
                    f"{'yes' if r[f'{first}_noisy'] < r[f'{base}_noisy'] else 'no'}")
        body.append(line)
    groups: dict[tuple[str, str], list[Mapping]] = {}
    for r in rows:
        groups.setdefault((r["gearbox"], r["type"]), []).append(r)
    tail = []
    for (gb, kind), rs in groups.items():
        ratios = sorted(r[f"{first}_noisy"] / r[f"{first}_exact"] for r in rs)
        tail.append(f"{gb} {kind}: {first} below {base} in {sum(r[f'{first}_exact'] < r[f'{base}_exact'] for r in rs)}"
                    f" / {len(rs)} exact, {sum(r[f'{first}_noisy'] < r[f'{base}_noisy'] for r in rs)} / {len(rs)} "
                    f"noisy; its noisy/exact median {ratios[len(ratios) // 2]:.2f}, worst {ratios[-1]:.2f}")
    table = text_table(head, body, markdown=markdown, align="left")
    return "\n".join([table, "", *((f"* {t}" for t in tail) if markdown else tail)])


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m bondshift.noise_check [--markdown] [--noise RPM] [--draws N]``: experiment 6b."""
    import argparse
    import datetime
    import sys

    from .experiments import machine_note

    ap = argparse.ArgumentParser(prog="python -m bondshift.noise_check", description=main.__doc__)
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--noise", type=float, default=None, help="speed-sensor noise [rpm, 1 sigma] (default 2)")
    ap.add_argument("--draws", type=int, default=3, help="noisy runs per case and controller (3)")
    args = ap.parse_args(argv)
    print(f"{datetime.date.today().isoformat()}, {machine_note()}")
    t0 = time.perf_counter()
    rows = noise_check(noise=args.noise, draws=args.draws, progress=lambda m: print(m, file=sys.stderr))
    print(noise_summary(rows, markdown=args.markdown))
    print(f"wall {time.perf_counter() - t0:.0f} s; {machine_note()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
