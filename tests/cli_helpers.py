"""Helpers of the command-line tests: run ``bondshift`` in-process, read PNG headers."""

from __future__ import annotations

import contextlib
import io
import struct
from pathlib import Path

from bondshift.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def png_size(path: Path) -> tuple[int, int]:
    """``(width, height)`` [px] from the PNG IHDR chunk, after checking the signature."""
    data = Path(path).read_bytes()[:24]
    assert data[:8] == PNG_MAGIC, f"{Path(path).name} is not a PNG"
    assert data[12:16] == b"IHDR", f"{Path(path).name} has no IHDR chunk first"
    return struct.unpack(">II", data[16:24])


def run_main(capsys, *args: str) -> tuple[int, str, str]:
    """``bondshift ARGS`` through :func:`bondshift.cli.main`: exit code, stdout, stderr (pytest's capsys)."""
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def run_quiet(*args: str) -> tuple[int, str, str]:
    """``main`` with stdout and stderr captured, for module-scoped fixtures (no capsys there)."""
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(list(args))
    return code, stdout.getvalue(), stderr.getvalue()
