"""The strategy's interlock: no shift into reverse while rolling, no gear that over-revs the engine (issue 17.2)."""

import pytest

from bondshift.scenarios import ScenarioError, ShiftScenario


@pytest.mark.parametrize(("fields", "match"), [
    ({"from_gear": "1", "to_gear": "R"}, r"interlock: the shift 1->R engages or leaves 'R'"),
    ({"from_gear": "R", "to_gear": "1"}, r"interlock: the shift R->1 engages or leaves 'R'"),
    ({"from_gear": "3", "to_gear": "2", "engine_speed_rpm": 5000.0}, r"7423 rpm after the shift 3->2, above its limit"),
    ({"from_gear": "3", "to_gear": "4", "engine_speed_rpm": 6500.0}, r"6500 rpm before the shift 3->4"),
    ({"from_gear": "2", "to_gear": "1", "engine_speed_rpm": 4500.0, "gearbox": "zf-8hp70"},
     r"6750 rpm after the shift 2->1"),  # 4500 rpm x 4.696 / 3.130
])
def test_interlock_refuses(fields, match):
    with pytest.raises(ScenarioError, match=match):
        ShiftScenario(**fields)


def test_interlock_lets_legal_shifts_pass():
    assert ShiftScenario(from_gear="3", to_gear="2", engine_speed_rpm=3000.0).to_gear == "2"
    assert ShiftScenario(from_gear="2", to_gear="1", engine_speed_rpm=3000.0, gearbox="zf-8hp70").params.gearbox.name \
        == "zf-8hp70"
