"""The first shift of a new cell after other cells learnt its packs (issue 14, the first shift), on the simulator."""

import pytest

from bondshift.adapt import REAL_SENSOR_NOISE_RPM
from bondshift.adapt_transfer import TRANSFER_CASES, run_transfer, transfer_summary
from bondshift.cli import main

NOISY_LOW_FRICTION = {"friction": 0.8, "speed_noise": REAL_SENSOR_NOISE_RPM}


@pytest.mark.parametrize("case", [TRANSFER_CASES[1], TRANSFER_CASES[3]], ids=["7-speed 4-3 to 3-4", "8HP 5-6 to 7-8"])
def test_a_pack_learnt_in_one_shift_makes_the_first_shift_of_another_good(case):
    r = run_transfer(case, "mimo_mpc", NOISY_LOW_FRICTION, teacher_shifts=3, own_shifts=1)
    nominal = r["nominal"]["peak_jerk_mps3"]
    assert r["fresh"]["peak_jerk_mps3"] > 3.0 * nominal  # what experiment 5's first shift measures
    assert r["prior"]["peak_jerk_mps3"] < 1.3 * nominal  # the pack's friction was known before it carried torque
    assert r["prior"]["completed"] and r["prior"]["constraint_violations"] == 0
    assert r["prior"]["start"]["from"]["friction_gain"].startswith(case.teacher[0])
    assert "met" in transfer_summary([{**r, "variation": "friction -20 %"}])


def test_the_cli_says_where_a_new_cell_started(tmp_path, capsys):
    state = str(tmp_path / "state.json")
    assert main(["adapt", "--shift", "4-3", "-c", "pid", "--vary", "friction=0.8", "--shifts", "2",
                 "--state", state]) == 0
    assert "starts its new cell" not in capsys.readouterr().out
    assert main(["adapt", "--shift", "3-4", "-c", "pid", "--vary", "friction=0.8", "--shifts", "1",
                 "--state", state]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("shift 1 starts its new cell 3-4/POUS"))
    assert "friction_gain" in line and "from 4-3/PODS" in line
