"""Where a new adaptation cell starts (issue 14, the first shift): what the learnt cells know of its packs."""

import json

import pytest

from shift_control.adaptation import AdaptationError, AdaptationState, CellState, cell_key, load_state
from shift_control.cell_prior import ShiftElements
from shift_control.errors import ShiftControlError
from shift_control.estimation import ShiftObservation

UP_34 = ShiftElements("Cl1", "Cl3", "Cl1")  # the seven-speed's 3 -> 4 power-on upshift: TSS, the oncoming acts
DOWN_43 = ShiftElements("Cl3", "Cl1", "Cl1")  # its 4 -> 3 kick-down: STS, the offgoing acts
UP_23 = ShiftElements("Cl3", "Br1", "Cl3")
UP_56 = ShiftElements("Cl3", "Cl4", "Cl3")


def _obs(beta=0.9, mu=0.8, std=0.02, fill=0.0):
    return ShiftObservation(torque_bias=beta, friction_gain=mu, torque_bias_std=std, friction_gain_std=std,
                            fill_delay_s=fill, torque_phase_s=0.1, flare_rpm=0.0, completed=True, disturbed=False)


def _key(shift, kind, torque=250.0, speed=2500.0):
    a, b = shift.split("-")
    return cell_key(a, b, torque, speed, shift_type=kind)


def _learnt(state, key, elements, n=6, **obs):
    for _ in range(n):
        state.update(key, _obs(**obs), elements=elements)
    return state.cell(key)


def test_a_new_operating_point_of_a_learnt_shift_starts_from_its_nearest_cell():
    st = AdaptationState("seven-speed")
    near, far = _key("3-4", "POUS", 250.0), _key("3-4", "POUS", 250.0, 5000.0)
    taught = _learnt(st, near, UP_34, fill=0.04)
    _learnt(st, far, UP_34, mu=1.2, beta=1.1)
    start = st.start(_key("3-4", "POUS", 150.0), UP_34)
    assert not start.learnt and set(start.sources.values()) == {near}
    c = start.cell
    assert (c.friction_gain, c.torque_bias, c.fill_offset_s) == (taught.friction_gain, taught.torque_bias,
                                                                  taught.fill_offset_s)
    assert (c.shifts, c.accepted, c.rejected, c.estimate_weight, c.friction_trend) == (0, 0, 0, 0.0, 0.0)


def test_another_shift_shares_only_what_belongs_to_its_packs_and_engine():
    st = AdaptationState("seven-speed")
    down = _key("4-3", "PODS", 225.0, 2250.0)
    _learnt(st, down, DOWN_43, mu=0.8, beta=0.9, fill=0.03)  # Cl1 acts; Cl3 is its oncoming clutch
    up = _key("3-4", "POUS")
    start = st.start(up, UP_34)
    c = start.cell
    assert c.friction_gain == pytest.approx(st.cell(down).friction_gain)  # Cl1's friction
    assert c.torque_bias == pytest.approx(st.cell(down).torque_bias)  # the engine's, power-on to power-on
    assert c.fill_offset_s == 0.0 and "fill_offset_s" not in start.sources  # Cl3's kiss point, not Cl1's
    assert c.handover_offset_s == 0.0  # a shift's own
    assert c.offgoing_gain <= c.friction_gain  # the update's rule: never weaker pressure than the oncoming's gain
    assert start.sources["friction_gain"] == down and start.sources["torque_bias"] == down
    assert (c.oncoming_clutch, c.offgoing_clutch, c.acting_clutch) == ("Cl1", "Cl3", "Cl1")


def test_the_oncoming_circuit_is_shared_between_the_upshifts_of_one_pack():
    st = AdaptationState("seven-speed")
    _learnt(st, _key("2-3", "POUS"), UP_23, fill=0.03, mu=0.85)
    c = st.start(_key("5-6", "POUS"), UP_56).cell
    assert c.fill_offset_s > 0.0 and c.friction_gain == pytest.approx(st.cell(_key("2-3", "POUS")).friction_gain)


def test_a_power_off_cell_does_not_tell_a_power_on_shift_the_engine_bias():
    st = AdaptationState("seven-speed")
    _learnt(st, _key("4-3", "PFDS", -20.0), DOWN_43, beta=0.7)
    start = st.start(_key("3-4", "POUS"), UP_34)
    assert start.cell.torque_bias == 1.0 and "torque_bias" not in start.sources
    assert start.sources["friction_gain"] == _key("4-3", "PFDS", -20.0)


