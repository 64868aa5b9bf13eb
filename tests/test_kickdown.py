"""The kick-down path (shift_control.kickdown): its shapes, bounds and end values, and the MIMO MPC along it."""

from __future__ import annotations

import numpy as np
import pytest
from plans import case_plan

from shift_control.kickdown import FlareProfile, KickDownError, KickDownPath, kickdown_path, smoothstep
from shift_control.phases import ShiftType
from shift_control.pid_shift import PIDShiftSettings
from shift_control.trajectory import TrajectorySettings


def _plan(a="5", b="4", kind=ShiftType.PODS):
    return case_plan(a, b, kind)


@pytest.fixture(scope="module")
def plan():
    return _plan()


@pytest.fixture()
def path(plan):
    return kickdown_path(plan, PIDShiftSettings(), TrajectorySettings())


def _flare(path, plan, T=0.35, E1=None):
    G = plan.input_speed_per_slip
    return FlareProfile.planned(40.0, -0.5, 0.3, T, E1, T_in=path.T_in, J=path.J, mG=G, i_old=path.i_old,
                                P_new=path.P_new, L=path.rise_time, static_ratio=path.static_ratio,
                                lowest=(1.0 - path.cmax) * path.T_in, pre_cut=path.pre_cut,
                                fractions=path.fractions)


def test_the_flare_lands_on_its_end_slip_with_zero_rate_and_keeps_the_engine_within_its_bounds(path, plan):
    f = _flare(path, plan)
    t = np.linspace(f.t_start - 0.05, f.t_end + 0.05, 2001)
    s, E, X = f.value(t), f.engine(t), f.clutch(t)
    assert f.value(f.t_start) == pytest.approx(40.0) and f.value(f.t_end) == pytest.approx(-0.5, abs=1e-9)
    assert np.max(np.abs(np.diff(s))) < 0.2  # continuous: 2000 samples over 0.45 s, at most 0.2 rad/s apart
    assert np.max(np.abs(np.diff(E))) < 1.0 and np.max(np.abs(np.diff(X))) < 1.0
    assert abs(float(f.derivative(f.t_end - 1e-6))) < 1.0  # lands with (almost) zero slip rate
    assert abs(float(E[-1] - X[-1])) < 1e-9  # the engine absorbs the landing: no inertia torque left
    lo = (1.0 - path.cmax) * path.T_in
    assert E.min() >= lo - 1e-9 and E.max() <= path.T_in + 1e-9 and X.min() >= lo - 1e-9
    assert np.all(np.diff(s) <= 1e-12)  # the input only flares up towards the new gear


def test_a_flare_too_short_for_the_engine_cut_is_lengthened_or_refused(path, plan):
    long = _flare(path, plan, T=0.05)
    assert long.duration > 0.05 and long.D >= (1.0 - path.cmax) * path.T_in
    with pytest.raises(KickDownError, match="within the engine bounds"):
        FlareProfile.planned(40.0, -0.5, 0.3, 0.35, None, T_in=path.T_in, J=path.J, mG=plan.input_speed_per_slip,
                             i_old=path.i_old, P_new=path.P_new, L=path.rise_time, lowest=path.T_in)


def test_the_handover_and_reinstatement_rise_from_the_landing_level_to_the_new_gears_and_end_uncut(path):
    path.tau_land = 0.3
    path.start_torque_phase(1.0, 0.01, offgoing_capacity=100.0 * path.k_off, oncoming_capacity=0.0)
    assert path.output(1.0) == pytest.approx(path.i_old * 100.0)
    ts = 1.0 + np.linspace(0.0, path.rise_time, 200)
    P = np.array([path.output(t) for t in ts])
    assert np.all(np.diff(P) >= -1e-9) and P[-1] == pytest.approx(path.P_new)
    for t in ts[:20]:
        on, off, cut = path.torque_phase(t, 2.0, oncoming_capacity=30.0, offgoing_capacity=50.0 * path.k_off)
        assert on >= 2.0 and off >= 0.0 and 0.0 <= cut <= path.cmax * path.T_in + 1e-9
    cuts = [path.reinstatement_cut(0.0, r) for r in np.linspace(0.0, 1.0, 51)]
    assert cuts[-1] == pytest.approx(0.0, abs=1e-9)
    assert all(0.0 <= c <= path.cmax * path.T_in + 1e-9 for c in cuts)
    assert np.max(np.abs(np.diff(cuts))) < 0.1 * path.T_in  # no step in the engine torque


