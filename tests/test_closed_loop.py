"""Closed-loop shift control on the hybrid powertrain: PID, MPC and MIMO MPC speed phases.

Every run is the nominal 3 -> 4 power-on upshift of :class:`bondshift.scenarios.ShiftScenario`
(full powertrain, hydraulic actuators, Coulomb friction) under the controllers of
:mod:`shift_control.closed_loop` as :func:`bondshift.experiments.make_controller` builds
them with their tuned defaults.  The head-to-head assertions are what was measured
(docs/experiments.md), with margins: they fail if a change makes the MPC lose what it has
or the PID gain what it lacks, not only on crashes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bondshift.experiments import (
    ExperimentError,
    evaluate,
    format_table,
    head_to_head,
    make_controller,
    plan_for,
    shift_cost,
)
from bondshift.scenarios import ShiftScenario, run_shift
from controllers.mpc import DisturbanceObserver
from controllers.qp import QPResult, QPStatus
from shift_control.closed_loop import ShiftController
from shift_control.errors import ShiftControlError
from shift_control.mpc_tuning import MPCTuning
from shift_control.prediction import speed_phase_model
from shift_control.speed_laws import MPCSpeedLaw, PIDSpeedLaw, step_time_stats
from shift_control.strategy import plan_shift
from shift_control.trajectory import OutputTorquePath

CLOSED = ("pid", "mpc", "mimo_mpc")
TARGET = 0.4


@pytest.fixture(scope="module")
def runs():
    return {kind: evaluate(kind, duration=TARGET) for kind in ("ramp", *CLOSED)}


@pytest.fixture(scope="module")
def durations():
    """PID and MPC at the two other target durations."""
    return {(kind, d): evaluate(kind, duration=d) for kind in ("pid", "mpc") for d in (0.3, 0.5)}


# ============================================================================ the shift
@pytest.mark.parametrize("kind", CLOSED)
def test_the_shift_completes(runs, kind):
    m = runs[kind]
    assert m["oncoming_locked"] and m["offgoing_released"]
    switches = [(s.element, s.new) for s in m["_run"].raw.mode_switches]
    assert switches == [("gearbox.Cl3", "slipping"), ("gearbox.Cl1", "locked")]  # no chatter, no re-lock
    assert [p.name for p in m["_run"].results.phases] == ["PREP", "TORQUE", "SPEED", "REINST"]
    assert m["phase_timeouts"] == 0
    # engine speed ends at the 4th-gear speed
    w = m["_run"].results["w_engine_rpm"]
    v = m["_run"].results["v_kmh"]
    assert w[-1] / v[-1] == pytest.approx(w[0] / v[0] * 1.1794415940773026 / 1.7105300554213443, rel=2e-3)


@pytest.mark.parametrize("kind", CLOSED)
def test_no_constraint_violations(runs, kind):
    m = runs[kind]
    assert m["constraint_violations"] == 0 and m["flare_samples"] == 0
    assert m["_run"].metrics["constraint_violations"] == 0  # run_shift's own count (its bounds)
    r = m["_run"].results
    # cut by at most 80 % of the driver's 250 N m; raised (MIMO only) at most to the full load, 350 N m
    boost = 100.0 if kind == "mimo_mpc" else 0.0
    assert np.all(r["tau_int"] >= -boost - 1e-9) and np.all(r["tau_int"] <= 0.8 * 250.0 + 1e-9)
    assert np.all(r["tau_engine"] <= 350.0 + 1e-6)
    assert np.all(r["cap_Cl1"] >= 0) and np.all(r["cap_Cl1"] <= 741.0)
    if kind == "mimo_mpc":
        assert np.min(r["tau_int"]) < -20.0  # the engine is raised in the handover


@pytest.mark.parametrize("kind", CLOSED)
def test_speed_phase_near_the_target(runs, kind):
    assert abs(runs[kind]["speed_phase_s"] - TARGET) <= 0.3 * TARGET


@pytest.mark.parametrize("d", [0.3, 0.5])
@pytest.mark.parametrize("kind", ["pid", "mpc"])
def test_speed_phase_follows_the_target(durations, kind, d):
    m = durations[kind, d]
    assert m["oncoming_locked"] and m["offgoing_released"]
    assert m["constraint_violations"] == 0
    assert abs(m["speed_phase_s"] - d) <= 0.3 * d


def test_speed_phase_lengthens_with_the_target(runs, durations):
    for kind in ("pid", "mpc"):
        t = [durations[kind, 0.3]["speed_phase_s"], runs[kind]["speed_phase_s"], durations[kind, 0.5]["speed_phase_s"]]
        assert t[0] < t[1] < t[2]


# ============================================================================ MPC bookkeeping
@pytest.mark.parametrize("kind", ["mpc", "mimo_mpc"])
def test_mpc_solver_failures_are_counted_and_zero_nominally(runs, kind):
    m = runs[kind]
    stats = m["_controller"].stats()
    assert m["solver_failures"] == 0 == stats["solver_failures"] == m["_controller"].solver_failures
    assert stats["speed_phase_samples"] > 20  # the MPC ran through the speed phase


@pytest.mark.parametrize("kind", ["pid", "mpc", "mimo_mpc"])
def test_step_time_statistics(runs, kind):
    m = runs[kind]
    med, p99 = m["step_time_median_us"], m["step_time_p99_us"]
    assert math.isfinite(med) and math.isfinite(p99) and 0 < med <= p99
    assert med < 5000  # microseconds: a loose bound, the machine may be loaded
    assert m["_controller"].step_time_median_us == med and m["_controller"].step_time_p99_us == p99
    if kind != "pid":
        assert m["law_time_median_us"] >= med
    assert math.isnan(runs["ramp"]["step_time_median_us"])


def test_step_time_stats_helper():
    assert step_time_stats([1e-6, 2e-6, 3e-6]) == pytest.approx((2.0, 2.98))
    assert all(math.isnan(x) for x in step_time_stats([]))


def test_a_failing_solver_hands_every_sample_to_the_pid(runs):
    """With every QP failing, the MPC controller is the PID: same shift, every sample counted."""
    sc = ShiftScenario()
    ctl = make_controller("mpc", sc, TARGET)
    law = ctl.law
    law.mpc.fallback = None
    law.controller.shortcut = False  # else unconstrained samples never reach the (failing) solver
    law.mpc.solver.solve_prepared = lambda: QPResult(None, QPStatus.NUMERICAL, 0, 0.0, "test", "forced failure")
    run = run_shift(sc, ctl, "MPC, failing solver")
    stats = ctl.stats()
    assert stats["solver_failures"] == stats["speed_phase_samples"] > 20
    pid = runs["pid"]
    for key in ("speed_phase_s", "peak_jerk_mps3", "clutch_energy_J", "output_torque_dip_pct"):
        assert run.metrics[key] == pytest.approx(pid[key], rel=1e-6), key


# ============================================================================ head to head
def test_head_to_head_at_0_4_s():
    """What was measured at 0.4 s (docs/experiments.md), with margins.

    * the SISO MPC, on the thesis' phase structure, ties the PID: both have their peak jerk in
      the torque phase every controller of that structure shares (4.3 m/s^3, the ramp's 14 in its
      0.4 s speed phase);
    * the MIMO MPC, over the torque and speed phases along its planned output torque, against
      the tuned PID at the same speed-phase duration: peak jerk 0.69, VDV 0.66 and clutch energy
      0.79 of the PID's (the issue's 0.70 and 0.80 met); asserted with a few points of margin;
    * its PID twin on the same plan (``PID (trajectory)``) gains part of that, not all.
    """
    rows = {r["controller"]: r for r in head_to_head((TARGET,))}
    ramp, pid, mpc, mimo, twin = (rows[k] for k in ("ramp", "pid", "mpc", "mimo_mpc", "pid_trajectory"))
    for r in (pid, mpc, mimo, twin):
        assert r["completed"] and r["constraint_violations"] == 0
        assert r["peak_jerk_mps3"] < 0.35 * ramp["peak_jerk_mps3"]
    for r in (pid, mpc):
        assert r["peak_jerk_after_torque_phase_mps3"] < r["peak_jerk_mps3"]  # the peak is in the shared phases
    assert mpc["peak_jerk_mps3"] <= 1.05 * pid["peak_jerk_mps3"]
    assert mpc["vs_PID"]["clutch_energy_J"] == pytest.approx(1.0, abs=0.03)
    assert mimo["speed_phase_s"] <= TARGET and abs(mimo["speed_phase_s"] - pid["speed_phase_s"]) <= 0.02
    assert mimo["vs_PID"]["peak_jerk_mps3"] < 0.72
    assert mimo["vs_PID"]["vdv_mps175"] < 0.70
    assert mimo["vs_PID"]["clutch_energy_J"] < 0.82
    assert mimo["vs_PID"]["clutch_energy_J"] < twin["vs_PID"]["clutch_energy_J"] + 0.05
    assert mpc["solver_failures"] == mimo["solver_failures"] == 0
    table = format_table(list(rows.values()))
    assert "MIMO MPC" in table and "ratio to the PID" in table
    assert "| MPC |" in format_table(list(rows.values()), markdown=True)


def test_the_mimo_mpc_keeps_the_speed_phase_under_a_friction_model_error():
    """Stribeck friction in the plant (tuned on Coulomb): the MIMO MPC still meets the target, the PID does not."""
    sc = ShiftScenario(friction="stribeck")
    pid, mimo = evaluate("pid", sc, TARGET), evaluate("mimo_mpc", sc, TARGET)
    assert mimo["oncoming_locked"] and mimo["constraint_violations"] == 0 and mimo["solver_failures"] == 0
    assert abs(mimo["speed_phase_s"] - TARGET) <= 0.3 * TARGET
    assert pid["speed_phase_s"] > 1.5 * TARGET
    assert mimo["clutch_energy_J"] < 0.9 * pid["clutch_energy_J"]


def test_shift_cost_penalises_what_it_documents():
    base = {"peak_jerk_mps3": 5.0, "clutch_energy_J": 3500.0, "speed_tracking_rms_rads": 5.0, "speed_phase_s": 0.4}
    assert shift_cost(base, 0.4) == pytest.approx(3.0)
    assert shift_cost({**base, "speed_phase_s": 0.48}, 0.4) == pytest.approx(4.0)
    assert shift_cost({**base, "constraint_violations": 1}, 0.4) == pytest.approx(13.0)
    assert shift_cost({**base, "oncoming_locked": False}, 0.4) == pytest.approx(13.0)


# ============================================================================ model and errors
def test_the_prediction_model():
    m1, m2 = speed_phase_model(), speed_phase_model(mimo=True)
    assert speed_phase_model() is m1  # built once
    assert m1.state_names == ("w_R3", "w_C2") and m1.output_names == ("w_in", "w_out")
    assert m1.mv_names == ("dtau_Cl1",) and m2.mv_names == ("dtau_Cl1", "dtau_in")
    assert m1.md_names == ("tau_Cl3", "tau_in", "tau_out", "ff(tau_Cl1)")
    # the feedforward capacity acts through the clutch's own column; the engine MV through tau_in's
    assert np.allclose(m1.B_md[:, 3], m1.B[:, 0])
    assert np.allclose(m2.B[:, 1], m2.B_md[:, 1])
    assert m1.actuators[0] is not None and m2.actuators[1] is None
    # the clutch decelerates the input, the engine accelerates it
    assert m1.B[0, 0] < 0 < m2.B[0, 1]
    DisturbanceObserver(m1)  # detectable with the input and output speeds measured


def test_bad_set_ups():
    downshift = plan_shift("4", "3", 250.0, 150.0)
    law = PIDSpeedLaw(plan_for(ShiftScenario()), 0.4)
    path = OutputTorquePath(plan_for(ShiftScenario()), max_engine_torque=350.0)
    # every shift type runs the shared phases; only the planned output-torque path is a POUS's
    with pytest.raises(ShiftControlError, match=r"trajectory is for power-on upshifts; 4->3 .* is a PODS"):
        ShiftController(downshift, law, trajectory=path)
    with pytest.raises(ShiftControlError, match=r"trajectory is for power-on upshifts; the PODS 4->3"):
        MPCSpeedLaw(downshift, 0.4, mimo=True, trajectory=path)
    with pytest.raises(ShiftControlError, match=r"max_engine_torque 100.0 N m is below the input torque 250.0 N m"):
        MPCSpeedLaw(downshift, 0.4, mimo=True, max_engine_torque=100.0)
    with pytest.raises(ShiftControlError, match="Nc = 5 exceeds Np = 3"):
        MPCTuning(Np=3, Nc=5)
    with pytest.raises(ShiftControlError, match="r_clutch must be non-negative"):
        MPCTuning(r_clutch=-1.0)
    with pytest.raises(ShiftControlError, match="feedforward must be True or False"):
        MPCTuning(feedforward=1)
    with pytest.raises(ShiftControlError, match="law must have"):
        ShiftController(plan_for(ShiftScenario()), object())
    with pytest.raises(ExperimentError, match="unknown controller"):
        make_controller("LQR")
    with pytest.raises(ExperimentError, match="positive"):
        make_controller("pid", duration=0.0)
    with pytest.raises(ExperimentError, match=r"ramp takes no settings overrides, found \['torque_use'\]"):
        make_controller("ramp", overrides={"torque_use": 0.8})


def test_overrides_replace_one_setting_over_the_tuning_s():
    """``overrides`` change the named setting and nothing else: a larger torque share shortens a stretched profile."""
    base = make_controller("pid")
    more = make_controller("pid", overrides={"torque_use": 0.9})
    assert more.speed.torque_use == 0.9 and base.speed.torque_use == 0.7
    assert more.speed.gains == base.speed.gains and more.speed.landing_slip == base.speed.landing_slip


def test_the_calibrations_each_beat_the_pid_tuned_on_their_cost():
    """Heat weighted less (comfort), as the project's cost (default), more (low heat): each tuned the same
    way, each against the PID tuned on its cost.  Since the speed phase starts from the torque the gearbox
    carries (``OutputTorquePath.handover_drive``, d30f4e1) the three searches find about one point at 0.4 s
    (jerk 0.46 x, heat 0.80 x the PID's): the trade-off they moved along before collapsed there."""
    from bondshift.experiments import calibration_front

    rows = calibration_front((TARGET,))
    assert [r["calibration"] for r in rows] == ["comfort", "default", "low heat"]
    heat = [r["ratio_clutch_energy_J"] for r in rows]
    jerk = [r["ratio_peak_jerk_mps3"] for r in rows]
    assert max(jerk) < 0.55 and max(heat) < 0.82, (jerk, heat)
    assert max(jerk) - min(jerk) < 0.05 and max(heat) - min(heat) < 0.03, (jerk, heat)  # one point
    for r in rows:
        assert r["mimo_constraint_violations"] == r["pid_constraint_violations"] == 0
        assert abs(r["mimo_speed_phase_s"] - r["pid_speed_phase_s"]) <= 0.02


def test_the_prediction_model_cache_hits_for_equal_actuators():
    """Issue 13: a fresh actuator object per call must not miss the cache (it grew without bound)."""
    from gearbox_models.actuator import HydraulicActuator
    from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN
    from shift_control.prediction import _speed_phase_model, speed_phase_model

    pack = DEFAULT_POWERTRAIN.gearbox.pack("Cl1")
    first = speed_phase_model(None, 0.01, False, HydraulicActuator(clutch=pack))
    size = _speed_phase_model.cache_info().currsize
    assert speed_phase_model(None, 0.01, False, HydraulicActuator(clutch=pack)) is first
    assert speed_phase_model(None, 0.01, False) is first  # the default actuator is the same one
    assert _speed_phase_model.cache_info().currsize == size
