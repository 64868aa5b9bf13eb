"""CasADi functions -> C -> a cached shared library -> ``casadi.external``.

The functions are written into one C file with :class:`casadi.CodeGenerator`, compiled
with the system C compiler (``gcc -O2 -shared -fPIC`` by default) and loaded back with
:func:`casadi.external`.  The shared library is cached on disk under a name that holds a
hash of the generated C source (and of the compiler command), so a model compiles once
per machine: later runs, and other processes, load the cached file.

Cache directory (:func:`default_cache_dir`): ``compiled/`` in the per-user cache folder of
bondshift (:func:`cache_root`: ``platformdirs.user_cache_dir("bondshift")``, e.g.
``~/.cache/bondshift`` on Linux), so every folder a user works in shares one cache; the
environment variable ``BONDSHIFT_CACHE_DIR`` moves that folder (CI sets it inside the clone), and
``BONDSHIFT_CACHE``, the older name, still names the compiled-code folder itself.

The first build of a library says ``compiling <name> ...`` on stderr when stderr is a terminal
(a person waits for it; pipes, CI logs and tests keep stderr for errors only), and always at
level INFO on the logger ``codegen.compiled``.

Every cache entry ``<stem>.so`` has a sidecar ``<stem>.so.check`` (its size and SHA-256, written
after the library is complete and renamed into place).  An entry is loaded only when the
library matches its sidecar: a truncated library (a compiler or a copy cut short; loading it
crashed the process with SIGBUS), a garbled one ("Cannot load shared library") or one without a
sidecar (a crash between the two writes, or a cache from before the sidecars) is rebuilt, and
a warning names it and says why (logger ``codegen.compiled``).

Compiler: the ``compiler`` argument, else ``$CC``, else the first of ``gcc``, ``cc``,
``clang`` on the ``PATH``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import casadi as ca

from .errors import CompilationError, CompilerNotFoundError
from .files import atomic_output, write_text_atomic

__all__ = [
    "DEFAULT_FLAGS",
    "CompiledLibrary",
    "cache_entry_problem",
    "cache_root",
    "check_path",
    "compile_functions",
    "default_cache_dir",
    "find_compiler",
    "generate_source",
]

DEFAULT_FLAGS: tuple[str, ...] = ("-O2", "-shared", "-fPIC")
"""Compiler flags of the shared library (``-lm`` is appended after the source)."""

_CANDIDATES = ("gcc", "cc", "clang")
_CHECK_SUFFIX = ".check"
_log = logging.getLogger(__name__)


CACHE_DIR_ENV = "BONDSHIFT_CACHE_DIR"
"""Environment variable that moves bondshift's cache folder (:func:`cache_root`)."""
COMPILED_DIR_ENV = "BONDSHIFT_CACHE"
"""Older environment variable naming the compiled-code folder itself (still honoured, after ``CACHE_DIR_ENV``)."""


def cache_root() -> Path:
    """bondshift's per-user cache folder: ``$BONDSHIFT_CACHE_DIR``, else ``platformdirs.user_cache_dir("bondshift")``.

    Nothing is created here; the folders are made on first use.
    """
    env = os.environ.get(CACHE_DIR_ENV)
    if env:
        return Path(env).expanduser()
    from platformdirs import user_cache_dir

    return Path(user_cache_dir("bondshift", appauthor=False))


def default_cache_dir() -> Path:
    """The compiled-code cache: ``<cache_root()>/compiled``, or ``$BONDSHIFT_CACHE`` when only that is set.

    ``BONDSHIFT_CACHE_DIR`` wins over ``BONDSHIFT_CACHE`` when both are set.
    """
    older = os.environ.get(COMPILED_DIR_ENV)
    if older and not os.environ.get(CACHE_DIR_ENV):
        return Path(older).expanduser()
    return cache_root() / "compiled"


def _is_terminal(stream) -> bool:
    try:
        return stream is not None and bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
        return False


