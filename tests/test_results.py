"""simulator.results: the tidy Results object, its builder, file round trips and errors."""

from types import SimpleNamespace

import numpy as np
import pytest

from simulator.results import (
    InvalidTimeError,
    MissingSignalError,
    ModeSwitch,
    Phase,
    Results,
    ResultsBuilder,
    ResultsError,
    ResultsFormatError,
    SignalLengthError,
    UnknownSignalError,
)


def _sample() -> Results:
    t = np.array([0.0, 0.1, 0.2, 0.2, 0.3, 0.4])  # a repeated event instant at 0.2 s
    return Results(
        t,
        {
            "a_vehicle": np.array([0.1, 1 / 3, -2.5e-300, 7.0, np.nan, np.inf]),
            "tau_out": np.array([300.0, 301.1, 299.9, 250.0, 260.0, 300.0]),
            "gear": np.array([3, 3, 3, 4, 4, 4]),
            "Cl1_locked": np.array([False, False, False, True, True, True]),
        },
        units={"a_vehicle": "m/s^2", "tau_out": "N*m", "gear": ""},
        descriptions={"a_vehicle": "longitudinal acceleration, # not a comment", "time": "simulation time"},
        mode_switches=[ModeSwitch(0.2, "Cl1", "slipping", "locked", "slip zero crossing")],
        phases=[Phase("TORQUE", 0.05, 0.15), Phase("SPEED", 0.15, 0.3)],
        metadata={"scenario": "3-4 upshift", "controller": {"kind": "mpc", "horizon": 20}, "solver_failures": 0},
    )


# --- construction and access ----------------------------------------------------------------


def test_access_and_units():
    r = _sample()
    assert len(r) == 6
    assert r.names == ("a_vehicle", "tau_out", "gear", "Cl1_locked")
    assert r["tau_out"][0] == 300.0
    assert r["time"] is r.time
    assert r.units == {"a_vehicle": "m/s^2", "tau_out": "N*m", "gear": "", "Cl1_locked": ""}
    assert r.unit("time") == "s" and r.unit("tau_out") == "N*m"
    assert "gear" in r and "time" in r and "nope" not in r
    assert r.phase("SPEED") == Phase("SPEED", 0.15, 0.3)
    assert r.phase("PREP") is None
    assert r.phase("TORQUE").duration == pytest.approx(0.1)
    assert "6 samples" in repr(r)


def test_arrays_are_copied_and_read_only():
    x = np.array([1.0, 2.0])
    r = Results([0.0, 1.0], {"x": x})
    x[0] = 99.0
    assert r["x"][0] == 1.0
    with pytest.raises(ValueError):
        r["x"][0] = 5.0
    with pytest.raises(AttributeError):
        r.time = np.zeros(2)


def test_unknown_signal_is_typed_and_named():
    r = _sample()
    with pytest.raises(UnknownSignalError, match=r"unknown signal 'tau_in'.*known signals: a_vehicle") as info:
        r["tau_in"]
    assert info.value.signal == "tau_in"
    assert isinstance(info.value, ValueError) and isinstance(info.value, KeyError)


def test_unequal_lengths_name_the_signal():
    with pytest.raises(SignalLengthError, match=r"signal 'b' has 3 samples but time has 2") as info:
        Results([0.0, 1.0], {"a": [1.0, 2.0], "b": [1.0, 2.0, 3.0]})
    assert info.value.signal == "b"
    with pytest.raises(SignalLengthError, match=r"'m' must be 1-D"):
        Results([0.0, 1.0], {"m": np.zeros((2, 2))})


@pytest.mark.parametrize(
    ("time", "signals", "units", "error", "match"),
    [
        ([0.0, 2.0, 1.0], {}, {}, InvalidTimeError, r"decreases at sample 2"),
        ([0.0, np.nan], {}, {}, InvalidTimeError, r"NaN"),
        ([[0.0, 1.0]], {}, {}, InvalidTimeError, r"1-D"),
        ([0.0, 1.0], {"time": [1, 2]}, {}, ResultsError, r"'time' is reserved"),
        ([0.0, 1.0], {"a,b": [1, 2]}, {}, ResultsError, r"must not contain commas"),
        ([0.0, 1.0], {"s": ["x", "y"]}, {}, ResultsError, r"signal 's' is not numeric"),
        ([0.0, 1.0], {"a": [1, 2]}, {"b": "m"}, UnknownSignalError, r"unknown signal 'b'"),
        ([0.0, 1.0], {"a": [1, 2]}, {"a": "N,m"}, ResultsError, r"unit of signal 'a'"),
    ],
)
def test_bad_construction(time, signals, units, error, match):
    with pytest.raises(error, match=match):
        Results(time, signals, units=units)


