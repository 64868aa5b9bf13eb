"""The planned output-torque trajectory of the MIMO shift, its slip profile and its torque inversions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bondshift.experiments import NOMINAL, make_controller, plan_for
from controllers.profiles import ProfileError, SpeedProfile, front_loaded, minimum_jerk
from shift_control.prediction import ModelInversion
from shift_control.trajectory import OutputTorquePath, StaticInversion, TrajectoryError, TrajectorySettings

PLAN = plan_for(NOMINAL)


# ----------------------------------------------------------------------------- front-loaded shape
@settings(max_examples=25, deadline=None)
@given(st.floats(2.0, 12.0))
def test_front_loaded_derivatives_match_finite_differences(p):
    tau = np.linspace(0.05, 0.95, 37)
    h = 1e-6
    for order in (0, 1, 2):
        numeric = (front_loaded(tau + h, p, order) - front_loaded(tau - h, p, order)) / (2 * h)
        assert np.allclose(numeric, front_loaded(tau, p, order + 1), rtol=1e-5, atol=1e-4 * p**3)


@settings(max_examples=25, deadline=None)
@given(st.floats(2.0, 12.0))
def test_front_loaded_ends_and_area(p):
    """0 -> 1 with zero rate at both ends; the slip-time integral is 2 / (p + 2)."""
    assert front_loaded(0.0, p) == 0.0 and front_loaded(1.0, p) == pytest.approx(1.0)
    assert front_loaded(0.0, p, 1) == 0.0 and front_loaded(1.0, p, 1) == 0.0
    tau = np.linspace(0.0, 1.0, 200001)
    area = np.trapezoid(1.0 - front_loaded(tau, p), tau)
    assert area == pytest.approx(2.0 / (p + 2.0), rel=1e-6)
    assert np.all(np.diff(front_loaded(tau, p)) >= -1e-15)  # monotone


def test_exponent_two_is_the_smoothstep_and_the_quintic_stays_the_default():
    tau = np.linspace(0, 1, 11)
    assert np.allclose(front_loaded(tau, 2.0), 3 * tau**2 - 2 * tau**3)
    quintic = SpeedProfile(10.0, 0.0, 0.4)
    assert np.allclose(quintic.value(0.4 * tau), 10.0 * (1 - minimum_jerk(tau)))
    assert quintic.slip_integral == 0.5


def test_front_loaded_profile_peaks_where_the_docstring_says():
    prof = SpeedProfile(75.0, 0.0, 0.4, exponent=4.0)
    t = np.linspace(0, 0.4, 40001)
    assert np.max(np.abs(np.gradient(prof.value(t), t))) == pytest.approx(prof.peak_rate, rel=1e-4)
    assert prof.slip_integral == pytest.approx(1 / 3)
    assert np.trapezoid(prof.value(t), t) == pytest.approx(75.0 * 0.4 / 3, rel=1e-6)


@pytest.mark.parametrize("p", [1.5, 0, -3, float("nan"), True, "4"])
def test_bad_exponents_are_refused(p):
    with pytest.raises(ProfileError, match="exponent"):
        SpeedProfile(1.0, 0.0, 0.4, exponent=p)


# ----------------------------------------------------------------------------- inversions
def test_static_inversion_hands_the_torque_over():
    """Oncoming empty: the old gear's output torque; oncoming at its static torque: the new gear's."""
    inv, T = StaticInversion(PLAN), 250.0
    k_on = abs(PLAN.oncoming_static)
    assert inv.torque_phase_engine(PLAN.from_ratio * T, 0.0) == pytest.approx(T)
    assert inv.torque_phase_engine(PLAN.to_ratio * T, k_on * T) == pytest.approx(T)
    clutch, engine = inv.speed_phase(PLAN.to_ratio * T, 0.0)
    assert clutch == pytest.approx(k_on * T) and engine == pytest.approx(T)


@pytest.mark.parametrize("T", [80.0, 250.0, 330.0])
def test_model_inversion_agrees_with_the_static_torques_at_rest(T):
    """With no acceleration the inversion of the derived modes gives the static torque factors."""
    model, static = ModelInversion(), StaticInversion(PLAN)
    for P, T1 in ((PLAN.from_ratio * T, 0.0), (PLAN.to_ratio * T, abs(PLAN.oncoming_static) * T),
                  (0.5 * (PLAN.from_ratio + PLAN.to_ratio) * T, 0.5 * abs(PLAN.oncoming_static) * T)):
        assert model.torque_phase_engine(P, T1, 0.0) == pytest.approx(static.torque_phase_engine(P, T1), rel=1e-9)
    assert np.allclose(model.speed_phase(PLAN.to_ratio * T, 0.0, 0.0), static.speed_phase(PLAN.to_ratio * T, 0.0),
                       rtol=1e-9)


def test_model_inversion_loads_the_clutch_with_the_decelerating_members():
    """Decelerating the input needs less engine torque and more clutch torque than the rigid estimate
    (the planetary members' inertia reacts on the output)."""
    model, static = ModelInversion(), StaticInversion(PLAN)
    P = PLAN.to_ratio * 250.0
    c_m, e_m = model.speed_phase(P, -300.0, 0.0)
    c_s, e_s = static.speed_phase(P, -300.0)
    assert c_m > c_s
    assert e_m < PLAN.to_ratio * 0 + 250.0 and e_s < 250.0


# ----------------------------------------------------------------------------- the path
def _path(**kwargs) -> OutputTorquePath:
    return OutputTorquePath(PLAN, TrajectorySettings(**kwargs), max_engine_torque=350.0, speed_time=0.4,
                            inversion=ModelInversion())


def test_path_levels_are_consistent_with_the_inversion():
    path = _path()
    a = float(path.output_acceleration(path.P_old))
    assert path.inversion.torque_phase_engine(path.P_old, 0.0, a) == pytest.approx(path.T_in)
    assert path.P_new < path.i_new * path.D_h < path.P_old
    assert path.D_end * path.i_new == pytest.approx(path.P_new)


def test_handover_ends_with_the_offgoing_released_and_the_engine_raised():
    path = _path(handover_time=0.1)
    path.start_torque_phase(0.0, 0.01)
    on, off, cut = path.torque_phase(0.0, 20.0, 20.0, 20.0)
    assert off > 0 and cut < 0  # the engine is raised as the oncoming clutch takes torque
    on, off, cut = path.torque_phase(0.2, 20.0, path.on_h, 20.0)
    # what is left for the offgoing clutch is the inertia torque the rigid 3rd gear would still
    # send through it: within a tenth of its static torque (the phase machine ends TORQUE there)
    assert on == pytest.approx(path.on_h) and off < 0.1 * abs(PLAN.offgoing_static) * path.T_in
    assert path.T_in - cut <= path.T_max


def test_boost_off_keeps_the_engine_at_the_drivers_torque_level():
    path = _path(boost=False)
    assert path.D_h == pytest.approx(path.D_end)


def test_speed_phase_drive_falls_to_the_new_gears_level():
    path = _path(path_exponent=2.0)
    path.start_speed_phase(1.0, 330.0, 0.4, 0.9)
    d = path.drive(np.array([0.9, 1.0, 1.18, 1.36, 2.0]))
    assert d[0] == d[1] == pytest.approx(330.0)
    assert d[-1] == pytest.approx(path.D_end) and d[-2] == pytest.approx(path.D_end)
    assert d[1] > d[2] > d[3]
    lo, hi = path.engine_bounds()
    assert lo == pytest.approx(0.2 * path.T_in) and hi == 350.0
    # the floor holds on the torque the engine gives too, where that is above the plan's (never below it)
    assert path.engine_bounds(1.1 * path.T_in) == (pytest.approx(0.2 * 1.1 * path.T_in), 350.0)
    assert path.engine_bounds(0.9 * path.T_in)[0] == pytest.approx(lo)


def test_the_reinstatement_fades_the_cut_within_the_engines_present_floor():
    path = _path()
    cut0 = 0.8 * path.T_in  # the cut at lock-up: the limit of the torque planned on
    assert path.reinstatement_cut(cut0, 0.0) == pytest.approx(cut0)
    assert path.reinstatement_cut(cut0, 0.5) == pytest.approx(0.5 * cut0)
    assert path.reinstatement_cut(cut0, 1.0) == pytest.approx(0.0, abs=1e-12)
    # an engine giving 10 % less after the lock is cut by at most down to the floor (1 - c_max) of the plan's torque
    now = 0.9 * path.T_in
    assert path.reinstatement_cut(cut0, 0.0, now) == pytest.approx(now - 0.2 * path.T_in)
    assert path.reinstatement_cut(cut0, 0.9, now) == pytest.approx(path.reinstatement_cut(cut0, 0.9))
    assert path.reinstatement_cut(cut0, 0.0, -5.0) == 0.0


@pytest.mark.parametrize("kwargs, match", [
    ({"handover_time": 0.0}, "handover_time"),
    ({"handover_time": float("inf")}, "handover_time"),
    ({"exponent": 1.0}, "exponent"),
    ({"boost": 1}, "boost"),
    ({"path_exponent": 0.5}, "path_exponent"),
    ({"reinstatement_time": 0.0}, "reinstatement_time must be a positive number, found 0.0"),
    ({"reinstatement_time": float("nan")}, "reinstatement_time"),
])
def test_bad_trajectory_settings(kwargs, match):
    with pytest.raises(TrajectoryError, match=match):
        TrajectorySettings(**kwargs)


def test_path_refuses_what_it_cannot_do():
    with pytest.raises(TrajectoryError, match="below the input torque"):
        OutputTorquePath(PLAN, max_engine_torque=100.0)
    with pytest.raises(TrajectoryError, match="ShiftPlan"):
        OutputTorquePath("3->4", max_engine_torque=350.0)
    with pytest.raises(TrajectoryError, match="TrajectorySettings"):
        OutputTorquePath(PLAN, {"handover_time": 0.1}, max_engine_torque=350.0)


def test_the_mimo_controller_and_its_pid_twin_share_one_path():
    mimo = make_controller("mimo_mpc", NOMINAL, 0.4)
    twin = make_controller("pid_trajectory", NOMINAL, 0.4)
    assert mimo.trajectory is mimo.law.trajectory and twin.trajectory is twin.law.trajectory
    assert make_controller("mimo_mpc", NOMINAL, 0.4, trajectory=False).trajectory is None
    assert getattr(make_controller("pid", NOMINAL, 0.4), "trajectory", None) is None