def _announce(name: str, cache: Path) -> None:
    """The ``compiling <name> ...`` line of a first build (stderr only when it is a terminal; INFO log always)."""
    _log.info("compiling %s into %s", name, cache)
    if _is_terminal(sys.stderr):
        print(f"compiling {name} ... (once; cached in {cache})", file=sys.stderr, flush=True)


def find_compiler(compiler: str | None = None) -> str:
    """The path of the C compiler to use.

    Parameters
    ----------
    compiler
        A command name or path; default ``$CC``, else the first of ``gcc``, ``cc``, ``clang``.

    Raises
    ------
    CompilerNotFoundError
        When the requested compiler (or none of the candidates) is on the ``PATH``.
    """
    requested = compiler or os.environ.get("CC")
    candidates = (requested,) if requested else _CANDIDATES
    for c in candidates:
        found = shutil.which(c)
        if found:
            return found
    tried = ", ".join(candidates)
    raise CompilerNotFoundError(
        f"no C compiler found (tried {tried}); install gcc (e.g. 'apt-get install gcc') or set $CC / pass "
        "compiler=..., or use the pure CasADi functions (compiled=False), which need no compiler"
    )


def _c_name(name: str) -> str:
    out = re.sub(r"_+", "_", re.sub(r"\W", "_", name)).strip("_")
    return out if re.match(r"^[A-Za-z]", out) else f"f_{out}"


def generate_source(functions: Sequence[ca.Function], name: str = "bondshift") -> str:
    """The C source of ``functions`` in one file (CasADi's code generator, no header)."""
    cg = ca.CodeGenerator(f"{_c_name(name)}.c", {"with_header": False})
    for f in functions:
        cg.add(f)
    return cg.dump()


@dataclass(frozen=True)
class CompiledLibrary:
    """A loaded shared library of generated functions.

    Attributes
    ----------
    path
        The shared library on disk.
    source_hash
        Hash of the C source and compiler command (the cache key).
    functions
        Function name -> the :func:`casadi.external` function (same signature as the SX one).
    cached
        ``True`` when the library was found in the cache (no compiler run).
    """

    path: Path
    source_hash: str
    functions: Mapping[str, ca.Function]
    cached: bool

    def __getitem__(self, name: str) -> ca.Function:
        return self.functions[name]


def compile_functions(
    functions: Sequence[ca.Function],
    *,
    name: str = "bondshift",
    cache_dir: str | os.PathLike | None = None,
    compiler: str | None = None,
    flags: Sequence[str] = DEFAULT_FLAGS,
) -> CompiledLibrary:
    """Compile ``functions`` into one cached shared library and load them back.

    Parameters
    ----------
    functions
        CasADi functions with distinct names that are valid C identifiers.
    name
        Stem of the file names in the cache (the hash is appended).
    cache_dir
        Where the ``.c`` and ``.so`` files live (default :func:`default_cache_dir`).
    compiler, flags
        The compiler (see :func:`find_compiler`) and its flags.

    Returns
    -------
    CompiledLibrary
        With one external function per input function, under the same name.

    Raises
    ------
    CompilerNotFoundError
        If the library is not cached and no compiler is found.
    CompilationError
        If the compiler fails (its message and the source path are included).
    """
    functions = list(functions)
    names = [f.name() for f in functions]
    if len(set(names)) != len(names):
        raise CompilationError(f"function names must be distinct to share a library, found {names}")
    source = generate_source(functions, name)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    key = hashlib.sha256()
    key.update(source.encode())
    key.update(("\0".join(flags) + "\0" + (compiler or os.environ.get("CC") or "") + ca.__version__).encode())
    digest = key.hexdigest()[:20]
    stem = f"{_c_name(name)[:80]}_{digest}"
    so_path = cache / f"{stem}.so"
    problem = cache_entry_problem(so_path) if so_path.exists() else None
    cached = so_path.exists() and problem is None
    if problem is not None:
        _log.warning("compile cache: %s %s; rebuilding it", so_path, problem)
    if not cached:
        _announce(name, cache)
        _build(source, stem, cache, so_path, compiler, flags)
    try:
        loaded = {n: ca.external(n, str(so_path)) for n in names}
    except RuntimeError as exc:  # matched its checksum but does not load (e.g. built for another machine)
        if not cached:
            raise CompilationError(f"the library just compiled, {so_path}, does not load: {exc}") from exc
        _log.warning("compile cache: %s does not load (%s); rebuilding it", so_path, " ".join(str(exc).split())[:200])
        _build(source, stem, cache, so_path, compiler, flags)
        loaded = {n: ca.external(n, str(so_path)) for n in names}
        cached = False
    return CompiledLibrary(so_path, digest, MappingProxyType(loaded), cached)


