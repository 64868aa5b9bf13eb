"""The learning drive (bondshift.learn_drive): a TCU taught its cells before the first road shift (issue 14)."""

import json

import pytest

from bondshift.adapt import REAL_SENSOR_NOISE_RPM, AdaptError
from bondshift.cli import main
from bondshift.learn_drive import LearnDrive, learn_drive_shifts, run_learn_drive

NOISY_LOW_FRICTION = {"friction": 0.8, "speed_noise": REAL_SENSOR_NOISE_RPM}


@pytest.mark.parametrize("kwargs, match", [
    ({"pedal": 0.0}, r"pedal must be a number in \(0, 1\], found 0.0"),
    ({"pedal": 1.5}, r"pedal must be a number in \(0, 1\], found 1.5"),
    ({"speed_rpm": float("nan")}, r"speed_rpm must be a number in \(0, inf\], found nan"),
    ({"coast_speed_rpm": -1.0}, r"coast_speed_rpm must be a number"),
    ({"rounds": 0}, r"rounds must be an integer in \[1, 20\], found 0"),
    ({"rounds": 2.5}, r"rounds must be an integer in \[1, 20\], found 2.5"),
    ({"rounds": True}, r"rounds must be an integer in \[1, 20\], found True"),
    ({"coast_downshifts": "yes"}, r"coast_downshifts must be True or False, found 'yes'"),
])
def test_a_bad_learning_drive_is_refused_by_name(kwargs, match):
    with pytest.raises(AdaptError, match=match):
        LearnDrive(**kwargs)


@pytest.mark.parametrize("gearbox, gears", [("", 7), ("zf-8hp70", 8)])
def test_the_drive_goes_up_through_every_gear_at_a_light_pedal_and_coasts_down(gearbox, gears):
    shifts = learn_drive_shifts(gearbox)
    ups, downs = shifts[:gears - 1], shifts[gears - 1:]
    assert [f"{s.from_gear}-{s.to_gear}" for s in ups] == [f"{g}-{g + 1}" for g in range(1, gears)]
    assert [f"{s.from_gear}-{s.to_gear}" for s in downs] == [f"{g + 1}-{g}" for g in range(gears - 1, 0, -1)]
    assert {s.shift_type.value for s in ups} == {"POUS"} and {s.shift_type.value for s in downs} == {"PFDS"}
    assert all(s.engine_speed_rpm == 2000.0 and 30.0 < s.engine_torque < 120.0 for s in ups)  # pedal 0.2
    assert all(s.engine_speed_rpm == 1500.0 and s.pedal == 0.0 for s in downs)
    assert len(learn_drive_shifts(gearbox, LearnDrive(coast_downshifts=False))) == gears - 1


def test_a_drive_the_gearbox_cannot_make_names_the_shift():
    with pytest.raises(AdaptError, match=r"learning drive: the 1-2 POUS at 900 rpm, pedal 0.2 cannot run: the engine "
                       r"would turn at \d+ rpm in the new gear, below its idle \d+ rpm; choose a higher --speed"):
        learn_drive_shifts("", LearnDrive(speed_rpm=900.0))
    with pytest.raises(AdaptError, match=r"the 7-6 PFDS at 6000 rpm, pedal 0 cannot run: interlock: the engine"):
        learn_drive_shifts("", LearnDrive(coast_speed_rpm=6000.0))


def test_after_the_learning_drive_the_first_road_shift_of_weak_packs_is_near_nominal():
    """Packs 20 % weak, 2 rpm of noise: the 3 -> 4 at 250 N m from a TCU that learnt nothing runs at 6.4 x its
    nominal (experiment 5); after the learning drive (the upshifts at a light pedal, 70 N m, and the coast down,
    twice) its cell starts from the 3 -> 4 learnt at the drive's point and the shift is within 1.3 x (one round of
    the upshifts alone: 1.55 x)."""
    from bondshift.adapt import run_sequence

    learnt = run_learn_drive("mimo_mpc", NOISY_LOW_FRICTION)
    assert all(r["completed"] for r in learnt["shifts"])
    cell = learnt["state"].cells["3-4/POUS@75Nm@2250rpm"]
    assert 0.75 < cell.friction_gain < 0.88 and cell.accepted >= 1
    fresh = run_sequence("mimo_mpc", NOISY_LOW_FRICTION, 1)
    taught = run_sequence("mimo_mpc", NOISY_LOW_FRICTION, 1, state=learnt["state"], nominal=fresh["nominal"])
    nominal = fresh["nominal"]["peak_jerk_mps3"]
    assert fresh["shifts"][0]["peak_jerk_mps3"] > 4.0 * nominal
    first = taught["shifts"][0]
    assert first["peak_jerk_mps3"] < 1.3 * nominal and first["constraint_violations"] == 0 and first["completed"]
    assert first["start"]["from"]["friction_gain"] == "3-4/POUS@75Nm@2250rpm"


