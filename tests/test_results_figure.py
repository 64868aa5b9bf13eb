"""Experiment 6's figure (:mod:`bondshift.results_figure`) and the table from saved rows (``--rows``)."""

from __future__ import annotations

import json
import re

import pytest

from bondshift import results as R  # noqa: N812 (the module under test, short)
from bondshift.results_figure import ratio_figure, ratio_points


def _metrics(jerk=1.0, heat=1000.0):
    return {"completed": True, "asked_s": R.TARGET, "speed_phase_s": 0.4, "target_s": 0.4, "peak_jerk_mps3": jerk,
            "clutch_energy_J": heat, "constraint_violations": 0, "solver_failures": 0, "phase_timeouts": 0,
            "landing_replans": 0}


def _row(shift, kind, jerk, heat, met, gearbox="seven-speed"):
    return {"shift": shift, "type": kind, "point": "2500 rpm / 250 N m", "gearbox": gearbox,
            "ramp": _metrics(3.0, 2000.0), "pid": _metrics(), "mimo_mpc": _metrics(jerk, 1000.0 * heat),
            "jerk_ratio": jerk, "heat_ratio": heat, "duration_ratio": 1.0, "equal_duration": True, "met": met,
            "why": "" if met else "jerk 1.20 x", "ramp_better_than": []}


TABLES = {
    "seven_speed": [_row("3->4", "POUS", 0.46, 0.78, True), _row("5->6", "PFUS", 1.2, 0.9, False),
                    {"shift": "2->1", "type": "PODS", "point": "x", "gearbox": "seven-speed", "ramp": _metrics(),
                     "pid": {"error": "PIDError: no feasible speed phase"}, "mimo_mpc": _metrics(), "met": False,
                     "why": "no comparison", "ramp_better_than": []}],
    "eight_speed": [_row("6->5", "PFDS", 0.27, 0.47, True, "zf-8hp70")],
}


def test_the_points_are_the_rows_with_both_ratios():
    points = ratio_points(TABLES)
    assert [(p["gearbox"], p["shift"], p["met"]) for p in points] == [
        ("seven-speed", "3->4", True), ("seven-speed", "5->6", False), ("zf-8hp70", "6->5", True)]


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_the_figure_is_written_in_the_format_of_its_suffix(tmp_path, suffix):
    out = ratio_figure(TABLES, tmp_path / f"sub/ratios{suffix}")
    head = out.read_bytes()[:64]
    assert head.startswith(b"\x89PNG") if suffix == ".png" else b"<svg" in out.read_bytes()[:2000]
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_nothing_to_draw_is_an_error_naming_the_fix(tmp_path):
    with pytest.raises(ValueError, match=r"no row with a MIMO/PID jerk and heat ratio.*--json FILE"):
        ratio_figure({"seven_speed": TABLES["seven_speed"][2:]}, tmp_path / "x.png")


def test_the_table_and_figure_from_saved_rows(tmp_path, capsys):
    rows = tmp_path / "rows.json"
    rows.write_text(json.dumps(TABLES))
    assert R.main(["--rows", str(rows), "--markdown", "--figure", str(tmp_path / "f.png")]) == 0
    out = capsys.readouterr().out
    assert "target met in 1 of 3 cases" in out and "target met in 1 of 1 cases" in out
    assert (tmp_path / "f.png").read_bytes().startswith(b"\x89PNG")


@pytest.mark.parametrize(("content", "match"), [
    ("{not json", r"--rows .*rows.json: Expecting property name"),
    ("[1, 2]", r"--rows .*rows.json: expected the JSON of --json \(table name -> list of rows\), found list"),
])
def test_a_file_that_is_not_saved_rows_is_one_line(tmp_path, capsys, content, match):
    rows = tmp_path / "rows.json"
    rows.write_text(content)
    with pytest.raises(SystemExit) as exc:
        R.main(["--rows", str(rows)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert re.search(match, err), err
