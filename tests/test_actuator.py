"""Hydraulic clutch actuator of gearbox_models.actuator: fill, lag, dead time, limits, linear model."""

import math

import numpy as np
import pytest

from gearbox_models.actuator import (
    DEFAULT_ACTUATOR,
    RELEASE_REQUEST,
    ActuatorInputError,
    ActuatorParameterError,
    ActuatorParameters,
    HydraulicActuator,
    pressure_from_torque,
    torque_from_pressure,
    torque_per_pascal,
)
from gearbox_models.parameters import ClutchPack

P = DEFAULT_ACTUATOR
ENGAGE = P.dead_time + P.fill_time  # first capacity of an empty clutch, 0.13 s


def run(act, requests, dt):
    """Capacities after each step (at times dt, 2 dt, ...), and the pressures."""
    caps, pressures = [], []
    for r in requests:
        caps.append(act.step(r, dt))
        pressures.append(act.pressure)
    return np.array(caps), np.array(pressures)


def times(n, dt):
    return dt * np.arange(1, n + 1)


def test_defaults_and_conversions():
    assert (P.fill_time, P.kiss_pressure, P.time_constant, P.dead_time, P.rate_limit) == (
        0.12, 0.2e6, 0.030, 0.010, 20e6,
    )
    pack = ClutchPack()
    k = torque_per_pascal(pack)
    assert k * pack.p_max == pytest.approx(pack.max_dynamic_torque)
    assert torque_from_pressure(0.1e6, pack) == 0.0  # below the kiss point
    assert torque_from_pressure(P.kiss_pressure + 1e6, pack) == pytest.approx(k * 1e6)
    assert pressure_from_torque(torque_from_pressure(0.9e6, pack), pack) == pytest.approx(0.9e6)
    act = HydraulicActuator()
    assert act.max_capacity == pytest.approx(741.12, abs=0.01)
    assert act.capacity == 0.0 and not act.is_filled and act.fill_fraction == 0.0


def test_step_response_fill_dead_time_and_time_constant():
    dt, request = 1e-3, 200.0
    act = HydraulicActuator()
    caps, _ = run(act, [request] * 400, dt)
    t = times(400, dt)
    assert np.all(caps[t <= ENGAGE + 1e-9] == 0.0)  # dead time + fill: no capacity
    assert caps[t > ENGAGE + 1e-9][0] > 0.0
    t63 = t[np.argmax(caps >= (1 - math.exp(-1)) * request)]
    assert t63 == pytest.approx(ENGAGE + P.time_constant, abs=dt)
    assert caps[-1] == pytest.approx(request, rel=1e-3)
    assert act.is_filled


def test_no_capacity_during_fill_and_fill_progress():
    act = HydraulicActuator()
    dt = 2e-3
    for _ in range(round(P.dead_time / dt)):
        assert act.step(500.0, dt) == 0.0
        assert act.fill_fraction == 0.0  # the valve has not seen the request yet
    fractions = []
    for _ in range(round(P.fill_time / dt)):
        assert act.step(500.0, dt) == 0.0
        fractions.append(act.fill_fraction)
    assert np.all(np.diff(fractions) > 0) and act.is_filled
    assert act.pressure == pytest.approx(P.kiss_pressure)
    assert act.step(500.0, dt) > 0.0


def test_rate_limit_respected_per_step():
    dt = 1e-3
    act = HydraulicActuator(request_torque=1e-3)  # filled, at the kiss point
    caps, pressures = run(act, [700.0] * 200 + [1.0] * 200, dt)
    dp = np.diff(np.concatenate([[P.kiss_pressure], pressures]))
    assert np.all(np.abs(dp) <= P.rate_limit * dt * (1 + 1e-12))
    assert np.isclose(np.abs(dp), P.rate_limit * dt).sum() > 20  # the limit is active (both ways)
    assert np.all(np.abs(np.diff(caps)) <= act.k_torque * P.rate_limit * dt * (1 + 1e-12))


