"""The vehicle from standstill: launch through the open converter, brake to a stop, hold; idle and stall."""

from __future__ import annotations

import numpy as np
import pytest

from bondshift.vehicle import (
    BRAKE,
    NEVER_LOCKUP,
    EngineStallError,
    IdleSpeedController,
    LockupSchedule,
    build_vehicle_plant,
    check_stall,
    engine_pedal,
    engine_torque_np,
    pedal_for_torque_np,
    run_vehicle,
)
from gearbox_models.powertrain import engine_torque_at, pedal_for_torque
from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN as P
from gearbox_models.vehicle_parameters import rpm

HOLD = 5.0  # [s] held at rest after the stop


class LaunchAndStop:
    """Held for 1 s, pedal 0.35 to 30 km/h, then brake 0.3 to a stop and hold."""

    def __init__(self):
        self.phase = "hold"
        self.stopped_at = None

    def __call__(self, s):
        if self.phase == "hold" and s.time >= 1.0:
            self.phase = "go"
        if self.phase == "go" and s.speed * 3.6 >= 30.0:
            self.phase = "brake"
        if self.phase == "brake" and s.held and self.stopped_at is None:
            self.stopped_at = s.time
        return (0.35, 0.0) if self.phase == "go" else (0.0, 0.3)


@pytest.fixture(scope="module")
def launch():
    driver = LaunchAndStop()
    run = run_vehicle(driver, 14.0, "1", lockup=NEVER_LOCKUP)
    return driver, run


def test_launch_from_rest_in_first_through_the_open_converter(launch):
    _, run = launch
    v, t = run.signal("f(vehicle)"), run.time
    assert np.max(v) * 3.6 == pytest.approx(30.0, abs=1.0)
    assert np.all(v[t < 1.0] == 0.0)  # held by the brake before the launch
    assert not any(s.element == "LU" for s in run.mode_switches)  # the lock-up stayed open
    w_e, w_t = run.signal("f(engine)"), run.signal("f(turbine)")
    assert np.max(w_e - w_t) > rpm(500.0)  # converter slip at the launch
    assert np.min(w_e - w_t) < -1.0  # coasting under the brake: the turbine overruns and drives the engine
    assert np.min(w_e) > rpm(P.stall_speed_rpm)


def test_stop_and_hold_without_drift_or_chatter(launch):
    driver, run = launch
    assert driver.stopped_at is not None and driver.stopped_at < 14.0 - HOLD
    v, t = run.signal("f(vehicle)"), run.time
    held = t >= driver.stopped_at
    assert t[-1] - driver.stopped_at >= HOLD
    assert np.max(np.abs(v[held])) < 1e-3
    assert np.max(np.abs(run.signal("f(wheels)")[held])) < 1e-3
    brake = run.switches_of(BRAKE)
    assert [(s.old, s.new) for s in brake] == [("locked", "slipping"), ("slipping", "locked")]
    assert len(run.mode_switches) <= 4
    # the engine settles back at idle under the idle control, the car creeping against the brake
    w_e = run.signal("f(engine)")
    assert abs(w_e[-1] - rpm(P.idle_speed_rpm)) < rpm(10.0)
    assert abs(run.signal(f"e({BRAKE})")[-1]) > 100.0  # the brake holds the creep torque


def test_energy_bookkeeping_of_the_drive(launch):
    _, run = launch
    e = run.energy
    assert e["engine_work_J"] > 1e4
    assert abs(e["residual_J"]) < 1e-6 * e["engine_work_J"]
    assert e["clutch_heat_J"][BRAKE] > 0.5 * 0.5 * P.vehicle_mass * (30 / 3.6) ** 2  # the brake took the kinetic energy
    assert e["converter_loss_J"] > 0


def test_the_engine_stalls_with_the_lockup_closed_at_rest():
    # a schedule that never opens it: no speed threshold and no engine floor
    always = LockupSchedule(min_gear=1, close_kmh=(0.0, 0.0), close_rate=3000.0, min_engine_rpm=0.0,
                            engine_hysteresis_rpm=0.0)
    with pytest.raises(EngineStallError, match=r"engine stalled at t = .* below the stall limit 400 rpm") as info:
        run_vehicle(lambda s: (0.0, 0.3), 3.0, "1", lockup=always)
    assert info.value.engine_speed_rpm < 400.0


def test_the_engine_floor_keeps_the_lockup_open_at_idle():
    # the same braked stop with the default engine floor (opens below 900 rpm, closes above 1100): at idle
    # (750 rpm) the lock-up never closes, and the engine does not stall
    floor = LockupSchedule(min_gear=1, close_kmh=(0.0, 0.0), close_rate=3000.0)
    run = run_vehicle(lambda s: (0.0, 0.3), 3.0, "1", lockup=floor)
    assert float(np.max(run.signal("cap(LU)"))) == 0.0
    assert float(np.min(run.signal("f(engine)"))) > rpm(P.stall_speed_rpm)


