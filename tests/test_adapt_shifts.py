"""Issue 14 on every shift: the estimator and adaptation of each shift type, ``adapt --type``, a real pedal change."""

import json
from dataclasses import replace

import pytest

from bondshift.adapt import AdaptError, estimator_model, run_sequence, shift_scenario
from bondshift.cli import main
from bondshift.experiments import plan_for
from shift_control.adaptation import AdaptationState
from shift_control.phases import ShiftType, manipulated_clutch

# one shift of each type at its experiment-6 operating point
TYPE_CASES = (("4-5", "PFUS"), ("4-3", "PODS"), ("3-2", "PFDS"))


@pytest.mark.parametrize("shift, kind", TYPE_CASES)
def test_the_acting_clutch_friction_is_estimated_in_every_type(shift, kind):
    sc = shift_scenario(shift, kind)
    assert sc.shift_type is ShiftType(kind)
    plan = plan_for(sc)
    model = estimator_model(sc, plan)
    # the model's acting clutch is the one the speed phase is controlled with, from the plan alone
    assert model.acting_oncoming == (manipulated_clutch(plan.shift_type, plan.oncoming, plan.offgoing)
                                     == plan.oncoming)
    r = run_sequence("mimo_mpc", {"friction": 0.8}, 1, adapt=False, scenario=sc, keep_runs=True,
                     nominal={"unused": 1})
    est = r["shifts"][0]["_estimator"]
    assert r["shifts"][0]["completed"]
    assert est.rows[1] >= 5  # speed-phase rows of the acting clutch
    # the pack is 20 % weak, the prior said 1.0: the estimate is within two of its standard deviations (at least
    # 0.05) of the truth and closer to it than the prior was by a quarter at least
    err = abs(est.mu - 0.8)
    assert err < max(0.05, 2 * est.std[1]) and err < 0.15
    assert est.beta == pytest.approx(1.0, abs=0.05)  # the engine torque signal is right


def test_a_power_on_downshift_learns_its_own_cell():
    sc = shift_scenario("4-3", "PODS")
    state = AdaptationState(gearbox="seven-speed")
    r = run_sequence("mimo_mpc", {"friction": 0.8, "speed_noise": 2.0}, 3, scenario=sc, state=state)
    keys = {x["cell_key"] for x in r["shifts"]}
    assert keys == {"4-3/PODS@225Nm@2250rpm"}
    assert all(x["completed"] and x["update"]["accepted"] for x in r["shifts"])
    cell = state.cell(keys.pop())
    assert cell.shifts == 3 and cell.friction_gain == pytest.approx(0.8, abs=0.04)
    assert r["nominal"]["completed"] and r["type"] == "PODS"


