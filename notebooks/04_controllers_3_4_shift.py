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
# # 4. Shift controllers on the thesis' 3 -> 4 power-on upshift
#
# The thesis' case: a power-on upshift from 3rd to 4th gear at 250 N m and 2500 rpm.
# `Cl3` is released (offgoing), `Cl1` applied (oncoming), `Cl2` stays locked.  In a power-on
# upshift the gearbox output torque must fall from the 3rd-gear level to the 4th-gear level,
# and in the speed phase the input shaft must come down from 3rd-gear speed to 4th-gear speed.
#
# The plant is the whole powertrain (engine map, converter with the lock-up closed, the derived
# gearbox, half shafts, vehicle, road load), simulated by the hybrid simulator with Coulomb
# friction and event-located stick-slip in every shift element, and hydraulic actuators (fill,
# dead time, lag, rate limit) on the oncoming and offgoing clutches.
#
# Five controllers, all at the same target speed-phase duration of 0.4 s:
#
# * `ramp`: the open-loop baseline (torque ramps, an engine cut of fixed size);
# * `PID`: feedforward plus PID on the slip in the speed phase;
# * `MPC`: the SISO offset-free MPC on the oncoming clutch request, around the same feedforward;
# * `MIMO MPC`: the MPC on the clutch request and the engine torque, over the torque and the
#   speed phase, along a planned output-torque trajectory;
# * `PID (trajectory)`: the MIMO MPC's kind of plan with PID feedback on the engine torque
#   instead of the MPC.
#
# Every number below is printed by the code from the runs.  The measured head to head at three
# target durations, the tuning and the robustness runs are in `docs/experiments.md`
# (`python -m bondshift.experiments`).

# %%
import dataclasses
import math
import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt  # noqa: F401  (in Jupyter: loads the inline backend that displays figures)
import numpy as np
from matplotlib.figure import Figure

from bondshift import experiments as ex
from bondshift.compare import CONTROLLERS as COMPARE_CONTROLLERS
from bondshift.compare import TARGET_SIGNAL, compare
from bondshift.display import show
from bondshift.plots import CONTROLLER_COLOURS, PHASE_COLOURS, ShiftSignals, overlay, save_figure
from bondshift.scenarios import ShiftScenario, full_load_limit
from gearbox_models.shift_table import shift_elements_of_shift
from shift_control.strategy import PhaseSettings
from shift_control.trajectory import OutputTorquePath
from shift_control.tunings import MIMO_MPC_TUNING, MIMO_TRAJECTORY, MPC_TUNING, PID_GAINS, SHIFT_SETTINGS
from simulator.metrics import friction_energy, jerk, peak_abs

T_TARGET = 0.4  # target speed-phase duration [s] of every controller


# %% [markdown]
# ## 4.1 The scenario and the shared phase structure
#
# `ShiftScenario()` is the nominal case (3 s simulated).  The shift itself is over after about
# one second, and the metrics are computed over the shift's phases only, so 1.5 s is enough
# here (checked below against the full 3 s for the PID).

# %%
nominal = ShiftScenario()
scenario = dataclasses.replace(nominal, duration=1.5)
print({k: getattr(scenario, k) for k in ("from_gear", "to_gear", "engine_speed_rpm", "engine_torque", "grade",
                                         "duration", "dt", "friction", "hydraulic")})
offgoing, oncoming, staying = shift_elements_of_shift(scenario.from_gear, scenario.to_gear)
print(f"offgoing {offgoing}, oncoming {oncoming}, staying {sorted(staying)}")
assert (offgoing, oncoming, staying) == ("Cl3", "Cl1", frozenset({"Cl2"}))

plan = ex.plan_for(scenario)
T_in, fd = scenario.engine_torque, scenario.params.final_drive_ratio
print(f"gear ratios: 3rd {plan.from_ratio:.4f}, 4th {plan.to_ratio:.4f}")
print(f"static gearbox output torque: 3rd {plan.from_ratio * T_in:.1f} N m -> 4th {plan.to_ratio * T_in:.1f} N m "
      f"(a fall of {(1 - plan.to_ratio / plan.from_ratio) * 100:.0f} %)")
print(f"full-load engine torque over the shift's speed range: {full_load_limit(scenario):.0f} N m")

