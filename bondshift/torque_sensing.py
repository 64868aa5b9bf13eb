"""Experiment 6c: the default tunings with the torques a TCU can know instead of the plant's.

Every controller of experiment 6 reads the offgoing clutch's transmitted torque (it ends the torque phase, starts
the planned path's speed phase, plans a kick-down's release), the oncoming one's in an STS shift, and the MIMO MPC
the output torque: values a production TCU has no sensor for.  This runs each case of experiment 6 (both
gearboxes, :func:`bondshift.noise_check.noise_cases`) with each controller's default tuning three ways:

* ``plant``: the simulator's torques (what experiment 6 measures);
* ``output sensor``: the clutch torques from the shift's derived modes
  (:class:`~shift_control.torque_observer.TorqueObserver`, ``output_torque=False``), the output torque measured
  (an output-shaft torque sensor);
* ``speeds only``: the output torque too from the modes and the measured accelerations (no torque sensor).

each on exact speeds and under 2 rpm of sensor noise (one draw, :data:`bondshift.noise_check.FIRST_DRAW`), and
reports per gearbox, type, controller and observed sensing the peak jerk and clutch heat over the ``plant`` run's
(median and worst), the runs that did not complete and those with violation samples.

``PYTHONPATH=. python -m bondshift.torque_sensing [--markdown]``
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace

from .text_table import text_table

__all__ = ["SENSINGS", "observed", "sensing_check", "sensing_figure", "sensing_summary"]

SENSINGS = ("plant", "output sensor", "speeds only")
"""How the controller gets its torques (module docstring), in table order."""


def observed(ctl, scenario, *, output_torque: bool = False):
    """``ctl`` reading the clutch torques a TCU knows instead of the plant's: from the shift's derived modes, the
    engine torque and the capacities (:class:`~shift_control.torque_observer.TorqueObserver`), with the output
    torque measured (an output-shaft torque sensor) or, with ``output_torque``, observed too (speeds only)."""
    from shift_control.torque_observer import TorqueObserver

    from .scenarios import signal_names

    sig = getattr(ctl, "sig", None) or signal_names(scenario.params)
    return TorqueObserver(ctl, scenario.params, signals=sig, output_torque=output_torque)


def _observed(kind: str, scenario, sensing: str):
    """The controller ``kind`` for ``scenario``, reading its torques as ``sensing`` says."""
    from .compare import make_controller

    ctl = make_controller(kind, scenario, scenario.pedal, {})
    return ctl if sensing == "plant" else observed(ctl, scenario, output_torque=sensing == "speeds only")


def _metrics(kind: str, scenario, sensing: str) -> dict:
    """Peak jerk [m/s^3], clutch heat [J], violation samples and completion of one run."""
    from .experiments import _extra_metrics
    from .scenarios import final_swap, run_shift

    ctl = _observed(kind, scenario, sensing)
    run = run_shift(scenario, ctl, kind)
    m = dict(run.metrics)
    m.update(_extra_metrics(run, ctl))
    timeouts = int(ctl.machine.timeouts) if hasattr(ctl, "machine") else 0
    done = all(final_swap(run)) and timeouts == 0
    return {"peak_jerk_mps3": float(m["peak_jerk_mps3"]), "clutch_energy_J": float(m["clutch_energy_J"]),
            "constraint_violations": int(m["constraint_violations"]), "completed": bool(done)}


def sensing_check(gearboxes: Sequence[str] = ("", "zf-8hp70"), controllers: Sequence[str] = ("mimo_mpc", "pid"), *,
                  noise: float | None = None, shifts: Sequence[str] | None = None, progress=None) -> list[dict]:
    """Each case of experiment 6 x controller x :data:`SENSINGS`, on exact speeds and under ``noise`` [rpm].

    ``shifts`` (``"FROM-TO"`` names) keeps only those shifts' cases.

    Returns one row per case and controller: ``gearbox``, ``shift``, ``type``, ``label``, ``controller`` and per
    sensing and speed (``exact``, ``noisy``) ``peak_jerk_mps3``, ``clutch_energy_J``, ``constraint_violations`` and
    ``completed`` as ``row[sensing][speed]``.
    """
    from .noise_check import FIRST_DRAW, case_scenarios
    from .scenarios import REAL_SENSOR_NOISE_RPM

    noise = REAL_SENSOR_NOISE_RPM if noise is None else float(noise)
    if not (math.isfinite(noise) and noise > 0):
        raise ValueError(f"noise must be a positive number of rpm, found {noise!r}")
    rows = []
    for gearbox, kind, _, point, exact in case_scenarios(gearboxes, shifts):
        noisy = replace(exact, speed_noise_rpm=noise, noise_draw=FIRST_DRAW)
        shift = f"{exact.from_gear}-{exact.to_gear}"
        for c in controllers:
            row = {"gearbox": gearbox or "seven-speed", "shift": shift, "type": kind.value, "label": point.label(),
                   "controller": c}
            for sensing in SENSINGS:
                row[sensing] = {"exact": _metrics(c, exact, sensing), "noisy": _metrics(c, noisy, sensing)}
            rows.append(row)
        if progress:
            progress(f"{gearbox or 'seven-speed'} {shift} {kind.value} {point.label()}")
    return rows


def _ratios(rows: Sequence[Mapping], sensing: str, speed: str, key: str) -> list[float]:
    return sorted(r[sensing][speed][key] / r["plant"][speed][key] for r in rows
                  if r["plant"][speed][key] > 0 and math.isfinite(r[sensing][speed][key]))


def sensing_summary(rows: Sequence[Mapping], *, markdown: bool = False) -> str:
    """Per gearbox, type, controller and observed sensing: jerk and heat over the ``plant`` run's (median / worst) on
    exact speeds and under noise, and the runs not completed or with violation samples; then the cases with the
    largest jerk ratios."""
    groups: dict[tuple[str, str, str], list[Mapping]] = {}
    for r in rows:
        groups.setdefault((r["gearbox"], r["type"], r["controller"]), []).append(r)
    head = ["gearbox", "type", "controller", "torques", "exact: jerk / plant", "exact: heat / plant",
            "noisy: jerk / plant", "noisy: heat / plant", "not completed / with violations"]
    body = []
    for (gb, kind, c), rs in groups.items():
        for sensing in SENSINGS[1:]:
            line = [gb, kind, c, sensing]
            for speed in ("exact", "noisy"):
                for key in ("peak_jerk_mps3", "clutch_energy_J"):
                    x = _ratios(rs, sensing, speed, key)
                    line.append(f"{x[len(x) // 2]:.2f} / {x[-1]:.2f}" if x else "-")
            runs = [r[sensing][v] for r in rs for v in ("exact", "noisy")]
            plant = [r["plant"][v] for r in rs for v in ("exact", "noisy")]
            line.append(f"{sum(not m['completed'] for m in runs)} / {sum(m['constraint_violations'] > 0 for m in runs)}"
                        f" (plant {sum(not m['completed'] for m in plant)} / "
                        f"{sum(m['constraint_violations'] > 0 for m in plant)}) of {len(runs)}")
            body.append(line)
    table = text_table(head, body, markdown=markdown, align="left")
    worst = sorted(rows, key=lambda r: -r["speeds only"]["exact"]["peak_jerk_mps3"]
                   / max(r["plant"]["exact"]["peak_jerk_mps3"], 1e-9))[:8]
    lines = [f"{r['gearbox']} {r['shift']} {r['type']} {r['label']} {r['controller']}: jerk "
             + ", ".join(f"{s} {r[s]['exact']['peak_jerk_mps3']:.2f} / {r[s]['noisy']['peak_jerk_mps3']:.2f}"
                         for s in SENSINGS) for r in worst]
    intro = "largest speeds-only / plant jerk ratios on exact speeds (m/s^3, exact / noisy):"
    same = [f"{sensing}, {speed}: {sum(_same(r, sensing, speed) for r in rows)} of {len(rows)}"
            for sensing in SENSINGS[1:] for speed in ("exact", "noisy")]
    tally = "runs whose peak jerk and heat are the plant run's within 0.1 %: " + "; ".join(same)
    return "\n".join([table, "", tally, "", intro, *((f"* {x}" for x in lines) if markdown else lines)])


def _same(row: Mapping, sensing: str, speed: str, rel: float = 1e-3) -> bool:
    a, b = row[sensing][speed], row["plant"][speed]
    return all(abs(a[k] - b[k]) <= rel * abs(b[k]) for k in ("peak_jerk_mps3", "clutch_energy_J"))


def sensing_figure(path, shift: str = "3-4", shift_type: str = "POUS", gearbox: str = "",
                   controller: str = "mimo_mpc"):
    """Experiment 6c as a picture: through one shift, the offgoing clutch's torque and the output torque the
    observer takes, with an output-shaft torque sensor and from the speeds only, against the plant's; the
    phases shaded.  Written atomically to ``path``; returns it."""
    import numpy as np
    from matplotlib.figure import Figure

    from shift_control.phases import ShiftType

    from .compare import make_controller
    from .files import atomic_output
    from .results import POINTS, scenario_of
    from .scenarios import run_shift

    a, _, b = shift.partition("-")
    kind = ShiftType(shift_type)
    sc = scenario_of(a, b, POINTS[kind][0], gearbox)
    traces, phases = {}, []
    for label, out in (("output sensor", False), ("speeds only", True)):
        obs = observed(make_controller(controller, sc, sc.pedal, {}), sc, output_torque=out)
        run = run_shift(sc, obs, controller)
        traces[label] = np.array(obs.trace)
        phases = run.results.phases
    fig = Figure(figsize=(10, 5.6))
    axes = fig.subplots(2, 1, sharex=True)
    plant = traces["output sensor"]
    for ax, (col, what) in zip(axes, ((2, "offgoing clutch torque [N m]"), (3, "gearbox output torque [N m]")),
                               strict=True):
        for ph, shade in zip(phases, ("#f0f0f0", "#dde8f5", "#f5e6d0", "#e3f0dd"), strict=False):
            ax.axvspan(ph.start, ph.end, color=shade, lw=0)
            ax.text(0.5 * (ph.start + ph.end), 1.0, ph.name, transform=ax.get_xaxis_transform(), ha="center",
                    va="bottom", fontsize=7)
        ax.plot(plant[:, 0], plant[:, col + 3], "k-", lw=2.2, label="plant (the simulator's)")
        for label, style in (("output sensor", "C0--"), ("speeds only", "C3:")):
            tr = traces[label]
            if col == 3 and label == "output sensor":
                continue  # measured: the plant's
            ax.plot(tr[:, 0], tr[:, col], style, lw=1.4, label=f"observed, {label}")
        ax.set_ylabel(what)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{gearbox or 'seven-speed'} {shift} {shift_type}, {controller}: the torques a TCU without clutch "
                 "torque sensors takes (experiment 6c)", fontsize=9)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m bondshift.torque_sensing [--markdown] [--noise RPM]``: experiment 6c."""
    import argparse
    import datetime

    from .experiments import machine_note

    ap = argparse.ArgumentParser(prog="python -m bondshift.torque_sensing", description=main.__doc__)
    ap.add_argument("--markdown", action="store_true", help="Markdown tables")
    ap.add_argument("--noise", type=float, default=None, help="speed-sensor noise of the noisy runs [rpm] (2)")
    ap.add_argument("--figure", default="docs/img/torque_observer.png", help="the 3 -> 4's torques, observed and the "
                    "plant's (empty: none)")
    args = ap.parse_args(argv)
    print(f"{datetime.date.today().isoformat()}, {machine_note()}")
    t0 = time.perf_counter()
    rows = sensing_check(noise=args.noise)
    wrote = [f"wrote {sensing_figure(args.figure)}"] if args.figure else []
    wall = f"\nwall {time.perf_counter() - t0:.0f} s"
    print("\n".join([sensing_summary(rows, markdown=args.markdown), *wrote, wall]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
