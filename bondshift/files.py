"""How bondshift writes its outputs: atomically, and never over a file it was not told to replace.

Every figure, CSV, JSON, TOML and Parquet file the package writes goes through
:func:`~codegen.files.atomic_output` (or :func:`~codegen.files.write_text_atomic`, both
from :mod:`codegen.files` and re-exported here): the content is written to a hidden
temporary file in the destination's folder, flushed to disk, then renamed over the
destination with :func:`os.replace`.  A process killed while writing (``kill -9``, power loss)
leaves the previous file or the new one, never a 0-byte or half-written one; the temporary file
(``.<name>.<random>.tmp<suffix>``) is removed on any error.

:func:`refuse_overwrite` is the check of the options that name one output file
(``draw -o``, ``sweeps pareto -o``, ``sweeps calibrate -o``, ``sweep --pareto/--calibration``):
an existing file is replaced only with ``--force``.
"""

from __future__ import annotations

import os
from pathlib import Path

from codegen.files import atomic_output, write_text_atomic

__all__ = ["OutputExistsError", "atomic_output", "refuse_overwrite", "write_text_atomic"]


class OutputExistsError(FileExistsError):
    """An output file exists and the command was not told to replace it (one readable line)."""


def refuse_overwrite(path: str | os.PathLike, force: bool, option: str) -> Path:
    """``path`` if it may be written: it does not exist, or ``force`` is set.

    Parameters
    ----------
    path : path-like
        The output file an option names.
    force : bool
        ``--force`` was given.
    option : str
        The option, named in the message (``"-o"``, ``"--pareto"``).

    Raises
    ------
    OutputExistsError
        When ``path`` exists and ``force`` is false: the message names the file and the ways out.
    IsADirectoryError
        When ``path`` is a folder.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{option} {str(path)!r} is a folder; give a file name")
    if path.exists() and not force:
        raise OutputExistsError(f"{option} {str(path)!r} exists; pass --force to replace it, or choose another name")
    return path
