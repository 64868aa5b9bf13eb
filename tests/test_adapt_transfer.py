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


def test_a_drive_learns_its_packs_across_shifts():
    """A car's first drive (every upshift, then every kick-down) on packs 20 % weak: started from the learnt cells,
    the later shifts of the first round are better than each cell learning alone; nothing exceeds a limit."""
    from bondshift.adapt_transfer import drive_shifts, run_drive_rounds

    assert [f"{s.from_gear}-{s.to_gear}" for s in drive_shifts()][:7] == ["1-2", "2-3", "3-4", "4-5", "5-6", "6-7",
                                                                            "7-6"]
    alone = run_drive_rounds("mimo_mpc", NOISY_LOW_FRICTION, 1, mode="per cell")
    shared = run_drive_rounds("mimo_mpc", NOISY_LOW_FRICTION, 1, mode="shared", nominal=alone["nominal"])
    ratio = {m: {r["shift"]: r["ratio"] for r in res["shifts"]} for m, res in (("alone", alone), ("shared", shared))}
    assert ratio["shared"]["1-2"] == pytest.approx(ratio["alone"]["1-2"], rel=1e-9)  # nothing learnt yet
    for later in ("5-6", "6-7"):  # Cl3 oncoming in the 2-3, Br1 in the 1-2
        assert ratio["shared"][later] < 0.7 * ratio["alone"][later]
    assert shared["shifts"][4]["start"]["from"]["friction_gain"].startswith("2-3/POUS")
    assert all(r["completed"] and r["constraint_violations"] == 0 for r in shared["shifts"])


def test_a_drive_refuses_an_unknown_mode():
    from bondshift.adapt_transfer import run_drive_rounds

    with pytest.raises(ValueError, match="mode must be one of off, per cell, shared"):
        run_drive_rounds("pid", {}, 1, mode="sometimes")
