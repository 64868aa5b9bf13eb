"""The first scenario: a 3 -> 4 power-on upshift on the full powertrain, driven by ramps."""

import numpy as np
import pytest

from bondshift.scenarios import ShiftScenario, build_plant, run_shift
from gearbox_models.vehicle_parameters import PowertrainParameterError, PowertrainParameters


@pytest.fixture(scope="module")
def run():
    return run_shift(ShiftScenario(duration=1.5))


def test_the_shift_completes_into_fourth(run):
    switches = [(s.element, s.new) for s in run.raw.mode_switches]
    assert ("gearbox.Cl3", "slipping") in switches  # offgoing released
    assert ("gearbox.Cl1", "locked") in switches  # oncoming synchronised
    final = max(run.raw.samples_per_mode, key=lambda k: k.count("Cl1"))
    assert "gearbox.Cl1" in final and "gearbox.Cl2" in final and "gearbox.Cl3" not in final
    # engine speed ends near the 4th-gear speed: ratio 4th/3rd of the derived gears
    w = run.results["w_engine_rpm"]
    v = run.results["v_kmh"]
    ratio_34 = 1.1793 / 1.7105
    assert w[-1] / v[-1] == pytest.approx(w[0] / v[0] * ratio_34, rel=2e-3)


def test_no_chatter(run):
    assert len(run.raw.mode_switches) <= 3, run.raw.mode_switches


def test_energy_balance_closes_over_the_shift(run):
    """Engine work = clutch heat + converter loss + road load + change of stored energy, to 1e-6."""
    e = run.raw.energy
    non_storage = sum(v for k, v in e.items() if _is_non_storage(k))
    delta = run.raw.energy_final_stored - run.raw.energy_initial_stored
    engine_work = -e["E(engine_torque)"]
    assert engine_work > 0
    assert abs(delta + non_storage) / engine_work < 1e-6


def test_energy_report_by_category(run):
    from bondshift.scenarios import energy_report

    rep = energy_report(run.raw, build_plant())
    assert rep["engine_work_J"] > 0 and rep["road_load_J"] > 0 and rep["converter_loss_J"] == pytest.approx(0, abs=1e-6)
    assert rep["clutch_heat_J"]["Cl1"] > 0
    assert abs(rep["residual_J"]) / rep["engine_work_J"] < 1e-6
    assert abs(rep["other_J"]) < 1e-6 * rep["engine_work_J"]


def _is_non_storage(key):
    plant = build_plant()
    name = key[2:-1]
    return name not in plant.storage


def test_clutch_heat_is_in_the_expected_range(run):
    heat = run.metrics["clutch_energy_by_element_J"]
    assert heat["Cl1"] > 500  # the oncoming clutch slips through the speed phase
    assert run.metrics["clutch_energy_J"] < 20e3  # "a few kJ per shift at this torque"
    assert run.raw.energy["E(gearbox.Cl1)"] == pytest.approx(heat["Cl1"], rel=0.05)


def test_metrics_are_reported(run):
    m = run.metrics
    for key in ("torque_phase_s", "speed_phase_s", "shift_time_s", "peak_jerk_mps3", "rms_jerk_mps3",
                "vdv_mps175", "clutch_energy_J", "output_torque_dip_pct", "constraint_violations"):
        assert key in m and np.isfinite(m[key]), key
    assert m["speed_phase_s"] > 0 and m["torque_phase_s"] > 0


def test_initial_state_is_at_the_operating_point(run):
    r = run.results
    assert r["w_engine_rpm"][0] == pytest.approx(2500.0)
    assert r["v_kmh"][0] == pytest.approx(55.1, abs=0.2)
    assert r["tau_engine"][0] == pytest.approx(250.0)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"from_gear": "9"}, ValueError, "unknown gear '9'"),
        ({"from_gear": "1", "to_gear": "5"}, ValueError, "only shifts that release one"),
        ({"engine_torque": -10.0}, ValueError, "must be positive"),
        ({"engine_torque": 900.0}, ValueError, "above the full-load"),
        ({"dt": 1e-6}, ValueError, "below the integrator's minimum"),
        ({"dt": 0.03, "duration": 1.0}, ValueError, "does not divide the duration"),
    ],
)
def test_bad_scenarios_fail_before_running(kwargs, error, match):
    with pytest.raises(error, match=match):
        run_shift(ShiftScenario(**kwargs))


def test_bad_vehicle_parameters():
    with pytest.raises(PowertrainParameterError, match="vehicle_mass"):
        PowertrainParameters(vehicle_mass=-1.0)


def test_friction_model_with_missing_parameters():
    from gearbox_models.friction import FrictionModelError, friction_model

    with pytest.raises(FrictionModelError, match="stribeck"):
        friction_model("stribeck", use_defaults=False)


def test_constraint_violations_are_counted():
    """A controller asking an ideal actuator for more than the clutch's capacity is flagged."""
    from bondshift.scenarios import initial_state, ramp_controller
    from simulator import Command

    sc = ShiftScenario(duration=1.0, hydraulic=False)
    _, pedal = initial_state(build_plant(), sc)
    inner = ramp_controller(sc, pedal)

    def greedy(meas):
        cmd = inner(meas)
        return Command(cmd.inputs, {**cmd.capacity, "gearbox.Cl1": 2000.0})

    greedy.log = inner.log
    run = run_shift(sc, greedy, name="greedy")
    assert run.metrics["constraint_violations"] > 0
