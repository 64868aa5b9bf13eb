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
# The thesis' case: a power-on upshift from 3rd to 4th gear.  `Cl3` is released (offgoing),
# `Cl1` applied (oncoming), `Cl2` stays locked.  The shift runs the phases preparation,
# torque handover, speed (inertia) phase and reinstatement; in the speed phase the input
# shaft must come down from 3rd-gear speed to 4th-gear speed.
#
# The plant is the whole powertrain (engine map, converter with lock-up, the derived gearbox,
# half shafts, vehicle, road load) simulated by the hybrid simulator with Coulomb friction
# and event-located stick-slip in every shift element, and hydraulic actuators on the
# oncoming and offgoing clutches.
#
# Controllers compared:
#
# * `ramp`: the open-loop baseline (torque ramps);
# * `pid`: the tuned PID shift controller (speed-phase tracking of a minimum-jerk profile,
#   anti-windup);
# * `mpc`: only if `controllers.shift_control` can be imported (and provides `make`, through
#   which `bondshift.compare` builds it).  The MPC shift controllers are being added in a
#   separate change (issue 6); until they land this notebook compares ramp and PID only, and
#   says so when it runs.
#
# The simulations are short (1.5 s, enough for the whole shift) to keep the notebook quick.

# %%
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display needed; figures are saved to files
import matplotlib.pyplot as plt

from bondshift.compare import compare
from bondshift.plots import ShiftSignals, overlay, save_figure, shift_diagram
from bondshift.scenarios import ShiftScenario
from gearbox_models.shift_table import shift_elements_of_shift

# %%
controllers = ["ramp", "pid"]
try:
    from controllers import shift_control  # the MPC controllers (issue 6)
except ImportError as exc:
    print(f"MPC not compared: controllers.shift_control is not available yet ({exc})")
else:
    # bondshift.compare builds the "mpc" controller through shift_control.make(kind, scenario, pedal)
    if callable(getattr(shift_control, "make", None)):
        controllers.append("mpc")
    else:
        print("MPC not compared: controllers.shift_control has no make() yet")
print("controllers:", controllers)

# %% [markdown]
# ## 4.1 The scenario and the run

# %%
scenario = ShiftScenario(duration=1.5)  # 3 -> 4 at 2500 rpm, 250 N m, level road
print({k: getattr(scenario, k) for k in ("from_gear", "to_gear", "engine_speed_rpm", "engine_torque", "grade",
                                         "duration", "dt", "friction", "hydraulic")})
offgoing, oncoming, staying = shift_elements_of_shift(scenario.from_gear, scenario.to_gear)
print(f"offgoing {offgoing}, oncoming {oncoming}, staying {sorted(staying)}")
assert (offgoing, oncoming, staying) == ("Cl3", "Cl1", frozenset({"Cl2"}))

t0 = time.perf_counter()
comparison = compare(scenario, controllers, out_dir=None)  # out_dir=None: no files written
print(f"simulated {len(controllers)} controllers in {time.perf_counter() - t0:.1f} s (incl. plant set-up)")

# %% [markdown]
# ## 4.2 Metrics
#
# Shift time (torque + speed phase), jerk (peak, RMS, vibration dose value), energy
# dissipated in the clutches, the dip of the output torque during the handover, and
# constraint violations / solver failures.

# %%
print(comparison.table())

# %%
metrics = {name: run.metrics for name, run in comparison.runs.items()}
for name in ("ramp", "pid"):  # the facts checked here are those of the two finished controllers
    m = metrics[name]
    assert m["shift_time_s"] is not None and 0 < m["shift_time_s"] < scenario.duration, name  # the shift completes
    assert m["constraint_violations"] == 0, name
    assert m["clutch_energy_J"] > 0, name
# closed-loop speed control makes the shift much smoother than the open-loop ramps
assert metrics["pid"]["peak_jerk_mps3"] < metrics["ramp"]["peak_jerk_mps3"]
assert metrics["pid"]["output_torque_dip_pct"] < metrics["ramp"]["output_torque_dip_pct"]
print("energy by element [J]:", {n: {k: round(v) for k, v in m.get("clutch_energy_by_element_J", {}).items()}
                                 for n, m in metrics.items()})

# %% [markdown]
# The PID trades a little shift time and clutch energy for a much lower jerk and a smaller
# output-torque dip; the ramps are fast but abrupt.
#
# When the MPC controllers are available their column appears in the table and their run in
# the figures below, but no fact about them is asserted here yet: their tuning is part of the
# change that adds them.

# %% [markdown]
# ## 4.3 Figures
#
# `ShiftSignals.for_elements(oncoming, offgoing)` names the signals of each role in the tidy
# shift results; `shift_diagram` draws one run, `overlay` all of them (phases strip on top,
# one colour per controller).  Figures go to a fresh temporary directory here (under
# `$TMPDIR`); `compare(..., out_dir="bondshift-out")` would write them, with the metrics as
# CSV and schema-validated JSON, in one call.

# %%
signals = ShiftSignals.for_elements(oncoming, offgoing)
results = {name: run.results for name, run in comparison.runs.items()}
out_dir = Path(tempfile.mkdtemp(prefix="bondshift-nb04-"))

fig = overlay(results, signals)
overlay_files = save_figure(fig, out_dir / "shift_34_overlay")
plt.close(fig)
fig = shift_diagram(results["pid"], signals=signals, title="3 -> 4 power-on upshift - pid")
diagram_files = save_figure(fig, out_dir / "shift_34_pid")
plt.close(fig)

for path in (*overlay_files, *diagram_files):
    print(path, f"{path.stat().st_size / 1024:.0f} kB")
    assert path.exists() and path.stat().st_size > 1000
assert [p.suffix for p in overlay_files] == [".png", ".svg"]

# %% [markdown]
# In Jupyter, show the overlay inline with `IPython.display.Image(overlay_files[0])`.
