"""Shift-to-shift adaptation (issue 14, item 2): bounded steps, outliers rejected, the versioned file."""

import json
from dataclasses import replace

import pytest

from shift_control.actuator_adaptation import TimeConstantEstimate
from shift_control.adaptation import (
    SCHEMA_VERSION,
    AdaptationError,
    AdaptationRules,
    AdaptationState,
    cell_key,
    load_state,
)
from shift_control.estimation import ShiftObservation


def _obs(beta=0.83, mu=0.8, std=0.02, flare=0.0, fill=0.0, disturbed=False):
    return ShiftObservation(torque_bias=beta, friction_gain=mu, torque_bias_std=std, friction_gain_std=std,
                            fill_delay_s=fill, torque_phase_s=0.1, flare_rpm=flare, completed=True,
                            disturbed=disturbed)


KEY = cell_key("3", "4", 300.0, 2500.0)


def test_steps_are_bounded_and_converge():
    st = AdaptationState("seven-speed")
    r = st.update(KEY, _obs(beta=0.7, mu=0.7, fill=0.05, flare=100))
    assert r.accepted
    c = r.after
    assert c.torque_bias == pytest.approx(1 - 0.15) and c.friction_gain == pytest.approx(1 - 0.15)  # max step
    assert c.fill_offset_s == pytest.approx(0.02)  # fill step
    assert c.offgoing_gain < 1.0 and c.handover_offset_s > 0  # the flare
    for _ in range(6):
        st.update(KEY, _obs(beta=0.7, mu=0.7))
    c = st.cell(KEY)
    assert c.torque_bias == pytest.approx(0.7, abs=0.01) and c.friction_gain == pytest.approx(0.7, abs=0.01)
    assert c.handover_offset_s == 0.0  # clean shifts take it back


def test_disturbed_and_outlier_shifts_teach_nothing():
    st = AdaptationState("seven-speed")
    for _ in range(5):
        st.update(KEY, _obs())
    before = st.cell(KEY)
    for obs, reason in ((_obs(disturbed=True, fill=0.05), "disturbed"), (_obs(beta=1.3, fill=0.05), "outlier")):
        r = st.update(KEY, obs)
        assert not r.accepted and reason in r.reason and r.after == replace(r.before, rejected=r.before.rejected + 1)
    after = st.cell(KEY)
    assert after.torque_bias == before.torque_bias and after.fill_offset_s == before.fill_offset_s
    assert after.rejected == 2


def test_an_unconverged_estimate_is_kept_and_the_rest_of_the_shift_learnt():
    # a coast shift: friction and engine drag are not separable within it, its fill and flare are measured
    st = AdaptationState("seven-speed")
    r = st.update(KEY, _obs(std=0.3, beta=0.7, mu=0.7, fill=0.05, flare=100))
    assert r.accepted and r.kept == ("torque_bias", "friction_gain")
    assert "friction_gain estimate not converged (std 0.300 > 0.2)" in r.reason and r.reason.endswith("kept")
    c = r.after
    assert (c.torque_bias, c.friction_gain, c.friction_trend) == (1.0, 1.0, 0.0)  # kept
    assert c.fill_offset_s == pytest.approx(0.02) and c.offgoing_gain < 1.0 and c.handover_offset_s > 0
    assert c.shifts == 0 and c.rejected == 0  # the cell's uncertainty of its estimates is unchanged
    one = _obs(beta=0.9, mu=0.9)
    partly = ShiftObservation(**{**vars(one), "friction_gain_std": 0.3})  # the torque bias alone converged
    r = st.update(KEY, partly)
    assert r.kept == ("torque_bias", "friction_gain")  # one filter: held together
    assert (r.after.torque_bias, r.after.friction_gain, r.after.shifts) == (1.0, 1.0, 0)
    r = st.update(KEY, _obs(beta=0.9, mu=0.9))
    assert r.accepted and not r.kept and r.reason == "" and r.after.shifts == 1