def test_adapt_command_runs_a_power_off_downshift_with_its_state(tmp_path, capsys):
    state = tmp_path / "state.json"
    code = main(["adapt", "--shift", "5-4", "--type", "PFDS", "-c", "mimo_mpc", "--vary", "friction=0.8",
                 "--shifts", "2", "--state", str(state), "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["type"] == "PFDS" and doc["shift"] == "5-4" and doc["engine_torque"] < 0
    assert all(s["completed"] and s["constraint_violations"] == 0 for s in doc["shifts"])
    cells = json.loads(state.read_text())["cells"]
    assert list(cells) == ["5-4/PFDS@-25Nm@1750rpm"]


def test_the_pedal_gives_the_type_as_compare_does():
    assert shift_scenario("5-4").shift_type is ShiftType.PODS  # power-on by default
    assert shift_scenario("5-4", pedal=0.0).shift_type is ShiftType.PFDS
    assert shift_scenario("4-5", speed=3000.0, pedal=0.0).shift_type is ShiftType.PFUS
    assert shift_scenario("3-4", torque=180.0).engine_torque == 180.0


@pytest.mark.parametrize("args, words", [
    (["--shift", "5-4", "--type", "POUS"], ("POUS", "downshift", "PODS, PFDS")),
    (["--shift", "5-4", "--type", "PODS", "--pedal", "0"], ("PODS", "PFDS", "--pedal 0")),
    (["--shift", "5-4", "--pedal", "0", "--torque", "100"], ("--pedal", "--torque")),
    (["--shift", "5-4", "--pedal", "1.5"], ("--pedal", "0..1")),
    (["--shift", "5-4", "--type", "XYZ"], ("--type", "POUS, PODS, PFUS, PFDS")),
    (["--shift", "5-4", "--pedal", "0", "-c", "pid_trajectory"], ("pid_trajectory", "mimo_mpc, mpc and pid")),
])
def test_bad_shift_or_type_is_one_line(args, words, capsys):
    assert main(["adapt", *args, "--shifts", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "AdaptError" in err
    for w in words:
        assert w in err


def test_a_pedal_change_inside_a_shift_teaches_nothing():
    sc = shift_scenario("3-4")
    var = {"friction": 0.8, "speed_noise": 2.0}
    tip_in = {3: (0.25, 1.0)}  # 0.25 s after the shift starts (the torque phase) the driver floors the pedal
    seen = run_sequence("mimo_mpc", var, 3, scenario=sc, pedal_changes=tip_in, nominal={"unused": 1})
    before, third = seen["shifts"][1]["cell"], seen["shifts"][2]
    assert third["estimate"]["disturbed"] and third["estimate"]["pedal_moved"] > 0.2
    assert not third["update"]["accepted"] and "disturbed" in third["update"]["reason"]
    assert {k: v for k, v in third["cell"].items() if k != "rejected"} == {k: v for k, v in before.items()
                                                                           if k != "rejected"}
    assert third["estimate"]["flare_rpm"] > 100  # the tip-in flares the handover: what must not be learnt
    # without the pedal sensor the shift is learnt from: the estimates are not what the outlier rule rejects
    # (they model the measured torque, so a pedal change does not bias them) ...
    blind = run_sequence("mimo_mpc", var, 3, scenario=sc, pedal_changes=tip_in, pedal_sensor=False,
                         nominal={"unused": 1})
    b3 = blind["shifts"][2]
    assert b3["update"]["accepted"] and not b3["estimate"]["disturbed"]
    assert b3["estimate"]["friction_gain"] == pytest.approx(before["friction_gain"], abs=0.02)
    assert b3["estimate"]["torque_bias"] == pytest.approx(before["torque_bias"], abs=0.02)
    # ... but the flare lowers the offgoing gain: only the pedal sensor protects it
    assert b3["cell"]["offgoing_gain"] < before["offgoing_gain"]


def test_pedal_changes_out_of_range_are_refused():
    with pytest.raises(AdaptError, match=r"numbered 1\.\.2"):
        run_sequence("pid", {}, 2, pedal_changes={3: (0.1, 0.5)})
    with pytest.raises(AdaptError, match=r"pedal in 0\.\.1"):
        run_sequence("pid", {}, 2, pedal_changes={1: (0.1, 1.5)})


def test_adapt_command_runs_the_8hp(tmp_path, capsys):
    state = tmp_path / "state.json"
    assert main(["adapt", "--gearbox", "zf-8hp70", "--shift", "4-5", "--vary", "friction=0.8", "--shifts", "1",
                 "--state", str(state), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["type"] == "POUS" and doc["shifts"][0]["completed"]
    assert json.loads(state.read_text())["gearbox"] == "zf-8hp70"
    # the state learnt on the 8HP is refused for the seven-speed
    assert main(["adapt", "--shift", "4-5", "--shifts", "1", "--state", str(state)]) == 2
    assert "'gearbox'" in capsys.readouterr().err


def test_a_tcu_that_believes_the_engine_weaker_cuts_at_most_its_share_of_the_torque_the_engine_gives():
    """A cell that learnt the engine 10 % weaker than it is (a light upshift's bias, learnt with weak packs): the
    MIMO MPC's planned speed phase had its engine floor at (1 - c_max) of the torque it planned on, and the engine,
    giving more, was cut by more than the TCU's limit of its torque (session 13: 80.4 % on a learning drive's
    4 -> 5 at 70 N m, 11 violation samples).  The floor also holds on the torque the engine gives now."""
    import numpy as np

    from bondshift.adapt import ENGINE_RESERVE_MARGIN, controller_defaults, plant_for, tcu_shift
    from shift_control.adaptation import CellState, cell_key
    from shift_control.pid_shift import PIDShiftSettings

    sc = shift_scenario("4-5", speed=2000.0, pedal=0.2)
    key = cell_key(sc.from_gear, sc.to_gear, sc.engine_torque, sc.engine_speed_rpm, shift_type="POUS")
    state = AdaptationState(gearbox=sc.params.gearbox.name,
                            cells={key: CellState(torque_bias=0.9, shifts=3, accepted=3, estimate_weight=3.0)})
    m, _, used = tcu_shift("mimo_mpc", plant_for(sc, {"friction": 0.8}, 0, 1), state, 0.4,
                           controller_defaults("mimo_mpc", sc, 0.4), 0.0)
    res = m["_run"].results
    cut, given = res["tau_int"], res["tau_engine"] + res["tau_int"]  # the engine's torque before the cut
    limit = PIDShiftSettings().max_cut_fraction * (1.0 - ENGINE_RESERVE_MARGIN)
    assert used == key and m["completed"] and m["constraint_violations"] == 0
    assert np.max(cut / given) <= limit + 1e-4, f"cut {np.max(cut / given):.4f} of the engine's torque (was 0.7938)"


@pytest.mark.parametrize("shift", ["3-4", "1-2"])
def test_the_plan_with_pid_feedback_cuts_at_most_its_share_of_the_torque_the_engine_gives(shift):
    """``pid_trajectory`` planned on an engine 10 % weaker than it is: its speed phase, its feedforward and its
    reinstatement held the floor of the torque planned on, and the engine was cut by 82 % of its torque (session 14:
    the 3 -> 4 at 70 N m; 81.9 % on the 1 -> 2).  Each holds the floor of the torque the engine gives now."""
    import numpy as np

    from bondshift.adapt import T_START, controller_for
    from bondshift.scenarios import run_shift

    sc = shift_scenario(shift, speed=2000.0, pedal=0.2)
    belief = replace(sc, engine_torque=0.9 * sc.engine_torque)
    ctl = controller_for("pid_trajectory", belief, sc.pedal, {"speed_time": 0.4, "t_start": T_START})
    res = run_shift(sc, ctl, "pid_trajectory").results
    share = res["tau_int"] / (res["tau_engine"] + res["tau_int"])  # of the engine's torque before the cut
    assert ctl.machine.done and ctl.machine.timeouts == 0
    assert float(np.max(share)) <= 0.80, f"cut {float(np.max(share)):.4f} of the engine's torque"
