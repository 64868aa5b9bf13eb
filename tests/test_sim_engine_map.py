"""Operating points over the whole engine map run with every closed-loop family: kinks of the input tables.

The full-load table is piecewise linear with breakpoints at 1000, 1500, 4500 and 6000 rpm.  A
3 -> 4 upshift that starts at a breakpoint crosses it again in the speed phase, when the
engine's energy accumulator is near zero (its speed is back near the start): the step across
the kink is only second-order accurate and 1024 uniform steps per sample did not meet the
tolerance ("plant integration did not meet its tolerance", issue 17 item 8).  The plant now
halves such an interval until the short steps next to the kink meet it.
"""

import numpy as np
import pytest

from bondshift.compare import make_controller
from bondshift.scenarios import (
    ShiftScenario,
    build_plant,
    energy_report,
    final_locked,
    initial_state,
    run_shift,
)

SPEEDS_RPM = (1500.0, 3000.0, 4500.0, 6000.0)  # three of the four breakpoints and one point between
LOADS = (0.8, 1.0)  # of the full-load torque at that speed


def _full_load(speed_rpm: float) -> float:
    base = ShiftScenario(engine_speed_rpm=speed_rpm, engine_torque=1.0)
    return float(np.interp(speed_rpm, base.params.full_load_speeds_rpm, base.params.full_load_torques))


@pytest.mark.parametrize("controller", ["ramp", "pid"])
@pytest.mark.parametrize("load", LOADS)
@pytest.mark.parametrize("speed_rpm", SPEEDS_RPM)
def test_shift_runs_and_closes_its_energy_over_the_engine_map(speed_rpm, load, controller):
    scenario = ShiftScenario(engine_speed_rpm=speed_rpm, engine_torque=load * _full_load(speed_rpm), duration=1.5)
    plant = build_plant(scenario.friction, scenario.params, scenario.friction_scale)
    _, pedal = initial_state(plant, scenario)
    run = run_shift(scenario, make_controller(controller, scenario, pedal), name=controller)
    assert "gearbox.Cl1" in final_locked(run), "the oncoming clutch must lock"
    report = energy_report(run.raw, plant)
    assert abs(report["residual_J"]) <= 1e-6 * run.raw.energy_initial_stored
    assert run.metrics["shift_time_s"] > 0


def test_the_breakpoint_case_of_the_issue_meets_the_tolerance():
    """3 -> 4 at 6000 rpm / 280 N m (the last breakpoint at full load) with the ramp: failed before."""
    scenario = ShiftScenario(engine_speed_rpm=6000.0, engine_torque=280.0, duration=1.5)
    run = run_shift(scenario)
    w = run.results["w_engine_rpm"]
    assert w.min() < 6000.0 < w.max(), "the engine crosses the breakpoint during the shift"
    assert "gearbox.Cl1" in final_locked(run)