def test_weak_estimates_are_learnt_together_at_the_kalman_weight():
    # a PODS under 2 rpm of speed noise: the friction gain's std 0.09-0.14 after one shift, its value in the right
    # direction (1.14 for a true 1.2): learnt at sigma_c^2 / (sigma_c^2 + sigma_o^2) of the gain, the trend untouched
    rules = AdaptationRules()
    st = AdaptationState("seven-speed")
    weak = ShiftObservation(**{**vars(_obs(beta=0.9, mu=1.1)), "friction_gain_std": 0.12})
    r = st.update(KEY, weak)
    w = 0.2**2 / (0.2**2 + 0.12**2)
    assert r.accepted and not r.kept and r.weight == pytest.approx(w)
    assert r.reason == f"weak estimates (friction_gain std 0.120): learnt at weight {w:.2f}"
    assert r.after.friction_gain == pytest.approx(1.0 + rules.gain * w * 0.1)
    assert r.after.torque_bias == pytest.approx(1.0 - rules.gain * w * 0.1)  # the larger std weights both
    assert (r.after.shifts, r.after.friction_trend, r.after.friction_last) == (0, 0.0, 1.0)
    assert rules.weak_weight(0.05, 0) == 1.0 and rules.weak_weight(0.2, 10) < rules.weak_weight(0.2, 0)
    for _ in range(3):
        st.update(KEY, _obs(beta=0.9, mu=1.1))
    jump = ShiftObservation(**{**vars(_obs(beta=0.9, mu=0.3)), "friction_gain_std": 0.12})
    r = st.update(KEY, jump)  # a weak estimate is still tested for outliers, with its own spread
    assert not r.accepted and "outlier: friction_gain 0.300" in r.reason


def test_weak_estimates_of_a_power_off_shift_are_kept():
    st = AdaptationState("seven-speed")
    coast = ShiftObservation(**{**vars(_obs(beta=0.9, mu=1.1, fill=0.05)), "friction_gain_std": 0.12,
                                "separable": False})
    r = st.update(KEY, coast)
    assert r.accepted and r.kept == ("torque_bias", "friction_gain") and r.weight == 1.0
    assert "a power-off shift does not tell the engine's drag from the clutch's friction" in r.reason
    assert (r.after.torque_bias, r.after.friction_gain) == (1.0, 1.0) and r.after.fill_offset_s > 0.0


def test_weak_std_below_max_std_is_refused():
    with pytest.raises(AdaptationError, match=r"weak_std \(0.05\) must not be below max_std \(0.08\)"):
        AdaptationRules(weak_std=0.05)


def test_file_round_trip_is_atomic_and_complete(tmp_path):
    st = AdaptationState("seven-speed")
    st.update(KEY, _obs())
    path = st.save(tmp_path / "adapt.json")
    assert [p.name for p in tmp_path.iterdir()] == ["adapt.json"]  # no temporary file left
    back = load_state(path, gearbox="seven-speed")
    assert back.cells == st.cells


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.update(schema=SCHEMA_VERSION + 1), "'schema'"),
    (lambda d: d.update(gearbox="zf-8hp70"), "'gearbox'"),
    (lambda d: d.update(format="other"), "'format'"),
    (lambda d: next(iter(d["cells"].values())).update(friction_gain=2.5), "friction_gain"),
    (lambda d: next(iter(d["cells"].values())).pop("fill_offset_s"), "fill_offset_s"),
    (lambda d: next(iter(d["cells"].values())).update(shifts=-1), "shifts"),
    (lambda d: next(iter(d["cells"].values())).update(time_constant_s=0.5), "time_constant_s"),
    (lambda d: next(iter(d["cells"].values())).update(friction_trend=0.1), "friction_trend"),
])
def test_mismatched_or_out_of_bounds_files_are_refused_naming_the_key(tmp_path, edit, match):
    st = AdaptationState("seven-speed")
    st.update(KEY, _obs())
    doc = st.to_dict()
    edit(doc)
    path = tmp_path / "a.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(AdaptationError, match=match):
        load_state(path, gearbox="seven-speed")


