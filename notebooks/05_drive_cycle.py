# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 5. Drive cycle: a pedal profile through the whole powertrain
#
# The shift experiments of notebook 4 start every shift from a chosen operating point.  In a
# car the operating point comes from the driver and the road: this notebook drives a pedal
# profile through the full powertrain (`bondshift.cycle.run_cycle`: engine with drag,
# lock-up clutch closed, 7-speed gearbox, half shafts, vehicle, road load) and lets the
# transmission controller do the rest:
#
# * the **shift schedule** (`shift_control.strategy.default_schedule`) picks the gear from the
#   pedal and the vehicle speed, every sample;
# * a shift starts when the wanted gear differs from the engaged one, the pedal is steady and
#   the gear has been held long enough; it is **planned from the measured engine torque**, so
#   its type (power-on/off, up/down) comes from the driver, not from the experiment;
# * the chosen shift controller (PID or ramp, for every type) runs it through its phases.
#
# Everything below is computed when the notebook runs; no result is typed in.  The same cycle
# from the command line: `bondshift cycle thesis` (figure, `cycle_shifts.csv`, `cycle.json`).

# %%
import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt  # noqa: F401  (in Jupyter: loads the inline backend that displays figures)
import numpy as np
from matplotlib.figure import Figure

from bondshift.cycle import PROFILES, CycleSettings, profile, run_cycle
from bondshift.cycle_command import SHIFT_TYPES, cycle_document, cycle_figure, validate_cycle
from bondshift.display import show
from bondshift.plots import CYCLE_FIGSIZE, DPI, save_figure
from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN
from shift_control.strategy import default_schedule, output_speed_from_vehicle, vehicle_speed_from_output

OUT = Path(tempfile.mkdtemp(prefix="bondshift-nb05-"))  # figures go to a temporary directory


schedule = default_schedule()  # derives the seven forward gears once (a few seconds)
print("gears:", schedule.gears)
print("pedal breakpoints:", schedule.upshift[0].pedal)

# %% [markdown]
# ## 5.1 The shift schedule
#
# Built from the derived gear ratios (notebook 3): shift up when the engine reaches 1500 rpm
# at zero pedal rising to 5500 rpm at full pedal (never to below 1200 rpm after the upshift);
# shift down when the engine falls to 1000 rpm at zero pedal, 3000 rpm at full pedal
# (kick-down), with at least 15 % hysteresis in output speed.  The table gives the vehicle
# speed [km/h] of each shift per pedal position (the lines are output-shaft speeds; the
# default driveline, final drive 3.2 and wheel radius 0.32 m, converts them).

# %%
def kmh(w_out: float) -> float:
    return 3.6 * vehicle_speed_from_output(w_out)


pedals = schedule.upshift[0].pedal
header = f"{'shift':8s}" + "".join(f"{f'pedal {p:g}':>11s}" for p in pedals)
print("upshift speeds [km/h]")
print(header)
for i, line in enumerate(schedule.upshift):
    lo, hi = schedule.gears[i], schedule.gears[i + 1]
    print(f"{lo + '->' + hi:8s}" + "".join(f"{kmh(line(p)):11.1f}" for p in pedals))
print("\ndownshift speeds [km/h]")
print(header)
for i, line in enumerate(schedule.downshift):
    lo, hi = schedule.gears[i], schedule.gears[i + 1]
    print(f"{hi + '->' + lo:8s}" + "".join(f"{kmh(line(p)):11.1f}" for p in pedals))

# %%
# The facts the schedule guarantees (it validates them on construction):
for i in range(len(schedule.upshift)):
    for p in pedals:
        assert schedule.downshift[i](p) < schedule.upshift[i](p)                # hysteresis: no hunting
        if i + 1 < len(schedule.upshift):
            assert schedule.upshift[i](p) < schedule.upshift[i + 1](p)          # ordered by gear
    assert all(np.diff([schedule.upshift[i](p) for p in pedals]) >= 0)          # heavier pedal, later shift
