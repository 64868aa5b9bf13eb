"""--pedal instead of --torque (issue 13 item 6) and the shift type in --json."""

import json

import pytest
from cli_helpers import run_main

from gearbox_models.powertrain import engine_torque_at
from gearbox_models.vehicle_parameters import DEFAULT_POWERTRAIN, rpm


def test_pedal_zero_is_the_power_off_shift_at_the_coast_torque(capsys, tmp_path):
    code, out, err = run_main(capsys, "compare", "--controllers", "ramp", "--from", "4", "--to", "3", "--pedal", "0",
                              "--speed", "2000", "--json", "-o", str(tmp_path / "out"))
    assert code == 0, err
    doc = json.loads(out)
    assert doc["controllers"]["ramp"]["shift_type"] == "PFDS"
    coast = engine_torque_at(0.0, rpm(2000.0), DEFAULT_POWERTRAIN)
    assert coast < 0 and doc["scenario"]["engine_torque"] == pytest.approx(coast)


@pytest.mark.parametrize(("args", "match"), [
    (("--pedal", "0", "--torque", "100"), "--pedal and --torque both set the engine torque"),
    (("--pedal", "1.5"), "--pedal must be in 0..1"),
])
def test_bad_pedal(capsys, tmp_path, args, match):
    code, _, err = run_main(capsys, "simulate", "-c", "ramp", "-o", str(tmp_path), *args)
    assert code == 2 and match in err
