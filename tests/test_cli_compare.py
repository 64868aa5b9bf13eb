"""``bondshift compare`` / ``simulate`` with scenario files, ``--json`` everywhere, one-line errors, help examples.

Driven as a user drives them: through :func:`bondshift.cli.main` (stdout and stderr captured) and,
for the entry point itself, a subprocess.  Only the ramp and the PID are simulated (short shifts).
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import typer.main
from cli_helpers import png_size, run_main

from bondshift.cli import app, main
from bondshift.progress import controller_progress
from bondshift.schema import read_metrics, validate_metrics

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "scenario-3-4.toml"


@pytest.fixture(scope="module")
def example_run(tmp_path_factory):
    """``bondshift compare --scenario examples/scenario-3-4.toml --json``, run once for the module."""
    out = tmp_path_factory.mktemp("example")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["compare", "--scenario", str(EXAMPLE), "-o", str(out), "--json"])
    return code, stdout.getvalue(), stderr.getvalue(), out


# ----------------------------------------------------------------------------- the example file
def test_example_scenario_runs_and_prints_only_the_metrics_document(example_run):
    code, stdout, stderr, out = example_run
    assert code == 0 and stderr == ""  # no progress with --json (and no terminal)
    doc = json.loads(stdout)  # nothing but JSON on stdout
    validate_metrics(doc)
    assert list(doc["controllers"]) == ["ramp", "pid"]  # the file's controllers, in its order
    sc = doc["scenario"]
    assert sc["duration"] == 1.5 and sc["from_gear"] == "3" and sc["to_gear"] == "4"
    assert sc["description"] == "3-4 power-on upshift, ramp against PID"
    assert sc["controller_settings"] == {"ramp": {"t_speed": 0.4},
                                         "pid": {"kp": 9.09, "ki": 8.84, "kd": 0.00811, "speed_time": 0.4}}
    assert read_metrics(out / "metrics.json") == doc  # the file on disk is the same document


def test_example_scenario_writes_diagrams_with_targets(example_run):
    *_, out = example_run
    assert png_size(out / "shift_34_overlay.png") == (1200, 1680)
    for name in ("ramp", "pid"):
        assert png_size(out / f"shift_34_{name}.png") == (1200, 1560)
    pid, ramp = (out / "shift_34_pid.svg").read_text(), (out / "shift_34_ramp.svg").read_text()
    for role in ("oncoming_torque", "oncoming_capacity", "oncoming_command", "offgoing_torque", "offgoing_capacity",
                 "offgoing_command"):
        assert f'id="line-{role}"' in pid  # commanded, delivered and transmitted clutch torques
    assert 'id="line-target_speed"' in pid and "target (controller) (w_Cl1_target)" in pid
    assert 'id="line-target_speed"' not in ramp  # open loop: nothing tracked
    overlay = (out / "shift_34_overlay.svg").read_text()
    assert 'id="pid/target_speed"' in overlay and 'id="ramp/target_speed"' not in overlay
    header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "controller" and "peak_jerk_mps3" in header


def test_command_line_overrides_the_file(tmp_path, capsys):
    code, out, err = run_main(capsys, "simulate", "--scenario", str(EXAMPLE), "-c", "ramp", "--duration", "1.0",
                              "--speed", "2400", "-o", str(tmp_path), "--json")
    assert code == 0, err
    doc = json.loads(out)
    validate_metrics(doc)
    sc = doc["scenario"]
    assert list(doc["controllers"]) == ["ramp"]  # -c beats the file's two controllers
    assert sc["duration"] == 1.0 and sc["engine_speed_rpm"] == 2400.0  # given: override
    assert sc["engine_torque"] == 250.0 and sc["friction"] == "coulomb"  # not given: the file's
    assert sc["controller_settings"] == {"ramp": {"t_speed": 0.4}}  # the file's settings of the chosen controller
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "metrics.csv", "metrics.json", "shift_34_ramp.png", "shift_34_ramp.svg"]  # no one-controller overlay


def test_simulate_table_output(tmp_path, capsys):
    code, out, err = run_main(capsys, "simulate", "-c", "ramp", "--duration", "1.0", "-o", str(tmp_path))
    assert code == 0 and err == ""  # no progress bar without a terminal
    lines = out.splitlines()
    assert lines[0].split() == ["metric", "ramp"] and lines[-1] == f"wrote 4 files to {tmp_path}/"
    assert "simulating" not in out


# ----------------------------------------------------------------------------- --json everywhere
@pytest.mark.parametrize(
    ("args", "check"),
    [
        (["models", "--json"], lambda d: "seven-speed" in d and all(isinstance(v, str) for v in d.values())),
        (["derive", "seven-speed", "--json"], lambda d: d["states"] == ["w_R3", "w_C2", "w_R2"]),
        (["derive", "dc-motor-gear", "--json"], lambda d: "states" in d and "equations" in d),
    ],
)
def test_json_output_is_one_document(capsys, args, check):
    code, out, err = run_main(capsys, *args)
    assert code == 0 and err == ""
    assert check(json.loads(out))


# ----------------------------------------------------------------------------- errors
def bad_file(tmp_path: Path, text: str) -> str:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


BAD = [
    ("unknown controller", lambda d: ["simulate", "-c", "nope"], r"unknown controller 'nope'; choose from ramp, pid"),
    ("unknown controller in compare", lambda d: ["compare", "--controllers", "ramp,fuzzy"],
     r"unknown controller 'fuzzy'"),
    ("bad gear", lambda d: ["simulate", "--from", "3", "--to", "9"], r"unknown gear '9'"),
    ("non-single-step shift", lambda d: ["compare", "--from", "1", "--to", "5"], r"only shifts that release one"),
    ("bad scenario-file key", lambda d: ["compare", "--scenario", bad_file(d, "[controller.pid]\nkpp = 3\n")],
     r"bad\.toml: controller\.pid\.kpp: unknown key 'kpp'; allowed: kp, ki, kd"),
    ("bad scenario-file value", lambda d: ["compare", "--scenario", bad_file(d, "[scenario]\ndt = 'small'\n")],
     r"scenario\.dt: expected a finite number, found string 'small'"),
    ("bad scenario-file friction", lambda d: ["simulate", "--scenario", bad_file(d, "[scenario]\nfriction = 'x'\n")],
     r"scenario\.friction: unknown friction model 'x'; allowed: coulomb, viscous, stribeck, karnopp"),
    ("unparsable scenario file", lambda d: ["compare", "--scenario", bad_file(d, "[scenario\n")], r"cannot parse"),
    ("missing scenario file", lambda d: ["compare", "--scenario", str(d / "missing.toml")],
     r"missing\.toml: no such file"),
    ("several controllers for simulate", lambda d: ["simulate", "--scenario", str(EXAMPLE)],
     r"simulate runs one controller .* \(ramp, pid\); choose one with -c NAME"),
    ("dt not dividing duration", lambda d: ["simulate", "-c", "ramp", "--dt", "0.03", "--duration", "1.0"],
     r"does not divide the duration"),
    ("bad option value", lambda d: ["simulate", "--speed", "fast"], r"Invalid value for '--speed'.*simulate --help"),
    ("unknown option", lambda d: ["compare", "--controler", "pid"], r"No such option: --controler"),
    ("unknown command", lambda d: ["simulat"], r"No such command 'simulat'"),
    ("missing argument", lambda d: ["derive"], r"Missing argument"),
]


@pytest.mark.parametrize(("case", "args", "pattern"), BAD, ids=[b[0] for b in BAD])
def test_bad_invocations_are_one_line_on_stderr(tmp_path, capsys, case, args, pattern):
    argv = args(tmp_path)
    if argv[0] in ("simulate", "compare"):
        argv += ["-o", str(tmp_path / "out")]
    code, out, err = run_main(capsys, *argv)
    assert code != 0, case
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err  # exactly one line
    assert err.startswith("error: ") and "Traceback" not in err
    assert re.search(pattern, err), err
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_entry_point_error_is_one_line_and_debug_shows_the_traceback(tmp_path):
    cmd = [sys.executable, "-m", "bondshift.cli", "compare", "--scenario", str(tmp_path / "missing.yaml")]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == f"error: ScenarioFileError: {tmp_path / 'missing.yaml'}: no such file\n"
    r = subprocess.run([cmd[0], "-m", "bondshift.cli", "--debug", *cmd[3:]], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode != 0 and "Traceback" in r.stderr and "ScenarioFileError" in r.stderr


# ----------------------------------------------------------------------------- help and progress
def commands():
    group = typer.main.get_command(app)
    for name, cmd in group.commands.items():
        if name != "sweeps":  # the sweeps group: bondshift/sweep_cli.py
            yield name, cmd


@pytest.mark.parametrize("name", [n for n, _ in commands()])
def test_every_command_help_has_an_example(capsys, name):
    code, out, _ = run_main(capsys, name, "--help")
    assert code == 0
    text = " ".join(out.split())
    assert re.search(r"Examples?: `bondshift " + re.escape(name), text), text


def test_simulate_and_compare_help_say_the_command_line_overrides_the_file(capsys):
    for name in ("simulate", "compare"):
        code, out, _ = run_main(capsys, name, "--help")
        text = " ".join(out.replace("│", " ").split())
        assert code == 0 and "--scenario" in text and "Options given on the command line override the file" in text
        assert "--json" in text and "no progress bar" in text


def test_progress_bar_counts_controllers(capsys):
    with controller_progress(2, enabled=True) as report:
        report("ramp", 0, 2)
        report("pid", 1, 2)
    err = capsys.readouterr().err
    assert "2/2" in err and "controllers" in err
    with controller_progress(2) as report:  # no terminal here: no bar
        assert report is None
    fallback = []
    with controller_progress(2, enabled=False, fallback=lambda *a: fallback.append(a)) as report:
        report("ramp", 0, 2)
    assert fallback == [("ramp", 0, 2)]
    assert capsys.readouterr() == ("", "")


def test_help_shows_the_units_in_brackets(capsys):
    """Help texts are plain text: ``[rpm]``, ``[s]``, ``[N m]`` are units, not markup a renderer may eat."""
    code, out, _ = run_main(capsys, "simulate", "--help")
    text = " ".join(out.split())
    assert code == 0
    for unit in ("shift [rpm]", "shift [N m]", "time [s]"):
        assert unit in text, unit


def test_a_kick_down_reports_its_torque_response(tmp_path, capsys):
    # the time from the shift command to 90 % of the new gear's torque: a PODS's metric, in the table and the JSON
    code, out, err = run_main(capsys, "compare", "--from", "5", "--to", "4", "--speed", "2000", "--torque", "200",
                              "--controllers", "ramp,pid", "--no-figures", "-o", str(tmp_path), "--json")
    assert code == 0, err
    doc = json.loads(out)
    validate_metrics(doc)
    for name in ("ramp", "pid"):
        m = doc["controllers"][name]
        assert m["shift_type"] == "PODS" and 0.0 < m["torque_response_s"] < 1.5
        assert m["torque_response_s"] > m["speed_phase_s"]  # the new gear's torque comes after the lock
    code, out, _ = run_main(capsys, "compare", "--controllers", "ramp", "--no-figures", "-o", str(tmp_path / "up"))
    assert code == 0 and "torque_response_s" not in out  # an upshift has no such row