# zero-pedal upshifts at about 18, 26, 38, 48, 57 and 66 km/h (the schedule's documented values)
zero_pedal = [kmh(line(0.0)) for line in schedule.upshift]
assert np.allclose(zero_pedal, [18, 26, 38, 48, 57, 66], atol=1.0), zero_pedal

# %% [markdown]
# The gear selection is a look-up, at most one step from the present gear (so a cycle never
# skips a gear: a kick-down from 6th to 4th is two shifts):

# %%
w_60 = output_speed_from_vehicle(60 / 3.6)
for gear, pedal in (("3", 0.2), ("3", 0.9), ("6", 0.0), ("6", 1.0)):
    print(f"in gear {gear} at 60 km/h, pedal {pedal}: select gear {schedule.select_gear(gear, pedal, w_60)}")
assert schedule.select_gear("3", 0.2, w_60) == "4"   # light pedal: shift up
assert schedule.select_gear("3", 0.9, w_60) == "3"   # heavy pedal: hold the gear
assert schedule.select_gear("6", 1.0, w_60) == "5"   # kick-down, one gear at a time

# %% [markdown]
# ## 5.2 The "thesis" pedal profile
#
# As in the thesis' test: a tip-in to a high pedal, held; a release; and, after a while, a
# tip-in again.  The model has no brake, so from the release on the road rises (10 %, 0.1 rad),
# which decelerates the coasting car about as a light brake would.  The run starts **rolling**
# in 1st (`PROFILES["thesis"]` holds the start it is meant for): with the lock-up clutch closed
# throughout the engine cannot launch the car.

# %%
thesis, thesis_start = PROFILES["thesis"]
print(f"{'t [s]':>6s} {'pedal':>6s} {'grade [rad]':>11s}")
for t, p, g in zip(thesis.time, thesis.pedal, thesis.grade, strict=True):
    print(f"{t:6.1f} {p:6.2f} {g:11.2f}")
print("start:", thesis_start, f"-- duration {thesis.duration:g} s")

pedal_levels = sorted(set(thesis.pedal))
assert thesis is profile("thesis") and thesis_start["start_gear"] == "1"
assert thesis.pedal[0] < 0.2 and 0.0 in pedal_levels and max(thesis.pedal) >= 0.45  # light, released, high
release = next(t for t, p in zip(thesis.time, thesis.pedal, strict=True) if t > 1.0 and p == 0.0)
assert thesis.grade_at(release - 0.5) == 0.0 and thesis.grade_at(thesis.duration) > 0.05  # level, then up a rise

# %% [markdown]
# What the driver asks for, against the schedule: with a steady pedal of 0.45 the car
# accelerates through the upshift lines (**power-on upshifts**); released at about 56 km/h the
# zero-pedal upshift line is below the speed (a **power-off upshift**), and coasting up the rise
# the car slows through the zero-pedal downshift lines (**power-off downshifts**); the tip-in
# up the hill at low speed crosses the kick-down line (a **power-on downshift**), after which
# the car accelerates again (power-on upshifts).  Which of these happen, and when, is what the
# simulation decides.

# %% [markdown]
# ## 5.3 The cycle under the PID and the ramp
#
# `run_cycle` simulates the 23 s; every shift is run by the chosen controller at its default
# (tuned) settings.  The PID is the closed-loop controller of notebook 4; the ramp the
# open-loop baseline.

# %%
runs = {}
for kind in ("pid", "ramp"):
    t0 = time.perf_counter()
    runs[kind] = run_cycle("thesis", controller=kind)
    total = time.perf_counter() - t0
    r = runs[kind]
    print(f"{kind}: {len(r.shifts)} shifts, simulated {r.results.time[-1]:g} s in {r.wall_time_s:.1f} s "
          f"({total:.1f} s with set-up and metrics)")
pid, ramp = runs["pid"], runs["ramp"]

# %%
print("PID")
print(pid.table())
print("\nramp")
print(ramp.table())