def test_the_release_starts_above_the_break_loose_point_and_ends_below_it(path, plan):
    class _Pid:  # what start_speed_phase reads of the law's SpeedPhasePID
        from controllers.profiles import SpeedProfile

        profile = SpeedProfile(40.0, -0.5, 0.4, 0.3)
        m, G, dt = 1.0, plan.input_speed_per_slip, 0.01

    assert path.start_speed_phase(0.3, 40.0, _Pid) == pytest.approx(0.4)
    carried = path.k_off * path.T_in
    first, _ = path.release_request(0.3, carried)
    last, cut = path.release_request(0.3 + path.release_time, carried)
    assert first > carried / path.static_ratio > last
    assert 0.0 <= cut <= path.cmax * path.T_in
    assert path.releasing(0.31, 40.0) and not path.releasing(0.31, 38.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"handover_factor": 1.5}, "handover_factor must be in"),
    ({"max_cut_fraction": 0.0}, "max_cut_fraction must be a finite number > 0"),
    ({"oncoming_margin": 0.5}, "oncoming_margin must be a finite number >= 1"),
    ({"release_time": float("nan")}, "release_time must be a finite number > 0"),
])
def test_bad_settings_are_refused_by_name(plan, kwargs, match):
    with pytest.raises(KickDownError, match=match):
        KickDownPath(plan, **kwargs)


def test_a_shift_that_is_not_a_kick_down_is_refused():
    with pytest.raises(KickDownError, match=r"for power-on downshifts; 3->4 at .* is a POUS"):
        KickDownPath(_plan("3", "4", ShiftType.POUS))
    assert smoothstep(-1.0) == 0.0 and smoothstep(0.5) == 0.5 and smoothstep(2.0) == 1.0


def test_the_mimo_mpc_completes_a_kick_down_along_the_path_with_no_violation():
    from bondshift.experiments import evaluate
    from bondshift.results import POINTS, scenario_of

    m = evaluate("mimo_mpc", scenario_of("5", "4", POINTS[ShiftType.PODS][0]), 0.4)
    ctl = m["_controller"]
    assert m["oncoming_locked"] and m["offgoing_released"] and m["completed"]
    assert m["constraint_violations"] == 0 and m["solver_failures"] == 0 and m["phase_timeouts"] == 0
    assert ctl.kickdown is not None and ctl.law.kickdown is ctl.kickdown and ctl.kickdown.flare is not None
    assert abs(m["speed_phase_s"] / m["cost_target_s"] - 1.0) <= 0.1
    run = m["_run"].results
    cut = np.asarray(run.signals["tau_int"])
    assert np.all(np.isfinite(cut)) and cut.min() >= -1e-9 and cut.max() <= ctl.kickdown.cmax * 200.0 + 1e-6
    assert np.isfinite(m["peak_jerk_mps3"]) and np.isfinite(m["clutch_energy_J"])


def test_no_kick_down_path_is_planned_through_an_open_converter_or_for_another_shift_type():
    from shift_control.registry import ShiftContext, build

    def context(p, **kw):
        return ShiftContext(p, max_engine_torque=300.0, capacity_limit={e: 741.0 for e in (p.oncoming, p.offgoing)},
                            **kw)

    plan = _plan()
    closed = build("mimo_mpc", context(plan))
    opened = build("mimo_mpc", context(plan, lockup_open=True))
    upshift = build("mimo_mpc", context(_plan("3", "4", ShiftType.POUS)))
    assert isinstance(closed.kickdown, KickDownPath) and closed.machine.settings.reinst_time == closed.kickdown.t_r
    assert opened.kickdown is None and opened.law.kickdown is None and opened.machine.settings.reinst_time == 0.15
    assert upshift.kickdown is None and upshift.trajectory is not None


def test_a_kick_down_below_the_torque_its_tuning_was_found_at_runs_without_the_path():
    # the PODS tunings are found at 120 and 200 N m: a light-pedal kick-down (the WLTC's 4 -> 3 at 27-47 N m) runs
    # the speed-phase law on the same weights without the path; a power-on upshift keeps its path at any torque
    from bondshift.experiments import plan_for
    from bondshift.scenarios import ShiftScenario
    from shift_control.registry import ShiftContext, build
    from shift_control.tunings import default_tuning

    def built(a, b, torque):
        p = plan_for(ShiftScenario(a, b, 2000.0, torque))
        return build("mimo_mpc", ShiftContext(p, max_engine_torque=300.0,
                                              capacity_limit={e: 741.0 for e in (p.oncoming, p.offgoing)}))

    lowest = default_tuning("mimo_mpc", ShiftType.PODS, shift=("4", "3")).input_torque_range[0]
    assert lowest == pytest.approx(120.0)
    assert isinstance(built("4", "3", lowest).kickdown, KickDownPath)
    light = built("4", "3", 0.5 * lowest)
    assert light.kickdown is None and light.law.kickdown is None
    assert light.law.tuning == default_tuning("mimo_mpc", ShiftType.PODS, shift=("4", "3")).objects()["tuning"]
    assert built("1", "2", 30.0).trajectory is not None