def test_check_stall_and_idle_control():
    check_stall(0.0, rpm(P.stall_speed_rpm + 1.0))
    with pytest.raises(EngineStallError, match="gear 1"):
        check_stall(2.5, rpm(300.0), context="gear 1")
    idle = IdleSpeedController()
    assert idle.torque(rpm(2000.0), 0.01) == 0.0  # above idle it does nothing
    assert idle.torque(rpm(650.0), 0.01) > 0.0
    assert engine_pedal(0.4, 0.0, rpm(2000.0)) == 0.4  # no idle torque: the driver's pedal
    for pedal, n in ((0.0, 750.0), (0.05, 900.0), (0.3, 2500.0), (1.0, 5000.0)):
        w = rpm(n)
        assert engine_torque_np(pedal, w) == pytest.approx(engine_torque_at(pedal, w), abs=1e-9)
        torque = engine_torque_at(pedal, w)
        assert pedal_for_torque_np(torque, w) == pytest.approx(pedal_for_torque(torque, w), abs=1e-12)
    assert pedal_for_torque_np(1e4, rpm(2000.0)) == 1.0 and pedal_for_torque_np(-1e4, rpm(2000.0)) == 0.0


def test_lockup_schedule_on_speed_and_pedal():
    s = LockupSchedule()
    assert not s.closed("1", 100.0, 0.2, False)  # launch gear: always the converter
    assert s.closed("3", 30.0, 0.0, False)
    assert not s.closed("3", 30.0, 0.5, False)  # a harder pedal closes it later
    assert s.closed("3", 16.0, 0.0, True) and not s.closed("3", 13.0, 0.0, True)  # hysteresis
    assert not s.closed("5", 120.0, 1.0, True)  # kick-down opens it
    with pytest.raises(ValueError):
        LockupSchedule(close_kmh=(50.0, 20.0))


def test_the_plant_has_the_brake():
    plant = build_vehicle_plant()
    assert BRAKE in plant.elements and plant.friction[BRAKE].static_ratio == P.brake_static_ratio


def test_held_on_a_hill_rolls_back_when_released_and_is_held_again():
    grade = 0.2  # [rad] steeper than the creep torque of 1st at idle can hold

    def driver(s):
        return (0.0, 0.0) if 1.0 <= s.time < 1.6 else (0.0, 0.3)

    run = run_vehicle(driver, 4.0, "1", grade=lambda t: grade, lockup=NEVER_LOCKUP)
    v, t = run.signal("f(vehicle)"), run.time
    assert np.min(v) < -0.1  # rolled back, the turbine turning backwards against the converter
    assert np.min(run.signal("f(turbine)")) < 0.0
    brake = run.switches_of(BRAKE)
    assert [(s.old, s.new) for s in brake] == [("locked", "slipping"), ("slipping", "locked")]
    assert np.max(np.abs(v[t > brake[-1].time])) < 1e-3
    assert abs(run.energy["residual_J"]) < 1e-6 * max(run.energy["engine_work_J"], 1.0)


def test_a_supervisor_overrides_the_command_and_changes_the_gear():
    from simulator import Command

    seen = []

    def override(meas, state, command):
        seen.append(state.gear)
        return Command({**command.inputs, "tau_int": 5.0}, command.capacity)

    ctl_run = run_vehicle(lambda s: (0.0, 0.3), 0.5, "1", override=override)
    assert np.all(ctl_run.signal("tau_int")[1:] == 5.0)
    assert set(seen) == {"1"}
    from bondshift.vehicle import VehicleController

    ctl = VehicleController(build_vehicle_plant(), lambda s: (0.0, 0.3), "1")
    ratio_1 = ctl.ratio
    ctl.set_gear("2")
    assert ctl.gear == "2" and ctl.ratio < ratio_1
    with pytest.raises(ValueError, match="unknown gear"):
        ctl.set_gear("9")


def test_creeps_forward_at_idle_when_the_brake_is_released():
    run = run_vehicle(lambda s: (0.0, 0.3 if s.time < 0.5 else 0.0), 6.0, "1", lockup=NEVER_LOCKUP)
    v, w_e = run.signal("f(vehicle)"), run.signal("f(engine)")
    assert 2.0 < v[-1] * 3.6 < 15.0  # the converter's creep torque moves the car at pedal 0
    assert np.all(np.diff(v[run.time > 0.6]) > -1e-3)  # accelerating towards the creep speed, no jerk back
    assert np.min(w_e) > rpm(P.idle_speed_rpm - 100.0)  # the idle control holds the engine near idle
    assert np.max(run.log["idle_torque"]) > 0.0


def test_the_engine_floor_has_hysteresis_and_a_checked_range():
    s = LockupSchedule()
    assert s.engine_allows(950.0, closed_now=True) and not s.engine_allows(850.0, closed_now=True)
    assert not s.engine_allows(1050.0, closed_now=False) and s.engine_allows(1150.0, closed_now=False)
    for bad in ({"min_engine_rpm": -1.0}, {"engine_hysteresis_rpm": -5.0}):
        with pytest.raises(ValueError, match="min_engine_rpm >= 0"):
            LockupSchedule(**bad)