# %%
# what a cycle must show: every shift done, none refused, and the power flows of the test
for kind, r in runs.items():
    assert r.refused == [], (kind, r.refused)
    assert all(s["completed"] and s["timeouts"] == 0 for s in r.shifts), kind
    types = {s["type"] for s in r.shifts}
    assert {"POUS", "PFUS", "PFDS"} <= types and types & {"PODS"}, (kind, types)
    assert r.shifts[0]["shift"] == "1->2" and r.shifts[0]["type"] == "POUS"  # the tip-in
    # each shift is the type its measured torque and direction say
    for s in r.shifts:
        up = int(s["shift"][-1]) > int(s["shift"][0])
        power_on = s["engine_torque"] > 0
        assert s["type"] == {(True, True): "POUS", (True, False): "PFUS", (False, True): "PODS",
                             (False, False): "PFDS"}[(up, power_on)], s

# %% [markdown]
# The two runs are not the same cycle: a shift that takes longer, or leaves the car slower,
# moves the next shift's start, and with it the speed and torque it starts from.  The
# sequences side by side:

# %%
for kind, r in runs.items():
    print(f"{kind:5s}", "  ".join(f"{s['shift']} {s['type']} @{s['start_s']:.2f}s" for s in r.shifts))
same_start = [(a["shift"], a["type"]) for a in pid.shifts[:3]] == [(b["shift"], b["type"]) for b in ramp.shifts[:3]]
print("the first three shifts agree:", same_start)
assert same_start  # tip-in and release do not depend on the controller

# %% [markdown]
# ## 5.4 The cycle at a glance
#
# Pedal (the engine's, held during a shift, and the driver's dotted), the engaged gear, and
# the vehicle speed with the engine speed on the right axis; the shift phases shaded and each
# shift marked at its start and named.  The same figure as `bondshift cycle` writes.

# %%
fig = cycle_figure(pid)
files = save_figure(fig, OUT / "cycle_thesis_pid")
show(fig)
print([p.name for p in files])
png = files[0].read_bytes()
assert png[:8] == b"\x89PNG\r\n\x1a\n"
assert (int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")) == (
    round(CYCLE_FIGSIZE[0] * DPI), round(CYCLE_FIGSIZE[1] * DPI))

# %%
fig = cycle_figure(ramp)
save_figure(fig, OUT / "cycle_thesis_ramp")
show(fig)

# %% [markdown]
# The cycle on the schedule: the path the car takes in the (speed, pedal) plane, with a dot
# where each shift starts, over the lines of 5.1.  The upshifts start on the upshift lines; the
# power-off downshifts on the zero-pedal downshift lines; a shift waits for a steady pedal, so
# the tip-in's kick-down starts once the pedal has settled.

# %%
fine = np.linspace(0.0, 1.0, 101)
fig = Figure(figsize=(7, 4.5), layout="constrained")
ax = fig.subplots()
for i in range(len(schedule.upshift)):
    lo, hi = schedule.gears[i], schedule.gears[i + 1]
    (up,) = ax.plot([kmh(schedule.upshift[i](p)) for p in fine], fine, label=f"{lo}->{hi} / {hi}->{lo}")
    ax.plot([kmh(schedule.downshift[i](p)) for p in fine], fine, linestyle="--", color=up.get_color())
res = pid.results
ax.plot(res["v_kmh"], res["driver_pedal"], color="0.3", linewidth=0.8, label="thesis cycle (PID)")
for s in pid.shifts:
    ax.plot(s["vehicle_speed_kmh"], s["pedal"], "o", color="k", markersize=4)
    ax.annotate(s["shift"], (s["vehicle_speed_kmh"], s["pedal"]), textcoords="offset points", xytext=(3, 4),
                fontsize=7)
