"""Artefacts built in a temporary folder beside the target and moved into place when complete."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .errors import TargetExistsError

__all__ = ["check_target", "replace_folder", "staging_folder"]


def check_target(path: Path, force: bool, *, folder: bool = False) -> None:
    """Refuse an existing target unless ``force``.

    Parameters
    ----------
    path
        The file (or folder, with ``folder=True``) to be written.
    force
        Replace it.
    folder
        ``path`` is a folder: an existing empty folder is accepted.

    Raises
    ------
    TargetExistsError
        When ``path`` exists (a folder: and is not empty) and ``force`` is false, or when a
        folder target is an existing file (or the reverse).
    """
    if not path.exists():
        return
    if folder != path.is_dir():
        raise TargetExistsError(f"{path} exists and is {'a file' if folder else 'a folder'}; choose another path")
    if folder and not any(path.iterdir()):
        return
    if not force:
        raise TargetExistsError(f"{path} exists{' and is not empty' if folder else ''}; pass --force (force=True) "
                                "to replace it")


@contextlib.contextmanager
def staging_folder(target: Path) -> Iterator[Path]:
    """A fresh temporary folder in ``target``'s parent, removed on exit (whatever happens)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp"))
    try:
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def replace_folder(built: Path, target: Path) -> None:
    """Move the complete folder ``built`` to ``target`` (an existing ``target`` is removed first)."""
    if target.exists():
        old = target.with_name(f".{target.name}.old.{os.getpid()}")
        os.replace(target, old)
        os.replace(built, target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(built, target)
