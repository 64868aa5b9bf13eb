"""Experiment 6c: the controllers with the observed torques instead of the plant's."""

import pytest

from bondshift.torque_sensing import SENSINGS, sensing_check, sensing_summary


def test_with_an_output_torque_sensor_the_observed_clutch_torques_run_the_shifts_as_the_plants():
    rows = sensing_check(gearboxes=("",), shifts=("3-4",))
    cases = {(k, c) for k in ("POUS", "PFUS") for c in ("mimo_mpc", "pid")}
    assert {(r["type"], r["controller"]) for r in rows} == cases
    for r in rows:
        plant, sensor = r["plant"]["exact"], r["output sensor"]["exact"]
        # the MIMO MPC's coast upshift holds its offgoing clutch slipping at 0.3-0.7 rad/s, inside the band in which
        # the observer takes it as locked: its reaction instead of its friction torque for those samples
        rel = 0.05 if (r["type"], r["controller"]) == ("PFUS", "mimo_mpc") else 1e-9
        assert sensor["peak_jerk_mps3"] == pytest.approx(plant["peak_jerk_mps3"], rel=rel)
        assert sensor["clutch_energy_J"] == pytest.approx(plant["clutch_energy_J"], rel=rel)
        assert all(r[s][v]["completed"] for s in SENSINGS for v in ("exact", "noisy"))
    text = sensing_summary(rows, markdown=True)
    assert "| seven-speed | POUS | mimo_mpc | output sensor | 1.00 / 1.00 | 1.00 / 1.00 |" in text
    assert "largest speeds-only / plant jerk ratios" in text


def test_a_bad_noise_level_is_refused():
    with pytest.raises(ValueError, match=r"noise must be a positive number of rpm, found -1\.0"):
        sensing_check(noise=-1.0, shifts=())


def test_a_scenario_without_a_clutch_torque_sensor_observes_the_torques_and_refuses_a_controller_without_a_plan():
    from dataclasses import replace

    from bondshift.compare import make_controller
    from bondshift.results import POINTS, scenario_of
    from bondshift.scenarios import ScenarioError, run_shift
    from shift_control.phases import ShiftType

    sc = scenario_of("3", "4", POINTS[ShiftType.POUS][0])
    blind = replace(sc, clutch_torque_sensor=False)
    seen = run_shift(sc, make_controller("pid", sc, sc.pedal, {}), "pid").metrics
    observed = run_shift(blind, make_controller("pid", sc, sc.pedal, {}), "pid").metrics
    assert observed["completed"] and observed["peak_jerk_mps3"] == pytest.approx(seen["peak_jerk_mps3"], rel=1e-9)
    with pytest.raises(ScenarioError, match=r"clutch_torque_sensor=False observes the clutch torques through a shift "
                                            r"controller's plan; \w+ has none"):
        run_shift(blind)  # the ramp
    with pytest.raises(ScenarioError, match="clutch_torque_sensor must be True or False, found 0"):
        replace(sc, clutch_torque_sensor=0)


def test_the_adapting_tcu_runs_without_a_clutch_torque_sensor_and_the_key_is_checked():
    from bondshift.adapt import AdaptError, parse_variations, run_sequence

    r = run_sequence("mimo_mpc", {"friction": 0.8, "clutch_torque_sensor": 0}, 2)
    assert all(s["completed"] and s["constraint_violations"] == 0 for s in r["shifts"])
    with pytest.raises(AdaptError, match=r"--vary clutch_torque_sensor=0.5: must be 0 \(observed\) or 1 \(read\)"):
        parse_variations(["clutch_torque_sensor=0.5"])


def test_the_figure_draws_the_observed_torques_against_the_plants(tmp_path):
    from bondshift.torque_sensing import sensing_figure

    path = sensing_figure(tmp_path / "observer.png", shift="3-2", shift_type="PFDS")
    assert path.stat().st_size > 20_000