def test_corrupt_file_is_refused(tmp_path):
    path = tmp_path / "a.json"
    path.write_text('{"format": "bondshift.adaptation", "schema": 1, "gea')
    with pytest.raises(AdaptationError, match="corrupt"):
        load_state(path, gearbox="seven-speed")


def test_bad_rules_are_refused():
    with pytest.raises(AdaptationError, match="gain"):
        AdaptationRules(gain=0.0)
    with pytest.raises(AdaptationError, match="max_step"):
        AdaptationRules(max_step=-0.1)


def test_time_constant_is_learnt_in_bounded_steps_and_kept_when_not_measured():
    st = AdaptationState("seven-speed")
    lag = TimeConstantEstimate(0.06, 0.001, 30)
    taus = [st.update(KEY, _obs(beta=1.0, mu=1.0), lag).after.time_constant_s for _ in range(4)]
    assert taus[0] == pytest.approx(0.03 + st.rules.lag_step)  # 0.8 * 0.03 s capped at the step
    assert taus[-1] == pytest.approx(0.06, abs=1e-3)
    for unmeasured in (None, TimeConstantEstimate(float("nan"), float("inf"), 2), TimeConstantEstimate(0.09, 0.02, 8)):
        r = st.update(KEY, _obs(beta=1.0, mu=1.0), unmeasured)
        assert r.accepted and r.after.time_constant_s == r.before.time_constant_s  # the rest is learnt, tau kept


def test_a_jump_of_the_learnt_time_constant_is_an_outlier():
    st = AdaptationState("seven-speed")
    for _ in range(6):
        st.update(KEY, _obs(beta=1.0, mu=1.0), TimeConstantEstimate(0.03, 0.001, 30))
    r = st.update(KEY, _obs(beta=1.0, mu=1.0), TimeConstantEstimate(0.09, 0.001, 30))
    assert not r.accepted and "time_constant_s" in r.reason and r.after.time_constant_s == 0.03
    with pytest.raises(AdaptationError, match="TimeConstantEstimate"):
        st.update(KEY, _obs(), 0.06)


def test_a_schema_1_file_is_refused_saying_what_changed(tmp_path):
    st = AdaptationState("seven-speed")
    st.update(KEY, _obs())
    doc = st.to_dict()
    doc["schema"] = 1
    for cell in doc["cells"].values():
        del cell["time_constant_s"]
    path = tmp_path / "old.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(AdaptationError, match=r"'schema' is 1.*time_constant_s.*remove the file"):
        load_state(path, gearbox="seven-speed")


def test_a_drift_of_the_friction_is_predicted_and_a_step_teaches_no_trend():
    drift = -0.022  # per shift: -20 % over 10 shifts
    st = AdaptationState("seven-speed")
    lagging = AdaptationState("seven-speed", rules=AdaptationRules(trend_min=1.0))  # the trend never applied
    for n in range(6):
        for s in (st, lagging):
            s.update(KEY, _obs(beta=1.0, mu=1.0 + drift * n))
    truth = 1.0 + drift * 6  # the next shift's
    assert st.cell(KEY).friction_gain == pytest.approx(truth, abs=0.004)
    assert lagging.cell(KEY).friction_gain - truth > 0.02  # the level alone trails by about drift / gain
    step = AdaptationState("seven-speed")
    for _ in range(5):
        step.update(KEY, _obs(beta=1.0, mu=0.8))
    c = step.cell(KEY)
    assert c.friction_trend == 0.0 and c.friction_gain == pytest.approx(0.8, abs=0.002)


def test_an_unconverged_shift_still_teaches_the_time_constant_a_disturbed_one_does_not():
    st = AdaptationState("seven-speed")
    lag = TimeConstantEstimate(0.06, 0.001, 30)
    r = st.update(KEY, _obs(std=0.3), lag)
    assert r.accepted and "not converged" in r.reason and r.kept == ("torque_bias", "friction_gain")
    assert r.after.time_constant_s > r.before.time_constant_s and r.after.friction_gain == r.before.friction_gain
    r = st.update(KEY, _obs(disturbed=True), lag)
    assert not r.accepted and r.after.time_constant_s == r.before.time_constant_s
