"""A damaged entry of the compile cache is rebuilt, with a warning, never loaded (issue 17 item 20)."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import casadi as ca
import pytest

from codegen.compiled import cache_entry_problem, check_path, compile_functions

pytestmark = pytest.mark.skipif(
    not any(os.access(os.path.join(d, "gcc"), os.X_OK) for d in os.environ.get("PATH", "").split(os.pathsep)),
    reason="needs gcc",
)


def _functions() -> list[ca.Function]:
    x = ca.SX.sym("x", 2)
    return [ca.Function("robust_cache_f", [x], [ca.vertcat(x[0] * x[1], x[0] + 2 * x[1])])]


def _value(lib) -> list[float]:
    return [float(v) for v in lib["robust_cache_f"]([3.0, 4.0]).full().ravel()]


CHILD = textwrap.dedent("""
    import casadi as ca, sys
    from codegen.compiled import compile_functions
    x = ca.SX.sym("x", 2)
    f = ca.Function("robust_cache_f", [x], [ca.vertcat(x[0] * x[1], x[0] + 2 * x[1])])
    lib = compile_functions([f], name="robust", cache_dir=sys.argv[1])
    print(lib.cached, lib.path, [float(v) for v in lib["robust_cache_f"]([3.0, 4.0]).full().ravel()])
""")


def _child(cache: Path) -> subprocess.CompletedProcess:
    """compile_functions in a child process: a library this process has loaded must not be damaged in place."""
    return subprocess.run([sys.executable, "-c", CHILD, str(cache)], capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).parents[1])


@pytest.fixture
def built(tmp_path):
    """The cache entry's path, built by a child process (never loaded by this one)."""
    proc = _child(tmp_path)
    cached, path, value = proc.stdout.split(" ", 2)
    assert proc.returncode == 0 and cached == "False" and value.strip() == "[12.0, 11.0]", proc.stderr
    path = Path(path)
    assert cache_entry_problem(path) is None
    assert json.loads(check_path(path).read_text())["size"] == path.stat().st_size
    return path


def _reload(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="codegen.compiled"):
        return compile_functions(_functions(), name="robust", cache_dir=tmp_path)


def test_an_intact_entry_is_loaded_without_a_word(built, tmp_path, caplog):
    again = _reload(tmp_path, caplog)
    assert again.cached and _value(again) == [12.0, 11.0] and not caplog.records


def test_a_garbled_entry_is_rebuilt_and_said_so(built, tmp_path, caplog):
    size = built.stat().st_size
    built.write_bytes(os.urandom(size))  # same size, other bytes
    again = _reload(tmp_path, caplog)
    assert not again.cached and _value(again) == [12.0, 11.0]
    assert "does not match the checksum" in caplog.text and built.name in caplog.text
    assert cache_entry_problem(again.path) is None


def test_an_entry_without_its_checksum_is_rebuilt(built, tmp_path, caplog):
    check_path(built).unlink()
    again = _reload(tmp_path, caplog)
    assert not again.cached and "has no checksum" in caplog.text and check_path(again.path).is_file()


def test_garbage_that_matches_a_forged_checksum_is_rebuilt_when_it_does_not_load(built, tmp_path, caplog):
    built.write_bytes(b"not a shared library" * 10)
    from codegen.compiled import _digest

    check_path(built).write_text(json.dumps({"size": built.stat().st_size,
                                                  "sha256": _digest(built)}))
    again = _reload(tmp_path, caplog)
    assert not again.cached and "does not load" in caplog.text and _value(again) == [12.0, 11.0]


def test_a_truncated_entry_is_rebuilt_not_loaded(built, tmp_path):
    """Loading a truncated library crashed with SIGBUS: the reload runs in a child process."""
    with built.open("r+b") as fh:
        fh.truncate(built.stat().st_size // 3)
    proc = _child(tmp_path)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert proc.stdout.startswith("False ") and proc.stdout.strip().endswith("[12.0, 11.0]")
    assert "is truncated" in proc.stderr and built.name in proc.stderr and "rebuilding it" in proc.stderr


def test_a_failing_compiler_is_one_error_with_its_exit_code_output_and_advice(tmp_path):
    from codegen.compiled import find_compiler, run_compiler
    from codegen.errors import CompilationError, CompilerNotFoundError

    try:
        cc = find_compiler(None)
    except CompilerNotFoundError:
        pytest.skip("no C compiler")
    bad = tmp_path / "bad.c"
    bad.write_text("int f(void) { return }\n")
    with pytest.raises(CompilationError, match=r"failed \(exit [1-9]\d*\) on .*bad\.c:\n(.|\n)*error(.|\n)*\ncheck it"):
        run_compiler([cc, "-c", str(bad), "-o", str(tmp_path / "bad.o")], f"on {bad}", timeout=60, hint="check it")
    with pytest.raises(CompilationError, match=r"running no-such-compiler .* failed"):
        run_compiler(["no-such-compiler", str(bad)], "on bad.c", timeout=60)
