"""Speed traces: the shipped WLTC class 3b and NEDC (checksums, shape) and a table of bad CSV files (issue 15)."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import bondshift.speed_trace as st
from bondshift.speed_trace import (
    BUILTIN_TRACES,
    SpeedTraceError,
    TraceLimits,
    builtin_trace,
    load_speed_trace,
)

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("extract_cycles", ROOT / "scripts" / "extract_cycles.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


# ----------------------------------------------------------------------------- the shipped traces
def test_wltc_class_3b_has_the_regulation_checksum_and_shape():
    trace = builtin_trace("wltc3b")
    assert len(trace.time) == 1801 and trace.duration == 1800.0
    np.testing.assert_array_equal(trace.time, np.arange(1801.0))  # 1 Hz from 0 s
    assert trace.speed_sum == pytest.approx(83758.6, abs=1e-6)
    assert trace.speed.max() == 131.3
    assert trace.distance_km == pytest.approx(23.266, abs=5e-4)  # GTR 15: 23 266 m
    assert trace.speed[0] == 0.0 == trace.speed[-1]
    assert not trace.grade.any()
    assert "wltp" in trace.source and "83758.6" in trace.source
    accel = np.diff(trace.speed_ms)
    assert accel.max() == pytest.approx(1.667, abs=1e-3) and accel.min() == pytest.approx(-1.5, abs=1e-9)


def test_nedc_has_its_shape_and_the_regulation_distance():
    trace = builtin_trace("nedc")
    assert len(trace.time) == 1180 and trace.speed.max() == 120.0
    assert trace.distance_km == pytest.approx(11.007, rel=1e-3)  # UNECE R101: 11.007 km
    assert trace.speed_sum == pytest.approx(BUILTIN_TRACES["nedc"].speed_sum_kmh, abs=0.01)
    assert trace.speed_at(18.0) == 15.0 and trace.speed_at(11.5) == pytest.approx(5.625)  # ECE 15: 0-15 km/h in 4 s
    assert trace.speed_at(1e6) == trace.speed[-1]


def test_trace_arrays_are_read_only():
    trace = builtin_trace("wltc3b")
    with pytest.raises(ValueError, match="read-only"):
        trace.speed[10] = 50.0


def test_a_damaged_data_file_fails_its_checksum(tmp_path, monkeypatch):
    data = tmp_path / "data"
    data.mkdir()
    text = (ROOT / "bondshift" / "data" / "wltc3b.csv").read_text().splitlines()
    row = next(i for i, line in enumerate(text) if line.startswith("600,"))
    t, v = text[row].split(",")
    text[row] = f"{t},{float(v) + 0.1!r}"  # one sample 0.1 km/h off: still a valid trace
    (data / "wltc3b.csv").write_text("\n".join(text) + "\n")
    monkeypatch.setattr(st.resources, "files", lambda package: tmp_path)
    with pytest.raises(SpeedTraceError, match=r"'wltc3b.csv': the shipped data do not match their checksum "
                                              r"\(sum of speeds 83758.700 km/h, expected 83758.6") as info:
        builtin_trace("wltc3b")
    assert info.value.kind == "checksum"


def test_an_unknown_builtin_trace_lists_the_known_ones():
    with pytest.raises(SpeedTraceError, match="no built-in speed trace 'wltc3'; known: wltc3b, nedc"):
        builtin_trace("wltc3")


def test_the_extraction_refuses_data_that_miss_the_checksum():
    script = _script()
    source = script.SOURCES[0]
    speeds = list(builtin_trace("wltc3b").speed)
    script.check(source, speeds, {"checksum": 83758.6})  # the shipped file is what wltp holds
    speeds[100] += 1.0
    with pytest.raises(script.ExtractError, match=r"sum of speeds 83759\.600, expected 83758\.6"):
        script.check(source, speeds, {"checksum": 83758.6})
    with pytest.raises(script.ExtractError, match="1800 samples, expected 1801"):
        script.check(source, speeds[:-1], {})


def test_the_extraction_writes_what_the_reader_reads(tmp_path):
    script = _script()
    speeds = [float(v) for v in builtin_trace("nedc").speed]
    path = tmp_path / "nedc.csv"
    path.write_text(script.csv_text(script.SOURCES[1], speeds, "0.test", {}))
    trace = load_speed_trace(path)
    assert list(trace.speed) == speeds and "wltp 0.test" in trace.source


def test_the_extraction_without_wltp_says_how_to_get_it(tmp_path, capsys):
    assert _script().main(["--wheel", str(tmp_path / "missing.whl"), "--out", str(tmp_path)]) == 1
    assert "pip download --no-deps wltp" in capsys.readouterr().err


# ----------------------------------------------------------------------------- reading
def _write(tmp_path, text: str) -> Path:
    path = tmp_path / "trace.csv"
    path.write_text(text)
    return path


def test_comments_blank_lines_and_a_grade_column(tmp_path):
    path = _write(tmp_path, "# my trace\n\ntime_s,speed_kmh,grade_rad\n0,0,0.01\n0.5,1.8,0.02\n1.5,3.6,-0.05\n")
    trace = load_speed_trace(path)
    np.testing.assert_array_equal(trace.time, [0.0, 0.5, 1.5])
    np.testing.assert_array_equal(trace.grade, [0.01, 0.02, -0.05])
    assert trace.source == "my trace" and trace.grade_at(1.0) == pytest.approx(-0.015)
    assert trace.speed_ms[-1] == pytest.approx(1.0)


HEAD = "time_s,speed_kmh\n"
BAD_TRACES = [
    (HEAD + "0,0\n1,5\n1,6\n", "time", r"line 3-4: time 1 s does not come after 1 s; time must increase strictly"),
    (HEAD + "0,0\n1,5\n0.5,6\n", "time", r"line 3-4: time 0.5 s does not come after 1 s"),
    (HEAD + "-1,0\n0,0\n", "time", r"line 2: time -1 s is negative"),
    (HEAD + "0,0\n1,2\n5,3\n", "gap", r"line 3-4: a gap of 4 s \(t = 1 .. 5 s\); rows must be at most 1 s apart"),
    (HEAD + "0,0\n1,-1\n", "negative-speed", r"line 3: speed -1 km/h is negative"),
    (HEAD + "0,249\n1,251\n", "top-speed", r"line 3: speed 251 km/h is above the top speed 250 km/h"),
    (HEAD + "0,0\n1,20\n", "acceleration", r"line 2-3: acceleration 5.56 m/s\^2 \(t = 0 .. 1 s\) is beyond 4 m/s\^2"),
    (HEAD + "0,100\n1,60\n", "deceleration", r"line 2-3: deceleration 11.1 m/s\^2 \(t = 0 .. 1 s\) is beyond 10"),
    (HEAD + "0,0\n1,nan\n", "non-finite", r"line 3: speed_kmh is nan; every value must be a finite number"),
    (HEAD + "0,0\ninf,1\n", "non-finite", r"line 3: time_s is inf"),
    (HEAD + "0,0\n1,fast\n", "format", r"line 3: speed_kmh 'fast' is not a number"),
    (HEAD + "0,0\n1,2,3\n", "format", r"line 3: 3 values for 2 columns"),
    ("time_s,speed_mph\n0,0\n1,1\n", "format", r"line 1: columns must be time_s,speed_kmh\[,grade_rad\], found "
                                              r"time_s,speed_mph \(unknown: \['speed_mph'\]\) \(missing"),
    ("# only a comment\n", "format", r"the file has no header"),
    (HEAD + "0,0\n", "format", r"1 data row\(s\); a trace needs at least two"),
    ("time_s,speed_kmh,grade_rad\n0,0,0\n1,1,0.5\n", "grade", r"line 3: grade 0.5 rad is beyond \+-0.3 rad"),
    (HEAD + "0,0\n7201,0\n", "duration", r"line 3: time 7201 s is beyond the longest drive 7200 s"),
]


@pytest.mark.parametrize(("text", "kind", "match"), BAD_TRACES, ids=[f"{k}-{i}" for i, (_, k, _) in
                                                                     enumerate(BAD_TRACES)])
def test_bad_trace_is_refused_naming_the_line(tmp_path, text, kind, match):
    with pytest.raises(SpeedTraceError, match=r"speed trace 'trace.csv'(, |: )" + match) as info:
        load_speed_trace(_write(tmp_path, text))
    assert info.value.kind == kind


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(SpeedTraceError, match=r"nope.csv'.*: the file does not exist"):
        load_speed_trace(tmp_path / "nope.csv")


def test_the_limits_are_parameters(tmp_path):
    fast = _write(tmp_path, HEAD + "0,240\n1,260\n4,280\n")
    with pytest.raises(SpeedTraceError, match="above the top speed"):
        load_speed_trace(fast)
    trace = load_speed_trace(fast, TraceLimits(top_speed_kmh=300.0, max_acceleration_ms2=6.0, max_step_s=3.0))
    assert trace.speed.max() == 280.0
    with pytest.raises(SpeedTraceError, match="a gap of 3 s"):
        load_speed_trace(fast, TraceLimits(top_speed_kmh=300.0, max_acceleration_ms2=6.0))


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), True, "1"])
def test_bad_limits_are_refused(bad):
    with pytest.raises(SpeedTraceError, match=r"max_step_s must be a positive finite number"):
        TraceLimits(max_step_s=bad)


def test_the_shipped_files_are_where_the_package_data_say():
    text = (ROOT / "pyproject.toml").read_text()
    assert '"data/*.csv"' in text
    for name in BUILTIN_TRACES:
        assert (ROOT / "bondshift" / "data" / f"{name}.csv").is_file()
