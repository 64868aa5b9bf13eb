"""Packaging: licence, type markers, extras and their one-line errors, the calibration TOML writer (tomli-w)."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from bondshift.calibration import (
    Calibration,
    ControllerSettings,
    ShiftCalibration,
    calibration_to_dict,
    load_calibration,
    save_calibration,
)
from bondshift.cli import main
from bondshift.extras import EXTRAS, MissingExtraError, missing_modules, require_extra

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGES = ("bondgraph", "gearbox_models", "codegen", "controllers", "simulator", "bondshift", "export")


def _requirement_names(requirements: list[str]) -> set[str]:
    return {r.split(";")[0].split("[")[0].split(">")[0].split("=")[0].split("<")[0].strip().lower()
            for r in requirements}


# ------------------------------------------------------------------------------ licence, metadata
def test_license_file_is_mit_and_the_pyproject_uses_an_spdx_string():
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "WITHOUT WARRANTY OF ANY KIND" in text
    assert PYPROJECT["project"]["license"] == "MIT"
    assert PYPROJECT["project"]["license-files"] == ["LICENSE"]
    assert "setuptools>=77" in PYPROJECT["build-system"]["requires"]  # the first with PEP 639


def test_installed_metadata_carries_the_license_expression():
    from importlib.metadata import metadata

    md = metadata("bondshift")
    assert md["License-Expression"] == "MIT"
    assert "LICENSE" in (md.get_all("License-File") or [])


@pytest.mark.parametrize("package", PACKAGES)
def test_every_package_has_py_typed_declared_as_package_data(package):
    assert (ROOT / package / "py.typed").is_file()
    assert "py.typed" in PYPROJECT["tool"]["setuptools"]["package-data"][package]
    include = PYPROJECT["tool"]["setuptools"]["packages"]["find"]["include"]
    assert any(package.startswith(p.rstrip("*")) for p in include)


def test_changelog_names_the_sessions_and_the_import_name_clash():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert text.startswith("# Changelog")
    for needle in ("## [Unreleased]", "## [0.1.0]", "bondshift[sweep]", "bondshift[notebooks]", "PyPI"):
        assert needle in text, needle


# ------------------------------------------------------------------------------ extras
def test_heavy_dependencies_are_extras_kept_in_dev():
    project = PYPROJECT["project"]
    core = _requirement_names(project["dependencies"])
    extras = project["optional-dependencies"]
    for extra, modules in EXTRAS.items():
        assert not core & set(modules), f"{extra} modules are core dependencies"
        assert set(modules) <= _requirement_names(extras[extra])
    (itself,) = [r for r in extras["dev"] if r.startswith("bondshift[")]  # dev installs every extra
    assert set(itself.removeprefix("bondshift[").removesuffix("]").split(",")) >= set(EXTRAS)
    assert {"tomli-w", "platformdirs"} <= core


def test_missing_modules_sees_a_module_blocked_in_sys_modules(monkeypatch):
    assert missing_modules(["json", "no_such_module_bondshift"]) == ["no_such_module_bondshift"]
    monkeypatch.setitem(sys.modules, "dask", None)  # as if dask were not installed
    assert missing_modules(["dask", "json"]) == ["dask"]
    with pytest.raises(MissingExtraError, match=r"^bondshift sweep needs the 'sweep' extra: "
                       r"pip install 'bondshift\[sweep\]' \(missing: dask\)$"):
        require_extra("sweep", "bondshift sweep", ["dask", "pandas"])
    require_extra("sweep", "bondshift sweep", ["pandas"])  # a use that does not need dask passes


def test_a_module_whose_import_fails_counts_as_missing(monkeypatch):
    import importlib

    real = importlib.import_module

    def broken_pyarrow(name, package=None):
        if name == "pyarrow":
            raise ImportError("simulated: pyarrow's shared library does not load")
        return real(name, package)

    monkeypatch.setattr(importlib, "import_module", broken_pyarrow)
    assert missing_modules(["pyarrow", "json"]) == ["pyarrow"]


def _sweep_spec(tmp_path: Path) -> Path:
    spec = tmp_path / "spec.toml"
    spec.write_text('name = "x"\n[parameters]\nshift = "3-4"\nduration = 0.5\ncontroller = ["ramp"]\n')
    return spec


@pytest.mark.parametrize(
    ("blocked", "argv", "line"),
    [
        ("dask", ["sweep", "{spec}", "-o", "{out}"], "bondshift sweep needs the 'sweep' extra: "
         "pip install 'bondshift[sweep]' (missing: dask, distributed)"),  # distributed imports dask
        ("pyarrow", ["sweep", "{spec}", "--serial", "-o", "{out}"], "bondshift sweep needs the 'sweep' extra: "
         "pip install 'bondshift[sweep]' (missing: pyarrow)"),
        ("pandas", ["sweeps", "pareto", "{out}"], "bondshift sweeps pareto needs the 'sweep' extra: "
         "pip install 'bondshift[sweep]' (missing: pandas)"),
        ("pandas", ["sweeps", "calibrate", "{out}", "-o", "{out}/cal.toml"], "bondshift sweeps calibrate needs "
         "the 'sweep' extra: pip install 'bondshift[sweep]' (missing: pandas)"),
    ],
)
def test_a_command_without_its_extra_fails_on_one_line_naming_it(blocked, argv, line, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, blocked, None)
    spec, out = _sweep_spec(tmp_path), tmp_path / "runs"
    code = main([a.format(spec=spec, out=out) for a in argv])
    err = capsys.readouterr().err
    assert code == 2
    assert err == f"error: MissingExtraError: {line}\n"
    assert not out.exists()  # stopped before anything was written


def test_deriving_and_the_cli_need_no_extra(tmp_path):
    """With every module of every extra blocked, the core still imports and a command runs."""
    blocked = sorted({m for modules in EXTRAS.values() for m in modules})
    code = (f"import sys\nfor m in {blocked!r}: sys.modules[m] = None\n"
            "import bondgraph, gearbox_models, codegen, controllers, simulator, bondshift.sweep\n"
            "from bondshift.cli import main\nsys.exit(main(['derive', 'dc-motor-gear', '--json']))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    import json

    assert json.loads(r.stdout)["states"] == ["i_a", "w_m"]


# ------------------------------------------------------------------------------ calibration TOML (tomli-w)
def _calibration() -> Calibration:
    ramp = ControllerSettings("ramp", {"t_speed": 0.4, "t_prep": 1e-3}, score=0.93, runs=3)
    pid = ControllerSettings("pid", {"kp": 20.0, "ki": 150.0}, score=math.nan, runs=0)
    down = ControllerSettings("pid", {"kd": 0.0}, score=1.25, runs=2)
    return Calibration(
        shifts={("3", "4"): ShiftCalibration("ramp", {"ramp": ramp, "pid": pid}),
                ("5", "4"): ShiftCalibration("pid", {"pid": down})},
        objectives=("peak_jerk_mps3", "clutch_energy_J"), weights={"peak_jerk_mps3": 2.0},
        source='upshifts "fast" \\ ü')


def _same(a, b) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return a == b and type(a) is type(b)


def test_calibration_toml_round_trips_through_tomli_w(tmp_path):
    cal = _calibration()
    path = save_calibration(cal, tmp_path / "cal.toml")
    text = path.read_text()
    assert text.startswith("# bondshift calibration:")
    assert _same(tomllib.loads(text), calibration_to_dict(cal))  # quoting, nan, nested tables
    again = load_calibration(path)
    assert _same(calibration_to_dict(again), calibration_to_dict(cal))
    assert again.for_shift("3", "4").controllers["ramp"].values == {"t_speed": 0.4, "t_prep": 1e-3}
    json_path = save_calibration(again, tmp_path / "cal.json")
    assert _same(calibration_to_dict(load_calibration(json_path)), calibration_to_dict(cal))
