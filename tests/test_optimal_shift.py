"""The least-heat schedule of a torque-first shift (shift_control.optimal_shift) and experiment 6d's row.

* the model the optimum is found on, driven by a simulated run's capacities and inputs, predicts that run (the
  PID's and the MIMO MPC's 1 -> 2: accelerations and heat), i.e. the optimum is found on the simulator's plant;
* the jerk matrix is the metric's filter;
* a schedule found for the 1 -> 2 at 150 N m, played in the simulator, gives what it promised (heat, jerk, the
  phases) and reaches the heat target the MIMO MPC misses there (the finding of experiment 6d);
* bad limits and bad calls are refused by name.
"""

from __future__ import annotations

import numpy as np
import pytest

from bondshift.experiments import evaluate
from bondshift.results import POINTS, scenario_of
from bondshift.scenarios import GEARBOX_PREFIX, LOCKUP, build_plant, initial_state
from bondshift.shift_optimum import optimum_case, reference_run, slip_times
from shift_control.optimal_shift import (
    OptimalShiftError,
    ShiftLimits,
    jerk_matrix,
    optimal_shift,
    replay,
)
from shift_control.phases import ShiftType
from simulator.metrics import jerk

POINT_250, POINT_150 = POINTS[ShiftType.POUS]


def _elements(plan):
    return dict(oncoming=GEARBOX_PREFIX + plan.oncoming, offgoing=GEARBOX_PREFIX + plan.offgoing,
                staying=[*(GEARBOX_PREFIX + e for e in sorted(plan.staying)), LOCKUP])


@pytest.mark.parametrize("controller", ["pid", "mimo_mpc"])
def test_the_model_predicts_a_simulated_shift(controller):
    sc = scenario_of("1", "2", POINT_250)
    m = evaluate(controller, sc, 0.4)
    run, plan = m["_run"], m["_controller"].plan
    plant = build_plant(sc.friction, sc.params, sc.friction_scale)
    storage, _ = initial_state(plant, sc)
    ref = reference_run(run, plant)
    times = slip_times(run, plan.oncoming, plan.offgoing)
    out = replay(plant, **_elements(plan), start=storage, reference=ref, t_break_loose=times["break_loose"],
                 t_lock=times["lock"])
    recorded = np.interp(ref.time[:-1], run.results.time, run.results["a_vehicle"])
    assert np.max(np.abs(out["acceleration"] - recorded)) < 1e-3
    assert out["heat_J"] == pytest.approx(m["clutch_energy_J"], rel=1e-3)


def test_the_jerk_matrix_is_the_metric():
    rng = np.random.default_rng(3)
    n, dt = 150, 0.01
    a = np.cumsum(rng.normal(size=n)) * 0.1
    expected = jerk(np.arange(n) * dt, a)[1]
    got = np.asarray(jerk_matrix(n, dt) @ a).ravel()
    assert np.max(np.abs(got - expected)) < 1e-3 * np.max(np.abs(expected))


@pytest.fixture(scope="module")
def row():
    """The 1 -> 2 at 2000 rpm / 150 N m, one torque-phase length (about a minute)."""
    return optimum_case("1", "2", POINT_150, torque_samples=(12,))


def test_the_played_schedule_gives_what_it_planned(row):
    opt, pid, schedule = row["optimum"], row["pid"], row["_schedule"]
    assert opt["completed"] and opt["constraint_violations"] == 0
    assert opt["clutch_energy_J"] == pytest.approx(schedule.heat, rel=0.01)
    assert opt["peak_jerk_mps3"] == pytest.approx(schedule.peak_jerk, rel=0.03)
    assert opt["break_loose"] == pytest.approx(schedule.t_break_loose, abs=0.005)
    assert opt["lock"] == pytest.approx(schedule.t_lock, abs=0.015)
    assert abs(opt["slip_s"] / pid["slip_s"] - 1) < 0.05
    played = row["_runs"]["optimum"].results
    assert [p.name for p in played.phases] == ["PREP", "TORQUE", "SPEED", "REINST"]


def test_the_heat_target_is_reachable_where_the_mimo_mpc_misses_it(row):
    opt, mimo = row["optimum"], row["mimo_mpc"]
    assert opt["reachable"]
    assert opt["jerk_ratio"] <= 0.705 and opt["heat_ratio"] < 0.6
    assert mimo["heat_ratio"] > 0.8  # experiment 6's miss on this row


@pytest.mark.parametrize("change, match", [
    (dict(slip_duration=0.0), "slip_duration must be positive"),
    (dict(peak_jerk=-1.0), "peak_jerk must be positive"),
    (dict(peak_sample_jerk=float("nan")), "peak_sample_jerk must be a finite number"),
    (dict(engine_reserve=-5.0), "engine_reserve must be >= 0"),
    (dict(max_cut_fraction=1.0), r"max_cut_fraction must be in \[0, 1\)"),
    (dict(synchronised_time=0.5), "synchronised_time must be within the slip duration 0.35"),
    (dict(synchronised_share=0.0), r"synchronised_share must be in \(0, 1\)"),
])
def test_bad_limits_are_refused_by_name(change, match):
    base = dict(slip_duration=0.35, peak_jerk=8.0, peak_sample_jerk=20.0, engine_torque=150.0, engine_reserve=100.0)
    with pytest.raises(OptimalShiftError, match=match):
        ShiftLimits(**{**base, **change})


def _call(**change):
    sc = scenario_of("1", "2", POINT_150)
    m = evaluate("pid", sc, 0.4)
    run, plan = m["_run"], m["_controller"].plan
    plant = build_plant(sc.friction, sc.params, sc.friction_scale)
    storage, _ = initial_state(plant, sc)
    ref = reference_run(run, plant)
    kwargs = dict(**_elements(plan), start=storage, reference=ref, t_prep=0.1, t_torque=0.24,
                  limits=ShiftLimits(slip_duration=0.35, peak_jerk=8.0, peak_sample_jerk=20.0, engine_torque=150.0,
                                     engine_reserve=100.0),
                  packs={GEARBOX_PREFIX + e: sc.params.gearbox.pack(e) for e in (plan.oncoming, plan.offgoing)},
                  full_load=(sc.params.full_load_speeds_rpm, sc.params.full_load_torques))
    kwargs.update(change)
    return optimal_shift(plant, **kwargs)


@pytest.mark.parametrize("change, match", [
    (dict(oncoming="gearbox.Cl9"), "'gearbox.Cl9' is not a switchable element of the plant"),
    (dict(t_torque=0.245), "t_torque 0.245 s must be a sample instant"),
    (dict(torque_samples=(0,)), "torque_samples must be positive whole numbers"),
    (dict(packs={}), "packs has no clutch pack for 'gearbox.Br1'"),
])
def test_bad_calls_are_refused_by_name(change, match):
    with pytest.raises(OptimalShiftError, match=match):
        _call(**change)


def test_the_command_refuses_an_unknown_shift_and_a_bad_file(tmp_path, capsys):
    from bondshift.shift_optimum import main

    with pytest.raises(SystemExit, match="no power-on upshift 7-8 in the seven-speed"):
        main(["--rows", "7-8"])
    bad = tmp_path / "rows.json"
    bad.write_text('[{"shift": "1->2"}]')
    with pytest.raises(SystemExit, match="is not a --json file of this command"):
        main(["--from-json", str(bad)])