# %% [markdown]
# All closed-loop controllers run the same phase machine (`shift_control.strategy.PhaseMachine`
# in `shift_control.closed_loop.ShiftController`); only what they request inside the phases
# differs:
#
# * `PREP`: the oncoming clutch is filled, for a fixed time;
# * `TORQUE`: the oncoming clutch takes the torque over from the offgoing one; the phase ends
#   when the offgoing torque is below a threshold;
# * `SPEED`: the offgoing clutch is open; the oncoming clutch (and the engine torque) bring
#   the oncoming slip down along a reference profile; the phase ends when the slip is inside a
#   band, crosses zero or the clutch locks;
# * `REINST`: the oncoming clutch is clamped and the engine torque intervention is faded out.
#
# PID and SISO MPC ramp the oncoming clutch to its static torque over `torque_time` in `TORQUE`
# and leave the engine at the driver's torque there; the MIMO MPC and its PID twin replace that
# handover by their planned trajectory (section 4.3).

# %%
phases = PhaseSettings()
print("phase machine:", {k: round(v, 4) for k, v in dataclasses.asdict(phases).items()})
print("shared shift settings:", {k: getattr(SHIFT_SETTINGS, k) for k in (
    "t_start", "torque_time", "fill_request", "hold_margin", "clamp", "landing_slip", "max_cut_fraction",
    "preview")})

# %% [markdown]
# ## 4.2 Ramps vs PID vs SISO MPC vs MIMO MPC at a target speed phase of 0.4 s
#
# `bondshift.experiments.evaluate(kind, scenario, duration)` builds the controller
# (`make_controller`), simulates it (`run_shift`) and adds to the metrics of `run_shift` the
# constraint violations (clutch capacities, engine intervention within its bounds, input-speed
# flare), the solver failures, the step times and the peak jerk after the torque phase.  The
# returned dict also keeps the run (`"_run"`) and the controller (`"_controller"`).

# %%
t0 = time.perf_counter()
evaluated = {kind: ex.evaluate(kind, scenario, T_TARGET) for kind in ex.CONTROLLERS}
print(f"{len(evaluated)} shifts simulated in {time.perf_counter() - t0:.1f} s (incl. plant set-up)")

rows = []
for kind, m in evaluated.items():
    row = {"controller": kind, "target_s": T_TARGET, **{k: m[k] for k in ex.ROW_KEYS}}
    row["completed"] = bool(m["oncoming_locked"] and m["offgoing_released"])
    rows.append(row)
print(ex.format_table(rows))

# %%
for kind, m in evaluated.items():
    run = m["_run"]
    end = max(ph.end for ph in run.results.phases)
    print(f"{kind:17s}", "  ".join(f"{ph.name} {ph.start:.2f}-{ph.end:.2f}" for ph in run.results.phases))
    assert [ph.name for ph in run.results.phases] == ["PREP", "TORQUE", "SPEED", "REINST"], kind
    assert end < scenario.duration - 0.3, kind  # the whole shift is inside the 1.5 s simulated
    assert m["oncoming_locked"] and m["offgoing_released"], kind
    assert m["constraint_violations"] == 0 and m["solver_failures"] == 0, kind
    if kind != "ramp":  # the closed loops hold the target duration (the open-loop ramp its own t_speed setting)
        assert abs(m["speed_phase_s"] - T_TARGET) < 0.3 * T_TARGET, kind

# 1.5 s simulated gives the metrics of the full 3 s scenario
full = ex.evaluate("pid", nominal, T_TARGET)
for k in ("peak_jerk_mps3", "vdv_mps175", "clutch_energy_J", "speed_phase_s"):
    assert math.isclose(full[k], evaluated["pid"][k], rel_tol=1e-6), k
print("PID with 3 s simulated: the same peak jerk, VDV, clutch energy and speed-phase duration")

# %% [markdown]
# The ratios to the PID at the same target (below 1: better than the PID).  `pk SPD+RE` is the
# peak jerk in the speed and reinstatement phases only; `cost` is the tuning cost of one shift
# (`experiments.shift_cost`: peak jerk / 5 m/s^3 + clutch energy / 3.5 kJ + tracking error / 5 rad/s
# + ((measured - target duration) / (0.2 target))^2 + penalties), whose mean over the targets
# 0.3, 0.4 and 0.5 s the tunings minimised.

