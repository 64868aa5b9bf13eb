"""The MPC as embedded C (issue 16, item 3): the constrained offset-free MPC sample replayed in C."""

from __future__ import annotations

import dataclasses
import re
import shutil
import subprocess

import numpy as np
import pytest

from benchmarks.bench_mpc import DT, N_SAMPLES, Scenario, problem
from controllers.mpc import DisturbanceObserver, LinearMPC, OffsetFreeMPC
from export import TargetExistsError
from export.controller import export_controller, write_test_vectors

pytestmark = [pytest.mark.filterwarnings("ignore::DeprecationWarning"),
              pytest.mark.skipif(shutil.which("gcc") is None, reason="the C harness needs gcc on the PATH")]


@pytest.fixture(scope="module")
def scenario():
    return Scenario()


def _record(ctl, sc, Np, actuator):
    """Closed loop of the Python controller on the benchmark's (heavier) plant: the test vectors."""
    y = sc.start(actuator)
    ctl.reset(sc.x, sc.u0)
    x0, u0 = ctl.observer._x.copy(), ctl.mpc.u_prev.copy()
    samples = []
    for k in range(N_SAMPLES):
        r = sc.preview(k * DT, Np)
        u, info = ctl.update(y, r, sc.d)
        samples.append({"y": y, "R": r, "D": np.tile(sc.d, (Np, 1)), "status": 1 if info.ok else int(info.status),
                        "u": u.copy(), "x_pred": ctl.observer._x.copy()})
        y = sc.step(u)
    return x0, u0, samples


def _replay(ctl, folder, vectors, *options):
    export_controller(ctl, folder, identifier="tcu_mpc")
    exe = folder / "replay"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Werror", "-o", str(exe), str(folder / "replay.c"),
                    str(folder / "tcu_mpc.c"), "-lm"], check=True, capture_output=True, text=True)
    proc = subprocess.run([str(exe), str(vectors), *options], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    m = re.search(r"(\d+) samples, max relative error (\S+),", proc.stdout)
    assert m, proc.stdout
    return int(m.group(1)), float(m.group(2))


# thesis size (Np=10): the C carries its own state through the whole closed loop and stays within 1e-9.
# default size (Np=40, actuator model): cond(H) is about 2e7, so Python's own rounding (numpy's BLAS summation
# order) moves the first move by ~1e-9; there each sample starts from the recorded state and the bound is 3e-9
# (measured 1.3e-9).  Carried through the closed loop, a near-tie of the active set later flips: not tested.
CASES = [("thesis", ("--closed-loop",), 1e-9), ("default", (), 3e-9)]


@pytest.mark.parametrize(("size", "mode", "bound"), CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("solver", ["numpy", "daqp"])
def test_c_step_replays_the_python_controller(scenario, tmp_path, size, mode, bound, solver):
    """Every MV and observer prediction of the closed loop, from C, equals Python's (relative to max(|v|, 1))."""
    model, st = problem(size, scenario)
    st = dataclasses.replace(st, du_max=2.0)  # a tighter rate bound than the benchmark's: active in the shift
    ctl = OffsetFreeMPC(LinearMPC(model, st, solver=solver, fallback_solver=None), DisturbanceObserver(model))
    x0, u0, samples = _record(ctl, scenario, st.Np, size == "default")
    moves = np.diff(np.array([u0[0]] + [s["u"][0] for s in samples]))
    assert np.sum(np.isclose(np.abs(moves), st.du_max)) >= 3  # the rate bound is active: the QP matters
    assert all(s["status"] == 1 for s in samples)
    vectors = write_test_vectors(tmp_path / "test_vectors.txt", x0, u0, samples)
    n, worst = _replay(ctl, tmp_path / "tcu", vectors, *mode)
    assert n == N_SAMPLES
    assert worst <= bound


def test_unconstrained_clip_is_not_what_the_c_does(scenario, tmp_path):
    """A wrong expectation fails: the clipped explicit law's MVs differ from the constrained step's."""
    model, st = problem("thesis", scenario)
    ctl = OffsetFreeMPC(LinearMPC(model, st, solver="numpy", fallback_solver=None), DisturbanceObserver(model))
    x0, u0, samples = _record(ctl, scenario, st.Np, False)
    ref = OffsetFreeMPC(LinearMPC(model, st, solver="numpy", fallback_solver=None), DisturbanceObserver(model))
    ref.reset(scenario.x, scenario.u0)
    for s in samples:
        s["u"] = ref.update_explicit(s["y"], s["R"], scenario.d)
        s["x_pred"] = ref.observer._x.copy()
    vectors = write_test_vectors(tmp_path / "wrong.txt", x0, u0, samples)
    _, worst = _replay(ctl, tmp_path / "tcu", vectors, "--closed-loop")
    assert worst > 1e-6


def test_existing_folder_needs_force(scenario, tmp_path):
    model, st = problem("thesis", scenario)
    ctl = OffsetFreeMPC(LinearMPC(model, st), DisturbanceObserver(model))
    folder = export_controller(ctl, tmp_path / "tcu")
    with pytest.raises(TargetExistsError, match="not empty; pass --force"):
        export_controller(ctl, folder)
    with pytest.raises(ValueError, match=r"needs a controllers\.mpc\.OffsetFreeMPC"):
        export_controller(ctl.mpc, tmp_path / "other")
    assert sorted(p.name for p in folder.iterdir()) == ["mpc.c", "mpc.h", "replay.c"]


@pytest.mark.parametrize("name", ["mpc", "mimo_mpc"])
def test_cli_exports_the_tuned_shift_controller(capsys, tmp_path, name):
    """``bondshift export controller``: the tuned MPC of the 3 -> 4 shift, its vectors from the simulated shift."""
    from tests.cli_helpers import run_main

    out = tmp_path / "tcu"
    code, text, err = run_main(capsys, "export", "controller", "--shift", "3-4", "-c", name, "-o", str(out))
    assert code == 0, err
    assert "samples of the 3->4 speed phase" in text
    assert sorted(p.name for p in out.iterdir()) == ["replay.c", "tcu.c", "tcu.h", "test_vectors.txt"]
    assert "malloc" not in (out / "tcu.c").read_text()
    exe = out / "replay"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Werror", "-o", str(exe), str(out / "replay.c"),
                    str(out / "tcu.c"), "-lm"], check=True, capture_output=True, text=True)
    proc = subprocess.run([str(exe), str(out / "test_vectors.txt"), "--closed-loop"], capture_output=True, text=True,
                          check=True)
    m = re.search(r"(\d+) samples, max relative error (\S+), (\d+) failed QPs", proc.stdout)
    assert m and int(m.group(1)) >= 20 and int(m.group(3)) == 0, proc.stdout
    assert float(m.group(2)) <= 1e-9
    timed = subprocess.run([str(exe), str(out / "test_vectors.txt"), "--time"], capture_output=True, text=True,
                           check=True).stdout
    assert re.search(r"C step: median \d+\.\d+ us, p99 \d+\.\d+ us", timed), timed


@pytest.mark.parametrize(("args", "message"), [(["-c", "pid"], r"the controllers with an MPC are mpc, mimo_mpc"),
                                               (["--shift", "34"], r"expected FROM-TO"),
                                               (["--shift", "4-9", "-c", "mpc"], r"unknown gear '9'")])
def test_cli_controller_bad_input(capsys, tmp_path, args, message):
    from tests.cli_helpers import run_main

    code, _, err = run_main(capsys, "export", "controller", *args, "-o", str(tmp_path / "tcu"))
    assert code == 2 and re.search(message, err), err
    assert not (tmp_path / "tcu").exists()
