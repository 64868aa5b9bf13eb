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
# # 5. Drive cycle (placeholder)
#
# **The drive-cycle simulation is not built yet**, so this notebook has no cycle results.
# It will show, once the cycle runner exists (the CLI's `cycle` command, an open issue):
#
# * a pedal profile driven through the whole powertrain, like the thesis' test, which
#   produced power-on upshifts, power-on downshifts and power-off downshifts;
# * the shift strategy choosing gears from pedal and vehicle speed, and each shift run by the
#   chosen controller (ramp, PID, MPC) through its phases;
# * per-shift metrics along the cycle (shift time, jerk, clutch energy) and a cycle
#   overview figure, compared between controllers.
#
# What exists today, and is shown below, is the piece the cycle starts from: the **shift
# schedule** of `controllers.strategy.default_schedule()`.  It is built from the derived gear
# ratios (notebook 3): shift up when the engine reaches 1500 rpm at zero pedal rising to
# 5500 rpm at full pedal (never to below 1200 rpm after the upshift); shift down when the
# engine falls to 1000 rpm at zero pedal, 3000 rpm at full pedal (kick-down), with at least
# 15 % hysteresis in output speed.

# %%
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from controllers.strategy import default_schedule, vehicle_speed_from_output

schedule = default_schedule()  # derives the seven forward gears once (a few seconds)
print("gears:", schedule.gears)
print("pedal breakpoints:", schedule.upshift[0].pedal)

# %% [markdown]
# ## 5.1 The schedule as a table
#
# Vehicle speed [km/h] at which each shift happens, per pedal position (the lines are
# output-shaft speeds; the default driveline, final drive 3.2 and wheel radius 0.32 m,
# converts them).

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
# The gear selection is a look-up, at most one step from the present gear:

# %%
from controllers.strategy import output_speed_from_vehicle  # noqa: E402

w_60 = output_speed_from_vehicle(60 / 3.6)
for gear, pedal in (("3", 0.2), ("3", 0.9), ("6", 0.0), ("6", 1.0)):
    print(f"in gear {gear} at 60 km/h, pedal {pedal}: select gear {schedule.select_gear(gear, pedal, w_60)}")
assert schedule.select_gear("3", 0.2, w_60) == "4"   # light pedal: shift up
assert schedule.select_gear("3", 0.9, w_60) == "3"   # heavy pedal: hold the gear
assert schedule.select_gear("6", 1.0, w_60) == "5"   # kick-down

# %% [markdown]
# ## 5.2 The schedule as a plot
#
# Solid: upshift lines, dashed: downshift lines, one colour per gear pair.  Saved to a
# temporary directory (under `$TMPDIR`).

# %%
fine = np.linspace(0.0, 1.0, 101)
fig, ax = plt.subplots(figsize=(7, 4.5))
for i in range(len(schedule.upshift)):
    lo, hi = schedule.gears[i], schedule.gears[i + 1]
    (up,) = ax.plot([kmh(schedule.upshift[i](p)) for p in fine], fine, label=f"{lo}->{hi} / {hi}->{lo}")
    ax.plot([kmh(schedule.downshift[i](p)) for p in fine], fine, linestyle="--", color=up.get_color())
ax.set_xlabel("vehicle speed [km/h]")
ax.set_ylabel("pedal [-]")
ax.set_title("default shift schedule (solid: upshift, dashed: downshift)")
ax.grid(True, alpha=0.3)
ax.legend(fontsize=8, loc="lower right")
out = Path(tempfile.mkdtemp(prefix="bondshift-nb05-")) / "shift_schedule.png"
fig.savefig(out, dpi=100)
plt.close(fig)
print(out, f"{out.stat().st_size / 1024:.0f} kB")
assert out.stat().st_size > 1000