def test_estimates_that_were_kept_teach_no_other_cell():
    st = AdaptationState("seven-speed")
    _learnt(st, _key("4-3", "PODS"), DOWN_43, std=0.5, fill=0.03)  # not converged: kept, the rest learnt
    assert st.cell(_key("4-3", "PODS")).estimate_weight == 0.0
    start = st.start(_key("3-4", "POUS"), UP_34)
    assert start.cell == CellState(oncoming_clutch="Cl1", offgoing_clutch="Cl3", acting_clutch="Cl1")
    assert dict(start.sources) == {}


def test_a_learnt_cell_starts_from_itself_and_an_empty_state_from_the_nominal():
    st = AdaptationState("seven-speed")
    assert st.start(_key("3-4", "POUS"), UP_34).cell.friction_gain == 1.0
    learnt = _learnt(st, _key("3-4", "POUS"), UP_34)
    start = st.start(_key("3-4", "POUS"), UP_34)
    assert start.learnt and start.cell == learnt and not start.sources


def test_the_first_update_of_a_new_cell_steps_from_its_prior():
    st = AdaptationState("seven-speed")
    _learnt(st, _key("4-3", "PODS"), DOWN_43, mu=0.8)
    prior = st.start(_key("3-4", "POUS"), UP_34).cell
    r = st.update(_key("3-4", "POUS"), _obs(mu=0.8), elements=UP_34)
    assert r.before == prior and abs(r.after.friction_gain - 0.8) < abs(prior.friction_gain - 0.8) + 1e-12
    assert r.after.accepted == 1 and r.after.acting_clutch == "Cl1"


@pytest.mark.parametrize(("args", "match"), [
    (("", "Cl3", "Cl1"), "oncoming must be an element name"),
    (("Cl1", None, "Cl1"), "offgoing must be an element name"),
    (("Cl1", "Cl3", "Br1"), "acting clutch 'Br1' is neither the oncoming 'Cl1' nor the offgoing 'Cl3'"),
])
def test_bad_shift_elements(args, match):
    with pytest.raises(ShiftControlError, match=match):
        ShiftElements(*args)


def test_start_refuses_elements_of_another_type():
    with pytest.raises(AdaptationError, match="elements must be ShiftElements"):
        AdaptationState("seven-speed").start(_key("3-4", "POUS"), ("Cl1", "Cl3", "Cl1"))


@pytest.mark.parametrize(("change", "match"), [
    ({"acting_clutch": 3}, r"acting_clutch must be an element name"),
    ({"estimate_weight": -1.0}, r"estimate_weight must be a finite number >= 0"),
    ({"accepted": 1.5}, r"accepted must be an integer >= 0"),
])
def test_a_file_with_a_bad_element_record_is_refused(tmp_path, change, match):
    st = AdaptationState("seven-speed")
    _learnt(st, _key("3-4", "POUS"), UP_34, n=1)
    doc = st.to_dict()
    next(iter(doc["cells"].values())).update(change)
    path = tmp_path / "state.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(AdaptationError, match=match):
        load_state(path, gearbox="seven-speed")


def test_a_schema_3_file_is_refused_naming_the_keys_schema_4_added(tmp_path):
    doc = AdaptationState("seven-speed").to_dict()
    doc["schema"] = 3
    path = tmp_path / "state.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(AdaptationError, match=r"'schema' is 3.*'oncoming_clutch'.*'estimate_weight'"):
        load_state(path, gearbox="seven-speed")


def test_the_elements_survive_the_file(tmp_path):
    st = AdaptationState("seven-speed")
    _learnt(st, _key("4-3", "PODS"), DOWN_43, n=2)
    back = load_state(st.save(tmp_path / "s.json"), gearbox="seven-speed")
    assert back.cells == st.cells
    assert back.start(_key("3-4", "POUS"), UP_34) == st.start(_key("3-4", "POUS"), UP_34)


def test_a_state_that_does_not_share_starts_every_new_cell_from_the_nominal():
    st = AdaptationState("seven-speed", share=False)
    _learnt(st, _key("4-3", "PODS"), DOWN_43, mu=0.8)
    _learnt(st, _key("3-4", "POUS", 150.0), UP_34, mu=0.8)
    start = st.start(_key("3-4", "POUS"), UP_34)
    assert start.cell == CellState() and not start.learnt and not start.sources
    assert st.start(_key("3-4", "POUS", 150.0), UP_34).learnt  # its own cell it still has
