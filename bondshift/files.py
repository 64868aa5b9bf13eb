"""How bondshift writes its outputs: atomically, and never over a file it was not told to replace.

Every figure, CSV, JSON, TOML and Parquet file the package writes goes through
:func:`atomic_output` (or :func:`write_text_atomic`): the content is written to a hidden
temporary file in the destination's folder, flushed to disk, then renamed over the
destination with :func:`os.replace`.  A process killed while writing (``kill -9``, power loss)
leaves the previous file or the new one, never a 0-byte or half-written one; the temporary file
(``.<name>.<random>.tmp<suffix>``) is removed on any error.

:func:`refuse_overwrite` is the check of the options that name one output file
(``draw -o``, ``sweeps pareto -o``, ``sweeps calibrate -o``, ``sweep --pareto/--calibration``):
an existing file is replaced only with ``--force``.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["OutputExistsError", "atomic_output", "refuse_overwrite", "write_text_atomic"]


class OutputExistsError(FileExistsError):
    """An output file exists and the command was not told to replace it (one readable line)."""


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed over ``path`` when the block ends without error.

    The temporary file keeps the suffix of ``path`` (``.png``, ``.parquet``, ...), so writers
    that choose a format by suffix (matplotlib, Graphviz) choose the same one; it starts with
    a dot, so dataset readers (pyarrow) and globs of the outputs ignore it.  The destination's
    folder is created if needed.

    Parameters
    ----------
    path : path-like
        The output file.

    Yields
    ------
    pathlib.Path
        The temporary file (created empty); write it completely inside the block.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        _fsync(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _fsync(path: Path) -> None:
    with path.open("rb") as fh:
        os.fsync(fh.fileno())


def write_text_atomic(path: str | os.PathLike, text: str, *, encoding: str = "utf-8", newline: str | None = None
                      ) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_output`); return the path.

    Parameters
    ----------
    path : path-like
        The output file.
    text : str
        Its whole content.
    encoding : str
        Text encoding.
    newline : str, optional
        As for :func:`open` (``""`` for CSV written with :mod:`csv`).
    """
    path = Path(path)
    with atomic_output(path) as tmp, tmp.open("w", encoding=encoding, newline=newline) as fh:
        fh.write(text)
    return path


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