@pytest.mark.parametrize("round_off", [8.9e-16, 1e-9, RELEASE_REQUEST])
def test_a_request_of_round_off_releases_as_zero_does(round_off):
    """A controller's zero computed in floating point (a QP at its bound) drains the clutch as 0 does.

    Seen in the MIMO MPC's 8HP 6 -> 5 coast downshift: 8.9e-16 N m held the oncoming clutch at
    its kiss pressure where 0 drained it, and the shift's peak jerk moved by 20 % with the last
    bits of the engine speed.
    """
    dt = 1e-2
    held = [300.0] * 20
    zero = run(HydraulicActuator(request_torque=300.0), held + [0.0] * 60, dt)
    tiny = run(HydraulicActuator(request_torque=300.0), held + [round_off] * 60, dt)
    np.testing.assert_array_equal(tiny[0], zero[0])
    np.testing.assert_array_equal(tiny[1], zero[1])
    kept = run(HydraulicActuator(request_torque=300.0), held + [10 * RELEASE_REQUEST] * 60, dt)
    assert kept[1][-1] == pytest.approx(P.kiss_pressure, rel=1e-6)  # a real request holds the kiss point
    assert zero[1][-1] < P.kiss_pressure  # where a release drains


def test_saturation_at_max_capacity():
    act = HydraulicActuator()
    caps, pressures = run(act, [5000.0] * 600, 5e-3)
    assert np.all((caps >= 0.0) & (caps <= act.max_capacity))
    assert caps[-1] == pytest.approx(act.max_capacity, rel=1e-9)
    assert pressures.max() <= P.kiss_pressure + act.clutch.p_max * (1 + 1e-12)
    # negative requests are "open"
    assert HydraulicActuator().step(-100.0, 1e-3) == 0.0


def _linear_response(model, u, x0, u_before):
    """:math:`x_{k+1} = a x_k + b u_{k-d}` with ``u_before`` as the input before ``u`` starts."""
    a, b, d = model
    x, out = x0, []
    for k in range(len(u)):
        x = a * x + b * (u[k - d] if k >= d else u_before)
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("dt", [1e-3, 2e-3, 5e-3])
def test_linear_model_matches_filled_step_response(dt):
    act = HydraulicActuator(request_torque=100.0)  # filled, steady at 100 N m
    assert act.capacity == pytest.approx(100.0)
    step = 250.0
    assert step - 100.0 < act.linear_step_limit  # rate limit inactive
    u = np.array([step] * round(0.3 / dt))
    caps, _ = run(act, u, dt)
    model = act.linear_model(dt)
    assert model.delay_steps == round(P.dead_time / dt)
    assert model.a == pytest.approx(math.exp(-dt / P.time_constant)) and model.a + model.b == pytest.approx(1.0)
    expected = _linear_response(model, u, x0=100.0, u_before=100.0)
    np.testing.assert_allclose(caps, expected, rtol=1e-10, atol=1e-9)


def test_linear_model_with_fill_matches_response_from_rest():
    dt = 1e-3
    act = HydraulicActuator()
    u = np.full(300, 200.0)
    caps, _ = run(act, u, dt)
    model = act.linear_model(dt, include_fill=True)
    assert model.delay_steps == round(ENGAGE / dt)
    np.testing.assert_allclose(caps, _linear_response(model, u, x0=0.0, u_before=0.0), rtol=1e-10, atol=1e-9)
    _, _, d = model  # unpacks like a tuple
    assert d == 130


def test_refill_after_release():
    dt = 1e-3
    act = HydraulicActuator()
    run(act, [200.0] * 400, dt)
    caps, _ = run(act, [0.0] * 400, dt)  # release: pressure falls, the chamber drains
    assert caps[-1] == 0.0 and act.fill_fraction == 0.0
    n_dead = round(P.dead_time / dt)
    assert np.all(np.diff(caps[n_dead:]) <= 1e-12)  # falls once the valve sees the release
    caps, _ = run(act, [200.0] * 300, dt)  # a full fill again
    t = times(300, dt)
    assert np.all(caps[t <= ENGAGE + 1e-9] == 0.0) and caps[t > ENGAGE + 1e-9][0] > 0.0


