"""The coast-upshift path (shift_control.coast_upshift): shapes, bounds, end values, and the MIMO MPC along it."""

from __future__ import annotations

import numpy as np
import pytest
from plans import case_plan

from shift_control.coast_upshift import CoastFlareProfile, CoastUpshiftError, CoastUpshiftPath, coast_upshift_path
from shift_control.phases import ShiftType
from shift_control.pid_shift import PIDShiftSettings
from shift_control.trajectory import TrajectorySettings

FULL_LOAD = 350.0


def _plan(a="4", b="5", kind=ShiftType.PFUS):
    return case_plan(a, b, kind)


@pytest.fixture(scope="module")
def plan():
    return _plan()


@pytest.fixture()
def path(plan):
    return coast_upshift_path(plan, PIDShiftSettings(), TrajectorySettings(), max_engine_torque=FULL_LOAD)


def _flare(path, plan, T=1.5, car=None):
    car = (0.0, path.i_new, float("inf"), plan.input_speed_per_slip) if car is None else car
    return CoastFlareProfile.planned(60.0, -0.5, 0.3, T, None, T_in=path.T_in, J=path.J, mG=plan.input_speed_per_slip,
                                     i_old=path.i_old, P_new=path.P_new, L=path.rise_time,
                                     static_ratio=path.static_ratio, lowest=0.0,
                                     pre_cut=path.pre_cut, fractions=path.fractions, car=car)


def test_the_path_works_on_magnitudes_of_the_drag_and_the_old_and_new_levels(path, plan):
    assert plan.input_torque < 0 and path.T_in == pytest.approx(-plan.input_torque)
    assert path.i_old > path.i_new > 0 and path.P_new == pytest.approx(path.i_new * path.T_in)
    assert path.engine_bounds() == (-FULL_LOAD, path.T_in)
    ps = path.phase_settings()
    assert ps.reinst_time == path.t_r and ps.slip_band < 0.1 and ps.torque_threshold == 0.0


@pytest.mark.parametrize("coasting", [False, True])
def test_the_flare_lands_on_its_end_slip_with_zero_rate_within_the_engine_bounds(path, plan, coasting):
    G = plan.input_speed_per_slip
    car = (plan.output_acceleration, path.i_new, path.J_v, G) if coasting else None
    f = _flare(path, plan, car=car)
    assert f.duration > 1.5 and f.D >= 0.0  # 60 rad/s in 1.5 s asks more than the drag: lengthened, D' >= 0
    t = np.linspace(f.t_start - 0.05, f.t_end + 0.05, 4001)
    s, E, X = f.value(t), f.engine(t), f.clutch(t)
    assert f.value(f.t_start) == pytest.approx(60.0) and f.value(f.t_end) == pytest.approx(-0.5, abs=1e-9)
    assert np.max(np.abs(np.diff(s))) < 0.2 and np.max(np.abs(np.diff(E))) < 0.5 and np.max(np.abs(np.diff(X))) < 0.5
    assert abs(float(f.derivative(f.t_end - 1e-6))) < 1.0  # the raised engine lands the input at zero slip rate
    lo, hi = path.engine_bounds()
    assert E.min() >= lo - 1e-9 and E.max() <= hi + 1e-9 and 0.0 <= X.min() and X.max() < path.T_in
    if coasting:  # the car decelerates the more, the more the clutch brakes it
        assert plan.output_acceleration < 0 and np.isfinite(path.J_v)
        a = f.acceleration(t)
        assert np.all(np.diff(a)[np.diff(X) > 1e-9] < 0.0)
    else:
        assert np.all(np.diff(s) <= 1e-12)  # the input only falls towards the new gear


