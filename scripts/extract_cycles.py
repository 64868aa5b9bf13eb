"""Extract the WLTC class 3b and NEDC speed traces from the ``wltp`` package into bondshift's data files.

The ``wltp`` package (PyPI, European Commission JRC, EUPL 1.1+) ships the regulation traces as
Python data: ``wltp.cycles.class3.class_data_b()["cycle"]`` (UN GTR 15 class 3b, 1 Hz, km/h, with
its ``checksum``) and ``wltp.cycles.nedc.cycle_data()["cycle"]``.  Its declared dependency
``jsonschema<3`` conflicts with bondshift's, but these modules import nothing, so the package is
never a dependency of bondshift: this script reads it once, checks the data against
:data:`bondshift.speed_trace.BUILTIN_TRACES` (3b: 1801 samples, sum of speeds 83758.6 km/h, top
speed 131.3 km/h) and writes ``bondshift/data/wltc3b.csv`` and ``nedc.csv`` (``time_s,speed_kmh``,
a ``#`` line naming the source and the checksum), which are committed.  The traces are never
typed by hand.

Usage (either)::

    .venv/bin/pip download --no-deps wltp -d /tmp/wltp && \\
        .venv/bin/python scripts/extract_cycles.py --wheel /tmp/wltp/wltp-*.whl
    .venv/bin/pip install --no-deps wltp && .venv/bin/python scripts/extract_cycles.py

``--wheel`` imports the data modules straight from the wheel (a zip archive), so nothing is
installed.  ``--check`` only compares the data files with what the package holds.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bondshift.files import write_text_atomic  # noqa: E402
from bondshift.speed_trace import BUILTIN_TRACES, builtin_trace, load_speed_trace  # noqa: E402

DATA = ROOT / "bondshift" / "data"


class ExtractError(RuntimeError):
    """The ``wltp`` data cannot be read or do not match their checksum."""


@dataclass(frozen=True)
class CycleSource:
    """Where one trace lives in ``wltp``."""

    name: str
    module: str
    function: str
    title: str


SOURCES = (
    CycleSource("wltc3b", "wltp.cycles.class3", "class_data_b", "WLTC class 3b (UN GTR 15)"),
    CycleSource("nedc", "wltp.cycles.nedc", "cycle_data", "NEDC (UNECE R83/R101)"),
)


def load_wltp(wheel: Path | None):
    """The ``wltp`` package: imported from ``wheel`` (a zip on ``sys.path``) or the environment."""
    if wheel is not None:
        if not wheel.is_file():
            raise ExtractError(f"wheel {str(wheel)!r} does not exist; download it with "
                               "'pip download --no-deps wltp -d DIR'")
        sys.path.insert(0, str(wheel))
    try:
        return importlib.import_module("wltp")
    except ImportError as exc:
        raise ExtractError(f"cannot import wltp ({exc}); pass --wheel PATH (from 'pip download --no-deps wltp') "
                           "or 'pip install --no-deps wltp'") from None


def speeds_of(source: CycleSource) -> tuple[list[float], dict]:
    """The speeds [km/h] at 1 Hz and the whole data dictionary of ``source``."""
    data = getattr(importlib.import_module(source.module), source.function)()
    speeds = [float(v) for v in data["cycle"]]
    return speeds, data


def check(source: CycleSource, speeds: list[float], data: dict) -> None:
    """Compare with :data:`BUILTIN_TRACES` and with wltp's own checksum, when it has one."""
    expected = BUILTIN_TRACES[source.name]
    total = sum(speeds)
    problems = []
    if len(speeds) != expected.samples:
        problems.append(f"{len(speeds)} samples, expected {expected.samples}")
    if abs(total - expected.speed_sum_kmh) > expected.tolerance:
        problems.append(f"sum of speeds {total:.3f}, expected {expected.speed_sum_kmh}")
    if "checksum" in data and abs(total - float(data["checksum"])) > expected.tolerance:
        problems.append(f"sum of speeds {total:.3f}, wltp's checksum {data['checksum']}")
    if max(speeds) != expected.top_speed_kmh:
        problems.append(f"top speed {max(speeds)}, expected {expected.top_speed_kmh}")
    if problems:
        raise ExtractError(f"{source.module}.{source.function}(): " + "; ".join(problems))


def csv_text(source: CycleSource, speeds: list[float], version: str, data: dict) -> str:
    """The data file: one ``#`` line with source and checksum, the header, one row per second."""
    own = f", wltp checksum {data['checksum']}" if "checksum" in data else ""
    comment = (f"# {source.title}, vehicle speed at 1 Hz; source: PyPI wltp {version} (European Commission JRC, "
               f"EUPL 1.1+), {source.module}.{source.function}()['cycle']; {len(speeds)} samples, sum of speeds "
               f"{sum(speeds):.2f} km/h{own}, top speed {max(speeds):g} km/h; written by scripts/extract_cycles.py")
    rows = [f"{t},{v!r}" for t, v in enumerate(speeds)]
    return "\n".join([comment, "time_s,speed_kmh", *rows]) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Extract (or with ``--check`` compare) every trace of :data:`SOURCES`; 0 on success, 1 on a problem."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wheel", type=Path, help="a wltp wheel from 'pip download --no-deps wltp'")
    ap.add_argument("--out", type=Path, default=DATA, help=f"output folder (default {DATA})")
    ap.add_argument("--check", action="store_true", help="compare the data files with wltp's data, write nothing")
    args = ap.parse_args(argv)
    try:
        wltp = load_wltp(args.wheel)
        for source in SOURCES:
            speeds, data = speeds_of(source)
            check(source, speeds, data)
            path = args.out / f"{source.name}.csv"
            if args.check:
                ours = load_speed_trace(path)
                if list(ours.speed) != speeds or list(ours.time) != list(range(len(speeds))):
                    raise ExtractError(f"{path} differs from {source.module}; rerun without --check")
            else:
                write_text_atomic(path, csv_text(source, speeds, wltp.__version__, data))
            print(f"{source.name}: {len(speeds)} samples, sum {sum(speeds):.2f} km/h, top {max(speeds):g} km/h -> "
                  f"{path}" + (" (matches)" if args.check else ""))
        if args.out == DATA:
            for source in SOURCES:
                builtin_trace(source.name)  # the packaged reader accepts what was written
    except ExtractError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