# %%
RATIOS = {"peak_jerk_mps3": "peak jerk", "peak_jerk_after_torque_phase_mps3": "pk SPD+RE",
          "vdv_mps175": "VDV", "clutch_energy_J": "clutch energy", "speed_phase_s": "speed phase"}
pid = evaluated["pid"]
ratio = {kind: {k: evaluated[kind][k] / pid[k] for k in RATIOS} for kind in ex.CONTROLLERS if kind != "pid"}
cost = {kind: ex.shift_cost(m, T_TARGET) for kind, m in evaluated.items()}
print(f"{'vs PID':17s}" + "".join(f"{h:>14s}" for h in RATIOS.values()) + f"{'cost':>8s}")
print(f"{'PID':17s}" + "".join(f"{1:14.2f}" for _ in RATIOS) + f"{cost['pid']:8.3f}")
for kind, r in ratio.items():
    print(f"{kind:17s}" + "".join(f"{r[k]:14.2f}" for k in RATIOS) + f"{cost[kind]:8.3f}")

# %% [markdown]
# Where the jerk and the heat come from: the peak of the filtered jerk and the friction energy
# of `Cl1` and `Cl3` phase by phase, and the slip-time integral of the oncoming clutch over the
# speed phase; `T_Cl1` is the speed-phase heat over that integral (the slip-weighted mean clutch
# torque).

# %%
def by_phase(m: dict) -> dict:
    """Peak jerk [m/s^3] and clutch energy [J] per phase, slip-time integral [rad] and mean torque [N m] in SPEED."""
    res = m["_run"].results
    t = res.time
    tj, j = jerk(t, res["a_vehicle"])
    out = {}
    for ph in res.phases:
        w = (ph.start, ph.end)
        heat = sum(friction_energy(t, res[f"tau_{e}"], res[f"w_{e}"], w) for e in (oncoming, offgoing))
        out[ph.name] = (peak_abs(tj, j, w), heat)
    sp = res.phase("SPEED")
    k = (t >= sp.start) & (t <= sp.end)
    slip_time = float(np.trapezoid(np.abs(res[f"w_{oncoming}"][k]), t[k]))
    out["slip_time"] = slip_time
    out["mean_torque"] = out["SPEED"][1] / slip_time
    return out


phase_names = ("PREP", "TORQUE", "SPEED", "REINST")
split = {kind: by_phase(m) for kind, m in evaluated.items()}
print(f"{'':17s}" + "".join(f"{'jerk ' + n:>13s}" for n in phase_names)
      + "".join(f"{'E ' + n:>10s}" for n in ("TORQUE", "SPEED")) + f"{'slip int':>10s}{'T_Cl1':>8s}")
print(f"{'':17s}" + f"{'[m/s^3]':>13s}" * 4 + f"{'[J]':>10s}" * 2 + f"{'[rad]':>10s}{'[N m]':>8s}")
for kind, s in split.items():
    print(f"{kind:17s}" + "".join(f"{s[n][0]:13.2f}" for n in phase_names)
          + "".join(f"{s[n][1]:10.0f}" for n in ("TORQUE", "SPEED"))
          + f"{s['slip_time']:10.2f}{s['mean_torque']:8.0f}")

# %% [markdown]
# ### Why the SISO MPC ties the PID
#
# PID and SISO MPC share everything but the speed-phase feedback: the phase structure, the
# torque-phase handover (the oncoming clutch ramped over `torque_time` with the engine at the
# driver's torque), the minimum-jerk (quintic) slip profile of the speed phase, the engine cut
# that compensates the profile's inertia torque, and the clutch feedforward.
#
# * **Peak jerk.** In the classic phase structure the whole fall of the output torque, from
#   the 3rd-gear to the 4th-gear level, happens in the torque phase while the oncoming clutch
#   takes over.  The table above shows the peak of both in `TORQUE`, with identical values,
#   and lower peaks in `SPEED` and `REINST`.  A speed-phase controller cannot change it.
# * **Heat.** In the speed phase the clutch dissipates its torque times the slip.  The slip
#   follows the same profile for both, and the clutch torque is set by the torque balance at
#   the same engine cut, so both dissipate the same; the torque-phase heat is the same handover.
# * **Feedback.** On the nominal plant the feedforward is nearly exact: the PID's tuned gains
#   are small and the MPC's tuning sits close to the feedforward (large `r_clutch`, printed
#   below), so there is little left for prediction to improve.