def test_the_handover_and_reinstatement_move_from_the_landing_level_to_the_new_gears_drag(path):
    path.tau_land = 0.3
    x_off = 0.4 * path.T_in
    path.start_torque_phase(1.0, 0.01, offgoing_capacity=x_off * path.k_off, oncoming_capacity=2.0)
    P0 = path.i_old * x_off - path.i_new * 2.0 / path.k_on
    assert path.output(1.0) == pytest.approx(P0)
    ts = 1.0 + np.linspace(0.0, path.rise_time, 200)
    P = np.array([path.output(t) for t in ts])
    assert np.all(np.diff(P) * np.sign(path.P_new - P0) >= -1e-9) and P[-1] == pytest.approx(path.P_new)
    lo, hi = path.engine_bounds()
    for t in ts[:20]:
        on, off, cut = path.torque_phase(t, 2.0, oncoming_capacity=30.0, offgoing_capacity=x_off * path.k_off)
        engine = -path.T_in - cut  # the real engine torque, the drag less the (negative) intervention
        assert on >= 2.0 and off >= 0.0 and -hi - 1e-9 <= engine <= -lo + 1e-9
    cuts = [path.reinstatement_cut(0.0, r) for r in np.linspace(0.0, 1.0, 51)]
    assert cuts[-1] == pytest.approx(0.0, abs=1e-9)  # back at the drag when REINST ends
    assert all(c <= 1e-9 for c in cuts)  # the engine is only raised above its drag
    assert np.max(np.abs(np.diff(cuts))) < 0.1 * path.T_in  # no step in the engine torque


def test_a_shift_that_is_not_a_coast_upshift_or_a_bad_setting_is_refused(plan):
    with pytest.raises(CoastUpshiftError, match=r"for power-off upshifts; 5->4 at .* is a PODS"):
        CoastUpshiftPath(_plan("5", "4", ShiftType.PODS), max_engine_torque=FULL_LOAD)
    with pytest.raises(CoastUpshiftError, match="handover_factor must be in"):
        CoastUpshiftPath(plan, max_engine_torque=FULL_LOAD, handover_factor=1.5)
    with pytest.raises(CoastUpshiftError, match="max_engine_torque must be a finite number >= 0"):
        CoastUpshiftPath(plan, max_engine_torque=float("nan"))


def test_the_mimo_mpc_completes_a_coast_upshift_along_the_path_with_no_violation():
    from bondshift.experiments import evaluate
    from bondshift.results import POINTS, scenario_of

    m = evaluate("mimo_mpc", scenario_of("4", "5", POINTS[ShiftType.PFUS][0]), 0.4)
    ctl = m["_controller"]
    assert m["oncoming_locked"] and m["offgoing_released"] and m["completed"]
    assert m["constraint_violations"] == 0 and m["solver_failures"] == 0 and m["phase_timeouts"] == 0
    assert isinstance(ctl.kickdown, CoastUpshiftPath) and ctl.law.kickdown is ctl.kickdown
    assert ctl.kickdown.flare is not None
    run = m["_run"].results
    cut = np.asarray(run.signals["tau_int"])
    assert np.all(np.isfinite(cut)) and cut.max() <= 1e-6  # power off: the engine is never cut below its drag
    assert np.isfinite(m["peak_jerk_mps3"]) and np.isfinite(m["clutch_energy_J"])


def test_no_coast_upshift_path_through_an_open_converter_nor_without_a_full_load_torque(plan):
    from shift_control.registry import ShiftContext, build

    def context(**kw):
        return ShiftContext(plan, capacity_limit={e: 741.0 for e in (plan.oncoming, plan.offgoing)}, **kw)

    closed = build("mimo_mpc", context(max_engine_torque=FULL_LOAD))
    opened = build("mimo_mpc", context(max_engine_torque=FULL_LOAD, lockup_open=True))
    unknown = build("mimo_mpc", context())
    assert isinstance(closed.kickdown, CoastUpshiftPath) and closed.machine.settings.slip_band == pytest.approx(
        closed.kickdown.phase_settings().slip_band)
    for ctl in (opened, unknown):
        assert ctl.kickdown is None and ctl.law.kickdown is None and ctl.machine.settings.reinst_time == 0.15


def test_the_path_is_a_choice_of_each_pairs_tuning():
    """A tuning whose search without the path reached the lower cost says ``planned = false`` and builds without it
    (1 -> 2 and 2 -> 3 PFUS, the type's default); the 4 -> 5's was found with the path and has it."""
    from shift_control.registry import ShiftContext, build
    from shift_control.tunings import default_tuning

    def built(a, b):
        p = _plan(a, b)
        return build("mimo_mpc", ShiftContext(p, capacity_limit={e: 741.0 for e in (p.oncoming, p.offgoing)},
                                              max_engine_torque=FULL_LOAD))

    assert not default_tuning("mimo_mpc", ShiftType.PFUS, shift=("1", "2")).planned
    assert default_tuning("mimo_mpc", ShiftType.PFUS, shift=("4", "5")).planned
    assert built("1", "2").kickdown is None and built("2", "3").kickdown is None
    assert isinstance(built("4", "5").kickdown, CoastUpshiftPath)
