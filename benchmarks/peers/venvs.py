"""Peer tools' virtual environments: created on first use, every install command logged to one file.

The benchmarks' peers (``runner.py``: bond-graph tools; ``mpc.py``: do-mpc and acados) each live in
a virtual environment of their own, separate from the project's ``.venv`` (their pins conflict
with ours, e.g. do-mpc's CasADi).  :func:`installer` opens the environment's install log
(``<venv>-install.log`` beside it) and gives a runner of commands whose output goes there, and
:func:`create` makes the environment when it does not exist yet.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["create", "install_log", "installer", "python_of"]


def python_of(venv: Path) -> Path:
    """The interpreter of ``venv`` (POSIX layout)."""
    return Path(venv) / "bin" / "python"


def install_log(venv: Path) -> Path:
    """``<venv>-install.log``, beside the environment."""
    venv = Path(venv)
    return venv.parent / f"{venv.name}-install.log"


@contextlib.contextmanager
def installer(venv: Path) -> Iterator[Callable[..., bool]]:
    """A command runner whose commands and output are appended to :func:`install_log`; True when one succeeds."""
    with open(install_log(venv), "a") as out:
        def run(*cmd) -> bool:
            out.write("$ " + " ".join(map(str, cmd)) + "\n")
            out.flush()
            return subprocess.run(list(map(str, cmd)), stdout=out, stderr=subprocess.STDOUT).returncode == 0

        yield run


def create(venv: Path, run: Callable[..., bool]) -> bool:
    """Create ``venv`` with this interpreter's ``venv`` module unless it exists; False when that failed."""
    return python_of(venv).exists() or run(sys.executable, "-m", "venv", venv)