# %%
print("PID_GAINS:", PID_GAINS)
print("MPC_TUNING:", {k: getattr(MPC_TUNING, k) for k in ("Np", "Nc", "q", "r_clutch", "r_du_clutch",
                                                            "disturbance_noise")})
print("MPC / PID:", {RATIOS[k]: round(v, 3) for k, v in ratio["mpc"].items()})
for kind in ("pid", "mpc"):
    s = split[kind]
    assert s["TORQUE"][0] == max(s[n][0] for n in phase_names), kind  # the peak jerk is in the torque phase
assert math.isclose(split["mpc"]["TORQUE"][0], split["pid"]["TORQUE"][0], rel_tol=0.01)  # the same handover
assert math.isclose(split["mpc"]["TORQUE"][1], split["pid"]["TORQUE"][1], rel_tol=0.01)
assert 0.97 < ratio["mpc"]["peak_jerk_mps3"] < 1.03 and 0.97 < ratio["mpc"]["clutch_energy_J"] < 1.03
assert 0.97 < ratio["mpc"]["vdv_mps175"] < 1.05

# %% [markdown]
# ## 4.3 What the MIMO MPC does differently
#
# With the engine torque as a second actuator over *both* phases, the fall of the output torque
# does not have to happen during the handover (`shift_control/trajectory.py`,
# `OutputTorquePath`):
#
# * **torque phase**: the oncoming clutch takes over in a shorter `handover_time` while the
#   engine is raised above the driver's torque (within its full-load torque), so that the output
#   torque follows a straight line instead of falling with the handover;
# * **speed phase**: with the oncoming clutch slipping, the output torque is the clutch's own
#   torque (the engine only changes the slip).  The clutch follows the rest of the line down to
#   the 4th-gear level; the engine torque, freed from the output, pulls the input speed down
#   along a *front-loaded* slip profile (`controllers.profiles.front_loaded`, exponent `p`): the
#   slip falls early, where the heat per unit torque is largest, and the profile is stretched
#   so that it crosses zero when the quintic would;
# * **one line**: the output torque falls linearly over the planned torque and speed phases,
#   from the 3rd-gear level to the 4th-gear level, reached when the slip crosses zero;
# * **reinstatement**: what is left of the engine's deviation is faded out with a cosine.
#
# The speed-phase part of the line starts again from the drive level of the oncoming clutch's
# *measured* capacity when the speed phase begins (`start_trajectory`), so the planned output
# torque can step there (visible in the figure of section 4.4).
#
# The actuator torques along the plan come from `ModelInversion`: the derived gearbox modes
# (`{Cl2, Cl3}` locked in the torque phase, `{Cl2}` locked in the speed phase) give the output
# accelerations as linear maps of the clutch, output and engine torques, and are inverted for
# the engine torque (torque phase, from the *measured* oncoming capacity) or for the clutch and
# engine torques (speed phase, a 2 x 2 solve), keeping the inertia of every gearbox member.
# The MPC then corrects both around this feedforward (`MIMO_MPC_TUNING`); the plan's
# `handover_time` and `exponent` were tuned together with the MPC's weights
# (`MIMO_TRAJECTORY`).

# %%
mimo = evaluated["mimo_mpc"]
path: OutputTorquePath = mimo["_controller"].trajectory
print("MIMO_TRAJECTORY:", MIMO_TRAJECTORY)
print("MIMO_MPC_TUNING:", {k: getattr(MIMO_MPC_TUNING, k) for k in (
    "Np", "Nc", "q", "q_output", "r_clutch", "r_engine", "r_du_clutch", "r_du_engine", "disturbance_noise")})
print(f"planned gearbox output torque: {path.P_old:.1f} N m before, {path.i_new * path.D_h:.1f} N m at the end "
      f"of the handover, {path.P_new:.1f} N m after the shift (ModelInversion, with the inertia torques)")
print(f"planned slip crossing zero {path.t_land - path.t_speed:.3f} s into the speed phase "
      f"(stretched profile {mimo['_controller'].law.pid.profile.duration:.3f} s, p = "
      f"{mimo['_controller'].law.pid.profile.exponent:g})")


