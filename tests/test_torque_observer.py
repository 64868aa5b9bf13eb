"""The torque observer: clutch and output torques from the derived modes agree with the simulated plant's."""

from dataclasses import replace

import numpy as np
import pytest

from bondshift.compare import make_controller
from bondshift.results import POINTS, scenario_of
from bondshift.scenarios import output_speed_signal, run_shift
from shift_control.phases import ShiftType
from shift_control.speed_laws import SignalNames
from shift_control.torque_observer import TorqueObserver, TorqueObserverError


def _observed(a, b, kind, gearbox="", controller="mimo_mpc", noise=0.0, **options):
    sc = replace(scenario_of(a, b, POINTS[ShiftType(kind)][0], gearbox), speed_noise_rpm=noise,
                 noise_draw=100 if noise else 0)
    sig = SignalNames(output_speed=output_speed_signal(sc.params.gearbox),
                      output_torque_scale=1.0 / sc.params.final_drive_ratio)
    measured = run_shift(sc, make_controller(controller, sc, sc.pedal, {}), controller)
    obs = TorqueObserver(make_controller(controller, sc, sc.pedal, {}), sc.params, signals=sig, **options)
    return measured, run_shift(sc, obs, controller), obs


def _errors(run, obs):
    """Largest |estimate - plant| [N m] of (T_on, T_off, T_out) per phase."""
    tr = np.array(obs.trace)
    out = {}
    for ph in run.results.phases:
        w = (tr[:, 0] >= ph.start) & (tr[:, 0] < ph.end)
        out[ph.name] = tuple(float(np.max(np.abs(tr[w, i] - tr[w, i + 3]))) for i in (1, 2, 3))
    return out


@pytest.mark.parametrize(("a", "b", "kind", "gearbox"), [
    ("3", "4", "POUS", ""), ("4", "3", "PODS", ""), ("3", "2", "PFDS", ""), ("5", "6", "POUS", "zf-8hp70"),
])
def test_with_the_output_torque_measured_the_clutch_torques_are_the_plants(a, b, kind, gearbox):
    """The reaction of a locked element from its derived mode, given the engine torque, the slipping element's
    capacity and the output torque, is the simulated clutch torque: the shift runs as on the plant's torques."""
    measured, observed, obs = _observed(a, b, kind, gearbox, output_torque=False)
    errors = _errors(observed, obs)
    assert errors["TORQUE"][1] < 1e-6 and errors["PREP"][1] < 1e-6  # the offgoing element, locked
    assert observed.metrics["peak_jerk_mps3"] == pytest.approx(measured.metrics["peak_jerk_mps3"], rel=1e-9)
    assert observed.metrics["clutch_energy_J"] == pytest.approx(measured.metrics["clutch_energy_J"], rel=1e-9)


def test_without_a_torque_sensor_the_output_torque_comes_from_the_accelerations():
    """Exact speeds: the offgoing torque in the torque phase within 3 N m of the plant's (of about 140 at its start),
    the output torque within 10 N m there; the shift completes."""
    _, observed, obs = _observed("3", "4", "POUS", output_torque=True, window=2)
    errors = _errors(observed, obs)
    assert errors["TORQUE"][1] < 3.0 and errors["TORQUE"][2] < 10.0
    assert observed.metrics["peak_jerk_mps3"] < 3.0


def test_bad_settings_and_missing_signals_are_named():
    sc = scenario_of("3", "4", POINTS[ShiftType.POUS][0])
    ctl = make_controller("pid", sc, sc.pedal, {})
    with pytest.raises(TorqueObserverError, match=r"window must be an integer >= 2 \(speed samples\), found 1"):
        TorqueObserver(ctl, sc.params, window=1)
    with pytest.raises(TorqueObserverError, match=r"slip_band must be positive, found 0\.0"):
        TorqueObserver(ctl, sc.params, slip_band=0.0)
    with pytest.raises(TorqueObserverError, match=r"controller must be a shift controller \(with 'plan'\), found int"):
        TorqueObserver(3, sc.params)
    obs = TorqueObserver(ctl, sc.params)
    with pytest.raises(TorqueObserverError, match=r"needs the measurement's 'e\(engine_torque\)' \(the engine"):
        obs.torques(0.0, {})
