"""``bondshift tune``: a shift of any gearbox tuned by the shipped tunings' procedure, written as a tuning file that
``simulate`` / ``compare --calibration`` apply; calibrations refuse another gearbox's or shift type's shift."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bondshift.calibration import CalibrationError, load_calibration, settings_for
from bondshift.cli import main
from bondshift.results import pair_cost, scenario_of
from bondshift.scenarios import ShiftScenario
from bondshift.tune_command import TuneError, parse_point, tune_request
from shift_control.phases import ShiftType
from shift_control.tunings import TUNINGS_DIR, load_tuning

# one operating point and a budget of three evaluations: the search's path, not its optimum (about 2 s)
TUNE = ["tune", "-c", "pid", "--shift", "7-8", "--gearbox", "zf-8hp70", "--point", "2000:150", "--screen", "2",
        "--evaluations", "3"]


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """The ``--json`` document and the file of one short tuning run."""
    import contextlib
    import io

    path = tmp_path_factory.mktemp("tune") / "pid-zf-8hp70-pous-7-8.toml"  # the default name
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main([*TUNE, "--write", str(path), "--json"]) == 0
    return json.loads(buf.getvalue()), path


def test_the_file_records_a_cost_its_values_reproduce(tuned):
    doc, path = tuned
    assert doc["file"] == str(path) and doc["evaluations"] == 3 and doc["type"] == "POUS"
    assert doc["reproduce"] == ("bondshift tune -c pid --shift 7-8 --type POUS --gearbox zf-8hp70 --point 2000:150 "
                                "--screen 2 --evaluations 3")
    record = load_tuning(path)  # the shipped tunings' reader accepts it
    assert record.gearbox == "zf-8hp70" and record.exact and ShiftType.POUS in record.exact_types
    again = pair_cost("pid", record.scenarios, record.values, "zf-8hp70")
    assert again == pytest.approx(record.cost, rel=1e-5) and record.cost == pytest.approx(doc["cost"], rel=1e-5)
    # the shipped default of the shift, measured on the same point, is in the record
    assert doc["default"] == "pid-8hp-pous-7-8" and doc["default_cost"] > 0
    assert f"costs {doc['default_cost']:.4f} on the same points" in " ".join(path.read_text().split())


def test_compare_applies_the_file_and_says_so(tuned, tmp_path, capsys):
    doc, path = tuned
    code = main(["compare", "--gearbox", "zf-8hp70", "--from", "7", "--to", "8", "--speed", "2000", "--torque", "150",
                 "--controllers", "pid,mimo_mpc", "--calibration", str(path), "--no-figures", "-o", str(tmp_path),
                 "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"]["description"] == f"calibration {path.name}"
    assert out["scenario"]["controller_settings"]["pid"] == doc["values"]  # the file's pid settings
    assert "mimo_mpc" not in out["scenario"]["controller_settings"]  # not in the file: its tuned defaults


SHIPPED_8HP_6_7 = str(TUNINGS_DIR / "mimo_mpc-8hp-pous-6-7.toml")


@pytest.mark.parametrize("argv, file, match", [
    (["compare", "--gearbox", "zf-8hp70", "--from", "7", "--to", "8", "--controllers", "mimo_mpc"], None,
     r"calibrates none of mimo_mpc on the 7-8 shift \(it calibrates pid there\)"),
    (["simulate", "-c", "pid", "--gearbox", "zf-8hp70", "--from", "7", "--to", "8", "--pedal", "0"], None,
     r"tuned for POUS shifts, the 7-8 shift here is a PFUS; tune it for this type \(bondshift tune --type PFUS\)"),
    (["compare", "--from", "6", "--to", "7", "--controllers", "mimo_mpc"], SHIPPED_8HP_6_7,
     r"tuned for the zf-8hp70 gearbox, not the seven-speed"),
], ids=["no controller of it", "another type", "another gearbox"])
def test_a_tuning_file_that_does_not_fit_is_one_line(tuned, tmp_path, capsys, argv, file, match):
    import re

    code = main([*argv, "--calibration", file or str(tuned[1]), "--no-figures", "-o", str(tmp_path)])
    err = capsys.readouterr().err
    assert code != 0 and len(err.strip().splitlines()) == 1 and re.search(match, err), err


def test_two_files_for_one_controller_are_refused(tuned, tmp_path, capsys):
    _, path = tuned
    code = main(["compare", "--gearbox", "zf-8hp70", "--from", "7", "--to", "8", "--controllers", "pid",
                 "--calibration", str(path), "--calibration", str(path), "--no-figures", "-o", str(tmp_path)])
    assert code != 0 and "pid is calibrated on the 7-8 shift by both" in capsys.readouterr().err


def test_a_calibration_checks_the_scenario_it_is_used_for():
    cal = load_calibration(TUNINGS_DIR / "mimo_mpc-8hp-pous-6-7.toml")
    assert cal.gearbox == "zf-8hp70" and cal.shift_types == ("POUS",) and cal.for_shift("6", "7").shift_type == "POUS"
    assert cal.covers("6", "7", ShiftType.POUS) and not cal.covers("6", "7", "PFUS")
    ok = settings_for(cal, ShiftScenario("6", "7", 2500.0, 250.0, gearbox="zf-8hp70"), "mimo_mpc")
    assert ok.values["trajectory_handover_time"] > 0
    with pytest.raises(CalibrationError, match="tuned for the zf-8hp70 gearbox, not the seven-speed"):
        settings_for(cal, ShiftScenario("6", "7", 2500.0, 250.0), "mimo_mpc")
    with pytest.raises(CalibrationError, match="tuned for POUS shifts, the 6-7 shift here is a PFUS"):
        settings_for(cal, ShiftScenario.coasting("6", "7", 2500.0, gearbox="zf-8hp70"), "mimo_mpc")
    assert settings_for(cal, ("6", "7"), "mimo_mpc") == ok  # a bare gear pair is not checked


def test_the_type_tunings_cover_their_types_only():
    cal = load_calibration(TUNINGS_DIR / "pid-pfds.toml")
    pair = next(iter(cal.shifts))  # every shift of a type tuning has the type's settings
    assert cal.shift_types == ("PFDS",) and cal.covers(*pair, "PFDS") and not cal.covers(*pair, "PODS")


@pytest.mark.parametrize("kwargs, match", [
    ({"controller": "ramp"}, r"-c 'ramp': tunings exist for pid, mpc and mimo_mpc \(the ramp has no search\)"),
    ({"shift": "34"}, r"--shift: a shift is written FROM-TO"),
    ({"shift_type": "POUX"}, r"--type 'POUX': expected one of POUS, PODS, PFUS, PFDS"),
    ({"shift": "4-3", "shift_type": "POUS"}, r"--type POUS: the shift 4-3 is a downshift, POUS an upshift"),
    ({"points": ["2500"]}, r"--point '2500': expected RPM:TORQUE \(e.g. 2500:250\) or RPM:coast"),
    ({"points": ["-5:100"]}, r"--point '-5:100': expected RPM:TORQUE"),
    ({"points": ["2500:coast", "2500:250"]}, r"must give one shift type: 2500 rpm coast is a PFUS, 2500 rpm / 250 N m"),
    ({"points": ["2500:250"], "shift_type": "PFUS"}, r"must give one shift type and --type PFUS"),
    ({"n_screen": 0}, r"--screen must be an integer >= 1, found 0"),
    ({"n_screen": 20, "max_evaluations": 10}, r"--evaluations 10 must be above --screen 20"),
    ({"n_screen": 3, "max_evaluations": 3}, r"--evaluations 3 must be above --screen 3"),
    ({"controller": "ramp", "points": ["x"]}, r"-c 'ramp'.*; --point 'x'"),  # every problem at once
    ({"noise_draws": 0}, r"--noise-draws: noise draws must be an integer in 1-8 .*found 0"),
    ({"shift": "2-4"}, r"the engine cannot hold the torque through the shift at 2500 rpm / 250 N m \(full load down "
                       r"to 248 N m over the 2-4's engine speeds\)"),
])
def test_bad_tuning_requests_name_the_option(kwargs, match):
    args = {"controller": "pid", "shift": "3-4", **kwargs}
    with pytest.raises(TuneError, match=match):
        tune_request(args.pop("controller"), args.pop("shift"), **args)


def test_a_request_takes_the_types_points_or_the_given_ones():
    req = tune_request("mimo_mpc", "5-4")
    assert req.shift_type is ShiftType.PODS and [p.label() for p in req.points] == ["2000 rpm / 200 N m",
                                                                                   "2500 rpm / 120 N m"]
    req = tune_request("pid", "5-4", points=["1500:coast"])
    assert req.shift_type is ShiftType.PFDS and req.key == "pid-seven-speed-pfds-5-4"
    assert parse_point("3500:Coast").engine_torque is None and parse_point("2000:150").engine_torque == 150.0
    assert scenario_of("5", "4", req.points[0]).shift_type is ShiftType.PFDS


def test_a_request_on_more_noise_draws_runs_them_and_says_how_to_reproduce_it():
    from bondshift.tune_command import _records, reproduce_command

    req = tune_request("pid", "5-4", points=["1500:coast"], noise_draws=3)
    records = _records(req)
    assert [r.get("noise_draw") for r in records] == [None, 0, 1, 2]  # the exact run, then three draws of its own
    assert reproduce_command(req).endswith("--point 1500:coast --noise-draws 3")
    assert "--noise-draws" not in reproduce_command(tune_request("pid", "5-4", points=["1500:coast"]))


def test_an_unknown_gear_is_the_gearbox_error():
    with pytest.raises(ValueError, match="unknown gear '9'"):
        tune_request("pid", "4-9")


def test_a_search_that_finds_nothing_better_keeps_the_default(monkeypatch):
    import bondshift.results as results
    from bondshift.tune_command import run_tune, tuning_file_text
    from shift_control.tunings import default_tuning

    real = results.search_tuning

    def worse(*args, **kwargs):  # the search as it runs, its result made worse than the default
        found = real(*args, **{**kwargs, "n_screen": 1, "max_evaluations": 2})
        return {**found, "values": {**found["values"], "kp": 99.0}, "cost": found["cost"] + 5.0}

    monkeypatch.setattr(results, "search_tuning", worse)
    seen = []
    req = tune_request("pid", "7-8", gearbox="zf-8hp70", points=["2000:150"], n_screen=1, max_evaluations=2)
    found = run_tune(req, lambda n, cost, best: seen.append((n, cost, best)))
    default = default_tuning("pid", "POUS", gearbox="zf-8hp70", shift=("7", "8"))
    assert not found["improved"] and found["values"] == dict(default.values)
    assert found["cost"] == found["default_cost"] and seen[0] == (0, found["default_cost"], found["default_cost"])
    assert "did not improve on it, so its values are kept" in " ".join(tuning_file_text(found).split())


def test_the_written_file_is_where_it_was_asked(tuned):
    _, path = tuned
    assert Path(path).is_file() and Path(path).read_text().startswith("# bondshift tuning pid-zf-8hp70-pous-7-8")


def test_a_pfus_search_of_the_mimo_mpc_chooses_its_path_and_measures_a_pathless_default_without_it(monkeypatch):
    import bondshift.results as results
    from bondshift.tune_command import chooses_path, evaluations_of, run_tune, tuning_file_text

    costs, searched = [], []

    def cost(controller, records, values, gearbox="", planned=True):
        costs.append(planned)
        return 2.0

    def search(controller, records, base, box, x0, *, planned, **kwargs):
        searched.append(planned)
        return {"values": dict(base.values), "cost": 1.5 if planned else 1.2, "search_cost": 1.0, "screen_cost": 1.0,
                "n_evaluations": 3, "n_screen": 2, "max_evaluations": 3, "sweep_points": 0, "records": records,
                "base": base.key, "gearbox": "seven-speed", "wall_s": 0.0, "box": dict(box), "planned": planned,
                "start": dict(x0)}

    monkeypatch.setattr(results, "pair_cost", cost)
    monkeypatch.setattr(results, "search_tuning", search)
    req = tune_request("mimo_mpc", "1-2", shift_type="PFUS", n_screen=2, max_evaluations=3)
    assert chooses_path(req) and evaluations_of(req) == 7
    found = run_tune(req)
    assert costs == [False]  # the shipped mimo_mpc-pfus-1-2 runs without its path (planned = false)
    assert searched == [True, False] and not found["planned"] and found["other"]["cost"] == 1.5
    text = " ".join(tuning_file_text(found).split())
    assert "planned = false" in text and "the same procedure with it reached 1.5000" in text
    assert not chooses_path(tune_request("mimo_mpc", "1-2")) and not chooses_path(tune_request("pid", "1-2",
                                                                                                shift_type="PFUS"))


@pytest.fixture(scope="module")
def tuned_folder(tmp_path_factory):
    """``tune --all`` on the Simpson three-speed of examples/ (a gearbox file), three evaluations a shift."""
    import contextlib
    import io

    folder = tmp_path_factory.mktemp("all") / "tunings"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["tune", "-c", "pid", "--gearbox", str(SIMPSON), "--all", "--write", str(folder), "--screen", "2",
                     "--evaluations", "3", "--json"]) == 0
    return json.loads(buf.getvalue()), folder


SIMPSON = Path(__file__).resolve().parents[1] / "examples" / "simpson-3.toml"


def test_tune_all_writes_one_file_per_shift_and_type(tuned_folder):
    doc, folder = tuned_folder
    got = sorted((r["shift"], r["type"]) for r in doc["runs"])
    assert got == [("1-2", "PFUS"), ("1-2", "POUS"), ("2-1", "PFDS"), ("2-1", "PODS"),
                   ("2-3", "PFUS"), ("2-3", "POUS"), ("3-2", "PFDS"), ("3-2", "PODS")] and doc["skipped"] == []
    assert sorted(p.name for p in folder.iterdir()) == sorted(f"pid-simpson-3-{t.lower()}-{s}.toml" for s, t in got)
    assert all(r["cost"] <= r["default_cost"] for r in doc["runs"])
    assert all(isinstance(r["violations"], list) for r in doc["runs"])  # the kept values' own runs (below)


def test_a_folder_of_tunings_applies_the_file_of_each_shift(tuned_folder, tmp_path, capsys):
    doc, folder = tuned_folder
    values = {(r["shift"], r["type"]): r["values"] for r in doc["runs"]}
    for argv, key in ((["--torque", "250"], ("2-3", "POUS")), (["--pedal", "0", "--duration", "6"], ("2-3", "PFUS"))):
        code = main(["compare", "--gearbox", str(SIMPSON), "--from", "2", "--to", "3", *argv, "--controllers", "pid",
                     "--calibration", str(folder), "--no-figures", "-o", str(tmp_path), "--json"])
        assert code == 0
        out = json.loads(capsys.readouterr().out)
        assert out["scenario"]["controller_settings"]["pid"] == values[key]


@pytest.mark.parametrize("argv, match", [
    (["compare", "--gearbox", str(SIMPSON), "--from", "2", "--to", "3", "--controllers", "mimo_mpc"],
     r"no file of this folder calibrates mimo_mpc on the 2-3 POUS of simpson-3 \(tune it: bondshift tune -c mimo_mpc "
     r"--shift 2-3 --type POUS --write "),
    (["simulate", "-c", "pid", "--from", "2", "--to", "3"], r"no file of this folder calibrates pid on the 2-3 POUS "
                                                            r"of seven-speed"),
], ids=["another controller", "another gearbox"])
def test_a_folder_without_the_shift_is_one_line(tuned_folder, tmp_path, capsys, argv, match):
    import re

    _, folder = tuned_folder
    code = main([*argv, "--calibration", str(folder), "--no-figures", "-o", str(tmp_path)])
    err = capsys.readouterr().err
    assert code != 0 and len(err.strip().splitlines()) == 1 and re.search(match, err), err


def test_tune_all_refuses_what_it_does_not_take(tmp_path, capsys):
    code = main(["tune", "--all", "--type", "POUS", "--write", str(tmp_path)])
    assert code == 2 and "--all tunes every shift at its type's points; leave out --type" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    with pytest.raises(TuneError, match="with --all it is a folder for one file per shift, found a file"):
        from bondshift.tune_command import run_tune_all

        run_tune_all("pid", str(SIMPSON), str(tmp_path / "file"), 2, 3, True)


def test_a_cycle_takes_a_folder_of_tunings(tuned_folder, tmp_path, capsys):
    _, folder = tuned_folder
    code = main(["cycle", "short", "-c", "pid", "--gearbox", str(SIMPSON), "--calibration", str(folder), "-o",
                 str(tmp_path), "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    shifts = {s["index"]: (s["shift"], s["type"]) for s in doc["shifts"]}
    assert doc["calibration"]["gear_pairs"] == ["1-2", "2-1", "2-3", "3-2"]
    assert doc["calibration"]["calibrated_shifts"] == sorted(shifts)  # each shift found its own file


def _file(folder, name, gearbox="seven-speed", shift="3-4", shift_type="POUS", kp=10.0):
    path = folder / name
    path.write_text(f'version = 1\ngearbox = "{gearbox}"\n[shifts."{shift}"]\ncontroller = "pid"\n'
                    f'shift_type = "{shift_type}"\n[shifts."{shift}".settings]\nkp = {kp}\n')
    return path


def test_a_folder_answers_each_shift_from_its_one_file(tmp_path):
    from bondshift.calibration import CalibrationSet, load_calibrations
    from gearbox_models.gearboxes import load_gearbox

    _file(tmp_path, "a.toml", kp=11.0)
    _file(tmp_path, "b.toml", shift_type="PFUS", kp=12.0)
    _file(tmp_path, "c.toml", gearbox="zf-8hp70", kp=13.0)
    cal = load_calibrations(tmp_path)
    assert isinstance(cal, CalibrationSet) and len(cal.calibrations) == 3
    mine = cal.for_gearbox(load_gearbox(None))
    assert len(mine.calibrations) == 2 and mine.gear_pairs("pid") == ["3-4"]
    assert mine.entry("3", "4", "pid", "POUS").values == {"kp": 11.0}
    assert mine.entry("3", "4", "pid", ShiftType.PFUS).values == {"kp": 12.0}
    assert mine.entry("3", "4", "mpc", "POUS") is None and mine.entry("4", "5", "pid", "POUS") is None
    _file(tmp_path, "d.toml", kp=14.0)
    with pytest.raises(CalibrationError, match=r"a.toml and d.toml both calibrate pid on the 3-4 shift; keep one"):
        load_calibrations(tmp_path).for_gearbox(load_gearbox(None)).entry("3", "4", "pid", "POUS")
    with pytest.raises(CalibrationError, match=r"none of its 4 calibration files is for the simpson-3 gearbox"):
        load_calibrations(tmp_path).for_gearbox(load_gearbox(str(SIMPSON)))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(CalibrationError, match=r"a calibration folder holds \.toml or \.json calibration files, found"):
        load_calibrations(empty)


def test_tune_all_on_dask_finds_what_it_finds_in_turn(tuned_folder, tmp_path):
    import subprocess
    import sys

    doc, _ = tuned_folder
    folder = tmp_path / "dask"
    # in a process of its own: importing distributed here would change what later tests of missing extras see
    r = subprocess.run([sys.executable, "-m", "bondshift.cli", "tune", "-c", "pid", "--gearbox", str(SIMPSON), "--all",
                        "--write", str(folder), "--screen", "2", "--evaluations", "3", "--workers", "2", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    on_dask = json.loads(r.stdout)
    assert [(r["shift"], r["type"], r["cost"], r["values"]) for r in on_dask["runs"]] == [
        (r["shift"], r["type"], r["cost"], r["values"]) for r in doc["runs"]]  # the same searches, the same order
    assert len(list(folder.glob("*.toml"))) == 8


def test_workers_are_for_all_only(capsys):
    assert main(["tune", "--shift", "3-4", "--workers", "2"]) == 2
    assert "--workers and --scheduler spread the shifts of --all" in capsys.readouterr().err


def test_a_drive_from_standstill_takes_a_folder_of_tunings(tuned_folder):
    """The speed-trace drive (WLTC, a trace file) runs each shift with its file, as the pedal cycles do."""
    from bondshift.calibration import load_calibrations
    from bondshift.cycle import run_drive
    from bondshift.cycle_command import _powertrain
    from bondshift.speed_trace import load_speed_trace

    _, folder = tuned_folder
    trace = load_speed_trace(Path(__file__).resolve().parents[1] / "examples" / "speed-trace-urban.csv")
    result = run_drive(trace, "pid", params=_powertrain(str(SIMPSON)), duration=12.0,
                       calibration=load_calibrations(folder))
    ups = [r for r in result.records if r.from_gear == "1" and r.to_gear == "2"]
    assert ups and all(r.calibrated for r in ups)


def test_all_requests_refuses_a_request_every_shift_shares_before_any_shift():
    from bondshift.tune_command import all_requests

    with pytest.raises(TuneError, match=r"-c 'ramp': tunings exist for pid, mpc and mimo_mpc.*; --screen must be an "
                                        r"integer"):
        all_requests("ramp", gearbox=str(SIMPSON), n_screen=0)


def _fake_search(monkeypatch, default_cost: float, found_cost: float, check_run: dict) -> None:
    """``run_tune`` without simulations: the default costs ``default_cost``, the search returns the base's values at
    ``found_cost``, and every check run of the kept values gives the metrics ``check_run``."""
    import bondshift.experiments as experiments
    import bondshift.results as results

    def search(controller, records, base, box, x0, *, planned, **kwargs):
        return {"values": dict(base.values), "cost": found_cost, "search_cost": found_cost,
                "screen_cost": found_cost, "n_evaluations": 3, "n_screen": 2, "max_evaluations": 3, "sweep_points": 0,
                "records": records, "base": base.key, "gearbox": "seven-speed", "wall_s": 0.0, "box": dict(box),
                "planned": planned, "start": dict(x0)}

    monkeypatch.setattr(results, "pair_cost", lambda *a, **k: default_cost)
    monkeypatch.setattr(results, "search_tuning", search)
    monkeypatch.setattr(experiments, "evaluate", lambda kind, scenario, duration, **kwargs: dict(check_run))


def test_a_result_whose_shift_does_not_complete_is_a_failure_not_a_file(monkeypatch):
    from bondshift.tune_command import run_tune

    # the kept values' check run: the shift never locks
    _fake_search(monkeypatch, 12.0, 11.0, {"oncoming_locked": False, "offgoing_released": True, "completed": False,
                                           "constraint_violations": 0,
                                           "failure_reason": "oncoming element Cl1 never locked within 1.87 s"})
    with pytest.raises(TuneError, match=r"do not complete the shift at 2500 rpm / 250 N m: oncoming element Cl1 "
                                        r"never locked within 1.87 s; 2000 rpm / 150 N m: .*no file is written"):
        run_tune(tune_request("pid", "3-4", n_screen=2, max_evaluations=3))


def test_violation_samples_of_the_kept_values_are_said_in_the_document_and_the_file(monkeypatch):
    from bondshift.tune_command import document, run_tune, tuning_file_text

    # the kept values' check run: completes, two samples over
    _fake_search(monkeypatch, 1.0, 1.0, {"oncoming_locked": True, "offgoing_released": True, "completed": True,
                                         "constraint_violations": 2})
    found = run_tune(tune_request("pid", "3-2", shift_type="PODS", n_screen=2, max_evaluations=3))
    assert found["violations"] and all("2 constraint-violation samples" in v for v in found["violations"])
    assert document(found, "x.toml")["violations"] == found["violations"]
    assert "constraint-violation samples at" in " ".join(tuning_file_text(found).split())


def test_tune_all_leaves_out_a_shift_whose_search_fails_and_goes_on(tuned_folder, tmp_path, monkeypatch):
    import bondshift.tune_command as tc

    doc, _ = tuned_folder
    real = tc.run_tune

    def run_tune(req, progress=None):
        if req.key == "pid-simpson-3-pfus-2-3":
            raise TuneError("the best pid settings ... do not complete the shift at 2500 rpm / -20 N m: it "
                            "never locked")
        return real(req, progress)

    monkeypatch.setattr(tc, "run_tune", run_tune)
    out = json.loads(tc.run_tune_all("pid", str(SIMPSON), str(tmp_path / "t"), 2, 3, True))
    assert [(r["shift"], r["type"]) for r in out["runs"]] == [(r["shift"], r["type"]) for r in doc["runs"]
                                                              if (r["shift"], r["type"]) != ("2-3", "PFUS")]
    assert out["skipped"] == ["2-3 PFUS: the best pid settings ... do not complete the shift at 2500 rpm / -20 N m: it "
                              "never locked"]
    assert not (tmp_path / "t" / "pid-simpson-3-pfus-2-3.toml").exists()


def test_skip_shifts_are_the_single_swaps_between_gears_that_are_not_neighbours():
    """Against the shift table directly: every other pair of forward gears needs two or more swaps."""
    from bondshift.tune_command import skip_shifts
    from gearbox_models.gearboxes import as_gearbox
    from gearbox_models.shift_table import shift_elements_of_shift

    for name, some in (("seven-speed", ("7", "5")), ("zf-8hp70", ("8", "6"))):
        gb = as_gearbox(name)
        gears = list(gb.forward_gears)
        found = skip_shifts(gb)
        assert some in found and len(set(found)) == len(found)
        for a in gears:
            for b in gears:
                if abs(gears.index(a) - gears.index(b)) < 2:
                    assert (a, b) not in found
                    continue
                try:
                    shift_elements_of_shift(a, b, gb)
                    single = True
                except ValueError:
                    single = False
                assert ((a, b) in found) == single, (name, a, b)


def test_all_with_skips_adds_the_skip_shifts_and_says_which_cannot_run_at_the_type_points():
    from bondshift.tune_command import all_requests

    plain, _ = all_requests("pid")
    more, left_out = all_requests("pid", skips=True)
    keys = [r.key for r in more]
    assert keys[:len(plain)] == [r.key for r in plain]  # the neighbouring shifts first, as before
    assert {"pid-seven-speed-pods-7-5", "pid-seven-speed-pfds-7-5", "pid-seven-speed-pous-5-7"} <= set(keys)
    assert any(line.startswith("7-2 PODS: interlock: the engine would turn at") for line in left_out)


def test_skips_without_all_is_a_usage_error(capsys):
    assert main(["tune", "--shift", "7-5", "--skips"]) == 2
    assert "--skips adds the shifts that skip gears to --all" in capsys.readouterr().err


def test_the_siso_mpc_is_tuned_from_its_type_tuning_and_the_file_applies(tmp_path, capsys):
    path = tmp_path / "mpc-pfus-3-4.toml"
    assert main(["tune", "-c", "mpc", "--shift", "3-4", "--type", "PFUS", "--point", "2500:coast", "--screen", "2",
                 "--evaluations", "3", "--write", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["controller"] == "mpc" and doc["default"] == "mpc-pfus" and doc["cost"] <= doc["default_cost"]
    cal = load_calibration(path)
    applied = settings_for(cal, ShiftScenario.coasting("3", "4", 2500.0), "mpc")
    assert applied.controller == "mpc" and {"r_clutch", "r_du_clutch", "disturbance_noise"} <= set(applied.values)
    assert main(["compare", "--from", "3", "--to", "4", "--pedal", "0", "--duration", "7", "--controllers", "mpc",
                 "--calibration", str(path), "--json", "--out", str(tmp_path / "out")]) == 0
