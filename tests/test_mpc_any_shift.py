"""The MPCs' prediction model and inversion derived for any power-on upshift of any gearbox (issue 13, item 1).

No per-shift code: the speed-phase mode (staying elements locked) and the torque-phase mode (the old
gear) come from the gearbox's table; the tunings are the 3 -> 4 ones.  Measured (2500 rpm, 200 N m):
the MIMO MPC completes these shifts with less clutch heat than the PID and no constraint violation.
"""

import pytest

from bondshift.compare import compare
from bondshift.scenarios import ShiftScenario
from shift_control.prediction import SpeedPhaseShift, model_disturbances, speed_phase_model


# 1 -> 2 and 5 -> 6 timed out before the oncoming capacity was taken with the sign of its slip (negative in both)
@pytest.mark.parametrize(("gearbox", "a", "b"), [("seven-speed", "2", "3"), ("zf-8hp70", "4", "5"),
                                                  ("seven-speed", "1", "2"), ("seven-speed", "5", "6")])
def test_mimo_mpc_on_another_upshift(gearbox, a, b):
    scenario = ShiftScenario(from_gear=a, to_gear=b, engine_speed_rpm=2500.0, engine_torque=200.0, gearbox=gearbox)
    runs = compare(scenario, ["pid", "mimo_mpc"], None).runs
    pid, mimo = runs["pid"].metrics, runs["mimo_mpc"].metrics
    assert pid["completed"] and mimo["completed"]
    assert mimo["constraint_violations"] == 0 and mimo["solver_failures"] == 0
    assert mimo["clutch_energy_J"] < pid["clutch_energy_J"]


def test_the_prediction_model_follows_the_shift():
    from dataclasses import replace

    from gearbox_models.gearboxes import load_gearbox
    from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN

    params = replace(DEFAULT_POWERTRAIN, gearbox=load_gearbox("zf-8hp70"))
    shift = SpeedPhaseShift(("B", "E"), "C", "D")  # 3 -> 4 of the 8HP
    m = speed_phase_model(params, 0.01, True, shift=shift)
    assert m.mv_names == ("dtau_D", "dtau_in")
    assert m.md_names == (*model_disturbances(shift), "ff(tau_D)") == ("tau_C", "tau_in", "tau_out", "ff(tau_D)")
    assert m.state_names == ("w_C2", "w_C4")  # input and output member: the 2-DOF speed phase
    assert m.B[0, 0] < 0 < m.B[0, 1]  # the oncoming clutch decelerates the input, the engine accelerates it


# the fastest case of each type (issue 13 item 1): the registry builds mimo_mpc with its shipped tuning of the type
@pytest.mark.parametrize(("a", "b", "point"), [("3", "4", (2500.0, 250.0)), ("4", "3", (1500.0, None)),
                                               ("5", "4", (2000.0, 200.0)), ("6", "7", (2500.0, None))])
def test_mimo_mpc_builds_and_completes_a_shift_of_each_type(a, b, point):
    from bondshift.experiments import evaluate
    from bondshift.results import Point, scenario_of

    scenario = scenario_of(a, b, Point(*point))
    m = evaluate("mimo_mpc", scenario, 0.4)
    assert m["oncoming_locked"] and m["offgoing_released"], scenario.shift_type
    assert m["constraint_violations"] == 0 and m["solver_failures"] == 0 and m["phase_timeouts"] == 0


def test_an_unsupported_controller_and_shift_type_is_still_one_line():
    from bondshift.compare import make_controller
    from shift_control.registry import UnsupportedShiftError

    scenario = ShiftScenario.coasting("3", "2", 1500.0)
    with pytest.raises(UnsupportedShiftError) as e:
        make_controller("pid_trajectory", scenario, 0.0)
    assert str(e.value) == ("pid_trajectory does not run the 3->2 PFDS (power-off downshift); it runs POUS (power-on "
                            "upshifts); for PFDS use ramp or pid or mpc or mimo_mpc")