ax.set_xlim(0, 1.1 * max(kmh(line(1.0)) for line in schedule.upshift[:4]))
ax.set_xlabel("vehicle speed [km/h]")
ax.set_ylabel("pedal [-]")
ax.set_title("the thesis cycle (PID) on the shift schedule (solid: up, dashed: down)")
ax.grid(True, alpha=0.3)
ax.legend(fontsize=7, loc="upper right")
schedule_png = OUT / "shift_schedule.png"
fig.savefig(schedule_png, dpi=100)
show(fig)
assert schedule_png.stat().st_size > 1000

# every shift starts where the schedule asks for it (from the gear, pedal and speed at its start)
for s in pid.shifts:
    a, b = s["shift"].split("->")
    assert schedule.select_gear(a, s["pedal"], output_speed_from_vehicle(s["vehicle_speed_kmh"] / 3.6)) == b, s

# %% [markdown]
# ## 5.5 The shifts by type
#
# Mean speed-phase time, peak jerk and clutch energy per shift type, PID against ramp (the
# metrics of each shift over its window, `bondshift.cycle.ShiftRecord.row`).

# %%
def by_type(r):
    out = {}
    for t in SHIFT_TYPES:
        rows = [s for s in r.shifts if s["type"] == t]
        if rows:
            out[t] = {"n": len(rows), "speed": np.mean([s["speed_phase_s"] for s in rows]),
                      "jerk": np.mean([s["peak_jerk_mps3"] for s in rows]),
                      "heat": np.sum([s["clutch_energy_J"] for s in rows])}
    return out


groups = {kind: by_type(r) for kind, r in runs.items()}
print(f"{'type':5s} {'ctl':5s} {'n':>2s} {'speed phase [s]':>16s} {'peak jerk [m/s3]':>17s} {'clutch [kJ]':>12s}")
for t in SHIFT_TYPES:
    for kind in runs:
        g = groups[kind].get(t)
        if g:
            print(f"{t:5s} {kind:5s} {g['n']:2d} {g['speed']:16.2f} {g['jerk']:17.1f} {g['heat'] / 1e3:12.1f}")

# %%
# the power-on upshifts are where the controllers differ most in comfort: the PID's closed loop
# on the slip gives a lower peak jerk than the open-loop ramps
pous = {kind: groups[kind]["POUS"] for kind in runs}
print(f"POUS mean peak jerk: PID {pous['pid']['jerk']:.1f}, ramp {pous['ramp']['jerk']:.1f} m/s^3")
assert pous["pid"]["jerk"] < pous["ramp"]["jerk"]
# the power-off upshift is the slow one: pedal released, the engine's drag alone pulls it down
pfus = [s for s in pid.shifts if s["type"] == "PFUS"]
others = [s["speed_phase_s"] for s in pid.shifts if s["type"] != "PFUS"]
print(f"PFUS speed phase {pfus[0]['speed_phase_s']:.2f} s against at most {max(others):.2f} s for the others")
assert pfus[0]["speed_phase_s"] > 2 * max(others)

# %% [markdown]
# ## 5.6 Energy bookkeeping of the cycle
#
# The engine's work over the cycle against where it went: road load (rolling resistance,
# aerodynamic drag and the climb, which is potential energy here), clutch heat (all in the
# shifts: between shifts the engaged elements stick), half-shaft damping, the change of kinetic
# energy (the car ends faster than it started) and the residual, which the integrator's
# tolerance leaves.

# %%
for kind, r in runs.items():
    e = r.energy
    work = e["engine_work_J"]
    heat = sum(e["clutch_heat_J"].values())
    print(f"{kind}: engine work {work / 1e3:8.1f} kJ")
    for name, value in (("road load", e["road_load_J"]), ("clutch heat", heat),
                        ("half-shaft damping", e["halfshaft_damping_J"]), ("converter", e["converter_loss_J"]),
                        ("stored change", e["stored_change_J"]), ("other", e["other_J"])):
        print(f"    {name:20s} {value / 1e3:10.3f} kJ  {100 * value / work:7.2f} %")
    print(f"    {'residual':20s} {e['residual_J']:10.1e} J   {e['residual_J'] / work:.1e} of the engine work")
    print("    clutch heat by element [kJ]:",
          ", ".join(f"{k} {v / 1e3:.1f}" for k, v in e["clutch_heat_J"].items() if abs(v) > 1.0))
    closes = work - e["road_load_J"] - heat - e["halfshaft_damping_J"] - e["converter_loss_J"] - e["other_J"] \
        - e["stored_change_J"]
    assert abs(closes - e["residual_J"]) < 1e-6 * work
    assert abs(e["residual_J"]) < 1e-6 * work  # the balance closes
    assert e["converter_loss_J"] == 0.0  # lock-up closed throughout: the converter never slips

