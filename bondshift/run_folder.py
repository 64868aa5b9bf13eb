"""Run folders: without ``-o``, each ``simulate``, ``compare`` and ``cycle`` writes to a folder of its own.

``bondshift simulate -c pid --from 3 --to 4`` writes to
``bondshift-out/simulate-3-4-20261216-235901/`` and points ``bondshift-out/latest`` at it, so
the files of one run are never mixed with those of an earlier one (a ``compare`` figure beside a
``simulate`` metrics file).  With ``-o DIR`` the files go into ``DIR`` as given: a script or a
test that names its folder gets exactly that folder.
"""

from __future__ import annotations

import contextlib
import os
import re
from datetime import datetime
from pathlib import Path

__all__ = ["DEFAULT_OUT", "LATEST", "link_latest", "output_folder", "run_folder"]

DEFAULT_OUT = "bondshift-out"
"""The folder under which the run folders are made when ``-o`` is not given."""
LATEST = "latest"
"""Name of the symbolic link in :data:`DEFAULT_OUT` to the newest run folder."""


def _safe(part: str) -> str:
    """A file-name-safe form of a label part (``"3"``, ``"R"``, ``"drive.csv"``)."""
    return re.sub(r"[^A-Za-z0-9._]+", "_", part).strip("._") or "x"


def run_folder(base: str | os.PathLike[str], command: str, *labels: str, now: datetime | None = None) -> Path:
    """The path of a new run folder ``<base>/<command>-<labels>-<YYYYmmdd-HHMMSS>`` (not created here).

    The command creates it when it writes its first file, and calls :func:`link_latest` once it
    has written them all, so ``latest`` never points at a run that failed half-way.

    Parameters
    ----------
    base
        The folder that holds the run folders.
    command
        The command, e.g. ``"simulate"``.
    labels
        What the run is about, e.g. the shift's gears ``"3", "4"`` or a profile name.
    now
        The time in the name (default: now, local time).  When that name is taken (a second
        run within the same second) ``-2``, ``-3``, ... is appended.

    Returns
    -------
    Path
    """
    base = Path(base)
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    stem = "-".join([_safe(command), *(_safe(x) for x in labels), stamp])
    for n in range(1, 1000):
        folder = base / (stem if n == 1 else f"{stem}-{n}")
        if not folder.exists():
            return folder
    raise FileExistsError(f"{base}: 999 run folders named {stem}-*; remove some")


def link_latest(folder: str | os.PathLike[str]) -> Path | None:
    """Point ``<folder's parent>/latest`` at ``folder`` (replaced atomically).

    Returns
    -------
    Path or None
        The link, or None where symbolic links cannot be made (e.g. Windows without the
        privilege): the command's printed path is then the way to the run.
    """
    folder = Path(folder)
    tmp = folder.parent / f".{LATEST}-{os.getpid()}"
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()
    try:
        tmp.symlink_to(folder.name, target_is_directory=True)
        os.replace(tmp, folder.parent / LATEST)
    except OSError:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        return None
    return folder.parent / LATEST


def output_folder(out: str | os.PathLike[str], given: bool, command: str, *labels: str) -> tuple[Path, bool]:
    """Where a command writes: ``out`` itself when ``-o`` was given, else a new run folder under it.

    Parameters
    ----------
    out
        The ``-o`` value (its default when not given, :data:`DEFAULT_OUT`).
    given
        Whether the user gave ``-o``.
    command, labels
        As for :func:`run_folder`.

    Returns
    -------
    (Path, bool)
        The folder, and whether it is a run folder (then call :func:`link_latest` after writing).
    """
    return (Path(out), False) if given else (run_folder(out, command, *labels), True)
