"""Online estimation inside the shift (issue 14, item 1): the estimator converges to the plant's errors."""

import math
from dataclasses import replace

import pytest

from bondshift.adapt import estimator_model
from bondshift.experiments import NOMINAL, make_controller, plan_for
from bondshift.scenarios import ScenarioError, output_speed_signal, run_shift
from shift_control.estimation import (
    EstimatingController,
    EstimatorError,
    EstimatorSettings,
    FrictionTorqueEstimator,
)


def _estimate(friction: float, torque_estimate: float, noise: float = 0.0):
    plant = replace(NOMINAL, friction_scale=friction, torque_estimate_scale=torque_estimate, speed_noise_rpm=noise)
    belief = replace(NOMINAL, engine_torque=NOMINAL.engine_torque * torque_estimate)
    est = FrictionTorqueEstimator(estimator_model(belief, plan_for(belief)),
                                  settings=EstimatorSettings(speed_noise=max(noise, 0.5) * math.pi / 30))
    ctl = EstimatingController(make_controller("mimo_mpc", belief, 0.4), est, online=False,
                               output_speed=output_speed_signal(plant.params.gearbox))
    run_shift(plant, ctl, "mimo_mpc")
    return est, ctl


def test_estimates_converge_to_the_plant_errors_with_sensor_noise():
    est, ctl = _estimate(0.8, 1.2, noise=2.0)
    assert est.rows[0] >= 1 and est.rows[1] >= 3  # old-gear and speed-phase rows
    assert est.beta == pytest.approx(1 / 1.2, abs=0.05)
    assert est.mu == pytest.approx(0.8, abs=0.05)
    tr = est.trace()
    assert tr["std_mu"][-1] < 0.5 * tr["std_mu"][0]  # the uncertainty shrinks as the rows come in
    obs = ctl.observation()
    assert obs.completed and obs.flare_rpm > 15  # the uncorrected shift flares: what adaptation learns from


def test_nominal_plant_is_estimated_as_nominal():
    est, _ = _estimate(1.0, 1.0)
    assert est.beta == pytest.approx(1.0, abs=0.02) and est.mu == pytest.approx(1.0, abs=0.03)


def test_bad_settings_and_scenario_values_are_typed_errors_naming_the_key():
    with pytest.raises(EstimatorError, match="window"):
        EstimatorSettings(window=0)
    with pytest.raises(EstimatorError, match="speed_noise"):
        EstimatorSettings(speed_noise=-1.0)
    for key, value in (("friction_scale", -0.2), ("actuator_lag_scale", 0.0), ("speed_noise_rpm", -1.0),
                       ("fill_volume_scale", 0.0), ("torque_estimate_scale", float("nan")), ("friction_spread", 0.6)):
        with pytest.raises(ScenarioError, match=key):
            replace(NOMINAL, **{key: value})


def test_pack_spread_is_seeded_and_within_its_range():
    a = replace(NOMINAL, friction_spread=0.2, seed=3).pack_friction_scales
    assert a == replace(NOMINAL, friction_spread=0.2, seed=3).pack_friction_scales
    assert a != replace(NOMINAL, friction_spread=0.2, seed=4).pack_friction_scales
    assert all(0.8 <= v <= 1.2 for v in a.values())


def _light_upshift(max_cut_fraction):
    """The learning drive's 2 -> 3 at pedal 0.2 (70 N m) by a TCU whose belief of the engine is 5 % high."""
    from bondshift.adapt import T_START, controller_for, shift_scenario

    plant = shift_scenario("2-3", "POUS", speed=2000, pedal=0.2)
    belief = replace(plant, engine_torque=1.05 * plant.engine_torque)
    est = FrictionTorqueEstimator(estimator_model(belief, plan_for(belief)), prior=(1.05, 1.0),
                                  prior_std=(0.033, 0.05))
    inner = controller_for("mimo_mpc", belief, plant.pedal, {"speed_time": 0.4, "t_start": T_START})
    ctl = EstimatingController(inner, est, online=False, output_speed=output_speed_signal(plant.params.gearbox),
                               max_cut_fraction=max_cut_fraction)
    res = run_shift(plant, ctl, "mimo_mpc").results
    engine = res["tau_engine"] + res["tau_int"]  # the engine's torque before the cut, at each sample
    return ctl, max(float(c / e) for c, e in zip(res["tau_int"], engine, strict=True) if e > 1.0)


def test_the_cut_is_bounded_on_the_torque_estimate_s_lower_bound():
    # planned on a belief 5 % high the controller's own limit (79.2 % of the belief) cuts the true engine by more
    # than 80 %; bounded at 79.2 % of the torque at beta - 2 sigma (1.05 - 0.066) it stays below 79.2 % of it
    unbounded, share = _light_upshift(None)
    assert share > 0.80 and unbounded.cut_bounded == 0
    bounded, share = _light_upshift(0.792)
    assert bounded.cut_bounded > 0 and share < 0.792
    assert bounded.cut_limit(100.0) == pytest.approx(0.792 * 100.0 * (1 - 2 * 0.033 / 1.05))
    assert bounded.inner.machine.done and bounded.inner.machine.timeouts == 0


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"max_cut_fraction": 1.2}, r"max_cut_fraction must be in \(0, 1\) \(a share of the engine's torque\), found 1.2"),
    ({"max_cut_fraction": 0.0}, r"max_cut_fraction must be in \(0, 1\)"),
    ({"max_cut_fraction": 0.8, "cut_sigmas": -1.0}, r"cut_sigmas must be >= 0, found -1.0"),
])
def test_bad_cut_bounds_are_refused(kwargs, match):
    est = FrictionTorqueEstimator(estimator_model(NOMINAL, plan_for(NOMINAL)))
    with pytest.raises(EstimatorError, match=match):
        EstimatingController(make_controller("pid", NOMINAL, 0.4), est, output_speed="f(output)", **kwargs)