# %% [markdown]
# All the clutch heat is made in the shifts, but not all of it inside a shift's phases, over
# which the per-shift `clutch_energy_J` is counted: a shift's sequence can end with the
# oncoming element still slipping, which then locks within `SETTLE_TIME` (the shift still
# counts as completed).  The heat from each shift's start to `SETTLE_TIME` after its end,
# against the part in its phases:

# %%
from bondshift.cycle import SETTLE_TIME  # noqa: E402

for kind, r in runs.items():
    res, t = r.results, r.results.time
    power = sum(res[f"P_heat_{e}"] for e in ("Cl1", "Cl2", "Cl3", "Cl4", "Br1", "Br2"))
    windows = np.zeros_like(t, dtype=bool)
    for rec in r.records:
        windows |= (t >= rec.start) & (t <= rec.end + SETTLE_TIME)
    total = np.trapezoid(power, t)
    assert np.trapezoid(np.where(windows, power, 0.0), t) > 0.999 * total  # nothing between the shifts
    assert abs(total - sum(r.energy["clutch_heat_J"].values())) < 0.01 * total  # the samples, the integrator
    in_phases = sum(s["clutch_energy_J"] for s in r.shifts)
    print(f"{kind}: clutch heat {total / 1e3:.2f} kJ, of which {in_phases / 1e3:.2f} kJ "
          f"({100 * in_phases / total:.1f} %) in the shifts' phases")
    for rec in r.records:
        after = (t >= rec.end) & (t <= rec.end + SETTLE_TIME)
        late = np.trapezoid(power[after], t[after])
        if late > 0.01 * rec.metrics["clutch_energy_J"]:
            print(f"    {rec.from_gear}->{rec.to_gear} {rec.shift_type}: {late:.0f} J after its last phase "
                  f"({100 * late / (late + rec.metrics['clutch_energy_J']):.0f} % of its heat)")
    assert in_phases <= total * 1.001

# %%
# most of the stored change is the car's kinetic energy (the rest: the engine and gearbox inertias)
p = DEFAULT_POWERTRAIN
v = pid.results["v_kmh"] / 3.6
m_eff = p.vehicle_mass + p.wheel_inertia / p.wheel_radius**2
kinetic = 0.5 * m_eff * (v[-1] ** 2 - v[0] ** 2)
print(f"vehicle kinetic energy change {kinetic / 1e3:.1f} kJ of {pid.energy['stored_change_J'] / 1e3:.1f} kJ stored")
assert 0.9 < kinetic / pid.energy["stored_change_J"] < 1.0

# %% [markdown]
# The cycle as the `cycle.json` document `bondshift cycle` writes (validated against
# `bondshift/schemas/cycle.schema.json`):

# %%
doc = cycle_document(pid)
validate_cycle(doc)
print({k: doc["totals"][k] for k in ("shifts", "completed", "by_type", "clutch_energy_J", "simulated_time_s")})
assert doc["totals"]["by_type"] == {t: sum(s["type"] == t for s in pid.shifts) for t in SHIFT_TYPES}