def phase_values(m: dict, signal: str, name: str) -> np.ndarray:
    res = m["_run"].results
    ph = res.phase(name)
    return res[signal][(res.time >= ph.start) & (res.time <= ph.end)]


print(f"{'':17s}{'TORQUE [s]':>11s}{'max T_e TORQUE':>16s}{'min T_e SPEED':>15s}   [N m]")
for kind in ("pid", "mpc", "mimo_mpc", "pid_trajectory"):
    m = evaluated[kind]
    print(f"{kind:17s}{m['torque_phase_s']:11.2f}{phase_values(m, 'tau_engine', 'TORQUE').max():16.0f}"
          f"{phase_values(m, 'tau_engine', 'SPEED').min():15.0f}")

# %%
raised = phase_values(mimo, "tau_engine", "TORQUE").max()
assert T_in + 20 < raised <= full_load_limit(scenario) + 1  # the engine is raised in the handover, within full load
assert mimo["torque_phase_s"] < pid["torque_phase_s"]  # a shorter handover
assert split["mimo_mpc"]["TORQUE"][0] < split["pid"]["TORQUE"][0]  # the torque-phase jerk peak is gone
assert split["mimo_mpc"]["slip_time"] < 0.8 * split["pid"]["slip_time"]  # front-loaded slip: less slip-time
assert split["mimo_mpc"]["mean_torque"] > split["pid"]["mean_torque"]  # ... at a higher clutch torque
assert ratio["mimo_mpc"]["peak_jerk_mps3"] < 0.8 and ratio["mimo_mpc"]["vdv_mps175"] < 0.8
assert ratio["mimo_mpc"]["clutch_energy_J"] < 0.85
assert split["mimo_mpc"]["SPEED"][0] == max(split["mimo_mpc"][n][0] for n in phase_names)  # its peak: SPEED
assert split["mimo_mpc"]["TORQUE"][1] < split["pid"]["TORQUE"][1] and split["mimo_mpc"]["SPEED"][1] < split["pid"][
    "SPEED"][1]
assert abs(ratio["mimo_mpc"]["speed_phase_s"] - 1) < 0.1  # ... at the same speed-phase duration
print("MIMO MPC / PID:", {RATIOS[k]: round(v, 3) for k, v in ratio["mimo_mpc"].items()})

# %% [markdown]
# The MIMO MPC's peak jerk is no longer in the torque phase: with the fall of the output torque
# spread over the shift, its largest jerk is in the speed phase, below the PID's torque-phase
# peak.  That speed-phase jerk is higher than the PID's own speed-phase jerk (`pk SPD+RE` above
# 1): the output torque now falls there.  Both phases dissipate less heat: the handover is
# shorter, and in the speed phase the front-loaded profile lowers the slip-time integral by more
# than the clutch torque rises (its clutch carries *more* torque there, the output torque being
# still on its way down).
#
# ### How much is the plan, how much the MPC: the PID twin
#
# `PID (trajectory)` (`TrajectoryPIDLaw`) follows the same kind of plan: the oncoming clutch
# follows the planned output torque open loop, and the engine torque closes the loop on the slip
# with a PID (its correction of the clutch request divided by `|k_on|`: one newton metre less at
# the input through the clutch or through the engine decelerates the input alike).  Its gains and
# its plan (`TRAJECTORY_PID_TRAJECTORY`) were tuned together on the same cost and budget as the
# MIMO MPC's.  Two more runs separate the two parts further: the PID twin on the MIMO MPC's own
# plan (`trajectory=MIMO_TRAJECTORY`, not tuned for it), and the MIMO MPC without any plan
# (`trajectory=False`: the shared handover ramps, engine cut only, the speed-phase-only tuning
# `MIMO_SPEED_PHASE_TUNING`).

# %%
from shift_control.tunings import TRAJECTORY_PID_TRAJECTORY  # noqa: E402

