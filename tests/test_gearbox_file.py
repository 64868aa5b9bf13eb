"""Gearbox files: a topology not in the library through derive, gears and simulate (by subprocess), and bad files."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gearbox_models.gearbox_file import GearboxFileError, load_gearbox_file
from gearbox_models.synthesis import synthesise_table

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "simpson-3.toml"
H = 72 / 30  # ring/sun of both sets of the example


def _bondshift(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("bondshift")
    return subprocess.run([str(exe), *args], cwd=cwd, capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def gearbox_file(tmp_path_factory) -> Path:
    """The example written into a fresh folder, as a user would have it."""
    folder = tmp_path_factory.mktemp("own-gearbox")
    path = folder / "simpson.toml"
    shutil.copy(EXAMPLE, path)
    return path


def test_the_example_gives_the_hand_derived_ratios():
    """Simpson train (Willis per set, by hand): 1st (1 + 2h)/h, 2nd (1 + h)/h, 3rd direct."""
    proposal = synthesise_table(load_gearbox_file(EXAMPLE))
    assert [g.elements for g in proposal.gears] == [("LR",), ("B2",), ("HC",)]
    assert [g.ratio for g in proposal.gears] == pytest.approx([(1 + 2 * H) / H, (1 + H) / H, 1.0], rel=1e-12)


def test_yaml_and_toml_read_alike(tmp_path):
    import tomllib

    import yaml

    doc = tomllib.loads(EXAMPLE.read_text())
    path = tmp_path / "simpson.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert load_gearbox_file(path) == load_gearbox_file(EXAMPLE)


def test_derive_gears_and_simulate_by_subprocess(gearbox_file):
    folder = gearbox_file.parent
    derived = _bondshift("derive", gearbox_file.name, "--mode", "B2=locked", cwd=folder)
    assert derived.returncode == 0, derived.stderr
    assert "gearbox simpson-3, B2 locked (gear)" in derived.stdout

    gears = _bondshift("gears", gearbox_file.name, "--json", cwd=folder)
    assert gears.returncode == 0, gears.stderr
    doc = json.loads(gears.stdout)
    assert [(g["gear"], g["elements"]) for g in doc["gears"]] == [("1", ["LR"]), ("2", ["B2"]), ("3", ["HC"])]
    assert doc["gears"][0]["ratio"] == pytest.approx((1 + 2 * H) / H)
    assert {c["kind"] for c in doc["combinations"]} == {"gear"}

    sim = _bondshift("simulate", "-c", "pid", "--gearbox", gearbox_file.name, "--from", "1", "--to", "2",
                     "--speed", "3000", "--torque", "200", "--json", "-o", "out", cwd=folder)
    assert sim.returncode == 0, sim.stderr
    metrics = json.loads(sim.stdout)["controllers"]["pid"]
    assert metrics["completed"] is True
    assert 0.2 < metrics["speed_phase_s"] < 0.6
    assert metrics["constraint_violations"] == 0


BAD_FILES = [
    ("name = 'x'\nbogus = 1\n", r"\(top level\): unknown key\(s\) \['bogus'\]"),
    ("name = 'x'\n[[sets]]\nname = 's'\nkind = 'planet'\n", r"sets\[0\]\.kind: expected one of"),
    ("name = 'x'\n[[sets]]\nname = 's'\nkind = 'simple'\nsun = 'S'\nring = 'R'\ncarrier = 'C'\n"
     "teeth = { sun = 30, ring = -72 }\n", r"sets\[0\]\.teeth\.ring: expected a positive number, found -72"),
    ("name = 'x'\n[[sets]]\nname = 's'\nkind = 'simple'\nsun = 'S'\nring = 'R'\ncarrier = 'C'\n"
     "ratios = { h = nan }\n", r"sets\[0\]\.ratios\.h: expected a finite number"),
    ("name = 'x'\n[[sets]]\nname = 's'\nkind = 'simple'\nsun = 'S'\nring = 'R'\ncarrier = 'C'\n"
     "teeth = { sun = 30, ring = 72 }\n[[elements]]\nname = 'K'\nkind = 'clutch'\nmembers = ['S']\n",
     r"elements\[0\]\.members: a clutch joins two members"),
    ("name = 'x'\ninput = 'S'\noutput = 'R'\n[[sets]]\nname = 's'\nkind = 'simple'\nsun = 'S'\nring = 'R'\n"
     "carrier = 'C'\nteeth = { sun = 30, ring = 72 }\n[[elements]]\nname = 'K'\nkind = 'clutch'\n"
     "members = ['S', 'S']\n", r"clutch 'K' joins member 'S' to itself"),
    ("name = 'x'\n[[sets]]\nname = 's'\nkind = 'simple'\nsun = 'S'\nring = 'R'\ncarrier = 'C'\n"
     "teeth = { sun = 30, ring = 72 }\n[[elements]]\nname = 'B'\nkind = 'brake'\nmembers = ['C']\n"
     "pack = { faces = 8, r_inner = 0.1 }\n", r"elements\[0\]\.pack: clutch radii must satisfy"),
    ("format = 'bondshift.bondgraph'\n", r"format: expected 'bondshift.gearbox'"),
    ("name = \n", r"not valid TOML"),
]


@pytest.mark.parametrize(("text", "match"), BAD_FILES)
def test_bad_gearbox_files_name_the_key(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(GearboxFileError, match=match) as info:
        load_gearbox_file(path)
    assert str(path) in str(info.value)


def test_yaml_aliases_are_refused(tmp_path):
    path = tmp_path / "laughs.yaml"
    path.write_text("format: bondshift.gearbox\na: &a [1, 2]\nb: [*a, *a]\n")
    with pytest.raises(GearboxFileError, match="YAML aliases are not allowed"):
        load_gearbox_file(path)


def test_the_cli_gives_one_line_for_a_bad_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD_FILES[2][0])
    res = _bondshift("gears", str(path), cwd=tmp_path)
    assert res.returncode != 0
    assert res.stderr.count("\n") == 1 and "sets[0].teeth.ring" in res.stderr
