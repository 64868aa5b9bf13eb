"""Sweeps lose nothing and delete nothing of the user's (issue 17 items 12, 16, 17, 18).

* finished rows reach disk on a timer, however long the other runs take (serial and Dask);
* the results folder is a Parquet dataset that ``pandas.read_parquet`` / ``pyarrow.dataset`` open;
* ``--overwrite`` deletes only what the sweep wrote, and a folder holding other files is refused;
* a design is sized before it is built (:data:`bondshift.limits.MAX_SWEEP_RUNS`).
"""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

import bondshift.sweep as sweep_module
from bondshift.limits import MAX_SWEEP_RUNS
from bondshift.sweep import (
    MANIFEST_FILE,
    SweepError,
    SweepSpec,
    design_size,
    load_results,
    run_sweep,
)

METRICS = ["shift_time_s", "peak_jerk_mps3", "clutch_energy_J", "clutch_energy_by_element_J"]


# ------------------------------------------------------------------------------ a fake run
def _fake_run(slow_torque: float, seconds: float):
    """A run_one that returns at once, except for the run at ``slow_torque`` (``seconds`` of sleep)."""

    def run_one(inputs, metrics=()):
        if inputs["engine_torque"] == slow_torque:
            time.sleep(seconds)
        row = dict(inputs)
        row.update(status="ok", error=None, sim_time_s=0.0, wall_time_s=0.001, cpu_time_s=0.001, worker="fake")
        row.update({m: 1.0 for m in metrics if m != "clutch_energy_by_element_J"})
        return row

    return run_one


ONE_METRIC = {"metrics": ["shift_time_s"], "objectives": ["shift_time_s"]}
FAKE = SweepSpec.from_dict({**ONE_METRIC, "parameters": {"engine_torque": [100.0, 200.0]}})
"""Two runs: the first returns at once, the second (200 N m) is slow."""


def _first_part_delay(tmp_path, start_sweep) -> tuple[float, bool]:
    """Seconds from the start of the sweep until a part is on disk, and whether the sweep was still going."""
    t0 = time.perf_counter()
    worker = threading.Thread(target=start_sweep, daemon=True)
    worker.start()
    while time.perf_counter() - t0 < 10 and not list(tmp_path.glob("part-*.parquet")):
        time.sleep(0.05)
    delay, going = time.perf_counter() - t0, worker.is_alive()
    worker.join(30)
    return delay, going


def test_serial_sweep_flushes_a_finished_row_while_a_long_run_goes_on(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep_module, "run_one", _fake_run(200.0, 4.0))
    delay, going = _first_part_delay(tmp_path, lambda: run_sweep(
        FAKE, tmp_path, executor="serial", batch_size=1, flush_interval=0.5, warm=False))
    assert going and delay < 2.5, delay  # before: only once the 4 s run had finished
    assert len(load_results(tmp_path)) == 2


def test_dask_sweep_flushes_a_finished_row_while_a_long_run_goes_on(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    monkeypatch.setattr(sweep_module, "run_one", _fake_run(200.0, 4.0))
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None)
    client = distributed.Client(cluster)
    try:
        delay, going = _first_part_delay(tmp_path, lambda: run_sweep(
            FAKE, tmp_path, client=client, batch_size=1, flush_interval=0.5, warm=False))
    finally:
        client.close()
        cluster.close()
    assert going and delay < 2.5, delay
    assert len(load_results(tmp_path)) == 2


# ------------------------------------------------------------------------------ the dataset
REAL = {
    "name": "dataset",
    "metrics": METRICS,
    "parameters": {"shift": "3-4", "duration": 1.0, "engine_torque": [900.0, 150.0, 250.0]},
}
"""900 N m first: an error row (no per-element energies) in the first part, then two runs."""


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dataset")
    summary = run_sweep(SweepSpec.from_dict(REAL), out, executor="serial", batch_size=1, flush_interval=0)
    assert (summary.ran, summary.failed) == (3, 1)
    return out


def test_the_folder_is_a_parquet_dataset_pandas_and_pyarrow_read_as_it_is(swept):
    import pyarrow.dataset as ds

    assert len(list(swept.glob("part-*.parquet"))) == 3  # one part per run, written as they finished
    df = pd.read_parquet(swept)
    assert len(df) == 3 and set(df["status"]) == {"ok", "error"}
    energy = [c for c in df.columns if c.startswith("clutch_energy_by_element_J.")]
    assert energy, df.columns  # the columns the first (failed) part did not have are there
    ok = df[df["status"] == "ok"]
    assert ok[energy].notna().any(axis=None) and ok["clutch_energy_J"].notna().all()
    assert ds.dataset(swept).to_table().num_rows == 3
    mine = load_results(swept).sort_values("run_id").reset_index(drop=True)
    theirs = df.sort_values("run_id").reset_index(drop=True)[list(mine.columns)]
    pd.testing.assert_frame_equal(mine[["run_id", "status", *energy]], theirs[["run_id", "status", *energy]],
                                  check_dtype=False)


def test_metadata_is_hidden_from_dataset_readers(swept):
    names = {p.name for p in swept.iterdir()}
    assert {"_sweep.json", "_fingerprint.json", MANIFEST_FILE} <= names
    assert not {"sweep.json", "fingerprint.json"} & names
    listed = (swept / MANIFEST_FILE).read_text().split()
    assert sorted(listed) == sorted(p.name for p in swept.glob("part-*.parquet"))