print("TRAJECTORY_PID_TRAJECTORY:", TRAJECTORY_PID_TRAJECTORY)
extra = {
    "PID on MIMO plan": ex.evaluate("pid_trajectory", scenario, T_TARGET, trajectory=MIMO_TRAJECTORY),
    "MIMO MPC, no plan": ex.evaluate("mimo_mpc", scenario, T_TARGET, trajectory=False),
}
print(f"{'vs PID':17s}" + "".join(f"{h:>14s}" for h in RATIOS.values()) + f"{'cost':>8s}{'speed [s]':>11s}")
for kind, m in {"mimo_mpc": mimo, "pid_trajectory": evaluated["pid_trajectory"], **extra}.items():
    print(f"{kind:17s}" + "".join(f"{m[k] / pid[k]:14.2f}" for k in RATIOS)
          + f"{ex.shift_cost(m, T_TARGET):8.3f}{m['speed_phase_s']:11.2f}")

twin = evaluated["pid_trajectory"]
assert ratio["pid_trajectory"]["peak_jerk_mps3"] < 0.8 and ratio["pid_trajectory"]["vdv_mps175"] < 0.8
assert twin["clutch_energy_J"] > mimo["clutch_energy_J"]  # the MIMO MPC saves more heat than its PID twin
assert cost["mimo_mpc"] < cost["pid_trajectory"] < cost["pid"]
assert extra["MIMO MPC, no plan"]["peak_jerk_mps3"] > 0.97 * pid["peak_jerk_mps3"]  # no plan: the torque-phase peak
assert extra["PID on MIMO plan"]["speed_phase_s"] < mimo["speed_phase_s"]
assert abs(extra["PID on MIMO plan"]["peak_jerk_mps3"] / mimo["peak_jerk_mps3"] - 1) < 0.1  # the plan's comfort
assert extra["MIMO MPC, no plan"]["clutch_energy_J"] > mimo["clutch_energy_J"]

# %% [markdown]
# Reading the rows:
#
# * The comfort gain (peak jerk, VDV) belongs to the plan: the PID twin on its own plan reaches
#   about the MIMO MPC's ratios, and the MIMO MPC without the plan is back at the torque-phase
#   peak of the classic handover and saves only a few per cent of the heat.
# * The tuned twin chose a slower handover and a milder profile than the MPC's, and saves less
#   heat (with a somewhat shorter speed phase than the PID's, which flatters its energy).  Put on
#   the MPC's plan, the PID twin reaches the MPC's peak jerk and dissipates about as little, but
#   its speed phase comes out about 10 % shorter than the target.  (Its own tuning was searched
#   before the speed phase started from the torque the gearbox carries, `handover_drive`, and
#   only re-stored since: on the 0.4 s shift the MIMO plan now costs it less than its own.)
#   What the MPC adds is following the plan *at* the target duration: the energy saving without
#   giving up the speed-phase duration.
#
# ## 4.4 Figures
#
# `bondshift.compare.compare(scenario, names, out_dir)` is the path of the `bondshift compare`
# command: it builds the controllers by name (`bondshift.compare.CONTROLLERS`; `pid`, `mpc`,
# `mimo_mpc` are the head-to-head controllers above at a 0.4 s target), simulates them, adds the
# speed-phase target each closed loop tracked to its results, and writes one shift diagram per
# controller, the overlay (`bondshift.plots.save_shift_figures`), `metrics.csv` and
# `metrics.json` into `out_dir`, here a fresh temporary directory.

# %%
print("compare controllers:", list(COMPARE_CONTROLLERS))
out_dir = Path(tempfile.mkdtemp(prefix="bondshift-nb04-"))
t0 = time.perf_counter()
comparison = compare(scenario, ["ramp", "pid", "mpc", "mimo_mpc"], out_dir)
print(f"compare: 4 shifts and {len(comparison.files)} files in {time.perf_counter() - t0:.1f} s")
for path_ in comparison.files:
    print(f"  {path_.name:28s} {path_.stat().st_size / 1024:6.0f} kB")
print(comparison.table())

same = {"pid": "pid", "mpc": "mpc", "mimo_mpc": "mimo_mpc", "ramp": "ramp"}
for name, kind in same.items():  # the same controllers as the head to head above
    for k in ("peak_jerk_mps3", "clutch_energy_J", "speed_phase_s"):
        assert math.isclose(comparison.runs[name].metrics[k], evaluated[kind][k], rel_tol=1e-9), (name, k)
assert {p.suffix for p in comparison.files} == {".png", ".svg", ".json", ".csv"}

