"""Scenario sweeps (issue 8): spec validation, serial and Dask runs, failures, resume, Pareto, calibration."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bondshift.calibration import Calibration, load_calibration
from bondshift.sweep import (
    FIRST_CHUNK,
    SweepError,
    SweepSpec,
    _chunk_size,
    load_results,
    load_spec,
    pareto_front,
    plot_pareto,
    run_sweep,
    spec_fingerprint,
    write_calibration,
)

METRICS = ["shift_time_s", "peak_jerk_mps3", "clutch_energy_J"]

SMALL = {
    "name": "small",
    "metrics": METRICS,
    "parameters": {
        "shift": "3-4",
        "duration": 1.0,
        "engine_torque": [150, 250, 900],  # 900 N m is above full load: those runs raise
        "ramp": {"t_speed": [0.3, 0.5]},
    },
}
"""6 runs, 2 of them impossible operating points."""


@pytest.fixture(scope="module")
def small() -> SweepSpec:
    return SweepSpec.from_dict(SMALL)


@pytest.fixture(scope="module")
def serial_results(small, tmp_path_factory) -> pd.DataFrame:
    out = tmp_path_factory.mktemp("serial")
    summary = run_sweep(small, out, executor="serial")
    assert (summary.ran, summary.failed, summary.skipped) == (6, 2, 0)
    return load_results(out)


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def _metrics(df: pd.DataFrame) -> pd.DataFrame:
    return df[["run_id", "status", "error", *METRICS]].sort_values("run_id").reset_index(drop=True)


# ------------------------------------------------------------------------------ the spec
@pytest.mark.parametrize(
    ("data", "words"),
    [
        ({"desing": "grid"}, ["'desing'", "allowed: name, design"]),
        ({"design": "sobol"}, ["'sobol'", "grid, lhs"]),
        ({"parameters": {"torque": [1, 2]}}, ["'torque'", "engine_torque"]),
        ({"parameters": {"ramp": {"t_sped": [0.3]}}}, ["'ramp.t_sped'", "allowed for ramp", "t_speed"]),
        ({"parameters": {"pid": {"kq": [1.0]}}}, ["'pid.kq'", "kp, ki, kd"]),
        ({"parameters": {"engine_torque": {"low": 100, "high": 200}}}, ["engine_torque", "needs n"]),
        ({"parameters": {"engine_torque": {"low": 100, "high": 200, "n": 2, "step": 1}}},
         ["'step'", "low, high, n, log"]),
        ({"parameters": {"engine_torque": {"low": 300, "high": 200, "n": 2}}}, ["low must be below high"]),
        ({"design": "lhs", "parameters": {"grade": {"low": 0, "high": 0.1}}}, ["samples"]),
        ({"design": "lhs", "samples": 4, "parameters": {"grade": [0.0]}}, ["at least one range"]),
        ({"parameters": {"controller": ["ramp", "fuzzy"]}}, ["'fuzzy'", "ramp, pid"]),
        ({"parameters": {"shift": ["34"]}}, ["FROM-TO"]),
        ({"parameters": {"shift": "3-9"}}, ["unknown gear '9'"]),
        ({"parameters": {"shift": "3-4", "from_gear": "3"}}, ["either shift or from_gear"]),
        ({"parameters": {"friction": "glue"}}, ["'glue'", "coulomb"]),
        ({"parameters": {"engine_torque": "high"}}, ["expected a number"]),
        ({"metrics": ["peak_jerk"]}, ["'peak_jerk'", "peak_jerk_mps3"]),
        ({"metrics": ["shift_time_s"], "objectives": ["clutch_energy_J"]}, ["'clutch_energy_J'", "not among"]),
        ({"weights": {"vdv_mps175": 1.0}}, ["weights", "'vdv_mps175'", "allowed: peak_jerk_mps3"]),
    ],
)
def test_spec_errors_name_the_key_and_the_allowed_ones(data, words):
    with pytest.raises(SweepError) as info:
        SweepSpec.from_dict(data)
    for w in words:
        assert w in str(info.value), str(info.value)


def test_toml_and_yaml_give_the_same_runs(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text('name = "small"\nmetrics = ["shift_time_s", "peak_jerk_mps3", "clutch_energy_J"]\n'
                    '[parameters]\nshift = "3-4"\nduration = 1.0\nengine_torque = [150, 250, 900]\n'
                    '[parameters.ramp]\nt_speed = [0.3, 0.5]\n')
    yaml_file = tmp_path / "s.yaml"
    yaml_file.write_text("name: small\nmetrics: [shift_time_s, peak_jerk_mps3, clutch_energy_J]\nparameters:\n"
                         "  shift: 3-4\n  duration: 1.0\n  engine_torque: [150, 250, 900]\n"
                         "  ramp.t_speed: [0.3, 0.5]\n")
    a, b = load_spec(toml).runs(), load_spec(yaml_file).runs()
    ids = [r["run_id"] for r in SweepSpec.from_dict(SMALL).runs()]
    assert [r["run_id"] for r in a] == [r["run_id"] for r in b] == ids
    assert len(a) == 6 and a[0]["from_gear"] == "3" and a[0]["ramp.t_speed"] == 0.3
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters\n")
    with pytest.raises(SweepError, match="cannot parse"):
        load_spec(bad)


def test_lhs_is_seeded_stratified_and_ids_are_stable():
    data = {"design": "lhs", "samples": 8, "seed": 3,
            "parameters": {"engine_torque": {"low": 100, "high": 300},
                           "pid": {"kp": {"low": 5, "high": 50, "log": True}},
                           "controller": "pid", "ramp": {"t_speed": [0.3, 0.5]}}}
    runs = SweepSpec.from_dict(data).runs()
    assert len(runs) == 8  # ramp settings do not apply to pid runs: no duplicates
    assert all("ramp.t_speed" not in r for r in runs)
    torques = np.array([r["engine_torque"] for r in runs])
    assert sorted(np.floor((torques - 100) / 25).astype(int)) == list(range(8))  # one sample per stratum
    kp = np.array([r["pid.kp"] for r in runs])
    assert np.all((kp >= 5) & (kp <= 50))
    assert [r["run_id"] for r in SweepSpec.from_dict(data).runs()] == [r["run_id"] for r in runs]
    other = SweepSpec.from_dict({**data, "seed": 4}).runs()
    assert {r["run_id"] for r in other}.isdisjoint(r["run_id"] for r in runs)


# ------------------------------------------------------------------------------ running
def test_serial_sweep_records_failures_and_goes_on(serial_results):
    df = serial_results
    assert len(df) == 6 and df["run_id"].is_unique
    bad = df[df["engine_torque"] == 900]
    assert (bad["status"] == "error").all()
    assert bad["error"].str.contains("above the full-load").all()
    good = df[df["engine_torque"] < 900]
    assert (good["status"] == "ok").all() and good["error"].isna().all()
    assert good[METRICS].notna().all().all()
    assert (good["wall_time_s"] > 0).all()
    slow = good[good["ramp.t_speed"] == 0.5]["peak_jerk_mps3"].to_numpy()
    quick = good[good["ramp.t_speed"] == 0.3]["peak_jerk_mps3"].to_numpy()
    assert np.all(slow < quick)  # a slower speed phase, a smaller jerk


def test_local_cluster_gives_the_serial_results(small, serial_results, client, tmp_path):
    parts = []
    summary = run_sweep(small, tmp_path, client=client, batch_size=1, flush_interval=0, on_batch=parts.append)
    assert (summary.ran, summary.failed) == (6, 2)
    df = load_results(tmp_path)
    pd.testing.assert_frame_equal(_metrics(df), _metrics(serial_results))
    assert df["worker"].nunique() == 2  # both workers simulated
    assert sum(len(p) for p in parts) == 6 and len(list(tmp_path.glob("part-*.parquet"))) == len(parts)
    assert json.loads((tmp_path / "_sweep.json").read_text())["name"] == "small"
    assert load_spec(tmp_path / "_sweep.json").runs() == small.runs()  # the stored spec is a spec
    assert json.loads((tmp_path / "_fingerprint.json").read_text())["fingerprint"] == spec_fingerprint(small)


def test_chunks_shrink_to_single_runs_and_cover_the_design():
    sizes, left = [], 24
    while left:  # 2 workers: 4 tasks go out before the first result times a run (70 ms)
        sizes.append(_chunk_size(left, 2, None if len(sizes) < 4 else 0.07))
        left -= sizes[-1]
    assert sum(sizes) == 24 and sizes[0] == FIRST_CHUNK and sizes[-4:] == [1, 1, 1, 1]
    assert sizes == sorted(sizes, reverse=True)
    assert _chunk_size(10_000, 2, 0.07) == 14  # at most about a second of work per task
    assert _chunk_size(10_000, 2, 5.0) == 1


def test_interrupted_sweep_resumes_without_duplicates_or_reruns(small, serial_results, client, tmp_path):
    seen = []

    def interrupt(rows):
        seen.append(rows)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(small, tmp_path, executor="serial", batch_size=1, flush_interval=0, on_batch=interrupt)
    first = set(load_results(tmp_path)["run_id"])
    assert len(first) == 2  # what finished is on disk
    (tmp_path / ".part-junk.parquet.tmp").write_bytes(b"half a file")  # a write cut short is ignored
    with pytest.raises(SweepError, match="--resume"):
        run_sweep(small, tmp_path, executor="serial")
    partial = run_sweep(small, tmp_path, client=client, resume=True, max_runs=1)
    assert partial.ran == 1 and partial.skipped == 2
    rest = run_sweep(small, tmp_path, client=client, resume=True, batch_size=2)
    assert rest.skipped == 3 and rest.ran == 3
    assert first.isdisjoint(rest.ran_ids) and set(partial.ran_ids).isdisjoint(rest.ran_ids)
    raw = pd.concat([pd.read_parquet(p) for p in tmp_path.glob("part-*.parquet")])
    assert len(raw) == 6 and raw["run_id"].is_unique  # no run recorded twice
    pd.testing.assert_frame_equal(_metrics(load_results(tmp_path)), _metrics(serial_results))
    again = run_sweep(small, tmp_path, executor="serial", resume=True)
    assert (again.ran, again.skipped) == (0, 6)
    retried = run_sweep(small, tmp_path, executor="serial", resume=True, retry_failed=True)
    assert retried.ran == 2 and retried.failed == 2
    assert len(load_results(tmp_path)) == 6  # the newer record of a run replaces the older


# ------------------------------------------------------------------------------ analysis
def test_pareto_front_of_a_synthetic_frame(tmp_path):
    df = pd.DataFrame({
        "run_id": list("abcdefg"),
        "status": ["ok"] * 6 + ["error"],
        "peak_jerk_mps3": [1.0, 2.0, 3.0, 2.0, 1.0, 4.0, 0.0],
        "clutch_energy_J": [3.0, 2.0, 1.0, 3.0, 3.0, 4.0, 0.0],
        "shift_time_s": [0.5, 0.5, 0.5, 0.5, 0.4, 0.6, 0.0],
    })
    front = pareto_front(df)
    # a, b, c trade jerk for energy; d is dominated by b; e beats a on time (a dominated);
    # f is worst everywhere; g failed
    assert sorted(front["run_id"]) == ["b", "c", "e"]
    assert sorted(pareto_front(df, ["peak_jerk_mps3", "clutch_energy_J"])["run_id"]) == ["a", "b", "c", "e"]
    png = plot_pareto(df, tmp_path / "front.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SweepError, match="not columns"):
        pareto_front(df, ["vdv_mps175"])


def _calibration_frame() -> pd.DataFrame:
    rows = []
    for shift, best in (("3-4", 0.5), ("2-3", 0.3)):
        a, b = shift.split("-")
        for torque in (150.0, 250.0, 900.0):
            for t in (0.3, 0.5):
                ok = torque < 900
                score = 1.0 if t == best else 2.0
                rows.append({"run_id": f"{shift}{torque}{t}", "from_gear": a, "to_gear": b, "engine_speed_rpm": 2500.0,
                             "engine_torque": torque, "controller": "ramp", "ramp.t_speed": t,
                             "status": "ok" if ok else "error", "peak_jerk_mps3": score if ok else math.nan,
                             "clutch_energy_J": 1000 * score if ok else math.nan,
                             "shift_time_s": 0.5 if ok else math.nan})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_calibration_round_trip_and_controller(tmp_path, suffix):
    path = write_calibration(_calibration_frame(), tmp_path / f"cal{suffix}", source="synthetic")
    cal = load_calibration(path)
    assert isinstance(cal, Calibration) and cal.source == "synthetic"
    assert cal.for_shift("3", "4").settings == {"t_speed": 0.5}
    assert cal.for_shift("2", "3").settings == {"t_speed": 0.3}
    assert cal.for_shift("3", "4").runs == 2  # the 900 N m point failed for every setting: ignored

    from bondshift.scenarios import ShiftScenario

    controller = cal.controller(ShiftScenario(duration=1.0), pedal=0.7)
    assert type(controller).__name__ == "RampShiftController" and controller.s.t_speed == 0.5


FAST = {"name": "fast", "metrics": METRICS,
        "parameters": {"shift": "3-4", "duration": 1.0, "engine_torque": [900, 950]}}
"""2 runs above full load: each fails at once (a results folder in no time)."""


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"parameters": {**FAST["parameters"], "engine_torque": [900, 1000]}},
         ["changed: parameters.engine_torque [900.0, 950.0] -> [900.0, 1000.0]"]),
        ({"metrics": ["shift_time_s"], "objectives": ["shift_time_s"]}, ["changed: metrics", "objectives"]),
        ({"parameters": {**FAST["parameters"], "grade": 0.05}}, ["changed: parameters.grade unset -> 0.05"]),
        ({"design": "lhs", "samples": 2,
          "parameters": {**FAST["parameters"], "engine_torque": {"low": 900, "high": 950}}}, ["design", "samples"]),
    ],
)
def test_resume_with_a_changed_spec_is_refused_naming_the_change(tmp_path, change, words):
    first = run_sweep(SweepSpec.from_dict(FAST), tmp_path, executor="serial", max_runs=1)
    assert (first.ran, first.failed) == (1, 1)
    changed = SweepSpec.from_dict({**FAST, **change})
    assert spec_fingerprint(changed) != spec_fingerprint(SweepSpec.from_dict(FAST))
    with pytest.raises(SweepError, match="holds results of a different spec") as info:
        run_sweep(changed, tmp_path, executor="serial", resume=True)
    message = str(info.value)
    assert "\n" not in message and "another folder (-o)" in message and "--overwrite" in message
    for w in words:
        assert w in message, message
    assert len(load_results(tmp_path)) == 1  # nothing was mixed in


def test_resume_rule_ignores_the_name_and_key_order_and_overwrite_starts_afresh(tmp_path):
    run_sweep(SweepSpec.from_dict(FAST), tmp_path, executor="serial", max_runs=1)
    reordered = {"metrics": METRICS, "name": "renamed",
                 "parameters": {"engine_torque": [900, 950], "duration": 1.0, "shift": "3-4"}}
    rest = run_sweep(SweepSpec.from_dict(reordered), tmp_path, executor="serial", resume=True)
    assert (rest.ran, rest.skipped) == (1, 1)
    other = SweepSpec.from_dict({**FAST, "parameters": {**FAST["parameters"], "engine_torque": [975]}})
    with pytest.raises(SweepError, match="--overwrite"):
        run_sweep(other, tmp_path, executor="serial")
    with pytest.raises(SweepError, match="give one of them"):
        run_sweep(other, tmp_path, executor="serial", resume=True, overwrite=True)
    fresh = run_sweep(other, tmp_path, executor="serial", overwrite=True)
    assert (fresh.ran, fresh.skipped) == (1, 0)
    assert list(load_results(tmp_path)["engine_torque"]) == [975.0]
    assert json.loads((tmp_path / "_fingerprint.json").read_text())["fingerprint"] == spec_fingerprint(other)


def test_cli_sweep_serial_with_pareto_and_calibration(tmp_path):
    import typer
    from typer.testing import CliRunner

    from bondshift.sweep_cli import sweep_app

    spec = tmp_path / "s.json"
    spec.write_text(json.dumps(SMALL))
    app = typer.Typer()
    app.add_typer(sweep_app, name="sweeps")
    out = tmp_path / "runs"
    r = CliRunner().invoke(app, ["sweeps", "run", str(spec), "-o", str(out), "--serial", "--quiet",
                                 "--pareto", str(tmp_path / "p.png"), "--calibration", str(tmp_path / "c.toml")])
    assert r.exit_code == 0, r.output
    assert "6 runs (2 failed)" in r.output
    assert (tmp_path / "p.png").is_file() and load_calibration(tmp_path / "c.toml").for_shift("3", "4") is not None
    r = CliRunner().invoke(app, ["sweeps", "pareto", str(out), "-o", str(tmp_path / "p2.png")])
    assert r.exit_code == 0, r.output
    assert Path(tmp_path / "p2.png").is_file()


def test_a_spec_names_its_gearbox():
    """Gears are checked against the spec's gearbox; runs of the default gearbox keep their ids."""
    spec = {"name": "8hp", "parameters": {"gearbox": "zf-8hp70", "shift": ["7-8", "3-4"], "duration": 1.0}}
    runs = SweepSpec.from_dict(spec).runs()
    assert {r["gearbox"] for r in runs} == {"zf-8hp70"} and {r["to_gear"] for r in runs} == {"8", "4"}
    from bondshift.sweep import _scenario

    assert _scenario(runs[0]).params.gearbox.name == "zf-8hp70"
    with pytest.raises(SweepError, match="unknown gear '8' of seven-speed"):
        SweepSpec.from_dict({"name": "7", "parameters": {"shift": "7-8"}})
    with pytest.raises(SweepError, match=r"parameters\.gearbox: unknown gearbox 'zf-9hp'"):
        SweepSpec.from_dict({"name": "9", "parameters": {"gearbox": "zf-9hp"}})
    assert "gearbox" not in SweepSpec.from_dict(SMALL).runs()[0]


def test_sweep_gearbox_option(tmp_path):
    from bondshift.sweep import load_spec

    path = tmp_path / "s.toml"
    path.write_text('name = "g"\n[parameters]\nshift = "7-8"\nduration = 1.0\n')
    assert {r["gearbox"] for r in load_spec(path, gearbox="zf-8hp70").runs()} == {"zf-8hp70"}
    with pytest.raises(SweepError, match="unknown gear '8' of seven-speed"):
        load_spec(path)
    path.write_text('name = "g"\n[parameters]\nshift = "7-8"\ngearbox = "zf-8hp70"\n')
    with pytest.raises(SweepError, match="give one"):
        load_spec(path, gearbox="seven-speed")