def _build(source: str, stem: str, cache: Path, so_path: Path, compiler: str | None, flags: Sequence[str]) -> None:
    """Compile ``source`` into the cache entry ``so_path`` and write its sidecar."""
    cc = find_compiler(compiler)
    cache.mkdir(parents=True, exist_ok=True)
    c_path = cache / f"{stem}.c"
    write_text_atomic(c_path, source)
    _compile(cc, flags, c_path, so_path)


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def check_path(so_path: str | os.PathLike) -> Path:
    """The sidecar of a cache entry: ``<stem>.so.check`` (JSON ``{"size": bytes, "sha256": hex}``)."""
    so_path = Path(so_path)
    return so_path.with_name(so_path.name + _CHECK_SUFFIX)


def cache_entry_problem(so_path: str | os.PathLike) -> str | None:
    """Why the cached library ``so_path`` must not be loaded, or None when it matches its sidecar.

    Returns
    -------
    str or None
        E.g. ``"is truncated (1024 bytes, 16384 when built)"``, ``"does not match the checksum
        recorded when it was built"``, ``"has no checksum (.check file)"``.
    """
    so_path = Path(so_path)
    side = check_path(so_path)
    try:
        recorded = json.loads(side.read_text())
        size, sha = int(recorded["size"]), str(recorded["sha256"])
    except FileNotFoundError:
        return f"has no checksum ({side.name})"
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return f"has an unreadable checksum file {side.name} ({type(exc).__name__})"
    actual = so_path.stat().st_size
    if actual != size:
        return f"is {'truncated' if actual < size else 'longer than built'} ({actual} bytes, {size} when built)"
    if _digest(so_path) != sha:
        return "does not match the checksum recorded when it was built"
    return None


def run_compiler(cmd: Sequence[str], what: str, *, timeout: float, hint: str = "") -> None:
    """Run the C compiler command ``cmd`` (its first item the compiler); a failure is a :class:`CompilationError`.

    The message names the compiler, its exit code, ``what`` it was doing (``"on model.c"``,
    ``"building the FMU"``), the last 20 lines of its error output and ``hint`` (a line of advice).
    """
    cmd = [str(c) for c in cmd]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise CompilationError(f"running {' '.join(cmd)} failed: {exc}") from exc
    if proc.returncode != 0:
        tail = "\n".join(proc.stderr.strip().splitlines()[-20:])
        raise CompilationError(f"{Path(cmd[0]).name} failed (exit {proc.returncode}) {what}:\n{tail}"
                               + (f"\n{hint}" if hint else ""))


def _compile(cc: str, flags: Sequence[str], c_path: Path, so_path: Path) -> None:
    with atomic_output(so_path, mode=0o755) as tmp:
        run_compiler([cc, *flags, "-o", str(tmp), str(c_path), "-lm"], f"on {c_path}", timeout=900,
                     hint="check that the compiler works (e.g. 'gcc --version') or use compiled=False")
        record = json.dumps({"size": tmp.stat().st_size, "sha256": _digest(tmp)})
    write_text_atomic(check_path(so_path), record)  # after the library: a sidecar vouches for a complete file