# %% [markdown]
# The overlay of the closed loops (`bondshift.plots.overlay`; the ramp's jerk would set the jerk
# axis, its own diagram is among the files): phases per controller on top, then speeds with each
# controller's target as a translucent band (the MIMO MPC's front-loaded profile against the
# quintic of PID and MPC), clutch torques (the controller's command dotted, the actuator's
# capacity dashed, the transmitted torque solid), engine torque with the full-load line, and
# output torque, vehicle acceleration and the filtered jerk.

# %%
closed = {n: comparison.runs[n].results for n in ("pid", "mpc", "mimo_mpc")}
target = TARGET_SIGNAL.format(oncoming)
shift_signals = ShiftSignals.for_elements(oncoming, offgoing, target_speed=target)
signals = {n: shift_signals.available(res) for n, res in closed.items()}
assert all(target in res for res in closed.values())
fig = overlay(closed, signals, title="3 -> 4 power-on upshift: PID, MPC and MIMO MPC")
overlay_files = save_figure(fig, out_dir / "closed_loop_overlay")
show(fig)
assert all(p.stat().st_size > 1000 for p in overlay_files)

# %% [markdown]
# Engine torque, oncoming clutch torque and gearbox output torque (half-shaft torque over the
# final drive) of the PID and the MIMO MPC.  The MIMO MPC's phases are shaded, the PID's phase
# ends are the dotted lines.  The dashed black line is the MIMO MPC's planned output torque as
# its run used it: the handover to the end of the torque phase, then the line (restarted at the
# measured clutch capacity) down to the 4th-gear level at the planned zero crossing of the slip.
# Thin grey lines: the driver's torque and (dash-dot) the full-load torque.

# %%
def planned_output(path: OutputTorquePath, t: np.ndarray) -> np.ndarray:
    """The planned gearbox output torque [N m] of a run's trajectory at times ``t``."""
    out = np.full(t.shape, path.P_old)
    tq = (t >= path.t_torque) & (t < path.t_speed)
    out[tq] = [path.torque_phase_output(x) for x in t[tq]]
    sp = t >= path.t_speed
    out[sp] = path.i_new * path.drive(t[sp])
    return out


pair = {"pid": evaluated["pid"], "mimo_mpc": mimo}
colours = {"pid": CONTROLLER_COLOURS[0], "mimo_mpc": CONTROLLER_COLOURS[2]}
fig = Figure(figsize=(8, 7.5), layout="constrained")
axes = fig.subplots(3, 1, sharex=True)
for i, ph in enumerate(mimo["_run"].results.phases):
    for ax in axes:
        ax.axvspan(ph.start, ph.end, facecolor=PHASE_COLOURS[i % 2], edgecolor="none", zorder=0)
    axes[0].text(0.5 * (ph.start + ph.end), 1.02, ph.name, transform=axes[0].get_xaxis_transform(),
                 ha="center", va="bottom", fontsize=8)
for ph in pid["_run"].results.phases:
    for ax in axes:
        ax.axvline(ph.end, color=colours["pid"], linestyle=":", linewidth=0.9)
for kind, m in pair.items():
    res = m["_run"].results
    axes[0].plot(res.time, res["tau_engine"], color=colours[kind], label=kind)
    axes[1].plot(res.time, res[f"tau_{oncoming}"], color=colours[kind], label=f"{kind}: transmitted")
    axes[1].plot(res.time, res[f"cap_{oncoming}"], color=colours[kind], linestyle="--", linewidth=0.8,
                 label=f"{kind}: capacity")
    axes[2].plot(res.time, res["tau_shaft"] / fd, color=colours[kind], label=kind)
t = mimo["_run"].results.time
axes[2].plot(t, planned_output(path, t), color="k", linestyle="--", linewidth=1.0, label="MIMO MPC: planned")
axes[0].axhline(T_in, color="0.4", linewidth=0.7)
axes[0].axhline(full_load_limit(scenario), color="0.4", linewidth=0.7, linestyle="-.")
axes[0].set_ylabel("engine torque [N m]")
axes[1].set_ylabel(f"{oncoming} torque [N m]")
axes[2].set_ylabel("gearbox output torque [N m]")
axes[2].set_xlabel("time [s]")
axes[2].set_xlim(0.05, max(ph.end for ph in pid["_run"].results.phases) + 0.1)
for ax in axes:
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
torque_files = save_figure(fig, out_dir / "pid_vs_mimo_torques")
show(fig)
print(*torque_files, sep="\n")