def test_partial_drain_refills_in_proportion():
    dt = 1e-3
    act = HydraulicActuator(request_torque=150.0)
    to_kiss = P.time_constant * math.log(act.pressure / P.kiss_pressure)  # lag to the kiss point (no rate limit)
    n = round((P.dead_time + to_kiss + 0.5 * P.drain_time) / dt)
    run(act, [0.0] * n, dt)
    assert act.fill_fraction == pytest.approx(1 - (n * dt - P.dead_time - to_kiss) / P.drain_time, abs=1e-9)
    # the release is still in the delay line: the chamber drains for one more dead time
    refill = (n * dt - to_kiss) / P.drain_time * P.fill_time
    caps, _ = run(act, [150.0] * 200, dt)
    t = times(200, dt)
    assert np.all(caps[t <= P.dead_time + refill - 1e-9] == 0.0)
    assert np.all(caps[t >= P.dead_time + refill + dt] > 0.0)


def test_short_release_keeps_the_clutch_filled():
    dt = 1e-3
    act = HydraulicActuator(request_torque=300.0)
    run(act, [0.0] * 5, dt)
    caps, _ = run(act, [300.0] * 30, dt)
    assert act.is_filled and np.all(caps > 0.0)


def test_dt_independence():
    request = [150.0] * 300 + [0.0] * 80 + [150.0] * 300 + [120.0] * 100  # in ms
    fine, _ = run(HydraulicActuator(), np.repeat(request, 1), 1e-3)
    coarse, _ = run(HydraulicActuator(), np.repeat(request, 1)[::2], 2e-3)
    np.testing.assert_allclose(coarse, fine[1::2], rtol=0, atol=1e-6)
    assert fine.max() > 100.0  # the comparison covers a real response


def test_reset_restores_the_initial_state():
    act = HydraulicActuator()
    first, _ = run(act, [300.0] * 200, 1e-3)
    act.reset()
    assert act.time == 0.0 and act.capacity == 0.0 and not act.is_filled
    again, _ = run(act, [300.0] * 200, 1e-3)
    np.testing.assert_array_equal(first, again)
    act.reset(250.0)
    assert act.capacity == pytest.approx(250.0) and act.step(250.0, 1e-3) == pytest.approx(250.0)


def test_fractional_dead_time_interpolates():
    act = HydraulicActuator(parameters=ActuatorParameters(dead_time=0.0105), request_torque=100.0)
    dt = 1e-3
    run(act, [100.0] * 20, dt)
    caps, _ = run(act, [250.0] * 40, dt)  # request steps at t = 20 ms
    np.testing.assert_allclose(caps[:10], 100.0)
    # at t = 30 ms the line is read at 19.5 ms: half-way between 100 and 250
    a = math.exp(-dt / P.time_constant)
    assert caps[10] == pytest.approx(100.0 + (1 - a) * 75.0)
    assert caps[11] == pytest.approx(a * caps[10] + (1 - a) * 250.0)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("time_constant", 0.0),
        ("time_constant", -0.03),
        ("dead_time", 0.0),
        ("fill_time", math.nan),
        ("kiss_pressure", -1.0),
        ("rate_limit", math.inf),
        ("drain_time", "slow"),
    ],
)
def test_bad_parameters(field, value):
    with pytest.raises(ActuatorParameterError, match=rf"hydraulic actuator, {field}: must be") as info:
        ActuatorParameters(**{field: value})
    assert info.value.parameter == field and isinstance(info.value, ValueError)


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf, None])
def test_bad_step(dt):
    act = HydraulicActuator()
    with pytest.raises(ActuatorInputError, match="hydraulic actuator, dt"):
        act.step(100.0, dt)
    with pytest.raises(ActuatorInputError, match="hydraulic actuator, dt"):
        act.linear_model(dt)


@pytest.mark.parametrize("request_torque", [math.nan, "full", None])
def test_bad_request(request_torque):
    act = HydraulicActuator()
    with pytest.raises(ActuatorInputError, match="hydraulic actuator, request_torque"):
        act.step(request_torque, 1e-3)
    assert act.time == 0.0  # nothing advanced