def test_bad_phase():
    with pytest.raises(ResultsError, match=r"phase 'SPEED' ends before it starts"):
        Phase("SPEED", 2.0, 1.0)


def test_duck_typed_events_are_converted():
    other = SimpleNamespace(time=0.5, element="Br1", old="locked", new="slipping", reason="capacity")
    r = Results(
        [0.0, 1.0], {}, mode_switches=[other], phases=[("PREP", 0.0, 0.5), {"name": "TORQUE", "start": 0.5, "end": 1.0}]
    )
    assert r.mode_switches == (ModeSwitch(0.5, "Br1", "locked", "slipping", "capacity"),)
    assert r.phases == (Phase("PREP", 0.0, 0.5), Phase("TORQUE", 0.5, 1.0))


# --- slice / resample -----------------------------------------------------------------------


def test_slice_clips_phases_and_drops_events():
    r = _sample()
    s = r.slice(0.1, 0.2)
    np.testing.assert_array_equal(s.time, [0.1, 0.2, 0.2])
    np.testing.assert_array_equal(s["gear"], [3, 3, 4])
    assert s.phases == (Phase("TORQUE", 0.1, 0.15), Phase("SPEED", 0.15, 0.2))
    assert s.mode_switches == r.mode_switches
    s2 = r.slice(0.25, None)
    assert s2.mode_switches == () and s2.phases == (Phase("SPEED", 0.25, 0.3),)
    assert s2.metadata == r.metadata
    with pytest.raises(ResultsError, match="before its start"):
        r.slice(1.0, 0.0)


