"""Start-up: ``--help`` loads no heavy module; the per-user compile cache, its environment variables and its
``compiling ...`` line.  (The times themselves are measured in benchmarks/bench_cli.py, not here.)
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import casadi as ca
import pytest

from codegen.compiled import cache_entry_problem, cache_root, check_path, compile_functions, default_cache_dir

HEAVY = ("sympy", "casadi", "numpy", "matplotlib", "bondgraph", "bondshift.cycle", "bondshift.models", "dask")
"""Modules that ``bondshift --help`` must not import (each costs from 0.1 s to 1.4 s)."""


def _loaded_after(argv: list[str]) -> tuple[list[str], str]:
    """The HEAVY modules loaded after ``bondshift ARGV`` in a fresh interpreter, and what it printed."""
    code = ("import contextlib, io, json, sys\nfrom bondshift.cli import main\nbuf = io.StringIO()\n"
            f"with contextlib.redirect_stdout(buf):\n    code = main({argv!r})\n"
            f"print(json.dumps({{'code': code, 'out': buf.getvalue(), "
            f"'loaded': [m for m in {list(HEAVY)!r} if m in sys.modules]}}))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert doc["code"] == 0
    return doc["loaded"], doc["out"]


@pytest.mark.parametrize("argv", [["--help"], ["cycle", "--help"], ["derive", "--help"], ["sweep", "--help"],
                                  ["tune", "--help"]])
def test_help_imports_no_heavy_module(argv):
    loaded, out = _loaded_after(argv)
    assert loaded == []
    assert "Usage:" in out


def test_cycle_help_names_every_built_in_profile():
    from bondshift.cli import CYCLE_PROFILES
    from bondshift.cycle import PROFILES

    assert CYCLE_PROFILES == tuple(PROFILES)  # the static help text follows the profiles
    _, out = _loaded_after(["cycle", "--help"])
    assert f"Built-in pedal profile: {', '.join(PROFILES)} (default thesis)" in " ".join(out.split())


# ------------------------------------------------------------------------------ where the cache is
@pytest.fixture
def clean_env(monkeypatch, tmp_path):
    """No bondshift cache variable, and a home of its own (platformdirs reads XDG_CACHE_HOME on Linux)."""
    monkeypatch.delenv("BONDSHIFT_CACHE_DIR", raising=False)
    monkeypatch.delenv("BONDSHIFT_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg-cache"))
    monkeypatch.chdir(tmp_path)
    return monkeypatch


@pytest.mark.skipif(sys.platform != "linux", reason="XDG_CACHE_HOME is the Linux cache folder")
def test_default_cache_is_per_user_not_the_working_folder(clean_env, tmp_path):
    assert cache_root() == tmp_path / "xdg-cache" / "bondshift"
    assert default_cache_dir() == tmp_path / "xdg-cache" / "bondshift" / "compiled"
    assert not (tmp_path / ".bondshift-cache").exists()


def test_cache_dir_variable_moves_the_cache_and_wins_over_the_older_name(clean_env, tmp_path):
    clean_env.setenv("BONDSHIFT_CACHE", str(tmp_path / "older"))
    assert default_cache_dir() == tmp_path / "older"  # the older name alone: the compiled folder itself
    clean_env.setenv("BONDSHIFT_CACHE_DIR", str(tmp_path / "moved"))
    assert cache_root() == tmp_path / "moved"
    assert default_cache_dir() == tmp_path / "moved" / "compiled"


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _functions(scale: float) -> list[ca.Function]:
    x = ca.SX.sym("x")
    return [ca.Function("startup_f", [x], [scale * x * x])]


def test_first_build_says_compiling_on_a_terminal_then_loads_silently(clean_env, tmp_path):
    clean_env.setenv("BONDSHIFT_CACHE_DIR", str(tmp_path / "cache"))
    terminal = _Terminal()
    clean_env.setattr(sys, "stderr", terminal)
    first = compile_functions(_functions(3.0), name="startup")
    assert not first.cached
    assert terminal.getvalue().startswith("compiling startup ... (once; cached in ")
    assert terminal.getvalue().count("\n") == 1
    assert first.path.parent == tmp_path / "cache" / "compiled"
    assert cache_entry_problem(first.path) is None and check_path(first.path).exists()  # sidecars kept
    assert float(first["startup_f"](2.0)) == 12.0
    again = compile_functions(_functions(3.0), name="startup")
    assert again.cached and again.path == first.path
    assert terminal.getvalue().count("\n") == 1  # nothing more: loaded from the cache


def test_no_compiling_line_when_stderr_is_not_a_terminal(clean_env, tmp_path, caplog):
    clean_env.setenv("BONDSHIFT_CACHE_DIR", str(tmp_path / "cache"))
    pipe = io.StringIO()
    clean_env.setattr(sys, "stderr", pipe)
    with caplog.at_level("INFO", logger="codegen.compiled"):
        lib = compile_functions(_functions(5.0), name="startup")
    assert not lib.cached and pipe.getvalue() == ""
    assert any(r.getMessage().startswith("compiling startup into ") for r in caplog.records)


def test_a_command_compiles_into_the_moved_cache_not_the_working_folder(tmp_path):
    """A process compiling from a new folder with BONDSHIFT_CACHE_DIR set: the library lands in that cache."""
    import os

    env = {k: v for k, v in os.environ.items() if k != "BONDSHIFT_CACHE"}
    env.update(BONDSHIFT_CACHE_DIR=str(tmp_path / "cache"), MPLBACKEND="Agg")
    work = tmp_path / "work"
    work.mkdir()
    code = ("import sys\nfrom codegen.compiled import compile_functions\nimport casadi as ca\n"
            "x = ca.SX.sym('x')\nlib = compile_functions([ca.Function('g', [x], [x + 1])], name='cmd')\n"
            "print(lib.path)\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert Path(r.stdout.strip()).parent == tmp_path / "cache" / "compiled"
    assert r.stderr == ""  # stderr is a pipe here: no compiling line
    assert list(work.iterdir()) == []  # nothing left in the folder the user is in


# ------------------------------------------------------------------------------ help is plain text
def _commands_of(module: str) -> list[list[str]]:
    """The command paths (e.g. ``["sweeps", "pareto"]``) whose help texts live in ``module``."""
    from bondshift.cli import app

    found = []
    for info in app.registered_commands:
        if info.callback.__module__ == module:
            found.append([info.name or info.callback.__name__])
    for group in app.registered_groups:
        for info in group.typer_instance.registered_commands:
            if info.callback.__module__ == module:
                found.append([group.name, info.name or info.callback.__name__])
    return found


@pytest.mark.parametrize("argv", [[], *_commands_of("bondshift.cli"), *_commands_of("bondshift.sweep_cli")],
                         ids=lambda a: " ".join(a) or "bondshift")
def test_help_has_no_rest_double_backticks(argv, capsys):
    from bondshift.cli import main

    assert main([*argv, "--help"]) == 0
    out = capsys.readouterr().out
    assert "Usage:" in out and "``" not in out


# ------------------------------------------------------------------------------ figures last, or not at all
def test_no_figures_writes_the_metrics_only(tmp_path, capsys):
    from bondshift.cli import main

    assert main(["simulate", "-c", "ramp", "--duration", "1.0", "-o", str(tmp_path), "--no-figures"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.csv", "metrics.json"]
    assert capsys.readouterr().out.strip().splitlines()[-1] == f"wrote 2 files to {tmp_path}/"


@pytest.mark.parametrize("in_process", [False, True], ids=["figure-process", "in-process"])
@pytest.mark.parametrize("as_json", [False, True], ids=["table", "json"])
def test_the_figures_are_written_after_the_metrics_and_the_result(tmp_path, capsys, monkeypatch, as_json, in_process):
    """The result is on stdout and metrics.json on disk before the figures (seconds of rendering) start.

    By the figure process (bondshift.figure_process: matplotlib imported while the shift runs, PNG and
    SVG in two processes) or, with BONDSHIFT_FIGURE_PROCESS=0, in the command's own process.
    """
    import bondshift.compare
    import bondshift.figure_process
    from bondshift.cli import main

    seen = {}
    write_figures = bondshift.compare.write_figures
    render = bondshift.figure_process.FigureProcess.render

    def recording(result, out_dir):
        seen["stdout"] = capsys.readouterr().out
        seen["files"] = sorted(p.name for p in Path(out_dir).iterdir())
        return write_figures(result, out_dir)

    def recording_render(self, job):
        seen["stdout"] = capsys.readouterr().out
        seen["files"] = sorted(p.name for p in Path(job.out_dir).iterdir())
        return render(self, job)

    monkeypatch.setenv("BONDSHIFT_FIGURE_PROCESS", "0" if in_process else "1")
    monkeypatch.setattr(bondshift.compare, "write_figures", recording)
    monkeypatch.setattr(bondshift.figure_process.FigureProcess, "render", recording_render)
    monkeypatch.setattr(bondshift.figure_process.threading, "active_count", lambda: 1)  # pytest's own threads
    argv = ["simulate", "-c", "ramp", "--duration", "1.0", "-o", str(tmp_path)] + (["--json"] if as_json else [])
    assert main(argv) == 0
    assert seen["files"] == ["metrics.csv", "metrics.json"]
    if as_json:
        assert json.loads(seen["stdout"])["controllers"]["ramp"]["completed"] is True
    else:
        assert "peak_jerk_mps3" in seen["stdout"] and "wrote" not in seen["stdout"]
        assert capsys.readouterr().out.strip() == f"wrote 4 files to {tmp_path}/"
    assert {p.suffix for p in tmp_path.iterdir()} == {".csv", ".json", ".png", ".svg"}


def _figure_job(tmp_path, name="pid"):
    """A FigureJob of a short simulated shift, and the Comparison it comes from."""
    from bondshift.compare import compare
    from bondshift.figure_process import figure_job
    from bondshift.scenarios import ShiftScenario

    result = compare(ShiftScenario(duration=1.0), [name], None)
    return figure_job(result, tmp_path / "process"), result


@pytest.mark.skipif(not hasattr(__import__("os"), "fork") or sys.platform == "darwin", reason="forks")
def test_the_figure_process_writes_the_same_files_as_the_command_itself(tmp_path, monkeypatch):
    """PNG and SVG from two processes are byte for byte the files one process writes (SVG after PNG)."""
    from bondshift.compare import write_figures
    from bondshift.figure_process import FigureProcess

    monkeypatch.setattr("bondshift.figure_process.threading.active_count", lambda: 1)
    monkeypatch.setenv("BONDSHIFT_FIGURE_PROCESS", "1")
    job, result = _figure_job(tmp_path)
    painter = FigureProcess.start()
    assert painter is not None
    paths = painter.render(job)
    painter.close()
    reference = write_figures(result, tmp_path / "reference")
    assert [p.name for p in paths] == [p.name for p in reference] == ["shift_34_pid.png", "shift_34_pid.svg"]
    for mine, theirs in zip(paths, reference, strict=True):
        assert mine.read_bytes() == theirs.read_bytes(), mine.name


@pytest.mark.skipif(not hasattr(__import__("os"), "fork") or sys.platform == "darwin", reason="forks")
def test_a_failure_in_the_figure_process_is_one_line_and_an_unused_one_ends(tmp_path, monkeypatch):
    import os

    from bondshift.figure_process import FigureJob, FigureProcess, FigureProcessError

    monkeypatch.setattr("bondshift.figure_process.threading.active_count", lambda: 1)
    monkeypatch.setenv("BONDSHIFT_FIGURE_PROCESS", "1")
    job, _ = _figure_job(tmp_path)
    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    painter = FigureProcess.start()
    with pytest.raises(FigureProcessError) as err:
        painter.render(FigureJob(**{**job.__dict__, "out_dir": str(blocked / "figures")}))
    assert str(err.value).startswith("figures not written: ") and "\n" not in str(err.value)
    painter.close()  # after render: nothing left to do
    unused = FigureProcess.start()
    pid = unused._pid
    unused.close()  # no job: the child exits at once and is waited for
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, 0)


def test_without_fork_or_with_it_turned_off_no_process_is_started(monkeypatch):
    from bondshift.figure_process import FIGURE_PROCESS_ENV, FigureProcess

    monkeypatch.setenv(FIGURE_PROCESS_ENV, "0")
    assert FigureProcess.start() is None
    monkeypatch.setenv(FIGURE_PROCESS_ENV, "1")
    monkeypatch.setattr("bondshift.figure_process.threading.active_count", lambda: 2)  # other threads: no fork
    assert FigureProcess.start() is None


@pytest.mark.skipif(not hasattr(__import__("os"), "fork") or sys.platform == "darwin", reason="forks")
@pytest.mark.parametrize(("cores", "load", "started"), [(2, 0.7, True), (2, 2.2, True), (2, 2.9, False),
                                                       (1, 0.0, False)])
def test_by_default_the_figure_process_starts_only_with_a_core_to_spare(monkeypatch, cores, load, started):
    from bondshift.figure_process import FIGURE_PROCESS_ENV, FigureProcess

    monkeypatch.delenv(FIGURE_PROCESS_ENV, raising=False)
    monkeypatch.setattr("bondshift.figure_process.threading.active_count", lambda: 1)
    monkeypatch.setattr("bondshift.figure_process.os.cpu_count", lambda: cores)
    monkeypatch.setattr("bondshift.figure_process.os.getloadavg", lambda: (load, load, load))
    painter = FigureProcess.start()
    assert (painter is not None) is started
    if painter is not None:
        painter.close()


@pytest.mark.skipif(not hasattr(__import__("os"), "fork") or sys.platform == "darwin", reason="forks")
def test_a_job_that_cannot_be_pickled_is_drawn_in_the_command_s_own_process(tmp_path, monkeypatch):
    from bondshift.figure_process import FigureProcess

    monkeypatch.setattr("bondshift.figure_process.threading.active_count", lambda: 1)
    monkeypatch.setenv("BONDSHIFT_FIGURE_PROCESS", "1")
    job, _ = _figure_job(tmp_path)
    painter = FigureProcess.start()

    def refuse(*a, **k):
        raise TypeError("cannot pickle 'generator' object")

    monkeypatch.setattr("bondshift.figure_process.pickle.dumps", refuse)
    paths = painter.render(job)
    assert [p.name for p in paths] == ["shift_34_pid.png", "shift_34_pid.svg"] and all(p.stat().st_size for p in paths)
    assert painter._pid is None  # the child was ended and waited for


def test_the_static_help_lists_follow_the_registries():
    # written out in bondshift.cli so that --help imports neither the registry nor numpy
    from bondshift.adapt import ADAPTING_CONTROLLERS
    from bondshift.cli import ADAPTING_IDS, CONTROLLER_IDS, FRICTION_LAWS, TUNABLE_IDS, TUNE_NOISE_RPM
    from bondshift.results import TUNING_NOISE_RPM
    from bondshift.tune_command import TUNABLE
    from gearbox_models.friction import FRICTION_MODELS
    from shift_control.registry import CONTROLLERS

    assert CONTROLLER_IDS == tuple(CONTROLLERS)
    assert ADAPTING_IDS == ADAPTING_CONTROLLERS
    assert TUNABLE_IDS == TUNABLE
    assert TUNE_NOISE_RPM == TUNING_NOISE_RPM
    assert FRICTION_LAWS == tuple(FRICTION_MODELS)
    _, out = _loaded_after(["simulate", "--help"])
    assert "ramp, pid, mpc, mimo_mpc or pid_trajectory." in " ".join(out.split())