# %% [markdown]
# ## 5.7 What this cycle does not do
#
# * **No launch.**  The run starts rolling (in 1st at 1500 rpm for "thesis"), in quasi-static
#   balance; the lock-up clutch is closed throughout, so the converter never slips (its loss
#   above is zero) and a start from rest is not part of the experiment.
# * **No change of mind.**  A shift is planned once, at its start, from the measured torque;
#   during it the engine keeps the pedal of the shift's start, and the driver's pedal is blended
#   in afterwards.  A tip-in during a power-off downshift is not turned into a power-on one
#   (the cell below finds it in this run).
# * **No shift during a pedal movement**: a shift starts only when the pedal is steady, and at
#   least `min_gear_time` after the previous one; no skip-shifts (one gear per shift).
# * **No brake**: the rise stands in for it.
# * **Two controllers only**: the PID and the ramp, at their default settings; the MPCs of
#   notebook 4 run single shifts, and a sweep's calibration (`bondshift simulate
#   --calibration`) is not applied per shift in a cycle (`bondshift cycle --calibration` is
#   refused rather than ignored).

# %%
s = CycleSettings()
print(f"min_gear_time {s.min_gear_time} s, pedal steady over {s.pedal_steady_time} s within {s.pedal_tolerance}, "
      f"pedal blended in over {s.pedal_blend_time} s after a shift")
t = pid.results.time
changed = []
for rec in pid.records:
    inside = (t >= rec.start) & (t <= rec.end)
    driver = pid.results["driver_pedal"][inside]
    engine = pid.results["pedal"][inside]
    if np.ptp(driver) > s.pedal_tolerance:
        changed.append(rec)
        print(f"{rec.from_gear}->{rec.to_gear} {rec.shift_type} from {rec.start:.2f} to {rec.end:.2f} s: the driver's "
              f"pedal went {driver.min():.2f}..{driver.max():.2f}, the engine's stayed at {engine.max():.2f}")
        assert np.allclose(engine, rec.pedal)  # held: not re-planned
print(f"{len(changed)} shift(s) with a change of mind the supervisor did not follow")
# every shift began on a steady pedal, after the dwell time
for a, b in zip(pid.records, pid.records[1:], strict=False):
    assert b.start >= a.end + s.min_gear_time - 1e-9
for rec in pid.records:
    window = (t >= rec.start - s.pedal_steady_time) & (t <= rec.start)
    assert np.ptp(pid.results["driver_pedal"][window]) < s.pedal_tolerance

# %% [markdown]
# ## A real drive: the WLTC class 3b from standstill
#
# The same supervisor ideas on a regulation trace: `bondshift.cycle.run_drive` drives the
# WLTC class 3b (UN GTR 15, shipped as data from the `wltp` package and checked by its
# checksum) from rest, with the driver model (`bondshift.driver.TraceDriver`: pedal *or*
# brake, look-ahead), the converter and the lock-up schedule, the wheel brake holding the
# car at stops, the schedule's shifts (skip-shifts, kick-down, coast-downs to a stop, change
# of mind: `bondshift.cycle_trace`) and a thermal model per pack
# (`gearbox_models.clutch_thermal`).  Here only its first minute (the whole cycle is the
# benchmark's: `python -m benchmarks.bench_simulator --cycle`, or `bondshift cycle wltc3b`).

# %%
from bondshift.cycle import run_drive  # noqa: E402

drive = run_drive("wltc3b", "pid", duration=60.0)
print(drive.table())
rep = drive.trace_report
print(f"GTR 15 (+-2 km/h, +-1 s): {rep['violations']} violations ({rep['violation_time_s']:.2f} s); rms error "
      f"{rep['rms_error_kmh']:.2f} km/h")
print("peak pack temperatures: " + ", ".join(f"{k} {v:.1f} C" for k, v in drive.peak_temperature.items()))
e = drive.energy
print(f"energy residual {e['residual_J']:.1e} J of {e['engine_work_J']:.0f} J engine work")
assert all(s["outcome"] != "failed" for s in drive.shifts)
res = drive.results
assert not np.any((res["brake_pedal"] > 0) & (res["driver_pedal"] > 0))  # pedal or brake, never both

# %%
from bondshift.cycle_command import drive_figure  # noqa: E402

fig = drive_figure(drive)