def test_resample_linear_and_hold():
    t = np.array([0.0, 1.0, 2.0, 2.0, 3.0])
    r = Results(t, {"x": [0.0, 10.0, 20.0, 0.0, 5.0], "mode": np.array([1, 1, 1, 2, 2])})
    u = r.resample(0.5)
    np.testing.assert_allclose(u.time, [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    # after the event at 2 s the post-event value is used
    np.testing.assert_allclose(u["x"], [0.0, 5.0, 10.0, 15.0, 0.0, 2.5, 5.0])
    np.testing.assert_array_equal(u["mode"], [1, 1, 1, 1, 2, 2, 2])
    assert u["mode"].dtype.kind == "i"
    with pytest.raises(ResultsError, match="positive"):
        r.resample(0.0)


# --- builder --------------------------------------------------------------------------------


def test_builder_grows_and_builds():
    b = ResultsBuilder(["a_vehicle", "tau_out", "gear"], units={"tau_out": "N*m"}, dtypes={"gear": int}, capacity=2)
    b.enter_phase("PREP", 0.0)
    for k in range(10):
        t = 0.01 * k
        if k == 4:
            b.enter_phase("TORQUE", t)
        if k % 2:
            b.append(t, a_vehicle=0.1 * k, tau_out=300.0 + k, gear=3)
        else:
            b.append_row(t, [0.1 * k, 300.0 + k, 3])
    b.append_block([0.1, 0.11], np.array([[1.0, 310.0, 4], [1.1, 311.0, 4]]))
    b.add_mode_switch(0.1, "Cl2", "slipping", "locked", "sync")
    b.metadata["scenario"] = "test"
    r = b.build()
    assert len(r) == 12 and len(b) == 12
    np.testing.assert_allclose(r["tau_out"], [*(300.0 + k for k in range(10)), 310.0, 311.0])
    assert r["gear"].dtype.kind == "i" and list(r["gear"][-2:]) == [4, 4]
    assert r.phases == (Phase("PREP", 0.0, 0.04), Phase("TORQUE", 0.04, 0.11))
    assert r.mode_switches[0].element == "Cl2"
    assert r.metadata == {"scenario": "test"}
    assert r.units["tau_out"] == "N*m"
    b.append(0.2, a_vehicle=0.0, tau_out=0.0, gear=4)  # the built results do not change
    assert len(r) == 12


def test_builder_errors_name_the_signal():
    b = ResultsBuilder(["x", "y"])
    with pytest.raises(UnknownSignalError, match=r"unknown signal 'z'"):
        b.append(0.0, x=1.0, y=2.0, z=3.0)
    with pytest.raises(MissingSignalError, match=r"missing value for signal\(s\) 'y'") as info:
        b.append(0.0, x=1.0)
    assert info.value.signal == "y"
    with pytest.raises(SignalLengthError, match=r"row has shape \(3,\), expected \(2,\)"):
        b.append_row(0.0, [1.0, 2.0, 3.0])
    b.append(1.0, x=1.0, y=2.0)
    with pytest.raises(InvalidTimeError, match="before the previous sample"):
        b.append_row(0.5, [1.0, 2.0])
    with pytest.raises(ResultsError, match="declared twice"):
        ResultsBuilder(["x", "x"])
    with pytest.raises(UnknownSignalError, match="'w'"):
        ResultsBuilder(["x"], units={"w": "m"})
    assert len(b) == 1


# --- pandas and files -----------------------------------------------------------------------


def _assert_same(a: Results, b: Results) -> None:
    assert a.names == b.names
    np.testing.assert_array_equal(a.time, b.time)
    for name in a.names:
        assert a[name].dtype == b[name].dtype, name
        np.testing.assert_array_equal(a[name], b[name])  # exact, NaN == NaN
    assert a.units == b.units
    assert a.descriptions == b.descriptions
    assert a.mode_switches == b.mode_switches
    assert a.phases == b.phases
    assert a.metadata == b.metadata
    assert a.equals(b)


def test_to_pandas_and_back():
    pd = pytest.importorskip("pandas")
    r = _sample()
    df = r.to_pandas()
    assert isinstance(df, pd.DataFrame)
    assert df.index.name == "time" and list(df.columns) == list(r.names)
    assert df.attrs["units"]["tau_out"] == "N*m" and df.attrs["units"]["time"] == "s"
    assert df.attrs["phases"][0] == {"name": "TORQUE", "start": 0.05, "end": 0.15}
    _assert_same(r, Results.from_pandas(df))


def test_csv_round_trip_is_exact(tmp_path):
    r = _sample()
    path = r.to_csv(tmp_path / "run.csv")
    lines = path.read_text().splitlines()
    assert lines[0] == "# bondshift-results 1"
    assert lines[2] == "time,a_vehicle,tau_out,gear,Cl1_locked"
    assert lines[3] == "s,m/s^2,N*m,,"
    assert lines[4] == "0.0,0.1,300.0,3,0"
    _assert_same(r, Results.from_csv(path))


def test_csv_is_readable_by_pandas(tmp_path):
    pd = pytest.importorskip("pandas")
    path = _sample().to_csv(tmp_path / "run.csv")
    df = pd.read_csv(path, comment="#", header=[0, 1])
    assert list(df.columns[:3]) == [("time", "s"), ("a_vehicle", "m/s^2"), ("tau_out", "N*m")]
    assert df[("tau_out", "N*m")].iloc[1] == 301.1


def test_csv_without_json_line_and_bad_files(tmp_path):
    plain = tmp_path / "plain.csv"
    plain.write_text("time,x\ns,m\n0,1.5\n1,2.5\n")
    r = Results.from_csv(plain)
    assert r.units == {"x": "m"} and r["x"].tolist() == [1.5, 2.5]
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\ns,m\n0,1\n")
    with pytest.raises(ResultsFormatError, match="must start with 'time'"):
        Results.from_csv(bad)
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("time,x\ns,m\n0,1,2\n")
    with pytest.raises(ResultsError):
        Results.from_csv(ragged)


def test_empty_results_round_trip(tmp_path):
    r = Results([], {"x": []}, units={"x": "m"})
    back = Results.from_csv(r.to_csv(tmp_path / "e.csv"))
    assert len(back) == 0 and back.units == {"x": "m"}


def test_metadata_must_be_json(tmp_path):
    r = Results([0.0], {}, metadata={"bad": object()})
    with pytest.raises(ResultsFormatError, match=r"metadata\['bad'\]"):
        r.to_csv(tmp_path / "x.csv")


def test_parquet_round_trip_keeps_units_in_schema(tmp_path):
    pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    r = _sample()
    path = r.to_parquet(tmp_path / "run.parquet")
    schema = pq.read_schema(path)
    assert b"bondshift" in schema.metadata
    assert schema.field("tau_out").metadata[b"unit"] == b"N*m"
    _assert_same(r, Results.from_parquet(path))
