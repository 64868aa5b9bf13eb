"""The actuator's time constant: identified from requests and measured capacity, compensated (issue 14)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from gearbox_models.actuator import DEFAULT_ACTUATOR, HydraulicActuator
from shift_control.actuator_adaptation import LagCompensator, identify_time_constant
from shift_control.errors import ShiftControlError

DT = 0.01


def _actuator(tau: float) -> HydraulicActuator:
    act = HydraulicActuator(parameters=replace(DEFAULT_ACTUATOR, time_constant=tau))
    act.reset(20.0)  # filled, at the kiss request
    return act


def _request(n: int = 60) -> np.ndarray:
    """A torque-phase-like request: a hold, a ramp to 250 N m, a hold, a fall to 150 N m [N m]."""
    t = np.arange(n) * DT
    return np.interp(t, [0.0, 0.05, 0.12, 0.35, 0.45, 1.0], [20.0, 20.0, 250.0, 250.0, 150.0, 150.0])


def _run(act: HydraulicActuator, requests) -> tuple[np.ndarray, np.ndarray]:
    """Requests sent at each sample and the capacity measured at it (before the sample's request acts)."""
    caps = []
    for u in requests:
        caps.append(act.capacity)
        act.step(u, DT)
    return np.asarray(requests, dtype=float), np.asarray(caps)


@pytest.mark.parametrize("tau", [0.03, 0.06, 0.09])
def test_time_constant_is_identified_from_requests_and_capacity(tau):
    act = _actuator(tau)
    u, c = _run(act, _request())
    est = identify_time_constant(u, c, DT, DEFAULT_ACTUATOR.dead_time, max_capacity=act.max_capacity,
                                 max_step=act.k_torque * DEFAULT_ACTUATOR.rate_limit * DT)
    assert est.identified and est.rows >= 10
    assert est.time_constant_s == pytest.approx(tau, rel=0.01)
    assert est.std_s < 0.002


def test_a_settled_or_short_record_identifies_nothing():
    act = _actuator(0.06)
    u, c = _run(act, np.full(30, 20.0))  # nothing moves: no information on the lag
    est = identify_time_constant(u, c, DT, DEFAULT_ACTUATOR.dead_time)
    assert not est.identified and est.rows == 0 and math.isinf(est.std_s)


def test_compensated_slow_actuator_follows_the_nominal_one():
    r = _request()
    nominal = _run(_actuator(DEFAULT_ACTUATOR.time_constant), r)[1]
    slow = _run(_actuator(0.06), r)[1]
    comp = LagCompensator(DT, DEFAULT_ACTUATOR.time_constant, 0.06)
    sent = [comp(x) for x in r]
    compensated = _run(_actuator(0.06), sent)[1]
    t = np.arange(len(r)) * DT

    def settled(y):  # first time after the ramp within 5 N m of its end
        return t[np.nonzero((t > 0.12) & (np.abs(y - 250.0) < 5.0))[0][0]]

    assert np.max(np.abs(slow - nominal)) > 50.0  # the lag x2 trails the ramp by tens of N m
    assert np.max(np.abs(compensated - nominal)) < 0.35 * np.max(np.abs(slow - nominal))
    assert settled(slow) - settled(nominal) > 0.08 and abs(settled(compensated) - settled(nominal)) < 0.025
    assert max(sent) > max(r)  # a lead: the request overshoots the ramp's end


def test_the_lead_does_not_amplify_fast_request_noise():
    comp = LagCompensator(DT, DEFAULT_ACTUATOR.time_constant, 0.06)
    noisy = 100.0 + 10.0 * (-1.0) ** np.arange(200)  # noise at the Nyquist frequency on a held request
    sent = np.array([comp(x) for x in noisy])[100:]
    assert np.max(np.abs(sent - 100.0)) < 13.0  # gain 1.16 (matching the whole request: 1.98)


def test_compensator_keeps_a_positive_request_positive_and_a_release_a_release():
    comp = LagCompensator(DT, DEFAULT_ACTUATOR.time_constant, 0.09, floor=1.0)
    comp(300.0)
    falling = [comp(x) for x in (5.0, 5.0, 5.0)]  # a fast fall: the raw lead would be negative
    assert min(falling) >= 1.0
    assert comp(0.0) == 0.0
    same = LagCompensator(DT, 0.03, 0.03)
    assert [same(x) for x in (20.0, 100.0, 50.0)] == pytest.approx([20.0, 100.0, 50.0])


def test_bad_values_are_typed_errors_naming_the_key():
    with pytest.raises(ShiftControlError, match="time_constant"):
        LagCompensator(DT, 0.03, -0.06)
    with pytest.raises(ShiftControlError, match="dt"):
        identify_time_constant([1.0], [1.0], 0.0, 0.01)
    with pytest.raises(ShiftControlError, match="one length"):
        identify_time_constant([1.0, 2.0], [1.0], DT, 0.01)
    with pytest.raises(ShiftControlError, match="finite"):
        identify_time_constant([1.0, math.nan], [1.0, 2.0], DT, 0.01)


def test_a_sequence_learns_the_lag_and_takes_the_heat_back():
    """Actuator lag x2, MIMO MPC, 3 shifts with 2 rpm noise: tau learnt, heat back within 1.1 x nominal."""
    from bondshift.adapt import run_sequence

    r = run_sequence("mimo_mpc", {"actuator_lag": 2.0, "speed_noise": 2.0}, 3)
    nom, s = r["nominal"], r["shifts"]
    assert s[0]["estimate"]["time_constant_s"] == pytest.approx(2 * DEFAULT_ACTUATOR.time_constant, rel=0.03)
    assert s[-1]["cell"]["time_constant_s"] == pytest.approx(2 * DEFAULT_ACTUATOR.time_constant, rel=0.03)
    assert s[0]["clutch_energy_J"] > 1.3 * nom["clutch_energy_J"]  # the first shift: not yet compensated
    assert s[-1]["clutch_energy_J"] < 1.1 * nom["clutch_energy_J"]
    assert all(x["completed"] and x["constraint_violations"] == 0 and x["phase_timeouts"] == 0 for x in s)
