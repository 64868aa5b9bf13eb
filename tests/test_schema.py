"""The metrics.json schema, its validator (jsonschema) and the writer (bondshift.schema)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import bondshift
from bondshift.schema import (
    MPC_KEYS,
    REQUIRED_KEYS,
    MetricsSchemaError,
    json_path,
    load_schema,
    metrics_document,
    read_metrics,
    validate_metrics,
    write_metrics,
)

BACKENDS = ["jsonschema", None]  # named, or left out: the same validator


def metrics(**changes) -> dict:
    m = {
        "torque_phase_s": 0.2,
        "speed_phase_s": 0.4,
        "shift_time_s": 0.6,
        "peak_jerk_mps3": 6.5,
        "rms_jerk_mps3": 1.9,
        "vdv_mps175": 0.31,
        "clutch_energy_J": 2400.0,
        "clutch_energy_by_element_J": {"Cl2": 1600.0, "Br1": 800.0},
        "output_torque_dip_pct": 29.5,
        "constraint_violations": 0,
        "solver_failures": 0,
        "peak_clutch_power_W": 21000.0,
        "jerk_filter": "butterworth-2 10 Hz zero-phase",
    }
    m.update(changes)
    return m


def document() -> dict:
    return {
        "schema_version": 1,
        "scenario": {"name": "3-4 power-on upshift", "pedal": 0.7},
        "controllers": {
            "ramp": metrics(kind="ramp"),
            "pid": metrics(vdv_mps175=None, output_torque_dip_pct=None),
            "mpc": metrics(step_time_median_us=410.0, step_time_p99_us=980.5),
        },
    }


def failure(doc, backend) -> MetricsSchemaError:
    with pytest.raises(MetricsSchemaError) as info:
        validate_metrics(doc, backend=backend)
    err = info.value
    assert isinstance(err, ValueError)
    assert str(err).startswith(err.path)
    return err


# ---------------------------------------------------------------------------------------------
# the schema file
# ---------------------------------------------------------------------------------------------


def test_schema_is_package_data_and_a_valid_draft_2020_12_schema():
    path = Path(bondshift.__file__).parent / "schemas" / "metrics.schema.json"
    assert path.is_file()
    schema = load_schema()
    assert schema == json.loads(path.read_text(encoding="utf-8"))
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["$defs"]["controller_metrics"]["required"] == list(REQUIRED_KEYS)
    assert schema["$defs"]["mpc_step_times"]["required"] == list(MPC_KEYS)
    load_schema()["title"] = "changed"  # a copy: the cached schema is not affected
    assert load_schema()["title"] == "bondshift metrics.json"
    import jsonschema

    jsonschema.Draft202012Validator.check_schema(schema)


def test_required_keys_match_shift_metrics():
    from simulator.metrics import ShiftMetrics

    nan = math.nan
    keys = ShiftMetrics(nan, nan, nan, nan, nan, nan, nan).as_dict()
    assert set(REQUIRED_KEYS) <= set(keys)


# ---------------------------------------------------------------------------------------------
# valid documents
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_valid_document_passes(backend):
    doc = document()
    validate_metrics(doc, backend=backend)
    del doc["schema_version"]  # optional for readers
    doc["controllers"]["ramp"]["my_new_metric"] = [1, 2]  # M may hold more
    doc["controllers"]["ramp"]["clutch_energy_by_element_J"] = {}
    doc["controllers"]["ramp"]["clutch_energy_J"] = None
    doc["controllers"]["ramp"]["constraint_violations"] = 3.0  # an integral float is a JSON integer
    doc["controllers"]["pid"]["step_time_median_us"] = None  # not an MPC: null allowed
    validate_metrics(doc, backend=backend)


def test_write_and_read_round_trip_with_nan_as_null(tmp_path):
    from simulator.metrics import compute_metrics
    from simulator.results import ResultsBuilder

    t = np.arange(0.0, 1.0, 1e-3)
    a = 0.5 + 0.2 * np.sin(2 * np.pi * 2 * t)
    b = ResultsBuilder(["a_vehicle", "tau_out", "tau_Cl2", "w_Cl2"])
    b.append_block(t, np.column_stack([a, 300 - 50 * np.sin(np.pi * t), 100 * t, 50 * (1 - t)]))
    b.add_phase("PREP", 0.1, 0.2)
    b.add_phase("TORQUE", 0.2, 0.4)  # no SPEED phase: speed_phase_s is NaN
    res = b.build()
    m = compute_metrics(res, clutch_elements=["Cl2"])
    assert math.isnan(m.speed_phase_s)
    mpc = {**m.as_dict(), "step_time_median_us": np.float64(350.0), "step_time_p99_us": 720}
    path = write_metrics(tmp_path / "out" / "metrics.json", {"name": "synthetic"}, {"ramp": m, "mpc": mpc})
    text = path.read_text(encoding="utf-8")
    assert "NaN" not in text and '"speed_phase_s": null' in text
    doc = read_metrics(path)
    assert list(doc) == ["schema_version", "scenario", "controllers"]
    assert list(doc["controllers"]) == ["ramp", "mpc"]
    ramp = doc["controllers"]["ramp"]
    assert ramp["speed_phase_s"] is None
    assert ramp["torque_phase_s"] == pytest.approx(0.2)
    assert ramp["clutch_energy_by_element_J"]["Cl2"] == pytest.approx(m.clutch_energy_J)
    assert doc["controllers"]["mpc"]["step_time_median_us"] == 350.0
    assert not list(path.parent.glob(".*tmp"))  # no temporary file left


def test_metrics_document_converts_numpy_and_tuples():
    doc = metrics_document(
        {"name": "x", "gears": (3, 4), "pedal": np.float32(0.5)},
        {"ramp": metrics(constraint_violations=np.int64(2), peak_jerk_mps3=np.inf)},
    )
    assert doc["scenario"] == {"name": "x", "gears": [3, 4], "pedal": 0.5}
    assert type(doc["controllers"]["ramp"]["constraint_violations"]) is int
    assert doc["controllers"]["ramp"]["peak_jerk_mps3"] is None
    json.dumps(doc, allow_nan=False)
    with pytest.raises(MetricsSchemaError, match=r"\$\.scenario\.when: expected a JSON value, got object"):
        metrics_document({"when": object()}, {"ramp": metrics()})


# ---------------------------------------------------------------------------------------------
# invalid documents
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_missing_keys(backend):
    doc = document()
    del doc["controllers"]["ramp"]["vdv_mps175"]
    del doc["controllers"]["ramp"]["clutch_energy_by_element_J"]
    err = failure(doc, backend)
    assert err.path == "$.controllers.ramp.clutch_energy_by_element_J"
    assert "missing required key" in str(err)
    assert [p for p, _ in err.errors] == [
        "$.controllers.ramp.clutch_energy_by_element_J",
        "$.controllers.ramp.vdv_mps175",
    ]
    assert "$.controllers.ramp.vdv_mps175: missing required key" in str(err)
    for top in ("scenario", "controllers"):
        doc = document()
        del doc[top]
        assert failure(doc, backend).path == f"$.{top}"


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [
        ("shift_time_s", "fast", "expected number or null, got string 'fast'"),
        ("shift_time_s", True, "expected number or null, got boolean True"),
        ("peak_jerk_mps3", [1.0], "expected number or null, got array"),
        ("constraint_violations", None, "expected integer, got null"),
        ("constraint_violations", 1.5, "expected integer, got number 1.5"),
        ("solver_failures", False, "expected integer, got boolean False"),
        ("solver_failures", -1, "expected a number >= 0, got integer -1"),
        ("torque_phase_s", -0.1, "expected a number >= 0, got number -0.1"),
        ("clutch_energy_by_element_J", [1.0], "expected object, got array"),
        ("jerk_filter", 10, "expected string, got integer 10"),
    ],
)
def test_wrong_types(backend, key, value, expected):
    doc = document()
    doc["controllers"]["pid"][key] = value
    err = failure(doc, backend)
    assert err.path == f"$.controllers.pid.{key}"
    assert err.expected == expected
    assert str(err) == f"$.controllers.pid.{key}: {expected}"


@pytest.mark.parametrize("backend", BACKENDS)
def test_wrong_nested_and_top_level_shapes(backend):
    doc = document()
    doc["controllers"]["ramp"]["clutch_energy_by_element_J"]["Cl2"] = "hot"
    assert failure(doc, backend).path == "$.controllers.ramp.clutch_energy_by_element_J.Cl2"

    doc = document()
    doc["controllers"]["my ramp"] = doc["controllers"].pop("ramp")
    doc["controllers"]["my ramp"]["shift_time_s"] = "x"
    assert failure(doc, backend).path == "$.controllers['my ramp'].shift_time_s"

    doc = document()
    doc["extra"] = 1
    err = failure(doc, backend)
    assert err.path == "$.extra" and "unexpected key" in err.expected

    doc = document()
    doc["schema_version"] = 2
    assert failure(doc, backend).expected == "expected 1, got integer 2"

    doc = document()
    doc["controllers"] = {}
    err = failure(doc, backend)
    assert err.path == "$.controllers" and "at least 1 entry" in err.expected

    for bad in ([], "x", None):
        doc = document()
        doc["scenario"] = bad
        assert failure(doc, backend).path == "$.scenario"
    assert failure([document()], backend).path == "$"
    doc = document()
    doc["controllers"]["pid"] = 3
    assert failure(doc, backend).expected == "expected object, got integer 3"


@pytest.mark.parametrize("backend", BACKENDS)
def test_mpc_needs_step_times(backend):
    doc = document()
    del doc["controllers"]["mpc"]["step_time_p99_us"]
    err = failure(doc, backend)
    assert err.path == "$.controllers.mpc.step_time_p99_us"
    assert "MPC" in err.expected and "missing required key" in err.expected

    doc = document()
    doc["controllers"]["NMPC-qp"] = metrics()  # any name containing mpc, any case
    err = failure(doc, backend)
    assert {p for p, _ in err.errors} == {
        "$.controllers['NMPC-qp'].step_time_median_us",
        "$.controllers['NMPC-qp'].step_time_p99_us",
    }

    doc = document()
    doc["controllers"]["predictive"] = metrics(kind="mpc")  # or declared kind
    assert failure(doc, backend).path == "$.controllers.predictive.step_time_median_us"

    doc = document()
    doc["controllers"]["mpc"]["step_time_median_us"] = None  # an MPC's step times are never null
    err = failure(doc, backend)
    assert err.path == "$.controllers.mpc.step_time_median_us" and err.expected == "expected number, got null"


@pytest.mark.parametrize("backend", BACKENDS)
def test_consistency_checks(backend):
    doc = document()
    doc["controllers"]["mpc"]["step_time_p99_us"] = 100.0
    err = failure(doc, backend)
    assert err.path == "$.controllers.mpc.step_time_p99_us" and ">= step_time_median_us" in err.expected

    doc = document()
    doc["controllers"]["ramp"]["clutch_energy_J"] = 2500.0
    err = failure(doc, backend)
    assert err.path == "$.controllers.ramp.clutch_energy_J" and "sum of clutch_energy_by_element_J" in err.expected


@pytest.mark.parametrize("backend", BACKENDS)
def test_nan_is_rejected_with_its_path(backend):
    doc = document()
    doc["controllers"]["ramp"]["vdv_mps175"] = math.nan
    doc["scenario"]["list"] = [1.0, math.inf]
    err = failure(doc, backend)
    assert [p for p, _ in err.errors] == ["$.controllers.ramp.vdv_mps175", "$.scenario.list[1]"]
    assert "finite number or null" in err.expected


def test_every_error_is_reported_in_order():
    doc = document()
    ctrl = doc["controllers"]
    del ctrl["ramp"]["shift_time_s"]
    ctrl["pid"]["solver_failures"] = "none"
    ctrl["pid"]["clutch_energy_by_element_J"]["Cl2"] = -5.0
    del ctrl["mpc"]["step_time_median_us"]
    ctrl["other"] = metrics(kind="mpc", step_time_median_us="fast", step_time_p99_us=1.0)
    doc["surplus"] = {}
    err = failure(doc, "jsonschema")
    assert len(err.errors) == 6 and "(and 5 more:" in str(err)
    assert err.errors[0] == ("$.controllers.mpc.step_time_median_us", err.errors[0][1])


def test_unknown_backend():
    with pytest.raises(ValueError, match="backend"):
        validate_metrics(document(), backend="nope")
    with pytest.raises(ValueError, match="built-in validator was removed"):
        validate_metrics(document(), backend="builtin")


def test_a_null_in_a_string_array_is_rejected():
    """Issue 17 item 7: the removed built-in validator accepted calibration.gear_pairs = [5, None]."""
    from bondshift.cycle_command import CycleSchemaError, validate_cycle

    with pytest.raises(CycleSchemaError, match=r"\$\.calibration\.gear_pairs\[0\]: expected string, got integer 5"):
        validate_cycle(_cycle_document(gear_pairs=[5, None]))
    validate_cycle(_cycle_document(gear_pairs=["3-4"]))  # the same document with a string is valid


# ---------------------------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------------------------


def test_invalid_document_is_not_written(tmp_path):
    path = tmp_path / "metrics.json"
    path.write_text("old", encoding="utf-8")
    bad = metrics()
    del bad["solver_failures"]
    with pytest.raises(MetricsSchemaError, match=r"\$\.controllers\.ramp\.solver_failures: missing required key"):
        write_metrics(path, {"name": "x"}, {"ramp": bad})
    assert path.read_text(encoding="utf-8") == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]


def test_read_metrics_names_the_file(tmp_path):
    path = tmp_path / "metrics.json"
    path.write_text("{not json", encoding="utf-8")
    with pytest.raises(MetricsSchemaError, match=r"metrics\.json: \$: expected a JSON document"):
        read_metrics(path)
    doc = document()
    doc["controllers"]["ramp"]["vdv_mps175"] = math.nan
    path.write_text(json.dumps(doc), encoding="utf-8")  # Python writes NaN, which is not JSON
    with pytest.raises(MetricsSchemaError) as info:
        read_metrics(path)
    assert info.value.source == str(path) and info.value.path == "$.controllers.ramp.vdv_mps175"


def test_json_path():
    assert json_path([]) == "$"
    assert json_path(["controllers", "mpc", "step_time_p99_us"]) == "$.controllers.mpc.step_time_p99_us"
    assert json_path(["controllers", "my ctrl", 0]) == "$.controllers['my ctrl'][0]"
    assert json_path(["a", "it's"]) == "$.a['it\\'s']"


def _cycle_document(gear_pairs) -> dict:
    """A valid cycle.json without shifts (built by hand) whose calibration lists ``gear_pairs``."""
    from dataclasses import asdict

    from bondshift.cycle import CycleSettings

    by_type = dict.fromkeys(("POUS", "PODS", "PFUS", "PFDS"), 0)
    energy = dict.fromkeys(("engine_work_J", "converter_loss_J", "road_load_J", "halfshaft_damping_J",
                            "stored_change_J", "other_J", "residual_J"), 0.0)
    return {
        "schema_version": 1,
        "profile": {"name": "short", "source": "built-in", "file": None, "duration_s": 8.0, "breakpoints": 4},
        "controller": "pid", "settings": asdict(CycleSettings()), "shifts": [], "refused": [],
        "totals": {"shifts": 0, "completed": 0, "timeouts": 0, "refused": 0, "by_type": by_type,
                   "completed_by_type": dict(by_type), "clutch_energy_J": 0.0, "simulated_time_s": 8.0,
                   "wall_time_s": 1.0, "run_wall_time_s": 1.0},
        "energy": {**energy, "clutch_heat_J": {}},
        "calibration": {"file": "c.toml", "gear_pairs": gear_pairs, "calibrated_shifts": []},
    }


def test_jsonschema_is_a_runtime_dependency():
    """Without it the package would have no validator: it must be in [project] dependencies, not an extra."""
    import tomllib

    pyproject = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert any(d.startswith("jsonschema") for d in pyproject["project"]["dependencies"])
    assert not any(d.startswith("jsonschema") for d in pyproject["project"]["optional-dependencies"]["dev"])
