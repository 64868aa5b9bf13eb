"""The SISO MPC (``mpc``) on every shift type (issue 13 item 1).

Its only MV is the acting element (the oncoming one in a TSS shift, the offgoing one in an STS shift).
Outside a power-on upshift the law predicts with the car lumped on the gearbox output
(:func:`shift_control.prediction.vehicle_output_inertia`): with the gearbox alone the acting element's
torque moved the light output member, and its effect on the input speed had the sign opposite to the
car's in the PFDS and the PFUS (the 2 -> 1 PFDS ran into its timeout, the PFUS sped through).  A PFDS
gets the engine blip as a planned feedforward.  The closed-loop checks run the tuning shifts of
``mpc-pods``, ``mpc-pfus`` and ``mpc-pfds`` at their first point (about 3 s for the four).
"""

from __future__ import annotations

import numpy as np
import pytest
from plans import case_plan

from shift_control.phases import ShiftType

CASES = [(ShiftType.PODS, "2", "1"), (ShiftType.PODS, "5", "4"), (ShiftType.PFUS, "4", "5"),
         (ShiftType.PFDS, "2", "1"), (ShiftType.PFDS, "5", "4"), (ShiftType.POUS, "3", "4")]


def _plan(shift_type: ShiftType, a: str, b: str):
    return case_plan(a, b, shift_type)


@pytest.mark.parametrize("shift_type, a, b", CASES)
def test_with_the_car_on_the_output_the_acting_element_moves_the_input_as_in_the_car(shift_type, a, b):
    from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN
    from shift_control.prediction import SpeedPhaseShift, speed_phase_model, vehicle_output_inertia

    plan = _plan(shift_type, a, b)
    shift = SpeedPhaseShift.of(plan)
    J_v = vehicle_output_inertia(DEFAULT_POWERTRAIN)
    assert J_v == pytest.approx((1700.0 * 0.32**2 + 4.0) / 3.2**2)
    # the input's speed change: up in a downshift; a TSS acting element drives it, an STS one holds it back
    expected = (1.0 if not plan.is_upshift else -1.0) * (1.0 if plan.torque_first else -1.0)
    m = speed_phase_model(None, 0.01, False, None, shift, J_v)
    w_in, w_out = np.asarray(m.C) @ np.asarray(m.B)[:, 0]
    assert np.sign(w_in) == expected
    alone = speed_phase_model(None, 0.01, False, None, shift)
    w_in_alone, w_out_alone = np.asarray(alone.C) @ np.asarray(alone.B)[:, 0]
    assert abs(w_out) < 0.05 * abs(w_out_alone)  # the car holds the output the gearbox alone let move
    if shift_type in (ShiftType.PFDS, ShiftType.PFUS):  # what failed: the gearbox alone has the wrong sign
        assert np.sign(w_in_alone) == -expected


def test_a_bad_output_inertia_is_a_typed_error_naming_it():
    from shift_control.errors import ShiftControlError
    from shift_control.prediction import speed_phase_model

    with pytest.raises(ShiftControlError, match=r"^output_inertia \[kg m\^2\].*must be non-negative, found -1\.0"):
        speed_phase_model(None, 0.01, False, None, None, -1.0)


def test_a_landing_exponent_between_0_and_2_is_a_typed_error():
    from shift_control.errors import ShiftControlError
    from shift_control.mpc_tuning import MPCTuning

    with pytest.raises(ShiftControlError, match=r"landing_exponent must be 0 \(the quintic\) or >= 2 .*found 1\.5"):
        MPCTuning(landing_exponent=1.5)
    assert MPCTuning(landing_exponent=2.0).landing_exponent == 2.0 and MPCTuning().landing_exponent == 0.0


def _run(shift_type: ShiftType, a: str, b: str, controller: str = "mpc"):
    from bondshift.experiments import evaluate
    from bondshift.results import POINTS, scenario_of

    scenario = scenario_of(a, b, POINTS[shift_type][0])
    return scenario, evaluate(controller, scenario, 0.4)


@pytest.mark.parametrize("shift_type, a, b", [(ShiftType.PODS, "2", "1"), (ShiftType.PFUS, "4", "5"),
                                              (ShiftType.PFDS, "2", "1")])
def test_the_siso_mpc_completes_each_type_clean_on_its_own_tuning(shift_type, a, b):
    from shift_control.tunings import default_tuning

    assert default_tuning("mpc", shift_type).key == f"mpc-{shift_type.value.lower()}"
    _, m = _run(shift_type, a, b)
    assert m["oncoming_locked"] and m["offgoing_released"], m["failure_reason"]
    assert m["constraint_violations"] == 0 and m["solver_failures"] == 0 and m["phase_timeouts"] == 0
    assert np.isfinite(m["peak_jerk_mps3"]) and np.isfinite(m["clutch_energy_J"])
    # within 25 % of the feasible profile's duration it tracks (a PFUS runs for seconds, a kick-down for 0.9 s)
    assert m["speed_phase_s"] == pytest.approx(m["cost_target_s"], rel=0.25)


def test_the_siso_mpc_blips_the_engine_in_a_power_off_downshift():
    scenario, m = _run(ShiftType.PFDS, "2", "1")
    res = m["_run"].results
    speed = next(p for p in res.phases if p.name == "SPEED")
    in_speed = (res.time >= speed.start) & (res.time <= speed.end)
    engine = np.asarray(res["tau_engine"])[in_speed]
    coast = scenario.engine_torque
    assert coast < 0  # coasting: the fuel is cut, the engine drags
    assert engine.max() > coast + 100.0  # the planned blip (J G |s_r'| within full load), not the drag
    law = m["_controller"].law
    assert law.mimo is False and law.name == "MPC"
    # it lands on the synchronisation band at the feasible duration (mpc-pfds' landing exponent), not at 0.82 of it
    from shift_control.tunings import tuning

    stored = tuning("mpc", "pfds").values["landing_exponent"]
    assert stored > 2.0 and law.landing_exponent == pytest.approx(stored) and law.speed_phase_duration is not None
    assert m["speed_phase_s"] == pytest.approx(law.speed_phase_duration, abs=0.03)
