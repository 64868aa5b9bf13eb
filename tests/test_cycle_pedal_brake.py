"""A pedal profile with a brake column (issue 15, bad input): driven from standstill on the vehicle plant.

The profile's pedal and brake are replayed by :class:`bondshift.driver.ProfileDriver` through
:func:`bondshift.cycle.run_drive` (via :func:`bondshift.cycle.run_cycle`): launch at pedal 0.3
for 8 s, release and coast, brake 0.4 to rest, hold 3 s (17 s simulated).
"""

from __future__ import annotations

import numpy as np
import pytest

from bondshift.cycle import CycleError, CycleSettings, load_profile_csv, run_cycle, run_drive
from bondshift.cycle_command import cycle_document
from bondshift.driver import ProfileDriver

PROFILE = """time_s,pedal,brake
0,0.3,0
8,0.3,0
8.3,0,0
11,0,0
11.5,0,0.4
17,0,0.4
"""


@pytest.fixture(scope="module")
def stop(tmp_path_factory):
    f = tmp_path_factory.mktemp("pedal-brake") / "launch-stop.csv"
    f.write_text(PROFILE)
    return run_cycle(f, "pid")


def test_launches_brakes_to_rest_and_holds_without_a_failed_shift(stop):
    res = stop.results
    v = res["v_kmh"]
    assert stop.is_drive and stop.trace_report is None and "trace_kmh" not in res.signals
    assert float(np.interp(8.0, res.time, v)) > 30.0  # launched from rest
    at_rest = res.time >= 14.0
    assert np.all(np.abs(v[at_rest]) < 0.05), float(np.max(np.abs(v[at_rest])))  # stopped, held for 3 s
    assert np.all(np.abs(v[res.time >= 16.5]) < 1e-6)
    assert stop.shifts and all(s["outcome"] == "completed" and s["completed"] for s in stop.shifts), stop.shifts
    assert {s["type"] for s in stop.shifts} >= {"POUS"}
    brake, pedal = res["brake_pedal"], res["driver_pedal"]
    assert not np.any((brake > 0) & (pedal > 0))
    assert float(np.interp(15.0, res.time, brake)) == pytest.approx(0.4)


def test_the_document_reports_a_drive_without_a_trace(stop):
    doc = cycle_document(stop, source="csv", file="launch-stop.csv")  # validated against the schema
    assert doc["trace"] is None and doc["profile"]["kind"] == "pedal-brake"
    assert doc["profile"]["max_brake"] == 0.4 and doc["profile"]["duration_s"] == 17.0
    assert doc["totals"]["failed"] == 0 and set(doc["peak_temperature_C"]) >= {"Br1"}


def test_a_brake_profile_needs_drive_settings_and_a_profile_driver_needs_a_brake(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text(PROFILE)
    with pytest.raises(CycleError, match="takes DriveSettings, found CycleSettings"):
        run_cycle(f, "pid", settings=CycleSettings())
    plain = tmp_path / "plain.csv"
    plain.write_text("time_s,pedal\n0,0.2\n1,0.2\n")
    with pytest.raises(CycleError, match="has no brake column"):
        run_drive(load_profile_csv(plain), "pid")
    with pytest.raises(ValueError, match="has no brake column"):
        ProfileDriver(load_profile_csv(plain))


BRAKE_AFTER_RELEASE = """time_s,pedal,brake
0,0.3,0
8,0.3,0
8.3,0,0
8.6,0,0.6
15,0,0.6
"""


def test_braking_hard_right_after_a_release_neither_stalls_nor_fails_a_shift(tmp_path):
    """Released at 8.3 s, braked at 0.6 from 8.6 s: the coast upshift the release starts (a TSS 3->4 at
    little drag) is aborted in its torque phase (the offgoing element still locked), the lock-up opens at
    the engine floor whatever the shift does, and the car stops with no stall and no failed shift."""
    f = tmp_path / "brake-after-release.csv"
    f.write_text(BRAKE_AFTER_RELEASE)
    run = run_cycle(f, "pid")
    res = run.results
    assert float(np.min(res["w_engine_rpm"])) > 400.0  # the stall limit (it stalled at 9.96 s before)
    assert not [s for s in run.shifts if s["outcome"] not in ("completed", "aborted")], run.shifts
    assert all(s["completed"] for s in run.shifts if s["outcome"] == "completed"), run.shifts
    aborted = [e for e in run.events if e.kind == "abort" and "3->4 aborted in TORQUE" in e.detail]
    assert aborted, run.events
    assert np.all(np.abs(res["v_kmh"][res.time >= 14.5]) < 0.05)  # stopped