# ------------------------------------------------------------------------------ deleting and refusing
def _fake_sweep(out: Path, monkeypatch, **kwargs):
    monkeypatch.setattr(sweep_module, "run_one", _fake_run(-1.0, 0.0))
    return run_sweep(FAKE, out, executor="serial", warm=False, **kwargs)


def test_overwrite_never_deletes_a_file_the_sweep_did_not_write(tmp_path, monkeypatch):
    _fake_sweep(tmp_path, monkeypatch)
    parts = sorted(tmp_path.glob("part-*.parquet"))
    mine = tmp_path / "part-mine.parquet"
    mine.write_bytes(b"the user's own data")
    for kwargs in ({}, {"overwrite": True}, {"resume": True}):
        with pytest.raises(SweepError, match=r"holds files no sweep wrote \(part-mine\.parquet\).*move them"):
            _fake_sweep(tmp_path, monkeypatch, **kwargs)
    assert mine.read_bytes() == b"the user's own data" and sorted(tmp_path.glob("part-*.parquet")) == [*parts, mine]
    mine.unlink()
    again = _fake_sweep(tmp_path, monkeypatch, overwrite=True)
    assert again.ran == 2 and not set(parts) & set(tmp_path.glob("part-*.parquet"))


def test_a_folder_from_before_the_manifest_is_resumed_and_migrated(tmp_path, monkeypatch):
    _fake_sweep(tmp_path, monkeypatch, max_runs=1)
    (tmp_path / "_sweep.json").rename(tmp_path / "sweep.json")  # the layout before issue 17
    (tmp_path / "_fingerprint.json").rename(tmp_path / "fingerprint.json")
    (tmp_path / MANIFEST_FILE).unlink()
    rest = _fake_sweep(tmp_path, monkeypatch, resume=True)
    assert (rest.ran, rest.skipped) == (1, 1)
    assert not (tmp_path / "sweep.json").exists() and (tmp_path / "_sweep.json").is_file()
    assert len(pd.read_parquet(tmp_path)) == 2


def test_cli_refuses_to_overwrite_outputs_without_force(tmp_path, capsys, monkeypatch):
    from tests.cli_helpers import run_main

    _fake_sweep(tmp_path / "runs", monkeypatch)
    spec = tmp_path / "s.json"
    spec.write_text(json.dumps({**ONE_METRIC, "parameters": {"engine_torque": [100.0]}}))
    taken = tmp_path / "taken.png"
    taken.write_bytes(b"keep me")
    for args in (["sweeps", "pareto", str(tmp_path / "runs"), "-o", str(taken)],
                 ["sweeps", "calibrate", str(tmp_path / "runs"), "-o", str(taken)],
                 ["sweep", str(spec), "-o", str(tmp_path / "new"), "--serial", "--pareto", str(taken)],
                 ["sweep", str(spec), "-o", str(tmp_path / "new"), "--serial", "--calibration", str(taken)]):
        code, _, err = run_main(capsys, *args)
        assert code == 2 and "exists; pass --force" in err and str(taken) in err, (args, err)
        assert err.count("\n") == 1
    assert taken.read_bytes() == b"keep me" and not (tmp_path / "new").exists()  # refused before running


# ------------------------------------------------------------------------------ sizes
def test_a_huge_design_is_refused_before_it_is_built():
    t0 = time.perf_counter()
    huge = {"parameters": {"engine_torque": {"low": 100, "high": 250, "n": 100_000},
                           "engine_speed_rpm": {"low": 1500, "high": 4000, "n": 200_000}}}
    with pytest.raises(SweepError, match=r"20,000,000,000 runs, more than the 250,000"):
        SweepSpec.from_dict(huge)
    with pytest.raises(SweepError, match="more than the"):
        SweepSpec.from_dict({"design": "lhs", "samples": 10**9,
                             "parameters": {"grade": {"low": 0.0, "high": 0.1}}})
    assert time.perf_counter() - t0 < 1.0
    assert MAX_SWEEP_RUNS == 250_000


@pytest.mark.parametrize("value", [1e9, math.inf, 61.0, 0.0, -1.0])
def test_a_sweep_duration_is_bounded(value):
    with pytest.raises(SweepError, match=r"parameters\.duration.*(at most 60 s|positive|expected a number)"):
        SweepSpec.from_dict({"parameters": {"duration": value}})
    with pytest.raises(SweepError, match=r"duration"):
        SweepSpec.from_dict({"parameters": {"duration": {"low": 1.0, "high": value, "n": 2}}})


@pytest.mark.parametrize("data", [
    {"parameters": {"controller": ["ramp", "pid"], "ramp": {"t_speed": [0.3, 0.4, 0.5]},
                    "pid": {"kp": [1.0, 2.0, 3.0, 4.0]}, "engine_torque": [150.0, 250.0]}},
    {"design": "lhs", "samples": 5, "parameters": {"controller": ["ramp", "pid"],
                                                   "ramp": {"t_speed": {"low": 0.3, "high": 0.5}},
                                                   "engine_torque": [150.0, 250.0]}},
    {"parameters": {"engine_torque": [150.0, 150.0, 250.0]}},
])
def test_design_size_counts_the_runs_without_building_them(data):
    spec = SweepSpec.from_dict(data)
    assert design_size(spec.axes, spec.design, spec.samples) == len(spec.runs())
