"""Experiment 6d: how little clutch heat each power-on upshift can have at the PID's duration and 0.7 x its jerk.

Experiment 6's power-on upshifts miss the target on heat (the MIMO MPC at 0.78-1.10 x the PID's) with jerk to spare.
Is 0.80 x at 0.70 x the jerk reachable on this powertrain at all?  For each POUS row of both tables this finds the
least-heat open-loop schedule (:func:`shift_control.optimal_shift.optimal_shift`, on the simulator's own mode
functions, actuators and limits) under the PID's limits:

* the PID's speed phase (break-loose to lock, measured from the plant's mode switches) and its time to 95 %
  synchronisation (the oncoming slip above 5 % of its start until then);
* peak jerk (the metric's, filtered) and sample-to-sample jerk at most :data:`JERK_SHARE` x the PID's, planned
  :data:`PLAN_MARGIN` below;
* the engine cut at most 80 % of its torque, raised within its reserve up to full load, reinstated in 0.15 s;

then plays the schedule in the simulator (:class:`~shift_control.optimal_shift.ScheduleController`: the PID's
preparation, then the schedule's requests) and measures it as experiment 6 measures the controllers.  A row is
*reachable* when the played run completes clean at a speed phase within 10 % of the PID's with jerk <= 0.70 x and
heat <= 0.80 x the PID's.

An open-loop schedule on the nominal plant is not a controller (no measurement, noise or model error): the
experiment bounds what a controller could reach, it does not replace one.

``python -m bondshift.shift_optimum --markdown [--rows 1-2,3-4] [--gearbox zf-8hp70] [--json FILE]``
(``OMP_NUM_THREADS=1`` spares the BLAS threads' spinning: about 50 s a row on one core);
``--from-json FILE`` prints a saved run's table.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence

import numpy as np

from shift_control.optimal_shift import (
    OptimalShiftError,
    ReferenceRun,
    ShiftLimits,
    optimal_shift,
    sample_jerk,
)
from shift_control.phases import ShiftType

from .files import write_text_atomic
from .results import EQUAL_DURATION, HEAT_TARGET, JERK_TARGET, POINTS, TARGET, Point, case_row, scenario_of
from .scenarios import GEARBOX_PREFIX, LOCKUP, build_plant, full_load_limit, initial_state, run_shift
from .text_table import text_table

__all__ = ["JERK_SHARE", "optimum_case", "optimum_rows", "optimum_table", "reference_run", "slip_times"]

JERK_SHARE = JERK_TARGET
"""The schedule's jerk limits as a share of the PID's (experiment 6's target)."""

PLAN_MARGIN = 0.95
"""The limits the schedule is planned on, as a share of :data:`JERK_SHARE`: the played break-loose falls within a
millisecond or two of the planned one, which moves the played peak jerk by up to 8 % on the shifts with a peak near
1 m/s^3 (a 6 -> 7: 0.01 m/s^2 of acceleration is 0.1 m/s^3 of jerk there)."""

SYNCHRONISED_SHARE = 0.05
"""The oncoming slip stays above this share of its start until the PID's time to the same share."""

TORQUE_SAMPLES = (12, 18, 24)
"""Torque-phase lengths tried [samples of 10 ms]."""

SEVEN_SPEED_UPSHIFTS = ("1-2", "2-3", "3-4", "4-5", "5-6", "6-7")
EIGHT_SPEED_UPSHIFTS = ("1-2", "2-3", "3-4", "4-5", "5-6", "6-7", "7-8")


def reference_run(run, plant) -> ReferenceRun:
    """The recorded requests, capacities and inputs of a simulated ``run`` on its sample grid."""
    res, sc = run.results, run.scenario
    t = np.asarray(res.time, dtype=float)
    grid = np.arange(round(float(t[-1] / sc.dt)) + 1) * sc.dt

    def on_grid(name: str) -> np.ndarray:
        return np.interp(grid, t, np.asarray(res[name], dtype=float))

    names = {e: e.removeprefix(GEARBOX_PREFIX) for e in plant.elements}
    return ReferenceRun(time=grid, requests={e: on_grid(f"cmd_{n}") for e, n in names.items()},
                        capacities={e: on_grid(f"cap_{n}") for e, n in names.items()},
                        inputs={"pedal": on_grid("pedal"), "tau_int": on_grid("tau_int"),
                                "grade": np.full(grid.size, float(sc.grade))})


def slip_times(run, oncoming: str, offgoing: str, share: float = SYNCHRONISED_SHARE) -> dict:
    """The speed phase of ``run`` from the plant's mode switches [s]: ``break_loose``, ``lock``, ``slip_s`` and
    ``synchronised_s`` (from the break-loose until the oncoming slip first falls below ``share`` of its value then);
    ``{}`` when the offgoing element never broke loose or the oncoming one never locked."""
    res = run.results
    switches = {(s.element, s.new): s.time for s in res.mode_switches}
    if (offgoing, "slipping") not in switches or (oncoming, "locked") not in switches:
        return {}
    t0, t1 = switches[(offgoing, "slipping")], switches[(oncoming, "locked")]
    t = np.asarray(res.time)
    slip = np.abs(np.asarray(res[f"w_{oncoming}"], dtype=float))
    s0 = float(np.interp(t0, t, slip))
    below = np.nonzero((t > t0) & (slip < share * s0))[0]
    t_sync = float(t[below[0]]) if below.size else t1
    return {"break_loose": t0, "lock": t1, "slip_s": t1 - t0, "synchronised_s": min(t_sync, t1) - t0}


def _played(run, plan, pid: Mapping) -> dict:
    m = run.metrics
    times = slip_times(run, plan.oncoming, plan.offgoing)
    out = {"completed": bool(m["completed"]), "peak_jerk_mps3": float(m["peak_jerk_mps3"]),
           "sample_jerk_mps3": sample_jerk(run.results["a_vehicle"], run.scenario.dt),
           "clutch_energy_J": float(m["clutch_energy_J"]), "constraint_violations": int(m["constraint_violations"]),
           "vdv_mps175": float(m["vdv_mps175"]), **times}
    if times and pid:
        out["duration_ratio"] = times["slip_s"] / pid["slip_s"]
        out["jerk_ratio"] = out["peak_jerk_mps3"] / pid["peak_jerk_mps3"]
        out["heat_ratio"] = out["clutch_energy_J"] / pid["clutch_energy_J"]
        out["vdv_ratio"] = out["vdv_mps175"] / pid["vdv_mps175"]
    return out


def optimum_case(from_gear: str, to_gear: str, point: Point, gearbox: str = "",
                 torque_samples: Sequence[int] = TORQUE_SAMPLES) -> dict:
    """One POUS row: the PID's run, experiment 6's MIMO ratios, the optimum under the PID's limits, played."""
    from .experiments import evaluate

    sc = scenario_of(from_gear, to_gear, point, gearbox)
    row = {"shift": f"{from_gear}->{to_gear}", "point": point.label(), "gearbox": gearbox or "seven-speed"}
    pid_eval = evaluate("pid", sc, TARGET)
    run, plan = pid_eval["_run"], pid_eval["_controller"].plan
    pid = _played(run, plan, {})
    row["pid"] = pid
    table = case_row(from_gear, to_gear, ShiftType.POUS, point, gearbox, controllers=("pid", "mimo_mpc"))
    row["mimo_mpc"] = {k: table[k] for k in ("jerk_ratio", "heat_ratio", "met", "why") if k in table}
    if not pid.get("slip_s"):
        row["optimum"] = {"error": "the PID's run has no speed phase to compare"}
        return row
    plant = build_plant(sc.friction, sc.params, sc.friction_scale)
    storage, _ = initial_state(plant, sc)
    phases = {p.name: p.start for p in run.results.phases}
    limits = ShiftLimits(slip_duration=pid["slip_s"], synchronised_time=pid["synchronised_s"],
                         synchronised_share=SYNCHRONISED_SHARE,
                         peak_jerk=PLAN_MARGIN * JERK_SHARE * pid["peak_jerk_mps3"],
                         peak_sample_jerk=PLAN_MARGIN * JERK_SHARE * pid["sample_jerk_mps3"],
                         engine_torque=sc.engine_torque,
                         engine_reserve=max(0.0, full_load_limit(sc) - sc.engine_torque))
    gb = sc.params.gearbox
    t0 = time.perf_counter()
    try:
        schedule = optimal_shift(
            plant, oncoming=GEARBOX_PREFIX + plan.oncoming, offgoing=GEARBOX_PREFIX + plan.offgoing,
            staying=[*(GEARBOX_PREFIX + e for e in sorted(plan.staying)), LOCKUP], start=storage,
            reference=reference_run(run, plant), t_prep=phases["PREP"], t_torque=phases["TORQUE"], limits=limits,
            packs={GEARBOX_PREFIX + e: gb.pack(e) for e in (plan.oncoming, plan.offgoing)},
            full_load=(sc.params.full_load_speeds_rpm, sc.params.full_load_torques), torque_samples=torque_samples)
    except OptimalShiftError as exc:
        row["optimum"] = {"error": " ".join(str(exc).split())[:200], "solve_s": time.perf_counter() - t0}
        return row
    solve = time.perf_counter() - t0
    played = run_shift(sc, schedule.controller(), "optimum")
    opt = _played(played, plan, pid)
    opt.update(planned_heat_J=schedule.heat, torque_samples=schedule.torque_samples, solve_s=solve,
               candidates={str(k): v for k, v in schedule.candidates.items()})
    row["optimum"] = opt
    row["optimum"]["reachable"] = reachable(opt)
    row["_schedule"], row["_runs"] = schedule, {"pid": run, "optimum": played}
    return row


def reachable(opt: Mapping) -> bool:
    """The played schedule completes clean within 10 % of the PID's speed phase at the jerk and heat targets."""
    return bool(opt.get("completed") and opt.get("constraint_violations") == 0 and "jerk_ratio" in opt
                and abs(opt["duration_ratio"] - 1.0) <= EQUAL_DURATION and opt["jerk_ratio"] <= JERK_TARGET + 5e-3
                and opt["heat_ratio"] <= HEAT_TARGET)


def _pairs(rows: str | None, gearbox: str) -> list[tuple[str, str]]:
    known = EIGHT_SPEED_UPSHIFTS if gearbox else SEVEN_SPEED_UPSHIFTS
    asked = known if rows is None else tuple(r.strip() for r in rows.split(",") if r.strip())
    unknown = [r for r in asked if r not in known]
    if unknown:
        raise SystemExit(f"error: no power-on upshift {', '.join(unknown)} in the {gearbox or 'seven-speed'} "
                         f"(known: {', '.join(known)})")
    return [tuple(r.split("-")) for r in asked]


def optimum_rows(pairs: Sequence[tuple[str, str]], gearbox: str = "", progress=None) -> list[dict]:
    """Every pair at both POUS points of experiment 6."""
    out = []
    for a, b in pairs:
        for point in POINTS[ShiftType.POUS]:
            out.append(optimum_case(a, b, point, gearbox))
            if progress is not None:
                progress(out[-1])
    return out


def _fmt(v, spec: str = ".2f") -> str:
    return "-" if v is None else format(v, spec)


def optimum_table(rows: Sequence[Mapping], *, markdown: bool = False) -> str:
    """The rows: the PID, experiment 6's MIMO ratios, the optimum played (ratios to the PID), reachable or why not."""
    head = ("gearbox", "shift", "point", "PID slip [s] / 95 % [s]", "PID jerk / heat", "MIMO jerk / heat",
            "optimum slip [s]", "optimum jerk / heat", "planned heat", "VDV", "N1", "reachable")
    body = []
    for r in rows:
        p, m, o = r["pid"], r["mimo_mpc"], r["optimum"]
        if "error" in o:
            body.append((r["gearbox"], r["shift"], r["point"], "-", "-", "-", "-", "-", "-", "-", "-",
                         f"no: {o['error']}"))
            continue
        why = "yes" if o["reachable"] else "no: " + ", ".join(w for w, bad in (
            ("not completed", not o["completed"]), (f"v{o['constraint_violations']}", o["constraint_violations"]),
            (f"speed phase {o.get('duration_ratio', 0):.2f} x", abs(o.get("duration_ratio", 9) - 1) > EQUAL_DURATION),
            (f"jerk {o.get('jerk_ratio', 0):.2f} x", o.get("jerk_ratio", 9) > JERK_TARGET + 5e-3),
            (f"heat {o.get('heat_ratio', 0):.2f} x", o.get("heat_ratio", 9) > HEAT_TARGET)) if bad)
        body.append((r["gearbox"], r["shift"], r["point"],
                     f"{p['slip_s']:.3f} / {p['synchronised_s']:.3f}",
                     f"{p['peak_jerk_mps3']:.1f} / {p['clutch_energy_J'] / 1e3:.2f} kJ",
                     f"{_fmt(m.get('jerk_ratio'))} / {_fmt(m.get('heat_ratio'))}",
                     f"{o['slip_s']:.3f}", f"{o['jerk_ratio']:.2f} / {o['heat_ratio']:.2f}",
                     f"{o['planned_heat_J'] / p['clutch_energy_J']:.2f}", f"{o['vdv_ratio']:.2f}",
                     str(o["torque_samples"]), why))
    n = sum(bool(r["optimum"].get("reachable")) for r in rows)
    foot = f"\nreachable: {n} of {len(rows)}; the MIMO MPC meets the target in " \
           f"{sum(bool(r['mimo_mpc'].get('met')) for r in rows)} of {len(rows)}"
    return text_table(head, body, markdown=markdown) + foot


def optimum_figure(row: Mapping, path: str) -> str:
    """Vehicle acceleration, engine torque, capacities and oncoming slip of the PID, the MIMO MPC and the least-heat
    schedule of one row (the schedule's phases shaded).  Written atomically to ``path``; returns it."""
    from matplotlib.figure import Figure

    from gearbox_models.shift_table import shift_elements_of_shift

    from .experiments import evaluate
    from .files import atomic_output

    pid, opt = row["_runs"]["pid"], row["_runs"]["optimum"]
    sc = pid.scenario
    mimo = evaluate("mimo_mpc", sc, TARGET)["_run"]
    off, on, _ = shift_elements_of_shift(sc.from_gear, sc.to_gear, sc.params.gearbox)
    fig = Figure(figsize=(9, 9.5))
    axes = fig.subplots(4, 1, sharex=True)
    for ax in axes:
        for ph, shade in zip(opt.results.phases, ("#f0f0f0", "#dde8f5", "#f5e6d0", "#e3f0dd"), strict=False):
            ax.axvspan(ph.start, ph.end, color=shade, lw=0)
    for ph in opt.results.phases:
        axes[0].text(0.5 * (ph.start + ph.end), 1.0, ph.name, transform=axes[0].get_xaxis_transform(), ha="center",
                     va="bottom", fontsize=7)
    for run, label, style in ((pid, "PID", "C0-"), (mimo, "MIMO MPC", "C1-"), (opt, "least heat (open loop)", "C2-")):
        r = run.results
        axes[0].plot(r.time, r["a_vehicle"], style, lw=1.3, label=label)
        axes[1].plot(r.time, r["tau_engine"], style, lw=1.3, label=label)
        axes[2].plot(r.time, r[f"cap_{on}"], style, lw=1.3, label=f"{label}: {on}")
        axes[2].plot(r.time, r[f"cap_{off}"], style[:2] + ":", lw=1.3, label=f"{label}: {off}")
        axes[3].plot(r.time, np.abs(r[f"w_{on}"]), style, lw=1.3, label=label)
    for ax, what in zip(axes, ("vehicle acceleration [m/s^2]", "engine torque [N m]", "capacity [N m]",
                               f"{on} slip [rad/s]"), strict=True):
        ax.set_ylabel(what)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    axes[-1].set_xlim(0.1, min(1.3, float(opt.results.time[-1])))
    o, m = row["optimum"], row["mimo_mpc"]
    fig.suptitle(f"{row['gearbox']} {row['shift']} POUS at {row['point']} (experiment 6d)\nthe least heat at the PID's "
                 f"speed phase: {o['heat_ratio']:.2f} x its heat at {o['jerk_ratio']:.2f} x its peak jerk; "
                 f"the MIMO MPC {m['heat_ratio']:.2f} x at {m['jerk_ratio']:.2f} x", fontsize=9)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return path


def _jsonable(rows: Sequence[Mapping]) -> list[dict]:
    return [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m bondshift.shift_optimum [--markdown] [--rows 1-2,3-4] [--gearbox zf-8hp70] [--json FILE]
    [--figure PNG] [--from-json FILE]``: experiment 6d."""
    import argparse
    import datetime

    from .experiments import machine_note
    from .progress import controller_progress

    ap = argparse.ArgumentParser(prog="python -m bondshift.shift_optimum", description=main.__doc__)
    ap.add_argument("--markdown", action="store_true", help="a Markdown table")
    ap.add_argument("--rows", default=None, help="upshifts, e.g. 1-2,3-4 (default: every one of the gearbox)")
    ap.add_argument("--gearbox", default="", help="zf-8hp70 for the 8HP's upshifts (default: the seven-speed)")
    ap.add_argument("--json", default=None, help="write the rows to this file")
    ap.add_argument("--figure", default="", help="the first row's traces to this PNG (e.g. docs/img/optimal_shift.png)")
    ap.add_argument("--from-json", default=None, metavar="FILE", help="print the table of rows a --json run wrote")
    args = ap.parse_args(argv)
    if args.from_json:
        try:
            with open(args.from_json) as f:
                saved = json.load(f)
            print(optimum_table(saved, markdown=args.markdown))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise SystemExit(f"error: {args.from_json} is not a --json file of this command: {exc}") from None
        return 0
    pairs = _pairs(args.rows, args.gearbox)
    print(f"{datetime.date.today().isoformat()}, {machine_note()}")
    t0 = time.perf_counter()
    with controller_progress(2 * len(pairs)) as report:
        done = []

        def progress(row):
            done.append(row)
            if report is not None:
                report(f"{row['shift']} {row['point']}", len(done), 2 * len(pairs))

        rows = optimum_rows(pairs, args.gearbox, progress)
    print(optimum_table(rows, markdown=args.markdown))
    if args.json:
        write_text_atomic(args.json, json.dumps(_jsonable(rows), indent=1))
        print(f"wrote {args.json}")
    if args.figure and "_runs" in rows[0]:
        print(f"wrote {optimum_figure(rows[0], args.figure)}")
    print(f"\nwall {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