# %% [markdown]
# ## 4.5 The thesis' MPC settings
#
# `bondshift.experiments.thesis_reproduction` runs the thesis' MPC (`thesis_tuning`: `Np` 10,
# `Nc` 3 with MATLAB's blocking, unscaled weights `q` on the input speed and `r` on the clutch
# request towards zero, no clutch feedforward: the MV is the whole request) with the weights
# `(q, r)` = (0.001, 0), (1, 0), (0.9, 0.1), once as the thesis has it and once around the
# clutch feedforward.  These runs use the full 3 s of the nominal scenario: two of them only end
# at the speed phase's timeout.

# %%
t0 = time.perf_counter()
thesis = ex.thesis_reproduction(scenario=nominal, duration=T_TARGET)
print(f"{len(thesis)} shifts in {time.perf_counter() - t0:.1f} s")
print(f"{'q':>6s}{'r':>5s}{'ff':>5s}{'speed [s]':>11s}{'jerk pk':>9s}{'E_cl [J]':>10s}{'track rms':>11s}"
      f"{'viol':>6s}{'timeouts':>10s}")
for r in thesis:
    print(f"{r['q']:6g}{r['r']:5g}{'yes' if r['feedforward'] else 'no':>5s}{r['speed_phase_s']:11.2f}"
          f"{r['peak_jerk_mps3']:9.2f}{r['clutch_energy_J']:10.0f}{r['speed_tracking_rms_rads']:11.2f}"
          f"{r['constraint_violations']:6d}{r['phase_timeouts']:10d}")
print(f"speed-phase timeout: {phases.speed_timeout} s; tuned PID at the same target: peak jerk "
      f"{pid['peak_jerk_mps3']:.2f} m/s^3, {pid['clutch_energy_J']:.0f} J")

by_weights = {(r["q"], r["r"], r["feedforward"]): r for r in thesis}
timed_out = {k for k, r in by_weights.items() if r["phase_timeouts"]}
assert timed_out == {(0.001, 0.0, True), (0.9, 0.1, False)}, timed_out
assert by_weights[(0.001, 0.0, False)]["peak_jerk_mps3"] > 2 * pid["peak_jerk_mps3"]
assert by_weights[(0.001, 0.0, False)]["speed_phase_s"] < T_TARGET
assert by_weights[(0.9, 0.1, False)]["constraint_violations"] > 0
for key in ((1.0, 0.0, False), (1.0, 0.0, True), (0.9, 0.1, True)):  # these work like the tuned controllers
    assert math.isclose(by_weights[key]["peak_jerk_mps3"], pid["peak_jerk_mps3"], rel_tol=0.02), key

# %% [markdown]
# What the rows show:
#
# * **q 0.001, r 0**: the speed weight is tiny against the move suppression, so the MPC hardly
#   follows the profile; the speed phase ends early with a hard lock-up (a peak jerk several
#   times the tuned controllers').  Around the feedforward the same weights cannot close the last
#   rad/s of slip and the speed phase runs into its timeout.
# * **q 1, r 0**: works, with the torque-phase peak of the tuned controllers, with or without the
#   feedforward: the thesis' horizons are not the problem once the actuator is in the model.
# * **q 0.9, r 0.1**: the weight on the MV's *level* pulls the clutch request towards zero, while
#   the clutch must carry a large static torque in the speed phase.  The input speed flares
#   above its value at the start of the speed phase (the constraint violations are those flare
#   samples), the request settles where the pull to zero balances the speed error (a steady
#   offset), the slip stops falling and the speed phase times out; after the timeout the clutch is
#   clamped and locks.  Around the feedforward the same `r` only penalises
#   the correction and the controller works.
#
# The measured head to head at 0.3, 0.4 and 0.5 s, the tuning record and robustness to other
# friction laws, friction and actuator-lag errors are in `docs/experiments.md`.  Its first
# head-to-head tables were measured before the MIMO MPC had its planned trajectory: their MIMO
# MPC rows are the `trajectory=False` controller of section 4.3; `python -m bondshift.experiments`
# reprints them with the present controllers.