def test_a_learning_drive_state_of_another_gearbox_is_refused():
    from shift_control.adaptation import AdaptationState

    with pytest.raises(AdaptError, match="adaptation state of gearbox 'zf-8hp70' for a learning drive of"):
        run_learn_drive("pid", {}, LearnDrive(rounds=1), state=AdaptationState(gearbox="zf-8hp70"))


def test_the_cli_writes_the_state_that_adapt_starts_from(tmp_path, capsys):
    state = tmp_path / "car.json"
    assert main(["learn-drive", "--state", str(state), "-c", "pid", "--vary", "friction=0.8", "--rounds", "1",
                 "--no-coast"]) == 0
    out = capsys.readouterr().out
    assert "pid learning drive on seven-speed: every upshift at pedal 0.2 from 2000 rpm, 1 rounds" in out
    assert "6 cells learnt; adaptation state written to" in out and state.exists()
    assert main(["adapt", "--state", str(state), "--shift", "3-4", "-c", "pid", "--vary", "friction=0.8",
                 "--shifts", "1"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("shift 1 starts its new cell"))
    assert "from 3-4/POUS@75Nm@2250rpm" in line
    assert main(["learn-drive", "--state", str(state), "-c", "pid", "--rounds", "1", "--no-coast", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["drive"]["rounds"] == 1 and len(doc["shifts"]) == 6 and "3-4/POUS@75Nm@2250rpm" in doc["cells"]


@pytest.mark.parametrize("args, match", [
    (["-c", "ramp"], "the learning drive runs the closed loops"),
    (["--pedal", "0"], r"pedal must be a number in \(0, 1\]"),
    (["--vary", "friction=-1"], "outside its physical range"),
])
def test_the_cli_refuses_bad_input_in_one_line(tmp_path, capsys, args, match):
    import re

    assert main(["learn-drive", "--state", str(tmp_path / "s.json"), *args]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(match, err)


def test_the_road_figure_draws_both_starts_per_gearbox_and_refuses_nothing_to_draw(tmp_path):
    from bondshift.learn_drive import road_figure

    def row(start, ratios):
        shifts = [{"shift": s, "type": "POUS", "ratio": v} for s, v in zip(("1-2", "2-3"), ratios, strict=True)]
        return {"variation": "friction -20 %", "controller": "mimo_mpc", "start": start, "shifts": shifts}

    rows = {"": [row("fresh", [3.5, 3.7]), row("learning drive", [0.96, 1.01])], "zf-8hp70": [row("fresh", [3.8, 3.4])]}
    path = road_figure(rows, tmp_path / "road.png")
    assert path.stat().st_size > 10_000
    with pytest.raises(AdaptError, match="road_figure: no rows of 'pid' to draw"):
        road_figure(rows, tmp_path / "none.png", controller="pid")


def test_a_shift_of_the_drive_that_did_not_complete_is_named_not_hidden(tmp_path, monkeypatch):
    """A shift of the drive that timed out is named in the table and the summary line (session 13: the 8HP's PID
    7 -> 8 at 70 N m under friction -20 %; since the cut is bounded on the torque estimate's lower bound, session
    14, every shift of experiment 5d completes, so the drive's result is marked here)."""
    import bondshift.learn_drive as ld

    real = ld.run_learn_drive

    def one_timed_out(*args, **kwargs):
        res = real(*args, **kwargs)
        res["shifts"][1]["completed"] = False
        return res

    monkeypatch.setattr(ld, "run_learn_drive", one_timed_out)
    out = ld.learn_command("pid", ["friction=0.8"], str(tmp_path / "car.json"),
                           drive=LearnDrive(rounds=1, coast_downshifts=False))
    assert "not completed: 1 of 6 shifts of the drive, 2-3 POUS (round 1)" in out
    assert any(x.split()[:4] == ["1", "2-3", "POUS", "no"] for x in out.splitlines())


def test_the_drive_cuts_the_engine_within_its_limit_on_a_torque_belief_that_errs():
    """Experiment 5d's seven-speed drive under friction -20 % with 2 rpm of noise: in the 2 -> 3 of its second
    round the estimator reads the engine 5 % strong (sigma 0.033), and the MIMO MPC's cut, planned on that belief,
    reached 81 % of the engine's torque (one violation sample, session 13); bounded on the estimate's lower
    bound, every shift of the drive is within the limit."""
    res = run_learn_drive("mimo_mpc", {"friction": 0.8, "speed_noise": REAL_SENSOR_NOISE_RPM})
    assert len(res["shifts"]) == 24 and all(r["completed"] for r in res["shifts"])
    assert [r["constraint_violations"] for r in res["shifts"]] == [0] * 24
