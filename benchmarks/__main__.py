"""``python -m benchmarks``: run every benchmark module here and print their reports.

* :mod:`benchmarks.bench_derivation` first -- build / causality / derive versus size (and,
  with ``--peers``, the peer tools side by side); the command-line options go to it;
* then every other ``benchmarks/bench_*.py`` that imports and has a ``main()``, in name
  order (``bench_codegen``, ...), each run with no options.

``--only NAME`` runs one of them (``derivation``, ``codegen``, ...; the options then go to
that one).  A benchmark that is missing, does not import or fails is reported and the
others still run; the exit status is 0 either way (benchmarks report, they do not gate).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import sys
import traceback
from pathlib import Path

FIRST = "derivation"
KNOWN = ("derivation", "codegen")
"""Benchmarks always listed (reported as skipped when their module does not exist yet)."""


def available() -> list[str]:
    """Short names of the benchmark modules: ``derivation`` first, then the others sorted."""
    here = [str(Path(__file__).parent)]
    found = {m.name.removeprefix("bench_") for m in pkgutil.iter_modules(here) if m.name.startswith("bench_")}
    names = sorted(found | set(KNOWN))
    return [FIRST, *(n for n in names if n != FIRST)]


def _run(name: str, argv: list[str]) -> None:
    module = f"benchmarks.bench_{name}"
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name == module:
            print(f"bench_{name}: skipped (benchmarks/bench_{name}.py does not exist yet)")
        else:
            print(f"bench_{name}: skipped (it needs {exc.name!r}, which does not import)")
        return
    except Exception as exc:
        print(f"bench_{name}: skipped (import failed: {type(exc).__name__}: {exc})")
        return
    entry = getattr(mod, "main", None)
    if not callable(entry):
        print(f"bench_{name}: skipped (it has no main())")
        return
    saved = sys.argv
    sys.argv = [f"python -m {module}", *argv]  # for a main() that reads sys.argv itself
    try:
        takes_argv = any(
            p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)
            for p in inspect.signature(entry).parameters.values()
        )
        entry(list(argv)) if takes_argv else entry()
    except SystemExit as exc:
        if exc.code not in (None, 0):
            print(f"bench_{name}: exited with status {exc.code}")
    except Exception:
        print(f"bench_{name}: failed")
        traceback.print_exc(file=sys.stdout)
    finally:
        sys.argv = saved
        sys.stdout.flush()


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    names = available()
    only = None
    if "--only" in argv:
        i = argv.index("--only")
        only = argv[i + 1].removeprefix("bench_") if i + 1 < len(argv) else None
        del argv[i : i + 2]
        if only not in names:
            print(f"--only takes one of: {', '.join(names)}", file=sys.stderr)
            return 2
    if only is None and any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        print(f"benchmarks: {', '.join(names)}\n")
        _run(FIRST, argv)
        return 0
    for k, name in enumerate([only] if only else names):
        if k:
            print()
            print("=" * 100)
        _run(name, argv if (only or name == FIRST) else [])
    return 0


if __name__ == "__main__":
    sys.exit(main())
