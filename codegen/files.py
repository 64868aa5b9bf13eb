"""Atomic file writes: a complete new file or the previous one, never a half-written one.

Every file the toolkit writes (derived-model and derived-value caches, generated C sources and
their checksum sidecars here; figures, tables, adaptation states and exports in the layers
above, which import this module) goes through :func:`atomic_output`: the content is written to a
hidden temporary file in the destination's folder, flushed to disk (``fsync``), given its final
permissions, then renamed over the destination with :func:`os.replace`, which is atomic on
POSIX and Windows within one file system.  A process killed while writing (``kill -9``, power
loss) leaves the previous file or the new one; the temporary file
(``.<name>.<random>.tmp<suffix>``) is removed on any error, including ``KeyboardInterrupt``.

It lives in ``codegen`` because that is the lowest layer that writes files; it knows nothing of
what is written.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_output", "write_bytes_atomic", "write_text_atomic"]


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, *, mode: int = 0o644, folder_mode: int = 0o777) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed over ``path`` when the block ends without error.

    The temporary file keeps the suffix of ``path`` (``.png``, ``.parquet``, ...), so writers
    that choose a format by suffix (matplotlib, Graphviz, scipy's ``savemat``) choose the same
    one; it starts with a dot, so dataset readers (pyarrow) and globs of the outputs ignore it.
    The destination's folder is created if needed.

    Parameters
    ----------
    path : path-like
        The output file.
    mode : int
        Permission bits of the finished file (``0o644``; ``0o600`` for a private cache entry,
        ``0o755`` for a shared library).
    folder_mode : int
        Permission bits of folders created on the way (before the umask; ``0o700`` for a private
        cache).

    Yields
    ------
    pathlib.Path
        The temporary file (created empty); write it completely inside the block.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True, mode=folder_mode)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        _fsync(tmp)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _fsync(path: Path) -> None:
    with path.open("rb") as fh:
        os.fsync(fh.fileno())


def write_bytes_atomic(path: str | os.PathLike, data: bytes, *, mode: int = 0o644, folder_mode: int = 0o777
                       ) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_output`); return the path."""
    path = Path(path)
    with atomic_output(path, mode=mode, folder_mode=folder_mode) as tmp:
        tmp.write_bytes(data)
    return path


def write_text_atomic(path: str | os.PathLike, text: str, *, encoding: str = "utf-8", newline: str | None = None,
                      mode: int = 0o644) -> Path:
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
    mode : int
        Permission bits of the finished file.
    """
    path = Path(path)
    with atomic_output(path, mode=mode) as tmp, tmp.open("w", encoding=encoding, newline=newline) as fh:
        fh.write(text)
    return path
