"""Export benchmark (issue 16): how long the artefacts take to build, and the generated MPC step in a C loop.

``python -m benchmarks.bench_export`` (or ``python -m benchmarks --only export``) prints

* the wall time of ``export_fmu`` (derive + generate + compile + zip), ``export_mat`` and
  ``export_c`` for the 7-speed's 3 -> 4 speed phase (Cl2 locked);
* for the tuned ``mpc`` and ``mimo_mpc`` shift controllers: the replay error of the exported C
  against the Python controller (closed loop) and the C step's median and 99th percentile over
  every recorded sample, 200 times each (``replay --time``); the issue's target is 3 us median.

The load average is printed with the results: the machine is shared.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path


def _timed(fn, *args, **kwargs) -> tuple[object, float]:
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def artefact_times(folder: Path) -> list[tuple[str, float]]:
    """``(artefact, seconds)`` for the FMU, the .mat file and the C of the speed phase."""
    from export import export_c, export_fmu, export_mat, gearbox_target
    from gearbox_models.gearboxes import load_gearbox

    target, t_derive = _timed(gearbox_target, load_gearbox("seven-speed"), ["Cl2"])
    rows = [("derive + generate the speed phase (gearbox_target)", t_derive)]
    rows.append(("export_fmu (C, gcc, zip)", _timed(export_fmu, target, folder / "sp.fmu")[1]))
    rows.append(("export_mat (dt = 10 ms)", _timed(export_mat, target, folder / "sp.mat", dt=0.01)[1]))
    rows.append(("export_c", _timed(export_c, target, folder / "sp_c")[1]))
    return rows


def controller_step(name: str, folder: Path) -> tuple[int, float, float, float]:
    """``(samples, max relative error, median us, p99 us)`` of the exported C of shift controller ``name``."""
    from bondshift.export_cli import record_controller_run
    from bondshift.scenarios import ShiftScenario
    from export.controller import export_controller, write_test_vectors

    ctl, x0, u0, samples = record_controller_run(name, ShiftScenario())
    out = export_controller(ctl, folder / name, identifier="tcu")
    write_test_vectors(out / "test_vectors.txt", x0, u0, samples)
    exe = out / "replay"
    subprocess.run(["gcc", "-std=c99", "-O2", "-o", str(exe), str(out / "replay.c"), str(out / "tcu.c"), "-lm"],
                   check=True, capture_output=True, text=True)
    closed = subprocess.run([str(exe), str(out / "test_vectors.txt"), "--closed-loop"], check=True,
                            capture_output=True, text=True).stdout
    timed = subprocess.run([str(exe), str(out / "test_vectors.txt"), "--time"], check=True, capture_output=True,
                           text=True).stdout
    err = re.search(r"(\d+) samples, max relative error (\S+),", closed)
    step = re.search(r"median (\S+) us, p99 (\S+) us", timed)
    return int(err.group(1)), float(err.group(2)), float(step.group(1)), float(step.group(2))


def main() -> None:
    """Print the two tables."""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"export benchmark (load average {load:.2f}, {os.cpu_count()} cores)")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for label, seconds in artefact_times(folder):
            print(f"  {label:55s} {seconds * 1e3:8.0f} ms")
        if shutil.which("gcc") is None:
            print("  generated MPC step: skipped (no gcc)")
            return
        print("  generated MPC step (closed-loop replay vs Python; C loop over the recorded samples)")
        for name in ("mpc", "mimo_mpc"):
            n, err, med, p99 = controller_step(name, folder)
            print(f"  {name:10s} {n:3d} samples  max rel. error {err:.1e}  median {med:5.2f} us  p99 {p99:5.2f} us")


if __name__ == "__main__":
    main()
