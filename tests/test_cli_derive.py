"""The command line as a user drives it: derive and draw, the error paths."""

import json
import shutil
import subprocess
import sys

import pytest

from bondshift.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "bondshift.cli", *args], capture_output=True, text=True, timeout=300)


def test_help_lists_commands():
    r = run("--help")
    assert r.returncode == 0
    for cmd in ("demo", "derive", "draw", "models"):
        assert cmd in r.stdout


def test_derive_seven_speed_prints_matrices_and_ratio_table(capsys):
    assert main(["derive", "seven-speed"]) == 0
    out = capsys.readouterr().out
    assert "A =" in out and "B =" in out and "U =" in out
    assert "set3.I_C3        derivative" in out
    assert "Cl1+Cl2" in out and "quoted" in out


def test_derive_seven_speed_json(capsys):
    assert main(["derive", "seven-speed", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["states"] == ["w_R3", "w_C2", "w_R2"]
    assert len(data["gears"]) == 8
    assert {g["gear"] for g in data["gears"]} == {"1", "2", "3", "4", "5", "6", "7", "R"}


def test_derive_latex(capsys):
    assert main(["derive", "seven-speed", "--latex"]) == 0
    assert "\\left[\\begin{matrix}" in capsys.readouterr().out


def test_unknown_model_is_one_line_and_exit_2():
    r = run("derive", "nope")
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0
    assert "unknown model 'nope'" in r.stderr
    assert "Traceback" not in r.stderr


def test_bad_mode_is_one_line(tmp_path):
    r = run("draw", "seven-speed", "--mode", "Cl9=locked", "-o", str(tmp_path / "x.dot"))
    assert r.returncode == 2
    assert "ModeError" in r.stderr and "Cl9" in r.stderr


def test_draw_writes_dot(tmp_path):
    out = tmp_path / "g.dot"
    assert main(["draw", "seven-speed", "-o", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("digraph") and "derivative" in text


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz not installed")
def test_draw_svg(tmp_path):
    out = tmp_path / "g.svg"
    assert main(["draw", "seven-speed", "--mode", "Cl2=locked", "-o", str(out)]) == 0
    assert out.read_text().lstrip().startswith(("<?xml", "<svg"))
